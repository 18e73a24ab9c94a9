"""Float64 inside hrcmap without flipping the user's global JAX configuration."""

from __future__ import annotations

import functools

import jax

__all__ = ["float64"]


def float64(fn):
    """Run `fn` with ``jax_enable_x64`` on, scoped to the call (thread-local context).

    JIT caches are keyed on the flag, so functions compiled here stay float64 and the
    caller's own JAX code keeps whatever precision it chose.
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with jax.enable_x64(True):
            return fn(*args, **kwargs)

    return wrapper
