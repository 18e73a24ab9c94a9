"""The ``[model]`` table of the ``linear`` kind: x' = A(p) x + b(p), x(0) = x0.

Format (issue #11, "bring your own controller")::

    [model]
    kind = "linear"
    states = ["x", "v"]
    A = [["0", "1"], ["-k/m", "-c/m"]]   # entries: numbers or expressions in parameters
    b = ["0", "k*x_r/m"]                 # optional constant input (default 0)
    x0 = [0.0, 0.0]                      # optional initial state (default 0)

    [model.parameters]                   # every name used above, with its default
    k = 100.0
    m = 2.0
    c = 5.0
    x_r = 0.1

Entries are checked by :func:`hrcmap.kinds._expr.compile_expr` (a whitelist over
:mod:`ast`, never :func:`eval`); every problem is an :class:`~hrcmap.InputError` naming
the entry (``model.A[1][0]``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from .._errors import InputError, suggest
from ._expr import Expr, check_name, compile_expr

__all__ = ["LinearModelSpec", "parse_linear_model", "MODEL_KEYS", "MIN_STATES", "MAX_STATES"]

#: Keys the ``[model]`` table of the linear kind accepts.
MODEL_KEYS = ("kind", "environment", "states", "A", "b", "x0", "parameters")
MIN_STATES, MAX_STATES = 2, 12


@dataclasses.dataclass(frozen=True, eq=False)
class LinearModelSpec:
    """A validated linear model x' = A(p) x + b(p), x(0) = x0.

    Fields: ``states`` (tuple of names, length n), ``parameters`` (name -> default
    value, in declaration order), ``A`` (n tuples of n :class:`~hrcmap.kinds._expr.Expr`),
    ``b`` (n :class:`~hrcmap.kinds._expr.Expr`), ``x0`` (tuple of n floats).
    """

    states: tuple[str, ...]
    parameters: dict[str, float]
    A: tuple[tuple[Expr, ...], ...]
    b: tuple[Expr, ...]
    x0: tuple[float, ...]

    @property
    def n(self) -> int:
        """Number of states."""
        return len(self.states)

    def _aot_key(self):
        # What the matrices' program follows from (hrcmap._aot): each entry's text is
        # compiled the same way by the same source.
        return (self.states, tuple(self.parameters.items()),
                tuple(tuple(e.text for e in row) for row in self.A),
                tuple(e.text for e in self.b), self.x0)

    @property
    def used_names(self) -> frozenset[str]:
        """The parameters that occur in A or b (a declared name may go unused)."""
        return frozenset().union(*(e.names for e in self._entries()))

    def _entries(self):
        for row in self.A:
            yield from row
        yield from self.b

    def _values(self, values: Mapping[str, Any], xp):
        """Defaults overridden by `values`; the batch shape of the declared ones given."""
        vals = {**self.parameters, **{k: v for k, v in values.items()
                                      if k in self.parameters}}
        shape = xp.broadcast_shapes(*(xp.shape(v) for v in vals.values()))
        return vals, shape

    def matrices(self, values: Mapping[str, Any]):
        """A and b at a batch of parameter points, with ``jax.numpy`` (jit-friendly).

        A pure function of `values` (the spec is static), so it can be traced under
        ``jax.jit``/``jax.vmap``; call it with float64 enabled (``hrcmap._x64.float64``)
        for float64 results.

        **Arguments:**

        - `values`: parameter name -> scalar or array (batch shape, broadcast against
          each other). Declared parameters not given take their defaults; names that are
          not declared parameters are ignored.

        **Returns:** ``(A, b)``: arrays of shape ``(*batch, n, n)`` and ``(*batch, n)``.
        """
        import jax.numpy as jnp

        vals, shape = self._values(values, jnp)
        A = jnp.stack([jnp.stack([e(vals, shape) for e in row], axis=-1) for row in self.A],
                      axis=-2)
        b = jnp.stack([e(vals, shape) for e in self.b], axis=-1)
        return A, b

    def matrices_numpy(self, values: Mapping[str, Any]):
        """A and b with ``numpy`` in float64, independent of JAX (for re-verification).

        **Arguments:**

        - `values`: as for :meth:`matrices`.

        **Returns:** ``(A, b)``: float64 arrays of shape ``(*batch, n, n)`` and
        ``(*batch, n)`` (overflow gives ``inf``, a domain error ``NaN``).
        """
        vals, shape = self._values(values, np)
        A = np.stack([np.stack([e.numpy(vals, shape) for e in row], axis=-1)
                      for row in self.A], axis=-2)
        b = np.stack([e.numpy(vals, shape) for e in self.b], axis=-1)
        return A, b

    def x0_array(self, shape: tuple[int, ...] = ()) -> np.ndarray:
        """The initial state broadcast to a batch.

        **Arguments:**

        - `shape`: the batch shape.

        **Returns:** a float64 array of shape ``(*shape, n)``.
        """
        return np.broadcast_to(np.asarray(self.x0, dtype=np.float64),
                               (*tuple(shape), self.n)).copy()

    def is_multi_affine(self, names: Iterable[str]) -> bool:
        """Whether every entry of A is affine in each of `names` separately.

        Multi-affine means degree <= 1 in each name with the others held fixed
        (products of distinct names allowed); it is decided symbolically from the syntax
        tree (:meth:`~hrcmap.kinds._expr.Expr.degree`), conservatively: True is a proof,
        False may be returned for an entry that simplifies to an affine one (``k*k/k``).
        When True, A(p)^T P + P A(p) is multi-affine in those names, so an LMI holding at
        the vertices of a box of them holds on the whole box (model.md §3, robust
        certificates: quadratic stability).

        **Arguments:**

        - `names`: the parameter names spanning the box (e.g. the swept ones).

        **Returns:** True when every entry of A has degree <= 1 in every one of `names`.
        """
        names = tuple(names)
        return all(e.degree(p) <= 1 for row in self.A for e in row for p in names)


def _field(prefix: str, key: Any) -> str:
    """A one-line field for a TOML key (quoted keys may hold anything, newlines too)."""
    if isinstance(key, str) and key.isascii() and key.isidentifier():
        return f"{prefix}.{key}"
    return f"{prefix}[{key!r}]"


def _finite(value: Any, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(field, f"must be a number, got {value!r:.60}")
    try:
        out = float(value)
    except OverflowError:
        out = math.inf
    if not math.isfinite(out):
        raise InputError(field, "must be finite (got a NaN, an infinity or a number too "
                                "large for float64)")
    return out


def _vector_length(value: Any, n: int, field: str, what: str) -> list:
    if not isinstance(value, list):
        raise InputError(field, f"must be a list of {n} {what} (one per state)")
    if len(value) != n:
        raise InputError(field, f"has {_n_entries(len(value))}; the model has {n} states, so "
                                f"it needs {n} (one per state)")
    return value


def parse_linear_model(model: Mapping[str, Any]) -> LinearModelSpec:
    """Validate the ``[model]`` table of the ``linear`` kind (format: module docstring).

    Checks, each failure an :class:`~hrcmap.InputError` naming the entry: only known keys;
    ``states`` a list of 2..12 unique valid names; ``[model.parameters]`` a table of
    valid, non-reserved names (not state names) to finite numbers; ``A`` an n x n list of
    lists (``model.A`` when the row count or a common row length is wrong,
    ``model.A[i]`` for one bad row) of numbers or expressions in declared parameters;
    ``b`` (optional, default 0) n entries likewise; ``x0`` (optional, default 0) n finite
    numbers. A declared parameter that no entry uses is allowed.

    **Arguments:**

    - `model`: the raw ``[model]`` table (``tomllib`` output), with or without
      ``kind = "linear"``; ``environment``, if present, must be ``"none"``. Not modified.

    **Returns:** the validated :class:`LinearModelSpec`.
    """
    if not isinstance(model, Mapping):
        raise InputError("model", "must be a table")
    for key in model:
        if key not in MODEL_KEYS:
            hint = suggest(str(key), MODEL_KEYS)
            if not hint and "parameters" in model:
                hint = "; parameter values go in [model.parameters]"
            elif not hint:
                hint = "; declare parameters in [model.parameters]"
            raise InputError(_field("model", key), "unknown key" + hint)
    if "kind" in model and model["kind"] != "linear":
        raise InputError("model.kind", f"parse_linear_model got kind {model['kind']!r:.40}")
    if model.get("environment", "none") != "none":
        raise InputError("model.environment", "the linear kind has no environment; model "
                                              "contact in A and b instead")
    states = _parse_states(model.get("states"))
    n = len(states)
    parameters = _parse_parameters(model.get("parameters", {}), states)
    declared = set(parameters)

    A = model.get("A")
    if A is None:
        raise InputError("model.A", f"is required: a list of {n} rows of {n} entries")
    if not isinstance(A, list) or not all(isinstance(r, list) for r in A):
        raise InputError("model.A", f"must be a list of {n} rows, each a list of {n} entries "
                                    "(numbers or expressions)")
    lengths = {len(r) for r in A}
    if len(A) != n:
        raise InputError("model.A", f"has {len(A)} rows; the model has {n} states, so A must "
                                    f"be {n}x{n} (one row per state)")
    if len(lengths) == 1 and n not in lengths:
        raise InputError("model.A", f"is {n}x{lengths.pop()}, not square; it must be {n}x{n} "
                                    "(one column per state)")
    for i, row in enumerate(A):
        if len(row) != n:
            raise InputError(f"model.A[{i}]", f"has {_n_entries(len(row))}; every row of A "
                                              f"needs {n} (one per state)")
    A_expr = tuple(tuple(compile_expr(_entry(v, f"model.A[{i}][{j}]"), declared,
                                      f"model.A[{i}][{j}]")
                         for j, v in enumerate(row)) for i, row in enumerate(A))

    b = _vector_length(model.get("b", [0.0] * n), n, "model.b", "entries")
    b_expr = tuple(compile_expr(_entry(v, f"model.b[{i}]"), declared, f"model.b[{i}]")
                   for i, v in enumerate(b))
    x0 = _vector_length(model.get("x0", [0.0] * n), n, "model.x0", "numbers")
    x0 = tuple(_finite(v, f"model.x0[{i}]") for i, v in enumerate(x0))
    return LinearModelSpec(states=states, parameters=parameters, A=A_expr, b=b_expr, x0=x0)


def _n_entries(count: int) -> str:
    return f"{count} entry" if count == 1 else f"{count} entries"


def _entry(value: Any, field: str):
    if isinstance(value, bool) or not isinstance(value, str | int | float):
        raise InputError(field, f"must be a number or a string expression such as '-k/m', "
                                f"got {value!r:.60}")
    return value


def _parse_states(states: Any) -> tuple[str, ...]:
    if states is None:
        raise InputError("model.states", 'is required: a list of state names, e.g. '
                                         '["x", "v"]')
    if not isinstance(states, list) or not states:
        raise InputError("model.states", 'must be a non-empty list of names, e.g. ["x", "v"]')
    if not MIN_STATES <= len(states) <= MAX_STATES:
        raise InputError("model.states", f"has {len(states)} states; between {MIN_STATES} "
                                         f"and {MAX_STATES} are supported")
    seen: list[str] = []
    for i, s in enumerate(states):
        field = f"model.states[{i}]"
        check_name(s, field)
        if s in seen:
            raise InputError(field, f"duplicate state '{s}'")
        seen.append(s)
    for i, s in enumerate(states):
        # x_eq as a state next to x would shadow x's output variable x_eq
        check_name(s, f"model.states[{i}]", states=[t for t in states if t != s])
    return tuple(states)


def _parse_parameters(params: Any, states: tuple[str, ...]) -> dict[str, float]:
    if not isinstance(params, Mapping):
        raise InputError("model.parameters", "must be a table of name = default value "
                                             "([model.parameters])")
    out: dict[str, float] = {}
    for name, value in params.items():
        field = _field("model.parameters", name)
        check_name(name, field, states=states)
        if name in states:
            raise InputError(field, f"'{name}' is also a state; rename one of them")
        out[name] = _finite(value, field)
    return out
