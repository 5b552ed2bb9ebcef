"""Sizes of bridges: the length law `fexp` of linear bridges (figflin), the size law
`fpower` of all bridges (figfall), and the size from which complex bridges dominate."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from validation.fits import (
    Estimate,
    Fit,
    complex_dominance_size,
    fit_geometric_lsq,
    fit_geometric_mle,
    fit_power_lsq,
    fit_power_mle,
    size_histogram,
)

from .base import (
    Fitting,
    PaperNumber,
    Quantity,
    Sample,
    from_reference,
    markers,
    note_missing,
    value_label,
)


@dataclasses.dataclass(frozen=True)
class SizeHistogram:
    """Number of bridges of each size n = 1 ... max (``sizes``, ``counts``)."""

    sizes: np.ndarray
    counts: np.ndarray

    @classmethod
    def of(cls, n: np.ndarray) -> SizeHistogram:
        return cls(*size_histogram(n, 1))

    @property
    def total(self) -> int:
        return int(self.counts.sum())


@dataclasses.dataclass(frozen=True)
class LengthLaw:
    """figflin at one Phi: the histogram of linear-bridge sizes and the two fits of `fexp`."""

    hist: SizeHistogram
    lsq: Fit | None
    mle: Fit | None


@dataclasses.dataclass(frozen=True)
class PowerLaw:
    """figfall pooled over every Phi: the two fits of `fpower`."""

    lsq: Fit | None
    mle: Fit | None


class LinearLengths(Quantity):
    """figflin: f_n of linear bridges, the paper's least squares on log f_n (p) and the
    truncated geometric MLE (p_mle), at the reference Phi."""

    label = "figflin"
    caption = (
        "Length distribution $f_n$ of linear bridges (reference $\\Phi$), semi-log. "
        "Lines: least squares on $\\log f_n$ (the paper's method) and the truncated "
        "geometric maximum-likelihood law \\texttt{fexp}."
    )
    layout = ((1, 1), (5, 4))
    numbers = (
        PaperNumber("p", "linear length law p (least squares)", 0.37, figure="figflin"),
        PaperNumber("p_mle", "linear length law p (truncated MLE)", 0.37, figure="figflin"),
        PaperNumber("alpha", "α = -ln p", 0.99, figure="figflin"),
    )

    def measure(self, sample: Sample, fitting: Fitting) -> tuple[dict[str, Estimate], LengthLaw]:
        opt = fitting.options
        est, lsq = fitting.run(
            "p_lsq",
            lambda t: fit_geometric_lsq(
                t["n"], n_min=opt.linear_n_min, n_max=opt.linear_n_max, min_count=opt.lsq_min_count
            ),
            sample.linear,
            names={"p": "p", "alpha": "alpha"},
        )
        e, mle = fitting.run(
            "p_mle",
            lambda t: fit_geometric_mle(t["n"], n_min=opt.linear_n_min, n_max=opt.linear_n_max),
            sample.linear,
            names={"p": "p_mle", "alpha": "alpha_mle"},
        )
        est.update(e)
        return est, LengthLaw(SizeHistogram.of(sample.linear["n"]), lsq, mle)

    def combine(self, analysis, pooled, fitting) -> tuple[dict[str, Estimate], Any]:
        return from_reference(analysis, ("p", "alpha", "p_mle", "alpha_mle")), None

    def plot(self, an, ax) -> None:
        import theory

        phi = an.reference_phi
        r: LengthLaw | None = an.result(self, phi)
        if r is None or r.hist.total == 0:
            note_missing(ax, "linear bridges")
            return
        sizes, counts, total = r.hist.sizes, r.hist.counts, r.hist.total
        ok = counts > 0
        f = counts[ok] / total
        ax.errorbar(sizes[ok], f, yerr=np.sqrt(counts[ok]) / total, fmt="o", label=f"Φ = {phi:g}")
        x = np.arange(max(2, int(sizes[ok].min())), int(sizes[ok].max()) + 1)
        est = an.per_phi[phi]
        if r.lsq is not None:
            ax.plot(
                x,
                np.exp(r.lsq.extra["intercept"] + r.lsq.extra["slope"] * x),
                "k-",
                label=f"least squares: p = {value_label(est, 'p')}",
            )
        mle = r.mle
        if mle is not None:
            n_min = mle.extra["n_min"]
            law = np.asarray(theory.length_distribution(x, mle.params["p"], n_min=n_min))
            inside = (sizes >= n_min) & (
                sizes <= (mle.extra["n_max"] if mle.extra["n_max"] else np.inf)
            )
            frac = counts[inside].sum() / total
            if mle.extra["n_max"] is not None:
                law = law / (1.0 - mle.params["p"] ** (mle.extra["n_max"] - n_min + 1))
            ax.plot(x, frac * law, "r--", label=f"MLE (fexp): p = {value_label(est, 'p_mle')}")
        ax.set_yscale("log")
        ax.set_xlabel("n")
        ax.set_ylabel("$f_n$ (linear bridges)")
        ax.legend(fontsize=8)


def _power_law_fits(data, fitting: Fitting, suffix: str) -> tuple[dict[str, Estimate], PowerLaw]:
    """`fpower`: tau by the paper's log-log least squares and by discrete MLE."""
    opt = fitting.options
    est, lsq = fitting.run(
        "tau_lsq" + suffix,
        lambda t: fit_power_lsq(
            t["n"], n_min=opt.power_n_min, n_max=opt.power_n_max, min_count=opt.lsq_min_count
        ),
        data,
        names={"tau": "tau"},
    )
    e, mle = fitting.run(
        "tau_mle" + suffix,
        lambda t: fit_power_mle(t["n"], n_min=opt.power_n_min, n_max=opt.power_n_max),
        data,
        names={"tau": "tau_mle"},
    )
    est.update(e)
    return est, PowerLaw(lsq, mle)


