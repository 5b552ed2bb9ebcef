"""The drop and roll's height order (sim.engine.ordering): a radix sort that must give
numpy's stable argsort, element for element."""

import numpy as np
import pytest

from sim.engine.ordering import height_order, order_workspace, ties_by_rank


@pytest.mark.parametrize("n", [0, 1, 2, 7, 300, 2200, 20000])
@pytest.mark.parametrize("kind", ["uniform", "ties", "lattice", "narrow", "near pairs"])
def test_height_order_is_the_stable_argsort(n, kind):
    """Heights spread over 0.5-40 d (every exponent byte differs), a few repeated values
    (ties kept in input order), heights on a 0.05 d lattice, heights within 1e-12 of
    each other (only the lowest mantissa bytes differ: beyond a few keys, the insertion
    sort's budget is exceeded and the full radix sort takes over), and heights of which
    a fifth lie within 1e-9 d above or below another one (the same upper 32 bits, so
    that the insertion sort orders them)."""
    rng = np.random.default_rng(n + len(kind))
    if kind == "uniform":
        k = rng.uniform(0.5, 40.0, n)
    elif kind == "ties":
        k = rng.choice(rng.uniform(0.5, 3.0, 5), n)
    elif kind == "lattice":
        k = 0.5 + 0.05 * rng.integers(0, 50, n)
    elif kind == "narrow":
        k = 7.25 + 1e-12 * rng.integers(0, 1000, n)
    else:
        k = rng.uniform(0.5, 40.0, n)
        twin = rng.random(n) < 0.2
        k[twin] = k[rng.integers(0, n, twin.sum())] + rng.uniform(-1e-9, 1e-9, twin.sum())
    buf = np.full(max(n, 1) + 3, np.nan)  # only keys[:n] are read
    buf[:n] = k
    order = height_order(buf, n, *order_workspace(max(n, 1) + 3))
    assert np.array_equal(order, np.argsort(k, kind="stable"))


@pytest.mark.parametrize("n", [0, 1, 2, 9, 300, 5000])
@pytest.mark.parametrize("kind", ["uniform", "ties", "lattice"])
def test_ties_by_rank_orders_by_key_then_rank(n, kind):
    """Items listed in an arbitrary order, a rank for each: `height_order` then
    `ties_by_rank` give the order by key, ties by rank (numpy's lexsort), whatever the
    listing: the drop and roll lists in memory order and breaks ties in scan order."""
    rng = np.random.default_rng(7 * n + len(kind))
    m = n + 11  # items the listing is drawn from
    if kind == "uniform":
        key_of = rng.uniform(0.5, 40.0, m)
    elif kind == "ties":
        key_of = rng.choice(rng.uniform(0.5, 3.0, 4), m)
    else:
        key_of = 0.5 + 0.05 * rng.integers(0, 30, m)
    rank = rng.permutation(m).astype(np.int64)
    item = rng.choice(m, n, replace=False).astype(np.int64)  # the listing
    keys = key_of[item].copy()
    ws = order_workspace(max(n, 1))
    order = height_order(keys, n, *ws).copy()
    ties_by_rank(order, n, ws[2], item, rank)
    expected = np.lexsort((rank[item], keys))
    assert np.array_equal(order, expected)
    if kind != "uniform" and n >= 300:
        # ties were there to break: the rank order is not the listing order
        assert not np.array_equal(height_order(keys, n, *ws), expected)
