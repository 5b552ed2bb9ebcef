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


def _run(pos, mobile, *, skin, delta=0.1, list_start=comp.MC_LIST_START, sweeps=40):
    q = pos.copy()
    gi, gf = make_grid(6.0, 6.0, q[:, 2].min() - 0.5, q[:, 2].max() + 1.0, 1.0 + skin + 1e-9)
    out = comp.mc_compress(q, mobile, gi, gf, delta, 0.02, sweeps, 0, 0.0, 7, skin, list_start)
    return q, out


def _min_distance(q):
    d = q[:, None, :] - q[None, :, :]
    d[..., :2] -= 6.0 * np.round(d[..., :2] / 6.0)
    r = np.sqrt((d**2).sum(-1))
    r[np.diag_indices(len(q))] = np.inf
    return r.min()


@pytest.mark.parametrize("delta", [0.1, 0.6])
def test_result_does_not_depend_on_the_lists(dilated, delta):
    """Skins 0.1 and 0.6 (many and few re-references; with delta = 0.6 most trials are
    longer than skin / 2 and go through the reference-cell test) and lists that start
    with room for 2 neighbours (grown many times) give the same accepted moves, bit for
    bit, and a packing without overlaps (beyond the 1e-9 d round-off that the deposit's
    exact contacts carry)."""
    pos, mobile = dilated
    ref, out = _run(pos, mobile, skin=0.4, delta=delta)
    assert out[0] > 0
    for kw in (dict(skin=0.1), dict(skin=0.6), dict(skin=0.4, list_start=2)):
        q, o = _run(pos, mobile, delta=delta, **kw)
        assert o[:3] == out[:3], kw
        assert np.array_equal(q, ref), kw
    assert _min_distance(ref) >= 1.0 - 1e-9
    assert ref[:, 2].min() >= 0.5


def test_list_capacity_bound():
    """((3 + s) / (1 - s))^3 + 1: at s = 0.4, (3.4 / 0.6)^3 = 181.96 -> 182 (references
    >= 0.6 apart)."""
    assert comp.list_capacity(0.4) == 182
