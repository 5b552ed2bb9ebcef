"""Closed forms (theory.closed_forms) against the sympy derivations and quadrature.

Error budget: the closed forms are float64 evaluations of exact formulas, so they must
agree with a 50-digit mpmath evaluation of the sympy-derived expressions to a few ulp
(rtol 1e-13 leaves room for ~50 ulp of accumulated round-off); quadrature references use
scipy's adaptive rules at epsabs/epsrel 1e-13, compared at rtol 1e-10.
"""

import mpmath
import numpy as np
import pytest
import scipy.integrate as si
import sympy as sp

import theory
from theory import symbolic as sym

PARAMS = [
    dict(a=0.55, sigma_eq2=0.093, sigma0_2=0.2),  # the paper's fit (figvar), sigma_0 guessed
    dict(a=2.0, sigma_eq2=0.5, sigma0_2=0.01),
    dict(a=0.1, sigma_eq2=0.02, sigma0_2=0.02),  # stationary start
]
S_GRID = np.array([0.0, 1e-12, 1e-8, 1e-5, 1e-3, 0.05, 0.199, 0.2, 0.363, 1.0, 3.7, 20.0, 150.0])


def _mp_reference(label, **params):
    """Multi-precision evaluation of the sympy-derived expression (independent of
    closed_forms): a function of s, evaluated at the current mpmath precision with the
    parameters passed as exact binary floats."""
    expr = sym.derivations()[label]
    g = sp.lambdify((sym.s, sym.a, sym.sigma_eq2, sym.sigma0_2), expr, modules="mpmath")
    args = [mpmath.mpf(params[k]) for k in ("a", "sigma_eq2", "sigma0_2")]
    return lambda s: g(s, *args)


@pytest.mark.parametrize("params", PARAMS)
def test_mean_angle_variance_matches_sympy_Thvar_to_roundoff(params):
    f = _mp_reference("Thvar", **params)
    with mpmath.workdps(60):
        ref = np.array(
            [
                float(f(mpmath.mpf(x))) if x > 0 else params["sigma0_2"]  # s = 0: the limit
                for x in S_GRID
            ]
        )
    got = theory.mean_angle_variance(S_GRID, **params)
    np.testing.assert_allclose(got, ref, rtol=1e-13, atol=0)


def test_mean_angle_variance_small_s_against_series():
    """Near s ~ 1e-8 the direct form loses ~eps/(a s) ~ 1e-8; the series must not."""
    p = PARAMS[0]
    ser = sp.series(sym.derivations()["Thvar"], sym.s, 0, 4).removeO()
    subs = {sym.a: p["a"], sym.sigma_eq2: p["sigma_eq2"], sym.sigma0_2: p["sigma0_2"]}
    f = sp.lambdify(sym.s, ser.subs(subs), "mpmath")
    s = np.array([1e-10, 1e-8, 3e-8, 1e-6])
    with mpmath.workdps(40):
        ref = np.array([float(f(mpmath.mpf(x))) for x in s])  # truncation O(s^4) < 1e-24
    np.testing.assert_allclose(theory.mean_angle_variance(s, **p), ref, rtol=4e-16, atol=0)
    assert theory.mean_angle_variance(0.0, **p) == p["sigma0_2"]
    assert np.isfinite(theory.mean_angle_variance(np.zeros(3), **p)).all()


@pytest.mark.parametrize("params", PARAMS[:2])
def test_mean_angle_variance_equals_double_quadrature_of_thcor(params):
    """Thdef + thcor: <Theta^2>(s) = s^-2 int_0^s int_0^s <theta(u) theta(v)> du dv.

    dblquad over the ordered triangle u < v (twice), where the integrand is smooth (the
    kink of e^{-a|u - v|} lies on the boundary), at epsrel 1e-12.
    """
    for s in (0.3, 2.5, 11.0):
        val, err = si.dblquad(
            lambda u, v: float(theory.link_angle_correlation(v, u, **params)),
            0.0,
            s,
            0.0,
            lambda v: v,
            epsabs=0.0,
            epsrel=1e-12,
        )
        assert err < 1e-11 * abs(val)
        np.testing.assert_allclose(
            theory.mean_angle_variance(s, **params), 2 * val / s**2, rtol=1e-10
        )


