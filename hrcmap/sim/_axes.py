"""Several Cartesian axes at once (1-6), coupled through a full hand stiffness matrix.

With diagonal gains the axes of Z23 decouple, and the sweep machinery treats one axis.
A real hand couples them: K_HR may be a full symmetric matrix, so the force on the robot
is F = -K_HR (x_R + x_H) (vectors of n axes). This module simulates one such point with
dense matrices; ``jax.vmap`` over :func:`axes_trajectory` batches it.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from .._x64 import float64
from ._coupled import system_matrices_axes
from ._simulate import _default_decimate, step_count

__all__ = ["simulate_axes", "axes_trajectory"]


def axes_trajectory(A, E, xr, K_Rf, K_RE, D_RE, x_Er, X0, *, dt, n_steps, decimate, wall,
                    integrator):
    """Pure n-axis trajectory: returns states at the stored samples, shape (samples, 4n)."""
    n = xr.shape[0] // 2

    def f(X):
        dX = A @ X + E @ xr
        if wall:
            x_R, v_R = X[:n], X[2 * n:3 * n]
            spring = -K_RE * (x_R - x_Er) - D_RE * v_R
            F_E = jnp.where(x_R > x_Er, jnp.minimum(spring, 0.0), 0.0)
            dX = dX.at[2 * n:3 * n].add(K_Rf * F_E)
        return dX

    if integrator == "exact":
        M = jnp.zeros((6 * n, 6 * n)).at[:4 * n, :4 * n].set(A).at[:4 * n, 4 * n:].set(E)
        Phi = jax.scipy.linalg.expm(M * dt)
        Ad, Bd = Phi[:4 * n, :4 * n], Phi[:4 * n, 4 * n:]

        def step(X):
            return Ad @ X + Bd @ xr
    else:
        def step(X):
            k1 = f(X)
            k2 = f(X + dt / 2 * k1)
            k3 = f(X + dt / 2 * k2)
            k4 = f(X + dt * k3)
            return X + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def outer(X, _):
        X = jax.lax.fori_loop(0, decimate, lambda i, x: step(x), X)
        return X, X

    _, rec = jax.lax.scan(outer, X0, None, length=n_steps // decimate)
    return rec


@float64
def simulate_axes(K_Rp, K_Rf, K_Rd, K_Hp, K_Hd, K_Hf, K_HR, x_Rr, x_Hr, *, duration: float,
                  dt: float, environment: str = "none", K_RE=0.0, D_RE=0.0, x_Er=0.0,
                  integrator: str = "auto", X0=None, decimate: int | None = None) -> dict:
    """Simulate n coupled axes from rest (or `X0`) with constant references.

    **Arguments:**

    - `K_Rp` ... `K_Hf`: per-axis gains (scalars or length-n arrays), Z23 eqs. 2-3:
      `K_Rp` robot position stiffness (1/s^2), `K_Rf` robot force-feedback gain
      (m/(N s^2)), `K_Rd` robot damping (1/s), `K_Hp` human arm stiffness (1/s^2),
      `K_Hd` human arm damping (1/s), `K_Hf` human reflex gain (m/(N s^2)).
    - `K_HR`: coupling stiffness, scalar, length-n diagonal or full (n, n) symmetric matrix.
    - `x_Rr`, `x_Hr`: robot reference and human intended position per axis in m (scalars or
      shape (n,)), constant in time.
    - `duration`: simulated span in s; must be a whole number of steps `dt`.
    - `dt`: fixed integration step in s.
    - `environment`: ``"none"`` or ``"wall"`` (per-axis surfaces at `x_Er`, pushing only).
    - `K_RE`: wall stiffness in N/m, scalar or shape (n,) (default 0; used only with
      ``"wall"``).
    - `D_RE`: wall damping in N s/m, scalar or shape (n,) (default 0; acts only in
      contact).
    - `x_Er`: wall surface position in m, scalar or shape (n,) (default 0).
    - `integrator`: ``"auto"``, ``"exact"`` (no wall) or ``"rk4"``.
    - `X0`: initial state, shape (4n,): the n-blocks [x_R, x_H, v_R, v_H] stacked (default
      None: rest at 0).
    - `decimate`: integration steps between stored samples; must divide the step count.
      Default None keeps at least 500 samples (every step for short runs).

    **Returns:** dict with ``t`` (samples,), ``x_R``, ``x_H``, ``F`` (samples, n), where
    ``F = -K_HR (x_R + x_H)`` is the coupling force on the robot.
    """
    if environment not in ("none", "wall"):
        raise InputError("environment", "simulate_axes supports 'none' and 'wall'")
    K = np.asarray(K_HR, dtype=float)
    if K.ndim == 2 and (K.shape[0] != K.shape[1] or not np.allclose(K, K.T)):
        raise InputError("K_HR", "a full coupling matrix must be square and symmetric")
    A, E = system_matrices_axes(K_Rp, K_Rf, K_Rd, K_Hp, K_Hd, K_Hf, K_HR)
    n = A.shape[0] // 4
    if integrator == "auto":
        integrator = "rk4" if environment == "wall" else "exact"
    if integrator == "exact" and environment == "wall":
        raise InputError("integrator", "'exact' needs a linear model; use 'rk4' with a wall")
    if integrator not in ("exact", "rk4"):
        raise InputError("integrator", f"unknown integrator '{integrator}'")
    n_steps = step_count(float(duration), float(dt))
    decimate = _default_decimate(n_steps) if decimate is None else int(decimate)
    if decimate < 1 or n_steps % decimate:
        raise InputError("decimate", f"must be a positive divisor of the step count {n_steps}")

    def vec(v):
        return jnp.broadcast_to(jnp.asarray(v, dtype=float), (n,))

    xr = jnp.concatenate([vec(x_Rr), vec(x_Hr)])
    X0 = jnp.zeros(4 * n) if X0 is None else jnp.asarray(X0, dtype=float)
    fn = jax.jit(functools.partial(axes_trajectory, dt=float(dt), n_steps=n_steps,
                                   decimate=decimate, wall=environment == "wall",
                                   integrator=integrator))
    rec = np.asarray(fn(A, E, xr, vec(K_Rf), vec(K_RE), vec(D_RE), vec(x_Er), X0))
    x_R, x_H = rec[:, :n], rec[:, n:2 * n]
    Kfull = np.diag(np.broadcast_to(K, (n,))) if K.ndim < 2 else K
    return {"t": np.arange(1, n_steps // decimate + 1) * decimate * float(dt), "x_R": x_R,
            "x_H": x_H, "F": -(x_R + x_H) @ Kfull.T}
