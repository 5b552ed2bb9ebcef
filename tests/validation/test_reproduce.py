"""End to end: `bridgestat reproduce` (smoke preset) writes every figure and every key;
outputs are never overwritten without --force; `--from` reuses runs; `bridgestat paper`
builds reproduction.tex. The quick preset runs behind the slow marker."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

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
    # runs recorded relative to the output folder, with their SHA-256
    runs = res["meta"]["runs"]
    assert runs == sorted(f"runs/{p.name}" for p in (smoke_out / "runs").glob("*.h5"))
    assert set(res["meta"]["run_sha256"]) == set(runs)
    for r, digest in res["meta"]["run_sha256"].items():
        assert hashlib.sha256((smoke_out / r).read_bytes()).hexdigest() == digest
    assert str(smoke_out) not in (smoke_out / "results.md").read_text()
    assert str(smoke_out) not in (smoke_out / "configs.csv").read_text()


def test_existing_outputs_are_refused(smoke_out, capsys):
    before = (smoke_out / "results.json").read_bytes()
    rc = main(["reproduce", "--preset", "smoke", "--out", str(smoke_out), "--no-progress"])
    assert rc == 2
    assert "--force" in capsys.readouterr().err
    assert (smoke_out / "results.json").read_bytes() == before


def test_from_stored_runs(smoke_out, tmp_path, capsys):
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
    # the summary: ours, the paper's value, n_sigma and the status beside each number
    printed = capsys.readouterr().out
    for k in report.SUMMARY_KEYS:
        (line,) = [x for x in printed.splitlines() if x.split()[:1] == [k]]
        r = res[k]
        assert f"{r['value']:.4g}" in line and r["status"] in line, line
        if r["paper"] is not None:
            assert f"{r['paper']:.4g}" in line, line
        if r["n_sigma"] is not None:
            assert f"{r['n_sigma']:.2g}" in line, line
    # runs outside the output folder: recorded relative to it
    recorded = res["meta"]["runs"]
    assert not any(r.startswith("/") for r in recorded)
    assert [(out / r).resolve() for r in recorded] == [Path(r).resolve() for r in runs]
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
    # report.pdf exists without LaTeX: the table pages, then one page per figure
    from validation.paper import table_pages

    pdf = (out / "report.pdf").read_bytes()
    assert pdf.startswith(b"%PDF")
    n_pages = len(re.findall(rb"/Type\s*/Page(?![a-zA-Z])", pdf))
    rows = sum(
        1 for pn in report.PAPER_NUMBERS if pn.key in json.loads((out / "results.json").read_text())
    )
    assert table_pages(rows) == 2  # 28 rows, 16 per page
    assert n_pages == table_pages(rows) + len(figures.FIGURES)
    assert "report.pdf" in capsys.readouterr().out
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
