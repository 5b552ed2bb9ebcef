"""The MC compression's random stream (sim.engine.streams, sim.engine.compression):
xoshiro256** drawn inline, against numba's Mersenne Twister of earlier versions."""

import importlib

import numpy as np
import pytest
from numba import njit

import sim
from sim.engine import streams

comp = importlib.import_module("sim.engine.compression")

_M64 = (1 << 64) - 1


def _rotl(x, k):
    return ((x << k) | (x >> (64 - k))) & _M64


def _reference_xoshiro(s):
    """xoshiro256** in Python integers (Blackman & Vigna's reference C, line by line)."""
    out = (_rotl((s[1] * 5) & _M64, 7) * 9) & _M64
    t = (s[1] << 17) & _M64
    s[2] ^= s[0]
    s[3] ^= s[1]
    s[1] ^= s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s[3] = _rotl(s[3], 45)
    return out


def test_stream_is_xoshiro256starstar():
    s = streams.stream_state(12345)
    ref = [int(x) for x in s]
    got = [int(streams.next_u64(s)) for _ in range(200)]
    assert got == [_reference_xoshiro(ref) for _ in range(200)]
    assert np.array_equal(streams.stream_state(12345), streams.stream_state(12345))
    ss = np.random.SeedSequence(7)
    assert np.array_equal(streams.stream_state(ss), streams.stream_state(ss))  # not advanced
    assert not np.array_equal(streams.stream_state(1), streams.stream_state(2))


@njit
def _draw(s, n, k):
    c = np.zeros(n, dtype=np.int64)
    u = np.empty(k)
    for a in range(k):
        c[streams.below(s, n)] += 1
        u[a] = streams.uniform(s)
    return c, u


def test_below_and_uniform_are_uniform():
    """700000 draws of `below(7)`: chi-square with 6 degrees of freedom below its 1 %
    point 16.81; uniforms in [0, 1) with mean 1/2 within 4 standard errors
    (sqrt(1/12 / k))."""
    k = 700_000
    c, u = _draw(streams.stream_state(1), 7, k)
    assert c.sum() == k
    e = k / 7
    assert ((c - e) ** 2 / e).sum() < 16.81
    assert u.min() >= 0.0 and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 4 * np.sqrt(1 / 12 / k)


def test_generator_is_validated():
    pos = np.zeros((1, 3))
    with pytest.raises(ValueError, match="generator"):
        comp.mc_compress(
            pos,
            np.zeros(1, np.int64),
            np.ones(3, np.int64),
            np.ones(3),
            0.1,
            0.02,
            1,
            0,
            0.0,
            1,
            0.4,
            generator="pcg",
        )


def _chain(seed, cycles, burn, pr=None, n=1000, side=6.7):
    p = sim.deposit(n, lx=side, ly=side, seed=11)
    pr = sim.RestructureParams() if pr is None else pr
    obs = []
    for c in range(burn + cycles):
        p, info = sim.restructure(p, pr, seed=[seed, c], return_info=True)
        assert info.n_unstable == 0
        if c >= burn:
            obs.append((sim.coordination(p), sim.volume_fraction(p), sim.mutual_fraction(p)))
    return np.array(obs)


