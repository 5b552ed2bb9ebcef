"""Checkerboard domains of the Monte Carlo compression, for packings of more than
`sim.RestructureParams.mc_block` mobile spheres: the trial moves of one sweep run tile
by tile, and the tiles of one colour on as many threads as there are (ALGORITHMS.md
section 1; `sim.engine.compression` for the trial itself and its neighbour lists).

**Tiles.** The columns of the MC's cell grid (side ``>= 1 + skin``) are cut into
``tx x ty`` tiles of whole columns, ``tx`` and ``ty`` each 1 (no boundary in that
direction) or even, every tile at least `MIN_TILE_CELLS` cells wide, and as few as
give tiles of at most about ``min(mc_block, mc_tile_size)`` spheres (`tile_layout`;
`sim.RestructureParams.mc_tile_size`, default 1024). A tile's colour is
the parity of its two indices, so two tiles of one colour are separated by at least
one tile of another colour.

**Slabs.** A box too narrow for tiles (``tx = ty = 1``: the paper's 10 x 10 d cell has 7
columns a side, and two tiles of one colour need 16) is cut instead into ``tz`` slabs
of whole cell layers, ``tz`` 1 or even, each at least `MIN_TILE_CELLS` layers thick,
as few as give slabs of at most about ``min(mc_block, mc_tile_size)`` spheres (the
spheres spread evenly over the grid's layers): ``mc_block = 1024`` cuts the ~22 layers
of a 2200-sphere cycle into 4 slabs, two colours of two. The layers are numbered as
`sim.engine.cells.cell_index` numbers them, clipped to the grid (a sphere above the
grid's top is in its top layer), and a tiling's shift is cyclic in z as in x and y: a
slab may hold the top layers and the bottom ones, which no move joins. Slabs keep
every property below; the MC of a 2200-sphere cycle on 4 slabs took 37-48 ms on two
threads against 56-61 ms on one and 54-60 ms with the uniform choice (alternated in
one process), for 0.35 % of the trials lost at the slabs' faces.

**A tiling, and its sweeps.** A random shift of the tiling by whole cells (``0 <= sx
< nx``, ``0 <= sy < ny``, and ``0 <= sz < nz`` for slabs; each drawn only for a side
cut in more than one) and a random order of the colours are drawn from the stage's
master stream. Each mobile sphere belongs to the tile holding its centre when the
tiling is drawn; a tile of ``n_T`` spheres then gets ``k n_T`` trials, ``k`` =
`sim.RestructureParams.mc_tile_sweeps` sweeps' worth, each a sphere of that tile drawn
uniformly, its displacement, and (only for a rise) the Metropolis uniform, from the
tile's own xoshiro256** stream, before the next tile runs; then the next tiling is
drawn. A trial that would take the sphere out of its tile is rejected (counted:
`mc_compress` returns them), so no sphere changes tile while a tiling holds. The last
tiling of the stage, and of each early-stop window, is cut short so that the stage runs
exactly its sweeps and tests its early stop where the uniform choice would.

**Why k sweeps per tiling, and small tiles.** A tile's positions, references and lists
(~250 bytes a sphere: ~0.25 MB for 1024 spheres, within a core's own second-level cache,
~2 MB for 8192) stay in the caches while its trials run, but with one
sweep per tiling each sphere gets one trial in expectation before the tile is left, so
every sweep loads the tile's rows afresh from memory (at N = 10^5 a trial then costs
~170-270 ns, against ~50-110 ns when the packing fits in the caches). With ``k = 10``
the rows loaded serve ten trials each: the MC of a 10^5-sphere cycle took 1.95 s instead
of 3.65 s (one thread, the same seeds, tiles of ~8192). What changes: the tiling is
redrawn every ``k`` sweeps instead of every sweep (30 tilings in the 300 sweeps of a
default cycle); a
sphere moves ~``sqrt(k) delta / 3`` laterally in ``k`` sweeps, far less than a tile
(~7-17 d), so the trials lost at the boundaries stay ~0.2-0.5 %. Tiles of ~1024 spheres
(10 x 10 at 10^5) instead of ~8192 (4 x 4) made the MC of a 10^5 cycle 1.38 x faster on
one thread and 1.65 x on two (with two 2 MB tiles sharing the third-level cache, two
threads were slower than one), for 0.5 % of trials lost instead of 0.2 %.

**Why the chain is valid.** For a given tiling, each tile gets ``k n_T`` applications
of a single-sphere Metropolis kernel with a symmetric proposal restricted to that
tile's spheres and to the tile itself; membership is invariant under it, so each
application preserves the Boltzmann law of gravity among hard spheres, and so does
their product over tiles and colours. The tiling is drawn independently of the state
(every ``k`` sweeps), and its random shift lets every cell face be crossed
(ergodicity). What differs from a uniform choice among all spheres: the order of the
trials, and the trials lost at tile boundaries (about ``2 E|dx| / L`` of those that
pass the floor and Metropolis tests, ``E|dx| = delta / 4``: 0.3 % for tiles of 17.5 d,
0.7 % for 6.7 d at ``delta = 0.1``; 0.2 % and 0.5 % of all trials at 10^5).

**Threads.** The tiles of one colour never touch the same data: a trial of a sphere in
tile T reads positions within ``1 + 2 skin`` of T, the cell lists within one cell of T
and writes neighbour lists of spheres whose references lie within ``1 + 1.5 skin`` of
T, and the nearest other tile of its colour is at least `MIN_TILE_CELLS` cells (``>= 4
(1 + skin)``) away. Each tile draws from its own stream, so the result, bit for bit,
does not depend on how many threads run the tiles or in which order they finish. The
lists have `sim.engine.compression.MC_LIST_START` entries (~15 are used at Phi 0.58),
and a tile's thread cannot grow them: when one fills up, the stage runs again from its
start with lists twice as long (the same result; at the default capacity this has not
been seen outside tests).
"""

