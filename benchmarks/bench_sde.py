"""Benchmark of the SDE engines of theory.sde against a plain numpy Euler-Maruyama baseline.

Problem (the same for every engine): `cou1`/`cou2` with dI = theta ds, s in [0, 20]
(Theta recorded at s = 5, 10, 15, 20), dt = 0.01 (2000 steps), 10^5 paths, float64;
parameters a = 0.55, sigma_eq^2 = 0.093 (the paper's fit), b = 1, c = 1, Delta_2 = 0.3,
sigma_0^2 = sigma_eq^2.

1. Throughput: path-steps per second (wall, best of 3 after a warm-up run that also
   compiles) of
   - `numpy-EM`: vectorised Euler-Maruyama over all paths, numpy default generator, one
     thread, left-point rule for I (the baseline, run in this process);
   - `fast` (theory.sde, numba, 2 threads; 1 thread also shown);
   - `diffrax` ShARK with the batched (3, n) state, and with vmap over paths;
   reported as ratios to the baseline.  The machine is shared: compare ratios, not times.
2. Accuracy per cost: for the linear model (b = 0, same a, sigma_eq^2, sigma_0^2 = 0 so
   the transient term of `Thvar` matters) the exact bias of <Theta^2>(20) against `Thvar`
   for each scheme at a ladder of dt (covariance recursions, no Monte Carlo: Euler's
   one-step map is explicit, diffrax's is read off its solver; the fast engine is exact),
   the largest dt with relative bias < 1e-3, and the wall time of 10^5 paths at that dt.
   For b != 0 the fast engine's own bias is estimated with paired noise across dt.

Usage: python benchmarks/bench_sde.py [--quick]   (--quick: 2x10^4 paths, best of 2)
"""

from __future__ import annotations

import argparse
import math
import os
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np  # noqa: E402

from theory import ModelParams, mean_angle_variance, simulate_paths  # noqa: E402
from theory.sde.diffrax_engine import scheme_theta2 as _diffrax_scheme_theta2
from theory.sde.fast import paired_levels as _fast_paired_levels  # noqa: E402

S = np.array([5.0, 10.0, 15.0, 20.0])
DT = 0.01
A, SIG_EQ2 = 0.55, 0.093
D1 = math.sqrt(SIG_EQ2 * A)
PARAMS = ModelParams(a=A, b=1.0, c=1.0, delta1=D1, delta2=0.3, sigma0_2=SIG_EQ2)
LINEAR = ModelParams(a=A, b=0.0, c=1.0, delta1=D1, delta2=0.3, sigma0_2=0.0)


def numpy_euler(p: ModelParams, s: np.ndarray, n: int, dt: float, seed: int) -> np.ndarray:
    """Baseline: vectorised Euler-Maruyama (left-point rule for dI = theta ds)."""
    rng = np.random.default_rng(seed)
    n_steps = int(round(s[-1] / dt))
    save = {int(round(sk / dt)): k for k, sk in enumerate(s)}
    theta = math.sqrt(p.sigma0_2) * rng.standard_normal(n)
    phi = math.sqrt(p.phi0_var) * rng.standard_normal(n)
    integral = np.zeros(n)
    out = np.empty((n, len(s)))
    g1, g2 = math.sqrt(2 * dt) * p.delta1, math.sqrt(2 * dt) * p.delta2
    for j in range(1, n_steps + 1):
        integral += theta * dt
        dtheta = (-p.a * theta - p.b * phi * phi) * dt + g1 * rng.standard_normal(n)
        phi += -p.c * phi * dt + g2 * rng.standard_normal(n)
        theta += dtheta
        if j in save:
            out[:, save[j]] = integral / (j * dt)
    return out


