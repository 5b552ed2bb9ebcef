"""Ensembles of the coupled theta-phi SDEs (`cou1`, `cou2`, `white`) and the mean angle (`Thdef`).

    dtheta = (-a theta - b phi^2) ds + Delta_1 sqrt(2) dW_1          (cou1)
    dphi   = -c phi ds              + Delta_2 sqrt(2) dW_2          (cou2)
    dI     = theta ds,   Theta(s) = I(s) / s                         (Thdef)

theta_0 ~ N(0, sigma_0^2), phi_0 ~ N(0, phi0_var), I(0) = 0; at s = 0, Theta is defined
as theta_0 (the limit of I(s)/s).

Two engines, same parameters, same output (`SDEPaths`):

- `method="fast"` (the default): a numba kernel that is *exact in
  distribution for b = 0 at any dt* and weak order 2 in dt for b != 0.  It uses

  * exact Ornstein-Uhlenbeck transitions for phi on a grid of step h <= dt;
  * the exact Gaussian joint transition of (theta, I) for the linear part
    (`ou`, whose correlations are `thcor`): the noise of the linear part is drawn once per
    interval between two requested lengths (two normals per path and interval), and the
    deterministic part is propagated step by step with the exact propagator
    theta <- e^{-a h} theta, I <- I + (1 - e^{-a h})/a theta;
  * the forcing -b phi^2 integrated against the exact kernels e^{-a(h-u)} and
    (1 - e^{-a(h-u)})/a with phi^2 replaced by its conditional mean given the step's end
    points (the OU bridge: m(u)^2 + v(u)), with weights computed once per step size by
    32-point Gauss-Legendre quadrature.  Means are therefore exact for any dt; the only
    error is the neglected conditional fluctuation of int phi^2 within a step, which
    lowers variances by O(h^2) (weak order 2).  Measured (tests/theory/test_sde.py,
    benchmarks/bench_sde.py): for a = 0.55, b = 1, c = 1, Delta_2 = 0.3 the relative
    bias of <Theta^2>(20) is -1.2e-2 at dt = 1 and -1e-3 at dt = 0.25; for the strongly
    coupled b = 2, c = 1.5, Delta_2 = 0.6 the fitted order on dt = 0.5..0.06 is ~1.8.

  One path is one serial loop of scalar arithmetic (one normal per step for phi).  Chunks
  of paths run in a `ThreadPoolExecutor` (the kernel releases the GIL), each with its own
  `np.random.Generator(PCG64)` seeded by `SeedSequence(seed).spawn(n_chunks)`, so a
  result depends only on `(seed, chunk_size)`, never on the number of threads.

- `method="diffrax"`: `diffrax.diffeqsolve` with an additive-noise stochastic Runge-Kutta
  solver (`ShARK` default, or `SRA1`; both strong order 1.5 and weak order 2 for additive
  noise), float64, fixed steps through `StepTo` on the same grid (requested lengths are
  grid points, so nothing is interpolated), `UnsafeBrownianPath` with
  `SpaceTimeLevyArea` and `adjoint=ForwardMode()` (diffrax 0.7.2 requires both), the
  whole chunk as one batched state (3, n) rather than a vmap over paths (measured faster,
  see benchmarks/bench_sde.py).  JAX is imported lazily, and the engine runs inside
  `jax.enable_x64(True)` (a scoped, thread-local setting): it always computes in float64
  and leaves the user's global `jax_enable_x64` as it was.  diffrax issue #733:
  `UnsafeBrownianPath` keys its
  increments on float32 bit patterns of the step end points; steps that are equal in
  float32 would then reuse noise, so this engine refuses dt < 2^-16 * max(s).

Both engines: ensembles are processed in chunks of `chunk_size` paths (memory is bounded
by the chunk plus the returned arrays: Theta at the requested s only, and theta / phi
only on request), with a tqdm progress bar.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .params import ModelParams

__all__ = ["SDEPaths", "simulate_paths"]

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(32)
# Below this c h the OU-bridge weights use sinh ratios as printed (and keep their bits);
# above, an exponential form that cannot overflow.
_SINH_SAFE = 20.0
# Most steps one path may take (b != 0): beyond this a step count from a tiny dt would
# take hours per path, and near 2^63 it no longer fits the kernel's int64 counters.
MAX_STEPS_PER_PATH = 2**32


# ---------------------------------------------------------------------------------------------
# result type
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SDEPaths:
    """Result of `simulate_paths`: arrays of shape (n_paths, len(s)).

    Mapping-style access works too (`res["Theta"]`).  `theta` and `phi` are `None`
    unless requested.  `meta` records method, dt, seed, chunk_size and the grid.
    """

    s: np.ndarray
    Theta: np.ndarray
    theta: np.ndarray | None = None
    phi: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, key: str) -> Any:
        if key not in ("s", "Theta", "theta", "phi", "meta"):
            raise KeyError(key)
        return getattr(self, key)

    def keys(self) -> list[str]:
        return [k for k in ("s", "Theta", "theta", "phi") if getattr(self, k) is not None]

    @property
    def n_paths(self) -> int:
        return int(self.Theta.shape[0])


# ---------------------------------------------------------------------------------------------
# the step grid and exact coefficients
# ---------------------------------------------------------------------------------------------


def _check_s(s: Sequence[float] | np.ndarray | float) -> np.ndarray:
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


def _interval_steps(s: np.ndarray, dt: float, exact_linear: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per interval [s_{k-1}, s_k] (s_{-1} = 0): number of steps and their size.

    Each interval is cut into n_k = ceil(L_k / dt) equal steps (so every requested s is a
    grid point and no step exceeds dt); with `exact_linear` (b = 0) one step per interval.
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


def _ou_integrated_cov(a: float, d1: float, L: float) -> tuple[float, float, float]:
    """Covariance of the noise part of (theta, I) after a length L (exact, `ou`).

    X = sqrt(2) D1 int_0^L e^{-a(L-u)} dW, Y = sqrt(2) D1 int_0^L (1 - e^{-a(L-u)})/a dW:
    Var X = D1^2 (1 - e^{-2aL}) / a, Cov = D1^2 (1 - e^{-aL})^2 / a^2,
    Var Y = 2 D1^2 / a^3 (aL - 2(1 - e^{-aL}) + (1 - e^{-2aL})/2)   (series for small aL).
    """
    x = a * L
    e1 = -math.expm1(-x)
    e2 = -math.expm1(-2 * x)
    vx = d1 * d1 * e2 / a
    cxy = d1 * d1 * e1 * e1 / (a * a)
    if x < 1e-2:
        bracket = x**3 / 3 - x**4 / 4 + 7 * x**5 / 60 - x**6 / 24 + 31 * x**7 / 2520
    else:
        bracket = x - 2 * e1 + e2 / 2
    vy = 2 * d1 * d1 * bracket / a**3
    return vx, cxy, vy


def _forcing_weights(a: float, c: float, d2: float, h: float) -> np.ndarray:
    """Weights of int_0^h k(u) E[phi(u)^2 | phi(0)=p0, phi(h)=p1] du for the two kernels.

    Returns w[2, 4]: row 0 for k = e^{-a(h-u)} (theta), row 1 for k = (1-e^{-a(h-u)})/a (I);
    the integral is w0 p0^2 + w1 p0 p1 + w2 p1^2 + w3.  OU bridge: mean
    A(u) p0 + B(u) p1 with A = sinh(c(h-u))/sinh(ch), B = sinh(cu)/sinh(ch), variance
    v(u) = (D2^2/c)(1 - e^{-2cu})(1 - e^{-2c(h-u)})/(1 - e^{-2ch}).
    """
    u = 0.5 * h * (_GL_NODES + 1.0)
    wq = 0.5 * h * _GL_WEIGHTS
    ch = c * h
    if ch < _SINH_SAFE:
        A = np.sinh(c * (h - u)) / np.sinh(ch)
        B = np.sinh(c * u) / np.sinh(ch)
    else:
        # sinh overflows for c h > ~710 (inf / inf = NaN): the same ratios as
        # e^{-cu} (1 - e^{-2c(h-u)}) / (1 - e^{-2ch}), which cannot overflow
        den = np.expm1(-2 * ch)
        A = np.exp(-c * u) * np.expm1(-2 * c * (h - u)) / den
        B = np.exp(-c * (h - u)) * np.expm1(-2 * c * u) / den
    v = (d2 * d2 / c) * np.expm1(-2 * c * u) * np.expm1(-2 * c * (h - u)) / (-np.expm1(-2 * ch))
    k_theta = np.exp(-a * (h - u))
    k_int = -np.expm1(-a * (h - u)) / a
    out = np.empty((2, 4))
    for row, k in enumerate((k_theta, k_int)):
        out[row, 0] = np.sum(wq * k * A * A)
        out[row, 1] = np.sum(wq * k * 2 * A * B)
        out[row, 2] = np.sum(wq * k * B * B)
        out[row, 3] = np.sum(wq * k * v)
    return out


@dataclass(frozen=True)
class _FastCoeffs:
    n_steps: np.ndarray  # (K,) int64
    step: np.ndarray  # (K, 8): e^{-ah}, (1-e^{-ah})/a, e^{-ch}, phi noise sd, 4 unused
    wforce: np.ndarray  # (K, 2, 4): forcing weights times (-b)
    noise: np.ndarray  # (K, 3): sd_X, Cov/sd_X, sd of Y given X (interval noise)


def _fast_coeffs(p: ModelParams, n_steps: np.ndarray, h: np.ndarray) -> _FastCoeffs:
    K = len(n_steps)
    step = np.zeros((K, 8))
    wforce = np.zeros((K, 2, 4))
    noise = np.zeros((K, 3))
    for k in range(K):
        if n_steps[k] == 0:
            continue
        hk = float(h[k])
        L = hk * n_steps[k]
        step[k, 0] = math.exp(-p.a * hk)
        step[k, 1] = -math.expm1(-p.a * hk) / p.a
        step[k, 2] = math.exp(-p.c * hk)
        step[k, 3] = math.sqrt(p.phi_eq2 * -math.expm1(-2 * p.c * hk))
        if p.b != 0.0:
            wforce[k] = -p.b * _forcing_weights(p.a, p.c, p.delta2, hk)
        vx, cxy, vy = _ou_integrated_cov(p.a, p.delta1, L)
        if vx > 0:
            sx = math.sqrt(vx)
            noise[k] = (sx, cxy / sx, math.sqrt(max(vy - cxy * cxy / vx, 0.0)))
    return _FastCoeffs(n_steps.astype(np.int64), step, wforce, noise)


# ---------------------------------------------------------------------------------------------
# numba kernels (compiled on first use, cached on disk)
# ---------------------------------------------------------------------------------------------

_KERNELS: dict[str, Any] = {}


def _get_kernels() -> dict[str, Any]:
    if _KERNELS:
        return _KERNELS
    from numba import njit

    @njit(nogil=True, cache=True, inline="always")
    def forced_step(th, ii, p0, p1, st, wf):
        # exact linear propagator + forcing -b phi^2 (bridge conditional mean)
        q00 = p0 * p0
        q01 = p0 * p1
        q11 = p1 * p1
        th_new = st[0] * th + wf[0, 0] * q00 + wf[0, 1] * q01 + wf[0, 2] * q11 + wf[0, 3]
        ii_new = ii + st[1] * th + wf[1, 0] * q00 + wf[1, 1] * q01 + wf[1, 2] * q11 + wf[1, 3]
        return th_new, ii_new

    @njit(nogil=True, cache=True)
    def fast_kernel(
        gen,
        n,
        sd_theta0,
        sd_phi0,
        s,
        n_steps,
        step,
        wforce,
        noise,
        forced,
        out_Theta,
        out_theta,
        out_phi,
        keep_theta,
        keep_phi,
    ):
        K = s.shape[0]
        for i in range(n):
            th = sd_theta0 * gen.standard_normal()
            ph = sd_phi0 * gen.standard_normal()
            th0 = th
            ii = 0.0
            for k in range(K):
                st = step[k]
                wf = wforce[k]
                m = n_steps[k]
                if forced:
                    for _j in range(m):
                        ph_new = st[2] * ph + st[3] * gen.standard_normal()
                        th, ii = forced_step(th, ii, ph, ph_new, st, wf)
                        ph = ph_new
                elif m > 0:
                    # b = 0: one exact step per interval; phi only if it is returned
                    ii = ii + st[1] * th
                    th = st[0] * th
                    if keep_phi:
                        ph = st[2] * ph + st[3] * gen.standard_normal()
                if m > 0 and noise[k, 0] > 0.0:
                    z1 = gen.standard_normal()
                    z2 = gen.standard_normal()
                    th += noise[k, 0] * z1
                    ii += noise[k, 1] * z1 + noise[k, 2] * z2
                out_Theta[i, k] = ii / s[k] if s[k] > 0.0 else th0
                if keep_theta:
                    out_theta[i, k] = th
                if keep_phi:
                    out_phi[i, k] = ph

    @njit(nogil=True, cache=True)
    def paired_levels_kernel(
        gen, n, sd_theta0, sd_phi0, s_end, n_fine, levels_step, levels_wforce, noise, out
    ):
        # One interval [0, s_end]; phi on the finest grid (n_fine steps); level l uses
        # every 2^l-th grid point with its own step coefficients; theta_0, phi path and the
        # interval noise are shared by all levels (paired noise).
        L = levels_step.shape[0]
        phi = np.empty(n_fine + 1)
        for i in range(n):
            th0 = sd_theta0 * gen.standard_normal()
            phi[0] = sd_phi0 * gen.standard_normal()
            st0 = levels_step[0]
            for j in range(n_fine):
                phi[j + 1] = st0[2] * phi[j] + st0[3] * gen.standard_normal()
            z1 = gen.standard_normal()
            z2 = gen.standard_normal()
            for lev in range(L):
                stride = 1 << lev
                st = levels_step[lev]
                wf = levels_wforce[lev]
                th = th0
                ii = 0.0
                for j in range(0, n_fine, stride):
                    th, ii = forced_step(th, ii, phi[j], phi[j + stride], st, wf)
                ii += noise[1] * z1 + noise[2] * z2
                out[i, lev] = ii / s_end

    _KERNELS["fast"] = fast_kernel
    _KERNELS["paired"] = paired_levels_kernel
    return _KERNELS


def _is_positive_int(x: object) -> bool:
    """An integer >= 1: Python or numpy integers, or integral reals such as 1e7."""
    if isinstance(x, bool):
        return False
    if isinstance(x, numbers.Integral):
        return int(x) >= 1
    return isinstance(x, numbers.Real) and math.isfinite(x) and x >= 1 and int(x) == x


def _available_cpus() -> int:
    """CPUs this process may run on (affinity mask where available, else cpu_count)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _fast_chunk(args: tuple) -> None:
    (kern, seed_seq, n, p, s, co, out_Theta, out_theta, out_phi, keep_theta, keep_phi) = args
    gen = np.random.Generator(np.random.PCG64(seed_seq))
    kern(
        gen,
        n,
        math.sqrt(p.sigma0_2),
        math.sqrt(p.phi0_var),
        s,
        co.n_steps,
        co.step,
        co.wforce,
        co.noise,
        p.b != 0.0,
        out_Theta,
        out_theta,
        out_phi,
        keep_theta,
        keep_phi,
    )


