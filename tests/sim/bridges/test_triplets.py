"""Supporting triplets inferred from contacts (packings without history)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import sim
from sim import FLOOR, NO_SUPPORT, Packing, find_bridges, infer_supports
from tests.sim.bridge_builders import as_packing, loop_bridge, zigzag_bridge


def _same_triplets(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.all(np.sort(a, axis=1) == np.sort(b, axis=1), axis=1)


@pytest.mark.parametrize(
    "build",
    [
        lambda: zigzag_bridge(2),
        lambda: zigzag_bridge(6),
        lambda: loop_bridge(3),
        lambda: loop_bridge(5),
    ],
)
def test_unique_triplets_recovered(build):
    pts, sup, base = build()
    p = as_packing(pts, sup, base, shift=(-0.7, -0.2, 0.0))  # across the periodic edges
    q, rep = infer_supports(p.replace(supports=np.full_like(sup, -1)))
    assert np.all(_same_triplets(q.supports, p.supports))
    assert rep.n_no_triplet == 0 and rep.n_ambiguous == 0
    assert rep.n_with_triplet == rep.n_mobile == int((~base).sum())
    assert np.all(q.stable)
    a = find_bridges(p).table.drop(columns=["axis_method"])
    b = find_bridges(q).table.drop(columns=["axis_method"])
    np.testing.assert_allclose(a.to_numpy(float), b.to_numpy(float), atol=1e-12)


def _cap(n_support: int, heights: np.ndarray, seed: int = 3):
    """One sphere resting on `n_support` touching spheres below it, at polar angles set
    by `heights` (z offsets in (-1, 0)), azimuths spread around the circle."""
    rng = np.random.default_rng(seed)
    az = np.sort(rng.uniform(0, 2 * np.pi, n_support))
    az = 2 * np.pi * np.arange(n_support) / n_support + rng.uniform(-0.2, 0.2, n_support)
    rho = np.sqrt(1.0 - heights**2)
    top = np.array([5.0, 5.0, 3.0])
    sup = top + np.stack([rho * np.cos(az), rho * np.sin(az), heights], axis=1)
    pts = np.vstack([top, sup])
    n = len(pts)
    is_base = np.ones(n, bool)
    is_base[0] = False
    return Packing(
        points=pts,
        box=[20.0, 20.0, 10.0, 0, 0, 0],
        supports=np.full((n, 3), -1),
        is_base=is_base,
        stable=np.ones(n, bool),
    )


def _brute(p: Packing, rule: str):
    """Every stable triplet of sphere 0 by plain Python, and the rule's choice."""
    c = p.points[1:] - p.points[0]
    best, chosen, count = -np.inf, None, 0
    for t in itertools.combinations(range(len(c)), 3):
        tri = 0.5 * c[list(t), :2]
        m = np.vstack([tri.T, np.ones(3)])
        lam = np.linalg.solve(m, [0.0, 0.0, 1.0])
        if lam.min() < 0:
            continue
        count += 1
        area = abs(np.linalg.det(np.vstack([(tri[1] - tri[0]), (tri[2] - tri[0])])))
        score = {"lowest": -c[list(t), 2].sum(), "largest_area": area, "most_central": lam.min()}[
            rule
        ]
        if score > best:
            best, chosen = score, tuple(sorted(x + 1 for x in t))
    return chosen, count


@pytest.mark.parametrize("rule", ["lowest", "largest_area", "most_central"])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_rule_choice_matches_brute_force(rule, seed):
    rng = np.random.default_rng(seed)
    heights = -rng.uniform(0.3, 0.9, 5)
    p = _cap(5, heights, seed)
    q, rep = infer_supports(p, rule=rule)
    chosen, count = _brute(p, rule)
    assert count > 1 and rep.n_ambiguous == 1
    assert tuple(sorted(q.supports[0])) == chosen


def test_too_few_contacts_is_counted():
    p = _cap(2, np.array([-0.6, -0.6]))
    q, rep = infer_supports(p)
    assert rep.n_no_triplet == 1 and not q.stable[0]
    assert np.all(q.supports[0] == NO_SUPPORT)


def test_floor_and_max_rise():
    pts, sup, base = zigzag_bridge(3)
    p = as_packing(pts, sup, base)
    # a loose sphere on the floor far from the bridge
    extra = np.vstack([p.points, [[20.0, 20.0, 0.5]]])
    q = Packing(
        points=extra,
        box=p.box,
        supports=np.full((len(extra), 3), -1),
        is_base=np.append(p.is_base, False),
        stable=np.ones(len(extra), bool),
    )
    r, rep = infer_supports(q, floor_z=0.0)
    assert list(r.supports[-1]) == [FLOOR, NO_SUPPORT, NO_SUPPORT] and rep.n_on_floor == 1
    # the chain's supports are level with it (rise 0): a negative max_rise excludes them
    r2, rep2 = infer_supports(q, floor_z=0.0, max_rise=-0.01)
    assert rep2.n_no_triplet == 3


def test_contact_pairs_argument_and_errors():
    pts, sup, base = zigzag_bridge(4)
    p = as_packing(pts, sup, base)
    pairs = sim.contacts(p, tol=1e-9)
    q, rep = infer_supports(p, contact_pairs=pairs[:, ::-1])
    assert np.all(_same_triplets(q.supports, p.supports)) and rep.n_contacts == len(pairs)
    # without the contacts of sphere 1 its triplet cannot be found
    drop = np.any(pairs == 1, axis=1)
    q2, rep2 = infer_supports(p, contact_pairs=pairs[~drop])
    assert rep2.n_no_triplet >= 1 and not q2.stable[1]
    with pytest.raises(ValueError, match="contact_pairs"):
        infer_supports(p, contact_pairs=np.array([[0, 99]]))
    with pytest.raises(ValueError, match="contact_pairs"):
        infer_supports(p, contact_pairs=np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="rule"):
        infer_supports(p, rule="highest")
    with pytest.raises(ValueError, match="contact_tol"):
        infer_supports(p, contact_tol=-1.0)


def test_simulator_packing_inferred_triplets_are_valid():
    """On restructured simulator output every inferred triplet is in contact and passes
    the triangle test (the simulator's own invariant checker), and the recorded triplet
    is among the stable candidates, so the inference recovers most of them."""
    if not (hasattr(sim, "deposit") and hasattr(sim, "restructure")):
        pytest.skip("sim.deposit / sim.restructure not available")
    p = sim.restructure(sim.deposit(300, lx=6.0, ly=6.0, seed=11), sim.RestructureParams(), seed=12)
    q, rep = infer_supports(p, floor_z=0.0)  # the simulator's floor is z = 0
    mob = ~p.is_base
    assert rep.n_no_triplet <= 0.02 * rep.n_mobile
    chk = sim.check_packing(q)
    assert chk.ok, chk
    agree = _same_triplets(q.supports, p.supports)[mob].mean()
    assert agree > 0.6, agree  # measured 0.82 at N = 2200 (sim/triplets.py docstring)
