"""The paper's figures from data, with the fits and the theory's laws overlaid.

`make_figures(analysis, out_dir)` writes every figure as PNG and PDF, named after
the paper's ``\\label``s (matplotlib, Agg backend):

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

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

#: figure labels written by `make_figures`, in order
FIGURES = (
    "figflin",
    "figfall",
    "figrlin",
    "figrall",
    "fig8",
    "figgauss",
    "figvar",
    "figzed",
    "figphi",
    "fignonlin",
    "figazimuth",
)
FORMATS = ("png", "pdf")

#: the paper's numbers drawn as references (ALGORITHMS.md section 4)
PAPER = {"p": 0.37, "tau": 2.00, "nu_lin": 0.66, "nu_all": 0.74, "sigma_eq2": 0.093, "a": 0.55}


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _markers():
    return iter(["o", "s", "^", "v", "D", "P", "X"])


def _plain_log(ax: Any, axes: str = "xy") -> None:
    """Log axes with plain tick labels (1, 2, 5 rather than 2 x 10^0)."""
    from matplotlib.ticker import FuncFormatter, LogLocator

    fmt = FuncFormatter(lambda v, _: f"{v:g}")
    for name in axes:
        axis = ax.xaxis if name == "x" else ax.yaxis
        axis.set_major_formatter(fmt)
        axis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
        axis.set_minor_formatter(fmt)


def _note_missing(ax, what: str) -> None:
    ax.text(0.5, 0.5, f"no data: {what}", ha="center", va="center", transform=ax.transAxes)


def _label(est: Any, key: str, fmt: str = ".3f") -> str:
    e = est.get(key)
    if e is None or not math.isfinite(e.value):
        return f"{key}: n/a"
    se = f" ± {e.stderr:{fmt}}" if math.isfinite(e.stderr) else ""
    return f"{e.value:{fmt}}{se}"


def fig_flin(an: Any, ax: Any) -> None:
    """figflin: log f_n of linear bridges against n at the reference Phi."""
    import theory

    phi = an.reference_phi
    d = an.data.get(phi, {})
    sizes, counts = d.get("flin_hist", (np.zeros(0), np.zeros(0)))
    total = counts.sum()
    ok = counts > 0
    if total == 0:
        _note_missing(ax, "linear bridges")
        return
    f = counts[ok] / total
    ax.errorbar(sizes[ok], f, yerr=np.sqrt(counts[ok]) / total, fmt="o", label=f"Φ = {phi:g}")
    x = np.arange(max(2, int(sizes[ok].min())), int(sizes[ok].max()) + 1)
    lsq = d.get("flin_lsq")
    est = an.per_phi[phi]
    if lsq is not None:
        ax.plot(
            x,
            np.exp(lsq.extra["intercept"] + lsq.extra["slope"] * x),
            "k-",
            label=f"least squares: p = {_label(est, 'p')}",
        )
    mle = d.get("flin_mle")
    if mle is not None:
        n_min = mle.extra["n_min"]
        law = np.asarray(theory.length_distribution(x, mle.params["p"], n_min=n_min))
        inside = (sizes >= n_min) & (
            sizes <= (mle.extra["n_max"] if mle.extra["n_max"] else np.inf)
        )
        frac = counts[inside].sum() / total
        if mle.extra["n_max"] is not None:
            law = law / (1.0 - mle.params["p"] ** (mle.extra["n_max"] - n_min + 1))
        ax.plot(x, frac * law, "r--", label=f"MLE (fexp): p = {_label(est, 'p_mle')}")
    ax.set_yscale("log")
    ax.set_xlabel("n")
    ax.set_ylabel("$f_n$ (linear bridges)")
    ax.legend(fontsize=8)


def fig_fall(an: Any, ax: Any) -> None:
    """figfall: log-log f_n of all bridges, every Phi, pooled fits."""
    from scipy import special

    marks = _markers()
    for phi in sorted(an.data):
        sizes, counts = an.data[phi].get("fall_hist", (np.zeros(0), np.zeros(0)))
        if counts.sum() == 0:
            continue
        ok = counts > 0
        tot = counts.sum()
        ax.errorbar(
            sizes[ok],
            counts[ok] / tot,
            yerr=np.sqrt(counts[ok]) / tot,
            fmt=next(marks),
            ms=4,
            label=f"Φ = {phi:g}",
        )
    lsq = an.common.get("fall_lsq")
    if lsq is not None:
        x = np.asarray(lsq.extra["sizes"], dtype=float)
        ax.plot(
            x,
            np.exp(lsq.extra["intercept"]) * x ** lsq.extra["slope"],
            "k-",
            label=f"least squares: τ = {_label(an.estimates, 'tau')}",
        )
    mle = an.common.get("fall_mle")
    if mle is not None:
        tau, n_min = mle.params["tau"], mle.extra["n_min"]
        hist = [an.data[p]["fall_hist"] for p in an.data if "fall_hist" in an.data[p]]
        tot = sum(h[1].sum() for h in hist)
        inside = sum(h[1][h[0] >= n_min].sum() for h in hist)
        top = max((h[0].max() for h in hist if h[0].size), default=n_min)
        x = np.arange(n_min, top + 1, dtype=float)
        ax.plot(
            x,
            inside / tot * x**-tau / special.zeta(tau, n_min),
            "r--",
            label=f"MLE (fpower, n ≥ {n_min}): τ = {_label(an.estimates, 'tau_mle')}",
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("n")
    ax.set_ylabel("$f_n$ (all bridges)")
    ax.legend(fontsize=8)


def _fig_r(an: Any, ax: Any, key: str, est_key: str, xlabel: str) -> None:
    phi = an.reference_phi
    f = an.data.get(phi, {}).get(key)
    if f is None:
        _note_missing(ax, est_key)
        return
    off = f.extra["offset"]
    x = (f.extra["n"] - off).astype(float)
    ax.errorbar(x, f.extra["R"], yerr=f.extra["R_se"], fmt="o", label=f"Φ = {phi:g}")
    if key == "rall":
        prof = an.data[phi].get("rall_profile")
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
        label=f"least squares: ν = {_label(an.per_phi[phi], est_key)}",
    )
    ax.set_xscale("log")
    ax.set_yscale("log")
    _plain_log(ax)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("$R_n$")
    ax.legend(fontsize=8)


def fig_rlin(an: Any, ax: Any) -> None:
    """figrlin: R_n of linear bridges against n - 1 (number of mutually stabilising bonds)."""
    _fig_r(an, ax, "rlin", "nu_lin", "n - 1")


def fig_rall(an: Any, ax: Any) -> None:
    """figrall: R_n of all bridges against n, fit to n > 5."""
    _fig_r(an, ax, "rall", "nu_all", "n")


def fig_8(an: Any, axes: Any) -> None:
    """fig8: base extension, conditional on n (top) and log density of b/<b> (bottom)."""
    phi = an.reference_phi
    d = an.data.get(phi, {}).get("fig8")
    top, bottom = axes
    if d is None:
        _note_missing(top, "base extensions")
        _note_missing(bottom, "base extensions")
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


def fig_gauss(an: Any, ax: Any) -> None:
    """figgauss: sin-corrected density of Theta for n = gauss_n, half-Gaussian overlay."""
    n = an.options.gauss_n
    marks = _markers()
    drew = False
    for phi in sorted(an.data):
        d = an.data[phi]
        th = d.get("gauss_theta")
        fit = d.get("gauss")
        if th is None or fit is None:
            continue
        edges = fit.extra["edges"]
        counts = fit.extra["counts"]
        c = 0.5 * (edges[1:] + edges[:-1])
        w = np.diff(edges)
        g = counts / np.sin(c)
        norm = np.sum(g * w)
        ok = counts > 0
        m = next(marks)
        ax.errorbar(
            c[ok],
            g[ok] / norm,
            yerr=np.sqrt(counts[ok]) / np.sin(c[ok]) / norm,
            fmt=m,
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
        _note_missing(ax, f"linear bridges with n = {n}")
        return
    ax.set_xlabel("Θ (rad)")
    ax.set_ylabel(f"P(Θ) / sin Θ, normalised (n = {n})")
    ax.legend(fontsize=8)


def fig_var(an: Any, ax: Any) -> None:
    """figvar: <Theta^2>(n) per Phi with the common Thvar fits."""
    import theory

    marks = _markers()
    nmax = 2
    for phi in sorted(an.data):
        prof = an.data[phi].get("sigma2_profile")
        if prof is None:
            continue
        ax.errorbar(
            prof["n"], prof["sigma2"], yerr=prof["se"], fmt=next(marks), label=f"Φ = {phi:g}"
        )
        nmax = max(nmax, int(prof["n"].max()))
    est = an.estimates
    off = an.options.s_offset
    n = np.linspace(max(1.0 + off, 1.01), nmax, 200) if off >= 1 else np.linspace(2, nmax, 200)
    s = n - off
    st = an.common.get("thvar_stationary")
    if st is not None:
        ax.plot(
            n,
            theory.mean_angle_variance_stationary(
                s, a=st.params["a"], sigma_eq2=st.params["sigma_eq2"]
            ),
            "k-",
            label=(
                f"Thvar stationary: σ²_eq = {_label(est, 'sigma_eq2', '.4f')}, "
                f"a = {_label(est, 'a', '.3f')}"
            ),
        )
    fu = an.common.get("thvar_full")
    if fu is not None:
        ax.plot(
            n,
            theory.mean_angle_variance(
                s, **{k: fu.params[k] for k in ("a", "sigma_eq2", "sigma0_2")}
            ),
            "r--",
            label=f"Thvar full: σ²_0 = {_label(est, 'sigma0_2_full', '.4f')}",
        )
    ax.plot(
        n,
        theory.mean_angle_variance_stationary(s, a=PAPER["a"], sigma_eq2=PAPER["sigma_eq2"]),
        ":",
        color="gray",
        label="paper: σ²_eq = 0.093, a = 0.55",
    )
    ax.set_xlabel(f"n  (s = n - {off:g})")
    ax.set_ylabel("<Θ²>")
    ax.legend(fontsize=7)


def fig_zed(an: Any, ax: Any) -> None:
    """figzed: vertical vs horizontal extent of linear bridges against n - 1."""
    import theory

    phi = an.reference_phi
    d = an.data.get(phi, {})
    drew = False
    for key, lab, m in (
        ("zeta_vertical", "vertical Z_n", "o"),
        ("zeta_horizontal", "horizontal", "s"),
    ):
        f = d.get(key)
        if f is None:
            continue
        x = (f.extra["n"] - f.extra["offset"]).astype(float)
        ax.errorbar(x, f.extra["R"], yerr=f.extra["R_se"], fmt=m, label=lab)
        ax.plot(
            x,
            f.extra["prefactor"] * x ** f.params["nu"],
            "-",
            label=f"fit: exponent {_label(an.per_phi[phi], key)}",
        )
        drew = True
    if not drew:
        _note_missing(ax, "linear-bridge extents")
        return
    xs = np.linspace(1, max(2.0, ax.get_xlim()[1]), 50)
    ax.plot(xs, xs**0.5, "k:", label="$n^{1/2}$ (zed)")
    ax.plot(xs, xs**0.66, "k--", label="$n^{0.66}$")
    st = an.common.get("thvar_stationary")
    if st is not None:
        z2 = theory.vertical_extension_variance(
            xs, a=st.params["a"], sigma_eq2=st.params["sigma_eq2"], sigma0_2=st.params["sigma_eq2"]
        )
        ax.plot(xs, np.sqrt(z2), "g-.", label="zed from the Thvar fit (link = 1)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    _plain_log(ax)
    ax.set_xlabel("n - 1")
    ax.set_ylabel("rms extent")
    ax.legend(fontsize=7)


def fig_phi(an: Any, axes: Any) -> None:
    """figphi: p, sigma_eq^2 and a per Phi (the Thvar fits per Phi), paper values dashed."""
    for ax, key in zip(axes, ("p", "sigma_eq2", "a"), strict=True):
        xs, ys, es = [], [], []
        for phi in sorted(an.per_phi):
            e = an.per_phi[phi].get(key)
            xphi = an.per_phi[phi].get("phi")
            if e is None or not math.isfinite(e.value):
                continue
            xs.append(xphi.value if xphi is not None and math.isfinite(xphi.value) else phi)
            ys.append(e.value)
            es.append(e.stderr if math.isfinite(e.stderr) else 0.0)
        if xs:
            ax.errorbar(xs, ys, yerr=es, fmt="o")
        else:
            _note_missing(ax, key)
        ax.axhline(PAPER[key], ls="--", color="gray", label="paper")
        ax.set_xlabel("Φ (measured)")
        ax.set_ylabel(key)
        ax.legend(fontsize=8)


def fig_nonlin(an: Any, axes: Any) -> None:
    """fignonlin: moments of Theta(n) with the nonlinear and the linear model fits."""
    phi = an.reference_phi
    d = an.data.get(phi, {})
    f = d.get("nonlinear")
    f0 = d.get("nonlinear_b0")
    if f is None and f0 is None:
        for ax in axes:
            _note_missing(ax, "nonlinear fit")
        return
    mom = (f or f0).extra["moments"]
    off = an.options.s_offset
    nn = np.linspace(mom["n"].min(), mom["n"].max(), 100)
    for ax, (k, lab) in zip(
        axes,
        (("mean", "<Θ>"), ("var", "Var Θ"), ("m3", "third central moment")),
        strict=True,
    ):
        ax.errorbar(mom["n"], mom[k], yerr=mom[f"{k}_se"], fmt="o", label=f"Φ = {phi:g}")
        for fit, style, name in ((f, "k-", "b ≠ 0"), (f0, "r--", "b = 0")):
            if fit is None:
                continue
            m = fit.extra["predict"](nn - off)
            y = {"mean": m.Theta_mean, "var": m.Theta_var, "m3": m.Theta_m3}[k]
            chi = fit.quality.reduced
            ax.plot(nn, y, style, label=f"{name}: χ²/dof = {chi:.2g}")
        ax.set_xlabel("n")
        ax.set_ylabel(lab)
        ax.legend(fontsize=7)


def fig_azimuth(an: Any, ax: Any) -> None:
    """figazimuth: relative deviation per azimuth bin at every Phi, counting noise shaded."""
    drew = False
    for phi in sorted(an.data):
        f = an.data[phi].get("azimuth")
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
        _note_missing(ax, "azimuths")
        return
    ax.axhspan(-noise, noise, color="gray", alpha=0.2, label="±1 counting σ")
    ax.axhline(2, ls="--", color="k", lw=0.8, label="paper: ±2 %")
    ax.axhline(-2, ls="--", color="k", lw=0.8)
    ax.set_xlabel("azimuth φ (degrees)")
    ax.set_ylabel("deviation from flat (%)")
    ax.legend(fontsize=7)


def _reduced_banner(fig: Any, an: Any, banner: str | None) -> None:
    if banner:
        fig.text(0.5, 0.995, banner, ha="center", va="top", fontsize=7, color="firebrick")


def make_figures(
    analysis: Any,
    out_dir: str | os.PathLike[str],
    *,
    formats: tuple[str, ...] = FORMATS,
    overwrite: bool = False,
    banner: str | None = None,
    dpi: int = 120,
) -> dict[str, list[Path]]:
    """Write every figure of `FIGURES` into ``out_dir`` as ``<label>.<fmt>``.

    ``banner``: a line printed on top of every figure (e.g. "reduced statistics:
    quick preset"). Existing files are refused (FileExistsError) unless
    ``overwrite``. ``dpi``: resolution of the PNGs. Returns {label: [paths]}.
    """
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    targets = {lab: [out / f"{lab}.{fmt}" for fmt in formats] for lab in FIGURES}
    if not overwrite:
        exist = [str(p) for ps in targets.values() for p in ps if p.exists()]
        if exist:
            raise FileExistsError(
                f"make_figures: refusing to overwrite {exist[:3]} (use overwrite)"
            )
    layout = {
        "figflin": ((1, 1), (5, 4), fig_flin),
        "figfall": ((1, 1), (5, 4), fig_fall),
        "figrlin": ((1, 1), (5, 4), fig_rlin),
        "figrall": ((1, 1), (5, 4), fig_rall),
        "fig8": ((2, 1), (5, 7), fig_8),
        "figgauss": ((1, 1), (5, 4), fig_gauss),
        "figvar": ((1, 1), (5, 4), fig_var),
        "figzed": ((1, 1), (5, 4), fig_zed),
        "figphi": ((1, 3), (11, 3.5), fig_phi),
        "fignonlin": ((1, 3), (12, 3.5), fig_nonlin),
        "figazimuth": ((1, 1), (6, 3.5), fig_azimuth),
    }
    for lab in FIGURES:
        (r, c), size, fn = layout[lab]
        fig, axes = plt.subplots(r, c, figsize=size)
        try:
            fn(analysis, axes)
            _reduced_banner(fig, analysis, banner)
            fig.tight_layout(rect=(0, 0, 1, 0.97) if banner else (0, 0, 1, 1))
            for p in targets[lab]:
                fig.savefig(p, dpi=dpi)
        finally:
            plt.close(fig)
    return targets
