"""n-state linear analysis and certificates (issue 11) against independent oracles:
numpy eigvals / solve, scipy's Lyapunov solver, the coupled model's quartic path."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg as sla
from helpers import random_points
from hypothesis import given, settings
from hypothesis import strategies as st

from hrcmap import InputError
from hrcmap.analysis import (
    analyze,
    certify_linear_box,
    certify_linear_points,
    linear_analysis,
    linear_analysis_point,
    linear_char_poly,
)
from hrcmap.analysis._lmi import coupled_matrices
from hrcmap.sim import CoupledParams


def _random(n, N, seed):
    """Random matrices with spectral abscissae spread around 0 (stable and unstable)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((N, n, n)) * rng.uniform(0.1, 10.0, (N, 1, 1))
    ev = np.linalg.eigvals(A)
    shift = ev.real.max(1) - np.abs(ev).max(1) * rng.uniform(-0.5, 0.5, N)
    return A - shift[:, None, None] * np.eye(n)


def _dominant(ev):
    i = np.lexsort((ev.imag, ev.real), axis=-1)[..., -1]
    return np.take_along_axis(ev, i[..., None], -1)[..., 0]


def _similar(eigs, seed):
    """A real matrix with the given spectrum (2x2 blocks for pairs), randomly rotated."""
    blocks = []
    for z in eigs:
        if isinstance(z, complex):
            blocks.append(np.array([[z.real, z.imag], [-z.imag, z.real]]))
        else:
            blocks.append(np.array([[z]]))
    D = sla.block_diag(*blocks)
    Q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal(D.shape))
    return Q @ D @ Q.T


@pytest.mark.parametrize("n", [2, 3, 4, 6, 12])
def test_matches_numpy_eigvals_and_solve(n):
    A = _random(n, 300, n)
    b = np.random.default_rng(n).standard_normal((300, n))
    r = linear_analysis(A, b)
    ev = np.linalg.eigvals(A)
    sa, rho = ev.real.max(1), np.abs(ev).max(1)
    away = np.abs(sa) > 1e-6 * rho
    assert away.mean() > 0.95 and 0.2 < (sa < 0).mean() < 0.8
    np.testing.assert_array_equal(r["stable"][away], sa[away] < 0)
    assert not r["marginal"][away].any()
    assert np.all(np.abs(r["spectral_abscissa"] - sa) <= 1e-10 * rho)
    lam = _dominant(ev)
    zeta = -lam.real / np.abs(lam)
    # Where two dominant candidates tie, either is right: compare where they do not.
    tol = 1e-9 * rho[:, None]
    other = (np.abs(ev - lam[:, None]) > tol) & (np.abs(ev - lam.conj()[:, None]) > tol)
    clear = sa - np.where(other, ev.real, -np.inf).max(1) > 1e-6 * rho
    np.testing.assert_allclose(r["damping_ratio"][clear], zeta[clear], atol=1e-8)
    x = np.linalg.solve(A, -b[..., None])[..., 0]
    st_ = r["stable"]
    np.testing.assert_array_equal(r["eq_exists"], st_)
    np.testing.assert_allclose(r["x_eq"][st_], x[st_], rtol=1e-8, atol=1e-10)
    assert np.isnan(r["x_eq"][~st_]).all()
    # crossing 1 exactly where det(-A) <= 0 among the unstable points
    un = ~st_
    np.testing.assert_array_equal(r["crossing"][un] == 1, np.linalg.det(-A[un]) <= 0)
    np.testing.assert_array_equal(r["crossing"][st_], 0)
    c = _charpoly(A[:5])
    ref = np.array([np.poly(a) for a in A[:5]])
    assert np.all(np.abs(c - ref) <= 1e-9 * (1 + rho[:5, None]) ** np.arange(n + 1))


def _charpoly(A):
    with jax.enable_x64(True):
        return np.asarray(linear_char_poly(jnp.asarray(A)))


