"""Observables (sim.observables) on lattices with known answers."""

import math

import numpy as np
import pytest

import sim


def cubic(nx, ny, nz):
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1)
    pts = g.reshape(-1, 3).astype(float) + 0.5
    n = len(pts)
    return sim.Packing(
        points=pts,
        box=[nx, ny, nz, 0, 0, 0],
        supports=np.full((n, 3), -1),
        is_base=pts[:, 2] == 0.5,
        stable=np.ones(n, bool),
    )


def test_volume_fraction_exact_on_simple_cubic():
    p = cubic(6, 6, 12)
    # base top 1.0, surface 12.0; margins chosen so the slab is 9 periods thick but cuts
    # spheres: the exact cap volumes must give pi / 6 to round-off
    phi = sim.volume_fraction(p, margin_bottom=0.37, margin_top=1.63)
    assert phi == pytest.approx(math.pi / 6, abs=1e-12)
    assert sim.bulk_slab(p, margin_bottom=0.37, margin_top=1.63) == pytest.approx((1.37, 10.37))


def test_coordination_and_contacts_simple_cubic():
    p = cubic(5, 5, 8)
    assert sim.coordination(p, margin_bottom=1.0, margin_top=1.0) == pytest.approx(6.0)
    pairs = sim.contacts(p)
    # periodic in x, y: 2 per sphere; open z: (nz - 1) layers of bonds
    assert len(pairs) == 5 * 5 * 8 * 2 + 5 * 5 * 7
    assert np.all(pairs[:, 0] < pairs[:, 1])


def test_contacts_match_brute_force(rng):
    pts = rng.uniform(0, 1, size=(300, 3)) * [5.0, 4.0, 6.0]
    n = len(pts)
    p = sim.Packing(
        points=pts,
        box=[5, 4, 6, 0, 0, 0],
        supports=np.full((n, 3), -1),
        is_base=np.zeros(n, bool),
        stable=np.ones(n, bool),
    )
    d = p.minimum_image(pts[:, None] - pts[None])
    dist = np.linalg.norm(d, axis=-1)
    i, j = np.nonzero(np.triu(dist <= 1.0 + 0.05, 1))
    expect = np.stack([i, j], 1)
    got = sim.contacts(p, tol=0.05)
    assert np.array_equal(got, expect)


def test_mutual_pairs_and_fraction():
    pts = np.array(
        [
            [0.5, 0.5, 0.5],
            [2.5, 0.5, 0.5],
            [4.5, 0.5, 0.5],
            [1.0, 1.0, 1.4],
            [2.0, 1.0, 1.4],
            [3.0, 3.0, 1.4],
        ]
    )
    sup = np.array([[-1] * 3, [-1] * 3, [-1] * 3, [0, 1, 4], [0, 3, 2], [0, 1, 2]])
    p = sim.Packing(
        points=pts,
        box=[6, 6, 3, 0, 0, 0],
        supports=sup,
        is_base=np.array([1, 1, 1, 0, 0, 0], bool),
        stable=np.ones(6, bool),
    )
    assert sim.mutual_pairs(p).tolist() == [[3, 4]]
    assert sim.mutual_fraction(p) == pytest.approx(2 / 3)


def test_thin_packing_raises():
    p = cubic(4, 4, 3)
    with pytest.raises(ValueError, match="empty bulk slab"):
        sim.volume_fraction(p)
