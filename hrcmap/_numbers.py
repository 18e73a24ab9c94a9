"""The one safe arithmetic language of the configuration (parsed with :mod:`ast` over a
whitelist, never ``eval``), in two uses:

- **numbers** written as expressions, ``"pi/2"``, ``"-3*pi/4"`` (sweep and certify
  configs, ``[model]`` values): :func:`number_value`, the subset of numbers, ``pi``,
  ``+ - * /``, unary ``+``/``-`` and parentheses, evaluated in Python floats;
- **matrix entries** of the ``linear`` kind such as ``"-k/m"`` (:func:`compile_expr`,
  re-exported by :mod:`hrcmap.kinds._expr`): the whitelist adds declared parameter names,
  ``**`` and ``sqrt exp log sin cos tan abs`` of one argument. The checked tree is
  evaluated on batched arrays either with ``jax.numpy`` (jit-friendly, a pure function of
  its inputs) or with ``numpy`` (float64, for independent re-verification). Overflow or a
  domain error is not a parse error: it gives ``inf``/``NaN`` at evaluation, which the
  caller flags as a result.

It lives here, below every layer, because the sweep config (``hrcmap.sweeps``), the
certificate families (``hrcmap.analysis``) and the kinds (``hrcmap.kinds``) all use it.
"""

from __future__ import annotations

import ast
import keyword
import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from ._errors import InputError, suggest

__all__ = ["number_value", "Expr", "compile_expr", "check_name", "FUNCTIONS", "CONSTANTS",
           "RESERVED", "OUTPUT_NAMES", "STATE_SUFFIXES", "MAX_LENGTH", "MAX_DEPTH",
           "reserved_names"]

#: Functions an entry may call, each with exactly one positional argument.
FUNCTIONS = ("sqrt", "exp", "log", "sin", "cos", "tan", "abs")
#: Named constants an entry may use.
CONSTANTS = {"pi": math.pi}
#: Longest entry text accepted (characters).
MAX_LENGTH = 1000
#: Deepest operator nesting accepted (a sum of n terms nests n - 1 levels).
MAX_DEPTH = 100
#: Output variables of the ``linear`` kind that a parameter or state may not be named.
OUTPUT_NAMES = ("stable", "spectral_abscissa", "boundary", "damping_ratio", "diverged",
                "t_diverged", "settling_time", "eq_exists", "criterion_stable", "mode",
                "switches", "t", "time")
#: Per-state output suffixes: state ``x`` gives outputs ``x_eq``, ``x_final``, ``x_peak``.
STATE_SUFFIXES = ("_eq", "_final", "_peak")
#: Keys of the ``[model]`` table and names of the language itself.
RESERVED = frozenset(FUNCTIONS) | frozenset(CONSTANTS) | frozenset(OUTPUT_NAMES) | frozenset(
    ("kind", "states", "A", "b", "x0", "parameters", "environment"))

_HELP = ("entries may use numbers, parameter names, + - * / **, parentheses and "
         + "/".join(FUNCTIONS) + "/pi")
_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
_BAD_BINOPS = {ast.Mod: "%", ast.FloorDiv: "//", ast.MatMult: "@", ast.LShift: "<<",
               ast.RShift: ">>", ast.BitOr: "|", ast.BitXor: "^", ast.BitAnd: "&"}
_UNARY = {ast.USub: "-", ast.UAdd: "+"}
_BAD_UNARY = {ast.Not: "not", ast.Invert: "~"}
_CMP = {ast.Eq: "==", ast.NotEq: "!=", ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">",
        ast.GtE: ">=", ast.Is: "is", ast.IsNot: "is not", ast.In: "in", ast.NotIn: "not in"}
_CONSTRUCTS = {  # node type -> (what it is, token shown when it has no source segment)
    ast.Attribute: "attribute access", ast.Subscript: "indexing", ast.Lambda: "lambda",
    ast.IfExp: "a conditional expression", ast.BoolOp: "and/or", ast.Tuple: "a tuple",
    ast.List: "a list", ast.Dict: "a dict", ast.Set: "a set", ast.ListComp: "a comprehension",
    ast.SetComp: "a comprehension", ast.DictComp: "a comprehension",
    ast.GeneratorExp: "a comprehension", ast.JoinedStr: "an f-string",
    ast.NamedExpr: "assignment (:=)", ast.Starred: "unpacking (*)", ast.Await: "await",
    ast.Yield: "yield", ast.YieldFrom: "yield", ast.Slice: "a slice",
}
_MAX_INT_POW = 64  # literal integer exponents up to this use exact repeated multiplication


