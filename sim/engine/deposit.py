"""The initial deposit: a rough disordered base and a sequential drop-and-roll deposit.

**Base** (``base="random"``): random sequential adsorption of fixed unit spheres with
centres on the plane ``z = 1/2`` (resting on the floor ``z = 0``), periodic in x and y,
up to the areal coverage ``base_coverage`` (fraction of the floor covered by the
spheres' equatorial disks, ``n_b pi / 4 / (Lx Ly)``; default 0.5, below the RSA
jamming limit 0.547) or until ``2000 n_b`` consecutive attempts fail (small cells
can jam a little below the target). Holes between base
spheres may let a sphere reach the floor; it then rests on the floor alone (supports
``(FLOOR, -1, -1)``). ``base`` may also be an ``(M, 2)`` or ``(M, 3)`` array of base
centres (z defaults to 1/2), or ``"none"`` (a flat floor only).

**Deposit**: mobile spheres are added one at a time at a uniformly random (x, y); each
is placed at the exact height of its first contact on a vertical fall and then rolls
(on one, then two spheres) until it is stable (`sim.engine.drop_and_roll.sequential_deposit`).
Only spheres already at rest are present, so no mutual stabilisation can form.
"""

# numba kernels draw from numba's own generator (legacy np.random API inside @njit), seeded
# explicitly from a numpy SeedSequence per stage:
# ruff: noqa: NPY002

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from ..packing import NO_SUPPORT, Packing
from . import drop_and_roll as dr
from .cells import build_cells, check_memory, grid_cells, make_grid, min_image
from .invariants import check_packing
from .restructure import _STABILITY, _fit_step, _seeds

__all__ = ["deposit", "random_base"]


@njit(cache=True)
def _rsa(lx, ly, target, max_fail, seed):
    np.random.seed(seed)
    xy = np.empty((target, 2))
    hx = 0.5 * lx
    hy = 0.5 * ly
    n = 0
    fails = 0
    while n < target and fails < max_fail:
        x = lx * np.random.random()
        y = ly * np.random.random()
        ok = True
        for k in range(n):
            dx = min_image(x - xy[k, 0], hx, lx)
            dy = min_image(y - xy[k, 1], hy, ly)
            if dx * dx + dy * dy < 1.0:
                ok = False
                break
        if ok:
            xy[n, 0] = x
            xy[n, 1] = y
            n += 1
            fails = 0
        else:
            fails += 1
    return xy[:n].copy()


def random_base(lx: float, ly: float, *, coverage: float = 0.5, seed: Any) -> np.ndarray:
    """Centres ``(M, 3)`` of a random sequential adsorption base at ``z = 1/2`` (see the
    module docstring)."""
    coverage = float(coverage)
    if not (0.0 < coverage < 0.547):
        raise ValueError(f"base_coverage must be in (0, 0.547) (RSA jamming), got {coverage}")
    target = int(round(coverage * lx * ly / (math.pi / 4.0)))
    (s,) = _seeds(seed, 1)
    xy = _rsa(float(lx), float(ly), target, 2000 * max(target, 1), s)
    return np.column_stack([xy, np.full(len(xy), 0.5)])


