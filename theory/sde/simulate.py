"""`simulate_paths`: the one-call entry point, mapping its keywords to an engine object."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..params import ModelParams
from .diffrax_engine import DiffraxEngine
from .fast import FastEngine
from .result import SDEPaths

__all__ = ["Engine", "make_engine", "simulate_paths"]

Engine = FastEngine | DiffraxEngine


def make_engine(
    method: str = "fast",
    *,
    dt: float | None = None,
    chunk_size: int | None = None,
    workers: int | None = None,
    solver: str | None = None,
    diffrax_batch: str | None = None,
) -> Engine:
    """The engine object for `simulate_paths`'s keywords (None: the engine's default).

    `workers` applies to the fast engine only, `solver` and `diffrax_batch` to diffrax
    only; giving one to the other engine is refused (`ValueError` naming it).
    """
    opts = {} if dt is None else {"dt": dt}
    if chunk_size is not None:
        opts["chunk_size"] = chunk_size
    if method == "fast":
        if solver not in (None, "shark") or diffrax_batch not in (None, "batched"):
            raise ValueError(
                "simulate_paths: solver / diffrax_batch apply to method='diffrax' only"
            )
        return FastEngine(**opts, workers=workers)
    if method == "diffrax":
        if workers is not None:
            raise ValueError("simulate_paths: workers applies to method='fast' only")
        return DiffraxEngine(**opts, solver=solver or "shark", batch=diffrax_batch or "batched")
    raise ValueError(f"simulate_paths: method must be 'fast' or 'diffrax', got {method!r}")


def simulate_paths(
    params: ModelParams,
    s: Sequence[float] | np.ndarray | float,
    n_paths: int,
    *,
    seed: int,
    method: str | None = None,
    dt: float | None = None,
    return_theta: bool = False,
    return_phi: bool = False,
    chunk_size: int | None = None,
    progress: bool | None = None,
    workers: int | None = None,
    solver: str | None = None,
    diffrax_batch: str | None = None,
    engine: Engine | None = None,
) -> SDEPaths:
    """Simulate `n_paths` independent paths of `cou1`/`cou2` and return Theta(s) (`Thdef`).

    **Arguments:**

    - `params`: a `ModelParams`.
    - `s`: non-decreasing lengths s >= 0 at which to record (every s is a grid point).
      At s = 0, Theta is theta_0.
    - `n_paths`: number of paths (>= 1).
    - `seed`: integer seed; the result depends only on (seed, method, dt, chunk_size).
    - `engine`: a `FastEngine` or `DiffraxEngine`; or else the engine is built from
      `method` (`"fast"`, the default, or `"diffrax"`), `dt` (default 0.01),
      `chunk_size` (default 2^16 fast, 2^14 diffrax), `workers` (fast: threads, default
      the CPUs; does not change results), `solver` (`"shark"` default or `"sra1"`) and
      `diffrax_batch` (`"batched"` default or `"vmap"`) -- see `theory.sde`.  Giving an
      engine and any of these is refused.
    - `return_theta`, `return_phi`: also return theta(s), phi(s).
    - `progress`: show a tqdm bar (`None`: only on a terminal).

    Returns an `SDEPaths` with `Theta` of shape (n_paths, len(s)) (and `theta`, `phi`),
    and the engine's `diagnostics`.

    Reference: Mehta, Barker & Luck (2004), eqs. `cou1`, `cou2`, `white`, `Thdef`; for b = 0
    the exact law is Gaussian with the variance `Thvar`.
    """
    options = {
        "method": method,
        "dt": dt,
        "chunk_size": chunk_size,
        "workers": workers,
        "solver": solver,
        "diffrax_batch": diffrax_batch,
    }
    if engine is None:
        engine = make_engine(
            method or "fast", **{k: v for k, v in options.items() if k != "method"}
        )
    else:
        if not isinstance(engine, FastEngine | DiffraxEngine):
            raise TypeError(
                "simulate_paths: engine must be a FastEngine or DiffraxEngine, "
                f"got {type(engine).__name__}"
            )
        given = [k for k, v in options.items() if v is not None]
        if given:
            raise ValueError(
                f"simulate_paths: give either engine= or {', '.join(given)}, not both "
                "(the engine holds its settings)"
            )
    if not isinstance(params, ModelParams):
        raise TypeError(
            f"simulate_paths: params must be a ModelParams, got {type(params).__name__}"
        )
    return engine.simulate(
        params,
        s,
        n_paths,
        seed=seed,
        return_theta=return_theta,
        return_phi=return_phi,
        progress=progress,
    )
