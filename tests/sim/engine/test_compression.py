"""The Monte Carlo compression kernel (sim.engine.compression): its neighbour lists
decide which pairs are tested, never the outcome."""

import importlib

import numpy as np
import pytest

import sim
from sim.engine.cells import make_grid

comp = importlib.import_module("sim.engine.compression")


@pytest.fixture(scope="module")
def dilated():
    p = sim.deposit(300, lx=6.0, ly=6.0, seed=3)
    pos = p.wrapped_points()
    base = np.asarray(p.is_base)
    mobile = np.flatnonzero(~base).astype(np.int64)
    zb = pos[base, 2].max()
    pos[mobile, 2] = zb + 1.3 * (pos[mobile, 2] - zb)
    return pos, mobile


def _run(
    pos, mobile, *, skin, delta=0.1, list_start=comp.MC_LIST_START, sweeps=40, lead=comp.MC_LEAD
):
    q = pos.copy()
    gi, gf = make_grid(6.0, 6.0, q[:, 2].min() - 0.5, q[:, 2].max() + 1.0, 1.0 + skin + 1e-9)
    args = (q, mobile, gi, gf, delta, 0.02, sweeps, 0, 0.0, 7, skin, list_start)
    return q, comp.mc_compress(*args, lead=lead)


def _min_distance(q):
    d = q[:, None, :] - q[None, :, :]
    d[..., :2] -= 6.0 * np.round(d[..., :2] / 6.0)
    r = np.sqrt((d**2).sum(-1))
    r[np.diag_indices(len(q))] = np.inf
    return r.min()


@pytest.mark.parametrize("delta", [0.1, 0.6])
def test_result_does_not_depend_on_the_lists(dilated, delta):
    """Skins 0.1 and 0.6 (many and few re-references; with delta = 0.6 most trials are
    longer than skin / 2 and go through the reference-cell test), lists that start
    with room for 2 neighbours (grown many times) and references put at other depths
    below the spheres (leads 0 and 0.99 of skin / 2, against the default `MC_LEAD`; at
    0.99 a trial just after a re-reference often leaves the sphere's skin / 2 and goes
    through the reference-cell test) give the same accepted moves, bit for bit, and a
    packing without overlaps (beyond the 1e-9 d round-off that the deposit's exact
    contacts carry)."""
    pos, mobile = dilated
    ref, out = _run(pos, mobile, skin=0.4, delta=delta)
    assert out[0] > 0
    kws = [dict(skin=0.1), dict(skin=0.6), dict(skin=0.4, list_start=2)]
    kws += [dict(skin=0.4, lead=0.0), dict(skin=0.4, lead=0.99), dict(skin=0.1, lead=0.99)]
    for kw in kws:
        q, o = _run(pos, mobile, delta=delta, **kw)
        assert o[:3] == out[:3], kw
        assert np.array_equal(q, ref), kw
    assert _min_distance(ref) >= 1.0 - 1e-9
    assert ref[:, 2].min() >= 0.5


def test_list_capacity_bound():
    """((3 + s) / (1 - s))^3 + 1: at s = 0.4, (3.4 / 0.6)^3 = 181.96 -> 182 (references
    >= 0.6 apart)."""
    assert comp.list_capacity(0.4) == 182


def _run_block(pos, mobile, block, seed=7, sweeps=40, skin=0.4):
    q = pos.copy()
    gi, gf = make_grid(6.0, 6.0, q[:, 2].min() - 0.5, q[:, 2].max() + 1.0, 1.0 + skin + 1e-9)
    out = comp.mc_compress(q, mobile, gi, gf, 0.1, 0.02, sweeps, 0, 0.0, seed, skin, block=block)
    return q, out


def test_one_block_is_the_uniform_choice(dilated):
    """With at least as many spheres per block as mobile spheres, the trials and the
    stream are those of a uniform choice among all of them, bit for bit."""
    pos, mobile = dilated
    ref, out = _run_block(pos, mobile, None)
    for block in (mobile.size, mobile.size + 1, 10**9):
        q, o = _run_block(pos, mobile, block)
        assert o == out and np.array_equal(q, ref), block


