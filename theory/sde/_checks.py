"""Argument checks shared by the engines (integers, seeds, step sizes, CPUs, progress)."""

from __future__ import annotations

import math
import numbers
import os

__all__ = [
    "available_cpus",
    "check_dt",
    "check_n_paths",
    "check_params",
    "check_seed",
    "is_positive_int",
    "progress_bar",
]


def is_positive_int(x: object) -> bool:
    """An integer >= 1: Python or numpy integers, or integral reals such as 1e7."""
    if isinstance(x, bool):
        return False
    if isinstance(x, numbers.Integral):
        return int(x) >= 1
    return isinstance(x, numbers.Real) and math.isfinite(x) and x >= 1 and int(x) == x


def check_n_paths(n_paths: object) -> int:
    if not is_positive_int(n_paths):
        raise ValueError(f"simulate_paths: n_paths must be a positive integer, got {n_paths!r}")
    return int(n_paths)  # type: ignore[call-overload]


def check_seed(seed: object) -> int:
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f"simulate_paths: seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def check_dt(dt: object) -> float:
    """A finite real step > 0 (numpy scalars included, bools not)."""
    if not (
        isinstance(dt, numbers.Real) and not isinstance(dt, bool) and math.isfinite(dt) and dt > 0
    ):
        raise ValueError(f"simulate_paths: dt must be a finite real number > 0, got {dt!r}")
    return float(dt)


def check_params(params: object):
    """`params` if it is a `ModelParams` (validated at its construction), else TypeError."""
    from ..params import ModelParams

    if not isinstance(params, ModelParams):
        raise TypeError(
            f"simulate_paths: params must be a ModelParams, got {type(params).__name__}"
        )
    return params


def available_cpus() -> int:
    """CPUs this process may run on (affinity mask where available, else cpu_count)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def progress_bar(total: int, enabled: bool | None, desc: str):
    """A tqdm bar over paths (`enabled=None`: only on a terminal)."""
    from tqdm.auto import tqdm

    disable = (not enabled) if enabled is not None else None  # None: tqdm decides (tty)
    return tqdm(total=total, desc=desc, unit="path", disable=disable, leave=False)
