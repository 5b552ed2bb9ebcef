"""Tests of theory.sde (cou1, cou2, Thdef) against Thvar and theory.nonlinear_moments.

Statistical checks are z-tests with fixed seeds: |estimate - exact| < Z * SE with the
standard error estimated from the same sample (mean: sqrt(var/n); variance:
sqrt((m4 - var^2)/n); third central moment: sqrt((m6 - m3^2 - 6 m4 var + 9 var^3)/n)).
Z = 3 (two-sided level 0.27 % per statistic) for single checks; a test that makes k
checks at once uses the Bonferroni threshold `z_family(k)` (family-wise level 1 %).
Discretisation biases are budgeted separately: the fast engine is exact for b = 0 and
its b != 0 variance bias at the dt used here is < 1e-4 relative (measured by the
paired-level test below); the diffrax engine's bias is computed exactly (no Monte
Carlo) by `_diffrax_scheme_theta2`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from theory import (
    ModelParams,
    link_angle_variance,
    mean_angle_variance,
    nonlinear_moments,
    simulate_paths,
)
from theory.sde.diffrax_engine import scheme_theta2 as _diffrax_scheme_theta2
from theory.sde.fast import paired_levels as _fast_paired_levels

Z = 3.0


def z_family(k: int, level: float = 0.01) -> float:
    """Bonferroni z threshold for k two-sided checks at family-wise `level`."""
    from scipy.stats import norm

    return float(norm.isf(level / (2 * k)))


PAPER = dict(a=0.55, b=0.0, c=1.0, delta1=math.sqrt(0.093 * 0.55), delta2=0.3)
# a strongly coupled nonlinear model: visible mean shift and skewness
STRONG = dict(a=0.55, b=2.0, c=1.5, delta1=0.3, delta2=0.6, sigma0_2=0.05)


def sample_moments(x: np.ndarray) -> dict[str, np.ndarray]:
    n = x.shape[0]
    mu = x.mean(0)
    d = x - mu
    v = (d**2).mean(0)
    m3 = (d**3).mean(0)
    m4 = (d**4).mean(0)
    m6 = (d**6).mean(0)
    return {
        "mean": mu,
        "mean_se": np.sqrt(v / n),
        "var": v,
        "var_se": np.sqrt((m4 - v**2) / n),
        "m3": m3,
        "m3_se": np.sqrt((m6 - m3**2 - 6 * m4 * v + 9 * v**3) / n),
    }


# ------------------------------------------------------------------ ModelParams


def test_params_derived_values():
    p = ModelParams(a=0.5, b=1.0, c=2.0, delta1=0.3, delta2=0.4, sigma0_2=0.1)
    assert p.sigma_eq2 == pytest.approx(0.3**2 / 0.5, rel=1e-15)
    assert p.phi0_var == pytest.approx(0.4**2 / 2.0, rel=1e-15)  # stationary default
    q = ModelParams(a=0.5, b=1.0, c=2.0, delta1=0.3, delta2=0.4, sigma0_2=0.1, phi0_var=0.0)
    assert q.phi0_var == 0.0
    with pytest.raises(AttributeError):
        p.a = 2.0  # frozen


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("a", 0.0),
        ("a", -1.0),
        ("c", 0.0),
        ("delta1", -0.1),
        ("delta2", -0.1),
        ("sigma0_2", -1e-3),
        ("phi0_var", -1.0),
        ("b", math.nan),
        ("a", math.inf),
        ("delta1", "x"),
    ],
)
def test_params_validation_names_parameter(name, value):
    kw = dict(a=0.5, b=1.0, c=1.0, delta1=0.3, delta2=0.3, sigma0_2=0.1)
    kw[name] = value
    with pytest.raises(ValueError, match=name):
        ModelParams(**kw)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        (dict(s=[-1.0]), "s must be >= 0"),
        (dict(s=[2.0, 1.0]), "non-decreasing"),
        (dict(s=[]), "non-empty"),
        (dict(n_paths=0), "n_paths"),
        (dict(dt=0.0), "dt"),
        (dict(method="rk4"), "method"),
        (dict(seed=-1), "seed"),
        (dict(chunk_size=0), "chunk_size"),
        (dict(workers=0), "workers"),
        (dict(workers=1.5), "workers"),
        (dict(dt=True), "dt"),
        (dict(dt="0.1"), "dt"),
    ],
)
def test_simulate_paths_rejects_bad_input(kw, match):
    p = ModelParams(sigma0_2=0.1, **PAPER)
    args = dict(s=[1.0], n_paths=10, seed=0, dt=0.1, method="fast")
    args.update(kw)
    s = args.pop("s")
    n = args.pop("n_paths")
    with pytest.raises(ValueError, match=match):
        simulate_paths(p, s, n, **args)


# ------------------------------------------------------------------ b = 0 against Thvar


@pytest.mark.parametrize("sigma0_2", [0.0, 0.2])
def test_fast_b0_variance_matches_Thvar(sigma0_2):
    """Fast engine, b = 0: exact transitions, so only Monte Carlo error (any dt)."""
    p = ModelParams(sigma0_2=sigma0_2, **PAPER)
    s = np.array([0.0, 0.3, 1.0, 3.0, 10.0, 30.0])
    res = simulate_paths(p, s, 200_000, seed=12, dt=5.0, return_theta=True, return_phi=True)
    zk = z_family(4 * len(s))  # variance and mean of Theta, theta and phi
    m = sample_moments(res.Theta)
    exact = np.asarray(mean_angle_variance(s, a=p.a, sigma_eq2=p.sigma_eq2, sigma0_2=sigma0_2))
    if sigma0_2 == 0.0:  # Theta(0) = theta_0 = 0 exactly
        assert np.all(res.Theta[:, 0] == 0.0)
        sl = slice(1, None)
    else:
        sl = slice(None)
    z = (m["var"][sl] - exact[sl]) / m["var_se"][sl]
    assert np.all(np.abs(z) < zk), z
    assert np.all(np.abs(m["mean"][sl] / m["mean_se"][sl]) < zk)
    # link angle theta(s) (variance below thcor) and the stationary phi
    mt = sample_moments(res.theta)
    ex_t = np.asarray(link_angle_variance(s, a=p.a, sigma_eq2=p.sigma_eq2, sigma0_2=sigma0_2))
    zt = (mt["var"][1:] - ex_t[1:]) / mt["var_se"][1:]
    assert np.all(np.abs(zt) < zk), zt
    mp = sample_moments(res.phi)
    assert np.all(np.abs(mp["var"] - p.phi_eq2) < zk * mp["var_se"])


def test_diffrax_b0_variance_matches_Thvar():
    """diffrax ShARK, b = 0, dt = 0.05: the exact scheme bias (1e-3 relative at s = 0.5,
    below 1e-4 at s >= 2) is budgeted and stays below 0.2 Monte Carlo SE."""
    p = ModelParams(sigma0_2=0.0, **PAPER)
    s = np.array([0.5, 2.0, 8.0])
    res = simulate_paths(p, s, 10_000, seed=5, method="diffrax", dt=0.05, progress=False)
    m = sample_moments(res.Theta)
    exact = np.asarray(mean_angle_variance(s, a=p.a, sigma_eq2=p.sigma_eq2, sigma0_2=0.0))
    bias = np.abs(_diffrax_scheme_theta2(p, s, 0.05) - exact)  # exact scheme bias
    assert np.all(bias < 0.2 * m["var_se"])  # budget: at most 0.2 SE
    z = (m["var"] - exact) / m["var_se"]
    assert np.all(np.abs(z) < z_family(len(s)) + bias / m["var_se"]), z


def test_diffrax_large_step_bias_is_the_scheme_bias():
    """At dt = 0.4 (a = 1) ShARK's exact bias (+2.6 % at s = 1.2) is resolved by 2e5 paths:
    the ensemble must agree with the scheme's exact second moment and not with Thvar."""
    p = ModelParams(a=1.0, b=0.0, c=1.0, delta1=0.5, delta2=0.3, sigma0_2=0.0)
    s = np.array([1.2])
    res = simulate_paths(p, s, 200_000, seed=3, method="diffrax", dt=0.4, progress=False)
    m = sample_moments(res.Theta)
    exact = float(mean_angle_variance(1.2, a=1.0, sigma_eq2=p.sigma_eq2, sigma0_2=0.0))
    scheme = float(_diffrax_scheme_theta2(p, s, 0.4)[0])
    theta2 = float(np.mean(res.Theta[:, 0] ** 2))
    assert abs(theta2 - scheme) < Z * m["var_se"][0]
    assert abs(scheme - exact) > 2 * Z * m["var_se"][0]  # the check has power