def _tok(token: str) -> str:
    """The offending token, quoted on one line (repr escapes newlines), long ones cut."""
    if len(token) > 60:
        token = token[:57] + "..."
    return repr(token)


def _reject(field: str, what: str, token: str, extra: str = "") -> InputError:
    return InputError(field, f"{what} is not allowed: offending token {_tok(token)}"
                             f"{extra}; {_HELP}")


class Expr:
    """One checked entry: call it with parameter values to evaluate it.

    Built by :func:`compile_expr`, never directly. Attributes: ``text`` (the entry as
    given, a string), ``field`` (its configuration path), ``names`` (frozenset of the
    parameter names it uses).
    """

    __slots__ = ("text", "field", "names", "_tree")

    def __init__(self, text: str, field: str, names: frozenset[str], tree: ast.AST):
        self.text = text
        self.field = field
        self.names = names
        self._tree = tree

    def __repr__(self) -> str:
        return f"Expr({self.text!r})"

    @property
    def is_constant(self) -> bool:
        """True when the entry uses no parameter name."""
        return not self.names

    def __call__(self, values: Mapping[str, Any], shape: tuple[int, ...] | None = None):
        """Evaluate with ``jax.numpy`` (traceable: use under ``jax.jit``/float64 as needed).

        **Arguments:**

        - `values`: parameter name -> scalar or array; every name in ``self.names`` must be
          present. Arrays broadcast against each other.
        - `shape`: the batch shape of the result; default: the broadcast shape of all of
          `values`. Scalars (and constant entries) are broadcast to it.

        **Returns:** a ``jax.numpy`` float array of shape `shape`.
        """
        import jax.numpy as jnp

        vals = {k: _jnp_float(jnp, v) for k, v in values.items()}
        if shape is None:
            shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in vals.values()))
        out = _eval(self._tree, vals, _JaxOps(jnp))
        return jnp.broadcast_to(_jnp_float(jnp, out), tuple(shape))

    def numpy(self, values: Mapping[str, Any], shape: tuple[int, ...] | None = None):
        """Evaluate with ``numpy`` in float64, independent of JAX (for re-verification).

        **Arguments:**

        - `values`: parameter name -> scalar or array (converted to float64).
        - `shape`: the batch shape of the result; default: the broadcast shape of all of
          `values`.

        **Returns:** a float64 ``numpy`` array of shape `shape` (overflow gives ``inf``,
        a domain error ``NaN``; no warnings are emitted).
        """
        vals = {k: np.asarray(v, dtype=np.float64) for k, v in values.items()}
        if shape is None:
            shape = np.broadcast_shapes(*(v.shape for v in vals.values()))
        with np.errstate(all="ignore"):
            out = _eval(self._tree, vals, _NumpyOps())
        return np.broadcast_to(np.asarray(out, dtype=np.float64), tuple(shape)).copy()

    def degree(self, name: str) -> float:
        """Upper bound on the polynomial degree of the entry in `name` (others held fixed).

        Determined from the syntax tree: ``0`` when `name` does not occur (or only inside
        a subexpression constant in it), sums take the maximum, products add, a power by
        a literal non-negative integer multiplies, and `name` in a denominator, a
        non-integer or symbolic exponent, or a function argument gives ``inf``. The
        bound is exact for polynomials written out and conservative otherwise (``k*k/k``
        gives ``inf``), so ``degree <= 1`` soundly proves the entry affine in `name`.

        **Arguments:**

        - `name`: a parameter name.

        **Returns:** a non-negative integer as a float, or ``math.inf``.
        """
        return _degree(self._tree, name)


def _jnp_float(jnp, v):
    v = jnp.asarray(v)
    if not jnp.issubdtype(v.dtype, jnp.floating):
        v = v.astype(jnp.result_type(float))
    return v


class _JaxOps:
    def __init__(self, jnp):
        self.m = jnp

    def const(self, c: float):
        return self.m.asarray(c)  # weakly typed: adopts the parameters' float width

    def func(self, name: str):
        return getattr(self.m, name)


class _NumpyOps:
    m = np

    def const(self, c: float):
        return np.float64(c)  # never a Python float: 1/0 and 2.0**9999 must not raise

    def func(self, name: str):
        return getattr(np, name)


class _FloatOps:
    """Python-float arithmetic for :func:`number_value` (1/0 raises ZeroDivisionError)."""

    def const(self, c: float) -> float:
        return float(c)

    def func(self, name: str):
        return getattr(math, name)


