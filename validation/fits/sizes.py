"""Bridge sizes: integer validation, the histogram f_n, the log-frequency points of the
paper's least-squares fits, per-size profiles of a measured length (R_n^2), and the size
from which complex bridges dominate."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .results import Fit, FitError, Quality


def _as_int_sizes(n: Any, name: str = "n") -> np.ndarray:
    arr = np.asarray(n)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array of bridge sizes")
    if arr.size and not np.all(np.isfinite(arr.astype(np.float64))):
        raise ValueError(f"{name} contains NaN or inf")
    out = arr.astype(np.int64)
    if arr.size and np.any(out != arr):
        raise ValueError(f"{name} must hold integer sizes")
    return out


def size_histogram(n: np.ndarray, n_min: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Counts of each size from ``n_min`` to max(n): (sizes, counts)."""
    n = _as_int_sizes(n)
    if n.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    top = max(int(n.max()), n_min)
    sizes = np.arange(n_min, top + 1)
    counts = np.bincount(n[n >= n_min] - n_min, minlength=sizes.size)
    return sizes, counts


def _log_frequencies(
    n: Any, name: str, n_min: int, n_max: int | None, min_count: int, weighted: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sizes in ``[n_min, n_max]`` with ``count >= min_count``, log f_n = log(count_n / total)
    and its Poisson error 1/sqrt(count_n) (ones when not ``weighted``): the points of the
    paper's least-squares fits (figflin, figfall)."""
    n = _as_int_sizes(n)
    if n.size == 0:
        raise FitError(f"{name}: no bridges")
    sizes, counts = size_histogram(n, 1)
    sel = (sizes >= n_min) & (counts >= max(min_count, 1))
    if n_max is not None:
        sel &= sizes <= n_max
    if sel.sum() < 3:
        raise FitError(f"{name}: {int(sel.sum())} populated sizes in range (need 3)")
    y = np.log(counts[sel] / n.size)
    sy = 1.0 / np.sqrt(counts[sel]) if weighted else np.ones_like(y)
    return sizes[sel], y, sy


def size_profile(
    n: Any,
    values: Any,
    *,
    power: int = 2,
    n_min: int = 1,
    n_max: int | None = None,
    min_count: int = 2,
) -> dict[str, np.ndarray]:
    """Per size n: count, mean of values^power and its standard error (sample std / sqrt(count))."""
    n = _as_int_sizes(n)
    v = np.asarray(values, dtype=np.float64)
    if v.shape != n.shape:
        raise ValueError("size_profile: n and values must have the same length")
    good = np.isfinite(v)
    n, v = n[good], v[good]
    out_n, out_c, out_m, out_s = [], [], [], []
    if n.size:
        top = int(n.max()) if n_max is None else n_max
        for k in range(n_min, top + 1):
            w = v[n == k] ** power
            if w.size >= min_count:
                out_n.append(k)
                out_c.append(w.size)
                out_m.append(w.mean())
                out_s.append(w.std(ddof=1) / math.sqrt(w.size))
    return {
        "n": np.array(out_n, dtype=np.int64),
        "count": np.array(out_c, dtype=np.int64),
        "mean": np.array(out_m),
        "se": np.array(out_s),
    }


def complex_dominance_size(n: Any, linear: Any, *, min_count: int = 1) -> Fit:
    """The smallest n from which complex bridges outnumber linear ones (paper: n ~ 8).

    Sizes with fewer than ``min_count`` bridges are skipped. The crossover is the
    first n where complex >= linear and that stays so for the next populated size.
    """
    n = _as_int_sizes(n)
    lin = np.asarray(linear, dtype=bool)
    if lin.shape != n.shape:
        raise ValueError("complex_dominance_size: n and linear must have the same length")
    ks = [k for k in np.unique(n) if (n == k).sum() >= min_count]
    frac = {int(k): float(np.mean(~lin[n == k])) for k in ks}
    keys = sorted(frac)
    cross = float("nan")
    for i, k in enumerate(keys):
        nxt = keys[i + 1] if i + 1 < len(keys) else None
        if frac[k] >= 0.5 and (nxt is None or frac[nxt] >= 0.5):
            cross = float(k)
            break
    if not math.isfinite(cross):
        raise FitError("complex_dominance_size: complex bridges never dominate in the data")
    return Fit(
        params={"n_cross": cross},
        stderr={"n_cross": float("nan")},
        quality=Quality("none", float("nan"), 0, float("nan")),
        n_used=int(n.size),
        method="first n with complex fraction >= 1/2 (and at the next size)",
        extra={"complex_fraction": frac},
    )
