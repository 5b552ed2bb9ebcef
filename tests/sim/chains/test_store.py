"""The run store: commit protocol, lossless round trip, foreign / truncated files.

These tests drive `sim.chains.store.RunWriter` directly with hand-made packings (no
simulator), so they test the store alone; the chain tests cover it end to end."""

import h5py
import numpy as np
import pytest

from sim import Packing, load_run
from sim.chains.store import RunFileError, RunWriter, cycle_seed, deposit_seed


def _packing(rng, n=12):
    pts = rng.uniform(0, 4, size=(n, 3))
    sup = rng.integers(-2, n, size=(n, 3))
    sup[sup == np.arange(n)[:, None]] = -1
    return Packing(
        points=pts,
        box=[4.0, 4.0, 5.0, 0, 0, 0],
        supports=sup,
        is_base=np.arange(n) < 3,
        stable=rng.random(n) < 0.9,
    )


def _obs(rng):
    return {"phi": rng.random(), "Z": 4 + rng.random(), "n_unstable": int(rng.integers(5))}


SETTINGS = {"n": 9, "seed": 5, "configs": 10}


def _make_run(path, rng, cycles=6, store_every=2):
    packs, obs = [], []
    p0 = _packing(rng)
    w = RunWriter.create(
        path,
        settings=SETTINGS,
        params={"amplitude": 0.3},
        initial=p0,
        observables=_obs(rng),
        commit={"phase": "sampling"},
    )
    with w:
        for c in range(1, cycles + 1):
            p, o = _packing(rng), _obs(rng)
            store = c % store_every == 0
            w.append_cycle(c, p, o, store=store, commit={"phase": "sampling"})
            if store:
                packs.append(p)
                obs.append((o, c))
    return packs, obs


def test_round_trip_is_lossless(tmp_path, rng):
    path = tmp_path / "run.h5"
    packs, obs = _make_run(path, rng)
    run = load_run(path)
    assert len(run) == len(packs) == 3
    for got, want in zip(run, packs, strict=True):
        assert got.equals(want)
    assert run[-1].equals(packs[-1])
    assert [p.equals(q) for p, q in zip(run[0:2], packs[0:2], strict=True)] == [True, True]
    np.testing.assert_array_equal(run.phi, [o["phi"] for o, _ in obs])
    np.testing.assert_array_equal(run.Z, [o["Z"] for o, _ in obs])
    np.testing.assert_array_equal(run.cycles, [c for _, c in obs])
    assert run.params == {"amplitude": 0.3}
    assert run.settings["seed"] == 5
    assert run.series["phi"].shape == (7,)
    with pytest.raises(IndexError, match="out of range"):
        run[3]


def test_uncommitted_leftovers_are_dropped(tmp_path, rng):
    """A configuration group written after the last commit (a kill between the group
    and the commit) is not part of the run, and is removed when the run is resumed."""
    path = tmp_path / "run.h5"
    packs, _ = _make_run(path, rng)
    with h5py.File(path, "r+") as fh:
        g = fh["configs"].create_group("000003")
        g.create_dataset("points", data=np.zeros((2, 3)))  # half-written
    assert len(load_run(path)) == 3
    with RunWriter.open(path) as w:
        pk, cyc = w.state()
        assert cyc == 6
        assert "000003" not in w._fh["configs"]
        p = _packing(rng)
        w.append_cycle(7, p, _obs(rng), store=True, commit={"phase": "sampling"})
    run = load_run(path)
    assert len(run) == 4 and run[3].equals(p) and run.cycles[3] == 7
    assert all(a.equals(b) for a, b in zip(run[:3], packs, strict=True))


def test_state_slot_survives_a_torn_write(tmp_path, rng):
    """The state is written to the inactive slot before the commit flips to it: garbage
    in the inactive slot (a kill mid-write) leaves the committed state intact."""
    path = tmp_path / "run.h5"
    _make_run(path, rng)
    with h5py.File(path, "r+") as fh:
        import json

        active = json.loads(fh.attrs["commit"])["state_slot"]
        inactive = "b" if active == "a" else "a"
        fh["state"][inactive]["points"][...] = np.nan
        want = Packing.read_hdf5_group(fh["state"][active])
    with RunWriter.open(path) as w:
        got, _ = w.state()
    assert got.equals(want)


def test_append_must_follow_the_state(tmp_path, rng):
    path = tmp_path / "run.h5"
    _make_run(path, rng)
    with RunWriter.open(path) as w, pytest.raises(ValueError, match="does not follow"):
        w.append_cycle(9, _packing(rng), _obs(rng), store=False, commit={"phase": "sampling"})


def test_create_never_overwrites(tmp_path, rng):
    path = tmp_path / "run.h5"
    path.write_bytes(b"precious")
    with pytest.raises(FileExistsError):
        RunWriter.create(
            path,
            settings=SETTINGS,
            params={},
            initial=_packing(rng),
            observables=_obs(rng),
            commit={"phase": "warmup"},
        )
    assert path.read_bytes() == b"precious"


def test_foreign_files_are_refused(tmp_path):
    txt = tmp_path / "notes.h5"
    txt.write_text("hello\n")
    with pytest.raises(RunFileError, match="not a bridgestat run"):
        load_run(txt)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as fh:
        fh["x"] = np.arange(3)
    with pytest.raises(RunFileError, match="not a bridgestat run"):
        load_run(other)
    with pytest.raises(RunFileError, match="not a bridgestat run"):
        RunWriter.open(other)
    with pytest.raises(FileNotFoundError):
        load_run(tmp_path / "missing.h5")


def test_truncated_files_are_refused(tmp_path, rng):
    path = tmp_path / "run.h5"
    _make_run(path, rng)
    data = path.read_bytes()
    cut = tmp_path / "cut.h5"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(RunFileError, match="truncated"):
        load_run(cut)
    # a committed configuration that is missing
    with h5py.File(path, "r+") as fh:
        del fh["configs"]["000001"]
    with pytest.raises(RunFileError, match="truncated: committed configuration 1 missing"):
        load_run(path)
    # killed while being created: no commit record
    fresh = tmp_path / "fresh.h5"
    with h5py.File(fresh, "w") as fh:
        fh.attrs["format"] = "bridgestat.run"
        fh.attrs["format_version"] = 1
    with pytest.raises(RunFileError, match="truncated: no commit record"):
        load_run(fresh)


def test_seeds_depend_on_seed_and_cycle_only():
    s = {cycle_seed(1, k) for k in range(1, 200)} | {cycle_seed(2, k) for k in range(1, 200)}
    assert len(s) == 398  # distinct streams
    assert deposit_seed(1) not in s
    assert cycle_seed(1, 5) == cycle_seed(1, 5)
    assert all(0 <= x < 2**63 for x in s)
