"""One restructuring cycle (sim.restructure) and its parameters."""

import json

import numpy as np
import pytest

import sim


@pytest.fixture(scope="module")
def dep():
    return sim.deposit(250, lx=6.0, ly=6.0, seed=5)


@pytest.fixture(scope="module")
def cycled(dep):
    p = dep
    infos = []
    for c in range(2):
        p, info = sim.restructure(
            p, sim.RestructureParams(), seed=[1, c], check=True, return_info=True
        )
        infos.append(info)
    return p, infos


def test_cycle_invariants(cycled, dep):
    p, infos = cycled
    rep = sim.check_packing(p)
    assert rep.ok, rep
    assert rep.n_unstable == infos[-1].n_unstable == p.n_unstable
    assert np.array_equal(p.points[p.is_base], dep.points[dep.is_base])
    assert p.n == dep.n
    for info in infos:
        assert info.rounds < sim.RestructureParams().max_rounds
        assert info.mc_sweeps_done == 300
        assert 0.0 < info.mc_acceptance < 1.0
        assert info.t_dilation >= 0 and info.t_compression > 0 and info.t_drop > 0


def test_triplet_contacts_are_contacts(cycled):
    """Every recorded support touches its sphere; contacts outside any triplet are rare
    (ALGORITHMS.md section 5: ~1 %), which makes Z ~ 6 - 2M/N."""
    p, _ = cycled
    pairs = {tuple(x) for x in sim.contacts(p, tol=1e-6)}
    trip = set()
    for i in np.flatnonzero(p.stable & ~p.is_base):
        for j in p.supports[i]:
            if j >= 0:
                trip.add((min(i, j), max(i, j)))
    assert trip <= pairs
    extra = [c for c in pairs - trip if not (p.is_base[c[0]] and p.is_base[c[1]])]
    assert len(extra) / len(pairs) < 0.05


def test_collective_drop_makes_mutual_stabilisations(cycled):
    p, _ = cycled
    # the feasibility study: 0.83-0.87 of spheres in a mutual pair; a sequential
    # deposit has none
    assert sim.mutual_fraction(p) > 0.5


def test_one_at_a_time_makes_fewer_bridges(dep):
    pr = sim.RestructureParams(drop_order="one_at_a_time")
    q = sim.restructure(dep, pr, seed=9, check=True)
    c = sim.restructure(dep, sim.RestructureParams(), seed=9, check=True)
    assert sim.mutual_fraction(q) < sim.mutual_fraction(c) - 0.1


def test_collectivity_turns_per_round(dep):
    """k turns per unstable sphere per round: k = 1 is the default (same packing bit for
    bit), k = 4 is a different, valid drop and roll with fewer rounds (each round moves
    every unstable sphere up to 4 steps)."""
    base = sim.RestructureParams(mc_sweeps=20)
    p1, i1 = sim.restructure(dep, base, seed=3, return_info=True)
    q1 = sim.restructure(dep, sim.RestructureParams(mc_sweeps=20, turns_per_round=1), seed=3)
    assert p1.equals(q1)
    k4 = sim.RestructureParams(mc_sweeps=20, turns_per_round=4)
    p4, i4 = sim.restructure(dep, k4, seed=3, return_info=True, check=True)
    assert not np.array_equal(p4.points, p1.points)
    assert i4.rounds < i1.rounds
    assert sim.RestructureParams.from_dict(k4.to_dict()) == k4


def test_restructure_reproducible_bit_for_bit(dep):
    pr = sim.RestructureParams(amplitude=0.2, mc_sweeps=50)
    a = sim.restructure(dep, pr, seed=123)
    b = sim.restructure(dep, pr, seed=123)
    c = sim.restructure(dep, pr, seed=124)
    assert a.equals(b)
    assert not np.array_equal(a.points, c.points)


def test_cone_criterion_cycle(dep):
    pr = sim.RestructureParams(stability="cone", mc_sweeps=50)
    p = sim.restructure(dep, pr, seed=4)
    assert sim.check_packing(p, criterion="cone").ok


