"""Exact stability against numpy eigenvalues; criterion, theta_c and equilibria in closed form."""

import math

import numpy as np
import pytest
from helpers import PAPER, assert_allclose, eig_abscissa, point, random_points
from hypothesis import given, settings
from hypothesis import strategies as st

from hrcmap.analysis import analyze, analyze_point, critical_theta, spectral_abscissa
from hrcmap.sim import CoupledParams, system_matrices


def test_abscissa_and_verdict_match_numpy_eigenvalues():
    vals = random_points(3000, seed=3)
    out = analyze(CoupledParams.create(**vals))
    ref = np.array([eig_abscissa(point(vals, i)) for i in range(3000)])
    assert_allclose(out["spectral_abscissa"], ref, rtol=1e-8, atol=1e-9)
    clear = np.abs(ref) > 1e-7
    assert np.array_equal(out["stable"][clear], ref[clear] < 0)
    # The sample covers every outcome.
    assert set(np.unique(out["boundary"])) == {0, 1, 2}


def test_spring_environment_analysis_matches_eigenvalues():
    vals = random_points(300, seed=4)
    vals.update(K_RE=np.linspace(0, 500, 300), D_RE=np.linspace(0, 10, 300))
    out = analyze(CoupledParams.create(**vals), environment="spring")
    ref = np.array([eig_abscissa(point(vals, i), "spring") for i in range(300)])
    assert_allclose(out["spectral_abscissa"], ref, rtol=1e-8, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-50, 50, allow_nan=False), min_size=4, max_size=4))
def test_spectral_abscissa_of_any_quartic(coeffs):
    import jax

    a1, a2, a3, a4 = coeffs
    roots = np.roots([1.0, a1, a2, a3, a4])
    with jax.enable_x64(True):
        ours = float(spectral_abscissa(a1, a2, a3, a4))
    # Multiple roots are ill-conditioned (error ~ eps^(1/m)); compare at that accuracy.
    assert ours == pytest.approx(roots.real.max(), abs=2e-4 * (1 + np.abs(roots).max()))


def test_criterion_is_eq26_and_boundary_labels():
    vals = random_points(2000, seed=5)
    out = analyze(CoupledParams.create(**vals))
    K_Rp, K_Rf, K_Hp, K_Hf, K_HR = (vals[k] for k in ("K_Rp", "K_Rf", "K_Hp", "K_Hf", "K_HR"))
    eq26 = K_Rp * K_Hp + (K_Rp * K_Hf + K_Hp * K_Rf) * K_HR > 0
    assert np.array_equal(out["criterion_stable"], eq26)
    # Necessary, not sufficient; flutter is exactly "criterion holds, exact test fails".
    assert not np.any(out["stable"] & ~eq26)
    assert np.array_equal(out["boundary"] == 2, eq26 & ~out["stable"])
    assert np.array_equal(out["boundary"] == 1, ~eq26)


def test_flutter_exists_on_the_paper_map():
    # Paper values, K_Rd = 10: Mode IV loses stability by oscillation before det S = 0.
    p = CoupledParams.create(K_Rp=8.0, K_Rf=-3.0, **PAPER)
    out = analyze(p)
    assert bool(out["criterion_stable"]) and not bool(out["stable"])
    ev = np.linalg.eigvals(system_matrices(p)[0])
    top = ev[np.argmax(ev.real)]
    assert top.real > 0 and abs(top.imag) > 0  # a complex pair: flutter


def test_critical_theta_closed_form():
    K_Hp, K_Hf, K_HR = 10.0, 10.0, 30.0
    th_c = float(critical_theta(K_Hp, K_Hf, K_HR))
    assert th_c == pytest.approx(math.pi - math.atan(300.0 / 310.0))
    for k_nor in (0.5, 10.0, 300.0):  # independent of K_nor
        below = analyze(CoupledParams.create(K_nor=k_nor, theta_mod=th_c - 1e-6, **PAPER))
        above = analyze(CoupledParams.create(K_nor=k_nor, theta_mod=th_c + 1e-6, **PAPER))
        assert bool(below["criterion_stable"]) and not bool(above["criterion_stable"])


def test_mode_II_equilibrium_force_is_zero():
    p = CoupledParams.create(K_Rp=0.0, K_Rf=2.0, x_Hr=0.1, **PAPER)
    out = analyze(p)
    assert bool(out["stable"])
    assert float(out["force_eq"]) == pytest.approx(0.0, abs=1e-14)
    assert float(out["x_R_eq"]) == pytest.approx(-float(out["x_H_eq"]))
    assert float(out["x_H_eq"]) == pytest.approx(0.1)


def test_mode_I_holds_its_reference():
    p = CoupledParams.create(K_Rp=6.0, K_Rf=0.0, x_Rr=0.07, x_Hr=0.1, **PAPER)
    out = analyze(p)
    assert float(out["x_R_eq"]) == pytest.approx(0.07, rel=1e-12)


def test_equilibrium_solves_the_linear_system():
    vals = random_points(500, seed=6)
    out = analyze(CoupledParams.create(**vals))
    for i in np.nonzero(out["eq_exists"])[0][:100]:
        p = point(vals, i)
        A, E, e = system_matrices(p)
        X = np.array([out["x_R_eq"][i], out["x_H_eq"][i], 0.0, 0.0])
        assert_allclose(A @ X + E @ [p.x_Rr, p.x_Hr] + e, np.zeros(4), atol=1e-10)


def test_unstable_and_singular_points_have_no_equilibrium():
    out = analyze(CoupledParams.create(K_Rp=0.0, K_Rf=0.0, **PAPER))  # det S = 0
    assert not bool(out["eq_exists"]) and np.isnan(out["force_eq"])
    out = analyze(CoupledParams.create(K_Rp=8.0, K_Rf=-4.0, **PAPER))  # unstable
    assert not bool(out["eq_exists"]) and np.isnan(out["x_R_eq"])


def test_force_grows_towards_the_divergence_boundary():
    # Z23 Fig. 5: |F_eq| grows with theta and blows up at the boundary.
    th = np.linspace(0.3, 2.2, 50)
    out = analyze(CoupledParams.create(K_nor=10.0, theta_mod=th, K_Rd=60.0, **PAPER))
    f = np.abs(out["force_eq"])
    ok = out["eq_exists"]
    assert np.all(np.diff(f[ok]) > 0)


def test_vmap_equals_point_by_point():
    import jax

    vals = random_points(64, seed=7)
    batch = analyze(CoupledParams.create(**vals))
    with jax.enable_x64(True):
        for i in range(0, 64, 7):
            single = analyze_point(point(vals, i))
            for k, v in single.items():
                assert_allclose(batch[k][i], np.asarray(v), rtol=1e-12, atol=1e-14, err_msg=k)


def test_float64_does_not_leak_into_user_config():
    import jax
    import jax.numpy as jnp

    analyze(CoupledParams.create())
    assert jnp.ones(1).dtype == (jnp.float64 if jax.config.jax_enable_x64 else jnp.float32)