def _int_exponent(node: ast.AST) -> int | None:
    """A literal integer exponent (``2``, ``-1``, ``(3)``), small enough for exact powers."""
    sign = 1
    while isinstance(node, ast.UnaryOp):
        sign = -sign if isinstance(node.op, ast.USub) else sign
        node = node.operand
    if isinstance(node, ast.Constant) and type(node.value) is int \
            and abs(node.value) <= _MAX_INT_POW:
        return sign * node.value
    return None


def _eval(node: ast.AST, vals: Mapping[str, Any], ops):
    if isinstance(node, ast.Constant):
        return ops.const(float(node.value))
    if isinstance(node, ast.Name):
        if node.id in CONSTANTS:
            return ops.const(CONSTANTS[node.id])
        try:
            return vals[node.id]
        except KeyError:
            raise KeyError(f"no value given for parameter '{node.id}'") from None
    if isinstance(node, ast.UnaryOp):
        x = _eval(node.operand, vals, ops)
        return -x if isinstance(node.op, ast.USub) else x
    if isinstance(node, ast.BinOp):
        a = _eval(node.left, vals, ops)
        if isinstance(node.op, ast.Pow):
            n = _int_exponent(node.right)
            if n is not None:
                # a Python int exponent: jnp uses lax.integer_pow, exact for negative bases
                return a ** n
            return a ** _eval(node.right, vals, ops)
        b = _eval(node.right, vals, ops)
        if isinstance(node.op, ast.Add):
            return a + b
        if isinstance(node.op, ast.Sub):
            return a - b
        if isinstance(node.op, ast.Mult):
            return a * b
        return a / b
    if isinstance(node, ast.Call):
        return ops.func(node.func.id)(_eval(node.args[0], vals, ops))
    raise AssertionError(f"unchecked node {type(node).__name__}")  # pragma: no cover


def _degree(node: ast.AST, name: str) -> float:
    if isinstance(node, ast.Constant):
        return 0.0
    if isinstance(node, ast.Name):
        return 1.0 if node.id == name else 0.0
    if isinstance(node, ast.UnaryOp):
        return _degree(node.operand, name)
    if isinstance(node, ast.Call):
        return 0.0 if _degree(node.args[0], name) == 0 else math.inf
    left, right = _degree(node.left, name), _degree(node.right, name)
    if isinstance(node.op, ast.Add | ast.Sub):
        return max(left, right)
    if isinstance(node.op, ast.Mult):
        return left + right
    if isinstance(node.op, ast.Div):
        return left if right == 0 else math.inf
    # Pow
    if left == 0 and right == 0:
        return 0.0
    if right == 0 and not _uses_names(node.right):
        with np.errstate(all="ignore"):
            p = float(_eval(node.right, {}, _NumpyOps()))
        if p == 0:
            return 0.0  # x**0 is 1 whatever x is (inf * 0 would give NaN below)
        if math.isfinite(p) and p > 0 and p == int(p):
            return left * p
    return math.inf


def _uses_names(node: ast.AST) -> bool:
    return any(isinstance(n, ast.Name) and n.id not in CONSTANTS for n in ast.walk(node))


