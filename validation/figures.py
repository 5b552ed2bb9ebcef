"""The paper's figures from data, with the fits and the theory's laws overlaid.

`make_figures(analysis, out_dir)` writes every figure as PNG and PDF, named after
the paper's ``\\label``s (matplotlib, Agg backend). Each figure is drawn by the
`validation.quantities` object of the same label (its ``plot`` and ``layout``), from
the typed result that object measured:

- ``figflin``: f_n of linear bridges, semi-log, least-squares fit and the truncated
  geometric MLE drawn with `theory.length_distribution` (`fexp`);
- ``figfall``: f_n of all bridges, log-log, per Phi, least squares and MLE (`fpower`);
- ``figrlin``: R_n of linear bridges against n - 1 (`nudef`);
- ``figrall``: R_n of all bridges against n, fit for n > 5;
- ``fig8``: base-extension densities conditional on n = 2, 4, 6 and overall (top),
  log density of b / <b> with the exponential-tail fit (bottom);
- ``figgauss``: the sin(Theta)-corrected density of Theta for n = 4, per Phi, with
  the half-Gaussian of the fitted sigma^2;
- ``figvar``: sigma^2(n) = <Theta^2> per Phi with the common fit of `Thvar`
  (stationary term, `theory.mean_angle_variance_stationary`, and the full form);

and beyond the paper:

- ``figzed``: vertical and horizontal extents of linear bridges against n - 1 with
  their fitted exponents, the guides n^{1/2} and n^{0.66}, and the `zed` prediction
  sqrt(<Z^2>) = s sqrt(<Theta^2>) from the fitted `Thvar` parameters;
- ``figphi``: p, sigma_eq^2 and a per volume fraction, the paper's values marked;
- ``fignonlin``: mean, variance and third central moment of Theta(n) with the
  nonlinear model (b != 0, `theory.nonlinear_moments`) and the linear one (b = 0);
- ``figazimuth``: relative deviation per 5-degree azimuth bin with the counting noise.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .quantities import QUANTITIES, Quantity

#: the quantities that draw a figure, in the order of the figures
FIGURE_QUANTITIES: tuple[Quantity, ...] = tuple(q for q in QUANTITIES if q.layout is not None)
#: figure labels written by `make_figures`, in order
FIGURES: tuple[str, ...] = tuple(q.label for q in FIGURE_QUANTITIES)
FORMATS = ("png", "pdf")


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def draw(quantity: Quantity, analysis: Any, *, banner: str | None = None) -> Any:
    """The matplotlib figure of ``quantity`` (a `validation.quantities` object with a
    ``layout``), with ``banner`` printed on top; the caller closes it."""
    plt = _plt()
    (rows, cols), size = quantity.layout
    fig, axes = plt.subplots(rows, cols, figsize=size)
    try:
        quantity.plot(analysis, axes)
        if banner:
            fig.text(0.5, 0.995, banner, ha="center", va="top", fontsize=7, color="firebrick")
        fig.tight_layout(rect=(0, 0, 1, 0.97) if banner else (0, 0, 1, 1))
    except BaseException:
        plt.close(fig)
        raise
    return fig


def make_figures(
    analysis: Any,
    out_dir: str | os.PathLike[str],
    *,
    formats: tuple[str, ...] = FORMATS,
    overwrite: bool = False,
    banner: str | None = None,
    dpi: int = 120,
    quantities: Sequence[Quantity] = FIGURE_QUANTITIES,
) -> dict[str, list[Path]]:
    """Write every figure of `FIGURES` into ``out_dir`` as ``<label>.<fmt>``.

    ``banner``: a line printed on top of every figure (e.g. "reduced statistics:
    quick preset"). Existing files are refused (FileExistsError) unless
    ``overwrite``. ``dpi``: resolution of the PNGs. Returns {label: [paths]}.
    """
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    targets = {q.label: [out / f"{q.label}.{fmt}" for fmt in formats] for q in quantities}
    if not overwrite:
        exist = [str(p) for ps in targets.values() for p in ps if p.exists()]
        if exist:
            raise FileExistsError(
                f"make_figures: refusing to overwrite {exist[:3]} (use overwrite)"
            )
    for q in quantities:
        fig = draw(q, analysis, banner=banner)
        try:
            for p in targets[q.label]:
                fig.savefig(p, dpi=dpi)
        finally:
            plt.close(fig)
    return targets
