"""The coupled robot-human-environment model of one axis (model.md §1).

The sign convention lives here and nowhere else: the coupling force on the robot is

    F = -K_HR (x_R + x_H)                                   (model.md §1, Z23 eq. 4 read
                                                              with K_HR -> -K_HR)

so that drag-and-drop (Mode II) moves along the applied force. Every other module calls
:func:`coupling_force` or :func:`system_matrices`.

State X = [x_R, x_H, v_R, v_H] (v = time derivative), reference X_r = [x_Rr, x_Hr].
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from .._x64 import float64
from ._params import ENVIRONMENTS, CoupledParams

__all__ = [
    "coupling_force",
    "environment_force",
    "accelerations",
    "system_matrices",
    "system_matrices_axes",
    "mode_of",
    "theta_of",
    "MODE_NAMES",
    "check_environment",
    "stiffness_damping",
    "collected_accelerations",
]

MODE_NAMES = {0: "undefined", 1: "I position", 2: "II drag-and-drop",
              3: "III positive impedance", 4: "IV negative impedance"}


def check_environment(environment: str) -> str:
    if environment not in ENVIRONMENTS:
        raise InputError("model.environment", f"unknown environment '{environment}'; "
                                              f"choose one of {', '.join(ENVIRONMENTS)}")
    return environment


def coupling_force(x_R, x_H, K_HR):
    """Force of the hand-robot coupling on the robot, F = -K_HR (x_R + x_H) (model.md §1).

    x_H is measured opposite to x_R, so x_R + x_H is the coupling's stretch. The same F
    acts on the hand in the hand's own coordinate.

    **Arguments:**

    - `x_R`: robot position in m (scalar or array; broadcast with the others).
    - `x_H`: hand position in m, measured in the opposite direction to `x_R`.
    - `K_HR`: hand-robot coupling stiffness in N/m.

    **Returns:** the force F in N, with the broadcast shape of the arguments.
    """
    return -K_HR * (x_R + x_H)


def environment_force(x_R, v_R, p: CoupledParams, environment: str):
    """Force of the environment on the robot (Z23 eqs. 15-16).

    ``"none"``: 0. ``"spring"``: bilateral, -K_RE (x_R - x_Er) - D_RE v_R. ``"wall"``: a
    unilateral surface at x_Er on the positive side: it pushes back while penetrated and
    never pulls (the damper acts only in contact, and the total never pulls).

    **Arguments:**

    - `x_R`: robot position in m (scalar or jax array).
    - `v_R`: robot velocity in m/s, same shape as `x_R`.
    - `p`: :class:`CoupledParams`; only its environment fields are used: stiffness
      ``K_RE`` (N/m), damping ``D_RE`` (N s/m) and constraint position ``x_Er`` (m).
    - `environment`: ``"none"``, ``"spring"`` or ``"wall"`` (see above).

    **Returns:** the environment force F_E in N, shape of `x_R` (zeros for ``"none"``).
    """
    if environment == "none":
        return jnp.zeros_like(x_R)
    spring = -p.K_RE * (x_R - p.x_Er) - p.D_RE * v_R
    if environment == "spring":
        return spring
    contact = x_R > p.x_Er
    return jnp.where(contact, jnp.minimum(spring, 0.0), 0.0)


def accelerations(x_R, x_H, v_R, v_H, x_Rr, x_Hr, K_Rp, K_Rf, p: CoupledParams,
                  environment: str):
    """Right-hand side of Z23 eqs. 2-3 with the sign convention above.

    ``K_Rp, K_Rf`` are passed explicitly because a switched controller varies them in
    time (K_Rp = K_nor sin theta, K_Rf = K_nor cos theta). The force sensor on the robot
    measures the sum of the hand's and the environment's forces (model.md §1.4); the hand
    feels only the coupling.

    **Arguments:**

    - `x_R`, `x_H`: robot and hand positions in m (`x_H` measured opposite to `x_R`).
    - `v_R`, `v_H`: robot and hand velocities in m/s.
    - `x_Rr`, `x_Hr`: robot reference position and human intended position in m, at the
      current time (a ramping reference is evaluated by the caller).
    - `K_Rp`: robot position stiffness (per unit mass) in 1/s^2, Z23 eq. 2.
    - `K_Rf`: robot force-feedback gain in m/(N s^2), Z23 eq. 2.
    - `p`: :class:`CoupledParams` supplying the remaining gains (``K_Rd``, ``K_Hp``,
      ``K_Hd``, ``K_Hf``, ``K_HR``) and the environment; its own ``K_Rp``, ``K_Rf``,
      ``x_Rr`` and ``x_Hr`` are ignored here.
    - `environment`: ``"none"``, ``"spring"`` or ``"wall"``, see :func:`environment_force`.

    All array arguments broadcast together (scalars or jax arrays).

    **Returns:** ``(a_R, a_H, F, F_E)``: the robot and hand accelerations in m/s^2, the
    coupling force F (:func:`coupling_force`) and the environment force F_E
    (:func:`environment_force`) in N.
    """
    F = coupling_force(x_R, x_H, p.K_HR)
    F_E = environment_force(x_R, v_R, p, environment)
    a_R = -K_Rp * (x_R - x_Rr) - p.K_Rd * v_R + K_Rf * (F + F_E)
    a_H = -p.K_Hp * (x_H - x_Hr) - p.K_Hd * v_H + p.K_Hf * F
    return a_R, a_H, F, F_E


def stiffness_damping(p: CoupledParams, environment: str = "none", K_Rp=None, K_Rf=None):
    """Entries of S and D (model.md §1), with a ``spring`` environment through the sensor.

    S = [[K_Rp + K_Rf (K_HR + K_RE), K_Rf K_HR], [K_Hf K_HR, K_Hp + K_Hf K_HR]] and
    D = diag(K_Rd + K_Rf D_RE, K_Hd), with K_RE = D_RE = 0 unless ``"spring"``.

    **Arguments:**

    - `p`: :class:`CoupledParams` with scalar or jax-array leaves (broadcast elementwise).
    - `environment`: ``"none"`` (default), ``"spring"`` (its K_RE and D_RE enter through the
      force sensor) or ``"wall"`` (analysed out of contact, like ``"none"``).
    - `K_Rp`, `K_Rf`: the robot's gains (Z23 eq. 2) where they are not `p`'s own (a switched
      controller varies them in time); None (default) takes ``p.K_Rp``, ``p.K_Rf``.

    **Returns:** ``(s11, s12, s21, s22, d1, d2)``: the entries of S in 1/s^2 and the
    diagonal of D in 1/s, each with the broadcast shape of `p`'s leaves.
    """
    K_Rp = p.K_Rp if K_Rp is None else K_Rp
    K_Rf = p.K_Rf if K_Rf is None else K_Rf
    k_env = p.K_RE if environment == "spring" else 0.0
    d_env = p.D_RE if environment == "spring" else 0.0
    s11 = K_Rp + K_Rf * (p.K_HR + k_env)
    s12 = K_Rf * p.K_HR
    s21 = p.K_Hf * p.K_HR
    s22 = p.K_Hp + p.K_Hf * p.K_HR
    return s11, s12, s21, s22, p.K_Rd + K_Rf * d_env, p.K_Hd


def collected_accelerations(x_R, x_H, v_R, v_H, u_R, u_H, SD, K_Rf, p: CoupledParams,
                            environment: str):
    """Z23 eqs. 2-3 as :func:`accelerations` computes them, collected by state component:
    the linear model's rows 3-4 of A X + E X_r + e (model.md §1),

        a_R = u_R - s11 x_R - s12 x_H - d1 v_R  (+ K_Rf F_E in contact with a ``"wall"``)
        a_H = u_H - s21 x_R - s22 x_H - d2 v_H,

    with u_R = K_Rp x_Rr + K_Rf K_RE x_Er (K_RE = 0 unless ``"spring"``) and
    u_H = K_Hp x_Hr. The same model, equal to rounding (about 1e-15 relative). RK4
    evaluates it four times a step; with S, D and the references' terms formed once (per
    run where the gains are constant, per step where a switched controller holds them),
    XLA's fused step has a tenth fewer arithmetic operations (224 instead of 252 for a
    K_Rp x K_Rf map) and ran 1.17-1.19e8 point-steps/s on one core where forming the forces
    at each evaluation ran 0.90-0.97e8 (``benchmarks/bench_core.py --only kernels``).

    **Arguments:**

    - `x_R`, `x_H`, `v_R`, `v_H`: the state (m, m/s; `x_H` measured opposite to `x_R`).
    - `u_R`, `u_H`: the references' terms above in m/s^2 (`x_Rr`, `x_Hr` at the current
      time; ``e`` for a ``"spring"``).
    - `SD`: ``(s11, s12, s21, s22, d1, d2)`` of :func:`stiffness_damping` for the same
      gains and environment.
    - `K_Rf`: the robot's force-feedback gain (only the ``"wall"`` term uses it).
    - `p`: :class:`CoupledParams`; only a ``"wall"``'s K_RE, D_RE and x_Er are read.
    - `environment`: ``"none"``, ``"spring"`` or ``"wall"``, see :func:`environment_force`.

    **Returns:** ``(a_R, a_H)`` in m/s^2, with the broadcast shape of the arguments.
    """
    s11, s12, s21, s22, d1, d2 = SD
    a_R = u_R - s11 * x_R - s12 * x_H - d1 * v_R
    if environment == "wall":  # the unilateral contact is not linear: formed as it is
        a_R = a_R + K_Rf * environment_force(x_R, v_R, p, environment)
    a_H = u_H - s21 * x_R - s22 * x_H - d2 * v_H
    return a_R, a_H


def system_matrices(p: CoupledParams, environment: str = "none"):
    """(A, E) of the linear model Xdot = A X + E X_r + e for one point (model.md §1).

    A = [[0, I], [-S, -D]] with S = [[K_Rp + K_Rf (K_HR + K_RE), K_Rf K_HR],
    [K_Hf K_HR, K_Hp + K_Hf K_HR]] and D = diag(K_Rd + K_Rf D_RE, K_Hd); the ``spring``
    environment adds its stiffness and damping through the force sensor. ``"wall"`` is
    analysed out of contact (it is not linear), like ``"none"``.

    **Arguments:**

    - `p`: :class:`CoupledParams` of one point (scalar leaves; each is converted with
      ``float``).
    - `environment`: ``"none"`` (default), ``"spring"`` or ``"wall"``; only ``"spring"``
      changes the matrices.

    **Returns:** ``(A, E, e)`` as float64 numpy arrays, shapes (4, 4), (4, 2), (4,);
    ``e`` is the constant input of the environment's rest position.
    """
    check_environment(environment)
    g = {k: float(np.asarray(v)) for k, v in p.as_dict().items()}
    k_env = g["K_RE"] if environment == "spring" else 0.0
    s11, s12, s21, s22, d1, d2 = stiffness_damping(CoupledParams(**g), environment)
    S = np.array([[s11, s12], [s21, s22]])
    D = np.diag([d1, d2])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-S, -D]])
    E = np.array([[0.0, 0.0], [0.0, 0.0], [g["K_Rp"], 0.0], [0.0, g["K_Hp"]]])
    e = np.array([0.0, 0.0, g["K_Rf"] * k_env * g["x_Er"], 0.0])
    return A, E, e


@float64
def system_matrices_axes(K_Rp, K_Rf, K_Rd, K_Hp, K_Hd, K_Hf, K_HR):
    """A and E for n coupled Cartesian axes (n = 1..6), state [x_R, x_H, v_R, v_H] (4n).

    Gains are per axis (diagonal, shape (n,) or scalars); the coupling stiffness K_HR may
    be a scalar, a vector (diagonal) or a full symmetric (n, n) matrix, so the axes couple
    through the hand only. The force on the robot is F = -K_HR (x_R + x_H).

    **Arguments:**

    - `K_Rp`: robot position stiffness per axis in 1/s^2 (Z23 eq. 2).
    - `K_Rf`: robot force-feedback gain per axis in m/(N s^2) (Z23 eq. 2).
    - `K_Rd`: robot damping per axis in 1/s.
    - `K_Hp`: human arm stiffness per axis in 1/s^2 (Z23 eq. 3).
    - `K_Hd`: human arm damping per axis in 1/s.
    - `K_Hf`: human reflex (force) gain per axis in m/(N s^2) (Z23 eq. 3).
    - `K_HR`: hand-robot coupling stiffness in N/m: scalar, shape (n,) (diagonal) or a full
      (n, n) matrix.

    Each gain is a scalar or shape (n,); scalars are broadcast to all n axes, and n is the
    longest length given.

    **Returns:** ``(A, E)`` as jax arrays, shapes (4n, 4n), (4n, 2n).
    """
    K_HR = jnp.asarray(K_HR, dtype=float)
    gains = [jnp.atleast_1d(jnp.asarray(g, dtype=float)) for g in
             (K_Rp, K_Rf, K_Rd, K_Hp, K_Hd, K_Hf)]
    n = max([g.shape[0] for g in gains] + [K_HR.shape[0] if K_HR.ndim else 1])
    if not 1 <= n <= 6:
        raise InputError("axes", f"between 1 and 6 axes are supported, got {n}")
    K_Rp, K_Rf, K_Rd, K_Hp, K_Hd, K_Hf = (jnp.broadcast_to(g, (n,)) for g in gains)
    KHR = jnp.diag(jnp.broadcast_to(K_HR, (n,))) if K_HR.ndim < 2 else K_HR
    Z = jnp.zeros((n, n))
    S = jnp.block([[jnp.diag(K_Rp) + jnp.diag(K_Rf) @ KHR, jnp.diag(K_Rf) @ KHR],
                   [jnp.diag(K_Hf) @ KHR, jnp.diag(K_Hp) + jnp.diag(K_Hf) @ KHR]])
    D = jnp.block([[jnp.diag(K_Rd), Z], [Z, jnp.diag(K_Hd)]])
    A = jnp.block([[jnp.zeros((2 * n, 2 * n)), jnp.eye(2 * n)], [-S, -D]])
    E = jnp.block([[Z, Z], [Z, Z], [jnp.diag(K_Rp), Z], [Z, jnp.diag(K_Hp)]])
    return A, E


def theta_of(K_Rp, K_Rf):
    """The switch angle of a gain pair, theta = atan2(K_Rp, K_Rf) in [0, pi] (Z23 eq. 6).

    **Arguments:**

    - `K_Rp`: robot position stiffness in 1/s^2 (its sign is ignored; a signed zero counts
      as +0).
    - `K_Rf`: robot force-feedback gain in m/(N s^2).

    Both are scalars or jax arrays that broadcast together.

    **Returns:** theta_mod in rad, in [0, pi], with the broadcast shape.
    """
    # abs() maps a signed zero K_Rp = -0.0 onto +0.0 so that theta stays in [0, pi].
    return jnp.arctan2(jnp.abs(K_Rp), K_Rf)


def mode_of(K_Rp, K_Rf, eps):
    """Mode label 1-4 of a gain pair by its switch angle (model.md §1.1); 0 if undefined.

    Bands of theta = atan2(K_Rp, K_Rf): II [0, eps), III [eps, pi/2 - eps),
    I [pi/2 - eps, pi/2), IV [pi/2, pi). The I/IV seam theta = pi/2 (K_Rf = 0 exactly) is
    Mode IV's closed lower end, as the paper's table lists it. K_Rp = K_Rf = 0 and
    theta = pi (K_Rp = 0, K_Rf < 0) are in no band: label 0.

    Evaluated without atan2 (it dominated the analysis' cost): for K_Rf > 0,
    theta < eps <=> K_Rp < tan(eps) K_Rf and theta < pi/2 - eps <=> K_Rp tan(eps) < K_Rf.

    **Arguments:**

    - `K_Rp`: robot position stiffness in 1/s^2 (its sign is ignored).
    - `K_Rf`: robot force-feedback gain in m/(N s^2).
    - `eps`: mode band half-width epsilon in rad, in (0, pi/4] (parameter ``eps``, hrcmap
      default 0.1).

    All three are scalars or jax arrays that broadcast together.

    **Returns:** int8 array of mode labels (0-4, see :data:`MODE_NAMES`), broadcast shape.
    """
    K_Rp = jnp.abs(K_Rp)  # a signed zero K_Rp = -0.0 is +0.0
    t = jnp.tan(eps)
    pos = jnp.where(K_Rp < t * K_Rf, 2, jnp.where(K_Rp * t < K_Rf, 3, 1))
    mode = jnp.where(K_Rf > 0, pos, jnp.where(K_Rp > 0, 4, 0))
    return mode.astype(jnp.int8)
