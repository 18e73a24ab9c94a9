"""The [model] table of the linear kind: validation, batched A and b, multi-affinity."""

import copy
import tomllib

import jax
import numpy as np
import pytest
from helpers import LINEAR_MODEL

from hrcmap import InputError
from hrcmap.kinds._linear_model import parse_linear_model

TOML = LINEAR_MODEL


def msd():
    return tomllib.loads(TOML)["model"]


def _batch(shape=(9,), seed=0):
    rng = np.random.default_rng(seed)
    return {"k": rng.uniform(0, 1000, shape), "m": rng.uniform(0.5, 5, shape),
            "c": rng.uniform(-3, 10, shape), "x_r": rng.uniform(-0.2, 0.2, shape)}


def test_the_issue_example_gives_the_mass_spring_damper(x64):
    spec = parse_linear_model(msd())
    assert spec.states == ("x", "v") and spec.n == 2
    assert spec.parameters == {"k": 100.0, "m": 2.0, "c": 5.0, "x_r": 0.1}
    assert spec.x0 == (0.0, 0.0)
    v = _batch()
    k, m, c, x_r = v["k"], v["m"], v["c"], v["x_r"]
    want_A = np.stack([np.stack([0 * k, 1 + 0 * k], -1), np.stack([-k / m, -c / m], -1)], -2)
    want_b = np.stack([0 * k, k * x_r / m], -1)
    for A, b in (spec.matrices(v), jax.jit(spec.matrices)(v), spec.matrices_numpy(v)):
        assert A.shape == (9, 2, 2) and b.shape == (9, 2)
        assert np.asarray(A).dtype == np.float64
        np.testing.assert_allclose(np.asarray(A), want_A, rtol=1e-14)
        np.testing.assert_allclose(np.asarray(b), want_b, rtol=1e-14)
    # rows are equations, columns states: the eigenvalues are the roots of m s^2 + c s + k
    A, _ = spec.matrices_numpy(v)
    for i in range(9):
        got = np.sort_complex(np.linalg.eigvals(A[i]))
        want = np.sort_complex(np.roots([m[i], c[i], k[i]]).astype(complex))
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_defaults_fill_missing_parameters_and_batches_broadcast(x64):
    spec = parse_linear_model(msd())
    A, b = spec.matrices({"k": np.linspace(0, 1000, 4)[:, None], "c": np.ones((1, 3)),
                          "unrelated": np.zeros(7)})
    assert A.shape == (4, 3, 2, 2) and b.shape == (4, 3, 2)
    np.testing.assert_allclose(np.asarray(A)[2, 1, 1], [-2000 / 3 / 2, -1 / 2])
    np.testing.assert_allclose(np.asarray(b)[3, 0], [0.0, 1000 * 0.1 / 2])
    A0, b0 = spec.matrices({})
    assert A0.shape == (2, 2)
    np.testing.assert_allclose(np.asarray(A0), [[0, 1], [-50, -2.5]])
    np.testing.assert_allclose(spec.matrices_numpy({})[1], [0, 5.0])
    assert spec.x0_array((4, 3)).shape == (4, 3, 2)


def test_numbers_kind_and_defaults():
    raw = {"states": ["p", "q", "r"], "A": [[0, 1, 0.0], [0, 0, "1"], ["-a", -2, -3]],
           "parameters": {"a": 1, "unused": 3.5}}
    before = copy.deepcopy(raw)
    spec = parse_linear_model(raw)
    assert raw == before  # not modified
    assert spec.parameters == {"a": 1.0, "unused": 3.5}
    assert spec.used_names == {"a"}
    assert spec.x0 == (0.0, 0.0, 0.0)
    A, b = spec.matrices_numpy({"a": np.array([2.0, 4.0])})
    np.testing.assert_array_equal(A[1], [[0, 1, 0], [0, 0, 1], [-4, -2, -3]])
    np.testing.assert_array_equal(b, np.zeros((2, 3)))
    assert parse_linear_model({**raw, "kind": "linear", "environment": "none"}).n == 3


def test_non_finite_matrices_are_values(x64):
    spec = parse_linear_model({"states": ["x", "v"], "A": [["0", "1"], ["-1/k", "sqrt(k)"]],
                               "parameters": {"k": 1.0}})
    A, _ = spec.matrices_numpy({"k": np.array([0.0, -1.0])})
    assert np.isinf(A[0, 1, 0]) and np.isnan(A[1, 1, 1])
    Aj, _ = spec.matrices({"k": np.array([0.0, -1.0])})
    np.testing.assert_array_equal(np.asarray(Aj), A)


def _edit(path, value):
    raw = msd()
    if path.startswith("parameters."):
        raw["parameters"][path.split(".", 1)[1]] = value
    elif value is ...:
        del raw[path]
    else:
        raw[path] = value
    return raw


