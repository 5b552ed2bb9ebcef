"""The drop-and-roll engine: one sphere's turn, the collective relaxation (stage 3 of a
restructuring cycle) and the sequential deposit (ALGORITHMS.md sections 1 and 5).

A *turn* of sphere ``i`` looks at its contacts (gap ``<= contact_tol``, the floor
``z = 1/2`` included), picks the motion by projecting gravity on the cone allowed by
those contacts (`sim.engine.geometry.cone_select`: fall / roll on one / roll on two / stable)
and moves along that path by at most ``step`` (arc
length), stopping exactly at the first event: first contact with another sphere or the
floor (closed-form entering root), the rolling contact's normal turning horizontal
(leave the sphere and fall), or a contact force of the two-sphere roll reaching zero
(roll on the other one). The distances to the supports are those at the start of the
turn (``>= 1``, never snapped).

**Which triplet is recorded** when four or more contacts leave several force-balanced
triplets (the forces are then indeterminate; the paper is silent): the history one,
the two spheres the sphere was rolling on plus the sphere that stopped it, when that
triplet holds the weight; otherwise the triplet whose smallest contact force is largest
(`sim.engine.geometry.cone_select`). Neither depends on the order of the contacts: taking the
first valid triplet in the contact list (whose order follows the cell scan, -x before
+x, then -y before +y) biased the supports towards -x, -y and gave bridge axes a
preferred azimuth (tests/sim/test_isotropy.py). The history rule leaves ~1.3 % of the
contacts outside every triplet (the max-min-force rule alone ~4 %).

Degeneracies (a sphere exactly on top of another, a two-sphere circle with horizontal
tangent, a two-contact equilibrium) are resolved by a horizontal nudge of ``1e-7`` in a
random direction (counted). A roll on two whose contact force is already zero at the
start (round-off left it just above the threshold) becomes a roll on the other
support. A guard checks every move for new overlaps beyond ``1e-10`` and, if one occurs
(round-off near tangencies), bisects the move back to the last overlap-free point
(counted).

Counters (``counters`` array, indexed by the ``C_*`` constants): ``C_GUARD`` guard
bisections, ``C_NUDGE`` nudges, ``C_STALLED`` stalled turns (zero-length moves, each
followed by a nudge), ``C_TRIANGLE_ONLY`` spheres stabilised by the triangle rule but not
by force balance, ``C_FINAL_INVALID`` stable spheres whose recorded triplet failed the
final check (made unstable), ``C_OVERFLOW`` neighbour buffer overflows, ``C_TURNS``
turns taken, ``C_REREF`` re-references of the neighbour lists, ``C_LIST_GROW`` times
they grew.

The per-turn scratch arrays, the counters and the roll history travel together as one
`TurnWorkspace` (`make_workspace`).

**Neighbour lists.** A turn needs the spheres within ``1 + step + contact_tol`` of the
turning sphere. `sequential_deposit` scans the 27 cells around it (`sim.engine.cells.gather`,
~20 spheres scanned for ~3 in reach); `collective_drop` scans a per-sphere list instead
(`sim.engine.cells.NeighbourLists`: ~10 spheres), kept with a skin, ``DROP_SKIN``
horizontally and ``DROP_SKIN_Z`` vertically: the drop and roll moves spheres mostly
down, so a tall skin re-references a sphere about every 13th turn (against every 6th with
the same list length and a round skin of 0.3). For the same reason the reference is
put below the sphere, ``DROP_LEAD`` of the way from its box's centre to its bottom
(0.33 d): a falling sphere then crosses the box from near its top and falls 0.68 d
between re-references instead of 0.35 d. In a 2200-sphere cycle that is 7090
re-references of 154 601 turns instead of 12 064 (every 22nd turn instead of every
13th), and the stage ran 1.07-1.09 x faster in 8 processes of 9 (0.95 x in the
ninth), 1.06-1.09 x at 10^4 and 1.09 x at 10^5 (305 000 re-references instead of
527 000); the same kernel with and without the lead, alternated in one process. The
packings are the same bit for bit (the lists hold every sphere in reach wherever the
box is). Leads of 0.7-0.99 of the half-skin, with vertical skins of 0.5-0.8 d, were
within the noise of each other. The lists give the neighbours of the
cell scan in their own order (`sim.engine.cells.list_scan`) and the turn puts only its
contacts in the scan's order (`sim.engine.cells.scan_key`: cell rank, then time of
entry into the cell), so every contact list, first contact and nudge is the same and
the packings are bit for bit those of the cell scan (tests/sim/engine/test_drop_lists.py
compares the two). Sorting every neighbour instead, as earlier versions did, made the
stage 1.02-1.21 x slower at N = 2200 (median 1.07 x of 16 pairs) and 1.08 x at 10^4. Boxes narrower
than three list cells use the cell scan.

**Kernels without reference counting.** A turn allocates nothing, so `sphere_turn` and
every kernel it calls (here, in `sim.engine.cells` and `sim.engine.geometry`) are compiled
with numba's ``_nrt=False``: with the runtime's reference counting on, each call of a
kernel not inlined increfs every array it receives on entry and decrefs it on exit
(`sphere_turn` alone some 20 arrays: the `TurnWorkspace`, the `CellList`, the positions),
about 50 atomic pairs per turn and a quarter of the drop and roll's time. The
arithmetic, and so every result, is the same. A kernel so compiled that tried to
allocate would fail to compile: the flag cannot go wrong silently.

**Kernels inlined into the turn.** The per-turn calls into `sim.engine.cells`
(`list_scan`, `cell_update`, `note_cell`, `must_rereference`) are compiled into their
callers (numba's ``inline="always"``) rather than called. Each call passed the cell list
and the neighbour lists, tuples of arrays whose every shape, stride and pointer went
through memory: called, the stage took 1.08-1.15 x as long at N = 2200 (medians of five
runs of 16 pairs), 1.14 x at 10^4 and 1.07 x at 10^5 (alternated in one process, the
same packings). Inlining the entering roots of `sim.engine.geometry` as well gave
nothing more and lengthened the first compilation (~18 s more instead of ~4 s).
"""