def _block_stats(x, nblocks):
    b = x[: len(x) // nblocks * nblocks].reshape(nblocks, -1, x.shape[1]).mean(axis=1)
    return b.mean(axis=0), b.std(axis=0, ddof=1) / np.sqrt(nblocks)


def _assert_same_steady_state(a, b, cycles, nblocks, names=("a", "b")):
    """Block means of the (cycles, 3) series ``a`` and ``b`` (Z, bulk Phi, mutual
    fraction: the fraction of mobile spheres in mutual pairs, which is the fraction in
    bridges, `sim.mutual_fraction`) agree: blocks at least twice the integrated
    autocorrelation time, then a two-sample z test, |z| < 2.94 on each of the three (1 %
    family-wise, Bonferroni)."""
    for series in (a, b):
        for k in range(3):
            assert 2 * sim.autocorrelation_time(series[:, k]) <= cycles // nblocks
    m_a, se_a = _block_stats(a, nblocks)
    m_b, se_b = _block_stats(b, nblocks)
    z = (m_a - m_b) / np.sqrt(se_a**2 + se_b**2)
    msg = f"{names[0]} {m_a} +- {se_a}, {names[1]} {m_b} +- {se_b}, z {z}"
    print(msg)
    assert np.all(np.abs(z) < 2.94), msg


@pytest.mark.slow
def test_new_stream_gives_the_same_steady_state(monkeypatch):
    """Two N = 1000 chains (default cycle, 6.7 x 6.7 d cell, independent seeds), one with
    the xoshiro256** MC stream and one with the Mersenne Twister stream of earlier
    versions; 20 cycles of burn-in, then 160 cycles in 16 blocks of 10 (checked: at least
    twice the integrated autocorrelation time of each series). Two-sample z test on the
    block means of Z, bulk Phi and fraction in mutual pairs, at 1 % family-wise
    (Bonferroni over the three: |z| < 2.94 each). Measured (z): Z 4.6018 +- 0.0019 vs
    4.5994 +- 0.0030 (0.68), Phi 0.53069 +- 0.00031 vs 0.53079 +- 0.00019 (-0.25), mutual
    fraction 0.8367 +- 0.0010 vs 0.8346 +- 0.0009 (1.48); the test resolves shifts of
    ~0.01 in Z, ~0.001 in Phi, ~0.004 in the mutual fraction."""
    burn, cycles, nblocks = 20, 160, 16
    new = _chain(1, cycles, burn)
    monkeypatch.setattr(comp, "MC_GENERATOR", "mt19937")
    old = _chain(2, cycles, burn)
    _assert_same_steady_state(new, old, cycles, nblocks, ("new", "old"))


@pytest.fixture(scope="module")
def uniform_chain_2000():
    """The uniform-choice chain the tiled ones are compared with (20 + 160 cycles)."""
    return _chain(4, 160, 20, n=2000, side=11.5)


@pytest.mark.slow
@pytest.mark.parametrize("tile_sweeps", [1, sim.RestructureParams().mc_tile_sweeps])
def test_mc_tiles_give_the_same_steady_state(uniform_chain_2000, tile_sweeps):
    """Trials on checkerboard tiles (`sim.engine.domains`, as for more than
    `RestructureParams.mc_block` mobile spheres; here N = 2000 in an 11.5 x 11.5 d cell
    with mc_block = 500: 2 x 2 tiles of 4 columns, a random shift and colour order every
    sweep, or every `mc_tile_sweeps` = 10 sweeps (the default), ~1 % of the trials lost
    at the boundaries) against the uniform choice: two chains with independent seeds,
    compared as in `test_new_stream_gives_the_same_steady_state` (20 cycles of burn-in,
    160 cycles in 16 blocks, two-sample z on Z, bulk Phi and the fraction in mutual
    pairs, |z| < 2.94 each for 1 % family-wise)."""
    burn, cycles, nblocks = 20, 160, 16
    dom = importlib.import_module("sim.engine.domains")
    assert dom.tile_layout(np.array([8, 8, 20]), 1900, 500) == (2, 2, 1)
    pr = sim.RestructureParams(mc_block=500, mc_tile_sweeps=tile_sweeps)
    tiled = _chain(3, cycles, burn, pr, n=2000, side=11.5)
    _assert_same_steady_state(
        tiled, uniform_chain_2000, cycles, nblocks, (f"tiles x{tile_sweeps}", "uniform")
    )


@pytest.mark.slow
def test_mc_slabs_give_the_same_steady_state():
    """Trials on slabs of whole cell layers (`sim.engine.domains`, for a box too narrow
    for tiles: N = 2200 in a 10 x 10 d cell, 7 columns of MC cells a side, with
    mc_block = 1024: its ~22 layers cut into 4 slabs, two colours of two, the tiling
    redrawn every `mc_tile_sweeps` = 10 sweeps, ~0.35 % of the trials lost at the
    faces; on all cores, which the result does not depend on) against the uniform
    choice at the same N and cell: two chains with independent seeds, compared as in
    `test_new_stream_gives_the_same_steady_state` (20 cycles of burn-in, 160 cycles in 16
    blocks, two-sample z on Z, bulk Phi and the fraction in mutual pairs, |z| < 2.94
    each for 1 % family-wise)."""
    burn, cycles, nblocks = 20, 160, 16
    dom = importlib.import_module("sim.engine.domains")
    assert dom.tile_layout(np.array([7, 7, 22]), 2200, 1024) == (1, 1, 4)
    pr = sim.RestructureParams(mc_block=1024)
    slabs = _chain(5, cycles, burn, pr, n=2200, side=10.0)
    uniform = _chain(6, cycles, burn, n=2200, side=10.0)
    _assert_same_steady_state(slabs, uniform, cycles, nblocks, ("slabs", "uniform"))