@pytest.mark.parametrize(("eigs", "crossing"), [
    ([0.0, -1.0, -2.0, -3.0], 1),
    ([0.0, complex(-1.0, 2.0), -0.5], 1),
    ([complex(0.0, 1.5), -1.0, -2.0], 2),
    ([complex(0.0, 0.7), complex(-0.3, 4.0), -1.0, -5.0], 2),
])
def test_boundary_points_are_marginal(eigs, crossing):
    A = np.stack([_similar(eigs, s) for s in range(4)])
    r = linear_analysis(A, np.ones(A.shape[-1]))
    assert not r["stable"].any()
    assert r["marginal"].all()
    np.testing.assert_array_equal(r["crossing"], crossing)
    assert not r["eq_exists"].any() and np.isnan(r["x_eq"]).all()
    assert np.all(np.abs(r["spectral_abscissa"]) < 1e-9)
    # ... and never certified, never a crash
    c = certify_linear_points(A)
    assert not c["certified"].any() and np.isnan(c["decay_rate"]).all()


@pytest.mark.parametrize(("eigs", "crossing", "zeta"), [
    ([-1.0, complex(-0.5, 2.0), -3.0], 0, 0.5 / np.hypot(0.5, 2.0)),
    ([-0.2, complex(-0.5, 2.0), -3.0], 0, 1.0),
    ([1.0, -1.0, -2.0], 1, -1.0),
    ([complex(0.5, 2.0), -1.0], 2, -0.5 / np.hypot(0.5, 2.0)),
    ([1.0, 2.0, -1.0, -4.0], 2, -1.0),  # two real roots out: det(-A) > 0, type 2
])
def test_crossing_and_damping_on_constructed_spectra(eigs, crossing, zeta):
    A = _similar(eigs, 7)
    r = linear_analysis(A, np.zeros(len(A)))
    assert r["crossing"] == crossing and r["stable"] == (crossing == 0)
    assert not r["marginal"]
    np.testing.assert_allclose(r["damping_ratio"], zeta, atol=1e-9)
    assert np.isclose(r["spectral_abscissa"], max(complex(z).real for z in eigs), atol=1e-10)


def test_vmap_equals_pointwise_and_batch():
    A = _random(3, 4, 3)
    b = np.random.default_rng(1).standard_normal((4, 3))
    with jax.enable_x64(True):
        f = jax.jit(jax.vmap(linear_analysis_point))
        batched = jax.tree.map(np.asarray, f(jnp.asarray(A), jnp.asarray(b)))
        g = jax.jit(linear_analysis_point)
        for i in range(len(A)):
            one = g(jnp.asarray(A[i]), jnp.asarray(b[i]))
            for k, v in one.items():
                np.testing.assert_allclose(np.asarray(v), batched[k][i], rtol=1e-13,
                                           atol=1e-300, err_msg=k)
    r = linear_analysis(A, b)
    for k in ("stable", "crossing", "x_eq", "spectral_abscissa"):
        np.testing.assert_allclose(r[k], batched[k], rtol=1e-12, err_msg=k)
    # several chunks (the last one padded) give what one chunk gives
    Ab, bb = _random(3, 2100, 9), np.random.default_rng(2).standard_normal((2100, 3))
    whole = linear_analysis(Ab, bb, chunk=1024)
    for lo in (0, 1000, 2000):
        part = linear_analysis(Ab[lo:lo + 100], bb[lo:lo + 100])
        for k, v in part.items():
            np.testing.assert_array_equal(whole[k][lo:lo + 100], v, err_msg=k)
    # leading shapes are kept, b broadcasts
    r2 = linear_analysis(A.reshape(2, 2, 3, 3), b[0])
    assert r2["x_eq"].shape == (2, 2, 3) and r2["stable"].shape == (2, 2)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), scale=st.floats(1e-3, 1e3), n=st.sampled_from([3, 4]))
def test_property_verdict_and_abscissa(seed, scale, n):
    A = _random(n, 64, seed) * scale
    r = linear_analysis(A)
    ev = np.linalg.eigvals(A)
    sa, rho = ev.real.max(1), np.abs(ev).max(1)
    away = np.abs(sa) > 1e-6 * rho
    np.testing.assert_array_equal(r["stable"][away], sa[away] < 0)
    assert np.all(np.abs(r["spectral_abscissa"] - sa) <= 1e-10 * rho)


