"""CSV tables of sphere positions (with a header line), e.g. from Yade or spreadsheets."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from .frame import (
    ExternalFrame,
    FormatError,
    _check_unique_ids,
    _finish,
    _floats,
    _int_ids,
    _open_lines,
    parse_box_comment,
)

__all__ = ["BASE_FLAG_NAMES", "read_csv"]


BASE_FLAG_NAMES = ("is_base", "fixed", "base", "frozen", "is_fixed")
"""Column names (case-insensitive) read as the base flag (1 = fixed base sphere)."""


def read_csv(
    path: str | os.PathLike[str],
    *,
    box: Sequence[float] | None = None,
    diameter: float = 1.0,
    rescale: bool = True,
    base_column: str | None = None,
) -> ExternalFrame:
    """A CSV table with a header: ``x, y, z`` and optionally ``radius`` or ``diameter``,
    ``id``, ``type`` and a base flag (case-insensitive; other numeric columns become
    properties).

    - **Base flag**: the column `base_column`, else the first of `BASE_FLAG_NAMES`
      (``is_base``, ``fixed`` as Yade writes it, ``base``, ``frozen``, ``is_fixed``);
      values 0 or 1. The column used is ``info["base_column"]``.
    - **Box**: periodic ``(Lx, Ly[, Lz])`` from `box`, else from a comment line
      (``# box: Lx Ly Lz``, ``# box Lx Ly``, ``# Lx=.. Ly=..``; `parse_box_comment`),
      coordinates then in ``[0, Lx) x [0, Ly)``; without one x and y are non-periodic.
      Where the box came from is ``info["box_from"]`` (``"option"``, ``"comment line
      K"`` or None).
    """
    path = os.fspath(path)
    lines = _open_lines(path)
    box_from = "option" if box is not None else None
    body = []
    for k, ln in enumerate(lines):
        s = ln.strip()
        if not s:
            continue
        if s.startswith("#"):
            found = parse_box_comment(path, k + 1, s)
            if found is not None and box is None:
                box, box_from = found, f"comment line {k + 1}"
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
    line_no = np.array([k + 1 for k, _ in body[1:]], dtype=np.int64)
    data = _floats(path, rows, line_no, names) if rows else np.zeros((0, len(names)))
    col = {nm: k for k, nm in enumerate(names)}
    pts = data[:, [col["x"], col["y"], col["z"]]]
    if "radius" in col:
        diam = 2.0 * data[:, col["radius"]]
    elif "diameter" in col:
        diam = data[:, col["diameter"]].copy()
    else:
        diam = np.full(len(rows), float(diameter))
    ids = _int_ids(path, data[:, col["id"]], line_no) if "id" in col else np.arange(len(rows))
    _check_unique_ids(path, ids, line_no)
    if base_column is not None:
        flag = base_column.strip().lower()
        if flag not in col:
            raise FormatError(
                f"{path}:{hline}: no base column {base_column!r} in the header ({', '.join(names)})"
            )
    else:
        flag = next((nm for nm in BASE_FLAG_NAMES if nm in col), None)
    is_base = None
    if flag is not None:
        v = data[:, col[flag]]
        bad = (v != 0) & (v != 1)
        if np.any(bad):
            r = int(np.flatnonzero(bad)[0])
            raise FormatError(
                f"{path}:{int(line_no[r])}: base flag {flag!r} must be 0 or 1, got {float(v[r])!r}"
            )
        is_base = v == 1
    types = data[:, col["type"]].astype(np.int64) if "type" in col else None
    skip = {"x", "y", "z", "radius", "diameter", "id", "type"}
    props = {nm: data[:, k] for nm, k in col.items() if nm not in skip and nm != flag}
    if box is not None:
        b = [float(v) for v in box]
        if len(b) not in (2, 3) or not all(np.isfinite(v) and v > 0 for v in b[:2]):
            raise FormatError(f"{path}: box must be (Lx, Ly[, Lz]) with Lx, Ly > 0, got {box}")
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
        lines=line_no,
        types=types,
        is_base=is_base,
        properties=props,
        info={"format": "csv", "base_column": flag, "box_from": box_from},
    )
