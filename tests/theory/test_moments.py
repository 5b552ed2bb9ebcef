"""Exact moments of the nonlinear model (theory.moments).

Error budgets:
- b = 0 against `Thvar` (closed form): both are exact, so float64 round-off only;
  rtol 1e-12 (the propagation takes up to ~40 matrix products at s = 1e3).
- against scipy solve_ivp (DOP853, rtol 1e-12) of the same moment ODE in unshifted
  variables: the integrator's global error (~1e-10 relative to each raw moment after
  hundreds of steps) times the size of the raw terms a central moment is formed from;
  budget 1e-9 x that size.
- against a 34-digit mpmath matrix exponential of the same hierarchy: float64 round-off
  of the propagation, rtol 1e-12.
- against the sympy stationary closed forms as s -> infinity: transients e^{-min(a,c) s}
  < 1e-30 at the s used; rtol 1e-11.
- Monte Carlo (Euler-Maruyama, trapezoidal I): 4 standard errors plus the O(dt)
  weak bias, bounded by 2 a dt |value| (a dt = 0.0055 here).
"""

import numpy as np
import pytest
import scipy.integrate as si
import sympy as sp

import theory
from theory import moments as mo

NL = dict(a=0.55, b=0.7, c=1.3, delta1=0.3, delta2=0.5, sigma0_2=0.2)


def test_b0_reproduces_Thvar_exactly():
    s = np.array([0.0, 1e-10, 1e-8, 1e-5, 1e-3, 0.1, 0.5, 1.0, 3.0, 10.0, 77.0, 1e3])
    for a, d1, s02, c in [(0.55, 0.3, 0.2, 1.3), (2.0, 1.0, 0.01, 0.7), (0.1, 0.05, 0.5, 0.05)]:
        m = theory.nonlinear_moments(s, a=a, b=0.0, c=c, delta1=d1, delta2=0.8, sigma0_2=s02)
        seq = d1**2 / a
        np.testing.assert_allclose(
            m.Theta_var,
            theory.mean_angle_variance(s, a=a, sigma_eq2=seq, sigma0_2=s02),
            rtol=1e-12,
            atol=0,
        )
        np.testing.assert_allclose(
            m.theta_var,
            theory.link_angle_variance(s, a=a, sigma_eq2=seq, sigma0_2=s02),
            rtol=1e-12,
            atol=0,
        )
        # Gaussian at b = 0: zero mean and zero third moment, exactly
        for x in (m.theta_mean, m.Theta_mean, m.theta_m3, m.Theta_m3):
            assert np.all(x == 0.0)


def _solve_ivp_moments(s_eval, *, a, b, c, delta1, delta2, sigma0_2, phi0_var):
    """Independent integration of the same hierarchy in the unshifted variables (mu = 0)."""
    monomials, A = mo.moment_equations()
    An = np.array(
        A.subs({mo.a: a, mo.b: b, mo.c: c, mo.delta1: delta1, mo.delta2: delta2, mo.mu: 0}),
        dtype=float,
    )
    th = mo._gaussian_raw_moments(0.0, sigma0_2, 3)
    ph = mo._gaussian_raw_moments(0.0, phi0_var, 6)
    x0 = np.array([th[i] * ph[j] if k == 0 else 0.0 for i, j, k in monomials])
    sol = si.solve_ivp(
        lambda t, x: An @ x,
        (0, s_eval[-1]),
        x0,
        method="DOP853",
        t_eval=s_eval,
        rtol=1e-12,
        atol=1e-24,  # relative control only: the I-moments start at zero like s^k
    )
    idx = {mm: n for n, mm in enumerate(monomials)}
    X = sol.y
    t1, t2, t3 = (X[idx[(n, 0, 0)]] for n in (1, 2, 3))
    i1, i2, i3 = (X[idx[(0, 0, n)]] for n in (1, 2, 3))
    s = s_eval
    j1, j2, j3 = i1 / s, i2 / s**2, i3 / s**3
    ref = dict(
        theta_mean=t1,
        theta_var=t2 - t1**2,
        theta_m3=t3 - 3 * t1 * t2 + 2 * t1**3,
        Theta_mean=j1,
        Theta_var=j2 - j1**2,
        Theta_m3=j3 - 3 * j1 * j2 + 2 * j1**3,
    )
    # size of the raw terms each central moment is formed from: the reference's own
    # round-off / integration error is relative to these, not to the (smaller) result
    scale = dict(
        theta_mean=np.abs(t1),
        theta_var=np.abs(t2) + t1**2,
        theta_m3=np.abs(t3) + 3 * np.abs(t1 * t2) + 2 * np.abs(t1) ** 3,
        Theta_mean=np.abs(j1),
        Theta_var=np.abs(j2) + j1**2,
        Theta_m3=np.abs(j3) + 3 * np.abs(j1 * j2) + 2 * np.abs(j1) ** 3,
    )
    return ref, scale


