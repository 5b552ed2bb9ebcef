"""Packings from other codes: readers (LAMMPS/LIGGGHTS dumps, GSD, extended XYZ, CSV,
LAMMPS local dumps of contacts) and writers (GSD, extended XYZ) for OVITO and friends.

A reader returns an `ExternalFrame` (positions, box, diameters, file ids, and whatever
the file stores: base flag, stable flag, supporting triplets, per-particle
properties). `to_packing` turns it into a `sim.Packing`, inferring the supporting
triplets from contacts when the file has none (`sim.infer_supports`). `read_packing`
does both.

Choices (named parameters, documented defaults):

- **Lengths** are rescaled so that the mean diameter is 1 (``rescale=True``), since the
  bridge analysis works in diameters; the factor is reported (``length_unit``).
- **Boxes**: x and y are periodic where the file says so (LAMMPS ``pp``; extended XYZ
  ``pbc``; GSD always). A non-periodic x or y (LAMMPS ``ff``/``fs``/``fm``, a CSV or XYZ
  file without a box) gets an effective box twice the extent of the spheres plus two
  diameters, so that the minimum image never wraps; coordinates are shifted so that the
  box starts at 0.
- **Base** (``base``): ``"auto"`` (default) uses a base flag stored in the file (our own
  GSD / extended XYZ; ``is_base`` column of a CSV) and otherwise ``"floor"``: the spheres
  whose lowest point lies within ``base_tol`` (default 0.1 d) of the lowest point of
  all spheres are the fixed base; ``"none"`` makes every sphere mobile; ``base_types``
  selects base spheres by particle type instead.
- **Floor**: a flat floor at the lowest sphere bottom (``floor=True``), so mobile
  spheres reaching it through gaps of the base are held by it (``FLOOR``).
- **Supports**: stored triplets are used when the file has them (and no contact list
  is given), else inferred (``infer=True`` forces inference).
- **Overlaps** beyond ``overlap_tol`` (default 0.02, as a fraction of the pair's mean
  diameter) are an error naming the worst pair (by file ids) and the count.

Every parse error names the file and the line.
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..bridges.triplets import TripletReport, infer_supports
from ..observables import DEFAULT_CONTACT_TOL, contacts
from ..packing import Packing

__all__ = [
    "FORMATS",
    "ExternalFrame",
    "FormatError",
    "detect_format",
    "read_frame",
    "read_lammps_dump",
    "read_gsd",
    "read_extxyz",
    "read_csv",
    "read_contacts",
    "to_packing",
    "read_packing",
    "write_gsd",
    "write_extxyz",
]

FORMATS = ("lammps-dump", "extxyz", "gsd", "csv")
_EXTENSIONS = {
    ".dump": "lammps-dump",
    ".lammpstrj": "lammps-dump",
    ".lammps": "lammps-dump",
    ".liggghts": "lammps-dump",
    ".xyz": "extxyz",
    ".extxyz": "extxyz",
    ".gsd": "gsd",
    ".csv": "csv",
}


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

    @property
    def n(self) -> int:
        return int(self.points.shape[0])


def detect_format(path: str | os.PathLike[str]) -> str:
    """Format name from the file extension (`FORMATS`)."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext in _EXTENSIONS:
        return _EXTENSIONS[ext]
    name = os.path.basename(os.fspath(path)).lower()
    if "dump" in name or "lammpstrj" in name:
        return "lammps-dump"
    raise FormatError(
        f"{path}: cannot tell the format from the extension {ext!r}; pass format= one of {FORMATS}"
    )


def _open_lines(path: str) -> list[str]:
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no such file")
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.read().splitlines()
    except UnicodeDecodeError as exc:
        raise FormatError(f"{path}: not a text file ({exc})") from None


def _floats(path: str, rows: list[list[str]], first_line: int, names: Sequence[str]) -> np.ndarray:
    """Rows of tokens -> float array; errors name the line (1-based) and column."""
    try:
        return np.array(rows, dtype=np.float64)
    except ValueError:
        pass
    width = len(names)
    for r, toks in enumerate(rows):
        if len(toks) != width:
            raise FormatError(
                f"{path}:{first_line + r}: expected {width} values ({' '.join(names)}), "
                f"found {len(toks)}"
            )
        for c, tok in enumerate(toks):
            try:
                float(tok)
            except ValueError:
                raise FormatError(
                    f"{path}:{first_line + r}: non-numeric value {tok!r} in column {names[c]!r}"
                ) from None
    raise FormatError(f"{path}:{first_line}: cannot parse values")  # pragma: no cover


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
    """Shift to a box starting at 0 (effective boxes for non-periodic x/y), rescale."""
    if points.shape[0] == 0:
        raise FormatError(f"{path}: no particles")
    if not np.all(np.isfinite(points)):
        raise FormatError(f"{path}: positions contain NaN or inf")
    if not np.all(np.isfinite(diam)) or np.any(diam <= 0):
        i = int(np.flatnonzero(~(np.isfinite(diam) & (diam > 0)))[0])
        raise FormatError(f"{path}: particle {i} has a non-positive diameter {diam[i]}")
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


