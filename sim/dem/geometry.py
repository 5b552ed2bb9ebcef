"""The rough base and the cloud of a pour, generated here (not by LAMMPS).

- **Base**: fixed spheres of diameter 1 at z = 1/2 (touching the floor z = 0), placed by
  random sequential adsorption at area coverage `base_coverage`: the simulator's own
  `sim.random_base`, so DEM and simulator packings grow on the same kind of base.
- **Cloud**: the mobile spheres on a jittered simple cubic lattice of spacing
  ``a = (pi / (6 phi))^(1/3)`` (phi: the protocol's cloud fraction), with
  ``floor(L / a)`` sites per periodic side (spacing ``L / floor(L / a) >= a``). The
  layers are filled from the bottom, the top one partly (sites drawn at random); each
  coordinate is jittered uniformly by ``+- (s - 1) / 2 * 0.9`` where s is the smallest
  spacing, so two spheres never overlap. The lowest centres sit ``gap + 1/2`` above the
  base tops (z = 1).
"""

from __future__ import annotations

import math

import numpy as np

from ..engine.deposit import random_base
from .config import PourConfig

__all__ = ["cloud", "rough_base"]


def rough_base(config: PourConfig) -> np.ndarray:
    """Centres ``(M, 3)`` of the fixed base spheres (module docstring)."""
    return random_base(config.lx, config.ly, coverage=config.base_coverage, seed=[config.seed, 1])


def cloud(config: PourConfig) -> np.ndarray:
    """Centres ``(n, 3)`` of the mobile spheres before the fall (module docstring)."""
    prot = config.protocol_params
    a = (math.pi / (6.0 * prot.cloud_fraction)) ** (1.0 / 3.0)
    nx = max(1, int(config.lx // a))
    ny = max(1, int(config.ly // a))
    sx, sy = config.lx / nx, config.ly / ny
    spacing = min(sx, sy, a)
    if spacing <= 1.0:
        raise ValueError(f"cloud: lattice spacing {spacing:.3f} <= 1 diameter (cloud too dense)")
    jitter = 0.45 * (spacing - 1.0)
    per_layer = nx * ny
    n_layers = -(-config.n // per_layer)
    rng = np.random.default_rng([config.seed, 2])
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    ix, iy = ix.ravel(), iy.ravel()
    rows = []
    for k in range(n_layers):
        take = min(per_layer, config.n - k * per_layer)
        sel = np.sort(rng.permutation(per_layer)[:take]) if take < per_layer else np.arange(take)
        rows.append(np.column_stack([ix[sel] * sx, iy[sel] * sy, np.full(take, k * a)]))
    pts = np.vstack(rows)
    pts += rng.uniform(-jitter, jitter, size=pts.shape)
    pts[:, 0] = np.mod(pts[:, 0] + 0.5 * sx, config.lx)
    pts[:, 1] = np.mod(pts[:, 1] + 0.5 * sy, config.ly)
    pts[:, 2] += 1.0 + prot.gap + 0.5 + jitter
    return pts