# numba's on-disk cache (cache=True) is keyed on this file only: after changing a kernel
# of sim.engine.geometry or sim.engine.cells that these call, change this file too (or delete
# sim/engine/__pycache__), or the cached kernels keep the old code.
# numba kernels draw from numba's own generator (legacy np.random API inside @njit), seeded
# explicitly from a numpy SeedSequence per stage:
# ruff: noqa: NPY002

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from .cells import (
    cell_index,
    cell_insert,
    cell_update,
    gather,
    grow_lists,
    list_scan,
    lists_fit,
    make_lists,
    min_image,
    must_rereference,
    note_cell,
    rereference,
    scan_key,
    wrap,
)
from .geometry import (
    FLOOR_ID,
    arc_clear,
    arc_entering_root,
    cone_select,
    fall_entering_root,
    forces3,
    forces3_xyz,
    triangle_contains,
)
from .ordering import height_order, order_workspace, ties_by_rank
from .prefetch import prefetch

MAX_CONTACTS = 8
NB_CAP = 256
LAM_MIN = 1e-12
NUDGE = 1e-7
#: Skins of the drop and roll's neighbour lists, horizontal and vertical
#: (`sim.engine.cells.NeighbourLists`).
DROP_SKIN = 0.15
DROP_SKIN_Z = 0.7
#: How far below a sphere its list's reference is put at a (re-)reference, as a fraction
#: of ``DROP_SKIN_Z / 2`` (0.33 d; module docstring, "Neighbour lists").
DROP_LEAD = 0.94
#: Fewest spheres for which `collective_drop` prefetches the rows of the turns ahead
#: (`sim.engine.prefetch`; the drop and roll of a cycle, prefetching against not, in one
#: process: 0.965 x at N = 2200, whose rows stay in the second-level cache, 1.016 x at
#: 10^4, 1.12 x at 3 x 10^4, 1.18 x at 10^5).
PREFETCH_MIN = 8000

# engine counters (indices into the counters array)
C_GUARD = 0
C_NUDGE = 1
C_STALLED = 2
C_TRIANGLE_ONLY = 3
C_FINAL_INVALID = 4
C_OVERFLOW = 5
C_TURNS = 6
C_REREF = 7
C_LIST_GROW = 8
N_COUNTERS = 9

CRIT_CONE = 0
CRIT_TRIANGLE = 1

ST_MOVED = 0
ST_STABLE = 1
ST_STABLE_TRIANGLE = 2
ST_NUDGED = 3
ST_STALLED = 4
ST_ERROR = -1


class TurnWorkspace(NamedTuple):
    """Scratch arrays of a sphere's turn plus the state that outlives it.

    - `ids`, `dvec`: neighbour ids and minimum-image displacements ``x_i - x_j``
      (capacity ``NB_CAP``); `cells`: the 27 scanned cells.
    - `cidx`, `cnrm`, `ckey`: the contacts (index into `ids`, -1 for the floor), their
      unit normals and their places in the cell scan (`turn_of`; capacity
      ``MAX_CONTACTS``).
    - `sidx`, `slam`, `vel`: the support chosen by `cone_select`, its forces, the velocity.
    - `sup_out`: the supporting ids written on stabilisation.
    - `counters`: the ``C_*`` engine counters (int64, ``N_COUNTERS``).
    - `last_hit`, `last_pair`: per sphere, the sphere that stopped its last roll on two
      and that rolling pair (-1 when the last move ended otherwise).
    """

    ids: np.ndarray
    dvec: np.ndarray
    cells: np.ndarray
    cidx: np.ndarray
    cnrm: np.ndarray
    ckey: np.ndarray
    sidx: np.ndarray
    slam: np.ndarray
    vel: np.ndarray
    sup_out: np.ndarray
    counters: np.ndarray
    last_hit: np.ndarray
    last_pair: np.ndarray


@njit(cache=True)
def make_workspace(n, counters):
    """A `TurnWorkspace` for ``n`` spheres accumulating into ``counters``."""
    return TurnWorkspace(
        np.empty(NB_CAP, dtype=np.int64),
        np.empty((NB_CAP, 3)),
        np.empty(27, dtype=np.int64),
        np.empty(MAX_CONTACTS, dtype=np.int64),
        np.empty((MAX_CONTACTS, 3)),
        np.empty(MAX_CONTACTS, dtype=np.int64),
        np.empty(3, dtype=np.int64),
        np.empty(3),
        np.empty(3),
        np.empty(3, dtype=np.int64),
        counters,
        -np.ones(n, dtype=np.int64),
        -np.ones((n, 2), dtype=np.int64),
    )


