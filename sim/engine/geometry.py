"""Numba kernels for the drop-and-roll geometry (ALGORITHMS.md sections 1 and 5).

Spheres have diameter 1 (contact distance 1, radius 1/2); gravity is ``g = (0, 0, -1)``.
Every path a sphere follows is either the vertical fall ``x(t) = x0 - t z`` or an arc
``x(theta) = x0 + C + P cos(theta) + Q sin(theta)`` with ``P . Q = 0`` and
``|P| = |Q|`` (rolling on one sphere: a great circle about the support, in the vertical
plane; rolling on two: the circle of points at fixed distances from both supports).
First contact with a sphere along an arc is the entering root of
``a cos(theta) + b sin(theta) + c = 0`` (closed form), on the fall the entering root of
a quadratic.

**Choice of the motion (the "cone" rule).** With the contact normals ``n_k`` (unit,
from the support to the sphere; the floor has ``n = z``), the velocity is the projection
of gravity on the cone of allowed motions ``{v : v . n_k >= 0}``. By Moreau's
decomposition ``v = g + sum_k lambda_k n_k`` with ``lambda >= 0`` minimising
``|g + N lambda|^2``: the ``lambda_k`` are the normal contact forces holding the
weight. The optimal support has at most three contacts, so it is found by enumerating
the contact subsets of size 0 to 3 whose least-squares forces are all positive and
taking the one with the smallest ``|v|^2``: size 0 = fall, 1 = roll on one, 2 = roll on
two, 3 (``v = 0``) = stable under force balance. When several triplets of four or more
contacts hold the weight (the forces are then indeterminate) `cone_select` returns
the triplet whose smallest force is largest (a choice: the paper is silent; it must
not depend on the order of the contacts, which follows the cell scan and would bias
the supports towards -x, -y); `sim.drop_and_roll` first prefers the history triplet
(the rolling pair plus the sphere that stopped it) when it holds the weight.

**Stability criteria.** ``"cone"``: the weight is held by non-negative normal forces of
three contacts (or the floor alone). ``"triangle"`` (the paper's rule): in addition, a
sphere rolling on two spheres that makes a third contact stops when its centre's
vertical projection lies inside the triangle of the three supports' centres (the same
triangle as that of the contact points, shrunk about the centre), even when the new
contact is above the centre (a sphere stopped mid-roll). The two agree whenever all
three contacts lie below the centre: force balance with positive vertical normal
components is then equivalent to the centre's projection lying in the triangle. Force
balance implies the triangle condition in every case (the centre's projection is the
force-weighted mean of the contact points).
"""

# The kernels that allocate nothing are compiled with _nrt=False (no reference counting of
# their array arguments at every call; see sim.engine.drop_and_roll): same arithmetic.

from __future__ import annotations

import math

import numpy as np
from numba import njit

FLOOR_ID = -2
TWO_PI = 2.0 * math.pi


@njit(cache=True, _nrt=False)
def arc_entering_root(a, b, c, th_eps, th_max):
    """Smallest ``theta`` in ``(th_eps, th_max]`` where ``f = a cos + b sin + c`` crosses
    zero downwards (``f' < 0``, the gap closing); ``inf`` if none.

    With ``a cos + b sin = A cos(theta - phi)`` the roots are ``phi +- acos(-c / A)``;
    ``f'(theta) = -A sin(theta - phi)`` is negative at ``phi + acos(-c / A)`` only.
    """
    amp = math.sqrt(a * a + b * b)
    if amp < 1e-300:
        return np.inf
    q = -c / amp
    if q > 1.0 or q < -1.0:
        return np.inf
    phi = math.atan2(b, a)
    th = phi + math.acos(q)
    th = th - TWO_PI * math.floor(th / TWO_PI)
    if th > th_eps and th <= th_max:
        return th
    return np.inf