@pytest.mark.parametrize("params", PARAMS)
def test_link_angle_correlation_and_variance_match_sympy(params):
    der = sym.derivations()
    subs = {
        sym.a: params["a"],
        sym.sigma_eq2: params["sigma_eq2"],
        sym.sigma0_2: params["sigma0_2"],
    }
    f = sp.lambdify((sym.s, sym.s2), der["thcor"].subs(subs), "mpmath")
    g = sp.lambdify(sym.s, der["thvar_link"].subs(subs), "mpmath")
    s = np.array([0.0, 0.3, 1.0, 4.0, 4.0, 17.0])
    s2 = np.array([0.0, 1.1, 1.0, 0.5, 9.0, 17.0])
    with mpmath.workdps(40):
        ref = np.array([float(f(mpmath.mpf(x), mpmath.mpf(y))) for x, y in zip(s, s2, strict=True)])
        refv = np.array([float(g(mpmath.mpf(x))) for x in s])
    np.testing.assert_allclose(theory.link_angle_correlation(s, s2, **params), ref, rtol=1e-13)
    np.testing.assert_allclose(theory.link_angle_variance(s, **params), refv, rtol=1e-13)
    # symmetric, and the diagonal is the variance
    np.testing.assert_allclose(
        theory.link_angle_correlation(s2, s, **params),
        theory.link_angle_correlation(s, s2, **params),
        rtol=1e-15,
    )
    np.testing.assert_allclose(theory.link_angle_correlation(s, s, **params), refv, rtol=1e-13)


def test_stationary_term_and_asymptotes():
    p = PARAMS[0]
    s = np.array([0.0, 1e-9, 0.1, 1.0, 30.0])
    stat = theory.mean_angle_variance_stationary(s, a=p["a"], sigma_eq2=p["sigma_eq2"])
    full = theory.mean_angle_variance(
        s, a=p["a"], sigma_eq2=p["sigma_eq2"], sigma0_2=p["sigma_eq2"]
    )
    np.testing.assert_allclose(stat, full, rtol=1e-15)
    assert stat[0] == p["sigma_eq2"]
    # thas: <Theta^2> (a s)^2 - 2 sigma_eq^2 a s -> sigma_0^2 - 3 sigma_eq^2 (next order,
    # derived here with sympy), correction beyond that ~ e^{-a s}: at a s = 40, < 1e-15
    der = sym.derivations()
    nxt = sp.limit((der["Thvar"] - der["thas"]) * (sym.a * sym.s) ** 2, sym.s, sp.oo).subs(
        {sym.a: p["a"], sym.sigma_eq2: p["sigma_eq2"], sym.sigma0_2: p["sigma0_2"]}
    )
    s_big = 40.0 / p["a"]
    x = p["a"] * s_big
    lhs = (
        theory.mean_angle_variance(s_big, **p) * x**2
        - theory.mean_angle_variance_asymptote(s_big, a=p["a"], sigma_eq2=p["sigma_eq2"]) * x**2
    )
    np.testing.assert_allclose(lhs, float(nxt), rtol=1e-9)  # cancellation: 2 sigma x^2 * eps
    # zed: <Z^2> = s^2 <Theta^2>, slope 2 sigma_eq^2 / a at large s
    z2 = theory.vertical_extension_variance(np.array([1e4, 2e4]), **p)
    np.testing.assert_allclose(np.diff(z2) / 1e4, 2 * p["sigma_eq2"] / p["a"], rtol=1e-12)


def test_length_distribution_fexp():
    p = 0.37
    n = np.arange(0, 200)
    f = theory.length_distribution(n, p)
    # exact partial sum 1 - p^200 (~1e-87): normalised over n >= 0
    assert abs(f.sum() - 1.0) < 1e-15
    np.testing.assert_allclose((n * f).sum(), p / (1 - p), rtol=1e-14)
    np.testing.assert_allclose(f[1:] / f[:-1], p, rtol=1e-13)
    assert theory.length_mean(p) == pytest.approx(p / (1 - p), rel=1e-15)
    # shifted support: normalised over n >= n_min, zero below
    g = theory.length_distribution(n, p, n_min=2)
    assert g[0] == 0 and g[1] == 0 and g[2] == pytest.approx(1 - p, rel=1e-15)
    assert abs(g.sum() - 1.0) < 1e-15
    assert theory.length_mean(p, n_min=2) == pytest.approx(2 + p / (1 - p), rel=1e-15)
    with pytest.raises(ValueError, match="n must be integer"):
        theory.length_distribution([1.5], p)