@njit(cache=True, _nrt=False)
def _nudge(i, pos, cl, dvec, nb):
    phi = 2.0 * math.pi * np.random.random()
    ddx = NUDGE * math.cos(phi)
    ddy = NUDGE * math.sin(phi)
    for a in range(nb):
        ox = dvec[a, 0]
        oy = dvec[a, 1]
        oz = dvec[a, 2]
        nx_ = ox + ddx
        ny_ = oy + ddy
        old = ox * ox + oy * oy + oz * oz
        new = nx_ * nx_ + ny_ * ny_ + oz * oz
        if new < 1.0 and new < old:
            return False
    pos[i, 0] += ddx
    pos[i, 1] += ddy
    wrap(pos, i, cl.gf)
    cell_update(i, pos, cl)
    return True


@njit(cache=True, _nrt=False)
def _min_excess(dvec, nb, cx, cy, cz, z0, dlt):
    """Smallest ``|d + delta|^2 - |d|^2`` among spheres that would end up overlapping
    (``< 1 - 1e-10``), and the floor; returns 0 if no new overlap."""
    worst = 0.0
    for a in range(nb):
        nxx = dvec[a, 0] + cx
        nyy = dvec[a, 1] + cy
        nzz = dvec[a, 2] + cz
        new = nxx * nxx + nyy * nyy + nzz * nzz
        if new < 1.0 - dlt:
            old = dvec[a, 0] ** 2 + dvec[a, 1] ** 2 + dvec[a, 2] ** 2
            if new < old - 1e-15:
                worst = -1.0
    if z0 + cz < 0.5 - dlt and cz < 0.0:
        worst = -1.0
    return worst


@njit(cache=True, _nrt=False)
def sphere_turn(i, pos, cl, step, ctol, crit, ws):
    """One turn of sphere ``i`` (see the module docstring). Returns a status code
    (``ST_*``); on stability writes the supporting ids (or ``FLOOR_ID``) in ``sup_out``.

    ``last_hit[i]`` is the sphere that ``i``'s previous move, a roll on the two spheres
    ``last_pair[i]``, stopped at (first contact), ``-1`` if that move ended otherwise;
    the triangle rule tests the triplet made of those three (both in the workspace
    ``ws``, a `TurnWorkspace`). The neighbours come from the cell scan (`gather`)."""
    rmax = 1.0 + step + ctol + 1e-9
    nb = gather(i, pos[i, 0], pos[i, 1], pos[i, 2], pos, cl, rmax, ws.ids, ws.dvec, ws.cells)
    # no cell keys: the neighbours come in the cell scan's order
    return turn_of(i, nb, pos, cl, ws.last_pair[:0], ws.last_hit[:0], step, ctol, crit, ws)


