"""The penducobot of [J14] (model.md §2): model, linearisation, controllability, LQR, loops."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
import sympy as sp

from hrcmap._errors import InputError
from hrcmap._x64 import float64
from hrcmap.kinds import penducobot as pb_kind
from hrcmap.sim import penducobot as pb

TH0 = -math.pi / 4
# Deliberately not the paper's values, so that a swapped parameter cannot hide.
ODD = pb.PenducobotParams(m=7.0, mu=1.3, l=2.5, L=3.2, h=0.7, f_O=0.3, f_A=0.45, g=9.7)


# --------------------------------------------------------------------------- model


def _sympy_lagrangian():
    """Euler-Lagrange equations of the sketch, from scratch (model.md §2)."""
    th, al, thd, ald, thdd, aldd = sp.symbols("th al thd ald thdd aldd", real=True)
    m, mu, l, L, h, g = sp.symbols("m mu l L h g", positive=True)
    # bar about O: inertia m L^2/3; point mass mu at l e(th) + h e(al)
    vx = -l * sp.sin(th) * thd - h * sp.sin(al) * ald
    vy = l * sp.cos(th) * thd + h * sp.cos(al) * ald
    T = sp.Rational(1, 2) * (m * L**2 / 3) * thd**2 + sp.Rational(1, 2) * mu * (vx**2 + vy**2)
    V = m * g * (L / 2) * sp.sin(th) + mu * g * (l * sp.sin(th) + h * sp.sin(al))
    q, qd, qdd = [th, al], [thd, ald], [thdd, aldd]

    def ddt(expr):
        return sum(sp.diff(expr, a) * b for a, b in zip(q + qd, qd + qdd, strict=True))

    el = [ddt(sp.diff(T, qd[i])) - sp.diff(T, q[i]) + sp.diff(V, q[i]) for i in range(2)]
    M = sp.Matrix(2, 2, lambda i, j: sp.diff(T, qd[i], qd[j]))
    G = sp.Matrix([sp.diff(V, a) for a in q])
    vel = sp.Matrix([e.subs({thdd: 0, aldd: 0}) for e in el]) - G  # C(q, q') q'
    args = (th, al, thd, ald, m, mu, l, L, h, g)
    return (sp.lambdify(args, M, "numpy"), sp.lambdify(args, G, "numpy"),
            sp.lambdify(args, vel, "numpy"), sp.lambdify(args, sp.Matrix([T + V]), "numpy"))


def test_mass_coriolis_gravity_match_a_sympy_lagrangian():
    fM, fG, fV, fE = _sympy_lagrangian()
    rng = np.random.default_rng(0)
    p = ODD
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 2)
        qd = rng.normal(size=2)
        args = (*q, *qd, p.m, p.mu, p.l, p.L, p.h, p.g)
        with jax.enable_x64(True):
            M = np.asarray(pb.mass_matrix(q, p))
            C = np.asarray(pb.coriolis_matrix(q, qd, p))
            G = np.asarray(pb.gravity_vector(q, p))
            # Mdot along qd by autodiff, for the skew-symmetry of Mdot - 2C (passivity)
            Mdot = np.asarray(jax.jvp(lambda qq: pb.mass_matrix(qq, p), (jnp.asarray(q),),
                                      (jnp.asarray(qd),))[1])
            energy = float(pb.energy(jnp.concatenate([q, qd]), p))
        np.testing.assert_allclose(M, np.asarray(fM(*args), float), rtol=1e-13)
        np.testing.assert_allclose(G, np.asarray(fG(*args), float).ravel(), rtol=1e-13,
                                   atol=1e-13)
        np.testing.assert_allclose(C @ qd, np.asarray(fV(*args), float).ravel(), rtol=1e-12,
                                   atol=1e-12)
        N = Mdot - 2 * C
        np.testing.assert_allclose(N, -N.T, atol=1e-12)
        assert energy == pytest.approx(float(np.asarray(fE(*args)).ravel()[0]), rel=1e-12)
    # J_alpha = mu h^2 is the (2, 2) entry of the Hessian of T
    assert pb.inertias(p)[2] == pytest.approx(p.mu * p.h**2)


def test_dynamics_satisfies_the_equation_of_motion():
    rng = np.random.default_rng(1)
    p = ODD
    for _ in range(5):
        y = rng.normal(size=4)
        tau = rng.normal() * 10

        def residual(y=y, tau=tau):
            yd = pb.dynamics(jnp.asarray(y), tau, p)
            q, qd, qdd = y[:2], y[2:], yd[2:]
            lhs = pb.mass_matrix(q, p) @ qdd + pb.coriolis_matrix(q, qd, p) @ qd \
                + pb.gravity_vector(q, p)
            rhs = jnp.array([tau, 0.0]) + pb.friction_torque(qd, p)
            return np.asarray(lhs - rhs), np.asarray(yd[:2])

        res, vel = float64(residual)()
        np.testing.assert_allclose(res, 0.0, atol=1e-11)
        np.testing.assert_allclose(vel, y[2:])


@float64
def _integrate(y0, p, tau, dt, n):
    def body(y, _):
        y = pb.rk4_step(lambda yy: pb.dynamics(yy, tau, p), y, dt)
        return y, pb.energy(y, p)

    _, E = jax.lax.scan(body, jnp.asarray(y0), None, length=n)
    return np.asarray(E), float(pb.energy(jnp.asarray(y0), p))


def test_energy_is_conserved_without_friction_and_input():
    p = ODD._replace(f_O=0.0, f_A=0.0)
    E, E0 = _integrate(np.array([0.3, 4.0, 1.5, -2.0]), p, 0.0, 1e-3, 5000)
    assert np.max(np.abs(E - E0)) < 1e-8 * max(1.0, abs(E0))
    # with friction it can only decrease (dE/dt = -qd^T D qd <= 0)
    E, E0 = _integrate(np.array([0.3, 4.0, 1.5, -2.0]), ODD, 0.0, 1e-3, 3000)
    assert E[-1] < E0 and np.all(np.diff(E) < 1e-10)


def test_equilibria_and_their_character():
    for branch, kind in (("hanging", "stable"), ("upright", "saddle")):
        y0, tau0 = pb.equilibrium(TH0, branch=branch)
        yd = float64(lambda y0=y0, tau0=tau0: np.asarray(
            pb.dynamics(jnp.asarray(y0), tau0, pb.PenducobotParams())))()
        np.testing.assert_allclose(yd, 0.0, atol=1e-12)
        assert pb.equilibrium_kind(TH0, branch=branch)[0] == kind
    assert pb.equilibrium(TH0)[1] == pytest.approx((10 * 5 / 2 + 2 * 4) * 9.81 * math.cos(TH0))
    with pytest.raises(InputError):
        pb.equilibrium(TH0, branch="sideways")


# --------------------------------------------------------------------------- linearisation


def _fd_jacobian(f, x, eps=1e-6):
    cols = [(f(x + eps * e) - f(x - eps * e)) / (2 * eps) for e in np.eye(x.size)]
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("theta0", [TH0, 0.4])
def test_linearisation_matches_finite_differences_in_every_frame(theta0):
    p = pb.PenducobotParams()
    y0, tau0 = pb.equilibrium(theta0, p)
    f = jax.jit(pb.dynamics)

    def fy(y, tau=tau0):
        return np.asarray(f(jnp.asarray(y), tau, p))

    # coordinate changes written out by hand, not through frame_transform
    def stated(x, tau=tau0):  # x = (th, phi, th', phi'), al = th + phi + 3pi/2
        th, ph, thd, phd = x
        yd = fy(np.array([th, th + ph + 1.5 * np.pi, thd, thd + phd]), tau)
        return np.array([yd[0], yd[1] - yd[0], yd[2], yd[3] - yd[2]])

    def paper(w, tau=tau0):  # w = (th, th + al, th', th' + al')
        yd = fy(np.array([w[0], w[1] - w[0], w[2], w[3] - w[2]]), tau)
        return np.array([yd[0], yd[0] + yd[1], yd[2], yd[2] + yd[3]])

    x0 = {"natural": y0, "stated": np.array([theta0, -theta0, 0, 0]),
          "paper": np.array([theta0, theta0 + 1.5 * np.pi, 0, 0])}
    fun = {"natural": fy, "stated": stated, "paper": paper}
    with jax.enable_x64(True):
        for frame in ("natural", "stated", "paper"):
            A, B = pb.linearize(theta0, p, frame)
            A_fd = _fd_jacobian(fun[frame], x0[frame])
            B_fd = (fun[frame](x0[frame], tau0 + 1e-4) - fun[frame](x0[frame], tau0 - 1e-4)) / 2e-4
            np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-7)
            np.testing.assert_allclose(B.ravel(), B_fd, rtol=1e-6, atol=1e-9)


# --------------------------------------------------------------------------- controllability


def test_controllable_everywhere_below_the_friction_bound():
    p = pb.PenducobotParams()
    cond = pb.controllability_condition(p)
    assert cond["holds"] and cond["bound"] == pytest.approx(2 * 2 * 0.5 * math.sqrt(0.5 * 9.81))
    assert pb.uncontrollable_thetas(p).size == 0
    for th in np.linspace(-np.pi, np.pi, 37)[:-1]:
        c = pb.controllability(*pb.linearize(th, p, "natural"))
        assert c["rank"] == 4 and c["pbh_margin"] > 1e-6, th


def test_frictionless_loses_controllability_with_the_arm_horizontal():
    p = pb.PenducobotParams(f_O=0.0, f_A=0.0)
    np.testing.assert_allclose(pb.uncontrollable_thetas(p), [0.0, math.pi], atol=1e-12)
    lost = pb.controllability(*pb.linearize(0.0, p))
    assert lost["rank"] < 4 and not lost["controllable"] and lost["pbh_margin"] < 1e-12
    assert pb.controllability(*pb.linearize(TH0, p))["controllable"]
    # friction at A alone restores it
    assert pb.controllability(*pb.linearize(0.0, p._replace(f_A=0.8)))["controllable"]


def _ctrb_det(theta, p):
    A, B = pb.linearize(theta, p, "natural")
    return np.linalg.det(np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(4)]))


def test_above_the_friction_bound_controllability_is_lost_at_predicted_angles():
    p = pb.PenducobotParams(f_A=6.0)
    assert not pb.controllability_condition(p)["holds"]
    crit = pb.uncontrollable_thetas(p)
    assert crit.size > 0
    # independent oracle: the controllability determinant changes sign at each of them
    for th in crit:
        assert _ctrb_det(th - 1e-3, p) * _ctrb_det(th + 1e-3, p) < 0, th
        assert pb.controllability(*pb.linearize(th, p))["pbh_margin"] < 1e-9
    # and nowhere else on a grid (sign changes only between grid points bracketing a root)
    grid = np.linspace(-np.pi + 1e-3, np.pi - 1e-3, 721)
    d = np.array([_ctrb_det(th, p) for th in grid])
    changes = grid[:-1][np.sign(d[:-1]) != np.sign(d[1:])]
    assert len(changes) == len(crit)
    assert np.all(np.min(np.abs(changes[:, None] - crit[None, :]), axis=1) < 0.01)


# --------------------------------------------------------------------------- LQR


@pytest.mark.parametrize("weights", [1, 2])
@pytest.mark.parametrize("frame", ["stated", "paper"])
def test_lqr_gain_solves_the_riccati_equation_and_stabilises(frame, weights):
    Q, R = pb.PAPER_WEIGHTS[weights]
    d = pb.lqr(Q, R, frame)
    S = scipy.linalg.solve_continuous_are(d.A, d.B, np.diag(Q), np.array([[R]]))
    K = (d.B.T @ S / R).ravel()
    np.testing.assert_allclose(d.K, K, rtol=1e-5, atol=1e-8 * np.abs(K).max())
    assert np.all(d.eigenvalues.real < 0) and d.controllable
    # the same feedback on the stated coordinates gives the same closed loop
    As, Bs = pb.linearize(TH0, frame="stated")
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(As - Bs @ d.K_stated[None])),
                               np.sort_complex(d.eigenvalues), rtol=1e-7)
    # and K_stated . x equals K . z for z written by hand from x
    x = np.array([0.1, -0.2, 0.3, 0.05])
    z = x if frame == "stated" else np.array([x[0], 2 * x[0] + x[1], x[2], 2 * x[2] + x[3]])
    assert d.K_stated @ x == pytest.approx(d.K @ z, rel=1e-10)
    assert d.state == pb.FRAMES[frame] and d.g == 9.81


def test_frames_differ_and_g_is_a_parameter():
    s = pb.lqr(*pb.PAPER_WEIGHTS[1], "stated")
    pa = pb.lqr(*pb.PAPER_WEIGHTS[1], "paper")
    assert not np.allclose(s.K_stated, pa.K_stated, rtol=0.1)
    g98 = pb.lqr(*pb.PAPER_WEIGHTS[1], "stated", pb.PenducobotParams(g=9.8))
    assert g98.g == 9.8 and not np.allclose(g98.K, s.K, rtol=1e-6)
    for bad in (dict(frame="polar"), dict(R=0.0), dict(Q=(1, 2, 3))):
        with pytest.raises(InputError):
            pb.lqr(**{"Q": (1, 1, 1, 1), "R": 1.0, **bad})


# --------------------------------------------------------------------------- closed loop


DT = 2e-3


@pytest.mark.parametrize("weights,frame", [(1, "stated"), (2, "stated"), (1, "paper")])
def test_nonlinear_closed_loop_converges_from_the_paper_initial_condition(weights, frame):
    d = pb.lqr(*pb.PAPER_WEIGHTS[weights], frame)
    n = int(15.0 / DT)
    # the paper's initial condition th = th_d = -45 deg, phi = 45 deg is an equilibrium
    r = pb.simulate_closed_loop(np.zeros(n), DT, d.K_stated)
    assert r["theta"][0] == pytest.approx(TH0) and r["phi"][0] == pytest.approx(-TH0)
    assert max(np.abs(r["e_theta"]).max(), np.abs(r["e_phi"]).max()) < 1e-9
    # and the loop pulls a perturbed start back to it (10 deg on theta, 15 deg on phi)
    x0 = np.array([TH0 + math.radians(10), -TH0 + math.radians(15), 0.0, 0.0])
    r = pb.simulate_closed_loop(np.zeros(n), DT, d.K_stated, x0=x0)
    final = r["metrics"]["final_state"].copy()
    # Weighting 2 snaps theta back within ~20 ms with almost no weight on phi: the yank
    # spins the pendulum once round before it settles, so compare phi modulo 2 pi.
    final[1] = -TH0 + math.remainder(final[1] + TH0, 2 * math.pi)
    np.testing.assert_allclose(final, [TH0, -TH0, 0, 0], atol=2e-3)
    assert abs(r["e_theta"][0]) == pytest.approx(math.radians(10))


def test_linear_plant_agrees_with_nonlinear_for_small_motion():
    d = pb.lqr(*pb.PAPER_WEIGHTS[1], "stated")
    n = int(5.0 / DT)
    x0 = np.array([TH0 + 1e-3, -TH0 - 2e-3, 0.0, 0.0])
    nl = pb.simulate_closed_loop(np.zeros(n), DT, d.K_stated, x0=x0, plant="nonlinear")
    li = pb.simulate_closed_loop(np.zeros(n), DT, d.K_stated, x0=x0, plant="linear")
    dev = np.abs(nl["theta"] - TH0).max() + np.abs(nl["phi"] + TH0).max()
    diff = np.abs(nl["theta"] - li["theta"]).max() + np.abs(nl["phi"] - li["phi"]).max()
    assert diff < 1e-2 * dev  # second-order small


def test_sine_push_is_tracked_and_weighting_2_favours_theta():
    r1 = pb.simulate_push(1, dt=DT)
    r2 = pb.simulate_push(2, dt=DT)
    m1, m2 = r1["nonlinear"]["metrics"], r2["nonlinear"]["metrics"]
    # the reference really moves (about 0.7 rad), the arm follows it
    assert np.ptp(r1["nonlinear"]["theta_d"]) > 0.5
    assert m1["theta_err_peak"] < 0.1 and m2["theta_err_peak"] < 1e-3
    assert m2["theta_err_rms"] < m1["theta_err_rms"] and m2["phi_err_rms"] > m1["phi_err_rms"]
    # feed-forward: with the reference at rest the torque is the gravity torque
    tr = r1["nonlinear"]
    assert tr["tau_ff"][0] == pytest.approx(pb.equilibrium(TH0)[1])
    for key in ("nonlinear", "linear"):
        assert np.all(np.isfinite(r1[key]["theta"]))


def test_batched_closed_loop_equals_point_by_point():
    n = int(4.0 / DT)
    t = np.arange(n) * DT
    force = np.stack([10 * np.sin(2 * np.pi * t / 4), -8 * np.sin(2 * np.pi * t / 3)])
    K = np.stack([pb.lqr(*pb.PAPER_WEIGHTS[1], "stated").K_stated,
                  pb.lqr(*pb.PAPER_WEIGHTS[2], "paper").K_stated])
    p = pb.PenducobotParams(g=np.array([9.81, 9.8]), f_A=np.array([0.8, 0.5]))
    batch = pb.closed_loop_metrics(force, DT, K, p, theta0=np.array([TH0, -0.6]))
    for i in range(2):
        one = pb.simulate_closed_loop(force[i], DT, K[i],
                                      pb.PenducobotParams(g=[9.81, 9.8][i], f_A=[0.8, 0.5][i]),
                                      theta0=[TH0, -0.6][i])
        for k, v in one["metrics"].items():
            np.testing.assert_allclose(batch[k][i], v, rtol=1e-12, atol=1e-14)


def _sweep_params(n, **over):
    P = {k: np.full(n, v[0]) for k, v in pb_kind.SWEEP_PARAMETERS.items()}
    P.update({k: np.asarray(v, float) for k, v in over.items()})
    return P


def test_sweep_adapter():
    # the third point: frictionless with the arm horizontal, not stabilisable
    P = _sweep_params(3, q1=[1.0, 1e4, 1.0], q2=[1e-11, 1e-6, 1.0], q3=[1e-8, 1e-3, 1.0],
                      q4=[0.1, 1e-3, 1.0], frame=[0, 1, 0], theta0_deg=[-45, -45, 0],
                      f_O=[0.8, 0.8, 0.0], f_A=[0.8, 0.8, 0.0])
    opts = {"duration": 4.0, "dt": DT}
    out = pb_kind.evaluate_sweep(P, opts)
    assert set(out) == set(pb_kind.SWEEP_OUTPUTS)
    assert all(v.shape == (3,) for v in out.values())
    assert out["diverged"].tolist() == [0.0, 0.0, 1.0]
    assert np.isnan(out["theta_err_peak"][2]) and out["controllable"].tolist() == [1, 1, 0]
    assert out["spectral_abscissa"][0] < 0 and out["torque_peak"][0] > 0
    d = pb.lqr(*pb.PAPER_WEIGHTS[1])
    assert out["fastest_pole"][0] == pytest.approx(np.abs(d.eigenvalues).max())
    again = pb_kind.evaluate_sweep(P, {**opts, "batch_size": 1})
    for k in out:
        np.testing.assert_array_equal(out[k], again[k])
    with pytest.raises(InputError):
        pb_kind.evaluate_sweep(P, {"plant": "quantum"})
