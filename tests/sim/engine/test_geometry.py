"""Geometry kernels of the drop and roll (sim.engine.geometry, drop_and_roll.sphere_turn).

Tolerances: contact distances are preserved by construction (rotations about the
supports), so only float64 round-off remains: ~1e-15 per step, tested at 1e-12.
"""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import nnls

from sim.engine import drop_and_roll as dr
from sim.engine.cells import build_cells, make_grid
from sim.engine.geometry import arc_entering_root, cone_select, forces3, triangle_contains

L = 12.0
CENTRE = np.array([6.0, 6.0, 4.0])


class Turner:
    """A tiny world with fixed spheres; runs `sphere_turn` on the last sphere."""

    def __init__(self, pos, step, crit=dr.CRIT_CONE, ctol=1e-6):
        self.pos = np.array(pos, dtype=np.float64)
        self.step = step
        self.crit = crit
        self.ctol = ctol
        n = len(self.pos)
        gi, gf = make_grid(L, L, 0.0, 12.0, 1.0 + step + ctol + 1e-9)
        self.gf = gf
        self.cells = build_cells(self.pos, np.ones(n, dtype=bool), gi, gf)
        self.ws = dr.make_workspace(n, np.zeros(dr.N_COUNTERS, dtype=np.int64))

    def turn(self):
        i = len(self.pos) - 1
        return dr.sphere_turn(i, self.pos, self.cells, self.step, self.ctol, self.crit, self.ws)

    @property
    def sup(self):
        return self.ws.sup_out

    def dist(self, j):
        d = self.pos[-1] - self.pos[j]
        d[:2] -= L * np.round(d[:2] / L)
        return float(np.linalg.norm(d))


def cross2(a, b):
    return float(a[0] * b[1] - a[1] * b[0])


def unit(theta, phi):
    return np.array(
        [math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)]
    )


@settings(max_examples=60, deadline=None)
@given(
    theta=st.floats(0.05, 1.5),
    phi=st.floats(0.0, 2 * math.pi),
    radius=st.floats(1.0, 1.0 + 1e-7),
    step=st.floats(0.01, 0.5),
)
def test_roll_on_one_keeps_distance(theta, phi, radius, step):
    j = CENTRE
    i = j + radius * unit(theta, phi)
    w = Turner([j, i], step)
    z0 = w.pos[-1, 2]
    for _ in range(5):
        status = w.turn()
        if status != dr.ST_MOVED:
            break
        if w.pos[-1, 2] - w.pos[0, 2] <= 1e-9:  # left the support at its equator
            break
        assert abs(w.dist(0) - radius) < 1e-12
    assert w.pos[-1, 2] < z0
    assert w.ws.counters[dr.C_GUARD] == 0  # no overlap guard needed


@settings(max_examples=60, deadline=None)
@given(
    sep=st.floats(1.05, 1.9),
    tilt=st.floats(-0.4, 0.4),
    phi=st.floats(0.0, 2 * math.pi),
    elev=st.floats(0.3, 1.4),
    step=st.floats(0.01, 0.3),
)
def test_roll_on_two_keeps_distances(sep, tilt, phi, elev, step):
    u = np.array([math.cos(phi) * math.cos(tilt), math.sin(phi) * math.cos(tilt), math.sin(tilt)])
    j = CENTRE
    k = CENTRE + sep * u
    c0 = 0.5 * (j + k)
    rho = math.sqrt(1.0 - (0.5 * sep) ** 2)
    # a direction perpendicular to u, rotated up by `elev` from the horizontal
    h = np.cross(u, [0.0, 0.0, 1.0])
    h /= np.linalg.norm(h)
    up = np.cross(h, u)
    if up[2] < 0:
        up = -up
    r = math.cos(elev) * h + math.sin(elev) * up
    i = c0 + rho * r
    w = Turner([j, k, i], step)
    d0 = (w.dist(0), w.dist(1))
    moved_on_two = 0
    for _ in range(4):
        # the cone rule picks the motion; only test steps that start with both contact
        # forces clearly positive (then the move rolls on both supports; near a zero
        # force the engine may roll on one, which changes the other distance at second
        # order, ~1e-10)
        before = w.pos[-1].copy()
        nrm = np.stack([(before - j) / w.dist(0), (before - k) / w.dist(1)], axis=1)
        lam_now = np.linalg.lstsq(nrm, np.array([0.0, 0.0, 1.0]), rcond=None)[0]
        status = w.turn()
        if status != dr.ST_MOVED or not np.all(lam_now > 1e-6):
            break
        assert abs(w.dist(0) - d0[0]) < 1e-12
        assert abs(w.dist(1) - d0[1]) < 1e-12
        assert w.pos[-1, 2] < before[2]
        moved_on_two += 1
    # with both supports below the centre and elevation >= 0.3 rad the first step rolls
    # on both (both contact forces positive)
    lam = np.linalg.lstsq(
        np.stack([(i - j) / np.linalg.norm(i - j), (i - k) / np.linalg.norm(i - k)], axis=1),
        np.array([0.0, 0.0, 1.0]),
        rcond=None,
    )[0]
    if np.all(lam > 1e-6):
        assert moved_on_two >= 1


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), step=st.floats(0.02, 0.5))
def test_moves_stop_at_first_contact_without_overlap(seed, step):
    rng = np.random.default_rng(seed)
    pts = []
    while len(pts) < 25:
        p = np.array([rng.uniform(4.0, 8.0), rng.uniform(4.0, 8.0), rng.uniform(0.5, 3.0)])
        if all(np.linalg.norm(p - q) >= 1.0 for q in pts):
            pts.append(p)
    drop = np.array([rng.uniform(5.0, 7.0), rng.uniform(5.0, 7.0), 5.0])
    w = Turner(pts + [drop], step)
    touched = 0
    for _ in range(400):
        status = w.turn()
        dmin = min(w.dist(j) for j in range(len(pts)))
        assert dmin >= 1.0 - 1e-10
        assert w.pos[-1, 2] >= 0.5 - 1e-10
        if abs(dmin - 1.0) < 1e-9:
            touched += 1
        if status in (dr.ST_STABLE, dr.ST_STABLE_TRIANGLE):
            break
    else:
        pytest.fail("sphere did not come to rest in 400 turns")
    assert touched > 0 or w.pos[-1, 2] - 0.5 < 1e-9
    # the recorded support holds it
    sup = w.sup.copy()
    assert dr.triplet_valid(len(pts), sup, w.pos, w.gf, 1e-6, dr.CRIT_CONE, 1e-12)


