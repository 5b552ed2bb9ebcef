"""One restructuring cycle ("shake"): dilation, Monte Carlo compression in gravity,
collective drop and roll (the paper's section "Simulation details"; ALGORITHMS.md
section 1).

1. **Dilation**: every mobile centre ``z -> z_base + (1 + A)(z - z_base)`` with
   ``z_base`` the highest base centre (1/2 on a flat floor without base), then, in a
   random order, a random horizontal displacement uniform in
   ``[-h, h] x [-h, h]``; a displacement that overlaps is halved up to
   ``dilation_shrinks`` times, then rejected.
2. **Monte Carlo compression**: ``mc_sweeps`` sweeps of ``N_mobile`` trial moves each
   (sphere chosen at random); a trial displaces the sphere uniformly in a cube of side
   ``mc_delta``, is rejected on overlap with any sphere or the floor, and accepted with
   probability ``min(1, exp(-dz / T))``. Optional early stop (``mc_stop_window``): after
   each window of sweeps, stop if the mean mobile height fell by less than
   ``mc_stop_tol`` (`sim.engine.compression.mc_compress`).
3. **Collective drop and roll** (`sim.engine.drop_and_roll.collective_drop`): rounds in order
   of increasing height; every unstable sphere takes one step of at most ``drop_step``
   along its path of steepest descent against the current positions of all others.

All randomness comes from ``numpy.random.SeedSequence(seed)``: one child seed per
stage, so a cycle is reproducible bit for bit (the MC draws from an inline
xoshiro256** stream seeded from its child, `sim.engine.streams`; the dilation and the
drop and roll from numba's generator). Everything runs on one thread except the MC of
packings with more than ``mc_block`` mobile spheres, whose tiles draw from streams of
their own (`sim.engine.domains`): no result depends on the thread count. The MC and
the drop and roll work on the spheres renumbered for memory locality at large N (the
MC by cell or tile, the drop and roll by height); the draws, the neighbour orders and the
float operations are those of the original numbering, so the result does not depend on
it.

The input must be a hard-sphere packing (`check_hard_spheres`: no overlap beyond 1e-9 d,
no centre below the floor; `OverlapError` otherwise), and the cell lists must fit in
memory (`sim.engine.cells.check_memory`; `SystemSizeError` otherwise).
"""

# numba kernels draw from numba's own generator (legacy np.random API inside @njit), seeded
# explicitly from a numpy SeedSequence per stage:
# ruff: noqa: NPY002

from __future__ import annotations

import dataclasses
import json
import math
import time
from typing import Any

import numpy as np
from numba import njit

from ..packing import NO_SUPPORT, Packing
from . import drop_and_roll as dr
from .cells import (
    build_cells,
    build_cells_in_order,
    cell_update,
    check_memory,
    grid_cells,
    make_grid,
    overlaps_any,
    worst_overlap,
    wrap_coord,
)
from .compression import MC_SKIN, mc_compress
from .invariants import OverlapError, check_packing

__all__ = ["RestructureParams", "CycleInfo", "restructure", "check_hard_spheres"]

#: Largest shaking amplitude: A = 10 already dilates the packing elevenfold in height.
MAX_AMPLITUDE = 10.0
#: Overlap (in diameters) beyond which an input packing is refused (`check_packing`'s
#: default tolerance: the simulator's own moves leave at most 1e-10).
INPUT_OVERLAP_TOL = 1e-9

_STABILITY = {"cone": dr.CRIT_CONE, "triangle": dr.CRIT_TRIANGLE}
_DROP_ORDERS = ("collective", "one_at_a_time")


