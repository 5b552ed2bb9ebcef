"""Monte Carlo compression in gravity (stage 2 of a restructuring cycle).

``sweeps`` sweeps of ``N_mobile`` trial moves each (sphere chosen at random); a trial
displaces the sphere uniformly in a cube of side ``delta``, is rejected below the floor
(centre under 1/2), then by the Metropolis test ``u < exp(-dz / T)`` for ``dz > 0``
(cheap, before any geometry; `metropolis_rejects` settles most of them by polynomial
bounds on ``exp``, with the decision of ``exp`` itself), then on overlap with any
sphere; accepted trials move the sphere. Optional early stop: after each window of
sweeps, stop if the mean mobile height fell by less than ``tol``.

**Neighbour lists.** The overlap test scans a list of neighbours per mobile sphere,
kept with per-sphere reference positions ``ref`` and the invariant: two spheres whose
references are closer than ``1 + skin`` are in each other's list. Every sphere stays
within ``skin / 2`` of its reference: a trial farther than that from ``ref_i`` first
re-references sphere i (``ref_i`` := its position lowered by ``MC_LEAD skin / 2``; its
list rebuilt from a cell list of the references, i added to or removed from its
neighbours' lists). A trial at ``x``
within ``skin / 2`` of ``ref_i`` is then tested exactly: a sphere j within 1 of ``x``
has ``|ref_i - ref_j| < 1 + skin`` and is in i's list. Only the spheres that move far
(the surface, the top of a dilated column) pay for list updates, and no global rebuild
is triggered by a few fast spheres. The lists only decide which pairs are tested,
never the outcome, so the accepted moves, and the random stream, are those of a test
against every sphere: the result does not depend on ``skin``.

**References below the spheres.** The compression moves the spheres down (a cycle's
dilation lifts them, gravity brings them back), so a reference is put ``MC_LEAD = 0.55``
of ``skin / 2`` (0.11 d) below its sphere: a sphere then drifts 0.31 d down from it
before the next re-reference instead of 0.2 d. 0.55 is about the largest lead that
keeps every trial of a freshly re-referenced sphere within ``skin / 2`` of the new
reference (a trial moves it at most ``sqrt(3) delta / 2`` = 0.087 d at the default
``delta`` = 0.1), so that it never needs the reference-cell test. The MC of a
2200-sphere cycle: 13 760 re-references instead of 21 086 and 1.09 x faster (the same
kernel with and without, alternated in one process; 1.08 x at 10^4 and 10^5 spheres).
Every sphere still lies within ``skin / 2`` of its reference, so the lists, and the
result, are unchanged bit for bit.

References are at least ``1 - skin`` apart (each sphere is within ``skin / 2`` of its
own), so a list holds at most ``((3 + skin) / (1 - skin))^3`` spheres
(`list_capacity`). The lists start with a smaller capacity (`MC_LIST_START`) and are
reallocated (twice as long, rebuilt from the references) when one fills up.

**Random stream.** Each trial draws the sphere, then its three displacements, then
(only for a rise, ``dz > 0``) the Metropolis uniform, from an xoshiro256** stream
seeded from the stage's seed through a `numpy.random.SeedSequence`
(`sim.engine.streams`), inline in the kernel: a few ns per trial instead of ~55 ns
through numba's global Mersenne Twister, the stream of earlier versions (still
selectable, `GENERATORS`). The chain is the same in law (same proposal, same
acceptance rule); the numbers differ.

**Tiles.** With more than ``block`` mobile spheres (`sim.RestructureParams.mc_block`,
default 8192), the trials of a sweep run on checkerboard tiles of at most about
``min(block, tile_size)`` spheres (`sim.RestructureParams.mc_tile_size`, default 1024;
`sim.engine.domains`): each a single-sphere Metropolis move with the
same proposal and acceptance, restricted to the sphere's tile, with a random shift of
the tiling every ``tile_sweeps`` sweeps; the tiles of one colour run on several threads,
and every tile draws from its own stream, so the result does not depend on the thread
count. A tile's positions, references and lists stay in cache instead of each trial
missing it, for ``tile_sweeps`` sweeps per draw of the tiling. A box too narrow for
tiles is cut into slabs of whole cell layers instead. With at most ``block`` mobile
spheres (or a box too narrow for tiles and too low for two slabs) the trial sphere is
drawn uniformly among all of them, from the stage's stream.

**Trials drawn ahead.** Which numbers a trial draws (the sphere, three displacements,
and the Metropolis uniform for a rise) and whether the Metropolis test rejects it
depend on the stream alone: a rise cannot take a sphere under the floor. With the
uniform choice and two threads or more (`mc_compress`'s ``threads``), a second thread
draws the trials of the next block of sweeps and applies the Metropolis test
(`_draw_trials`; blocks of 1, 2, 4, ... sweeps up to `AHEAD_TRIALS` trials, none across
an early-stop window) while the first runs the floor test and the geometry of the
current block (`_apply_trials`): the same trials in the same order, the result of one
thread bit for bit. Drawing and the Metropolis test are ~20 % of the MC of a
2200-sphere cycle; on two threads it took 40 ms instead of 51 ms (1.25 x, alternated in
one process), the cycle 0.39 b instead of 0.43-0.45 b (`bench_sim.py --threads 2`).

**Memory layout.** Each sphere's position and reference sit in one 64-byte row of a
work array, and each list row starts with its length, so that a trial touches about one
cache line per sphere involved (this matters for N ~ 10^5, whose arrays outgrow the
caches); the arithmetic is that of plain position arrays.
"""