def _floor_heights(block, seeds):
    """Heights above the floor of 20 spheres in a 30 x 30 d cell at T = 0.1 (dilute: a
    sphere has ~0.07 others within 1 d laterally), sampled after every 30 sweeps."""
    rng = np.random.default_rng(0)
    n = 20
    pos = np.column_stack([rng.uniform(0, 30, n), rng.uniform(0, 30, n), np.full(n, 0.6)])
    mobile = np.arange(n, dtype=np.int64)
    gi, gf = make_grid(30.0, 30.0, 0.0, 3.0, 1.4 + 1e-9)
    # spread them out first: no two within 1 d
    while True:
        d = pos[:, None, :2] - pos[None, :, :2]
        r = np.sqrt((d**2).sum(-1)) + np.eye(n) * 9
        if r.min() > 1.2:
            break
        pos[np.argmin(r.min(axis=1)), :2] = rng.uniform(0, 30, 2)
    z = []
    for s in seeds:
        comp.mc_compress(pos, mobile, gi, gf, 0.3, 0.1, 30, 0, 0.0, s, 0.4, block=block)
        z.append(pos[:, 2] - 0.5)
    return np.concatenate(z[20:])


def test_tiles_sample_the_boltzmann_law():
    """Checkerboard tiles (`sim.engine.domains`) sample the Boltzmann law of gravity as
    the uniform choice does: heights of nearly free spheres above the floor are
    exponential with mean T = 0.1. 380 samples of 20 spheres (every 30 sweeps of moves
    of side 0.3, after 600 sweeps of burn-in): the mean is within 4 standard errors
    (T / sqrt(7600): the lag-1 correlation of the samples is ~0.07 at this spacing, 0.33
    at 10 sweeps) of T, with ``block = 3`` (4 x 4 tiles of 5-6 columns: the trials lost
    at their boundaries do not bias the law) as with the uniform choice, and the two
    agree within 4 standard errors of their difference."""
    assert importlib.import_module("sim.engine.domains").tile_layout(
        np.array([21, 21, 3]), 20, 3
    ) == (4, 4, 1)
    seeds = list(range(400))
    zu = _floor_heights(None, seeds)
    zb = _floor_heights(3, seeds)
    se = 0.1 / np.sqrt(zu.size)
    assert abs(zu.mean() - 0.1) < 4 * se, zu.mean()
    assert abs(zb.mean() - 0.1) < 4 * se, zb.mean()
    assert abs(zu.mean() - zb.mean()) < 4 * np.sqrt(2) * se


@pytest.mark.parametrize("lead", [0.0, comp.MC_LEAD])
def test_rereferences_keep_the_lists_exact(dilated, lead):
    """Random moves of random spheres, each re-referenced as the kernel does: every
    reference starts and is put exactly ``lead skin / 2`` below its sphere, straight
    under it, and afterwards every list holds exactly the mobile or base spheres whose
    references lie within ``1 + skin`` (minimum image), and the lists of mobile pairs
    are symmetric."""
    pos, mobile = dilated
    skin = 0.4
    lead_z = lead * 0.5 * skin
    gi, gf = make_grid(6.0, 6.0, pos[:, 2].min() - 0.5, pos[:, 2].max() + 1.0, 1.0 + skin + 1e-9)
    W, rcl, is_mobile, nbl = comp.work_arrays(pos.copy(), mobile, gi, gf, skin, 63, lead_z)
    assert np.array_equal(W[:, 3:5], pos[:, :2]) and np.array_equal(W[:, 5], pos[:, 2] - lead_z)
    cells = np.empty(27, dtype=np.int64)
    rng = np.random.default_rng(5)
    for i in rng.choice(mobile, size=600):
        W[i, :3] += rng.uniform(-0.2, 0.2, size=3) * [1.0, 1.0, 0.5]
        W[i, :2] %= 6.0
        W[i, 2] = max(W[i, 2], 0.5)
        assert comp._rereference(i, W, rcl, is_mobile, nbl, cells, 1.0 + skin, lead_z)
        assert np.array_equal(W[i, 3:6], W[i, :3] - [0.0, 0.0, lead_z])
    ref = W[:, 3:6]
    d = ref[:, None, :] - ref[None, :, :]
    d[..., :2] -= 6.0 * np.round(d[..., :2] / 6.0)
    near = (d**2).sum(-1) < (1.0 + skin) ** 2
    np.fill_diagonal(near, False)
    for i in mobile:
        got = set(nbl[i, 1 : nbl[i, 0] + 1].tolist())
        assert got == set(np.flatnonzero(near[i]).tolist()), i
        assert all(i in set(nbl[j, 1 : nbl[j, 0] + 1].tolist()) for j in got if is_mobile[j])