class _Checker:
    """Walks a parsed entry, rejecting anything off the whitelist (one InputError)."""

    def __init__(self, text: str, names: set[str], field: str, unknown_hint: str):
        self.text, self.declared, self.field = text, names, field
        self.unknown_hint = unknown_hint
        self.used: set[str] = set()

    def segment(self, node: ast.AST) -> str:
        seg = ast.get_source_segment(self.text, node)
        return seg if seg is not None else type(node).__name__

    def check(self, node: ast.AST, depth: int) -> None:
        compound = isinstance(node, ast.BinOp | ast.UnaryOp | ast.Call)
        if compound and depth > MAX_DEPTH:
            raise InputError(self.field, f"is nested more than {MAX_DEPTH} levels deep "
                                         f"(offending token {_tok(self.segment(node))}); "
                                         "simplify the entry")
        f = self.field
        if isinstance(node, ast.Constant):
            v = node.value
            if type(v) not in (int, float):
                what = ("a boolean" if isinstance(v, bool) else "a string" if isinstance(
                    v, str | bytes) else "a complex number" if isinstance(v, complex)
                    else f"the constant {v!r}")
                raise _reject(f, what, self.segment(node))
            try:
                finite = math.isfinite(float(v))
            except OverflowError:
                finite = False
            if not finite:
                raise InputError(f, f"the number {_tok(self.segment(node))} is not a finite "
                                    "float64")
            return
        if isinstance(node, ast.Name):
            if node.id in CONSTANTS:
                return
            if node.id in FUNCTIONS:
                raise InputError(f, f"function {node.id!r} must be called with one "
                                    f"argument, e.g. {node.id}(k); offending token "
                                    f"{_tok(node.id)}")
            if node.id not in self.declared:
                raise InputError(f, f"unknown name {node.id!r}"
                                    + suggest(node.id, sorted(self.declared))
                                    + self.unknown_hint)
            self.used.add(node.id)
            return
        if isinstance(node, ast.UnaryOp):
            if type(node.op) not in _UNARY:
                raise _reject(f, "this operator", _BAD_UNARY.get(type(node.op), "?"))
            self.check(node.operand, depth + 1)
            return
        if isinstance(node, ast.BinOp):
            if type(node.op) not in _BINOPS:
                sym = _BAD_BINOPS.get(type(node.op), "?")
                hint = " ('^' is not a power: write k**2)" if sym == "^" else ""
                raise _reject(f, "this operator", sym, hint)
            self.check(node.left, depth + 1)
            self.check(node.right, depth + 1)
            return
        if isinstance(node, ast.Call):
            fn = node.func
            if not isinstance(fn, ast.Name) or fn.id not in FUNCTIONS:
                tok = fn.id if isinstance(fn, ast.Name) else self.segment(fn)
                raise _reject(f, "calling anything but " + "/".join(FUNCTIONS), tok)
            if node.keywords:
                raise _reject(f, "a keyword argument", self.segment(node.keywords[0]))
            if len(node.args) != 1:
                raise InputError(f, f"{fn.id}() takes exactly one argument, got "
                                    f"{len(node.args)}: offending token "
                                    f"{_tok(self.segment(node))}")
            if isinstance(node.args[0], ast.Starred):
                raise _reject(f, "unpacking (*)", self.segment(node.args[0]))
            self.check(node.args[0], depth + 1)
            return
        if isinstance(node, ast.Compare):
            raise _reject(f, "a comparison", _CMP.get(type(node.ops[0]), "?"))
        if isinstance(node, ast.IfExp):
            raise _reject(f, "a conditional expression", "if")
        if isinstance(node, ast.Lambda):
            raise _reject(f, "lambda", "lambda")
        if isinstance(node, ast.NamedExpr):
            raise _reject(f, "assignment", ":=")
        what = _CONSTRUCTS.get(type(node), type(node).__name__)
        raise _reject(f, what, self.segment(node))


def compile_expr(text: str | int | float, names: Iterable[str], field: str, *,
                 unknown_hint: str = "; declare it in [model.parameters]") -> Expr:
    """Parse and check one entry of the ``linear`` kind (issue #11); never calls :func:`eval`.

    **Arguments:**

    - `text`: the entry: a string expression such as ``"-k/m"``, or a TOML number
      (int or float, finite, not a boolean).
    - `names`: the declared parameter names the entry may use.
    - `field`: the entry's configuration path (e.g. ``"model.A[1][0]"``), the field of
      any :class:`~hrcmap.InputError`.
    - `unknown_hint`: appended to the message of an undeclared name.

    **Returns:** the checked :class:`Expr`.

    **Raises:** :class:`~hrcmap.InputError` (one line, naming `field` and the offending
    token) on anything off the whitelist, an undeclared name, a non-finite number, text
    longer than :data:`MAX_LENGTH` or nesting deeper than :data:`MAX_DEPTH`.
    """
    names = set(names)
    if isinstance(text, bool) or not isinstance(text, str | int | float):
        raise InputError(field, f"must be a number or a string expression, got "
                                f"{repr(text)[:60]}")
    if not isinstance(text, str):
        if not math.isfinite(text):
            raise InputError(field, "must be finite (got a NaN or infinity)")
        return Expr(repr(text), field, frozenset(), ast.Constant(value=float(text)))
    if len(text) > MAX_LENGTH:
        raise InputError(field, f"is {len(text)} characters long; at most {MAX_LENGTH} "
                                f"are accepted (offending token {_tok(text[:20])})")
    bad = next((ch for ch in text if not ch.isprintable() and ch not in "\n\r\t"), None)
    if bad is not None:
        raise InputError(field, f"contains a control character: offending token "
                                f"{_tok(bad)}; {_HELP}")
    if not text.strip():
        raise InputError(field, "is empty; give a number or an expression such as '-k/m'")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as e:
        stripped = text.strip()
        lines = stripped.split("\n")
        line = min(max((e.lineno or 1) - 1, 0), len(lines) - 1)
        off = sum(len(s) + 1 for s in lines[:line]) + (e.offset or 0) - 1
        # CPython reports offset 0 when the entry ends too early ("k +")
        tok = stripped[off:off + 10] if 0 <= off < len(stripped) else "end of entry"
        raise InputError(field, f"is not a valid expression ({e.msg}): offending token "
                                f"{_tok(tok)}; {_HELP}") from None
    except (RecursionError, MemoryError, ValueError):
        raise InputError(field, f"is nested too deeply to parse (offending token "
                                f"{_tok(text[:20])}); simplify the entry") from None
    checker = _Checker(text.strip(), names, field, unknown_hint)
    checker.check(tree.body, 0)
    return Expr(text, field, frozenset(checker.used), tree.body)


