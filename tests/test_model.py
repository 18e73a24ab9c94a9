"""The model's equations: sign convention, matrices versus the right-hand side, modes."""

import math

import numpy as np
import pytest
from helpers import PAPER, assert_allclose, point, random_points
from hypothesis import given, settings
from hypothesis import strategies as st

from hrcmap import InputError
from hrcmap.sim import (
    CoupledParams,
    accelerations,
    coupling_force,
    mode_of,
    system_matrices,
    system_matrices_axes,
)


def test_sign_convention_pulls_the_coupling_together():
    # A stretched coupling (x_R + x_H > 0) pulls the robot back: F < 0 (model.md §1).
    assert coupling_force(0.1, 0.05, 30.0) == pytest.approx(-4.5)
    # Mode II moves along the applied force: with K_Rp = 0 the robot accelerates with F.
    p = CoupledParams.create(K_Rp=0.0, K_Rf=1.0, **PAPER)
    a_R, _, F, _ = accelerations(0.0, 0.1, 0.0, 0.0, 0.0, 0.1, 0.0, 1.0, p, "none")
    assert F < 0 and a_R < 0


def test_paper_literal_sign_would_make_the_arm_unstable():
    # The reason for the convention: with +F the human alone has K_Hp - K_Hf K_HR < 0.
    assert PAPER["K_Hp"] - PAPER["K_Hf"] * PAPER["K_HR"] < 0


def test_matrices_reproduce_the_right_hand_side(x64):
    vals = random_points(50, seed=1)
    rng = np.random.default_rng(2)
    for i in range(50):
        p = point(vals, i)
        A, E, e = system_matrices(p)
        X = rng.normal(size=4)
        a_R, a_H, _, _ = accelerations(*X, p.x_Rr, p.x_Hr, p.K_Rp, p.K_Rf, p, "none")
        rhs = A @ X + E @ np.array([p.x_Rr, p.x_Hr]) + e
        assert_allclose(rhs, [X[2], X[3], a_R, a_H], rtol=1e-12, atol=1e-12)


def test_spring_environment_enters_through_the_sensor(x64):
    p = CoupledParams.create(K_Rp=3.0, K_Rf=0.5, K_RE=200.0, D_RE=4.0, x_Er=0.05, **PAPER)
    A, E, e = system_matrices(p, "spring")
    X = np.array([0.02, -0.01, 0.3, -0.2])
    a_R, a_H, _, _ = accelerations(*X, p.x_Rr, p.x_Hr, p.K_Rp, p.K_Rf, p, "spring")
    assert_allclose(A @ X + E @ [p.x_Rr, p.x_Hr] + e, [X[2], X[3], a_R, a_H], rtol=1e-12)


def test_wall_pushes_and_never_pulls():
    from hrcmap.sim import environment_force

    p = CoupledParams.create(K_RE=100.0, D_RE=10.0, x_Er=0.1)
    assert environment_force(0.05, 0.0, p, "wall") == 0.0
    assert environment_force(0.11, 0.0, p, "wall") == pytest.approx(-1.0)
    # Leaving the wall fast: the damper would pull; a unilateral contact does not.
    assert environment_force(0.101, -1.0, p, "wall") == 0.0


@settings(max_examples=80, deadline=None)
@given(st.sampled_from(["none", "spring", "wall"]), st.integers(0, 10**6),
       st.floats(0.0, 50.0), st.floats(-5.0, 5.0))
def test_the_collected_accelerations_are_the_model_s(environment, seed, K_Rp, K_Rf):
    # The simulator's RK4 step evaluates Z23 eqs. 2-3 with S, D and the references' terms
    # formed once (stiffness_damping with explicit gains, as a switched controller holds
    # them): the same accelerations as the right-hand side, to rounding, in and out of a
    # wall's contact.
    import jax

    from hrcmap.sim._coupled import collected_accelerations, stiffness_damping

    rng = np.random.default_rng(seed)
    p = point({**random_points(1, seed=seed), "K_RE": [rng.uniform(10, 2000)],
               "D_RE": [rng.uniform(0, 40)], "x_Er": [rng.uniform(-0.1, 0.1)]}, 0)
    X = rng.normal(scale=0.1, size=4)
    x_Rr, x_Hr = rng.normal(scale=0.1, size=2)
    u_R = K_Rp * x_Rr + (K_Rf * p.K_RE * p.x_Er if environment == "spring" else 0.0)
    with jax.enable_x64(True):  # a fixture would be shared by hypothesis' examples
        a_R, a_H, _, _ = accelerations(*X, x_Rr, x_Hr, K_Rp, K_Rf, p, environment)
        SD = stiffness_damping(p, environment, K_Rp=K_Rp, K_Rf=K_Rf)
        got = collected_accelerations(*X, u_R, p.K_Hp * x_Hr, SD, K_Rf, p, environment)
    scale = 1.0 + sum(abs(g) for g in (K_Rp, K_Rf * p.K_HR, K_Rf * p.K_RE, p.K_Hp,
                                       p.K_Hf * p.K_HR, p.K_Rd, p.K_Hd))
    assert_allclose(np.asarray(got, float), [a_R, a_H], rtol=0, atol=1e-13 * scale)