def test_coupled_model_cross_check():
    pts = random_points(400, seed=5)
    r0 = analyze(CoupledParams.create(**pts))
    A = coupled_matrices(pts)
    b = np.zeros((400, 4))
    b[:, 2], b[:, 3] = pts["K_Rp"] * pts["x_Rr"], pts["K_Hp"] * pts["x_Hr"]
    r = linear_analysis(A, b)
    assert 0.2 < r0["stable"].mean() < 0.9
    np.testing.assert_array_equal(r["stable"], r0["stable"])
    np.testing.assert_array_equal(r["crossing"], r0["boundary"])
    scale = np.abs(np.linalg.eigvals(A)).max(1)
    assert np.all(np.abs(r["spectral_abscissa"] - r0["spectral_abscissa"]) <= 1e-10 * scale)
    np.testing.assert_array_equal(r["eq_exists"], r0["eq_exists"])
    ok = r0["eq_exists"]
    np.testing.assert_allclose(r["x_eq"][ok, 0], r0["x_R_eq"][ok], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(r["x_eq"][ok, 1], r0["x_H_eq"][ok], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(r["x_eq"][ok, 2:], 0.0, atol=1e-9)
    np.testing.assert_allclose(r["det_neg_A"], r0["det_S"], rtol=1e-9)


def test_certify_points_against_scipy_lyapunov():
    A = _random(4, 60, 11)
    c = certify_linear_points(A)
    sa = np.linalg.eigvals(A).real.max(1)
    np.testing.assert_array_equal(c["certified"], sa < 0)
    ok = c["certified"]
    alpha = c["decay_rate"][ok]
    assert np.all(alpha < -sa[ok]) and np.all(alpha >= 0.5 * -sa[ok])
    for Ai, Pi, a in zip(A[ok], c["P"][ok], alpha, strict=True):
        Ps = sla.solve_continuous_lyapunov((Ai + a * np.eye(4)).T, -np.eye(4))
        np.testing.assert_allclose(Pi, Ps / np.linalg.eigvalsh(Ps)[-1], rtol=1e-6, atol=1e-9)
        assert np.linalg.eigvalsh(Pi)[0] > 0
        assert np.linalg.eigvalsh(Ai.T @ Pi + Pi @ Ai + 2 * a * Pi)[-1] < 0
    assert np.isnan(c["decay_rate"][~ok]).all()


def test_certify_points_degenerate_inputs_are_results():
    A = np.zeros((3, 4, 4))
    A[1] = _similar([-1.0, -2.0, -3.0, -4.0], 0)
    A[2, 0, 0] = np.nan
    c = certify_linear_points(A)
    np.testing.assert_array_equal(c["certified"], [False, True, False])
    assert c["status"][2] == 2  # solver_failed: non-finite
    r = linear_analysis(A)
    assert r["crossing"][2] == -1 and not r["stable"][2] and np.isnan(r["x_eq"][2]).all()
    assert not r["stable"][0] and r["crossing"][0] == 1  # A = 0: det(-A) = 0


# ------------------------------------------------------------------ boxes (chain of masses)


def _chain(p):
    """Two masses between walls: springs k1, k2 (to the wall / between), damping c on
    each; x = [x1, x2, v1, v2]. Affine in k1, k2, c separately: multi-affine."""
    k1, k2, c = (np.asarray(p[k], dtype=float) for k in ("k1", "k2", "c"))
    k1, k2, c = np.broadcast_arrays(k1, k2, c)
    A = np.zeros(k1.shape + (4, 4))
    A[..., 0, 2] = A[..., 1, 3] = 1.0
    A[..., 2, 0], A[..., 2, 1] = -(k1 + k2), k2
    A[..., 3, 0], A[..., 3, 1] = k2, -(k1 + k2)
    A[..., 2, 2] = A[..., 3, 3] = -c
    return A


def _chain_independent(k1, k2, c):
    """The same model written out from Newton's law, one point at a time."""
    M = np.eye(2)
    K = np.array([[k1 + k2, -k2], [-k2, k1 + k2]])
    C = c * np.eye(2)
    Minv = np.linalg.inv(M)
    return np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ K, -Minv @ C]])


def test_box_certified_and_holds_inside():
    box = {"k1": [1.0, 2.0], "k2": [0.5, 1.0], "c": [1.5, 2.5]}
    cert = certify_linear_box(_chain, box, multi_affine=True)
    assert cert.certified and len(cert.vertices) == 8 and cert.decay_rate > 0
    rng = np.random.default_rng(0)
    P, a = cert.P, cert.decay_rate
    for _ in range(2000):
        k1, k2, c = (rng.uniform(*box[k]) for k in ("k1", "k2", "c"))
        A = _chain_independent(k1, k2, c)
        assert np.linalg.eigvals(A).real.max() < 0
        assert np.linalg.eigvalsh(A.T @ P + P @ A + 2 * a * P)[-1] < 0


