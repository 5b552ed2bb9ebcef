"""Estimators with uncertainties for the bridge statistics of the paper.

Every estimator here is a pure function of numpy arrays that returns a `Fit`: its
parameters, analytic standard errors (Fisher information or the least-squares
covariance), the fit quality (chi^2 / dof with its p-value) and a `poor_fit` flag.
`ConfigBootstrap` resamples **configurations** with replacement (bridges of one
configuration are correlated, so they are resampled together; stratified by volume
fraction when several are analysed together) and `bootstrap_fit` turns a `Fit` and
its bootstrap replicates into `Estimate`s, whose ``stderr`` is the bootstrap standard
deviation (the analytic one is kept beside it).

Estimators (paper's figure labels in brackets):

- `fit_geometric_mle`, `fit_geometric_lsq`: the length law `fexp`
  f_n = (1 - p) p^n of linear bridges [figflin];
- `fit_power_mle`, `fit_power_lsq`: the size law `fpower` f_n ~ n^-tau of all
  bridges [figfall];
- `fit_diameter_exponent`: R_n ~ n^nu, `nudef` [figrlin: against n - 1; figrall:
  against n for n > 5], also used for the vertical / horizontal extents (`zed`);
- `fit_half_gaussian_sin`: sigma^2 of the half-Gaussian after dividing out the
  sin(Theta) Jacobian [figgauss]; `angle_variance_profile` does it per n;
- `fit_thvar`: sigma_eq^2, a (and sigma_0^2) from <Theta^2>(n) with `Thvar`
  (stationary term or the full form) [figvar];
- `azimuth_flatness`: deviation per 5-degree bin and a chi^2 test;
- `base_extension_distributions`, `fit_exponential_tail`: fig8;
- `complex_dominance_size`: the size from which complex bridges dominate;
- `fit_mean`: a per-configuration mean (Z, Phi, fraction of spheres in bridges);
- `fit_nonlinear_moments`: the nonlinear model (b != 0) on the moments of Theta(n)
  [fignonlin, beyond the paper].

`validation.analysis.analyse` runs them all on a bridge catalogue.

The formulas of the model (`Thvar`, the sin-times-half-Gaussian law) come from
`theory`; nothing here re-implements them.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import optimize, special, stats

#: chi^2 p-value under which a fit is flagged as poor (reported, never hidden)
POOR_FIT_P_VALUE = 1e-3


class FitError(ValueError):
    """An estimator could not run on the data given (too few points, degenerate data)."""


# --------------------------------------------------------------------------- results


@dataclasses.dataclass(frozen=True)
class Quality:
    """Goodness of fit: chi^2 (or a stated statistic), its degrees of freedom and p-value."""

    statistic: str
    chi2: float
    dof: int
    p_value: float

    @property
    def reduced(self) -> float:
        """chi^2 / dof (nan where dof <= 0)."""
        return self.chi2 / self.dof if self.dof > 0 else float("nan")

    def is_poor(self, threshold: float = POOR_FIT_P_VALUE) -> bool:
        return bool(np.isfinite(self.p_value) and self.p_value < threshold)

    def to_dict(self) -> dict[str, Any]:
        return {
            "statistic": self.statistic,
            "chi2": _f(self.chi2),
            "dof": int(self.dof),
            "chi2_per_dof": _f(self.reduced),
            "p_value": _f(self.p_value),
        }


def _f(x: Any) -> float | None:
    """JSON-friendly float (None for nan/inf)."""
    x = float(x)
    return x if math.isfinite(x) else None


@dataclasses.dataclass(frozen=True)
class Fit:
    """One estimator's result on one data set.

    - `params`: fitted values by name.
    - `stderr`: analytic standard errors by name (Fisher information / covariance).
    - `quality`: goodness of fit.
    - `n_used`: samples (or points) the fit used.
    - `method`: what was done, in words (truncation, range, weights).
    - `extra`: anything the figures need (histograms, fitted curve inputs).
    """

    params: dict[str, float]
    stderr: dict[str, float]
    quality: Quality
    n_used: int
    method: str
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class Estimate:
    """A number with its uncertainty and fit quality, as it goes into the table.

    ``stderr`` is the bootstrap standard error over configurations where a bootstrap
    was run (``stderr_bootstrap``), else the analytic one (``stderr_analytic``).
    ``n_boot_failed`` counts bootstrap replicates on which the estimator failed.
    ``poor_fit`` is set when the chi^2 p-value is below `POOR_FIT_P_VALUE`.
    """

    name: str
    value: float
    stderr: float
    method: str
    quality: Quality | None = None
    poor_fit: bool = False
    n_used: int = 0
    stderr_analytic: float = float("nan")
    stderr_bootstrap: float = float("nan")
    n_boot: int = 0
    n_boot_failed: int = 0
    notes: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "value": _f(self.value),
            "stderr": _f(self.stderr),
            "stderr_analytic": _f(self.stderr_analytic),
            "stderr_bootstrap": _f(self.stderr_bootstrap),
            "n_boot": int(self.n_boot),
            "n_boot_failed": int(self.n_boot_failed),
            "method": self.method,
            "quality": self.quality.to_dict() if self.quality is not None else None,
            "poor_fit": bool(self.poor_fit),
            "n_used": int(self.n_used),
            "notes": self.notes,
        }

    @classmethod
    def missing(cls, name: str, reason: str) -> Estimate:
        """An estimate that could not be made, with the reason (reported, not hidden)."""
        return cls(name=name, value=float("nan"), stderr=float("nan"), method="", notes=reason)


# --------------------------------------------------------------------------- bootstrap


class ConfigBootstrap:
    """Bootstrap over configurations: resample configurations with replacement.

    Draws are made once at construction (``n_boot`` replicates, numpy Generator from
    ``seed``), so every estimator using the same object sees the same resamples and
    joint quantities (a common fit across volume fractions) stay coherent. With
    ``strata`` (one label per configuration, e.g. the target Phi) configurations are
    resampled within each stratum, keeping the number per stratum fixed.

    **Arguments:**

    - `configs`: the configuration labels (unique).
    - `strata`: optional stratum label per configuration.
    - `n_boot`: number of replicates B (0 disables the bootstrap).
    - `seed`: seed of the numpy Generator.
    """

    def __init__(
        self,
        configs: Sequence[Any] | np.ndarray,
        *,
        strata: Sequence[Any] | np.ndarray | None = None,
        n_boot: int = 200,
        seed: int = 0,
    ) -> None:
        configs = np.asarray(configs)
        if configs.ndim != 1 or configs.size == 0:
            raise ValueError("ConfigBootstrap: configs must be a non-empty 1-D sequence")
        if np.unique(configs).size != configs.size:
            raise ValueError("ConfigBootstrap: configs must be unique labels")
        if int(n_boot) < 0:
            raise ValueError(f"ConfigBootstrap: n_boot must be >= 0, got {n_boot}")
        if strata is None:
            strata = np.zeros(configs.size, dtype=np.int64)
        strata = np.asarray(strata)
        if strata.shape != configs.shape:
            raise ValueError("ConfigBootstrap: strata must have one label per configuration")
        self.configs = configs
        self.strata = strata
        self.n_boot = int(n_boot)
        self.seed = int(seed)
        rng = np.random.default_rng(seed)
        groups = [configs[strata == s] for s in np.unique(strata)]
        self.draws: list[np.ndarray] = [
            np.concatenate([rng.choice(g, size=g.size, replace=True) for g in groups])
            for _ in range(self.n_boot)
        ]

    def row_indices(self, row_configs: np.ndarray) -> list[np.ndarray]:
        """For a table whose rows carry configuration labels, the row indices of each replicate.

        A configuration drawn k times contributes its rows k times; rows whose
        configuration is not among ``configs`` never appear.
        """
        row_configs = np.asarray(row_configs)
        order = np.argsort(row_configs, kind="stable")
        sorted_labels = row_configs[order]
        out = []
        for draw in self.draws:
            starts = np.searchsorted(sorted_labels, draw, side="left")
            stops = np.searchsorted(sorted_labels, draw, side="right")
            counts = stops - starts
            total = int(counts.sum())
            if total == 0:
                out.append(np.zeros(0, dtype=np.int64))
                continue
            offsets = np.cumsum(counts) - counts
            idx = np.repeat(starts - offsets, counts) + np.arange(total)
            out.append(order[idx])
        return out


def bootstrap_fit(
    fitter: Callable[[Mapping[str, np.ndarray]], Fit],
    data: Mapping[str, np.ndarray],
    boot: ConfigBootstrap | None,
    *,
    config_key: str = "config",
    names: Mapping[str, str] | None = None,
    notes: str = "",
) -> tuple[dict[str, Estimate], Fit, np.ndarray]:
    """Run ``fitter`` on ``data`` and on each bootstrap replicate of its configurations.

    ``data`` maps column names to equal-length arrays, one of them (``config_key``)
    the configuration label of each row. Returns the estimates by parameter name
    (renamed through ``names``), the full-data `Fit`, and the replicate values, shape
    ``(B, n_params)`` with nan where the estimator failed on a replicate (counted in
    ``n_boot_failed``). The bootstrap standard error is the sample standard deviation
    (ddof = 1) of the successful replicates.
    """
    fit = fitter(data)
    keys = list(fit.params)
    reps = np.full((0 if boot is None else boot.n_boot, len(keys)), np.nan)
    if boot is not None and boot.n_boot > 0:
        rows = boot.row_indices(np.asarray(data[config_key]))
        for b, idx in enumerate(rows):
            sub = {k: np.asarray(v)[idx] for k, v in data.items()}
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    rf = fitter(sub)
                reps[b] = [rf.params.get(k, np.nan) for k in keys]
            except (FitError, ValueError, RuntimeError, FloatingPointError):
                pass
    return _estimates_from(fit, reps, names=names, notes=notes), fit, reps


def _estimates_from(
    fit: Fit, reps: np.ndarray, *, names: Mapping[str, str] | None = None, notes: str = ""
) -> dict[str, Estimate]:
    out = {}
    for j, k in enumerate(fit.params):
        col = reps[:, j] if reps.size else np.zeros(0)
        ok = col[np.isfinite(col)]
        se_b = float(np.std(ok, ddof=1)) if ok.size >= 2 else float("nan")
        se_a = float(fit.stderr.get(k, np.nan))
        name = (names or {}).get(k, k)
        out[name] = Estimate(
            name=name,
            value=float(fit.params[k]),
            stderr=se_b if np.isfinite(se_b) else se_a,
            method=fit.method,
            quality=fit.quality,
            poor_fit=fit.quality.is_poor(),
            n_used=fit.n_used,
            stderr_analytic=se_a,
            stderr_bootstrap=se_b,
            n_boot=int(reps.shape[0]),
            n_boot_failed=int(reps.shape[0] - ok.size),
            notes=notes,
        )
    return out


# --------------------------------------------------------------------------- helpers


def _as_int_sizes(n: Any, name: str = "n") -> np.ndarray:
    arr = np.asarray(n)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array of bridge sizes")
    if arr.size and not np.all(np.isfinite(arr.astype(np.float64))):
        raise ValueError(f"{name} contains NaN or inf")
    out = arr.astype(np.int64)
    if arr.size and np.any(out != arr):
        raise ValueError(f"{name} must hold integer sizes")
    return out


def pooled_chi2(
    observed: np.ndarray, expected: np.ndarray, *, n_params: int, min_expected: float = 5.0
) -> Quality:
    """Pearson chi^2 of counts, adjacent bins pooled (left to right) until each expects >= 5.

    dof = (pooled bins) - 1 - n_params (the total is fixed by the normalisation).
    """
    observed = np.asarray(observed, dtype=np.float64)
    expected = np.asarray(expected, dtype=np.float64)
    obs_p, exp_p = [], []
    o_acc = e_acc = 0.0
    for o, e in zip(observed, expected, strict=True):
        o_acc += o
        e_acc += e
        if e_acc >= min_expected:
            obs_p.append(o_acc)
            exp_p.append(e_acc)
            o_acc = e_acc = 0.0
    if e_acc > 0 or o_acc > 0:
        if exp_p:
            obs_p[-1] += o_acc
            exp_p[-1] += e_acc
        else:
            obs_p.append(o_acc)
            exp_p.append(e_acc)
    obs_p = np.array(obs_p)
    exp_p = np.array(exp_p)
    dof = len(obs_p) - 1 - n_params
    chi2 = float(np.sum((obs_p - exp_p) ** 2 / np.where(exp_p > 0, exp_p, np.inf)))
    p = float(stats.chi2.sf(chi2, dof)) if dof > 0 else float("nan")
    return Quality(f"Pearson chi2 (pooled bins, expected >= {min_expected:g})", chi2, dof, p)


def _lsq_quality(resid_over_sigma: np.ndarray, n_params: int) -> Quality:
    chi2 = float(np.sum(resid_over_sigma**2))
    dof = resid_over_sigma.size - n_params
    p = float(stats.chi2.sf(chi2, dof)) if dof > 0 else float("nan")
    return Quality("weighted least-squares chi2", chi2, dof, p)


def _weighted_line(x: np.ndarray, y: np.ndarray, sy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted straight-line fit y = c0 + c1 x; returns (coef, cov) with absolute sigmas."""
    w = 1.0 / sy**2
    A = np.stack([np.ones_like(x), x], axis=1)
    cov = np.linalg.inv(A.T @ (A * w[:, None]))
    coef = cov @ (A.T @ (w * y))
    return coef, cov


