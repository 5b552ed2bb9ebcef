"""Validators of the chain settings that are not restructuring parameters (those are
validated by `sim.engine.restructure.RestructureParams`, and only there).

Each validator names the parameter and its allowed range in its `ValueError`."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

MAX_N = 1_000_000
MAX_CONFIGS = 1_000_000
MAX_SEED = 2**63 - 1
PHI_MAX_PHYSICAL = 0.7405  # close packing (pi / sqrt 18)


def check_int(name: str, value: Any, lo: int, hi: int) -> int:
    """An integer (or an integral float) in ``[lo, hi]``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ValueError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if not lo <= value <= hi:
        raise ValueError(f"{name} = {value} is out of range: must be in [{lo}, {hi}]")
    return value


def check_float(name: str, value: Any, lo: float, hi: float, *, open_lo: bool = False) -> float:
    """A finite number in ``[lo, hi]`` (``(lo, hi]`` with `open_lo`)."""
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v > hi or v < lo or (open_lo and v == lo):
        lo_s = f"({lo}" if open_lo else f"[{lo}"
        raise ValueError(f"{name} = {value!r} is out of range: must be in {lo_s}, {hi}]")
    return v


def check_n(n: Any) -> int:
    """Number of mobile spheres, 1 .. `MAX_N`."""
    return check_int("n (number of spheres)", n, 1, MAX_N)


def check_seed(seed: Any) -> int:
    """A master seed, 0 .. 2^63 - 1."""
    return check_int("seed", seed, 0, MAX_SEED)


def check_target_phi(phi: Any) -> float:
    """A target bulk volume fraction, 0 < phi <= close packing (0.7405)."""
    return check_float("phi (target volume fraction)", phi, 0.0, PHI_MAX_PHYSICAL, open_lo=True)
