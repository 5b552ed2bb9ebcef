"""The paper's quantities as objects: each paper number defined once, every figure drawn by
its quantity, `analyse` fills one typed result per quantity and Phi."""

from __future__ import annotations

import dataclasses

import pytest

from validation import figures, quantities, report


def test_paper_numbers_are_defined_once():
    keys = [pn.key for pn in quantities.PAPER_NUMBERS]
    assert len(keys) == len(set(keys))
    assert set(report.REQUIRED_KEYS) <= set(keys)
    assert report.PAPER_NUMBERS is quantities.PAPER_NUMBERS
    labels = [q.label for q in quantities.QUANTITIES]
    assert len(labels) == len(set(labels))
    assert figures.FIGURES == tuple(q.label for q in quantities.QUANTITIES if q.layout)
    assert quantities.paper_value("Z") == 4.6
    with pytest.raises(KeyError):
        quantities.paper_value("no such number")


def test_every_paper_number_is_estimated(synthetic_analysis):
    an = synthetic_analysis
    for pn in quantities.PAPER_NUMBERS:
        if pn.key == "nonlinear_b":  # the synthetic analysis runs without the nonlinear fit
            assert pn.key not in an.estimates
            continue
        assert pn.key in an.estimates, pn.key
    for q in quantities.QUANTITIES:
        assert set(an.results[q.label]) == set(an.per_phi), q


def test_results_are_typed(synthetic_analysis):
    an = synthetic_analysis
    flin = an.result(quantities.LINEAR_LENGTHS)
    assert isinstance(flin, quantities.lengths.LengthLaw)
    assert flin.hist.total == an.counts["per_phi"][an.reference_phi]["linear"]
    common = an.pooled_result(quantities.ANGLE_VARIANCE)
    assert common.phis == sorted(an.per_phi)
    assert common.stationary.params["a"] == an.estimates["a"].value
    assert an.pooled_result(quantities.NONLINEAR_MODEL) is None


def test_figures_draw_the_paper_value_of_their_quantity(synthetic_analysis):
    # figphi draws the paper's p from LINEAR_LENGTHS: change it there and the figure follows
    plt = figures._plt()
    ll = quantities.LINEAR_LENGTHS
    moved = dataclasses.replace(ll.numbers[0], paper=0.5)
    q = quantities.phi_dependence.PhiDependence()
    other = type(ll)()
    other.numbers = (moved,) + ll.numbers[1:]
    q.shown = ((other, "p"),) + q.shown[1:]
    fig = figures.draw(q, synthetic_analysis)
    try:
        ys = [ln.get_ydata()[0] for ln in fig.axes[0].get_lines() if ln.get_label() == "paper"]
        assert ys == [0.5]
        ys = [ln.get_ydata()[0] for ln in fig.axes[1].get_lines() if ln.get_label() == "paper"]
        assert ys == [quantities.paper_value("sigma_eq2")]
    finally:
        plt.close(fig)


def test_every_figure_has_a_caption_for_latex_and_for_the_pdf_report():
    from validation.paper import _plain

    for q in quantities.QUANTITIES:
        if q.layout is None:
            continue
        assert q.caption, q.label
        plain = _plain(q.caption)
        assert "\\" not in plain and "$" not in plain, (q.label, plain)
