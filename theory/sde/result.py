"""What the SDE engines return: the paths (`SDEPaths`), chunks of them (`PathChunk`), and
the engine's diagnostics (`EngineDiagnostics`: the grid it stepped on, its settings)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["EngineDiagnostics", "PathChunk", "SDEPaths"]


@dataclass(frozen=True)
class EngineDiagnostics:
    """How an ensemble was computed.

    - `method`: "fast" or "diffrax"; `solver`, `batch`: the diffrax solver and batching
      (None for the fast engine).
    - `dt`, `seed`, `chunk_size`, `workers` (threads of the fast engine; None for diffrax).
    - `n_chunks`: chunks the ensemble was cut into (results depend on seed and chunk_size).
    - `grid_steps`, `grid_h`: per interval between requested lengths, the number of steps
      and their size (one exact step per interval for the fast engine at b = 0).
    """

    method: str
    dt: float
    seed: int
    chunk_size: int
    n_chunks: int
    grid_steps: tuple[int, ...]
    grid_h: tuple[float, ...]
    workers: int | None = None
    solver: str | None = None
    batch: str | None = None

    @property
    def total_steps(self) -> int:
        """Steps one path takes."""
        return int(sum(self.grid_steps))

    def as_meta(self) -> dict[str, Any]:
        """The diagnostics as the plain dict `SDEPaths.meta` has always held."""
        meta: dict[str, Any] = {"grid_steps": list(self.grid_steps), "grid_h": list(self.grid_h)}
        if self.method == "diffrax":
            meta.update({"solver": self.solver, "batch": self.batch})
        meta.update(
            {"method": self.method, "dt": self.dt, "seed": self.seed, "chunk_size": self.chunk_size}
        )
        return meta


@dataclass(frozen=True)
class PathChunk:
    """Paths `start` .. `start + len(Theta)` of an ensemble (arrays (n, len(s)))."""

    start: int
    Theta: np.ndarray
    theta: np.ndarray | None = None
    phi: np.ndarray | None = None

    @property
    def n_paths(self) -> int:
        return int(self.Theta.shape[0])


@dataclass(frozen=True)
class SDEPaths:
    """Result of `simulate_paths` / `Engine.simulate`: arrays of shape (n_paths, len(s)).

    Mapping-style access works too (`res["Theta"]`).  `theta` and `phi` are `None`
    unless requested.  `diagnostics` says how it was computed; `meta` is the same as a
    dict (method, dt, seed, chunk_size and the grid).
    """

    s: np.ndarray
    Theta: np.ndarray
    theta: np.ndarray | None = None
    phi: np.ndarray | None = None
    diagnostics: EngineDiagnostics | None = None

    @property
    def meta(self) -> dict[str, Any]:
        return {} if self.diagnostics is None else self.diagnostics.as_meta()

    def __getitem__(self, key: str) -> Any:
        if key not in ("s", "Theta", "theta", "phi", "meta", "diagnostics"):
            raise KeyError(key)
        return getattr(self, key)

    def keys(self) -> list[str]:
        return [k for k in ("s", "Theta", "theta", "phi") if getattr(self, k) is not None]

    @property
    def n_paths(self) -> int:
        return int(self.Theta.shape[0])
