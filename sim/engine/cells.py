"""Cell lists and periodic geometry for the simulator: periodic in x and y, open
(clamped) in z.

A grid travels as one `CellList` (a namedtuple of arrays, which numba kernels take as a
single argument):

- ``gi = [nx, ny, nz]`` (int64),
- ``gf = [lx, ly, z0, wx, wy, wz]`` (float64): box lengths, the bottom of the grid and
  the cell sides (``wx = lx / nx`` ...),
- ``head[c]``, ``nxt[i]``, ``prv[i]``, ``cell[i]``: doubly linked lists of the spheres
  in each cell, so a sphere moves between cells in O(1) and there is no capacity limit.

The z index is clamped to ``[0, nz - 1]``: a clamped cell simply holds a superset of its
spheres, so a 27-cell neighbour scan stays exact (only slower) for spheres above or below
the grid. The neighbour scan (`neighbour_cells`, used by `gather` and `overlaps_any`) is
exact for any distance up to ``min(wx, wy, wz)``; it requires ``nx, ny >= 3`` so that no
cell is visited twice.

Periodic geometry has one form each: `wrap_coord` maps a coordinate into ``[0, L)``,
`min_image` folds a coordinate difference to its minimum image.
"""

# The kernels that allocate nothing are compiled with _nrt=False (no reference counting of
# their array arguments at every call; see sim.engine.drop_and_roll): same arithmetic.

from __future__ import annotations

import math
import os
from typing import NamedTuple

import numpy as np
from numba import njit

#: Estimated bytes per grid cell (the ``head`` entry) and per sphere (positions, the
#: linked lists and the per-sphere work arrays of the kernels, the packings returned;
#: measured ~730 B per sphere at N = 10^5, plus ~240 B for the drop and roll's
#: `NeighbourLists`), used to refuse systems whose cell lists would not fit in memory
#: before allocating them.
BYTES_PER_CELL = 8
BYTES_PER_SPHERE = 1024


class CellList(NamedTuple):
    """A cell grid and its linked lists (see the module docstring)."""

    gi: np.ndarray
    gf: np.ndarray
    head: np.ndarray
    nxt: np.ndarray
    prv: np.ndarray
    cell: np.ndarray


def make_grid(lx: float, ly: float, zmin: float, zmax: float, cell: float):
    """Grid description ``(gi, gf)`` with cell sides ``>= cell`` covering ``[zmin, zmax]``.

    Raises `ValueError` if the box is narrower than three cells (``lx or ly < 3 cell``).
    """
    nx = int(math.floor(lx / cell))
    ny = int(math.floor(ly / cell))
    if nx < 3 or ny < 3:
        raise ValueError(
            f"box too small for the cell lists: lx={lx}, ly={ly} must be >= 3 x {cell:.4g} "
            "(contact distance plus the largest single move)"
        )
    nz = max(3, int(math.floor((zmax - zmin) / cell)) + 1)
    gi = np.array([nx, ny, nz], dtype=np.int64)
    gf = np.array([lx, ly, zmin, lx / nx, ly / ny, cell], dtype=np.float64)
    return gi, gf


def grid_cells(lx: float, ly: float, zmin: float, zmax: float, cell: float) -> int:
    """Number of cells `make_grid` would allocate (for memory estimates)."""
    nx = max(int(math.floor(lx / cell)), 1)
    ny = max(int(math.floor(ly / cell)), 1)
    nz = max(3, int(math.floor((zmax - zmin) / cell)) + 1)
    return nx * ny * nz


@njit(cache=True, inline="always", _nrt=False)
def wrap_coord(x, length):
    """``x`` mapped into ``[0, length)`` (periodic coordinate)."""
    if x < 0.0 or x >= length:
        x -= length * math.floor(x / length)
        if x >= length:
            x = 0.0
    return x


@njit(cache=True, inline="always", _nrt=False)
def min_image(d, half, length):
    """Minimum image of a periodic coordinate difference ``d`` (``|d| < 1.5 length``,
    ``half = length / 2``)."""
    if d > half:
        return d - length
    if d < -half:
        return d + length
    return d


