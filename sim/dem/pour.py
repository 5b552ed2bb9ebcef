"""One pour end to end: generate, run LAMMPS, read the result back, summarise.

`pour(config, out)` writes into the folder `out` (created; it must not already hold a
pour's files):

- ``particles.dump``: the final frame, ``id type x y z radius fx fy fz`` (type 2 =
  base; f the total force on each sphere);
- ``contacts.dump``: every touching pair, ``id1 id2 fn`` (normal force, m g);
- ``pour.json``: the configuration, the LAMMPS engine and version, the number of steps,
  the simulated and wall time, the final kinetic energy per mobile sphere, the spheres
  still moving (``n_moving``, above ``ke_tol``), whether the rest criterion was met
  (``at_rest``, `sim.dem.config`), and the packing measured on the files as the
  analysis reads them (`sim.io`): bulk Phi (`sim.volume_fraction`) and Z, the mean
  number of contacts of the bulk mobile spheres (`sim.bulk_mask`) in ``contacts.dump``
  plus one for each such sphere pressed on the floor (z - 1/2 < 0);
- ``initial.data``, ``in.pour`` and ``log.lammps``: the generated input and the log.

Spheres lost through the top of the box are a LAMMPS error (``thermo_modify lost
error``); a pour that is not at rest after ``max_time`` is kept and flagged.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import time
from typing import Any

import numpy as np

from ..io import read_contact_forces, read_frame
from ..observables import bulk_mask, volume_fraction
from ..packing import Packing
from .config import PourConfig
from .deck import BASE_TYPE, deck_text, write_data
from .geometry import cloud, rough_base
from .runner import LammpsEngine, find_lammps

__all__ = ["OUTPUT_FILES", "PourResult", "pour", "read_pour"]

OUTPUT_FILES = ("particles.dump", "contacts.dump", "pour.json")
_INPUTS = ("initial.data", "in.pour", "log.lammps")


@dataclasses.dataclass(frozen=True)
class PourResult:
    """What `pour` measured (also in ``pour.json``)."""

    out: str
    phi: float
    z: float
    kinetic_energy: float
    n_moving: int
    at_rest: bool
    steps: int
    simulated_time: float
    wall_time: float
    n_mobile: int
    n_base: int
    n_contacts: int
    n_bulk: int
    lammps_engine: str
    lammps_version: str

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _log_value(log: str, key: str) -> str:
    m = re.findall(rf"^BRIDGESTAT {key} (\S+)", log, flags=re.M)
    if not m:
        raise RuntimeError(f"log.lammps: no 'BRIDGESTAT {key}' line (the deck did not finish)")
    return m[-1]


def read_pour(out: str | os.PathLike[str]) -> tuple[Packing, np.ndarray, np.ndarray]:
    """The packing of a pour folder, base by type, with its contact pairs (indices) and
    their normal forces (from ``contacts.dump``, through the `sim.io` readers)."""
    out = os.fspath(out)
    frame = read_frame(os.path.join(out, "particles.dump"))
    if frame.types is None:
        raise ValueError(f"{out}/particles.dump: no type column (base spheres are type 2)")
    packing = Packing(
        points=frame.points,
        box=frame.box,
        supports=np.full((frame.n, 3), -1, dtype=np.int64),
        is_base=frame.types == BASE_TYPE,
        stable=np.ones(frame.n, bool),
        diameters=frame.diameters,
    )
    pairs, forces = read_contact_forces(os.path.join(out, "contacts.dump"), ids=frame.ids)
    return packing, pairs, forces


def _coordination(packing: Packing, pairs: np.ndarray) -> tuple[float, int]:
    mask = bulk_mask(packing)
    count = np.bincount(pairs.ravel(), minlength=packing.n).astype(float)
    count += (packing.points[:, 2] - 0.5 * packing.diameters < 0.0) & ~packing.is_base
    nb = int(mask.sum())
    if nb == 0:
        raise ValueError("pour: no mobile sphere in the bulk slab (too few spheres for Z)")
    return float(count[mask].mean()), nb


def pour(
    config: PourConfig,
    out: str | os.PathLike[str],
    *,
    engine: LammpsEngine | None = None,
    timeout: float | None = None,
) -> PourResult:
    """Run one pour (module docstring) into the new folder `out`."""
    if not isinstance(config, PourConfig):
        raise TypeError(f"pour: config must be a PourConfig, got {type(config)}")
    out = os.fspath(out)
    clash = [f for f in OUTPUT_FILES + _INPUTS if os.path.exists(os.path.join(out, f))]
    if clash:
        raise FileExistsError(f"pour: {out} already holds {', '.join(clash)}; choose a new folder")
    engine = engine or find_lammps()
    os.makedirs(out, exist_ok=True)
    base = rough_base(config)
    mobile = cloud(config)
    n_mobile = len(mobile)
    write_data(os.path.join(out, "initial.data"), config, base, mobile)
    with open(os.path.join(out, "in.pour"), "w") as fh:
        fh.write(deck_text(config, n_mobile=len(mobile)))
    t0 = time.perf_counter()
    log = engine.run("in.pour", cwd=out, timeout=timeout)
    wall = time.perf_counter() - t0
    steps = int(_log_value(log, "steps"))
    ke = float(_log_value(log, "ke"))
    max_steps = int(_log_value(log, "max_steps"))
    moving = int(float(_log_value(log, "moving")))
    packing, pairs, _ = read_pour(out)
    z, n_bulk = _coordination(packing, pairs)
    res = PourResult(
        out=out,
        phi=volume_fraction(packing),
        z=z,
        kinetic_energy=ke,
        n_moving=moving,
        at_rest=bool(moving <= config.max_moving(n_mobile) and steps < max_steps),
        steps=steps,
        simulated_time=steps * config.contact.dt,
        wall_time=wall,
        n_mobile=int((~packing.is_base).sum()),
        n_base=int(packing.is_base.sum()),
        n_contacts=int(pairs.shape[0]),
        n_bulk=n_bulk,
        lammps_engine=engine.kind,
        lammps_version=engine.version,
    )
    summary = {"config": config.to_dict(), **res.to_dict()}
    with open(os.path.join(out, "pour.json"), "w") as fh:
        json.dump(summary, fh, indent=2, sort_keys=True)
    return res
