"""x-y isotropy of the simulator (regression: the support triplet of a sphere resting on
four or more contacts used to be the first force-balanced one in the contact list, whose
order follows the cell scan along -x then -y; the recorded supports were thus biased
towards -x, -y and the azimuths of bridge axes followed ~ 1 + 0.17 cos(varphi - 25 deg))."""

import itertools

import numpy as np
import pytest
from scipy import stats

import sim
from sim.engine.geometry import cone_select


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _valid_triplets(nrm):
    out = []
    for t in itertools.combinations(range(len(nrm)), 3):
        try:
            lam = np.linalg.solve(nrm[list(t)].T, [0.0, 0.0, 1.0])
        except np.linalg.LinAlgError:
            continue
        if np.all(lam > 1e-12):
            out.append(t)
    return out


def test_cone_select_triplet_ignores_contact_order_and_rotation():
    """With several force-balanced triplets, the chosen one (as a set of contacts) does
    not depend on the order of the contacts nor on a rotation about z (exact: the rule
    is a function of the forces only). The old first-found rule fails this for most of
    these configurations."""
    rng = np.random.default_rng(11)
    idx = np.empty(3, dtype=np.int64)
    lam = np.empty(3)
    v = np.empty(3)
    n_ambiguous = 0
    for _ in range(400):
        m = int(rng.integers(4, 7))
        th = rng.uniform(0.3, 1.2, m)  # contacts below the centre, polar angles
        ph = rng.uniform(0, 2 * np.pi, m)
        nrm = np.column_stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
        if len(_valid_triplets(nrm)) < 2:
            continue
        n_ambiguous += 1
        size, _ = cone_select(np.ascontiguousarray(nrm), m, 1e-12, idx, lam, v)
        assert size == 3
        ref = set(idx.tolist())
        for _k in range(3):
            perm = rng.permutation(m)
            rot = nrm[perm] @ _rot_z(rng.uniform(0, 2 * np.pi)).T
            size2, _ = cone_select(np.ascontiguousarray(rot), m, 1e-12, idx, lam, v)
            assert size2 == 3
            assert {int(perm[a]) for a in idx} == ref
    assert n_ambiguous > 100


def _swap_xy(p):
    q = p.points.copy()
    q[:, [0, 1]] = q[:, [1, 0]]
    return sim.Packing(
        points=q,
        box=[p.ly, p.lx, float(p.box[2]), 0, 0, 0],
        supports=p.supports,
        is_base=p.is_base,
        stable=p.stable,
    )


@pytest.mark.parametrize("seed", [0, 1])
def test_drop_and_roll_commutes_with_the_xy_reflection(seed):
    """The x <-> y reflection is exact in floating point and a symmetry of the model, but
    it changes the order of the cell scan (x-major becomes y-major) and so the order of
    every contact list. A cycle without random moves (no horizontal moves, no MC: the
    dilation and the deterministic drop and roll) of the reflected packing must give the
    reflected positions (to round-off) and the same supporting triplets, as sets. Before
    the fix ~2 % of the triplets differed (9 of 431 here)."""
    p = sim.deposit(400, lx=7.0, ly=7.0, seed=seed)
    for k in range(2):
        p = sim.restructure(p, sim.RestructureParams(amplitude=0.1), seed=[seed, k])
    par = sim.RestructureParams(amplitude=0.1, horizontal_amplitude=0.0, mc_sweeps=0)
    a, ia = sim.restructure(p, par, seed=[seed, 9], return_info=True)
    b, ib = sim.restructure(_swap_xy(p), par, seed=[seed, 9], return_info=True)
    # random degeneracy nudges would not be reflected: the comparison needs none
    assert ia.n_nudges == ib.n_nudges == 0 and ia.n_stalled == ib.n_stalled == 0
    # float64 round-off through ~1e3 event-driven moves
    assert np.max(np.abs(_swap_xy(b).points - a.points)) < 1e-10
    differ = [i for i in range(a.n) if set(a.supports[i]) != set(b.supports[i])]
    assert differ == []


