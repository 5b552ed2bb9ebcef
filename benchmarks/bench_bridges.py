"""Benchmark of the bridge analysis (one 2200-sphere configuration in under 50 ms, one
10^5-sphere configuration in under 2 s, after warm-up).

Builds a restructured simulator packing of ``--n`` mobile spheres (default 2200; deposit
+ ``--cycles`` restructuring cycles, fixed seeds), then times, after a warm-up call (numba compile):

- `sim.find_bridges` (identification, base, unwrapping, main axis, b, end-to-end);
- `sim.infer_supports` (triplets from contacts, as for a packing from another code);
- the baseline, in the same process: a plain `scipy.spatial.cKDTree` built on the same
  points (periodic in x, y) and queried for all pairs within one diameter.

Every time is the median of `--repeats` runs and is also given as a ratio to the
baseline (the machine may be shared). Run: ``python benchmarks/bench_bridges.py``, or for
10^5 spheres ``python benchmarks/bench_bridges.py --n 100000 --cycles 1 --repeats 3``.
"""

from __future__ import annotations

import argparse
import statistics
import time

from scipy.spatial import cKDTree

import sim


def _median_time(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def make_packing(n: int = 2200, cycles: int = 3, seed: int = 1) -> sim.Packing:
    side = 12.0 * (n / 2200.0) ** 0.5
    p = sim.deposit(n, lx=side, ly=side, seed=seed)
    for k in range(cycles):
        p = sim.restructure(p, sim.RestructureParams(), seed=[seed, k])
    return p


def baseline(p: sim.Packing) -> None:
    pts = p.wrapped_points()
    pts[:, 2] -= pts[:, 2].min()
    tree = cKDTree(pts, boxsize=[p.lx, p.ly, pts[:, 2].max() + 3.0])
    tree.query_pairs(1.0 + 1e-6, output_type="ndarray")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2200)
    ap.add_argument("--cycles", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    t0 = time.perf_counter()
    p = make_packing(args.n, args.cycles)
    print(f"packing: {p} built in {time.perf_counter() - t0:.1f} s")
    t0 = time.perf_counter()
    cat = sim.find_bridges(p)
    sim.infer_supports(p, floor_z=0.0)
    print(f"warm-up (compile or cache load): {time.perf_counter() - t0:.2f} s")
    s = cat.summary()
    print(
        f"{s['n_bridges']} bridges, largest {s['largest_bridge']}, fraction in bridges "
        f"{s['fraction_in_bridges']:.3f}, linear fraction {s['linear_fraction']:.3f}"
    )
    t_base = _median_time(lambda: baseline(p), args.repeats)
    rows = [
        ("baseline cKDTree build + pairs within d", t_base),
        (
            "find_bridges (graph end-to-end)",
            _median_time(lambda: sim.find_bridges(p), args.repeats),
        ),
        (
            "find_bridges (max end-to-end)",
            _median_time(lambda: sim.find_bridges(p, end_to_end_rule="max"), args.repeats),
        ),
        (
            "infer_supports (contacts + triplets)",
            _median_time(lambda: sim.infer_supports(p, floor_z=0.0), args.repeats),
        ),
    ]
    print(f"{'step':45s} {'median ms':>10s} {'x baseline':>11s}")
    for name, t in rows:
        print(f"{name:45s} {1e3 * t:10.2f} {t / t_base:11.2f}")
    t_fb = rows[1][1]
    target = 2.0 if args.n >= 100_000 else 0.050
    verdict = "meets" if t_fb < target else "MISSES"
    print(
        f"find_bridges at N = {p.n}: {1e3 * t_fb:.1f} ms, {verdict} the "
        f"{1e3 * target:.0f} ms target"
    )


if __name__ == "__main__":
    main()
