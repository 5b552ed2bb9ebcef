"""Every estimator of `validation.fits` run on a bridge catalogue: `analyse`.

`analyse(bridges, configs, options)` takes one table of bridges (all configurations,
all volume fractions) and one of configurations, runs every estimator with the same
bootstrap over configurations (stratified by volume fraction), the common fits
across volume fractions (`Thvar`, as the paper), and the nonlinear model, and
returns an `Analysis` that `validation.figures` and `validation.report` read.
Every choice where the paper is silent is a field of `AnalysisOptions`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from .fits import (
    ConfigBootstrap,
    Estimate,
    Fit,
    FitError,
    _as_int_sizes,
    _estimates_from,
    angle_variance_profile,
    azimuth_flatness,
    base_extension_distributions,
    bootstrap_fit,
    complex_dominance_size,
    fit_diameter_exponent,
    fit_exponential_tail,
    fit_geometric_lsq,
    fit_geometric_mle,
    fit_half_gaussian_sin,
    fit_mean,
    fit_nonlinear_moments,
    fit_power_lsq,
    fit_power_mle,
    fit_thvar,
    raw_angle_moments,
    s_of_n,
    size_histogram,
    size_profile,
)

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

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass
class Analysis:
    """Everything `analyse` measured.

    - `estimates`: headline estimates by key (`p`, `tau`, `nu_lin`, `nu_all`,
      `sigma_eq2`, `a`, `Z`, `phi`, ...), see `validation.report` for the table.
    - `per_phi`: {phi_target: {key: Estimate}}.
    - `data`: {phi_target: plot data (histograms, profiles, fit curves)} for the figures.
    - `common`: data of the common fits across volume fractions (figvar).
    - `counts`: configurations and bridges per phi_target, failures and disagreements.
    - `reference_phi`: the phi_target used for single-Phi numbers.
    """

    estimates: dict[str, Estimate]
    per_phi: dict[float, dict[str, Estimate]]
    data: dict[float, dict[str, Any]]
    common: dict[str, Any]
    counts: dict[str, Any]
    reference_phi: float
    options: AnalysisOptions


def _columns(table: Any, names: Iterable[str], what: str) -> dict[str, np.ndarray]:
    missing = [c for c in names if c not in table]
    if missing:
        raise ValueError(f"analyse: the {what} table lacks column(s) {missing}")
    return {c: np.asarray(table[c]) for c in table.keys()}


def _subset(d: Mapping[str, np.ndarray], mask: np.ndarray) -> dict[str, np.ndarray]:
    return {k: v[mask] for k, v in d.items()}


def _try(
    name: str,
    fitter: Callable[[Mapping[str, np.ndarray]], Fit],
    data: Mapping[str, np.ndarray],
    boot: ConfigBootstrap | None,
    failures: list[str],
    *,
    names: Mapping[str, str] | None = None,
    notes: str = "",
) -> tuple[dict[str, Estimate], Fit | None, np.ndarray | None]:
    try:
        est, fit, reps = bootstrap_fit(fitter, data, boot, names=names, notes=notes)
        return est, fit, reps
    except (FitError, ValueError, RuntimeError) as exc:
        failures.append(f"{name}: {exc}")
        keys = list((names or {}).values()) or [name]
        return {k: Estimate.missing(k, str(exc)) for k in keys}, None, None


def _power_law_fits(
    bridges: Mapping[str, np.ndarray],
    boot: ConfigBootstrap | None,
    failures: list[str],
    opt: Any,
    fits: dict[str, Any],
    suffix: str,
) -> dict[str, Estimate]:
    """`fpower` (figfall): tau by the paper's log-log least squares and by discrete MLE,
    bootstrapped over configurations; the fits go into ``fits['fall_lsq' / 'fall_mle']``."""
    est: dict[str, Estimate] = {}
    e, fits["fall_lsq"], _ = _try(
        "tau_lsq" + suffix,
        lambda t: fit_power_lsq(
            t["n"], n_min=opt.power_n_min, n_max=opt.power_n_max, min_count=opt.lsq_min_count
        ),
        bridges,
        boot,
        failures,
        names={"tau": "tau"},
    )
    est.update(e)
    e, fits["fall_mle"], _ = _try(
        "tau_mle" + suffix,
        lambda t: fit_power_mle(t["n"], n_min=opt.power_n_min, n_max=opt.power_n_max),
        bridges,
        boot,
        failures,
        names={"tau": "tau_mle"},
    )
    est.update(e)
    return est


def analyse(
    bridges: Any,
    configs: Any,
    options: AnalysisOptions | None = None,
    *,
    progress: bool = False,
) -> Analysis:
    """Run every estimator of the paper on a bridge catalogue (all configurations, all Phi).

    ``bridges``: a table (pandas DataFrame or mapping of columns) with `BRIDGE_COLUMNS`,
    one row per bridge of every configuration; ``configs``: one row per configuration
    with `CONFIG_COLUMNS` (the measured Phi, Z and fraction of spheres in bridges).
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

    opt = options or AnalysisOptions()
    B = _columns(bridges, BRIDGE_COLUMNS, "bridge")
    C = _columns(configs, CONFIG_COLUMNS, "configuration")
    B["n"] = _as_int_sizes(B["n"], "bridges.n")
    B["linear"] = B["linear"].astype(bool)
    phis = sorted({float(x) for x in C["phi_target"]})
    if not phis:
        raise ValueError("analyse: the configuration table is empty")
    ref = min(phis, key=lambda x: abs(x - opt.reference_phi))
    boot = (
        ConfigBootstrap(C["config"], strata=C["phi_target"], n_boot=opt.n_boot, seed=opt.seed)
        if opt.n_boot > 0
        else None
    )
    failures: list[str] = []
    per_phi: dict[float, dict[str, Estimate]] = {}
    data: dict[float, dict[str, Any]] = {}
    profiles: dict[float, tuple[Fit, np.ndarray]] = {}
    counts: dict[str, Any] = {"per_phi": {}}
    steps = tqdm(phis, desc="fits per Phi", disable=not progress, leave=False)
    for phi in steps:
        est: dict[str, Estimate] = {}
        d: dict[str, Any] = {}
        bb = _subset(B, np.isclose(B["phi_target"].astype(float), phi))
        cc = _subset(C, np.isclose(C["phi_target"].astype(float), phi))
        lin = _subset(bb, bb["linear"])
        counts["per_phi"][phi] = {
            "configurations": int(cc["config"].size),
            "bridges": int(bb["n"].size),
            "linear": int(lin["n"].size),
            "complex": int(bb["n"].size - lin["n"].size),
        }
        if "path_like" in bb:
            counts["per_phi"][phi]["linear_vs_path_like_disagree"] = int(
                np.sum(bb["linear"] != bb["path_like"].astype(bool))
            )
        # fexp [figflin]
        e, f, _ = _try(
            "p_lsq",
            lambda t: fit_geometric_lsq(
                t["n"], n_min=opt.linear_n_min, n_max=opt.linear_n_max, min_count=opt.lsq_min_count
            ),
            lin,
            boot,
            failures,
            names={"p": "p", "alpha": "alpha"},
        )
        est.update(e)
        d["flin_lsq"] = f
        e, f, _ = _try(
            "p_mle",
            lambda t: fit_geometric_mle(t["n"], n_min=opt.linear_n_min, n_max=opt.linear_n_max),
            lin,
            boot,
            failures,
            names={"p": "p_mle", "alpha": "alpha_mle"},
        )
        est.update(e)
        d["flin_mle"] = f
        d["flin_hist"] = size_histogram(lin["n"], 1)
        # fpower [figfall]
        est.update(_power_law_fits(bb, boot, failures, opt, d, ""))
        d["fall_hist"] = size_histogram(bb["n"], 1)
        # nudef [figrlin, figrall]
        e, f, _ = _try(
            "nu_lin",
            lambda t: fit_diameter_exponent(
                t["n"],
                t["end_to_end"],
                offset=opt.nu_lin_offset,
                n_min=2,
                min_count=opt.nu_min_count,
            ),
            lin,
            boot,
            failures,
            names={"nu": "nu_lin"},
        )
        est.update(e)
        d["rlin"] = f
        e, f, _ = _try(
            "nu_all",
            lambda t: fit_diameter_exponent(
                t["n"],
                t["end_to_end"],
                offset=0,
                n_min=opt.nu_all_n_min,
                min_count=opt.nu_min_count,
            ),
            bb,
            boot,
            failures,
            names={"nu": "nu_all"},
        )
        est.update(e)
        d["rall"] = f
        d["rall_profile"] = size_profile(bb["n"], bb["end_to_end"], min_count=opt.nu_min_count)
        # zed: vertical against horizontal extent of linear bridges [figzed]
        for col, key in (
            ("vertical_extent", "zeta_vertical"),
            ("horizontal_extent", "zeta_horizontal"),
        ):
            e, f, _ = _try(
                key,
                lambda t, col=col: fit_diameter_exponent(
                    t["n"], t[col], offset=opt.nu_lin_offset, n_min=2, min_count=opt.nu_min_count
                ),
                lin,
                boot,
                failures,
                names={"nu": key},
            )
            est.update(e)
            d[key] = f
        # per-n sigma^2 [figgauss, figvar]
        try:
            _, prof, prof_reps = bootstrap_fit(
                lambda t: angle_variance_profile(
                    t["n"], t["theta"], n_min=2, min_count=opt.theta_min_count
                ),
                lin,
                boot,
            )
            profiles[phi] = (prof, prof_reps)
            d["sigma2_profile"] = _profile_arrays(prof, prof_reps, opt.s_offset)
            st = d["sigma2_profile"]
            e, f, _ = _thvar_bootstrap([st], [prof_reps], "stationary", failures, suffix="")
            est.update(e)
            d["thvar_stationary"] = f
            e, f, _ = _thvar_bootstrap([st], [prof_reps], "full", failures, suffix="_full")
            est.update(e)
            d["thvar_full"] = f
        except (FitError, ValueError) as exc:
            failures.append(f"sigma2_profile (Phi={phi}): {exc}")
            for k in ("sigma_eq2", "a", "sigma_eq2_full", "a_full", "sigma0_2_full"):
                est[k] = Estimate.missing(k, str(exc))
        sel = lin["n"] == opt.gauss_n
        if sel.sum() >= 5:
            e, f, _ = _try(
                "sigma2_gauss",
                lambda t: fit_half_gaussian_sin(t["theta"][t["n"] == opt.gauss_n]),
                lin,
                boot,
                failures,
                names={"sigma2": f"sigma2_n{opt.gauss_n}"},
            )
            est.update(e)
            d["gauss"] = f
            d["gauss_theta"] = lin["theta"][sel]
            try:  # the paper's own procedure: histogram / sin(Theta), least squares on the log
                import theory

                th = lin["theta"][sel]
                h = theory.fit_sin_half_gaussian_histogram(th[np.isfinite(th) & (th > 0)])
                est[f"sigma2_n{opt.gauss_n}_hist"] = Estimate(
                    name=f"sigma2_n{opt.gauss_n}_hist",
                    value=h.sigma2,
                    stderr=2 * h.sigma * h.stderr,
                    stderr_analytic=2 * h.sigma * h.stderr,
                    method="theory.fit_sin_half_gaussian_histogram (the paper's procedure)",
                    n_used=int(h.n),
                )
            except ValueError as exc:
                failures.append(f"sigma2_n{opt.gauss_n}_hist (Phi={phi}): {exc}")
        d["moments"] = raw_angle_moments(lin["n"], lin["theta"], min_count=opt.theta_min_count)
        # azimuth, fig8, crossover
        e, f, _ = _try(
            "azimuth",
            lambda t: azimuth_flatness(t["azimuth"], bin_deg=opt.azimuth_bin_deg, theta=t["theta"]),
            lin,
            None,
            failures,
            names={
                "max_rel_dev": "azimuth_max_dev",
                "rms_rel_dev": "azimuth_rms_dev",
                "dipole": "azimuth_dipole",
            },
        )
        if f is not None:
            ray = (
                f"Rayleigh test: z = {f.extra['rayleigh_z']:.3g}, p = {f.extra['rayleigh_p']:.2g}, "
                f"mean direction {f.extra['mean_direction_deg']:.0f} deg; "
                f"{f.extra['undefined']} vertical axes (azimuth undefined) left out"
            )
            e = {k: dataclasses.replace(v, notes=ray) for k, v in e.items()}
        est.update(e)
        d["azimuth"] = f
        try:
            d["fig8"] = base_extension_distributions(
                lin["n"], lin["base_extension"], sizes=opt.fig8_sizes
            )
        except FitError as exc:
            failures.append(f"fig8 (Phi={phi}): {exc}")
        e, f, _ = _try(
            "b_tail",
            lambda t: fit_exponential_tail(
                t["base_extension"] / np.nanmean(t["base_extension"]), x_min=opt.tail_x_min
            ),
            lin,
            boot,
            failures,
            names={"k": "b_tail_rate"},
        )
        est.update(e)
        e, f, _ = _try(
            "complex_dominance",
            lambda t: complex_dominance_size(t["n"], t["linear"], min_count=opt.lsq_min_count),
            bb,
            boot,
            failures,
            names={"n_cross": "complex_dominance_n"},
        )
        est.update(e)
        d["complex_dominance"] = f
        # per-configuration observables
        for col, key in (
            ("Z", "Z"),
            ("phi", "phi"),
            ("fraction_in_bridges", "fraction_in_bridges"),
        ):
            e, _, _ = _try(
                col, lambda t, col=col, key=key: fit_mean(t[col], name=key), cc, boot, failures
            )
            est.update(e)
        if lin["n"].size + (bb["n"].size - lin["n"].size) > 0:
            e, _, _ = _try(
                "linear_fraction",
                lambda t: fit_mean(t["linear"].astype(float), name="linear_fraction"),
                bb,
                boot,
                failures,
            )
            est.update(e)
        per_phi[phi] = est
        data[phi] = d

    # ---- pooled and common fits over every Phi
    head: dict[str, Estimate] = {}
    refd = per_phi[ref]
    for k in (
        "p",
        "alpha",
        "p_mle",
        "alpha_mle",
        "nu_lin",
        "nu_all",
        "zeta_vertical",
        "zeta_horizontal",
        f"sigma2_n{opt.gauss_n}",
        f"sigma2_n{opt.gauss_n}_hist",
        "azimuth_max_dev",
        "azimuth_rms_dev",
        "azimuth_dipole",
        "b_tail_rate",
        "complex_dominance_n",
        "phi",
        "linear_fraction",
    ):
        if k in refd:
            head[k] = refd[k]
    common: dict[str, Any] = {}
    head.update(_power_law_fits(B, boot, failures, opt, common, "_pooled"))
    e, _, _ = _try("Z", lambda t: fit_mean(t["Z"], name="Z"), C, boot, failures)
    head.update(e)
    fr = [per_phi[x].get("fraction_in_bridges") for x in phis]
    fr = [x for x in fr if x is not None and math.isfinite(x.value)]
    head["fraction_in_bridges"] = (
        max(fr, key=lambda x: x.value) if fr else Estimate.missing("fraction_in_bridges", "no data")
    )
    if profiles:
        ph = sorted(profiles)
        arrays = [data[x]["sigma2_profile"] for x in ph]
        reps = [profiles[x][1] for x in ph]
        for form, suffix in (("stationary", ""), ("full", "_full")):
            e, f, _ = _thvar_bootstrap(arrays, reps, form, failures, suffix=suffix)
            head.update(e)
            common[f"thvar_{form}"] = f
        common["thvar_phis"] = ph
        # the map n -> s is not stated in the paper: the stationary fit with s = n too
        alt_off = 0.0 if opt.s_offset != 0 else 1.0
        alt = [dict(a, s=s_of_n(a["n"], s_offset=alt_off)) for a in arrays]
        e, f, _ = _thvar_bootstrap(alt, reps, "stationary", failures, suffix="_alt_s")
        head.update(
            {
                k: dataclasses.replace(
                    v, notes=f"s = n - {alt_off:g} instead of n - {opt.s_offset:g}"
                )
                for k, v in e.items()
            }
        )
        common["thvar_stationary_alt_s"] = f
    else:
        for k in ("sigma_eq2", "a", "sigma_eq2_full", "a_full", "sigma0_2_full"):
            head[k] = Estimate.missing(k, "no sigma^2(n) profile (too few linear bridges)")
    for k in ("nu_lin",):
        if k in head and math.isfinite(head[k].value) and head[k].value != 0:
            v, se = head[k].value, head[k].stderr
            head["D_lin"] = dataclasses.replace(
                head[k],
                name="D_lin",
                value=1.0 / v,
                stderr=se / v**2,
                stderr_analytic=head[k].stderr_analytic / v**2,
                stderr_bootstrap=head[k].stderr_bootstrap / v**2,
            )
    # the nonlinear model at the reference Phi (no bootstrap: analytic errors only)
    if opt.nonlinear:
        lr = _subset(B, np.isclose(B["phi_target"].astype(float), ref) & B["linear"])
        for linear_only, key in ((False, "nonlinear"), (True, "nonlinear_b0")):
            try:
                f = fit_nonlinear_moments(
                    lr["n"],
                    lr["theta"],
                    s_offset=opt.s_offset,
                    min_count=opt.theta_min_count,
                    linear=linear_only,
                )
                data[ref][key] = f
                if not linear_only:
                    head["nonlinear_b"] = Estimate(
                        name="nonlinear_b",
                        value=f.params["b"],
                        stderr=f.stderr["b"],
                        method=f.method,
                        quality=f.quality,
                        poor_fit=f.quality.is_poor(),
                        n_used=f.n_used,
                        stderr_analytic=f.stderr["b"],
                    )
            except (FitError, ValueError) as exc:
                failures.append(f"{key}: {exc}")
        if "nonlinear_b" not in head:
            head["nonlinear_b"] = Estimate.missing("nonlinear_b", "nonlinear fit failed")
    counts["failures"] = failures
    counts["configurations"] = int(C["config"].size)
    counts["bridges"] = int(B["n"].size)
    return Analysis(
        estimates=head,
        per_phi=per_phi,
        data=data,
        common=common,
        counts=counts,
        reference_phi=ref,
        options=opt,
    )


