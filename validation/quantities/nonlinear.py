"""fignonlin (beyond the paper): the nonlinear model (`cou1`, `cou2`, b != 0) on the mean,
variance and third central moment of Theta(n), beside the linear one (b = 0)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from validation.fits import (
    Estimate,
    Fit,
    FitError,
    fit_nonlinear_moments,
    fit_nonlinear_signed,
    projected_tilts,
)

from .base import (
    PaperNumber,
    Quantity,
    note_missing,
)


@dataclasses.dataclass(frozen=True)
class NonlinearFits:
    """fignonlin at the reference Phi: the nonlinear model (b != 0) and the linear one."""

    nonlinear: Fit | None
    linear: Fit | None
    signed: Fit | None = None


class NonlinearModel(Quantity):
    """fignonlin (beyond the paper): mean, variance and third central moment of Theta(n)
    at the reference Phi fitted with the nonlinear model (b != 0, exact moments) and the
    linear one (b = 0); analytic errors only (no bootstrap). Runs when
    ``options.nonlinear``."""

    label = "fignonlin"
    caption = (
        "Beyond the paper: mean, variance and third central moment of $\\Theta(n)$ with "
        "the nonlinear model ($b\\neq0$, exact moments) and the linear one ($b=0$); right: "
        "the second moment of the signed projected tilts with the symmetrised model."
    )
    layout = ((1, 4), (16, 3.5))
    numbers = (
        PaperNumber(
            "nonlinear_b",
            "nonlinear coupling b (beyond the paper)",
            None,
            role="theory fit",
            figure="fignonlin",
            kind="none",
        ),
        PaperNumber(
            "nonlinear_b_signed",
            "|b| of the nonlinear model on the signed projected tilts (beyond the paper)",
            None,
            role="theory fit",
            figure="fignonlin",
            kind="none",
            note="m2 = Var + mean^2 of Theta_x, Theta_y; b = 0 tested by Delta chi^2",
        ),
        PaperNumber(
            "nonlinear_b2_signed",
            "b^2 of the nonlinear model on the signed projected tilts (beyond the paper)",
            None,
            role="theory fit",
            figure="fignonlin",
            kind="none",
        ),
        PaperNumber(
            "nonlinear_b_signed_dchi2",
            "Delta chi^2 of b = 0 against free b (signed projected tilts)",
            None,
            role="theory fit",
            figure="fignonlin",
            kind="none",
            note="p-value from (chi2_0 + chi2_1) / 2 in the notes",
        ),
    )

    def combine(self, analysis, pooled, fitting) -> tuple[dict[str, Estimate], Any]:
        opt = fitting.options
        if not opt.nonlinear:
            return {}, None
        lin = pooled.linear
        at_ref = np.isclose(lin["phi_target"].astype(float), analysis.reference_phi)
        lr = {k: v[at_ref] for k, v in lin.items()}
        head: dict[str, Estimate] = {}
        fits: dict[bool, Fit | None] = {False: None, True: None}
        for linear_only, key in ((False, "nonlinear"), (True, "nonlinear_b0")):
            try:
                f = fit_nonlinear_moments(
                    lr["n"],
                    lr["theta"],
                    s_offset=opt.s_offset,
                    min_count=opt.theta_min_count,
                    linear=linear_only,
                )
                fits[linear_only] = f
                if not linear_only:
                    head["nonlinear_b"] = Estimate(
                        name="nonlinear_b",
                        value=f.params["b"],
                        stderr=f.stderr["b"],
                        method=f.method,
                        quality=f.quality,
                        poor_fit=f.quality.is_poor(),
                        n_used=f.n_used,
                        stderr_analytic=f.stderr["b"],
                    )
            except (FitError, ValueError) as exc:
                fitting.failures.append(f"{key}: {exc}")
        if "nonlinear_b" not in head:
            head["nonlinear_b"] = Estimate.missing("nonlinear_b", "nonlinear fit failed")
        signed = None
        if opt.nonlinear_signed:
            head_s, signed = self._signed(lr, opt, fitting.failures)
            head.update(head_s)
        return head, NonlinearFits(fits[False], fits[True], signed)

    @staticmethod
    def _signed(lr, opt, failures: list[str]) -> tuple[dict[str, Estimate], Fit | None]:
        """The nonlinear model on the signed projected tilts (`fit_nonlinear_signed`)."""
        keys = ("nonlinear_b_signed", "nonlinear_b2_signed", "nonlinear_b_signed_dchi2")
        try:
            if not all(f"axis_{c}" in lr for c in "xyz"):
                raise ValueError("the bridge table has no axis_x, axis_y, axis_z columns")
            tilts = projected_tilts(lr["axis_x"], lr["axis_y"], lr["axis_z"])
            f = fit_nonlinear_signed(
                lr["n"], tilts, s_offset=opt.s_offset, min_count=opt.theta_min_count
            )
        except (FitError, ValueError) as exc:
            failures.append(f"nonlinear_signed: {exc}")
            return {k: Estimate.missing(k, str(exc)) for k in keys}, None
        ex = f.extra
        test = (
            f"b = 0 vs free b: Delta chi^2 = {ex['delta_chi2']:.3g}, p = {ex['lr_p']:.3g} "
            f"((chi2_0 + chi2_1) / 2); odd moments z = {ex['odd_z']['m1']:.2f} (mean), "
            f"{ex['odd_z']['m3']:.2f} (third)"
        )
        common = dict(
            method=f.method,
            quality=f.quality,
            poor_fit=f.quality.is_poor(),
            n_used=f.n_used,
            notes=test,
        )
        head = {
            "nonlinear_b_signed": Estimate(
                name="nonlinear_b_signed",
                value=f.params["b"],
                stderr=f.stderr["b"],
                stderr_analytic=f.stderr["b"],
                **common,
            ),
            "nonlinear_b2_signed": Estimate(
                name="nonlinear_b2_signed",
                value=f.params["b2"],
                stderr=f.stderr["b2"],
                stderr_analytic=f.stderr["b2"],
                **common,
            ),
            "nonlinear_b_signed_dchi2": Estimate(
                name="nonlinear_b_signed_dchi2",
                value=ex["delta_chi2"],
                stderr=float("nan"),
                **common,
            ),
        }
        return head, f

    def plot(self, an, axes) -> None:
        axes = list(axes)
        self._plot_signed(an, axes[3])
        axes = axes[:3]
        phi = an.reference_phi
        r: NonlinearFits | None = an.pooled.get(self.label)
        f = r.nonlinear if r is not None else None
        f0 = r.linear if r is not None else None
        if f is None and f0 is None:
            for ax in axes:
                note_missing(ax, "nonlinear fit")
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

    def _plot_signed(self, an, ax) -> None:
        """m2 of the signed projected tilts with the symmetrised model (b free, b = 0)."""
        r: NonlinearFits | None = an.pooled.get(self.label)
        f = r.signed if r is not None else None
        if f is None:
            note_missing(ax, "signed-tilt fit")
            return
        from theory.moments import nonlinear_moments

        mom, off = f.extra["moments"], an.options.s_offset
        ax.errorbar(mom["n"], mom["m2"], yerr=mom["m2_se"], fmt="o", label="<Θx²>, <Θy²>")
        nn = np.linspace(mom["n"].min(), mom["n"].max(), 100)
        for pars, style, name in (
            (f.extra["model"], "k-", f"|b| = {f.params['b']:.2g}"),
            (f.extra["model_b0"], "r--", "b = 0"),
        ):
            m = nonlinear_moments(nn - off, **pars)
            ax.plot(nn, m.Theta_var + m.Theta_mean**2, style, label=name)
        ax.set_xlabel("n")
        ax.set_ylabel("second moment of the signed tilt")
        ax.set_title(f"Δχ² = {f.extra['delta_chi2']:.2g}, p = {f.extra['lr_p']:.2g}", fontsize=8)
        ax.legend(fontsize=7)


NONLINEAR_MODEL = NonlinearModel()
