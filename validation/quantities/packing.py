"""Numbers of the packing and its catalogue (no figure): the volume fraction Phi (calibrated),
the mean coordination Z, the fraction of spheres in bridges and of bridges that are linear."""

from __future__ import annotations

import math
from typing import Any

from validation.fits import Estimate, fit_mean

from .base import PaperNumber, Quantity, Sample


class Packing(Quantity):
    """Per-configuration means: Phi (calibrated through the shaking amplitude, so agreement
    is by construction), Z (the paper: 4.6 +- 0.1) and the fraction of spheres in bridges
    (the paper: "up to ~70 %", the largest per-Phi mean is compared); the fraction of
    bridges that are linear is reported beside them."""

    label = "packing"
    numbers = (
        PaperNumber(
            "phi",
            "volume fraction Φ (reference run)",
            0.58,
            role="calibrated",
            note="target set through the shaking amplitude",
        ),
        PaperNumber("Z", "mean coordination Z", 4.6, paper_stderr=0.1),
        PaperNumber(
            "fraction_in_bridges",
            "fraction of spheres in bridges (largest Φ mean)",
            0.70,
            kind="upper_bound",
            note="paper: up to ~70 %",
        ),
        PaperNumber("linear_fraction", "fraction of bridges that are linear", None, kind="none"),
    )

    def measure(self, sample: Sample, fitting) -> tuple[dict[str, Estimate], Any]:
        est: dict[str, Estimate] = {}
        for col in ("Z", "phi", "fraction_in_bridges"):
            e, _ = fitting.run(col, lambda t, col=col: fit_mean(t[col], name=col), sample.configs)
            est.update(e)
        if sample.bridges["n"].size > 0:
            e, _ = fitting.run(
                "linear_fraction",
                lambda t: fit_mean(t["linear"].astype(float), name="linear_fraction"),
                sample.bridges,
            )
            est.update(e)
        return est, None

    def combine(self, analysis, pooled: Sample, fitting) -> tuple[dict[str, Estimate], Any]:
        ref = analysis.per_phi[analysis.reference_phi]
        head = {k: ref[k] for k in ("phi", "linear_fraction") if k in ref}
        e, _ = fitting.run("Z", lambda t: fit_mean(t["Z"], name="Z"), pooled.configs)
        head.update(e)
        fr = [analysis.per_phi[x].get("fraction_in_bridges") for x in sorted(analysis.per_phi)]
        fr = [x for x in fr if x is not None and math.isfinite(x.value)]
        head["fraction_in_bridges"] = (
            max(fr, key=lambda x: x.value)
            if fr
            else Estimate.missing("fraction_in_bridges", "no data")
        )
        return head, None


PACKING = Packing()