@dataclasses.dataclass(frozen=True)
class RestructureParams:
    """Every knob of a restructuring cycle (validated at construction).

    **Arguments:**

    - `amplitude`: shaking amplitude A of the dilation ``z -> z_b + (1 + A)(z - z_b)``,
      ``0 < A <= 10`` (A = 0 does not shake: no cycle could change the packing's
      structure; A = 10 already dilates it elevenfold). This is the one validator of A
      from the command line to the kernel. The paper does not give its values; A mainly
      sets the steady-state Phi (the feasibility study: A = 0.1 -> 0.575, 0.3 -> 0.55, 0.5 -> 0.54).
    - `horizontal_amplitude`: half-width h of the uniform random horizontal
      displacement; ``None`` means ``h = A / 2`` (a choice: the paper only says the
      horizontal moves accompany the dilation).
    - `dilation_shrinks`: how many times an overlapping horizontal move is halved
      before it is rejected.
    - `mc_temperature`: T of the Metropolis acceptance ``min(1, exp(-dz / T))`` (> 0).
    - `mc_delta`: side of the cube of trial displacements (> 0).
    - `mc_sweeps`: maximum number of MC sweeps (``N_mobile`` trials each, ``>= 0``).
    - `mc_stop_window`, `mc_stop_tol`: stop the MC early when the mean mobile height
      falls by less than `mc_stop_tol` over `mc_stop_window` sweeps (0 disables).
    - `mc_block`: how the MC picks its trial spheres. With ``N_mobile <= mc_block`` (the
      default 8192 covers the paper's N = 2200), every trial picks a mobile sphere
      uniformly at random; with two threads or more a second thread draws the trials
      of the next block of sweeps and applies their Metropolis test, which depend on
      the random stream alone, while the first runs the geometry (the same trials,
      bit for bit; `sim.engine.compression`, "Trials drawn ahead"). Larger packings
      run their trials on checkerboard tiles of at most about ``min(mc_block,
      mc_tile_size)`` spheres (`sim.engine.domains`): every trial is still a
      single-sphere Metropolis move, restricted to its sphere's tile (the tiling shifts
      at random every `mc_tile_sweeps` sweeps, so the chain keeps the Boltzmann law and
      crosses every boundary), and each sphere gets one trial per sweep in expectation; the order of
      the trials changes and trials leaving their tile are lost
      (`CycleInfo.mc_boundary_rejections`; 0.5 % of them at 10^5 spheres). The tiles
      of one colour run on several threads (`restructure`'s ``threads``) with the same
      result whatever their number. A box too narrow for tiles (the paper's 10 x 10 d
      cell) is cut into slabs of whole cell layers instead: at N = 2200,
      ``mc_block = 1024`` gives 4 slabs, and two threads then run the MC of a cycle in
      ~0.65-0.8 x the time of the uniform choice (a chain other than the default's, the
      same in law; 0.35 % of trials lost at the slabs' faces).
    - `mc_tile_sweeps`: sweeps per draw of the tiling (``>= 1``; only with tiles). Each
      tile runs this many sweeps' worth of trials before the next tile, so the rows it
      loads serve that many trials per sphere while they are in cache (the default 10
      about halves the MC's time at N = 10^5; `sim.engine.domains`). The chain keeps the
      Boltzmann law and the steady state (tests/sim/engine/test_mc_stream.py). Packings
      of at most `mc_block` mobile spheres do not use it.
    - `mc_tile_size`: the MC's tiles hold at most about ``min(mc_block, mc_tile_size)``
      spheres (``>= 1``; only with tiles). A tile's rows (~250 bytes a sphere) then stay
      in a core's own cache while its trials run: at N = 10^5, tiles of ~1024 spheres
      (10 x 10 tiles) made the MC of a cycle 1.4 x faster on one thread and 1.65 x on two
      than tiles of ~8192 (4 x 4), for 0.5 % of trials lost at tile boundaries instead
      of 0.2 %. Packings of at most `mc_block` mobile spheres do not use it.
    - `drop_step`: largest move of one sphere in one round of the drop and roll
      (arc length; > 0). Moves also stop at every event, so Z and the bridge fraction
      barely depend on it (ALGORITHMS.md section 5). Capped at
      ``min(Lx, Ly) / 3 - 1 - contact_tol`` (cell lists need three cells per side).
    - `contact_tol`: gap below which two spheres (or a sphere and the floor) are in
      contact during the drop and roll (>= 0).
    - `max_rounds`: step budget of the drop and roll; spheres still unstable after it
      are kept with ``stable = False`` and counted.
    - `stability`: ``"triangle"`` (the paper: a sphere rolling on two that makes a
      third contact stops when its centre projects inside the triangle of the three
      supports; force-balanced spheres are stable too) or ``"cone"`` (stable only when
      the weight is held by non-negative normal forces). In practice the two differ for
      ~0.2 % of spheres (see `CycleInfo.n_triangle_only`).
    - `drop_order`: ``"collective"`` (one step per unstable sphere per round: moving
      spheres support each other, which makes bridges) or ``"one_at_a_time"`` (each
      unstable sphere, in height order, is run to rest before the next; a diagnostic
      variant).
    - `max_turns_each`: turn budget per sphere per round in ``"one_at_a_time"`` mode.
    - `turns_per_round`: the collectivity of the ``"collective"`` drop and roll: turns
      (steps of at most `drop_step`) each unstable sphere takes per round before the
      next sphere moves (1, the default: the collective rule; larger k moves towards
      ``"one_at_a_time"``, which runs each sphere to rest). Only for ``"collective"``.
    """

    amplitude: float = 0.3
    horizontal_amplitude: float | None = None
    dilation_shrinks: int = 4
    mc_temperature: float = 0.02
    mc_delta: float = 0.1
    mc_sweeps: int = 300
    mc_stop_window: int = 0
    mc_stop_tol: float = 1e-4
    mc_block: int = 8192
    mc_tile_sweeps: int = 10
    mc_tile_size: int = 1024
    drop_step: float = 0.05
    contact_tol: float = 1e-6
    max_rounds: int = 20000
    stability: str = "triangle"
    drop_order: str = "collective"
    max_turns_each: int = 100000
    turns_per_round: int = 1

    def __post_init__(self) -> None:
        def num(name: str, lo: float, strict: bool) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"RestructureParams.{name} must be a number, got {v!r}")
            v = float(v)
            if not math.isfinite(v) or (v <= lo if strict else v < lo):
                op = ">" if strict else ">="
                raise ValueError(f"RestructureParams.{name} must be finite and {op} {lo}, got {v}")

        def integer(name: str, lo: int) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"RestructureParams.{name} must be an integer >= {lo}, got {v!r}")

        num("amplitude", 0.0, True)
        if self.amplitude > MAX_AMPLITUDE:
            raise ValueError(
                f"RestructureParams.amplitude must be <= {MAX_AMPLITUDE} (A dilates the "
                f"packing (1 + A)-fold in height), got {self.amplitude}"
            )
        if self.horizontal_amplitude is not None:
            num("horizontal_amplitude", 0.0, False)
        integer("dilation_shrinks", 0)
        num("mc_temperature", 0.0, True)
        num("mc_delta", 0.0, True)
        integer("mc_sweeps", 0)
        integer("mc_stop_window", 0)
        num("mc_stop_tol", 0.0, False)
        integer("mc_block", 1)
        integer("mc_tile_sweeps", 1)
        integer("mc_tile_size", 1)
        num("drop_step", 0.0, True)
        num("contact_tol", 0.0, False)
        integer("max_rounds", 1)
        integer("max_turns_each", 1)
        integer("turns_per_round", 1)
        if self.mc_delta > 1.0:
            raise ValueError(f"RestructureParams.mc_delta must be <= 1, got {self.mc_delta}")
        if self.drop_step > 1.0:
            raise ValueError(f"RestructureParams.drop_step must be <= 1, got {self.drop_step}")
        if self.contact_tol > 1e-3:
            raise ValueError(
                f"RestructureParams.contact_tol must be <= 1e-3 d, got {self.contact_tol}"
            )
        if self.stability not in _STABILITY:
            raise ValueError(
                f"RestructureParams.stability must be one of {sorted(_STABILITY)}, "
                f"got {self.stability!r}"
            )
        if self.drop_order not in _DROP_ORDERS:
            raise ValueError(
                f"RestructureParams.drop_order must be one of {_DROP_ORDERS}, "
                f"got {self.drop_order!r}"
            )
        if self.turns_per_round != 1 and self.drop_order != "collective":
            raise ValueError(
                "RestructureParams.turns_per_round applies to drop_order='collective' only "
                f"('one_at_a_time' runs each sphere to rest), got {self.turns_per_round} "
                f"with drop_order={self.drop_order!r}"
            )

    @property
    def horizontal(self) -> float:
        """The horizontal half-width actually used (``A / 2`` when not set)."""
        if self.horizontal_amplitude is None:
            return 0.5 * float(self.amplitude)
        return float(self.horizontal_amplitude)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict of every field."""
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any] | str) -> RestructureParams:
        """Inverse of `to_dict` (also accepts its JSON string); unknown keys raise."""
        if isinstance(data, (str, bytes)):
            data = json.loads(data)
        if not isinstance(data, dict):
            raise ValueError(f"RestructureParams.from_dict: expected a dict, got {type(data)}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"RestructureParams.from_dict: unknown field(s) {unknown}")
        return cls(**data)


@dataclasses.dataclass(frozen=True)
class CycleInfo:
    """Diagnostics of one cycle (`restructure(..., return_info=True)`).

    - `n_unstable`: mobile spheres not stabilised within the step budget.
    - `rounds`: drop-and-roll rounds used (``max_rounds`` means the budget ran out).
    - `t_dilation`, `t_compression`, `t_drop`: wall-clock seconds of the stages.
    - `horizontal_acceptance`: accepted (possibly shrunk) horizontal moves / mobile.
    - `mc_acceptance`: accepted / attempted MC trials; `mc_sweeps_done`.
    - `n_guard`, `n_nudges`, `n_stalled`, `n_triangle_only`, `n_final_invalid`,
      `n_turns`: engine counters (`sim.drop_and_roll`): overlap-guard bisections,
      degeneracy nudges, zero-length moves, stabilisations by the triangle rule that
      force balance would reject, triplets that failed the final check, turns taken.
    - `mc_boundary_rejections`: MC trials rejected for leaving their tile (only with more
      than `RestructureParams.mc_block` mobile spheres, `sim.engine.domains`).
    """

    n_unstable: int
    rounds: int
    t_dilation: float
    t_compression: float
    t_drop: float
    horizontal_acceptance: float
    mc_acceptance: float
    mc_sweeps_done: int
    n_guard: int
    n_nudges: int
    n_stalled: int
    n_triangle_only: int
    n_final_invalid: int
    n_turns: int
    mc_boundary_rejections: int = 0

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@njit(cache=True)
def _horizontal_moves(pos, order, cl, h, shrinks, seed):
    np.random.seed(seed)
    cells = np.empty(27, dtype=np.int64)
    lx = cl.gf[0]
    ly = cl.gf[1]
    acc = 0
    for o in range(order.shape[0]):
        i = order[o]
        dx = h * (2.0 * np.random.random() - 1.0)
        dy = h * (2.0 * np.random.random() - 1.0)
        for _k in range(shrinks + 1):
            x = wrap_coord(pos[i, 0] + dx, lx)
            y = wrap_coord(pos[i, 1] + dy, ly)
            if not overlaps_any(i, x, y, pos[i, 2], pos, cl, 1.0, cells):
                pos[i, 0] = x
                pos[i, 1] = y
                cell_update(i, pos, cl)
                acc += 1
                break
            dx *= 0.5
            dy *= 0.5
    return acc


def _seeds(seed: Any, k: int) -> list[int]:
    """``k`` independent 32-bit seeds from ``seed`` (an int, a sequence of ints, or a
    `numpy.random.SeedSequence`, which is copied, not advanced)."""
    if isinstance(seed, np.random.SeedSequence):
        ss = np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key)
    elif seed is None or isinstance(seed, (np.random.Generator, float, bool)):
        raise ValueError(f"seed must be an int, a sequence of ints or a SeedSequence, got {seed!r}")
    else:
        try:
            ss = np.random.SeedSequence(seed)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"invalid seed {seed!r}: {exc}") from None
    return [int(c.generate_state(1, dtype=np.uint32)[0]) for c in ss.spawn(k)]


def _fit_step(step: float, lx: float, ly: float, ctol: float, where: str) -> float:
    """The drop-and-roll step, capped so that the cell lists keep three cells of side
    ``1 + step + contact_tol`` across the narrower box side (a move must not reach past
    the neighbouring cells). Raises `ValueError` for boxes narrower than ~3.3 d."""
    cap = min(lx, ly) / 3.0 - 1.0 - ctol - 1e-6
    if cap < 0.05:
        raise ValueError(f"{where}: box {lx} x {ly} too small (each side must be >= 3.15 d)")
    return min(float(step), cap)


def _require_unit(packing: Packing, where: str) -> None:
    if not np.all(packing.diameters == 1.0):
        raise ValueError(f"{where}: the simulator supports unit diameters only")


def check_hard_spheres(
    pos: np.ndarray, lx: float, ly: float, where: str, tol: float = INPUT_OVERLAP_TOL
) -> None:
    """Refuse (`OverlapError`) unit spheres at wrapped centres ``pos`` that overlap by
    more than ``tol`` diameters or sit below the floor (centre below ``1/2 - tol``),
    naming the worst pair (or sphere). O(N) with a cell list of side 1."""
    z = pos[:, 2]
    below = np.flatnonzero(z < 0.5 - tol)
    if below.size:
        k = int(below[np.argmin(z[below])])
        raise OverlapError(
            f"{where}: {below.size} sphere(s) below the floor; sphere {k} has its centre at "
            f"z = {z[k]:.6g} < 1/2 (the floor is z = 0, diameters 1)"
        )
    if len(pos) < 2:
        return
    gi, gf = make_grid(lx, ly, float(z.min()) - 0.5, float(z.max()) + 1.0, 1.0 + 1e-9)
    cl = build_cells(pos, np.ones(len(pos), dtype=bool), gi, gf)
    i, j, d2, count = worst_overlap(pos, cl, (1.0 - tol) ** 2, np.empty(27, dtype=np.int64))
    if count:
        d = math.sqrt(d2)
        raise OverlapError(
            f"{where}: the input packing overlaps: {count} pair(s) closer than 1 - {tol:g} d; "
            f"the worst, spheres {i} and {j}, are {d:.6g} d apart (overlap {1.0 - d:.6g} d). "
            "Restructuring needs a hard-sphere packing (no overlaps)"
        )


def _cell_coords(pos: np.ndarray, gi: np.ndarray, gf: np.ndarray) -> tuple[np.ndarray, ...]:
    """Cell indices ``(ix, iy, iz)`` of every sphere on the grid ``(gi, gf)`` (clipped to
    the grid, as `sim.engine.cells.cell_index`)."""
    nx, ny, nz = (int(v) for v in gi)
    ix = np.clip((pos[:, 0] / gf[3]).astype(np.int64), 0, nx - 1)
    iy = np.clip((pos[:, 1] / gf[4]).astype(np.int64), 0, ny - 1)
    iz = np.clip(np.floor((pos[:, 2] - gf[2]) / gf[5]).astype(np.int64), 0, nz - 1)
    return ix, iy, iz


def _cell_order(pos: np.ndarray, gi: np.ndarray, gf: np.ndarray) -> np.ndarray:
    """Permutation sorting the spheres by their cell of the grid ``(gi, gf)`` (z
    fastest, as the cells are numbered)."""
    ix, iy, iz = _cell_coords(pos, gi, gf)
    return np.argsort((ix * int(gi[1]) + iy) * int(gi[2]) + iz, kind="stable")


def _tiled_order(pos: np.ndarray, gi: np.ndarray, gf: np.ndarray, per_tile: int) -> np.ndarray:
    """Permutation sorting the spheres by the MC's tiles of at most about ``per_tile``
    spheres (`sim.engine.domains.tile_layout`, unshifted), then by cell within a tile: a
    tile's spheres are close in memory (cell order alone makes strips one column wide)."""
    from .domains import _column_tiles, tile_layout

    tx, ty, tz = tile_layout(gi, len(pos), per_tile)
    ix, iy, iz = _cell_coords(pos, gi, gf)
    tile = _column_tiles(int(gi[0]), tx)[ix] * ty + _column_tiles(int(gi[1]), ty)[iy]
    tile = tile * tz + _column_tiles(int(gi[2]), tz)[iz]
    return np.lexsort(((ix * int(gi[1]) + iy) * int(gi[2]) + iz, tile))


