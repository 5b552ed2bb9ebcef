"""Checkerboard domains of the MC compression (sim.engine.domains): the tiling, the
independence of the result from the thread count, hard spheres kept, and the trials
lost at tile boundaries."""

import importlib
import itertools

import numpy as np
import pytest

from sim.engine.cells import make_grid

comp = importlib.import_module("sim.engine.compression")
dom = importlib.import_module("sim.engine.domains")

SIDE = 31.2


def _lattice(per_side, layers, side, seed):
    """Spheres on a simple cubic lattice of spacing 1.3 d (``per_side`` x ``per_side`` x
    ``layers``) filling a cell of side ``side`` (1.3 ``per_side``), each displaced by up to 0.05 d
    per axis (so no two are closer than 1.13 d), all mobile, on the MC's grid of skin
    0.4: ``(pos, mobile, gi, gf, skin)``."""
    rng = np.random.default_rng(seed)
    g = np.arange(per_side) * 1.3 + 0.65
    lat = np.array(list(itertools.product(g, g, 0.65 + np.arange(layers) * 1.3)))
    pos = lat + rng.uniform(-0.05, 0.05, lat.shape)
    mobile = np.arange(len(pos), dtype=np.int64)
    skin = 0.4
    gi, gf = make_grid(side, side, 0.0, pos[:, 2].max() + 1.0, 1.0 + skin + 1e-9)
    return pos, mobile, gi, gf, skin


@pytest.fixture(scope="module")
def gas():
    """4608 spheres on a lattice of 24 x 24 x 8 (`_lattice`) in a 31.2 d cell, falling
    under gravity at T = 0.02 during the MC: many accepted moves, list and cell
    changes, on a 22 x 22 column grid cut into 4 x 4 tiles by ``block = 300``."""
    return _lattice(24, 8, SIDE, 5)


def _run(
    gas, threads, block=300, sweeps=20, seed=9, delta=0.1, tile_sweeps=1, window=0, **kw
):
    pos, mobile, gi, gf, skin = gas
    q = pos.copy()
    out = comp.mc_compress(
        q,
        mobile,
        gi,
        gf,
        delta,
        0.02,
        sweeps,
        window,
        0.0 if window == 0 else 1e9,
        seed,
        skin,
        block=block,
        threads=threads,
        tile_sweeps=tile_sweeps,
        **kw,
    )
    return q, out


def _min_distance(q, side):
    from scipy.spatial import cKDTree

    t = cKDTree(
        np.column_stack([q[:, 0] % side, q[:, 1] % side, q[:, 2]]), boxsize=[side, side, 1e9]
    )
    d, _ = t.query(q, k=2)
    return d[:, 1].min()


