"""Bridge identification and geometry against analytic configurations with known answers,
and against a brute-force reference on simulator output."""

from __future__ import annotations

import numpy as np
import pytest

import sim
from sim import FLOOR, Packing, find_bridges
from tests.sim.bridge_builders import (
    as_packing,
    loop_bridge,
    rotation_y,
    rotation_z,
    zigzag_bridge,
)

# float64 round-off on O(10) coordinates through rotations, Delaunay normals, sums
TOL = 1e-10


def _expected_geometry(pts: np.ndarray, n: int) -> dict[str, float]:
    """Analytic answers straight from the coordinates (no unwrapping, no triangulation):
    base plane normal, b about the vertical through the base centroid, end spheres 0
    and n - 1 of the chain."""
    base = pts[n:]
    c = base[:, :2] - base[:, :2].mean(axis=0)
    e = pts[n - 1] - pts[0]
    return {
        "b": float(np.sqrt(np.mean(np.sum(c * c, axis=1)))),
        "end_to_end": float(np.linalg.norm(e)),
        "vertical": float(abs(e[2])),
        "horizontal": float(np.hypot(e[0], e[1])),
    }


@pytest.mark.parametrize("n", [2, 3, 5, 8])
def test_linear_zigzag_bridge(n):
    pts, sup, base = zigzag_bridge(n)
    cat = find_bridges(as_packing(pts, sup, base))
    assert len(cat) == 1
    row = cat.table.iloc[0]
    assert row.n == n and row.n_base == n + 2 and row.n_base_spheres == n + 2
    assert row.linear and row.path_like and row.n_mutual == n - 1
    np.testing.assert_array_equal(cat.members(0), np.arange(n))
    np.testing.assert_array_equal(cat.base(0), np.arange(n, 2 * n + 2))
    assert {row.end_a, row.end_b} == {0, n - 1}
    # flat base: the main axis is +z
    assert row.theta < TOL
    assert row.axis_method == "triangles"
    exp = _expected_geometry(pts, n)
    # zig-zag: ends at (0, w) and ((n-1) dx, (-1)^(n-1) w)
    dx = np.sqrt(1 - 4 * 0.25**2)
    e2e = np.hypot((n - 1) * dx, 0.25 * (1 - (-1) ** (n - 1)))
    assert row.end_to_end == pytest.approx(e2e, abs=TOL)
    assert row.base_extension == pytest.approx(exp["b"], abs=TOL)
    assert row.vertical_extent == pytest.approx(0.0, abs=TOL)
    s = cat.summary()
    assert s["n_bridges"] == 1 and s["fraction_in_bridges"] == 1.0
    assert s["linear_fraction"] == 1.0 and s["n_linear_path_disagree"] == 0
    assert s["counts_by_n"] == {str(n): 1} and s["n_base_distribution"] == {str(n + 2): 1}


@pytest.mark.parametrize("alpha", [0.15, 0.6, 1.2])
@pytest.mark.parametrize("rule", ["delaunay", "all_triplets"])
@pytest.mark.parametrize("weight", ["unit", "area"])
def test_tilted_bridge_theta_b_end_to_end(alpha, rule, weight):
    n = 6
    pts, sup, base = zigzag_bridge(n)
    # rigid tilt about y: the base-plane normal +z goes to (sin a, 0, cos a)
    tilted = (pts - pts.mean(axis=0)) @ rotation_y(alpha).T + [0.0, 0.0, 5.0]
    cat = find_bridges(
        as_packing(tilted, sup, base), axis_rule=rule, normal_weight=weight, max_edge=3.0
    )
    row = cat.table.iloc[0]
    assert row.theta == pytest.approx(alpha, abs=TOL)
    assert row.azimuth == pytest.approx(0.0, abs=TOL) or row.azimuth == pytest.approx(
        2 * np.pi, abs=TOL
    )
    # b from the untilted base: the tilt shrinks the x-spread by cos(alpha)
    c = pts[n:, :2] - pts[n:, :2].mean(axis=0)
    b_exact = np.sqrt(np.mean((c[:, 0] * np.cos(alpha)) ** 2 + c[:, 1] ** 2))
    assert row.base_extension == pytest.approx(b_exact, abs=TOL)
    exp = _expected_geometry(tilted, n)
    dxe = pts[n - 1, 0] - pts[0, 0]
    assert row.end_to_end == pytest.approx(exp["end_to_end"], abs=TOL)
    assert row.vertical_extent == pytest.approx(abs(dxe) * np.sin(alpha), abs=TOL)
    assert row.horizontal_extent == pytest.approx(exp["horizontal"], abs=TOL)