def _profile_arrays(prof: Fit, reps: np.ndarray, s_offset: float) -> dict[str, np.ndarray]:
    keys = list(prof.params)
    n = np.array([int(k.split("_")[1]) for k in keys])
    val = np.array([prof.params[k] for k in keys])
    se_a = np.array([prof.stderr[k] for k in keys])
    if reps.size:
        se_b = np.array(
            [
                np.std(c[np.isfinite(c)], ddof=1) if np.isfinite(c).sum() > 1 else np.nan
                for c in reps.T
            ]
        )
    else:
        se_b = np.full(n.size, np.nan)
    se = np.where(np.isfinite(se_b) & (se_b > 0), se_b, se_a)
    return {"n": n, "s": s_of_n(n, s_offset=s_offset), "sigma2": val, "se": se, "se_analytic": se_a}


def _thvar_bootstrap(
    arrays: Sequence[Mapping[str, np.ndarray]],
    reps: Sequence[np.ndarray],
    form: str,
    failures: list[str],
    *,
    suffix: str,
) -> tuple[dict[str, Estimate], Fit | None, np.ndarray | None]:
    """Thvar fit to the concatenated profiles and to each bootstrap replicate (fixed weights)."""
    s = np.concatenate([a["s"] for a in arrays])
    y = np.concatenate([a["sigma2"] for a in arrays])
    se = np.concatenate([a["se"] for a in arrays])
    names = {"sigma_eq2": f"sigma_eq2{suffix}", "a": f"a{suffix}", "sigma0_2": f"sigma0_2{suffix}"}
    try:
        fit = fit_thvar(s, y, se, form=form)
    except FitError as exc:
        failures.append(f"thvar {form}: {exc}")
        keys = ["sigma_eq2", "a"] + (["sigma0_2"] if form == "full" else [])
        return {names[k]: Estimate.missing(names[k], str(exc)) for k in keys}, None, None
    nb = min((r.shape[0] for r in reps), default=0)
    out = np.full((nb, len(fit.params)), np.nan)
    p0 = dict(fit.params)
    for b in range(nb):
        yb = np.concatenate([r[b] for r in reps])
        try:
            fb = fit_thvar(s, yb, se, form=form, p0=p0)
            out[b] = list(fb.params.values())
        except (FitError, ValueError):
            pass
    est = _estimates_from(fit, out)
    return {names[k]: dataclasses.replace(v, name=names[k]) for k, v in est.items()}, fit, out
