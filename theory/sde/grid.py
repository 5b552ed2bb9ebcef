"""The step grid of the SDE engines: requested lengths s, intervals between them, steps.

Each interval [s_{k-1}, s_k] (s_{-1} = 0) is cut into n_k = ceil(L_k / dt) equal steps, so
every requested s is a grid point and no step exceeds dt; for the exact linear transitions
(b = 0 in the fast engine) one step per interval.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["MAX_STEPS_PER_PATH", "check_lengths", "grid_points", "interval_steps"]

# Most steps one path may take: beyond this a step count from a tiny dt would take hours
# per path, and near 2^63 it no longer fits the kernels' int64 counters.
MAX_STEPS_PER_PATH = 2**32


def check_lengths(s: Sequence[float] | np.ndarray | float) -> np.ndarray:
    """The requested lengths as a float64 array: non-empty, 1-d, finite, >= 0, sorted."""
    arr = np.atleast_1d(np.asarray(s, dtype=np.float64))
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError("simulate_paths: s must be a non-empty 1-d sequence of lengths")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"simulate_paths: s must be finite, got {arr}")
    if np.any(arr < 0):
        raise ValueError(f"simulate_paths: s must be >= 0, got {arr}")
    if np.any(np.diff(arr) < 0):
        raise ValueError(f"simulate_paths: s must be non-decreasing, got {arr}")
    return arr


def interval_steps(s: np.ndarray, dt: float, exact_linear: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per interval [s_{k-1}, s_k]: number of steps (int64) and their size h_k.

    Refuses (`ValueError` naming dt) a grid of more than `MAX_STEPS_PER_PATH` steps.
    """
    lengths = np.diff(np.concatenate([[0.0], s]))
    if exact_linear:
        n = (lengths > 0).astype(np.int64)
    else:
        nf = np.ceil(lengths / dt * (1.0 - 1e-12))
        total = float(np.sum(nf))
        if not total <= MAX_STEPS_PER_PATH:
            raise ValueError(
                f"simulate_paths: dt={dt!r} needs {total:.3g} steps per path for s up to "
                f"{float(s[-1])!r}, more than the limit {MAX_STEPS_PER_PATH} "
                "(choose a larger dt)"
            )
        n = nf.astype(np.int64)
        n[lengths > 0] = np.maximum(n[lengths > 0], 1)
    h = np.where(n > 0, lengths / np.maximum(n, 1), 0.0)
    return n, h


def grid_points(s: np.ndarray, n_steps: np.ndarray, h: np.ndarray) -> np.ndarray:
    """All step end points from 0 to s[-1] (requested s exactly, not accumulated sums)."""
    pts = [0.0]
    left = 0.0
    for k, sk in enumerate(s):
        for j in range(1, int(n_steps[k]) + 1):
            pts.append(float(sk) if j == n_steps[k] else left + j * h[k])
        left = sk
    return np.array(pts)