# ----------------------------------------------------------------------------- LAMMPS
def _lammps_frames(path: str, lines: list[str]) -> list[int]:
    starts = [i for i, ln in enumerate(lines) if ln.startswith("ITEM: TIMESTEP")]
    if not starts:
        raise FormatError(f"{path}:1: not a LAMMPS dump (no 'ITEM: TIMESTEP' line)")
    return starts


def _pick(path: str, starts: list[int], frame: int) -> int:
    try:
        return starts[frame]
    except IndexError:
        raise FormatError(
            f"{path}: frame {frame} requested, the file has {len(starts)} frame(s)"
        ) from None


def _lammps_header(path: str, lines: list[str], i0: int, count_item: str) -> tuple[int, int, dict]:
    """Parse TIMESTEP, NUMBER OF <count_item>, BOX BOUNDS; returns (count, next line, box)."""
    end = len(lines)

    def need(i: int, what: str) -> str:
        if i >= end:
            raise FormatError(f"{path}:{i + 1}: truncated file (expected {what})")
        return lines[i]

    i = i0 + 1
    ts = need(i, "the timestep").strip()
    i += 1
    ln = need(i, f"ITEM: NUMBER OF {count_item}")
    if not ln.startswith(f"ITEM: NUMBER OF {count_item}"):
        raise FormatError(f"{path}:{i + 1}: expected 'ITEM: NUMBER OF {count_item}', got {ln!r}")
    i += 1
    try:
        count = int(need(i, "a count").strip())
    except ValueError:
        raise FormatError(
            f"{path}:{i + 1}: number of {count_item.lower()} is not an integer"
        ) from None
    i += 1
    box: dict[str, Any] = {"timestep": ts}
    ln = need(i, "ITEM: BOX BOUNDS")
    if ln.startswith("ITEM: BOX BOUNDS"):
        flags = ln.split()[3:]
        if any(f in ("xy", "xz", "yz") for f in flags):
            raise FormatError(f"{path}:{i + 1}: tilted (triclinic) boxes are not supported")
        bounds = []
        for k in range(3):
            toks = need(i + 1 + k, "box bounds").split()
            try:
                bounds.append([float(toks[0]), float(toks[1])])
            except (ValueError, IndexError):
                raise FormatError(
                    f"{path}:{i + 2 + k}: bad box bounds line {lines[i + 1 + k]!r}"
                ) from None
        box["bounds"] = np.array(bounds)
        box["flags"] = flags if len(flags) >= 3 else ["pp", "pp", "pp"]
        i += 4
    return count, i, box


