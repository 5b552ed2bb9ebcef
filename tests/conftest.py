"""Test configuration: JAX in float64 (set before jax is first imported)."""

import os

os.environ.setdefault("JAX_ENABLE_X64", "True")
os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

# Randomised tests use fixed seeds: hypothesis runs derandomized (the same examples every run)
# unless HYPOTHESIS_PROFILE=explore is set to search new examples locally.
settings.register_profile("fixed", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "fixed"))


@pytest.fixture
def rng():
    """A numpy Generator with a fixed seed."""
    import numpy as np

    return np.random.default_rng(20041015)
