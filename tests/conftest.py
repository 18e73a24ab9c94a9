import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
os.environ.setdefault("MPLBACKEND", "Agg")

import jax
import pytest


@pytest.fixture
def x64():
    """Run a test body with float64 JAX (building blocks called outside hrcmap's wrappers)."""
    with jax.enable_x64(True):
        yield