def test_the_lead_saves_rereferences(dilated):
    """The compression moves spheres down: with the references put `MC_LEAD` of skin / 2
    below them, the 40 sweeps of the dilated packing re-reference fewer spheres than
    with references at the spheres (lead 0), for the same moves (measured: 260 -> 131,
    and 21 086 -> 13 760 in the MC of a 2200-sphere cycle). A lead of 0.99 puts a
    freshly re-referenced sphere at the top of its skin / 2, so that a rise of its next
    trial leaves it and re-references it again: more than the default (measured: 635)."""
    pos, mobile = dilated
    _, o0 = _run(pos, mobile, skin=0.4, lead=0.0)
    _, o1 = _run(pos, mobile, skin=0.4)
    _, o2 = _run(pos, mobile, skin=0.4, lead=0.99)
    assert o0[:3] == o1[:3] == o2[:3]
    print("re-references, leads 0, default, 0.99:", o0[3], o1[3], o2[3])
    assert o1[3] < 0.85 * o0[3]
    assert o2[3] > o1[3]


@pytest.mark.parametrize("lead", [-0.1, 1.0, 2, float("nan"), True, "0.5"])
def test_lead_is_validated(dilated, lead):
    pos, mobile = dilated
    with pytest.raises(ValueError, match="lead"):
        _run(pos, mobile, skin=0.4, lead=lead)


def test_metropolis_bounds_decide_as_exp():
    """`metropolis_rejects(u, x)` takes the decision ``u >= exp(-x)`` by polynomial bounds
    where they settle it: it must agree with ``math.exp`` everywhere, above all at the
    threshold itself, where a bound that is wrong by a few ulp (or a wrong coefficient,
    which makes a bound cross ``exp(-x)``) flips the decision. Checked on the rises of
    the MC (x = dz / T up to 2.5 at T = 0.02, delta = 0.1) and beyond (tiny and huge x),
    with u random, u = exp(-x) exactly and its neighbouring floats on both sides, and
    u = 0."""
    import math

    rng = np.random.default_rng(11)
    xs = np.concatenate(
        [
            rng.uniform(0.0, 2.5, 20000),
            10.0 ** rng.uniform(-17, 0, 5000),
            10.0 ** rng.uniform(0, 3, 2000),
            [5e-324, 1e-300, 1e-16, 1e-8, 1.0, 2.5, 745.0, 800.0, 1e300],
        ]
    )
    checked = 0
    for x in xs:
        e = math.exp(-x)
        us = [rng.uniform(), e, np.nextafter(e, 0.0), np.nextafter(e, 1.0), 0.0]
        us += [np.nextafter(us[2], 0.0), np.nextafter(us[3], 1.0)]
        for u in us:
            if u >= 1.0:
                continue
            assert comp.metropolis_rejects(float(u), float(x)) == (u >= e), (u, x)
            checked += 1
    assert checked > 150000


