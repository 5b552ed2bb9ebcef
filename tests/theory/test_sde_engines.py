"""The SDE engines as objects (theory.sde): frozen, validated, the same paths whichever
way they are asked for (simulate_paths keywords, engine=, simulate, chunks), typed
diagnostics.  Deterministic checks (bit-for-bit equality with fixed seeds)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from theory import (
    DiffraxEngine,
    EngineDiagnostics,
    FastEngine,
    ModelParams,
    simulate_paths,
)
from theory.sde.transitions import StepCoefficients

P = ModelParams(a=0.55, b=0.7, c=1.0, delta1=0.2262, delta2=0.3, sigma0_2=0.05)
S = [0.5, 1.0, 4.0]


def test_fast_engine_object_equals_keywords_and_chunks():
    eng = FastEngine(dt=0.05, chunk_size=300, workers=2)
    ref = simulate_paths(P, S, 1000, seed=3, dt=0.05, chunk_size=300, workers=2)
    got = simulate_paths(P, S, 1000, seed=3, engine=eng)
    assert np.array_equal(ref.Theta, got.Theta)
    assert np.array_equal(eng.simulate(P, S, 1000, seed=3).Theta, ref.Theta)
    chunks = list(eng.chunks(P, S, 1000, seed=3, return_theta=True))
    assert [c.start for c in chunks] == [0, 300, 600, 900]
    assert np.array_equal(np.concatenate([c.Theta for c in chunks]), ref.Theta)
    # threads do not change results
    one = FastEngine(dt=0.05, chunk_size=300, workers=1).simulate(P, S, 1000, seed=3)
    assert np.array_equal(one.Theta, ref.Theta)


def test_fast_diagnostics_typed_and_meta_compatible():
    res = simulate_paths(P, S, 1000, seed=3, dt=0.05, chunk_size=300, workers=1)
    d = res.diagnostics
    assert isinstance(d, EngineDiagnostics)
    assert d.method == "fast" and d.n_chunks == 4 and d.workers == 1 and d.solver is None
    assert d.grid_steps == (10, 10, 60) and d.total_steps == 80
    assert np.allclose(d.grid_h, 0.05)
    assert res.meta == {
        "grid_steps": [10, 10, 60],
        "grid_h": list(d.grid_h),
        "method": "fast",
        "dt": 0.05,
        "seed": 3,
        "chunk_size": 300,
    }
    assert res["meta"] == res.meta


def test_step_coefficients_are_a_struct_of_named_arrays():
    co = FastEngine(dt=0.05).plan(P, S)
    assert isinstance(co, StepCoefficients)
    assert co.n_steps.tolist() == [10, 10, 60]
    assert co.wforce.shape == (3, 2, 4)
    np.testing.assert_allclose(co.decay_theta, np.exp(-P.a * 0.05), rtol=1e-15)


def test_diffrax_engine_object_equals_keywords_and_chunks():
    eng = DiffraxEngine(solver="sra1", dt=0.1, chunk_size=64)
    ref = simulate_paths(P, S, 150, seed=1, method="diffrax", solver="sra1", dt=0.1, chunk_size=64)
    got = eng.simulate(P, S, 150, seed=1)
    assert np.array_equal(ref.Theta, got.Theta)
    chunks = list(eng.chunks(P, S, 150, seed=1))
    assert [c.n_paths for c in chunks] == [64, 64, 22]
    assert np.array_equal(np.concatenate([c.Theta for c in chunks]), ref.Theta)
    d = got.diagnostics
    assert (d.method, d.solver, d.batch, d.n_chunks, d.workers) == (
        "diffrax",
        "sra1",
        "batched",
        3,
        None,
    )


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: FastEngine(dt=0.0), "dt"),
        (lambda: FastEngine(dt=np.nan), "dt"),
        (lambda: FastEngine(chunk_size=0), "chunk_size"),
        (lambda: FastEngine(workers=0), "workers"),
        (lambda: DiffraxEngine(solver="euler"), "solver"),
        (lambda: DiffraxEngine(batch="loop"), "diffrax_batch"),
        (lambda: DiffraxEngine(dt=-1.0), "dt"),
    ],
)
def test_engines_validate_at_construction(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_engines_frozen_and_engine_settings_not_mixed():
    eng = FastEngine()
    with pytest.raises(dataclasses.FrozenInstanceError):
        eng.dt = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="not both"):
        simulate_paths(P, S, 10, seed=0, engine=eng, dt=0.1)
    with pytest.raises(TypeError, match="engine"):
        simulate_paths(P, S, 10, seed=0, engine="fast")
    with pytest.raises(ValueError, match="workers"):
        simulate_paths(P, S, 10, seed=0, method="diffrax", workers=2)
    with pytest.raises(TypeError, match="ModelParams"):
        eng.simulate({"a": 1.0}, S, 10, seed=0)
