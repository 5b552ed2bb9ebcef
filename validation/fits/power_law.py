"""Power laws: the size law `fpower` of all bridges, f_n ~ n^-tau [figfall] (discrete MLE
and the paper's log-log least squares), and the diameter exponent `nudef`, R_n ~ n^nu
[figrlin, figrall], also used for the vertical and horizontal extents (`zed`, figzed)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import optimize, special

from .goodness import _lsq_quality, _weighted_line, pooled_chi2
from .results import Fit, FitError, Quality
from .sizes import _as_int_sizes, _log_frequencies, size_profile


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
