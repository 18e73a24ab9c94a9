"""Batched fixed-step simulation of n-state linear models x' = A x + b (docs/model.md §7.5).

The model kinds that declare a linear model (``admittance``, ``linear``) are simulated
here: the exact integrator holds b over a step and uses the matrix exponential of the
augmented matrix [[A, b], [0, 0]] (so a singular A needs no special case); RK4 is the
classical fourth-order step. A point whose state leaves ``bound`` or becomes non-finite is
flagged ``diverged`` and frozen at its last finite state, never raised.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel_call
from .._x64 import float64

__all__ = ["simulate_linear", "LINEAR_INTEGRATORS", "DIVERGE_BOUND"]

LINEAR_INTEGRATORS = ("auto", "exact", "rk4")
#: A state component beyond this magnitude counts as diverged.
DIVERGE_BOUND = 1e9


def _step_matrices(A, b, dt, integrator):
    """(Phi, gamma) of one step x+ = Phi x + gamma, batched over the leading axis."""
    n = A.shape[-1]
    if integrator == "exact":
        M = jnp.zeros(A.shape[:-2] + (n + 1, n + 1), A.dtype)
        M = M.at[..., :n, :n].set(A * dt).at[..., :n, n].set(b * dt)
        E = jax.vmap(jax.scipy.linalg.expm)(M.reshape((-1, n + 1, n + 1)))
        E = E.reshape(M.shape)
        return E[..., :n, :n], E[..., :n, n]
    # RK4 of a linear system is itself linear: Phi = sum_k (A dt)^k / k!, k <= 4.
    eye = jnp.broadcast_to(jnp.eye(n, dtype=A.dtype), A.shape)
    Ah = A * dt
    A2 = Ah @ Ah
    A3 = A2 @ Ah
    phi = eye + Ah + A2 / 2 + A3 / 6 + A3 @ Ah / 24
    psi = eye + Ah / 2 + A2 / 6 + A3 / 24  # (Phi - I) (A dt)^-1, as a polynomial
    return phi, jnp.einsum("...ij,...j->...i", psi, b * dt)


@functools.partial(jax.jit, static_argnames=("steps", "integrator"))
def _run(A, b, x0, dt, steps, integrator):
    phi, gamma = _step_matrices(A, b, dt, integrator)

    def step(carry, k):
        x, peak, div, t_div = carry
        xn = jnp.einsum("...ij,...j->...i", phi, x) + gamma
        bad = ~jnp.all(jnp.isfinite(xn) & (jnp.abs(xn) <= DIVERGE_BOUND), axis=-1) & ~div
        t_div = jnp.where(bad, (k + 1) * dt, t_div)
        div = div | bad
        x = jnp.where(div[..., None], x, xn)
        peak = jnp.maximum(peak, jnp.abs(x))
        return (x, peak, div, t_div), None

    batch = x0.shape[:-1]
    init = (x0, jnp.abs(x0), jnp.zeros(batch, bool), jnp.full(batch, jnp.nan, x0.dtype))
    (x, peak, div, t_div), _ = jax.lax.scan(step, init, jnp.arange(steps))
    return x, peak, div, t_div


@float64
def simulate_linear(A, b, x0, *, duration: float, dt: float, integrator: str = "auto"):
    """Simulate x' = A x + b from x0 at fixed step `dt`, every point at once.

    **Arguments:**

    - `A`: (N, n, n) state matrices; `b`: (N, n) constant inputs; `x0`: (N, n) or (n,)
      initial states.
    - `duration`, `dt`: the run's length and step (s); ``duration / dt`` steps.
    - `integrator`: ``"exact"`` (zero-order hold of b, exact for this model), ``"rk4"``
      or ``"auto"`` (exact).

    **Returns:** dict of numpy arrays: ``final`` (N, n) state at t = duration (NaN rows
    where diverged), ``peak`` (N, n) largest |x_i| up to divergence, ``diverged`` (N,)
    bool, ``t_diverged`` (N,) time divergence was detected (NaN if never).
    """
    if integrator not in LINEAR_INTEGRATORS:
        raise ValueError(f"integrator must be one of {LINEAR_INTEGRATORS}")
    integrator = "exact" if integrator == "auto" else integrator
    A = jnp.asarray(A, jnp.float64)
    b = jnp.asarray(b, jnp.float64)
    x0 = jnp.broadcast_to(jnp.asarray(x0, jnp.float64), b.shape)
    steps = int(round(duration / dt))
    x, peak, div, t_div = kernel_call(lambda: _run, "linear-simulate", A, b, x0, float(dt),
                                      steps=steps, integrator=integrator,
                                      trace_globals=(DIVERGE_BOUND,))
    x, div = np.asarray(x), np.asarray(div)
    return {"final": np.where(div[:, None], np.nan, x), "peak": np.asarray(peak),
            "diverged": div, "t_diverged": np.asarray(t_div)}
