"""Chains: the statistics helpers on synthetic AR(1) series with known answers, input
validation, and tiny real chains (the restructuring simulator).

AR(1): x_t = a x_{t-1} + e_t, e_t ~ N(0, 1): variance 1 / (1 - a^2), autocorrelation
rho(t) = a^t, integrated autocorrelation time tau = 1 + 2 sum rho = (1 + a) / (1 - a).
"""

import math

import numpy as np
import pytest

import sim
from sim.chains.chain import run_chain
from sim.chains.spec import default_cell
from sim.chains.timeseries import autocorrelation_time, block_mean_error, detect_steady_state


def ar1(a, n, seed, x0=0.0):
    rng = np.random.default_rng(seed)
    e = rng.normal(size=n)
    x = np.empty(n)
    prev = x0 if a == 0 else rng.normal() / math.sqrt(1 - a * a)
    for t in range(n):
        prev = a * prev + e[t]
        x[t] = prev
    return x


@pytest.mark.parametrize("a", [0.0, 0.5, 0.8, 0.9])
def test_autocorrelation_time_of_ar1(a):
    n = 40_000
    x = ar1(a, n, seed=int(a * 100) + 1)
    tau, m = autocorrelation_time(x, return_window=True)
    true = (1 + a) / (1 - a)
    # Madras-Sokal statistical error; truncation bias 2 a^(M+1)/(1-a) is < 1e-3 here
    sigma = true * math.sqrt(2 * (2 * m + 1) / n)
    assert abs(tau - true) < 4 * sigma, (tau, true, sigma)
    assert m >= 5 * tau - 1e-9 or m == n - 1


def test_autocorrelation_time_input_checks():
    with pytest.raises(ValueError, match=">= 4 values"):
        autocorrelation_time([1.0, 2.0])
    with pytest.raises(ValueError, match="NaN"):
        autocorrelation_time([1.0, np.nan, 2.0, 3.0, 1.0])
    assert autocorrelation_time(np.ones(50)) == 1.0


def test_block_standard_error_matches_the_exact_variance():
    """Block means of length b from AR(1) have an exactly known variance; the estimated
    standard error must match it within its own sampling error 1/sqrt(2 (nb - 1))."""
    a, n = 0.8, 60_000
    x = ar1(a, n, seed=7)
    mean, se, nb = block_mean_error(x)
    tau = autocorrelation_time(x)
    b = n // nb if nb * math.ceil(2 * tau) > n else math.ceil(2 * tau)
    k = np.arange(1, b)
    var_block = (b + 2 * np.sum((b - k) * a**k)) / b**2 / (1 - a * a)
    expected_se = math.sqrt(var_block / nb)
    assert abs(se / expected_se - 1) < 4 / math.sqrt(2 * (nb - 1))
    true_se = math.sqrt((1 + a) / (1 - a) / (1 - a * a) / n)
    assert abs(mean) < 4 * true_se


def test_steady_state_detected_at_once_for_a_stationary_series():
    window = 20
    x = ar1(0.5, 2000, seed=3)
    t = detect_steady_state(x, window=window)
    assert t is not None and 2 * window <= t <= 4 * window


def test_steady_state_waits_for_a_transient_to_decay():
    """x_t = D exp(-t / t_r) + AR(1): at the detected t the transient's contribution to
    the difference of the two window means must be below (z + 3) standard errors (the
    test passes a larger one with probability < ~1e-3); and a stationary second
    observable cannot make the detection earlier."""
    window, a, z = 20, 0.5, 2.0
    tt = np.arange(3000)
    d, t_r = 15.0, 40.0
    x = d * np.exp(-tt / t_r) + ar1(a, tt.size, seed=11)
    t = detect_steady_state(x, window=window, z=z)
    assert t is not None
    drift = d * np.exp(-tt / t_r)
    delta = drift[t - 2 * window : t - window].mean() - drift[t - window : t].mean()
    sigma_x = 1 / math.sqrt(1 - a * a)
    se = math.sqrt(2 * sigma_x**2 * (1 + a) / (1 - a) / window)
    assert delta < (z + 3) * se, (t, delta, se)
    assert t > 2 * window  # the first windows differ by ~D (1 - e^-1/2)/... >> se
    both = detect_steady_state({"phi": ar1(a, tt.size, seed=12), "Z": x}, window=window, z=z)
    assert both is not None and both >= t


def test_steady_state_none_when_drifting():
    """Slope 0.25 per step: the window means differ by 2.5, ~4 standard errors (sigma_x
    = 1.05, tau = 1.9, W = 10): passing by chance has probability ~3 % per check, and
    ~360 checks are made, so a correct error bar is not enough; it must also not be
    inflated by the drift (residuals about the window's own line)."""
    x = np.linspace(0, 100, 400) + ar1(0.3, 400, seed=2)
    assert detect_steady_state(x, window=10) is None


