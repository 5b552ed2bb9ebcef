"""End to end: `bridgestat reproduce` (smoke preset) writes every figure and every key;
outputs are never overwritten without --force; `--from` reuses runs; `bridgestat paper`
builds reproduction.tex. The quick preset runs behind the slow marker."""

from __future__ import annotations

import json

import pytest

from validation import figures, report
from validation.cli import main


@pytest.fixture(scope="module")
def smoke_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "smoke"
    rc = main(["reproduce", "--preset", "smoke", "--out", str(out), "--no-progress"])
    assert rc == 0
    return out


def _check_outputs(out, *, reduced, figs=True):
    for lab in figures.FIGURES if figs else ():
        for fmt in figures.FORMATS:
            p = out / f"{lab}.{fmt}"
            assert p.exists() and p.stat().st_size > 1000, p
    res = json.loads((out / "results.json").read_text())
    for k in report.REQUIRED_KEYS:
        assert {"value", "stderr", "paper", "n_sigma", "status"} <= set(res[k]), k
    assert res["meta"]["reduced_statistics"] is reduced
    for name in ("results.md", "results.tex", "bridges.csv", "configs.csv"):
        assert (out / name).stat().st_size > 0
    return res


def test_smoke_preset_writes_everything(smoke_out):
    res = _check_outputs(smoke_out, reduced=True)
    assert res["meta"]["preset"] == "smoke"
    assert res["meta"]["configs_per_phi"] == {"0.56": 3, "0.58": 3}
    # the smoke data are real packings: Z and Phi are measured, finite, physical
    assert 3.5 < res["Z"]["value"] < 6.5
    assert 0.5 < res["phi"]["value"] < 0.65
    assert res["phi"]["role"] == "calibrated"
    assert len(list((smoke_out / "runs").glob("*.h5"))) == 2


def test_existing_outputs_are_refused(smoke_out, capsys):
    before = (smoke_out / "results.json").read_bytes()
    rc = main(["reproduce", "--preset", "smoke", "--out", str(smoke_out), "--no-progress"])
    assert rc == 2
    assert "--force" in capsys.readouterr().err
    assert (smoke_out / "results.json").read_bytes() == before


def test_from_stored_runs(smoke_out, tmp_path):
    runs = sorted(str(p) for p in (smoke_out / "runs").glob("*.h5"))
    out = tmp_path / "again"
    rc = main(
        [
            "reproduce",
            "--preset",
            "smoke",  # the smoke analysis options (no nonlinear fit)
            "--from",
            *runs,
            "--out",
            str(out),
            "--bootstrap",
            "0",
            "--no-figures",
            "--no-progress",
        ]
    )
    assert rc == 0
    res = _check_outputs(out, reduced=True, figs=False)  # N = 250 < 2000: reduced
    assert not (out / "figflin.png").exists()
    # same runs, same bridges: the same measured Z and Phi
    ref = json.loads((smoke_out / "results.json").read_text())
    assert res["Z"]["value"] == pytest.approx(ref["Z"]["value"], rel=1e-12)
    assert res["phi"]["value"] == pytest.approx(ref["phi"]["value"], rel=1e-12)
    rc = main(["reproduce", "--from", str(tmp_path / "missing.h5"), "--out", str(tmp_path / "x")])
    assert rc == 2


def test_paper_from_results(smoke_out, tmp_path, capsys):
    out = tmp_path / "paper"
    assert main(["paper", "--results", str(smoke_out), "--out", str(out)]) == 0
    tex = (out / "reproduction.tex").read_text()
    assert r"\input{results.tex}" in tex and "Reduced statistics" in tex
    for lab in figures.FIGURES:
        assert f"{{{lab}.pdf}}" in tex
        assert (out / f"{lab}.pdf").exists()
    assert (out / "results.tex").exists()
    assert main(["paper", "--results", str(smoke_out), "--out", str(out)]) == 2


@pytest.mark.slow
def test_quick_preset(tmp_path):
    out = tmp_path / "quick"
    assert main(["reproduce", "--preset", "quick", "--out", str(out), "--no-progress"]) == 0
    res = _check_outputs(out, reduced=True)
    for k in report.REQUIRED_KEYS:
        assert res[k]["value"] is not None, k


def test_unfinished_job_is_continued(smoke_out, tmp_path):
    # a job killed after its chains (runs and a partial table exist, no results.json)
    import shutil

    out = tmp_path / "killed"
    shutil.copytree(smoke_out / "runs", out / "runs")
    (out / "bridges.csv").write_text("partial")
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*.h5")}
    rc = main(
        ["reproduce", "--preset", "smoke", "--out", str(out), "--no-figures", "--no-progress"]
    )
    assert rc == 0
    assert (out / "bridges.csv").read_text() != "partial"
    ref = json.loads((smoke_out / "results.json").read_text())
    res = json.loads((out / "results.json").read_text())
    # the complete runs were resumed, not redone: same configurations, same numbers
    assert res["Z"]["value"] == pytest.approx(ref["Z"]["value"], rel=1e-12)
    assert len(list((out / "runs").glob("*.h5"))) == len(stamps)
