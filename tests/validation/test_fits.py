"""Estimators recover known parameters from synthetic samples of their laws.

Criterion (stated once): with a fixed seed, the estimate lies within 3 of its own
reported standard errors of the true value (a two-sided 99.7 % check were the seed
random); bootstrap standard errors are checked against the analytic ones.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from validation import analysis, fits

from ._synthetic import TRUE, make_catalogue, sample_sin_half_gaussian, thvar_stationary


def _within(est_value, true_value, se, k=3.0):
    assert np.isfinite(se) and se > 0
    assert abs(est_value - true_value) < k * se, (est_value, true_value, se)


def _truncated_geometric(rng, p, n_min, n_max, size):
    k = np.arange(n_min, n_max + 1)
    w = p ** (k - n_min)
    return rng.choice(k, size=size, p=w / w.sum())


def test_geometric_mle_open_and_truncated(rng):
    n = 2 + rng.geometric(1 - 0.37, size=5000) - 1
    f = fits.fit_geometric_mle(n, n_min=2)
    _within(f.params["p"], 0.37, f.stderr["p"])
    assert not f.quality.is_poor()
    # the analytic error of the closed-form MLE: sqrt(p (1-p)^2 / N)
    assert f.stderr["p"] == pytest.approx(np.sqrt(0.37 * (1 - 0.37) ** 2 / n.size), rel=0.05)
    m = _truncated_geometric(rng, 0.45, 2, 8, 4000)
    g = fits.fit_geometric_mle(m, n_min=2, n_max=8)
    _within(g.params["p"], 0.45, g.stderr["p"])
    # ignoring the truncation biases p downwards: the data must say so
    assert g.params["p"] > fits.fit_geometric_mle(m, n_min=2).params["p"]


def test_geometric_mle_detects_wrong_law(rng):
    n = 2 + rng.binomial(9, 0.3, size=5000)  # peaked at n ~ 4.7, not geometric
    f = fits.fit_geometric_mle(n, n_min=2, n_max=11)
    assert f.quality.is_poor()


def test_geometric_lsq(rng):
    n = 2 + rng.geometric(1 - 0.37, size=20000) - 1
    f = fits.fit_geometric_lsq(n, n_min=2, n_max=10, min_count=5)
    _within(f.params["p"], 0.37, f.stderr["p"])
    assert f.quality.dof == f.n_used - 2


def test_geometric_needs_data():
    with pytest.raises(fits.FitError):
        fits.fit_geometric_mle([2, 3], n_min=2)
    with pytest.raises(ValueError, match="integer"):
        fits.fit_geometric_mle([2.5, 3, 4, 5, 6, 7])


def _power_sample(rng, tau, n_min, n_max, size):
    k = np.arange(n_min, n_max + 1)
    w = k.astype(float) ** -tau
    return rng.choice(k, size=size, p=w / w.sum())


def test_power_mle_open_and_truncated(rng):
    n = _power_sample(rng, 2.0, 2, 1_000_000, 4000)  # tail beyond 1e6: 5e-7 of the mass
    f = fits.fit_power_mle(n, n_min=2)
    _within(f.params["tau"], 2.0, f.stderr["tau"])
    assert not f.quality.is_poor()
    m = _power_sample(rng, 1.5, 1, 50, 4000)
    g = fits.fit_power_mle(m, n_min=1, n_max=50)
    _within(g.params["tau"], 1.5, g.stderr["tau"])


def test_power_lsq(rng):
    n = _power_sample(rng, 2.0, 1, 100_000, 50000)
    f = fits.fit_power_lsq(n, n_min=2, n_max=30, min_count=5)
    _within(f.params["tau"], 2.0, f.stderr["tau"])


def test_diameter_exponent(rng):
    n = rng.integers(2, 15, size=8000)
    r = 1.2 * (n - 1) ** 0.66 * np.sqrt(rng.gamma(4.0, 0.25, n.size))
    f = fits.fit_diameter_exponent(n, r, offset=1)
    _within(f.params["nu"], 0.66, f.stderr["nu"])
    assert not f.quality.is_poor()
    g = fits.fit_diameter_exponent(n, r, offset=0, n_min=6)  # wrong variable: n, not n - 1
    assert g.params["nu"] > 0.66


def test_thvar_stationary_and_full(rng):
    s = np.arange(1.0, 15.0)
    truth = thvar_stationary(s, 0.093, 0.55)
    se = 0.03 * truth
    y = truth + se * rng.standard_normal(s.size)
    f = fits.fit_thvar(s, y, se, form="stationary")
    _within(f.params["sigma_eq2"], 0.093, f.stderr["sigma_eq2"])
    _within(f.params["a"], 0.55, f.stderr["a"])
    assert f.quality.dof == s.size - 2
    # full form with a transient: sigma0_2 = 2 sigma_eq2
    x = 0.55 * s
    full = thvar_stationary(s, 0.093, 0.55) + (0.186 - 0.093) * (1 - np.exp(-x)) ** 2 / x**2
    se = 0.01 * full
    y = full + se * rng.standard_normal(s.size)
    g = fits.fit_thvar(s, y, se, form="full")
    for k, v in (("sigma_eq2", 0.093), ("a", 0.55), ("sigma0_2", 0.186)):
        _within(g.params[k], v, g.stderr[k])
    # the stationary form absorbs this transient into shifted parameters with an
    # acceptable chi^2 (why the paper could not see it): its a is off by many SE
    st = fits.fit_thvar(s, y, se, form="stationary")
    assert abs(st.params["a"] - 0.55) > 10 * st.stderr["a"]


def test_thvar_parameter_at_its_bound_is_flagged(rng):
    """A profile falling as 1 / s (what thin DEM data gave) sends a to its bound 1e3
    with sigma_eq^2 along the ridge sigma_eq^2 / a = const: the fit says so
    (`Fit.at_bound`), and the estimates made from it are poor fits with the reason in
    their notes; a profile of the model itself has no parameter at a bound."""
    from validation.fits.bootstrap import _estimates_from

    s = np.arange(1.0, 15.0)
    y = 0.1 / s
    f = fits.fit_thvar(s, y, 0.01 * y, form="stationary")
    assert f.params["a"] == pytest.approx(1e3, rel=1e-6)
    assert f.at_bound == ("a",)
    est = _estimates_from(f, np.zeros((0, 2)))
    assert est["a"].at_bound and est["a"].poor_fit and "bound" in est["a"].notes
    assert not est["sigma_eq2"].at_bound
    assert est["a"].to_dict()["at_bound"] is True
    truth = thvar_stationary(s, 0.093, 0.55)
    g = fits.fit_thvar(s, truth * (1 + 0.03 * rng.standard_normal(s.size)), 0.03 * truth)
    assert g.at_bound == ()
    assert not _estimates_from(g, np.zeros((0, 2)))["a"].poor_fit


def test_s_of_n_mapping():
    assert np.array_equal(fits.s_of_n([2, 3]), [1.0, 2.0])
    assert np.array_equal(fits.s_of_n([2, 3], s_offset=0), [2.0, 3.0])
    with pytest.raises(ValueError, match="positive"):
        fits.s_of_n([1])


def test_azimuth_flatness(rng):
    phi = rng.uniform(-np.pi, np.pi, 72 * 400)
    f = fits.azimuth_flatness(phi)
    assert f.extra["counts"].size == 72
    assert f.quality.p_value > 1e-3
    # the rms deviation of pure counting noise is 1/sqrt(expected), to a few x 1/sqrt(2 * 72)
    assert f.params["rms_rel_dev"] == pytest.approx(f.extra["expected_rel_noise"], rel=0.3)
    # a 10 % cos modulation is found
    x = rng.uniform(0, 2 * np.pi, 200000)
    keep = rng.random(x.size) < (1 + 0.1 * np.cos(x)) / 1.1
    g = fits.azimuth_flatness(x[keep])
    assert g.quality.p_value < 1e-6 and g.params["max_rel_dev"] > 0.05
    with pytest.raises(ValueError, match="bin_deg"):
        fits.azimuth_flatness(phi, bin_deg=7)
    # Rayleigh test: none on the flat sample, a dipole 1 + 0.2 cos(phi - 30 deg) is found
    # with R = 0.1 (R of the law: half the cosine amplitude) and its direction
    assert f.extra["rayleigh_p"] > 1e-3
    x = rng.uniform(0, 2 * np.pi, 100000)
    x = x[rng.random(x.size) < (1 + 0.2 * np.cos(x - np.radians(30))) / 1.2]
    h = fits.azimuth_flatness(x, theta=np.full(x.size, 0.3))
    assert h.extra["rayleigh_p"] < 1e-10
    _within(h.params["dipole"], 0.1, h.stderr["dipole"])
    # angular SE ~ 1 / (R sqrt(2N)) = 1.4 deg here: 5 deg is 3.5 SE
    assert h.extra["mean_direction_deg"] == pytest.approx(30.0, abs=5.0)
    # vertical axes (Theta = 0) have no azimuth: left out and counted
    th = np.where(np.arange(phi.size) < 100, 0.0, 0.2)
    assert fits.azimuth_flatness(phi, theta=th).extra["undefined"] == 100


def test_exponential_tail(rng):
    x = 1.5 + rng.exponential(1 / 2.3, 3000)
    f = fits.fit_exponential_tail(x, x_min=1.5)
    _within(f.params["k"], 2.3, f.stderr["k"])


def test_pooled_chi2_matches_scipy_without_pooling(rng):
    obs = rng.poisson(50, 10).astype(float)
    exp = np.full(10, obs.sum() / 10)
    q = fits.pooled_chi2(obs, exp, n_params=0)
    ref = stats.chisquare(obs, exp)
    assert q.chi2 == pytest.approx(ref.statistic)
    assert q.p_value == pytest.approx(ref.pvalue)


def test_bootstrap_rows_and_standard_error(rng):
    boot = fits.ConfigBootstrap(np.arange(5), n_boot=3, seed=2)
    rows = np.array([0, 0, 1, 2, 2, 2, 4])
    for draw, idx in zip(boot.draws, boot.row_indices(rows), strict=True):
        expect = sum(int((rows == c).sum()) for c in draw)
        assert idx.size == expect
        assert np.array_equal(
            np.sort(rows[idx]), np.sort(np.repeat(draw, [(rows == c).sum() for c in draw]))
        )
    # stratified: the number per stratum is kept
    b2 = fits.ConfigBootstrap(np.arange(6), strata=[0, 0, 0, 1, 1, 1], n_boot=20, seed=1)
    for d in b2.draws:
        assert np.sum(d < 3) == 3
    # SE of a per-configuration mean: bootstrap ~ std/sqrt(M); relative spread of a
    # bootstrap SE with B = 400 is ~ 1/sqrt(2B) = 3.5 %, and its bias (M-1)/M ~ 1 %
    M = 200
    vals = rng.normal(4.6, 0.1, M)
    data = {"config": np.arange(M), "Z": vals}
    boot = fits.ConfigBootstrap(np.arange(M), n_boot=400, seed=3)
    est, fit, reps = fits.bootstrap_fit(lambda t: fits.fit_mean(t["Z"], name="Z"), data, boot)
    assert est["Z"].stderr == pytest.approx(fit.stderr["Z"], rel=0.15)
    assert est["Z"].n_boot_failed == 0 and reps.shape == (400, 1)


def test_bootstrap_counts_failures():
    data = {"config": np.arange(6), "n": np.array([2, 2, 2, 2, 2, 3])}
    boot = fits.ConfigBootstrap(np.arange(6), n_boot=50, seed=0)
    est, _, _ = fits.bootstrap_fit(lambda t: fits.fit_geometric_mle(t["n"], n_min=2), data, boot)
    # replicates that miss configuration 5 have every size = 2 and fail: they are counted
    assert 0 < est["p"].n_boot_failed < 50


def test_half_gaussian_sin(rng):
    th = sample_sin_half_gaussian(rng, np.full(4000, 0.08))
    f = fits.fit_half_gaussian_sin(th)
    _within(f.params["sigma2"], 0.08, f.stderr["sigma2"])
    assert not f.quality.is_poor()
    with pytest.raises(ValueError, match="theta"):
        fits.fit_half_gaussian_sin(np.full(10, -0.1))


def test_analyse_recovers_synthetic_parameters():
    bridges, configs = make_catalogue(configs_per_phi=20, seed=11)
    opt = analysis.AnalysisOptions(n_boot=30, seed=5, nonlinear=False)
    an = analysis.analyse(bridges, configs, opt)
    est = an.estimates
    for key in ("p", "p_mle", "nu_lin", "sigma_eq2", "a", "zeta_vertical", "zeta_horizontal"):
        _within(est[key].value, TRUE[key.replace("_mle", "")], est[key].stderr)
        assert est[key].n_boot == 30
    assert est["Z"].value == pytest.approx(4.6, abs=4 * est["Z"].stderr)
    assert an.reference_phi == 0.58
    assert set(an.per_phi) == {0.56, 0.58}
    assert an.counts["configurations"] == 40
    from validation.quantities import ANGLE_VARIANCE

    prof = an.result(ANGLE_VARIANCE, 0.58).profile
    assert np.all(np.diff(prof.n) > 0) and np.all(prof.se > 0)


def test_analyse_reports_missing_columns():
    bridges, configs = make_catalogue(configs_per_phi=2, seed=1)
    with pytest.raises(ValueError, match="theta"):
        analysis.analyse(bridges.drop(columns="theta"), configs)


def test_nonlinear_moments_fit_recovers_the_linear_model(rng):
    # b = 0: Theta(s) is Gaussian, mean 0, variance Thvar (a, sigma_eq2 = delta1^2 / a, sigma0_2)
    import theory

    a, d1, s0 = 0.55, np.sqrt(0.093 * 0.55), 0.15
    n = np.repeat(np.arange(2, 11), 3000)
    var = theory.mean_angle_variance(n - 1.0, a=a, sigma_eq2=d1**2 / a, sigma0_2=s0)
    theta = rng.normal(0.0, np.sqrt(var))
    f = fits.fit_nonlinear_moments(n, theta, linear=True)
    for k, v in (("a", a), ("delta1", d1), ("sigma0_2", s0)):
        _within(f.params[k], v, f.stderr[k])
    assert not f.quality.is_poor()
    m = f.extra["predict"](np.array([1.0, 5.0]))
    assert np.allclose(m.Theta_mean, 0.0)


def test_base_extension_densities_are_normalised(rng):
    n = rng.integers(2, 8, 5000)
    b = 0.5 * np.sqrt(n) * rng.gamma(6.0, 1 / 6.0, n.size)
    d = fits.base_extension_distributions(n, b, sizes=(2, 4, 6))
    w = np.diff(d["edges"])
    assert np.sum(d["overall"] * w) == pytest.approx(1.0)
    for k in (2, 4, 6):
        assert np.sum(d["conditional"][k] * w) == pytest.approx(1.0)
        assert d["counts"][k] == int(np.sum(n == k))
    assert np.sum(d["x_density"] * np.diff(d["x_edges"])) == pytest.approx(1.0)
    assert d["mean_b"] == pytest.approx(b.mean())


def test_complex_dominance_size():
    # complex fraction per n: 0.1, 0.3, 0.45, 0.6, 0.55, 0.8 for n = 2..7 -> crossover at 5
    frac = {2: 0.1, 3: 0.3, 4: 0.45, 5: 0.6, 6: 0.55, 7: 0.8}
    n, lin = [], []
    for k, f in frac.items():
        m = 20
        n += [k] * m
        lin += [True] * (m - round(f * m)) + [False] * round(f * m)
    f = fits.complex_dominance_size(np.array(n), np.array(lin))
    assert f.params["n_cross"] == 5.0
    with pytest.raises(fits.FitError):
        fits.complex_dominance_size(np.array([2, 3]), np.array([True, True]))
