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


def _stable_triplets(p: Packing, max_rise: float = np.inf):
    """Every stable triplet of sphere 0 by plain Python: (ids, heights, area, lmin)."""
    c = p.points[1:] - p.points[0]
    keep = [k for k in range(len(c)) if c[k, 2] <= max_rise]
    found = []
    for t in itertools.combinations(keep, 3):
        tri = 0.5 * c[list(t), :2]
        m = np.vstack([tri.T, np.ones(3)])
        lam = np.linalg.solve(m, [0.0, 0.0, 1.0])
        if lam.min() < 0:
            continue
        area = abs(np.linalg.det(np.vstack([(tri[1] - tri[0]), (tri[2] - tri[0])])))
        found.append((tuple(x + 1 for x in t), c[list(t), 2], area, lam.min()))
    return found


def _brute(p: Packing, rule: str, forces=None, max_rise: float = np.inf):
    """The rule's choice among the stable triplets of sphere 0, straight from the module
    docstring's definitions; `forces[k]`: measured force of contact (0, k + 1)."""
    found = _stable_triplets(p, max_rise)
    if rule != "lowest":
        # admissible: fewest supports above the centre, then top support <= max(lowest top, 0)
        n_up = [int((h > 0).sum()) for _, h, _, _ in found]
        found = [f for f, u in zip(found, n_up, strict=True) if u == min(n_up)]
        ceiling = max(min(h.max() for _, h, _, _ in found), 0.0)
        found = [f for f in found if f[1].max() <= ceiling]

    def score(f):
        ids, h, area, lmin = f
        if rule == "lowest":
            return (-h.sum(),)
        if rule == "largest_area":
            return (area,)
        if rule == "most_central":
            return (lmin,)
        fs = [forces[k - 1] for k in ids]
        return (min(fs), sum(fs))

    best = max(found, key=score)
    return tuple(sorted(best[0])), len(_stable_triplets(p, max_rise))


def _pairs_of_cap(p: Packing) -> np.ndarray:
    return np.stack([np.zeros(p.n - 1, int), np.arange(1, p.n)], axis=1)


@pytest.mark.parametrize("rule", ["lowest", "largest_area", "most_central", "force"])
@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("above", [False, True])
def test_rule_choice_matches_brute_force(rule, seed, above):
    rng = np.random.default_rng(seed)
    heights = -rng.uniform(0.3, 0.9, 6 if above else 5)
    if above:  # two supports above the centre: admissibility matters
        heights[:2] = rng.uniform(0.05, 0.6, 2)
    p = _cap(len(heights), heights, seed)
    forces = rng.uniform(0.0, 1.0, p.n - 1)
    q, rep = infer_supports(p, rule=rule, contact_pairs=_pairs_of_cap(p), contact_forces=forces)
    chosen, count = _brute(p, rule, forces)
    assert count > 1 and rep.n_ambiguous == 1
    assert tuple(sorted(q.supports[0])) == chosen
    # with a rise limit that drops the highest support
    cut = np.sort(heights)[-2] + 1e-9
    if len(_stable_triplets(p, cut)) > 0:
        q2, _ = infer_supports(
            p, rule=rule, contact_pairs=_pairs_of_cap(p), contact_forces=forces, max_rise=cut
        )
        assert tuple(sorted(q2.supports[0])) == _brute(p, rule, forces, cut)[0]


def _ring(heights: np.ndarray, az: np.ndarray) -> Packing:
    rho = np.sqrt(1.0 - heights**2)
    top = np.array([5.0, 5.0, 3.0])
    sup = top + np.stack([rho * np.cos(az), rho * np.sin(az), heights], axis=1)
    pts = np.vstack([top, sup])
    n = len(pts)
    return Packing(
        points=pts,
        box=[20.0, 20.0, 10.0, 0, 0, 0],
        supports=np.full((n, 3), -1),
        is_base=np.arange(n) > 0,
        stable=np.ones(n, bool),
    )


def test_force_rule_differs_from_lowest():
    """Two stable triplets: a low one (supports 1, 2, 3 at height -0.8) and a higher one
    (4, 5, 6 at -0.4), interleaved in azimuth. The measured forces load the higher one
    (1.0 each) and leave the low one nearly idle (0.05): `force` picks (4, 5, 6),
    `lowest` (1, 2, 3)."""
    h = np.array([-0.8, -0.8, -0.8, -0.4, -0.4, -0.4])
    az = np.deg2rad([0.0, 120.0, 240.0, 60.0, 180.0, 300.0])
    p = _ring(h, az)
    pairs = _pairs_of_cap(p)
    forces = np.array([0.05, 0.05, 0.05, 1.0, 1.0, 1.0])
    low, _ = infer_supports(p, contact_pairs=pairs)
    frc, rep = infer_supports(p, rule="force", contact_pairs=pairs, contact_forces=forces)
    assert sorted(low.supports[0]) == [1, 2, 3]
    assert sorted(frc.supports[0]) == [4, 5, 6]
    assert rep.rule == "force" and rep.n_ambiguous == 1
    # the weakest member decides: one idle contact in (4, 5, 6) hands the choice back
    forces2 = forces.copy()
    forces2[4] = 0.0
    frc2, _ = infer_supports(p, rule="force", contact_pairs=pairs, contact_forces=forces2)
    assert 5 not in frc2.supports[0]
    # a pair listed twice keeps its larger force (a local dump may list a pair per side)
    dup = np.vstack([pairs, pairs[:, ::-1]])
    frc3, rep3 = infer_supports(
        p, rule="force", contact_pairs=dup, contact_forces=np.concatenate([forces, 0 * forces])
    )
    assert sorted(frc3.supports[0]) == [4, 5, 6] and rep3.n_contacts == 6


