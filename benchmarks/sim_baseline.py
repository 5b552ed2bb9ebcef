"""The baseline b that the simulator's benchmarks divide by (`bench_sim.py`,
`bench_versions.py`): one numpy brute-force pass over all N^2 minimum-image pair
distances of N = 2200 random points in a 10 x 10 x 20 box (counting those under 1), best
of ``repeats``. It needs numpy only, so that a process timing an old revision of `sim`
measures the same baseline as one timing this revision."""

from __future__ import annotations

import math
import time

import numpy as np


def baseline(n: int = 2200, repeats: int = 5) -> tuple[float, float]:
    """Best wall and CPU seconds of ``repeats`` passes."""
    rng = np.random.default_rng(0)
    lx = 10.0
    pts = rng.uniform(0, 1, size=(n, 3)) * [lx, lx, 20.0]
    best = math.inf
    best_cpu = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        c0 = time.process_time()
        d = pts[:, None, :] - pts[None, :, :]
        d[..., :2] -= lx * np.round(d[..., :2] / lx)
        r2 = np.einsum("ijk,ijk->ij", d, d)
        count = int(np.count_nonzero(r2 < 1.0))
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    assert count >= n
    return best, best_cpu