def deposit(
    n: int,
    *,
    lx: float,
    ly: float,
    seed: Any,
    base: str | np.ndarray = "random",
    base_coverage: float = 0.5,
    stability: str = "triangle",
    contact_tol: float = 1e-6,
    step: float = 0.5,
    max_turns: int = 100000,
    check: bool = False,
) -> Packing:
    """A rough base plus ``n`` mobile spheres deposited one at a time (module docstring).

    **Arguments:**

    - `n`: number of mobile spheres (>= 0).
    - `lx`, `ly`: periodic cell (each >= 3.15 d; `step` is capped at
      ``min(lx, ly) / 3 - 1 - contact_tol`` for the cell lists).
    - `seed`: anything `numpy.random.SeedSequence` accepts.
    - `base`: ``"random"`` (RSA at `base_coverage`), ``"none"``, or an array of centres.
    - `stability`: ``"triangle"`` (the paper) or ``"cone"`` (force balance).
    - `contact_tol`: contact gap tolerance; `step`: largest roll per turn; `max_turns`:
      turn budget per sphere (spheres over budget are kept, ``stable = False``).
    - `check`: run `sim.check_packing` and raise on a violation.

    Returns a `Packing` with base spheres first (``is_base``), then the mobile spheres in
    deposition order.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"deposit: n must be a non-negative integer, got {n!r}")
    for name, v in (("lx", lx), ("ly", ly)):
        if not (
            isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(v) and v > 0
        ):
            raise ValueError(f"deposit: {name} must be a positive length, got {v!r}")
    if stability not in _STABILITY:
        raise ValueError(
            f"deposit: stability must be one of {sorted(_STABILITY)}, got {stability!r}"
        )
    if not (0.0 < step <= 1.0):
        raise ValueError(f"deposit: step must be in (0, 1], got {step}")
    if not (0.0 <= contact_tol <= 1e-3):
        raise ValueError(f"deposit: contact_tol must be in [0, 1e-3], got {contact_tol}")
    lx = float(lx)
    ly = float(ly)
    step = _fit_step(step, lx, ly, contact_tol, "deposit")
    height = 0.5 + n / (lx * ly * 0.5 / (math.pi / 6.0))
    grid_top = 1.3 * height + 3.0
    # refuse what cannot fit in memory before allocating anything (base at most RSA jamming)
    n_base_max = int(0.547 * lx * ly / (math.pi / 4.0)) + 1 if isinstance(base, str) else 0
    check_memory(
        int(n) + n_base_max,
        grid_cells(lx, ly, 0.0, grid_top, 1.0 + step + contact_tol + 1e-9),
        "deposit",
    )
    s_base, s_xy, s_eng = _seeds(seed, 3)
    if isinstance(base, str):
        if base == "random":
            bpts = random_base(lx, ly, coverage=base_coverage, seed=s_base)
        elif base == "none":
            bpts = np.zeros((0, 3))
        else:
            raise ValueError(f"deposit: base must be 'random', 'none' or an array, got {base!r}")
    else:
        bpts = np.array(base, dtype=np.float64)
        if bpts.ndim != 2 or bpts.shape[1] not in (2, 3):
            raise ValueError(
                f"deposit: a base array must have shape (M, 2) or (M, 3), got {bpts.shape}"
            )
        if bpts.shape[1] == 2:
            bpts = np.column_stack([bpts, np.full(len(bpts), 0.5)])
        if np.any(bpts[:, 2] < 0.5):
            raise ValueError("deposit: base centres must have z >= 1/2 (above the floor)")
        bpts[:, 0] = np.mod(bpts[:, 0], lx)
        bpts[:, 1] = np.mod(bpts[:, 1], ly)
    nb = len(bpts)
    ntot = nb + int(n)
    pos = np.zeros((ntot, 3))
    pos[:nb] = bpts
    is_base = np.zeros(ntot, dtype=bool)
    is_base[:nb] = True
    stable = np.array(is_base)
    sup = np.full((ntot, 3), NO_SUPPORT, dtype=np.int64)
    present = np.array(is_base)
    gi, gf = make_grid(lx, ly, 0.0, grid_top, 1.0 + step + contact_tol + 1e-9)
    cl = build_cells(pos, present, gi, gf)
    rng = np.random.default_rng(s_xy)
    xy = rng.random((int(n), 2)) * np.array([lx, ly])
    counters = np.zeros(dr.N_COUNTERS, dtype=np.int64)
    dr.sequential_deposit(
        pos,
        is_base,
        stable,
        sup,
        present,
        cl,
        xy,
        nb,
        step,
        contact_tol,
        _STABILITY[stability],
        max_turns,
        s_eng,
        counters,
    )
    if counters[dr.C_OVERFLOW]:
        raise RuntimeError(f"deposit: neighbour buffer overflow ({counters[dr.C_OVERFLOW]} times)")
    out = Packing(
        points=pos,
        box=[lx, ly, float(pos[:, 2].max()) + 0.5 if ntot else 1.0, 0, 0, 0],
        supports=sup,
        is_base=is_base,
        stable=stable,
    )
    if check:
        check_packing(out, contact_tol=contact_tol, criterion=stability).raise_if_failed("deposit")
    return out