from __future__ import annotations

import math
import os

import numpy as np
from numba import njit, prange

from .cells import layer_index, wrap_coord
from .compression import (
    _X,
    ACCEPTED,
    MC_LIST_START,
    REJECTED,
    _hits,
    _near_reference,
    _place,
    _try_move,
    list_capacity,
    mean_height,
    metropolis_rejects,
    work_arrays,
)
from .streams import below, stream_state, uniform

# numba's OpenMP layer (GNU libgomp) keeps idle threads spinning by default. On cores
# shared with other processes (other chains, other tenants) a spinning thread takes the
# core of the thread that still works on a tile, and every colour waits for its slowest
# tile: measured 4 x slower than one thread with one core busy elsewhere. Idle threads
# sleep instead (unless OMP_WAIT_POLICY is set already; read when libgomp loads, at the
# first parallel run).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

#: Narrowest tile (in MC cells of side >= 1 + skin): two tiles of one colour are then
#: at least this far apart, more than the reach of a trial's reads and writes (module
#: docstring: under 2 cells).
MIN_TILE_CELLS = 4


def tiles_per_side(ncells: int, want: float) -> int:
    """Tiles along one side of ``ncells`` cell columns (or slabs across ``ncells`` cell
    layers): 1 when ``ncells <= want``, else the fewest even number of tiles at most
    ``want`` columns wide, fewer where tiles would be narrower than `MIN_TILE_CELLS`
    (down to 1). Tiles no wider than asked keep a tile's rows within the caches
    (`tile_layout`)."""
    t = max(1, math.ceil(ncells / max(want, 1.0) - 1e-9))
    if t == 1:
        return 1
    if t % 2:
        t += 1
    while t > 1 and ncells // t < MIN_TILE_CELLS:
        t -= 2
    return max(t, 1)


def tile_spheres(block: int, tile_size: int | None) -> int:
    """The most spheres, about, of one MC tile: ``min(block, tile_size)``
    (`sim.RestructureParams.mc_block`, `mc_tile_size`), ``block`` without a tile size."""
    return int(block) if tile_size is None else min(int(block), int(tile_size))


def tile_layout(gi: np.ndarray, n_mobile: int, block: int) -> tuple[int, int, int]:
    """``(tx, ty, tz)``: the tiles of `tiles_per_side` for tiles of at most about
    ``block`` mobile spheres on the grid ``gi`` (the spheres spread evenly over its
    columns). Where the box is too narrow for tiles (``tx = ty = 1``), the tiles are
    slabs of whole cell layers instead, ``tz`` of them (the spheres spread evenly over
    the layers; each slab at least `MIN_TILE_CELLS` layers thick): a 10 x 10 d cell of
    2200 spheres has 7 columns a side, too few for tiles, and 22 layers.
    Rounding the tile count up rather than to the nearest keeps a tile of the default
    8192 spheres' rows (~250 bytes each) near the size of the caches: at N = 10^4 (15
    columns a side) it gives 2 x 2 tiles instead of none, and the MC of a cycle took
    0.52-0.65 s instead of 0.87-1.29 s (1.65 x, median of 8 pairs alternated in one
    process, 10 sweeps per tiling)."""
    nx, ny, nz = int(gi[0]), int(gi[1]), int(gi[2])
    per_column = max(n_mobile / (nx * ny), 1e-12)
    want = math.sqrt(block / per_column)
    tx, ty = tiles_per_side(nx, want), tiles_per_side(ny, want)
    tz = 1
    if tx == 1 and ty == 1:
        tz = tiles_per_side(nz, nz * block / max(n_mobile, 1e-12))
    return tx, ty, tz


