"""`bridgestat simulate / calibrate / export`: a real SIGKILL mid-run and --resume,
refused inputs, and export of a stored configuration."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import sim
from sim.chains.calibrate import CalibrationTable
from validation.cli import main

needs_sim = pytest.mark.skipif(
    not all(hasattr(sim, k) for k in ("deposit", "restructure", "RestructureParams")),
    reason="simulator core not available",
)

TINY = [
    "--n",
    "250",
    "--lx",
    "5",
    "--ly",
    "5",
    "--amplitude",
    "0.3",
    "--warmup",
    "1",
    "--every",
    "1",
]


def _cli(*args):
    return [sys.executable, "-m", "validation", "simulate", *args]


@needs_sim
def test_sigkill_then_resume_equals_an_uninterrupted_run(tmp_path):
    """Start a chain in a subprocess, SIGKILL it once >= 2 configurations are stored
    (mid-cycle, whatever it is doing), resume it, and compare with an uninterrupted
    chain of the same seed configuration by configuration, bit for bit."""
    part = tmp_path / "part.h5"
    args = [*TINY, "--configs", "16", "--seed", "7"]
    proc = subprocess.Popen(
        _cli(*args, "--out", str(part)),
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    seen = ""
    deadline = time.monotonic() + 60
    while "stored configuration 1 " not in seen and time.monotonic() < deadline:
        chunk = proc.stderr.readline()
        if not chunk and proc.poll() is not None:
            break
        seen += chunk
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL, seen[-2000:]
    killed = sim.load_run(part)
    assert 2 <= len(killed) < 16  # it really was interrupted

    # refused without --resume, then resumed
    assert main(["simulate", *args, "--out", str(part), "--no-progress"]) == 2
    assert main(["simulate", *args, "--out", str(part), "--resume", "--no-progress"]) == 0

    full = tmp_path / "full.h5"
    assert main(["simulate", *args, "--out", str(full), "--no-progress"]) == 0
    a, b = sim.load_run(full), sim.load_run(part)
    assert len(a) == len(b) == 16
    for k, (x, y) in enumerate(zip(a, b, strict=True)):
        assert x.equals(y), f"configuration {k} differs"
    np.testing.assert_array_equal(a.phi, b.phi)
    np.testing.assert_array_equal(a.Z, b.Z)
    np.testing.assert_array_equal(a.cycles, b.cycles)
    np.testing.assert_array_equal(a.series["phi"], b.series["phi"])


@pytest.mark.parametrize(
    ("args", "word"),
    [
        (["--n", "-5", "--amplitude", "0.3"], "n (number of spheres)"),
        (["--n", "100000000", "--amplitude", "0.3"], "n (number of spheres)"),
        (["--n", "250", "--amplitude", "-1"], "amplitude"),
        (["--n", "250", "--amplitude", "1e6"], "amplitude"),  # RestructureParams bounds A
        (["--n", "250", "--phi", "0.95"], "phi (target volume fraction)"),
        (["--n", "250", "--amplitude", "0.3", "--every", "0"], "every"),
        (["--n", "250", "--amplitude", "0.3", "--param", "colour=3"], "colour"),
        (["--n", "250", "--amplitude", "0.3", "--param", "mc_sweeps=-2"], "mc_sweeps"),
        (["--n", "250", "--amplitude", "0.3", "--threads", "0"], "--threads"),
        (["--n", "250", "--amplitude", "0.3", "--threads", "100000"], "--threads"),
    ],
)
def test_bad_input_is_refused_naming_the_parameter(tmp_path, capsys, args, word):
    out = tmp_path / "r.h5"
    rc = main(
        ["simulate", *args, "--configs", "2", "--seed", "1", "--out", str(out), "--no-progress"]
    )
    assert rc == 2
    assert word in capsys.readouterr().err
    assert not out.exists()


def _table(path):
    t = CalibrationTable(
        n=250,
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


@needs_sim
def test_phi_outside_the_calibrated_range_says_what_moves_phi(tmp_path, capsys):
    cal = tmp_path / "cal.json"
    table = _table(cal)
    assert sim.amplitude_for_phi(0.5625, table) == pytest.approx(0.2)
    rc = main(
        [
            "simulate",
            "--n",
            "250",
            "--lx",
            "5",
            "--ly",
            "5",
            "--phi",
            "0.60",
            "--calibration",
            str(cal),
            "--configs",
            "1",
            "--seed",
            "1",
            "--out",
            str(tmp_path / "r.h5"),
            "--no-progress",
        ]
    )
    err = capsys.readouterr().err
    assert rc == 2
    assert "outside the calibrated range [0.5400, 0.5750]" in err
    assert "mc_temperature" in err and "mc_sweeps" in err
    # a table measured for another system is refused
    rc = main(
        [
            "simulate",
            "--n",
            "300",
            "--lx",
            "5",
            "--ly",
            "5",
            "--phi",
            "0.56",
            "--calibration",
            str(cal),
            "--configs",
            "1",
            "--seed",
            "1",
            "--out",
            str(tmp_path / "r.h5"),
            "--no-progress",
        ]
    )
    assert rc == 2 and "n = 250" in capsys.readouterr().err


@needs_sim
def test_phi_run_uses_the_calibrated_amplitude(tmp_path, capsys):
    cal = tmp_path / "cal.json"
    _table(cal)
    out = tmp_path / "r.h5"
    rc = main(
        [
            "simulate",
            "--n",
            "250",
            "--lx",
            "5",
            "--ly",
            "5",
            "--phi",
            "0.56",
            "--calibration",
            str(cal),
            "--configs",
            "1",
            "--seed",
            "1",
            "--warmup",
            "0",
            "--every",
            "1",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    run = sim.load_run(out)
    assert run.params["amplitude"] == pytest.approx(0.1 + 0.2 * 0.015 / 0.025)
    assert run.settings["target_phi"] == 0.56 and run.settings["calibration"]["n"] == 250


def test_truncated_and_foreign_files_get_clear_errors(tmp_path, capsys):
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)
    rc = main(["simulate", "--out", str(bad), "--resume", "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and str(bad) in err and ("truncated" in err or "cannot open" in err)
    txt = tmp_path / "t.h5"
    txt.write_text("not hdf5")
    assert main(["export", str(txt), "--format", "xyz", "--out", str(tmp_path / "x.xyz")]) == 2
    assert "not a bridgestat run" in capsys.readouterr().err


@needs_sim
def test_export_gsd_and_xyz_with_bridge_membership(tmp_path, capsys):
    formats = pytest.importorskip("sim.io.formats")
    pytest.importorskip("sim.bridges")
    run_file = tmp_path / "r.h5"
    assert (
        main(
            [
                "simulate",
                *TINY,
                "--configs",
                "2",
                "--seed",
                "3",
                "--out",
                str(run_file),
                "--no-progress",
            ]
        )
        == 0
    )
    capsys.readouterr()
    run = sim.load_run(run_file)
    for fmt, reader in (("gsd", formats.read_gsd), ("xyz", formats.read_extxyz)):
        out = tmp_path / f"c.{fmt}"
        assert (
            main(["export", str(run_file), "--config", "1", "--format", fmt, "--out", str(out)])
            == 0
        )
        frame = reader(out)
        p = run[1]
        np.testing.assert_allclose(frame.points, p.points, atol=1e-6 if fmt == "gsd" else 0)
        props = frame.properties
        labels = np.asarray(props["bridge"])
        from sim.bridges import find_bridges

        np.testing.assert_array_equal(labels, find_bridges(p).labels)
        sizes = np.asarray(props["bridge_size"])
        assert np.all((sizes == 0) == (labels < 0)) and np.all(sizes[labels >= 0] >= 2)
        # nothing is overwritten
        assert main(["export", str(run_file), "--format", fmt, "--out", str(out)]) == 2
        assert "exists" in capsys.readouterr().err
    assert (
        main(
            [
                "export",
                str(run_file),
                "--config",
                "7",
                "--format",
                "xyz",
                "--out",
                str(tmp_path / "n.xyz"),
            ]
        )
        == 2
    )
    assert "0..1" in capsys.readouterr().err


@needs_sim
def test_ensemble_from_comma_lists(tmp_path, capsys):
    out = tmp_path / "ens"
    rc = main(
        [
            "simulate",
            *TINY[:6],
            "--amplitude",
            "0.3",
            "--warmup",
            "1",
            "--every",
            "1",
            "--seed",
            "1,2",
            "--configs",
            "1",
            "--workers",
            "1",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    summary = json.loads((out / "ensemble_summary.json").read_text())
    assert [c["ok"] for c in summary["chains"]] == [True, True]
    assert sorted(p.name for p in out.glob("*.h5")) == ["n250_A0.3_seed1.h5", "n250_A0.3_seed2.h5"]


# ---------------------------------------------------------------------------- bad inputs
def _simulate(*args):
    return main(["simulate", *args, "--no-progress"])


def test_params_file_errors_are_named(tmp_path, capsys):
    lst = tmp_path / "list.json"
    lst.write_text("[1, 2]\n")
    out = tmp_path / "r.h5"
    base = ["--n", "250", "--amplitude", "0.3", "--configs", "1", "--seed", "1", "--out", str(out)]
    assert _simulate(*base, "--params-file", str(lst)) == 2
    err = capsys.readouterr().err
    assert f"--params-file {lst}" in err and "expected a JSON object" in err and "list" in err
    bad = tmp_path / "bad.json"
    bad.write_text('{\n  "mc_sweeps": 300,\n  "mc_delta" 0.1\n}\n')
    assert _simulate(*base, "--params-file", str(bad)) == 2
    err = capsys.readouterr().err
    assert f"--params-file {bad}: invalid JSON at line 3" in err
    unknown = tmp_path / "unknown.json"
    unknown.write_text('{"colour": 3}')
    assert _simulate(*base, "--params-file", str(unknown)) == 2
    assert "colour" in capsys.readouterr().err
    assert _simulate(*base, "--params-file", str(tmp_path / "none.json")) == 2
    assert "none.json: no such file" in capsys.readouterr().err
    assert "Traceback" not in capsys.readouterr().err
    assert not out.exists()


def test_calibrate_target_is_checked_before_the_calibration(tmp_path, capsys):
    out = tmp_path / "cal"
    rc = main(
        ["calibrate", "--n", "250", "--lx", "5", "--ly", "5", "--amplitudes", "0.1,0.5"]
        + ["--cycles", "80", "--out", str(out), "--target", "0.9", "--no-progress"]
    )
    assert rc == 2
    captured = capsys.readouterr()
    assert "phi (target volume fraction) = 0.9" in captured.err
    assert captured.out == "" and not out.exists()  # nothing measured, nothing written


def test_resume_of_a_missing_file_says_so(tmp_path, capsys):
    out = tmp_path / "missing.h5"
    assert _simulate("--out", str(out), "--resume") == 2
    assert f"--out {out}: no such run file to resume" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize(
    ("out", "word"),
    [
        ("/proc/x.h5", "cannot write in directory /proc"),
        ("{tmp}/no/such/r.h5", "does not exist"),
        ("{tmp}/afile/r.h5", "is not a directory"),
        ("{tmp}/adir", "must end in .h5"),
    ],
)
def test_outputs_are_checked_before_any_work(tmp_path, capsys, out, word):
    """A --phi run with no calibration table would measure one first (minutes): the
    output is refused before that, and nothing is left behind."""
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    before = sorted(p.name for p in tmp_path.iterdir())
    out = out.format(tmp=tmp_path)
    rc = _simulate(*TINY[:6], "--phi", "0.56", "--configs", "1", "--seed", "1", "--out", out)
    err = capsys.readouterr().err
    assert rc == 2 and word in err and "measuring" not in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.parametrize(
    ("out", "word"),
    [
        ("/proc/ens", "cannot write in /proc"),
        ("{tmp}/no/such/ens", "does not exist"),
        ("{tmp}/afile", "is not a directory"),
    ],
)
def test_ensemble_and_calibration_folders_are_checked_first(tmp_path, capsys, out, word):
    (tmp_path / "afile").write_text("x")
    before = sorted(p.name for p in tmp_path.iterdir())
    out = out.format(tmp=tmp_path)
    rc = _simulate(*TINY[:6], "--phi", "0.56,0.58", "--configs", "1", "--seed", "1", "--out", out)
    assert rc == 2 and word in capsys.readouterr().err
    rc = main(["calibrate", "--n", "250", "--amplitudes", "0.1", "--out", out, "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and word in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@needs_sim
def test_force_and_resume_refuse_a_file_another_process_writes(tmp_path, capsys):
    """A running chain holds its run file's lock: --force does not move the file from
    under it, --resume does not write it twice; once the writer is gone (killed), the
    lock is free and --resume continues the file."""
    out = tmp_path / "r.h5"
    args = [*TINY, "--configs", "1000", "--seed", "2", "--out", str(out)]
    proc = subprocess.Popen(
        _cli(*args),
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        seen = ""
        deadline = time.monotonic() + 60
        while "stored configuration 0 " not in seen and time.monotonic() < deadline:
            line = proc.stderr.readline()
            if not line and proc.poll() is not None:
                break
            seen += line
        assert proc.poll() is None, seen[-2000:]
        assert _simulate(*args, "--force") == 2
        err = capsys.readouterr().err
        assert "in use by another process" in err and f"pid {proc.pid}" in err
        assert _simulate("--out", str(out), "--resume") == 2
        assert "in use by another process" in capsys.readouterr().err
        assert [p.name for p in tmp_path.iterdir() if p.suffix == ".h5"] == ["r.h5"]
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        proc.stderr.close()
    n = len(sim.load_run(out))
    assert _simulate("--out", str(out), "--resume", "--configs", str(n + 1)) == 0
    assert len(sim.load_run(out)) == n + 1
