"""The nonlinear model (`cou1`, `cou2`, b != 0) fitted to the mean, variance and third
central moment of Theta(n) [fignonlin, beyond the paper]."""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
from scipy import optimize, stats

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


def signed_tilt_moments(n: Any, tilts: tuple[Any, Any], *, min_count: int = 20) -> dict:
    """Per n: the moments of the signed projected tilts (Theta_x, Theta_y) pooled.

    Per bridge u = (Theta_x^2 + Theta_y^2) / 2 (its mean is the pooled <Theta_x^2>; one
    value per bridge keeps the samples independent), and the pooled odd moments
    m1 = <(Theta_x + Theta_y) / 2>, m3 = <(Theta_x^3 + Theta_y^3) / 2>, which vanish by the
    x -> -x, y -> -y symmetry of the packing; standard errors: sample standard deviation
    of the per-bridge value over sqrt(N).
    """
    n = _as_int_sizes(n)
    tx, ty = (np.asarray(t, dtype=np.float64) for t in tilts)
    ok = np.isfinite(tx) & np.isfinite(ty)
    rows = []
    for k in np.unique(n):
        sel = (n == k) & ok
        m = int(sel.sum())
        if m < min_count:
            continue
        vals = [0.5 * (tx[sel] ** p + ty[sel] ** p) for p in (1, 2, 3)]
        rows.append(
            (int(k), m)
            + tuple(float(v.mean()) for v in vals)
            + tuple(float(v.std(ddof=1) / math.sqrt(m)) for v in vals)
        )
    cols = ("n", "count", "m1", "m2", "m3", "m1_se", "m2_se", "m3_se")
    arr = np.array(rows, dtype=np.float64).reshape(-1, len(cols))
    out = {c: arr[:, i] for i, c in enumerate(cols)}
    out["n"] = out["n"].astype(np.int64)
    out["count"] = out["count"].astype(np.int64)
    return out