def test_box_without_common_P_is_not_certified():
    # every vertex stable (k > 0, c > 0), but the damping ratio spans 1e-3 .. 1e2:
    # no single quadratic Lyapunov function fits both ends
    box = {"k1": [0.01, 100.0], "k2": [0.0, 0.0], "c": [0.01, 100.0]}
    assert all(np.linalg.eigvals(A).real.max() < 0
               for A in _chain({"k1": [0.01, 0.01, 100.0, 100.0], "k2": 0.0,
                                "c": [0.01, 100.0, 0.01, 100.0]}))
    cert = certify_linear_box(_chain, box, multi_affine=True)
    assert not cert.certified and cert.status == "not_certified"
    assert cert.solver_status == "infeasible"  # the SDP ran: not a vertex test


def test_box_requires_multi_affine_and_valid_box():
    with pytest.raises(InputError) as e:
        certify_linear_box(_chain, {"k1": [1, 2], "c": [1, 2]}, multi_affine=False,
                           base={"k2": 1.0})
    assert e.value.field == "certify" and "not declared multi-affine in k1, c" in str(e.value)
    with pytest.raises(InputError):
        certify_linear_box(_chain, {"k1": [2, 1]}, multi_affine=True)
    with pytest.raises(InputError):
        certify_linear_box(lambda p: np.zeros((5, 4, 4)), {"k1": [1, 2]}, multi_affine=True)


@pytest.mark.parametrize(("A", "b"), [
    (np.zeros((3, 3, 2)), None), (np.zeros((5, 1, 1)), None), (np.zeros((13, 13)), None),
    (np.zeros((4, 3, 3)), np.zeros((4, 2))), ("x", None),
])
def test_bad_input_raises_input_error(A, b):
    with pytest.raises(InputError):
        linear_analysis(A, b)


# ------------------------------------------------------------------ loop form (n > 8)


def test_loop_form_equals_unrolled_form(monkeypatch):
    """Above UNROLL_MAX the Hessenberg, Givens and Newton loops are lax.fori_loop bodies on
    whole rows: forced at n = 6, they agree with the unrolled code to rounding."""
    import hrcmap.analysis._linear as lin

    A = _random(6, 64, 21)
    b = np.random.default_rng(21).standard_normal((64, 6))
    out = {}
    with jax.enable_x64(True):
        for um in (8, 1):
            monkeypatch.setattr(lin, "UNROLL_MAX", um)
            f = jax.jit(lambda A, b: lin._analysis(jnp.moveaxis(A, 0, -1),
                                                 jnp.moveaxis(b, 0, -1), lin.TOL, True))
            out[um] = jax.tree.map(np.asarray, f(jnp.asarray(A), jnp.asarray(b)))
    ref, loop = out[8], out[1]
    for k in ("stable", "marginal", "crossing", "eq_exists", "converged"):
        np.testing.assert_array_equal(loop[k], ref[k], err_msg=k)
    rho = np.abs(np.linalg.eigvals(A)).max(1)
    conv = ref["converged"]
    assert conv.mean() > 0.9
    np.testing.assert_allclose(loop["spectral_abscissa"][conv], ref["spectral_abscissa"][conv],
                               rtol=0, atol=1e-12 * rho.max())
    np.testing.assert_allclose(loop["x_eq"], ref["x_eq"], rtol=1e-11, atol=1e-13)