# The per-trial kernels allocate nothing and are compiled with _nrt=False: no reference
# counting of their array arguments at every call (atomic increments and decrements that
# cost more than the trial's arithmetic); the same arithmetic.
# numba kernels draw from numba's own generator (legacy np.random API inside @njit), seeded
# explicitly from a numpy SeedSequence per stage:
# ruff: noqa: NPY002

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .cells import (
    cell_index,
    cell_insert,
    cell_remove,
    empty_cells,
    min_image,
    min_image_flat,
    neighbour_cells,
    wrap_coord,
)
from .streams import below, stream_state, uniform

#: Skin of the MC neighbour lists (in diameters; reduced in narrow boxes). The result
#: does not depend on it; it balances list length against list updates.
MC_SKIN = 0.4
#: Initial capacity of a neighbour list (grown on demand up to `list_capacity`).
MC_LIST_START = 47
#: The MC's random streams (`mc_compress`), and the one `sim.restructure` uses.
GENERATORS = ("xoshiro256**", "mt19937")
MC_GENERATOR = "xoshiro256**"
#: How far below a sphere its reference is put at a (re-)reference, as a fraction of
#: ``skin / 2`` (module docstring, "Neighbour lists"; `mc_compress`'s ``lead``).
MC_LEAD = 0.55

# columns of the work array W: position (0-2) and reference (3-5) of each sphere, the
# mark of a re-reference (6, `_rereference`) and the sphere's re-references so far (7)
_X = 0
_R = 3
_MARK = 6
_NREF = 7


@njit(cache=True)
def list_capacity(skin):
    """Most spheres a neighbour list of radius ``1 + skin`` can hold (module docstring)."""
    return int(math.floor(((3.0 + skin) / (1.0 - skin)) ** 3)) + 1


@njit(cache=True, _nrt=False)
def _drop_from_list(k, i, nbl):
    """Remove ``i`` from ``k``'s list (``nbl[k, 0]`` entries from column 1; swap with
    the last entry)."""
    m = nbl[k, 0]
    for b in range(1, m + 1):
        if nbl[k, b] == i:
            nbl[k, b] = nbl[k, m]
            nbl[k, 0] = m - 1
            return


@njit(cache=True, _nrt=False)
def _list_of(i, W, rcl, is_mobile, nbl, cells, rlist, symmetric, mark):
    """Rebuild sphere i's list from the references: every j with ``|ref_i - ref_j| <
    rlist``, in the order of the cell scan; with ``symmetric``, also append i to the lists
    of its mobile neighbours but those marked ``mark`` (``W[j, 6]``: their lists hold i
    already). Returns False when a list is full (the caller grows them).
    The order decides nothing but where an overlap scan stops: sorting the list nearest
    first, as earlier versions did, cost more than it saved (the MC of a 2200-sphere
    cycle 1.035-1.054 x faster without, medians of 4 runs of 12-16 pairs; within noise at
    10^5)."""
    lx = rcl.gf[0]
    ly = rcl.gf[1]
    hx = 0.5 * lx
    hy = 0.5 * ly
    r2 = rlist * rlist
    cap = nbl.shape[1] - 1
    x0 = W[i, _R]
    x1 = W[i, _R + 1]
    x2 = W[i, _R + 2]
    nc = neighbour_cells(x0, x1, x2, rcl.gi, rcl.gf, cells, rlist)
    cnt = 0
    # branch-free: every candidate written at the end of the list, the count advanced
    # when it is in reach (`min_image_flat`: `min_image` to the bit)
    for k in range(nc):
        j = rcl.head[cells[k]]
        while j >= 0:
            dx = min_image_flat(x0 - W[j, _R], hx, lx)
            dy = min_image_flat(x1 - W[j, _R + 1], hy, ly)
            dz = x2 - W[j, _R + 2]
            d2 = dx * dx + dy * dy + dz * dz
            inr = (d2 < r2) & (j != i)
            if cnt < cap:
                nbl[i, cnt + 1] = j
                cnt += inr
            elif inr:
                return False
            j = rcl.nxt[j]
    nbl[i, 0] = cnt
    if symmetric:
        for b in range(1, cnt + 1):
            j = nbl[i, b]
            if is_mobile[j] and W[j, _MARK] != mark:
                mj = nbl[j, 0]
                if mj >= cap:
                    return False
                nbl[j, mj + 1] = i
                nbl[j, 0] = mj + 1
    return True


