"""Orientation of linear bridges: <Theta^2>(n) with the fit of `Thvar` (figvar) and the
sin-corrected half-Gaussian of Theta at one size (figgauss)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from validation.fits import (
    Estimate,
    Fit,
    FitError,
    angle_variance_profile,
    bootstrap_fit,
    fit_half_gaussian_sin,
    fit_thvar,
    raw_angle_moments,
    s_of_n,
)
from validation.fits.bootstrap import _estimates_from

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

_THVAR_KEYS = ("sigma_eq2", "a", "sigma_eq2_full", "a_full", "sigma0_2_full")


@dataclasses.dataclass(frozen=True)
class Sigma2Profile:
    """sigma^2(n) of the sin-corrected half-Gaussian per linear-bridge size n, at s = n -
    s_offset, with its bootstrap standard error (``se``; the analytic one where the
    bootstrap gives none) and the analytic one (``se_analytic``)."""

    n: np.ndarray
    s: np.ndarray
    sigma2: np.ndarray
    se: np.ndarray
    se_analytic: np.ndarray

    @classmethod
    def from_fit(cls, prof: Fit, reps: np.ndarray, s_offset: float) -> Sigma2Profile:
        keys = list(prof.params)
        n = np.array([int(k.split("_")[1]) for k in keys])
        val = np.array([prof.params[k] for k in keys])
        se_a = np.array([prof.stderr[k] for k in keys])
        if reps.size:
            se_b = np.array(
                [
                    np.std(c[np.isfinite(c)], ddof=1) if np.isfinite(c).sum() > 1 else np.nan
                    for c in reps.T
                ]
            )
        else:
            se_b = np.full(n.size, np.nan)
        se = np.where(np.isfinite(se_b) & (se_b > 0), se_b, se_a)
        return cls(n, s_of_n(n, s_offset=s_offset), val, se, se_a)


@dataclasses.dataclass(frozen=True)
class AngleVarianceAtPhi:
    """figvar at one Phi: the profile, its bootstrap replicates (B x sizes), the Thvar fits
    of this Phi alone, and the raw moments <Theta^k>(n) (no Jacobian divided out)."""

    profile: Sigma2Profile | None
    replicates: np.ndarray | None
    stationary: Fit | None
    full: Fit | None
    raw_moments: dict[str, np.ndarray]


@dataclasses.dataclass(frozen=True)
class ThvarCommon:
    """figvar over every Phi: the common Thvar fits (as the paper) and the stationary fit
    with the other map n -> s."""

    phis: list[float]
    stationary: Fit | None
    full: Fit | None
    stationary_alt_s: Fit | None


def thvar_bootstrap(
    profiles: Sequence[Sigma2Profile],
    reps: Sequence[np.ndarray],
    form: str,
    failures: list[str],
    *,
    suffix: str,
) -> tuple[dict[str, Estimate], Fit | None]:
    """`Thvar` fitted to the concatenated profiles and to each bootstrap replicate (the
    replicates' profiles, fixed weights), estimates named ``<param><suffix>``."""
    s = np.concatenate([a.s for a in profiles])
    y = np.concatenate([a.sigma2 for a in profiles])
    se = np.concatenate([a.se for a in profiles])
    names = {"sigma_eq2": f"sigma_eq2{suffix}", "a": f"a{suffix}", "sigma0_2": f"sigma0_2{suffix}"}
    try:
        fit = fit_thvar(s, y, se, form=form)
    except FitError as exc:
        failures.append(f"thvar {form}: {exc}")
        keys = ["sigma_eq2", "a"] + (["sigma0_2"] if form == "full" else [])
        return {names[k]: Estimate.missing(names[k], str(exc)) for k in keys}, None
    nb = min((r.shape[0] for r in reps), default=0)
    out = np.full((nb, len(fit.params)), np.nan)
    p0 = dict(fit.params)
    for b in range(nb):
        yb = np.concatenate([r[b] for r in reps])
        try:
            fb = fit_thvar(s, yb, se, form=form, p0=p0)
            out[b] = list(fb.params.values())
        except (FitError, ValueError):
            pass
    est = _estimates_from(fit, out)
    return {names[k]: dataclasses.replace(v, name=names[k]) for k, v in est.items()}, fit


class AngleVariance(Quantity):
    """figvar: <Theta^2>(n), the sin-corrected half-Gaussian sigma^2 per n, for every Phi,
    with the common fit of `Thvar` (stationary term: sigma_eq^2, a, as the paper; full
    form with sigma_0^2) and, since the paper does not state the map n -> s, the
    stationary fit with the other map too."""

    label = "figvar"
    caption = (
        "$\\langle\\Theta^2\\rangle(n)$ (sin-corrected half-Gaussian $\\sigma^2$ per $n$) "
        "for every $\\Phi$ with the common fit of \\texttt{Thvar} (stationary term and "
        "full form) and the paper's curve."
    )
    layout = ((1, 1), (5, 4))
    numbers = (
        PaperNumber(
            "sigma_eq2",
            "σ²_eq (Thvar, stationary term, common fit)",
            0.093,
            role="theory fit",
            figure="figvar",
        ),
        PaperNumber(
            "a", "a (Thvar, stationary term, common fit)", 0.55, role="theory fit", figure="figvar"
        ),
        PaperNumber(
            "sigma_eq2_full",
            "σ²_eq (Thvar, full form)",
            0.093,
            role="theory fit",
            figure="figvar",
            note="paper: transients invisible",
        ),
        PaperNumber("a_full", "a (Thvar, full form)", 0.55, role="theory fit", figure="figvar"),
        PaperNumber(
            "sigma0_2_full",
            "σ²_0 (Thvar, full form)",
            None,
            role="theory fit",
            figure="figvar",
            kind="none",
        ),
        PaperNumber(
            "sigma_eq2_alt_s",
            "σ²_eq (Thvar stationary, other map n -> s)",
            0.093,
            role="theory fit",
            figure="figvar",
            note="s = n instead of n - 1",
        ),
        PaperNumber(
            "a_alt_s",
            "a (Thvar stationary, other map n -> s)",
            0.55,
            role="theory fit",
            figure="figvar",
        ),
    )

    def measure(self, sample: Sample, fitting: Fitting) -> tuple[dict[str, Estimate], Any]:
        opt = fitting.options
        lin = sample.linear
        est: dict[str, Estimate] = {}
        profile = reps = st = fu = None
        try:
            _, prof, reps = bootstrap_fit(
                lambda t: angle_variance_profile(
                    t["n"], t["theta"], n_min=2, min_count=opt.theta_min_count
                ),
                lin,
                fitting.boot,
            )
            profile = Sigma2Profile.from_fit(prof, reps, opt.s_offset)
            e, st = thvar_bootstrap([profile], [reps], "stationary", fitting.failures, suffix="")
            est.update(e)
            e, fu = thvar_bootstrap([profile], [reps], "full", fitting.failures, suffix="_full")
            est.update(e)
        except (FitError, ValueError) as exc:
            fitting.failures.append(f"sigma2_profile (Phi={sample.phi}): {exc}")
            for k in _THVAR_KEYS:
                est[k] = Estimate.missing(k, str(exc))
        moments = raw_angle_moments(lin["n"], lin["theta"], min_count=opt.theta_min_count)
        return est, AngleVarianceAtPhi(
            profile, reps if profile is not None else None, st, fu, moments
        )

    def combine(self, analysis, pooled, fitting) -> tuple[dict[str, Estimate], Any]:
        opt = fitting.options
        per_phi: Mapping[float, AngleVarianceAtPhi] = analysis.results.get(self.label, {})
        ph = sorted(x for x, r in per_phi.items() if r.profile is not None)
        head: dict[str, Estimate] = {}
        if not ph:
            for k in _THVAR_KEYS:
                head[k] = Estimate.missing(k, "no sigma^2(n) profile (too few linear bridges)")
            return head, None
        profiles = [per_phi[x].profile for x in ph]
        reps = [per_phi[x].replicates for x in ph]
        fits = {}
        for form, suffix in (("stationary", ""), ("full", "_full")):
            e, fits[form] = thvar_bootstrap(profiles, reps, form, fitting.failures, suffix=suffix)
            head.update(e)
        # the map n -> s is not stated in the paper: the stationary fit with s = n too
        alt_off = 0.0 if opt.s_offset != 0 else 1.0
        alt = [dataclasses.replace(a, s=s_of_n(a.n, s_offset=alt_off)) for a in profiles]
        e, alt_fit = thvar_bootstrap(alt, reps, "stationary", fitting.failures, suffix="_alt_s")
        note = f"s = n - {alt_off:g} instead of n - {opt.s_offset:g}"
        head.update({k: dataclasses.replace(v, notes=note) for k, v in e.items()})
        return head, ThvarCommon(ph, fits["stationary"], fits["full"], alt_fit)

    def plot(self, an, ax) -> None:
        import theory

        marks = markers()
        nmax = 2
        per_phi: Mapping[float, AngleVarianceAtPhi] = an.results.get(self.label, {})
        for phi in sorted(per_phi):
            prof = per_phi[phi].profile
            if prof is None:
                continue
            ax.errorbar(prof.n, prof.sigma2, yerr=prof.se, fmt=next(marks), label=f"Φ = {phi:g}")
            nmax = max(nmax, int(prof.n.max()))
        est = an.estimates
        off = an.options.s_offset
        n = np.linspace(max(1.0 + off, 1.01), nmax, 200) if off >= 1 else np.linspace(2, nmax, 200)
        s = n - off
        common: ThvarCommon | None = an.pooled.get(self.label)
        st = common.stationary if common is not None else None
        if st is not None:
            ax.plot(
                n,
                theory.mean_angle_variance_stationary(
                    s, a=st.params["a"], sigma_eq2=st.params["sigma_eq2"]
                ),
                "k-",
                label=(
                    f"Thvar stationary: σ²_eq = {value_label(est, 'sigma_eq2', '.4f')}, "
                    f"a = {value_label(est, 'a', '.3f')}"
                ),
            )
        fu = common.full if common is not None else None
        if fu is not None:
            ax.plot(
                n,
                theory.mean_angle_variance(
                    s, **{k: fu.params[k] for k in ("a", "sigma_eq2", "sigma0_2")}
                ),
                "r--",
                label=f"Thvar full: σ²_0 = {value_label(est, 'sigma0_2_full', '.4f')}",
            )
        a, sigma_eq2 = self.paper("a"), self.paper("sigma_eq2")
        ax.plot(
            n,
            theory.mean_angle_variance_stationary(s, a=a, sigma_eq2=sigma_eq2),
            ":",
            color="gray",
            label=f"paper: σ²_eq = {sigma_eq2:g}, a = {a:g}",
        )
        ax.set_xlabel(f"n  (s = n - {off:g})")
        ax.set_ylabel("<Θ²>")
        ax.legend(fontsize=7)


@dataclasses.dataclass(frozen=True)
class ThetaAtSize:
    """figgauss at one Phi: the half-Gaussian fit at n = gauss_n and the angles it used."""

    fit: Fit | None
    theta: np.ndarray


class ThetaDistribution(Quantity):
    """figgauss: the density of Theta for linear bridges of size n = gauss_n (4) with the
    sin(Theta) Jacobian divided out, and sigma^2 of the half-Gaussian, by maximum
    likelihood and by the paper's procedure (histogram / sin Theta, least squares)."""

    label = "figgauss"
    caption = (
        "Distribution of $\\Theta$ for linear bridges of size $n=4$ with the "
        "$\\sin\\Theta$ Jacobian divided out, and the half-Gaussian of the fitted "
        "$\\sigma^2$."
    )
    layout = ((1, 1), (5, 4))
    numbers = (
        PaperNumber(
            "sigma2_n4",
            "σ² of Θ at n = 4 (sin-corrected half-Gaussian)",
            None,
            figure="figgauss",
            kind="none",
            note="paper: Gaussian to a good approximation",
        ),
        PaperNumber(
            "sigma2_n4_hist",
            "σ² of Θ at n = 4 (histogram / sin Θ, the paper's way)",
            None,
            figure="figgauss",
            kind="none",
        ),
    )

    def measure(self, sample, fitting) -> tuple[dict[str, Estimate], ThetaAtSize | None]:
        n = fitting.options.gauss_n
        lin = sample.linear
        sel = lin["n"] == n
        if sel.sum() < 5:
            return {}, None
        est, f = fitting.run(
            "sigma2_gauss",
            lambda t: fit_half_gaussian_sin(t["theta"][t["n"] == n]),
            lin,
            names={"sigma2": f"sigma2_n{n}"},
        )
        try:  # the paper's own procedure: histogram / sin(Theta), least squares on the log
            import theory

            th = lin["theta"][sel]
            h = theory.fit_sin_half_gaussian_histogram(th[np.isfinite(th) & (th > 0)])
            est[f"sigma2_n{n}_hist"] = Estimate(
                name=f"sigma2_n{n}_hist",
                value=h.sigma2,
                stderr=2 * h.sigma * h.stderr,
                stderr_analytic=2 * h.sigma * h.stderr,
                method="theory.fit_sin_half_gaussian_histogram (the paper's procedure)",
                n_used=int(h.n),
            )
        except ValueError as exc:
            fitting.failures.append(f"sigma2_n{n}_hist (Phi={sample.phi}): {exc}")
        return est, ThetaAtSize(f, lin["theta"][sel])

    def combine(self, analysis, pooled, fitting) -> tuple[dict[str, Estimate], Any]:
        n = fitting.options.gauss_n
        return from_reference(analysis, (f"sigma2_n{n}", f"sigma2_n{n}_hist")), None

    def plot(self, an, ax) -> None:
        n = an.options.gauss_n
        marks = markers()
        drew = False
        per_phi: Mapping[float, ThetaAtSize | None] = an.results.get(self.label, {})
        for phi in sorted(per_phi):
            r = per_phi[phi]
            if r is None or r.fit is None:
                continue
            fit, th = r.fit, r.theta
            edges = fit.extra["edges"]
            counts = fit.extra["counts"]
            c = 0.5 * (edges[1:] + edges[:-1])
            w = np.diff(edges)
            g = counts / np.sin(c)
            norm = np.sum(g * w)
            ok = counts > 0
            ax.errorbar(
                c[ok],
                g[ok] / norm,
                yerr=np.sqrt(counts[ok]) / np.sin(c[ok]) / norm,
                fmt=next(marks),
                ms=4,
                label=f"Φ = {phi:g} ({th.size} bridges)",
            )
            s2 = fit.params["sigma2"]
            xs = np.linspace(0, edges[-1], 200)
            ax.plot(
                xs,
                np.sqrt(2 / (math.pi * s2)) * np.exp(-(xs**2) / (2 * s2)),
                "-",
                label=f"half-Gaussian σ² = {s2:.4f} ± {fit.stderr['sigma2']:.4f}",
            )
            drew = True
        if not drew:
            note_missing(ax, f"linear bridges with n = {n}")
            return
        ax.set_xlabel("Θ (rad)")
        ax.set_ylabel(f"P(Θ) / sin Θ, normalised (n = {n})")
        ax.legend(fontsize=8)


ANGLE_VARIANCE = AngleVariance()
THETA_DISTRIBUTION = ThetaDistribution()