BAD = [
    # (edit, field, words in the message)
    (("states", ...), "model.states", "required"),
    (("states", "x"), "model.states", "list"),
    (("states", []), "model.states", "non-empty"),
    (("states", ["x"]), "model.states", "between 2 and 12"),
    (("states", [f"s{i}" for i in range(13)]), "model.states", "between 2 and 12"),
    (("states", ["x", "x"]), "model.states[1]", "duplicate"),
    (("states", ["x", "1v"]), "model.states[1]", "not a valid name"),
    (("states", ["x", "A"]), "model.states[1]", "reserved (a [model] key)"),
    (("states", ["x", "stable"]), "model.states[1]", "reserved"),
    (("states", ["x", "x_eq"]), "model.states[1]", "output variable of state 'x'"),
    (("states", ["x", 3]), "model.states[1]", "must be a name (a string), got 3"),
    (("A", ...), "model.A", "required"),
    (("A", "k"), "model.A", "list of 2 rows"),
    (("A", [["0", "1"], ["0", "1"], ["0", "1"]]), "model.A", "3 rows"),
    (("A", [["0", "1", "2"], ["0", "1", "2"]]), "model.A", "2x3, not square"),
    (("A", [["0", "1"], ["0"]]), "model.A[1]", "has 1 entry;"),
    (("A", [["0", "1"], "01"]), "model.A", "list of 2 rows"),
    (("A", [["0", "1"], ["-kk/m", "0"]]), "model.A[1][0]",
     "unknown name 'kk' (did you mean 'k'?); declare it in [model.parameters]"),
    (("A", [["0", "1"], ["__import__('os')", "0"]]), "model.A[1][0]", "'__import__'"),
    (("A", [["0", True], ["0", "0"]]), "model.A[0][1]", "number or a string"),
    (("A", [["0", [1]], ["0", "0"]]), "model.A[0][1]", "number or a string"),
    (("A", [["0", float("nan")], ["0", "0"]]), "model.A[0][1]", "finite"),
    (("b", ["0"]), "model.b", "has 1 entry;"),
    (("b", "0"), "model.b", "list of 2"),
    (("b", ["0", "k.real"]), "model.b[1]", "'k.real'"),
    (("x0", [0.0]), "model.x0", "has 1 entry;"),
    (("x0", [0.0, "1"]), "model.x0[1]", "must be a number"),
    (("x0", [0.0, float("inf")]), "model.x0[1]", "finite"),
    (("parameters", [1]), "model.parameters", "table"),
    (("parameters.k", "100"), "model.parameters.k", "must be a number"),
    (("parameters.k", float("inf")), "model.parameters.k", "finite"),
    (("parameters.k", True), "model.parameters.k", "must be a number"),
    (("parameters.x", 1.0), "model.parameters.x", "also a state"),
    (("parameters.sqrt", 1.0), "model.parameters.sqrt", "reserved (a function"),
    (("parameters.x_eq", 1.0), "model.parameters.x_eq", "of state 'x'"),
    (("parameters.v_peak", 1.0), "model.parameters.v_peak", "of state 'v'"),
    (("parameters.spectral_abscissa", 1.0), "model.parameters.spectral_abscissa",
     "reserved"),
    (("parameters.pi", 3.0), "model.parameters.pi", "reserved"),
    (("parameters.a\nb", 3.0), "model.parameters['a\\nb']", "not a valid name"),
    (("k", 100.0), "model.k", "[model.parameters]"),
    (("state", ["x", "v"]), "model.state", "did you mean 'states'"),
    (("kind", "coupled"), "model.kind", "coupled"),
    (("environment", "wall"), "model.environment", "no environment"),
]


@pytest.mark.parametrize(("edit", "field", "words"), BAD,
                         ids=[f"{e[0]}={e[1]!r}"[:40] for e, _, _ in BAD])
def test_bad_models_name_the_entry(edit, field, words):
    with pytest.raises(InputError) as err:
        parse_linear_model(_edit(*edit))
    assert err.value.field == field
    assert words in err.value.message, err.value.message
    assert "\n" not in str(err.value)


def test_a_parameter_table_that_is_absent_means_constant_entries_only():
    spec = parse_linear_model({"states": ["x", "v"], "A": [["0", 1], [-1, "-2*pi"]]})
    assert spec.parameters == {} and spec.used_names == frozenset()
    with pytest.raises(InputError) as err:
        parse_linear_model({"states": ["x", "v"], "A": [["0", 1], ["-k", 0]]})
    assert err.value.field == "model.A[1][0]" and "unknown name 'k'" in err.value.message


@pytest.mark.parametrize(("A", "names", "want"), [
    ([["0", "1"], ["-k/m", "-c/m"]], ["k", "c"], True),
    ([["0", "1"], ["-k/m", "-c/m"]], ["m"], False),
    ([["0", "1"], ["-k/m", "-c/m"]], ["k", "m"], False),
    ([["0", "k*c"], ["-k*c*m", "1"]], ["k", "c", "m"], True),
    ([["0", "k**2"], ["-1", "1"]], ["k"], False),
    ([["0", "k**2"], ["-1", "c"]], ["c"], True),
    ([["0", "sqrt(m)*k"], ["-1", "1"]], ["k"], True),
    ([["0", "sqrt(m)*k"], ["-1", "1"]], ["m"], False),
    ([["0", "1"], ["-1", "-1"]], ["k"], True),
    ([["0", "1"], ["-1", "-1"]], [], True),
])
def test_is_multi_affine(A, names, want):
    spec = parse_linear_model({"states": ["x", "v"], "A": A,
                               "parameters": {"k": 1.0, "m": 2.0, "c": 3.0}})
    assert spec.is_multi_affine(names) is want
    if want:
        # numeric check: second differences in each name vanish at random points
        rng = np.random.default_rng(1)
        base = {n: rng.uniform(0.5, 2.0, 20) for n in "kmc"}
        for n in names:
            f = [spec.matrices_numpy({**base, n: base[n] + d})[0] for d in (-0.7, 0.0, 0.7)]
            np.testing.assert_allclose(f[0] - 2 * f[1] + f[2], 0.0, atol=1e-12)