def read_lammps_dump(
    path: str | os.PathLike[str],
    *,
    frame: int = -1,
    diameter: float = 1.0,
    rescale: bool = True,
) -> ExternalFrame:
    """A frame of a LAMMPS/LIGGGHTS text dump (``dump atom/custom``).

    Columns: ``id`` (else 1..N), ``type``, positions ``x y z`` or unwrapped ``xu yu zu``
    or scaled ``xs ys zs`` / ``xsu ysu zsu``, and ``radius`` or ``diameter`` (else
    every sphere has diameter `diameter`); other columns become properties. ``frame``
    indexes the frames (default the last). Atoms are sorted by id.
    """
    path = os.fspath(path)
    lines = _open_lines(path)
    starts = _lammps_frames(path, lines)
    i0 = _pick(path, starts, frame)
    count, i, box = _lammps_header(path, lines, i0, "ATOMS")
    if "bounds" not in box:
        raise FormatError(f"{path}:{i + 1}: expected 'ITEM: BOX BOUNDS'")
    if i >= len(lines) or not lines[i].startswith("ITEM: ATOMS"):
        raise FormatError(f"{path}:{i + 1}: truncated file or missing 'ITEM: ATOMS' header")
    names = lines[i].split()[2:]
    header_line = i + 1
    rows = []
    for r in range(count):
        j = i + 1 + r
        if j >= len(lines) or lines[j].startswith("ITEM:"):
            raise FormatError(
                f"{path}:{j + 1}: truncated file: 'ITEM: NUMBER OF ATOMS' says {count}, "
                f"found {r} atom lines"
            )
        rows.append(lines[j].split())
    data = _floats(path, rows, i + 2, names) if count else np.zeros((0, len(names)))
    col = {nm: k for k, nm in enumerate(names)}
    bounds = box["bounds"]
    lo, hi = bounds[:, 0], bounds[:, 1]
    pts = np.zeros((count, 3))
    for k, ax in enumerate("xyz"):
        for cand, scaled in ((ax, False), (f"{ax}u", False), (f"{ax}s", True), (f"{ax}su", True)):
            if cand in col:
                v = data[:, col[cand]]
                pts[:, k] = lo[k] + v * (hi[k] - lo[k]) if scaled else v
                break
        else:
            raise FormatError(
                f"{path}:{header_line}: missing column {ax!r} (or {ax}u/{ax}s/{ax}su) in the "
                f"'ITEM: ATOMS' header ({' '.join(names)})"
            )
    if "radius" in col:
        diam = 2.0 * data[:, col["radius"]]
    elif "diameter" in col:
        diam = data[:, col["diameter"]].copy()
    else:
        diam = np.full(count, float(diameter))
    ids = data[:, col["id"]].astype(np.int64) if "id" in col else np.arange(1, count + 1)
    if "id" in col and np.unique(ids).shape[0] != count:
        raise FormatError(f"{path}:{header_line}: duplicate atom ids")
    order = np.argsort(ids, kind="stable")
    types = data[order, col["type"]].astype(np.int64) if "type" in col else None
    used = {"id", "type", "radius", "diameter"} | {
        f"{a}{s}" for a in "xyz" for s in ("", "u", "s", "su")
    }
    props = {nm: data[order, k] for nm, k in col.items() if nm not in used}
    flags = box["flags"]
    periodic = (flags[0] == "pp", flags[1] == "pp")
    return _finish(
        path,
        pts[order],
        diam[order],
        lo,
        hi,
        periodic,
        rescale,
        ids=ids[order],
        types=types,
        properties=props,
        info={"format": "lammps-dump", "timestep": box["timestep"], "frames": len(starts)},
    )


# ----------------------------------------------------------------------------- contacts
_ID_NAMES = (
    ("patom1", "patom2"),
    ("id1", "id2"),
    ("atom1", "atom2"),
    ("i", "j"),
    ("id_i", "id_j"),
)


def read_contacts(
    path: str | os.PathLike[str],
    *,
    ids: np.ndarray,
    columns: Sequence[int | str] | None = None,
    frame: int = -1,
) -> np.ndarray:
    """Contact list -> ``(M, 2)`` particle index pairs (indices into `ids`, the file ids
    of the packing's particles in order).

    Accepts a LAMMPS local dump (``ITEM: ENTRIES ...``, e.g. from ``compute
    property/local patom1 patom2``; the last frame by default) or a plain text / CSV
    table (an optional header line, whitespace or commas). The two id columns are
    `columns` (1-based positions or header names) or detected: header names
    ``patom1/patom2``, ``id1/id2``, ``atom1/atom2``, ``i/j``; else the first two
    columns whose values are all integers and all among `ids` (else the first two
    integer columns), skipping a running index column (1..M).
    """
    path = os.fspath(path)
    lines = _open_lines(path)
    ids = np.asarray(ids, dtype=np.int64)
    names: list[str] | None = None
    if any(ln.startswith("ITEM: TIMESTEP") for ln in lines[:5]):
        starts = _lammps_frames(path, lines)
        i0 = _pick(path, starts, frame)
        count, i, _ = _lammps_header(path, lines, i0, "ENTRIES")
        if i >= len(lines) or not lines[i].startswith("ITEM: ENTRIES"):
            raise FormatError(f"{path}:{i + 1}: truncated file or missing 'ITEM: ENTRIES' header")
        names = lines[i].split()[2:]
        first = i + 1
        rows = []
        for r in range(count):
            j = first + r
            if j >= len(lines) or lines[j].startswith("ITEM:"):
                raise FormatError(
                    f"{path}:{j + 1}: truncated file: 'ITEM: NUMBER OF ENTRIES' says {count}, "
                    f"found {r} entry lines"
                )
            rows.append(lines[j].split())
        first_line = first + 1
    else:
        body = [
            (k, ln) for k, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")
        ]
        if not body:
            return np.zeros((0, 2), dtype=np.int64)
        split = lambda s: s.replace(",", " ").split()
        toks0 = split(body[0][1])
        try:
            [float(t) for t in toks0]
        except ValueError:
            names = toks0
            body = body[1:]
        rows = [split(ln) for _, ln in body]
        first_line = body[0][0] + 1 if body else 1
    width = len(names) if names else (len(rows[0]) if rows else 0)
    names = names or [f"column {k + 1}" for k in range(width)]
    data = _floats(path, rows, first_line, names) if rows else np.zeros((0, width))
    if width < 2:
        raise FormatError(f"{path}:{first_line}: a contact list needs two id columns")
    if columns is not None:
        if len(columns) != 2:
            raise FormatError(f"{path}: contact_columns must name two columns, got {columns}")
        sel = []
        for c in columns:
            if isinstance(c, str) and not c.isdigit():
                if c not in names:
                    raise FormatError(f"{path}: no column {c!r} (columns: {' '.join(names)})")
                sel.append(names.index(c))
            else:
                k = int(c) - 1
                if not 0 <= k < width:
                    raise FormatError(f"{path}: contact column {c} out of range 1..{width}")
                sel.append(k)
    else:
        sel = []
        low = [nm.lower() for nm in names]
        for a, b in _ID_NAMES:
            if a in low and b in low:
                sel = [low.index(a), low.index(b)]
                break
        if not sel:
            ints, known = [], []
            for k in range(width):
                v = data[:, k]
                if not np.all(v == np.round(v)):
                    continue
                if v.size and np.array_equal(v, np.arange(1, v.size + 1)) and width > 2:
                    continue  # a running index column
                ints.append(k)
                if np.all(np.isin(v.astype(np.int64), ids)):
                    known.append(k)
            # prefer columns of known ids; else integer columns (unknown ids named below)
            sel = known[:2] if len(known) >= 2 else ints[:2]
        if len(sel) != 2:
            raise FormatError(
                f"{path}: cannot find two particle-id columns among {' '.join(names)}; pass "
                "contact_columns (1-based positions or names)"
            )
    pair_ids = data[:, sel]
    if not np.all(pair_ids == np.round(pair_ids)):
        raise FormatError(f"{path}: contact columns {sel[0] + 1},{sel[1] + 1} are not integer ids")
    pair_ids = pair_ids.astype(np.int64)
    order = np.argsort(ids)
    pos = np.searchsorted(ids[order], pair_ids)
    pos = np.clip(pos, 0, ids.size - 1)
    found = ids[order][pos] == pair_ids
    if not np.all(found):
        r = int(np.argwhere(~found)[0][0])
        raise FormatError(
            f"{path}:{first_line + r}: contact {pair_ids[r].tolist()} names a particle id "
            "absent from the packing"
        )
    idx = order[pos]
    idx = idx[idx[:, 0] != idx[:, 1]]
    return np.unique(np.sort(idx, axis=1), axis=0) if idx.size else np.zeros((0, 2), np.int64)


