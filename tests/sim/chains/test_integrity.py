"""Run-file integrity: every stored configuration and checkpoint carries a SHA-256 of its
data, the commit record one of the series and of the header; each kind of damage
(a sphere moved by 0.3 d, one flipped bit, an edited attribute, random bytes in the
middle of the file) is refused by `load_run`, ``run[k]`` and a resume with a
`RunFileError` naming what is damaged, never used."""

import json

import h5py
import numpy as np
import pytest

import sim
from sim import ChainSpec, RunFileError, SamplingPolicy, SteadyStateRule
from sim.chains.store import RunWriter
from validation.cli import main

TINY = ChainSpec(
    n=250,
    seed=3,
    lx=5.0,
    ly=5.0,
    sampling=SamplingPolicy(configs=3, every=1),
    params=sim.RestructureParams(amplitude=0.3),
    steady=SteadyStateRule(warmup=1),
)


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    path = tmp_path_factory.mktemp("runs") / "run.h5"
    sim.run_chain(TINY, path, progress=False)
    return path


@pytest.fixture
def run_file(pristine, tmp_path):
    path = tmp_path / "run.h5"
    path.write_bytes(pristine.read_bytes())
    return path


def _refused(path, word):
    """The damage is named by load_run, by a resume (library and command line)."""
    with pytest.raises(RunFileError, match=word):
        sim.load_run(path)
    with pytest.raises(RunFileError, match=word):
        sim.run_chain(path, configs=4, resume=True, progress=False)
    before = path.read_bytes()
    rc = main(["simulate", "--out", str(path), "--resume", "--configs", "4", "--no-progress"])
    assert rc == 2
    assert path.read_bytes() == before  # nothing appended to a damaged file


def _flip_bit(path, dataset, byte=5, bit=3):
    with h5py.File(path, "r") as fh:
        offset = fh[dataset].id.get_offset()
    assert offset is not None  # contiguous dataset: its bytes sit at one place
    with open(path, "r+b") as fh:
        fh.seek(offset + byte)
        b = fh.read(1)[0]
        fh.seek(offset + byte)
        fh.write(bytes([b ^ (1 << bit)]))


def test_an_intact_file_is_verified(run_file):
    run = sim.load_run(run_file)
    assert run.verified is True and len(run) == 3
    assert all(isinstance(p, sim.Packing) for p in run)


def test_a_sphere_moved_by_0_3_d_is_refused(run_file, capsys):
    with h5py.File(run_file, "r+") as fh:
        pts = fh["configs/000001/points"]
        mobile = int(np.flatnonzero(~fh["configs/000001/is_base"][()])[0])
        pts[mobile, 2] = pts[mobile, 2] + 0.3
    _refused(run_file, r"configuration 1 \(/configs/000001\) does not match its checksum")
    assert "configuration 1" in capsys.readouterr().err
    # the analysis refuses it too
    assert main(["analyze", str(run_file), "--out", str(run_file.parent / "an")]) == 2
    assert not (run_file.parent / "an").exists()


def test_a_configuration_read_later_is_checked_again(run_file):
    run = sim.load_run(run_file)  # intact when loaded
    with h5py.File(run_file, "r+") as fh:
        fh["configs/000002/points"][0, 0] += 1e-12
    assert run[0].n == run[1].n  # the others still read
    with pytest.raises(RunFileError, match="configuration 2"):
        run[2]
    with pytest.raises(RunFileError, match="configuration 2"):
        list(run)


def test_one_flipped_bit_in_a_configuration_is_refused(run_file):
    _flip_bit(run_file, "configs/000000/points")
    _refused(run_file, "configuration 0")


@pytest.mark.parametrize("what", ["active", "inactive"])
def test_one_flipped_bit_in_the_checkpoint(run_file, what):
    """The active checkpoint slot is what a resume continues from: a flipped bit there
    is refused. The inactive slot is scratch space (overwritten by the next cycle,
    possibly torn by a kill): damage there is harmless and the run resumes."""
    with h5py.File(run_file, "r") as fh:
        active = json.loads(fh.attrs["commit"])["state_slot"]
    slot = active if what == "active" else ("b" if active == "a" else "a")
    _flip_bit(run_file, f"state/{slot}/points")
    if what == "active":
        _refused(run_file, f"checkpoint \\(state slot '{slot}'")
    else:
        assert sim.load_run(run_file).verified
        sim.run_chain(run_file, configs=4, resume=True, progress=False)
        assert len(sim.load_run(run_file)) == 4


