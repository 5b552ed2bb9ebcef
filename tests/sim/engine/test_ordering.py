"""The drop and roll's height order (sim.engine.ordering): a radix sort that must give
numpy's stable argsort, element for element."""

import numpy as np
import pytest

from sim.engine.ordering import height_order, order_workspace


@pytest.mark.parametrize("n", [0, 1, 2, 7, 300, 2200, 20000])
@pytest.mark.parametrize("kind", ["uniform", "ties", "lattice", "narrow"])
def test_height_order_is_the_stable_argsort(n, kind):
    """Heights spread over 0.5-40 d (every exponent byte differs), a few repeated values
    (ties kept in input order), heights on a 0.05 d lattice, and heights within 1e-12 of
    each other (only the lowest mantissa bytes differ)."""
    rng = np.random.default_rng(n + len(kind))
    if kind == "uniform":
        k = rng.uniform(0.5, 40.0, n)
    elif kind == "ties":
        k = rng.choice(rng.uniform(0.5, 3.0, 5), n)
    elif kind == "lattice":
        k = 0.5 + 0.05 * rng.integers(0, 50, n)
    else:
        k = 7.25 + 1e-12 * rng.integers(0, 1000, n)
    buf = np.full(max(n, 1) + 3, np.nan)  # only keys[:n] are read
    buf[:n] = k
    order = height_order(buf, n, *order_workspace(max(n, 1) + 3))
    assert np.array_equal(order, np.argsort(k, kind="stable"))