@njit(cache=True)
def _all_lists(W, mobile, rcl, is_mobile, nbl, cells, rlist):
    """Every mobile sphere's list from the references (the list invariant from scratch)."""
    nbl[:, 0] = 0
    for a in range(mobile.shape[0]):
        if not _list_of(mobile[a], W, rcl, is_mobile, nbl, cells, rlist, False, 0.0):
            return False
    return True


@njit(cache=True, _nrt=False)
def _rereference(i, W, rcl, is_mobile, nbl, cells, rlist, lead_z):
    """Move sphere i's reference to ``lead_z`` below its position and restore the list
    invariant.

    Only the lists of the neighbours that leave or enter i's list change: an old
    neighbour still in reach of the new reference (the same test, to the bit, as the
    rebuild's) is marked with a number no other re-reference uses (from i and its count
    of re-references, exact in float64: a counter shared by all spheres would be written
    by the tiles' threads at once) and keeps i in its list; one out of reach loses
    i; the rebuild appends i to the lists of the unmarked ones it finds. Removing i from
    every old neighbour's list and appending it to every new one's, as earlier versions
    did, leaves the same sets (the lists' order decides nothing)."""
    n = W.shape[0]
    W[i, _NREF] += 1.0
    mark = W[i, _NREF] * n + (i + 1)
    W[i, _R] = W[i, _X]
    W[i, _R + 1] = W[i, _X + 1]
    W[i, _R + 2] = W[i, _X + 2] - lead_z
    c = cell_index(W[i, _R], W[i, _R + 1], W[i, _R + 2], rcl.gi, rcl.gf)
    if c != rcl.cell[i]:
        cell_remove(i, rcl)
        cell_insert(i, c, rcl)
    lx = rcl.gf[0]
    ly = rcl.gf[1]
    hx = 0.5 * lx
    hy = 0.5 * ly
    r2 = rlist * rlist
    x0 = W[i, _R]
    x1 = W[i, _R + 1]
    x2 = W[i, _R + 2]
    for b in range(1, nbl[i, 0] + 1):
        k = nbl[i, b]
        dx = min_image(x0 - W[k, _R], hx, lx)
        dy = min_image(x1 - W[k, _R + 1], hy, ly)
        dz = x2 - W[k, _R + 2]
        if dx * dx + dy * dy + dz * dz < r2:
            W[k, _MARK] = mark
        elif is_mobile[k]:
            _drop_from_list(k, i, nbl)
    return _list_of(i, W, rcl, is_mobile, nbl, cells, rlist, True, mark)


@njit(cache=True)
def _grown(nbl, n, bound):
    """Lists twice as long (at most ``bound``), or an empty array when already at it."""
    cap = nbl.shape[1] - 1
    if cap >= bound:
        return np.empty((0, 1), dtype=np.int32)
    return np.empty((n, min(2 * cap + 1, bound) + 1), dtype=np.int32)


def _require_count(name: str, value: object) -> None:
    """Refuse, naming it, an argument of `mc_compress` that is not an integer >= 1."""
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= 1
    if not ok:
        raise ValueError(f"mc_compress: {name} must be an integer >= 1, got {value!r}")