@pytest.mark.parametrize(
    "params",
    [
        dict(NL, phi0_var=0.05),  # phi not started stationary
        dict(a=1.0, b=-0.4, c=0.5, delta1=0.2, delta2=0.6, sigma0_2=0.0, phi0_var=0.0),  # a = 2c
        dict(a=0.3, b=2.0, c=3.0, delta1=0.1, delta2=1.5, sigma0_2=0.05, phi0_var=None),
    ],
)
def test_against_solve_ivp(params):
    s = np.array([0.05, 0.3, 1.0, 2.5, 7.0, 15.0])
    pv = params["phi0_var"]
    ref, scale = _solve_ivp_moments(
        s, **dict(params, phi0_var=params["delta2"] ** 2 / params["c"] if pv is None else pv)
    )
    m = theory.nonlinear_moments(s, **params)
    for key, val in ref.items():
        err = np.abs(getattr(m, key) - val)
        assert np.all(err <= 1e-9 * scale[key] + 1e-15), (key, err / scale[key])


def test_mean_against_sympy_dsolve():
    """<theta>(s) solves m' = -a m - b <phi^2>(s), <phi^2>(s) = q + (v0 - q) e^{-2cs}."""
    a, b, c, d2, v0 = 0.55, 0.7, 1.3, 0.5, 0.05
    s = sp.Symbol("s", positive=True)
    m = sp.Function("m")
    q = sp.nsimplify(d2) ** 2 / sp.nsimplify(c)
    phi2 = q + (sp.nsimplify(v0) - q) * sp.exp(-2 * sp.nsimplify(c) * s)
    ode = sp.Eq(m(s).diff(s), -sp.nsimplify(a) * m(s) - sp.nsimplify(b) * phi2)
    sol = sp.dsolve(ode, m(s), ics={m(0): 0}).rhs
    f = sp.lambdify(s, sol, "numpy")
    grid = np.array([0.0, 0.2, 1.0, 4.0, 30.0])
    got = theory.nonlinear_moments(grid, **dict(NL, phi0_var=v0)).theta_mean
    np.testing.assert_allclose(got, f(grid), rtol=1e-12, atol=1e-15)


