"""`bridgestat export`: the format and the output path are checked before any work."""

from __future__ import annotations

import pytest

import sim
from tests.sim.bridge_builders import as_packing, loop_bridge
from validation.cli import main


@pytest.fixture
def run_file(tmp_path):
    from sim.chains.store import RunWriter

    pts, sup, base = loop_bridge(3)
    p = as_packing(pts, sup, base, box=(8.0, 8.0, 6.0), shift=(4, 4, 0))
    path = tmp_path / "run.h5"
    obs = {"phi": 0.57, "Z": 4.6, "n_unstable": 0, "wall_s": 0.1}
    w = RunWriter.create(
        path, settings={"seed": 3, "n": p.n}, params={}, initial=p, observables=obs, commit={}
    )
    w.append_cycle(1, p, obs, store=True, commit={})
    w.close()
    return path, p


def test_format_from_the_extension(tmp_path, run_file):
    path, p = run_file
    for name in ("c.gsd", "c.xyz", "c.extxyz"):
        assert main(["export", str(path), "--out", str(tmp_path / name)]) == 0
        q, _ = sim.to_packing(sim.read_frame(tmp_path / name))
        assert q.equals(p)
    assert main(["export", str(path), "--format", "gsd", "--out", str(tmp_path / "d.gsd")]) == 0


@pytest.mark.parametrize(
    "args,message",
    [
        (["--format", "gsd", "--out", "x.xyz"], "--format gsd does not fit --out"),
        (["--format", "xyz", "--out", "x.gsd"], "--format xyz does not fit --out"),
        (["--out", "x.dat"], "cannot tell the format from the extension '.dat'"),
        (["--out", "/proc/x.gsd"], "cannot write in /proc"),
        (["--out", "missing/x.gsd"], "folder missing does not exist"),
    ],
)
def test_bad_outputs_are_refused(tmp_path, capsys, monkeypatch, run_file, args, message):
    path, _ = run_file
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sim, "load_run", lambda *a, **k: pytest.fail("read before the check"))
    assert main(["export", str(path), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert sorted(x.name for x in tmp_path.iterdir()) == ["run.h5"]


def test_existing_output_is_kept(tmp_path, capsys, run_file):
    path, _ = run_file
    out = tmp_path / "c.gsd"
    out.write_bytes(b"keep")
    assert main(["export", str(path), "--out", str(out)]) == 2
    assert "exists; nothing is overwritten" in capsys.readouterr().err
    assert out.read_bytes() == b"keep"
    (tmp_path / "d.gsd").mkdir()
    assert main(["export", str(path), "--out", str(tmp_path / "d.gsd")]) == 2
    assert "is a folder, not a file" in capsys.readouterr().err
    assert sorted(x.name for x in tmp_path.iterdir()) == ["c.gsd", "d.gsd", "run.h5"]