def mc_compress(
    pos: np.ndarray,
    mobile: np.ndarray,
    gi: np.ndarray,
    gf: np.ndarray,
    delta: float,
    temp: float,
    sweeps: int,
    window: int,
    tol: float,
    seed: int,
    skin: float,
    list_start: int = MC_LIST_START,
    *,
    generator: str | None = None,
    block: int | None = None,
    threads: int = 1,
    tile_sweeps: int = 1,
    tile_size: int | None = None,
    lead: float = MC_LEAD,
) -> tuple[int, int, int, int, int]:
    """The Metropolis compression (module docstring) on the grid ``(gi, gf)`` (cell
    sides ``>= 1 + skin``; lists of initial capacity ``list_start``). Moves ``pos`` in
    place; returns ``(accepted, tried, sweeps_done, rereferences, boundary)``, ``accepted
    = -1`` if a list outgrew its bound (only possible with overlapping spheres);
    ``boundary`` counts the trials rejected for leaving their tile (0 without tiles).

    ``generator`` (default `MC_GENERATOR`): ``"xoshiro256**"``, the stream
    `sim.engine.streams.stream_state` ``(seed)`` drawn inline (the sphere by
    `streams.below`, then the three displacements, then, only for a rise ``dz > 0``,
    the Metropolis uniform); or ``"mt19937"``, numba's global Mersenne Twister seeded
    with ``seed`` (sphere, three displacements and the uniform for every trial), the
    stream of earlier versions, kept for the comparison of the two chains. Both draw
    the same move distribution and acceptance rule: the chains agree in law.

    ``block`` (default: none, whatever the size): with more mobile spheres than that, the
    trials run on checkerboard tiles of at most about ``block`` spheres, or
    ``min(block, tile_size)`` (`sim.RestructureParams.mc_tile_size`) when ``tile_size``
    is given (`sim.engine.domains`; xoshiro256** only), ``tile_sweeps`` sweeps per draw of the
    tiling (default 1 here; `sim.RestructureParams.mc_tile_sweeps` is what
    `sim.restructure` passes), the tiles of one colour on ``threads`` threads. Without
    tiles, ``threads >= 2`` (xoshiro256** only) has a second thread draw the trials
    ahead (module docstring). The result does not depend on ``threads``.

    ``lead`` (in ``[0, 1)``, default `MC_LEAD`): each reference is put ``lead skin / 2``
    below its sphere (module docstring); it changes the number of re-references, never
    the result."""
    gen = MC_GENERATOR if generator is None else generator
    if gen not in GENERATORS:
        raise ValueError(f"mc_compress: generator must be one of {GENERATORS}, got {gen!r}")
    if mobile.shape[0] >= 2**32:
        raise ValueError("mc_compress: at most 2^32 - 1 mobile spheres")
    legacy = gen == "mt19937"
    nm = int(mobile.shape[0])
    if block is not None:
        _require_count("block", block)
    _require_count("threads", threads)
    _require_count("tile_sweeps", tile_sweeps)
    if tile_size is not None:
        _require_count("tile_size", tile_size)
    number = isinstance(lead, (int, float, np.floating)) and not isinstance(lead, bool)
    if not (number and 0.0 <= lead < 1.0):
        raise ValueError(f"mc_compress: lead must be a number in [0, 1), got {lead!r}")
    lead_z = float(lead) * 0.5 * skin
    # (domains builds on this module)
    from .domains import mc_compress_tiled, tile_layout, tile_spheres

    per_tile = None if block is None else tile_spheres(block, tile_size)
    if per_tile is not None and nm > block and tile_layout(gi, nm, per_tile) != (1, 1, 1):
        if legacy:
            raise ValueError(
                "mc_compress: the tiles (more mobile spheres than block) draw from "
                "xoshiro256** streams only; generator 'mt19937' needs block=None"
            )
        args = (pos, mobile, gi, gf, delta, temp, sweeps, window, tol, seed, skin)
        return mc_compress_tiled(*args, per_tile, int(threads), list_start, tile_sweeps, lead_z)
    state = stream_state(0 if legacy else seed)
    if not legacy and threads > 1 and nm > 0 and sweeps > 0:
        args = (pos, mobile, gi, gf, delta, temp, sweeps, window, tol, state, skin)
        return (*_mc_drawn_ahead(*args, list_start, lead_z), 0)
    args = (pos, mobile, gi, gf, delta, temp, sweeps, window, tol, seed, state, legacy)
    return (*_mc_kernel(*args, skin, list_start, lead_z), 0)


@njit(cache=True, inline="always", _nrt=False)
def _hits(i, x, y, z, W, nbl, lx, ly):
    """Whether a sphere of i's list overlaps the point (its positions within ``skin / 2``
    of its reference: exact for a point within ``skin / 2`` of ``ref_i``)."""
    hx = 0.5 * lx
    hy = 0.5 * ly
    for b in range(1, nbl[i, 0] + 1):
        j = nbl[i, b]
        qx = min_image(x - W[j, _X], hx, lx)
        qy = min_image(y - W[j, _X + 1], hy, ly)
        qz = z - W[j, _X + 2]
        if qx * qx + qy * qy + qz * qz < 1.0:
            return True
    return False


