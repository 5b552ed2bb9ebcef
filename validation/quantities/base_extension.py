"""fig8: the base extension b of linear bridges, its densities conditional on n and overall,
and the exponential tail of the density of b / <b>."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from validation.fits import Estimate, FitError, base_extension_distributions, fit_exponential_tail

from .base import PaperNumber, Quantity, from_reference, note_missing


@dataclasses.dataclass(frozen=True)
class BaseExtension:
    """fig8 at one Phi: the densities of `validation.fits.base_extension_distributions`
    (None when too few base extensions)."""

    distributions: dict[str, Any] | None


class BaseExtensionLaw(Quantity):
    """fig8: P(b) conditional on n = 2, 4, 6 and overall (top), log P(b/<b>) with the rate
    of its exponential tail (bottom), at the reference Phi."""

    label = "fig8"
    caption = (
        "Base extension $b$ of linear bridges: densities conditional on $n=2,4,6$ and "
        "overall (top); log density of $b/\\langle b\\rangle$ with the exponential-tail "
        "fit (bottom)."
    )
    layout = ((2, 1), (5, 7))
    numbers = (
        PaperNumber(
            "b_tail_rate",
            "exponential tail rate of P(b/<b>)",
            None,
            figure="fig8",
            kind="none",
            note="paper: exponential tail",
        ),
    )

    def measure(self, sample, fitting) -> tuple[dict[str, Estimate], BaseExtension]:
        opt = fitting.options
        lin = sample.linear
        dist = None
        try:
            dist = base_extension_distributions(
                lin["n"], lin["base_extension"], sizes=opt.fig8_sizes
            )
        except FitError as exc:
            fitting.failures.append(f"fig8 (Phi={sample.phi}): {exc}")
        est, _ = fitting.run(
            "b_tail",
            lambda t: fit_exponential_tail(
                t["base_extension"] / np.nanmean(t["base_extension"]), x_min=opt.tail_x_min
            ),
            lin,
            names={"k": "b_tail_rate"},
        )
        return est, BaseExtension(dist)

    def combine(self, analysis, pooled, fitting) -> tuple[dict[str, Estimate], Any]:
        return from_reference(analysis, ("b_tail_rate",)), None

    def plot(self, an, axes) -> None:
        phi = an.reference_phi
        r: BaseExtension | None = an.result(self, phi)
        d = r.distributions if r is not None else None
        top, bottom = axes
        if d is None:
            note_missing(top, "base extensions")
            note_missing(bottom, "base extensions")
            return
        centres = 0.5 * (d["edges"][1:] + d["edges"][:-1])
        blues = ["#9ecae1", "#4292c6", "#08519c", "#08306b"]
        for i, (k, dens) in enumerate(sorted(d["conditional"].items())):
            top.plot(centres, dens, "-", color=blues[i % 4], label=f"n = {k} ({d['counts'][k]})")
        top.plot(centres, d["overall"], "k-", lw=2, label="all linear bridges")
        top.set_xlabel("base extension b")
        top.set_ylabel("P(b)")
        top.legend(fontsize=8)
        xc = 0.5 * (d["x_edges"][1:] + d["x_edges"][:-1])
        ok = d["x_counts"] > 0
        w = np.diff(d["x_edges"])[ok]
        tot = d["x_counts"].sum()
        bottom.errorbar(
            xc[ok],
            d["x_density"][ok],
            yerr=np.sqrt(d["x_counts"][ok]) / (tot * w),
            fmt="o",
            ms=3,
            label=f"Φ = {phi:g}",
        )
        e = an.per_phi[phi].get("b_tail_rate")
        if e is not None and math.isfinite(e.value):
            x0 = an.options.tail_x_min
            xs = np.linspace(x0, xc[ok].max(), 30)
            frac = d["x_counts"][xc >= x0].sum() / tot
            bottom.plot(
                xs,
                frac * e.value * np.exp(-e.value * (xs - x0)),
                "k-",
                label=f"exp tail, rate {e.value:.2f} ± {e.stderr:.2f}",
            )
        bottom.set_yscale("log")
        bottom.set_xlabel("b / <b>")
        bottom.set_ylabel("P(b / <b>)")
        bottom.legend(fontsize=8)


BASE_EXTENSION = BaseExtensionLaw()
