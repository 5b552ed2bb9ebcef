"""Ensembles: sweep expansion, local processes and a real Dask LocalCluster.

A chain's result depends on its settings and seed only, so the same chains run
serially, in a process pool or on Dask must give identical files."""

import json

import numpy as np
import pytest

import sim
from sim.chains.ensemble import chain_filename, expand_sweep, load_sweep, run_ensemble

needs_sim = pytest.mark.skipif(
    not all(hasattr(sim, k) for k in ("deposit", "restructure", "RestructureParams")),
    reason="simulator core not available",
)


def test_expand_sweep_is_the_cartesian_product():
    specs = expand_sweep(
        {"n": [200, 300], "amplitude": [0.1, 0.3, 0.5], "seeds": [1, 2], "configs": 4, "every": 2}
    )
    assert len(specs) == 12 and all(isinstance(s, sim.ChainSpec) for s in specs)
    assert {(s.n, s.params.amplitude, s.seed) for s in specs} == {
        (n, a, s) for n in (200, 300) for a in (0.1, 0.3, 0.5) for s in (1, 2)
    }
    assert all(s.sampling.configs == 4 and s.sampling.every == 2 for s in specs)
    assert len({chain_filename(s) for s in specs}) == 12
    one = sim.ChainSpec.from_keywords(n=200, amplitude=0.3, seed=3, configs=1)
    assert chain_filename(one) == "n200_A0.3_seed3.h5"


def _table(n, path):
    t = sim.CalibrationTable(
        n=n,
        lx=5.0,
        ly=5.0,
        seed=0,
        cycles=100,
        params={k: v for k, v in sim.RestructureParams().to_dict().items() if k != "amplitude"},
        amplitude=(0.1, 0.3, 0.5),
        phi=(0.575, 0.55, 0.54),
        phi_se=(0.002,) * 3,
        Z=(4.5,) * 3,
        Z_se=(0.01,) * 3,
        tau_phi=(2.0,) * 3,
        warmup=(10,) * 3,
        steady=(True,) * 3,
        unstable=(0.0,) * 3,
    )
    t.save(path)
    return t


