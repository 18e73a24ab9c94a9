"""The safe entry language of the linear kind: whitelist, messages, values, degrees."""

import math
from fractions import Fraction

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrcmap import InputError
from hrcmap.kinds._expr import (
    MAX_LENGTH,
    RESERVED,
    check_name,
    compile_expr,
    reserved_names,
)

NAMES = {"k", "m", "c"}
FIELD = "model.A[1][0]"


def _vals(n=7, seed=0):
    rng = np.random.default_rng(seed)
    return {"k": rng.uniform(0.5, 3.0, n), "m": rng.uniform(-2.0, 2.0, n),
            "c": rng.uniform(-3.0, 3.0, n)}


# --- values against hand-written lambdas ------------------------------------------------

CASES = [
    ("-k/m", lambda k, m, c: -k / m),
    ("-k**2", lambda k, m, c: -(k ** 2)),  # ** binds tighter than unary minus
    ("2**3**2", lambda k, m, c: 0 * k + 512.0),  # right-associative
    ("k-m-c", lambda k, m, c: (k - m) - c),
    ("k/m*c", lambda k, m, c: (k / m) * c),
    ("m**3 + m**-2", lambda k, m, c: m * m * m + 1 / (m * m)),  # negative bases
    ("k**0.5 + k**1.5", lambda k, m, c: np.sqrt(k) + k * np.sqrt(k)),
    ("sqrt(k)*exp(c) - log(k)/abs(m)", lambda k, m, c: np.sqrt(k) * np.exp(c)
     - np.log(k) / np.abs(m)),
    ("sin(pi*c) + cos(m) * tan(c/4)", lambda k, m, c: np.sin(np.pi * c)
     + np.cos(m) * np.tan(c / 4)),
    ("+k - -m", lambda k, m, c: k + m),
    ("1_000.5e-3 * k", lambda k, m, c: 1.0005 * k),
    ("(k +\n m)", lambda k, m, c: k + m),  # a multi-line entry (TOML ''' strings)
    ("3", lambda k, m, c: 3.0 + 0 * k),
]