# ----------------------------------------------------------------------------- GSD
_GSD_PREFIX = "particles/bridgestat_"


def read_gsd(
    path: str | os.PathLike[str], *, frame: int = -1, rescale: bool = True
) -> ExternalFrame:
    """A frame of a GSD (HOOMD schema) file: ``particles/position``, ``diameter``,
    ``typeid``/``types``, ``configuration/box``. Files written by `write_gsd` carry
    float64 copies of the positions and box, the base/stable flags and triplets in log
    keys (``particles/bridgestat_*``); other ``particles/*`` log keys become properties.
    A type named ``base`` marks base spheres in files from elsewhere. Standard GSD
    positions are float32 (relative precision ~6e-8, i.e. ~1e-6 d at 20 d from the
    origin): give such files a contact tolerance of ~1e-5 d or more."""
    import gsd.hoomd

    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no such file")
    try:
        with gsd.hoomd.open(path, "r") as traj:
            nf = len(traj)
            if nf == 0:
                raise FormatError(f"{path}: the GSD file has no frames")
            if not -nf <= frame < nf:
                raise FormatError(f"{path}: frame {frame} requested, the file has {nf} frame(s)")
            f = traj[frame]
    except FormatError:
        raise
    except Exception as exc:  # gsd raises RuntimeError/OSError on corrupt files
        raise FormatError(f"{path}: cannot read GSD file ({exc})") from None
    n = int(f.particles.N)
    log = dict(f.log)
    box_h = np.array(f.configuration.box, dtype=np.float64)
    if np.any(box_h[3:] != 0):
        raise FormatError(f"{path}: tilted boxes are not supported (tilts {box_h[3:]})")
    own = f"{_GSD_PREFIX}position" in log
    if own:
        pts = np.array(log[f"{_GSD_PREFIX}position"], dtype=np.float64)
        box = np.array(log["bridgestat/box"], dtype=np.float64)
        diam = np.array(log[f"{_GSD_PREFIX}diameter"], dtype=np.float64)
        lo = np.zeros(3)
        hi = box[:3]
    else:
        pts = np.array(f.particles.position, dtype=np.float64).reshape(n, 3)
        diam = np.array(f.particles.diameter, dtype=np.float64).reshape(n)
        lo = -0.5 * box_h[:3]
        hi = 0.5 * box_h[:3]
    types = np.array(f.particles.typeid, dtype=np.int64) if n else np.zeros(0, np.int64)
    tnames = list(f.particles.types or [])
    is_base = stable = supports = None
    if own:
        is_base = np.array(log[f"{_GSD_PREFIX}is_base"]).astype(bool)
        stable = np.array(log[f"{_GSD_PREFIX}stable"]).astype(bool)
        supports = np.array(log[f"{_GSD_PREFIX}supports"], dtype=np.int64).reshape(n, 3)
    elif "base" in tnames:
        is_base = types == tnames.index("base")
    props = {
        k[len("particles/") :]: np.array(v)
        for k, v in log.items()
        if k.startswith("particles/") and not k.startswith(_GSD_PREFIX)
    }
    fr = _finish(
        path,
        pts,
        diam,
        lo,
        hi,
        (True, True),
        rescale and not own,
        ids=np.arange(n, dtype=np.int64),
        types=types,
        is_base=is_base,
        stable=stable,
        supports=supports,
        properties=props,
        info={"format": "gsd", "frames": nf, "types": tnames},
    )
    if own:  # exact round trip: the stored box, not one recomputed from bounds
        fr.box = box.copy()
        fr.points = pts.copy()
    return fr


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


