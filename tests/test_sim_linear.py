"""The n-state linear simulator against scipy's solve_ivp and the closed form."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from hrcmap.sim._linear import simulate_linear


def _random_stable(rng, n):
    M = rng.normal(size=(n, n))
    return M - (np.abs(np.linalg.eigvals(M)).max() + 0.5) * np.eye(n)


@pytest.mark.parametrize("integrator", ["exact", "rk4"])
def test_matches_solve_ivp(integrator):
    rng = np.random.default_rng(3)
    N, n = 6, 5
    A = np.stack([_random_stable(rng, n) for _ in range(N)])
    b = rng.normal(size=(N, n))
    x0 = rng.normal(size=(N, n))
    out = simulate_linear(A, b, x0, duration=2.0, dt=1e-3, integrator=integrator)
    for i in range(N):
        ref = solve_ivp(lambda t, x, i=i: A[i] @ x + b[i], (0, 2.0), x0[i], method="DOP853",
                        rtol=1e-12, atol=1e-13, dense_output=True)
        np.testing.assert_allclose(out["final"][i], ref.y[:, -1], rtol=1e-9, atol=1e-10)
        ts = np.linspace(0, 2.0, 2001)
        peak = np.abs(ref.sol(ts)).max(axis=1)
        np.testing.assert_allclose(out["peak"][i], peak, rtol=1e-7, atol=1e-9)
    assert not out["diverged"].any() and np.isnan(out["t_diverged"]).all()


def test_exact_step_is_the_matrix_exponential_even_for_singular_A():
    A = np.array([[[0.0, 1.0], [0.0, 0.0]]])  # double integrator: singular
    b = np.array([[0.0, 1.0]])
    out = simulate_linear(A, b, np.zeros(2), duration=1.0, dt=0.1, integrator="exact")
    np.testing.assert_allclose(out["final"][0], [0.5, 1.0], rtol=1e-12)
    M = np.zeros((3, 3))
    M[:2, :2], M[:2, 2] = A[0] * 0.1, b[0] * 0.1
    np.testing.assert_allclose(expm(M)[:2, 2], [0.005, 0.1], rtol=1e-12)


def test_divergence_is_flagged_and_frozen():
    A = np.array([[[2.0, 0.0], [0.0, -1.0]], [[-1.0, 0.0], [0.0, -1.0]]])
    out = simulate_linear(A, np.zeros((2, 2)), np.ones(2), duration=20.0, dt=0.01)
    assert out["diverged"].tolist() == [True, False]
    assert np.isnan(out["final"][0]).all() and np.isfinite(out["peak"][0]).all()
    t = out["t_diverged"][0]
    assert abs(t - np.log(1e9) / 2.0) < 0.02  # e^{2t} reaches the bound