@pytest.mark.parametrize("phi", [0.4, 2.0, 3.5, 5.9])
def test_rotation_about_z_shifts_azimuth_only(phi):
    n, alpha = 5, 0.4
    pts, sup, base = zigzag_bridge(n)
    tilted = (pts - pts.mean(axis=0)) @ rotation_y(alpha).T + [0.0, 0.0, 5.0]
    ref = find_bridges(as_packing(tilted, sup, base)).table.iloc[0]
    turned = tilted @ rotation_z(phi).T
    row = find_bridges(as_packing(turned, sup, base)).table.iloc[0]
    assert row.theta == pytest.approx(ref.theta, abs=TOL)
    assert row.base_extension == pytest.approx(ref.base_extension, abs=TOL)
    assert row.end_to_end == pytest.approx(ref.end_to_end, abs=TOL)
    assert row.vertical_extent == pytest.approx(ref.vertical_extent, abs=TOL)
    assert np.mod(row.azimuth - ref.azimuth - phi + np.pi, 2 * np.pi) - np.pi == pytest.approx(
        0.0, abs=TOL
    )


@pytest.mark.parametrize("shift", [(-1.3, 0.2, 0.0), (0.4, -2.1, 0.0), (-3.0, -1.0, 0.0)])
def test_bridge_across_periodic_boundary(shift):
    """The same tilted bridge straddling the x and/or y edges of a small periodic box
    (points wrapped) has the same geometry as placed inside the box."""
    n = 7
    pts, sup, base = zigzag_bridge(n)
    pts = (pts - pts.mean(axis=0)) @ rotation_y(0.5).T @ rotation_z(0.8).T + [0, 0, 5.0]
    box = (9.0, 7.5, 10.0)
    inside = find_bridges(as_packing(pts, sup, base, box=box, shift=(4.5, 3.75, 0.0)))
    across = find_bridges(as_packing(pts, sup, base, box=box, shift=shift))
    p = as_packing(pts, sup, base, box=box, shift=shift)
    assert (
        np.any(p.points[:, 0] < 2.0)
        and np.any(p.points[:, 0] > box[0] - 2.0)
        or np.any(p.points[:, 1] < 2.0)
        and np.any(p.points[:, 1] > box[1] - 2.0)
    )
    cols = ["theta", "azimuth", "base_extension", "end_to_end", "vertical_extent", "z_span"]
    for c in cols:
        assert across.table[c].iloc[0] == pytest.approx(inside.table[c].iloc[0], abs=TOL), c
    assert across.table.n_base.iloc[0] == n + 2
    # the unwrapped members are a rigid translate of the original chain
    d = across.unwrapped_members(0) - pts[:n]
    np.testing.assert_allclose(d - d[0], 0.0, atol=TOL)


@pytest.mark.parametrize("m", [3, 4, 5])
def test_loop_is_complex(m):
    pts, sup, base = loop_bridge(m)
    cat = find_bridges(as_packing(pts, sup, base))
    row = cat.table.iloc[0]
    assert row.n == m and row.n_mutual == m and row.n_base == m < m + 2
    assert not row.linear and not row.path_like
    assert row.theta == pytest.approx(0.0, abs=TOL)
    # regular polygon of base spheres at radius R + sin(beta): b is that radius
    r_ring = 0.5 / np.sin(np.pi / m) + np.sin(np.pi / 4)
    assert row.base_extension == pytest.approx(r_ring, abs=TOL)
    assert cat.summary()["linear_fraction"] == 0.0