def test_the_gains_given_to_stiffness_damping_replace_the_point_s(x64):
    from hrcmap.sim._coupled import stiffness_damping

    p = CoupledParams.create(K_Rp=3.0, K_Rf=0.5, K_RE=200.0, D_RE=4.0, **PAPER)
    q = CoupledParams.create(K_Rp=2.0, K_Rf=1.5, K_RE=200.0, D_RE=4.0, **PAPER)
    for env in ("none", "spring", "wall"):
        assert stiffness_damping(p, env, K_Rp=2.0, K_Rf=1.5) == stiffness_damping(q, env)
        assert stiffness_damping(p, env) == stiffness_damping(p, env, K_Rp=3.0, K_Rf=0.5)


def test_axes_matrix_reduces_to_one_axis_and_decouples():
    p = CoupledParams.create(K_Rp=4.0, K_Rf=-1.0, **PAPER)
    A1, _, _ = system_matrices(p)
    A, E = system_matrices_axes(4.0, -1.0, p.K_Rd, 10.0, 50.0, 10.0, 30.0)
    assert_allclose(A, A1, rtol=1e-15)
    A3, _ = system_matrices_axes([4.0] * 3, [-1.0] * 3, [p.K_Rd] * 3, 10.0, 50.0, 10.0, 30.0)
    ev1 = np.sort_complex(np.linalg.eigvals(A1))
    ev3 = np.sort_complex(np.linalg.eigvals(np.asarray(A3)))
    assert_allclose(ev3, np.repeat(ev1, 3), rtol=1e-8, atol=1e-9)


@pytest.mark.parametrize(("theta", "mode"), [
    (0.0, 2), (0.05, 2), (0.1, 3), (0.7, 3), (math.pi / 2 - 0.1, 1), (1.55, 1),
    (math.pi / 2, 4), (2.5, 4),
])
def test_mode_bands_of_design_table(theta, mode):
    k = 10.0
    K_Rp, K_Rf = k * math.sin(theta), k * math.cos(theta)
    if theta == math.pi / 2:
        K_Rf = 0.0  # exactly the seam: Mode IV's closed lower end
    assert int(mode_of(K_Rp, K_Rf, 0.1)) == mode


def test_mode_undefined_at_origin_and_theta_pi():
    assert int(mode_of(0.0, 0.0, 0.1)) == 0
    assert int(mode_of(0.0, -3.0, 0.1)) == 0
    assert int(mode_of(-0.0, -3.0, 0.1)) == 0


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, math.pi - 1e-6), st.floats(0.01, 100.0))
def test_mode_depends_on_theta_only(theta, k_nor):
    a = mode_of(k_nor * math.sin(theta), k_nor * math.cos(theta), 0.1)
    b = mode_of(math.sin(theta), math.cos(theta), 0.1)
    assert int(a) == int(b)


@pytest.mark.parametrize(("values", "field"), [
    ({"K_Hd": -1.0}, "model.K_Hd"),
    ({"K_Hp": float("nan")}, "model.K_Hp"),
    ({"K_Hpp": 1.0}, "model.K_Hpp"),
    ({"K_nor": 5.0, "K_Rp": 1.0}, "model.K_Rp"),
    ({"theta_mod": 4.0}, "model.theta_mod"),
])
def test_bad_parameters_name_the_field(values, field):
    with pytest.raises(InputError) as exc:
        CoupledParams.create(**values)
    assert exc.value.field == field


def test_unknown_parameter_suggests_closest():
    with pytest.raises(InputError, match="did you mean 'K_Hp'"):
        CoupledParams.create(K_Hpp=1.0)


def test_polar_gains():
    p = CoupledParams.create(K_nor=10.0, theta_mod=math.pi / 3)
    assert float(p.K_Rp) == pytest.approx(10 * math.sin(math.pi / 3))
    assert float(p.K_Rf) == pytest.approx(5.0)
