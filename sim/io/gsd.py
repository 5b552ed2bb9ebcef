"""GSD files (HOOMD schema; OVITO, freud, HOOMD): reader and writer."""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..packing import Packing
from .frame import ExternalFrame, FormatError, _check_properties, _finish, _refuse_existing

__all__ = ["read_gsd", "write_gsd"]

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
            index = frame % nf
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
        _check_copies(path, index, f, pts, box, diam, is_base)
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


def _check_copies(
    path: str,
    index: int,
    f: Any,
    pts: np.ndarray,
    box: np.ndarray,
    diam: np.ndarray,
    is_base: np.ndarray,
) -> None:
    """Our files hold two copies of the configuration: the standard float32 fields that
    OVITO and HOOMD read and edit, and the float64 copy that `read_gsd` returns. Refuse
    the frame when they disagree beyond float32 rounding (one unit in the last place of
    the float32 value), e.g. a standard position edited or set to NaN, naming the frame
    and the particle (GSD particle index)."""
    n = int(f.particles.N)
    where = f"{path}: frame {index}"
    if pts.shape != (n, 3) or diam.shape != (n,) or is_base.shape != (n,):
        raise FormatError(
            f"{where}: the float64 copy holds {pts.shape[0]} particles, the standard fields {n}"
        )
    box_h = np.array(f.configuration.box, dtype=np.float64)
    b32 = box[:2].astype(np.float32).astype(np.float64)
    if not np.all(np.abs(box_h[:2] - b32) <= np.spacing(b32.astype(np.float32))):
        raise FormatError(
            f"{where}: configuration/box {box_h[:2].tolist()} disagrees with the stored box "
            f"{box[:2].tolist()}"
        )
    expected = np.array(pts, dtype=np.float64)  # as write_gsd computes it
    expected[:, 0] = np.mod(expected[:, 0], box[0])
    expected[:, 1] = np.mod(expected[:, 1], box[1])
    expected -= np.array([0.5 * box[0], 0.5 * box[1], 0.0])
    got = np.array(f.particles.position, dtype=np.float64).reshape(n, 3)
    dev = got - expected
    dev[:, :2] -= box[:2] * np.round(dev[:, :2] / box[:2])  # the same point, another image
    ulp = np.spacing(np.abs(expected).astype(np.float32)).astype(np.float64)
    bad = ~np.all(np.abs(dev) <= ulp, axis=1)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise FormatError(
            f"{where}: particles/position of particle {i} (GSD index) is {got[i].tolist()}, "
            f"the float64 copy gives {expected[i].tolist()} ({int(bad.sum())} particle(s) "
            "disagree): the standard field was edited or damaged"
        )
    d32 = np.array(f.particles.diameter, dtype=np.float64).reshape(n)
    bad = ~(np.abs(d32 - diam) <= np.spacing(diam.astype(np.float32)))
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise FormatError(
            f"{where}: particles/diameter of particle {i} (GSD index) is {d32[i]}, the "
            f"float64 copy gives {diam[i]}"
        )
    typeid = np.array(f.particles.typeid, dtype=np.int64).reshape(n)
    bad = typeid != is_base.astype(np.int64)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise FormatError(
            f"{where}: particles/typeid of particle {i} (GSD index) is {typeid[i]}, but the "
            f"stored base flag says {'base' if is_base[i] else 'mobile'}"
        )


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