@njit(cache=True, inline="always", _nrt=False)
def _near_reference(i, x, y, z, W, lx, ly, half2):
    """Whether the point lies within ``skin / 2`` (``half2 = skin^2 / 4``) of ``ref_i``."""
    ex = min_image(x - W[i, _R], 0.5 * lx, lx)
    ey = min_image(y - W[i, _R + 1], 0.5 * ly, ly)
    ez = z - W[i, _R + 2]
    return ex * ex + ey * ey + ez * ez <= half2


@njit(cache=True, inline="always", _nrt=False)
def _place(i, x, y, z, W):
    """Move sphere i to the point (an accepted trial)."""
    W[i, _X] = x
    W[i, _X + 1] = y
    W[i, _X + 2] = z


@njit(cache=True, inline="always", _nrt=False)
def metropolis_rejects(u, x):
    """Whether the uniform ``u`` rejects a rise of ``x = dz / T > 0``: ``u >=
    exp(-x)``, decided by bounds where they settle it (``exp(-x) >= 1 - x + x^2/2 -
    x^3/6`` and ``exp(x) >= 1 + x + x^2/2``, each with a margin of 1e-14 that covers the
    rounding of both sides) and by ``exp`` in the band between: the same decision as
    ``u >= math.exp(-x)`` for every ``u`` and ``x``. For the rises of the default MC
    (``x`` uniform in (0, 2.5]: delta = 0.1, T = 0.02) ``exp`` is evaluated for 11 % of
    them; the MC of a 2200-sphere cycle takes 3-4 % less time."""
    if u < 1.0 - x * (1.0 - x * (0.5 - x * (1.0 / 6.0))) - 1e-14:
        return False
    if u * (1.0 + x * (1.0 + 0.5 * x)) >= 1.0 + 1e-14:
        return True
    return u >= math.exp(-x)


#: Outcomes of `_try_move`.
REJECTED = 0
ACCEPTED = 1
GROW_THEN_RETRY = 2
ACCEPTED_GROW = 3


@njit(cache=True, _nrt=False)
def _try_move(i, x, y, z, W, rcl, is_mobile, nbl, cells, skin, lead_z):
    """The geometric part of a trial of sphere i to the (wrapped) point ``(x, y, z)``,
    whose floor and Metropolis tests passed: re-reference i first if the trial lies
    farther than ``skin / 2`` from its reference (module docstring), test the overlaps,
    move on success (re-referencing again if the move is longer than ``skin / 2``). The
    kernels call it only for a point farther than ``skin / 2`` from ``ref_i``; nearer,
    `_hits` decides and `_place` moves.
    Returns the outcome and the re-references made. When a list fills up during a
    re-reference the outcome says so: ``GROW_THEN_RETRY`` (grow the lists, rebuild them
    from the references and call again with the same point: the trial goes on where it
    stopped) or ``ACCEPTED_GROW`` (accepted; grow and rebuild the lists). A
    re-reference puts the reference ``lead_z`` below the sphere; a sphere still where
    its last re-reference left it is not re-referenced again."""
    lx = rcl.gf[0]
    ly = rcl.gf[1]
    hx = 0.5 * lx
    hy = 0.5 * ly
    rlist = 1.0 + skin
    half2 = 0.25 * skin * skin
    rerefs = 0
    ex = min_image(x - W[i, _R], hx, lx)
    ey = min_image(y - W[i, _R + 1], hy, ly)
    ez = z - W[i, _R + 2]
    e2 = ex * ex + ey * ey + ez * ez
    if e2 > half2 and (
        W[i, _X] != W[i, _R]
        or W[i, _X + 1] != W[i, _R + 1]
        or W[i, _X + 2] - lead_z != W[i, _R + 2]
    ):
        rerefs += 1
        if not _rereference(i, W, rcl, is_mobile, nbl, cells, rlist, lead_z):
            return GROW_THEN_RETRY, rerefs
        ex = min_image(x - W[i, _R], hx, lx)
        ey = min_image(y - W[i, _R + 1], hy, ly)
        ez = z - W[i, _R + 2]
        e2 = ex * ex + ey * ey + ez * ez
    if e2 > half2:
        # a trial longer than skin / 2 (delta > skin / sqrt(3)): every sphere within 1 of
        # it has its reference within 1 + skin / 2
        if _overlaps_by_reference(i, x, y, z, W, rcl, (1.0 + 0.5 * skin) ** 2, cells):
            return REJECTED, rerefs
    elif _hits(i, x, y, z, W, nbl, lx, ly):
        return REJECTED, rerefs
    _place(i, x, y, z, W)
    if e2 > half2:
        # keep every sphere within skin / 2 of its reference
        rerefs += 1
        if not _rereference(i, W, rcl, is_mobile, nbl, cells, rlist, lead_z):
            return ACCEPTED_GROW, rerefs
    return ACCEPTED, rerefs