def test_survival_density_alpha():
    p = 0.37
    alpha = theory.alpha_from_p(p)
    assert alpha == pytest.approx(-np.log(p), rel=1e-15)
    # the paper's p ~ 0.37 <-> alpha ~ 0.99
    assert round(float(alpha), 2) == 0.99
    n = np.arange(0, 400)
    tail = np.cumsum(theory.length_distribution(n, p)[::-1])[::-1]  # P(N >= n), p^400 ~ 0
    np.testing.assert_allclose(theory.survival(n[:30], alpha), tail[:30], rtol=1e-13)
    val, _ = si.quad(lambda s: float(theory.length_density(s, alpha)), 0, np.inf)
    assert abs(val - 1) < 1e-12
    # f = -dS/ds: central difference, truncation h^2 S'''/6 ~ 1e-11
    h = 1e-5
    s = np.array([0.3, 2.0])
    np.testing.assert_allclose(
        -(theory.survival(s + h, alpha) - theory.survival(s - h, alpha)) / (2 * h),
        theory.length_density(s, alpha),
        rtol=1e-9,
    )


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: theory.mean_angle_variance(1.0, a=0.0, sigma_eq2=1, sigma0_2=1), "a"),
        (lambda: theory.mean_angle_variance(1.0, a=-1.0, sigma_eq2=1, sigma0_2=1), "a"),
        (lambda: theory.mean_angle_variance(1.0, a=1.0, sigma_eq2=-1, sigma0_2=1), "sigma_eq2"),
        (lambda: theory.mean_angle_variance(1.0, a=1.0, sigma_eq2=1, sigma0_2=-1), "sigma0_2"),
        (lambda: theory.mean_angle_variance([1.0, -0.1], a=1, sigma_eq2=1, sigma0_2=1), "s"),
        (lambda: theory.mean_angle_variance(np.nan, a=1, sigma_eq2=1, sigma0_2=1), "s"),
        (lambda: theory.link_angle_correlation(1.0, -2.0, a=1, sigma_eq2=1, sigma0_2=1), "s2"),
        (lambda: theory.link_angle_variance(1.0, a=np.inf, sigma_eq2=1, sigma0_2=1), "a"),
        (lambda: theory.mean_angle_variance_stationary(1.0, a=-2, sigma_eq2=1), "a"),
        (lambda: theory.length_distribution([1, 2], 1.0), "p"),
        (lambda: theory.length_distribution([1, 2], 0.0), "p"),
        (lambda: theory.length_distribution([1, 2], 0.5, n_min=1.5), "n_min"),
        (lambda: theory.survival(1.0, 0.0), "alpha"),
        (lambda: theory.survival(-1.0, 1.0), "s"),
        (lambda: theory.alpha_from_p(1.2), "p"),
    ],
)
def test_bad_parameters_raise_naming_the_parameter(call, name):
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        call()


def test_jax_traceable_and_differentiable():
    jax = pytest.importorskip("jax")
    import jax.numpy as jnp

    p = PARAMS[0]
    s = np.array([0.0, 1e-9, 0.1, 0.5, 5.0])
    f = jax.jit(lambda s, a: theory.mean_angle_variance(s, a=a, sigma_eq2=0.093, sigma0_2=0.2))
    out = f(jnp.asarray(s), p["a"])
    assert out.dtype == jnp.float64
    np.testing.assert_allclose(np.asarray(out), theory.mean_angle_variance(s, **p), rtol=1e-15)
    # d/ds at s = 0 from the sympy series: -a (sigma_eq^2 / 3 + sigma_0^2 - sigma_eq^2)
    dthvar = sp.limit(sp.diff(sym.derivations()["Thvar"], sym.s), sym.s, 0)
    ref = float(
        dthvar.subs({sym.a: p["a"], sym.sigma_eq2: p["sigma_eq2"], sym.sigma0_2: p["sigma0_2"]})
    )
    grad = jax.grad(lambda x: f(x, p["a"]))(0.0)
    np.testing.assert_allclose(float(grad), ref, rtol=1e-14)
    # a jax array in gives a jax array out for every closed form
    x = jnp.asarray(s)
    for out, ref in (
        (
            theory.link_angle_correlation(x, x / 2, **p),
            theory.link_angle_correlation(s, s / 2, **p),
        ),
        (theory.link_angle_variance(x, **p), theory.link_angle_variance(s, **p)),
        (theory.survival(x, 0.9), theory.survival(s, 0.9)),
    ):
        assert isinstance(out, jax.Array)
        np.testing.assert_allclose(np.asarray(out), ref, rtol=1e-15)