def write_gsd(
    packing: Packing,
    path: str | os.PathLike[str],
    *,
    properties: Mapping[str, np.ndarray] | None = None,
    overwrite: bool = False,
) -> None:
    """Write `packing` as a one-frame GSD file (HOOMD schema, for OVITO/freud/HOOMD).

    Standard fields: ``position`` (float32, HOOMD's centred box: x, y shifted by -L/2;
    z unchanged and the GSD box height made large enough to hold it), ``diameter``,
    ``typeid`` with types ``["mobile", "base"]``. Lossless copies (float64 positions
    and box, diameters, base/stable flags, triplets) go to log keys
    ``particles/bridgestat_*`` and ``bridgestat/box``; each entry of `properties`
    (per-particle arrays, e.g. bridge id) to ``particles/<name>``. `read_gsd` reads it
    back exactly.
    """
    import gsd.hoomd

    path = os.fspath(path)
    props = _check_properties(packing, properties)
    _refuse_existing(path, overwrite)
    n = packing.n
    box = np.array(packing.box, dtype=np.float64)
    pts = packing.wrapped_points()
    zmax = float(np.max(np.abs(pts[:, 2]))) if n else 0.0
    lz = max(float(box[2]), 2.0 * zmax + 2.0 * float(packing.diameters.max(initial=1.0)))
    f = gsd.hoomd.Frame()
    f.configuration.box = [box[0], box[1], lz, 0.0, 0.0, 0.0]
    f.particles.N = n
    f.particles.types = ["mobile", "base"]
    f.particles.typeid = packing.is_base.astype(np.uint32)
    f.particles.diameter = packing.diameters.astype(np.float32)
    pos = pts - np.array([0.5 * box[0], 0.5 * box[1], 0.0])
    f.particles.position = pos.astype(np.float32)
    f.log[f"{_GSD_PREFIX}position"] = np.array(packing.points, dtype=np.float64)
    f.log[f"{_GSD_PREFIX}diameter"] = np.array(packing.diameters, dtype=np.float64)
    f.log[f"{_GSD_PREFIX}is_base"] = packing.is_base.astype(np.uint8)
    f.log[f"{_GSD_PREFIX}stable"] = packing.stable.astype(np.uint8)
    f.log[f"{_GSD_PREFIX}supports"] = np.array(packing.supports, dtype=np.int64)
    f.log["bridgestat/box"] = box
    for name, arr in props.items():
        f.log[f"particles/{name}"] = arr.astype(np.uint8) if arr.dtype == bool else arr
    tmp = path + ".tmp"
    with gsd.hoomd.open(tmp, "w") as traj:
        traj.append(f)
    os.replace(tmp, path)


# ----------------------------------------------------------------------------- extended XYZ
_KV = re.compile(r'(\w+)=("([^"]*)"|(\S+))')


def _parse_comment(line: str) -> dict[str, str]:
    return {
        m.group(1).lower(): (m.group(3) if m.group(3) is not None else m.group(4))
        for m in _KV.finditer(line)
    }