# ------------------------------------------------------------------ b != 0 against moments


def _check_nonlinear(res, p, s):
    m = sample_moments(res.Theta)
    ex = nonlinear_moments(s, **p.moment_kwargs())
    zk = z_family(3 * len(s))
    for key, exk in (("mean", ex.Theta_mean), ("var", ex.Theta_var), ("m3", ex.Theta_m3)):
        z = (m[key] - exk) / m[f"{key}_se"]
        assert np.all(np.abs(z) < zk), (key, z)
    return m, ex


def test_fast_nonlinear_moments():
    p = ModelParams(**STRONG)
    s = np.array([1.0, 4.0, 10.0])
    res = simulate_paths(p, s, 400_000, seed=21, dt=0.02)
    m, ex = _check_nonlinear(res, p, s)
    # the check has power: the mean shift and skewness are many SE away from b = 0 values
    assert np.all(np.abs(ex.Theta_mean) > 10 * m["mean_se"])
    assert np.all(np.abs(ex.Theta_m3) > 5 * m["m3_se"])


def test_diffrax_nonlinear_moments():
    """ShARK at dt = 0.05: weak order 2, bias ~1e-4 relative, far below the 1e-2 MC error."""
    p = ModelParams(**STRONG)
    s = np.array([1.0, 4.0])
    res = simulate_paths(p, s, 20_000, seed=8, method="diffrax", dt=0.05, chunk_size=10_000)
    _check_nonlinear(res, p, s)


