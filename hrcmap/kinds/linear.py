"""The ``linear`` kind: any parametric linear model x' = A(p) x + b(p), defined in the
config (docs/model.md §7.3)::

    [model]
    kind = "linear"
    states = ["x", "v"]
    A = [["0", "1"], ["-k/m", "-c/m"]]   # entries: arithmetic in parameter names
    b = ["0", "k*x_r/m"]                 # optional constant input (default 0)
    x0 = [0.0, 0.0]                      # optional initial state (default 0)

    [model.parameters]                   # every name used above, with its default
    k = 100.0
    m = 2.0
    c = 5.0
    x_r = 0.1

Entries are parsed by a small safe parser (:mod:`._expr`: numbers, names, + - * / **,
unary minus, parentheses, sqrt/exp/log/sin/cos/tan/abs/pi; never ``eval``). A bad entry
exits 2 naming it (``model.A[1][0]``) and the offending token. The kind unbound (before a
config binds it) has no parameters; :meth:`Linear.bind` returns one bound to its model.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .._aot import kernel_call
from .._x64 import float64
from ._linear_kind import LinearKind
from ._linear_model import LinearModelSpec, parse_linear_model
from .base import ParamSpec

__all__ = ["Linear"]


@functools.cache
def _matrices_kernel():
    """``spec.matrices`` compiled once per model and batch shape (the spec is static,
    hashed by identity: one per parsed config). Op by op, the entries of a 6-state model
    took ~70% of a sweep chunk's time (~450 dispatches a chunk)."""
    import jax

    return jax.jit(lambda values, *, spec: spec.matrices(values), static_argnames="spec")

_MODEL_KEYS = ("states", "A", "b", "x0", "parameters")


class Linear(LinearKind):
    """A user-defined linear model (module docstring)."""

    name = "linear"
    description = "a linear model x' = A(p) x + b(p) defined in the config"
    model_keys = _MODEL_KEYS

    def __init__(self, spec: LinearModelSpec | None = None):
        self.spec = spec

    def bind(self, model: dict):
        env = {k: model[k] for k in ("environment",) if k in model}
        spec = parse_linear_model({k: v for k, v in model.items() if k != "environment"})
        return Linear(spec), env

    def states(self, cfg=None):
        return self.spec.states if self.spec is not None else ()

    def parameters(self):
        if self.spec is None:
            return {}
        return {k: ParamSpec(k, float(v), "declared in [model.parameters]", "",
                             -math.inf, math.inf) for k, v in self.spec.parameters.items()}

    def multi_affine(self, names) -> bool:
        return self.spec.is_multi_affine(names)

    @float64
    def matrices(self, values):
        used = {k: np.asarray(v, dtype=np.float64) for k, v in values.items()
                if k in self.spec.parameters}
        # From the stored executable where there is one (hrcmap._aot).
        A, b = kernel_call(_matrices_kernel, "linear-matrices", used, spec=self.spec)
        return np.asarray(A, dtype=np.float64), np.asarray(b, dtype=np.float64)

    def x0(self, values, cfg):
        return np.asarray(self.spec.x0_array(), dtype=np.float64)