def size_histogram(n: np.ndarray, n_min: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Counts of each size from ``n_min`` to max(n): (sizes, counts)."""
    n = _as_int_sizes(n)
    if n.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    top = max(int(n.max()), n_min)
    sizes = np.arange(n_min, top + 1)
    counts = np.bincount(n[n >= n_min] - n_min, minlength=sizes.size)
    return sizes, counts


# --------------------------------------------------------------------------- fexp [figflin]


def _geom_loglike(p: float, n: np.ndarray, n_min: int, n_max: int | None) -> float:
    # P(n) = p^n / sum_{k=n_min}^{n_max} p^k  (the (1 - p) of fexp cancels in the truncation)
    if n_max is None:
        log_norm = n_min * math.log(p) - math.log1p(-p)
    else:
        log_norm = n_min * math.log(p) + math.log(-math.expm1((n_max - n_min + 1) * math.log(p)))
        log_norm -= math.log1p(-p)
    return float(np.sum(n) * math.log(p) - n.size * log_norm)


def _geom_pmf(sizes: np.ndarray, p: float, n_min: int, n_max: int | None) -> np.ndarray:
    w = p ** (sizes - n_min) * (1.0 - p)
    if n_max is not None:
        w = w / (1.0 - p ** (n_max - n_min + 1))
    return w


def fit_geometric_mle(n: Any, *, n_min: int = 2, n_max: int | None = None) -> Fit:
    """Maximum likelihood p of `fexp`, f_n = (1 - p) p^n, truncated to n in [n_min, n_max].

    Linear bridges have n >= 2, so the law is used conditioned on n in
    ``[n_min, n_max]`` (``n_max=None``: no upper cut): P(n) = p^n / sum_k p^k. Only
    sizes in that range are used (the others are counted in ``extra['n_excluded']``).
    Without an upper cut the MLE is closed form, p = m / (1 + m) with m the mean of
    n - n_min; with one it is found by bounded scalar minimisation. The analytic
    standard error is the inverse observed Fisher information (numerical second
    derivative). Quality: Pearson chi^2 of the counts per n (pooled).
    """
    n = _as_int_sizes(n)
    if n_max is not None and n_max <= n_min:
        raise ValueError(f"fit_geometric_mle: n_max ({n_max}) must exceed n_min ({n_min})")
    inside = (n >= n_min) & (True if n_max is None else n <= n_max)
    x = n[inside]
    if x.size < 5:
        raise FitError(f"fit_geometric_mle: {x.size} sizes in range (need >= 5)")
    m = float(np.mean(x - n_min))
    if m <= 0:
        raise FitError("fit_geometric_mle: every size equals n_min; p is 0")
    if n_max is None:
        p_hat = m / (1.0 + m)
    else:
        res = optimize.minimize_scalar(
            lambda q: -_geom_loglike(q, x, n_min, n_max),
            bounds=(1e-9, 1 - 1e-9),
            method="bounded",
            options={"xatol": 1e-12},
        )
        p_hat = float(res.x)
    h = 1e-5 * min(p_hat, 1 - p_hat)
    ll = lambda q: _geom_loglike(q, x, n_min, n_max)
    d2 = (ll(p_hat + h) - 2 * ll(p_hat) + ll(p_hat - h)) / h**2
    se = math.sqrt(-1.0 / d2) if d2 < 0 else float("nan")
    sizes, counts = size_histogram(x, n_min)
    top = sizes[-1] if n_max is None else n_max
    sizes_all = np.arange(n_min, top + 1)
    counts_all = np.zeros(sizes_all.size)
    counts_all[: counts.size] = counts
    expected = x.size * _geom_pmf(sizes_all, p_hat, n_min, n_max)
    if n_max is None:  # the open tail beyond the largest size observed goes into the last bin
        expected[-1] += x.size * p_hat ** (sizes_all[-1] + 1 - n_min)
    q = pooled_chi2(counts_all, expected, n_params=1)
    cut = f"[{n_min}, {n_max if n_max is not None else 'inf'}]"
    return Fit(
        params={"p": p_hat, "alpha": -math.log(p_hat)},
        stderr={"p": se, "alpha": se / p_hat},
        quality=q,
        n_used=int(x.size),
        method=f"truncated geometric MLE, n in {cut}",
        extra={"n_excluded": int(n.size - x.size), "n_min": n_min, "n_max": n_max},
    )


def _log_frequencies(
    n: Any, name: str, n_min: int, n_max: int | None, min_count: int, weighted: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sizes in ``[n_min, n_max]`` with ``count >= min_count``, log f_n = log(count_n / total)
    and its Poisson error 1/sqrt(count_n) (ones when not ``weighted``): the points of the
    paper's least-squares fits (figflin, figfall)."""
    n = _as_int_sizes(n)
    if n.size == 0:
        raise FitError(f"{name}: no bridges")
    sizes, counts = size_histogram(n, 1)
    sel = (sizes >= n_min) & (counts >= max(min_count, 1))
    if n_max is not None:
        sel &= sizes <= n_max
    if sel.sum() < 3:
        raise FitError(f"{name}: {int(sel.sum())} populated sizes in range (need 3)")
    y = np.log(counts[sel] / n.size)
    sy = 1.0 / np.sqrt(counts[sel]) if weighted else np.ones_like(y)
    return sizes[sel], y, sy


def fit_geometric_lsq(
    n: Any, *, n_min: int = 2, n_max: int | None = 12, min_count: int = 1, weighted: bool = True
) -> Fit:
    """The paper's least squares on log f_n against n (figflin): slope = ln p.

    f_n = count_n / (number of linear bridges); only sizes in ``[n_min, n_max]`` with
    at least ``min_count`` bridges enter (empty bins cannot be logged: a bias the MLE
    does not have). ``weighted``: Poisson weights, sigma(log f_n) = 1/sqrt(count_n)
    (the paper does not say; unweighted gives its plain least squares, with the
    residual scatter as error). Quality: chi^2 of the weighted fit.
    """
    sizes, y, sy = _log_frequencies(n, "fit_geometric_lsq", n_min, n_max, min_count, weighted)
    x = sizes.astype(np.float64)
    coef, cov = _weighted_line(x, y, sy)
    resid = (y - coef[0] - coef[1] * x) / sy
    q = _lsq_quality(resid, 2)
    if not weighted and q.dof > 0:
        cov = cov * q.chi2 / q.dof
        q = Quality("unweighted least squares (residual variance)", q.chi2, q.dof, float("nan"))
    p = math.exp(coef[1])
    se_slope = math.sqrt(cov[1, 1])
    return Fit(
        params={"p": p, "alpha": -coef[1]},
        stderr={"p": p * se_slope, "alpha": se_slope},
        quality=q,
        n_used=int(sizes.size),
        method=(
            f"least squares of log f_n on n, n in [{n_min}, {n_max}], count >= {min_count}, "
            + ("Poisson weights" if weighted else "unweighted")
        ),
        extra={"sizes": x, "f": np.exp(y), "intercept": coef[0], "slope": coef[1]},
    )


# --------------------------------------------------------------------------- fpower [figfall]


def _power_log_norm(tau: float, n_min: int, n_max: int | None) -> float:
    z = special.zeta(tau, n_min)
    if n_max is not None:
        z = z - special.zeta(tau, n_max + 1)
    return math.log(z)


def fit_power_mle(
    n: Any,
    *,
    n_min: int = 2,
    n_max: int | None = None,
    tau_bounds: tuple[float, float] = (1.01, 6.0),
) -> Fit:
    """Discrete maximum likelihood tau of `fpower`, f_n ~ n^-tau, for n >= n_min.

    P(n) = n^-tau / zeta(tau, n_min) with the Hurwitz zeta (scipy.special.zeta);
    with ``n_max`` the normalisation is zeta(tau, n_min) - zeta(tau, n_max + 1) and
    tau <= 1 is allowed (lower bound then 0.01). Bounded scalar maximisation in
    ``tau_bounds``; analytic standard error from the observed Fisher information.
    Quality: Pearson chi^2 of the counts in logarithmically growing pooled bins.
    """
    n = _as_int_sizes(n)
    if n_min < 1:
        raise ValueError(f"fit_power_mle: n_min must be >= 1, got {n_min}")
    inside = (n >= n_min) & (True if n_max is None else n <= n_max)
    x = n[inside]
    if x.size < 5:
        raise FitError(f"fit_power_mle: {x.size} sizes in range (need >= 5)")
    if np.all(x == n_min):
        raise FitError("fit_power_mle: every size equals n_min; tau is infinite")
    lo, hi = tau_bounds
    if n_max is not None:
        lo = min(lo, 0.01)
    slog = float(np.sum(np.log(x)))
    nll = lambda t: t * slog + x.size * _power_log_norm(t, n_min, n_max)
    res = optimize.minimize_scalar(nll, bounds=(lo, hi), method="bounded", options={"xatol": 1e-10})
    tau = float(res.x)
    at_bound = min(tau - lo, hi - tau) < 1e-4
    h = 1e-4
    d2 = (nll(tau + h) - 2 * nll(tau) + nll(tau - h)) / h**2
    se = math.sqrt(1.0 / d2) if d2 > 0 else float("nan")
    top = int(x.max()) if n_max is None else n_max
    sizes = np.arange(n_min, top + 1)
    counts = np.bincount(x - n_min, minlength=sizes.size)[: sizes.size].astype(np.float64)
    norm = math.exp(_power_log_norm(tau, n_min, n_max))
    expected = x.size * sizes.astype(np.float64) ** (-tau) / norm
    if n_max is None:
        expected[-1] += x.size * special.zeta(tau, top + 1) / norm
    q = pooled_chi2(counts, expected, n_params=1)
    return Fit(
        params={"tau": tau},
        stderr={"tau": se},
        quality=q,
        n_used=int(x.size),
        method=(
            f"discrete power-law MLE (Hurwitz zeta), n in [{n_min}, "
            f"{n_max if n_max is not None else 'inf'}]" + (" [AT BOUND]" if at_bound else "")
        ),
        extra={"n_min": n_min, "n_max": n_max, "at_bound": at_bound},
    )


def fit_power_lsq(
    n: Any, *, n_min: int = 2, n_max: int | None = None, min_count: int = 1, weighted: bool = True
) -> Fit:
    """The paper's log-log least squares of f_n against n (figfall): slope = -tau.

    f_n = count_n / total over every size n >= 1 present; sizes in ``[n_min, n_max]``
    with ``count >= min_count`` enter, Poisson weights 1/sqrt(count) on log f_n when
    ``weighted``. Empty sizes are dropped, which biases the slope at large n where
    counts are O(1): use `fit_power_mle` for the unbiased estimate.
    """
    sizes, y, sy = _log_frequencies(n, "fit_power_lsq", n_min, n_max, min_count, weighted)
    x = np.log(sizes.astype(np.float64))
    coef, cov = _weighted_line(x, y, sy)
    resid = (y - coef[0] - coef[1] * x) / sy
    q = _lsq_quality(resid, 2)
    if not weighted and q.dof > 0:
        cov = cov * q.chi2 / q.dof
        q = Quality("unweighted least squares (residual variance)", q.chi2, q.dof, float("nan"))
    return Fit(
        params={"tau": -coef[1]},
        stderr={"tau": math.sqrt(cov[1, 1])},
        quality=q,
        n_used=int(sizes.size),
        method=(
            f"log-log least squares of f_n, n in [{n_min}, {n_max}], count >= {min_count}, "
            + ("Poisson weights" if weighted else "unweighted")
        ),
        extra={"sizes": sizes, "f": np.exp(y), "intercept": coef[0], "slope": coef[1]},
    )


# ------------------------------------------------------------------- nudef [figrlin, figrall]


def size_profile(
    n: Any,
    values: Any,
    *,
    power: int = 2,
    n_min: int = 1,
    n_max: int | None = None,
    min_count: int = 2,
) -> dict[str, np.ndarray]:
    """Per size n: count, mean of values^power and its standard error (sample std / sqrt(count))."""
    n = _as_int_sizes(n)
    v = np.asarray(values, dtype=np.float64)
    if v.shape != n.shape:
        raise ValueError("size_profile: n and values must have the same length")
    good = np.isfinite(v)
    n, v = n[good], v[good]
    out_n, out_c, out_m, out_s = [], [], [], []
    if n.size:
        top = int(n.max()) if n_max is None else n_max
        for k in range(n_min, top + 1):
            w = v[n == k] ** power
            if w.size >= min_count:
                out_n.append(k)
                out_c.append(w.size)
                out_m.append(w.mean())
                out_s.append(w.std(ddof=1) / math.sqrt(w.size))
    return {
        "n": np.array(out_n, dtype=np.int64),
        "count": np.array(out_c, dtype=np.int64),
        "mean": np.array(out_m),
        "se": np.array(out_s),
    }


def fit_diameter_exponent(
    n: Any,
    distance: Any,
    *,
    offset: int = 0,
    n_min: int = 2,
    n_max: int | None = None,
    min_count: int = 5,
) -> Fit:
    """Exponent nu of `nudef`, R_n ~ (n - offset)^nu, by weighted log-log least squares.

    R_n^2 is the mean of ``distance``^2 over bridges of size n (the paper's diameter:
    mean squared end-to-end distance). figrlin: linear bridges against n - 1 (the
    number of mutually stabilising bonds): ``offset=1``; figrall: all bridges against
    n for n > 5: ``offset=0, n_min=6``. Sizes with fewer than ``min_count`` bridges
    are dropped. sigma(log R_n) = se(R_n^2) / (2 R_n^2) (delta method). Also used for
    the vertical and horizontal extents (`zed`: Z_n ~ n^{1/2}).
    """
    prof = size_profile(n, distance, power=2, n_min=n_min, n_max=n_max, min_count=min_count)
    keep = (prof["n"] - offset > 0) & (prof["mean"] > 0) & (prof["se"] > 0)
    if keep.sum() < 3:
        raise FitError(
            f"fit_diameter_exponent: {int(keep.sum())} sizes with >= {min_count} bridges "
            f"in range (need 3)"
        )
    x = np.log((prof["n"][keep] - offset).astype(np.float64))
    r2 = prof["mean"][keep]
    y = 0.5 * np.log(r2)
    sy = prof["se"][keep] / (2.0 * r2)
    coef, cov = _weighted_line(x, y, sy)
    q = _lsq_quality((y - coef[0] - coef[1] * x) / sy, 2)
    return Fit(
        params={"nu": coef[1]},
        stderr={"nu": math.sqrt(cov[1, 1])},
        quality=q,
        n_used=int(keep.sum()),
        method=(
            f"weighted log-log least squares of R_n against n - {offset}, n in "
            f"[{n_min}, {n_max}], >= {min_count} bridges per size"
        ),
        extra={
            "n": prof["n"][keep],
            "R": np.sqrt(r2),
            "R_se": prof["se"][keep] / (2.0 * np.sqrt(r2)),
            "offset": offset,
            "prefactor": math.exp(coef[0]),
        },
    )


# --------------------------------------------------------------------------- figgauss


def fit_half_gaussian_sin(theta: Any, *, n_bins: int = 18, upper: float = math.pi / 2) -> Fit:
    """sigma^2 of the half-Gaussian in Theta after dividing out the sin(Theta) Jacobian (figgauss).

    The measured 3-D angle is given the density sin(Theta) exp(-Theta^2 / 2 sigma^2) / Z
    on (0, upper] (theory.sin_half_gaussian_pdf; upper = pi/2 by default, the largest
    angle between an undirected axis and the vertical); sigma by maximum likelihood
    (theory.fit_sin_half_gaussian_mle), se(sigma^2) = 2 sigma se(sigma). Angles equal
    to 0 cannot enter the likelihood and are dropped (counted in ``extra``). Quality:
    Pearson chi^2 of ``n_bins`` equal bins on (0, upper] (5 degrees for 18 bins)
    against the fitted law, pooled. In the model sigma^2 = <Theta^2>, the quantity of
    `Thvar`.
    """
    import theory

    th = np.asarray(theta, dtype=np.float64)
    th = th[np.isfinite(th)]
    if np.any(th < 0) or np.any(th > upper):
        raise ValueError(f"fit_half_gaussian_sin: theta must lie in [0, {upper:.4g}] (radians)")
    zeros = int(np.sum(th == 0))
    th = th[th > 0]
    if th.size < 5:
        raise FitError(f"fit_half_gaussian_sin: {th.size} angles (need >= 5)")
    res = theory.fit_sin_half_gaussian_mle(th, upper=upper)
    sigma2 = float(res.sigma) ** 2
    se = 2.0 * float(res.sigma) * float(res.stderr)
    edges = np.linspace(0.0, upper, n_bins + 1)
    counts, _ = np.histogram(th, bins=edges)
    cdf = np.asarray(theory.sin_half_gaussian_cdf(edges, res.sigma, upper=upper), dtype=float)
    expected = th.size * np.diff(cdf)
    q = pooled_chi2(counts, expected, n_params=1)
    return Fit(
        params={"sigma2": sigma2},
        stderr={"sigma2": se},
        quality=q,
        n_used=int(th.size),
        method="MLE of the sin(Theta) x half-Gaussian law (theory.fit_sin_half_gaussian_mle)",
        extra={"edges": edges, "counts": counts, "zeros_dropped": zeros, "upper": upper},
    )


def angle_variance_profile(
    n: Any, theta: Any, *, n_min: int = 2, n_max: int | None = None, min_count: int = 20
) -> Fit:
    """Per linear-bridge size n, sigma^2(n) of the sin-corrected half-Gaussian (the figvar data).

    Parameters are named ``sigma2_<n>``; sizes with fewer than ``min_count`` bridges
    are left out. Quality: the sum of the per-n chi^2 (and dof).
    """
    n = _as_int_sizes(n)
    th = np.asarray(theta, dtype=np.float64)
    if th.shape != n.shape:
        raise ValueError("angle_variance_profile: n and theta must have the same length")
    top = int(n.max()) if n.size else n_min
    if n_max is not None:
        top = min(top, n_max)
    params, errs, chi2, dof, used, counts = {}, {}, 0.0, 0, 0, {}
    for k in range(n_min, top + 1):
        sel = n == k
        if sel.sum() < min_count:
            continue
        f = fit_half_gaussian_sin(th[sel])
        params[f"sigma2_{k}"] = f.params["sigma2"]
        errs[f"sigma2_{k}"] = f.stderr["sigma2"]
        counts[k] = int(sel.sum())
        if f.quality.dof > 0:
            chi2 += f.quality.chi2
            dof += f.quality.dof
        used += f.n_used
    if not params:
        raise FitError(f"angle_variance_profile: no size has >= {min_count} linear bridges")
    p = float(stats.chi2.sf(chi2, dof)) if dof > 0 else float("nan")
    return Fit(
        params=params,
        stderr=errs,
        quality=Quality("sum of per-n Pearson chi2", chi2, dof, p),
        n_used=used,
        method=f"per-n MLE of the sin x half-Gaussian law, >= {min_count} bridges per n",
        extra={"counts": counts},
    )


def raw_angle_moments(n: Any, theta: Any, *, min_count: int = 20) -> dict[str, np.ndarray]:
    """Per n: raw moments <Theta>, <Theta^2>, <Theta^3> of the measured angle (no Jacobian)."""
    n = _as_int_sizes(n)
    th = np.asarray(theta, dtype=np.float64)
    ks, c, m1, m2, m3, s1, s2, s3 = [], [], [], [], [], [], [], []
    for k in np.unique(n):
        t = th[n == k]
        t = t[np.isfinite(t)]
        if t.size < min_count:
            continue
        ks.append(int(k))
        c.append(t.size)
        for m, s, pw in ((m1, s1, 1), (m2, s2, 2), (m3, s3, 3)):
            v = t**pw
            m.append(v.mean())
            s.append(v.std(ddof=1) / math.sqrt(t.size))
    return {
        "n": np.array(ks, dtype=np.int64),
        "count": np.array(c, dtype=np.int64),
        "m1": np.array(m1),
        "m2": np.array(m2),
        "m3": np.array(m3),
        "m1_se": np.array(s1),
        "m2_se": np.array(s2),
        "m3_se": np.array(s3),
    }


# --------------------------------------------------------------------------- Thvar [figvar]


def s_of_n(n: Any, *, s_offset: float = 1.0) -> np.ndarray:
    """The arc length s of a linear bridge of n spheres: s = n - s_offset (default n - 1 links).

    The paper plots <Theta^2> against n and fits `Thvar` in s without stating the
    map; s = n - 1, the number of mutually stabilising bonds (links, as in figrlin),
    is the default; ``s_offset=0`` gives s = n.
    """
    s = np.asarray(n, dtype=np.float64) - s_offset
    if np.any(s <= 0):
        raise ValueError(f"s_of_n: s = n - {s_offset} must be positive (got n = {np.min(n)})")
    return s


def fit_thvar(
    s: Any,
    var: Any,
    se: Any,
    *,
    form: str = "stationary",
    p0: Mapping[str, float] | None = None,
) -> Fit:
    """Fit sigma_eq^2, a (and sigma_0^2) of `Thvar` to <Theta^2>(s) (figvar).

    ``form='stationary'``: the first term only, 2 sigma_eq^2 (a s - 1 + e^{-a s}) /
    (a s)^2 (what the paper fits), via theory.mean_angle_variance_stationary;
    ``form='full'``: both terms with sigma_0^2 free, theory.mean_angle_variance.
    Weighted by ``se`` (absolute sigmas; scipy.optimize.curve_fit), a > 0,
    sigma^2 > 0. Quality: chi^2 / dof of the weighted fit.
    """
    from theory import closed_forms as theory

    s = np.asarray(s, dtype=np.float64)
    y = np.asarray(var, dtype=np.float64)
    sy = np.asarray(se, dtype=np.float64)
    if not (s.shape == y.shape == sy.shape) or s.ndim != 1:
        raise ValueError("fit_thvar: s, var and se must be 1-D arrays of equal length")
    good = np.isfinite(y) & np.isfinite(sy) & (sy > 0) & np.isfinite(s)
    s, y, sy = s[good], y[good], sy[good]
    k = 2 if form == "stationary" else 3
    if form not in ("stationary", "full"):
        raise ValueError(f"fit_thvar: form must be 'stationary' or 'full', got {form!r}")
    if s.size < k:
        raise FitError(f"fit_thvar: {s.size} points for {k} parameters")
    guess = {"sigma_eq2": 0.1, "a": 0.5, "sigma0_2": float(y[np.argmin(s)])}
    guess.update(p0 or {})

    if form == "stationary":

        def model(x, sigma_eq2, a):
            return np.asarray(
                theory.mean_angle_variance_stationary(x, a=a, sigma_eq2=sigma_eq2), dtype=np.float64
            )

        start = [guess["sigma_eq2"], guess["a"]]
        bounds = ([1e-8, 1e-6], [np.inf, 1e3])
        names = ["sigma_eq2", "a"]
    else:

        def model(x, sigma_eq2, a, sigma0_2):
            return np.asarray(
                theory.mean_angle_variance(x, a=a, sigma_eq2=sigma_eq2, sigma0_2=sigma0_2),
                dtype=np.float64,
            )

        start = [guess["sigma_eq2"], guess["a"], guess["sigma0_2"]]
        bounds = ([1e-8, 1e-6, 0.0], [np.inf, 1e3, np.inf])
        names = ["sigma_eq2", "a", "sigma0_2"]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            popt, pcov = optimize.curve_fit(
                model, s, y, p0=start, sigma=sy, absolute_sigma=True, bounds=bounds, maxfev=20000
            )
    except (RuntimeError, ValueError) as exc:
        raise FitError(f"fit_thvar ({form}): curve_fit failed: {exc}") from None
    perr = np.sqrt(np.clip(np.diag(pcov), 0, np.inf))
    q = _lsq_quality((y - model(s, *popt)) / sy, k)
    return Fit(
        params=dict(zip(names, map(float, popt), strict=True)),
        stderr=dict(zip(names, map(float, perr), strict=True)),
        quality=q,
        n_used=int(s.size),
        method=f"weighted curve_fit of Thvar ({form}) to <Theta^2>(s)",
        extra={"s": s, "var": y, "se": sy},
    )


# --------------------------------------------------------------------------- azimuth


def azimuth_flatness(azimuth: Any, *, bin_deg: float = 5.0, theta: Any = None) -> Fit:
    """Flatness of the azimuth of the main axis: deviation per bin and a chi^2 test.

    Angles (radians) are wrapped into [0, 2 pi) and histogrammed in bins of
    ``bin_deg`` degrees (360 / bin_deg must be an integer). ``max_rel_dev`` is the
    largest |count / expected - 1| over bins (the paper: < 2 % for 5-degree bins),
    ``rms_rel_dev`` the rms; ``expected_rel_noise`` = 1 / sqrt(expected count) is
    what pure counting noise gives per bin. Quality: scipy.stats.chisquare against
    the flat law. With ``theta``, axes with Theta = 0 exactly (vertical: the azimuth
    is undefined and reported as 0, e.g. bridges based on the flat floor) are left
    out and counted in ``extra['undefined']``.
    """
    phi = np.asarray(azimuth, dtype=np.float64)
    undefined = 0
    if theta is not None:
        th = np.asarray(theta, dtype=np.float64)
        if th.shape != phi.shape:
            raise ValueError("azimuth_flatness: theta and azimuth must have the same length")
        vertical = th == 0
        undefined = int(vertical.sum())
        phi = phi[~vertical]
    phi = np.mod(phi[np.isfinite(phi)], 2 * math.pi)
    nb = 360.0 / bin_deg
    if abs(nb - round(nb)) > 1e-9 or nb < 2:
        raise ValueError(
            f"azimuth_flatness: 360 / bin_deg must be an integer >= 2 (bin_deg={bin_deg})"
        )
    nb = int(round(nb))
    if phi.size < nb:
        raise FitError(f"azimuth_flatness: {phi.size} angles for {nb} bins")
    counts, edges = np.histogram(phi, bins=nb, range=(0.0, 2 * math.pi))
    expected = phi.size / nb
    rel = counts / expected - 1.0
    res = stats.chisquare(counts)
    q = Quality(
        "Pearson chi2 against the flat law", float(res.statistic), nb - 1, float(res.pvalue)
    )
    noise = 1.0 / math.sqrt(expected)
    # Rayleigh test for a preferred direction (first harmonic): R = |<e^{i phi}>|,
    # z = N R^2, p ~ exp(-z) (1 + (2z - z^2) / 4N) (Mardia & Jupp 2000, eq. 6.3.6)
    mean_vec = np.mean(np.exp(1j * phi))
    R = float(abs(mean_vec))
    z = phi.size * R**2
    p_ray = float(min(1.0, math.exp(-z) * (1 + (2 * z - z**2) / (4 * phi.size))))
    return Fit(
        params={
            "max_rel_dev": float(np.max(np.abs(rel))),
            "rms_rel_dev": float(np.sqrt(np.mean(rel**2))),
            "dipole": R,
        },
        stderr={
            "max_rel_dev": float("nan"),
            "rms_rel_dev": noise / math.sqrt(2 * nb),
            "dipole": 1.0 / math.sqrt(phi.size),
        },
        quality=q,
        n_used=int(phi.size),
        method=f"histogram in {bin_deg:g}-degree bins, chisquare against flat",
        extra={
            "edges": edges,
            "counts": counts,
            "rel_dev": rel,
            "expected_rel_noise": noise,
            "undefined": undefined,
            "rayleigh_z": z,
            "rayleigh_p": p_ray,
            "mean_direction_deg": float(np.degrees(np.angle(mean_vec)) % 360),
        },
    )


# --------------------------------------------------------------------------- fig8


def base_extension_distributions(
    n: Any, b: Any, *, sizes: Iterable[int] = (2, 4, 6), n_bins: int = 40
) -> dict[str, Any]:
    """Distributions of the base extension b (fig8): conditional on n, overall, and of b / <b>.

    Returns normalised densities on common bins: ``edges``, ``overall`` (all bridges
    given), ``conditional`` {n: density}, ``counts`` {n: number}, and for the lower
    panel ``x_edges`` / ``x_density`` of b / <b> (``mean_b`` = <b>).
    """
    n = _as_int_sizes(n)
    b = np.asarray(b, dtype=np.float64)
    good = np.isfinite(b)
    n, b = n[good], b[good]
    if b.size < 2:
        raise FitError(f"base_extension_distributions: {b.size} base extensions")
    edges = np.linspace(0.0, float(b.max()) * 1.0001, n_bins + 1)
    overall, _ = np.histogram(b, bins=edges, density=True)
    cond, counts = {}, {}
    for k in sizes:
        sel = n == k
        counts[int(k)] = int(sel.sum())
        if sel.sum() >= 2:
            cond[int(k)], _ = np.histogram(b[sel], bins=edges, density=True)
    mean_b = float(b.mean())
    x = b / mean_b
    x_edges = np.linspace(0.0, float(x.max()) * 1.0001, n_bins + 1)
    x_counts, _ = np.histogram(x, bins=x_edges)
    x_density = x_counts / (x.size * np.diff(x_edges))
    return {
        "edges": edges,
        "overall": overall,
        "conditional": cond,
        "counts": counts,
        "mean_b": mean_b,
        "x_edges": x_edges,
        "x_counts": x_counts,
        "x_density": x_density,
    }


def fit_exponential_tail(x: Any, *, x_min: float = 1.5) -> Fit:
    """Decay rate k of the tail P(x) ~ exp(-k x) for x >= x_min (fig8, lower panel, x = b/<b>).

    Maximum likelihood for the shifted exponential x - x_min ~ Exp(k): k = 1 / mean(x -
    x_min), standard error k / sqrt(m). Quality: Pearson chi^2 of 10 quantile bins.
    """
    x = np.asarray(x, dtype=np.float64)
    t = x[np.isfinite(x) & (x >= x_min)] - x_min
    if t.size < 10 or t.mean() <= 0:
        raise FitError(f"fit_exponential_tail: {t.size} values beyond x_min = {x_min} (need 10)")
    k = 1.0 / t.mean()
    edges = np.quantile(t, np.linspace(0, 1, 11))
    edges[0], edges[-1] = 0.0, np.inf
    edges = np.unique(edges)
    counts, _ = np.histogram(t, bins=edges)
    cdf = 1.0 - np.exp(-k * edges)
    q = pooled_chi2(counts, t.size * np.diff(cdf), n_params=1)
    return Fit(
        params={"k": k},
        stderr={"k": k / math.sqrt(t.size)},
        quality=q,
        n_used=int(t.size),
        method=f"exponential-tail MLE for b/<b> >= {x_min}",
    )


# --------------------------------------------------------------------------- others


def complex_dominance_size(n: Any, linear: Any, *, min_count: int = 1) -> Fit:
    """The smallest n from which complex bridges outnumber linear ones (paper: n ~ 8).

    Sizes with fewer than ``min_count`` bridges are skipped. The crossover is the
    first n where complex >= linear and that stays so for the next populated size.
    """
    n = _as_int_sizes(n)
    lin = np.asarray(linear, dtype=bool)
    if lin.shape != n.shape:
        raise ValueError("complex_dominance_size: n and linear must have the same length")
    ks = [k for k in np.unique(n) if (n == k).sum() >= min_count]
    frac = {int(k): float(np.mean(~lin[n == k])) for k in ks}
    keys = sorted(frac)
    cross = float("nan")
    for i, k in enumerate(keys):
        nxt = keys[i + 1] if i + 1 < len(keys) else None
        if frac[k] >= 0.5 and (nxt is None or frac[nxt] >= 0.5):
            cross = float(k)
            break
    if not math.isfinite(cross):
        raise FitError("complex_dominance_size: complex bridges never dominate in the data")
    return Fit(
        params={"n_cross": cross},
        stderr={"n_cross": float("nan")},
        quality=Quality("none", float("nan"), 0, float("nan")),
        n_used=int(n.size),
        method="first n with complex fraction >= 1/2 (and at the next size)",
        extra={"complex_fraction": frac},
    )


def fit_mean(values: Any, *, name: str = "mean") -> Fit:
    """The mean of per-configuration values and its standard error std / sqrt(M)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size < 1:
        raise FitError(f"fit_mean ({name}): no finite values")
    se = float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else float("nan")
    return Fit(
        params={name: float(v.mean())},
        stderr={name: se},
        quality=Quality("none", float("nan"), 0, float("nan")),
        n_used=int(v.size),
        method="mean over configurations",
    )


# --------------------------------------------------------------------------- fignonlin


def angle_central_moments(n: Any, theta: Any, *, min_count: int = 20) -> dict[str, np.ndarray]:
    """Per n: mean, variance and third central moment of Theta with delta-method errors.

    se(mean) = sqrt(m2 / N); se(var) = sqrt((m4 - m2^2) / N); se(m3) = sqrt((m6 - m3^2
    - 6 m4 m2 + 9 m2^3) / N), with m_k the sample central moments (large-N formulas).
    """
    n = _as_int_sizes(n)
    th = np.asarray(theta, dtype=np.float64)
    rows = []
    for k in np.unique(n):
        t = th[(n == k) & np.isfinite(th)]
        if t.size < min_count:
            continue
        c = t - t.mean()
        m2, m3, m4, m6 = (np.mean(c**j) for j in (2, 3, 4, 6))
        rows.append(
            (
                int(k),
                t.size,
                t.mean(),
                m2,
                m3,
                math.sqrt(m2 / t.size),
                math.sqrt(max(m4 - m2**2, 0.0) / t.size),
                math.sqrt(max(m6 - m3**2 - 6 * m4 * m2 + 9 * m2**3, 0.0) / t.size),
            )
        )
    cols = ("n", "count", "mean", "var", "m3", "mean_se", "var_se", "m3_se")
    arr = np.array(rows, dtype=np.float64).reshape(-1, len(cols))
    out = {c: arr[:, i] for i, c in enumerate(cols)}
    out["n"] = out["n"].astype(np.int64)
    out["count"] = out["count"].astype(np.int64)
    return out


def fit_nonlinear_moments(
    n: Any,
    theta: Any,
    *,
    s_offset: float = 1.0,
    min_count: int = 20,
    linear: bool = False,
    max_nfev: int = 100,
) -> Fit:
    """Fit the nonlinear model (`cou1`, `cou2`, b != 0) to the mean, variance and third
    central moment of Theta(n) (fignonlin; beyond the paper).

    Model moments are the exact ones of theory.nonlinear_moments at s = n - s_offset.
    Identification (a choice, stated): the measured 3-D angle Theta >= 0 is compared,
    moment by moment, with the model's signed mean angle Theta(s); its positive mean
    and skewness are then attributed to the drift -b phi^2 of `cou1` (b < 0 here
    tilts bridges up). This is phenomenological: the paper's own identification
    (a half-Gaussian after dividing out sin Theta) has no odd moments to fit.

    Reduced parameter set: phi -> lambda phi leaves the model invariant with b ->
    b / lambda^2, Delta_2 -> lambda Delta_2, so Delta_2 = 1 is fixed (phi stationary);
    free are (a, b, c, Delta_1, sigma_0^2), or (a, Delta_1, sigma_0^2) with b = 0
    when ``linear`` (the linear model, for comparison: Delta chi^2 between the two).
    Weighted least squares (scipy.optimize.least_squares) on the three moments per n
    with the delta-method errors of `angle_central_moments`.
    """
    from theory.moments import nonlinear_moments

    mom = angle_central_moments(n, theta, min_count=min_count)
    k = 3 if linear else 5
    if mom["n"].size * 3 <= k:
        raise FitError(f"fit_nonlinear_moments: {mom['n'].size} sizes for {k} parameters")
    s = s_of_n(mom["n"], s_offset=s_offset)
    y = np.concatenate([mom["mean"], mom["var"], mom["m3"]])
    sy = np.concatenate([mom["mean_se"], mom["var_se"], mom["m3_se"]])
    sy = np.where(sy > 0, sy, np.inf)
    v0 = float(mom["var"][0])

    def unpack(x):
        if linear:
            a, d1, s0 = np.exp(x)
            return {"a": a, "b": 0.0, "c": 1.0, "delta1": d1, "delta2": 1.0, "sigma0_2": s0}
        a, c, d1, s0 = np.exp(x[[0, 2, 3, 4]])
        return {"a": a, "b": x[1], "c": c, "delta1": d1, "delta2": 1.0, "sigma0_2": s0}

    def predict(pars, ss):
        m = nonlinear_moments(ss, **pars)
        return np.concatenate([m.Theta_mean, m.Theta_var, m.Theta_m3])

    def resid(x):
        return (predict(unpack(x), s) - y) / sy

    m0 = float(mom["mean"][0])
    if linear:
        x0 = np.log([0.5, math.sqrt(0.5 * max(v0, 1e-4)), max(v0, 1e-4)])
    else:
        x0 = np.array(
            [
                math.log(0.5),
                -m0,
                0.0,
                math.log(math.sqrt(0.5 * max(v0, 1e-4))),
                math.log(max(v0, 1e-4)),
            ]
        )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # bounds keep the rates and amplitudes in a physical range (a, c in [1e-3, 50],
        # |b| <= 50, Delta_1 in [1e-4, 10], sigma_0^2 in [1e-8, 10])
        lo_b = [math.log(1e-3), math.log(1e-4), math.log(1e-8)]
        hi_b = [math.log(50.0), math.log(10.0), math.log(10.0)]
        if not linear:
            lo_b = [lo_b[0], -50.0, math.log(1e-3), lo_b[1], lo_b[2]]
            hi_b = [hi_b[0], 50.0, math.log(50.0), hi_b[1], hi_b[2]]
        x0 = np.clip(x0, np.array(lo_b) + 1e-9, np.array(hi_b) - 1e-9)
        res = optimize.least_squares(
            resid, x0, method="trf", bounds=(lo_b, hi_b), max_nfev=max_nfev
        )
    if not res.success and res.status <= 0:
        raise FitError(f"fit_nonlinear_moments: least_squares failed ({res.message})")
    pars = unpack(res.x)
    J = res.jac
    try:
        cov_x = np.linalg.pinv(J.T @ J)
    except np.linalg.LinAlgError:
        cov_x = np.full((k, k), np.nan)
    # errors: dlog -> relative for the positive parameters, b on its own scale
    ex = np.sqrt(np.clip(np.diag(cov_x), 0, np.inf))
    if linear:
        names = ["a", "delta1", "sigma0_2"]
        se = dict(zip(names, [pars[m] * e for m, e in zip(names, ex, strict=True)], strict=True))
    else:
        names = ["a", "b", "c", "delta1", "sigma0_2"]
        scale = [pars["a"], 1.0, pars["c"], pars["delta1"], pars["sigma0_2"]]
        se = dict(zip(names, [sc * e for sc, e in zip(scale, ex, strict=True)], strict=True))
    r = resid(res.x)
    q = _lsq_quality(r[np.isfinite(r)], k)
    return Fit(
        params={m: float(pars[m]) for m in names},
        stderr=se,
        quality=q,
        n_used=int(mom["n"].size),
        method=(
            "weighted least squares of theory.nonlinear_moments (mean, var, m3 of Theta) "
            + ("with b = 0" if linear else "(a, b, c, Delta1, sigma0^2; Delta2 = 1)")
            + f", s = n - {s_offset:g}"
        ),
        extra={
            "moments": mom,
            "s": s,
            "model": pars,
            "predict": lambda ss, pars=pars: nonlinear_moments(ss, **pars),
        },
    )