def test_stationary_limits():
    st = theory.nonlinear_stationary(**{k: v for k, v in NL.items() if k != "sigma0_2"})
    a, b, c, d1, d2 = NL["a"], NL["b"], NL["c"], NL["delta1"], NL["delta2"]
    assert st.theta_mean == pytest.approx(-b * d2**2 / (a * c), rel=1e-14)
    assert st.theta_var == pytest.approx(
        d1**2 / a + 2 * b**2 * d2**4 / (a * c**2 * (a + 2 * c)), rel=1e-14
    )
    assert st.theta_m3 < 0  # phi^2 pushes theta down: negative skew for b > 0
    # at s = 200 the transients e^{-a s} ~ 1e-48 are gone
    m = theory.nonlinear_moments(np.array([200.0]), **NL)
    np.testing.assert_allclose(m.theta_mean, st.theta_mean, rtol=1e-11)
    np.testing.assert_allclose(m.theta_var, st.theta_var, rtol=1e-11)
    np.testing.assert_allclose(m.theta_m3, st.theta_m3, rtol=1e-11)
    # Theta: mean -> <theta>_st and s Var Theta -> 2 D with a 1/s correction:
    # |s Var(s) - 2D| must fall by 10 when s grows by 10
    big = np.array([1e3, 1e4])
    mb = theory.nonlinear_moments(big, **NL)
    dev = np.abs(big * mb.Theta_var - st.Theta_var_rate)
    np.testing.assert_allclose(dev[0] / dev[1], 10.0, rtol=2e-3)
    dmean = np.abs(mb.Theta_mean - st.theta_mean)
    np.testing.assert_allclose(dmean[0] / dmean[1], 10.0, rtol=2e-3)
    # third cumulant of I grows linearly: s^2 m3(Theta) tends to a constant
    k = big**2 * mb.Theta_m3
    assert abs(k[0] / k[1] - 1) < 2e-2


def test_default_phi0_is_stationary_and_shapes():
    s = np.linspace(0, 5, 12).reshape(3, 4)
    m1 = theory.nonlinear_moments(s, **NL)
    m2 = theory.nonlinear_moments(s, **NL, phi0_var=NL["delta2"] ** 2 / NL["c"])
    for key in ("theta_mean", "theta_var", "theta_m3", "Theta_mean", "Theta_var", "Theta_m3"):
        assert getattr(m1, key).shape == (3, 4)
        np.testing.assert_array_equal(getattr(m1, key), getattr(m2, key))
    # s = 0: Theta(0) = theta_0 ~ N(0, sigma0_2)
    assert m1.Theta_mean[0, 0] == 0 and m1.Theta_m3[0, 0] == 0
    assert m1.Theta_var[0, 0] == pytest.approx(NL["sigma0_2"], rel=1e-15)
    with pytest.raises(AttributeError):
        m1.theta_mean = None  # frozen


def test_moment_matrix_is_triangular_with_expected_spectrum():
    monomials, A = mo.moment_equations()
    assert all(A[i, j] == 0 for i in range(A.rows) for j in range(i + 1, A.cols))
    for n, (i, j, _k) in enumerate(monomials):
        assert sp.simplify(A[n, n] + i * mo.a + j * mo.c) == 0
    assert max(mo.weight(m) for m in monomials) == 6  # third order: theta^3, I^3


def test_monte_carlo_euler_maruyama():
    """Independent check of the generator's noise normalisation (`white`: factor 2)."""
    rng = np.random.default_rng(20041015)
    N, dt, nsteps = 100_000, 0.01, 200  # s = 2
    p = NL
    th = rng.normal(0, np.sqrt(p["sigma0_2"]), N)
    ph = rng.normal(0, p["delta2"] / np.sqrt(p["c"]), N)
    integral = np.zeros(N)
    k1, k2 = np.sqrt(2 * dt) * p["delta1"], np.sqrt(2 * dt) * p["delta2"]
    for _ in range(nsteps):
        th_new = th + (-p["a"] * th - p["b"] * ph**2) * dt + k1 * rng.standard_normal(N)
        ph = ph - p["c"] * ph * dt + k2 * rng.standard_normal(N)
        integral += 0.5 * (th + th_new) * dt
        th = th_new
    s = nsteps * dt
    m = theory.nonlinear_moments(np.array([s]), **p)
    bias = 2 * p["a"] * dt
    for x, mean, var, m3 in (
        (th, m.theta_mean[0], m.theta_var[0], m.theta_m3[0]),
        (integral / s, m.Theta_mean[0], m.Theta_var[0], m.Theta_m3[0]),
    ):
        d = x - x.mean()
        se_mean = np.sqrt(var / N)
        se_var = np.sqrt(np.var(d**2) / N)
        se_m3 = np.sqrt(np.var(d**3) / N)
        assert abs(x.mean() - mean) < 4 * se_mean + bias * abs(mean)
        assert abs(np.mean(d**2) - var) < 4 * se_var + bias * var
        assert abs(np.mean(d**3) - m3) < 4 * se_m3 + bias * abs(m3)
    # the nonlinear shift is resolved: it is many standard errors away from zero
    assert abs(m.Theta_mean[0]) > 20 * np.sqrt(m.Theta_var[0] / N)


