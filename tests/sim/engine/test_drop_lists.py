"""The drop and roll's neighbour lists (sim.engine.cells.NeighbourLists): the same
neighbours, in the same order, as the cell scan, so that the drop and roll gives the same
packing bit for bit whatever the skins (deterministic checks, no statistics)."""

import numpy as np
import pytest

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


def _drop(args, skin, skin_z):
    a = _copy(args)
    counters = np.zeros(dr.N_COUNTERS, dtype=np.int64)
    a[12] = counters
    rounds = dr.collective_drop(*a, skin, skin_z)
    return a[0], a[2], a[3], rounds, counters


@pytest.mark.parametrize(
    "skins",
    [(dr.DROP_SKIN, dr.DROP_SKIN_Z), (0.02, 0.03), (0.6, 1.2)],
    ids=["default", "tiny (re-referenced often)", "wide (long lists)"],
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


def test_list_gather_matches_gather_after_moves():
    """Random small moves of random spheres (re-referencing as the drop and roll does):
    after each batch every sphere's `list_gather` equals its `gather` (ids, displacements
    to the bit, order) and the lists equal the brute-force ones."""
    rng = np.random.default_rng(7)
    p = sim.deposit(300, lx=5.0, ly=5.0, seed=1)
    pos = np.array(p.wrapped_points())
    step, ctol = 0.05, 1e-9
    rmax = 1.0 + step + ctol + 1e-9
    gi, gf = cells.make_grid(p.lx, p.ly, pos[:, 2].min() - 0.5, pos[:, 2].max() + 1.0, rmax)
    cl = cells.build_cells(pos, np.ones(len(pos), dtype=bool), gi, gf)
    nl = cells.make_lists(pos, cl, rmax, 0.1, 0.3)
    ids0 = np.empty(dr.NB_CAP, dtype=np.int64)
    dv0 = np.empty((dr.NB_CAP, 3))
    ids1 = np.empty_like(ids0)
    dv1 = np.empty_like(dv0)
    keys = np.empty_like(ids0)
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
        brute = _brute_lists(nl.ref, gf, nl.par)
        for i in range(len(pos)):
            assert set(nl.lst[i, : nl.cnt[i]]) == brute[i]
            x = pos[i]
            n0 = cells.gather(i, x[0], x[1], x[2], pos, cl, rmax, ids0, dv0, scratch)
            n1 = cells.list_gather(i, x[0], x[1], x[2], pos, cl, nl, rmax, ids1, dv1, keys)
            assert n1 == n0
            assert np.array_equal(ids1[:n1], ids0[:n0])
            assert dv1[:n1].tobytes() == dv0[:n0].tobytes()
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