# ------------------------------------------------------------------ weak convergence


def test_fast_weak_order_b_nonzero():
    """Fast engine, b != 0: paired noise (same theta_0, phi path and linear-part noise) at
    dt = 0.5 ... 0.03125.  The only error is the neglected within-step fluctuation of
    int phi^2 (weak order 2).  The Richardson differences D(h) = <Theta^2>_h - <Theta^2>_{h/2}
    then scale as h^p; fitted on h = 0.5..0.0625 (c h = 0.75..0.09) the slope is ~1.8
    (pre-asymptotic); band [1.5, 2.3] around the theoretical 2.  The finest level must also
    agree with the exact <Theta^2> (nonlinear_moments) within 3 SE."""
    p = ModelParams(**STRONG)
    s_end = 4.0
    dts, X = _fast_paired_levels(p, s_end, 400_000, 0.5, 5, seed=99)
    Y = X**2
    D = Y[:, :-1] - Y[:, 1:]
    d_mean = D.mean(0)
    d_se = D.std(0) / math.sqrt(D.shape[0])
    assert np.all(d_mean < 0) and np.all(np.abs(d_mean) > Z * d_se)  # resolved, one sign
    slope = np.polyfit(np.log(dts[:-1]), np.log(-d_mean), 1, w=np.abs(d_mean) / d_se)[0]
    assert 1.5 < slope < 2.3, slope
    ex = nonlinear_moments(s_end, **p.moment_kwargs())
    exact = float(ex.Theta_var + ex.Theta_mean**2)
    se = Y[:, -1].std() / math.sqrt(Y.shape[0])
    residual = abs(d_mean[-1])  # bound on the finest level's own bias (order >= 1)
    assert abs(Y[:, -1].mean() - exact) < Z * se + residual
    # and the coarsest level's bias is what the differences add up to
    assert abs((Y[:, 0].mean() - exact) - d_mean.sum()) < Z * se + residual


