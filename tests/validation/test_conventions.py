"""The readings of the variance of the mean angle (figvar), the signed projected tilts and
the nonlinear model fitted to them (fignonlin), the diameter conventions (figrall).

Statistical tests: z-tests of a sample mean against its expectation, two-sided, at
|z| < 4 (level ~6e-5 per assertion); expectations include the stated small-angle biases.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from validation import analysis
from validation.fits import (
    angle_moment_profile,
    fit_half_gaussian_sin,
    fit_nonlinear_signed,
    projected_tilts,
    signed_tilt_moments,
)


def _isotropic_axes(rng, sigma2, size):
    """Main axes with an isotropic Gaussian tilt: (t_x, t_y) iid N(0, sigma2), polar angle
    Theta = |t| exactly (the exponential map), azimuth atan2(t_y, t_x)."""
    t = rng.normal(0.0, math.sqrt(sigma2), (size, 2))
    th = np.hypot(t[:, 0], t[:, 1])
    phi = np.arctan2(t[:, 1], t[:, 0])
    axes = np.stack([np.sin(th) * np.cos(phi), np.sin(th) * np.sin(phi), np.cos(th)], axis=1)
    return th, axes


@pytest.mark.parametrize("sigma2", [0.01, 0.05])
def test_readings_of_the_variance_on_isotropic_gaussian_tilts(sigma2):
    """<Theta^2> = 2 sigma^2 exactly; <Theta^2>/2 = sigma^2; the sin-corrected half-Gaussian
    MLE tends to sigma^2 (1 + sigma^2 / 3) (the density Theta e^{-Theta^2/2 sigma^2} read
    as sin Theta x half-Gaussian, to first order in sigma^2); the projected tilt
    atan(tan Theta cos phi) has <Theta_x^2> = sigma^2 (1 + 2 sigma^2 / 3) + O(sigma^6)."""
    rng = np.random.default_rng(7)
    size = 40_000
    th, ax = _isotropic_axes(rng, sigma2, size)
    n = np.full(size, 4)
    tilts = projected_tilts(ax[:, 0], ax[:, 1], -ax[:, 2])  # the axis is undirected
    prof = {
        m: angle_moment_profile(n, th, measure=m, tilts=tilts)
        for m in ("raw", "raw_half", "central", "projected")
    }
    v = {m: f.params["sigma2_4"] for m, f in prof.items()}
    se = {m: f.stderr["sigma2_4"] for m, f in prof.items()}
    assert v["raw"] == pytest.approx(2 * v["raw_half"], rel=1e-15)
    assert v["central"] == pytest.approx(np.mean(th**2) - np.mean(th) ** 2, rel=1e-12)
    # Rayleigh: Var(Theta) = (2 - pi / 2) sigma^2
    assert abs(v["central"] - (2 - math.pi / 2) * sigma2) < 4 * se["central"]
    assert abs(v["raw_half"] - sigma2) < 4 * se["raw_half"]
    sin_fit = fit_half_gaussian_sin(th)
    want = sigma2 * (1 + sigma2 / 3)
    assert abs(sin_fit.params["sigma2"] - want) < 4 * sin_fit.stderr["sigma2"] + sigma2**3
    want = sigma2 * (1 + 2 * sigma2 / 3)
    assert abs(v["projected"] - want) < 4 * se["projected"] + 4 * sigma2**3
    # the projected tilts are symmetric: odd moments vanish within their errors
    mom = signed_tilt_moments(n, tilts)
    assert abs(mom["m1"][0]) < 4 * mom["m1_se"][0]
    assert abs(mom["m3"][0]) < 4 * mom["m3_se"][0]


def test_projected_tilts_orient_the_axis_upwards():
    tx, ty = projected_tilts([1.0, -1.0], [0.0, 0.0], [1.0, -1.0])
    np.testing.assert_allclose(tx, [math.pi / 4, math.pi / 4])
    np.testing.assert_allclose(ty, [0.0, 0.0])
    with pytest.raises(ValueError, match="same shape"):
        projected_tilts([1.0], [0.0, 1.0], [1.0])


def test_moment_profile_errors():
    with pytest.raises(ValueError, match="measure must be one of"):
        angle_moment_profile([2, 3], [0.1, 0.2], measure="degrees")
    with pytest.raises(ValueError, match="needs tilts"):
        angle_moment_profile([2, 3], [0.1, 0.2], measure="projected")


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"theta_variance": "deg"}, "theta_variance"),
        ({"theta_alternatives": ("raw", "raw")}, "theta_alternatives"),
        ({"theta_alternatives": ("sin_half_gaussian",)}, "theta_alternatives"),
        ({"theta_n_min": 0}, "theta_n_min"),
        ({"theta_n_max": 1}, "theta_n_max"),
        ({"s_offset": 2.0}, "s_offset"),
        ({"s_offset_alt": float("nan")}, "s_offset_alt"),
        ({"end_to_end_rule": "longest"}, "end_to_end_rule"),
        ({"nu_all_n_max": 3}, "nu_all_n_max"),
    ],
)
def test_analysis_options_are_validated(kw, match):
    with pytest.raises(ValueError, match=match):
        analysis.AnalysisOptions(**kw)


def test_alternatives_leave_the_headline_numbers_unchanged():
    """The other readings are reported beside today's keys without changing them; the
    headline reading chosen by `theta_variance` is the same fit as its alternative key."""
    from ._synthetic import make_catalogue

    bridges, configs = make_catalogue(configs_per_phi=6, seed=5)
    kw = dict(n_boot=6, seed=1, nonlinear=False)
    base = analysis.analyse(bridges, configs, analysis.AnalysisOptions(**kw))
    none = analysis.analyse(bridges, configs, analysis.AnalysisOptions(theta_alternatives=(), **kw))
    for k in ("sigma_eq2", "a", "sigma_eq2_full", "a_alt_s", "sigma2_n4"):
        assert base.estimates[k].value == none.estimates[k].value, k
        assert base.estimates[k].stderr == none.estimates[k].stderr, k
    half = analysis.analyse(
        bridges, configs, analysis.AnalysisOptions(theta_variance="raw_half", **kw)
    )
    assert half.estimates["sigma_eq2"].value == base.estimates["sigma_eq2_raw_half"].value
    # the synthetic angles follow the sin x half-Gaussian law, so raw <Theta^2> / 2 and
    # sigma^2 of the law agree to O(sigma^2): sigma_eq^2 within 3 combined errors + 5 %
    e, r = base.estimates["sigma_eq2"], base.estimates["sigma_eq2_raw_half"]
    assert abs(e.value - r.value) < 3 * math.hypot(e.stderr, r.stderr) + 0.05 * e.value
    assert base.estimates["sigma_eq2_raw"].value == pytest.approx(2 * r.value, rel=1e-6)


def test_end_to_end_rule_of_the_table_is_checked():
    from ._synthetic import make_catalogue

    bridges, configs = make_catalogue(configs_per_phi=2, seed=5)
    bridges["end_to_end_rule"] = "max"
    opt = analysis.AnalysisOptions(n_boot=0, nonlinear=False, theta_alternatives=())
    with pytest.raises(ValueError, match="end_to_end was made with rule"):
        analysis.analyse(bridges, configs, opt)
    an = analysis.analyse(
        bridges,
        configs,
        analysis.AnalysisOptions(
            n_boot=0, nonlinear=False, theta_alternatives=(), end_to_end_rule="max"
        ),
    )
    assert "'max'" in an.estimates["nu_all"].notes


def _signed_synthetic(b, *, n_per, seed, sizes=range(2, 11)):
    """Independent model paths per size (theory.simulate_paths), Theta(s = n - 1), taken as
    the two projected tilts of n_per bridges per size, each with a random sign (the
    packing's reflection symmetry)."""
    import theory

    rng = np.random.default_rng(seed)
    P = theory.ModelParams(a=0.55, b=b, c=1.0, delta1=0.2, delta2=1.0, sigma0_2=0.05)
    sizes = np.array(list(sizes))
    r = theory.simulate_paths(
        P, (sizes - 1).astype(float), 2 * n_per * sizes.size, seed=seed, dt=0.05
    )
    th = np.asarray(r.Theta)

    def block(j, i):
        return th[(2 * i + j) * n_per : (2 * i + j + 1) * n_per, i]

    tx = np.concatenate([block(0, i) for i in range(sizes.size)])
    ty = np.concatenate([block(1, i) for i in range(sizes.size)])
    sign = rng.choice([-1.0, 1.0], size=(2, tx.size))
    return np.repeat(sizes, n_per), (sign[0] * tx, sign[1] * ty)


@pytest.mark.slow
def test_signed_fit_with_planted_b_zero():
    """b = 0 planted: b^2 within 3 errors of 0 and the Delta chi^2 test does not reject at 1 %."""
    n, tilts = _signed_synthetic(0.0, n_per=2000, seed=1)
    f = fit_nonlinear_signed(n, tilts)
    assert f.params["b2"] < 3 * f.stderr["b2"] + 1e-12
    assert f.extra["lr_p"] > 0.01
    assert abs(f.params["a"] - 0.55) < 3 * f.stderr["a"]


@pytest.mark.slow
def test_signed_fit_with_planted_b_nonzero():
    """b = 1 planted: |b| recovered within 3 reported errors and b = 0 rejected at 1e-4."""
    n, tilts = _signed_synthetic(1.0, n_per=2000, seed=2)
    f = fit_nonlinear_signed(n, tilts)
    assert abs(f.params["b"] - 1.0) < 3 * f.stderr["b"]
    assert f.extra["lr_p"] < 1e-4