def reserved_names(states: Iterable[str] = ()) -> frozenset[str]:
    """Every name a parameter or state may not take, given the model's state names.

    **Arguments:**

    - `states`: the declared state names; each adds its outputs ``<state>_eq``,
      ``<state>_final`` and ``<state>_peak`` (:data:`STATE_SUFFIXES`).

    **Returns:** :data:`RESERVED` plus the per-state output names.
    """
    return RESERVED | {s + suf for s in states for suf in STATE_SUFFIXES}


def check_name(name: Any, field: str, *, states: Iterable[str] = ()) -> str:
    """Check a parameter or state name: an ASCII identifier, not a keyword, not reserved.

    **Arguments:**

    - `name`: the proposed name (a TOML key or list entry, so any type).
    - `field`: the configuration path for the :class:`~hrcmap.InputError`.
    - `states`: the model's state names, whose per-state output names
      (``x_eq``, ``x_final``, ``x_peak``) are reserved too (see :func:`reserved_names`).

    **Returns:** `name`, unchanged.

    **Raises:** :class:`~hrcmap.InputError` naming `field` and the name.
    """
    if not isinstance(name, str):
        raise InputError(field, f"must be a name (a string), got {repr(name)[:60]}")
    if not (name.isascii() and name.isidentifier()) or name.startswith("_"):
        raise InputError(field, f"{_tok(name)} is not a valid name: use ASCII letters, "
                                "digits and '_', starting with a letter")
    if keyword.iskeyword(name) or name in ("None", "True", "False"):
        raise InputError(field, f"{_tok(name)} is a Python keyword; choose another name")
    if len(name) > 64:
        raise InputError(field, f"{_tok(name)} is longer than 64 characters")
    if name in RESERVED:
        what = ("a function of the entry language" if name in FUNCTIONS
                else "a constant of the entry language" if name in CONSTANTS
                else "an output variable" if name in OUTPUT_NAMES else "a [model] key")
        raise InputError(field, f"{_tok(name)} is reserved ({what}); choose another name")
    for s in states:
        if name in (s + suf for suf in STATE_SUFFIXES):
            raise InputError(field, f"{_tok(name)} is reserved (an output variable of state "
                                    f"{_tok(s)}); choose another name")
    return name


_EXPR_MAX_CHARS = 200
def number_value(value: Any, field: str) -> float:
    """A finite number from a config value: a TOML number or a string expression of
    numbers, ``pi``, ``+ - * /`` and parentheses (``"pi/2"``, ``"-3*pi/4"``).

    The expression is checked by :func:`compile_expr` (no parameter names) and restricted
    to the number subset (no ``**``, no calls), then evaluated in Python floats; nothing
    is ever passed to ``eval``.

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
        refused = InputError(field, f"must be a number or an expression of numbers, pi, "
                                    f"+ - * / and parentheses (e.g. \"3*pi/4\"), got {value!r}")
        try:
            tree = compile_expr(text, (), field)._tree
        except InputError:  # the entry language's own message names what it refused
            raise refused from None
        if any(isinstance(node, ast.Call) or isinstance(node, ast.BinOp)
               and isinstance(node.op, ast.Pow) for node in ast.walk(tree)):
            raise refused
        try:
            result = _eval(tree, {}, _FloatOps())
        except ZeroDivisionError:
            raise InputError(field, f"{value!r} divides by zero") from None
        except (OverflowError, RecursionError, MemoryError):
            raise refused from None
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