def _synthetic(sup_rows: dict[int, list[int]], n_total: int) -> Packing:
    """Packing whose geometry is a jittered grid (no physics needed for the topology)."""
    rng = np.random.default_rng(7)
    g = np.array([[i % 6, (i // 6) % 6, i // 36] for i in range(n_total)], dtype=float) * 1.5
    sup = np.full((n_total, 3), -1)
    for i, row in sup_rows.items():
        sup[i] = row
    is_base = np.all(sup == -1, axis=1)
    return Packing(
        points=g + rng.uniform(-0.1, 0.1, g.shape),
        box=[9.0, 9.0, 9.0, 0, 0, 0],
        supports=sup,
        is_base=is_base,
        stable=np.ones(n_total, bool),
    )


def test_branched_tree_and_shared_base_disagreements():
    # star: 0 mutual with 1, 2, 3; leaves on distinct base spheres -> n_b = 6 = n + 2
    star = {0: [1, 2, 3], 1: [0, 4, 5], 2: [0, 6, 7], 3: [0, 8, 9]}
    # path 10 - 11 sharing base sphere 12 -> n_b = 3 < 4
    shared = {10: [11, 12, 13], 11: [10, 12, 14]}
    cat = find_bridges(_synthetic({**star, **shared}, 20), axis_rule="delaunay")
    t = cat.table.set_index("n")
    assert t.loc[4, "linear"] and not t.loc[4, "path_like"] and t.loc[4, "n_base"] == 6
    assert t.loc[2, "path_like"] and not t.loc[2, "linear"] and t.loc[2, "n_base"] == 3
    s = cat.summary()
    assert s["n_linear_path_disagree"] == 2
    assert s["n_linear_not_path"] == 1 and s["n_path_not_linear"] == 1
    np.testing.assert_array_equal(cat.base(1), [12, 13, 14])


def test_unstable_spheres_are_ignored():
    pts, sup, base = zigzag_bridge(5)
    p = as_packing(pts, sup, base)
    stable = p.stable.copy()
    stable[2] = False  # breaks the chain 0-1-2-3-4 into 0-1 and 3-4
    cat = find_bridges(p.replace(stable=stable))
    assert sorted(cat.table.n.tolist()) == [2, 2]
    assert cat.summary()["n_unstable"] == 1
    assert len(find_bridges(p.replace(stable=stable), stable_only=False)) == 1


def test_floor_rule():
    pts, sup, base = zigzag_bridge(4)
    sup = sup.copy()
    sup[1, 2] = FLOOR  # interior sphere 1 rests on the floor instead of its base sphere
    pk = as_packing(pts, sup, base)
    img = find_bridges(pk, floor_rule="image").table.iloc[0]
    assert img.n_floor == 1 and img.n_base_spheres == 5 and img.n_base == 6 and img.linear
    ign = find_bridges(pk, floor_rule="ignore").table.iloc[0]
    assert ign.n_floor == 0 and ign.n_base == 5 and not ign.linear


def test_no_axis_for_tiny_base():
    # two spheres mutually stabilised on the same two base spheres: n_b = 2, no triangle
    rows = {0: [1, 2, 3], 1: [0, 2, 3]}
    cat = find_bridges(_synthetic(rows, 8))
    row = cat.table.iloc[0]
    assert row.axis_method == "none" and np.isnan(row.theta)
    assert cat.summary()["n_no_axis"] == 1


def test_bad_parameters():
    pts, sup, base = zigzag_bridge(3)
    p = as_packing(pts, sup, base)
    for kw in (
        {"axis_rule": "voronoi"},
        {"normal_weight": "mass"},
        {"end_to_end_rule": "far"},
        {"floor_rule": "wall"},
    ):
        with pytest.raises(ValueError, match=next(iter(kw))):
            find_bridges(p, **kw)
    with pytest.raises(TypeError):
        find_bridges(pts)
    with pytest.raises(IndexError):
        find_bridges(p).members(3)


# --------------------------------------------------------------------- simulator output
@pytest.fixture(scope="module")
def restructured():
    if not (hasattr(sim, "deposit") and hasattr(sim, "restructure")):
        pytest.skip("sim.deposit / sim.restructure not available")
    p = sim.deposit(300, lx=6.0, ly=6.0, seed=11)
    return sim.restructure(p, sim.RestructureParams(), seed=12)


def _reference(p: Packing):
    """Brute force in plain Python: union-find over mutual pairs, base sets."""
    sup = [
        [int(s) for s in p.supports[i]] if p.stable[i] and not p.is_base[i] else []
        for i in range(p.n)
    ]
    parent = list(range(p.n))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for i in range(p.n):
        for j in sup[i]:
            if j >= 0 and i in sup[j]:
                parent[find(i)] = find(j)
    groups: dict[int, list[int]] = {}
    for i in range(p.n):
        groups.setdefault(find(i), []).append(i)
    out = []
    for g in groups.values():
        if len(g) < 2:
            continue
        gs = set(g)
        base = {j for i in g for j in sup[i] if j >= 0 and j not in gs}
        out.append((tuple(sorted(g)), base))
    return sorted(out)


def test_consistency_on_simulator_output(restructured):
    p = restructured
    cat = find_bridges(p)
    ref = _reference(p)
    got = sorted(
        (tuple(cat.members(k).tolist()), set(cat.base(k).tolist())) for k in range(len(cat))
    )
    assert got == ref
    t = cat.table
    assert len(t) > 3
    lin = t[t.linear]
    assert len(lin) > 0
    for k in lin.bridge_id:
        n = t.n[k]
        assert len(set(cat.base(k).tolist())) + t.n_floor[k] == n + 2
        assert t.n_mutual[k] == n - 1  # n_b = n + 2 forces a tree of mutual pairs
    # every bridge: n_b <= n + 2, angles in range, path ends have one mutual partner
    assert np.all(t.n_base <= t.n + 2)
    ok = t.theta.notna()
    assert np.all((t.theta[ok] >= 0) & (t.theta[ok] <= np.pi / 2 + TOL))
    assert np.all((t.azimuth[ok] >= 0) & (t.azimuth[ok] < 2 * np.pi))
    pairs = sim.mutual_pairs(p)
    deg = np.bincount(pairs.ravel(), minlength=p.n)
    pl = t[t.path_like]
    assert np.all(deg[pl.end_a] == 1) and np.all(deg[pl.end_b] == 1)
    s = cat.summary()
    assert s["n_in_bridges"] == int((cat.labels >= 0).sum())
    assert s["n_mutual_pairs"] == pairs.shape[0]
    # the spheres in bridges are those in mutual pairs: the steady-state comparisons of
    # the simulator's variants (tests/sim/engine/test_mc_stream.py) follow the bridge
    # fraction through `sim.mutual_fraction`
    assert s["n_in_bridges"] > 0
    assert s["fraction_in_bridges"] == sim.mutual_fraction(p)


def test_end_to_end_rules_agree_on_paths(restructured):
    g = find_bridges(restructured, end_to_end_rule="graph").table
    m = find_bridges(restructured, end_to_end_rule="max").table
    assert np.all(m.end_to_end >= g.end_to_end - TOL)
    # for n = 2 both rules pick the pair itself
    two = g.n == 2
    np.testing.assert_allclose(g.end_to_end[two], m.end_to_end[two], atol=TOL)


# --------------------------------------------------------------------- triangulation
def _kernel_triangles(xy: np.ndarray) -> set[tuple[int, ...]]:
    from sim.bridges.geometry import SMALL_DELAUNAY_MAX, _small_delaunay

    m = len(xy)
    out = np.empty((4 * m, 3), dtype=np.int64)
    own = np.empty(4 * m, dtype=np.int64)
    nt = _small_delaunay(np.ascontiguousarray(xy), np.array([0, m]), SMALL_DELAUNAY_MAX, out, own)
    return {tuple(sorted(t)) for t in out[:nt].tolist()}


@pytest.mark.parametrize("seed", range(6))
def test_small_delaunay_matches_qhull(seed):
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(seed)
    for m in (3, 4, 5, 8, 13, 24):
        xy = rng.uniform(0, 4, size=(m, 2))
        ref = {tuple(sorted(t)) for t in Delaunay(xy).simplices.tolist()}
        assert _kernel_triangles(xy) == ref


@pytest.mark.parametrize("m", [4, 6, 8])
def test_small_delaunay_cocircular_is_a_triangulation(m):
    """Regular polygons (all points co-circular): a triangulation with m - 2 triangles
    covering the polygon exactly, no overlaps."""
    ang = 2 * np.pi * np.arange(m) / m
    xy = np.stack([np.cos(ang), np.sin(ang)], 1)
    tris = np.array(sorted(_kernel_triangles(xy)))
    assert len(tris) == m - 2
    a = xy[tris[:, 1]] - xy[tris[:, 0]]
    b = xy[tris[:, 2]] - xy[tris[:, 0]]
    area = 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum()
    assert area == pytest.approx(0.5 * m * np.sin(2 * np.pi / m), rel=1e-12)


def test_sequential_deposit_has_no_bridges():
    """The paper: bridges "cannot be formed by the sequential placement of individual
    particles" -- a drop-and-roll deposit has none, with recorded or inferred triplets."""
    if not hasattr(sim, "deposit"):
        pytest.skip("sim.deposit not available")
    p = sim.deposit(150, lx=6.0, ly=6.0, seed=3)
    cat = find_bridges(p)
    assert len(cat) == 0 and list(cat.table.columns) == list(sim.bridges.catalogue.TABLE_COLUMNS)
    s = cat.summary()
    assert (
        s["n_bridges"] == 0 and s["fraction_in_bridges"] == 0.0 and np.isnan(s["linear_fraction"])
    )
    q, rep = sim.infer_supports(p, floor_z=0.0)
    assert rep.n_no_triplet == 0 and len(find_bridges(q)) == 0


def test_bridge_longer_than_half_the_box():
    """A chain spanning more than half the box along x (a minimum image taken from one
    member would fold it): unwrapping along the mutual graph keeps it straight."""
    n = 12
    pts, sup, base = zigzag_bridge(n)  # length 11 * 0.866 = 9.5 along x
    box = (14.0, 8.0, 6.0)
    ref = find_bridges(as_packing(pts, sup, base, box=(40.0, 40.0, 6.0))).table.iloc[0]
    for sx in (0.3, 5.0, 9.0):
        cat = find_bridges(as_packing(pts, sup, base, box=box, shift=(sx, 2.0, 0.0)))
        row = cat.table.iloc[0]
        assert row.end_to_end == pytest.approx(ref.end_to_end, abs=TOL)
        assert row.base_extension == pytest.approx(ref.base_extension, abs=TOL)
        assert row.theta == pytest.approx(0.0, abs=TOL) and row.linear
