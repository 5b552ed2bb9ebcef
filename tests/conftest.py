"""Test configuration: JAX in float64 (set before jax is first imported)."""

import os

os.environ.setdefault("JAX_ENABLE_X64", "True")
os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402


@pytest.fixture
def rng():
    """A numpy Generator with a fixed seed."""
    import numpy as np

    return np.random.default_rng(20041015)
