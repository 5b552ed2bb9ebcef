"""Orientation of linear bridges: sigma^2 of the sin(Theta)-corrected half-Gaussian
[figgauss], its profile sigma^2(n), the map n -> s and the fit of `Thvar` to
<Theta^2>(s) [figvar]."""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy import optimize, stats

from .goodness import _lsq_quality, pooled_chi2
from .results import Fit, FitError, Quality
from .sizes import _as_int_sizes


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
        at_bound=at_bounds(names, popt, bounds),
    )


def at_bounds(names: Sequence[str], values: Any, bounds: tuple[Any, Any]) -> tuple[str, ...]:
    """The parameters within a relative 1e-6 of a finite bound (curve_fit's ``bounds``):
    a fit that ends there was stopped by the bound, not by the data."""
    out = []
    for name, v, lo, hi in zip(names, values, bounds[0], bounds[1], strict=True):
        for b in (lo, hi):
            if np.isfinite(b) and abs(v - b) <= 1e-6 * abs(b):
                out.append(name)
                break
    return tuple(out)


#: readings of "the variance of the mean angle" per size (figvar), see `angle_moment_profile`
THETA_VARIANCE_MEASURES = ("sin_half_gaussian", "raw", "raw_half", "central", "projected")


def projected_tilts(axis_x: Any, axis_y: Any, axis_z: Any) -> tuple[np.ndarray, np.ndarray]:
    """Signed tilts of the main axis projected on the vertical planes xz and yz.

    The main axis is undirected; it is oriented upwards (axis_z >= 0) first, then
    Theta_x = atan2(axis_x, axis_z), Theta_y = atan2(axis_y, axis_z), each in
    [-pi/2, pi/2]. For an isotropic small tilt (tilt vector (t_x, t_y) with independent
    N(0, sigma^2) components) Theta_x ~ t_x, Theta_y ~ t_y, and the polar angle Theta ~
    |(t_x, t_y)|: <Theta^2> = <Theta_x^2> + <Theta_y^2> = 2 sigma^2, and Theta has the
    density (Theta / sigma^2) exp(-Theta^2 / 2 sigma^2) ~ sin(Theta) x half-Gaussian of
    variance sigma^2 (figgauss). The 1-D angle of `Thdef` is read as one component.
    """
    ax = np.asarray(axis_x, dtype=np.float64)
    ay = np.asarray(axis_y, dtype=np.float64)
    az = np.asarray(axis_z, dtype=np.float64)
    if not (ax.shape == ay.shape == az.shape):
        raise ValueError("projected_tilts: axis_x, axis_y, axis_z must have the same shape")
    sign = np.where(az < 0, -1.0, 1.0)
    ax, ay, az = ax * sign, ay * sign, az * sign
    return np.arctan2(ax, az), np.arctan2(ay, az)


def _per_bridge_sample(measure: str, theta: np.ndarray, tilts: tuple | None) -> np.ndarray:
    """The per-bridge values whose mean is the measure (raw, raw_half, projected)."""
    if measure == "raw":
        return theta**2
    if measure == "raw_half":
        return 0.5 * theta**2
    tx, ty = tilts  # projected: the two planes pooled bridge by bridge
    return 0.5 * (tx**2 + ty**2)


def angle_moment_profile(
    n: Any,
    theta: Any,
    *,
    measure: str = "sin_half_gaussian",
    tilts: tuple[Any, Any] | None = None,
    n_min: int = 2,
    n_max: int | None = None,
    min_count: int = 20,
) -> Fit:
    """Per linear-bridge size n, one reading of the variance of the mean angle (figvar data).

    ``measure``:

    - ``sin_half_gaussian``: sigma^2 of the sin(Theta)-corrected half-Gaussian, by maximum
      likelihood (`angle_variance_profile`; the paper's figgauss reading; the default).
    - ``raw``: <Theta^2> of the 3-D angle (no Jacobian divided out).
    - ``raw_half``: <Theta^2> / 2, the per-component variance of an isotropic small tilt
      (<Theta^2> = 2 sigma^2, see `projected_tilts`).
    - ``central``: <Theta^2> - <Theta>^2, the variance of Theta about its mean.
    - ``projected``: (<Theta_x^2> + <Theta_y^2>) / 2 of the signed projected tilts
      (``tilts = (Theta_x, Theta_y)`` from `projected_tilts`), the two planes pooled.

    Parameters named ``sigma2_<n>``; sizes with fewer than ``min_count`` bridges are
    left out. Standard errors of the moment readings: the sample standard deviation of
    the per-bridge value over sqrt(N) (``central``: sqrt((m4 - m2^2) / N), delta method).
    """
    if measure not in THETA_VARIANCE_MEASURES:
        raise ValueError(
            f"angle_moment_profile: measure must be one of {THETA_VARIANCE_MEASURES}, "
            f"got {measure!r}"
        )
    if measure == "sin_half_gaussian":
        return angle_variance_profile(n, theta, n_min=n_min, n_max=n_max, min_count=min_count)
    n = _as_int_sizes(n)
    th = np.asarray(theta, dtype=np.float64)
    if th.shape != n.shape:
        raise ValueError("angle_moment_profile: n and theta must have the same length")
    tl = None
    if measure == "projected":
        if tilts is None:
            raise ValueError("angle_moment_profile: measure 'projected' needs tilts=(Tx, Ty)")
        tl = tuple(np.asarray(t, dtype=np.float64) for t in tilts)
        if any(t.shape != n.shape for t in tl):
            raise ValueError("angle_moment_profile: tilts must have the length of n")
        ok = np.isfinite(tl[0]) & np.isfinite(tl[1])
    else:
        ok = np.isfinite(th)
    top = int(n.max()) if n.size else n_min
    if n_max is not None:
        top = min(top, n_max)
    params, errs, counts = {}, {}, {}
    for k in range(n_min, top + 1):
        sel = (n == k) & ok
        m = int(sel.sum())
        if m < min_count:
            continue
        if measure == "central":
            t = th[sel]
            c = t - t.mean()
            m2, m4 = float(np.mean(c**2)), float(np.mean(c**4))
            val, se = m2, math.sqrt(max(m4 - m2**2, 0.0) / m)
        else:
            v = _per_bridge_sample(
                measure, th[sel], None if tl is None else (tl[0][sel], tl[1][sel])
            )
            val, se = float(v.mean()), float(v.std(ddof=1) / math.sqrt(m))
        params[f"sigma2_{k}"] = val
        errs[f"sigma2_{k}"] = se
        counts[k] = m
    if not params:
        raise FitError(f"angle_moment_profile: no size has >= {min_count} linear bridges")
    return Fit(
        params=params,
        stderr=errs,
        quality=Quality("none (moments)", float("nan"), 0, float("nan")),
        n_used=int(sum(counts.values())),
        method=f"per-n {measure} moment of Theta, >= {min_count} bridges per n",
        extra={"counts": counts},
    )
