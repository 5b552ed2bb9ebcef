"""The drop and roll's neighbour lists (sim.engine.cells.NeighbourLists): the same
neighbours, in the same order, as the cell scan, so that the drop and roll gives the same
packing bit for bit whatever the skins (deterministic checks, no statistics)."""

import math

import numpy as np
import pytest
from numba import njit

import sim
from sim.engine import cells
from sim.engine import drop_and_roll as dr


def _copy(args):
    out = []
    for a in args:
        if isinstance(a, cells.CellList):
            out.append(cells.CellList(*[np.array(x) for x in a]))
        elif isinstance(a, np.ndarray):
            out.append(a.copy())
        else:
            out.append(a)
    return out


@pytest.fixture(scope="module")
def drop_inputs():
    """The arguments of `collective_drop` in two restructuring cycles of a deposit."""
    captured = []
    real = dr.collective_drop

    def spy(*args):
        captured.append(_copy(args))
        return real(*args)

    p = sim.deposit(400, lx=6.0, ly=6.0, seed=3)
    mp = pytest.MonkeyPatch()
    mp.setattr(dr, "collective_drop", spy)
    try:
        for c in range(2):
            p = sim.restructure(p, sim.RestructureParams(), seed=[3, c])
    finally:
        mp.undo()
    assert len(captured) == 2
    return captured


def _drop(args, skin, skin_z, lead=dr.DROP_LEAD):
    a = _copy(args)
    counters = np.zeros(dr.N_COUNTERS, dtype=np.int64)
    a[12] = counters
    rounds = dr.collective_drop(*a, skin, skin_z, dr.PREFETCH_MIN, lead)
    return a[0], a[2], a[3], rounds, counters


@pytest.mark.parametrize(
    "skins",
    [
        (dr.DROP_SKIN, dr.DROP_SKIN_Z),
        (dr.DROP_SKIN, dr.DROP_SKIN_Z, 0.0),
        (dr.DROP_SKIN, dr.DROP_SKIN_Z, 0.999),
        (0.02, 0.03),
        (0.6, 1.2),
    ],
    ids=[
        "default",
        "no lead",
        "largest lead",
        "tiny (re-referenced often)",
        "wide (long lists)",
    ],
)
def test_lists_give_the_cell_scan_packing(drop_inputs, skins):
    for args in drop_inputs:
        pos0, st0, sup0, r0, c0 = _drop(args, 0.0, 0.0)
        pos1, st1, sup1, r1, c1 = _drop(args, *skins)
        assert pos1.tobytes() == pos0.tobytes()
        assert np.array_equal(st1, st0) and np.array_equal(sup1, sup0)
        assert r1 == r0
        assert np.array_equal(c1[: dr.C_REREF], c0[: dr.C_REREF])
        assert c0[dr.C_REREF] == 0
        assert c1[dr.C_REREF] > 0  # the lists were used and re-referenced


def test_the_lead_saves_re_references(drop_inputs):
    """Putting the references below the spheres (`DROP_LEAD`) re-references falling
    spheres less often than references at the spheres (lead 0), with the same packing;
    a lead outside [0, 1) is refused by name."""
    for args in drop_inputs:
        pos0, st0, sup0, r0, c0 = _drop(args, dr.DROP_SKIN, dr.DROP_SKIN_Z, 0.0)
        pos1, st1, sup1, r1, c1 = _drop(args, dr.DROP_SKIN, dr.DROP_SKIN_Z)
        assert pos1.tobytes() == pos0.tobytes() and np.array_equal(sup1, sup0)
        assert c1[dr.C_REREF] < 0.8 * c0[dr.C_REREF], (c1[dr.C_REREF], c0[dr.C_REREF])
    for bad in (-0.1, 1.0, 1.5):
        with pytest.raises(ValueError, match="lead"):
            _drop(drop_inputs[0], dr.DROP_SKIN, dr.DROP_SKIN_Z, bad)


