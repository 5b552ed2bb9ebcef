"""Per-configuration means (Z, Phi, fraction of spheres in bridges) with their standard error."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .results import Fit, FitError, Quality


def fit_mean(values: Any, *, name: str = "mean") -> Fit:
    """The mean of per-configuration values and its standard error std / sqrt(M)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size < 1:
        raise FitError(f"fit_mean ({name}): no finite values")
    se = float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else float("nan")
    return Fit(
        params={name: float(v.mean())},
        stderr={name: se},
        quality=Quality("none", float("nan"), 0, float("nan")),
        n_used=int(v.size),
        method="mean over configurations",
    )