def test_force_rule_needs_forces():
    p = _ring(np.array([-0.8, -0.8, -0.8]), np.deg2rad([0.0, 120.0, 240.0]))
    pairs = _pairs_of_cap(p)
    with pytest.raises(ValueError, match="contact_forces"):
        infer_supports(p, rule="force", contact_pairs=pairs)
    with pytest.raises(ValueError, match="contact_forces"):
        infer_supports(p, rule="force", contact_forces=np.ones(3))
    with pytest.raises(ValueError, match="contact_forces"):
        infer_supports(p, rule="force", contact_pairs=pairs, contact_forces=np.ones(2))
    with pytest.raises(ValueError, match="contact_forces"):
        infer_supports(
            p, rule="force", contact_pairs=pairs, contact_forces=np.array([1.0, np.nan, 1.0])
        )


def test_random_rule_is_uniform_and_reproducible():
    """Sphere 0 on 6 supports has K stable triplets; over 2000 seeds the random rule's
    choice is uniform among them (chi^2 goodness of fit, K - 1 dof, level 0.001), and
    one seed always gives the same triplets."""
    from scipy import stats

    h = np.array([-0.8, -0.8, -0.8, -0.4, -0.4, -0.4])
    az = np.deg2rad([3.0, 118.0, 241.0, 57.0, 184.0, 302.0])  # no centre on an edge
    p = _ring(h, az)
    stable = sorted(t for t, _, _, _ in _stable_triplets(p))
    k = len(stable)
    assert k >= 4
    counts = dict.fromkeys(stable, 0)
    n_draw = 2000
    for seed in range(n_draw):
        q, rep = infer_supports(p, rule="random", seed=seed)
        counts[tuple(sorted(q.supports[0]))] += 1  # KeyError if not a stable triplet
    chi2 = stats.chisquare(list(counts.values())).pvalue
    assert chi2 > 1e-3, counts
    a, ra = infer_supports(p, rule="random", seed=7)
    b, _ = infer_supports(p, rule="random", seed=7)
    assert np.array_equal(a.supports, b.supports) and ra.seed == 7
    c, rc = infer_supports(p, rule="random")  # the default seed, 0
    d, _ = infer_supports(p, rule="random", seed=0)
    assert np.array_equal(c.supports, d.supports) and rc.seed == 0
    assert infer_supports(p, seed=3)[1].seed is None  # only the random rule reads it
    with pytest.raises(ValueError, match="seed"):
        infer_supports(p, rule="random", seed="one")
    with pytest.raises(ValueError, match="seed"):
        infer_supports(p, rule="random", seed=-1)


def test_admissible_triplet_prefers_supports_below_the_centre():
    """Three low supports (a narrow triangle, off-centre) and three at the equator-ish
    height +0.1 forming a wide, centred triangle: unrestricted, `largest_area` and
    `most_central` would take the high ones (the collapse into mutual stabilisation);
    admissible, they keep the triplet below the centre. A sphere that can only rest
    on a support above its centre takes the lowest such."""
    h = np.array([-0.9, -0.9, -0.9, 0.1, 0.1, 0.1])
    az = np.deg2rad([0.0, 120.0, 240.0, 60.0, 180.0, 300.0])
    p = _ring(h, az)
    found = _stable_triplets(p)
    wide = max(found, key=lambda f: f[2])
    assert sorted(wide[0]) == [4, 5, 6]  # the unrestricted largest_area choice
    for rule in ("largest_area", "most_central"):
        q, rep = infer_supports(p, rule=rule)
        assert sorted(q.supports[0]) == [1, 2, 3], rule
        assert rep.n_support_above == 0
    # only two supports below: the third must be above; the lower of 4 and 5 is taken
    h2 = np.array([-0.5, -0.5, 0.2, 0.4])
    az2 = np.deg2rad([0.0, 60.0, 200.0, 210.0])
    q2, rep2 = infer_supports(_ring(h2, az2), rule="largest_area")
    assert sorted(q2.supports[0]) == [1, 2, 3] and rep2.n_support_above == 1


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
    with pytest.raises(
        ValueError, match=rf"contact_pairs\[0\] = \[0, 99\] invalid.*0 to {p.n - 1}"
    ):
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
    # the admissible rules take a support above the centre only where every stable
    # triplet has one, so no other rule has fewer such spheres
    ups = {}
    for rule in ("lowest", "largest_area", "most_central", "random"):
        r, rr = infer_supports(p, floor_z=0.0, rule=rule, seed=1)
        assert sim.check_packing(r).ok, rule
        ups[rule] = rr.n_support_above
    assert ups["largest_area"] == ups["most_central"] <= min(ups["lowest"], ups["random"])
