"""From a frame read from another code's file to a `sim.Packing`: the base, the floor,
the supporting triplets (recorded or inferred from contacts) and the overlap check.

Choices (named parameters, documented defaults):

- **Base** (``base``): ``"auto"`` (default) uses a base flag stored in the file (our own
  GSD / extended XYZ; ``is_base`` column of a CSV) and otherwise ``"floor"``: the spheres
  whose lowest point lies within ``base_tol`` (default 0.1 d) of the lowest point of
  all spheres are the fixed base; ``"none"`` makes every sphere mobile; ``base_types``
  selects base spheres by particle type instead.
- **Floor**: a flat floor at the lowest sphere bottom (``floor=True``), so mobile
  spheres reaching it through gaps of the base are held by it (``FLOOR``).
- **Supports**: stored triplets are used when the file has them (and no contact list
  is given), else inferred (``infer=True`` forces inference, `sim.infer_supports`).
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
from .contacts import read_contact_list
from .dispatch import read_frame
from .frame import ExternalFrame, FormatError

__all__ = ["read_packing", "to_packing"]


def to_packing(
    frame: ExternalFrame,
    *,
    contact_pairs: np.ndarray | None = None,
    contact_forces: np.ndarray | None = None,
    contact_tol: float = DEFAULT_CONTACT_TOL,
    base: str | np.ndarray = "auto",
    base_tol: float = 0.1,
    base_types: Sequence[Any] | None = None,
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