def read_extxyz(
    path: str | os.PathLike[str], *, frame: int = -1, rescale: bool = True
) -> ExternalFrame:
    """A frame of an extended XYZ file: ``Lattice="ax ay az bx by bz cx cy cz"``
    (orthorhombic only), ``Properties=name:type:ncols:...`` (types S, R, I, L), ``pbc``.
    Positions ``pos``; ``radius`` or ``diameter`` (else 1); base flag from an
    ``is_base`` property, or species ``B`` / ``base``; files written by `write_extxyz`
    also carry ``stable`` and ``supports``. Without a Lattice x and y are non-periodic."""
    path = os.fspath(path)
    lines = _open_lines(path)
    starts = []
    i = 0
    while i < len(lines):
        if not lines[i].strip():
            i += 1
            continue
        try:
            cnt = int(lines[i].strip())
        except ValueError:
            raise FormatError(
                f"{path}:{i + 1}: expected the number of atoms, got {lines[i]!r}"
            ) from None
        if i + 2 + cnt > len(lines):
            raise FormatError(
                f"{path}:{len(lines)}: truncated file: the frame at line {i + 1} declares {cnt} "
                f"atoms, found {max(len(lines) - i - 2, 0)} atom lines"
            )
        starts.append((i, cnt))
        i += 2 + cnt
    if not starts:
        raise FormatError(f"{path}:1: empty extended XYZ file")
    try:
        i0, n = starts[frame]
    except IndexError:
        raise FormatError(
            f"{path}: frame {frame} requested, the file has {len(starts)} frame(s)"
        ) from None
    kv = _parse_comment(lines[i0 + 1])
    spec = kv.get("properties", "species:S:1:pos:R:3")
    parts = spec.split(":")
    if len(parts) % 3:
        raise FormatError(f"{path}:{i0 + 2}: malformed Properties= {spec!r}")
    cols: dict[str, tuple[str, int, int]] = {}
    c = 0
    for k in range(0, len(parts), 3):
        nm, ty, nc = parts[k], parts[k + 1].upper(), parts[k + 2]
        if ty not in "SRIL" or not nc.isdigit():
            raise FormatError(f"{path}:{i0 + 2}: malformed Properties= entry {nm}:{ty}:{nc}")
        cols[nm.lower()] = (ty, c, int(nc))
        c += int(nc)
    width = c
    if "pos" not in cols:
        raise FormatError(f"{path}:{i0 + 2}: missing column 'pos' in Properties= {spec!r}")
    rows = [lines[i0 + 2 + r].split() for r in range(n)]
    for r, toks in enumerate(rows):
        if len(toks) != width:
            raise FormatError(
                f"{path}:{i0 + 3 + r}: expected {width} values (Properties={spec}), "
                f"found {len(toks)}"
            )
    table = np.array(rows, dtype=object).reshape(n, width)

    def column(name: str) -> np.ndarray:
        ty, c0, nc = cols[name]
        block = table[:, c0 : c0 + nc]
        if ty == "S":
            return block[:, 0].astype(str)
        if ty == "L":
            up = np.char.upper(block.astype(str))
            ok = np.isin(up, ["T", "F", "TRUE", "FALSE", "1", "0"])
            if not np.all(ok):
                r = int(np.argwhere(~ok)[0][0])
                raise FormatError(f"{path}:{i0 + 3 + r}: non-logical value in column {name!r}")
            v = np.isin(up, ["T", "TRUE", "1"])
        else:
            try:
                v = block.astype(np.float64)
            except ValueError:
                for r in range(n):
                    for t in block[r]:
                        try:
                            float(t)
                        except ValueError:
                            raise FormatError(
                                f"{path}:{i0 + 3 + r}: non-numeric value {t!r} in column {name!r}"
                            ) from None
                raise
            if ty == "I":
                v = v.astype(np.int64)
        return v[:, 0] if nc == 1 else v

    pts = column("pos")
    if "radius" in cols:
        diam = 2.0 * column("radius")
    elif "diameter" in cols:
        diam = column("diameter")
    else:
        diam = np.ones(n)
    species = column("species") if "species" in cols else None
    is_base = column("is_base").astype(bool) if "is_base" in cols else None
    if is_base is None and species is not None and np.any(np.isin(species, ["B", "base"])):
        is_base = np.isin(species, ["B", "base"])
    stable = column("stable").astype(bool) if "stable" in cols else None
    supports = column("supports").astype(np.int64) if "supports" in cols else None
    if supports is not None and supports.shape != (n, 3):
        raise FormatError(f"{path}:{i0 + 2}: 'supports' must have 3 columns")
    ids = column("id").astype(np.int64) if "id" in cols else np.arange(n, dtype=np.int64)
    skip = {"pos", "radius", "diameter", "species", "is_base", "stable", "supports", "id"}
    props = {nm: column(nm) for nm in cols if nm not in skip and cols[nm][0] != "S"}
    own = "bridgestat_box" in kv
    if "lattice" in kv:
        try:
            lat = np.array(kv["lattice"].split(), dtype=np.float64).reshape(3, 3)
        except ValueError:
            raise FormatError(f"{path}:{i0 + 2}: malformed Lattice= {kv['lattice']!r}") from None
        if np.any(lat - np.diag(np.diag(lat))):
            raise FormatError(f"{path}:{i0 + 2}: only orthorhombic lattices are supported")
        pbc = kv.get("pbc", "T T T").upper().split()
        periodic = (pbc[0] in ("T", "TRUE", "1"), pbc[1] in ("T", "TRUE", "1"))
        lo = np.zeros(3)
        hi = np.diag(lat).copy()
    else:
        periodic = (False, False)
        lo = np.full(3, np.nan)
        hi = np.full(3, np.nan)
    fr = _finish(
        path,
        pts,
        diam,
        lo,
        hi,
        periodic,
        rescale and not own,
        ids=ids,
        types=species,
        is_base=is_base,
        stable=stable,
        supports=supports,
        properties=props,
        info={"format": "extxyz", "frames": len(starts)},
    )
    if own:
        fr.box = np.array(kv["bridgestat_box"].split(), dtype=np.float64)
        fr.points = np.array(pts, dtype=np.float64)
    return fr


