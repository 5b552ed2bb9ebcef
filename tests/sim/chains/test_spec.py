"""The chain specification: validated once, named errors, defaults in the dataclass,
stored whole in the run file and read back; old run files (no stored spec) still load
and resume; `run_chain(spec, out)` equals the keyword form bit for bit."""

import dataclasses
import json

import h5py
import numpy as np
import pytest

import sim
from sim import ChainSpec, SamplingPolicy, SteadyStateRule


def test_defaults_live_in_the_dataclasses():
    rule = SteadyStateRule()
    assert (rule.warmup, rule.max_warmup, rule.window, rule.z) == (None, 2000, 20, 2.0)
    assert (rule.min_tau_cycles, rule.tau_factor) == (100, 50.0)
    pol = SamplingPolicy(configs=3)
    assert (pol.every, pol.spacing_factor, pol.adaptive_spacing) == (None, 2.0, True)
    spec = ChainSpec(n=2200, seed=1, sampling=pol)
    assert (spec.lx, spec.ly) == sim.default_cell(2200)
    assert spec.params == sim.RestructureParams()
    assert spec.contact_tol == spec.params.contact_tol  # the restructuring's tolerance
    kw = ChainSpec.from_keywords(n=2200, seed=1, configs=3)
    assert kw == spec


@pytest.mark.parametrize(
    ("build", "word"),
    [
        (lambda: SteadyStateRule(window=2), r"window \(steady-state window, cycles\)"),
        (lambda: SteadyStateRule(window=10, max_warmup=15), r"max_warmup \(cycles\)"),
        (lambda: SteadyStateRule(z=0), r"z \(steady-state test\)"),
        (lambda: SteadyStateRule(warmup=-1), r"warmup \(cycles\)"),
        (lambda: SteadyStateRule(min_tau_cycles=2), "min_tau_cycles"),
        (lambda: SamplingPolicy(configs=0), "configs"),
        (lambda: SamplingPolicy(configs=1, every=0), r"every \(spacing in cycles\)"),
        (lambda: SamplingPolicy(configs=1, spacing_factor=-1), "spacing_factor"),
        (lambda: SamplingPolicy(configs=1, adaptive_spacing="yes"), "adaptive_spacing"),
        (lambda: ChainSpec(n=0, seed=1, sampling=SamplingPolicy(1)), r"n \(number of spheres\)"),
        (lambda: ChainSpec(n=10, seed=-1, sampling=SamplingPolicy(1)), "seed"),
        (lambda: ChainSpec(n=10, seed=1, sampling=SamplingPolicy(1), lx=5.0), "both lx and ly"),
        (lambda: ChainSpec(n=10, seed=1, sampling=SamplingPolicy(1), lx=1, ly=1), r"lx \(cell"),
        (lambda: ChainSpec(n=10, seed=1, sampling={"configs": 1}), "ChainSpec.sampling"),
        (lambda: ChainSpec(n=300, seed=1, sampling=SamplingPolicy(1), target_phi=0.5), "needs a"),
        (lambda: ChainSpec.from_keywords(n=10, seed=1, configs=1, params={"colour": 1}), "colour"),
        (lambda: ChainSpec.from_keywords(n=10, seed=1), "a new run needs configs"),
        (
            lambda: ChainSpec.from_keywords(n=10, seed=1, configs=1, amplitude=0.1, phi=0.5),
            "not both",
        ),
    ],
)
def test_bad_settings_are_named_at_construction(build, word):
    with pytest.raises(ValueError, match=word):
        build()


def test_specs_are_frozen_and_round_trip_through_json():
    spec = ChainSpec.from_keywords(
        n=300, seed=4, configs=5, lx=6.0, ly=6.0, amplitude=0.2, window=7, every=3
    )
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.n = 5
    back = ChainSpec.from_dict(json.loads(spec.to_json()))
    assert back == spec and back.params.amplitude == 0.2 and back.steady.window == 7
    with pytest.raises(ValueError, match="unknown field"):
        ChainSpec.from_dict({**spec.to_dict(), "colour": 1})
    # the flat settings record rebuilds the same spec (files without a stored spec)
    assert ChainSpec.from_settings(spec.to_settings(), spec.params.to_dict()) == spec


