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

    def __post_init__(self) -> None:
        check_n_boot(self.n_boot, what="AnalysisOptions.n_boot")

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
