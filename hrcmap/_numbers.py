"""Numbers written as expressions in a config: ``"pi/2"``, ``"-3*pi/4"`` (shared by the sweep
and certify configs; parsed with :mod:`ast` over a whitelist, never ``eval``)."""

from __future__ import annotations

import ast
import math
from typing import Any

from ._errors import InputError

__all__ = ["number_value"]

_EXPR_MAX_CHARS = 200
_BINOPS = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b,
           ast.Mult: lambda a, b: a * b, ast.Div: lambda a, b: a / b}


def _eval_node(node: ast.AST) -> float:
    # A whitelist: anything else (names but pi, calls, attributes, **) is refused.
    if isinstance(node, ast.Expression):
        return _eval_node(node.body)
    if isinstance(node, ast.Constant) and type(node.value) in (int, float):
        return float(node.value)
    if isinstance(node, ast.Name) and node.id == "pi":
        return math.pi
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.UAdd | ast.USub):
        v = _eval_node(node.operand)
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        return _BINOPS[type(node.op)](_eval_node(node.left), _eval_node(node.right))
    raise ValueError(type(node).__name__)


def number_value(value: Any, field: str) -> float:
    """A finite number from a config value: a TOML number or a string expression of
    numbers, ``pi``, ``+ - * /`` and parentheses (``"pi/2"``, ``"-3*pi/4"``).

    The expression is parsed with :mod:`ast` and evaluated over a whitelist of node types;
    nothing is ever passed to ``eval``.

    **Arguments:**

    - `value`: the value as parsed from TOML.
    - `field`: the config key, for the error (e.g. ``"sweep.theta_mod.stop"``).

    **Returns:** the value as a float. **Raises:** :class:`InputError` naming `field` for
    anything else, a malformed expression, a division by zero or a non-finite result.
    """
    if isinstance(value, str):
        text = value.strip()
        if not text or len(text) > _EXPR_MAX_CHARS:
            raise InputError(field, f"must be a number or an expression such as \"pi/2\" (at "
                                    f"most {_EXPR_MAX_CHARS} characters), got {value!r}")
        try:
            result = _eval_node(ast.parse(text, mode="eval"))
        except ZeroDivisionError:
            raise InputError(field, f"{value!r} divides by zero") from None
        except (SyntaxError, ValueError, OverflowError, RecursionError, MemoryError):
            raise InputError(field, f"must be a number or an expression of numbers, pi, "
                                    f"+ - * / and parentheses (e.g. \"3*pi/4\"), got "
                                    f"{value!r}") from None
        if not math.isfinite(result):
            raise InputError(field, f"{value!r} is not finite")
        return result
    return _num(value, field)


def _num(value, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(field, f"must be a number, got {value!r}")
    try:
        value = float(value)
    except OverflowError:  # a TOML integer beyond float range
        raise InputError(field, "is too large for a float64") from None
    if not math.isfinite(value):
        raise InputError(field, "must be finite (got a NaN or infinity)")
    return value
