"""Monte Carlo compression in gravity (stage 2 of a restructuring cycle).

``sweeps`` sweeps of ``N_mobile`` trial moves each (sphere chosen at random); a trial
displaces the sphere uniformly in a cube of side ``delta``, is rejected below the floor
(centre under 1/2), then by the Metropolis test ``u < exp(-dz / T)`` for ``dz > 0``
(cheap, before any geometry), then on overlap with any sphere; accepted trials move the
sphere. Optional early stop: after each window of sweeps, stop if the mean mobile
height fell by less than ``tol``.

**Neighbour lists.** The overlap test scans a list of neighbours per mobile sphere,
kept with per-sphere reference positions ``ref`` and the invariant: two spheres whose
references are closer than ``1 + skin`` are in each other's list. Every sphere stays
within ``skin / 2`` of its reference: a trial farther than that from ``ref_i`` first
re-references sphere i (``ref_i`` := its position; its list rebuilt from a cell list of
the references, i added to or removed from its neighbours' lists). A trial at ``x``
within ``skin / 2`` of ``ref_i`` is then tested exactly: a sphere j within 1 of ``x``
has ``|ref_i - ref_j| < 1 + skin`` and is in i's list. Only the spheres that move far
(the surface, the top of a dilated column) pay for list updates, and no global rebuild
is triggered by a few fast spheres. The lists only decide which pairs are tested,
never the outcome, so the accepted moves, and the random stream, are those of a test
against every sphere: the result does not depend on ``skin``.

References are at least ``1 - skin`` apart (each sphere is within ``skin / 2`` of its
own), so a list holds at most ``((3 + skin) / (1 - skin))^3`` spheres
(`list_capacity`) and never overflows for hard spheres.
"""

# numba kernels draw from numba's own generator (legacy np.random API inside @njit), seeded
# explicitly from a numpy SeedSequence per stage:
# ruff: noqa: NPY002

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .cells import build_cells, cell_update, min_image, neighbour_cells, wrap_coord

#: Skin of the MC neighbour lists (in diameters; reduced in narrow boxes). The result
#: does not depend on it; it balances list length against list updates.
MC_SKIN = 0.4


def list_capacity(skin: float) -> int:
    """Most spheres a neighbour list of radius ``1 + skin`` can hold (module docstring)."""
    return int(math.floor(((3.0 + skin) / (1.0 - skin)) ** 3)) + 1


@njit(cache=True)
def _drop_from_list(k, i, nbl, nbc):
    """Remove ``i`` from ``k``'s list (swap with the last entry)."""
    m = nbc[k]
    for b in range(m):
        if nbl[k, b] == i:
            nbl[k, b] = nbl[k, m - 1]
            nbc[k] = m - 1
            return


@njit(cache=True)
def _list_of(i, ref, rcl, is_mobile, nbl, nbc, d2buf, cells, rlist, symmetric):
    """Rebuild sphere i's list (nearest first) from the reference positions: every j
    with ``|ref_i - ref_j| < rlist``; with ``symmetric``, also append i to the lists of
    its mobile neighbours. Returns False on overflow (only with overlapping spheres)."""
    lx = rcl.gf[0]
    ly = rcl.gf[1]
    hx = 0.5 * lx
    hy = 0.5 * ly
    r2 = rlist * rlist
    cap = nbl.shape[1]
    x0 = ref[i, 0]
    x1 = ref[i, 1]
    x2 = ref[i, 2]
    nc = neighbour_cells(x0, x1, x2, rcl.gi, rcl.gf, cells, rlist)
    cnt = 0
    for k in range(nc):
        j = rcl.head[cells[k]]
        while j >= 0:
            if j != i:
                dx = min_image(x0 - ref[j, 0], hx, lx)
                dy = min_image(x1 - ref[j, 1], hy, ly)
                dz = x2 - ref[j, 2]
                d2 = dx * dx + dy * dy + dz * dz
                if d2 < r2:
                    if cnt >= cap:
                        return False
                    m = cnt
                    while m > 0 and d2buf[m - 1] > d2:
                        d2buf[m] = d2buf[m - 1]
                        nbl[i, m] = nbl[i, m - 1]
                        m -= 1
                    d2buf[m] = d2
                    nbl[i, m] = j
                    cnt += 1
                    if symmetric and is_mobile[j]:
                        if nbc[j] >= cap:
                            return False
                        nbl[j, nbc[j]] = i
                        nbc[j] += 1
            j = rcl.nxt[j]
    nbc[i] = cnt
    return True


@njit(cache=True)
def _rereference(i, pos, ref, rcl, is_mobile, nbl, nbc, d2buf, cells, rlist):
    """Move sphere i's reference to its position and restore the list invariant."""
    for b in range(nbc[i]):
        k = nbl[i, b]
        if is_mobile[k]:
            _drop_from_list(k, i, nbl, nbc)
    ref[i, 0] = pos[i, 0]
    ref[i, 1] = pos[i, 1]
    ref[i, 2] = pos[i, 2]
    cell_update(i, ref, rcl)
    return _list_of(i, ref, rcl, is_mobile, nbl, nbc, d2buf, cells, rlist, True)


