"""The UR5 speed-control law, defined once (model.md §1.6; Z23 eq. 33).

    u = -K_Rp (xi - xi_r) - d xi' + K_Rf f,      d >= 0

in hrcmap's sign convention (model.md §1: the position term restores, the force term
moves along the push, the velocity term damps). u is a Cartesian velocity command, K_Rp
in 1/s, K_Rf in m/(N s), d dimensionless. :func:`velocity_command` is the law itself;
the sampled-data certificates (:mod:`hrcmap.analysis._lmi_sampled`) take its
coefficients from it, the UR5 velocity controller
(:class:`hrcmap.validation.VelocityController`) evaluates it every tick, and
:func:`velocity_law_matrices` is its continuous-time closed loop with the hand, so that
certify and validate can never mean opposite laws by the same ``d``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["velocity_command", "velocity_law_coefficients", "velocity_law_matrices"]


def velocity_command(K_Rp, K_Rf, d, x, x_r, xdot, f):
    """The speed-control law u = -K_Rp (x - x_r) - d x' + K_Rf f (model.md §1.6, Z23 eq. 33).

    **Arguments:** (scalars or broadcastable arrays)

    - `K_Rp`: position gain (1/s), K_nor sin(theta_mod) (Z23 eq. 6).
    - `K_Rf`: force gain (m/(N s)), K_nor cos(theta_mod); negative in Mode IV.
    - `d`: dimensionless damping gain on the measured velocity, d >= 0 (0: none).
    - `x`, `x_r`: measured position and its reference (m).
    - `xdot`: measured velocity (m/s); for a UR5 in practice the previous command.
    - `f`: measured (tared) interaction force (N), sign of model.md §1.

    **Returns:** the velocity command u (m/s), of the broadcast shape.
    """
    return -K_Rp * (x - x_r) - d * xdot + K_Rf * f


def velocity_law_coefficients(K_Rp, K_Rf, d, K_HR, b_HR=0.0, K_RE=0.0, D_RE=0.0):
    """Coefficients of :func:`velocity_command` on [x_R, x_H, v_H, v_R] when the sensor
    reads f = -K_HR (x_R + x_H) - b_HR (v_R + v_H) - K_RE x_R - D_RE v_R (the hand's
    coupling with grip damping, model.md §1, plus a spring environment, Z23 eq. 15), at
    x_r = 0. Obtained by evaluating the law on unit states, so it is the law itself.

    **Arguments:** `K_Rp`, `K_Rf`, `d` as :func:`velocity_command`; `K_HR` coupling
    stiffness (N/m); `b_HR` grip damping (N s/m, default 0); `K_RE`, `D_RE` spring
    environment stiffness (N/m) and damping (N s/m), default 0 (none).

    **Returns:** a list of 4 arrays (broadcast shape), the coefficients of x_R, x_H, v_H
    and v_R.
    """
    def u(xR, xH, vH, vR):
        f = -K_HR * (xR + xH) - b_HR * (vR + vH) - K_RE * xR - D_RE * vR
        return velocity_command(K_Rp, K_Rf, d, xR, 0.0, vR, f)

    return [u(1.0, 0.0, 0.0, 0.0), u(0.0, 1.0, 0.0, 0.0), u(0.0, 0.0, 1.0, 0.0),
            u(0.0, 0.0, 0.0, 1.0)]


def velocity_law_matrices(K_Rp, K_Rf, K_Rd, K_Hp, K_Hd, K_Hf, K_HR, b_HR=0.0, K_RE=0.0,
                          D_RE=0.0):
    """Continuous model of the velocity law coupled to the hand, state [x_R, x_H, v_H].

    The robot is an ideal velocity servo, v_R = u with u of :func:`velocity_command`
    (an algebraic loop, solved exactly):
    v_R (1 + d + K_Rf (b + D_RE)) = -(K_Rp + K_Rf (K_HR + K_RE)) x_R - K_Rf K_HR x_H
    - K_Rf b v_H; the hand follows Z23 eq. 3, v_H' = -K_Hp x_H - K_Hd v_H + K_Hf F with
    F = -K_HR (x_R + x_H) - b (v_R + v_H) (model.md §1's sign convention); references
    omitted.

    **Arguments:** (scalars or broadcastable arrays)

    - `K_Rp`: the law's position gain (1/s).
    - `K_Rf`: the law's force gain (m/(N s)); negative in Mode IV.
    - `K_Rd`: the law's dimensionless damping gain d >= 0 on the measured velocity.
    - `K_Hp`, `K_Hd`, `K_Hf`: the hand's stiffness (1/s^2), damping (1/s) and force gain
      (1/kg) of Z23 eq. 3 (model.md §1).
    - `K_HR`: stiffness of the hand-robot coupling (N/m).
    - `b_HR`: damping of the hand's grip (N s/m); default 0, none in the loop.
    - `K_RE`, `D_RE`: a spring environment on the robot, seen by the force sensor (N/m,
      N s/m); default 0, none.

    **Returns:** A_v of shape (..., 3, 3) (3x3 for scalar arguments). Its eigenvalues
    decide the continuous verdict; the sampled law also needs its per-tick loop gain
    d + K_Rf (b + D_RE) below 1.
    """
    cx, ch, cv, cr = velocity_law_coefficients(K_Rp, K_Rf, K_Rd, K_HR, b_HR, K_RE, D_RE)
    cx, ch, cv, cr, K_Hp, K_Hd, K_Hf, K_HR, b = np.broadcast_arrays(
        *(np.asarray(v, dtype=np.float64) for v in (cx, ch, cv, cr, K_Hp, K_Hd, K_Hf,
                                                    K_HR, b_HR)))
    den = 1.0 - cr
    r = [cx / den, ch / den, cv / den]  # v_R as a row on [x_R, x_H, v_H]
    A = np.zeros(cx.shape + (3, 3))
    A[..., 0, 0], A[..., 0, 1], A[..., 0, 2] = r
    A[..., 1, 2] = 1.0
    # F = -K_HR (x_R + x_H) - b (v_R + v_H), v_R = r . state
    A[..., 2, 0] = K_Hf * (-K_HR - b * r[0])
    A[..., 2, 1] = -K_Hp + K_Hf * (-K_HR - b * r[1])
    A[..., 2, 2] = -K_Hd + K_Hf * (-b - b * r[2])
    return A