@pytest.mark.parametrize("solver", ["shark", pytest.param("sra1", marks=pytest.mark.slow)])
def test_diffrax_weak_order_b0(solver):
    """diffrax, b = 0: the scheme's exact bias of <Theta^2>(s) against Thvar (covariance
    recursion through the solver's own one-step map: no Monte Carlo error) at halving dt,
    fitted order within [1.8, 2.2] of the weak order 2 (measured 1.96-2.07)."""
    p = ModelParams(a=1.0, b=0.0, c=1.0, delta1=0.5, delta2=0.3, sigma0_2=0.0)
    s = np.array([4.0])
    exact = float(mean_angle_variance(4.0, a=1.0, sigma_eq2=p.sigma_eq2, sigma0_2=0.0))
    dts = np.array([0.2, 0.1, 0.05, 0.025])
    bias = np.array([_diffrax_scheme_theta2(p, s, dt, solver)[0] - exact for dt in dts])
    assert np.all(np.abs(bias) > 1e3 * np.finfo(float).eps * exact)  # above round-off
    slope = np.polyfit(np.log(dts), np.log(np.abs(bias)), 1)[0]
    assert 1.8 < slope < 2.2, slope


# ------------------------------------------------------------------ reproducibility, chunks


def test_fast_reproducible_and_thread_independent():
    p = ModelParams(**STRONG)
    s = [0.5, 2.0]
    kw = dict(seed=4, dt=0.05, chunk_size=1000)
    r1 = simulate_paths(p, s, 3500, workers=1, **kw)
    r2 = simulate_paths(p, s, 3500, workers=2, **kw)
    r3 = simulate_paths(p, s, 3500, workers=2, **{**kw, "seed": 5})
    assert np.array_equal(r1.Theta, r2.Theta)
    assert not np.any(r1.Theta == r3.Theta)
    assert r1.Theta.shape == (3500, 2) and r1["Theta"] is r1.Theta
    # chunking is part of the seed contract: the first chunk does not depend on n_paths
    r4 = simulate_paths(p, s, 1000, workers=2, **kw)
    assert np.array_equal(r4.Theta, r1.Theta[:1000])


def test_diffrax_reproducible():
    # same configuration as test_diffrax_nonlinear_moments (reuses its compiled solver)
    p = ModelParams(**STRONG)
    s = [1.0, 4.0]
    kw = dict(method="diffrax", dt=0.05, chunk_size=10_000)
    r1 = simulate_paths(p, s, 15_000, seed=4, **kw)  # the second chunk is truncated
    r2 = simulate_paths(p, s, 15_000, seed=4, **kw)
    r3 = simulate_paths(p, s, 15_000, seed=6, **kw)
    assert np.array_equal(r1.Theta, r2.Theta)
    assert not np.any(r1.Theta == r3.Theta)
    assert r1.Theta.shape == (15_000, 2)
    assert len(np.unique(r1.Theta[:, 0])) == 15_000  # chunks do not repeat noise


def test_grid_puts_every_s_on_a_step():
    p = ModelParams(**STRONG)
    res = simulate_paths(p, [0.25, 0.3, 1.0], 4, seed=0, dt=0.1)
    assert res.meta["grid_steps"] == [3, 1, 7]
    assert np.allclose(
        np.cumsum(np.multiply(res.meta["grid_steps"], res.meta["grid_h"])),
        [0.25, 0.3, 1.0],
        rtol=1e-14,
    )


@pytest.mark.slow
def test_fast_ten_million_paths_bounded_memory():
    """10^7 paths in chunks (b = 0: exact steps); variance at s = 2 within 3 SE of Thvar."""
    p = ModelParams(sigma0_2=0.0, **PAPER)
    res = simulate_paths(p, [2.0], 10_000_000, seed=1, chunk_size=2**18)
    m = sample_moments(res.Theta)
    exact = float(mean_angle_variance(2.0, a=p.a, sigma_eq2=p.sigma_eq2, sigma0_2=0.0))
    assert abs(m["var"][0] - exact) < Z * m["var_se"][0]


