"""The length law `fexp` of linear bridges, f_n = (1 - p) p^n [figflin]: the truncated
geometric maximum likelihood and the paper's least squares on log f_n."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import optimize

from .goodness import _lsq_quality, _weighted_line, pooled_chi2
from .results import Fit, FitError, Quality
from .sizes import _as_int_sizes, _log_frequencies, size_histogram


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
