"""Benchmark: the paper's data set -- two volume fractions x 100 decorrelated
configurations of N = 2200 spheres -- projected and (optionally) measured.

    python benchmarks/bench_chain.py                       # timing + projection (~1 min)
    python benchmarks/bench_chain.py --from-runs DIR       # projection from finished runs
    python benchmarks/bench_chain.py --full DIR --calibration cal.json   # run it (~10+ min)

1. Seconds per cycle at N = 2200: bare `sim.restructure` cycles (the baseline) and the
   same cycles driven by `sim.run_chain` (observables, HDF5 store, flushes), same
   seeds, same process; the chain's overhead is reported as the ratio of the two.
2. The cost of one chain in cycles, ``warm-up + tau measurement + configs x spacing``,
   with warm-up, tau and spacing measured (from `--from-runs` run files, or from a
   short chain here), turned into wall time for the two chains run in parallel on
   this machine's cores.
3. With `--full`, the data set itself (`sim.run_ensemble`, 2 local processes) and its
   measured wall time.

Absolute times depend on the machine's load; the ratio in (1) does not.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def seconds_per_cycle(n: int, amplitude: float, cycles: int, seed: int = 1) -> dict:
    import sim
    from sim.chains.store import cycle_seed, deposit_seed

    lx, ly = sim.default_cell(n)
    p0 = sim.deposit(n, lx=lx, ly=ly, seed=deposit_seed(seed))
    params = sim.RestructureParams(amplitude=amplitude)
    sim.restructure(p0, params, seed=0)  # compile / load the numba cache
    p = p0
    t0 = time.perf_counter()
    for k in range(1, cycles + 1):
        p = sim.restructure(p, params, seed=cycle_seed(seed, k))
    bare = (time.perf_counter() - t0) / cycles
    t0 = time.perf_counter()
    sim.deposit(n, lx=lx, ly=ly, seed=deposit_seed(seed))
    t_dep = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.h5"
        t0 = time.perf_counter()
        spec = sim.ChainSpec(
            n=n,
            seed=seed,
            sampling=sim.SamplingPolicy(configs=cycles, every=1),
            params=params,
            steady=sim.SteadyStateRule(warmup=0),
        )
        sim.run_chain(spec, out, progress=False)
        chained = (time.perf_counter() - t0 - t_dep) / cycles  # the deposit taken out
        run = sim.load_run(out)
        same = run[-1].equals(p)
    return {
        "bare_s": bare,
        "chain_s": chained,
        "overhead_ratio": chained / bare,
        "chain_equals_bare": bool(same),
    }


def chain_cycles(
    warmup: int,
    tau: float,
    configs: int,
    *,
    min_tau_cycles: int = 100,
    tau_factor: float = 50.0,
    spacing_factor: float = 2.0,
) -> int:
    """Cycles one chain needs (the rules of `sim.run_chain`)."""
    spacing = max(1, math.ceil(spacing_factor * tau))
    return int(warmup + max(min_tau_cycles, math.ceil(tau_factor * tau)) + configs * spacing)


def from_runs(directory: str) -> list[dict]:
    import sim

    out = []
    for f in sorted(Path(directory).glob("*.h5")):
        try:
            s = sim.summarize_run(f)
        except Exception as exc:  # report, do not hide
            print(f"{f}: {exc}", file=sys.stderr)
            continue
        out.append(s)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--n", type=int, default=2200)
    ap.add_argument("--configs", type=int, default=100)
    ap.add_argument("--amplitude", type=float, default=0.12, help="amplitude for the timing")
    ap.add_argument("--cycles", type=int, default=6, help="timed cycles")
    ap.add_argument(
        "--tau-cycles",
        type=int,
        default=0,
        help="measure warm-up and tau on a fresh chain of this many cycles",
    )
    ap.add_argument("--from-runs", help="directory of finished run files (tau, warm-up, s/cycle)")
    ap.add_argument("--full", help="run the data set into this directory and time it")
    ap.add_argument("--calibration", help="calibration table for --full")
    ap.add_argument("--phi", default="0.56,0.58")
    args = ap.parse_args(argv)

    cores = os.cpu_count() or 1
    report: dict = {"n": args.n, "configs": args.configs, "cores": cores}
    t = seconds_per_cycle(args.n, args.amplitude, args.cycles)
    report["timing"] = t
    print(
        f"N = {args.n}: bare restructure {t['bare_s']:.3f} s/cycle, chain {t['chain_s']:.3f} "
        f"s/cycle (overhead ratio {t['overhead_ratio']:.3f}; identical result: "
        f"{t['chain_equals_bare']})"
    )

    chains: list[dict] = []
    if args.from_runs:
        chains = from_runs(args.from_runs)
    elif args.tau_cycles:
        import sim
        from sim.chains.timeseries import autocorrelation_time, detect_steady_state

        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "tau.h5"
            spec = sim.ChainSpec(
                n=args.n,
                seed=2,
                sampling=sim.SamplingPolicy(configs=1, every=args.tau_cycles),
                params=sim.RestructureParams(amplitude=args.amplitude),
                steady=sim.SteadyStateRule(warmup=0),
            )
            sim.run_chain(spec, out, progress=True)
            ser = sim.load_run(out).series
        w = detect_steady_state({"phi": ser["phi"], "Z": ser["Z"]}, window=20)
        if w is None:
            print("no steady state detected in the tau chain", file=sys.stderr)
            return 1
        chains = [
            {
                "warmup_cycles": w - 1,
                "tau_phi": autocorrelation_time(ser["phi"][w:]),
                "seconds_per_cycle": float(np.median(ser["wall_s"][1:])),
            }
        ]
    if chains:
        rows = []
        for c in chains:
            tau = c.get("tau_phi_final") or c.get("tau_phi")
            cyc = chain_cycles(int(c["warmup_cycles"]), float(tau), args.configs)
            rows.append(
                {
                    "file": c.get("file"),
                    "warmup": c["warmup_cycles"],
                    "tau_phi": tau,
                    "cycles": cyc,
                    "spc": c["seconds_per_cycle"],
                    "phi": c.get("phi_mean"),
                    "phi_se": c.get("phi_se"),
                }
            )
        per_chain = [r["cycles"] * r["spc"] for r in rows]
        if len(rows) == 1:
            per_chain = per_chain * 2  # both volume fractions alike
        wall = max(per_chain) if cores >= 2 else sum(per_chain)
        report["projection"] = {"chains": rows, "wall_s": wall, "under_1_hour": wall < 3600}
        for r in rows:
            print(
                f"  chain {r['file']}: warm-up {r['warmup']}, tau_Phi {r['tau_phi']:.2f}, "
                f"{r['cycles']} cycles x {r['spc']:.3f} s"
            )
        print(f"projected data set wall time on {cores} cores: {wall / 60:.1f} min")

    if args.full:
        import sim

        if not args.calibration:
            ap.error("--full needs --calibration (bridgestat calibrate)")
        phis = [float(x) for x in args.phi.split(",")]
        t0 = time.perf_counter()
        res = sim.run_ensemble(
            {
                "n": args.n,
                "phi": phis,
                "seed": 1,
                "configs": args.configs,
                "calibration": args.calibration,
            },
            out_dir=args.full,
            workers=min(2, cores),
            resume=True,
        )
        wall = time.perf_counter() - t0
        report["measured"] = {"wall_s": wall, "chains": res}
        print(f"measured data set wall time: {wall / 60:.1f} min")
    print(json.dumps(report, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