@njit(cache=True, inline="always", _nrt=False)
def min_image_flat(d, half, length):
    """`min_image` without branches, for scans over candidates of which an unpredictable
    share is in reach: subtracts ``length``, ``-length`` or ``0`` (selects), the same
    value to the bit, signed zeros included."""
    return d - (length if d > half else (-length if d < -half else 0.0))


@njit(cache=True, inline="always", _nrt=False)
def layer_index(z, gi, gf):
    """The cell layer of height ``z``, clipped to the grid (`cell_index`'s ``iz``)."""
    iz = int(math.floor((z - gf[2]) / gf[5]))
    if iz < 0:
        iz = 0
    elif iz >= gi[2]:
        iz = gi[2] - 1
    return iz


@njit(cache=True, _nrt=False)
def cell_index(x, y, z, gi, gf):
    nx, ny, nz = gi[0], gi[1], gi[2]
    ix = int(x / gf[3])
    iy = int(y / gf[4])
    iz = layer_index(z, gi, gf)
    if ix < 0:
        ix = 0
    elif ix >= nx:
        ix = nx - 1
    if iy < 0:
        iy = 0
    elif iy >= ny:
        iy = ny - 1
    return (ix * ny + iy) * nz + iz


@njit(cache=True, _nrt=False)
def cell_insert(i, c, cl):
    h = cl.head[c]
    cl.nxt[i] = h
    cl.prv[i] = -1
    if h >= 0:
        cl.prv[h] = i
    cl.head[c] = i
    cl.cell[i] = c


@njit(cache=True, _nrt=False)
def cell_remove(i, cl):
    c = cl.cell[i]
    p = cl.prv[i]
    q = cl.nxt[i]
    if p >= 0:
        cl.nxt[p] = q
    else:
        cl.head[c] = q
    if q >= 0:
        cl.prv[q] = p
    cl.nxt[i] = -1
    cl.prv[i] = -1
    cl.cell[i] = -1


@njit(cache=True)
def empty_cells(n, gi, gf):
    """An empty `CellList` for ``n`` spheres on the grid ``(gi, gf)``."""
    return CellList(
        gi,
        gf,
        -np.ones(gi[0] * gi[1] * gi[2], dtype=np.int64),
        -np.ones(n, dtype=np.int64),
        -np.ones(n, dtype=np.int64),
        -np.ones(n, dtype=np.int64),
    )


@njit(cache=True)
def build_cells(pos, present, gi, gf):
    """A `CellList` on the grid ``(gi, gf)`` holding the spheres ``i`` where
    ``present[i]``."""
    n = pos.shape[0]
    cl = empty_cells(n, gi, gf)
    for i in range(n):
        if present[i]:
            c = cell_index(pos[i, 0], pos[i, 1], pos[i, 2], gi, gf)
            cell_insert(i, c, cl)
    return cl


@njit(cache=True)
def build_cells_in_order(pos, order, gi, gf):
    """A `CellList` holding every sphere, inserted in the order ``order`` (so that the
    lists read as those `build_cells` makes for the spheres numbered by ``order``)."""
    n = pos.shape[0]
    cl = empty_cells(n, gi, gf)
    for k in range(order.shape[0]):
        i = order[k]
        c = cell_index(pos[i, 0], pos[i, 1], pos[i, 2], gi, gf)
        cell_insert(i, c, cl)
    return cl


@njit(cache=True, inline="always", _nrt=False)
def cell_update(i, pos, cl):
    """Move sphere i to the cell of its (wrapped) position if that changed (inlined into
    its callers, like the drop and roll's other per-turn kernels here: see
    `sim.engine.drop_and_roll`, "Kernels inlined into the turn")."""
    c = cell_index(pos[i, 0], pos[i, 1], pos[i, 2], cl.gi, cl.gf)
    if c != cl.cell[i]:
        cell_remove(i, cl)
        cell_insert(i, c, cl)


@njit(cache=True, _nrt=False)
def wrap(pos, i, gf):
    """Sphere i's x and y mapped into the periodic cell ``[0, lx) x [0, ly)``."""
    pos[i, 0] = wrap_coord(pos[i, 0], gf[0])
    pos[i, 1] = wrap_coord(pos[i, 1], gf[1])