@dataclasses.dataclass(frozen=True)
class AllSizesAtPhi:
    """figfall at one Phi: the size histogram of all bridges and the per-Phi fits."""

    hist: SizeHistogram
    fits: PowerLaw


class AllSizes(Quantity):
    """figfall: f_n of all bridges, log-log, every Phi; tau from the fits pooled over Phi."""

    label = "figfall"
    caption = (
        "Size distribution $f_n$ of all bridges, log-log, every $\\Phi$. Lines: log-log "
        "least squares and the discrete power-law MLE (\\texttt{fpower})."
    )
    layout = ((1, 1), (5, 4))
    numbers = (
        PaperNumber("tau", "all-bridge size exponent τ (least squares)", 2.00, figure="figfall"),
        PaperNumber("tau_mle", "all-bridge size exponent τ (discrete MLE)", 2.00, figure="figfall"),
    )

    def measure(self, sample, fitting) -> tuple[dict[str, Estimate], AllSizesAtPhi]:
        est, fits = _power_law_fits(sample.bridges, fitting, "")
        return est, AllSizesAtPhi(SizeHistogram.of(sample.bridges["n"]), fits)

    def combine(self, analysis, pooled, fitting) -> tuple[dict[str, Estimate], PowerLaw]:
        return _power_law_fits(pooled.bridges, fitting, "_pooled")

    def plot(self, an, ax) -> None:
        from scipy import special

        marks = markers()
        per_phi: dict[float, AllSizesAtPhi] = an.results.get(self.label, {})
        for phi in sorted(per_phi):
            h = per_phi[phi].hist
            if h.total == 0:
                continue
            ok = h.counts > 0
            ax.errorbar(
                h.sizes[ok],
                h.counts[ok] / h.total,
                yerr=np.sqrt(h.counts[ok]) / h.total,
                fmt=next(marks),
                ms=4,
                label=f"Φ = {phi:g}",
            )
        fits: PowerLaw | None = an.pooled.get(self.label)
        lsq = fits.lsq if fits is not None else None
        if lsq is not None:
            x = np.asarray(lsq.extra["sizes"], dtype=float)
            ax.plot(
                x,
                np.exp(lsq.extra["intercept"]) * x ** lsq.extra["slope"],
                "k-",
                label=f"least squares: τ = {value_label(an.estimates, 'tau')}",
            )
        mle = fits.mle if fits is not None else None
        if mle is not None:
            tau, n_min = mle.params["tau"], mle.extra["n_min"]
            hist = [r.hist for r in per_phi.values()]
            tot = sum(h.total for h in hist)
            inside = sum(h.counts[h.sizes >= n_min].sum() for h in hist)
            top = max((h.sizes.max() for h in hist if h.sizes.size), default=n_min)
            x = np.arange(n_min, top + 1, dtype=float)
            ax.plot(
                x,
                inside / tot * x**-tau / special.zeta(tau, n_min),
                "r--",
                label=f"MLE (fpower, n ≥ {n_min}): τ = {value_label(an.estimates, 'tau_mle')}",
            )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("n")
        ax.set_ylabel("$f_n$ (all bridges)")
        ax.legend(fontsize=8)


class ComplexDominance(Quantity):
    """The smallest n from which complex bridges outnumber linear ones (the paper: n ~ 8)."""

    label = "complex_dominance"
    numbers = (PaperNumber("complex_dominance_n", "complex bridges dominate from n", 8.0),)

    def measure(self, sample, fitting) -> tuple[dict[str, Estimate], Fit | None]:
        opt = fitting.options
        return fitting.run(
            "complex_dominance",
            lambda t: complex_dominance_size(t["n"], t["linear"], min_count=opt.lsq_min_count),
            sample.bridges,
            names={"n_cross": "complex_dominance_n"},
        )

    def combine(self, analysis, pooled, fitting) -> tuple[dict[str, Estimate], Any]:
        return from_reference(analysis, ("complex_dominance_n",)), None


LINEAR_LENGTHS = LinearLengths()
ALL_SIZES = AllSizes()
COMPLEX_DOMINANCE = ComplexDominance()
