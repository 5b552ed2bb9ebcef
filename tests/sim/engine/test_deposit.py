"""Sequential deposit on a rough base (sim.deposit)."""

import numpy as np
import pytest

import sim


@pytest.fixture(scope="module")
def dep():
    return sim.deposit(250, lx=6.0, ly=6.0, seed=11, check=True)


def test_deposit_invariants(dep):
    rep = sim.check_packing(dep)
    assert rep.ok, rep
    assert rep.n_unstable == 0
    assert dep.n - dep.n_base == 250
    assert dep.n_base > 0
    assert np.all(dep.points[dep.is_base, 2] == 0.5)
    assert np.all(dep.supports[dep.is_base] == sim.NO_SUPPORT)
    # the cone (force-balance) rule also holds for every recorded triplet
    assert sim.check_packing(dep, criterion="cone").ok


def test_base_is_random_sequential_adsorption(dep):
    b = dep.points[dep.is_base]
    d = dep.minimum_image(b[:, None, :] - b[None, :, :])
    dist = np.linalg.norm(d, axis=-1) + 2 * np.eye(len(b))
    assert dist.min() >= 1.0
    coverage = len(b) * np.pi / 4 / (dep.lx * dep.ly)
    # RSA target 0.5 (rounded to whole spheres); a small cell may jam slightly below it
    assert 0.45 <= coverage <= 0.5 + np.pi / 4 / (dep.lx * dep.ly)


def test_sequential_deposit_has_no_mutual_stabilisation(dep):
    assert len(sim.mutual_pairs(dep)) == 0
    assert sim.mutual_fraction(dep) == 0.0
    # every support of sphere i was deposited before i (or is base/floor)
    mob = np.flatnonzero(~dep.is_base)
    sup = dep.supports[mob]
    assert np.all((sup < mob[:, None]) | (sup < 0))


def test_deposit_reproducible_and_seed_dependent():
    a = sim.deposit(60, lx=5.0, ly=5.0, seed=3)
    b = sim.deposit(60, lx=5.0, ly=5.0, seed=3)
    c = sim.deposit(60, lx=5.0, ly=5.0, seed=4)
    assert a.equals(b)
    assert not np.array_equal(a.points, c.points)


def test_deposit_without_base_rests_on_floor():
    p = sim.deposit(20, lx=6.0, ly=6.0, seed=2, base="none", check=True)
    assert p.n_base == 0
    on_floor = np.flatnonzero(p.supports[:, 0] == sim.FLOOR)
    assert len(on_floor) > 0
    assert np.allclose(p.points[on_floor, 2], 0.5)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n=-1), "n must"),
        (dict(lx=0.0), "lx"),
        (dict(lx=3.0), "too small"),
        (dict(stability="friction"), "stability"),
        (dict(base="hexagonal"), "base"),
        (dict(base_coverage=0.7), "base_coverage"),
    ],
)
def test_deposit_bad_input(kwargs, match):
    args = dict(n=5, lx=6.0, ly=6.0, seed=0) | kwargs
    with pytest.raises(ValueError, match=match):
        sim.deposit(args.pop("n"), **args)


def test_check_packing_detects_violations(dep):
    i = int(np.flatnonzero(~dep.is_base)[-1])  # last deposited: nothing rests on it
    pts = np.array(dep.points)
    pts[i, 2] += 0.01  # lifted off its supports
    rep = sim.check_packing(dep.replace(points=pts))
    assert not rep.ok and rep.bad_support == (i,)
    j = int(dep.supports[i][dep.supports[i] >= 0][0])
    pts = np.array(dep.points)
    pts[i] = pts[j] + [0.0, 0.0, 0.9]  # overlap with a support
    rep = sim.check_packing(dep.replace(points=pts))
    assert rep.n_overlaps >= 1 and rep.max_overlap > 0.09
    stable = np.array(dep.stable)
    stable[i] = False  # unstable but keeps a support record
    rep = sim.check_packing(dep.replace(stable=stable))
    assert rep.bad_sentinel == (i,) and rep.n_unstable == 1
    with pytest.raises(sim.PackingInvariantError):
        rep.raise_if_failed()


def test_deposit_refuses_what_cannot_fit_in_memory():
    """10^9 spheres need ~1 TB for positions, cell lists and work arrays: refused before any
    allocation with a message saying why."""
    with pytest.raises(sim.SystemSizeError, match="GB") as exc:
        sim.deposit(10**9, lx=10.0, ly=10.0, seed=0)
    assert "memory" in str(exc.value)
    assert isinstance(exc.value, ValueError)