@njit(cache=True, inline="always", _nrt=False)
def arc_clear(a, b, c, th_max):
    """Whether ``f = a cos + b sin + c`` certainly has no downward crossing in
    ``(0, th_max]``, so that `arc_entering_root` would return ``inf`` (a cheap test
    that saves its atan2 and acos for the neighbours the arc moves away from).

    With ``|f''| <= A = |(a, b)| <= a_up = |a| + |b|``, ``f >= g(theta) = f(0) +
    b theta - a_up theta^2 / 2``, a concave bound. If ``f(0) >= 0`` and ``g(th_max) >
    1e-6 a_up`` then ``f > 0`` on ``(0, th_max]``; ``f' >= b - A |theta| > 0`` on
    ``(-b / A, 0]`` (``b > A th_max / 2`` follows), so the downward root lies at least
    ``1e-6`` beyond ``th_max`` or ``th_max / 2`` before 0, far beyond the round-off of
    the closed form (~1e-8 near a double root): the two tests always agree."""
    f0 = a + c
    if f0 < 0.0:
        return False
    a_up = abs(a) + abs(b)
    return f0 + b * th_max - 0.5 * a_up * th_max * th_max > 1e-6 * a_up


@njit(cache=True, _nrt=False)
def fall_entering_root(dx, dy, dz, t_eps, t_max):
    """First contact (distance 1) of a sphere falling by ``t`` along ``-z`` with a sphere
    at displacement ``-(dx, dy, dz)``: ``|d - t z|^2 = 1``; ``inf`` if none in range."""
    if dz <= 0.0:
        return np.inf
    c = dx * dx + dy * dy + dz * dz - 1.0
    disc = dz * dz - c
    if disc < 0.0:
        return np.inf
    t = dz - math.sqrt(disc)
    if t > t_eps and t <= t_max:
        return t
    return np.inf


