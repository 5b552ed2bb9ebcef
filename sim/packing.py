"""The packing: sphere centres, the periodic box, the rough base and the supporting triplets.

A packing is "system-like" in the freud/GSD sense: ``.box`` is ``[Lx, Ly, Lz, 0, 0, 0]``
(periodic in x and y, open in z) and ``.points`` is an ``(N, 3)`` float64 array, so freud,
GSD and OVITO read it without glue. On top of that it carries what the bridge analysis
needs (ALGORITHMS.md sections 1-2):

- ``is_base``: the fixed spheres of the rough (disordered) base;
- ``stable``: whether each sphere came to rest (base spheres count as stable);
- ``supports``: each sphere's supporting triplet, three sphere ids, with the sentinels
  ``NO_SUPPORT`` (-1) where a slot is empty (unstable spheres, base spheres) and
  ``FLOOR`` (-2) for the flat floor under the base layer.

Units: diameter d = 1 by default, gravity along -z.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

NO_SUPPORT = -1
FLOOR = -2

_FORMAT_NAME = "bridgestat.Packing"
_FORMAT_VERSION = 1


def _as_float_array(name: str, value: Any, shape_hint: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"Packing: {name} must be numeric ({shape_hint}): {exc}") from None
    return arr


@dataclasses.dataclass(frozen=True, eq=False)
class Packing:
    """A static packing of spheres with its supporting triplets.

    **Arguments:**

    - `points`: ``(N, 3)`` sphere centres (float64).
    - `box`: ``[Lx, Ly, Lz, 0, 0, 0]``; periodic in x and y over ``[0, Lx) x [0, Ly)``
      (points are not required to be wrapped), open in z (``Lz`` is informative only).
    - `supports`: ``(N, 3)`` int supporting triplet; ids in ``[0, N)``, or ``NO_SUPPORT``
      (-1), or ``FLOOR`` (-2).
    - `is_base`: ``(N,)`` bool, fixed spheres of the rough base.
    - `stable`: ``(N,)`` bool, spheres that came to rest.
    - `diameters`: ``(N,)`` positive diameters; ``None`` means all 1.

    All arrays are copied and made read-only; the object is immutable. Use
    `dataclasses.replace` (or `Packing.replace`) to derive a modified packing.
    """

    points: np.ndarray
    box: np.ndarray
    supports: np.ndarray
    is_base: np.ndarray
    stable: np.ndarray
    diameters: np.ndarray | None = None

    def __post_init__(self) -> None:
        pts = _as_float_array("points", self.points, "(N, 3)")
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"Packing: points must have shape (N, 3), got {pts.shape}")
        n = pts.shape[0]
        if not np.all(np.isfinite(pts)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(pts), axis=1))[0])
            raise ValueError(f"Packing: points contain NaN or inf (first at sphere {bad})")

        box = _as_float_array("box", self.box, "[Lx, Ly, Lz, 0, 0, 0]").ravel()
        if box.shape == (3,):
            box = np.concatenate([box, np.zeros(3)])
        if box.shape != (6,):
            raise ValueError(f"Packing: box must be [Lx, Ly, Lz, 0, 0, 0], got shape {box.shape}")
        if not np.all(np.isfinite(box)) or box[0] <= 0 or box[1] <= 0 or box[2] < 0:
            raise ValueError(f"Packing: box lengths must be finite with Lx, Ly > 0, got {box[:3]}")
        if np.any(box[3:] != 0):
            raise ValueError(f"Packing: tilted boxes are not supported (tilt factors {box[3:]})")

        try:
            sup = np.array(self.supports, copy=True)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"Packing: supports must be an (N, 3) integer array: {exc}") from None
        if sup.size == 0 and n == 0:
            sup = sup.reshape(0, 3)
        if sup.ndim != 2 or sup.shape != (n, 3):
            raise ValueError(f"Packing: supports must have shape ({n}, 3), got {sup.shape}")
        if sup.dtype.kind == "f":
            if not np.all(sup == np.round(sup)):
                raise ValueError("Packing: supports must hold integer sphere ids")
        elif sup.dtype.kind not in "iu":
            raise ValueError(f"Packing: supports must be integers, got dtype {sup.dtype}")
        sup = sup.astype(np.int64)
        bad = (sup < FLOOR) | (sup >= n)
        if np.any(bad):
            i, k = np.argwhere(bad)[0]
            raise ValueError(
                f"Packing: supports[{i}, {k}] = {sup[i, k]} is not a sphere id in [0, {n}) "
                f"nor NO_SUPPORT ({NO_SUPPORT}) / FLOOR ({FLOOR})"
            )
        self_ref = sup == np.arange(n)[:, None]
        if np.any(self_ref):
            i = int(np.argwhere(self_ref)[0][0])
            raise ValueError(f"Packing: sphere {i} lists itself in its supporting triplet")

        def _mask(name: str, value: Any) -> np.ndarray:
            arr = np.array(value, copy=True)
            if arr.shape != (n,):
                raise ValueError(f"Packing: {name} must have shape ({n},), got {arr.shape}")
            if arr.dtype != np.bool_:
                if arr.dtype.kind not in "iub" or not np.all((arr == 0) | (arr == 1)):
                    raise ValueError(f"Packing: {name} must be boolean")
                arr = arr.astype(bool)
            return arr

        is_base = _mask("is_base", self.is_base)
        stable = _mask("stable", self.stable)

        if self.diameters is None:
            diam = np.ones(n)
        else:
            diam = _as_float_array("diameters", self.diameters, "(N,)").ravel()
            if diam.shape != (n,):
                raise ValueError(f"Packing: diameters must have shape ({n},), got {diam.shape}")
            if not np.all(np.isfinite(diam)) or np.any(diam <= 0):
                raise ValueError("Packing: diameters must be finite and positive")

        for name, arr in (
            ("points", pts),
            ("box", box),
            ("supports", sup),
            ("is_base", is_base),
            ("stable", stable),
            ("diameters", diam),
        ):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    # ------------------------------------------------------------------ basic views
    @property
    def n(self) -> int:
        """Total number of spheres (base included)."""
        return int(self.points.shape[0])

    @property
    def n_base(self) -> int:
        return int(self.is_base.sum())

    @property
    def mobile(self) -> np.ndarray:
        """Mask of the spheres that are not part of the fixed base."""
        return ~self.is_base

    @property
    def n_unstable(self) -> int:
        """Mobile spheres that did not stabilise (reported, never hidden)."""
        return int((~self.stable & ~self.is_base).sum())

    @property
    def lx(self) -> float:
        return float(self.box[0])

    @property
    def ly(self) -> float:
        return float(self.box[1])

    def replace(self, **changes: Any) -> Packing:
        """A new packing with some fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)

    def wrapped_points(self) -> np.ndarray:
        """Centres wrapped into ``[0, Lx) x [0, Ly)`` (z untouched)."""
        p = np.array(self.points)
        p[:, 0] = np.mod(p[:, 0], self.box[0])
        p[:, 1] = np.mod(p[:, 1], self.box[1])
        return p

    def minimum_image(self, d: np.ndarray) -> np.ndarray:
        """Apply the periodic minimum-image convention in x and y to displacement(s) ``d``."""
        d = np.array(d, dtype=np.float64, copy=True)
        for k in (0, 1):
            d[..., k] -= self.box[k] * np.round(d[..., k] / self.box[k])
        return d

    def __len__(self) -> int:
        return self.n

    def __repr__(self) -> str:
        return (
            f"Packing(n={self.n}, n_base={self.n_base}, n_unstable={self.n_unstable}, "
            f"box={self.box[:3].tolist()})"
        )

    def equals(self, other: Packing) -> bool:
        """Bit-for-bit equality of every array."""
        return all(
            np.array_equal(getattr(self, f.name), getattr(other, f.name))
            for f in dataclasses.fields(self)
        )

    # ------------------------------------------------------------------ persistence
    def to_arrays(self) -> dict[str, np.ndarray]:
        return {f.name: np.asarray(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, Any]) -> Packing:
        missing = [k for k in ("points", "box", "supports", "is_base", "stable") if k not in arrays]
        if missing:
            raise ValueError(f"Packing: stored data lacks {', '.join(missing)}")
        return cls(
            points=arrays["points"],
            box=arrays["box"],
            supports=arrays["supports"],
            is_base=arrays["is_base"],
            stable=arrays["stable"],
            diameters=arrays.get("diameters"),
        )

    def write_hdf5_group(self, group: Any) -> None:
        """Write every array into an (empty) h5py group; lossless."""
        for name, arr in self.to_arrays().items():
            group.create_dataset(name, data=arr)
        group.attrs["format"] = _FORMAT_NAME
        group.attrs["format_version"] = _FORMAT_VERSION

    @classmethod
    def read_hdf5_group(cls, group: Any) -> Packing:
        return cls.from_arrays({k: group[k][()] for k in group.keys()})

    def save(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> None:
        """Save losslessly to ``.npz`` or ``.h5``/``.hdf5``. Refuses to overwrite by default."""
        path = os.fspath(path)
        if os.path.exists(path) and not overwrite:
            raise FileExistsError(f"{path} exists; pass overwrite=True to replace it")
        ext = os.path.splitext(path)[1].lower()
        if ext == ".npz":
            meta = json.dumps({"format": _FORMAT_NAME, "format_version": _FORMAT_VERSION})
            with open(path, "wb") as fh:
                np.savez(fh, __meta__=np.array(meta), **self.to_arrays())
        elif ext in (".h5", ".hdf5"):
            import h5py

            with h5py.File(path, "w") as fh:
                self.write_hdf5_group(fh.create_group("packing"))
        else:
            raise ValueError(f"Packing.save: unknown extension {ext!r} (use .npz or .h5)")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Packing:
        """Load a packing written by `Packing.save`."""
        path = os.fspath(path)
        if not os.path.exists(path):
            raise FileNotFoundError(f"{path}: no such file")
        ext = os.path.splitext(path)[1].lower()
        try:
            if ext == ".npz":
                with np.load(path, allow_pickle=False) as data:
                    if "__meta__" not in data.files:
                        raise ValueError(f"{path}: not a bridgestat packing (no __meta__)")
                    return cls.from_arrays({k: data[k] for k in data.files if k != "__meta__"})
            if ext in (".h5", ".hdf5"):
                import h5py

                with h5py.File(path, "r") as fh:
                    if "packing" not in fh:
                        raise ValueError(f"{path}: no 'packing' group (not a saved Packing)")
                    return cls.read_hdf5_group(fh["packing"])
        except (OSError, KeyError) as exc:
            raise ValueError(f"{path}: cannot read packing ({exc})") from None
        raise ValueError(f"Packing.load: unknown extension {ext!r} (use .npz or .h5)")
