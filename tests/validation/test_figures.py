"""Every figure is written (PNG and PDF) from an analysis, with the data it should show."""

from __future__ import annotations

import numpy as np
import pytest

from validation import figures, quantities


def test_every_figure_written(synthetic_analysis, tmp_path):
    # PNG only here (the end-to-end smoke test checks the PDFs too)
    paths = figures.make_figures(
        synthetic_analysis, tmp_path, banner="synthetic", formats=("png",), dpi=40
    )
    assert set(paths) == set(figures.FIGURES)
    for ps in paths.values():
        assert [p.suffix for p in ps] == [".png"]
        assert ps[0].stat().st_size > 1000, ps[0]
        assert ps[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(FileExistsError):
        figures.make_figures(synthetic_analysis, tmp_path, formats=("png",))


def test_figflin_shows_the_histogram_and_both_fits(synthetic_analysis):
    plt = figures._plt()
    fig, ax = plt.subplots()
    quantities.LINEAR_LENGTHS.plot(synthetic_analysis, ax)
    an = synthetic_analysis
    hist = an.result(quantities.LINEAR_LENGTHS).hist
    sizes, counts = hist.sizes, hist.counts
    # the error-bar container holds one point per populated size
    pts = ax.containers[0].lines[0].get_xdata()
    assert np.array_equal(pts, sizes[counts > 0])
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("least squares" in t for t in labels) and any("MLE" in t for t in labels)
    plt.close(fig)


def test_figvar_overlays_thvar(synthetic_analysis):
    import theory

    plt = figures._plt()
    fig, ax = plt.subplots()
    quantities.ANGLE_VARIANCE.plot(synthetic_analysis, ax)
    st = synthetic_analysis.pooled_result(quantities.ANGLE_VARIANCE).stationary
    line = ax.get_lines()[-3]  # stationary fit, full fit, paper curve are the last three
    x, y = line.get_xdata(), line.get_ydata()
    want = theory.mean_angle_variance_stationary(
        x - synthetic_analysis.options.s_offset, a=st.params["a"], sigma_eq2=st.params["sigma_eq2"]
    )
    assert np.allclose(y, want)
    plt.close(fig)
