"""LMI certificates (model.md §3; issue 3): solvers against scipy, verification, families."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla
from helpers import PAPER, random_points
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from hrcmap._errors import InputError
from hrcmap.analysis._lmi import (
    achieved_decay,
    arc_cover,
    certify_matrices,
    certify_point,
    certify_points,
    certify_region,
    certify_robust,
    common_lyapunov,
    coupled_matrices,
    discrete_lyapunov_batch,
    family_vertices,
    largest_certified_interval,
    lyapunov_batch,
    verify_continuous,
)
from hrcmap.analysis._lmi_sampled import (
    certify_periods,
    certify_sampled,
    max_stable_period,
    sampled_matrices,
    velocity_law_continuous,
)
from hrcmap.analysis._lmi_switch import certify_dwell, certify_switching, verify_dwell
from hrcmap.analysis._stability import analyze
from hrcmap.sim._coupled import system_matrices
from hrcmap.sim._params import CoupledParams

# A classic pair: both Hurwitz (eigenvalues -0.1 +- i sqrt 2), no common quadratic
# Lyapunov function, and switching between them can destabilise (Liberzon 2003, 1.1).
LIB1 = np.array([[-0.1, -1.0], [2.0, -0.1]])
LIB2 = np.array([[-0.1, -2.0], [1.0, -0.1]])


def _hurwitz(rng, n=4, N=20):
    M = rng.normal(size=(N, n, n))
    sa = np.linalg.eigvals(M).real.max(axis=1)
    return M - (sa + rng.uniform(0.05, 2.0, N))[:, None, None] * np.eye(n)


def _independent_check(P, As, alpha=0.0):
    """Plain numpy: P > 0 and A^T P + P A + 2 alpha P < 0 for every A."""
    P = np.asarray(P)
    assert np.allclose(P, P.T)
    assert np.linalg.eigvalsh(P)[0] > 0
    for A in As:
        L = A.T @ P + P @ A + 2 * alpha * P
        assert np.linalg.eigvalsh(0.5 * (L + L.T))[-1] < 0


# ------------------------------------------------------------------------ closed forms


def test_lyapunov_batch_matches_scipy():
    rng = np.random.default_rng(1)
    A = _hurwitz(rng)
    P = lyapunov_batch(A)
    for k in range(len(A)):
        ref = sla.solve_continuous_lyapunov(A[k].T, -np.eye(4))
        np.testing.assert_allclose(P[k], ref, rtol=1e-8, atol=1e-10)


def test_discrete_lyapunov_batch_matches_scipy():
    rng = np.random.default_rng(2)
    M = rng.normal(size=(20, 4, 4))
    Ad = M / (np.abs(np.linalg.eigvals(M)).max(axis=1) / rng.uniform(0.1, 0.95, 20)
              )[:, None, None]
    P = discrete_lyapunov_batch(Ad)
    for k in range(len(Ad)):
        ref = sla.solve_discrete_lyapunov(Ad[k].T, np.eye(4))
        np.testing.assert_allclose(P[k], ref, rtol=1e-8, atol=1e-10)


def test_certify_matrices_decay_and_independent_verification():
    rng = np.random.default_rng(3)
    A = _hurwitz(rng)
    r = certify_matrices(A, backoff=1e-3)
    assert r["certified"].all()
    bound = -np.linalg.eigvals(A).real.max(axis=1)
    assert np.all(r["decay_rate"] < bound)
    # decay within the backoff of the supremum for most points (others fall back to /2)
    assert np.mean(r["decay_rate"] >= bound * (1 - 1e-3) - 1e-12) > 0.8
    for k in range(len(A)):
        _independent_check(r["P"][k], [A[k]], r["decay_rate"][k])


def test_certify_matrices_unstable_and_nonfinite():
    A = np.stack([np.diag([-1.0, -2.0, 0.5, -1.0]), np.full((4, 4), np.nan), -np.eye(4)])
    r = certify_matrices(A)
    assert r["certified"].tolist() == [False, False, True]
    assert r["status"].tolist() == [1, 2, 0]
    assert np.isnan(r["decay_rate"][0])


def test_sdp_point_agrees_with_closed_form():
    A = coupled_matrices({"K_Rp": 3.0, "K_Rf": 2.0})[0]
    a = certify_point(A)
    b = certify_point(A, method="sdp")
    assert a.certified and b.certified
    assert b.decay_rate == pytest.approx(a.decay_rate, rel=2e-3)
    _independent_check(b.P, [A], b.decay_rate)
    assert achieved_decay(b.P, [A]) >= b.decay_rate


def test_coupled_matrices_match_system_matrices():
    pts = random_points(30, seed=4)
    A = coupled_matrices(pts)
    for i in range(30):
        p = CoupledParams.create(**{k: float(v[i]) for k, v in pts.items()})
        np.testing.assert_array_equal(A[i], system_matrices(p)[0])
    Asp = coupled_matrices({**{k: v[:5] for k, v in pts.items()}, "K_RE": 50.0, "D_RE": 2.0},
                           "spring")
    p = CoupledParams.create(**{k: float(v[0]) for k, v in pts.items()}, K_RE=50.0, D_RE=2.0)
    np.testing.assert_array_equal(Asp[0], system_matrices(p, "spring")[0])


def test_certify_points_certified_implies_stable():
    pts = random_points(2000, seed=5)
    r = certify_points(pts)
    ex = analyze(CoupledParams(**{k: pts.get(k, v) for k, v in
                                  CoupledParams.create().as_dict().items()}))
    stable = ex["stable"]
    assert not np.any(r["certified"] & ~stable)
    # everything stable with a margin is certified
    assert np.all(r["certified"][ex["spectral_abscissa"] < -1e-6])
    assert np.all(r["decay_rate"][r["certified"]] > 0)


# ------------------------------------------------------------------------ vertices, arcs


def test_arc_cover_contains_arc():
    V = arc_cover(10.0, math.pi / 2, 1.9, max_overshoot=5e-3)
    hull = ConvexHull(V)
    t = np.linspace(math.pi / 2, 1.9, 500)
    pts = np.c_[10 * np.sin(t), 10 * np.cos(t)]
    assert np.all(hull.equations[:, :2] @ pts.T + hull.equations[:, 2:] <= 1e-9)
    assert np.hypot(V[:, 0], V[:, 1]).max() <= 10 * (1 + 5e-3) + 1e-12


def test_family_vertices_bad_input():
    with pytest.raises(InputError, match="lo > hi"):
        family_vertices({"K_Rp": [5.0, 1.0]})
    with pytest.raises(InputError, match="did you mean 'K_Hp'"):
        family_vertices({"K_Hpp": [1.0, 2.0]})
    with pytest.raises(InputError, match="does not enter A"):
        family_vertices({"x_Hr": [0.0, 1.0]})
    with pytest.raises(InputError, match="not both"):
        family_vertices({"K_Rp": [1.0, 2.0]}, theta_mod=[0.1, 0.2])
    assert len(family_vertices({"K_Rp": [1.0, 2.0], "K_Hf": [5, 15], "K_HR": [15, 45]})) == 8


# ------------------------------------------------------------------------------ families


@pytest.fixture(scope="module")
def robust_cert():
    box = {"K_Rp": [1.0, 10.0], "K_Rf": [0.5, 10.0], "K_Hf": [9.0, 11.0], "K_HR": [27.0, 33.0]}
    return box, certify_region(box)


def test_region_certificate_verifies_at_every_vertex(robust_cert):
    box, c = robust_cert
    assert c.certified and len(c.vertices) == 16
    assert c.margins["P_min_eig"] > 0 and c.margins["lyapunov_max_eig"] < 0
    As = [system_matrices(CoupledParams.create(**v))[0] for v in c.vertices]
    _independent_check(c.P, As, c.decay_rate)
    assert verify_continuous(c.P, As, c.decay_rate).ok


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4))
def test_certified_implies_checks_inside_box(robust_cert, u):
    """Property: inside the box (bilinear K_Hf K_HR, K_Rf K_HR included) P still works."""
    box, c = robust_cert
    vals = {k: lo + s * (hi - lo) for (k, (lo, hi)), s in zip(box.items(), u, strict=True)}
    A = system_matrices(CoupledParams.create(**vals))[0]
    assert np.linalg.eigvals(A).real.max() < 0
    _independent_check(c.P, [A], c.decay_rate)


def test_theta_interval_property_inside_arc():
    c = certify_region(theta_mod=[0.1, math.pi / 2 - 0.1], K_nor=10.0)
    assert c.certified
    for t in np.linspace(0.1, math.pi / 2 - 0.1, 50):
        A = system_matrices(CoupledParams.create(K_nor=10.0, theta_mod=float(t)))[0]
        _independent_check(c.P, [A], c.decay_rate)


def test_known_unstable_vertex_is_not_certified():
    # Mode IV at theta = 2.0 is past the flutter boundary (model.md §1.3)
    c = certify_region(theta_mod=[1.75, 2.0], K_nor=10.0)
    assert c.status == "not_certified" and c.P is None
    assert c.solver_status.startswith("not_attempted")
    c2 = certify_robust({"K_Rp": [1.0, 10.0], "K_Rf": [-5.0, 10.0]})
    assert c2.status == "not_certified"


def test_robust_box_shrinks_certificate():
    human = {k: [0.5 * v, 1.5 * v] for k, v in PAPER.items()}
    c = certify_robust(None, human, theta_mod=math.pi / 4, K_nor=10.0, maximize_decay=False)
    assert c.status == "not_certified" and c.solver_status == "infeasible"
    small = {k: [0.9 * v, 1.1 * v] for k, v in PAPER.items()}
    c = certify_robust(None, small, theta_mod=math.pi / 4, K_nor=10.0, maximize_decay=False)
    assert c.certified and len(c.vertices) == 16


def test_largest_mode_iv_interval_below_exact_and_paper():
    c = largest_certified_interval(K_nor=10.0, tol=1e-3)
    d = c.details
    assert c.certified
    assert math.pi / 2 < d["theta_certified"] <= d["theta_exact"] <= d["theta_c"]
    assert d["theta_exact"] - d["theta_certified"] < 0.02
    A = system_matrices(CoupledParams.create(K_nor=10.0, theta_mod=d["theta_exact"] + 1e-3))[0]
    assert np.linalg.eigvals(A).real.max() > 0


# ----------------------------------------------------------------------------- switching


def test_no_common_quadratic_lyapunov_function_is_reported():
    c = certify_switching([[LIB1], [LIB2]])
    assert c.status == "not_certified" and c.solver_status == "infeasible"
    assert common_lyapunov([LIB1]).certified and common_lyapunov([LIB2]).certified


def test_dwell_time_and_destabilising_signal():
    c = certify_dwell([LIB1, LIB2])
    assert c.certified and 0 < c.dwell_time < 20
    assert len(c.P) == 2
    assert verify_dwell(c.P, [LIB1, LIB2], c.dwell_time, [(0, 1), (1, 0)]).ok
    for P, A in zip(c.P, [LIB1, LIB2], strict=True):  # independent check
        _independent_check(P, [A])
    for i, j in [(0, 1), (1, 0)]:
        Phi = sla.expm([LIB1, LIB2][i] * c.dwell_time)
        G = Phi.T @ c.P[j] @ Phi - c.P[i]
        assert np.linalg.eigvalsh(0.5 * (G + G.T))[-1] < 0
    sig = c.details["destabilizing_signal"]
    assert sig is not None and sig["growth"] > 1 and sig["spectral_radius"] > 1
    assert sig["min_duration"] < c.dwell_time
    ti, tj = sig["durations"]
    M = sla.expm(LIB2 * tj) @ sla.expm(LIB1 * ti)
    assert np.abs(np.linalg.eigvals(M)).max() > 1


def test_zhao_modes_switching():
    c = certify_switching(modes=[1, 2, 3])
    assert c.certified and len(c.vertices) == 3
    bad = certify_switching(modes=[1, 4], thetas={"theta_IV": 2.0})
    assert bad.status == "not_certified"
    with pytest.raises(InputError):
        certify_switching(modes=[])
    with pytest.raises(InputError):
        certify_switching(modes=[7])


# ------------------------------------------------------------------------------ sampled


def test_zoh_tends_to_continuous():
    p = {"K_Rp": 5.0, "K_Rf": 3.0}
    A = coupled_matrices(p)[0]
    for h in (1e-3, 1e-4):
        err = np.abs(sampled_matrices(p, h)[0] - sla.expm(A * h)).max()
        assert err < 50 * h * h * np.abs(A).max() ** 2


def test_sampled_certificates_and_velocity_chatter():
    p = {"K_nor": 10.0, "theta_mod": math.pi / 4}
    c = certify_sampled(p, 1 / 125)
    assert c.certified and c.period == pytest.approx(0.008)
    Ad = sampled_matrices({"K_Rp": c.vertices[0]["K_Rp"], "K_Rf": c.vertices[0]["K_Rf"]},
                          1 / 125)[0]
    P = c.P
    L = Ad.T @ P @ Ad - P
    assert np.linalg.eigvalsh(P)[0] > 0 and np.linalg.eigvalsh(0.5 * (L + L.T))[-1] < 0
    # velocity interface: continuous model stable, sampled loop loses stability at hbar
    v = certify_sampled(p, 1 / 500, law="velocity")
    hbar = v.details["max_stable_period"]
    assert v.certified and 1 / 500 < hbar < 0.05
    assert v.details["continuous_spectral_abscissa"] < 0
    assert not certify_sampled(p, 1.05 * hbar, law="velocity").certified
    pts = {"K_Rp": c.vertices[0]["K_Rp"], "K_Rf": c.vertices[0]["K_Rf"]}
    assert np.linalg.eigvals(velocity_law_continuous(pts)[0]).real.max() < 0


def test_certify_periods_grid_semantics():
    th = np.linspace(0.2, 1.4, 6)
    pts = {"K_Rp": 10 * np.sin(th), "K_Rf": 10 * np.cos(th)}
    periods = np.geomspace(1e-3, 0.05, 12)
    r = certify_periods(pts, periods, law="velocity")
    hbar = max_stable_period(pts, law="velocity")
    assert r["period_certified"].shape == (6, 12)
    assert np.all(r["max_stable_period"] <= hbar + 1e-12)
    full = certify_points(pts, periods=periods, law="velocity")
    np.testing.assert_array_equal(full["max_stable_period"], r["max_stable_period"])
    with pytest.raises(InputError):
        certify_periods(pts, [0.01, 0.001])