@pytest.mark.parametrize("ncells", range(1, 60))
def test_tiles_per_side(ncells):
    """One tile, or an even number of tiles at least MIN_TILE_CELLS wide, whatever the
    requested width; the fewest such count whose tiles are at most the requested width
    (when MIN_TILE_CELLS allows, else the most it allows)."""
    for want in (1.0, 3.0, 4.0, 7.5, 13.0, 14.5, 100.0):
        t = dom.tiles_per_side(ncells, want)
        assert t == 1 or (t % 2 == 0 and ncells // t >= dom.MIN_TILE_CELLS), (ncells, want, t)
        allowed = [1] + [k for k in range(2, ncells + 1, 2) if ncells // k >= dom.MIN_TILE_CELLS]
        narrow = [k for k in allowed if ncells / k <= want]
        assert t == (min(narrow) if narrow else max(allowed)), (ncells, want, t)
    assert dom.tiles_per_side(ncells, 10 * ncells) == 1
    assert dom.tiles_per_side(ncells, ncells) == 1


def test_colours_separate_tiles():
    """Two tiles of one colour are at least one tile apart in x, in y or in z (slabs;
    periodically, as the tilings shift cyclically), so that their trials never touch the
    same spheres; every tile has one colour; with one slab (tz = 1) the colours and
    labels are those of the column tiles alone."""
    cases = ((4, 4, 1), (6, 2, 1), (2, 8, 1), (1, 4, 1), (4, 1, 1), (2, 2, 1))
    cases += ((1, 1, 4), (1, 1, 6), (1, 1, 2), (2, 2, 2))
    for tx, ty, tz in cases:
        colours = dom._colours(tx, ty, tz)
        assert sorted(colours.ravel()) == list(range(tx * ty * tz))
        for row in colours:
            for a, b in itertools.combinations(row, 2):
                (ax, ay, az), (bx, by, bz) = (
                    (t // tz // ty, t // tz % ty, t % tz) for t in (a, b)
                )
                dx = min((ax - bx) % tx, (bx - ax) % tx)
                dy = min((ay - by) % ty, (by - ay) % ty)
                dz = min((az - bz) % tz, (bz - az) % tz)
                assert dx >= 2 or dy >= 2 or dz >= 2, (tx, ty, tz, a, b)
    assert np.array_equal(dom._colours(4, 2, 1), [[0, 4], [1, 5], [2, 6], [3, 7]])


@pytest.mark.parametrize("tile_sweeps", [1, 3])
def test_result_does_not_depend_on_the_thread_count(gas, tile_sweeps):
    """One thread and two give the same moves, bit for bit, as does a second run with
    the same seed; another seed gives another result; no overlaps, no centre under the
    floor; every trial of every sweep counted (one per mobile sphere), also when the
    tiling holds for 3 sweeps (20 = 6 x 3 + 2: the last tiling is cut short)."""
    pos, mobile, gi, gf, _ = gas
    assert dom.tile_layout(gi, mobile.size, 300) == (4, 4, 1)
    q1, o1 = _run(gas, 1, tile_sweeps=tile_sweeps)
    q2, o2 = _run(gas, 2, tile_sweeps=tile_sweeps)
    q3, o3 = _run(gas, 2, tile_sweeps=tile_sweeps)
    assert o1 == o2 == o3 and np.array_equal(q1, q2) and np.array_equal(q1, q3)
    acc, tried, done, rerefs, boundary = o1
    assert tried == 20 * mobile.size and done == 20 and acc > 0.3 * tried and rerefs > 0
    assert 0 < boundary < 0.02 * tried
    assert _min_distance(q1, SIDE) >= 1.0 - 1e-12 and q1[:, 2].min() >= 0.5
    q4, o4 = _run(gas, 1, seed=10, tile_sweeps=tile_sweeps)
    assert not np.array_equal(q4, q1)


def test_sweeps_per_tiling_change_the_trials_not_their_number(gas):
    """Three sweeps per tiling make other trials than one (the tiling is drawn less
    often) but as many, and the early stop is tested after a whole window (here 7
    sweeps, with tilings of 3: 3 + 3 + 1), the same sweep as with one: a tolerance no
    window can meet stops after the first."""
    pos, mobile, gi, gf, _ = gas
    q1, o1 = _run(gas, 1)
    q3, o3 = _run(gas, 1, tile_sweeps=3)
    assert o3[1] == o1[1] and not np.array_equal(q1, q3)
    for k in (1, 3, 10):
        _, o = _run(gas, 1, tile_sweeps=k, window=7)
        assert o[2] == 7 and o[1] == 7 * mobile.size, (k, o)


def test_sweeps_per_tiling_are_validated_and_unused_without_tiles(gas):
    """``tile_sweeps`` must be an integer >= 1; without tiles (the uniform choice) it
    changes nothing, bit for bit."""
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ValueError, match="tile_sweeps"):
            _run(gas, 1, tile_sweeps=bad)
    q1, o1 = _run(gas, 1, block=None, sweeps=3)
    q5, o5 = _run(gas, 1, block=None, sweeps=3, tile_sweeps=5)
    assert o1 == o5 and np.array_equal(q1, q5)


def test_tile_size_caps_the_tiles_below_the_block(gas):
    """``tile_size`` sizes the tiles at most about ``min(block, tile_size)`` spheres:
    with ``block = 4000`` (fewer than the 4608 spheres: tiles, 2 x 2 by the block alone)
    and ``tile_size = 300``, the run is the one of ``block = 300`` bit for bit (4 x 4
    tiles); a ``tile_size`` above the block changes nothing; with ``block`` at least the
    mobile count (the uniform choice) it is not used at all. ``tile_size = 1500`` gives
    other tiles (2 x 2) and other trials, as many. Bad values are refused by name."""
    pos, mobile, gi, gf, _ = gas
    q300, o300 = _run(gas, 1)
    assert dom.tile_layout(gi, mobile.size, 300) == (4, 4, 1)
    q, o = _run(gas, 1, block=4000, tile_size=300)
    assert o == o300 and np.array_equal(q, q300)
    q, o = _run(gas, 1, block=300, tile_size=5000)
    assert o == o300 and np.array_equal(q, q300)
    qu, ou = _run(gas, 1, block=None, sweeps=3)
    q, o = _run(gas, 1, block=mobile.size, sweeps=3, tile_size=300)
    assert o == ou and np.array_equal(q, qu) and o[4] == 0
    q, o = _run(gas, 1, block=4000, tile_size=1500)  # other tiles: 2 x 2
    assert dom.tile_layout(gi, mobile.size, 1500) == (2, 2, 1)
    assert o[1] == o300[1] and not np.array_equal(q, q300)
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="tile_size"):
            _run(gas, 1, tile_size=bad)


def test_result_does_not_depend_on_the_numbering(gas):
    """The spheres stored in another order (as `sim.restructure` sorts them by tile for
    memory locality) make the same moves, sphere for sphere, bit for bit: the trial
    sphere is drawn from its tile's spheres in the order of ``mobile``."""
    pos, mobile, gi, gf, skin = gas
    q1, o1 = _run(gas, 2)
    perm = np.random.default_rng(1).permutation(len(pos))
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.size)
    q = pos[perm]
    o = comp.mc_compress(q, inv[mobile], gi, gf, 0.1, 0.02, 20, 0, 0.0, 9, skin, block=300)
    assert o[:3] == o1[:3] and o[4] == o1[4]
    assert np.array_equal(q[inv], q1)