@pytest.mark.parametrize(
    "sweeps, window, per_block",
    [(300, 0, 29), (300, 0, 1), (7, 0, 8), (40, 10, 29), (45, 20, 4), (1, 5, 64), (64, 3, 64)],
)
def test_blocks_drawn_ahead(sweeps, window, per_block):
    """The blocks of trials drawn ahead: 1, 2, 4, ... sweeps up to ``per_block``, all
    the sweeps in all, none across the end of an early-stop window."""
    blocks = comp.ahead_blocks(sweeps, window, per_block)
    assert sum(blocks) == sweeps and min(blocks) >= 1 and max(blocks) <= per_block
    assert blocks[0] == 1
    ends = np.cumsum(blocks)
    if window > 0:
        starts = ends - np.array(blocks)
        assert np.all(starts // window == (ends - 1) // window)
    else:
        for a, b in zip(blocks[:-2], blocks[1:-1], strict=True):
            assert b == min(2 * a, per_block)


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"list_start": 2},
        {"delta": 0.6},
        {"skin": 0.1, "sweeps": 25},
        {"window": 5, "tol": 1e9, "sweeps": 40},
        {"window": 4, "tol": -1e9, "sweeps": 13},
        {"temp": 1e-4},
    ],
)
def test_trials_drawn_ahead_are_the_same_chain(dilated, monkeypatch, kw):
    """With two threads, one draws the trials of the next block of sweeps and applies
    the Metropolis test while the other runs the geometry of the current one: the
    moves, counts and re-references of one thread, bit for bit. Lists grown from 2
    entries, long trials through the reference-cell test, a narrow skin, an early stop
    in the middle of the run (tol huge: stops at the first window, sweeps_done 5) and
    windows that never stop it, almost every rise rejected (T = 1e-4); blocks of at most
    5 sweeps (`AHEAD_TRIALS`) so that the 40-sweep runs use both buffers many times."""
    pos, mobile = dilated
    monkeypatch.setattr(comp, "AHEAD_TRIALS", 5 * mobile.size)
    kw = {"skin": 0.4, "delta": 0.1, "temp": 0.02, "sweeps": 40, "window": 0, "tol": 0.0, **kw}
    skin = kw.pop("skin")
    gi, gf = make_grid(6.0, 6.0, pos[:, 2].min() - 0.5, pos[:, 2].max() + 1.0, 1.0 + skin + 1e-9)
    runs = []
    for threads in (1, 2):
        q = pos.copy()
        args = (q, mobile, gi, gf, kw["delta"], kw["temp"], kw["sweeps"], kw["window"])
        out = comp.mc_compress(
            *args, kw["tol"], 7, skin, kw.get("list_start", comp.MC_LIST_START), threads=threads
        )
        runs.append((q, out))
    (q1, o1), (q2, o2) = runs
    assert o1 == o2 and np.array_equal(q1, q2), (o1, o2)
    assert o1[0] > 0 and o1[1] == o1[2] * mobile.size
    if kw["window"] and kw["tol"] > 0:
        assert o1[2] == kw["window"]
    else:
        assert o1[2] == kw["sweeps"]


def test_trials_drawn_ahead_report_overlapping_spheres():
    """Spheres that overlap, 2000 in a 6 x 6 x 1.5 d slab (~430 references within 1.4 d
    of each, more than the 182 a list of skin 0.4 can hold), give accepted = -1 on two
    threads as on one."""
    rng = np.random.default_rng(3)
    n = 2000
    pos = np.column_stack([rng.uniform(0, 6, n), rng.uniform(0, 6, n), rng.uniform(0.5, 2.0, n)])
    mobile = np.arange(n, dtype=np.int64)
    gi, gf = make_grid(6.0, 6.0, 0.0, 3.0, 1.4 + 1e-9)
    for threads in (1, 2):
        args = (pos.copy(), mobile, gi, gf, 0.1, 0.02, 3, 0, 0.0, 1, 0.4)
        assert comp.mc_compress(*args, threads=threads)[0] == -1, threads
