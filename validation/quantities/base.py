"""What every paper quantity shares: its paper numbers, its data, its fitting context.

A `Quantity` is one figure or one number of the paper: a ``label`` (the paper's figure
label, e.g. ``figflin``, or a name where no figure exists), the paper's numbers it is
compared with (`PaperNumber`, each defined once, here), the estimators it runs
(``measure`` per volume fraction, ``combine`` over every volume fraction) returning
`Estimate`s for the table and a typed result for its figure, and the figure itself
(``plot``, with its grid in ``layout``). `validation.analysis.analyse` is a loop over
`validation.quantities.QUANTITIES`; `validation.figures` and `validation.report` read
what each quantity wrote, through the quantity.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from validation.fits import ConfigBootstrap, Estimate, Fit, FitError, bootstrap_fit

if TYPE_CHECKING:  # pragma: no cover
    from validation.analysis import Analysis, AnalysisOptions


@dataclasses.dataclass(frozen=True)
class PaperNumber:
    """One number of the paper: value, quoted uncertainty, role, figure, kind of comparison.

    ``kind``: ``value`` (compared in standard errors), ``upper_bound`` (the paper gives a
    bound: "flat within 2 %", "up to ~70 %"), ``none`` (no paper value: ours reported).
    """

    key: str
    label: str
    paper: float | None
    paper_stderr: float = 0.0
    role: str = "measured"
    figure: str = ""
    kind: str = "value"  # "value", "upper_bound", "none"
    note: str = ""


@dataclasses.dataclass(frozen=True)
class Sample:
    """The data of one volume fraction (or of all of them pooled, ``phi=None``): columns of
    the bridge table, its linear bridges, and of the configuration table."""

    phi: float | None
    bridges: Mapping[str, np.ndarray]
    linear: Mapping[str, np.ndarray]
    configs: Mapping[str, np.ndarray]


@dataclasses.dataclass
class Fitting:
    """What every estimator of one analysis shares: the bootstrap over configurations (drawn
    once, so joint fits stay coherent), the options, and the list of estimator failures
    (reported in results.json, never hidden)."""

    boot: ConfigBootstrap | None
    options: AnalysisOptions
    failures: list[str]

    def run(
        self,
        name: str,
        fitter: Callable[[Mapping[str, np.ndarray]], Fit],
        data: Mapping[str, np.ndarray],
        *,
        names: Mapping[str, str] | None = None,
        notes: str = "",
        bootstrap: bool = True,
    ) -> tuple[dict[str, Estimate], Fit | None]:
        """``fitter`` on ``data`` with bootstrap errors; a failure gives missing estimates
        (named through ``names``, else ``name``) with the reason, and is recorded."""
        try:
            est, fit, _ = bootstrap_fit(
                fitter, data, self.boot if bootstrap else None, names=names, notes=notes
            )
            return est, fit
        except (FitError, ValueError, RuntimeError) as exc:
            self.failures.append(f"{name}: {exc}")
            keys = list((names or {}).values()) or [name]
            return {k: Estimate.missing(k, str(exc)) for k in keys}, None


class Quantity:
    """One figure or quantity of the paper (see the module docstring).

    Subclasses set ``label``, ``numbers`` and, when they draw a figure, ``layout``
    (((rows, columns), (width, height) in inches)) and ``caption``, and override what they need of
    ``measure``, ``combine`` and ``plot``.
    """

    label: str = ""
    numbers: tuple[PaperNumber, ...] = ()
    layout: tuple[tuple[int, int], tuple[float, float]] | None = None
    #: what the figure shows, in LaTeX (the caption of reproduction.tex)
    caption: str = ""

    def measure(self, sample: Sample, fitting: Fitting) -> tuple[dict[str, Estimate], Any]:
        """Estimates and the typed result at one volume fraction."""
        return {}, None

    def combine(
        self, analysis: Analysis, pooled: Sample, fitting: Fitting
    ) -> tuple[dict[str, Estimate], Any]:
        """Headline estimates and the pooled result, from the per-Phi ones and the pooled data."""
        return {}, None

    def paper(self, key: str) -> float | None:
        """The paper's value of ``key`` (one of ``numbers``)."""
        for pn in self.numbers:
            if pn.key == key:
                return pn.paper
        raise KeyError(f"{self.label}: no paper number {key!r}")

    def plot(self, analysis: Analysis, axes: Any) -> None:
        """Draw the figure; quantities with a figure override this (a table row has none)."""
        raise TypeError(f"{self.label} is a table quantity: it draws no figure")

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.label!r})"


def from_reference(analysis: Analysis, keys: Iterable[str]) -> dict[str, Estimate]:
    """The per-Phi estimates ``keys`` at the reference volume fraction (where present)."""
    ref = analysis.per_phi[analysis.reference_phi]
    return {k: ref[k] for k in keys if k in ref}


# --------------------------------------------------------------------------- plot helpers


def markers():
    return iter(["o", "s", "^", "v", "D", "P", "X"])


def plain_log(ax: Any, axes: str = "xy") -> None:
    """Log axes with plain tick labels (1, 2, 5 rather than 2 x 10^0)."""
    from matplotlib.ticker import FuncFormatter, LogLocator

    fmt = FuncFormatter(lambda v, _: f"{v:g}")
    for name in axes:
        axis = ax.xaxis if name == "x" else ax.yaxis
        axis.set_major_formatter(fmt)
        axis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
        axis.set_minor_formatter(fmt)


def note_missing(ax: Any, what: str) -> None:
    ax.text(0.5, 0.5, f"no data: {what}", ha="center", va="center", transform=ax.transAxes)


def value_label(est: Mapping[str, Estimate], key: str, fmt: str = ".3f") -> str:
    """``value ± stderr`` of ``est[key]`` for a legend (``key: n/a`` when missing)."""
    e = est.get(key)
    if e is None or not math.isfinite(e.value):
        return f"{key}: n/a"
    se = f" ± {e.stderr:{fmt}}" if math.isfinite(e.stderr) else ""
    return f"{e.value:{fmt}}{se}"