@pytest.mark.parametrize(("text", "ref"), CASES, ids=[c[0] for c in CASES])
def test_values_match_hand_written_lambdas(text, ref, x64):
    vals = _vals()
    e = compile_expr(text, NAMES, FIELD)
    want = ref(**vals)
    got_np = e.numpy(vals)
    got_jax = np.asarray(e(vals))
    jit_jax = np.asarray(jax.jit(lambda v: e(v))(vals))
    assert got_np.shape == got_jax.shape == (7,)
    assert got_jax.dtype == np.float64
    np.testing.assert_allclose(got_np, want, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(got_jax, want, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(jit_jax, got_jax, rtol=1e-13, atol=1e-14)


def test_names_are_the_ones_used():
    assert compile_expr("-k/m + pi", NAMES, FIELD).names == {"k", "m"}
    assert compile_expr("2*pi", NAMES, FIELD).names == frozenset()
    assert compile_expr(2, NAMES, FIELD).is_constant


def test_scalars_and_constants_broadcast_to_the_batch(x64):
    vals = {"k": np.arange(6.0).reshape(2, 3), "m": 2.0, "c": np.ones((2, 1))}
    for text in ("m", "1.5", "k*m", "c"):
        e = compile_expr(text, NAMES, FIELD)
        assert e(vals).shape == (2, 3)
        assert e.numpy(vals).shape == (2, 3)
    np.testing.assert_array_equal(compile_expr("1.5", NAMES, FIELD).numpy(vals),
                                  np.full((2, 3), 1.5))
    assert compile_expr("m", NAMES, FIELD).numpy({"m": 2.0}, shape=(4,)).shape == (4,)


def test_toml_numbers_are_entries_too(x64):
    assert float(compile_expr(3, NAMES, FIELD).numpy({})) == 3.0
    assert float(compile_expr(-2.5, NAMES, FIELD)({})) == -2.5
    for bad in (True, float("nan"), float("inf"), [1.0], None):
        with pytest.raises(InputError) as err:
            compile_expr(bad, NAMES, FIELD)
        assert err.value.field == FIELD


def test_overflow_and_domain_errors_are_values_not_parse_errors(x64):
    vals = {"k": np.array([2.0, 0.0, -1.0])}
    for text, want in [("k ** 2 ** 999", [np.inf, 0.0, 1.0]),
                       ("1/k", [0.5, np.inf, -1.0]),
                       ("2.0 ** 9999 * k", [np.inf, np.nan, -np.inf]),
                       ("sqrt(k)", [math.sqrt(2.0), 0.0, np.nan]),
                       ("log(k)", [math.log(2.0), -np.inf, np.nan])]:
        e = compile_expr(text, {"k"}, FIELD)
        with np.errstate(all="raise"):  # numpy path silences its own warnings
            got = e.numpy(vals)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(np.asarray(e(vals)), want)


# --- rejections ----------------------------------------------------------------------------

REJECT = [
    ("__import__('os')", "__import__"),
    ("__import__('os').system('true')", "__import__('os').system"),
    ("k.real", "k.real"),
    ("k[0]", "k[0]"),
    ("lambda: 1", "lambda"),
    ("1 if k else 2", "if"),
    ("k < 1", "<"),
    ("k == m", "=="),
    ('"s"', '"s"'),
    ("b'x'", "b'x'"),
    ("True", "True"),
    ("None", "None"),
    ("...", "..."),
    ("1j", "1j"),
    ("sqrt(k, m)", "sqrt(k, m)"),
    ("sqrt()", "sqrt()"),
    ("sqrt(x=k)", "x=k"),
    ("sqrt(*k)", "*k"),
    ("open(k)", "open"),
    ("k(1)", "k"),
    ("(lambda: 1)()", "lambda: 1"),
    ("sqrt", "sqrt"),
    ("pi(1)", "pi"),
    ("k ^ 2", "^"),
    ("k % 2", "%"),
    ("k // 2", "//"),
    ("k @ m", "@"),
    ("k & m", "&"),
    ("~k", "~"),
    ("not k", "not"),
    ("k and m", "k and m"),
    ("(k, m)", "(k, m)"),
    ("[k for k in m]", "[k for k in m]"),
    ("{k: m}", "{k: m}"),
    ("f'{k}'", "f'{k}'"),
    ("(k := 1)", ":="),
    ("await k", "await k"),
    ("(yield k)", "yield k"),
    ("k m", "m"),
    ("k +", "end of entry"),
    ("1e999", "1e999"),
    ("1" + "0" * 400, "1" + "0" * 56 + "..."),
    ("kk", "kk"),
    ("e", "e"),  # only pi is a constant; exp(1) gives e
    ("(k+" * 200 + "k" + ")" * 200, "k+(k+"),
    ("-" * 500 + "k", "-----"),
    ("k+" * 501 + "k", "k+k+k"),  # over MAX_LENGTH
    ("k\x00", "\x00"),
    ("k +\x1b[2J", "\x1b"),
    ("", ""),
    ("   ", ""),
]


@pytest.mark.parametrize(("text", "token"), REJECT, ids=[r[0][:30] for r in REJECT])
def test_forbidden_constructs_name_the_entry_and_the_token(text, token):
    with pytest.raises(InputError) as err:
        compile_expr(text, NAMES, FIELD)
    assert err.value.field == FIELD
    msg = err.value.message
    assert "\n" not in str(err.value) and "\r" not in str(err.value)
    if token:
        assert repr(token)[:-1] in msg, msg


def test_unknown_name_suggests_and_says_where_to_declare():
    with pytest.raises(InputError) as err:
        compile_expr("-kk/m", NAMES, FIELD)
    assert err.value.message == ("unknown name 'kk' (did you mean 'k'?); declare it in "
                                 "[model.parameters]")


def test_a_multi_line_bad_entry_gives_one_line():
    with pytest.raises(InputError) as err:
        compile_expr("(k +\n __import__('os'))", NAMES, FIELD)
    assert "\n" not in str(err.value) and "'__import__'" in err.value.message
    with pytest.raises(InputError) as err:
        compile_expr("(k +\n * m)", NAMES, FIELD)
    assert "\n" not in str(err.value) and "'* m)'" in err.value.message


def test_length_and_depth_limits_are_where_documented():
    ok = "k+" * ((MAX_LENGTH - 1) // 2) + "k"
    assert len(ok) <= MAX_LENGTH
    with pytest.raises(InputError, match="nested more than"):
        compile_expr(ok, NAMES, FIELD)  # ~500 terms: too deep, though short enough
    compile_expr("+".join(["k"] * 100), NAMES, FIELD)
    compile_expr("(" * 200 + "k" + ")" * 200, NAMES, FIELD)  # parentheses add no depth
    with pytest.raises(InputError, match="characters long"):
        compile_expr("k" * (MAX_LENGTH + 1), NAMES, FIELD)


# --- names ------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["k", "K_Rp", "x_r", "omega2", "match", "type"])
def test_valid_names(name):
    assert check_name(name, "model.parameters." + name, states=["x"]) == name


@pytest.mark.parametrize("name", ["1k", "a b", "κ", "_k", "__import__", "lambda", "None",
                                  "sqrt", "pi", "A", "b", "x0", "kind", "states",
                                  "parameters", "environment", "stable",
                                  "spectral_abscissa", "boundary", "damping_ratio",
                                  "diverged", "x_eq", "x_final", "x_peak", "a" * 65, "",
                                  "k\nm", 3, None])
def test_invalid_or_reserved_names(name):
    with pytest.raises(InputError) as err:
        check_name(name, "model.parameters.n", states=["x", "v"])
    assert err.value.field == "model.parameters.n"
    assert "\n" not in str(err.value)


def test_reserved_names_cover_each_state():
    r = reserved_names(["x", "v"])
    assert {"v_eq", "v_final", "v_peak", "x_eq"} <= r and r >= RESERVED
    assert "x" not in r


# --- degree ------------------------------------------------------------------------------------

@pytest.mark.parametrize(("text", "degrees"), [
    ("-k/m", {"k": 1, "m": math.inf, "c": 0}),
    ("k*m*c + 3", {"k": 1, "m": 1, "c": 1}),
    ("k*k", {"k": 2}),
    ("(k+1)**3", {"k": 3}),
    ("(k+m)**1 - k**0", {"k": 1, "m": 1}),
    ("sqrt(k)**0", {"k": 0}),
    ("k**0.5", {"k": math.inf}),
    ("k**(1+1)", {"k": 2}),
    ("k**-1", {"k": math.inf}),
    ("k**m", {"k": math.inf, "m": math.inf}),
    ("m**c * k", {"k": 1, "m": math.inf, "c": math.inf}),
    ("exp(c)*k/(m*m + 1)", {"k": 1, "c": math.inf, "m": math.inf}),
    ("sqrt(2)*pi*k", {"k": 1}),
    ("k*k/k", {"k": math.inf}),  # conservative: documented
    ("abs(k)", {"k": math.inf}),
])
def test_degree_from_the_tree(text, degrees):
    e = compile_expr(text, NAMES, FIELD)
    for name, d in degrees.items():
        assert e.degree(name) == d, name


# --- hypothesis: random trees against reference evaluators written here ----------------------

TREE_NAMES = ("k", "m", "c")
FUNCS = ("sqrt", "exp", "log", "sin", "cos", "tan", "abs")
EXPONENTS = (-2, -1, 0, 1, 2, 3, 0.5, 1.5)

@st.composite
def trees(draw, depth=0):
    """Random entry trees, names weighted above numbers (degrees are about names)."""
    if depth >= 5 or (depth > 0 and draw(st.integers(0, 2)) == 0):
        pick = draw(st.integers(0, 5))
        if pick <= 2:
            return ("name", draw(st.sampled_from(TREE_NAMES)))
        if pick == 3:
            # No subnormal constants: XLA:CPU flushes them to zero (log(2.2e-313) is -inf
            # under JAX, -719 in numpy), a property of the backend, not of the evaluator.
            return ("num", draw(st.floats(-10, 10, allow_nan=False, allow_subnormal=False)))
        return ("num", draw(st.integers(-5, 5))) if pick == 4 else ("pi",)
    kind = draw(st.sampled_from(("bin", "bin", "bin", "neg", "pos", "pow", "fn")))
    if kind == "bin":
        return ("bin", draw(st.sampled_from("+-*/")), draw(trees(depth + 1)),
                draw(trees(depth + 1)))
    if kind in ("neg", "pos"):
        return (kind, draw(trees(depth + 1)))
    if kind == "pow":
        return ("pow", draw(trees(depth + 1)), draw(st.sampled_from(EXPONENTS)))
    return ("fn", draw(st.sampled_from(FUNCS)), draw(trees(depth + 1)))


TREES = trees()


def render(t) -> str:
    """Fully parenthesised text, so the test does not depend on operator precedence."""
    kind = t[0]
    if kind == "name":
        return t[1]
    if kind == "num":
        return f"({t[1]!r})"
    if kind == "pi":
        return "pi"
    if kind == "neg":
        return f"(-{render(t[1])})"
    if kind == "pos":
        return f"(+{render(t[1])})"
    if kind == "bin":
        return f"({render(t[2])} {t[1]} {render(t[3])})"
    if kind == "pow":
        return f"({render(t[1])} ** {t[2]!r})"
    return f"{t[1]}({render(t[2])})"


U = 8 * 2.0 ** -53  # a few roundings per operation, for numpy's and XLA's math functions


def ref_eval(t, v):
    """(value, absolute error bound) with Python floats and math, or None where the
    point is too close to a singularity, overflow or a domain error to compare."""
    kind = t[0]
    if kind == "name":
        return v[t[1]], 0.0
    if kind == "num":
        return float(t[1]), 0.0
    if kind == "pi":
        return math.pi, 0.0
    if kind in ("neg", "pos"):
        r = ref_eval(t[1], v)
        return None if r is None else ((-r[0] if kind == "neg" else r[0]), r[1])
    if kind == "bin":
        ra, rb = ref_eval(t[2], v), ref_eval(t[3], v)
        if ra is None or rb is None:
            return None
        (a, ea), (b, eb) = ra, rb
        op = t[1]
        if op in "+-":
            y = a + b if op == "+" else a - b
            e = ea + eb
        elif op == "*":
            y = a * b
            e = abs(a) * eb + abs(b) * ea + ea * eb
        else:
            if abs(b) <= 2 * eb or b == 0:
                return None
            y = a / b
            e = (ea + abs(y) * eb) / (abs(b) - eb)
        return _ok(y, e + abs(y) * U)
    if kind == "pow":
        r = ref_eval(t[1], v)
        if r is None:
            return None
        (a, ea), p = r, t[2]
        if p == 0:
            return 1.0, 0.0
        if isinstance(p, float) and a - ea <= 0:
            return None
        if p < 0 and abs(a) <= 2 * ea + 1e-300:
            return None
        lo, hi = max(abs(a) - ea, 0.0), abs(a) + ea
        try:
            y = math.pow(a, p)
            slope = abs(p) * max(lo ** (p - 1) if lo > 0 else (math.inf if p < 1 else 0.0),
                                 hi ** (p - 1))
        except (OverflowError, ValueError, ZeroDivisionError):
            return None
        return _ok(y, slope * ea + 4 * abs(y) * U)
    r = ref_eval(t[2], v)
    if r is None:
        return None
    (a, ea), f = r, t[1]
    if f == "abs":
        return abs(a), ea
    if f == "sqrt":
        if a - ea <= 0:
            return None
        y = math.sqrt(a)
        return _ok(y, ea / y + y * U)
    if f == "log":
        if a - ea <= 0:
            return None
        y = math.log(a)
        return _ok(y, -math.log1p(-ea / a) + (abs(y) + 1) * U)
    if f == "exp":
        if a + ea > 700:
            return None
        y = math.exp(a)
        return _ok(y, y * math.expm1(ea) * 1.01 + y * U)
    if abs(a) > 1e3:
        return None
    if f in ("sin", "cos"):
        y = math.sin(a) if f == "sin" else math.cos(a)
        return _ok(y, ea + (1 + abs(a)) * U)
    y = math.tan(a)
    d = 1 + y * y
    if (ea + (1 + abs(a)) * U) * d > 1e-3:
        return None
    return _ok(y, 2 * d * (ea + (1 + abs(a)) * U) + abs(y) * U)


def _ok(y, e):
    if not (math.isfinite(y) and math.isfinite(e)) or abs(y) > 1e150:
        return None
    return y, e


@settings(max_examples=300, deadline=None)
@given(tree=TREES, seed=st.integers(0, 2 ** 32 - 1))
def test_random_trees_evaluate_like_the_reference(tree, seed):
    text = render(tree)
    e = compile_expr(text, NAMES, FIELD)
    rng = np.random.default_rng(seed)
    vals = {n: rng.uniform(-3, 3, 8) for n in TREE_NAMES}
    with jax.enable_x64(True):
        got_np, got_jax = e.numpy(vals), np.asarray(e(vals))
    assert got_jax.dtype == np.float64
    for i in range(8):
        r = ref_eval(tree, {n: float(vals[n][i]) for n in TREE_NAMES})
        if r is None:
            continue
        y, err = r
        tol = 4 * err + 1e-300
        assert abs(got_np[i] - y) <= tol, (text, i, got_np[i], y, err)
        assert abs(got_jax[i] - y) <= tol, (text, i, got_jax[i], y, err)


# --- hypothesis: degree bounds against exact finite differences ------------------------------

def frac_eval(t, v):
    """Exact rational value; every function and non-integer power is replaced by the
    nonlinear g(x) = x*x + 1, which any p-dependence of its argument would reveal."""
    kind = t[0]
    if kind == "name":
        return v[t[1]]
    if kind == "num":
        return Fraction(t[1])
    if kind == "pi":
        return Fraction(355, 113)
    if kind == "neg":
        return -frac_eval(t[1], v)
    if kind == "pos":
        return frac_eval(t[1], v)
    if kind == "bin":
        a, b = frac_eval(t[2], v), frac_eval(t[3], v)
        return {"+": a + b, "-": a - b, "*": a * b}[t[1]] if t[1] != "/" else a / b
    if kind == "pow":
        a, p = frac_eval(t[1], v), t[2]
        return a ** p if isinstance(p, int) else a * a + 1
    a = frac_eval(t[2], v)
    return a * a + 1


def _difference(f, order, h):
    """order-th forward difference of f at 0 with step h (exact)."""
    return sum((-1) ** (order - i) * math.comb(order, i) * f(i * h) for i in range(order + 1))


@settings(max_examples=300, deadline=None)
@given(tree=TREES, point=st.tuples(*[st.fractions(-5, 5, max_denominator=7)] * 3),
       h=st.fractions(Fraction(1, 7), 3, max_denominator=7))
def test_degree_is_an_upper_bound(tree, point, h):
    e = compile_expr(render(tree), NAMES, FIELD)
    base = dict(zip(TREE_NAMES, point, strict=True))
    for name in TREE_NAMES:
        d = e.degree(name)
        if d > 6:
            continue

        def f(x, name=name):
            return frac_eval(tree, {**base, name: base[name] + x})

        try:
            diff = _difference(f, int(d) + 1, h)
        except ZeroDivisionError:
            continue
        assert diff == 0, (render(tree), name, d)


@pytest.mark.parametrize(("text", "name"), [("k*k", "k"), ("sqrt(k)*m", "k"), ("1/k", "k"),
                                            ("k**3 - k", "k"), ("abs(m)", "m")])
def test_frac_check_sees_non_affine_entries(text, name):
    # the finite-difference oracle above is sharp enough to fail on these
    tree = {"k*k": ("bin", "*", ("name", "k"), ("name", "k")),
            "sqrt(k)*m": ("bin", "*", ("fn", "sqrt", ("name", "k")), ("name", "m")),
            "1/k": ("bin", "/", ("num", 1), ("name", "k")),
            "k**3 - k": ("bin", "-", ("pow", ("name", "k"), 3), ("name", "k")),
            "abs(m)": ("fn", "abs", ("name", "m"))}[text]
    assert compile_expr(text, NAMES, FIELD).degree(name) > 1
    base = {"k": Fraction(2), "m": Fraction(3), "c": Fraction(1)}

    def f(x):
        return frac_eval(tree, {**base, name: base[name] + x})

    assert _difference(f, 2, Fraction(1)) != 0


# -- one implementation: config numbers ("pi/2") are the entry language's number subset


def test_number_value_is_the_entry_language_subset():
    import hrcmap._numbers as numbers
    import hrcmap.kinds._expr as expr

    assert expr.compile_expr is numbers.compile_expr and expr.Expr is numbers.Expr
    for text in ("pi/2", "-3*pi/4", " (1 + 2) * pi ", "+2", "2*(pi-1)/4", "1e-3", "7"):
        assert numbers.number_value(text, "f") == float(compile_expr(text, (), "f").numpy({}))
    # what the entry language refuses, number_value refuses with its own one-line message
    for text in ("k", "1 +", "a.b", "True", "1j", "-" * 150 + "1"):
        with pytest.raises(InputError) as e:
            numbers.number_value(text, "sweep.x.stop")
        assert e.value.field == "sweep.x.stop"
        assert "expression of numbers, pi, + - * / and parentheses" in str(e.value)
    # ... and what it allows beyond the subset (powers, functions) is still refused
    for text in ("pi**2", "sqrt(2)", "abs(-1)"):
        compile_expr(text, (), "f")
        with pytest.raises(InputError, match="expression of numbers, pi"):
            numbers.number_value(text, "f")
    with pytest.raises(InputError, match="divides by zero"):
        numbers.number_value("1/(pi-pi)", "f")
    with pytest.raises(InputError, match="is not finite"):
        numbers.number_value("1e308*10", "f")