@njit(cache=True)
def _regrown(res, i, x, y, z, W, rcl, is_mobile, nbl, mobile, cells, skin, lead_z):
    """After `_try_move` reported a full list (``res``): the lists grown and rebuilt
    (`_grow_all`) and, for ``GROW_THEN_RETRY``, the trial tried again where it stopped.
    Returns the outcome, the re-references of the retry and the lists (empty when one
    outgrew its bound, only possible with overlapping spheres)."""
    nbl = _grow_all(nbl, W, mobile, rcl, is_mobile, cells, 1.0 + skin, list_capacity(skin))
    if nbl.shape[0] == 0 or res != GROW_THEN_RETRY:
        return res, 0, nbl
    res, rr = _try_move(i, x, y, z, W, rcl, is_mobile, nbl, cells, skin, lead_z)
    return res, rr, nbl


@njit(cache=True)
def _grow_all(nbl, W, mobile, rcl, is_mobile, cells, rlist, bound):
    """Lists twice as long, rebuilt from the references (repeated until they fit);
    empty when a list outgrew its bound (only possible with overlapping spheres)."""
    n = W.shape[0]
    while True:
        nbl = _grown(nbl, n, bound)
        if nbl.shape[0] == 0 or _all_lists(W, mobile, rcl, is_mobile, nbl, cells, rlist):
            return nbl


@njit(cache=True)
def work_arrays(pos, mobile, gi, gf, skin, capacity, lead_z):
    """The MC's work array ``W`` (positions and references ``lead_z`` below them, module
    docstring), the cell list of the references, the mobile mask and the neighbour lists
    (``capacity``
    entries each, grown towards `list_capacity` if needed; empty when a list outgrew
    it, only possible with overlapping spheres)."""
    n = pos.shape[0]
    W = np.zeros((n, 8))
    for k in range(n):
        for d in range(3):
            W[k, _X + d] = pos[k, d]
            W[k, _R + d] = pos[k, d]
        W[k, _R + 2] = pos[k, 2] - lead_z
    rcl = empty_cells(n, gi, gf)
    for k in range(n):
        cell_insert(k, cell_index(W[k, _R], W[k, _R + 1], W[k, _R + 2], gi, gf), rcl)
    is_mobile = np.zeros(n, dtype=np.bool_)
    for a in range(mobile.shape[0]):
        is_mobile[mobile[a]] = True
    bound = list_capacity(skin)
    nbl = np.empty((n, max(1, min(capacity, bound)) + 1), dtype=np.int32)
    cells = np.empty(27, dtype=np.int64)
    if not _all_lists(W, mobile, rcl, is_mobile, nbl, cells, 1.0 + skin):
        nbl = _grow_all(nbl, W, mobile, rcl, is_mobile, cells, 1.0 + skin, bound)
    return W, rcl, is_mobile, nbl


@njit(cache=True)
def mean_height(W, mobile):
    """Mean height of the mobile spheres (the early stop's measure)."""
    zsum = 0.0
    for a in range(mobile.shape[0]):
        zsum += W[mobile[a], _X + 2]
    return zsum / max(mobile.shape[0], 1)