@njit(cache=True, _nrt=False)
def cone_select(nrm, m, lam_min, out_idx, out_lam, out_v):
    """Project gravity on the cone allowed by ``m`` contact normals ``nrm[:m]``.

    Enumerates contact subsets of size 0..3, keeps those whose least-squares contact
    forces are all ``> lam_min``, and returns the size of the one with the smallest
    ``|v|^2`` (ties keep the smaller subset). Among several force-balanced triplets
    (``v = 0``, four or more contacts: the forces are then indeterminate) it keeps the
    one whose smallest force is largest -- the most robust support, and a choice that
    depends on the contacts only, not on their order, so that it commutes with
    rotations about z (an order-dependent choice breaks the x-y isotropy, see
    tests/sim/test_isotropy.py; exact ties keep the first triplet found). Writes the
    subset's contact indices in ``out_idx``, its forces in ``out_lam`` and the velocity
    ``v`` in ``out_v``; returns ``(size, |v|^2)``.
    """
    best = 1.0
    size = 0
    out_idx[0] = -1
    out_idx[1] = -1
    out_idx[2] = -1
    out_lam[0] = 0.0
    out_lam[1] = 0.0
    out_lam[2] = 0.0
    # size 1: lambda = n_z, |v|^2 = 1 - n_z^2
    for a in range(m):
        lam = nrm[a, 2]
        if lam > lam_min:
            val = 1.0 - lam * lam
            if val < best:
                best = val
                size = 1
                out_idx[0] = a
                out_lam[0] = lam
    # size 2: 2x2 normal equations
    for a in range(m):
        for b in range(a + 1, m):
            cab = nrm[a, 0] * nrm[b, 0] + nrm[a, 1] * nrm[b, 1] + nrm[a, 2] * nrm[b, 2]
            det = 1.0 - cab * cab
            if det < 1e-14:
                continue
            la = (nrm[a, 2] - cab * nrm[b, 2]) / det
            lb = (nrm[b, 2] - cab * nrm[a, 2]) / det
            if la > lam_min and lb > lam_min:
                val = 1.0 - (la * nrm[a, 2] + lb * nrm[b, 2])
                if val < best:
                    best = val
                    size = 2
                    out_idx[0] = a
                    out_idx[1] = b
                    out_idx[2] = -1
                    out_lam[0] = la
                    out_lam[1] = lb
    # size 3: N lambda = z (Cramer). With four or more contacts several triplets may
    # hold the weight: keep the one whose smallest force is largest. (Keeping the first
    # one found made the choice depend on the order of the contacts, which follows the
    # cell scan (-x before +x, then -y before +y), and biased every recorded support
    # towards -x, -y: bridge axes then had a preferred azimuth.)
    if best > 0.0:
        best_min = 0.0
        for a in range(m):
            for b in range(a + 1, m):
                for c in range(b + 1, m):
                    ax, ay, az = nrm[a, 0], nrm[a, 1], nrm[a, 2]
                    bx, by, bz = nrm[b, 0], nrm[b, 1], nrm[b, 2]
                    cx, cy, cz = nrm[c, 0], nrm[c, 1], nrm[c, 2]
                    det = (
                        ax * (by * cz - bz * cy)
                        - bx * (ay * cz - az * cy)
                        + cx * (ay * bz - az * by)
                    )
                    if abs(det) < 1e-12:
                        continue
                    # columns a, b, c; rhs (0, 0, 1)
                    la = (bx * cy - by * cx) / det
                    lb = -(ax * cy - ay * cx) / det
                    lc = (ax * by - ay * bx) / det
                    lmin = min(la, min(lb, lc))
                    if lmin > lam_min and lmin > best_min:
                        best_min = lmin
                        best = 0.0
                        size = 3
                        out_idx[0] = a
                        out_idx[1] = b
                        out_idx[2] = c
                        out_lam[0] = la
                        out_lam[1] = lb
                        out_lam[2] = lc
    out_v[0] = 0.0
    out_v[1] = 0.0
    out_v[2] = -1.0
    if size == 3:
        out_v[2] = 0.0
    else:
        for k in range(size):
            a = out_idx[k]
            for d in range(3):
                out_v[d] += out_lam[k] * nrm[a, d]
    return size, best


@njit(cache=True, _nrt=False)
def forces3(n1, n2, n3):
    """Normal forces ``lambda`` with ``sum lambda_k n_k = z`` (weight held); returns
    ``(ok, l1, l2, l3)``, ``ok`` False when the normals are (nearly) coplanar."""
    return forces3_xyz(n1[0], n1[1], n1[2], n2[0], n2[1], n2[2], n3[0], n3[1], n3[2])


@njit(cache=True, inline="always", _nrt=False)
def forces3_xyz(ax, ay, az, bx, by, bz, cx, cy, cz):
    """`forces3` of the normals ``a, b, c`` given by their components."""
    det = ax * (by * cz - bz * cy) - bx * (ay * cz - az * cy) + cx * (ay * bz - az * by)
    if abs(det) < 1e-12:
        return False, 0.0, 0.0, 0.0
    la = (bx * cy - by * cx) / det
    lb = -(ax * cy - ay * cx) / det
    lc = (ax * by - ay * bx) / det
    return True, la, lb, lc


@njit(cache=True, _nrt=False)
def triangle_contains(e1x, e1y, e2x, e2y, e3x, e3y, eps):
    """Whether the origin lies in the triangle with vertices ``e1, e2, e3`` (x-y plane),
    with a tolerance ``eps`` on the (area-normalised) barycentric coordinates."""
    area = (e2x - e1x) * (e3y - e1y) - (e2y - e1y) * (e3x - e1x)
    if abs(area) < 1e-14:
        return False
    c1 = (e2x * e3y - e2y * e3x) / area
    c2 = (e3x * e1y - e3y * e1x) / area
    c3 = (e1x * e2y - e1y * e2x) / area
    return c1 >= -eps and c2 >= -eps and c3 >= -eps