@settings(max_examples=200, deadline=None)
@given(
    th=st.lists(st.floats(0.05, 1.5), min_size=3, max_size=3),
    ph=st.lists(st.floats(0.0, 2 * math.pi), min_size=3, max_size=3),
)
def test_triangle_agrees_with_force_balance_below_centre(th, ph):
    """All three contacts below the centre: centre inside the triangle of the supports
    <=> the weight is held by non-negative normal forces (3x3 solve and NNLS)."""
    nrm = np.array([unit(t, p) for t, p in zip(th, ph, strict=True)])  # support -> sphere
    e = -nrm  # support centres relative to the sphere centre (distance 1)
    area = cross2(e[1] - e[0], e[2] - e[0])
    assume(abs(area) > 1e-3)
    bary = np.array([cross2(e[1], e[2]), cross2(e[2], e[0]), cross2(e[0], e[1])]) / area
    assume(np.min(np.abs(bary)) > 1e-6)  # not on an edge
    tri = triangle_contains(e[0, 0], e[0, 1], e[1, 0], e[1, 1], e[2, 0], e[2, 1], 0.0)
    ok, l1, l2, l3 = forces3(nrm[0], nrm[1], nrm[2])
    assert ok
    cone = min(l1, l2, l3) >= 0.0
    assert tri == cone
    lam, res = nnls(nrm.T, np.array([0.0, 0.0, 1.0]))
    assert (res < 1e-9) == cone


@settings(max_examples=200, deadline=None)
@given(
    m=st.integers(0, 6),
    seed=st.integers(0, 2**31 - 1),
)
def test_cone_projection_matches_nnls(m, seed):
    """|v|^2 of the cone rule equals the NNLS residual of min |z - N lambda|, lambda >= 0
    (Moreau decomposition), and v is an allowed motion (v . n_k >= 0)."""
    rng = np.random.default_rng(seed)
    nrm = rng.normal(size=(8, 3))
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    idx = np.empty(3, dtype=np.int64)
    lam = np.empty(3)
    v = np.empty(3)
    size, val = cone_select(nrm, m, 1e-12, idx, lam, v)
    if m:
        _, res = nnls(nrm[:m].T, np.array([0.0, 0.0, 1.0]))
    else:
        res = 1.0
    assert abs(val - res**2) < 1e-9
    assert abs(np.dot(v, v) - val) < 1e-9
    if m:
        assert np.min(nrm[:m] @ v) >= -1e-9


@settings(max_examples=300, deadline=None)
@given(a=st.floats(-3, 3), b=st.floats(-3, 3), c=st.floats(-3, 3), th_max=st.floats(0.01, 6.2))
def test_arc_entering_root(a, b, c, th_max):
    th = arc_entering_root(a, b, c, 1e-10, th_max)
    f = lambda t: a * np.cos(t) + b * np.sin(t) + c
    grid = np.linspace(1e-10, min(th, th_max), 2001)[1:-1]
    if np.isfinite(th):
        assert abs(f(th)) < 1e-9
        assert -a * math.sin(th) + b * math.cos(th) <= 1e-12  # closing
    # before the root (or over the whole range if none) f never crosses from + to -
    vals = f(grid)
    crossing = np.flatnonzero((vals[:-1] > 1e-9) & (vals[1:] < -1e-9))
    assert crossing.size == 0
