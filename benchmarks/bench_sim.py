"""Benchmark of one restructuring cycle: seconds per stage, ratio to a numpy baseline.

Seconds per cycle at N = 500, 2200, 10000 mobile spheres (cell side scaled so the
deposit height stays ~20 d, as a chain at fixed geometry would), the split between
dilation, MC compression and drop and roll, and the fitted exponent of cost against N.
The machine may be shared, so every time is also given as a ratio to a baseline run in
the same process: one numpy brute-force pass of all N^2 minimum-image pair distances
of N = 2200 points (counting contacts), best of 5.

Run: ``python benchmarks/bench_sim.py [--quick] [--cycles K]``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import sim


def baseline(n: int = 2200, repeats: int = 5) -> float:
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


def bench(n: int, cycles: int, params: sim.RestructureParams, seed: int = 0) -> dict:
    side = 10.0 * math.sqrt(n / 2200.0)
    t0 = time.perf_counter()
    p = sim.deposit(n, lx=side, ly=side, seed=seed)
    t_dep = time.perf_counter() - t0
    p = sim.restructure(p, params, seed=[seed, 0])  # warm-up (and numba compile)
    tot = cpu = dil = mc = drop = 0.0
    unstable = []
    rounds = []
    for c in range(cycles):
        t0 = time.perf_counter()
        c0 = time.process_time()
        p, info = sim.restructure(p, params, seed=[seed, c + 1], return_info=True)
        tot += time.perf_counter() - t0
        cpu += time.process_time() - c0
        dil += info.t_dilation
        mc += info.t_compression
        drop += info.t_drop
        unstable.append(info.n_unstable)
        rounds.append(info.rounds)
    k = float(cycles)
    return dict(
        n=n,
        side=side,
        t_deposit=t_dep,
        t_cycle=tot / k,
        cpu_cycle=cpu / k,
        t_dil=dil / k,
        t_mc=mc / k,
        t_drop=drop / k,
        unstable=unstable,
        rounds=rounds,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 500, 2200 only, 2 cycles")
    ap.add_argument("--cycles", type=int, default=3)
    args = ap.parse_args()
    sizes = [500, 2200] if args.quick else [500, 2200, 10000]
    cycles = 2 if args.quick else args.cycles
    params = sim.RestructureParams()
    tb, tb_cpu = baseline()
    print(
        f"baseline (numpy brute-force pair distances, N = 2200): {tb * 1e3:.1f} ms wall, "
        f"{tb_cpu * 1e3:.1f} ms CPU"
    )
    print(f"params: {params.to_json()}")
    rows = []
    for n in sizes:
        r = bench(n, cycles, params)
        rows.append(r)
        print(
            f"N = {n:6d} (cell {r['side']:.1f}^2): {r['t_cycle']:.3f} s/cycle "
            f"= {r['t_cycle'] / tb:.2f} x baseline (CPU {r['cpu_cycle']:.3f} s = "
            f"{r['cpu_cycle'] / tb_cpu:.2f} x baseline CPU); dilation {r['t_dil']:.3f} s, "
            f"MC {r['t_mc']:.3f} s, drop and roll {r['t_drop']:.3f} s; "
            f"deposit {r['t_deposit']:.3f} s; rounds {r['rounds']}; unstable {r['unstable']}"
        )
    ns = np.array([r["n"] for r in rows], dtype=float)
    for key, name in (("t_cycle", "wall"), ("cpu_cycle", "CPU")):
        ts = np.array([r[key] for r in rows])
        slope = np.polyfit(np.log(ns), np.log(ts), 1)[0]
        print(f"fitted exponent of cost vs N ({name} time): {slope:.2f} (target 1)")


if __name__ == "__main__":
    main()
