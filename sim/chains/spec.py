"""The chain specification: everything that determines a steady-state chain, as one
frozen object validated once at construction and stored whole in its run file.

A `ChainSpec` holds the system (``n`` mobile spheres in an ``lx`` x ``ly`` cell, the
master `seed`), the restructuring parameters (`sim.RestructureParams`, the only
validator of the shaking amplitude and of every other knob of a cycle), how the steady
state is detected (`SteadyStateRule`), how configurations are sampled from it
(`SamplingPolicy`), how the per-cycle observables are measured (bulk margins, contact
tolerance) and, for a chain run at a target volume fraction, the target and the
calibration table that turned it into an amplitude (`ChainSpec.at_phi`).

The defaults are the dataclass defaults below. Two fields are derived when left
``None`` and stored resolved: the cell (`default_cell` (n)) and the contact tolerance of
the observables (the restructuring's own ``params.contact_tol``).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from typing import Any

from ..engine.restructure import RestructureParams
from ..observables import DEFAULT_MARGIN_BOTTOM, DEFAULT_MARGIN_TOP
from .calibration_table import CalibrationTable, amplitude_for_phi, matching_calibration
from .checks import MAX_CONFIGS, check_float, check_int, check_n, check_seed, check_target_phi

SPEC_FORMAT = "bridgestat.chain_spec"


def default_cell(n: int, *, aspect: float = 1.5, phi: float = 0.58) -> tuple[float, float]:
    """A square cell for `n` mobile spheres: ``lx = ly = L`` with the deposit about
    `aspect` times as high as wide at volume fraction `phi`, i.e.
    ``L = (n pi / 6 / (phi aspect))^(1/3)`` rounded to 0.01. For n = 2200 this gives
    L = 10.98 and a height of ~16 d (the bulk slab then excludes 3 d at the base and the
    surface, `sim.volume_fraction`)."""
    n = check_n(n)
    length = (n * math.pi / 6.0 / (phi * aspect)) ** (1.0 / 3.0)
    length = round(length, 2)
    return length, length


def _set(obj: Any, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


@dataclasses.dataclass(frozen=True)
class SteadyStateRule:
    """How the warm-up ends and the autocorrelation time of Phi is measured.

    **Arguments:**

    - `warmup`: a fixed warm-up length in cycles instead of detecting the steady state
      (``None``: detect it with `sim.detect_steady_state`).
    - `max_warmup`: cycles allowed for the warm-up, and for the tau measurement; past
      them the chain stops with `SteadyStateError` (a resume may raise it).
    - `window`, `z`: the two-window test of `sim.detect_steady_state`.
    - `min_tau_cycles`, `tau_factor`: tau is measured on at least
      ``max(min_tau_cycles, tau_factor * tau)`` steady cycles.
    """

    warmup: int | None = None
    max_warmup: int = 2000
    window: int = 20
    z: float = 2.0
    min_tau_cycles: int = 100
    tau_factor: float = 50.0

    def __post_init__(self) -> None:
        if self.warmup is not None:
            _set(self, "warmup", check_int("warmup (cycles)", self.warmup, 0, 10**7))
        _set(
            self, "window", check_int("window (steady-state window, cycles)", self.window, 3, 10**6)
        )
        _set(
            self,
            "max_warmup",
            check_int("max_warmup (cycles)", self.max_warmup, 2 * self.window, 10**8),
        )
        _set(self, "z", check_float("z (steady-state test)", self.z, 0.0, 100.0, open_lo=True))
        _set(self, "min_tau_cycles", check_int("min_tau_cycles", self.min_tau_cycles, 4, 10**8))
        _set(self, "tau_factor", check_float("tau_factor", self.tau_factor, 0.0, 1e4))


@dataclasses.dataclass(frozen=True)
class SamplingPolicy:
    """Which steady-state cycles are stored.

    **Arguments:**

    - `configs`: configurations to store (a resume may raise it to extend a run).
    - `every`: store every `every` cycles instead of ``ceil(spacing_factor * tau)``.
    - `spacing_factor`: the spacing in units of the measured tau of Phi (2: correlations
      ``<~ exp(-4)`` between stored configurations).
    - `adaptive_spacing`: at every stored configuration tau is re-estimated on all
      steady cycles so far and the spacing raised (never lowered) if that asks for it.
    """

    configs: int
    every: int | None = None
    spacing_factor: float = 2.0
    adaptive_spacing: bool = True

    def __post_init__(self) -> None:
        _set(self, "configs", check_int("configs", self.configs, 1, MAX_CONFIGS))
        if self.every is not None:
            _set(self, "every", check_int("every (spacing in cycles)", self.every, 1, 10**7))
        _set(
            self,
            "spacing_factor",
            check_float("spacing_factor", self.spacing_factor, 0.0, 1e3, open_lo=True),
        )
        if not isinstance(self.adaptive_spacing, bool):
            raise ValueError(
                f"adaptive_spacing must be True or False, got {self.adaptive_spacing!r}"
            )


@dataclasses.dataclass(frozen=True)
class ChainSpec:
    """Everything that determines a steady-state chain (`sim.run_chain`).

    **Arguments:**

    - `n`: mobile spheres (the rough base comes on top, `sim.deposit`).
    - `seed`: master seed (>= 0); the deposit and cycle k draw from
      `sim.chains.store.deposit_seed` / `cycle_seed` of it.
    - `sampling`: the `SamplingPolicy` (how many configurations, how far apart).
    - `lx`, `ly`: the cell (``None``: `default_cell` (n); give both or neither).
    - `params`: the `sim.RestructureParams` of every cycle (the amplitude among them).
    - `steady`: the `SteadyStateRule` (warm-up and tau measurement).
    - `target_phi`, `calibration`: for a chain run at a target bulk volume fraction,
      the target and the `CalibrationTable` whose inversion gave ``params.amplitude``
      (build such a spec with `ChainSpec.at_phi`).
    - `contact_tol`: contact tolerance of the per-cycle Z (``None``: ``params.contact_tol``).
    - `margin_bottom`, `margin_top`: the bulk slab of the per-cycle Phi and Z.
    """

    n: int
    seed: int
    sampling: SamplingPolicy
    lx: float | None = None
    ly: float | None = None
    params: RestructureParams = dataclasses.field(default_factory=RestructureParams)
    steady: SteadyStateRule = dataclasses.field(default_factory=SteadyStateRule)
    target_phi: float | None = None
    calibration: CalibrationTable | None = None
    contact_tol: float | None = None
    margin_bottom: float = DEFAULT_MARGIN_BOTTOM
    margin_top: float = DEFAULT_MARGIN_TOP

    def __post_init__(self) -> None:
        _set(self, "n", check_n(self.n))
        _set(self, "seed", check_seed(self.seed))
        for name, kind in (
            ("sampling", SamplingPolicy),
            ("steady", SteadyStateRule),
            ("params", RestructureParams),
        ):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(
                    f"ChainSpec.{name} must be a {kind.__name__}, got {getattr(self, name)!r}"
                )
        if (self.lx is None) != (self.ly is None):
            raise ValueError("give both lx and ly, or neither (default_cell)")
        lx, ly = default_cell(self.n) if self.lx is None else (self.lx, self.ly)
        _set(self, "lx", check_float("lx (cell width)", lx, 2.0, 1e4))
        _set(self, "ly", check_float("ly (cell depth)", ly, 2.0, 1e4))
        tol = self.params.contact_tol if self.contact_tol is None else self.contact_tol
        _set(self, "contact_tol", check_float("contact_tol", tol, 0.0, 1e-3))
        for name in ("margin_bottom", "margin_top"):
            _set(self, name, check_float(name, getattr(self, name), 0.0, 1e4))
        if self.target_phi is None:
            if self.calibration is not None:
                raise ValueError("calibration given without target_phi (use ChainSpec.at_phi)")
            return
        _set(self, "target_phi", check_target_phi(self.target_phi))
        if self.calibration is None:
            raise ValueError(
                "phi (target volume fraction) needs a calibration table: run "
                "`bridgestat calibrate` (sim.calibrate) and pass it as calibration"
            )
        table = matching_calibration(
            self.calibration, n=self.n, lx=self.lx, ly=self.ly, params=self.params
        )
        _set(self, "calibration", table)
        a = amplitude_for_phi(self.target_phi, table)
        if a != self.params.amplitude:
            raise ValueError(
                f"params.amplitude = {self.params.amplitude} is not the calibrated amplitude "
                f"{a} for phi = {self.target_phi} (build the spec with ChainSpec.at_phi)"
            )

    # ------------------------------------------------------------------ construction
    @classmethod
    def at_phi(
        cls,
        target_phi: float,
        calibration: Any,
        *,
        n: int,
        seed: int,
        sampling: SamplingPolicy,
        lx: float | None = None,
        ly: float | None = None,
        params: RestructureParams | None = None,
        **fields: Any,
    ) -> ChainSpec:
        """A spec whose shaking amplitude is interpolated for the bulk volume fraction
        `target_phi` from `calibration` (a `CalibrationTable`, its dict or its JSON
        file, measured for the same n, cell and parameters)."""
        target_phi = check_target_phi(target_phi)
        params = RestructureParams() if params is None else params
        if (lx is None) != (ly is None):
            raise ValueError("give both lx and ly, or neither (default_cell)")
        if lx is None:
            lx, ly = default_cell(n)
        table = matching_calibration(calibration, n=check_n(n), lx=lx, ly=ly, params=params)
        params = dataclasses.replace(params, amplitude=amplitude_for_phi(target_phi, table))
        return cls(
            n=n,
            seed=seed,
            sampling=sampling,
            lx=lx,
            ly=ly,
            params=params,
            target_phi=target_phi,
            calibration=table,
            **fields,
        )

    @classmethod
    def from_keywords(
        cls,
        *,
        n: int | None = None,
        configs: int | None = None,
        seed: int | None = None,
        lx: float | None = None,
        ly: float | None = None,
        amplitude: float | None = None,
        phi: float | None = None,
        calibration: Any = None,
        params: RestructureParams | Mapping[str, Any] | None = None,
        every: int | None = None,
        warmup: int | None = None,
        max_warmup: int | None = None,
        window: int | None = None,
        z: float | None = None,
        spacing_factor: float | None = None,
        min_tau_cycles: int | None = None,
        tau_factor: float | None = None,
        adaptive_spacing: bool | None = None,
        margin_bottom: float | None = None,
        margin_top: float | None = None,
        contact_tol: float | None = None,
    ) -> ChainSpec:
        """A spec from the flat keywords of `sim.run_chain` (and of a sweep file): a
        keyword left ``None`` takes the default of its dataclass field; `amplitude`
        replaces ``params.amplitude``; `phi` (with `calibration`) chooses it instead."""
        missing = [k for k, v in (("n", n), ("configs", configs), ("seed", seed)) if v is None]
        if missing:
            raise ValueError(f"a new run needs {', '.join(missing)}")
        if phi is not None and amplitude is not None:
            raise ValueError("give either amplitude or phi (a target volume fraction), not both")
        p = params_object(params)
        if amplitude is not None:
            p = dataclasses.replace(p, amplitude=amplitude)  # validated by RestructureParams
        sampling = SamplingPolicy(
            configs=configs,  # type: ignore[arg-type]
            **_given(every=every, spacing_factor=spacing_factor, adaptive_spacing=adaptive_spacing),
        )
        steady = SteadyStateRule(
            **_given(
                warmup=warmup,
                max_warmup=max_warmup,
                window=window,
                z=z,
                min_tau_cycles=min_tau_cycles,
                tau_factor=tau_factor,
            )
        )
        fields = _given(margin_bottom=margin_bottom, margin_top=margin_top, contact_tol=contact_tol)
        if phi is not None:
            if calibration is None:
                check_target_phi(phi)
                check_n(n)
                raise ValueError(
                    "phi (target volume fraction) needs a calibration table: run "
                    "`bridgestat calibrate` (sim.calibrate) and pass it as calibration"
                )
            return cls.at_phi(
                phi,
                calibration,
                n=n,  # type: ignore[arg-type]
                seed=seed,  # type: ignore[arg-type]
                sampling=sampling,
                lx=lx,
                ly=ly,
                params=p,
                steady=steady,
                **fields,
            )
        return cls(
            n=n,  # type: ignore[arg-type]
            seed=seed,  # type: ignore[arg-type]
            sampling=sampling,
            lx=lx,
            ly=ly,
            params=p,
            steady=steady,
            **fields,
        )

    def replace(self, **changes: Any) -> ChainSpec:
        """A copy with flat keyword changes (the names of `from_keywords`), validated
        again; used to extend a stored run (``configs``, ``max_warmup``)."""
        kw = self.keywords()
        kw.update(changes)
        if changes.get("amplitude") is not None:  # an amplitude replaces a target phi
            kw.pop("phi", None)
            kw.pop("calibration", None)
        return ChainSpec.from_keywords(**kw)

    def keywords(self) -> dict[str, Any]:
        """The flat keywords of `from_keywords` that rebuild this spec."""
        s, st = self.sampling, self.steady
        kw: dict[str, Any] = {
            "n": self.n,
            "configs": s.configs,
            "seed": self.seed,
            "lx": self.lx,
            "ly": self.ly,
            "params": self.params,
            "every": s.every,
            "warmup": st.warmup,
            "max_warmup": st.max_warmup,
            "window": st.window,
            "z": st.z,
            "spacing_factor": s.spacing_factor,
            "min_tau_cycles": st.min_tau_cycles,
            "tau_factor": st.tau_factor,
            "adaptive_spacing": s.adaptive_spacing,
            "margin_bottom": self.margin_bottom,
            "margin_top": self.margin_top,
            "contact_tol": self.contact_tol,
        }
        if self.target_phi is not None:
            kw.update(phi=self.target_phi, calibration=self.calibration)
        return kw

    # ------------------------------------------------------------------ storage
    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable nested dict of every field (`from_dict` inverts it)."""
        return {
            "format": SPEC_FORMAT,
            "n": self.n,
            "seed": self.seed,
            "lx": self.lx,
            "ly": self.ly,
            "params": self.params.to_dict(),
            "sampling": dataclasses.asdict(self.sampling),
            "steady": dataclasses.asdict(self.steady),
            "target_phi": self.target_phi,
            "calibration": None if self.calibration is None else self.calibration.to_dict(),
            "contact_tol": self.contact_tol,
            "margin_bottom": self.margin_bottom,
            "margin_top": self.margin_top,
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | str) -> ChainSpec:
        """Inverse of `to_dict` (also accepts its JSON string); unknown keys raise."""
        if isinstance(data, (str, bytes)):
            data = json.loads(data)
        if not isinstance(data, Mapping):
            raise ValueError(f"ChainSpec.from_dict: expected a dict, got {type(data).__name__}")
        d = dict(data)
        if d.pop("format", None) != SPEC_FORMAT:
            raise ValueError(f"ChainSpec.from_dict: not a {SPEC_FORMAT} record")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"ChainSpec.from_dict: unknown field(s) {', '.join(unknown)}")
        d["params"] = RestructureParams.from_dict(dict(d["params"]))
        d["sampling"] = SamplingPolicy(**d["sampling"])
        d["steady"] = SteadyStateRule(**d["steady"])
        if d.get("calibration") is not None:
            d["calibration"] = CalibrationTable.from_dict(d["calibration"])
        return cls(**d)

    def to_settings(self) -> dict[str, Any]:
        """The flat ``settings`` record of a run file (kept beside the spec for readers
        of files written before the spec was stored)."""
        s, st = self.sampling, self.steady
        return {
            "n": self.n,
            "lx": self.lx,
            "ly": self.ly,
            "seed": self.seed,
            "configs": s.configs,
            "every": s.every,
            "warmup": st.warmup,
            "max_warmup": st.max_warmup,
            "window": st.window,
            "z": st.z,
            "spacing_factor": s.spacing_factor,
            "min_tau_cycles": st.min_tau_cycles,
            "tau_factor": st.tau_factor,
            "margin_bottom": self.margin_bottom,
            "margin_top": self.margin_top,
            "contact_tol": self.contact_tol,
            "target_phi": self.target_phi,
            "calibration": None if self.calibration is None else self.calibration.to_dict(),
            "adaptive_spacing": s.adaptive_spacing,
        }

    @classmethod
    def from_settings(cls, settings: Mapping[str, Any], params: Mapping[str, Any]) -> ChainSpec:
        """The spec of a run file written before the spec was stored (its flat
        ``settings`` and ``params`` records)."""
        s = dict(settings)
        kw = {k: s.get(k) for k in _SETTINGS_KEYWORDS}
        kw["phi"] = s.get("target_phi")
        kw["calibration"] = s.get("calibration")
        kw["params"] = RestructureParams.from_dict(dict(params))
        return cls.from_keywords(**kw)


_SETTINGS_KEYWORDS = (
    "n",
    "configs",
    "seed",
    "lx",
    "ly",
    "every",
    "warmup",
    "max_warmup",
    "window",
    "z",
    "spacing_factor",
    "min_tau_cycles",
    "tau_factor",
    "adaptive_spacing",
    "margin_bottom",
    "margin_top",
    "contact_tol",
)


def _given(**kw: Any) -> dict[str, Any]:
    return {k: v for k, v in kw.items() if v is not None}


def params_object(params: RestructureParams | Mapping[str, Any] | None) -> RestructureParams:
    """`RestructureParams` from itself, its dict (``to_dict`` layout, missing fields
    default) or ``None`` (the defaults)."""
    if params is None:
        return RestructureParams()
    if isinstance(params, RestructureParams):
        return params
    if isinstance(params, Mapping):
        base = RestructureParams().to_dict()
        base.update(params)
        return RestructureParams.from_dict(base)
    raise ValueError(f"params must be a RestructureParams or a dict, got {type(params).__name__}")