def test_params_roundtrip_and_validation():
    pr = sim.RestructureParams(amplitude=0.15, horizontal_amplitude=0.05, stability="cone")
    d = pr.to_dict()
    assert sim.RestructureParams.from_dict(json.loads(json.dumps(d))) == pr
    assert sim.RestructureParams.from_dict(pr.to_json()) == pr
    assert sim.RestructureParams(amplitude=0.4).horizontal == pytest.approx(0.2)
    for bad, match in [
        (dict(amplitude=-0.1), "amplitude"),
        (dict(amplitude=0.0), "amplitude"),
        (dict(amplitude=10.5), "amplitude"),
        (dict(mc_temperature=0.0), "mc_temperature"),
        (dict(mc_sweeps=1.5), "mc_sweeps"),
        (dict(stability="x"), "stability"),
        (dict(drop_order="x"), "drop_order"),
        (dict(drop_step=2.0), "drop_step"),
        (dict(turns_per_round=0), "turns_per_round"),
        (dict(mc_block=0), "mc_block"),
        (dict(mc_block=True), "mc_block"),
        (dict(mc_tile_sweeps=0), "mc_tile_sweeps"),
        (dict(mc_tile_sweeps=2.5), "mc_tile_sweeps"),
        (dict(mc_tile_size=0), "mc_tile_size"),
        (dict(mc_tile_size=100.0), "mc_tile_size"),
        (dict(turns_per_round=2, drop_order="one_at_a_time"), "turns_per_round"),
    ]:
        with pytest.raises(ValueError, match=match):
            sim.RestructureParams(**bad)
    with pytest.raises(ValueError, match="unknown"):
        sim.RestructureParams.from_dict({"amplitud": 0.3})
    assert sim.RestructureParams(amplitude=sim.engine.MAX_AMPLITUDE).amplitude == 10.0


def _moved(p, i, new_xyz):
    pts = np.array(p.points)
    pts[i] = new_xyz
    return p.replace(points=pts)


@pytest.mark.parametrize("gap", [0.0, 0.3, 0.7])
def test_restructure_refuses_overlapping_input(dep, gap):
    """Coincident spheres (gap 0: a division by zero in the drop and roll) and overlaps
    of 0.7 d and 0.3 d (kept by the MC, which only tests the moved sphere) are refused
    before any work, naming the worst pair and its overlap. Sphere i is put at distance
    ``gap`` from j; for gap <= 0.3 every other sphere is >= 1 - gap from i, so (i, j) is
    the worst pair."""
    i = int(np.flatnonzero(~np.asarray(dep.is_base))[10])
    j = i + 1
    target = np.array(dep.points[j]) + np.array([gap, 0.0, 0.0])
    bad = _moved(dep, i, target)
    with pytest.raises(sim.OverlapError, match="the input packing overlaps") as exc:
        sim.restructure(bad, seed=1)
    assert isinstance(exc.value, ValueError)
    if gap <= 0.3:
        assert f"spheres {min(i, j)} and {max(i, j)}" in str(exc.value)
        assert f"overlap {1.0 - gap:.6g} d" in str(exc.value)


def test_restructure_refuses_sphere_below_floor(dep):
    i = int(np.flatnonzero(~np.asarray(dep.is_base))[3])
    x, y, _ = dep.points[i]
    with pytest.raises(sim.OverlapError, match=f"sphere {i}"):
        sim.restructure(_moved(dep, i, [x, y, 0.2]), seed=1)


def test_restructure_accepts_touching_spheres(dep):
    """Contacts (gap 0 up to round-off) are not overlaps: the deposit's own output,
    full of exact contacts, passes the input check."""
    assert sim.restructure(dep, sim.RestructureParams(mc_sweeps=1), seed=2).n == dep.n


@pytest.mark.slow
def test_physics_of_a_2000_sphere_deposit():
    """After a few cycles: Z near the paper's 4.6 +- 0.1, most spheres in mutual
    stabilisations, Z consistent with 6 - 2 M / N (few contacts outside triplets), no
    unstable sphere. Seed noise at N = 2000: Z +- 0.02, Phi +- 0.003."""
    p = sim.deposit(2000, lx=10.0, ly=10.0, seed=1)
    pr = sim.RestructureParams()
    for c in range(4):
        p, info = sim.restructure(p, pr, seed=[7, c], return_info=True, check=True)
        assert info.n_unstable <= 2
    z = sim.coordination(p)
    n_mob = p.n - p.n_base
    m = len(sim.mutual_pairs(p))
    assert 4.4 < z < 4.8
    assert abs(z - (6 - 2 * m / n_mob)) < 0.15
    assert sim.mutual_fraction(p) > 0.6
    assert 0.50 < sim.volume_fraction(p) < 0.58


def test_threads_do_not_change_a_cycle(dep):
    """A cycle of 250 spheres (the uniform choice of the MC's trial sphere) on one thread
    and on two (a second thread drawing the MC's trials ahead): the same packing and the
    same counts, bit for bit."""
    pr = sim.RestructureParams(mc_sweeps=60)
    a, ia = sim.restructure(dep, pr, seed=3, threads=1, return_info=True)
    b, ib = sim.restructure(dep, pr, seed=3, threads=2, return_info=True)
    assert a.equals(b)
    assert ia.mc_acceptance == ib.mc_acceptance and ia.n_turns == ib.n_turns


def test_seed_forms(dep):
    pr = sim.RestructureParams(mc_sweeps=5)
    ss = np.random.SeedSequence(42)
    a = sim.restructure(dep, pr, seed=ss)
    b = sim.restructure(dep, pr, seed=ss)  # not advanced by use
    assert a.equals(b)
    assert a.equals(sim.restructure(dep, pr, seed=42))
    with pytest.raises(ValueError, match="seed"):
        sim.restructure(dep, pr, seed=None)