@njit(cache=True)
def _column_tiles(n, t):
    """Tile index of each of ``n`` columns (shifted coordinates) for ``t`` tiles."""
    out = np.empty(n, dtype=np.int64)
    for c in range(n):
        out[c] = c * t // n
    return out


@njit(cache=True, inline="always", _nrt=False)
def _tile_of(x, y, wx, wy, colx, coly, ty):
    """The column tile of the (wrapped) point ``(x, y)``: ``colx``, ``coly`` give the
    tile index of each cell column under the tiling's shift (`_shifted_columns`), ``wx``,
    ``wy`` the cell sides (columns as `sim.engine.cells.cell_index` counts them)."""
    return colx[int(x / wx)] * ty + coly[int(y / wy)]


@njit(cache=True, inline="always", _nrt=False)
def _slab_of(z, colz, gi, gf):
    """The slab index of height ``z``: ``colz`` gives the slab of each cell layer of the
    grid ``(gi, gf)`` under the tiling's shift (`sim.engine.cells.layer_index`)."""
    return colz[layer_index(z, gi, gf)]


@njit(cache=True)
def _shifted_columns(out, tmap, shift):
    """``out[c]``: the tile index of column c under the shift (``out`` has one more
    entry, for ``x / w`` rounding up to the column count, which `cell_index` clips)."""
    n = tmap.shape[0]
    for c in range(n):
        out[c] = tmap[(c - shift + n) % n]
    out[n] = out[n - 1]


@njit(cache=True)
def _assign(W, mobile, gi, gf, colx, coly, ty, colz, tz, start, members, label):
    """Bucket the mobile spheres (in the order of ``mobile``) by tile: tile T holds
    ``members[start[T]:start[T + 1]]`` (labels ``(column tile) tz + slab``)."""
    lx = gf[0]
    ly = gf[1]
    wx = gf[3]
    wy = gf[4]
    nt = start.shape[0] - 1
    start[:] = 0
    for a in range(mobile.shape[0]):
        i = mobile[a]
        x = wrap_coord(W[i, _X], lx)
        y = wrap_coord(W[i, _X + 1], ly)
        t = _tile_of(x, y, wx, wy, colx, coly, ty) * tz
        if tz > 1:
            t += _slab_of(W[i, _X + 2], colz, gi, gf)
        label[a] = t
        start[t + 1] += 1
    for t in range(nt):
        start[t + 1] += start[t]
    fill = start[:nt].copy()
    for a in range(mobile.shape[0]):
        t = label[a]
        members[fill[t]] = mobile[a]
        fill[t] += 1


#: Distance (in d) from a tile's edges beyond which a point is taken to be inside without
#: asking `_tile_of`: far above the round-off of ``x / wx``, far below any move.
_EDGE = 1e-9


@njit(cache=True, _nrt=False)
def _extent(cols, a, w):
    """Start (wrapped) and width of tile index ``a`` along one side, from the tile index
    of each column under the shift (``cols``, `_shifted_columns`)."""
    n = cols.shape[0] - 1
    first = 0
    count = 0
    for c in range(n):
        if cols[c] == a:
            count += 1
            if cols[(c - 1 + n) % n] != a:  # the columns of a tile are contiguous (mod n)
                first = c
    return first * w, count * w


