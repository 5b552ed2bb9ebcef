"""The SPEC of a study: sources x identification conventions x volume fractions.

A study measures every number of the paper's table under several *readings*: a
reading is one **source** of packings (the restructuring simulator with some
`sim.RestructureParams`, DEM pours by LAMMPS, packing files, stored run files) analysed
with one **identification convention** (where the supporting triplets come from, the
main-axis and end-to-end rules, `validation.analysis.AnalysisOptions`). A *cell* is
one (source, convention, Phi).

The SPEC is a TOML file::

    [study]
    name = "screening"          # default: the file's stem
    phi = [0.56, 0.58]          # targets of simulator sources (default both)
    n_boot = 50                 # bootstrap replicates over configurations (default 50)
    seed = 1                    # bootstrap seed (default 1)
    [study.analysis]            # AnalysisOptions overrides for every convention
    theta_min_count = 10        # (the nonlinear model is off unless nonlinear = true)
    [study.tolerance]           # relative tolerances of the joint-match score
    p = 0.10                    # (default DEFAULT_REL_TOL = 0.10 for every quantity)

    [[source]]
    name = "sim-default"
    kind = "simulator"          # simulator | dem | packings | runs
    n = 1000
    configs = 20                # per Phi and seed
    seeds = [1]                 # one chain per Phi and seed
    every = 15                  # spacing of stored configurations (cycles)
    warmup = 50                 # optional: fixed warm-up (default: detected)
    max_warmup = 600
    amplitude = { "0.56" = 0.18, "0.58" = 0.10 }   # A per target, or:
    # calibration = "calibration.json"             # a `bridgestat calibrate` table, or:
    # calibrate = { amplitudes = [0.06, 0.1, 0.16, 0.25], cycles = 250 }
    #     # measure this reading's own Phi(A) first (DIR/calibration/NAME.json) and
    #     # run each chain at the amplitude interpolated for its target Phi
    [source.params]             # RestructureParams fields (other than amplitude)
    mc_sweeps = 300

    [[source]]
    name = "dem-gentle-mu1"
    kind = "dem"                # LAMMPS pour (`bridgestat pour`): needs LAMMPS
    protocol = "gentle"         # rain | gentle
    friction = 1.0
    n = 2000
    seeds = [1]

    [[source]]
    name = "yade"
    kind = "packings"           # existing packing files
    packings = ["pours/a", { particles = "b.dump", contacts = "b-contacts.dump" }]
    force_column = "c_pl[2]"    # optional; base_types = [2] optional

    [[source]]
    name = "old-runs"
    kind = "runs"               # stored run files (bridgestat simulate / reproduce)
    files = ["runs/a.h5", "runs/b.h5"]

    [[convention]]
    name = "history"
    triplets = "history"        # recorded triplets (simulator and run sources only)
    [[convention]]
    name = "rise066"
    triplets = "infer"          # sim.infer_supports
    rule = "lowest"             # a rule of sim.bridges.triplets.TRIPLET_RULES
    max_rise = 0.66             # default none
    rule_seed = 0               # seed of the random rule
    axis_rule = "delaunay"      # delaunay | all_triplets
    end_to_end = "graph"        # graph | max
    [convention.analysis]       # AnalysisOptions overrides of this convention
    nu_all_n_min = 6

A packing directory of a ``packings`` source holds ``particles.dump`` and
``contacts.dump`` (what `bridgestat pour` writes). Relative paths are relative to the
SPEC file. Which cells exist: every source x every convention x the source's Phi,
except ``history`` on sources without a deposition history (DEM, packing files) and
the ``force`` rule on sources without contact forces (the simulator and run files);
those combinations are listed as not applicable, never silently dropped.

Everything is checked by `load_spec` before anything runs: an unknown key or a bad
value raises `SpecError` naming the key path (``source[2].params.mc_sweep``) and the
allowed keys or values; a triplet rule is checked against `TRIPLET_RULES` as installed;
a DEM source needs `sim.dem` and LAMMPS, and says so when they are missing.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

#: relative tolerance of a paper number that the paper quotes without an error
DEFAULT_REL_TOL = 0.10
#: default targets of simulator sources (the paper's two volume fractions)
DEFAULT_PHIS = (0.56, 0.58)
#: Phi label of a cell whose packings have no target (DEM, packing files): their Phi is
#: whatever the pour gave, reported as the quantity ``phi``
MEASURED = "measured"
#: Phi label of the reading-level numbers fitted over every Phi (``analyse``'s headline)
POOLED = "pooled"

SOURCE_KINDS = ("simulator", "dem", "packings", "runs")
_KIND_NOUN = {
    "simulator": "simulator packings",
    "dem": "DEM pours",
    "packings": "packing files",
    "runs": "stored runs",
}
TRIPLET_SOURCES = ("history", "infer")
AXIS_RULES = ("delaunay", "all_triplets")
END_TO_END_RULES = ("graph", "max")
NORMAL_WEIGHTS = ("unit", "area")
DEM_PROTOCOLS = ("rain", "gentle")

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]*$")


class SpecError(ValueError):
    """A SPEC that cannot run: names the key path and what is allowed."""

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        super().__init__(f"{path}: {message}" if path else message)


# ----------------------------------------------------------------------------- helpers


def _keys(table: Any, path: str, allowed: Sequence[str], required: Sequence[str] = ()) -> None:
    if not isinstance(table, Mapping):
        raise SpecError(path, f"expected a table, got {type(table).__name__}")
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise SpecError(
            f"{path}.{unknown[0]}" if path else unknown[0],
            f"unknown key (allowed: {', '.join(allowed)})",
        )
    for k in required:
        if k not in table:
            raise SpecError(f"{path}.{k}" if path else k, "required key missing")


def _int(v: Any, path: str, lo: int, hi: int = 2**62) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise SpecError(path, f"expected an integer in [{lo}, {hi}], got {v!r}")
    return int(v)


def _float(v: Any, path: str, lo: float, hi: float = math.inf, *, open_lo: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise SpecError(path, f"expected a number, got {v!r}")
    x = float(v)
    if not math.isfinite(x) or x < lo or (open_lo and x == lo) or x > hi:
        lo_s = f"({lo}" if open_lo else f"[{lo}"
        raise SpecError(path, f"expected a number in {lo_s}, {hi}], got {v!r}")
    return x


def _choice(v: Any, path: str, allowed: Sequence[str]) -> str:
    if v not in allowed:
        raise SpecError(path, f"{v!r} is not one of: {', '.join(allowed)}")
    return str(v)


def _name(v: Any, path: str) -> str:
    if not isinstance(v, str) or not _NAME.match(v) or "__" in v:
        raise SpecError(
            path,
            f"{v!r}: a name is letters, digits, '.', '_', '+', '-' (no '__'), starting with "
            "a letter or digit (it names files)",
        )
    return v


def _phi_list(v: Any, path: str) -> tuple[float, ...]:
    if not isinstance(v, list) or not v:
        raise SpecError(path, f"expected a non-empty list of volume fractions, got {v!r}")
    out = tuple(_float(x, f"{path}[{i}]", 0.0, 0.7405, open_lo=True) for i, x in enumerate(v))
    if len({round(x, 6) for x in out}) != len(out):
        raise SpecError(path, f"duplicate volume fractions {list(out)}")
    return out


def _seeds(table: Mapping[str, Any], path: str) -> tuple[int, ...]:
    if "seed" in table and "seeds" in table:
        raise SpecError(f"{path}.seeds", "give seed or seeds, not both")
    raw = table.get("seeds", [table.get("seed", 1)])
    if not isinstance(raw, list) or not raw:
        raise SpecError(f"{path}.seeds", f"expected a non-empty list of integers, got {raw!r}")
    out = tuple(_int(s, f"{path}.seeds[{i}]", 0) for i, s in enumerate(raw))
    if len(set(out)) != len(out):
        raise SpecError(f"{path}.seeds", f"duplicate seeds {list(out)}")
    return out


def phi_label(phi: float | str) -> str:
    """The Phi column of a cell: the target to two decimals, or `MEASURED` / `POOLED`."""
    return phi if isinstance(phi, str) else f"{float(phi):.2f}"


def _analysis_overrides(v: Any, path: str) -> tuple[tuple[str, Any], ...]:
    from validation.analysis import AnalysisOptions

    fields = {f.name: f for f in dataclasses.fields(AnalysisOptions)}
    allowed = [k for k in fields if k not in ("n_boot", "seed")]
    _keys(v, path, allowed)
    items = []
    for k, x in v.items():
        default = getattr(AnalysisOptions(), k)
        p = f"{path}.{k}"
        if isinstance(default, bool):
            if not isinstance(x, bool):
                raise SpecError(p, f"expected true or false, got {x!r}")
        elif isinstance(default, int) or k == "power_n_max":
            if x is not None:
                _int(x, p, 0)
        elif isinstance(default, float):
            x = _float(x, p, -math.inf)
        elif isinstance(default, tuple):
            # a list of sizes or of names (e.g. theta_alternatives); AnalysisOptions
            # validates the members below
            if not isinstance(x, list) or not all(
                isinstance(e, (int, str)) and not isinstance(e, bool) for e in x
            ):
                raise SpecError(p, f"expected a list of integers or names, got {x!r}")
            x = tuple(x)
        items.append((k, x))
    try:
        AnalysisOptions(**dict(items))
    except (TypeError, ValueError) as exc:
        raise SpecError(path, str(exc)) from None
    return tuple(sorted(items))


# ----------------------------------------------------------------------------- sources


@dataclasses.dataclass(frozen=True)
class CalibrationPlan:
    """How a simulator reading is calibrated to its target volume fractions before its
    chains run: `sim.calibrate` with the reading's own `RestructureParams` at the
    source's N and cell, one chain of `cycles` cycles per amplitude of `amplitudes`
    (common random numbers, seed `seed`), then the amplitude for each target Phi by
    piecewise-linear interpolation of the measured steady-state Phi(A)
    (`sim.amplitude_for_phi`). A target outside the measured range is not
    extrapolated: that reading's chains fail with the measured range in the error.

    A reading's restructuring rules change its Phi at a given A (deeper Monte Carlo or
    less collective drop and roll compact more), so readings compared at the same A
    would differ in Phi as well as in the rule; calibrating each one separates the two."""

    amplitudes: tuple[float, ...]
    cycles: int = 250
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class SimulatorSource:
    """Packings of the restructuring simulator: one chain (`sim.run_chain`) per Phi and
    seed. `params` are `sim.RestructureParams` overrides (validated by it), `amplitude`
    the shaking amplitude per target Phi, `calibration` a calibration table, or
    `calibrate` a `CalibrationPlan` (the study measures the reading's own table)."""

    name: str
    n: int
    configs: int
    seeds: tuple[int, ...]
    phis: tuple[float, ...]
    params: tuple[tuple[str, Any], ...] = ()
    amplitude: tuple[tuple[float, float], ...] = ()
    calibration: str | None = None
    calibrate: CalibrationPlan | None = None
    every: int | None = None
    warmup: int | None = None
    max_warmup: int = 2000
    lx: float | None = None
    ly: float | None = None
    kind: str = "simulator"

    has_history = True
    has_forces = False

    def restructure_params(self) -> Any:
        import sim

        return sim.RestructureParams.from_dict(dict(self.params))

    def chain_spec(
        self,
        phi: float,
        seed: int,
        calibration: str | None = None,
        amplitude: float | None = None,
    ) -> Any:
        """The `sim.ChainSpec` of the chain at target `phi` with `seed` (validated).

        A source with a `CalibrationPlan` needs the table the study measured
        (`calibration`, the path of ``DIR/calibration/NAME.json``) or the amplitude
        planned from it (`amplitude`, `validation.study.calibration.plan_amplitude`);
        without either the spec is built at the plan's first amplitude, which validates
        everything else."""
        import sim

        kw: dict[str, Any] = {
            "n": self.n,
            "configs": self.configs,
            "seed": seed,
            "params": dict(self.params),
            "every": self.every,
            "warmup": self.warmup,
            "max_warmup": self.max_warmup,
            "lx": self.lx,
            "ly": self.ly,
        }
        if self.calibration is not None:
            kw.update(phi=phi, calibration=self.calibration)
        elif self.calibrate is not None:
            if amplitude is not None:
                kw.update(amplitude=amplitude)
            elif calibration is not None:
                kw.update(phi=phi, calibration=calibration)
            else:
                kw.update(amplitude=self.calibrate.amplitudes[0])
        else:
            kw.update(amplitude=self.amplitude_for(phi))
        return sim.ChainSpec.from_keywords(**kw)

    def amplitude_for(self, phi: float) -> float | None:
        for t, a in self.amplitude:
            if abs(t - phi) < 1e-9:
                return a
        return None

    def phi_labels(self) -> tuple[str, ...]:
        return tuple(phi_label(p) for p in self.phis)


@dataclasses.dataclass(frozen=True)
class DemSource:
    """Frictional DEM pours by LAMMPS (`sim.dem.pour`), one per seed."""

    name: str
    protocol: str
    friction: float
    n: int
    seeds: tuple[int, ...]
    lx: float | None = None
    ly: float | None = None
    kind: str = "dem"

    has_history = False
    has_forces = True

    def phi_labels(self) -> tuple[str, ...]:
        return (MEASURED,)


@dataclasses.dataclass(frozen=True)
class PackingFiles:
    """One packing of another code: particle dump and contact list (with forces when the
    file has a force column)."""

    particles: str
    contacts: str


@dataclasses.dataclass(frozen=True)
class PackingsSource:
    """Existing packing files (e.g. earlier pours): each one configuration."""

    name: str
    packings: tuple[PackingFiles, ...]
    force_column: str | None = None
    base_types: tuple[int, ...] | None = None
    contact_tol: float = 1e-6
    kind: str = "packings"

    has_history = False
    has_forces = True  # when the contact files carry a force column (checked when read)

    def phi_labels(self) -> tuple[str, ...]:
        return (MEASURED,)


@dataclasses.dataclass(frozen=True)
class RunsSource:
    """Stored run files; each is labelled by its stored target Phi (else its measured
    mean Phi to 0.01)."""

    name: str
    files: tuple[str, ...]
    targets: tuple[float, ...]
    kind: str = "runs"

    has_history = True
    has_forces = False

    def phi_labels(self) -> tuple[str, ...]:
        return tuple(sorted({phi_label(t) for t in self.targets}))


Source = SimulatorSource | DemSource | PackingsSource | RunsSource


# ----------------------------------------------------------------------------- conventions


@dataclasses.dataclass(frozen=True)
class Convention:
    """How bridges are identified in each packing, and how they are analysed.

    - `triplets`: ``"history"`` (the recorded supporting triplets) or ``"infer"``
      (`sim.infer_supports` with `rule`, `max_rise`, `contact_tol`; `rule_seed` for the
      ``random`` rule: configuration k uses ``rule_seed + k``);
    - `axis_rule`, `end_to_end`, `normal_weight`, `max_edge`: `sim.find_bridges`;
    - `analysis`: `AnalysisOptions` overrides (on top of the study's).
    """

    name: str
    triplets: str = "history"
    rule: str | None = None
    max_rise: float | None = None
    rule_seed: int = 0
    contact_tol: float = 1e-6
    axis_rule: str = "delaunay"
    end_to_end: str = "graph"
    normal_weight: str = "unit"
    max_edge: float = 3.0
    analysis: tuple[tuple[str, Any], ...] = ()

    def applies_to(self, source: Source) -> str | None:
        """None if the convention applies to `source`, else the reason it does not."""
        what = _KIND_NOUN[source.kind]
        if self.triplets == "history" and not source.has_history:
            return f"{what} have no deposition history"
        if self.rule == "force" and not source.has_forces:
            return f"{what} carry no contact forces"
        return None


# ----------------------------------------------------------------------------- the study


@dataclasses.dataclass(frozen=True)
class Cell:
    """One (source, convention, Phi) of the matrix."""

    source: str
    convention: str
    phi: str

    @property
    def key(self) -> str:
        return f"{self.source}__{self.convention}__{self.phi}"


@dataclasses.dataclass(frozen=True)
class StudySpec:
    """A validated SPEC (module docstring)."""

    name: str
    sources: tuple[Source, ...]
    conventions: tuple[Convention, ...]
    phis: tuple[float, ...] = DEFAULT_PHIS
    n_boot: int = 50
    seed: int = 1
    analysis: tuple[tuple[str, Any], ...] = ()
    tolerance: tuple[tuple[str, float], ...] = ()
    path: str | None = None

    def source(self, name: str) -> Source:
        return next(s for s in self.sources if s.name == name)

    def convention(self, name: str) -> Convention:
        return next(c for c in self.conventions if c.name == name)

    def rel_tol(self, quantity: str) -> float:
        return dict(self.tolerance).get(quantity, DEFAULT_REL_TOL)

    def readings(self) -> list[tuple[str, str]]:
        """Applicable (source, convention) pairs, in SPEC order."""
        return [
            (s.name, c.name)
            for s in self.sources
            for c in self.conventions
            if c.applies_to(s) is None
        ]

    def cells(self) -> list[Cell]:
        """Every applicable (source, convention, Phi), in SPEC order."""
        return [Cell(s, c, phi) for s, c in self.readings() for phi in self.source(s).phi_labels()]

    def not_applicable(self) -> list[tuple[str, str, str]]:
        """(source, convention, reason) of the combinations that are not cells."""
        out = []
        for s in self.sources:
            for c in self.conventions:
                why = c.applies_to(s)
                if why is not None:
                    out.append((s.name, c.name, why))
        return out

    def analysis_options(self, convention: str) -> Any:
        """`AnalysisOptions` of a convention: study defaults, then the convention's."""
        from validation.analysis import AnalysisOptions

        opts = {"nonlinear": False}  # the nonlinear model is not a study quantity
        opts.update(dict(self.analysis))
        opts.update(dict(self.convention(convention).analysis))
        return AnalysisOptions(n_boot=self.n_boot, seed=self.seed, **opts)

    def definition(self, cell: Cell) -> dict[str, Any]:
        """What a cell's numbers depend on (stored with its result; compared on resume)."""
        src = dataclasses.asdict(self.source(cell.source))
        if src.get("calibrate", 0) is None:  # sources without a plan keep their old fingerprint
            del src["calibrate"]
        return {
            "source": _jsonable(src),
            "convention": _jsonable(dataclasses.asdict(self.convention(cell.convention))),
            "options": _jsonable(self.analysis_options(cell.convention).to_dict()),
            "phi": cell.phi,
        }

    def fingerprint(self, cell: Cell) -> str:
        blob = json.dumps(self.definition(cell), sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj


# ----------------------------------------------------------------------------- parsing

_STUDY_KEYS = ("name", "phi", "n_boot", "seed", "analysis", "tolerance")
_SIM_KEYS = (
    "name",
    "kind",
    "n",
    "configs",
    "seed",
    "seeds",
    "phi",
    "params",
    "amplitude",
    "calibration",
    "calibrate",
    "every",
    "warmup",
    "max_warmup",
    "lx",
    "ly",
)
_DEM_KEYS = ("name", "kind", "protocol", "friction", "n", "seed", "seeds", "lx", "ly")
_PACKINGS_KEYS = ("name", "kind", "packings", "force_column", "base_types", "contact_tol")
_RUNS_KEYS = ("name", "kind", "files")
_CONV_KEYS = (
    "name",
    "triplets",
    "rule",
    "max_rise",
    "rule_seed",
    "contact_tol",
    "axis_rule",
    "end_to_end",
    "normal_weight",
    "max_edge",
    "analysis",
)


def _resolve(base: Path, p: Any, path: str) -> Path:
    if not isinstance(p, str) or not p:
        raise SpecError(path, f"expected a file path, got {p!r}")
    q = Path(p).expanduser()
    return q if q.is_absolute() else base / q


def _params(v: Any, path: str) -> tuple[tuple[str, Any], ...]:
    import sim

    fields = [f.name for f in dataclasses.fields(sim.RestructureParams)]
    allowed = [f for f in fields if f != "amplitude"]
    if isinstance(v, Mapping) and "amplitude" in v:
        raise SpecError(
            f"{path}.amplitude",
            "set the amplitude per Phi with the source's "
            "amplitude table or a calibration, not in params",
        )
    _keys(v, path, allowed)
    try:
        sim.RestructureParams.from_dict(dict(v))
    except (TypeError, ValueError) as exc:
        raise SpecError(path, str(exc)) from None
    return tuple(sorted(v.items()))


def _simulator(t: Mapping[str, Any], path: str, base: Path, phis: tuple[float, ...]) -> Any:
    _keys(t, path, _SIM_KEYS, ("name", "n", "configs"))
    name = _name(t["name"], f"{path}.name")
    src_phis = _phi_list(t["phi"], f"{path}.phi") if "phi" in t else phis
    amp: list[tuple[float, float]] = []
    cal = None
    plan = None
    given = [k for k in ("amplitude", "calibration", "calibrate") if k in t]
    if len(given) > 1:
        raise SpecError(
            f"{path}.{given[1]}", f"give one of amplitude, calibration, calibrate; got {given}"
        )
    if "amplitude" in t:
        a = t["amplitude"]
        if isinstance(a, int | float) and not isinstance(a, bool):
            if len(src_phis) != 1:
                raise SpecError(
                    f"{path}.amplitude",
                    f'one number sets one Phi; give a table {{"0.56" = A, ...}} for {src_phis}',
                )
            amp = [(src_phis[0], _float(a, f"{path}.amplitude", 0.0, 10.0, open_lo=True))]
        else:
            _keys(
                a,
                f"{path}.amplitude",
                [phi_label(p) for p in src_phis] + [str(p) for p in src_phis],
            )
            for p in src_phis:
                key = next((k for k in (phi_label(p), str(p)) if k in a), None)
                if key is None:
                    raise SpecError(
                        f'{path}.amplitude."{phi_label(p)}"', "no amplitude for this Phi"
                    )
                amp.append((p, _float(a[key], f"{path}.amplitude.{key}", 0.0, 10.0, open_lo=True)))
    elif "calibration" in t:
        cp = _resolve(base, t["calibration"], f"{path}.calibration")
        if not cp.exists():
            raise SpecError(f"{path}.calibration", f"{cp}: no such calibration table")
        cal = str(cp)
    elif "calibrate" in t:
        plan = _calibration_plan(t["calibrate"], f"{path}.calibrate")
    else:
        raise SpecError(
            f"{path}.amplitude",
            "a simulator source needs amplitude (per Phi), calibration or calibrate",
        )

    def opt_int(k: str, lo: int) -> int | None:
        return None if k not in t else _int(t[k], f"{path}.{k}", lo)

    def opt_len(k: str) -> float | None:
        return None if k not in t else _float(t[k], f"{path}.{k}", 3.0)

    src = SimulatorSource(
        name=name,
        n=_int(t["n"], f"{path}.n", 10),
        configs=_int(t["configs"], f"{path}.configs", 1, 100000),
        seeds=_seeds(t, path),
        phis=src_phis,
        params=_params(t.get("params", {}), f"{path}.params"),
        amplitude=tuple(amp),
        calibration=cal,
        calibrate=plan,
        every=opt_int("every", 1),
        warmup=opt_int("warmup", 0),
        max_warmup=_int(t.get("max_warmup", 2000), f"{path}.max_warmup", 1),
        lx=opt_len("lx"),
        ly=opt_len("ly"),
    )
    for phi in src.phis:  # the chains' own validation, before anything runs
        try:
            src.chain_spec(phi, src.seeds[0])
        except (TypeError, ValueError, OSError) as exc:
            raise SpecError(path, f"chain at Phi {phi_label(phi)}: {exc}") from None
    return src


_CALIBRATE_KEYS = ("amplitudes", "cycles", "seed")


def _calibration_plan(v: Any, path: str) -> CalibrationPlan:
    _keys(v, path, _CALIBRATE_KEYS, ("amplitudes",))
    a = v["amplitudes"]
    if not isinstance(a, list) or len(a) < 2:
        raise SpecError(f"{path}.amplitudes", f"give a list of at least two amplitudes, got {a!r}")
    amps = tuple(
        _float(x, f"{path}.amplitudes[{k}]", 0.0, 10.0, open_lo=True) for k, x in enumerate(a)
    )
    if len(set(amps)) != len(amps):
        raise SpecError(f"{path}.amplitudes", f"duplicate amplitudes in {list(amps)}")
    return CalibrationPlan(
        amplitudes=tuple(sorted(amps)),
        cycles=_int(v.get("cycles", 250), f"{path}.cycles", 20, 10**7),
        seed=_int(v.get("seed", 0), f"{path}.seed", 0),
    )


def _dem(t: Mapping[str, Any], path: str) -> DemSource:
    _keys(t, path, _DEM_KEYS, ("name", "protocol", "friction", "n"))
    return DemSource(
        name=_name(t["name"], f"{path}.name"),
        protocol=_choice(t["protocol"], f"{path}.protocol", DEM_PROTOCOLS),
        friction=_float(t["friction"], f"{path}.friction", 0.0),
        n=_int(t["n"], f"{path}.n", 1),
        seeds=_seeds(t, path),
        lx=None if "lx" not in t else _float(t["lx"], f"{path}.lx", 3.0),
        ly=None if "ly" not in t else _float(t["ly"], f"{path}.ly", 3.0),
    )


def _packings(t: Mapping[str, Any], path: str, base: Path) -> PackingsSource:
    _keys(t, path, _PACKINGS_KEYS, ("name", "packings"))
    raw = t["packings"]
    if not isinstance(raw, list) or not raw:
        raise SpecError(f"{path}.packings", "expected a non-empty list of folders or tables")
    items = []
    for i, e in enumerate(raw):
        p = f"{path}.packings[{i}]"
        if isinstance(e, str):
            d = _resolve(base, e, p)
            files = PackingFiles(str(d / "particles.dump"), str(d / "contacts.dump"))
        else:
            _keys(e, p, ("particles", "contacts"), ("particles", "contacts"))
            files = PackingFiles(
                str(_resolve(base, e["particles"], f"{p}.particles")),
                str(_resolve(base, e["contacts"], f"{p}.contacts")),
            )
        for f in (files.particles, files.contacts):
            if not Path(f).is_file():
                raise SpecError(p, f"{f}: no such file")
        items.append(files)
    fc = t.get("force_column")
    if fc is not None and not isinstance(fc, str | int):
        raise SpecError(f"{path}.force_column", f"expected a column name or position, got {fc!r}")
    bt = t.get("base_types")
    if bt is not None:
        if not isinstance(bt, list) or not all(isinstance(x, int) for x in bt) or not bt:
            raise SpecError(f"{path}.base_types", f"expected a list of integer types, got {bt!r}")
        bt = tuple(bt)
    return PackingsSource(
        name=_name(t["name"], f"{path}.name"),
        packings=tuple(items),
        force_column=None if fc is None else str(fc),
        base_types=bt,
        contact_tol=_float(t.get("contact_tol", 1e-6), f"{path}.contact_tol", 0.0, 0.5),
    )


def _runs(t: Mapping[str, Any], path: str, base: Path) -> RunsSource:
    import numpy as np

    import sim

    _keys(t, path, _RUNS_KEYS, ("name", "files"))
    raw = t["files"]
    if not isinstance(raw, list) or not raw:
        raise SpecError(f"{path}.files", "expected a non-empty list of run files")
    files, targets = [], []
    for i, f in enumerate(raw):
        p = _resolve(base, f, f"{path}.files[{i}]")
        try:
            run = sim.load_run(p)
        except (OSError, ValueError) as exc:
            raise SpecError(f"{path}.files[{i}]", str(exc)) from None
        if len(run) == 0:
            raise SpecError(f"{path}.files[{i}]", f"{p}: no stored configurations")
        tp = (run.settings or {}).get("target_phi")
        targets.append(float(tp) if tp is not None else float(np.round(np.mean(run.phi), 2)))
        files.append(str(p))
    return RunsSource(
        name=_name(t["name"], f"{path}.name"), files=tuple(files), targets=tuple(targets)
    )


def _convention(t: Mapping[str, Any], path: str) -> Convention:
    from sim.bridges.triplets import TRIPLET_RULES

    _keys(t, path, _CONV_KEYS, ("name",))
    trip = _choice(t.get("triplets", "history"), f"{path}.triplets", TRIPLET_SOURCES)
    infer_only = ("rule", "max_rise", "rule_seed", "contact_tol")
    if trip == "history":
        bad = [k for k in infer_only if k in t]
        if bad:
            raise SpecError(f"{path}.{bad[0]}", 'only with triplets = "infer"')
    rule = None
    if trip == "infer":
        rule = _choice(t.get("rule", "lowest"), f"{path}.rule", TRIPLET_RULES)
    mr = t.get("max_rise")
    if isinstance(mr, str) and mr.lower() == "none":
        mr = None
    return Convention(
        name=_name(t["name"], f"{path}.name"),
        triplets=trip,
        rule=rule,
        max_rise=None if mr is None else _float(mr, f"{path}.max_rise", -1.0, 2.0),
        rule_seed=_int(t.get("rule_seed", 0), f"{path}.rule_seed", 0),
        contact_tol=_float(t.get("contact_tol", 1e-6), f"{path}.contact_tol", 0.0, 0.5),
        axis_rule=_choice(t.get("axis_rule", "delaunay"), f"{path}.axis_rule", AXIS_RULES),
        end_to_end=_choice(t.get("end_to_end", "graph"), f"{path}.end_to_end", END_TO_END_RULES),
        normal_weight=_choice(
            t.get("normal_weight", "unit"), f"{path}.normal_weight", NORMAL_WEIGHTS
        ),
        max_edge=_float(t.get("max_edge", 3.0), f"{path}.max_edge", 0.0, open_lo=True),
        analysis=_analysis_overrides(t.get("analysis", {}), f"{path}.analysis"),
    )


def dem_available() -> str | None:
    """None when DEM pours can run here, else why not (and how to install)."""
    try:
        import sim.dem as dem
    except ImportError:
        return (
            "this installation has no sim.dem (the `bridgestat pour` engine); "
            "install a version with it and the [dem] extra: pip install 'bridgestat[dem]'"
        )
    try:
        dem.find_lammps()
    except Exception as exc:  # noqa: BLE001 - LammpsNotFoundError and friends, reported
        return f"LAMMPS not found ({exc}); install it with pip install 'bridgestat[dem]'"
    return None


def parse_spec(
    data: Mapping[str, Any], *, base: str | os.PathLike[str] = ".", default_name: str = "study"
) -> StudySpec:
    """Validate a SPEC mapping (the parsed TOML); raises `SpecError` (module docstring)."""
    base = Path(base)
    _keys(data, "", ("study", "source", "convention"), ("source", "convention"))
    st = data.get("study", {})
    _keys(st, "study", _STUDY_KEYS)
    phis = _phi_list(st["phi"], "study.phi") if "phi" in st else DEFAULT_PHIS
    tol_raw = st.get("tolerance", {})
    from .score import PAPER_TABLE

    _keys(tol_raw, "study.tolerance", [q.key for q in PAPER_TABLE])
    tolerance = tuple(
        sorted((k, _float(v, f"study.tolerance.{k}", 0.0)) for k, v in tol_raw.items())
    )
    raw_src = data["source"]
    if not isinstance(raw_src, list) or not raw_src:
        raise SpecError("source", "expected one or more [[source]] tables")
    sources: list[Source] = []
    dem_missing = None
    for i, t in enumerate(raw_src):
        path = f"source[{i}]"
        if not isinstance(t, Mapping):
            raise SpecError(path, "expected a table")
        kind = _choice(t.get("kind"), f"{path}.kind", SOURCE_KINDS)
        if kind == "simulator":
            sources.append(_simulator(t, path, base, phis))
        elif kind == "dem":
            src = _dem(t, path)
            if dem_missing is None:
                dem_missing = dem_available() or ""
            if dem_missing:
                raise SpecError(path, f"DEM source {src.name!r} needs LAMMPS: {dem_missing}")
            sources.append(src)
        elif kind == "packings":
            sources.append(_packings(t, path, base))
        else:
            sources.append(_runs(t, path, base))
    names = [s.name for s in sources]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise SpecError("source", f"duplicate source name(s) {dup}")
    raw_conv = data["convention"]
    if not isinstance(raw_conv, list) or not raw_conv:
        raise SpecError("convention", "expected one or more [[convention]] tables")
    convs = tuple(_convention(t, f"convention[{i}]") for i, t in enumerate(raw_conv))
    cn = [c.name for c in convs]
    dup = sorted({n for n in cn if cn.count(n) > 1})
    if dup:
        raise SpecError("convention", f"duplicate convention name(s) {dup}")
    spec = StudySpec(
        name=_name(st.get("name", default_name), "study.name"),
        sources=tuple(sources),
        conventions=convs,
        phis=phis,
        n_boot=_int(st.get("n_boot", 50), "study.n_boot", 0, 100000),
        seed=_int(st.get("seed", 1), "study.seed", 0),
        analysis=_analysis_overrides(st.get("analysis", {}), "study.analysis"),
        tolerance=tolerance,
    )
    if not spec.cells():
        raise SpecError("convention", "no convention applies to any source: nothing to run")
    return spec


def load_spec(path: str | os.PathLike[str]) -> StudySpec:
    """Read and validate a SPEC file (TOML, module docstring)."""
    p = Path(path)
    if not p.is_file():
        raise SpecError("", f"{p}: no such SPEC file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise SpecError("", f"{p}: not valid TOML ({exc})") from None
    spec = parse_spec(data, base=p.resolve().parent, default_name=p.stem)
    return dataclasses.replace(spec, path=str(p.resolve()))
