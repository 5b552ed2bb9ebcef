"""Ensembles of the coupled theta-phi SDEs (`cou1`, `cou2`, `white`) and the mean angle (`Thdef`).

    dtheta = (-a theta - b phi^2) ds + Delta_1 sqrt(2) dW_1          (cou1)
    dphi   = -c phi ds              + Delta_2 sqrt(2) dW_2          (cou2)
    dI     = theta ds,   Theta(s) = I(s) / s                         (Thdef)

theta_0 ~ N(0, sigma_0^2), phi_0 ~ N(0, phi0_var), I(0) = 0; at s = 0, Theta is defined
as theta_0 (the limit of I(s)/s).

Two engines, frozen and validated objects with the same interface -- `simulate(params, s,
n_paths, seed=...) -> SDEPaths`, `chunks(...)` (the same paths chunk by chunk, for
accumulating statistics in bounded memory) and `diagnostics(...)` (the grid and settings,
an `EngineDiagnostics`):

- `FastEngine(dt=, chunk_size=, workers=)` (`theory.sde.fast`): numba, exact in
  distribution for b = 0 at any dt, weak order 2 for b != 0 (exact transitions from
  `theory.sde.transitions`, kernels in `theory.sde.kernels`);
- `DiffraxEngine(solver="shark" | "sra1", dt=, chunk_size=, batch=)`
  (`theory.sde.diffrax_engine`): diffrax, float64 in a scoped `jax.enable_x64`.

Both step on the grid of `theory.sde.grid` (every requested s is a grid point).
`simulate_paths(params, s, n_paths, seed=..., method="fast" | "diffrax", ...)` maps its
keywords to an engine (`theory.sde.simulate`), or takes `engine=` directly.
"""

from .diffrax_engine import SOLVERS as SOLVERS
from .diffrax_engine import DiffraxEngine as DiffraxEngine
from .fast import FastEngine as FastEngine
from .grid import MAX_STEPS_PER_PATH as MAX_STEPS_PER_PATH
from .result import EngineDiagnostics as EngineDiagnostics
from .result import PathChunk as PathChunk
from .result import SDEPaths as SDEPaths
from .simulate import Engine as Engine
from .simulate import make_engine as make_engine
from .simulate import simulate_paths as simulate_paths