def fit_nonlinear_signed(
    n: Any,
    tilts: tuple[Any, Any],
    *,
    s_offset: float = 1.0,
    min_count: int = 20,
    c: float = 1.0,
    max_nfev: int = 200,
) -> Fit:
    """The nonlinear model (`cou1`, `cou2`) fitted to the signed projected tilts (fignonlin).

    What of the 3-D data the signed 1-D model predicts (the choice made): the 1-D angle
    of `Thdef` is read as one component of the tilt of the main axis, Theta_x =
    atan2(axis_x, axis_z) (and Theta_y; `validation.fits.orientation.projected_tilts`).
    Its sign is that of the x direction, not the model's up / down along the arc, so
    the packing's reflection symmetry makes it symmetric: <Theta_x> = <Theta_x^3> = 0
    whatever b. The model is therefore compared through its symmetrised law (a random
    sign): odd moments 0 (checked, ``extra['odd_z']``) and the second moment
    m2(s) = Var Theta(s) + <Theta(s)>^2 (exact, theory.nonlinear_moments), which is even
    in b: only |b| is identified. b != 0 shows as a plateau <Theta>^2 = (b Delta_2^2 /
    a c)^2 of m2 at large s and an extra variance b^2 Delta_2^4 / (a^2 c^3) / s.

    Fixed (scale invariance phi -> lambda phi, and c not separable from b in m2 at this
    accuracy): Delta_2 = 1, c = ``c``. Free: a, b^2 >= 0 (m2 is smooth in b^2, not in
    |b|), Delta_1, sigma_0^2 (b = 0: a, Delta_1, sigma_0^2, the full `Thvar`).
    Weighted least squares on m2(n) with s = n - s_offset. Test of b = 0: Delta chi^2 =
    chi^2(b = 0) - chi^2(b free), compared with the mixture (chi^2_0 + chi^2_1) / 2
    (b = 0 lies on the boundary |b| >= 0), p-value
    ``extra['lr_p']``; ``params['b2']`` is b^2 with its curvature error, ``params['b']``
    = sqrt(b^2) (error by the delta method, nan at b = 0).
    """
    from theory.moments import nonlinear_moments

    mom = signed_tilt_moments(n, tilts, min_count=min_count)
    if mom["n"].size < 5:
        raise FitError(f"fit_nonlinear_signed: {mom['n'].size} sizes (need >= 5)")
    s = s_of_n(mom["n"], s_offset=s_offset)
    y, sy = mom["m2"], np.where(mom["m2_se"] > 0, mom["m2_se"], np.inf)
    v0 = max(float(y[0]), 1e-4)

    def model(pars):
        m = nonlinear_moments(s, delta2=1.0, c=c, **pars)
        return m.Theta_var + m.Theta_mean**2

    def unpack(x, free_b):
        a, d1, s0 = np.exp(x[:3])
        b = math.sqrt(max(float(x[3]), 0.0)) if free_b else 0.0  # x[3] = b^2
        return {"a": a, "b": b, "delta1": d1, "sigma0_2": s0}

    lo = [math.log(1e-3), math.log(1e-4), math.log(1e-8)]
    hi = [math.log(50.0), math.log(10.0), math.log(10.0)]
    fits = {}
    for free_b in (False, True):
        starts = [np.log([0.5, math.sqrt(0.5 * v0), v0])]
        if free_b:
            x0 = fits[False].x
            starts = [np.append(x0, bb**2) for bb in (0.1, 0.5, 2.0)]
        best = None
        for x0 in starts:
            lb = lo + ([0.0] if free_b else [])
            ub = hi + ([2500.0] if free_b else [])
            x0 = np.clip(x0, np.array(lb) + 1e-9, np.array(ub) - 1e-9)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r = optimize.least_squares(
                    lambda x, fb=free_b: (model(unpack(x, fb)) - y) / sy,
                    x0,
                    method="trf",
                    bounds=(lb, ub),
                    max_nfev=max_nfev,
                )
            if best is None or r.cost < best.cost:
                best = r
        fits[free_b] = best
    res, res0 = fits[True], fits[False]
    chi2_free, chi2_b0 = 2 * res.cost, 2 * res0.cost
    dchi2 = max(chi2_b0 - chi2_free, 0.0)
    lr_p = 0.5 * float(stats.chi2.sf(dchi2, 1)) if dchi2 > 0 else 1.0
    pars = unpack(res.x, True)
    try:
        cov_x = np.linalg.pinv(res.jac.T @ res.jac)
    except np.linalg.LinAlgError:
        cov_x = np.full((4, 4), np.nan)
    ex = np.sqrt(np.clip(np.diag(cov_x), 0, np.inf))
    names = ["a", "delta1", "sigma0_2", "b2"]
    pars["b2"] = float(res.x[3])
    scale = [pars["a"], pars["delta1"], pars["sigma0_2"], 1.0]
    se = {m: sc * e for m, sc, e in zip(names, scale, ex, strict=True)}
    # |b| = sqrt(b^2), delta method (undefined at b = 0, where m2 is flat in b)
    names.append("b")
    se["b"] = se["b2"] / (2 * pars["b"]) if pars["b"] > 0 else float("nan")
    pars = {k: pars[k] for k in names}
    q = _lsq_quality(res.fun[np.isfinite(res.fun)], 4)
    q0 = _lsq_quality(res0.fun[np.isfinite(res0.fun)], 3)
    odd_z = {
        k: float(np.sum(mom[k] / mom[f"{k}_se"] ** 2) / np.sqrt(np.sum(mom[f"{k}_se"] ** -2.0)))
        for k in ("m1", "m3")
    }
    return Fit(
        params={m: float(pars[m]) for m in names},
        stderr=se,
        quality=q,
        n_used=int(mom["n"].size),
        method=(
            "weighted least squares of the symmetrised theory.nonlinear_moments "
            f"(m2 = Var + mean^2 of Theta) on the projected tilts; Delta2 = 1, c = {c:g}, "
            f"s = n - {s_offset:g}"
        ),
        extra={
            "moments": mom,
            "s": s,
            "model": {**unpack(res.x, True), "c": c, "delta2": 1.0},
            "model_b0": {**unpack(res0.x, False), "c": c, "delta2": 1.0},
            "quality_b0": q0,
            "delta_chi2": dchi2,
            "lr_p": lr_p,
            "odd_z": odd_z,
        },
    )