def test_the_lists_never_decide(gas):
    """Other list skins (other references, lists and re-references), lists that start
    with room for 2 neighbours (full at once: the stage runs again with longer lists,
    until 47) and references put at other depths below the spheres (leads 0 and 0.99 of
    skin / 2, against the default) give the same moves: the lists decide which pairs are
    tested, never the outcome."""
    pos, mobile, gi, gf, _ = gas
    q1, o1 = _run(gas, 1)
    cases = [(0.1, comp.MC_LIST_START, comp.MC_LEAD), (0.25, comp.MC_LIST_START, 0.0)]
    cases += [(0.4, 2, comp.MC_LEAD), (0.4, comp.MC_LIST_START, 0.0)]
    cases += [(0.4, comp.MC_LIST_START, 0.99), (0.1, comp.MC_LIST_START, 0.99)]
    for skin, start, lead in cases:
        q = pos.copy()
        o = comp.mc_compress(
            q,
            mobile,
            gi,
            gf,
            0.1,
            0.02,
            20,
            0,
            0.0,
            9,
            skin,
            start,
            block=300,
            threads=2,
            lead=lead,
        )
        assert o[:3] == o1[:3] and o[4] == o1[4] and np.array_equal(q, q1), (skin, start, lead)


def _dilute(n, side, z_span, seed):
    """``n`` spheres at random in a ``side`` x ``side`` d cell, evenly spread over
    ``z_span`` d from 10 d above the floor, on a grid of 1.4 d cells up to 61 d."""
    rng = np.random.default_rng(seed)
    z = 10 + z_span * np.arange(n) / n
    pos = np.column_stack([rng.uniform(0, side, n), rng.uniform(0, side, n), z])
    gi, gf = make_grid(side, side, 0.0, 61.0, 1.4 + 1e-9)
    return pos, np.arange(n, dtype=np.int64), gi, gf