def test_default_cell_gives_the_stated_height():
    lx, ly = default_cell(2200)
    assert lx == ly
    height = 2200 * math.pi / 6 / (0.58 * lx * ly)
    assert abs(height / lx - 1.5) < 0.01


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"n": -5}, "n (number of spheres)"),
        ({"n": 10**9}, "n (number of spheres)"),
        ({"n": 2.5}, "n (number of spheres)"),
        ({"amplitude": -0.1}, "amplitude"),
        ({"amplitude": float("nan")}, "amplitude"),
        ({"phi": 0.9}, "phi (target volume fraction)"),
        ({"phi": -0.5}, "phi (target volume fraction)"),
        ({"configs": 0}, "configs"),
        ({"seed": -1}, "seed"),
        ({"every": 0}, "every"),
        ({"warmup": -3}, "warmup"),
    ],
)
def test_bad_input_is_refused_naming_the_parameter(tmp_path, kwargs, word):
    base = {"n": 100, "configs": 2, "seed": 1, "amplitude": 0.3}
    base.update(kwargs)
    if "phi" in kwargs:
        base.pop("amplitude")
    out = tmp_path / "r.h5"
    with pytest.raises(ValueError, match=word.replace("(", r"\(").replace(")", r"\)")):
        run_chain(out, progress=False, **base)
    assert not out.exists()


@pytest.mark.parametrize("a", [-0.1, float("nan"), float("inf"), 0.0, 10.0, 50.0, 1e6, "0.3"])
def test_the_amplitude_has_one_validator(tmp_path, a):
    """The chain refuses exactly the amplitudes that `RestructureParams` refuses (it has
    no rule of its own), with the same message."""
    try:
        sim.RestructureParams(amplitude=a)
    except ValueError as exc:
        expected = str(exc)
    else:
        expected = None
    out = tmp_path / "r.h5"
    kw = {"n": 10**9, "configs": 2, "seed": 1, "amplitude": a}  # a valid amplitude fails on n
    with pytest.raises(ValueError) as info:
        run_chain(out, progress=False, **kw)
    if expected is None:
        assert "n (number of spheres)" in str(info.value)
    else:
        assert str(info.value) == expected
    assert not out.exists()


def test_bad_output_names_are_refused(tmp_path):
    with pytest.raises(ValueError, match=r"\.h5"):
        run_chain(tmp_path / "r.txt", n=10, configs=1, seed=1, progress=False)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        run_chain(tmp_path / "no" / "r.h5", n=10, configs=1, seed=1, progress=False)
    with pytest.raises(ValueError, match="phi"):
        run_chain(tmp_path / "r.h5", n=200, configs=1, seed=1, phi=0.57, progress=False)


# ---------------------------------------------------------------------------- real chains
needs_sim = pytest.mark.skipif(
    not all(hasattr(sim, k) for k in ("deposit", "restructure", "RestructureParams")),
    reason="simulator core not available",
)

TINY = {"n": 250, "lx": 5.0, "ly": 5.0, "amplitude": 0.3}


@needs_sim
def test_tiny_chain_stores_what_it_measured(tmp_path):
    out = run_chain(tmp_path / "r.h5", configs=3, seed=4, every=2, warmup=2, progress=False, **TINY)
    run = sim.load_run(out)
    assert len(run) == 3
    np.testing.assert_array_equal(run.cycles, [4, 6, 8])
    assert run.warmup_cycles == 2 and run.spacing == 2 and run.phase == "done"
    assert run.restructure_params().amplitude == 0.3
    for k, p in enumerate(run):
        assert sim.volume_fraction(p) == run.phi[k]
        assert sim.coordination(p, tol=run.settings["contact_tol"]) == run.Z[k]
        assert p.n_unstable == run.n_unstable[k]
    np.testing.assert_array_equal(run.series["phi"][run.cycles], run.phi)


@needs_sim
def test_extended_and_resumed_runs_equal_one_long_run(tmp_path):
    full = run_chain(
        tmp_path / "full.h5", configs=4, seed=9, every=1, warmup=1, progress=False, **TINY
    )
    part = tmp_path / "part.h5"
    run_chain(part, configs=2, seed=9, every=1, warmup=1, progress=False, **TINY)
    with pytest.raises(FileExistsError, match="resume"):
        run_chain(part, configs=4, seed=9, every=1, warmup=1, progress=False, **TINY)
    with pytest.raises(ValueError, match="seed"):
        run_chain(part, configs=4, seed=10, resume=True, progress=False)
    run_chain(part, configs=4, resume=True, progress=False)
    a, b = sim.load_run(full), sim.load_run(part)
    assert len(a) == len(b) == 4
    assert all(x.equals(y) for x, y in zip(a, b, strict=True))
    np.testing.assert_array_equal(a.series["phi"], b.series["phi"])


@needs_sim
def test_force_moves_the_old_file_aside(tmp_path):
    out = tmp_path / "r.h5"
    run_chain(out, configs=1, seed=1, every=1, warmup=0, progress=False, **TINY)
    before = out.read_bytes()
    run_chain(out, configs=1, seed=2, every=1, warmup=0, force=True, progress=False, **TINY)
    aside = [p for p in tmp_path.iterdir() if p.name.startswith("r.old-")]
    assert len(aside) == 1 and aside[0].read_bytes() == before
    assert sim.load_run(out).seed == 2 and sim.load_run(aside[0]).seed == 1


