"""Spatial extent of bridges: the diameter exponent `nudef` of linear bridges (figrlin,
against n - 1) and of all bridges (figrall, n > 5), and the vertical and horizontal
extents of linear bridges (figzed, `zed`: Z_n ~ n^{1/2}, beyond the paper)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from validation.fits import Estimate, Fit, fit_diameter_exponent, size_profile

from .base import PaperNumber, Quantity, from_reference, note_missing, plain_log, value_label


@dataclasses.dataclass(frozen=True)
class Diameter:
    """figrlin / figrall at one Phi: the `nudef` fit and (figrall) the profile R_n^2 of every
    size, so that the sizes left out of the fit are drawn too."""

    fit: Fit | None
    profile: dict[str, np.ndarray] | None = None


def _plot_diameter(an: Any, ax: Any, q: Quantity, est_key: str, xlabel: str) -> None:
    phi = an.reference_phi
    r: Diameter | None = an.result(q, phi)
    f = r.fit if r is not None else None
    if f is None:
        note_missing(ax, est_key)
        return
    off = f.extra["offset"]
    x = (f.extra["n"] - off).astype(float)
    ax.errorbar(x, f.extra["R"], yerr=f.extra["R_se"], fmt="o", label=f"Φ = {phi:g}")
    prof = r.profile
    if prof is not None and prof["n"].size:
        small = prof["n"] < f.extra["n"].min()
        ax.errorbar(
            prof["n"][small],
            np.sqrt(prof["mean"][small]),
            yerr=prof["se"][small] / (2 * np.sqrt(prof["mean"][small])),
            fmt="o",
            mfc="none",
            color="C0",
            label="not in the fit",
        )
    xx = np.linspace(x.min(), x.max(), 50)
    ax.plot(
        xx,
        f.extra["prefactor"] * xx ** f.params["nu"],
        "k-",
        label=f"least squares: ν = {value_label(an.per_phi[phi], est_key)}",
    )
    ax.set_xscale("log")
    ax.set_yscale("log")
    plain_log(ax)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("$R_n$")
    ax.legend(fontsize=8)


class LinearDiameter(Quantity):
    """figrlin: R_n of linear bridges against n - 1 (the mutually stabilising bonds), nu_lin
    and the fractal dimension D_lin = 1 / nu_lin, at the reference Phi."""

    label = "figrlin"
    caption = (
        "Diameter $R_n$ of linear bridges against $n-1$ with the log-log fit (\\texttt{nudef})."
    )
    layout = ((1, 1), (5, 4))
    numbers = (
        PaperNumber("nu_lin", "linear diameter exponent ν_lin (vs n - 1)", 0.66, figure="figrlin"),
        PaperNumber("D_lin", "fractal dimension D_lin = 1/ν_lin", 1.51, figure="figrlin"),
    )

    def measure(self, sample, fitting) -> tuple[dict[str, Estimate], Diameter]:
        opt = fitting.options
        est, f = fitting.run(
            "nu_lin",
            lambda t: fit_diameter_exponent(
                t["n"],
                t["end_to_end"],
                offset=opt.nu_lin_offset,
                n_min=2,
                min_count=opt.nu_min_count,
            ),
            sample.linear,
            names={"nu": "nu_lin"},
        )
        return est, Diameter(f)

    def combine(self, analysis, pooled, fitting) -> tuple[dict[str, Estimate], Any]:
        head = from_reference(analysis, ("nu_lin",))
        nu = head.get("nu_lin")
        if nu is not None and math.isfinite(nu.value) and nu.value != 0:
            v, se = nu.value, nu.stderr
            head["D_lin"] = dataclasses.replace(
                nu,
                name="D_lin",
                value=1.0 / v,
                stderr=se / v**2,
                stderr_analytic=nu.stderr_analytic / v**2,
                stderr_bootstrap=nu.stderr_bootstrap / v**2,
            )
        return head, None

    def plot(self, an, ax) -> None:
        _plot_diameter(an, ax, self, "nu_lin", "n - 1")


class AllDiameter(Quantity):
    """figrall: R_n of all bridges against n, fitted for n > 5, at the reference Phi."""

    label = "figrall"
    caption = (
        "Diameter $R_n$ of all bridges against $n$; fit to $n>5$ (open symbols are not fitted)."
    )
    layout = ((1, 1), (5, 4))
    numbers = (
        PaperNumber("nu_all", "all-bridge diameter exponent ν_all (n > 5)", 0.74, figure="figrall"),
    )

    def measure(self, sample, fitting) -> tuple[dict[str, Estimate], Diameter]:
        opt = fitting.options
        est, f = fitting.run(
            "nu_all",
            lambda t: fit_diameter_exponent(
                t["n"],
                t["end_to_end"],
                offset=0,
                n_min=opt.nu_all_n_min,
                min_count=opt.nu_min_count,
            ),
            sample.bridges,
            names={"nu": "nu_all"},
        )
        b = sample.bridges
        return est, Diameter(f, size_profile(b["n"], b["end_to_end"], min_count=opt.nu_min_count))

    def combine(self, analysis, pooled, fitting) -> tuple[dict[str, Estimate], Any]:
        return from_reference(analysis, ("nu_all",)), None

    def plot(self, an, ax) -> None:
        _plot_diameter(an, ax, self, "nu_all", "n")


@dataclasses.dataclass(frozen=True)
class Extents:
    """figzed at one Phi: the exponents of the vertical and horizontal extents."""

    vertical: Fit | None
    horizontal: Fit | None


class LinearExtents(Quantity):
    """figzed: vertical and horizontal extents of linear bridges against n - 1; `zed`
    predicts Z_n ~ n^{1/2} for the vertical one, the paper's nu_lin = 0.66 the horizontal."""

    label = "figzed"
    caption = (
        "Beyond the paper: vertical and horizontal extents of linear bridges against "
        "$n-1$, testing $Z_n\\sim n^{1/2}$ (\\texttt{zed}) against $n^{0.66}$."
    )
    layout = ((1, 1), (5, 4))
    numbers = (
        PaperNumber(
            "zeta_vertical",
            "vertical extent exponent of linear bridges",
            0.5,
            role="prediction",
            figure="figzed",
            note="zed: Z_n ~ n^{1/2}",
        ),
        PaperNumber(
            "zeta_horizontal",
            "horizontal extent exponent of linear bridges",
            0.66,
            figure="figzed",
            note="paper: superdiffusive, as ν_lin",
        ),
    )

    def measure(self, sample, fitting) -> tuple[dict[str, Estimate], Extents]:
        opt = fitting.options
        est: dict[str, Estimate] = {}
        fits = []
        for col, key in (
            ("vertical_extent", "zeta_vertical"),
            ("horizontal_extent", "zeta_horizontal"),
        ):
            e, f = fitting.run(
                key,
                lambda t, col=col: fit_diameter_exponent(
                    t["n"], t[col], offset=opt.nu_lin_offset, n_min=2, min_count=opt.nu_min_count
                ),
                sample.linear,
                names={"nu": key},
            )
            est.update(e)
            fits.append(f)
        return est, Extents(*fits)

    def combine(self, analysis, pooled, fitting) -> tuple[dict[str, Estimate], Any]:
        return from_reference(analysis, ("zeta_vertical", "zeta_horizontal")), None

    def plot(self, an, ax) -> None:
        import theory

        from .orientation import ANGLE_VARIANCE

        phi = an.reference_phi
        r: Extents | None = an.result(self, phi)
        drew = False
        for key, lab, m in (
            ("zeta_vertical", "vertical Z_n", "o"),
            ("zeta_horizontal", "horizontal", "s"),
        ):
            f = None if r is None else (r.vertical if key == "zeta_vertical" else r.horizontal)
            if f is None:
                continue
            x = (f.extra["n"] - f.extra["offset"]).astype(float)
            ax.errorbar(x, f.extra["R"], yerr=f.extra["R_se"], fmt=m, label=lab)
            ax.plot(
                x,
                f.extra["prefactor"] * x ** f.params["nu"],
                "-",
                label=f"fit: exponent {value_label(an.per_phi[phi], key)}",
            )
            drew = True
        if not drew:
            note_missing(ax, "linear-bridge extents")
            return
        xs = np.linspace(1, max(2.0, ax.get_xlim()[1]), 50)
        ax.plot(xs, xs**0.5, "k:", label="$n^{1/2}$ (zed)")
        ax.plot(xs, xs**0.66, "k--", label="$n^{0.66}$")
        common = an.pooled.get(ANGLE_VARIANCE.label)
        st = common.stationary if common is not None else None
        if st is not None:
            z2 = theory.vertical_extension_variance(
                xs,
                a=st.params["a"],
                sigma_eq2=st.params["sigma_eq2"],
                sigma0_2=st.params["sigma_eq2"],
            )
            ax.plot(xs, np.sqrt(z2), "g-.", label="zed from the Thvar fit (link = 1)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        plain_log(ax)
        ax.set_xlabel("n - 1")
        ax.set_ylabel("rms extent")
        ax.legend(fontsize=7)


LINEAR_DIAMETER = LinearDiameter()
ALL_DIAMETER = AllDiameter()
LINEAR_EXTENTS = LinearExtents()
