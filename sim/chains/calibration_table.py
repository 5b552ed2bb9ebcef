"""The calibration table: the measured steady-state bulk volume fraction Phi(A) against
the shaking amplitude A, and its inversion (the amplitude for a target Phi).

The table is data: it is measured by `sim.chains.calibrate.calibrate` (which runs
chains, and so sits above `sim.chains.chain`) and read here by the chain specification
(`sim.chains.spec.ChainSpec.at_phi`) without running anything. `amplitude_for_phi`
inverts the measured curve by piecewise-linear interpolation; the interpolation error
is second order in the amplitude spacing and is not included in the error bars.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..engine.restructure import RestructureParams
from .checks import check_target_phi

CALIBRATION_FORMAT = "bridgestat.calibration"


@dataclasses.dataclass(frozen=True)
class CalibrationTable:
    """Steady-state Phi(A) (and Z(A)) with block standard errors.

    Per amplitude: ``phi``, ``phi_se``, ``Z``, ``Z_se``, ``tau_phi`` (integrated
    autocorrelation time over the steady cycles), ``warmup`` (detected warm-up in
    cycles, -1 if no steady state was detected: then the second half of the chain is
    used and ``steady`` is False), ``unstable`` (mean unstable spheres per cycle).
    ``params`` are the `RestructureParams` (as a dict) other than the amplitude."""

    n: int
    lx: float
    ly: float
    seed: int
    cycles: int
    params: dict[str, Any]
    amplitude: tuple[float, ...]
    phi: tuple[float, ...]
    phi_se: tuple[float, ...]
    Z: tuple[float, ...]
    Z_se: tuple[float, ...]
    tau_phi: tuple[float, ...]
    warmup: tuple[int, ...]
    steady: tuple[bool, ...]
    unstable: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d = {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}
        d["format"] = CALIBRATION_FORMAT
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CalibrationTable:
        if d.get("format") != CALIBRATION_FORMAT:
            raise ValueError(f"not a bridgestat calibration table (format {d.get('format')!r})")
        names = [f.name for f in dataclasses.fields(cls)]
        missing = [k for k in names if k not in d]
        if missing:
            raise ValueError(f"calibration table lacks {', '.join(missing)}")
        kw = {k: tuple(d[k]) if isinstance(d[k], list) else d[k] for k in names}
        return cls(**kw)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the table as JSON; refuses to overwrite an existing file."""
        path = Path(path)
        with open(path, "x") as fh:
            json.dump(self.to_dict(), fh, indent=1)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> CalibrationTable:
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"calibration file {path}: no such file")
        try:
            with open(path) as fh:
                d = json.load(fh)
        except json.JSONDecodeError as exc:
            raise ValueError(f"calibration file {path}: not JSON ({exc})") from None
        try:
            return cls.from_dict(d)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"calibration file {path}: {exc}") from None

    @classmethod
    def coerce(cls, obj: Any) -> CalibrationTable:
        """A table from a table, its dict, or the path of its JSON file."""
        if isinstance(obj, cls):
            return obj
        if isinstance(obj, Mapping):
            return cls.from_dict(obj)
        if isinstance(obj, (str, os.PathLike)):
            return cls.load(obj)
        raise ValueError(f"calibration must be a CalibrationTable, dict or path, got {obj!r}")

    def to_csv(self) -> str:
        cols = ["amplitude", "phi", "phi_se", "Z", "Z_se", "tau_phi", "warmup", "steady"]
        rows = [",".join(cols + ["unstable"])]
        for i in range(len(self.amplitude)):
            vals = [getattr(self, c)[i] for c in cols] + [self.unstable[i]]
            rows.append(",".join(str(v) for v in vals))
        return "\n".join(rows) + "\n"

    def reachable(self) -> tuple[float, float]:
        """The measured (steady) Phi range ``(min, max)``."""
        ph = [p for p, s in zip(self.phi, self.steady, strict=True) if s]
        if not ph:
            raise ValueError("calibration table has no amplitude with a detected steady state")
        return min(ph), max(ph)


def _phi_knobs(params: Mapping[str, Any]) -> str:
    mc = [k for k in params if "temperature" in k.lower() or "sweeps" in k.lower()]
    return ", ".join(mc) if mc else "the Monte Carlo compression parameters"


def amplitude_for_phi(target: float, table: CalibrationTable) -> float:
    """Shaking amplitude A giving the steady-state bulk volume fraction `target`, by
    piecewise-linear interpolation of the measured Phi(A) (steady amplitudes only).

    Refuses (`ValueError`) a target outside the measured range, saying the reachable
    range and which parameters move Phi, and a curve that is not monotone in A (noise
    larger than the spacing of the amplitudes: measure longer)."""
    target = check_target_phi(target)
    table = CalibrationTable.coerce(table)
    rows = sorted(
        (a, p) for a, p, s in zip(table.amplitude, table.phi, table.steady, strict=True) if s
    )
    if len(rows) < 2:
        raise ValueError(
            "calibration table: need at least two amplitudes with a detected steady state"
        )
    a = np.array([r[0] for r in rows])
    p = np.array([r[1] for r in rows])
    lo, hi = float(p.min()), float(p.max())
    if not lo <= target <= hi:
        raise ValueError(
            f"phi (target volume fraction) = {target} is outside the calibrated range "
            f"[{lo:.4f}, {hi:.4f}] (amplitudes {a.min():g} to {a.max():g}, n = {table.n}). "
            "Phi falls as the shaking amplitude A rises. Higher Phi: a smaller A than "
            "calibrated, or deeper Monte Carlo compression ("
            f"{_phi_knobs(table.params)}: lower temperature, more sweeps); lower Phi: a "
            "larger A. Calibrate a wider amplitude range, or with other parameters (--param)"
        )
    dp = np.diff(p)
    if not (np.all(dp < 0) or np.all(dp > 0)):
        raise ValueError(
            "calibration table: Phi(A) is not monotone in A "
            f"(A = {a.tolist()}, Phi = {np.round(p, 4).tolist()}): the noise exceeds the "
            "change between amplitudes; calibrate with more cycles or wider spacing"
        )
    order = np.argsort(p)
    return float(np.interp(target, p[order], a[order]))


def matching_calibration(
    calibration: Any,
    *,
    n: int,
    lx: float,
    ly: float,
    params: RestructureParams,
) -> CalibrationTable:
    """The calibration table `calibration` (a table, its dict or its JSON file), checked
    to be measured for the same ``n``, cell and restructuring parameters (amplitude
    aside); `ValueError` naming the first mismatch otherwise."""
    table = CalibrationTable.coerce(calibration)
    where = "table" if isinstance(calibration, (CalibrationTable, Mapping)) else calibration
    want = json.loads(json.dumps(params.to_dict()))
    want.pop("amplitude", None)
    checks = [("n", n, table.n), ("lx", float(lx), table.lx), ("ly", float(ly), table.ly)]
    # a field added to RestructureParams after the table was measured has its default
    defaults = json.loads(json.dumps(RestructureParams(amplitude=params.amplitude).to_dict()))
    checks += [(f"params.{k}", v, table.params.get(k, defaults.get(k))) for k, v in want.items()]
    for name, mine, theirs in checks:
        if mine != theirs:
            raise ValueError(
                f"calibration {where} was measured with {name} = {theirs!r}, this run "
                f"has {name} = {mine!r}; pass another calibration (--calibration FILE)"
            )
    return table
