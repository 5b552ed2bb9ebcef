"""The software prefetch of the numba kernels (sim.engine.prefetch): it compiles for the
arrays the drop and roll prefetches from, reads and writes nothing, and refuses what is
not an array element."""

import numpy as np
import pytest
from numba import njit
from numba.core.errors import TypingError

from sim.engine.prefetch import prefetch


@njit
def _sum_with_prefetch(a2, a1, idx):
    s = 0.0
    for k in range(idx.shape[0]):
        if k + 1 < idx.shape[0]:
            prefetch(a2, idx[k + 1])
            prefetch(a1, np.int32(idx[k + 1]))
        j = idx[k]
        s += a2[j, 0] + a2[j, 1] + a1[j]
    return s


def test_prefetch_changes_nothing():
    rng = np.random.default_rng(5)
    a2 = rng.random((1000, 3))
    a1 = rng.integers(0, 9, 1000).astype(np.int32)
    idx = rng.integers(0, 1000, 5000)
    before = (a2.copy(), a1.copy())
    got = _sum_with_prefetch(a2, a1, idx)
    assert got == sum(a2[j, 0] + a2[j, 1] + a1[j] for j in idx)
    assert np.array_equal(a2, before[0]) and np.array_equal(a1, before[1])


def test_prefetch_refuses_a_scalar():
    @njit
    def bad(x):
        prefetch(x, 0)

    with pytest.raises(TypingError):
        bad(1.0)
