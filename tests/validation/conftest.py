"""Shared fixtures of the validation tests: one synthetic analysis per session."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def synthetic_analysis():
    """`validation.analysis.analyse` on a synthetic catalogue with known laws (see _synthetic)."""
    from validation import analysis

    from ._synthetic import make_catalogue

    bridges, configs = make_catalogue(configs_per_phi=8, seed=3)
    return analysis.analyse(
        bridges, configs, analysis.AnalysisOptions(n_boot=8, seed=2, nonlinear=False)
    )