def _assert_losses(pos, mobile, gi, gf, p):
    """Ten runs of 100 sweeps at T = 1000, delta = 1, block = 20: every trial counted,
    and the mean count of trials lost at tile faces within 4 standard errors (their
    spread / sqrt(10)) of ``p`` times the trials."""
    runs = [
        comp.mc_compress(pos.copy(), mobile, gi, gf, 1.0, 1000.0, 100, 0, 0.0, s, 0.4, block=20)
        for s in range(10)
    ]
    tried = runs[0][1]
    assert all(o[1] == tried == 100 * mobile.size for o in runs)
    counts = np.array([o[4] for o in runs], dtype=float)
    expected = tried * p
    se = counts.std(ddof=1) / np.sqrt(counts.size)
    assert abs(counts.mean() - expected) < 4 * se, (counts, expected, se)


def test_boundary_losses_follow_the_tile_widths():
    """500 spheres at random in a 31.2 x 31.2 d cell, 10-60 d above the floor (dilute:
    fraction 0.013), T = 1000 (a rise is rejected with probability ~delta / 8T = 1e-4),
    moves of side delta = 1 (so positions within a column are soon uniform): a trial
    leaves a tile of widths Lx, Ly with probability ``1 - (1 - q / Lx)(1 - q / Ly)``,
    ``q = E|dx| = delta / 4``. Tiles of 6, 5, 6, 5 columns of 31.2 / 22 d in each
    direction, a sphere in each with probability proportional to its area. Ten runs of
    100 sweeps (~3150 expected each; their spread, ~2 binomial standard errors, also
    holds the fluctuations of where the spheres sit): the mean count is within 4
    standard errors (spread / sqrt(10)) of the expectation."""
    side = SIDE
    pos, mobile, gi, gf = _dilute(500, side, 50.0, 2)
    assert dom.tile_layout(gi, mobile.size, 20) == (4, 4, 1)
    cols = np.bincount(dom._column_tiles(int(gi[0]), 4))
    assert list(cols) == [6, 5, 6, 5]
    widths = cols * gf[3]
    q = 1.0 / 4.0
    lx, ly = np.meshgrid(widths, widths)
    p = np.sum(lx * ly / side**2 * (1 - (1 - q / lx) * (1 - q / ly)))
    _assert_losses(pos, mobile, gi, gf, p)


def test_one_tile_is_the_uniform_choice(gas):
    """A box too narrow for two tiles per side (7.8 d: 5 columns, and a tile needs 4)
    and too low for two slabs (the gas's lowest 6 layers: 6 cell layers, and a slab
    needs 4) gives the uniform choice among all spheres whatever the block, bit for bit
    (and no boundary); so does a block of all the mobile spheres. With fewer, the 22 x
    22 columns of the gas are cut into tiles: here 2 x 2, each at most the block."""
    pos, mobile, gi, gf, skin = gas
    narrow = pos[(pos[:, 0] < 7.8) & (pos[:, 1] < 7.8) & (pos[:, 2] < 7.5)]
    m = np.arange(len(narrow), dtype=np.int64)
    gi_n, gf_n = make_grid(7.8, 7.8, 0.0, narrow[:, 2].max() + 1.0, 1.0 + skin + 1e-9)
    assert int(gi_n[0]) == 5 and int(gi_n[2]) < 2 * dom.MIN_TILE_CELLS
    assert dom.tile_layout(gi_n, m.size, 10) == (1, 1, 1)
    runs = []
    for block in (None, 10):
        q = narrow.copy()
        o = comp.mc_compress(q, m, gi_n, gf_n, 0.1, 0.02, 20, 0, 0.0, 9, skin, block=block)
        runs.append((q, o))
    assert runs[0][1] == runs[1][1] and runs[1][1][4] == 0
    assert np.array_equal(runs[0][0], runs[1][0])
    assert dom.tile_layout(gi, mobile.size, mobile.size) == (1, 1, 1)
    assert dom.tile_layout(gi, mobile.size, mobile.size - 1) == (2, 2, 1)