@njit(cache=True, inline="always", _nrt=False)
def turn_of(i, nb, pos, cl, cxyz, stamp, step, ctol, crit, ws):
    """`sphere_turn` of sphere ``i`` given its ``nb`` neighbours within
    ``1 + step + ctol + 1e-9`` in ``ws.ids``/``ws.dvec`` (``nb < 0``: the neighbour
    buffer overflowed), in the order of the cell scan (`gather`) when ``cxyz`` is empty,
    in any order otherwise (`sim.engine.cells.list_scan`), ``cxyz`` and ``stamp`` then
    giving each one's place in the scan (`sim.engine.cells.scan_key`).

    Only the contacts' order, and which sphere stops the motion in an exact tie, depend
    on the order of the neighbours: the contacts are kept sorted by their places in the
    scan (the first ``MAX_CONTACTS`` of them), and a tie goes to the earlier place, so
    that the turn is that of the cell scan's order to the bit, without sorting every
    neighbour (~10 in reach, ~2 in contact). Everything else is a minimum, or a test
    over all of them."""
    ids = ws.ids
    dvec = ws.dvec
    cidx = ws.cidx
    cnrm = ws.cnrm
    ckey = ws.ckey
    keyed = cxyz.shape[0] > 0
    nx = cl.gi[0]
    ny = cl.gi[1]
    sidx = ws.sidx
    sup_out = ws.sup_out
    counters = ws.counters
    last_hit = ws.last_hit
    last_pair = ws.last_pair
    counters[C_TURNS] += 1
    hit = last_hit[i]
    last_hit[i] = -1
    x0 = pos[i, 0]
    x1 = pos[i, 1]
    x2 = pos[i, 2]
    if nb < 0:
        counters[C_OVERFLOW] += 1
        return ST_ERROR
    m = 0
    for a in range(nb):
        d2 = dvec[a, 0] ** 2 + dvec[a, 1] ** 2 + dvec[a, 2] ** 2
        dist = math.sqrt(d2)
        if dist - 1.0 <= ctol:
            key = scan_key(i, ids[a], nx, ny, cxyz, stamp) if keyed else a
            # insert in key order, keeping the first MAX_CONTACTS
            b = m
            while b > 0 and ckey[b - 1] > key:
                if b < MAX_CONTACTS:
                    ckey[b] = ckey[b - 1]
                    cidx[b] = cidx[b - 1]
                    cnrm[b, 0] = cnrm[b - 1, 0]
                    cnrm[b, 1] = cnrm[b - 1, 1]
                    cnrm[b, 2] = cnrm[b - 1, 2]
                b -= 1
            if b < MAX_CONTACTS:
                ckey[b] = key
                cidx[b] = a
                cnrm[b, 0] = dvec[a, 0] / dist
                cnrm[b, 1] = dvec[a, 1] / dist
                cnrm[b, 2] = dvec[a, 2] / dist
                if m < MAX_CONTACTS:
                    m += 1
    if x2 - 0.5 <= ctol and m < MAX_CONTACTS:
        cidx[m] = -1
        cnrm[m, 0] = 0.0
        cnrm[m, 1] = 0.0
        cnrm[m, 2] = 1.0
        m += 1
    size, val = cone_select(cnrm, m, LAM_MIN, sidx, ws.slam, ws.vel)
    if size == 3 and m > 3 and hit >= 0:
        # several contacts hold the weight: keep the history triplet (the rolling pair
        # and the sphere that stopped the roll) when it is force-balanced
        pa = last_pair[i, 0]
        pb = last_pair[i, 1]
        ka = -1
        kb = -1
        kc = -1
        for k in range(m):
            ca = cidx[k]
            if ca < 0:
                continue
            if ids[ca] == pa:
                ka = k
            elif ids[ca] == pb:
                kb = k
            elif ids[ca] == hit:
                kc = k
        if ka >= 0 and kb >= 0 and kc >= 0:
            okf, l1, l2, l3 = forces3(cnrm[ka], cnrm[kb], cnrm[kc])
            if okf and l1 > LAM_MIN and l2 > LAM_MIN and l3 > LAM_MIN:
                sidx[0] = ka
                sidx[1] = kb
                sidx[2] = kc
    has_floor = False
    for k in range(size):
        if cidx[sidx[k]] < 0:
            has_floor = True
    if size == 3 or (has_floor and val <= 1e-20):
        for k in range(3):
            if k < size:
                a = cidx[sidx[k]]
                sup_out[k] = ids[a] if a >= 0 else FLOOR_ID
            else:
                sup_out[k] = -1
        return ST_STABLE
    if crit == CRIT_TRIANGLE and hit >= 0:
        # the paper's rule: the third contact made while rolling on two ends the motion
        # when the centre projects inside the triangle of the three
        ia = -1
        ib = -1
        ic = -1
        pa = last_pair[i, 0]
        pb = last_pair[i, 1]
        for a in range(m):
            ca = cidx[a]
            if ca < 0:
                continue
            if ids[ca] == pa:
                ia = ca
            elif ids[ca] == pb:
                ib = ca
            elif ids[ca] == hit:
                ic = ca
        if ia >= 0 and ib >= 0 and ic >= 0:
            if triangle_contains(
                -dvec[ia, 0],
                -dvec[ia, 1],
                -dvec[ib, 0],
                -dvec[ib, 1],
                -dvec[ic, 0],
                -dvec[ic, 1],
                0.0,
            ):
                sup_out[0] = ids[ia]
                sup_out[1] = ids[ib]
                sup_out[2] = ids[ic]
                counters[C_TRIANGLE_ONLY] += 1
                return ST_STABLE_TRIANGLE
    if val <= 1e-20:
        counters[C_NUDGE] += 1
        _nudge(i, pos, cl, dvec, nb)
        return ST_NUDGED

    # ---- the path: fall (size 0) or an arc x0 + C + P cos + Q sin (size 1, 2)
    c_x = 0.0
    c_y = 0.0
    c_z = 0.0
    p_x = 0.0
    p_y = 0.0
    p_z = 0.0
    q_x = 0.0
    q_y = 0.0
    q_z = 0.0
    s0 = -1
    s1 = -1
    if size == 0:
        t_end = step
        tf = x2 - 0.5
        if tf > 1e-10 and tf < t_end:
            t_end = tf
        hit_a = -1
        for a in range(nb):
            t = fall_entering_root(dvec[a, 0], dvec[a, 1], dvec[a, 2], 1e-10, t_end)
            if t < t_end:
                t_end = t
                hit_a = a
        # guard
        if _min_excess(dvec, nb, 0.0, 0.0, -t_end, x2, 1e-10) < 0.0:
            counters[C_GUARD] += 1
            lo = 0.0
            hi = t_end
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if _min_excess(dvec, nb, 0.0, 0.0, -mid, x2, 1e-12) < 0.0:
                    hi = mid
                else:
                    lo = mid
            t_end = lo
            hit_a = -1
        if t_end < 1e-14:
            counters[C_STALLED] += 1
            _nudge(i, pos, cl, dvec, nb)
            return ST_STALLED
        pos[i, 2] = x2 - t_end
        cell_update(i, pos, cl)
        return ST_MOVED

    radius = 1.0
    th_max = 0.0
    if size == 2:
        s0 = cidx[sidx[0]]
        s1 = cidx[sidx[1]]
        ddx = dvec[s0, 0] - dvec[s1, 0]
        ddy = dvec[s0, 1] - dvec[s1, 1]
        ddz = dvec[s0, 2] - dvec[s1, 2]
        dn = math.sqrt(ddx * ddx + ddy * ddy + ddz * ddz)
        ux = ddx / dn
        uy = ddy / dn
        uz = ddz / dn
        adot = dvec[s0, 0] * ux + dvec[s0, 1] * uy + dvec[s0, 2] * uz
        c_x = -dvec[s0, 0] + adot * ux
        c_y = -dvec[s0, 1] + adot * uy
        c_z = -dvec[s0, 2] + adot * uz
        rho = math.sqrt(c_x * c_x + c_y * c_y + c_z * c_z)
        if rho < 1e-12:
            counters[C_NUDGE] += 1
            _nudge(i, pos, cl, dvec, nb)
            return ST_NUDGED
        phx = -c_x / rho
        phy = -c_y / rho
        phz = -c_z / rho
        qx = uy * phz - uz * phy
        qy = uz * phx - ux * phz
        qz = ux * phy - uy * phx
        if qz > 0.0:
            qx = -qx
            qy = -qy
            qz = -qz
        if qz > -1e-15:
            counters[C_NUDGE] += 1
            _nudge(i, pos, cl, dvec, nb)
            return ST_NUDGED
        p_x = rho * phx
        p_y = rho * phy
        p_z = rho * phz
        q_x = rho * qx
        q_y = rho * qy
        q_z = rho * qz
        radius = rho
        amp = math.sqrt(phz * phz + qz * qz)
        alpha = math.atan2(qz, phz)
        th_max = step / rho
        th_low = alpha + math.pi
        if th_low < th_max:
            th_max = th_low
        aj = adot
        ak = adot - dn
        # contact force of support s0 vanishes at rz = rho uz / ak, of s1 at rho uz / aj
        for w in range(2):
            den = ak if w == 0 else aj
            if abs(den) < 1e-15:
                continue
            tau = rho * uz / den
            if tau < phz and tau > -amp:
                tt = alpha + math.acos(max(-1.0, min(1.0, tau / amp)))
                if tt * rho < 1e-12:
                    # that contact force is already zero (round-off kept it just above
                    # the threshold): roll on the other support instead
                    keep = 1 if w == 0 else 0
                    sidx[0] = sidx[keep]
                    size = 1
                    break
                if tt > 0.0 and tt < th_max:
                    th_max = tt
    if size == 1:
        s0 = cidx[sidx[0]]
        s1 = -1
        djx = dvec[s0, 0]
        djy = dvec[s0, 1]
        djz = dvec[s0, 2]
        rr = math.sqrt(djx * djx + djy * djy + djz * djz)
        n0x = djx / rr
        n0y = djy / rr
        n0z = djz / rr
        cl2 = 1.0 - n0z * n0z
        if cl2 < 1e-24:
            counters[C_NUDGE] += 1
            _nudge(i, pos, cl, dvec, nb)
            return ST_NUDGED
        clen = math.sqrt(cl2)
        c_x = -djx
        c_y = -djy
        c_z = -djz
        p_x = djx
        p_y = djy
        p_z = djz
        q_x = rr * n0z * n0x / clen
        q_y = rr * n0z * n0y / clen
        q_z = -rr * clen
        radius = rr
        th_max = step / rr
        th_leave = math.asin(min(1.0, n0z))
        if th_leave < th_max:
            th_max = th_leave
    th_eps = 1e-10 / radius
    th_end = th_max
    hit_a = -1
    pp = p_x * p_x + p_y * p_y + p_z * p_z
    for a in range(nb):
        if a == s0 or a == s1:
            continue
        wx = c_x + dvec[a, 0]
        wy = c_y + dvec[a, 1]
        wz = c_z + dvec[a, 2]
        cc = wx * wx + wy * wy + wz * wz + pp - 1.0
        aa = 2.0 * (wx * p_x + wy * p_y + wz * p_z)
        bb = 2.0 * (wx * q_x + wy * q_y + wz * q_z)
        if arc_clear(aa, bb, cc, th_end):
            continue
        th = arc_entering_root(aa, bb, cc, th_eps, th_end)
        if th < th_end:
            th_end = th
            hit_a = a
        elif keyed and th == th_end and hit_a >= 0:
            # an exact tie goes to the earlier place in the cell scan
            if scan_key(i, ids[a], nx, ny, cxyz, stamp) < scan_key(
                i, ids[hit_a], nx, ny, cxyz, stamp
            ):
                hit_a = a
    thf = arc_entering_root(p_z, q_z, x2 + c_z - 0.5, th_eps, th_end)
    if thf < th_end:
        th_end = thf
        hit_a = -1
    ct = math.cos(th_end)
    st = math.sin(th_end)
    mx = c_x + p_x * ct + q_x * st
    my = c_y + p_y * ct + q_y * st
    mz = c_z + p_z * ct + q_z * st
    if _min_excess(dvec, nb, mx, my, mz, x2, 1e-10) < 0.0:
        counters[C_GUARD] += 1
        lo = 0.0
        hi = th_end
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            ct = math.cos(mid)
            st = math.sin(mid)
            ex = _min_excess(
                dvec,
                nb,
                c_x + p_x * ct + q_x * st,
                c_y + p_y * ct + q_y * st,
                c_z + p_z * ct + q_z * st,
                x2,
                1e-12,
            )
            if ex < 0.0:
                hi = mid
            else:
                lo = mid
        th_end = lo
        hit_a = -1
        ct = math.cos(th_end)
        st = math.sin(th_end)
        mx = c_x + p_x * ct + q_x * st
        my = c_y + p_y * ct + q_y * st
        mz = c_z + p_z * ct + q_z * st
    if th_end * radius < 1e-14:
        counters[C_STALLED] += 1
        _nudge(i, pos, cl, dvec, nb)
        return ST_STALLED
    if hit_a >= 0 and size == 2:
        last_hit[i] = ids[hit_a]
        last_pair[i, 0] = ids[s0]
        last_pair[i, 1] = ids[s1]
    pos[i, 0] = x0 + mx
    pos[i, 1] = x1 + my
    pos[i, 2] = x2 + mz
    wrap(pos, i, cl.gf)
    cell_update(i, pos, cl)
    return ST_MOVED


