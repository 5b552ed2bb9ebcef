"""The diffrax engine: additive-noise stochastic Runge-Kutta solvers, float64, fixed steps.

`diffrax.diffeqsolve` with `ShARK` (default) or `SRA1` (both strong order 1.5 and weak
order 2 for additive noise), fixed steps through `StepTo` on the same grid as the fast
engine (requested lengths are grid points, nothing is interpolated), `UnsafeBrownianPath`
with `SpaceTimeLevyArea` and `adjoint=ForwardMode()` (diffrax 0.7.2 requires both), the
whole chunk as one batched state (3, n) rather than a vmap over paths (measured faster,
see benchmarks/bench_sde.py).  JAX is imported lazily, and the engine runs inside
`jax.enable_x64(True)` (a scoped, thread-local setting): it always computes in float64
and leaves the user's global `jax_enable_x64` as it was.  diffrax issue #733:
`UnsafeBrownianPath` keys its increments on float32 bit patterns of the step end points;
steps that are equal in float32 would then reuse noise, so this engine refuses
dt < 2^-16 * max(s).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..params import ModelParams
from ._checks import (
    check_dt,
    check_n_paths,
    check_params,
    check_seed,
    is_positive_int,
    progress_bar,
)
from .grid import check_lengths, grid_points, interval_steps
from .result import EngineDiagnostics, PathChunk, SDEPaths

__all__ = ["SOLVERS", "DiffraxEngine", "linear_step_map", "scheme_theta2"]

#: the solvers the engine accepts, by name
SOLVERS = ("shark", "sra1")
_BATCHES = ("batched", "vmap")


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


@dataclass(frozen=True)
class DiffraxEngine:
    """The diffrax engine (ShARK / SRA1, weak order 2, float64).

    **Arguments:**

    - `solver`: "shark" (default) or "sra1".
    - `dt`: the fixed step (> 0; each interval between requested s is cut into equal
      steps <= dt); refused below 2^-16 max(s) (see the module docstring).
    - `chunk_size`: paths per chunk (default 2^14, measured best); results depend on it.
    - `batch`: "batched" (the chunk as one (3, n) state, default) or "vmap" over paths.
    """

    solver: str = "shark"
    dt: float = 0.01
    chunk_size: int = 2**14
    batch: str = "batched"

    method = "diffrax"

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ValueError(
                f"simulate_paths: solver must be 'shark' or 'sra1', got {self.solver!r}"
            )
        if self.batch not in _BATCHES:
            raise ValueError(
                f"simulate_paths: diffrax_batch must be 'batched' or 'vmap', got {self.batch!r}"
            )
        object.__setattr__(self, "dt", check_dt(self.dt))
        if not is_positive_int(self.chunk_size):
            raise ValueError(
                f"simulate_paths: chunk_size must be a positive integer, got {self.chunk_size!r}"
            )
        object.__setattr__(self, "chunk_size", int(self.chunk_size))

    def _grid(self, s_arr: np.ndarray):
        n_steps, h = interval_steps(s_arr, self.dt, exact_linear=False)
        grid = grid_points(s_arr, n_steps, h)
        if len(grid) < 2:
            grid = np.array([0.0, 1e-3])  # all s == 0: a dummy step (only theta_0 is used)
        if self.dt < 2.0**-16 * float(grid[-1]):
            raise ValueError(
                f"simulate_paths: dt={self.dt} is too small for method='diffrax' at s up to "
                f"{grid[-1]} (diffrax issue #733: UnsafeBrownianPath keys noise on float32 times)"
            )
        return n_steps, h, grid

    def diagnostics(
        self, params: ModelParams, s: Sequence[float] | np.ndarray, n_paths: int, *, seed: int
    ) -> EngineDiagnostics:
        check_params(params)
        n_steps, h, _ = self._grid(check_lengths(s))
        n = check_n_paths(n_paths)
        cs = min(self.chunk_size, n)
        return EngineDiagnostics(
            method="diffrax",
            dt=self.dt,
            seed=check_seed(seed),
            chunk_size=self.chunk_size,
            n_chunks=-(-n // cs),
            grid_steps=tuple(int(x) for x in n_steps),
            grid_h=tuple(float(x) for x in h),
            solver=self.solver,
            batch=self.batch,
        )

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
    ) -> Iterator[PathChunk]:
        """The ensemble chunk by chunk, in path order (the same paths as `simulate`).

        Each chunk is computed inside the float64 scope; the caller's code between chunks
        runs outside it.
        """
        p = check_params(params)
        s_arr = check_lengths(s)
        n_paths = check_n_paths(n_paths)
        seed = check_seed(seed)
        _, _, grid = self._grid(s_arr)
        n = min(self.chunk_size, n_paths)
        with _float64_scope():
            _, _, jr, _, _ = _jax()
            fn = _diffrax_solver_fn(p, grid, s_arr, n, self.solver, self.batch)
            base = jr.PRNGKey(seed)
        with progress_bar(n_paths, progress, f"sde[diffrax/{self.solver}]") as bar:
            for ci, start in enumerate(range(0, n_paths, n)):
                m = min(start + n, n_paths) - start
                with _float64_scope():
                    Th, th, ph = fn(jr.fold_in(base, ci))  # full chunk; the last is truncated
                    Th = np.asarray(Th)[:m]
                    th = np.asarray(th)[:m] if return_theta else None
                    ph = np.asarray(ph)[:m] if return_phi else None
                bar.update(m)
                yield PathChunk(start, Th, th, ph)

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
        Theta = np.empty(shape)
        theta = np.empty(shape) if return_theta else None
        phi = np.empty(shape) if return_phi else None
        for ch in self.chunks(
            params,
            s_arr,
            n,
            seed=seed,
            return_theta=return_theta,
            return_phi=return_phi,
            progress=progress,
        ):
            stop = ch.start + ch.n_paths
            Theta[ch.start : stop] = ch.Theta
            if theta is not None:
                theta[ch.start : stop] = ch.theta
            if phi is not None:
                phi[ch.start : stop] = ch.phi
        return SDEPaths(s=s_arr, Theta=Theta, theta=theta, phi=phi, diagnostics=diag)


def linear_step_map(p: ModelParams, h: float, solver: str = "shark"):
    """One step of the diffrax solver on the linear model (b = 0) as matrices.

    For b = 0 the SDE is linear with additive noise, so one step of ShARK/SRA1 is exactly
    y1 = M y0 + N xi with y = (theta, phi, I) and xi = (W_1, W_2, H_1, H_2) (Brownian
    increments and space-time Levy areas, independent, variances h, h, h/12, h/12).  M and N
    are read off by applying the real `solver.step` to basis vectors (a deterministic
    control path).  Returns (M[3, 3], N[3, 4]).
    """
    if p.b != 0.0:
        raise ValueError("linear_step_map: needs b = 0 (linear model)")
    with _float64_scope():
        return _linear_step_map_x64(p, h, solver)


def _linear_step_map_x64(p: ModelParams, h: float, solver: str):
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


def scheme_theta2(
    p: ModelParams, s: Sequence[float] | np.ndarray, dt: float, solver: str = "shark"
) -> np.ndarray:
    """Exact <Theta^2>(s) of the diffrax scheme (b = 0) on the grid `simulate_paths` uses.

    Covariance recursion Sigma <- M Sigma M^T + N diag(h, h, h/12, h/12) N^T from
    `linear_step_map` (no Monte Carlo error): the scheme's bias against `Thvar` is
    then exactly `scheme_theta2(...) - mean_angle_variance(...)`.
    """
    s_arr = check_lengths(s)
    n_steps, h = interval_steps(s_arr, float(dt), exact_linear=False)
    sig = np.diag([p.sigma0_2, p.phi0_var, 0.0])
    out = np.empty(len(s_arr))
    maps: dict[float, tuple] = {}
    for k in range(len(s_arr)):
        if n_steps[k] > 0:
            hk = float(h[k])
            if hk not in maps:
                M, N = linear_step_map(p, hk, solver)
                maps[hk] = (M, N @ np.diag([hk, hk, hk / 12, hk / 12]) @ N.T)
            M, Q = maps[hk]
            for _ in range(int(n_steps[k])):
                sig = M @ sig @ M.T + Q
        out[k] = sig[2, 2] / s_arr[k] ** 2 if s_arr[k] > 0 else sig[0, 0]
    return out


# ---------------------------------------------------------------------------------------------
# public entry point
