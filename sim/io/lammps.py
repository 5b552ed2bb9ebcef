"""LAMMPS / LIGGGHTS text dumps (``dump atom/custom``) and the frame layout they share
with local dumps (``ITEM: TIMESTEP``, ``ITEM: NUMBER OF ...``, ``ITEM: BOX BOUNDS``)."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from .frame import (
    ExternalFrame,
    FormatError,
    _check_unique_ids,
    _finish,
    _floats,
    _int_ids,
    _open_lines,
)

__all__ = ["read_lammps_dump"]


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
    line_no = np.arange(i + 2, i + 2 + count, dtype=np.int64)
    ids = _int_ids(path, data[:, col["id"]], line_no) if "id" in col else np.arange(1, count + 1)
    _check_unique_ids(path, ids, line_no)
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
        lines=line_no[order],
        types=types,
        properties=props,
        info={"format": "lammps-dump", "timestep": box["timestep"], "frames": len(starts)},
    )