@pytest.mark.parametrize(
    "kw, name",
    [
        (dict(a=0.0), "a"),
        (dict(a=-1.0), "a"),
        (dict(c=0.0), "c"),
        (dict(delta1=-0.1), "delta1"),
        (dict(delta2=-0.1), "delta2"),
        (dict(sigma0_2=-1e-3), "sigma0_2"),
        (dict(phi0_var=-1.0), "phi0_var"),
        (dict(b=np.nan), "b"),
    ],
)
def test_bad_parameters_raise_naming_the_parameter(kw, name):
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        theory.nonlinear_moments(1.0, **dict(NL, **kw))


def test_bad_s_raises():
    with pytest.raises(ValueError, match=r"^s\b"):
        theory.nonlinear_moments([0.5, -1.0], **NL)
    with pytest.raises(ValueError, match=r"^s\b"):
        theory.nonlinear_moments([np.inf], **NL)


@pytest.mark.parametrize(
    "params",
    [
        dict(a=0.3, b=2.0, c=3.0, delta1=0.1, delta2=1.5, sigma0_2=0.05),
        dict(a=1.0, b=-0.4, c=0.5, delta1=0.2, delta2=0.6, sigma0_2=0.3, phi0_var=0.1),  # a = 2c
    ],
)
def test_against_multiprecision_matrix_exponential(params):
    """Exact solution exp(A s) m(0) at 34 digits (mpmath), unshifted variables."""
    mpmath = pytest.importorskip("mpmath")
    monomials, A = mo.moment_equations()
    vals = {
        mo.a: params["a"],
        mo.b: params["b"],
        mo.c: params["c"],
        mo.delta1: params["delta1"],
        mo.delta2: params["delta2"],
        mo.mu: 0,
    }
    f = sp.lambdify(list(vals), A, "mpmath")
    phi0_var = params.get("phi0_var") or params["delta2"] ** 2 / params["c"]
    s_vals = [0.02, 1.7, 40.0]
    with mpmath.workdps(34):
        M = mpmath.matrix(f(*[mpmath.mpf(v) for v in vals.values()]))

        def gauss(var, n):
            m = [mpmath.mpf(1), mpmath.mpf(0)]
            for k in range(2, n + 1):
                m.append((k - 1) * mpmath.mpf(var) * m[-2])
            return m

        th, ph = gauss(params["sigma0_2"], 3), gauss(phi0_var, 6)
        x0 = mpmath.matrix([th[i] * ph[j] if k == 0 else 0 for i, j, k in monomials])
        idx = {m: n for n, m in enumerate(monomials)}
        ref = {key: [] for key in ("theta_var", "theta_m3", "Theta_mean", "Theta_var", "Theta_m3")}
        for s in s_vals:
            X = mpmath.expm(M * s) * x0
            t1, t2, t3 = (X[idx[(n, 0, 0)]] for n in (1, 2, 3))
            j1, j2, j3 = (X[idx[(0, 0, n)]] / mpmath.mpf(s) ** n for n in (1, 2, 3))
            ref["theta_var"].append(float(t2 - t1**2))
            ref["theta_m3"].append(float(t3 - 3 * t1 * t2 + 2 * t1**3))
            ref["Theta_mean"].append(float(j1))
            ref["Theta_var"].append(float(j2 - j1**2))
            ref["Theta_m3"].append(float(j3 - 3 * j1 * j2 + 2 * j1**3))
    m = theory.nonlinear_moments(np.array(s_vals), **params)
    # round-off budget: 1e-12 relative, or 1e-12 of the natural scale sd^k for the k-th
    # central moment (a nearly Gaussian theta has m3 << sd^3, and m3 is formed from raw
    # moments of size ~sd^3: skewness is exact to 1e-12 absolute)
    sd = {"theta": np.sqrt(np.array(ref["theta_var"])), "Theta": np.sqrt(ref["Theta_var"])}
    for key, val in ref.items():
        var, what = key.split("_")
        if what == "m3":
            err = np.abs(getattr(m, key) - np.array(val))
            np.testing.assert_array_less(err, 1e-12 * sd[var] ** 3, err_msg=key)
        else:
            np.testing.assert_allclose(getattr(m, key), val, rtol=1e-12, atol=0, err_msg=key)


