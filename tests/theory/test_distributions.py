"""Tests of theory.distributions: Theta(s) laws (Thvar, nonlinear moments) and figgauss.

Statistical checks use fixed seeds; thresholds are stated per test (z-tests at 3 SE with
the SE reported by the fit, Kolmogorov-Smirnov at level 1 %).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, stats

import theory
from theory import (
    ModelParams,
    fit_sin_half_gaussian_histogram,
    fit_sin_half_gaussian_mle,
    gaussian_theta_pdf,
    mean_angle_variance,
    nonlinear_moments,
    predicted_theta_distributions,
    sample_sin_half_gaussian,
    sin_half_gaussian_cdf,
    sin_half_gaussian_norm,
    sin_half_gaussian_pdf,
)

PAPER_B0 = ModelParams(
    a=0.55, b=0.0, c=1.0, delta1=math.sqrt(0.093 * 0.55), delta2=0.3, sigma0_2=0.02
)


@pytest.mark.parametrize("s", [0.0, 0.5, 4.0, 40.0])
def test_gaussian_theta_pdf_normalised_with_Thvar_variance(s):
    var = float(
        mean_angle_variance(
            s, a=PAPER_B0.a, sigma_eq2=PAPER_B0.sigma_eq2, sigma0_2=PAPER_B0.sigma0_2
        )
    )
    f = lambda x: float(gaussian_theta_pdf(x, s, params=PAPER_B0))
    norm = integrate.quad(f, -np.inf, np.inf)[0]
    second = integrate.quad(lambda x: x * x * f(x), -np.inf, np.inf)[0]
    assert norm == pytest.approx(1.0, abs=1e-10)
    assert second == pytest.approx(var, rel=1e-8)


def test_gaussian_theta_pdf_refuses_b_nonzero():
    p = ModelParams(a=0.55, b=1.0, c=1.0, delta1=0.2, delta2=0.3, sigma0_2=0.0)
    with pytest.raises(ValueError, match="b must be 0"):
        gaussian_theta_pdf(0.0, 1.0, params=p)


def test_predicted_b0_is_exact_gaussian():
    d = predicted_theta_distributions(PAPER_B0, [1.0, 5.0])
    assert all(x.gaussian for x in d)
    x = np.linspace(-1, 1, 7)
    assert np.allclose(d[1].pdf(x), gaussian_theta_pdf(x, 5.0, params=PAPER_B0), rtol=1e-14)


def test_predicted_b_nonzero_kde_and_exact_moments():
    """KDE of 5000 paths of a 20000-path ensemble: normalised (fine-grid trapezoid), and
    its mean equals the sample mean (a Gaussian KDE preserves it), which must lie within
    3 SE of the exact mean."""
    p = ModelParams(a=0.55, b=2.0, c=1.5, delta1=0.3, delta2=0.6, sigma0_2=0.05)
    s = [1.0, 4.0]
    d = predicted_theta_distributions(p, s, n_paths=20_000, seed=3, dt=0.05, max_kde_samples=5000)
    ex = nonlinear_moments(np.array(s), **p.moment_kwargs())
    for k, dk in enumerate(d):
        assert not dk.gaussian
        assert dk.mean == ex.Theta_mean[k] and dk.var == ex.Theta_var[k]
        assert dk.m3 == ex.Theta_m3[k] and dk.skewness < 0  # b > 0 skews to negative
        lo, hi = dk.samples.min() - 1, dk.samples.max() + 1
        x = np.linspace(lo, hi, 4001)  # grid step << KDE bandwidth: trapezoid error ~1e-9
        f = dk.pdf(x)
        assert np.trapezoid(f, x) == pytest.approx(1.0, abs=1e-6)
        kde_mean = np.trapezoid(x * f, x)
        se = dk.samples.std() / math.sqrt(dk.samples.size)
        assert abs(kde_mean - dk.samples.mean()) < 1e-6
        assert abs(kde_mean - dk.mean) < 3 * se


@pytest.mark.parametrize("upper", [math.pi / 2, math.pi])
@pytest.mark.parametrize("sigma", [0.05, 0.3, 1.0, 3.0])
def test_sin_half_gaussian_normalised(sigma, upper):
    total = integrate.quad(
        lambda t: float(sin_half_gaussian_pdf(t, sigma, upper=upper)), 0, upper, epsrel=1e-12
    )[0]
    assert total == pytest.approx(1.0, abs=1e-10)
    # closed form on (0, inf) via the Dawson function, for the tail-free case
    if 6 * sigma < upper:
        from scipy.special import dawsn

        closed = math.sqrt(2) * sigma * dawsn(sigma / math.sqrt(2))
        assert sin_half_gaussian_norm(sigma, upper=upper) == pytest.approx(closed, rel=1e-9)
    assert sin_half_gaussian_pdf(-0.1, sigma, upper=upper) == 0.0
    assert sin_half_gaussian_pdf(upper + 0.01, sigma, upper=upper) == 0.0


def test_sampler_matches_law_and_is_reproducible():
    x = sample_sin_half_gaussian(4000, 0.4, seed=10)
    assert np.array_equal(x, sample_sin_half_gaussian(4000, 0.4, seed=10))
    assert np.all((x > 0) & (x <= math.pi / 2))
    ks = stats.kstest(x, lambda t: sin_half_gaussian_cdf(t, 0.4))
    assert ks.pvalue > 0.01


@pytest.mark.parametrize("sigma", [0.15, 0.3, 0.6])
def test_fits_recover_sigma_within_reported_se(sigma):
    x = sample_sin_half_gaussian(20_000, sigma, seed=int(sigma * 1000))
    mle = fit_sin_half_gaussian_mle(x)
    assert abs(mle.sigma - sigma) < 3 * mle.stderr
    # observed-information SE agrees with the sampling spread scale 1/sqrt(n)
    assert 0.2 < mle.stderr * math.sqrt(x.size) / sigma < 2.0
    hist = fit_sin_half_gaussian_histogram(x)
    # histogram fit: bin-centre bias is O(width^2) ~ 1e-3 relative; budget 3 SE + 1 %
    assert abs(hist.sigma - sigma) < 3 * hist.stderr + 0.01 * sigma
    assert hist.method == "histogram" and mle.method == "mle"


def test_fit_rejects_bad_angles():
    with pytest.raises(ValueError, match="angles"):
        fit_sin_half_gaussian_mle(np.array([0.1, -0.2, 0.3]))
    with pytest.raises(ValueError, match="sigma"):
        sin_half_gaussian_pdf(0.1, 0.0)


def test_length_law_reexports_closed_forms():
    from theory import closed_forms, distributions

    assert distributions.length_distribution is closed_forms.length_distribution
    assert distributions.survival is closed_forms.survival
    assert theory.survival is distributions.survival
