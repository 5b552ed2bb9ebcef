"""Flatness of the azimuth of the main axis (the paper: flat within 2 % per 5-degree bin),
with a chi^2 test against the flat law and the Rayleigh test for a preferred direction."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import stats

from .results import Fit, FitError, Quality


def azimuth_flatness(azimuth: Any, *, bin_deg: float = 5.0, theta: Any = None) -> Fit:
    """Flatness of the azimuth of the main axis: deviation per bin and a chi^2 test.

    Angles (radians) are wrapped into [0, 2 pi) and histogrammed in bins of
    ``bin_deg`` degrees (360 / bin_deg must be an integer). ``max_rel_dev`` is the
    largest |count / expected - 1| over bins (the paper: < 2 % for 5-degree bins),
    ``rms_rel_dev`` the rms; ``expected_rel_noise`` = 1 / sqrt(expected count) is
    what pure counting noise gives per bin. Quality: scipy.stats.chisquare against
    the flat law. With ``theta``, axes with Theta = 0 exactly (vertical: the azimuth
    is undefined and reported as 0, e.g. bridges based on the flat floor) are left
    out and counted in ``extra['undefined']``.
    """
    phi = np.asarray(azimuth, dtype=np.float64)
    undefined = 0
    if theta is not None:
        th = np.asarray(theta, dtype=np.float64)
        if th.shape != phi.shape:
            raise ValueError("azimuth_flatness: theta and azimuth must have the same length")
        vertical = th == 0
        undefined = int(vertical.sum())
        phi = phi[~vertical]
    phi = np.mod(phi[np.isfinite(phi)], 2 * math.pi)
    nb = 360.0 / bin_deg
    if abs(nb - round(nb)) > 1e-9 or nb < 2:
        raise ValueError(
            f"azimuth_flatness: 360 / bin_deg must be an integer >= 2 (bin_deg={bin_deg})"
        )
    nb = int(round(nb))
    if phi.size < nb:
        raise FitError(f"azimuth_flatness: {phi.size} angles for {nb} bins")
    counts, edges = np.histogram(phi, bins=nb, range=(0.0, 2 * math.pi))
    expected = phi.size / nb
    rel = counts / expected - 1.0
    res = stats.chisquare(counts)
    q = Quality(
        "Pearson chi2 against the flat law", float(res.statistic), nb - 1, float(res.pvalue)
    )
    noise = 1.0 / math.sqrt(expected)
    # Rayleigh test for a preferred direction (first harmonic): R = |<e^{i phi}>|,
    # z = N R^2, p ~ exp(-z) (1 + (2z - z^2) / 4N) (Mardia & Jupp 2000, eq. 6.3.6)
    mean_vec = np.mean(np.exp(1j * phi))
    R = float(abs(mean_vec))
    z = phi.size * R**2
    p_ray = float(min(1.0, math.exp(-z) * (1 + (2 * z - z**2) / (4 * phi.size))))
    return Fit(
        params={
            "max_rel_dev": float(np.max(np.abs(rel))),
            "rms_rel_dev": float(np.sqrt(np.mean(rel**2))),
            "dipole": R,
        },
        stderr={
            "max_rel_dev": float("nan"),
            "rms_rel_dev": noise / math.sqrt(2 * nb),
            "dipole": 1.0 / math.sqrt(phi.size),
        },
        quality=q,
        n_used=int(phi.size),
        method=f"histogram in {bin_deg:g}-degree bins, chisquare against flat",
        extra={
            "edges": edges,
            "counts": counts,
            "rel_dev": rel,
            "expected_rel_noise": noise,
            "undefined": undefined,
            "rayleigh_z": z,
            "rayleigh_p": p_ray,
            "mean_direction_deg": float(np.degrees(np.angle(mean_vec)) % 360),
        },
    )