# ---------------------------------------------------------------------------------------
# Relative accuracy when sigma_0^2 << sigma_eq^2 at small a s.  The printed forms cancel
# there (relative error ~eps/(a s), 0.0 at a s = 1e-17).  Reference: the same formulas in
# mpmath at 120 digits (enough for the cancellation 2x - 3 + 4e^{-x} - e^{-2x} ~ 2x^3/3 at
# x = 1e-17), the parameters as exact binary floats.  Budget: a handful of float64
# operations at <= 0.5 ulp each, the series/expm1 evaluations at ~1 ulp, and the rounding
# of x = a s (|d ln f / d ln x| <= 2): 4 ulp = 4 * 2.2e-16 relative.  The exponentials
# of `thcor` are conditioned by their argument y = a (s + s'), which float64 carries with
# a relative rounding of ~1 ulp: their budget is 4 ulp * (1 + y).
_ULP = np.finfo(float).eps
_X_ACC = np.concatenate([[1e-17, 1e-14, 1e-11, 1e-8], np.geomspace(1e-6, 1e3, 181)])
_RATIOS = (0.0, 1e-8, 1.0, 10.0)


def _mp_thvar(x, a, seq, s0):
    x, a, seq, s0 = (mpmath.mpf(v) for v in (x, a, seq, s0))
    y = a * x
    e = mpmath.exp(-y)
    return float(2 * seq * (y - 1 + e) / y**2 + (s0 - seq) * (1 - e) ** 2 / y**2)


def _mp_thcor(x, x2, a, seq, s0):
    x, x2, a, seq, s0 = (mpmath.mpf(v) for v in (x, x2, a, seq, s0))
    return float(seq * mpmath.exp(-a * abs(x - x2)) + (s0 - seq) * mpmath.exp(-a * (x + x2)))


@pytest.mark.parametrize("ratio", _RATIOS)
@pytest.mark.parametrize("a", [1.0, 0.55])
def test_thvar_thcor_relative_accuracy_small_sigma0(ratio, a):
    seq = 0.093
    s0 = ratio * seq
    s = _X_ACC / a
    s2 = 0.7 * s
    with mpmath.workdps(120):
        ref_var = np.array([_mp_thvar(x, a, seq, s0) for x in s])
        ref_link = np.array([_mp_thcor(x, x, a, seq, s0) for x in s])
        ref_cor = np.array([_mp_thcor(x, y, a, seq, s0) for x, y in zip(s, s2, strict=True)])
    kw = dict(a=a, sigma_eq2=seq, sigma0_2=s0)
    for got, ref, cond in (
        (theory.mean_angle_variance(s, **kw), ref_var, 1.0),
        (theory.link_angle_variance(s, **kw), ref_link, 1.0 + 2 * a * s),
        (theory.link_angle_correlation(s, s2, **kw), ref_cor, 1.0 + a * (s + s2)),
    ):
        rel = np.abs(got - ref) / np.abs(ref)
        assert np.all(rel <= 4 * _ULP * cond), np.max(rel / cond) / _ULP


def test_mean_angle_variance_limits_at_zero_and_infinity():
    kw = dict(a=0.55, sigma_eq2=0.093, sigma0_2=0.02)
    out = theory.mean_angle_variance(np.array([0.0, np.inf]), **kw)
    assert out[0] == 0.02 and out[1] == 0.0
    assert theory.mean_angle_variance_stationary(np.inf, a=0.55, sigma_eq2=0.093) == 0.0


def test_vertical_extension_variance_grows_without_bound():
    # zed: s^2 <Theta^2>(s) ~ 2 sigma_eq^2 s / a, so the limit s -> inf is inf (not inf * 0)
    kw = dict(a=0.55, sigma_eq2=0.093, sigma0_2=0.02)
    out = theory.vertical_extension_variance(np.array([1e8, np.inf]), **kw)
    assert out[1] == np.inf
    assert out[0] == pytest.approx(2 * 0.093 * 1e8 / 0.55, rel=1e-7)