def write_extxyz(
    packing: Packing,
    path: str | os.PathLike[str],
    *,
    properties: Mapping[str, np.ndarray] | None = None,
    overwrite: bool = False,
) -> None:
    """Write `packing` as one extended XYZ frame (OVITO, ASE): species ``B`` (base) /
    ``M`` (mobile), ``pos``, ``radius``, ``is_base``, ``stable``, ``supports`` and the
    extra per-particle `properties`; ``Lattice`` from the box, ``pbc="T T F"``. Floats
    are written with 17 significant digits, so `read_extxyz` reads them back exactly."""
    path = os.fspath(path)
    props = _check_properties(packing, properties)
    for name in list(props):
        if name.lower() in ("is_base", "stable"):
            same = np.array_equal(props[name].astype(bool), getattr(packing, name.lower()))
            if not same:
                raise ValueError(f"property {name!r} differs from the packing's own {name}")
            del props[name]  # already written as a column
        elif name.lower() in ("species", "pos", "radius", "supports", "id"):
            raise ValueError(f"property name {name!r} is reserved in extended XYZ output")
    _refuse_existing(path, overwrite)
    box = packing.box
    spec = ["species:S:1", "pos:R:3", "radius:R:1", "is_base:L:1", "stable:L:1", "supports:I:3"]
    cols: list[np.ndarray] = [
        np.where(packing.is_base, "B", "M").astype(object)[:, None],
        np.array([[repr(float(v)) for v in row] for row in packing.points], dtype=object),
        np.array([repr(float(v)) for v in 0.5 * packing.diameters], dtype=object)[:, None],
        np.where(packing.is_base, "T", "F").astype(object)[:, None],
        np.where(packing.stable, "T", "F").astype(object)[:, None],
        packing.supports.astype(str).astype(object),
    ]
    for name, arr in props.items():
        a2 = arr.reshape(packing.n, -1)
        if arr.dtype == bool:
            spec.append(f"{name}:L:{a2.shape[1]}")
            cols.append(np.where(a2, "T", "F").astype(object))
        elif arr.dtype.kind in "iu":
            spec.append(f"{name}:I:{a2.shape[1]}")
            cols.append(a2.astype(str).astype(object))
        else:
            spec.append(f"{name}:R:{a2.shape[1]}")
            cols.append(np.vectorize(lambda v: repr(float(v)), otypes=[object])(a2))
    lattice = " ".join(repr(float(v)) for v in (box[0], 0, 0, 0, box[1], 0, 0, 0, box[2]))
    header = (
        f'Lattice="{lattice}" Properties={":".join(spec)} pbc="T T F" '
        f'bridgestat_box="{" ".join(repr(float(v)) for v in box)}"'
    )
    body = np.concatenate(cols, axis=1) if packing.n else np.zeros((0, 1), dtype=object)
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(f"{packing.n}\n{header}\n")
        for row in body:
            fh.write(" ".join(row) + "\n")
    os.replace(tmp, path)


# ----------------------------------------------------------------------------- CSV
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
    first = body[1][0] + 1 if len(body) > 1 else hline + 1
    data = _floats(path, rows, first, names) if rows else np.zeros((0, len(names)))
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


# ----------------------------------------------------------------------------- dispatch
def read_frame(
    path: str | os.PathLike[str],
    *,
    format: str | None = None,
    frame: int = -1,
    rescale: bool = True,
    box: Sequence[float] | None = None,
) -> ExternalFrame:
    """Read one frame with the reader for `format` (default: from the extension)."""
    fmt = format or detect_format(path)
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {FORMATS}, got {fmt!r}")
    if fmt == "lammps-dump":
        return read_lammps_dump(path, frame=frame, rescale=rescale)
    if fmt == "gsd":
        return read_gsd(path, frame=frame, rescale=rescale)
    if fmt == "extxyz":
        return read_extxyz(path, frame=frame, rescale=rescale)
    return read_csv(path, box=box, rescale=rescale)


