"""Output paths are checked before any work: named errors (rc 2, no traceback) and nothing
left behind, for `validation.outputs` and the `theory`, `paper`, `reproduce` commands."""

from __future__ import annotations

import os

import pytest

from validation import outputs
from validation.cli import main


@pytest.fixture
def a_file(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("not a folder")
    return f


def test_check_output_file(tmp_path, a_file):
    assert outputs.check_output_file(tmp_path / "x.json") == tmp_path / "x.json"
    with pytest.raises(outputs.OutputPathError, match="does not exist"):
        outputs.check_output_file(tmp_path / "missing" / "x.json")
    with pytest.raises(outputs.OutputPathError, match="is a file, not a folder"):
        outputs.check_output_file(a_file / "x.json")
    with pytest.raises(outputs.OutputPathError, match="is a folder"):
        outputs.check_output_file(tmp_path)
    with pytest.raises(outputs.OutputPathError, match="cannot write in /proc"):
        outputs.check_output_file("/proc/x.json")
    assert sorted(os.listdir(tmp_path)) == ["a_file"]  # the probes left nothing


def test_check_output_dir(tmp_path, a_file):
    # missing folders may be created later (mkdir -p); the check creates none
    assert outputs.check_output_dir(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    with pytest.raises(outputs.OutputPathError, match="is a file, not a folder"):
        outputs.check_output_dir(a_file)
    with pytest.raises(outputs.OutputPathError, match="is a file, not a folder"):
        outputs.check_output_dir(a_file / "sub")
    with pytest.raises(outputs.OutputPathError, match="cannot write in /proc"):
        outputs.check_output_dir("/proc/x")
    assert sorted(os.listdir(tmp_path)) == ["a_file"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes in a read-only folder")
def test_unwritable_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(outputs.OutputPathError, match="cannot write"):
            outputs.check_output_dir(ro / "out")
        with pytest.raises(outputs.OutputPathError, match="cannot write"):
            outputs.check_output_file(ro / "x.json")
    finally:
        ro.chmod(0o700)


def _bad_outputs(tmp_path, a_file):
    return {
        "/proc/x": "cannot write in /proc",
        str(a_file): "is a file, not a folder",
        str(a_file / "sub"): "is a file, not a folder",
    }


@pytest.mark.parametrize("command", ["reproduce", "paper"])
def test_commands_refuse_bad_output_folders_before_work(command, tmp_path, a_file, capsys):
    for out, why in _bad_outputs(tmp_path, a_file).items():
        rc = main([command, "--preset", "smoke", "--out", out, "--no-progress"])
        err = capsys.readouterr().err
        assert rc == 2, (command, out)
        assert why in err and "Traceback" not in err, err
    assert sorted(os.listdir(tmp_path)) == ["a_file"]


def test_runs_dir_is_checked_before_work(tmp_path, a_file, capsys):
    out = tmp_path / "out"
    rc = main(["reproduce", "--preset", "smoke", "--out", str(out), "--runs-dir", str(a_file)])
    assert rc == 2
    assert "--runs-dir" in capsys.readouterr().err
    assert not out.exists()


def test_paper_missing_results_leaves_no_folder(tmp_path, capsys):
    out = tmp_path / "paper"
    assert main(["paper", "--results", str(tmp_path / "nothing"), "--out", str(out)]) == 2
    assert "results.json not found" in capsys.readouterr().err
    assert not out.exists()


def test_theory_refuses_bad_output_files_before_work(tmp_path, a_file, capsys, monkeypatch):
    from theory import symbolic

    def never():  # the derivations must not start
        raise AssertionError("derived before checking --out")

    monkeypatch.setattr(symbolic, "derivations", never)
    cases = {
        "/proc/x.json": "cannot write in /proc",
        str(a_file / "x.json"): "is a file, not a folder",
        str(tmp_path / "missing" / "x.json"): "does not exist",
    }
    for out, why in cases.items():
        assert main(["theory", "--out", out]) == 2
        err = capsys.readouterr().err
        assert why in err and "Traceback" not in err, err
    assert sorted(os.listdir(tmp_path)) == ["a_file"]


@pytest.mark.parametrize("command", ["reproduce", "paper"])
@pytest.mark.parametrize("value", ["-1", "x", "2.5"])
def test_bootstrap_count_has_one_validator(command, value, tmp_path, capsys):
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main([command, "--preset", "smoke", "--out", str(out), "--bootstrap", value])
    assert exc.value.code == 2
    assert "--bootstrap: must be an integer >= 0" in capsys.readouterr().err
    assert not out.exists()


def test_bootstrap_count_in_the_library(tmp_path):
    from validation import AnalysisOptions, reproduce
    from validation.paper import write_paper

    with pytest.raises(ValueError, match="n_boot must be an integer >= 0"):
        AnalysisOptions(n_boot=-1)
    for fn in (reproduce, write_paper):
        with pytest.raises(ValueError, match="--bootstrap must be an integer >= 0"):
            fn(tmp_path / "out", preset="smoke", n_boot=-1)
    assert not (tmp_path / "out").exists()


def test_a_job_failing_before_it_writes_leaves_no_folder(tmp_path, capsys):
    bad = tmp_path / "calibration.json"
    bad.write_text("{not json")
    out = tmp_path / "new" / "out"
    rc = main(
        [
            "reproduce",
            "--preset",
            "smoke",
            "--out",
            str(out),
            "--calibration",
            str(bad),
            "--no-progress",
        ]
    )
    assert rc == 2
    assert "calibration" in capsys.readouterr().err
    assert sorted(os.listdir(tmp_path)) == ["calibration.json"]