def _brute_lists(ref, gf, par):
    n = len(ref)
    d = ref[:, None, :] - ref[None, :, :]
    for k in (0, 1):
        d[..., k] -= gf[k] * np.round(d[..., k] / gf[k])
    q = np.maximum(np.hypot(d[..., 0], d[..., 1]) - par[0], 0.0)
    w = np.maximum(np.abs(d[..., 2]) - par[1], 0.0)
    near = q * q + w * w <= par[2] ** 2
    near[np.arange(n), np.arange(n)] = False
    return [set(np.flatnonzero(near[i])) for i in range(n)]


@pytest.mark.parametrize("lead", [0.0, 0.9])
def test_list_gather_matches_gather_after_moves(lead):
    """Random small moves of random spheres, up and down (re-referencing as the drop and
    roll does, with references at the spheres or below them): after each batch every
    sphere's `list_scan`, put in order by `scan_key`, equals its `gather` (ids,
    displacements to the bit, order), the lists equal the brute-force ones, and every
    sphere lies in its box around its reference."""
    rng = np.random.default_rng(7)
    p = sim.deposit(300, lx=5.0, ly=5.0, seed=1)
    pos = np.array(p.wrapped_points())
    step, ctol = 0.05, 1e-9
    rmax = 1.0 + step + ctol + 1e-9
    gi, gf = cells.make_grid(p.lx, p.ly, pos[:, 2].min() - 0.5, pos[:, 2].max() + 1.0, rmax)
    cl = cells.build_cells(pos, np.ones(len(pos), dtype=bool), gi, gf)
    nl = cells.make_lists(pos, cl, rmax, 0.1, 0.3, lead)
    assert nl.par[3] == lead * 0.15
    ids0 = np.empty(dr.NB_CAP, dtype=np.int64)
    dv0 = np.empty((dr.NB_CAP, 3))
    ids1 = np.empty_like(ids0)
    dv1 = np.empty_like(dv0)
    scratch = np.empty(27, dtype=np.int64)
    rerefs = 0
    for _batch in range(6):
        for i in rng.integers(0, len(pos), size=400):
            c_before = cl.cell[i]
            pos[i] += rng.uniform(-step, step, size=3) * [1.0, 1.0, 2.0]
            pos[i, 2] = max(pos[i, 2], 0.5)
            cells.wrap(pos, i, gf)
            cells.cell_update(i, pos, cl)
            cells.note_cell(i, c_before, cl, nl)
            if cells.must_rereference(i, pos, nl):
                rerefs += 1
                assert cells.rereference(i, pos, nl, scratch)
                # the new reference: the position, lowered by the lead
                assert np.array_equal(nl.ref[i], [pos[i, 0], pos[i, 1], pos[i, 2] - 0.15 * lead])
        brute = _brute_lists(nl.ref, gf, nl.par)
        off = pos - nl.ref
        off[:, :2] -= gf[:2] * np.round(off[:, :2] / gf[:2])
        assert np.all(np.hypot(off[:, 0], off[:, 1]) <= 0.05 + 1e-12)
        assert np.all(np.abs(off[:, 2]) <= 0.15 + 1e-12)
        for i in range(len(pos)):
            assert set(nl.lst[i, : nl.cnt[i]]) == brute[i]
            x = pos[i]
            n0 = cells.gather(i, x[0], x[1], x[2], pos, cl, rmax, ids0, dv0, scratch)
            n1 = cells.list_scan(i, x[0], x[1], x[2], pos, cl, nl, rmax, ids1, dv1)
            assert n1 == n0
            keys = [cells.scan_key(i, j, gi[0], gi[1], nl.cxyz, nl.stamp) for j in ids1[:n1]]
            assert len(set(keys)) == n1
            o = np.argsort(keys)
            assert np.array_equal(ids1[:n1][o], ids0[:n0])
            assert dv1[:n1][o].tobytes() == dv0[:n0].tobytes()
    assert rerefs > 100