@njit(cache=True, inline="always", _nrt=False)
def _support_normal(i, j, pos, hx, hy, lx, ly, ctol):
    """Unit normal from support j to sphere i and whether j is within ``ctol`` of contact."""
    dx = min_image(pos[i, 0] - pos[j, 0], hx, lx)
    dy = min_image(pos[i, 1] - pos[j, 1], hy, ly)
    dz = pos[i, 2] - pos[j, 2]
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    return dist - 1.0 <= ctol, dx / dist, dy / dist, dz / dist


@njit(cache=True, _nrt=False)
def triplet_valid(i, sup, pos, gf, ctol, crit, eps):
    """Whether sphere ``i``'s recorded support ``sup`` (3 ids, or ``(FLOOR, -1, -1)``)
    still holds it: every support within ``ctol`` of contact and the criterion met
    (``crit`` cone: non-negative forces ``>= -eps``; triangle: the centre projects into
    the triangle of the supports' centres with barycentric tolerance ``eps``)."""
    if sup[0] == FLOOR_ID and sup[1] == -1 and sup[2] == -1:
        return pos[i, 2] - 0.5 <= ctol
    if sup[0] < 0 or sup[1] < 0 or sup[2] < 0:
        return False
    lx = gf[0]
    ly = gf[1]
    hx = 0.5 * lx
    hy = 0.5 * ly
    ok, ax, ay, az = _support_normal(i, sup[0], pos, hx, hy, lx, ly, ctol)
    if not ok:
        return False
    ok, bx, by, bz = _support_normal(i, sup[1], pos, hx, hy, lx, ly, ctol)
    if not ok:
        return False
    ok, cx, cy, cz = _support_normal(i, sup[2], pos, hx, hy, lx, ly, ctol)
    if not ok:
        return False
    if crit == CRIT_CONE:
        okf, l1, l2, l3 = forces3_xyz(ax, ay, az, bx, by, bz, cx, cy, cz)
        return okf and l1 >= -eps and l2 >= -eps and l3 >= -eps
    return triangle_contains(-ax, -ay, -bx, -by, -cx, -cy, eps)


