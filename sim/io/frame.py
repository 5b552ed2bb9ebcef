"""The frame read from another code's file, and the helpers its readers share.

A reader (`sim.io.lammps`, `sim.io.gsd`, `sim.io.extxyz`, `sim.io.table`) returns an
`ExternalFrame`: positions, box, diameters, file ids, and whatever the file stores (base
flag, stable flag, supporting triplets, per-particle properties). `sim.io.convert`
turns it into a `sim.Packing`.

Choices shared by every reader (named parameters, documented defaults):

- **Lengths** are rescaled so that the mean diameter is 1 (``rescale=True``), since the
  bridge analysis works in diameters; the factor is reported (``length_unit``).
- **Boxes**: x and y are periodic where the file says so (LAMMPS ``pp``; extended XYZ
  ``pbc``; GSD always). A non-periodic x or y (LAMMPS ``ff``/``fs``/``fm``, a CSV or XYZ
  file without a box) gets an effective box twice the extent of the spheres plus two
  diameters, so that the minimum image never wraps; coordinates are shifted so that the
  box starts at 0.

Every parse error names the file and the line.
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..packing import Packing

__all__ = ["ExternalFrame", "FormatError"]


class FormatError(ValueError):
    """A file that cannot be read as a packing (message names the file and line)."""


@dataclasses.dataclass
class ExternalFrame:
    """One configuration as read from a file (before `to_packing`)."""

    path: str
    points: np.ndarray
    box: np.ndarray
    diameters: np.ndarray
    ids: np.ndarray
    types: np.ndarray | None = None
    is_base: np.ndarray | None = None
    stable: np.ndarray | None = None
    supports: np.ndarray | None = None
    properties: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    periodic: tuple[bool, bool] = (True, True)
    length_unit: float = 1.0
    info: dict[str, Any] = dataclasses.field(default_factory=dict)
    lines: np.ndarray | None = None  # 1-based line of each particle in a text file

    @property
    def n(self) -> int:
        return int(self.points.shape[0])

    def describe(self, i: int) -> str:
        """Particle `i` (0-based, in frame order) as a user finds it in the file: its file
        id and, for text files, its line."""
        return _describe(self.ids, self.lines, i)


def _describe(ids: np.ndarray, lines: np.ndarray | None, i: int) -> str:
    where = f"particle id {int(ids[i])}"
    return where if lines is None else f"{where} (line {int(lines[i])})"


def _int_ids(path: str, values: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """A column of particle ids as int64; a non-integer id is an error naming its line."""
    bad = values != np.round(values)
    if np.any(bad):
        r = int(np.flatnonzero(bad)[0])
        raise FormatError(
            f"{path}:{int(lines[r])}: particle id {float(values[r])!r} is not an integer"
        )
    return values.astype(np.int64)


def _check_unique_ids(path: str, ids: np.ndarray, lines: np.ndarray | None) -> None:
    """Refuse duplicate particle ids, naming the id and both lines."""
    order = np.argsort(ids, kind="stable")
    dup = np.flatnonzero(ids[order][1:] == ids[order][:-1])
    if dup.size:
        a, b = order[dup[0]], order[dup[0] + 1]
        at = "" if lines is None else f" (lines {int(lines[a])} and {int(lines[b])})"
        raise FormatError(f"{path}: duplicate particle id {int(ids[a])}{at}")


def _open_lines(path: str) -> list[str]:
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no such file")
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.read().splitlines()
    except UnicodeDecodeError as exc:
        raise FormatError(f"{path}: not a text file ({exc})") from None


def _floats(
    path: str,
    rows: list[list[str]],
    first_line: int | Sequence[int] | np.ndarray,
    names: Sequence[str],
) -> np.ndarray:
    """Rows of tokens -> float array; errors name the line (1-based) and column.

    `first_line` is the line of the first row (rows on consecutive lines) or the line
    of each row."""
    if np.ndim(first_line) == 0:
        line_no = np.arange(len(rows)) + int(first_line)
    else:
        line_no = np.asarray(first_line, dtype=np.int64)
    width = len(names)
    try:
        data = np.array(rows, dtype=np.float64)
        if data.ndim == 2 and data.shape[1] == width:
            return data
    except ValueError:
        pass
    for r, toks in enumerate(rows):
        if len(toks) != width:
            raise FormatError(
                f"{path}:{int(line_no[r])}: expected {width} values ({' '.join(names)}), "
                f"found {len(toks)}"
            )
        for c, tok in enumerate(toks):
            try:
                float(tok)
            except ValueError:
                raise FormatError(
                    f"{path}:{int(line_no[r])}: non-numeric value {tok!r} in column {names[c]!r}"
                ) from None
    raise FormatError(f"{path}:{int(line_no[0])}: cannot parse values")  # pragma: no cover


def _effective_box(lo: float, hi: float, dmax: float) -> tuple[float, float]:
    """(shift, length) of an effective box for a non-periodic direction."""
    ext = max(hi - lo, 0.0)
    length = 2.0 * ext + 2.0 * dmax
    return lo - dmax, length


def _finish(
    path: str,
    points: np.ndarray,
    diam: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    periodic: tuple[bool, bool],
    rescale: bool,
    **kw: Any,
) -> ExternalFrame:
    """Shift to a box starting at 0 (effective boxes for non-periodic x/y), rescale.

    Errors name the particle by its file id (``kw["ids"]``) and, when ``kw["lines"]`` is
    given, its line."""
    ids, lines = kw["ids"], kw.get("lines")
    if points.shape[0] == 0:
        raise FormatError(f"{path}: no particles")
    bad = ~np.all(np.isfinite(points), axis=1)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise FormatError(
            f"{path}: {_describe(ids, lines, i)} has a non-finite position "
            f"{np.asarray(points[i]).tolist()} ({int(bad.sum())} such particle(s))"
        )
    if not np.all(np.isfinite(diam)) or np.any(diam <= 0):
        i = int(np.flatnonzero(~(np.isfinite(diam) & (diam > 0)))[0])
        raise FormatError(
            f"{path}: {_describe(ids, lines, i)} has a non-positive diameter {diam[i]}"
        )
    pts = np.array(points, dtype=np.float64)
    dmax = float(diam.max())
    box = np.zeros(6)
    for k in (0, 1):
        if periodic[k]:
            pts[:, k] -= lo[k]
            box[k] = hi[k] - lo[k]
            if not box[k] > 0:
                raise FormatError(f"{path}: periodic box length {box[k]} along {'xy'[k]}")
        else:
            s, length = _effective_box(float(pts[:, k].min()), float(pts[:, k].max()), dmax)
            pts[:, k] -= s
            box[k] = length
    box[2] = max(float(hi[2] - lo[2]), 0.0) if np.isfinite(hi[2] - lo[2]) else 0.0
    unit = float(diam.mean()) if rescale else 1.0
    frame = ExternalFrame(
        path=path,
        points=pts / unit,
        box=box / np.where(np.arange(6) < 3, unit, 1.0),
        diameters=diam / unit,
        periodic=periodic,
        length_unit=unit,
        **kw,
    )
    return frame


def _check_properties(
    packing: Packing, properties: Mapping[str, Any] | None
) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for name, val in (properties or {}).items():
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
            raise ValueError(f"property name {name!r} must be an identifier")
        arr = np.asarray(val)
        if arr.shape[:1] != (packing.n,) or arr.ndim > 2:
            raise ValueError(
                f"property {name!r} must have shape ({packing.n},) or ({packing.n}, k), "
                f"got {arr.shape}"
            )
        if arr.dtype.kind not in "biuf":
            raise ValueError(f"property {name!r} must be boolean, integer or float")
        out[name] = arr
    return out


def _refuse_existing(path: str, overwrite: bool) -> None:
    if os.path.exists(path) and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True to replace it")


_BOX_WORD = re.compile(r"#\s*box\b\s*[:=]?\s*(.*)$", re.IGNORECASE)
_BOX_KEYS = re.compile(r"\bL([xyz])\s*[:=]\s*([-+0-9.eE]+)", re.IGNORECASE)


def parse_box_comment(path: str, line_no: int, text: str) -> list[float] | None:
    """The periodic box ``[Lx, Ly(, Lz)]`` stated by a comment line, or None.

    Accepted: ``# box: Lx Ly Lz``, ``# box Lx Ly``, ``# box = Lx, Ly, Lz`` and
    ``# Lx=.. Ly=.. (Lz=..)`` (any order, case-insensitive). A comment that starts like a
    box but does not give two or three positive lengths is a `FormatError` naming the
    line."""
    s = text.strip()
    if not s.startswith("#"):
        return None
    m = _BOX_WORD.match(s)
    if m:
        try:
            vals = [float(t) for t in m.group(1).replace(",", " ").split()]
        except ValueError:
            raise FormatError(f"{path}:{line_no}: malformed box comment {s!r}") from None
    else:
        keys = {k.lower(): v for k, v in _BOX_KEYS.findall(s)}
        if not keys:
            return None
        if "x" not in keys or "y" not in keys:
            raise FormatError(f"{path}:{line_no}: box comment {s!r} needs both Lx and Ly")
        try:
            vals = [float(keys["x"]), float(keys["y"])]
            if "z" in keys:
                vals.append(float(keys["z"]))
        except ValueError:
            raise FormatError(f"{path}:{line_no}: malformed box comment {s!r}") from None
    if len(vals) not in (2, 3) or not all(np.isfinite(v) and v > 0 for v in vals[:2]):
        raise FormatError(
            f"{path}:{line_no}: box comment {s!r} must give Lx Ly [Lz] (positive lengths)"
        )
    return vals


def box_from_comments(path: str | os.PathLike[str]) -> tuple[list[float], int] | None:
    """The first box comment of a text file (`parse_box_comment`) and its line, or None."""
    path = os.fspath(path)
    for k, ln in enumerate(_open_lines(path)):
        if ln.lstrip().startswith("#"):
            box = parse_box_comment(path, k + 1, ln)
            if box is not None:
                return box, k + 1
    return None