def test_lists_grow_when_full():
    """A list that would overflow makes `rereference` report it; `grow_lists` then holds
    every list again, at twice the capacity."""
    p = sim.deposit(300, lx=5.0, ly=5.0, seed=2)
    pos = np.array(p.wrapped_points())
    rmax = 1.0 + 0.05 + 1e-9 + 1e-9
    gi, gf = cells.make_grid(p.lx, p.ly, pos[:, 2].min() - 0.5, pos[:, 2].max() + 1.0, rmax)
    cl = cells.build_cells(pos, np.ones(len(pos), dtype=bool), gi, gf)
    nl = cells.make_lists(pos, cl, rmax, 0.1, 0.3)
    cap = int(nl.cnt.max())
    small = nl._replace(lst=np.ascontiguousarray(nl.lst[:, :cap]))
    scratch = np.empty(27, dtype=np.int64)
    full = int(np.argmax(small.cnt))
    # move a sphere next to the fullest one: its list (or the full one) overflows
    i = int(np.argmin(small.cnt))
    pos[i] = pos[full] + [0.0, 0.0, 1.0]
    cells.wrap(pos, i, gf)
    assert not cells.rereference(i, pos, small, scratch)
    grown = cells.grow_lists(small, scratch)
    assert grown.lst.shape[1] == 2 * cap
    brute = _brute_lists(grown.ref, gf, grown.par)
    for k in range(len(pos)):
        assert set(grown.lst[k, : grown.cnt[k]]) == brute[k]


def test_prefetching_changes_nothing(drop_inputs):
    """The prefetches of the turns ahead (`sim.engine.prefetch`, on from
    `PREFETCH_MIN` spheres) leave every result the same, bit for bit."""
    for args in drop_inputs:
        out = []
        for pmin in (0, 10**9):
            a = _copy(args)
            a[12] = np.zeros(dr.N_COUNTERS, dtype=np.int64)
            rounds = dr.collective_drop(*a, dr.DROP_SKIN, dr.DROP_SKIN_Z, pmin)
            out.append((a[0], a[2], a[3], rounds, a[12]))
        (p0, s0, u0, r0, c0), (p1, s1, u1, r1, c1) = out
        assert p0.tobytes() == p1.tobytes()
        assert np.array_equal(s0, s1) and np.array_equal(u0, u1)
        assert r0 == r1 and np.array_equal(c0, c1)


def test_renumbered_spheres_drop_the_same(drop_inputs):
    """The same spheres stored in another order (``scan`` naming them in the original
    order, the cell lists filled in it, as `sim.restructure` does for memory locality)
    give the same packing, sphere for sphere: the rounds list their spheres in memory
    order and break ties of height in scan order."""
    rng = np.random.default_rng(11)
    for args in drop_inputs:
        pos, is_base, stable, sup, scan, cl = args[:6]
        n = pos.shape[0]
        gi, gf = cl.gi, cl.gf
        ref = _copy(args)
        ref[5] = cells.build_cells_in_order(ref[0], ref[4], gi, gf)
        ref[12] = np.zeros(dr.N_COUNTERS, dtype=np.int64)
        r_ref = dr.collective_drop(*ref)
        q = rng.permutation(n)  # new sphere k is old sphere q[k]
        qinv = np.empty(n, dtype=np.int64)
        qinv[q] = np.arange(n)
        new = _copy(args)
        new[0] = pos[q].copy()
        new[1] = is_base[q].copy()
        new[2] = stable[q].copy()
        new[3] = np.where(sup[q] >= 0, qinv[np.maximum(sup[q], 0)], sup[q])
        new[4] = qinv[scan]
        new[5] = cells.build_cells_in_order(new[0], new[4], gi, gf)
        new[12] = np.zeros(dr.N_COUNTERS, dtype=np.int64)
        r_new = dr.collective_drop(*new)
        assert r_new == r_ref
        assert new[0].tobytes() == ref[0][q].tobytes()
        assert np.array_equal(new[2], ref[2][q])
        back = np.where(new[3] >= 0, q[np.maximum(new[3], 0)], new[3])
        assert np.array_equal(back, ref[3][q])
        assert np.array_equal(new[12], ref[12])


@njit
def _seed_numba(s):
    np.random.seed(s)  # noqa: NPY002 (numba's own generator, which the turns draw from)