def _progress(total: int, enabled: bool | None, desc: str):
    from tqdm.auto import tqdm

    disable = (not enabled) if enabled is not None else None  # None: tqdm decides (tty)
    return tqdm(total=total, desc=desc, unit="path", disable=disable, leave=False)


def _run_fast(p, s, n_paths, seed, dt, return_theta, return_phi, chunk_size, progress, workers):
    kern = _get_kernels()["fast"]
    n_steps, h = _interval_steps(s, dt, exact_linear=(p.b == 0.0))
    co = _fast_coeffs(p, n_steps, h)
    n_s = len(s)
    Theta = np.empty((n_paths, n_s))
    theta = np.empty((n_paths, n_s)) if return_theta else np.empty((0, n_s))
    phi = np.empty((n_paths, n_s)) if return_phi else np.empty((0, n_s))
    starts = list(range(0, n_paths, chunk_size))
    seeds = np.random.SeedSequence(seed).spawn(len(starts))
    jobs = []
    for start, ss in zip(starts, seeds, strict=True):
        stop = min(start + chunk_size, n_paths)
        jobs.append(
            (
                kern,
                ss,
                stop - start,
                p,
                s,
                co,
                Theta[start:stop],
                theta[start:stop] if return_theta else theta,
                phi[start:stop] if return_phi else phi,
                return_theta,
                return_phi,
            )
        )
    with _progress(n_paths, progress, "sde[fast]") as bar:
        if workers <= 1 or len(jobs) == 1:
            for job in jobs:
                _fast_chunk(job)
                bar.update(job[2])
        else:
            with ThreadPoolExecutor(max_workers=workers) as pool:
                for job, _ in zip(jobs, pool.map(_fast_chunk, jobs), strict=True):
                    bar.update(job[2])
    meta = {"grid_steps": n_steps.tolist(), "grid_h": h.tolist()}
    return Theta, (theta if return_theta else None), (phi if return_phi else None), meta