@pytest.fixture(scope="module")
def cycled_runs():
    """Six independent small packings (600 spheres on 8 x 8), 6 cycles of A = 0.1 each."""
    out = []
    for s in range(6):
        p = sim.deposit(600, lx=8.0, ly=8.0, seed=100 + s)
        drift = []
        for k in range(6):
            q0 = p.wrapped_points()
            p = sim.restructure(p, sim.RestructureParams(amplitude=0.1), seed=[100 + s, k])
            d = p.wrapped_points()[:, :2] - q0[:, :2]
            d -= np.array([p.lx, p.ly]) * np.round(d / np.array([p.lx, p.ly]))
            drift.append(d[~p.is_base].mean(axis=0))
        out.append((p, np.array(drift)))
    return out


def _support_offsets(p):
    """Horizontal vector from the centroid of each stable sphere's three supports to the
    sphere (minimum image)."""
    sup = p.supports
    ok = (~p.is_base) & p.stable & np.all(sup >= 0, axis=1)
    i = np.flatnonzero(ok)
    d = p.points[i, None, :2] - p.points[sup[i], :2]
    box = np.array([p.lx, p.ly])
    d -= box * np.round(d / box)
    return d.mean(axis=1)


def test_support_offsets_have_no_preferred_direction(cycled_runs):
    """Mean horizontal (sphere - support centroid) offset over the final packings of six
    independent runs: chi^2(2) test of ``sum (mean / SE)^2`` at level 1e-3 (offsets of
    the spheres of one packing are close to independent: ~3600 offsets). Before the fix:
    mean (+0.015, +0.005) d, chi^2 = 32 (p = 1e-7); after: chi^2 = 2.3."""
    off = np.concatenate([_support_offsets(p) for p, _ in cycled_runs])
    m = off.mean(axis=0)
    se = off.std(axis=0, ddof=1) / np.sqrt(len(off))
    chi2 = float(np.sum((m / se) ** 2))
    assert stats.chi2.sf(chi2, 2) > 1e-3, (m, se, chi2)
    # first circular harmonic of the offset directions, Rayleigh test at level 1e-3
    phi = np.arctan2(off[:, 1], off[:, 0])
    r = abs(np.mean(np.exp(1j * phi)))
    assert np.exp(-len(phi) * r * r) > 1e-3, r


def test_no_net_horizontal_drift(cycled_runs):
    """Mean horizontal displacement of the mobile spheres per cycle: zero within 4 SE
    (SE from the 36 cycle-to-cycle values, each a mean over ~590 spheres). A guard: the
    drift was not significant before the fix either."""
    dr = np.concatenate([d for _, d in cycled_runs])
    se = dr.std(axis=0, ddof=1) / np.sqrt(len(dr))
    assert np.all(np.abs(dr.mean(axis=0)) < 4 * se + 1e-12), (dr.mean(axis=0), se)


@pytest.mark.slow
def test_bridge_azimuths_are_flat():
    """Azimuths of the main axes of linear bridges pooled over the final packings of 12
    independent runs (N = 1000, 10 x 10, 12 cycles of A = 0.1): Rayleigh test at level
    1e-3. Before the fix: 975 azimuths, Rayleigh Z = 15.5 (p ~ 2e-7)."""
    az = []
    for s in range(12):
        p = sim.deposit(1000, lx=10.0, ly=10.0, seed=200 + s)
        for k in range(12):
            p = sim.restructure(p, sim.RestructureParams(amplitude=0.1), seed=[200 + s, k])
        t = sim.find_bridges(p).table
        a = np.asarray(t["azimuth"], float)[np.asarray(t["linear"], bool)]
        az.append(a[np.isfinite(a)])
    az = np.concatenate(az)
    assert len(az) > 500
    n = len(az)
    z = n * abs(np.mean(np.exp(1j * az))) ** 2
    p_rayleigh = np.exp(-z) * (1 + (2 * z - z * z) / (4 * n))
    assert p_rayleigh > 1e-3, (n, z)