class _World:
    """Spheres at ``pos`` on cells of reach ``1 + step + ctol + 1e-9`` and neighbour
    lists on them; turns sphere ``i`` from the cell scan or from its shuffled list."""

    def __init__(self, pos, lx, ly, step=0.3, ctol=1e-6, crit=dr.CRIT_CONE):
        self.pos = np.array(pos, dtype=np.float64)
        self.step, self.ctol, self.crit = step, ctol, crit
        self.rmax = 1.0 + step + ctol + 1e-9
        z = self.pos[:, 2]
        self.gi, self.gf = cells.make_grid(lx, ly, z.min() - 0.5, z.max() + 1.0, self.rmax)
        self.cl = cells.build_cells(self.pos, np.ones(len(self.pos), bool), self.gi, self.gf)
        self.nl = cells.make_lists(self.pos, self.cl, self.rmax, 0.1, 0.3)

    def _ws(self, history):
        ws = dr.make_workspace(len(self.pos), np.zeros(dr.N_COUNTERS, dtype=np.int64))
        if history is not None:
            i, hit, pair = history
            ws.last_hit[i] = hit
            ws.last_pair[i] = pair
        return ws

    def by_scan(self, i, history=None):
        pos = self.pos.copy()
        cl = cells.CellList(*[np.array(x) for x in self.cl])
        ws = self._ws(history)
        _seed_numba(5)
        st = dr.sphere_turn(i, pos, cl, self.step, self.ctol, self.crit, ws)
        return st, pos, ws

    def by_list(self, i, perm, history=None):
        pos = self.pos.copy()
        cl = cells.CellList(*[np.array(x) for x in self.cl])
        ws = self._ws(history)
        x = pos[i]
        nb = cells.list_scan(i, x[0], x[1], x[2], pos, cl, self.nl, self.rmax, ws.ids, ws.dvec)
        p = perm(nb)
        ws.ids[:nb] = ws.ids[:nb][p]
        ws.dvec[:nb] = ws.dvec[:nb][p]
        _seed_numba(5)
        st = dr.turn_of(
            i, nb, pos, cl, self.nl.cxyz, self.nl.stamp, self.step, self.ctol, self.crit, ws
        )
        return st, pos, ws


def _same_turn(a, b):
    (sa, pa, wa), (sb, pb, wb) = a, b
    assert sa == sb
    assert pa.tobytes() == pb.tobytes()
    if sa in (dr.ST_STABLE, dr.ST_STABLE_TRIANGLE):
        assert np.array_equal(wa.sup_out, wb.sup_out)
    assert np.array_equal(wa.last_hit, wb.last_hit)
    assert np.array_equal(wa.last_pair, wb.last_pair)
    assert np.array_equal(wa.counters, wb.counters)


@pytest.mark.parametrize("crit", [dr.CRIT_CONE, dr.CRIT_TRIANGLE], ids=["cone", "triangle"])
def test_turn_on_neighbours_in_any_order_is_the_cell_scan_turn(drop_inputs, crit):
    """`turn_of` given the neighbours in a random order, with their places in the scan
    (`sim.engine.cells.scan_key`), takes the turn of the cell scan's order to the bit:
    every sphere of a packing halfway through a drop and roll (spheres at rest on their
    contacts, others falling or rolling), each with a history (the roll it might have
    come from), in five random orders."""
    rng = np.random.default_rng(17)
    args = _copy(drop_inputs[1])
    args[9] = 6  # rounds: stop halfway
    args[12] = np.zeros(dr.N_COUNTERS, dtype=np.int64)
    dr.collective_drop(*args)
    pos, is_base, step, ctol = args[0], args[1], args[6], args[7]
    lx, ly = args[5].gf[0], args[5].gf[1]
    w = _World(pos, lx, ly, step=step, ctol=ctol, crit=crit)
    statuses = set()
    contacts = []
    for i in np.flatnonzero(~is_base):
        history = None
        x = w.pos[i]
        ids = np.empty(dr.NB_CAP, dtype=np.int64)
        dv = np.empty((dr.NB_CAP, 3))
        nb = cells.list_scan(i, x[0], x[1], x[2], w.pos, w.cl, w.nl, w.rmax, ids, dv)
        if nb >= 3:
            history = (i, int(ids[2]), (int(ids[0]), int(ids[1])))
        ref = w.by_scan(i, history)
        statuses.add(ref[0])
        contacts.append(int(np.sum(np.linalg.norm(dv[: max(nb, 0)], axis=1) - 1.0 <= ctol)))
        for _ in range(5):
            _same_turn(ref, w.by_list(i, rng.permutation, history))
    assert {dr.ST_MOVED, dr.ST_STABLE} <= statuses
    assert np.mean(np.array(contacts) >= 2) > 0.3  # orders of contacts were tested


