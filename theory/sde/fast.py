"""The fast engine: exact transitions where they exist, numba, chunks in threads.

Exact in distribution for b = 0 at any dt (one exact Gaussian transition of (theta, I)
per interval between requested lengths) and weak order 2 in dt for b != 0:

- exact Ornstein-Uhlenbeck transitions for phi on a grid of step h <= dt;
- the exact Gaussian joint transition of (theta, I) for the linear part (`ou`, whose
  correlations are `thcor`): its noise is drawn once per interval (two normals per path
  and interval), the deterministic part propagated step by step exactly;
- the forcing -b phi^2 integrated against the exact kernels with phi^2 replaced by its
  conditional mean given the step's end points (the OU bridge), weights by 32-point
  Gauss-Legendre quadrature once per step size (`theory.sde.transitions`).  Means are
  exact for any dt; the neglected conditional fluctuation of int phi^2 within a step
  lowers variances by O(h^2).  Measured (tests/theory/test_sde.py, benchmarks/bench_sde.py):
  for a = 0.55, b = 1, c = 1, Delta_2 = 0.3 the relative bias of <Theta^2>(20) is -1.2e-2
  at dt = 1 and -1e-3 at dt = 0.25; for b = 2, c = 1.5, Delta_2 = 0.6 the fitted order on
  dt = 0.5..0.06 is ~1.8.

Chunks of `chunk_size` paths run in a thread pool (the kernel releases the GIL), each with
its own `np.random.Generator(PCG64)` from `SeedSequence(seed)`'s children in chunk order,
so a result depends only on `(seed, chunk_size)`, never on the number of threads.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..params import ModelParams
from ._checks import (
    available_cpus,
    check_dt,
    check_n_paths,
    check_params,
    check_seed,
    is_positive_int,
    progress_bar,
)
from .grid import check_lengths, interval_steps
from .kernels import get_kernels
from .result import EngineDiagnostics, PathChunk, SDEPaths
from .transitions import StepCoefficients, step_coefficients

__all__ = ["FastEngine", "paired_levels"]


@dataclass(frozen=True)
class FastEngine:
    """The fast engine (numba; exact for b = 0, weak order 2 for b != 0).

    **Arguments:**

    - `dt`: maximal step (> 0); unused when b = 0 (exact transitions between requested s).
    - `chunk_size`: paths per chunk (default 2^16, measured best); results depend on it.
    - `workers`: threads (>= 1; default `None`: the CPUs this process may use); results do
      not depend on it.
    """

    dt: float = 0.01
    chunk_size: int = 2**16
    workers: int | None = None

    method = "fast"

    def __post_init__(self) -> None:
        object.__setattr__(self, "dt", check_dt(self.dt))
        if not is_positive_int(self.chunk_size):
            raise ValueError(
                f"simulate_paths: chunk_size must be a positive integer, got {self.chunk_size!r}"
            )
        object.__setattr__(self, "chunk_size", int(self.chunk_size))
        if self.workers is not None:
            if not is_positive_int(self.workers):
                raise ValueError(
                    f"simulate_paths: workers must be an integer >= 1, got {self.workers!r}"
                )
            object.__setattr__(self, "workers", int(self.workers))

    # ------------------------------------------------------------------ planning
    def plan(self, params: ModelParams, s: Sequence[float] | np.ndarray) -> StepCoefficients:
        """The grid and exact coefficients for `params` at lengths `s` (validates both)."""
        p = check_params(params)
        s_arr = check_lengths(s)
        n_steps, h = interval_steps(s_arr, self.dt, exact_linear=(p.b == 0.0))
        return step_coefficients(p, n_steps, h)

    def diagnostics(
        self, params: ModelParams, s: Sequence[float] | np.ndarray, n_paths: int, *, seed: int
    ) -> EngineDiagnostics:
        p = check_params(params)
        n_steps, h = interval_steps(check_lengths(s), self.dt, exact_linear=(p.b == 0.0))
        n = check_n_paths(n_paths)
        return EngineDiagnostics(
            method="fast",
            dt=self.dt,
            seed=check_seed(seed),
            chunk_size=self.chunk_size,
            n_chunks=-(-n // self.chunk_size),
            grid_steps=tuple(int(x) for x in n_steps),
            grid_h=tuple(float(x) for x in h),
            workers=self.workers if self.workers is not None else available_cpus(),
        )

    # ------------------------------------------------------------------ running
    def chunks(
        self,
        params: ModelParams,
        s: Sequence[float] | np.ndarray,
        n_paths: int,
        *,
        seed: int,
        return_theta: bool = False,
        return_phi: bool = False,
        progress: bool | None = None,
        out: tuple[np.ndarray, np.ndarray | None, np.ndarray | None] | None = None,
    ) -> Iterator[PathChunk]:
        """The ensemble chunk by chunk, in path order (memory: a few chunks at a time).

        The same paths as `simulate` (bit for bit).  With `out` = (Theta, theta, phi)
        arrays of shape (n_paths, len(s)) the chunks are views into them.
        """
        p = check_params(params)
        s_arr = check_lengths(s)
        n = check_n_paths(n_paths)
        seed = check_seed(seed)
        co = self.plan(p, s_arr)
        kern = get_kernels()["fast"]
        n_s = len(s_arr)
        cs = self.chunk_size
        workers = self.workers if self.workers is not None else available_cpus()
        root = np.random.SeedSequence(seed)
        sd_t0, sd_p0 = math.sqrt(p.sigma0_2), math.sqrt(p.phi0_var)
        forced = p.b != 0.0
        empty = np.empty((0, n_s))

        def buffers(start: int, stop: int):
            if out is not None:
                Th = out[0][start:stop]
                th = out[1][start:stop] if return_theta else empty
                ph = out[2][start:stop] if return_phi else empty
            else:
                m = stop - start
                Th = np.empty((m, n_s))
                th = np.empty((m, n_s)) if return_theta else empty
                ph = np.empty((m, n_s)) if return_phi else empty
            return Th, th, ph

        def run(job):
            ss, m, bufs = job
            gen = np.random.Generator(np.random.PCG64(ss))
            kern(gen, m, sd_t0, sd_p0, s_arr, co, forced, bufs)
            return bufs

        def jobs():
            for start in range(0, n, cs):
                stop = min(start + cs, n)
                (ss,) = root.spawn(1)  # children in chunk order: same as spawn(n_chunks)
                yield start, (ss, stop - start, buffers(start, stop))

        def chunk(start, bufs):
            Th, th, ph = bufs
            return PathChunk(start, Th, th if return_theta else None, ph if return_phi else None)

        with progress_bar(n, progress, "sde[fast]") as bar:
            if workers <= 1 or n <= cs:
                for start, job in jobs():
                    bufs = run(job)
                    bar.update(job[1])
                    yield chunk(start, bufs)
                return
            # a window of 2 x workers chunks in flight, yielded in order
            with ThreadPoolExecutor(max_workers=workers) as pool:
                pending: deque = deque()
                for start, job in jobs():
                    pending.append((start, job[1], pool.submit(run, job)))
                    if len(pending) >= 2 * workers:
                        st, m, fut = pending.popleft()
                        bufs = fut.result()
                        bar.update(m)
                        yield chunk(st, bufs)
                while pending:
                    st, m, fut = pending.popleft()
                    bufs = fut.result()
                    bar.update(m)
                    yield chunk(st, bufs)

    def simulate(
        self,
        params: ModelParams,
        s: Sequence[float] | np.ndarray,
        n_paths: int,
        *,
        seed: int,
        return_theta: bool = False,
        return_phi: bool = False,
        progress: bool | None = None,
    ) -> SDEPaths:
        """All paths at once: Theta (and theta, phi on request) of shape (n_paths, len(s))."""
        s_arr = check_lengths(s)
        n = check_n_paths(n_paths)
        diag = self.diagnostics(params, s_arr, n, seed=seed)
        shape = (n, len(s_arr))
        out = (
            np.empty(shape),
            np.empty(shape) if return_theta else None,
            np.empty(shape) if return_phi else None,
        )
        for _ in self.chunks(
            params,
            s_arr,
            n,
            seed=seed,
            return_theta=return_theta,
            return_phi=return_phi,
            progress=progress,
            out=out,
        ):
            pass
        return SDEPaths(s=s_arr, Theta=out[0], theta=out[1], phi=out[2], diagnostics=diag)


def paired_levels(
    p: ModelParams, s_end: float, n_paths: int, dt_coarse: float, n_levels: int, *, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Theta(s_end) from the fast engine's step rule at dt_coarse / 2^l, l = 0..n_levels-1,
    with paired noise (same theta_0, phi path and linear-part noise at every level).

    For weak-convergence checks (tests, benchmark).  Returns (dts, Theta[n_paths, n_levels]),
    coarsest first.
    """
    n_coarse = int(round(s_end / dt_coarse))
    if n_coarse < 1 or abs(n_coarse * dt_coarse - s_end) > 1e-9 * s_end:
        raise ValueError("paired_levels: s_end must be a multiple of dt_coarse")
    n_fine = n_coarse * 2 ** (n_levels - 1)
    dts = np.array([s_end / n_fine * 2**lev for lev in range(n_levels)])
    rows = [step_coefficients(p, np.array([1]), np.array([hh])) for hh in dts]
    levels = StepCoefficients(
        *(np.concatenate([getattr(r, f) for r in rows]) for f in StepCoefficients._fields)
    )
    whole = step_coefficients(p, np.array([1]), np.array([s_end]))
    noise = np.array([whole.noise_int_x[0], whole.sd_noise_int[0]])
    out = np.empty((n_paths, n_levels))
    gen = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
    get_kernels()["paired"](
        gen,
        n_paths,
        math.sqrt(p.sigma0_2),
        math.sqrt(p.phi0_var),
        float(s_end),
        n_fine,
        levels,
        noise,
        out,
    )
    return dts[::-1].copy(), out[:, ::-1].copy()