@njit(cache=True)
def _mc_kernel(
    pos,
    mobile,
    gi,
    gf,
    delta,
    temp,
    sweeps,
    window,
    tol,
    seed,
    state,
    legacy,
    skin,
    list_start,
    lead_z,
):
    """`mc_compress` with the uniform choice of the trial sphere (``legacy``: numba's
    global generator seeded with ``seed``; else the xoshiro256** stream with state
    ``state``, advanced in place)."""
    if legacy:
        np.random.seed(seed)
    n = pos.shape[0]
    nm = mobile.shape[0]
    lx = gf[0]
    ly = gf[1]
    W, rcl, is_mobile, nbl = work_arrays(pos, mobile, gi, gf, skin, list_start, lead_z)
    if nbl.shape[0] == 0:
        return -1, 0, 0, 0
    cells = np.empty(27, dtype=np.int64)
    rerefs = 0
    acc = 0
    tried = 0
    done = 0
    half2 = 0.25 * skin * skin
    z_ref = mean_height(W, mobile)
    for sw in range(sweeps):
        for _t in range(nm):
            if legacy:
                i = mobile[np.random.randint(0, nm)]
                dx = delta * (np.random.random() - 0.5)
                dy = delta * (np.random.random() - 0.5)
                dz = delta * (np.random.random() - 0.5)
                u = np.random.random()
            else:
                i = mobile[below(state, nm)]
                dx = delta * (uniform(state) - 0.5)
                dy = delta * (uniform(state) - 0.5)
                dz = delta * (uniform(state) - 0.5)
                u = 0.0
            tried += 1
            z = W[i, _X + 2] + dz
            if z < 0.5:
                continue
            if dz > 0.0:
                if not legacy:
                    u = uniform(state)
                if metropolis_rejects(u, dz / temp):
                    continue
            x = wrap_coord(W[i, _X] + dx, lx)
            y = wrap_coord(W[i, _X + 1] + dy, ly)
            if _near_reference(i, x, y, z, W, lx, ly, half2):
                # the common case: the list decides, and no re-reference is due
                if not _hits(i, x, y, z, W, nbl, lx, ly):
                    _place(i, x, y, z, W)
                    acc += 1
                continue
            res, rr = _try_move(i, x, y, z, W, rcl, is_mobile, nbl, cells, skin, lead_z)
            rerefs += rr
            if res >= GROW_THEN_RETRY:
                res, rr, nbl = _regrown(
                    res, i, x, y, z, W, rcl, is_mobile, nbl, mobile, cells, skin, lead_z
                )
                if nbl.shape[0] == 0:
                    return -1, 0, 0, 0
                rerefs += rr
            if res == ACCEPTED or res == ACCEPTED_GROW:
                acc += 1
        done = sw + 1
        if window > 0 and done % window == 0:
            zm = mean_height(W, mobile)
            if z_ref - zm < tol:
                break
            z_ref = zm
    for k in range(n):
        for d in range(3):
            pos[k, d] = W[k, _X + d]
    return acc, tried, done, rerefs


#: Most trials in a block drawn ahead (`_mc_drawn_ahead`; rounded to whole sweeps, at
#: least one): two buffers of ~2 MB.
AHEAD_TRIALS = 65536


@njit(cache=True, nogil=True)
def _draw_trials(state, mobile, delta, temp, count, sphere, move):
    """The next ``count`` trials of the xoshiro256** stream ``state`` (advanced in place),
    drawn as `_mc_kernel` draws them (the sphere, its three displacements, and the
    Metropolis uniform for a rise only), less those the Metropolis test rejects:
    ``sphere[:k]``, ``move[:k]`` get the ``k`` others, in order; returns ``k``. Which
    numbers a trial draws, and whether the Metropolis test rejects it, depend on the
    stream alone, never on the packing: a rise cannot take a sphere under the floor."""
    nm = mobile.shape[0]
    k = 0
    for _t in range(count):
        i = mobile[below(state, nm)]
        dx = delta * (uniform(state) - 0.5)
        dy = delta * (uniform(state) - 0.5)
        dz = delta * (uniform(state) - 0.5)
        if dz > 0.0 and metropolis_rejects(uniform(state), dz / temp):
            continue
        sphere[k] = i
        move[k, 0] = dx
        move[k, 1] = dy
        move[k, 2] = dz
        k += 1
    return k


@njit(cache=True, nogil=True)
def _apply_trials(sphere, move, k, W, rcl, is_mobile, nbl, mobile, cells, skin, lead_z):
    """The floor test and the geometry (`_mc_kernel`'s) of the ``k`` trials drawn by
    `_draw_trials`, in order. Returns the accepted trials, the re-references and the
    neighbour lists (grown if one filled up, `_regrown`; empty when one outgrew its
    bound, only possible with overlapping spheres).

    The loop repeats `_mc_kernel`'s by hand: one per-trial kernel shared by both, inlined
    or called, made the MC 1.3-1.4 x slower on one thread and on two (alternated in one
    process); the tests hold the two loops equal, bit for bit."""
    lx = rcl.gf[0]
    ly = rcl.gf[1]
    half2 = 0.25 * skin * skin
    acc = 0
    rerefs = 0
    for a in range(k):
        i = sphere[a]
        z = W[i, _X + 2] + move[a, 2]
        if z < 0.5:
            continue
        x = wrap_coord(W[i, _X] + move[a, 0], lx)
        y = wrap_coord(W[i, _X + 1] + move[a, 1], ly)
        if _near_reference(i, x, y, z, W, lx, ly, half2):
            if not _hits(i, x, y, z, W, nbl, lx, ly):
                _place(i, x, y, z, W)
                acc += 1
            continue
        res, rr = _try_move(i, x, y, z, W, rcl, is_mobile, nbl, cells, skin, lead_z)
        rerefs += rr
        if res >= GROW_THEN_RETRY:
            res, rr, nbl = _regrown(
                res, i, x, y, z, W, rcl, is_mobile, nbl, mobile, cells, skin, lead_z
            )
            if nbl.shape[0] == 0:
                return acc, rerefs, nbl
            rerefs += rr
        if res == ACCEPTED or res == ACCEPTED_GROW:
            acc += 1
    return acc, rerefs, nbl