@njit(cache=True, inline="always", _nrt=False)
def _cell_and_gaps(x0, x1, x2, gi, gf):
    """The cell ``(ix, iy, iz)`` of the point and its distances to the cell's lower and
    upper faces in x, y and z (``>= 0``): how far the neighbouring cells are."""
    ny, nz = gi[1], gi[2]
    c = cell_index(x0, x1, x2, gi, gf)
    iz0 = c % nz
    iy0 = (c // nz) % ny
    ix0 = c // (nz * ny)
    gxm = max(x0 - ix0 * gf[3], 0.0)
    gxp = max((ix0 + 1) * gf[3] - x0, 0.0)
    gym = max(x1 - iy0 * gf[4], 0.0)
    gyp = max((iy0 + 1) * gf[4] - x1, 0.0)
    gzm = max(x2 - (gf[2] + iz0 * gf[5]), 0.0)
    gzp = max(gf[2] + (iz0 + 1) * gf[5] - x2, 0.0)
    return ix0, iy0, iz0, gxm, gxp, gym, gyp, gzm, gzp


@njit(cache=True, inline="always", _nrt=False)
def _periodic(i, n):
    """A cell index at most one step outside ``0 .. n - 1`` folded back (periodic)."""
    if i < 0:
        return i + n
    if i >= n:
        return i - n
    return i


@njit(cache=True, _nrt=False)
def neighbour_cells(x0, x1, x2, gi, gf, out, reach):
    """The cells around the point that can hold a sphere centre within ``reach`` of it
    (at most the 27 of the 3 x 3 x 3 block, periodic in x and y, clipped in z): writes
    their indices into ``out[:27]`` in scan order (-x before +x, then -y before +y, then
    -z before +z) and returns how many. A cell of the block is left out when the box
    distance from the point to it exceeds ``reach`` (with a 1e-9 margin for round-off),
    so the spheres found, and their order, are those of the full block scan. Every
    sphere within ``min(wx, wy, wz)`` of the point lies in the block."""
    nx, ny, nz = gi[0], gi[1], gi[2]
    ix0, iy0, iz0, gxm, gxp, gym, gyp, gzm, gzp = _cell_and_gaps(x0, x1, x2, gi, gf)
    r = reach + 1e-9
    r2 = r * r
    k = 0
    for ddx in range(-1, 2):
        ix = _periodic(ix0 + ddx, nx)
        gx = gxm if ddx < 0 else (gxp if ddx > 0 else 0.0)
        for ddy in range(-1, 2):
            iy = _periodic(iy0 + ddy, ny)
            gy = gym if ddy < 0 else (gyp if ddy > 0 else 0.0)
            gxy = gx * gx + gy * gy
            if gxy > r2:
                continue
            for ddz in range(-1, 2):
                iz = iz0 + ddz
                if iz < 0 or iz >= nz:
                    continue
                gz = gzm if ddz < 0 else (gzp if ddz > 0 else 0.0)
                if gxy + gz * gz > r2:
                    continue
                out[k] = (ix * ny + iy) * nz + iz
                k += 1
    return k


@njit(cache=True, _nrt=False)
def gather(i, x0, x1, x2, pos, cl, rmax, ids, dvec, cells):
    """Neighbours j != i with centre within ``rmax`` of the point ``(x0, x1, x2)``.

    ``cells`` is a scratch array of 27 int64 (`neighbour_cells`). Writes ids and the
    minimum-image displacements ``x - x_j`` into ``ids``/``dvec``; returns the count
    (at most ``ids.shape[0]``; if more neighbours exist the count returned is ``-1``,
    which callers treat as an error).
    """
    lx = cl.gf[0]
    ly = cl.gf[1]
    hx = 0.5 * lx
    hy = 0.5 * ly
    nc = neighbour_cells(x0, x1, x2, cl.gi, cl.gf, cells, rmax)
    r2 = rmax * rmax
    cnt = 0
    cap = ids.shape[0]
    for k in range(nc):
        j = cl.head[cells[k]]
        while j >= 0:
            if j != i:
                dx = min_image(x0 - pos[j, 0], hx, lx)
                dy = min_image(x1 - pos[j, 1], hy, ly)
                dz = x2 - pos[j, 2]
                d2 = dx * dx + dy * dy + dz * dz
                if d2 <= r2:
                    if cnt >= cap:
                        return -1
                    ids[cnt] = j
                    dvec[cnt, 0] = dx
                    dvec[cnt, 1] = dy
                    dvec[cnt, 2] = dz
                    cnt += 1
            j = cl.nxt[j]
    return cnt


@njit(cache=True)
def overlaps_any(i, x0, x1, x2, pos, cl, sigma2, cells):
    """True if a sphere j != i has centre closer than ``sqrt(sigma2)`` to the point
    (``cells``: scratch array of 27 int64)."""
    lx = cl.gf[0]
    ly = cl.gf[1]
    hx = 0.5 * lx
    hy = 0.5 * ly
    nc = neighbour_cells(x0, x1, x2, cl.gi, cl.gf, cells, math.sqrt(sigma2))
    for k in range(nc):
        j = cl.head[cells[k]]
        while j >= 0:
            if j != i:
                dx = min_image(x0 - pos[j, 0], hx, lx)
                dy = min_image(x1 - pos[j, 1], hy, ly)
                dz = x2 - pos[j, 2]
                if dx * dx + dy * dy + dz * dz < sigma2:
                    return True
            j = cl.nxt[j]
    return False


@njit(cache=True)
def worst_overlap(pos, cl, sigma2, cells):
    """The pair ``(i, j)``, ``i < j``, with the smallest squared centre distance below
    ``sigma2`` (``(-1, -1, sigma2)`` if none), and that squared distance; also returns the
    number of such pairs. Each pair is found once (from its lower id)."""
    lx = cl.gf[0]
    ly = cl.gf[1]
    hx = 0.5 * lx
    hy = 0.5 * ly
    reach = math.sqrt(sigma2)
    bi = -1
    bj = -1
    best = sigma2
    count = 0
    for i in range(pos.shape[0]):
        if cl.cell[i] < 0:
            continue
        x0 = pos[i, 0]
        x1 = pos[i, 1]
        x2 = pos[i, 2]
        nc = neighbour_cells(x0, x1, x2, cl.gi, cl.gf, cells, reach)
        for k in range(nc):
            j = cl.head[cells[k]]
            while j >= 0:
                if j > i:
                    dx = min_image(x0 - pos[j, 0], hx, lx)
                    dy = min_image(x1 - pos[j, 1], hy, ly)
                    dz = x2 - pos[j, 2]
                    d2 = dx * dx + dy * dy + dz * dz
                    if d2 < sigma2:
                        count += 1
                        if d2 < best or bi < 0:
                            best = d2
                            bi = i
                            bj = j
                j = cl.nxt[j]
    return bi, bj, best, count


def available_memory() -> int:
    """Bytes of memory available to a new allocation (``MemAvailable`` of
    /proc/meminfo, else the physical memory)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 2**62


class SystemSizeError(ValueError):
    """A system too large for the memory of this machine (refused before allocating)."""


def check_memory(n: int, n_cells: int, where: str) -> int:
    """Refuse (`SystemSizeError`) a system of ``n`` spheres on ``n_cells`` grid cells
    whose estimated memory, ``BYTES_PER_SPHERE n + BYTES_PER_CELL n_cells``, exceeds
    half of the memory available now; returns the estimate in bytes."""
    need = BYTES_PER_SPHERE * int(n) + BYTES_PER_CELL * int(n_cells)
    avail = available_memory()
    if need > avail // 2:
        raise SystemSizeError(
            f"{where}: {n} spheres on {n_cells} cells need about {need / 1e9:.3g} GB "
            f"({BYTES_PER_SPHERE} B per sphere for positions, cell lists and work arrays, "
            f"{BYTES_PER_CELL} B per cell), more than half of the {avail / 1e9:.3g} GB "
            "of memory available: use fewer spheres or a wider cell"
        )
    return need


class NeighbourLists(NamedTuple):
    """Per-sphere neighbour lists with a skin, for a stage in which every sphere moves a
    little at a time (the drop and roll; the scheme of `sim.engine.compression`, with a
    skin of its own in z).

    Each sphere ``i`` has a reference position ``ref[i]`` within ``skin / 2``
    horizontally and ``skin_z / 2`` vertically of its position, and ``lst[i, :cnt[i]]``
    holds every ``j`` whose reference is in reach of ``ref[i]`` (`_in_reach`: horizontal
    distance less ``skin`` and vertical distance less ``skin_z`` within ``rmax``; minimum
    image), so that every sphere within ``rmax`` of sphere ``i`` is in its list; the
    lists are symmetric. A sphere that moves out of its box around the reference is
    re-referenced (`must_rereference`, `rereference`). The reference is put below the
    sphere, by the lead ``lead skin_z / 2`` (``0 <= lead < 1``, `make_lists`), so that a
    falling sphere, which moves down only, crosses its box of height ``skin_z`` from
    near its top: it falls ``(1 + lead) skin_z / 2`` before the next re-reference
    instead of ``skin_z / 2``. The lists hold every sphere within ``rmax`` of sphere
    ``i`` wherever the box is, so the lead changes how often a sphere is re-referenced,
    never a result. ``rcl`` is a cell list of the references on cells as wide as the
    reach.

    Where a neighbour comes in the cell scan of ``cl`` (`gather`: the 27 cells in scan
    order, each from its head) is `scan_key`: the scan rank of its cell relative to the
    sphere's, then ``stamp``, the time it entered its cell of ``cl`` (latest first:
    `cell_insert` puts a sphere at the head), kept by `note_cell` with the cell
    coordinates ``cxyz`` of each sphere. ``par`` is
    ``[skin, skin_z, rmax + 1e-9, lead skin_z / 2, skin / 2, skin_z / 2,
    rmax + 1e-9 + skin_z, (rmax + 1e-9 + skin)^2]``, ``clock`` ``[the last stamp
    given, the last mark given]``;
    ``mark[j]`` is the mark of the last re-reference that found ``j`` still in reach
    (`rereference`).
    """

    ref: np.ndarray
    rcl: CellList
    lst: np.ndarray
    cnt: np.ndarray
    stamp: np.ndarray
    cxyz: np.ndarray
    par: np.ndarray
    clock: np.ndarray
    mark: np.ndarray


#: Initial capacity of a neighbour list (`make_lists`); doubled when one fills up.
LIST_START = 32


@njit(cache=True, _nrt=False)
def lists_fit(cl, rmax, skin, skin_z):
    """Whether neighbour lists of horizontal reach ``rmax + skin`` fit the box of ``cl``:
    a grid of cells at least that wide, at least 3 of them across (minimum images then
    stay unique and obey the triangle inequality)."""
    reach = rmax + skin + 1e-9
    return skin_z > 0.0 and cl.gf[0] >= 3.0 * reach and cl.gf[1] >= 3.0 * reach


@njit(cache=True, inline="always", _nrt=False)
def _in_reach(dx, dy, dz, par):
    """Whether references ``(dx, dy, dz)`` apart are neighbours: the distance ``rmax``
    widened by ``skin`` horizontally and ``skin_z`` vertically (``par``). Without
    branches (the rebuilds test candidates of which an unpredictable share is in reach);
    the bounds ``par[6]``, ``par[7]`` give the result of the test that returned early
    beyond them, to the bit."""
    h2 = dx * dx + dy * dy
    adz = abs(dz)
    q = max(math.sqrt(h2) - par[0], 0.0)
    w = max(adz - par[1], 0.0)
    return (adz <= par[6]) & (h2 <= par[7]) & (q * q + w * w <= par[2] * par[2])


@njit(cache=True, _nrt=False)
def _reference_cells(x0, x1, x2, gi, gf, out, par):
    """`neighbour_cells` of the references' grid, keeping the cells that can hold a
    reference in reach (`_in_reach`) of one at the point (their order does not matter)."""
    nx, ny, nz = gi[0], gi[1], gi[2]
    ix0, iy0, iz0, gxm, gxp, gym, gyp, gzm, gzp = _cell_and_gaps(x0, x1, x2, gi, gf)
    rl = par[2] + 1e-9
    k = 0
    for ddx in range(-1, 2):
        ix = _periodic(ix0 + ddx, nx)
        gx = gxm if ddx < 0 else (gxp if ddx > 0 else 0.0)
        for ddy in range(-1, 2):
            iy = _periodic(iy0 + ddy, ny)
            gy = gym if ddy < 0 else (gyp if ddy > 0 else 0.0)
            q = max(math.sqrt(gx * gx + gy * gy) - par[0], 0.0)
            if q > rl:
                continue
            for ddz in range(-1, 2):
                iz = iz0 + ddz
                if iz < 0 or iz >= nz:
                    continue
                gz = gzm if ddz < 0 else (gzp if ddz > 0 else 0.0)
                w = max(gz - par[1], 0.0)
                if q * q + w * w > rl * rl:
                    continue
                out[k] = (ix * ny + iy) * nz + iz
                k += 1
    return k


@njit(cache=True, inline="always", _nrt=False)
def _reach_scan(i, x0, x1, x2, ref, rcl, lst, par, cells):
    """Sphere ``i``'s list rebuilt from the references' cells around the point: every
    ``j != i`` in reach (`_in_reach`) written into ``lst[i]``, in the cells' order.
    Branch-free: each candidate is written at the end of the list and the count advanced
    when it is in reach. Returns the count, or -1 when one in reach does not fit."""
    cap = lst.shape[1]
    lx = rcl.gf[0]
    ly = rcl.gf[1]
    hx = 0.5 * lx
    hy = 0.5 * ly
    nc = _reference_cells(x0, x1, x2, rcl.gi, rcl.gf, cells, par)
    m = 0
    for k in range(nc):
        j = rcl.head[cells[k]]
        while j >= 0:
            dx = min_image_flat(x0 - ref[j, 0], hx, lx)
            dy = min_image_flat(x1 - ref[j, 1], hy, ly)
            inr = _in_reach(dx, dy, x2 - ref[j, 2], par) & (j != i)
            if m < cap:
                lst[i, m] = j
                m += inr
            elif inr:
                return -1
            j = rcl.nxt[j]
    return m


@njit(cache=True)
def _fill_lists(nl_ref, rcl, lst, cnt, par, cells):
    """Every list from the references (``False`` if one would exceed the capacity)."""
    n = nl_ref.shape[0]
    for i in range(n):
        cnt[i] = 0
    for i in range(n):
        m = _reach_scan(i, nl_ref[i, 0], nl_ref[i, 1], nl_ref[i, 2], nl_ref, rcl, lst, par, cells)
        if m < 0:
            return False
        cnt[i] = m
    return True


@njit(cache=True)
def make_lists(pos, cl, rmax, skin, skin_z, lead=0.0):
    """`NeighbourLists` of reach ``rmax + skin`` for the spheres of ``cl`` at ``pos``
    (`lists_fit` must hold), growing the capacity until every list fits; empty ones (of
    the same type) if ``skin <= 0``. Every reference is put ``lead skin_z / 2`` below
    its sphere (``0 <= lead < 1``; `NeighbourLists`)."""
    if not (lead >= 0.0 and lead < 1.0):
        raise ValueError("make_lists: lead must be in [0, 1) (a fraction of skin_z / 2)")
    n = pos.shape[0]
    gi = cl.gi
    gf = cl.gf
    if skin <= 0.0:  # no lists (the cell scan is used): empty arrays of the same types
        gi0 = np.ones(3, dtype=np.int64)
        return NeighbourLists(
            np.empty((0, 3)),
            empty_cells(0, gi0, gf.copy()),
            np.empty((0, 1), dtype=np.int32),
            np.empty(0, dtype=np.int64),
            np.empty(0, dtype=np.int64),
            np.empty((0, 3), dtype=np.int64),
            np.zeros(8),
            np.zeros(2, dtype=np.int64),
            np.empty(0, dtype=np.int64),
        )
    # cells as wide as the reach in each direction
    reach_xy = rmax + skin + 1e-9
    reach_z = rmax + skin_z + 1e-9
    lx = gf[0]
    ly = gf[1]
    nx = int(math.floor(lx / reach_xy))
    ny = int(math.floor(ly / reach_xy))
    zspan = gi[2] * gf[5]
    nz = max(3, int(math.floor(zspan / reach_z)) + 1)
    gi_r = np.array([nx, ny, nz], dtype=np.int64)
    gf_r = np.array([lx, ly, gf[2], lx / nx, ly / ny, reach_z], dtype=np.float64)
    rl = rmax + 1e-9
    below = lead * 0.5 * skin_z
    par = np.array(
        [skin, skin_z, rl, below, 0.5 * skin, 0.5 * skin_z, rl + skin_z, (rl + skin) ** 2]
    )
    ref = pos.copy()
    ref[:, 2] -= below
    rcl = build_cells(ref, np.ones(n, dtype=np.bool_), gi_r, gf_r)
    cells = np.empty(27, dtype=np.int64)
    cnt = np.zeros(n, dtype=np.int64)
    cap = LIST_START
    lst = np.empty((n, cap), dtype=np.int32)
    while not _fill_lists(ref, rcl, lst, cnt, par, cells):
        cap *= 2
        lst = np.empty((n, cap), dtype=np.int32)
    # the cells' insertion order of cl: the head entered last
    stamp = np.zeros(n, dtype=np.int64)
    for c in range(cl.head.shape[0]):
        j = cl.head[c]
        k = 0
        while j >= 0:
            stamp[j] = -k
            k += 1
            j = cl.nxt[j]
    cxyz = np.empty((n, 3), dtype=np.int64)
    for j in range(n):
        _set_cxyz(j, cl, cxyz)
    clock = np.zeros(2, dtype=np.int64)
    return NeighbourLists(ref, rcl, lst, cnt, stamp, cxyz, par, clock, np.zeros(n, np.int64))


@njit(cache=True)
def grow_lists(nl, cells):
    """``nl`` with lists of twice the capacity, refilled from the references."""
    cap = nl.lst.shape[1]
    while True:
        cap *= 2
        lst = np.empty((nl.ref.shape[0], cap), dtype=np.int32)
        if _fill_lists(nl.ref, nl.rcl, lst, nl.cnt, nl.par, cells):
            break
    return NeighbourLists(nl.ref, nl.rcl, lst, nl.cnt, nl.stamp, nl.cxyz, nl.par, nl.clock, nl.mark)


@njit(cache=True, _nrt=False)
def _set_cxyz(j, cl, cxyz):
    c = cl.cell[j]
    nz = cl.gi[2]
    ny = cl.gi[1]
    cxyz[j, 2] = c % nz
    cxyz[j, 1] = (c // nz) % ny
    cxyz[j, 0] = c // (nz * ny)


@njit(cache=True, inline="always", _nrt=False)
def note_cell(i, c_before, cl, nl):
    """After sphere ``i`` moved: if `cell_update` moved it to another cell of ``cl`` (to
    that cell's head), give it the next stamp and its new cell coordinates."""
    if cl.cell[i] != c_before:
        nl.clock[0] += 1
        nl.stamp[i] = nl.clock[0]
        _set_cxyz(i, cl, nl.cxyz)


@njit(cache=True, inline="always", _nrt=False)
def must_rereference(i, pos, nl):
    """Whether sphere ``i`` has moved from its reference by more than ``skin / 2``
    horizontally or ``skin_z / 2`` vertically."""
    lx = nl.rcl.gf[0]
    ly = nl.rcl.gf[1]
    dx = min_image(pos[i, 0] - nl.ref[i, 0], 0.5 * lx, lx)
    dy = min_image(pos[i, 1] - nl.ref[i, 1], 0.5 * ly, ly)
    dz = pos[i, 2] - nl.ref[i, 2]
    h = nl.par[4]
    return dx * dx + dy * dy > h * h or abs(dz) > nl.par[5]


@njit(cache=True, _nrt=False)
def rereference(i, pos, nl, cells):
    """Sphere ``i``'s reference := its position, lowered by the lead (``par[3]``,
    `NeighbourLists`); its list rebuilt from the cell list of
    the references, and ``i`` removed from the lists of the neighbours that left it and
    added to those of the ones that entered it. Returns ``False`` if a list would
    overflow (the caller then refills every list with a larger capacity, `grow_lists`,
    which the updated references make consistent).

    An old neighbour still in reach of the new reference (`_in_reach`, the same test to
    the bit as the rebuild's) gets the re-reference's mark (``nl.mark``, from a counter)
    and keeps ``i`` in its list; the rebuild appends ``i`` to the lists of the unmarked
    ones. Removing ``i`` from every old neighbour's list and appending it to every new
    one's, as earlier versions did, leaves the same sets, and the order of a list decides
    nothing (the turn orders its contacts by `scan_key`, which no two neighbours
    share)."""
    lst = nl.lst
    cnt = nl.cnt
    ref = nl.ref
    rcl = nl.rcl
    mark = nl.mark
    cap = lst.shape[1]
    nl.clock[1] += 1
    token = nl.clock[1]
    ref[i, 0] = pos[i, 0]
    ref[i, 1] = pos[i, 1]
    ref[i, 2] = pos[i, 2] - nl.par[3]
    cell_update(i, ref, rcl)
    par = nl.par
    lx = rcl.gf[0]
    ly = rcl.gf[1]
    hx = 0.5 * lx
    hy = 0.5 * ly
    x0 = ref[i, 0]
    x1 = ref[i, 1]
    x2 = ref[i, 2]
    for a in range(cnt[i]):
        j = lst[i, a]
        dx = min_image(x0 - ref[j, 0], hx, lx)
        dy = min_image(x1 - ref[j, 1], hy, ly)
        dz = x2 - ref[j, 2]
        if _in_reach(dx, dy, dz, par):
            mark[j] = token
        else:
            for b in range(cnt[j]):
                if lst[j, b] == i:
                    cnt[j] -= 1
                    lst[j, b] = lst[j, cnt[j]]
                    break
    cnt[i] = 0
    m = _reach_scan(i, x0, x1, x2, ref, rcl, lst, par, cells)
    if m < 0:
        return False
    cnt[i] = m
    for a in range(m):
        j = lst[i, a]
        if mark[j] != token:
            if cnt[j] >= cap:
                return False
            lst[j, cnt[j]] = i
            cnt[j] += 1
    return True


@njit(cache=True, inline="always", _nrt=False)
def scan_key(i, j, nx, ny, cxyz, stamp):
    """Where the cell scan around sphere ``i`` (`gather`) meets sphere ``j``: the scan
    rank of ``j``'s cell relative to ``i``'s (``cxyz``: cell coordinates; periodic in x
    and y on ``nx x ny`` columns), then the latest entry into that cell first (``stamp``,
    `cell_insert` puts a sphere at the head). Smaller keys come first; no two
    neighbours of ``i`` share one."""
    ex = cxyz[j, 0] - cxyz[i, 0]
    if ex > 1:
        ex -= nx
    elif ex < -1:
        ex += nx
    ey = cxyz[j, 1] - cxyz[i, 1]
    if ey > 1:
        ey -= ny
    elif ey < -1:
        ey += ny
    rank = (ex + 1) * 9 + (ey + 1) * 3 + (cxyz[j, 2] - cxyz[i, 2] + 1)
    return (rank << 42) + ((1 << 41) - stamp[j])


@njit(cache=True, inline="always", _nrt=False)
def list_scan(i, x0, x1, x2, pos, cl, nl, rmax, ids, dvec):
    """The neighbours of `gather` from sphere ``i``'s neighbour list, and their
    displacements, in the list's order (`scan_key` gives each one's place in the cell
    scan's). The point must be sphere ``i``'s position; returns -1 if more than
    ``ids.shape[0]`` neighbours.

    The scan is branch-free (each candidate written, the count advanced when it is in
    reach; `min_image_flat`), so that it is not limited by mispredictions."""
    lx = cl.gf[0]
    ly = cl.gf[1]
    hx = 0.5 * lx
    hy = 0.5 * ly
    r2 = rmax * rmax
    cap = ids.shape[0]
    lst = nl.lst
    ln = nl.cnt[i]
    cnt = 0
    if ln < cap:
        for a in range(ln):
            j = lst[i, a]
            dx = min_image_flat(x0 - pos[j, 0], hx, lx)
            dy = min_image_flat(x1 - pos[j, 1], hy, ly)
            dz = x2 - pos[j, 2]
            d2 = dx * dx + dy * dy + dz * dz
            ids[cnt] = j
            dvec[cnt, 0] = dx
            dvec[cnt, 1] = dy
            dvec[cnt, 2] = dz
            cnt += d2 <= r2
    else:
        for a in range(ln):
            j = lst[i, a]
            dx = min_image(x0 - pos[j, 0], hx, lx)
            dy = min_image(x1 - pos[j, 1], hy, ly)
            dz = x2 - pos[j, 2]
            if dx * dx + dy * dy + dz * dz <= r2:
                if cnt >= cap:
                    return -1
                ids[cnt] = j
                dvec[cnt, 0] = dx
                dvec[cnt, 1] = dy
                dvec[cnt, 2] = dz
                cnt += 1
    return cnt
