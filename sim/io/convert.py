"""From a frame read from another code's file to a `sim.Packing`: the base, the floor,
the supporting triplets (recorded or inferred from contacts) and the overlap check.

Choices (named parameters, documented defaults):

- **Base** (``base``, ``base_tol``, ``base_types``, ``base_column``): `sim.io.base`,
  `choose_base`. ``"auto"`` (default) takes a base flag stored in the file, else a
  particle type lying entirely at the bottom, else the spheres at the floor.
- **Floor**: a flat floor at the lowest sphere bottom (``floor=True``), so mobile
  spheres reaching it through gaps of the base are held by it (``FLOOR``).
- **Supports**: stored triplets are used when the file has them (and no contact list
  is given), else inferred (``infer=True`` forces inference, `sim.infer_supports`).
- **Contact lists** must belong to the frame: a pair farther apart than
  `MAX_CONTACT_GAP` diameters beyond contact is an error naming it; along a
  non-periodic x or y, a pair spanning more than half the spheres' extent is a contact
  across a periodic boundary the file did not state, and the error says to give the
  box (with the box length that those contacts suggest).
- **Overlaps** beyond ``overlap_tol`` (default 0.02, as a fraction of the pair's mean
  diameter) are an error naming the worst pair (by file ids) and the count.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..bridges.triplets import TripletReport, infer_supports
from ..observables import DEFAULT_CONTACT_TOL, contacts
from ..packing import Packing
from .base import choose_base
from .contacts import read_contact_list
from .dispatch import read_frame
from .frame import ExternalFrame, FormatError

__all__ = ["MAX_CONTACT_GAP", "check_contact_pairs", "read_packing", "to_packing"]

MAX_CONTACT_GAP = 0.5
"""Largest gap (diameters) between the surfaces of a listed contact pair."""


def to_packing(
    frame: ExternalFrame,
    *,
    contact_pairs: np.ndarray | None = None,
    contact_forces: np.ndarray | None = None,
    contact_tol: float = DEFAULT_CONTACT_TOL,
    base: str | np.ndarray = "auto",
    base_tol: float = 0.1,
    base_types: Sequence[Any] | None = None,
    base_column: str | None = None,
    floor: bool = True,
    infer: bool | None = None,
    rule: str = "lowest",
    max_rise: float | None = None,
    seed: int = 0,
    overlap_tol: float = 0.02,
) -> tuple[Packing, TripletReport | None]:
    """Build a `sim.Packing` from an external frame (module docstring for the choices).

    `contact_pairs` (``(M, 2)`` indices, e.g. `read_contacts`) and `contact_forces`
    (``(M,)`` normal forces of those pairs, `read_contact_forces`) go to
    `sim.infer_supports` with `contact_tol`, `rule` and `max_rise`; `seed` is passed only
    to the ``"random"`` rule.

    Returns the packing and the `TripletReport` of the inference (None when the
    triplets stored in the file were used). Raises `FormatError` on overlaps beyond
    `overlap_tol` (fraction of the pair's mean diameter), naming the worst pair.
    """
    n = frame.n
    bottom = frame.points[:, 2] - 0.5 * frame.diameters
    zfloor = float(bottom.min())
    is_base = choose_base(
        frame, base=base, base_tol=base_tol, base_types=base_types, base_column=base_column
    ).mask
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
    if contact_pairs is not None:
        check_contact_pairs(frame, contact_pairs)
    if not infer:
        return pk, None
    extra: dict[str, Any] = {}
    if contact_forces is not None:
        if contact_pairs is None:
            raise ValueError("to_packing: contact_forces needs contact_pairs")
        forces = np.asarray(contact_forces, dtype=np.float64)
        if forces.shape != (np.shape(contact_pairs)[0],):
            raise ValueError(
                f"to_packing: contact_forces must have shape ({np.shape(contact_pairs)[0]},) "
                f"(one per contact pair), got {forces.shape}"
            )
        extra["contact_forces"] = forces
    if rule == "random":
        extra["seed"] = seed
    return infer_supports(
        pk,
        contact_pairs=contact_pairs,
        contact_tol=contact_tol,
        rule=rule,
        max_rise=max_rise,
        floor_z=zfloor if floor else None,
        **extra,
    )


def check_contact_pairs(frame: ExternalFrame, contact_pairs: np.ndarray) -> None:
    """Refuse a contact list that does not belong to `frame` (module docstring).

    Along a non-periodic x or y, a pair whose centres are more than half the spheres'
    extent apart (and more than two diameters) crosses a periodic boundary: `FormatError`
    saying to pass the box, with the length those contacts suggest (file units). Any
    other pair with a surface gap above `MAX_CONTACT_GAP` diameters is a `FormatError`
    naming it (contacts of another frame, or a wrong box)."""
    pairs = np.asarray(contact_pairs, dtype=np.int64).reshape(-1, 2)
    if pairs.size == 0:
        return
    pts, diam = frame.points, frame.diameters
    sig = 0.5 * (diam[pairs[:, 0]] + diam[pairs[:, 1]])
    delta = pts[pairs[:, 1]] - pts[pairs[:, 0]]
    box = frame.box
    for k in (0, 1):
        if frame.periodic[k]:
            delta[:, k] -= box[k] * np.round(delta[:, k] / box[k])
    extent = np.ptp(pts, axis=0)
    unit = frame.length_unit
    for k in (0, 1):
        if frame.periodic[k]:
            continue
        span = np.abs(delta[:, k])
        cross = (span > 0.5 * extent[k]) & (span > 2.0 * float(diam.max()))
        if np.any(cross):
            r = int(np.flatnonzero(cross)[0])
            i, j = pairs[r]
            perp = np.delete(delta[cross], k, axis=1)
            along = np.sqrt(np.maximum(sig[cross] ** 2 - np.einsum("ij,ij->i", perp, perp), 0.0))
            est = float(np.median(span[cross] + along)) * unit
            ax = "xy"[k]
            raise FormatError(
                f"{frame.path}: {int(cross.sum())} contact pair(s) span more than half the "
                f"packing along {ax}, which the file does not make periodic (e.g. "
                f"{frame.describe(i)} and {frame.describe(j)}, {span[r] * unit:.6g} apart "
                f"along {ax}): the packing is periodic; pass its box (--box Lx,Ly, or "
                f"box=; these contacts suggest L{ax} ~ {est:.6g} in the file's units)"
            )
    dist = np.sqrt(np.einsum("ij,ij->i", delta, delta))
    gap = dist - sig
    far = gap > MAX_CONTACT_GAP * sig
    if np.any(far):
        r = int(np.argmax(gap))
        i, j = pairs[r]
        raise FormatError(
            f"{frame.path}: contact between {frame.describe(i)} and {frame.describe(j)} has "
            f"a gap of {gap[r]:.4g} d (> {MAX_CONTACT_GAP} d); {int(far.sum())} such pair(s): "
            "contacts of another frame, or a wrong box?"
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
            f"{frame.path}: particles {int(frame.ids[i])} and {int(frame.ids[j])} (file ids"
            f"{_lines_of(frame, i, j)}) overlap by {over[w]:.4g} of their diameter "
            f"(> overlap_tol {overlap_tol}); "
            f"{int(bad.sum())} overlapping pair(s) in all"
        )


def _lines_of(frame: ExternalFrame, i: int, j: int) -> str:
    if frame.lines is None:
        return ""
    return f", lines {int(frame.lines[i])} and {int(frame.lines[j])}"


def read_packing(
    path: str | os.PathLike[str],
    *,
    format: str | None = None,
    frame: int = -1,
    contacts_path: str | os.PathLike[str] | None = None,
    contact_columns: Sequence[int | str] | None = None,
    force_column: int | str | None = None,
    box: Sequence[float] | None = None,
    rescale: bool = True,
    **kw: Any,
) -> Packing:
    """`read_frame` + optional contact list + `to_packing` (keywords passed on).

    The contact file's normal forces are read (`read_contact_list`) when `force_column`
    is given (required then) or a header names a force column, and passed on as
    ``contact_forces``."""
    fr = read_frame(path, format=format, frame=frame, rescale=rescale, box=box)
    pairs = forces = None
    if contacts_path is not None:
        pairs, forces = read_contact_list(
            contacts_path,
            ids=fr.ids,
            columns=contact_columns,
            force_column=force_column,
            forces=True if force_column is not None else None,
        )
    elif force_column is not None:
        raise ValueError("read_packing: force_column needs contacts_path")
    pk, _ = to_packing(fr, contact_pairs=pairs, contact_forces=forces, **kw)
    return pk