def _crowded():
    """A sphere touching 12 spheres (the kissing arrangement of a face-centred cubic
    lattice, each pushed out by less than the contact tolerance) above the floor."""
    rng = np.random.default_rng(4)
    c = np.array([4.0, 4.0, 3.0])
    v = np.array(
        [p for p in np.ndindex(3, 3, 3) if sum(abs(np.array(p) - 1)) == 2], dtype=float
    )
    v = (v - 1.0) / math.sqrt(2.0)
    out = c + v * (1.0 + rng.uniform(1e-9, 5e-7, size=(12, 1)))
    return np.vstack([out, c[None, :]])


@pytest.mark.parametrize("order", ["given", "reversed", "random"])
def test_more_contacts_than_kept_are_kept_in_scan_order(order):
    """Of 12 contacts the turn keeps `MAX_CONTACTS` (8), the first 8 of the cell scan's
    order whatever the order the neighbours come in: the same support, to the bit."""
    w = _World(_crowded(), 8.0, 8.0)
    i = len(w.pos) - 1
    rng = np.random.default_rng(8)
    perms = {
        "given": lambda n: np.arange(n),
        "reversed": lambda n: np.arange(n)[::-1],
        "random": rng.permutation,
    }
    ref = w.by_scan(i)
    assert ref[0] == dr.ST_STABLE
    for _ in range(5):
        _same_turn(ref, w.by_list(i, perms[order]))


def _tied_roll(with_c=True, with_d=True):
    """A sphere rolling on two touching spheres whose axis is along x, towards two
    spheres mirror images of each other in the plane of the roll (x = 6 exactly): the
    arc meets both at the same angle, to the bit."""
    z0 = 2.0
    a = [5.5, 6.0, z0]
    b = [6.5, 6.0, z0]
    h = 0.3
    top = [6.0, 6.0 + h, z0 + math.sqrt(0.75 - h * h)]
    # where the roll has turned by 0.1 rad about the axis
    r = math.sqrt(0.75)
    ang = math.atan2(top[2] - z0, top[1] - 6.0) - 0.1
    p = np.array([6.0, 6.0 + r * math.cos(ang), z0 + r * math.sin(ang)])
    t = np.array([0.0, math.sin(ang), -math.cos(ang)])  # direction of motion
    e = 0.625
    lateral = math.sqrt(1.0 - e * e)
    side = t * lateral * 0.8 + np.array([0.0, 0.0, -1.0]) * lateral * 0.6
    c = p + np.array([-e, 0.0, 0.0]) + side
    d = p + np.array([e, 0.0, 0.0]) + side
    d[1:] = c[1:]
    pos = [a, b] + ([list(c)] if with_c else []) + ([list(d)] if with_d else []) + [top]
    return pos


def test_an_exact_tie_of_first_contacts_goes_to_the_earlier_place_in_the_scan():
    """Two spheres met at the same angle (mirror images): the one of the two found first
    in the cell scan stops the roll (recorded as its history), whatever the order of the
    neighbours."""
    only_c = _World(_tied_roll(with_d=False), 12.0, 12.0)
    only_d = _World(_tied_roll(with_c=False), 12.0, 12.0)
    sc, pc, wc = only_c.by_scan(3)
    sd, pd, wd = only_d.by_scan(3)
    assert sc == sd == dr.ST_MOVED
    assert wc.last_hit[3] == 2 and wd.last_hit[3] == 2  # each one alone stops the roll
    assert pc[3].tobytes() == pd[3].tobytes()  # at the same angle, to the bit
    w = _World(_tied_roll(), 12.0, 12.0)
    i = 4
    ref = w.by_scan(i)
    assert ref[2].last_hit[i] in (2, 3)
    for perm in (lambda n: np.arange(n), lambda n: np.arange(n)[::-1]):
        _same_turn(ref, w.by_list(i, perm))