def test_a_phi_spec_carries_its_calibration(tmp_path):
    table = sim.CalibrationTable(
        n=250,
        lx=5.0,
        ly=5.0,
        seed=0,
        cycles=100,
        params={k: v for k, v in sim.RestructureParams().to_dict().items() if k != "amplitude"},
        amplitude=(0.1, 0.3),
        phi=(0.575, 0.55),
        phi_se=(0.002,) * 2,
        Z=(4.5,) * 2,
        Z_se=(0.01,) * 2,
        tau_phi=(2.0,) * 2,
        warmup=(10,) * 2,
        steady=(True,) * 2,
        unstable=(0.0,) * 2,
    )
    spec = ChainSpec.at_phi(
        0.5625, table, n=250, seed=1, sampling=SamplingPolicy(2), lx=5.0, ly=5.0
    )
    assert spec.params.amplitude == pytest.approx(0.2)
    assert ChainSpec.from_dict(spec.to_dict()) == spec
    # an amplitude that is not the table's inversion is refused
    with pytest.raises(ValueError, match="not the calibrated amplitude"):
        dataclasses.replace(spec, params=sim.RestructureParams(amplitude=0.25))
    with pytest.raises(ValueError, match="n = 250"):
        ChainSpec.at_phi(0.56, table, n=300, seed=1, sampling=SamplingPolicy(2), lx=5.0, ly=5.0)


TINY = ChainSpec(
    n=250,
    seed=9,
    lx=5.0,
    ly=5.0,
    sampling=SamplingPolicy(configs=3, every=1),
    params=sim.RestructureParams(amplitude=0.3),
    steady=SteadyStateRule(warmup=1),
)


def _same(a, b):
    assert len(a) == len(b)
    assert all(x.equals(y) for x, y in zip(a, b, strict=True))
    np.testing.assert_array_equal(a.series["phi"], b.series["phi"])


def test_spec_form_equals_keyword_form_and_is_stored_whole(tmp_path):
    a = sim.load_run(sim.run_chain(TINY, tmp_path / "a.h5", progress=False))
    b = sim.load_run(
        sim.run_chain(
            tmp_path / "b.h5",
            n=250,
            seed=9,
            lx=5.0,
            ly=5.0,
            configs=3,
            every=1,
            warmup=1,
            amplitude=0.3,
            progress=False,
        )
    )
    _same(a, b)
    assert a.spec == b.spec == TINY
    assert a.settings == TINY.to_settings()
    with pytest.raises(ValueError, match="unexpected keyword"):
        sim.run_chain(TINY, tmp_path / "c.h5", seed=3, progress=False)


def test_resume_with_a_spec_extends_and_refuses_other_changes(tmp_path):
    full = sim.load_run(
        sim.run_chain(
            dataclasses.replace(TINY, sampling=SamplingPolicy(configs=5, every=1)),
            tmp_path / "full.h5",
            progress=False,
        )
    )
    part = tmp_path / "part.h5"
    sim.run_chain(TINY, part, progress=False)
    other = dataclasses.replace(TINY, seed=10)
    with pytest.raises(ValueError, match="cannot resume with seed = 10"):
        sim.run_chain(other, part, resume=True, progress=False)
    other = dataclasses.replace(TINY, params=sim.RestructureParams(amplitude=0.2))
    with pytest.raises(ValueError, match=r"restructuring parameters \(amplitude"):
        sim.run_chain(other, part, resume=True, progress=False)
    longer = dataclasses.replace(TINY, sampling=SamplingPolicy(configs=5, every=1))
    sim.run_chain(longer, part, resume=True, progress=False)
    got = sim.load_run(part)
    _same(got, full)
    assert got.spec == longer


def test_old_run_files_without_a_spec_load_and_resume(tmp_path):
    """A file written before the spec was stored (settings and params only) loads, its
    spec is rebuilt from the settings, and it resumes bit for bit."""
    full = sim.load_run(
        sim.run_chain(
            dataclasses.replace(TINY, sampling=SamplingPolicy(configs=5, every=1)),
            tmp_path / "full.h5",
            progress=False,
        )
    )
    old = tmp_path / "old.h5"
    sim.run_chain(TINY, old, progress=False)
    with h5py.File(old, "r+") as fh:  # what an older version wrote: no spec, no checksums
        del fh.attrs["spec"]
        del fh.attrs["integrity"]
        for grp in [*fh["configs"].values(), *fh["state"].values()]:
            del grp.attrs["sha256"]
    run = sim.load_run(old)
    assert len(run) == 3 and run.spec == TINY and run.verified is False
    sim.run_chain(old, configs=5, resume=True, progress=False)
    got = sim.load_run(old)
    _same(got, full)
    assert got.spec.sampling.configs == 5 and got.verified is False  # still an old file


def test_a_hand_made_run_has_no_spec(tmp_path):
    from sim.chains.store import RunWriter

    p = sim.deposit(30, lx=4.0, ly=4.0, seed=1)
    obs = {"phi": 0.5, "Z": 4.0, "n_unstable": 0, "wall_s": 0.0}
    path = tmp_path / "h.h5"
    with RunWriter.create(
        path, settings={"seed": 1}, params={}, initial=p, observables=obs, commit={}
    ) as w:
        w.append_cycle(1, p, obs, store=True, commit={})
    assert sim.load_run(path).spec is None
    with pytest.raises(sim.RunFileError, match="do not describe a chain"):
        sim.run_chain(path, configs=2, resume=True, progress=False)