def ahead_blocks(sweeps: int, window: int, per_block: int) -> list[int]:
    """The sweeps of each block of trials drawn ahead (`_mc_drawn_ahead`): 1, 2, 4, ...
    up to ``per_block`` (the first block is drawn before any trial runs), none across
    the end of an early-stop window of ``window`` sweeps (0: no window)."""
    out = []
    done = 0
    size = 1
    while done < sweeps:
        s = min(size, sweeps - done)
        if window > 0:
            s = min(s, window - done % window)
        out.append(s)
        done += s
        size = min(2 * size, per_block)
    return out


def _mc_drawn_ahead(
    pos: np.ndarray,
    mobile: np.ndarray,
    gi: np.ndarray,
    gf: np.ndarray,
    delta: float,
    temp: float,
    sweeps: int,
    window: int,
    tol: float,
    state: np.ndarray,
    skin: float,
    list_start: int,
    lead_z: float,
) -> tuple[int, int, int, int]:
    """`_mc_kernel` with the uniform choice and the xoshiro256** stream, on two threads:
    a second thread draws the trials of the next block of sweeps and applies the
    Metropolis test (`_draw_trials`, which needs only the stream) while this one runs
    the floor test and the geometry of the current block (`_apply_trials`). The same
    trials in the same order: the result of `_mc_kernel`, bit for bit."""
    from concurrent.futures import ThreadPoolExecutor

    nm = int(mobile.shape[0])
    W, rcl, is_mobile, nbl = work_arrays(pos, mobile, gi, gf, skin, list_start, lead_z)
    if nbl.shape[0] == 0:
        return -1, 0, 0, 0
    per_block = max(1, AHEAD_TRIALS // nm)
    blocks = ahead_blocks(sweeps, window, per_block)
    cap = nm * max(blocks)
    bufs = [(np.empty(cap, dtype=np.int64), np.empty((cap, 3))) for _ in range(2)]
    cells = np.empty(27, dtype=np.int64)
    acc = 0
    rerefs = 0
    done = 0
    z_ref = mean_height(W, mobile)
    with ThreadPoolExecutor(max_workers=1) as ahead:
        drawn = ahead.submit(_draw_trials, state, mobile, delta, temp, nm * blocks[0], *bufs[0])
        for b, s in enumerate(blocks):
            k = drawn.result()
            if b + 1 < len(blocks):
                nxt = bufs[(b + 1) % 2]
                drawn = ahead.submit(
                    _draw_trials, state, mobile, delta, temp, nm * blocks[b + 1], *nxt
                )
            a, r, nbl = _apply_trials(
                *bufs[b % 2], k, W, rcl, is_mobile, nbl, mobile, cells, skin, lead_z
            )
            if nbl.shape[0] == 0:
                return -1, 0, 0, 0
            acc += a
            rerefs += r
            done += s
            if window > 0 and done % window == 0:
                zm = mean_height(W, mobile)
                if z_ref - zm < tol:
                    break
                z_ref = zm
    pos[:] = W[:, _X : _X + 3]
    return acc, nm * done, done, rerefs


@njit(cache=True, _nrt=False)
def _overlaps_by_reference(i, x, y, z, W, rcl, rescan2, cells):
    """Whether a sphere j != i at its current position overlaps the point, scanning the
    spheres whose references lie within ``sqrt(rescan2)`` of it."""
    lx = rcl.gf[0]
    ly = rcl.gf[1]
    hx = 0.5 * lx
    hy = 0.5 * ly
    nc = neighbour_cells(x, y, z, rcl.gi, rcl.gf, cells, math.sqrt(rescan2))
    for k in range(nc):
        j = rcl.head[cells[k]]
        while j >= 0:
            if j != i:
                dx = min_image(x - W[j, _R], hx, lx)
                dy = min_image(y - W[j, _R + 1], hy, ly)
                dz = z - W[j, _R + 2]
                if dx * dx + dy * dy + dz * dz < rescan2:
                    qx = min_image(x - W[j, _X], hx, lx)
                    qy = min_image(y - W[j, _X + 1], hy, ly)
                    qz = z - W[j, _X + 2]
                    if qx * qx + qy * qy + qz * qz < 1.0:
                        return True
            j = rcl.nxt[j]
    return False