@pytest.mark.parametrize(
    "params",
    [
        dict(a=0.55, b=1.0, c=1.0, delta1=0.2262, delta2=0.3, sigma0_2=0.05),
        dict(a=1.0, b=-0.4, c=0.5, delta1=0.2, delta2=0.6, sigma0_2=0.3, phi0_var=0.1),
    ],
)
def test_third_moments_relative_accuracy_at_small_s(params):
    """Every moment to relative round-off for s from 1e-8 to 50, m3 included.

    m3 of theta and Theta vanishes like s^3 while E[theta^3] ~ 3 sigma_0^2 E[theta] ~ s:
    formed from raw moments it would lose ~eps/s^2 (relative error 2e-4 at s = 1e-6, the
    wrong sign at 1e-8).  Reference: the full hierarchy in unshifted variables propagated
    by an 80-digit mpmath matrix exponential, central moments formed at 80 digits (the
    cancellation costs <= 2 x 16 digits at s = 1e-8).  Budget: float64 round-off of the
    propagation (~40 products of a 30 x 30 matrix at s = 50, measured <= 3e-15): rtol 2e-14.
    """
    mpmath = pytest.importorskip("mpmath")
    monomials, A = mo.moment_equations()
    keys = (mo.a, mo.b, mo.c, mo.delta1, mo.delta2, mo.mu)
    f = sp.lambdify(keys, A, "mpmath")
    phi0_var = params.get("phi0_var") or params["delta2"] ** 2 / params["c"]
    s_vals = [1e-8, 1e-6, 1e-4, 1e-2, 1.0, 10.0, 50.0]
    names = ("theta_mean", "theta_var", "theta_m3", "Theta_mean", "Theta_var", "Theta_m3")
    ref = {k: [] for k in names}
    with mpmath.workdps(80):
        pv = [mpmath.mpf(params[k]) for k in ("a", "b", "c", "delta1", "delta2")]
        M = mpmath.matrix(f(*pv, 0))

        def gauss(var, n):
            m = [mpmath.mpf(1), mpmath.mpf(0)]
            for k in range(2, n + 1):
                m.append((k - 1) * mpmath.mpf(var) * m[-2])
            return m

        th, ph = gauss(params["sigma0_2"], 6), gauss(phi0_var, 12)
        x0 = mpmath.matrix([th[i] * ph[j] if k == 0 else 0 for i, j, k in monomials])
        idx = {m: n for n, m in enumerate(monomials)}
        for s in s_vals:
            X = mpmath.expm(M * mpmath.mpf(s)) * x0
            t1, t2, t3 = (X[idx[(n, 0, 0)]] for n in (1, 2, 3))
            j1, j2, j3 = (X[idx[(0, 0, n)]] / mpmath.mpf(s) ** n for n in (1, 2, 3))
            for k, v in zip(
                names,
                (t1, t2 - t1**2, t3 - 3 * t1 * t2 + 2 * t1**3)
                + (j1, j2 - j1**2, j3 - 3 * j1 * j2 + 2 * j1**3),
                strict=True,
            ):
                ref[k].append(float(v))
    m = theory.nonlinear_moments(np.array(s_vals), **params)
    for k in names:
        np.testing.assert_allclose(getattr(m, k), ref[k], rtol=2e-14, atol=0, err_msg=k)