# ------------------------------------------------------------------ inputs and guards


def test_numpy_scalars_accepted_and_same_as_python_numbers():
    """dt as np.float32 and counts as np.int64 are numbers like any other (numbers.Real,
    numbers.Integral): same result as the equal Python values, bit for bit."""
    p = ModelParams(b=0.7, **{k: v for k, v in PAPER.items() if k != "b"}, sigma0_2=0.05)
    ref = simulate_paths(
        p, [1.0, 2.0], 300, seed=4, dt=float(np.float32(0.1)), chunk_size=100, workers=1
    )
    got = simulate_paths(
        p,
        [1.0, 2.0],
        np.int64(300),
        seed=np.int64(4),
        dt=np.float32(0.1),
        chunk_size=np.int64(100),
        workers=np.int64(1),
    )
    assert np.array_equal(got.Theta, ref.Theta)


def test_fast_refuses_step_count_overflow():
    """dt = 1e-30 at s = 10 would be 1e31 steps (int64 overflow, formerly one step of
    h = 10 run silently): refused, naming dt."""
    p = ModelParams(b=1.0, **{k: v for k, v in PAPER.items() if k != "b"}, sigma0_2=0.05)
    with pytest.raises(ValueError, match="dt=1e-30"):
        simulate_paths(p, [10.0], 1000, seed=0, dt=1e-30)
    # b = 0 takes exact transitions between requested s: dt plays no role
    p0 = ModelParams(sigma0_2=0.05, **PAPER)
    assert np.all(np.isfinite(simulate_paths(p0, [10.0], 100, seed=0, dt=1e-30).Theta))


def test_fast_huge_phi_steps_finite_and_mean_exact():
    """c dt = 800 > 710 overflowed sinh (NaN for every path).  The OU-bridge weights in
    exponential form stay finite, and the engine's means are exact for any dt: the
    ensemble mean of Theta(s) agrees with theory.nonlinear_moments (z-test, Z = 3)."""
    p = ModelParams(a=0.55, b=1.0, c=1.0, delta1=0.2262, delta2=0.3, sigma0_2=0.05)
    s = np.array([800.0, 1600.0])
    res = simulate_paths(p, s, 20_000, seed=2, dt=800.0, progress=False)
    assert np.all(np.isfinite(res.Theta))
    m = sample_moments(res.Theta)
    ex = nonlinear_moments(s, **p.moment_kwargs())
    assert np.all(np.abs(m["mean"] - ex.Theta_mean) < z_family(len(s)) * m["mean_se"])
    # the check has power: the mean is far from the b = 0 value 0
    assert np.all(np.abs(ex.Theta_mean) > 20 * m["mean_se"])


def test_diffrax_leaves_global_x64_setting_alone():
    """The diffrax engine computes in float64 inside a scoped `jax.enable_x64`; in a fresh
    interpreter the global `jax_enable_x64` is the same before and after a run."""
    import subprocess
    import sys

    code = (
        "import jax, numpy as np\n"
        "from theory import ModelParams, simulate_paths\n"
        "before = bool(jax.config.jax_enable_x64)\n"
        "p = ModelParams(a=0.55, b=0.5, c=1.0, delta1=0.2, delta2=0.3, sigma0_2=0.05)\n"
        "r = simulate_paths(p, [1.0], 64, seed=0, method='diffrax', dt=0.1, progress=False)\n"
        "assert r.Theta.dtype == np.float64 and np.all(np.isfinite(r.Theta))\n"
        "after = bool(jax.config.jax_enable_x64)\n"
        "import jax.numpy as jnp\n"
        "print(before, after, jnp.zeros(1).dtype)\n"
    )
    import os

    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}  # conftest sets it
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
        env=env,
    )
    assert out.stdout.split() == ["False", "False", "float32"], out.stdout + out.stderr
