"""Worker pools share the cores: each worker's numba threads (the MC's tiles) are its
share, so that chains in parallel do not oversubscribe the machine."""

import os

import numba
import pytest

import sim
from sim.chains.pool import process_pool, threads_per_worker


def _threads(_):
    import numba

    return numba.get_num_threads()


def test_threads_per_worker():
    cores = os.cpu_count() or 1
    for w in (1, 2, 3, 64):
        assert threads_per_worker(w) == max(1, cores // w)


def test_workers_run_on_their_share():
    with process_pool(2) as ex:
        got = list(ex.map(_threads, range(4)))
    assert got == [threads_per_worker(2)] * 4


def test_thread_counts_are_validated():
    top = numba.config.NUMBA_NUM_THREADS
    before = numba.get_num_threads()
    for bad in (0, -1, top + 1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="threads must be an integer from 1"):
            sim.set_mc_threads(bad)
    assert numba.get_num_threads() == before
    sim.set_mc_threads(1)
    try:
        assert numba.get_num_threads() == 1
    finally:
        numba.set_num_threads(before)
    p = sim.deposit(60, lx=4.0, ly=4.0, seed=1)
    with pytest.raises(ValueError, match="restructure: threads"):
        sim.restructure(p, seed=1, threads=0)