@njit(cache=True, inline="always", _nrt=False)
def _prefetch_turns(i1, i2, pos, stable, sup, seen, cl, nl, ws):
    """Prefetch (`sim.engine.prefetch`) the rows of sphere ``i2``, whose turn is two
    ahead, and, from ``i1``'s neighbour list (its rows prefetched a turn ago), the
    positions and cell keys of the next turn's neighbours. Changes nothing."""
    lst = nl.lst
    prefetch(pos, i2)
    prefetch(lst, i2)
    prefetch(nl.cnt, i2)
    prefetch(nl.cxyz, i2)
    prefetch(nl.ref, i2)
    prefetch(stable, i2)
    prefetch(sup, i2)
    prefetch(seen, i2)
    prefetch(ws.last_hit, i2)
    prefetch(ws.last_pair, i2)
    prefetch(cl.cell, i2)
    for a in range(nl.cnt[i1]):
        prefetch(pos, lst[i1, a])


@njit(cache=True, _nrt=False)
def _drop_round(
    order,
    act,
    na,
    o0,
    t0,
    pos,
    stable,
    sup,
    mcount,
    seen,
    cl,
    nl,
    use_lists,
    rmax,
    step,
    ctol,
    crit,
    turns_each,
    ws,
    resume,
    ahead,
):
    """The turns of a round of `collective_drop`: spheres ``act[order[o]]`` for ``o`` from
    ``o0`` (from its turn ``t0``; ``t0 > 0``: resumed, its support already checked). With
    neighbour lists (``use_lists``, `sim.engine.cells.NeighbourLists` ``nl``), returns
    True when a list would overflow, after the turn that re-referenced a sphere, with
    ``resume`` = where to go on once the lists have grown; False when the round is
    done. ``ahead``: prefetch the rows of the next two turns (`_prefetch_turns`)."""
    gf = cl.gf
    sup_out = ws.sup_out
    for o in range(o0, na):
        i = act[order[o]]
        if ahead and o + 2 < na:
            i1 = act[order[o + 1]]
            i2 = act[order[o + 2]]
            _prefetch_turns(i1, i2, pos, stable, sup, seen, cl, nl, ws)
        t_first = 0
        if o == o0 and t0 > 0:
            t_first = t0
        elif stable[i]:
            if triplet_valid(i, sup[i], pos, gf, ctol, crit, 1e-12):
                for k in range(3):
                    j = sup[i, k]
                    if j >= 0:
                        seen[i, k] = mcount[j]
                continue
            stable[i] = False
            sup[i, 0] = -1
            sup[i, 1] = -1
            sup[i, 2] = -1
        for t in range(t_first, turns_each):
            full = False
            if use_lists:
                c_before = cl.cell[i]
                x0 = pos[i, 0]
                x1 = pos[i, 1]
                x2 = pos[i, 2]
                nb = list_scan(i, x0, x1, x2, pos, cl, nl, rmax, ws.ids, ws.dvec)
                st = turn_of(i, nb, pos, cl, nl.cxyz, nl.stamp, step, ctol, crit, ws)
                note_cell(i, c_before, cl, nl)
                if must_rereference(i, pos, nl):
                    ws.counters[C_REREF] += 1
                    full = not rereference(i, pos, nl, ws.cells)
            else:
                st = sphere_turn(i, pos, cl, step, ctol, crit, ws)
            done = False
            if st == ST_STABLE or st == ST_STABLE_TRIANGLE:
                stable[i] = True
                for k in range(3):
                    sup[i, k] = sup_out[k]
                    j = sup_out[k]
                    if j >= 0:
                        seen[i, k] = mcount[j]
                done = True
            if st == ST_MOVED or st == ST_NUDGED:
                mcount[i] += 1
            if st == ST_ERROR:
                done = True
            if full:
                if done or t + 1 >= turns_each:
                    resume[0] = o + 1
                    resume[1] = 0
                else:
                    resume[0] = o
                    resume[1] = t + 1
                return True
            if done:
                break
    return False