def mc_order(
    pos: np.ndarray,
    gi: np.ndarray,
    gf: np.ndarray,
    n_mobile: int,
    block: int,
    tile_size: int | None = None,
) -> np.ndarray:
    """The order the MC compression runs its spheres in (neighbours close in memory):
    by cell (`_cell_order`), or, when its trials run on tiles (``n_mobile > block``,
    `RestructureParams.mc_block`), by its tiles of at most about ``min(block,
    tile_size)`` spheres (`_tiled_order`; ``tile_size`` None: ``block``). The result
    does not depend on it."""
    from .domains import tile_spheres

    if n_mobile > block:
        return _tiled_order(pos, gi, gf, tile_spheres(block, tile_size))
    return _cell_order(pos, gi, gf)


def _check_threads(threads: Any, name: str) -> int:
    """``threads`` as an int, or `ValueError` naming ``name`` unless it is an integer from
    1 to ``numba.config.NUMBA_NUM_THREADS`` (the cores, unless ``NUMBA_NUM_THREADS`` says
    otherwise)."""
    import numba

    top = int(numba.config.NUMBA_NUM_THREADS)
    if (
        isinstance(threads, bool)
        or not isinstance(threads, (int, np.integer))
        or not 1 <= threads <= top
    ):
        raise ValueError(f"{name} must be an integer from 1 to {top} (cores), got {threads!r}")
    return int(threads)


