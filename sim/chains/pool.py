"""The pool of worker processes that runs chains in parallel (`run_ensemble`,
`calibration_for`, `bridgestat study --workers`).

Workers start from a forkserver (never fork a process that may already run threads:
JAX, Dask, BLAS, numba's), and each sets numba's thread count to its share of the
cores, ``cores // workers`` (at least 1), so that chains in parallel do not
oversubscribe the machine when their MC runs on tiles (`sim.engine.domains`, more than
`RestructureParams.mc_block` mobile spheres). No result depends on the thread count.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor


def threads_per_worker(workers: int) -> int:
    """numba threads of each of ``workers`` worker processes: ``cores // workers``, >= 1."""
    return max(1, (os.cpu_count() or 1) // max(int(workers), 1))


def _init_worker(threads: int) -> None:
    import numba

    from ..engine.restructure import set_mc_threads

    set_mc_threads(max(1, min(int(threads), int(numba.config.NUMBA_NUM_THREADS))))


def process_pool(workers: int, preload: Sequence[str] = ("sim",)) -> ProcessPoolExecutor:
    """A `ProcessPoolExecutor` of ``workers`` processes (module docstring); ``preload``:
    modules the forkserver imports once, not each worker."""
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(preload))
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=ctx,
        initializer=_init_worker,
        initargs=(threads_per_worker(workers),),
    )
