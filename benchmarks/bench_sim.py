"""Benchmark of one restructuring cycle: seconds per stage, ratio to a numpy baseline,
peak memory and Monte Carlo throughput.

For N = 500, 2200, 10^4 and 10^5 mobile spheres (cell side scaled so the deposit height
stays ~20 d, as a chain at fixed geometry would): seconds per cycle (wall and CPU), the
split between dilation, MC compression and drop and roll, the peak resident memory of
the process, and the MC throughput (hard-sphere trial moves per CPU second, measured
on the restructured packing, whose bulk volume fraction is printed, and on the deposit,
Phi ~ 0.58, with the inline xoshiro256** stream and with numba's Mersenne Twister of
earlier versions, `sim.engine.compression.GENERATORS`), plus the fitted
exponent of cost against N. Every size runs in a fresh process (so that its peak memory
is its own) which also measures the baseline: one numpy brute-force pass of all N^2
minimum-image pair distances of N = 2200 points (counting contacts), best of 5. The
machine may be shared: compare ratios, not seconds. Everything runs on one thread, except
with ``--threads K``: the MC of packings with more than ``mc_block`` mobile spheres then
runs its tiles on K threads (`sim.engine.domains`), that of smaller ones has a second
thread drawing its trials ahead (K >= 2, `sim.engine.compression`); the same results,
and MC rates per wall second.

Run: ``python benchmarks/bench_sim.py [--quick] [--sizes 500,2200] [--cycles K]
[--mc-block K] [--mc-tile-sweeps K] [--mc-tile-size K] [--parallel] [--interleave K]``
(``--parallel``: two N = 2200 chains at once, one per core, against one alone: the
aggregate throughput of chains in parallel; ``--interleave K``: K more cycles per
size, each right after a baseline pass, and the median and range of their K ratios,
which a host whose load drifts between the cycles and the baseline measured after them
does not bias).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import math
import resource
import subprocess
import sys
import time

import numpy as np
from sim_baseline import baseline

import sim

restructure_module = importlib.import_module("sim.engine.restructure")


def mc_throughput(
    p: sim.Packing,
    params: sim.RestructureParams,
    sweeps: int,
    generator: str | None = None,
    block: int | None | str = "params",
    threads: int = 1,
) -> float:
    """Trial moves per CPU second (per wall second with ``threads > 1``) of the MC kernel
    on the packing ``p`` as it is (with the random stream ``generator``, default the one
    `sim.restructure` uses, and trial spheres on tiles of about ``block``:
    ``params.mc_block`` by default, None for a uniform choice among all mobile
    spheres; the tiles on ``threads`` threads)."""
    if block == "params":
        block = params.mc_block
    comp = importlib.import_module("sim.engine.compression")
    from sim.engine.cells import make_grid

    pos = p.wrapped_points()
    mobile = np.flatnonzero(~np.asarray(p.is_base)).astype(np.int64)
    skin = min(comp.MC_SKIN, min(p.lx, p.ly) / 3.0 - 1.0 - 1e-6)
    gi, gf = make_grid(p.lx, p.ly, pos[:, 2].min() - 0.5, pos[:, 2].max() + 1.0, 1.0 + skin + 1e-9)
    nm = mobile.size  # the order `sim.restructure` runs the MC in
    perm = restructure_module.mc_order(
        pos, gi, gf, nm, nm if block is None else block, params.mc_tile_size
    )
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.size)
    pos = pos[perm]
    mobile = inv[mobile]

    def run(q: np.ndarray, k: int) -> tuple[int, int, int, int]:
        return comp.mc_compress(
            q,
            mobile,
            gi,
            gf,
            params.mc_delta,
            params.mc_temperature,
            k,
            0,
            0.0,
            1,
            skin,
            generator=generator,
            block=block,
            threads=threads,
            tile_sweeps=params.mc_tile_sweeps,
            tile_size=params.mc_tile_size,
        )

    run(pos.copy(), 1)  # compile / cache load
    best = math.inf
    for _ in range(2):
        q = pos.copy()
        c0 = time.process_time()
        t0 = time.perf_counter()
        _acc, tried, _done, _, _ = run(q, sweeps)
        best = min(best, (time.process_time() - c0) if threads == 1 else (time.perf_counter() - t0))
    return tried / best


def bench(
    n: int,
    cycles: int,
    params: sim.RestructureParams,
    seed: int = 0,
    threads: int = 1,
    interleave: int = 0,
) -> dict:
    side = 10.0 * math.sqrt(n / 2200.0)
    t0 = time.perf_counter()
    p = sim.deposit(n, lx=side, ly=side, seed=seed)
    t_dep = time.perf_counter() - t0
    # at least 30 sweeps (3e6 trials at 10^5), so that building the lists does not weigh
    mc_sw = max(30, min(300, 660000 // max(n, 1)))
    # MC throughput on the deposit (bulk Phi ~ 0.58), with the inline xoshiro256** stream
    # and with numba's Mersenne Twister of earlier versions
    phi_dep = float(sim.volume_fraction(p))
    rate_dep = mc_throughput(p, params, mc_sw, generator="xoshiro256**")
    rate_dep_mt = mc_throughput(p, params, mc_sw, generator="mt19937", block=None)
    # and with the uniform choice among all mobile spheres (one block, as N <= mc_block)
    n_mob = int(np.count_nonzero(~np.asarray(p.is_base)))
    rate_dep_uni = (
        mc_throughput(p, params, mc_sw, block=None) if n_mob > params.mc_block else rate_dep
    )
    p = sim.restructure(p, params, seed=[seed, 0], threads=threads)  # warm-up (and compile)
    tot = cpu = dil = mc = drop = 0.0
    boundary = mc_tried = 0
    unstable = []
    rounds = []
    for c in range(cycles):
        t0 = time.perf_counter()
        c0 = time.process_time()
        p, info = sim.restructure(
            p, params, seed=[seed, c + 1], return_info=True, threads=threads
        )
        tot += time.perf_counter() - t0
        cpu += time.process_time() - c0
        dil += info.t_dilation
        mc += info.t_compression
        drop += info.t_drop
        unstable.append(info.n_unstable)
        rounds.append(info.rounds)
        boundary += info.mc_boundary_rejections
        mc_tried += info.mc_sweeps_done * n_mob
    k = float(cycles)
    mc_rate = mc_throughput(p, params, mc_sw, threads=threads)
    # peak memory of the simulation, before the baseline's N^2 arrays
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    tb, tb_cpu = baseline()
    # cycles alternated with the baseline: a ratio per pair, which a change of the host's
    # load between the cycles above and the baseline after them does not bias
    pairs = []
    for c in range(interleave):
        tb_c, tb_c_cpu = baseline(repeats=3)
        t0 = time.perf_counter()
        c0 = time.process_time()
        p = sim.restructure(p, params, seed=[seed, cycles + 1 + c], threads=threads)
        wall = time.perf_counter() - t0
        pairs.append((wall / tb_c, (time.process_time() - c0) / tb_c_cpu))
    return dict(
        n=n,
        side=side,
        baseline=tb,
        baseline_cpu=tb_cpu,
        t_deposit=t_dep,
        t_cycle=tot / k,
        cpu_cycle=cpu / k,
        t_dil=dil / k,
        t_mc=mc / k,
        t_drop=drop / k,
        unstable=unstable,
        rounds=rounds,
        phi=float(sim.volume_fraction(p)),
        mc_rate=mc_rate,
        phi_deposit=phi_dep,
        mc_rate_deposit=rate_dep,
        mc_rate_deposit_mt=rate_dep_mt,
        mc_rate_deposit_uniform=rate_dep_uni,
        peak_bytes=peak,
        boundary_fraction=boundary / max(mc_tried, 1),
        interleaved=pairs,
    )


def compile_kernels(params: sim.RestructureParams, threads: int = 1) -> dict:
    """Run once, on small packings, every kernel that a size's process runs (the deposit,
    a cycle, the MC with each stream, with the uniform choice and on tiles), so that
    numba's on-disk cache holds them all: each size's process then loads them instead
    of compiling, and its deposit time and peak memory are the simulator's own.
    Compiling them in the first size's process added ~16 s to its deposit and ~330 MB
    to its peak memory (561 MB instead of ~230 MB at N = 500, cold cache)."""
    t0 = time.perf_counter()
    p = sim.deposit(300, lx=6.0, ly=6.0, seed=0)
    mc_throughput(p, params, 1, generator="xoshiro256**")
    mc_throughput(p, params, 1, generator="mt19937", block=None)
    sim.restructure(p, params, seed=[0, 0], return_info=True, threads=threads)
    # 2 x 2 tiles: a box of at least 8 MC cells a side, tiles of ~500 spheres
    tiled = dataclasses.replace(params, mc_block=500, mc_sweeps=2)
    q = sim.deposit(2500, lx=12.0, ly=12.0, seed=0)
    sim.restructure(q, tiled, seed=[0, 0], return_info=True, threads=threads)
    mc_throughput(q, tiled, 1, threads=threads)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return {"seconds": time.perf_counter() - t0, "peak_bytes": peak}


def cycles_only(n: int, cycles: int, params: sim.RestructureParams, seed: int) -> dict:
    """Wall seconds of ``cycles`` cycles of one chain at N (after a warm-up cycle)."""
    side = 10.0 * math.sqrt(n / 2200.0)
    p = sim.restructure(sim.deposit(n, lx=side, ly=side, seed=seed), params, seed=[seed, 0])
    t0 = time.perf_counter()
    for c in range(cycles):
        p = sim.restructure(p, params, seed=[seed, c + 1])
    return {"wall": time.perf_counter() - t0, "cycles": cycles}


def parallel_chains(n: int, cycles: int, extra: list[str]) -> tuple[float, float]:
    """Cycles per second of one chain alone (the faster of a run before and one after
    the pair), and of two chains run at once in two processes (both cores): the
    throughput of chains in parallel, the way
    `bridgestat simulate --workers 2`, `run_ensemble` and `bridgestat study --workers 2`
    use the machine."""

    def launch(seed: int) -> subprocess.Popen:
        cmd = [sys.executable, __file__, "--chain", str(n), "--cycles", str(cycles)]
        cmd += ["--seed", str(seed)] + extra
        return subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)

    def result(pr: subprocess.Popen) -> dict:
        out, _ = pr.communicate()
        return json.loads(out.strip().splitlines()[-1])

    before = result(launch(1))
    pair = [launch(1), launch(2)]  # each times its own cycles (not start-up, deposit)
    both = [result(pr) for pr in pair]
    after = result(launch(1))
    # one chain alone, before and after the pair: the faster of the two, the one the
    # host's other tenants slowed the least (a single slowed run made two chains look
    # up to 2.4 x as fast as one)
    rate_one = max(r["cycles"] / r["wall"] for r in (before, after))
    rate_two = sum(r["cycles"] / r["wall"] for r in both)
    return rate_one, rate_two


def _in_own_process(flags: list[str]) -> dict:
    """Run this script with ``flags`` in a fresh process (its own peak memory, its own
    numba state) and return the JSON object its last line prints."""
    out = subprocess.run(
        [sys.executable, __file__, *flags], check=True, capture_output=True, text=True
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


#: The RestructureParams fields the benchmark sets from flags of the same name
#: (``mc_block`` -> ``--mc-block``), with what they do.
_KNOBS = {
    "mc_block": "a huge value gives the uniform choice of trial spheres at every N",
    "mc_tile_sweeps": "sweeps per draw of the MC's tiling; only for N_mobile > mc_block",
    "mc_tile_size": "the MC's tiles hold at most about min(mc_block, this) spheres; only "
    "for N_mobile > mc_block",
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 500, 2200 only, 2 cycles")
    ap.add_argument("--sizes", type=str, default=None, help="comma list of N")
    ap.add_argument("--cycles", type=int, default=2)
    ap.add_argument(
        "--mc-generator",
        default=None,
        help="the MC compression's random stream in the cycles (sim.engine.compression."
        "GENERATORS; default the one sim.restructure uses), to compare streams",
    )
    defaults = sim.RestructureParams()
    for field, what in _KNOBS.items():
        ap.add_argument(
            "--" + field.replace("_", "-"),
            type=int,
            default=None,
            help=f"RestructureParams.{field} of the cycles ({what}; default "
            f"{getattr(defaults, field)})",
        )
    ap.add_argument(
        "--parallel",
        action="store_true",
        help="also measure two N = 2200 chains run at once (both cores) against one alone",
    )
    ap.add_argument(
        "--threads",
        type=int,
        default=1,
        help="threads of the MC: its tiles (N_mobile > mc_block), else a second thread "
        "drawing its trials ahead (default 1)",
    )
    ap.add_argument(
        "--interleave",
        type=int,
        default=0,
        help="after the cycles, K more cycles each right after a baseline (best of 3): "
        "the median and range of the K ratios cycle / b, robust to a host whose load "
        "changes between the cycles and the baseline (default 0: none)",
    )
    ap.add_argument("--one", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--compile", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--chain", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--seed", type=int, default=1, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.interleave < 0:
        ap.error(f"--interleave must be >= 0, got {args.interleave}")
    # the _KNOBS given, passed on as the same flags to each size's process
    knobs = {k: getattr(args, k) for k in _KNOBS if getattr(args, k) is not None}
    try:
        params = sim.RestructureParams(**knobs)
    except ValueError as e:
        ap.error(str(e))
    passed = [a for k, v in knobs.items() for a in ("--" + k.replace("_", "-"), str(v))]
    comp = importlib.import_module("sim.engine.compression")
    if args.mc_generator is not None:
        if args.mc_generator not in comp.GENERATORS:
            ap.error(f"--mc-generator must be one of {comp.GENERATORS}")
        comp.MC_GENERATOR = args.mc_generator
    if args.one is not None:
        out = bench(args.one, args.cycles, params, threads=args.threads, interleave=args.interleave)
        print(json.dumps(out))
        return
    if args.compile:
        print(json.dumps(compile_kernels(params, threads=args.threads)))
        return
    if args.chain is not None:
        print(json.dumps(cycles_only(args.chain, args.cycles, params, args.seed)))
        return
    if args.sizes:
        sizes = [int(s) for s in args.sizes.split(",")]
    else:
        sizes = [500, 2200] if args.quick else [500, 2200, 10000, 100000]
    cycles = 2 if args.quick else args.cycles
    print(f"params: {params.to_json()}; MC stream {comp.MC_GENERATOR}")
    print(
        "baseline b = numpy brute-force pair distances of 2200 points (best of 5, measured "
        "in each size's own process); times per cycle, mean of "
        f"{cycles} cycles after a warm-up cycle; MC tiles on {args.threads} thread(s)"
    )
    # the settings every child process gets: stream, parameters, threads
    common = ([] if args.mc_generator is None else ["--mc-generator", args.mc_generator])
    common += passed + ["--threads", str(args.threads)]
    w = _in_own_process(["--compile"] + common)
    print(
        f"kernels compiled or loaded from numba's cache first, in their own process: "
        f"{w['seconds']:.1f} s, peak {w['peak_bytes'] / 1e6:.0f} MB (not in the table)"
    )
    head = (
        f"{'N':>7} {'cell':>6} {'s/cycle':>8} {'x b':>6} {'CPU x b':>8} {'dilation':>9} "
        f"{'MC':>7} {'drop':>7} {'peak MB':>8} {'MC trials/s':>12} {'Phi':>6}"
    )
    print(head)
    rows = []
    for n in sizes:
        r = _in_own_process(
            ["--one", str(n), "--cycles", str(cycles), "--interleave", str(args.interleave)]
            + common
        )
        rows.append(r)
        print(
            f"{n:7d} {r['side']:6.1f} {r['t_cycle']:8.3f} {r['t_cycle'] / r['baseline']:6.2f} "
            f"{r['cpu_cycle'] / r['baseline_cpu']:8.2f} {r['t_dil']:9.3f} {r['t_mc']:7.3f} "
            f"{r['t_drop']:7.3f} {r['peak_bytes'] / 1e6:8.0f} {r['mc_rate']:12.3g} "
            f"{r['phi']:6.3f}",
            flush=True,
        )
    for r in rows:
        print(
            f"N = {r['n']}: baseline {r['baseline'] * 1e3:.0f} ms wall / "
            f"{r['baseline_cpu'] * 1e3:.0f} ms CPU; deposit {r['t_deposit']:.2f} s; "
            f"rounds {r['rounds']}; unstable {r['unstable']}; MC on the deposit (Phi "
            f"{r['phi_deposit']:.3f}): {r['mc_rate_deposit']:.3g} trial moves / CPU s "
            f"(xoshiro256**), {r['mc_rate_deposit_mt']:.3g} (Mersenne Twister), "
            f"{r['mc_rate_deposit_uniform']:.3g} (uniform choice of the trial sphere, "
            f"no tiles; the same figure when N <= mc_block = {params.mc_block}); MC "
            f"trials lost at tile boundaries {100 * r['boundary_fraction']:.2f} %"
        )
        if r["interleaved"]:
            q = np.array(r["interleaved"])
            w, c = q[:, 0], q[:, 1]
            print(
                f"N = {r['n']}: {len(q)} cycles each right after a baseline (best of 3): "
                f"cycle / b median {np.median(w):.2f} (range {w.min():.2f}-{w.max():.2f}), "
                f"CPU {np.median(c):.2f} ({c.min():.2f}-{c.max():.2f})"
            )
    if args.parallel:
        tb_before, _ = baseline()
        one, two = parallel_chains(2200, max(10, 5 * cycles), passed)
        tb_after, _ = baseline()
        tb_par = min(tb_before, tb_after)
        print(
            f"chains in parallel (N = 2200): one chain {one:.2f} cycles/s, two at once "
            f"{two:.2f} cycles/s together = {two / one:.2f} x one (2 cores: at most 2); "
            f"seconds per cycle {1 / one:.3f} alone = {1 / (one * tb_par):.2f} b, "
            f"{1 / two:.3f} with two at once = {1 / (two * tb_par):.2f} b (b = {tb_par:.3f} s, "
            "the best of this process's baselines before and after the chains)"
        )
    if len(rows) >= 2:
        ns = np.array([r["n"] for r in rows], dtype=float)
        for key, name in (("t_cycle", "wall"), ("cpu_cycle", "CPU")):
            ts = np.array([r[key] for r in rows])
            slope = np.polyfit(np.log(ns), np.log(ts), 1)[0]
            print(f"fitted exponent of cost vs N ({name} time): {slope:.2f} (target 1)")


if __name__ == "__main__":
    main()