def test_tiles_refuse_the_legacy_stream_and_bad_threads(gas):
    pos, mobile, gi, gf, skin = gas
    with pytest.raises(ValueError, match="xoshiro"):
        comp.mc_compress(
            pos.copy(),
            mobile,
            gi,
            gf,
            0.1,
            0.02,
            1,
            0,
            0.0,
            1,
            skin,
            generator="mt19937",
            block=300,
        )
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="threads"):
            comp.mc_compress(
                pos.copy(), mobile, gi, gf, 0.1, 0.02, 1, 0, 0.0, 1, skin, block=300, threads=bad
            )


@pytest.fixture(scope="module")
def column():
    """A tall narrow column: 1440 spheres on a simple cubic lattice of spacing 1.3 d (6 x
    6 x 40) in a 7.8 d cell (5 columns of MC cells a side, too few for tiles), each
    displaced by up to 0.05 d per axis, falling under gravity at T = 0.02 during the MC;
    ``block = 100`` cuts its 38 cell layers into 8 slabs (4 or 5 layers each)."""
    return _lattice(6, 40, 7.8, 6)


@pytest.mark.parametrize("tile_sweeps", [1, 3])
def test_slabs_do_not_depend_on_the_thread_count(column, tile_sweeps):
    """In a box too narrow for tiles, slabs of whole cell layers: 1 x 1 x 8 tiles, two
    colours of four slabs each. One thread and two give the same moves, bit for bit,
    as does a second run; another seed another result; other moves than the uniform
    choice, as many trials; no overlaps, no centre under the floor, and trials lost at
    the slabs' faces (the uniform choice loses none)."""
    pos, mobile, gi, gf, skin = column
    assert int(gi[0]) == int(gi[1]) == 5 and int(gi[2]) == 38
    assert dom.tile_layout(gi, mobile.size, 100) == (1, 1, 8)
    assert dom._colours(1, 1, 8).shape == (2, 4)
    q1, o1 = _run(column, 1, block=100, tile_sweeps=tile_sweeps)
    q2, o2 = _run(column, 2, block=100, tile_sweeps=tile_sweeps)
    q3, o3 = _run(column, 2, block=100, tile_sweeps=tile_sweeps)
    assert o1 == o2 == o3 and np.array_equal(q1, q2) and np.array_equal(q1, q3)
    acc, tried, done, rerefs, boundary = o1
    assert tried == 20 * mobile.size and done == 20 and acc > 0.3 * tried and rerefs > 0
    assert 0 < boundary < 0.02 * tried
    assert _min_distance(q1, 7.8) >= 1.0 - 1e-12 and q1[:, 2].min() >= 0.5
    q4, _ = _run(column, 1, block=100, seed=10, tile_sweeps=tile_sweeps)
    assert not np.array_equal(q4, q1)
    qu, ou = _run(column, 1, block=None)
    assert ou[1] == tried and ou[4] == 0 and not np.array_equal(qu, q1)


def test_slab_losses_follow_the_layer_count():
    """100 spheres at random in a 7.8 x 7.8 d cell (too narrow for tiles), 10-55 d above
    the floor (dilute), T = 1000, moves of side delta = 1, one sweep per tiling: slabs
    of whole layers of a 44-layer grid (H = 61.6 d) shifted at random every sweep put each
    of the tz slab faces at each of the nz layer faces with probability 1 / nz, so a
    trial of a sphere far from the grid's bottom and top crosses one with probability
    ``tz E|dz| / H`` (``E|dz| = delta / 4``), whatever the slabs' thicknesses. Ten runs
    of 100 sweeps (~250 losses expected each): the mean count is within 4 standard
    errors (their spread / sqrt(10)) of the expectation."""
    pos, mobile, gi, gf = _dilute(100, 7.8, 45.0, 3)
    assert int(gi[2]) == 44
    assert dom.tile_layout(gi, mobile.size, 20) == (1, 1, 6)
    _assert_losses(pos, mobile, gi, gf, 6 * 0.25 / (gi[2] * gf[5]))
