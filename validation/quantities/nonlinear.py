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


class NonlinearModel(Quantity):
    """fignonlin (beyond the paper): mean, variance and third central moment of Theta(n)
    at the reference Phi fitted with the nonlinear model (b != 0, exact moments) and the
    linear one (b = 0); analytic errors only (no bootstrap). Runs when
    ``options.nonlinear``."""

    label = "fignonlin"
    caption = (
        "Beyond the paper: mean, variance and third central moment of $\\Theta(n)$ with "
        "the nonlinear model ($b\\neq0$, exact moments) and the linear one ($b=0$)."
    )
    layout = ((1, 3), (12, 3.5))
    numbers = (
        PaperNumber(
            "nonlinear_b",
            "nonlinear coupling b (beyond the paper)",
            None,
            role="theory fit",
            figure="fignonlin",
            kind="none",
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
        return head, NonlinearFits(fits[False], fits[True])

    def plot(self, an, axes) -> None:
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


NONLINEAR_MODEL = NonlinearModel()