def _fast_paired_levels(
    p: ModelParams, s_end: float, n_paths: int, dt_coarse: float, n_levels: int, *, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Theta(s_end) from the fast engine's step rule at dt_coarse / 2^l, l = 0..n_levels-1,
    with paired noise (same theta_0, phi path and linear-part noise at every level).

    For weak-convergence checks (tests, benchmark).  Returns (dts, Theta[n_paths, n_levels]).
    """
    n_coarse = int(round(s_end / dt_coarse))
    if n_coarse < 1 or abs(n_coarse * dt_coarse - s_end) > 1e-9 * s_end:
        raise ValueError("_fast_paired_levels: s_end must be a multiple of dt_coarse")
    n_fine = n_coarse * 2 ** (n_levels - 1)
    dts = np.array([s_end / n_fine * 2**lev for lev in range(n_levels)])
    st = np.zeros((n_levels, 8))
    wf = np.zeros((n_levels, 2, 4))
    for lev, hh in enumerate(dts):
        c1 = _fast_coeffs(p, np.array([1]), np.array([hh]))
        st[lev], wf[lev] = c1.step[0], c1.wforce[0]
    noise = _fast_coeffs(p, np.array([1]), np.array([s_end])).noise[0]
    out = np.empty((n_paths, n_levels))
    gen = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
    _get_kernels()["paired"](
        gen,
        n_paths,
        math.sqrt(p.sigma0_2),
        math.sqrt(p.phi0_var),
        float(s_end),
        n_fine,
        st,
        wf,
        noise,
        out,
    )
    return dts[::-1].copy(), out[:, ::-1].copy()  # coarsest first


# ---------------------------------------------------------------------------------------------
# diffrax engine
# ---------------------------------------------------------------------------------------------


def _float64_scope():
    """A context in which JAX computes in float64, restoring the caller's setting after.

    `jax.enable_x64(True)` is thread-local and scoped: the user's global
    `jax_enable_x64` is left as it was (the engine's jitted functions are traced and run
    inside the scope, so they are float64 whatever the global setting).
    """
    import jax

    return jax.enable_x64(True)


def _jax():
    """Import JAX and diffrax (first import inside the float64 scope, see `_float64_scope`)."""
    import jax

    with _float64_scope():
        import diffrax
    import jax.numpy as jnp
    import jax.random as jr

    return jax, jnp, jr, diffrax, None


_DIFFRAX_CACHE: dict[tuple, Any] = {}
_TERM_CLS: list[Any] = []


def _padded_noise_term():
    """A diffrax ControlTerm for additive noise on (theta, phi) only, state (theta, phi, I).

    The vector field is the (2, ...) array of diagonal noise coefficients sqrt(2) Delta_i;
    `prod` multiplies elementwise and pads a zero row for dI = theta ds, so the Brownian
    motion has 2 channels (not 3) and no dense matrix or lineax operator is formed.
    """
    if _TERM_CLS:
        return _TERM_CLS[0]
    _, jnp, _, diffrax, _ = _jax()

    class PaddedAdditiveNoiseTerm(diffrax.ControlTerm):
        def prod(self, vf, control):
            w = vf * control
            return jnp.concatenate([w, jnp.zeros_like(w[:1])], axis=0)

    _TERM_CLS.append(PaddedAdditiveNoiseTerm)
    return PaddedAdditiveNoiseTerm


def _diffrax_solver_fn(
    p: ModelParams,
    grid: np.ndarray,
    s: np.ndarray,
    n: int,
    solver: str,
    batch: str,
):
    key_ = (p, tuple(grid.tolist()), tuple(s.tolist()), n, solver, batch)
    if key_ in _DIFFRAX_CACHE:
        return _DIFFRAX_CACHE[key_]
    jax, jnp, jr, diffrax, _ = _jax()
    a, b, c = p.a, p.b, p.c
    g1 = math.sqrt(2.0) * p.delta1
    g2 = math.sqrt(2.0) * p.delta2
    sd_t0, sd_p0 = math.sqrt(p.sigma0_2), math.sqrt(p.phi0_var)
    solver_obj = {"shark": diffrax.ShARK, "sra1": diffrax.SRA1}[solver]()
    grid_j = jnp.asarray(grid, dtype=jnp.float64)
    s_j = jnp.asarray(s, dtype=jnp.float64)
    t1 = float(grid[-1])

    def drift(t, y, args):
        return jnp.stack([-a * y[0] - b * y[1] ** 2, -c * y[1], y[0]])

    def solve_one(key, shape):
        # shape = () for one path (vmap mode) or (n,) for the batched state
        k0, kw = jr.split(key)
        z = jr.normal(k0, (2, *shape), dtype=jnp.float64)
        y0 = jnp.stack([sd_t0 * z[0], sd_p0 * z[1], jnp.zeros(shape, jnp.float64)])
        coeff = jnp.broadcast_to(jnp.array([g1, g2]).reshape((2,) + (1,) * len(shape)), (2, *shape))

        def diffusion(t, y, args):
            return coeff

        bm = diffrax.UnsafeBrownianPath(
            shape=(2, *shape), key=kw, levy_area=diffrax.SpaceTimeLevyArea
        )
        terms = diffrax.MultiTerm(diffrax.ODETerm(drift), _padded_noise_term()(diffusion, bm))
        sol = diffrax.diffeqsolve(
            terms,
            solver_obj,
            t0=0.0,
            t1=t1,
            dt0=None,
            y0=y0,
            saveat=diffrax.SaveAt(ts=s_j),
            stepsize_controller=diffrax.StepTo(ts=grid_j),
            adjoint=diffrax.ForwardMode(),
            max_steps=len(grid) + 1,
        )
        ys = sol.ys  # (n_s, 3, *shape)
        theta0 = y0[0]
        safe_s = jnp.where(s_j > 0, s_j, 1.0).reshape((-1,) + (1,) * len(shape))
        Theta = jnp.where((s_j > 0).reshape(safe_s.shape), ys[:, 2] / safe_s, theta0)
        return Theta, ys[:, 0], ys[:, 1]

    if batch == "batched":

        @jax.jit
        def fn(key):
            Th, th, ph = solve_one(key, (n,))
            return Th.T, th.T, ph.T
    elif batch == "vmap":

        @jax.jit
        def fn(key):
            keys = jr.split(key, n)
            return jax.vmap(lambda k: solve_one(k, ()))(keys)
    else:
        raise ValueError(
            f"simulate_paths: diffrax_batch must be 'batched' or 'vmap', got {batch!r}"
        )
    _DIFFRAX_CACHE[key_] = fn
    return fn


def _run_diffrax(
    p, s, n_paths, seed, dt, return_theta, return_phi, chunk_size, progress, solver, batch
):
    with _float64_scope():
        return _run_diffrax_x64(
            p, s, n_paths, seed, dt, return_theta, return_phi, chunk_size, progress, solver, batch
        )


def _run_diffrax_x64(
    p, s, n_paths, seed, dt, return_theta, return_phi, chunk_size, progress, solver, batch
):
    jax, jnp, jr, diffrax, _ = _jax()
    if solver not in ("shark", "sra1"):
        raise ValueError(f"simulate_paths: solver must be 'shark' or 'sra1', got {solver!r}")
    n_steps, h = _interval_steps(s, dt, exact_linear=False)
    pts = [0.0]
    left = 0.0
    for k, sk in enumerate(s):
        for j in range(1, int(n_steps[k]) + 1):
            pts.append(sk if j == n_steps[k] else left + j * h[k])
        left = sk
    grid = np.array(pts)
    if len(grid) < 2:
        grid = np.array([0.0, 1e-3])  # all s == 0: a dummy step (only theta_0 is used)
    if dt < 2.0**-16 * float(grid[-1]):
        raise ValueError(
            f"simulate_paths: dt={dt} is too small for method='diffrax' at s up to {grid[-1]} "
            "(diffrax issue #733: UnsafeBrownianPath keys noise on float32 times)"
        )
    n = min(chunk_size, n_paths)
    fn = _diffrax_solver_fn(p, grid, s, n, solver, batch)
    base = jr.PRNGKey(seed)
    n_s = len(s)
    Theta = np.empty((n_paths, n_s))
    theta = np.empty((n_paths, n_s)) if return_theta else None
    phi = np.empty((n_paths, n_s)) if return_phi else None
    with _progress(n_paths, progress, f"sde[diffrax/{solver}]") as bar:
        for ci, start in enumerate(range(0, n_paths, n)):
            stop = min(start + n, n_paths)
            Th, th, ph = fn(jr.fold_in(base, ci))  # full chunk; the last is truncated
            m = stop - start
            Theta[start:stop] = np.asarray(Th)[:m]
            if theta is not None:
                theta[start:stop] = np.asarray(th)[:m]
            if phi is not None:
                phi[start:stop] = np.asarray(ph)[:m]
            bar.update(m)
    meta = {"grid_steps": n_steps.tolist(), "grid_h": h.tolist(), "solver": solver, "batch": batch}
    return Theta, theta, phi, meta


def _diffrax_linear_step_map(p: ModelParams, h: float, solver: str = "shark"):
    """One step of the diffrax solver on the linear model (b = 0) as matrices.

    For b = 0 the SDE is linear with additive noise, so one step of ShARK/SRA1 is exactly
    y1 = M y0 + N xi with y = (theta, phi, I) and xi = (W_1, W_2, H_1, H_2) (Brownian
    increments and space-time Levy areas, independent, variances h, h, h/12, h/12).  M and N
    are read off by applying the real `solver.step` to basis vectors (a deterministic
    control path).  Returns (M[3, 3], N[3, 4]).
    """
    if p.b != 0.0:
        raise ValueError("_diffrax_linear_step_map: needs b = 0 (linear model)")
    with _float64_scope():
        return _diffrax_linear_step_map_x64(p, h, solver)


def _diffrax_linear_step_map_x64(p: ModelParams, h: float, solver: str):
    jax, jnp, _, diffrax, _ = _jax()

    class _FixedIncrements(diffrax.AbstractBrownianPath):
        W: Any
        H: Any
        levy_area = diffrax.SpaceTimeLevyArea

        @property
        def t0(self):
            return -jnp.inf

        @property
        def t1(self):
            return jnp.inf

        def evaluate(self, t0, t1=None, left=True, use_levy=False):
            inc = diffrax.SpaceTimeLevyArea(dt=t1 - t0, W=self.W, H=self.H)
            return inc if use_levy else self.W

    eye = np.eye(7)
    y0 = jnp.asarray(eye[:3], dtype=jnp.float64)  # columns 0-2: basis states
    W = jnp.asarray(eye[3:5], dtype=jnp.float64)  # columns 3-4: unit W_1, W_2
    H = jnp.asarray(eye[5:7], dtype=jnp.float64)  # columns 5-6: unit H_1, H_2
    a, c = p.a, p.c
    coeff = jnp.broadcast_to(
        jnp.array([math.sqrt(2.0) * p.delta1, math.sqrt(2.0) * p.delta2]).reshape(2, 1), (2, 7)
    )

    def drift(t, y, args):
        return jnp.stack([-a * y[0], -c * y[1], y[0]])

    terms = diffrax.MultiTerm(
        diffrax.ODETerm(drift),
        _padded_noise_term()(lambda t, y, args: coeff, _FixedIncrements(W=W, H=H)),
    )
    slv = {"shark": diffrax.ShARK, "sra1": diffrax.SRA1}[solver]()
    st = slv.init(terms, 0.0, h, y0, None)
    y1 = np.asarray(slv.step(terms, 0.0, h, y0, None, st, made_jump=False)[0])
    return y1[:, :3], y1[:, 3:]


def _diffrax_scheme_theta2(
    p: ModelParams, s: Sequence[float] | np.ndarray, dt: float, solver: str = "shark"
) -> np.ndarray:
    """Exact <Theta^2>(s) of the diffrax scheme (b = 0) on the grid `simulate_paths` uses.

    Covariance recursion Sigma <- M Sigma M^T + N diag(h, h, h/12, h/12) N^T from
    `_diffrax_linear_step_map` (no Monte Carlo error): the scheme's bias against `Thvar` is
    then exactly `_diffrax_scheme_theta2(...) - mean_angle_variance(...)`.
    """
    s_arr = _check_s(s)
    n_steps, h = _interval_steps(s_arr, float(dt), exact_linear=False)
    sig = np.diag([p.sigma0_2, p.phi0_var, 0.0])
    out = np.empty(len(s_arr))
    maps: dict[float, tuple] = {}
    for k in range(len(s_arr)):
        if n_steps[k] > 0:
            hk = float(h[k])
            if hk not in maps:
                M, N = _diffrax_linear_step_map(p, hk, solver)
                maps[hk] = (M, N @ np.diag([hk, hk, hk / 12, hk / 12]) @ N.T)
            M, Q = maps[hk]
            for _ in range(int(n_steps[k])):
                sig = M @ sig @ M.T + Q
        out[k] = sig[2, 2] / s_arr[k] ** 2 if s_arr[k] > 0 else sig[0, 0]
    return out


# ---------------------------------------------------------------------------------------------
# public entry point
# ---------------------------------------------------------------------------------------------


def simulate_paths(
    params: ModelParams,
    s: Sequence[float] | np.ndarray | float,
    n_paths: int,
    *,
    seed: int,
    method: str = "fast",
    dt: float = 0.01,
    return_theta: bool = False,
    return_phi: bool = False,
    chunk_size: int | None = None,
    progress: bool | None = None,
    workers: int | None = None,
    solver: str = "shark",
    diffrax_batch: str = "batched",
) -> SDEPaths:
    """Simulate `n_paths` independent paths of `cou1`/`cou2` and return Theta(s) (`Thdef`).

    **Arguments:**

    - `params`: a `ModelParams`.
    - `s`: non-decreasing lengths s >= 0 at which to record (every s is a grid point).
      At s = 0, Theta is theta_0.
    - `n_paths`: number of paths (>= 1).
    - `seed`: integer seed; the result depends only on (seed, method, dt, chunk_size).
    - `method`: `"fast"` (numba; exact for b = 0, weak order 2 for b != 0) or `"diffrax"`
      (ShARK/SRA1, weak order 2).  See the module docstring.
    - `dt`: maximal step; each interval between requested lengths is cut into equal steps
      <= dt.  Unused by `"fast"` when b = 0 (exact transitions between requested s).
    - `return_theta`, `return_phi`: also return theta(s), phi(s).
    - `chunk_size`: paths per chunk (default 2^16 for fast, 2^14 for diffrax: measured best).
    - `progress`: show a tqdm bar (`None`: only on a terminal).
    - `workers`: threads for `"fast"` (default: the number of CPUs); does not change results.
    - `solver`: `"shark"` or `"sra1"` (diffrax only).
    - `diffrax_batch`: `"batched"` (the chunk as one (3, n) state) or `"vmap"` (diffrax only).

    Returns an `SDEPaths` with `Theta` of shape (n_paths, len(s)) (and `theta`, `phi`).

    Reference: Mehta, Barker & Luck (2004), eqs. `cou1`, `cou2`, `white`, `Thdef`; for b = 0
    the exact law is Gaussian with the variance `Thvar`.
    """
    if not isinstance(params, ModelParams):
        raise TypeError(
            f"simulate_paths: params must be a ModelParams, got {type(params).__name__}"
        )
    s_arr = _check_s(s)
    if not _is_positive_int(n_paths):
        raise ValueError(f"simulate_paths: n_paths must be a positive integer, got {n_paths!r}")
    n_paths = int(n_paths)
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f"simulate_paths: seed must be a non-negative integer, got {seed!r}")
    if not (
        isinstance(dt, numbers.Real) and not isinstance(dt, bool) and math.isfinite(dt) and dt > 0
    ):
        raise ValueError(f"simulate_paths: dt must be a finite real number > 0, got {dt!r}")
    if chunk_size is not None and not _is_positive_int(chunk_size):
        raise ValueError(
            f"simulate_paths: chunk_size must be a positive integer, got {chunk_size!r}"
        )
    if workers is not None and not _is_positive_int(workers):
        raise ValueError(f"simulate_paths: workers must be an integer >= 1, got {workers!r}")
    if method == "fast":
        cs = int(chunk_size or 2**16)
        w = int(workers) if workers is not None else _available_cpus()
        Th, th, ph, meta = _run_fast(
            params, s_arr, n_paths, int(seed), float(dt), return_theta, return_phi, cs, progress, w
        )
    elif method == "diffrax":
        cs = int(chunk_size or 2**14)
        Th, th, ph, meta = _run_diffrax(
            params,
            s_arr,
            n_paths,
            int(seed),
            float(dt),
            return_theta,
            return_phi,
            cs,
            progress,
            solver,
            diffrax_batch,
        )
    else:
        raise ValueError(f"simulate_paths: method must be 'fast' or 'diffrax', got {method!r}")
    meta.update({"method": method, "dt": float(dt), "seed": int(seed), "chunk_size": cs})
    return SDEPaths(s=s_arr, Theta=Th, theta=th, phi=ph, meta=meta)
