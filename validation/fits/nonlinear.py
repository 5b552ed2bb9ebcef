"""The nonlinear model (`cou1`, `cou2`, b != 0) fitted to the mean, variance and third
central moment of Theta(n) [fignonlin, beyond the paper]."""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
from scipy import optimize

from .goodness import _lsq_quality
from .orientation import s_of_n
from .results import Fit, FitError
from .sizes import _as_int_sizes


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