@needs_sim
def test_detected_warmup_and_measured_spacing(tmp_path):
    """Without --every / --warmup: the warm-up is detected and tau measured; the stored
    decisions must be what the public helpers give on the stored series."""
    out = run_chain(
        tmp_path / "r.h5",
        configs=4,
        seed=3,
        window=5,
        min_tau_cycles=12,
        tau_factor=3.0,
        progress=False,
        **TINY,
    )
    run = sim.load_run(out)
    ser = run.series
    w = run.warmup_cycles
    assert detect_steady_state({"phi": ser["phi"], "Z": ser["Z"]}, window=5) == w + 1
    # tau was fixed on the first stretch of steady cycles long enough for both rules
    for stop in range(w + 13, ser["phi"].size + 1):
        x = ser["phi"][w + 1 : stop]
        tau = autocorrelation_time(x)
        if x.size >= max(12, 3.0 * tau):
            break
    assert run.tau_phi == tau
    spacing = max(1, math.ceil(2 * tau))
    assert run.cycles[0] == stop - 1 + spacing
    # adaptive spacing: at each stored configuration, tau from all steady cycles so far
    # may raise (never lower) the spacing to the next one
    for k in range(len(run) - 1):
        c = run.cycles[k]
        tau_k = autocorrelation_time(ser["phi"][w + 1 : c + 1])
        spacing = max(spacing, math.ceil(2 * tau_k))
        assert run.cycles[k + 1] - c == spacing
    assert run.spacing == max(
        spacing, math.ceil(2 * autocorrelation_time(ser["phi"][w + 1 : run.cycles[-1] + 1]))
    )


@needs_sim
def test_failed_warmup_is_kept_and_continues_with_a_larger_budget(tmp_path):
    # window 10: no detection is possible before 2 x 10 + 5 values, i.e. cycle 24, so a
    # budget of 20 cycles must fail whatever the simulator does
    kw = {"configs": 2, "seed": 5, "every": 1, "window": 10, "progress": False, **TINY}
    out = tmp_path / "r.h5"
    with pytest.raises(sim.SteadyStateError, match="max_warmup = 20"):
        run_chain(out, max_warmup=20, **kw)
    assert sim.load_run(out).phase == "failed"
    with pytest.raises(sim.SteadyStateError):
        run_chain(out, resume=True, progress=False)  # same budget: same verdict
    with pytest.raises(ValueError, match="only be raised"):
        run_chain(out, resume=True, max_warmup=15, progress=False)
    run_chain(out, resume=True, max_warmup=200, progress=False)
    ref = run_chain(tmp_path / "ref.h5", max_warmup=200, **kw)
    a, b = sim.load_run(out), sim.load_run(ref)
    assert a.warmup_cycles == b.warmup_cycles > 20
    assert len(a) == len(b) == 2 and all(x.equals(y) for x, y in zip(a, b, strict=True))


class _Killed(BaseException):
    pass


@needs_sim
@pytest.mark.parametrize("phase", ["warmup", "tau"])
def test_interrupted_detection_phases_resume_identically(tmp_path, monkeypatch, phase):
    """Interrupt a chain (an exception out of a cycle, as a kill would leave it)
    while it is still detecting its steady state or measuring tau; the resumed chain
    must take the same decisions and store the same configurations."""
    kw = {
        "configs": 3,
        "seed": 8,
        "window": 5,
        "min_tau_cycles": 12,
        "tau_factor": 3.0,
        "progress": False,
        **TINY,
    }
    ref = sim.load_run(run_chain(tmp_path / "ref.h5", **kw))
    # the detected warm-up is >= 10 cycles (2 windows + confirmations), the tau
    # measurement >= 12 cycles (min_tau_cycles)
    kill_at = ref.warmup_cycles - 2 if phase == "warmup" else ref.warmup_cycles + 3
    assert 0 < kill_at < ref.cycles[0]
    import sim.chains.chain as chain

    real = chain.restructure_cycle

    def dying(packing, params, seed, k):
        if k == kill_at:
            raise _Killed
        return real(packing, params, seed, k)

    out = tmp_path / "part.h5"
    monkeypatch.setattr(chain, "restructure_cycle", dying)
    with pytest.raises(_Killed):
        run_chain(out, **kw)
    assert sim.load_run(out).commit["state_cycle"] == kill_at - 1
    monkeypatch.setattr(chain, "restructure_cycle", real)
    got = sim.load_run(run_chain(out, resume=True, progress=False))
    assert (got.warmup_cycles, got.tau_phi, got.spacing) == (
        ref.warmup_cycles,
        ref.tau_phi,
        ref.spacing,
    )
    np.testing.assert_array_equal(got.cycles, ref.cycles)
    assert all(a.equals(b) for a, b in zip(got, ref, strict=True))