def mc_threads(threads: int | None = None) -> int:
    """The threads the MC runs on (its tiles, or a second thread drawing its trials
    ahead; `restructure`): ``threads`` if given (`_check_threads`), else
    numba's thread count (``NUMBA_NUM_THREADS``, `set_mc_threads`; all cores by
    default). Only packings of more than `RestructureParams.mc_block` mobile spheres
    have tiles; the result never depends on the thread count."""
    if threads is None:
        import numba

        return int(numba.get_num_threads())
    return _check_threads(threads, "restructure: threads")


def set_mc_threads(threads: int, name: str = "threads") -> None:
    """Set numba's thread count, which `mc_threads` (and so `restructure`) takes by
    default, to ``threads`` (`_check_threads`; ``name`` names it in the error)."""
    import numba

    numba.set_num_threads(_check_threads(threads, name))


def _check_size(n: int, pos: np.ndarray, lx: float, ly: float, p: RestructureParams) -> None:
    """Refuse (`SystemSizeError`) a cycle whose cell lists would not fit in memory: the
    dilated column is ``1 + A`` times higher and the MC grid has cells of side ~1."""
    if n == 0:
        return
    z = pos[:, 2]
    height = (1.0 + float(p.amplitude)) * (float(z.max()) - float(z.min())) + 3.0
    check_memory(n, grid_cells(lx, ly, 0.0, height, 1.0), "restructure")


