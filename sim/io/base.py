"""Which spheres of a packing from another code form the fixed base.

The paper's packings stand on a rough base of fixed spheres; a file from a DEM code
marks them in one of several ways, or not at all. `choose_base` picks them and says
which rule did (`BaseChoice.rule`), so that a summary shows it:

- ``"option"``: the caller said so (a mask, or ``base_types``);
- ``"flag column"``: a per-particle flag stored in the file: our own GSD / extended XYZ,
  a GSD type named ``base``, a CSV column of `BASE_FLAG_NAMES` (Yade's ``fixed``), a
  LAMMPS dump column of those names (optionally prefixed ``i_``/``d_``/``v_``), or the
  column named by ``base_column``;
- ``"types"``: with ``base="auto"`` and no flag, a particle type that sits entirely at
  the bottom: every centre of that type lies at most `TYPE_BASE_TOL` mean diameters
  above the lowest centre of every other type (a base type among mobile spheres that
  fell into its gaps), while the other types reach higher; only when exactly one type
  qualifies;
- ``"floor"``: the spheres whose lowest point lies within ``base_tol`` (default 0.1 d)
  of the lowest point of all spheres (``base="floor"``, or ``"auto"`` with neither a
  flag nor a base type);
- ``"none"``: every sphere mobile.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from .frame import ExternalFrame, FormatError
from .table import BASE_FLAG_NAMES

__all__ = ["BASE_RULES", "TYPE_BASE_TOL", "BaseChoice", "choose_base"]

BASE_RULES = ("option", "flag column", "types", "floor", "none")
TYPE_BASE_TOL = 1.0
"""Height (mean diameters) by which a base type's centres may exceed the lowest centre
of the other types: a mobile sphere resting in a gap of a flat base sits up to about a
radius lower than the base centres."""
_FLAG_PREFIXES = ("", "i_", "d_", "v_")


@dataclasses.dataclass(frozen=True)
class BaseChoice:
    """The base spheres of a frame and the rule that chose them (module docstring)."""

    mask: np.ndarray
    rule: str
    detail: str

    @property
    def n_base(self) -> int:
        return int(self.mask.sum())

    def to_dict(self) -> dict[str, Any]:
        return {"base_rule": self.rule, "base_detail": self.detail, "n_base": self.n_base}


def _flag(frame: ExternalFrame, name: str, values: np.ndarray) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    bad = (v != 0) & (v != 1)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise FormatError(
            f"{frame.path}: base flag column {name!r} must be 0 or 1; {frame.describe(i)} "
            f"has {float(v[i])!r}"
        )
    return v == 1


def _flag_property(frame: ExternalFrame, base_column: str | None) -> tuple[str, np.ndarray] | None:
    props = {k.lower(): k for k in frame.properties}
    if base_column is not None:
        key = props.get(base_column.strip().lower())
        if key is None:
            raise FormatError(
                f"{frame.path}: no base column {base_column!r} (per-particle columns: "
                f"{', '.join(frame.properties) or 'none'})"
            )
        return key, _flag(frame, key, frame.properties[key])
    for nm in BASE_FLAG_NAMES:
        for pre in _FLAG_PREFIXES:
            key = props.get(pre + nm)
            if key is not None and np.ndim(frame.properties[key]) == 1:
                return key, _flag(frame, key, frame.properties[key])
    return None


def _type_values(frame: ExternalFrame, base_types: Sequence[Any]) -> np.ndarray:
    """`base_types` as values of ``frame.types`` (integers, or GSD type names)."""
    assert frame.types is not None
    names = list(frame.info.get("types") or [])
    out = []
    for t in base_types:
        if frame.types.dtype.kind in "iu":
            if isinstance(t, str) and not t.strip().lstrip("-").isdigit():
                if t.strip() not in names:
                    raise ValueError(
                        f"{frame.path}: base type {t!r} is not a type name of the file "
                        f"(names: {', '.join(names) or 'none'}; or give type numbers)"
                    )
                out.append(names.index(t.strip()))
            else:
                out.append(int(t))
        else:
            out.append(str(t).strip())
    return np.asarray(out, dtype=frame.types.dtype)


def _bottom_type(frame: ExternalFrame) -> tuple[Any, str] | None:
    """The one particle type sitting entirely at the bottom (module docstring), or None;
    with the reason when none qualifies although several types exist."""
    types = frame.types
    assert types is not None
    kinds = np.unique(types)
    if kinds.size < 2:
        return None
    z = frame.points[:, 2]
    tol = TYPE_BASE_TOL * float(frame.diameters.mean())
    found = []
    for t in kinds:
        own = types == t
        if z[own].max() <= z[~own].min() + tol and z[~own].max() > z[own].max():
            found.append(t)
    if len(found) == 1:
        return found[0], ""
    if len(found) > 1:
        return None, f"types {[v.item() for v in found]} all sit at the bottom (ambiguous)"
    return None


def choose_base(
    frame: ExternalFrame,
    *,
    base: str | np.ndarray = "auto",
    base_tol: float = 0.1,
    base_types: Sequence[Any] | None = None,
    base_column: str | None = None,
) -> BaseChoice:
    """The base spheres of `frame` (module docstring for the rules, in order).

    **Arguments:**

    - `base`: ``"auto"`` (flag, else a bottom type, else the floor), ``"floor"``,
      ``"none"``, or a boolean mask of shape ``(n,)``.
    - `base_tol`: floor tolerance (diameters, finite, >= 0).
    - `base_types`: particle types forming the base (each must occur in the file).
    - `base_column`: a per-particle flag column (0/1) naming the base spheres.

    Raises `ValueError` for a bad option (a negative `base_tol`, a type absent from the
    file) and `FormatError` for a flag column that is not 0/1.
    """
    n = frame.n
    base_tol = float(base_tol)
    if not np.isfinite(base_tol) or base_tol < 0:
        raise ValueError(f"base_tol must be a finite length >= 0 (diameters), got {base_tol}")
    if isinstance(base, np.ndarray):
        mask = np.asarray(base, dtype=bool)
        if mask.shape != (n,):
            raise ValueError(f"to_packing: base mask must have shape ({n},), got {mask.shape}")
        return BaseChoice(mask.copy(), "option", "mask given")
    if base not in ("auto", "floor", "none"):
        raise ValueError(
            f"to_packing: base must be 'auto', 'floor', 'none' or a mask, got {base!r}"
        )
    if base_types is not None and base_column is not None:
        raise ValueError("base_types and base_column are exclusive: give one")
    if base_types is not None:
        if frame.types is None:
            raise ValueError(f"{frame.path}: base_types given but the file has no types")
        want = _type_values(frame, base_types)
        present = np.unique(frame.types)
        absent = [v.item() for v in want if v not in present]
        if absent:
            raise ValueError(
                f"{frame.path}: base type(s) {absent} absent from the file (types present: "
                f"{', '.join(str(v.item()) for v in present)})"
            )
        mask = np.isin(frame.types, want)
        if mask.all():
            raise ValueError(
                f"{frame.path}: base types {[v.item() for v in want]} are every sphere; "
                "nothing would be mobile"
            )
        return BaseChoice(mask, "option", f"types {[v.item() for v in want]}")
    if base_column is not None:
        if frame.is_base is not None and frame.info.get("base_column") == base_column.lower():
            return BaseChoice(frame.is_base.copy(), "flag column", f"column {base_column!r}")
        key, mask = _flag_property(frame, base_column)  # type: ignore[misc]
        return BaseChoice(mask, "flag column", f"column {key!r}")
    if base == "none":
        return BaseChoice(np.zeros(n, dtype=bool), "none", "every sphere mobile")
    note = ""
    if base == "auto":
        if frame.is_base is not None:
            col = frame.info.get("base_column")
            what = f"column {col!r}" if col else f"stored in the {frame.info.get('format')} file"
            return BaseChoice(frame.is_base.copy(), "flag column", what)
        prop = _flag_property(frame, None)
        if prop is not None:
            return BaseChoice(prop[1], "flag column", f"column {prop[0]!r}")
        if frame.types is not None:
            bottom = _bottom_type(frame)
            if bottom is not None and bottom[0] is not None:
                t = bottom[0]
                return BaseChoice(
                    frame.types == t,
                    "types",
                    f"type {t.item()} lies entirely at the bottom (within {TYPE_BASE_TOL} d "
                    "of the lowest other sphere)",
                )
            if bottom is not None:
                note = f"; {bottom[1]}"
    lowest = frame.points[:, 2] - 0.5 * frame.diameters
    mask = lowest <= float(lowest.min()) + base_tol
    return BaseChoice(mask, "floor", f"lowest point within {base_tol} d of the floor{note}")