def test_edited_series_attributes_and_header_are_refused(run_file, tmp_path):
    other = tmp_path / "other.h5"
    other.write_bytes(run_file.read_bytes())
    third = tmp_path / "third.h5"
    third.write_bytes(run_file.read_bytes())
    with h5py.File(run_file, "r+") as fh:
        fh["series/phi"][2] += 0.01  # a committed cycle's Phi
    _refused(run_file, r"per-cycle series \(/series\)")
    with h5py.File(other, "r+") as fh:
        fh["configs/000001"].attrs["phi"] = 0.6  # the stored Phi of a configuration
    _refused(other, "configuration 1")
    with h5py.File(third, "r+") as fh:  # the seed changed: a resume would diverge
        s = json.loads(fh.attrs["settings"])
        s["seed"] = 4
        fh.attrs["settings"] = json.dumps(s, sort_keys=True)
    _refused(third, "header attributes")


def _data(path):
    run = sim.load_run(path)
    return [p.to_arrays() for p in run], {k: v.copy() for k, v in run.series.items()}


def _equal(a, b):
    (ca, sa), (cb, sb) = a, b
    return (
        len(ca) == len(cb)
        and all(all(np.array_equal(x[k], y[k]) for k in x) for x, y in zip(ca, cb, strict=True))
        and all(np.array_equal(sa[k], sb[k]) for k in sa)
    )


def _data_regions(path):
    """Byte ranges of the stored configurations and of the active checkpoint."""
    out = []
    with h5py.File(path, "r") as fh:
        active = json.loads(fh.attrs["commit"])["state_slot"]
        groups = [*fh["configs"].values(), fh["state"][active]]
        for grp in groups:
            for ds in grp.values():
                off = ds.id.get_offset()
                out.append((off, off + ds.id.get_storage_size()))
    return out


def test_random_bytes_in_the_file_are_refused_or_harmless(pristine, tmp_path):
    """64 random bytes (fixed seed) written at 16 places spread over the file. Each
    damaged file either raises `RunFileError` naming the file (never a raw OSError,
    KeyError...) from load_run and from opening it for a resume, or the bytes hit
    places that carry no data of the run (free space, the unused tail of a series
    chunk, the inactive checkpoint, the creation time) and it reads back exactly the
    original data. Bytes that land on a stored configuration or on the active
    checkpoint are always refused."""
    rng = np.random.default_rng(64)
    original = _data(pristine)
    regions = _data_regions(pristine)
    size = pristine.stat().st_size
    on_data = refused_on_data = 0
    for i, frac in enumerate(np.linspace(0.05, 0.95, 16)):
        path = tmp_path / f"d{i}.h5"
        data = bytearray(pristine.read_bytes())
        at = int(frac * size)
        data[at : at + 64] = rng.bytes(64)
        path.write_bytes(bytes(data))
        outcomes = []
        for reader in (sim.load_run, RunWriter.open):
            try:
                obj = reader(path)
            except RunFileError as exc:
                assert str(path) in str(exc)
                outcomes.append("refused")
            else:
                if isinstance(obj, RunWriter):
                    obj.close()
                outcomes.append("read")
        hits = any(lo < at + 64 and at < hi for lo, hi in regions)
        on_data += hits
        if outcomes == ["refused", "refused"]:
            refused_on_data += hits
        else:
            assert outcomes == ["read", "read"], (at, outcomes)
            assert not hits, f"bytes at {at} hit stored data and were not refused"
            assert _equal(_data(path), original), f"bytes at {at} changed the data silently"
    assert on_data >= 4 and refused_on_data == on_data, (on_data, refused_on_data)


def test_old_files_without_checksums_load_unverified(run_file):
    with h5py.File(run_file, "r+") as fh:
        del fh.attrs["integrity"]
        fh["configs/000001/points"][0, 2] += 0.3  # undetectable without checksums
    run = sim.load_run(run_file)
    assert run.verified is False and len(run) == 3
    assert sim.load_run(run_file, verify=False).verified is False
