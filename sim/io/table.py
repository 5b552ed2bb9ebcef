"""CSV tables of sphere positions (with a header line), e.g. from Yade or spreadsheets."""

from __future__ import annotations

import os
import re
from collections.abc import Sequence

import numpy as np

from .frame import ExternalFrame, FormatError, _finish, _floats, _open_lines

__all__ = ["read_csv"]


def read_csv(
    path: str | os.PathLike[str],
    *,
    box: Sequence[float] | None = None,
    diameter: float = 1.0,
    rescale: bool = True,
) -> ExternalFrame:
    """A CSV table with a header: ``x, y, z`` and optionally ``radius`` or ``diameter``,
    ``id``, ``type``, ``is_base`` (case-insensitive; other numeric columns become
    properties). Periodic box ``(Lx, Ly[, Lz])`` from `box` or a comment line
    ``# box: Lx Ly Lz`` (coordinates then in ``[0, Lx) x [0, Ly)``); without one x and y
    are non-periodic."""
    path = os.fspath(path)
    lines = _open_lines(path)
    body = []
    for k, ln in enumerate(lines):
        s = ln.strip()
        if not s:
            continue
        if s.startswith("#"):
            m = re.match(r"#\s*box\s*[:=]\s*(.*)", s, re.IGNORECASE)
            if m and box is None:
                try:
                    box = [float(t) for t in m.group(1).replace(",", " ").split()]
                except ValueError:
                    raise FormatError(f"{path}:{k + 1}: malformed box comment {s!r}") from None
            continue
        body.append((k, s))
    if not body:
        raise FormatError(f"{path}:1: empty CSV file")
    names = [t.strip().lower() for t in body[0][1].split(",")]
    hline = body[0][0] + 1
    for ax in "xyz":
        if ax not in names:
            raise FormatError(
                f"{path}:{hline}: missing column {ax!r} in the header ({', '.join(names)})"
            )
    rows = [[t.strip() for t in s.split(",")] for _, s in body[1:]]
    for (k, _), toks in zip(body[1:], rows, strict=True):
        if len(toks) != len(names):
            raise FormatError(
                f"{path}:{k + 1}: expected {len(names)} values ({', '.join(names)}), found "
                f"{len(toks)} (truncated line?)"
            )
    line_no = [k + 1 for k, _ in body[1:]]
    data = _floats(path, rows, line_no, names) if rows else np.zeros((0, len(names)))
    col = {nm: k for k, nm in enumerate(names)}
    pts = data[:, [col["x"], col["y"], col["z"]]]
    if "radius" in col:
        diam = 2.0 * data[:, col["radius"]]
    elif "diameter" in col:
        diam = data[:, col["diameter"]].copy()
    else:
        diam = np.full(len(rows), float(diameter))
    ids = data[:, col["id"]].astype(np.int64) if "id" in col else np.arange(len(rows))
    is_base = data[:, col["is_base"]].astype(bool) if "is_base" in col else None
    types = data[:, col["type"]].astype(np.int64) if "type" in col else None
    skip = {"x", "y", "z", "radius", "diameter", "id", "is_base", "type"}
    props = {nm: data[:, k] for nm, k in col.items() if nm not in skip}
    if box is not None:
        b = [float(v) for v in box]
        if len(b) not in (2, 3):
            raise FormatError(f"{path}: box must be (Lx, Ly[, Lz]), got {box}")
        lo = np.zeros(3)
        hi = np.array([b[0], b[1], b[2] if len(b) == 3 else 0.0])
        periodic = (True, True)
    else:
        lo = np.full(3, np.nan)
        hi = np.full(3, np.nan)
        periodic = (False, False)
    return _finish(
        path,
        pts,
        diam,
        lo,
        hi,
        periodic,
        rescale,
        ids=ids,
        types=types,
        is_base=is_base,
        properties=props,
        info={"format": "csv"},
    )