@pytest.mark.parametrize("n", [9, 12])
def test_loop_form_on_constructed_spectra(n):
    """The loop form (n > 8) against known spectra: stable, unstable (real / complex
    crossing) and on the boundary (an imaginary pair, a zero root)."""
    rest = [complex(-0.5 - 0.1 * k, 1.0 + k) for k in range((n - 3) // 2)]
    rest += [-1.0 - 0.3 * k for k in range(n - 3 - 2 * len(rest))]
    cases = [  # (the three extra eigenvalues, stable, crossing, marginal)
        ([-0.2, complex(-0.05, 3.0)], True, 0, False),
        ([0.3, complex(-0.05, 3.0)], False, 1, False),
        ([-0.2, complex(0.05, 3.0)], False, 2, False),
        ([-0.2, complex(0.0, 3.0)], False, 2, True),
        ([0.0, complex(-0.05, 3.0)], False, 1, True),
    ]
    A = np.stack([_similar(extra + rest, s) for s, (extra, *_) in enumerate(cases)])
    assert A.shape[-1] == n
    r = linear_analysis(A, np.ones(n))
    ev = np.linalg.eigvals(A)
    for i, (_, stable, crossing, marginal) in enumerate(cases):
        assert r["stable"][i] == stable and r["crossing"][i] == crossing, i
        assert r["marginal"][i] == marginal, i
    np.testing.assert_allclose(r["spectral_abscissa"], ev.real.max(1), atol=1e-9)
    x = np.linalg.solve(A[0], -np.ones(n))
    np.testing.assert_allclose(r["x_eq"][0], x, rtol=1e-8, atol=1e-10)


def test_point_function_without_x64_uses_the_float32_route():
    """The exponent-bit scaling is float64 only: float32 input (x64 disabled) takes the
    ldexp route (no dtype-truncation warnings, the right verdict and abscissa)."""
    import warnings

    A = _similar([-1.0, complex(-0.5, 2.0), 0.5], 3)
    with jax.enable_x64(False), warnings.catch_warnings():
        warnings.simplefilter("error")
        r = jax.jit(linear_analysis_point)(jnp.asarray(A, jnp.float32))
    assert r["stable"].dtype == bool and not bool(r["stable"]) and int(r["crossing"]) == 1
    assert abs(float(r["spectral_abscissa"]) - 0.5) < 1e-4


def test_chunks_spread_over_several_cpu_devices(tmp_path):
    """With one JAX CPU device per core (docs/model.md §7.4) the chunks go to the devices
    in turn: a fresh process with 2 CPU devices gives bit for bit what this one gives,
    and numpy's verdicts and solutions."""
    import os
    import subprocess
    import sys

    A, b = _random(3, 2100, 11), np.random.default_rng(3).standard_normal((2100, 3))
    np.savez(tmp_path / "in.npz", A=A, b=b)
    code = (
        "import jax, numpy as np\n"
        "jax.config.update('jax_num_cpu_devices', 2)\n"
        "from hrcmap.analysis import linear_analysis\n"
        "assert len(jax.local_devices()) == 2, jax.local_devices()\n"
        f"d = np.load({str(tmp_path / 'in.npz')!r})\n"
        "r = linear_analysis(d['A'], d['b'], chunk=1024)\n"
        f"np.savez({str(tmp_path / 'out.npz')!r}, **r)\n")
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    two = np.load(tmp_path / "out.npz")
    one = linear_analysis(A, b, chunk=1024)
    assert set(two.files) == set(one)
    for k, v in one.items():
        np.testing.assert_array_equal(two[k], v, err_msg=k)
    ev = np.linalg.eigvals(A)
    sa = ev.real.max(1)
    away = np.abs(sa) > 1e-8 * np.abs(ev).max(1)
    np.testing.assert_array_equal(two["stable"][away], sa[away] < 0)
    st_ = two["stable"]
    x = np.linalg.solve(A[st_], -b[st_][..., None])[..., 0]
    np.testing.assert_allclose(two["x_eq"][st_], x, rtol=1e-9, atol=1e-12)


# ------------------------------------------------------------------ fraction-free Routh test


def _exact_hurwitz(c):
    """Routh-Hurwitz on the exact rationals of the float coefficients (the oracle)."""
    from fractions import Fraction

    c = [Fraction(float(x)) for x in c]
    n = len(c) - 1
    L = n // 2 + 1
    r0 = [c[i] if i <= n else Fraction(0) for i in range(0, 2 * L, 2)]
    r1 = [c[i] if i <= n else Fraction(0) for i in range(1, 2 * L, 2)]
    if not (c[n] > 0 and r1[0] > 0):
        return False
    for _ in range(1, n - 1):
        q = r0[0] / r1[0]
        r0, r1 = r1, [r0[j + 1] - q * r1[j + 1] for j in range(L - 1)] + [Fraction(0)]
        if not r1[0] > 0:
            return False
    return True


def _sign_test(C):
    import hrcmap.analysis._linear as lin

    with jax.enable_x64(True):
        f = jax.jit(lambda C: lin._hurwitz_sign(list(C))[0])
        return np.asarray(f(jnp.asarray(C.T)))


@pytest.mark.parametrize("n", [3, 6, 12])
def test_fraction_free_sign_test_against_exact_routh(n):
    """The bisection's sign test (fraction-free rows, renormalised by powers of two)
    against the Routh array in exact rational arithmetic: equal on polynomials from
    random roots (stable and unstable, pairs included) whose margins are not tiny."""
    rng = np.random.default_rng(n)
    C, margin = [], []
    for _ in range(300):
        k = int(rng.integers(0, n // 2 + 1))
        re = rng.uniform(-2, -0.05, n - k)
        zs = [complex(a, b) for a, b in zip(rng.uniform(-2, -0.05, k), rng.uniform(0.1, 3, k),
                                            strict=True)]
        roots = np.concatenate([re, zs, np.conj(zs)])[:n]
        if rng.uniform() < 0.5:  # unstable: one real root or pair moved right
            roots = np.where(roots.real == roots.real.max(), roots + 1.5, roots)
        C.append(np.real(np.poly(roots)))
        margin.append(np.abs(roots.real).min())
    C, margin = np.array(C), np.array(margin)
    ok = _sign_test(C)
    clear = margin > 1e-3
    want = np.array([_exact_hurwitz(c) for c in C])
    assert 0.1 < want.mean() < 0.9
    np.testing.assert_array_equal(ok[clear], want[clear])


@pytest.mark.parametrize("n", [3, 6, 12])
def test_fraction_free_sign_test_over_and_underflow_only_say_not_hurwitz(n):
    """Coefficients over 600 decades (rows whose products leave the float range): the
    test never says Hurwitz where the exact Routh array says not. At n = 3 the cubics
    x^3 + a x^2 + b x + c are Hurwitz (a b > c) while a b overflows, or underflows to a
    subnormal: there it says "not Hurwitz" (the over/underflow path is exercised)."""
    rng = np.random.default_rng(100 + n)
    if n == 3:
        la = rng.uniform(100, 300, 200)  # log10 a; log10(a b) in 310 .. 400
        over = np.stack([np.ones(200), 10.0 ** la, 10.0 ** (rng.uniform(310, 400, 200) - la),
                         10.0 ** rng.uniform(-300, 300, 200)], 1)
        la = rng.uniform(-160, -150, 200)  # a b below the smallest normal, above c
        under = np.stack([np.ones(200), 10.0 ** la, 10.0 ** (rng.uniform(-318, -309, 200) - la),
                          np.full(200, 1e-320)], 1)
        C = np.vstack([over, under])
    else:
        # positive coefficients (the necessary condition), spread from 1e-300 to 1e300,
        # and Hurwitz polynomials from real roots spread over 1e-45 .. 1e45
        C = np.vstack([
            np.hstack([np.ones((200, 1)), 10.0 ** rng.uniform(-300, 300, (200, n))]),
            [np.real(np.poly(-(10.0 ** rng.uniform(-45, 45, n)))) for _ in range(200)]])
    assert np.isfinite(C).all()
    ok = _sign_test(C)
    want = np.array([_exact_hurwitz(c) for c in C])
    assert not (ok & ~want).any()
    if n == 3:
        assert want.all() and not ok.any()
    else:
        assert ok.any() and want[200:].all()


def test_non_finite_points_are_masked_in_the_kernel():
    """Non-finite A or b (masked inside the kernel, in a chunk of several blocks): those
    points undefined, every other point as in a run without them."""
    A = _random(4, 3000, 7)
    b = np.random.default_rng(7).standard_normal((3000, 4))
    A2, b2 = A.copy(), b.copy()
    A2[5, 1, 2], A2[1500, 0, 0], b2[2999, 3] = np.nan, np.inf, -np.inf
    bad = np.zeros(3000, bool)
    bad[[5, 1500, 2999]] = True
    r, r2 = linear_analysis(A, b, chunk=2048), linear_analysis(A2, b2, chunk=2048)
    for k, v in r2.items():
        if v.dtype == bool:
            assert not v[bad].any(), k
        elif k == "crossing":
            assert (v[bad] == -1).all()
        else:
            assert np.isnan(v[bad]).all(), k
        np.testing.assert_array_equal(v[~bad], r[k][~bad], err_msg=k)