def restructure(
    packing: Packing,
    params: RestructureParams | None = None,
    *,
    seed: Any,
    check: bool = False,
    return_info: bool = False,
    threads: int | None = None,
) -> Packing | tuple[Packing, CycleInfo]:
    """One restructuring cycle of `packing` (see the module docstring).

    Returns the new `Packing` (base unchanged; every mobile sphere's supporting triplet
    recorded during the drop and roll, ``stable = False`` and ``NO_SUPPORT`` for those
    not stabilised within ``params.max_rounds``), and with ``return_info=True`` also a
    `CycleInfo`. ``check=True`` runs `sim.check_packing` on the result and raises
    `sim.engine.invariants.PackingInvariantError` on a violation. ``threads``: how many
    threads run the MC's tiles when there are more than ``params.mc_block`` mobile
    spheres (`sim.engine.domains`), and with fewer, whether a second thread draws the
    MC's trials ahead (two or more; `sim.engine.compression`); default `mc_threads`.
    The result does not depend on it.
    """
    if params is None:
        params = RestructureParams()
    if not isinstance(params, RestructureParams):
        raise TypeError(f"restructure: params must be a RestructureParams, got {type(params)}")
    if not isinstance(packing, Packing):
        raise TypeError(f"restructure: packing must be a Packing, got {type(packing)}")
    _require_unit(packing, "restructure")
    n_threads = mc_threads(threads)
    s_dil, s_mc, s_drop = _seeds(seed, 3)
    pos = packing.wrapped_points()
    _check_size(packing.n, pos, packing.lx, packing.ly, params)
    check_hard_spheres(pos, packing.lx, packing.ly, "restructure")
    is_base = np.array(packing.is_base)
    mobile = np.flatnonzero(~is_base).astype(np.int64)
    lx, ly = packing.lx, packing.ly
    z_base = float(pos[is_base, 2].max()) if np.any(is_base) else 0.5

    # ---- 1. dilation
    t0 = time.perf_counter()
    a = float(params.amplitude)
    pos[mobile, 2] = z_base + (1.0 + a) * (pos[mobile, 2] - z_base)
    h = params.horizontal
    zmin = float(pos[:, 2].min()) - 0.5
    zmax = float(pos[:, 2].max()) + 1.0
    present = np.ones(packing.n, dtype=bool)
    # overlap tests of trial positions are point queries of radius 1: cells of side 1
    # suffice for the dilation and the MC whatever the move length; the drop and roll
    # needs 1 + drop_step (all spheres a move can reach)
    gi, gf = make_grid(lx, ly, zmin, zmax, 1.0 + 1e-9)
    cl = build_cells(pos, present, gi, gf)
    rng = np.random.default_rng(s_dil)
    order = rng.permutation(mobile).astype(np.int64)
    h_acc = 0
    if h > 0 and mobile.size:
        h_acc = _horizontal_moves(pos, order, cl, h, params.dilation_shrinks, s_dil)
    t1 = time.perf_counter()

    # ---- 2. Monte Carlo compression
    acc, tried, done, boundary = 0, 0, 0, 0
    if params.mc_sweeps > 0 and mobile.size:
        zmc = float(pos[:, 2].max()) + 1.0
        skin = min(MC_SKIN, min(lx, ly) / 3.0 - 1.0 - 1e-6)
        if skin < 0.01:
            raise ValueError(f"restructure: box {lx} x {ly} too small (sides must be >= 3.15 d)")
        gi_mc, gf_mc = make_grid(lx, ly, zmin, zmc, 1.0 + skin + 1e-9)
        # the MC runs on the spheres sorted by cell (neighbours close in memory); the
        # same physical sphere is drawn for each trial, so the result is unchanged
        perm = mc_order(pos, gi_mc, gf_mc, mobile.size, params.mc_block, params.mc_tile_size)
        inv = np.empty_like(perm)
        inv[perm] = np.arange(perm.size)
        pos_mc = pos[perm]
        acc, tried, done, _builds, boundary = mc_compress(
            pos_mc,
            inv[mobile],
            gi_mc,
            gf_mc,
            params.mc_delta,
            params.mc_temperature,
            params.mc_sweeps,
            params.mc_stop_window,
            params.mc_stop_tol,
            s_mc,
            skin,
            block=params.mc_block,
            threads=n_threads,
            tile_sweeps=params.mc_tile_sweeps,
            tile_size=params.mc_tile_size,
        )
        pos[perm] = pos_mc
        if acc < 0:
            raise RuntimeError("restructure: MC neighbour-list overflow")
    t2 = time.perf_counter()

    # ---- 3. collective drop and roll
    zmin = float(pos[:, 2].min()) - 0.5
    zmax = float(pos[:, 2].max()) + 1.0
    step = _fit_step(params.drop_step, lx, ly, params.contact_tol, "restructure")
    gi, gf = make_grid(lx, ly, zmin, zmax, 1.0 + step + params.contact_tol + 1e-9)
    # the drop and roll runs on the spheres sorted by height: its rounds visit them in
    # height order, so consecutive turns, and their neighbours, lie close in memory (at
    # N = 10^5 the stage takes 4.8-5.4 s instead of 8.3-9.5 s in cell order); the cell
    # lists are filled and the unstable spheres listed in the original order, so every
    # turn sees the same neighbours in the same order and the result is unchanged
    perm = np.argsort(pos[:, 2], kind="stable")
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.size)
    pos_d = pos[perm]
    base_d = is_base[perm]
    cl = build_cells_in_order(pos_d, inv, gi, gf)
    stable_d = np.array(base_d)
    sup_d = np.full((packing.n, 3), NO_SUPPORT, dtype=np.int64)
    counters = np.zeros(dr.N_COUNTERS, dtype=np.int64)
    if params.drop_order == "collective":
        turns_each = params.turns_per_round
    else:
        turns_each = params.max_turns_each
    rounds = dr.collective_drop(
        pos_d,
        base_d,
        stable_d,
        sup_d,
        inv,
        cl,
        step,
        params.contact_tol,
        _STABILITY[params.stability],
        params.max_rounds,
        turns_each,
        s_drop,
        counters,
    )
    pos[perm] = pos_d
    stable = np.empty_like(stable_d)
    stable[perm] = stable_d
    sup = np.empty_like(sup_d)
    sup[perm] = np.where(sup_d >= 0, perm[np.maximum(sup_d, 0)], sup_d)
    t3 = time.perf_counter()
    if counters[dr.C_OVERFLOW]:
        raise RuntimeError(
            f"restructure: neighbour buffer overflow ({counters[dr.C_OVERFLOW]} times)"
        )

    out = Packing(
        points=pos,
        box=[lx, ly, float(pos[:, 2].max()) + 0.5, 0, 0, 0],
        supports=sup,
        is_base=is_base,
        stable=stable,
        diameters=packing.diameters,
    )
    if check:
        check_packing(
            out, contact_tol=params.contact_tol, criterion=params.stability
        ).raise_if_failed("restructure")
    if not return_info:
        return out
    nmob = max(int(mobile.size), 1)
    info = CycleInfo(
        n_unstable=out.n_unstable,
        rounds=int(rounds),
        t_dilation=t1 - t0,
        t_compression=t2 - t1,
        t_drop=t3 - t2,
        horizontal_acceptance=h_acc / nmob,
        mc_acceptance=acc / tried if tried else 0.0,
        mc_sweeps_done=int(done),
        n_guard=int(counters[dr.C_GUARD]),
        n_nudges=int(counters[dr.C_NUDGE]),
        n_stalled=int(counters[dr.C_STALLED]),
        n_triangle_only=int(counters[dr.C_TRIANGLE_ONLY]),
        n_final_invalid=int(counters[dr.C_FINAL_INVALID]),
        n_turns=int(counters[dr.C_TURNS]),
        mc_boundary_rejections=int(boundary),
    )
    return out, info