@njit(cache=True)
def mc_compress(pos, mobile, gi, gf, delta, temp, sweeps, window, tol, seed, skin):
    """The Metropolis compression (module docstring) on the grid ``(gi, gf)`` (cell
    sides ``>= 1 + skin``). Moves ``pos`` in place; returns ``(accepted, tried,
    sweeps_done, rereferences)``, ``accepted = -1`` on a list overflow."""
    np.random.seed(seed)
    n = pos.shape[0]
    nm = mobile.shape[0]
    lx = gf[0]
    ly = gf[1]
    hx = 0.5 * lx
    hy = 0.5 * ly
    ref = pos.copy()
    rcl = build_cells(ref, np.ones(n, dtype=np.bool_), gi, gf)
    is_mobile = np.zeros(n, dtype=np.bool_)
    for a in range(nm):
        is_mobile[mobile[a]] = True
    cap = int(math.floor(((3.0 + skin) / (1.0 - skin)) ** 3)) + 1
    nbl = np.empty((n, cap), dtype=np.int32)
    nbc = np.zeros(n, dtype=np.int64)
    d2buf = np.empty(cap)
    cells = np.empty(27, dtype=np.int64)
    rlist = 1.0 + skin
    for a in range(nm):
        if not _list_of(mobile[a], ref, rcl, is_mobile, nbl, nbc, d2buf, cells, rlist, False):
            return -1, 0, 0, 0
    half2 = 0.25 * skin * skin
    rescan2 = (1.0 + 0.5 * skin) ** 2
    rerefs = 0
    acc = 0
    tried = 0
    done = 0
    zsum = 0.0
    for a in range(nm):
        zsum += pos[mobile[a], 2]
    z_ref = zsum / max(nm, 1)
    for sw in range(sweeps):
        for _t in range(nm):
            i = mobile[np.random.randint(0, nm)]
            dx = delta * (np.random.random() - 0.5)
            dy = delta * (np.random.random() - 0.5)
            dz = delta * (np.random.random() - 0.5)
            u = np.random.random()
            tried += 1
            z = pos[i, 2] + dz
            if z < 0.5:
                continue
            if dz > 0.0 and u >= math.exp(-dz / temp):
                continue
            x = wrap_coord(pos[i, 0] + dx, lx)
            y = wrap_coord(pos[i, 1] + dy, ly)
            ex = min_image(x - ref[i, 0], hx, lx)
            ey = min_image(y - ref[i, 1], hy, ly)
            ez = z - ref[i, 2]
            e2 = ex * ex + ey * ey + ez * ez
            if e2 > half2 and (
                pos[i, 0] != ref[i, 0] or pos[i, 1] != ref[i, 1] or pos[i, 2] != ref[i, 2]
            ):
                if not _rereference(i, pos, ref, rcl, is_mobile, nbl, nbc, d2buf, cells, rlist):
                    return -1, 0, 0, 0
                rerefs += 1
                ex = min_image(x - ref[i, 0], hx, lx)
                ey = min_image(y - ref[i, 1], hy, ly)
                ez = z - ref[i, 2]
                e2 = ex * ex + ey * ey + ez * ez
            hit = False
            if e2 > half2:
                # a trial longer than skin / 2 (delta > skin / sqrt(3)): every sphere
                # within 1 of it has its reference within 1 + skin / 2
                hit = _overlaps_by_reference(i, x, y, z, pos, ref, rcl, rescan2, cells)
            else:
                for b in range(nbc[i]):
                    j = nbl[i, b]
                    qx = min_image(x - pos[j, 0], hx, lx)
                    qy = min_image(y - pos[j, 1], hy, ly)
                    qz = z - pos[j, 2]
                    if qx * qx + qy * qy + qz * qz < 1.0:
                        hit = True
                        break
            if hit:
                continue
            pos[i, 0] = x
            pos[i, 1] = y
            pos[i, 2] = z
            acc += 1
            if e2 > half2:
                # keep every sphere within skin / 2 of its reference
                if not _rereference(i, pos, ref, rcl, is_mobile, nbl, nbc, d2buf, cells, rlist):
                    return -1, 0, 0, 0
                rerefs += 1
        done = sw + 1
        if window > 0 and done % window == 0:
            zsum = 0.0
            for a in range(nm):
                zsum += pos[mobile[a], 2]
            zm = zsum / max(nm, 1)
            if z_ref - zm < tol:
                break
            z_ref = zm
    return acc, tried, done, rerefs


@njit(cache=True)
def _overlaps_by_reference(i, x, y, z, pos, ref, rcl, rescan2, cells):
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
                dx = min_image(x - ref[j, 0], hx, lx)
                dy = min_image(y - ref[j, 1], hy, ly)
                dz = z - ref[j, 2]
                if dx * dx + dy * dy + dz * dz < rescan2:
                    qx = min_image(x - pos[j, 0], hx, lx)
                    qy = min_image(y - pos[j, 1], hy, ly)
                    qz = z - pos[j, 2]
                    if qx * qx + qy * qy + qz * qz < 1.0:
                        return True
            j = rcl.nxt[j]
    return False