@njit(cache=True, _nrt=False)
def _run_tile(T, geo, start, members, W, rcl, mobile, is_mobile, nbl, cells, s, tally):
    """The ``k n_T`` trials of tile T (module docstring; ``k`` the last entry of ``geo``)
    from its stream ``s``; adds accepted, tried, re-references and trials rejected at
    the tile boundary to ``tally[T]``. Returns False if a list outgrew its bound."""
    colx, coly, ty, colz, tz, delta, temp, skin, lead_z, reps = geo
    lx = rcl.gf[0]
    ly = rcl.gf[1]
    wx = rcl.gf[3]
    wy = rcl.gf[4]
    half2 = 0.25 * skin * skin
    # the tile's extent: a point more than _EDGE inside it is in it (no rounding of
    # x / wx can move it across a column face), a point nearer its edges asks _tile_of;
    # its slab (tz > 1) is asked every time
    txy = T // tz
    slab = T % tz
    x0, xw = _extent(colx, txy // ty, wx)
    y0, yw = _extent(coly, txy % ty, wy)
    lo = start[T]
    size = start[T + 1] - lo
    acc = 0
    rerefs = 0
    boundary = 0
    ok = True
    for _t in range(size * reps):
        i = members[lo + below(s, size)]
        dx = delta * (uniform(s) - 0.5)
        dy = delta * (uniform(s) - 0.5)
        dz = delta * (uniform(s) - 0.5)
        z = W[i, _X + 2] + dz
        if z < 0.5:
            continue
        if dz > 0.0 and metropolis_rejects(uniform(s), dz / temp):
            continue
        x = wrap_coord(W[i, _X] + dx, lx)
        y = wrap_coord(W[i, _X + 1] + dy, ly)
        u = x - x0
        if u < 0.0:
            u += lx
        v = y - y0
        if v < 0.0:
            v += ly
        if not (_EDGE < u < xw - _EDGE and _EDGE < v < yw - _EDGE) and (
            _tile_of(x, y, wx, wy, colx, coly, ty) != txy
        ):
            boundary += 1
            continue
        if tz > 1 and _slab_of(z, colz, rcl.gi, rcl.gf) != slab:
            boundary += 1
            continue
        if _near_reference(i, x, y, z, W, lx, ly, half2):
            # the common case: the list decides, and no re-reference is due
            if not _hits(i, x, y, z, W, nbl, lx, ly):
                _place(i, x, y, z, W)
                acc += 1
            continue
        res, rr = _try_move(i, x, y, z, W, rcl, is_mobile, nbl, cells, skin, lead_z)
        rerefs += rr
        if res == ACCEPTED:
            acc += 1
        elif res != REJECTED:  # a list at its geometric bound is full: overlapping spheres
            ok = False
            break
    tally[T, 0] += acc
    tally[T, 1] += size * reps
    tally[T, 2] += rerefs
    tally[T, 3] += boundary
    return ok


@njit(cache=True, parallel=True)
def _colour_parallel(
    tiles, geo, start, members, W, rcl, mobile, is_mobile, nbl, cells, states, tally
):
    """The tiles of one colour, on numba's threads (they share no data)."""
    ok = np.ones(tiles.shape[0], dtype=np.bool_)
    for k in prange(tiles.shape[0]):
        T = tiles[k]
        ok[k] = _run_tile(
            T,
            geo,
            start,
            members,
            W,
            rcl,
            mobile,
            is_mobile,
            nbl,
            cells[k],
            states[T],
            tally,
        )
    return ok.all()


@njit(cache=True)
def _colour_serial(
    tiles, geo, start, members, W, rcl, mobile, is_mobile, nbl, cells, states, tally
):
    """The tiles of one colour, one after the other (the same result as in parallel)."""
    for k in range(tiles.shape[0]):
        T = tiles[k]
        if not _run_tile(
            T,
            geo,
            start,
            members,
            W,
            rcl,
            mobile,
            is_mobile,
            nbl,
            cells[0],
            states[T],
            tally,
        ):
            return False
    return True


@njit(cache=True)
def _colours(tx, ty, tz):
    """The tile labels of each colour (rows), for ``tx x ty x tz`` tiles (label
    ``(a ty + b) tz + c``; the colour is the parity of each index along a side cut in
    more than one)."""
    px = 2 if tx > 1 else 1
    py = 2 if ty > 1 else 1
    pz = 2 if tz > 1 else 1
    per = (tx // px) * (ty // py) * (tz // pz)
    out = np.empty((px * py * pz, per), dtype=np.int64)
    fill = np.zeros(px * py * pz, dtype=np.int64)
    for a in range(tx):
        for b in range(ty):
            for c in range(tz):
                k = ((a % px) * py + b % py) * pz + c % pz
                out[k, fill[k]] = (a * ty + b) * tz + c
                fill[k] += 1
    return out


@njit(cache=True)
def _tiled_kernel(
    pos,
    mobile,
    gi,
    gf,
    delta,
    temp,
    sweeps,
    window,
    tol,
    master,
    states,
    skin,
    tx,
    ty,
    tz,
    parallel,
    capacity,
    tile_sweeps,
    lead_z,
):
    """The sweeps (module docstring), ``tile_sweeps`` of them per tiling, with neighbour
    lists of ``capacity`` entries; moves ``pos`` only at the end. ``accepted`` is -2
    when a list filled up (run again with longer lists: the lists never decide the
    outcome) and -1 when one outgrew its geometric bound (only possible with
    overlapping spheres)."""
    n = pos.shape[0]
    nm = mobile.shape[0]
    nx = gi[0]
    ny = gi[1]
    nz = gi[2]
    bound = list_capacity(skin)
    W, rcl, is_mobile, nbl = work_arrays(pos, mobile, gi, gf, skin, capacity, lead_z)
    if nbl.shape[0] == 0:
        return -1, 0, 0, 0, 0
    full = -1 if nbl.shape[1] - 1 >= bound else -2
    colours = _colours(tx, ty, tz)
    ncol = colours.shape[0]
    per = colours.shape[1]
    cells = np.empty((per, 27), dtype=np.int64)
    txmap = _column_tiles(nx, tx)
    tymap = _column_tiles(ny, ty)
    tzmap = _column_tiles(nz, tz)
    colx = np.empty(nx + 1, dtype=np.int64)
    coly = np.empty(ny + 1, dtype=np.int64)
    colz = np.empty(nz + 1, dtype=np.int64)
    nt = tx * ty * tz
    start = np.zeros(nt + 1, dtype=np.int64)
    members = np.empty(nm, dtype=np.int64)
    label = np.empty(nm, dtype=np.int64)
    tally = np.zeros((nt, 4), dtype=np.int64)
    order = np.arange(ncol)
    done = 0
    z_ref = mean_height(W, mobile)
    while done < sweeps:
        reps = min(tile_sweeps, sweeps - done)
        if window > 0:
            reps = min(reps, window - done % window)
        sx = below(master, nx) if tx > 1 else 0
        sy = below(master, ny) if ty > 1 else 0
        sz = below(master, nz) if tz > 1 else 0
        for k in range(ncol - 1, 0, -1):  # a random order of the colours (Fisher-Yates)
            r = below(master, k + 1)
            tmp = order[k]
            order[k] = order[r]
            order[r] = tmp
        _shifted_columns(colx, txmap, sx)
        _shifted_columns(coly, tymap, sy)
        _shifted_columns(colz, tzmap, sz)
        _assign(W, mobile, gi, gf, colx, coly, ty, colz, tz, start, members, label)
        geo = (colx, coly, ty, colz, tz, delta, temp, skin, lead_z, reps)
        for c in range(ncol):
            tiles = colours[order[c]]
            args = (tiles, geo, start, members, W, rcl, mobile, is_mobile, nbl, cells)
            ok = (
                _colour_parallel(*args, states, tally)
                if parallel
                else _colour_serial(*args, states, tally)
            )
            if not ok:
                return full, 0, 0, 0, 0
        done += reps
        if window > 0 and done % window == 0:
            zm = mean_height(W, mobile)
            if z_ref - zm < tol:
                break
            z_ref = zm
    for k in range(n):
        for d in range(3):
            pos[k, d] = W[k, _X + d]
    t = tally.sum(axis=0)
    return t[0], t[1], done, t[2], t[3]


def mc_compress_tiled(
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
    block: int,
    threads: int,
    list_start: int = MC_LIST_START,
    tile_sweeps: int = 1,
    lead_z: float = 0.0,
) -> tuple[int, int, int, int, int]:
    """The compression on checkerboard tiles of at most about ``block`` mobile spheres
    (module docstring; `sim.engine.compression.mc_compress` validates the arguments and
    calls it when `tile_layout` gives more than one tile), ``tile_sweeps`` sweeps per
    tiling, the tiles of a colour on ``threads`` threads (the result does not depend on
    it). Returns ``(accepted, tried, sweeps_done, rereferences, boundary)``, the last the
    trials rejected for leaving their tile; ``accepted = -1`` if a list outgrew its bound
    (only possible with overlapping spheres). Lists start with ``list_start`` entries,
    references ``lead_z`` below the spheres (`sim.engine.compression.MC_LEAD`)."""
    import numba

    tx, ty, tz = tile_layout(gi, int(mobile.shape[0]), block)
    root = np.random.SeedSequence(seed)
    master = stream_state(root.spawn(1)[0])
    states = np.stack([stream_state(c) for c in root.spawn(tx * ty * tz)])
    per_colour = _colours(tx, ty, tz).shape[1]
    parallel = threads > 1 and per_colour >= 2
    before = numba.get_num_threads()
    if parallel:
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        capacity = list_start
        while True:
            # lists too short for a tile's thread to grow them: the stage runs again,
            # from the same positions and streams, with lists twice as long (the same
            # result: the lists decide which pairs are tested, never the outcome)
            args = (pos, mobile, gi, gf, delta, temp, sweeps, window, tol, master.copy())
            tiling = (skin, tx, ty, tz, parallel)
            out = _tiled_kernel(*args, states.copy(), *tiling, capacity, tile_sweeps, lead_z)
            if out[0] != -2:
                return out
            capacity = 2 * capacity + 1
    finally:
        numba.set_num_threads(before)