@njit(cache=True)
def collective_drop(
    pos,
    is_base,
    stable,
    sup,
    scan,
    cl,
    step,
    ctol,
    crit,
    max_rounds,
    turns_each,
    seed,
    counters,
    skin=DROP_SKIN,
    skin_z=DROP_SKIN_Z,
    prefetch_min=PREFETCH_MIN,
    lead=DROP_LEAD,
):
    """Stage 3 of a cycle: rounds in order of increasing height; in each, every sphere that
    is unstable, or stable on a support that has moved since, takes ``turns_each`` turns
    (1: the collective rule, spheres moving together; large: each sphere run to rest one
    at a time). Returns the number of rounds. Unstable spheres left after ``max_rounds``
    keep ``stable = False`` and ``sup = -1``. ``scan`` (the spheres in the order of the
    original numbering: the identity unless they were renumbered for memory locality)
    breaks ties of height, lowest position in ``scan`` first. ``skin``,
    ``skin_z``: the neighbour lists' skins, ``lead`` how far below a sphere its list's
    reference is put, as a fraction of ``skin_z / 2`` (module docstring; ``skin <= 0``:
    the cell scan); they change the speed only, never the result, and so does
    ``prefetch_min``,
    the fewest spheres for which the rows of the turns ahead are prefetched (with the
    neighbour lists only).

    The spheres of a round are listed in memory order and their ties of height put in
    scan order (`sim.engine.ordering.ties_by_rank`): the order of a listing in scan
    order, element for element, with sequential reads (at N = 10^5 the listing took
    0.14-0.16 s of a cycle instead of 0.37-0.55 s).

    **Prefetching.** A turn is a long chain of dependent arithmetic, so the loads of
    the next sphere's rows and of its neighbours' positions would start only with its
    turn; with ~10^4 spheres or more the packing's rows (~350 bytes a sphere) outgrow
    the second-level cache and those loads wait on the third level or on memory.
    `_prefetch_turns` issues them one and two turns ahead (from `PREFETCH_MIN`
    spheres). The drop and roll of a 10^5-sphere cycle: 1.18 x faster from prefetching,
    1.3-1.5 x with the listing above (alternated in one process, the packings bit for
    bit).
    """
    np.random.seed(seed)
    n = pos.shape[0]
    mcount = np.zeros(n, dtype=np.int64)
    seen = np.zeros((n, 3), dtype=np.int64)
    ws = make_workspace(n, counters)
    gf = cl.gf
    act = np.empty(n, dtype=np.int64)
    keys = np.empty(n)
    ow = order_workspace(n)
    rmax = 1.0 + step + ctol + 1e-9
    use_lists = skin > 0.0 and lists_fit(cl, rmax, skin, skin_z)
    nl = make_lists(pos, cl, rmax, skin if use_lists else 0.0, skin_z, lead)
    resume = np.zeros(2, dtype=np.int64)
    ahead = use_lists and n >= prefetch_min
    # the active spheres are listed in memory order (sequential reads), and the ties of
    # height then put in scan order: the order of a listing in scan order, element for
    # element
    rank = np.empty(n, dtype=np.int64)
    for o in range(n):
        rank[scan[o]] = o
    rounds = 0
    for _r in range(max_rounds):
        na = 0
        for i in range(n):
            if is_base[i]:
                continue
            if not stable[i]:
                act[na] = i
                na += 1
            else:
                for k in range(3):
                    j = sup[i, k]
                    if j >= 0 and mcount[j] != seen[i, k]:
                        act[na] = i
                        na += 1
                        break
        if na == 0:
            break
        rounds += 1
        for a in range(na):
            keys[a] = pos[act[a], 2]
        # by height, as argsort(kind="stable"), faster; then the ties in scan order
        # (ow[2]: the keys as height_order left them, sorted)
        order = height_order(keys, na, ow[0], ow[1], ow[2], ow[3], ow[4])
        ties_by_rank(order, na, ow[2], act, rank)
        # the round's turns (a kernel without reference counting), resumed after a
        # neighbour list grew
        o0 = 0
        t0 = 0
        while _drop_round(
            order,
            act,
            na,
            o0,
            t0,
            pos,
            stable,
            sup,
            mcount,
            seen,
            cl,
            nl,
            use_lists,
            rmax,
            step,
            ctol,
            crit,
            turns_each,
            ws,
            resume,
            ahead,
        ):
            nl = grow_lists(nl, ws.cells)
            counters[C_LIST_GROW] += 1
            o0 = resume[0]
            t0 = resume[1]
    final_check(pos, is_base, stable, sup, gf, ctol, crit, counters)
    return rounds


