"""Cell lists for the simulator: periodic in x and y, open (clamped) in z.

The grid is described by two small arrays so it can be passed to numba kernels:

- ``gi = [nx, ny, nz]`` (int64),
- ``gf = [lx, ly, z0, wx, wy, wz]`` (float64): box lengths, the bottom of the grid and
  the cell sides (``wx = lx / nx`` ...).

Cells hold doubly linked lists (``head[c]``, ``nxt[i]``, ``prv[i]``, ``cell[i]``), so a
sphere moves between cells in O(1) and there is no capacity limit. The z index is
clamped to ``[0, nz - 1]``: a clamped cell simply holds a superset of its spheres, so a
27-cell neighbour scan stays exact (only slower) for spheres above or below the grid.
The neighbour scan is exact for any distance up to ``min(wx, wy, wz)``; it requires
``nx, ny >= 3`` so that no cell is visited twice.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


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


@njit(cache=True)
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


@njit(cache=True)
def cell_insert(i, c, head, nxt, prv, cell):
    h = head[c]
    nxt[i] = h
    prv[i] = -1
    if h >= 0:
        prv[h] = i
    head[c] = i
    cell[i] = c


@njit(cache=True)
def cell_remove(i, head, nxt, prv, cell):
    c = cell[i]
    p = prv[i]
    q = nxt[i]
    if p >= 0:
        nxt[p] = q
    else:
        head[c] = q
    if q >= 0:
        prv[q] = p
    nxt[i] = -1
    prv[i] = -1
    cell[i] = -1


@njit(cache=True)
def build_cells(pos, present, gi, gf):
    """Fill the linked lists with the spheres ``i`` where ``present[i]``."""
    n = pos.shape[0]
    head = -np.ones(gi[0] * gi[1] * gi[2], dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)
    prv = -np.ones(n, dtype=np.int64)
    cell = -np.ones(n, dtype=np.int64)
    for i in range(n):
        if present[i]:
            c = cell_index(pos[i, 0], pos[i, 1], pos[i, 2], gi, gf)
            cell_insert(i, c, head, nxt, prv, cell)
    return head, nxt, prv, cell


@njit(cache=True)
def cell_update(i, pos, gi, gf, head, nxt, prv, cell):
    """Move sphere i to the cell of its (wrapped) position if that changed."""
    c = cell_index(pos[i, 0], pos[i, 1], pos[i, 2], gi, gf)
    if c != cell[i]:
        cell_remove(i, head, nxt, prv, cell)
        cell_insert(i, c, head, nxt, prv, cell)


@njit(cache=True)
def wrap(pos, i, gf):
    lx = gf[0]
    ly = gf[1]
    x = pos[i, 0]
    y = pos[i, 1]
    if x < 0.0 or x >= lx:
        x -= lx * math.floor(x / lx)
        if x >= lx:
            x = 0.0
    if y < 0.0 or y >= ly:
        y -= ly * math.floor(y / ly)
        if y >= ly:
            y = 0.0
    pos[i, 0] = x
    pos[i, 1] = y


@njit(cache=True, inline="always")
def fold(d, half, length):
    """Minimum image of a periodic coordinate difference ``d`` (``|d| < 1.5 length``)."""
    if d > half:
        return d - length
    if d < -half:
        return d + length
    return d


@njit(cache=True)
def gather(i, x0, x1, x2, pos, gi, gf, head, nxt, rmax, ids, dvec):
    """Neighbours j != i with centre within ``rmax`` of the point ``(x0, x1, x2)``.

    Writes ids and the minimum-image displacements ``x - x_j`` into ``ids``/``dvec``;
    returns the count (at most ``ids.shape[0]``, extra neighbours are dropped and the
    count returned is then ``-1``, which callers treat as an error).
    """
    nx, ny, nz = gi[0], gi[1], gi[2]
    lx = gf[0]
    ly = gf[1]
    hx = 0.5 * lx
    hy = 0.5 * ly
    c = cell_index(x0, x1, x2, gi, gf)
    iz0 = c % nz
    iy0 = (c // nz) % ny
    ix0 = c // (nz * ny)
    r2 = rmax * rmax
    cnt = 0
    cap = ids.shape[0]
    for ddx in range(-1, 2):
        ix = ix0 + ddx
        if ix < 0:
            ix += nx
        elif ix >= nx:
            ix -= nx
        for ddy in range(-1, 2):
            iy = iy0 + ddy
            if iy < 0:
                iy += ny
            elif iy >= ny:
                iy -= ny
            for ddz in range(-1, 2):
                iz = iz0 + ddz
                if iz < 0 or iz >= nz:
                    continue
                j = head[(ix * ny + iy) * nz + iz]
                while j >= 0:
                    if j != i:
                        dx = fold(x0 - pos[j, 0], hx, lx)
                        dy = fold(x1 - pos[j, 1], hy, ly)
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
                    j = nxt[j]
    return cnt


@njit(cache=True)
def overlaps_any(i, x0, x1, x2, pos, gi, gf, head, nxt, sigma2):
    """True if a sphere j != i has centre closer than ``sqrt(sigma2)`` to the point."""
    nx, ny, nz = gi[0], gi[1], gi[2]
    lx = gf[0]
    ly = gf[1]
    hx = 0.5 * lx
    hy = 0.5 * ly
    c = cell_index(x0, x1, x2, gi, gf)
    iz0 = c % nz
    iy0 = (c // nz) % ny
    ix0 = c // (nz * ny)
    for ddx in range(-1, 2):
        ix = ix0 + ddx
        if ix < 0:
            ix += nx
        elif ix >= nx:
            ix -= nx
        for ddy in range(-1, 2):
            iy = iy0 + ddy
            if iy < 0:
                iy += ny
            elif iy >= ny:
                iy -= ny
            for ddz in range(-1, 2):
                iz = iz0 + ddz
                if iz < 0 or iz >= nz:
                    continue
                j = head[(ix * ny + iy) * nz + iz]
                while j >= 0:
                    if j != i:
                        dx = fold(x0 - pos[j, 0], hx, lx)
                        dy = fold(x1 - pos[j, 1], hy, ly)
                        dz = x2 - pos[j, 2]
                        if dx * dx + dy * dy + dz * dz < sigma2:
                            return True
                    j = nxt[j]
    return False