def test_phi_sweeps_take_a_calibration_per_n(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    ta, tb = _table(200, a), _table(300, b)
    sweep = {"n": [200, 300], "phi": [0.56], "seed": 1, "configs": 2, "lx": 5.0, "ly": 5.0}
    specs = expand_sweep({**sweep, "calibration": {"200": str(a), "300": str(b)}})
    assert {s.n: s.calibration for s in specs} == {200: ta, 300: tb}
    assert all(s.target_phi == 0.56 for s in specs)
    assert chain_filename(specs[0]) == "n200_phi0.56_seed1.h5"
    # the amplitude is the table's interpolation at the target
    assert specs[0].params.amplitude == sim.amplitude_for_phi(0.56, ta)
    with pytest.raises(ValueError, match="no entry for n = 300"):
        expand_sweep({**sweep, "calibration": {"200": str(a)}})
    with pytest.raises(ValueError, match="n = 200"):  # a table measured for another n
        expand_sweep({**sweep, "calibration": {"200": str(b), "300": str(b)}})


@pytest.mark.parametrize(
    ("sweep", "word"),
    [
        ({"n": 200, "seed": 1, "configs": 2}, "exactly one of phi"),
        ({"n": 200, "seed": 1, "configs": 2, "amplitude": 0.3, "phi": 0.5}, "exactly one"),
        ({"n": 200, "seed": 1, "amplitude": 0.3}, "configs is required"),
        ({"n": 200, "seed": 1, "configs": 2, "amplitude": 0.3, "colour": 1}, "colour"),
        ({"n": [], "seed": 1, "configs": 2, "amplitude": 0.3}, "n is an empty list"),
        ({"n": 200, "seed": [1, 1], "configs": 2, "amplitude": 0.3}, "share a file name"),
        ({"n": 200, "seed": 1, "configs": 2, "amplitude": 0.3, "window": 2}, "window"),
        ({"n": 200, "seed": 1, "configs": 2, "amplitude": -1.0}, "amplitude"),
    ],
)
def test_bad_sweeps_are_refused(sweep, word):
    with pytest.raises(ValueError, match=word):
        expand_sweep(sweep)


def test_sweep_files(tmp_path):
    toml = tmp_path / "s.toml"
    toml.write_text(
        "n = [200]\namplitude = [0.3]\nseeds = [1, 2]\nconfigs = 3\n[params]\nmc_sweeps = 50\n"
    )
    data = load_sweep(toml)
    assert data["params"] == {"mc_sweeps": 50}
    assert len(expand_sweep(data)) == 2
    js = tmp_path / "s.json"
    js.write_text(json.dumps({"n": 200, "amplitude": 0.3, "seed": 1, "configs": 1}))
    assert len(expand_sweep(load_sweep(js))) == 1
    bad = tmp_path / "s.toml.txt"
    bad.write_text("x")
    with pytest.raises(ValueError, match="unknown extension"):
        load_sweep(bad)
    broken = tmp_path / "b.toml"
    broken.write_text("n = [\n")
    with pytest.raises(ValueError, match="cannot parse"):
        load_sweep(broken)


TINY = {
    "n": 250,
    "lx": 5.0,
    "ly": 5.0,
    "configs": 2,
    "every": 1,
    "warmup": 1,
    "amplitude": [0.3],
    "seed": [1, 2],
}


def _same_runs(a_dir, b_dir, names):
    for name in names:
        a, b = sim.load_run(a_dir / name), sim.load_run(b_dir / name)
        assert len(a) == len(b) == 2
        assert all(x.equals(y) for x, y in zip(a, b, strict=True))
        np.testing.assert_array_equal(a.phi, b.phi)


@needs_sim
def test_local_processes_and_dask_give_the_serial_result(tmp_path):
    distributed = pytest.importorskip("dask.distributed")  # the [distributed] extra
    LocalCluster = distributed.LocalCluster

    serial = run_ensemble(dict(TINY), out_dir=tmp_path / "serial", workers=1, progress=False)
    assert [r["ok"] for r in serial] == [True, True]
    names = [f"n250_A0.3_seed{s}.h5" for s in (1, 2)]
    assert [r["file"] for r in serial] == [str(tmp_path / "serial" / n) for n in names]

    pool = run_ensemble(dict(TINY), out_dir=tmp_path / "pool", workers=2, progress=False)
    assert all(r["ok"] for r in pool)
    _same_runs(tmp_path / "serial", tmp_path / "pool", names)

    with LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        res = run_ensemble(
            dict(TINY),
            out_dir=tmp_path / "dask",
            scheduler=cluster.scheduler_address,
            progress=False,
        )
    assert all(r["ok"] for r in res)
    _same_runs(tmp_path / "serial", tmp_path / "dask", names)
    summary = json.loads((tmp_path / "dask" / "ensemble_summary.json").read_text())
    assert summary["scheduler"] and len(summary["chains"]) == 2

    # existing files are refused without resume; with resume (complete runs) nothing
    # changes, and the previous summary is moved aside, not overwritten
    with pytest.raises(FileExistsError, match="resume"):
        run_ensemble(dict(TINY), out_dir=tmp_path / "serial", workers=1, progress=False)
    again = run_ensemble(
        dict(TINY), out_dir=tmp_path / "serial", workers=1, resume=True, progress=False
    )
    assert [r["configs"] for r in again] == [2, 2]
    assert len(list((tmp_path / "serial").glob("ensemble_summary*.json"))) == 2


@needs_sim
def test_a_failing_chain_is_reported_not_hidden(tmp_path):
    res = run_ensemble(
        [
            sim.ChainSpec.from_keywords(
                n=20, lx=5.0, ly=5.0, amplitude=0.3, seed=1, configs=1, every=1, warmup=0
            )
        ],
        out_dir=tmp_path,
        workers=1,
        progress=False,
    )
    assert res[0]["ok"] is False and "bulk slab" in res[0]["error"]