def best_of(fn, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def euler_theta2(p: ModelParams, s_end: float, dt: float) -> float:
    """Exact <Theta^2>(s_end) of the numpy Euler scheme for b = 0 (covariance recursion)."""
    n = int(round(s_end / dt))
    M = np.array([[1 - p.a * dt, 0, 0], [0, 1 - p.c * dt, 0], [dt, 0, 1]])
    Q = np.diag([2 * p.delta1**2 * dt, 2 * p.delta2**2 * dt, 0.0])
    sig = np.diag([p.sigma0_2, p.phi0_var, 0.0])
    for _ in range(n):
        sig = M @ sig @ M.T + Q
    return sig[2, 2] / s_end**2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2e4 paths, best of 2")
    opts = ap.parse_args()
    n = 20_000 if opts.quick else 100_000
    reps = 2 if opts.quick else 3
    steps = int(round(S[-1] / DT))
    work = n * steps
    print(
        f"problem: s in [0, 20], dt = {DT}, {steps} steps, {n} paths, float64, "
        f"b = {PARAMS.b}; best of {reps}; cpus = {os.cpu_count()}"
    )

    rows = []
    numpy_euler(PARAMS, S, 1000, DT, 0)
    t_np = best_of(lambda: numpy_euler(PARAMS, S, n, DT, 1), reps)
    rows.append(("numpy-EM (baseline, 1 thread)", t_np))
    for w in (2, 1):
        simulate_paths(PARAMS, S, 2000, seed=0, dt=DT, workers=w)  # compile / load cache
        t = best_of(
            lambda w=w: simulate_paths(PARAMS, S, n, seed=1, dt=DT, workers=w, progress=False), reps
        )
        rows.append((f"fast (numba, {w} thread{'s' if w > 1 else ''})", t))
    for batch in ("batched", "vmap"):
        kw = dict(
            seed=1,
            dt=DT,
            method="diffrax",
            diffrax_batch=batch,
            progress=False,
            chunk_size=2**14 if batch == "batched" else min(n, 10_000),
        )
        nn = n if batch == "batched" else min(n, 10_000)  # vmap: timed on 1e4, scaled
        t_c = time.perf_counter()
        simulate_paths(PARAMS, S, nn, **kw)
        t_compile = time.perf_counter() - t_c
        t = best_of(lambda kw=kw, nn=nn: simulate_paths(PARAMS, S, nn, **kw), reps) * n / nn
        rows.append((f"diffrax ShARK, {batch} (first call incl. compile {t_compile:.1f} s)", t))

    print("\n| engine | wall (s) | path-steps/s | ratio to numpy |")
    print("|---|---|---|---|")
    for name, t in rows:
        print(f"| {name} | {t:.2f} | {work / t:.3g} | {t_np / t:.2f} |")

    # ------------------------------------------------------------------ bias vs cost (b = 0)
    s_end = 20.0
    exact = float(mean_angle_variance(s_end, a=A, sigma_eq2=LINEAR.sigma_eq2, sigma0_2=0.0))
    ladder = [2.0, 1.0, 0.5, 0.25, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001]
    print(f"\nrelative bias of <Theta^2>(20) for b = 0 (exact {exact:.6g}, sigma_0^2 = 0):")
    print("| dt | numpy-EM | diffrax ShARK | diffrax SRA1 | fast |")
    print("|---|---|---|---|---|")
    first_ok: dict[str, float] = {}
    for dt in ladder:
        b_eu = euler_theta2(LINEAR, s_end, dt) / exact - 1
        b_sh = float(_diffrax_scheme_theta2(LINEAR, [s_end], dt, "shark")[0]) / exact - 1
        b_sr = float(_diffrax_scheme_theta2(LINEAR, [s_end], dt, "sra1")[0]) / exact - 1
        print(f"| {dt:g} | {b_eu:+.2e} | {b_sh:+.2e} | {b_sr:+.2e} | 0 (exact) |")
        for key, b in (("numpy-EM", b_eu), ("diffrax", b_sh)):
            if abs(b) < 1e-3 and key not in first_ok:
                first_ok[key] = dt
    first_ok["fast"] = s_end  # exact Gaussian transition: one step to s = 20

    print(f"\ntime to a relative bias < 1e-3 in <Theta^2>(20), b = 0, {n} paths (best of {reps}):")
    print("| engine | largest dt with |bias| < 1e-3 | steps | wall (s) | ratio to numpy |")
    print("|---|---|---|---|---|")
    s20 = np.array([s_end])
    t_eu = best_of(lambda: numpy_euler(LINEAR, s20, n, first_ok["numpy-EM"], 2), reps)
    simulate_paths(LINEAR, s20, n, seed=2, method="diffrax", dt=first_ok["diffrax"], chunk_size=n)
    t_dx = best_of(
        lambda: simulate_paths(
            LINEAR,
            s20,
            n,
            seed=2,
            method="diffrax",
            dt=first_ok["diffrax"],
            chunk_size=n,
            progress=False,
        ),
        reps,
    )
    t_fa = best_of(lambda: simulate_paths(LINEAR, s20, n, seed=2, progress=False), reps)
    for name, key, t in (
        ("numpy-EM", "numpy-EM", t_eu),
        ("diffrax ShARK", "diffrax", t_dx),
        ("fast (exact for b = 0)", "fast", t_fa),
    ):
        dt = first_ok[key]
        print(f"| {name} | {dt:g} | {int(round(s_end / dt))} | {t:.3g} | {t_eu / t:.3g} |")

    # ------------------------------------------------------------------ fast engine, b != 0
    n_pl = 50_000 if opts.quick else 200_000
    dts, X = _fast_paired_levels(PARAMS, s_end, n_pl, 1.0, 6, seed=5)
    Y = X**2
    print(
        f"\nfast engine, b = {PARAMS.b}: <Theta^2>(20) at dt relative to dt = {dts[-1]:g} "
        f"(paired noise, {n_pl} paths):"
    )
    print("| dt | relative difference | MC SE |")
    print("|---|---|---|")
    ref = Y[:, -1].mean()
    for lev in range(len(dts) - 1):
        d = Y[:, lev] - Y[:, -1]
        print(f"| {dts[lev]:g} | {d.mean() / ref:+.2e} | {d.std() / math.sqrt(len(d)) / ref:.1e} |")


if __name__ == "__main__":
    main()