def to_packing(
    frame: ExternalFrame,
    *,
    contact_pairs: np.ndarray | None = None,
    contact_tol: float = DEFAULT_CONTACT_TOL,
    base: str | np.ndarray = "auto",
    base_tol: float = 0.1,
    base_types: Sequence[Any] | None = None,
    floor: bool = True,
    infer: bool | None = None,
    rule: str = "lowest",
    max_rise: float | None = None,
    overlap_tol: float = 0.02,
) -> tuple[Packing, TripletReport | None]:
    """Build a `sim.Packing` from an external frame (module docstring for the choices).

    Returns the packing and the `TripletReport` of the inference (None when the
    triplets stored in the file were used). Raises `FormatError` on overlaps beyond
    `overlap_tol` (fraction of the pair's mean diameter), naming the worst pair.
    """
    n = frame.n
    bottom = frame.points[:, 2] - 0.5 * frame.diameters
    zfloor = float(bottom.min())
    if isinstance(base, np.ndarray):
        is_base = np.asarray(base, dtype=bool)
        if is_base.shape != (n,):
            raise ValueError(f"to_packing: base mask must have shape ({n},)")
    elif base_types is not None:
        if frame.types is None:
            raise ValueError(f"{frame.path}: base_types given but the file has no types")
        is_base = np.isin(frame.types, np.asarray(base_types, dtype=frame.types.dtype))
    elif base == "auto" and frame.is_base is not None:
        is_base = frame.is_base.copy()
    elif base in ("auto", "floor"):
        is_base = bottom <= zfloor + float(base_tol)
    elif base == "none":
        is_base = np.zeros(n, dtype=bool)
    else:
        raise ValueError(
            f"to_packing: base must be 'auto', 'floor', 'none' or a mask, got {base!r}"
        )
    have = frame.supports is not None
    if infer is None:
        infer = not have or contact_pairs is not None
    if not infer and not have:
        raise ValueError(f"{frame.path}: the file stores no supporting triplets; use infer=True")
    stable = frame.stable if (frame.stable is not None and not infer) else np.ones(n, bool)
    pk = Packing(
        points=frame.points,
        box=frame.box,
        supports=frame.supports if not infer else np.full((n, 3), -1, dtype=np.int64),
        is_base=is_base,
        stable=stable,
        diameters=frame.diameters,
    )
    _check_overlaps(pk, frame, overlap_tol)
    if not infer:
        return pk, None
    return infer_supports(
        pk,
        contact_pairs=contact_pairs,
        contact_tol=contact_tol,
        rule=rule,
        max_rise=max_rise,
        floor_z=zfloor if floor else None,
    )


def _check_overlaps(pk: Packing, frame: ExternalFrame, overlap_tol: float) -> None:
    overlap_tol = float(overlap_tol)
    if not overlap_tol >= 0:
        raise ValueError(f"overlap_tol must be >= 0, got {overlap_tol}")
    pairs = contacts(pk, tol=0.0)
    if pairs.size == 0:
        return
    d = pk.minimum_image(pk.points[pairs[:, 1]] - pk.points[pairs[:, 0]])
    dist = np.linalg.norm(d, axis=1)
    sig = 0.5 * (pk.diameters[pairs[:, 0]] + pk.diameters[pairs[:, 1]])
    over = (sig - dist) / sig
    bad = over > overlap_tol
    if np.any(bad):
        w = int(np.argmax(over))
        i, j = pairs[w]
        raise FormatError(
            f"{frame.path}: particles {int(frame.ids[i])} and {int(frame.ids[j])} (file ids) "
            f"overlap by {over[w]:.4g} of their diameter (> overlap_tol {overlap_tol}); "
            f"{int(bad.sum())} overlapping pair(s) in all"
        )


def read_packing(
    path: str | os.PathLike[str],
    *,
    format: str | None = None,
    frame: int = -1,
    contacts_path: str | os.PathLike[str] | None = None,
    contact_columns: Sequence[int | str] | None = None,
    box: Sequence[float] | None = None,
    rescale: bool = True,
    **kw: Any,
) -> Packing:
    """`read_frame` + optional `read_contacts` + `to_packing` (keywords passed on)."""
    fr = read_frame(path, format=format, frame=frame, rescale=rescale, box=box)
    pairs = None
    if contacts_path is not None:
        pairs = read_contacts(contacts_path, ids=fr.ids, columns=contact_columns)
    pk, _ = to_packing(fr, contact_pairs=pairs, **kw)
    return pk
