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
#: measured ~730 B per sphere at N = 10^5), used to refuse systems whose cell lists
#: would not fit in memory before allocating them.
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


@njit(cache=True, _nrt=False)
def cell_index(x, y, z, gi, gf):
    nx, ny, nz = gi[0], gi[1], gi[2]
    ix = int(x / gf[3])
    iy = int(y / gf[4])
    iz = int(math.floor((z - gf[2]) / gf[5]))
    if ix < 0:
        ix = 0
    elif ix >= nx:
        ix = nx - 1
    if iy < 0:
        iy = 0
    elif iy >= ny:
        iy = ny - 1
    if iz < 0:
        iz = 0
    elif iz >= nz:
        iz = nz - 1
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


@njit(cache=True, _nrt=False)
def cell_update(i, pos, cl):
    """Move sphere i to the cell of its (wrapped) position if that changed."""
    c = cell_index(pos[i, 0], pos[i, 1], pos[i, 2], cl.gi, cl.gf)
    if c != cl.cell[i]:
        cell_remove(i, cl)
        cell_insert(i, c, cl)


@njit(cache=True, _nrt=False)
def wrap(pos, i, gf):
    """Sphere i's x and y mapped into the periodic cell ``[0, lx) x [0, ly)``."""
    pos[i, 0] = wrap_coord(pos[i, 0], gf[0])
    pos[i, 1] = wrap_coord(pos[i, 1], gf[1])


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
    c = cell_index(x0, x1, x2, gi, gf)
    iz0 = c % nz
    iy0 = (c // nz) % ny
    ix0 = c // (nz * ny)
    # distances from the point to the faces of its cell (lower and upper neighbours)
    gxm = max(x0 - ix0 * gf[3], 0.0)
    gxp = max((ix0 + 1) * gf[3] - x0, 0.0)
    gym = max(x1 - iy0 * gf[4], 0.0)
    gyp = max((iy0 + 1) * gf[4] - x1, 0.0)
    gzm = max(x2 - (gf[2] + iz0 * gf[5]), 0.0)
    gzp = max(gf[2] + (iz0 + 1) * gf[5] - x2, 0.0)
    r = reach + 1e-9
    r2 = r * r
    k = 0
    for ddx in range(-1, 2):
        ix = ix0 + ddx
        if ix < 0:
            ix += nx
        elif ix >= nx:
            ix -= nx
        gx = gxm if ddx < 0 else (gxp if ddx > 0 else 0.0)
        for ddy in range(-1, 2):
            iy = iy0 + ddy
            if iy < 0:
                iy += ny
            elif iy >= ny:
                iy -= ny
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
