"""The base extension b of linear bridges [fig8]: densities conditional on n and overall,
the density of b / <b>, and the decay rate of its exponential tail."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from .goodness import pooled_chi2
from .results import Fit, FitError
from .sizes import _as_int_sizes


def base_extension_distributions(
    n: Any, b: Any, *, sizes: Iterable[int] = (2, 4, 6), n_bins: int = 40
) -> dict[str, Any]:
    """Distributions of the base extension b (fig8): conditional on n, overall, and of b / <b>.

    Returns normalised densities on common bins: ``edges``, ``overall`` (all bridges
    given), ``conditional`` {n: density}, ``counts`` {n: number}, and for the lower
    panel ``x_edges`` / ``x_density`` of b / <b> (``mean_b`` = <b>).
    """
    n = _as_int_sizes(n)
    b = np.asarray(b, dtype=np.float64)
    good = np.isfinite(b)
    n, b = n[good], b[good]
    if b.size < 2:
        raise FitError(f"base_extension_distributions: {b.size} base extensions")
    edges = np.linspace(0.0, float(b.max()) * 1.0001, n_bins + 1)
    overall, _ = np.histogram(b, bins=edges, density=True)
    cond, counts = {}, {}
    for k in sizes:
        sel = n == k
        counts[int(k)] = int(sel.sum())
        if sel.sum() >= 2:
            cond[int(k)], _ = np.histogram(b[sel], bins=edges, density=True)
    mean_b = float(b.mean())
    x = b / mean_b
    x_edges = np.linspace(0.0, float(x.max()) * 1.0001, n_bins + 1)
    x_counts, _ = np.histogram(x, bins=x_edges)
    x_density = x_counts / (x.size * np.diff(x_edges))
    return {
        "edges": edges,
        "overall": overall,
        "conditional": cond,
        "counts": counts,
        "mean_b": mean_b,
        "x_edges": x_edges,
        "x_counts": x_counts,
        "x_density": x_density,
    }


def fit_exponential_tail(x: Any, *, x_min: float = 1.5) -> Fit:
    """Decay rate k of the tail P(x) ~ exp(-k x) for x >= x_min (fig8, lower panel, x = b/<b>).

    Maximum likelihood for the shifted exponential x - x_min ~ Exp(k): k = 1 / mean(x -
    x_min), standard error k / sqrt(m). Quality: Pearson chi^2 of 10 quantile bins.
    """
    x = np.asarray(x, dtype=np.float64)
    t = x[np.isfinite(x) & (x >= x_min)] - x_min
    if t.size < 10 or t.mean() <= 0:
        raise FitError(f"fit_exponential_tail: {t.size} values beyond x_min = {x_min} (need 10)")
    k = 1.0 / t.mean()
    edges = np.quantile(t, np.linspace(0, 1, 11))
    edges[0], edges[-1] = 0.0, np.inf
    edges = np.unique(edges)
    counts, _ = np.histogram(t, bins=edges)
    cdf = 1.0 - np.exp(-k * edges)
    q = pooled_chi2(counts, t.size * np.diff(cdf), n_params=1)
    return Fit(
        params={"k": k},
        stderr={"k": k / math.sqrt(t.size)},
        quality=q,
        n_used=int(t.size),
        method=f"exponential-tail MLE for b/<b> >= {x_min}",
    )
