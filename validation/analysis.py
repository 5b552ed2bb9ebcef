"""Every paper quantity measured on a bridge catalogue: `analyse`.

`analyse(bridges, configs, options)` takes one table of bridges (all configurations,
all volume fractions) and one of configurations and runs, for each object of
`validation.quantities.QUANTITIES`, its estimators at every volume fraction and then
its pooled ones (the common fits across volume fractions, `Thvar` as the paper; the
nonlinear model), all with the same bootstrap over configurations (stratified by volume
fraction). It returns an `Analysis`: the estimates of the table and each quantity's
typed result, which `validation.figures` and `validation.report` read through the
quantity. Every choice where the paper is silent is a field of `AnalysisOptions`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from .arguments import check_n_boot as check_n_boot
from .fits import ConfigBootstrap, Estimate
from .fits.sizes import _as_int_sizes
from .quantities.base import Fitting, Quantity, Sample

#: columns the bridge table must have (one row per bridge; sim.find_bridges(...).table
#: plus the configuration label and the volume fraction it was sampled at)
BRIDGE_COLUMNS = (
    "config",
    "phi_target",
    "n",
    "linear",
    "theta",
    "azimuth",
    "base_extension",
    "end_to_end",
    "vertical_extent",
    "horizontal_extent",
)
#: columns of the per-configuration table
CONFIG_COLUMNS = ("config", "phi_target", "phi", "Z", "fraction_in_bridges")


@dataclasses.dataclass(frozen=True)
class AnalysisOptions:
    """Every choice of `analyse` (where the paper is silent), with its default.

    - `n_boot`, `seed`: bootstrap replicates over configurations and their seed.
    - `linear_n_min`, `linear_n_max`: range of the fexp fits (paper: exponential
      "accurate until n ~ 12"); `lsq_min_count`: least bridges per size in a LSQ fit.
    - `power_n_min`, `power_n_max`: range of the fpower fits (all bridges).
    - `nu_lin_offset` (1: against n - 1), `nu_all_n_min` (6: "n > 5"),
      `nu_min_count`: least bridges per size in the R_n fits.
    - `theta_min_count`: least linear bridges per n for sigma^2(n); `s_offset`:
      s = n - s_offset in `Thvar`; `gauss_n`: the size shown in figgauss (4).
    - `azimuth_bin_deg`: bin of the azimuth test (5 degrees).
    - `fig8_sizes`: sizes of the conditional base-extension densities;
      `tail_x_min`: start of the exponential tail in b/<b>.
    - `reference_phi`: the volume fraction of the paper's single-Phi figures (0.58);
      the nearest one analysed is used.
    - `nonlinear`: also fit the nonlinear model to the moments of Theta(n) (fignonlin).

    Conventions where the paper's text leaves a reading open (paper/CONVENTIONS.md):

    - `theta_variance`: the reading of "the variance of the mean angle" per size that
      `Thvar` is fitted to (`validation.fits.orientation.THETA_VARIANCE_MEASURES`):
      ``sin_half_gaussian`` (sigma^2 of the sin-corrected half-Gaussian, as figgauss; the
      default), ``raw`` (<Theta^2>), ``raw_half`` (<Theta^2>/2, the per-component
      variance of an isotropic small tilt), ``central`` (<Theta^2> - <Theta>^2),
      ``projected`` (the signed tilts of the main axis on the planes xz, yz, pooled).
    - `theta_alternatives`: the other readings fitted beside it (common stationary fit,
      keys ``sigma_eq2_<reading>``, ``a_<reading>``).
    - `theta_n_min`, `theta_n_max`: the sizes of linear bridges in the sigma^2(n) profile
      (2 and all); `s_offset_alt`: the second map n -> s reported as ``*_alt_s`` (None:
      s = n when s_offset != 0, else s = n - 1).
    - `end_to_end_rule`: the rule the table's ``end_to_end`` column was made with
      (``graph`` or ``max``, sim.find_bridges); checked against a column of that name
      when the table has one, and stated in the nu_all estimates.
    - `nu_all_n_max`: the largest size in the nu_all fit (None: all).
    - `nonlinear_signed`: also fit the nonlinear model to the signed projected tilts
      (fignonlin, keys ``nonlinear_b_signed``, ``nonlinear_b_signed_lr``).
    """

    n_boot: int = 200
    seed: int = 0
    linear_n_min: int = 2
    linear_n_max: int = 12
    lsq_min_count: int = 5
    power_n_min: int = 2
    power_n_max: int | None = None
    nu_lin_offset: int = 1
    nu_all_n_min: int = 6
    nu_min_count: int = 5
    theta_min_count: int = 20
    s_offset: float = 1.0
    gauss_n: int = 4
    azimuth_bin_deg: float = 5.0
    fig8_sizes: tuple[int, ...] = (2, 4, 6)
    tail_x_min: float = 1.5
    reference_phi: float = 0.58
    nonlinear: bool = True
    theta_variance: str = "sin_half_gaussian"
    theta_alternatives: tuple[str, ...] = ("raw", "raw_half", "central", "projected")
    theta_n_min: int = 2
    theta_n_max: int | None = None
    s_offset_alt: float | None = None
    end_to_end_rule: str = "graph"
    nu_all_n_max: int | None = None
    nonlinear_signed: bool = True

    def __post_init__(self) -> None:
        from .fits.orientation import THETA_VARIANCE_MEASURES

        check_n_boot(self.n_boot, what="AnalysisOptions.n_boot")
        if self.theta_variance not in THETA_VARIANCE_MEASURES:
            raise ValueError(
                f"AnalysisOptions.theta_variance must be one of {THETA_VARIANCE_MEASURES}, "
                f"got {self.theta_variance!r}"
            )
        alts = tuple(self.theta_alternatives)
        bad = [m for m in alts if m not in THETA_VARIANCE_MEASURES or m == "sin_half_gaussian"]
        if bad or len(set(alts)) != len(alts):
            raise ValueError(
                "AnalysisOptions.theta_alternatives must be distinct readings among "
                f"{THETA_VARIANCE_MEASURES[1:]}, got {self.theta_alternatives!r}"
            )
        object.__setattr__(self, "theta_alternatives", alts)
        for name in ("theta_n_min", "nu_all_n_min"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"AnalysisOptions.{name} must be an integer >= 1, got {v!r}")
        for name, lo in (("theta_n_max", "theta_n_min"), ("nu_all_n_max", "nu_all_n_min")):
            v = getattr(self, name)
            if v is not None and (
                isinstance(v, bool) or not isinstance(v, int) or v < getattr(self, lo)
            ):
                raise ValueError(
                    f"AnalysisOptions.{name} must be None or an integer >= {lo}, got {v!r}"
                )
        for name in ("s_offset", "s_offset_alt"):
            v = getattr(self, name)
            if v is None and name == "s_offset_alt":
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"AnalysisOptions.{name} must be a finite number, got {v!r}")
            if v >= self.theta_n_min:
                raise ValueError(
                    f"AnalysisOptions.{name} = {v:g} gives s = n - {v:g} <= 0 at the smallest "
                    f"size theta_n_min = {self.theta_n_min}"
                )
        if self.end_to_end_rule not in ("graph", "max"):
            raise ValueError(
                "AnalysisOptions.end_to_end_rule must be 'graph' or 'max', "
                f"got {self.end_to_end_rule!r}"
            )

    @property
    def alt_s_offset(self) -> float:
        """The second map n -> s (``*_alt_s``): `s_offset_alt`, or s = n when s_offset != 0
        and s = n - 1 otherwise."""
        if self.s_offset_alt is not None:
            return float(self.s_offset_alt)
        return 0.0 if self.s_offset != 0 else 1.0

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass
class Analysis:
    """Everything `analyse` measured.

    - `estimates`: headline estimates by key (`p`, `tau`, `nu_lin`, `nu_all`,
      `sigma_eq2`, `a`, `Z`, `phi`, ...): the keys of `validation.quantities.PAPER_NUMBERS`.
    - `per_phi`: {phi_target: {key: Estimate}}.
    - `results`: {quantity label: {phi_target: typed result}} (see each quantity);
      read them with `result`.
    - `pooled`: {quantity label: typed result over every Phi} (the common Thvar fits,
      the pooled power laws, the nonlinear model); read them with `pooled_result`.
    - `counts`: configurations and bridges per phi_target, failures and disagreements.
    - `reference_phi`: the phi_target used for single-Phi numbers.
    """

    estimates: dict[str, Estimate]
    per_phi: dict[float, dict[str, Estimate]]
    results: dict[str, dict[float, Any]]
    pooled: dict[str, Any]
    counts: dict[str, Any]
    reference_phi: float
    options: AnalysisOptions

    def result(self, quantity: Quantity, phi: float | None = None) -> Any:
        """The typed result of ``quantity`` at ``phi`` (default: the reference Phi)."""
        phi = self.reference_phi if phi is None else phi
        return self.results.get(quantity.label, {}).get(phi)

    def pooled_result(self, quantity: Quantity) -> Any:
        """The typed result of ``quantity`` over every Phi (None where it has none)."""
        return self.pooled.get(quantity.label)


def _columns(table: Any, names: Iterable[str], what: str) -> dict[str, np.ndarray]:
    missing = [c for c in names if c not in table]
    if missing:
        raise ValueError(f"analyse: the {what} table lacks column(s) {missing}")
    return {c: np.asarray(table[c]) for c in table.keys()}


def _subset(d: Mapping[str, np.ndarray], mask: np.ndarray) -> dict[str, np.ndarray]:
    return {k: v[mask] for k, v in d.items()}


def _sample(phi: float | None, B: Mapping[str, np.ndarray], C: Mapping[str, np.ndarray]) -> Sample:
    if phi is not None:
        B = _subset(B, np.isclose(B["phi_target"].astype(float), phi))
        C = _subset(C, np.isclose(C["phi_target"].astype(float), phi))
    return Sample(phi=phi, bridges=B, linear=_subset(B, B["linear"]), configs=C)


def _counts(sample: Sample) -> dict[str, int]:
    bb, lin = sample.bridges, sample.linear
    c = {
        "configurations": int(sample.configs["config"].size),
        "bridges": int(bb["n"].size),
        "linear": int(lin["n"].size),
        "complex": int(bb["n"].size - lin["n"].size),
    }
    if "path_like" in bb:
        c["linear_vs_path_like_disagree"] = int(
            np.sum(bb["linear"] != bb["path_like"].astype(bool))
        )
    return c


def analyse(
    bridges: Any,
    configs: Any,
    options: AnalysisOptions | None = None,
    *,
    progress: bool = False,
    quantities: Sequence[Quantity] | None = None,
) -> Analysis:
    """Run every estimator of the paper on a bridge catalogue (all configurations, all Phi).

    ``bridges``: a table (pandas DataFrame or mapping of columns) with `BRIDGE_COLUMNS`,
    one row per bridge of every configuration; ``configs``: one row per configuration
    with `CONFIG_COLUMNS` (the measured Phi, Z and fraction of spheres in bridges).
    ``quantities``: the objects to measure (default `validation.quantities.QUANTITIES`).
    Estimators that cannot run on the data (too few bridges) give a missing
    `Estimate` with the reason, listed in ``counts['failures']``.

    Headline choices: p from the paper's least squares (figflin) at the reference Phi
    (MLE as ``p_mle``); tau from the log-log least squares pooled over every Phi
    (figfall shows both; MLE as ``tau_mle``); nu_lin, nu_all at the reference Phi;
    sigma_eq^2 and a from the common stationary fit of `Thvar` over every Phi (as
    the paper), the full form as ``*_full``; Z pooled over all configurations; phi at
    the reference Phi; fraction in bridges: the largest per-Phi mean ("up to ~70 %").
    """
    from tqdm.auto import tqdm

    from .quantities import QUANTITIES

    qs = tuple(QUANTITIES if quantities is None else quantities)
    opt = options or AnalysisOptions()
    B = _columns(bridges, BRIDGE_COLUMNS, "bridge")
    C = _columns(configs, CONFIG_COLUMNS, "configuration")
    B["n"] = _as_int_sizes(B["n"], "bridges.n")
    B["linear"] = B["linear"].astype(bool)
    if "end_to_end_rule" in B:  # the table says how its end_to_end column was made
        rules = sorted({str(r) for r in B["end_to_end_rule"]})
        if rules and rules != [opt.end_to_end_rule]:
            raise ValueError(
                f"analyse: the bridge table's end_to_end was made with rule(s) {rules}, "
                f"but AnalysisOptions.end_to_end_rule = {opt.end_to_end_rule!r}"
            )
    phis = sorted({float(x) for x in C["phi_target"]})
    if not phis:
        raise ValueError("analyse: the configuration table is empty")
    boot = (
        ConfigBootstrap(C["config"], strata=C["phi_target"], n_boot=opt.n_boot, seed=opt.seed)
        if opt.n_boot > 0
        else None
    )
    fitting = Fitting(boot=boot, options=opt, failures=[])
    an = Analysis(
        estimates={},
        per_phi={},
        results={q.label: {} for q in qs},
        pooled={},
        counts={"per_phi": {}},
        reference_phi=min(phis, key=lambda x: abs(x - opt.reference_phi)),
        options=opt,
    )
    for phi in tqdm(phis, desc="fits per Phi", disable=not progress, leave=False):
        sample = _sample(phi, B, C)
        an.counts["per_phi"][phi] = _counts(sample)
        an.per_phi[phi] = {}
        for q in qs:
            est, res = q.measure(sample, fitting)
            an.per_phi[phi].update(est)
            an.results[q.label][phi] = res
    pooled = _sample(None, B, C)
    for q in qs:
        est, res = q.combine(an, pooled, fitting)
        an.estimates.update(est)
        if res is not None:
            an.pooled[q.label] = res
    an.counts["failures"] = fitting.failures
    an.counts["configurations"] = int(C["config"].size)
    an.counts["bridges"] = int(B["n"].size)
    return an
