"""figazimuth: flatness of the azimuth of the main axis of linear bridges (the paper: flat
within 2 % per 5-degree bin), with the counting noise and the Rayleigh test."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from validation.fits import (
    Estimate,
    Fit,
    azimuth_flatness,
)

from .base import (
    PaperNumber,
    Quantity,
    from_reference,
    note_missing,
)


class Azimuth(Quantity):
    """figazimuth: deviation from flat of the azimuth of the main axis per 5-degree bin
    (the paper: flat within 2 %), the counting noise, the first-harmonic amplitude and the
    Rayleigh test; no bootstrap (the counting noise is the error)."""

    label = "figazimuth"
    caption = (
        "Deviation from flat of the azimuth of the main axis per 5-degree bin, with the "
        "counting noise and the paper's 2\\,\\% band."
    )
    layout = ((1, 1), (6, 3.5))
    numbers = (
        PaperNumber(
            "azimuth_max_dev",
            "azimuth: largest deviation per 5° bin",
            0.02,
            kind="upper_bound",
            note="paper: flat within 2 %",
        ),
        PaperNumber(
            "azimuth_dipole",
            "azimuth: first-harmonic amplitude R = abs(<exp(iφ)>)",
            0.0,
            note="flat law: 0 (biased > 0 by ~1/sqrt(N)); Rayleigh test in the notes",
        ),
    )

    def measure(self, sample, fitting) -> tuple[dict[str, Estimate], Fit | None]:
        opt = fitting.options
        est, f = fitting.run(
            "azimuth",
            lambda t: azimuth_flatness(t["azimuth"], bin_deg=opt.azimuth_bin_deg, theta=t["theta"]),
            sample.linear,
            names={
                "max_rel_dev": "azimuth_max_dev",
                "rms_rel_dev": "azimuth_rms_dev",
                "dipole": "azimuth_dipole",
            },
            bootstrap=False,
        )
        if f is not None:
            ray = (
                f"Rayleigh test: z = {f.extra['rayleigh_z']:.3g}, p = {f.extra['rayleigh_p']:.2g}, "
                f"mean direction {f.extra['mean_direction_deg']:.0f} deg; "
                f"{f.extra['undefined']} vertical axes (azimuth undefined) left out"
            )
            est = {k: dataclasses.replace(v, notes=ray) for k, v in est.items()}
        return est, f

    def combine(self, analysis, pooled, fitting) -> tuple[dict[str, Estimate], Any]:
        keys = ("azimuth_max_dev", "azimuth_rms_dev", "azimuth_dipole")
        return from_reference(analysis, keys), None

    def plot(self, an, ax) -> None:
        drew = False
        per_phi: Mapping[float, Fit | None] = an.results.get(self.label, {})
        for phi in sorted(per_phi):
            f = per_phi[phi]
            if f is None:
                continue
            e = f.extra["edges"]
            c = np.degrees(0.5 * (e[1:] + e[:-1]))
            ax.step(
                c,
                100 * f.extra["rel_dev"],
                where="mid",
                label=f"Φ = {phi:g}, p = {f.quality.p_value:.2g}",
            )
            noise = 100 * f.extra["expected_rel_noise"]
            drew = True
        if not drew:
            note_missing(ax, "azimuths")
            return
        bound = 100 * self.paper("azimuth_max_dev")
        ax.axhspan(-noise, noise, color="gray", alpha=0.2, label="±1 counting σ")
        ax.axhline(bound, ls="--", color="k", lw=0.8, label=f"paper: ±{bound:g} %")
        ax.axhline(-bound, ls="--", color="k", lw=0.8)
        ax.set_xlabel("azimuth φ (degrees)")
        ax.set_ylabel("deviation from flat (%)")
        ax.legend(fontsize=7)


AZIMUTH = Azimuth()
