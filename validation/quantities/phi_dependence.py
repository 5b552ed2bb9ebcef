"""figphi (beyond the paper): p, sigma_eq^2 and a per volume fraction against the measured
Phi, with the paper's values; it draws what the other quantities measured per Phi."""

from __future__ import annotations

import math

from .base import Quantity, note_missing
from .lengths import LINEAR_LENGTHS
from .orientation import ANGLE_VARIANCE


class PhiDependence(Quantity):
    """figphi: the estimates p (figflin), sigma_eq^2 and a (figvar, fitted per Phi) at each
    volume fraction; the paper's values dashed."""

    label = "figphi"
    caption = "Beyond the paper: $p$, $\\sigma_{\\rm eq}^2$ and $a$ per volume fraction."
    layout = ((1, 3), (11, 3.5))
    shown = ((LINEAR_LENGTHS, "p"), (ANGLE_VARIANCE, "sigma_eq2"), (ANGLE_VARIANCE, "a"))

    def plot(self, an, axes) -> None:
        for ax, (q, key) in zip(axes, self.shown, strict=True):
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
                note_missing(ax, key)
            ax.axhline(q.paper(key), ls="--", color="gray", label="paper")
            ax.set_xlabel("Φ (measured)")
            ax.set_ylabel(key)
            ax.legend(fontsize=8)


PHI_DEPENDENCE = PhiDependence()