@njit(cache=True)
def final_check(pos, is_base, stable, sup, gf, ctol, crit, counters):
    for i in range(pos.shape[0]):
        if is_base[i] or not stable[i]:
            continue
        if not triplet_valid(i, sup[i], pos, gf, ctol, crit, 1e-12):
            counters[C_FINAL_INVALID] += 1
            stable[i] = False
            sup[i, 0] = -1
            sup[i, 1] = -1
            sup[i, 2] = -1


@njit(cache=True)
def _landing_height(x, y, pos, cl):
    """Height at which a sphere falling vertically at ``(x, y)`` first touches a present
    sphere (scans the whole 3 x 3 column of cells), or the floor (1/2)."""
    gi = cl.gi
    gf = cl.gf
    head = cl.head
    nxt = cl.nxt
    nx, ny, nz = gi[0], gi[1], gi[2]
    lx = gf[0]
    ly = gf[1]
    hx = 0.5 * lx
    hy = 0.5 * ly
    ix0 = min(int(x / gf[3]), nx - 1)
    iy0 = min(int(y / gf[4]), ny - 1)
    best = 0.5
    for ddx in range(-1, 2):
        ix = (ix0 + ddx) % nx
        for ddy in range(-1, 2):
            iy = (iy0 + ddy) % ny
            for iz in range(nz):
                j = head[(ix * ny + iy) * nz + iz]
                while j >= 0:
                    dx = min_image(x - pos[j, 0], hx, lx)
                    dy = min_image(y - pos[j, 1], hy, ly)
                    h2 = dx * dx + dy * dy
                    if h2 < 1.0:
                        zc = pos[j, 2] + math.sqrt(1.0 - h2)
                        if zc > best:
                            best = zc
                    j = nxt[j]
    return best


@njit(cache=True)
def sequential_deposit(
    pos,
    is_base,
    stable,
    sup,
    present,
    cl,
    xy,
    first,
    step,
    ctol,
    crit,
    max_turns,
    seed,
    counters,
):
    """Deposit spheres ``first .. N-1`` one at a time: sphere k is placed at
    ``xy[k - first]`` at the height of its first contact on a vertical fall (exact), then
    rolls (turns of length ``step``) until stable or ``max_turns`` turns. Only spheres
    already at rest are present, so no mutual stabilisation can form. Returns the number
    of spheres that did not stabilise."""
    np.random.seed(seed)
    n = pos.shape[0]
    ws = make_workspace(n, counters)
    sup_out = ws.sup_out
    gf = cl.gf
    n_fail = 0
    for i in range(first, n):
        x = xy[i - first, 0]
        y = xy[i - first, 1]
        pos[i, 0] = x
        pos[i, 1] = y
        pos[i, 2] = _landing_height(x, y, pos, cl)
        present[i] = True
        c = cell_index(pos[i, 0], pos[i, 1], pos[i, 2], cl.gi, cl.gf)
        cell_insert(i, c, cl)
        ok = False
        for _t in range(max_turns):
            st = sphere_turn(i, pos, cl, step, ctol, crit, ws)
            if st == ST_STABLE or st == ST_STABLE_TRIANGLE:
                ok = True
                for k in range(3):
                    sup[i, k] = sup_out[k]
                break
            if st == ST_ERROR:
                break
        stable[i] = ok
        if not ok:
            n_fail += 1
            sup[i, 0] = -1
            sup[i, 1] = -1
            sup[i, 2] = -1
    final_check(pos, is_base, stable, sup, gf, ctol, crit, counters)
    return n_fail
