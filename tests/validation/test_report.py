"""The comparison table: keys, n_sigma arithmetic, statuses, the three formats."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from validation import analysis, fits, report


def test_results_json_has_every_key(synthetic_analysis, tmp_path):
    paths = report.write_report(synthetic_analysis, tmp_path, meta={"preset": "synthetic"})
    res = json.loads(paths["json"].read_text())
    for k in report.REQUIRED_KEYS:
        for field in ("value", "stderr", "paper", "n_sigma", "status", "role"):
            assert field in res[k], (k, field)
    assert res["phi"]["role"] == "calibrated"
    assert res["sigma_eq2"]["role"] == "theory fit"
    assert res["meta"]["reference_phi"] == 0.58
    assert set(res["per_phi"]) == {"0.56", "0.58"}
    with pytest.raises(FileExistsError):
        report.write_report(synthetic_analysis, tmp_path)
    md = paths["md"].read_text()
    assert "| linear length law p (least squares) (`p`) | ~0.37 |" in md
    tex = paths["tex"].read_text()
    assert r"\begin{tabular}" in tex and r"$\sigma$$^2$\_eq" in tex
    assert "σ" not in tex and "±" not in tex  # unicode mapped to LaTeX


def test_n_sigma_and_status():
    an = _one_estimate("p", 0.40, 0.01)
    row = {r["key"]: r for r in report.comparison(an)}["p"]
    assert row["n_sigma"] == pytest.approx((0.40 - 0.37) / 0.01)
    assert row["status"] == "disagrees"
    an = _one_estimate("Z", 4.5, 0.1)  # paper 4.6 +- 0.1: combined in quadrature
    row = {r["key"]: r for r in report.comparison(an)}["Z"]
    assert row["n_sigma"] == pytest.approx(-0.1 / math.sqrt(0.02))
    assert row["status"] == "agrees"
    row = {r["key"]: r for r in report.comparison(an)}["tau"]
    assert row["status"].startswith("not measured")


def test_poor_fit_is_reported():
    q = fits.Quality("chi2", 100.0, 5, 1e-12)
    an = _one_estimate("nu_lin", 0.66, 0.01, quality=q, poor=True)
    row = {r["key"]: r for r in report.comparison(an)}["nu_lin"]
    assert row["status"] == "agrees, poor fit"


def test_tex_escape():
    assert report.tex_escape("a_b 5% ~") == r"a\_b 5\% $\sim$"


def _one_estimate(key, value, se, quality=None, poor=False):
    e = fits.Estimate(key, value, se, "test", quality=quality, poor_fit=poor)
    return dataclasses.replace(
        analysis.Analysis(
            estimates={key: e},
            per_phi={},
            results={},
            pooled={},
            counts={},
            reference_phi=0.58,
            options=analysis.AnalysisOptions(),
        )
    )
