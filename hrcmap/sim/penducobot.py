r"""The penducobot of [J14]: an actuated arm carrying a hanging pendulum (model.md §2).

**Geometry.** Joint O at the origin; the arm (uniform bar, mass m, length L) makes the
angle theta with the horizontal; joint A sits at distance l along the arm; the pendulum
is a massless bar with a point mass mu at distance h from A, at the absolute angle alpha
(alpha = 3 pi/2 hangs straight down). The passive angle of the paper is
phi = alpha - theta - 3 pi/2 (model.md §2.3: alpha = theta + phi + 3 pi/2), so the pendulum
hangs when phi = -theta. Generalised coordinates q = [theta, alpha].

**Lagrangian.** The mass point is at l (cos th, sin th) + h (cos al, sin al), its velocity
l th' (-sin th, cos th) + h al' (-sin al, cos al), so

    T = 1/2 (m L^2/3) th'^2 + 1/2 mu (l^2 th'^2 + h^2 al'^2 + 2 l h th' al' cos(th - al))
    V = g (m L/2 + mu l) sin th + g mu h sin al

(the bar's inertia about O is m L^2/3, its centre of mass at L/2). Hence, with
xi = cos(th - al), eta = sin(th - al):

- M(q) = d^2T/dq'^2 = [[J_th, J_ath xi], [J_ath xi, J_al]],
  J_th = m L^2/3 + mu l^2, J_ath = mu l h and **J_al = mu h^2** (the pendulum's point mass
  about A; the paper never defines J_al);
- g(q) = dV/dq = [gam_th g cos th, gam_al g cos al], gam_th = m L/2 + mu l, gam_al = mu h;
- C(q, q') q' = d/dt(dT/dq') - dT/dq - M q''. With d(xi)/dt = -eta (th' - al'):
  row theta: J_ath eta al'^2, row alpha: -J_ath eta th'^2, i.e.
  C = [[0, J_ath al' eta], [-J_ath th' eta, 0]] (and M' - 2C is skew-symmetric).

Friction (model.md §2.3): W_f = [C_fA + C_fO, -C_fA], C_fO = -f_O th', C_fA = f_A (al' - th')
(viscous friction at O and in the relative joint A). Dynamics:
M q'' + C q' + g = [tau, 0] + W_f.

**Equilibria.** q' = 0 needs cos al = 0 (al = pi/2 + k pi) and tau0 = gam_th g cos th0, for
any th0. The hanging branch al0 = 3 pi/2 is the pendulum's stable one, al0 = pi/2 a saddle.

**Controllability** (single input, PBH test on the second-order form): at a hanging
equilibrium the system loses controllability iff s with
J_ath xi0 s^2 - f_A s = 0 and J_al s^2 + f_A s + gam_al g = 0 exists. s = 0 never solves the
second, so s = f_A/(J_ath xi0) must be a *real* root of the pendulum's polynomial: this
needs f_A^2 >= 4 J_al gam_al g, i.e. **f_A >= 2 mu h sqrt(h g)**: for smaller f_A the
linearisation is controllable at every th0 (the paper's claim). Without friction the
first equation reads J_ath xi0 s^2 = 0: lost exactly when xi0 = -sin th0 = 0, the arm
horizontal. :func:`uncontrollable_thetas` returns the critical th0 in closed form.

**Coordinates and LQR frames** (model.md §2). The state deviations y = (th, al, th', al')
map to the stated frame x = (th, phi, th', phi') = Pi y, Pi = [[1, 0], [-1, 1]] per pair,
and to the paper's frame w = Pi^-1 y = (th, th + al, th', th' + al'). ``frame="stated"``
(default) applies Q to x, as the paper's text says; ``frame="paper"`` applies Q to w, which
is what the paper's printed gains imply (its "phi" weight penalises 2 th + phi). Either way
the feedback is u = -K z in that frame's coordinates z (the paper's eq. 7 sign, +K, does
not stabilise). :class:`LQRDesign` also gives the same feedback on x.

**Tracking** (our choices, where the paper is silent): the reference is the OTG's joint
trajectory theta_d (from a push, see :mod:`hrcmap.sim.otg`, V0 then in rad/s) with the
pendulum hanging, alpha_d = 3 pi/2 (phi_d = -theta_d). The feed-forward is the inverse
dynamics of the actuated row on that reference,
tau_ff = J_th th_d'' + gam_th g cos th_d + (f_O + f_A) th_d', and the feedback
u = -K_x (x - x_d) uses the gain designed at th0 (not rescheduled). By default the hand's
torque L F_h is not applied to the arm (the model of model.md §2.3 has no such input: the push
only commands the OTG); ``push_torque=True`` adds it. The controller is continuous (it is
evaluated in every Runge-Kutta stage) while the reference is held over a step. The
linearised plant is the autodiff Jacobian at the design equilibrium driven by the same
controller.

**Precision.** The entry points (:func:`linearize`, :func:`lqr`, the simulations and the
sweep) run in float64 via :func:`hrcmap._x64.float64`; the model functions
(:func:`dynamics`, :func:`mass_matrix`, ...) are plain traceable JAX and take the caller's
precision (call them inside ``jax.enable_x64(True)`` for float64).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from functools import partial
from typing import NamedTuple

import control
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError, suggest
from .._x64 import float64
from . import otg as _otg

__all__ = [
    "PenducobotParams",
    "validate_params",
    "inertias",
    "mass_matrix",
    "coriolis_matrix",
    "gravity_vector",
    "friction_torque",
    "dynamics",
    "energy",
    "phi_of",
    "alpha_of",
    "to_stated",
    "from_stated",
    "equilibrium",
    "equilibrium_kind",
    "FRAMES",
    "frame_transform",
    "linearize",
    "controllability",
    "controllability_condition",
    "uncontrollable_thetas",
    "LQRDesign",
    "STATE_AS_PRINTED",
    "lqr",
    "PAPER_WEIGHTS",
    "feedforward",
    "rk4_step",
    "simulate_closed_loop",
    "closed_loop_metrics",
    "simulate_push",
]

_HANG = 1.5 * math.pi


class PenducobotParams(NamedTuple):
    """Physical parameters (a pytree; leaves may be scalars or (B,) arrays). [J14] values.

    ``g`` is a parameter: 9.81 m/s^2 by default, the paper's figures correspond to 9.8.
    """

    m: float = 10.0  # arm mass [kg]
    mu: float = 2.0  # pendulum point mass [kg]
    l: float = 4.0  # distance O -> A along the arm [m]
    L: float = 5.0  # arm length [m]
    h: float = 0.5  # pendulum length A -> mass [m]
    f_O: float = 0.8  # viscous friction at O [N m s/rad]
    f_A: float = 0.8  # viscous friction at A (relative) [N m s/rad]
    g: float = 9.81  # gravity [m/s^2]


def validate_params(p: PenducobotParams, prefix: str = "penducobot") -> PenducobotParams:
    """Check `p`: positive masses, lengths and g; non-negative friction; l <= L.

    `prefix` starts the field names of the InputError raised otherwise. **Returns:** `p`
    with float64 numpy leaves.
    """
    vals = {}
    for name, v in p._asdict().items():
        try:
            a = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(f"{prefix}.{name}", f"must be a number, got {v!r}") from None
        if not np.all(np.isfinite(a)):
            raise InputError(f"{prefix}.{name}", "must be finite")
        lo_ok = a >= 0 if name in ("f_O", "f_A") else a > 0
        if not np.all(lo_ok):
            raise InputError(f"{prefix}.{name}",
                             "must be >= 0" if name in ("f_O", "f_A") else "must be > 0")
        vals[name] = a
    if np.any(vals["l"] > vals["L"]):
        raise InputError(f"{prefix}.l", "joint A must lie on the arm (l <= L)")
    return PenducobotParams(**vals)


# --------------------------------------------------------------------------- model


def inertias(p: PenducobotParams):
    """(J_theta, J_alpha_theta, J_alpha, gamma_theta, gamma_alpha) of `p` (model.md §2)."""
    J_th = p.m * p.L**2 / 3.0 + p.mu * p.l**2
    J_ath = p.mu * p.l * p.h
    J_al = p.mu * p.h**2  # from the Lagrangian (module docstring)
    gam_th = p.m * p.L / 2.0 + p.mu * p.l
    gam_al = p.mu * p.h
    return J_th, J_ath, J_al, gam_th, gam_al


def mass_matrix(q, p: PenducobotParams):
    """M(q) (2, 2) of model.md §2 at `q` = (theta, alpha) for parameters `p`."""
    J_th, J_ath, J_al, _, _ = inertias(p)
    xi = jnp.cos(q[0] - q[1])
    return jnp.array([[J_th, J_ath * xi], [J_ath * xi, J_al]])


def coriolis_matrix(q, qd, p: PenducobotParams):
    """C(q, q') (2, 2) of model.md §2: [[0, J_ath al' eta], [-J_ath th' eta, 0]].

    `q` = (theta, alpha), `qd` their rates, `p` the parameters.
    """
    _, J_ath, _, _, _ = inertias(p)
    eta = jnp.sin(q[0] - q[1])
    return jnp.array([[0.0, J_ath * qd[1] * eta], [-J_ath * qd[0] * eta, 0.0]])


def gravity_vector(q, p: PenducobotParams):
    """g(q) = [gam_th g cos th, gam_al g cos al] at `q` = (theta, alpha), parameters `p`."""
    _, _, _, gam_th, gam_al = inertias(p)
    return jnp.array([gam_th * p.g * jnp.cos(q[0]), gam_al * p.g * jnp.cos(q[1])])


def friction_torque(qd, p: PenducobotParams):
    """W_f = [C_fA + C_fO, -C_fA], C_fO = -f_O th', C_fA = f_A (al' - th').

    `qd` = (theta', alpha'), `p` the parameters.
    """
    c_fo = -p.f_O * qd[0]
    c_fa = p.f_A * (qd[1] - qd[0])
    return jnp.array([c_fa + c_fo, -c_fa])


def dynamics(y, tau, p: PenducobotParams):
    """y' for `y` = (th, al, th', al') under the arm torque `tau` (pure, vmappable);
    `p` the parameters (:class:`PenducobotParams`).

    Solves M q'' = [tau, 0] + W_f - C q' - g in closed form (2 x 2; det M =
    J_th J_al - J_ath^2 xi^2 > 0 since J_th > mu l^2).
    """
    th, al, thd, ald = y[0], y[1], y[2], y[3]
    J_th, J_ath, J_al, gam_th, gam_al = inertias(p)
    xi, eta = jnp.cos(th - al), jnp.sin(th - al)
    c_fo = -p.f_O * thd
    c_fa = p.f_A * (ald - thd)
    r0 = tau + c_fa + c_fo - J_ath * eta * ald**2 - gam_th * p.g * jnp.cos(th)
    r1 = -c_fa + J_ath * eta * thd**2 - gam_al * p.g * jnp.cos(al)
    m01 = J_ath * xi
    det = J_th * J_al - m01**2
    thdd = (J_al * r0 - m01 * r1) / det
    aldd = (J_th * r1 - m01 * r0) / det
    return jnp.stack([thd, ald, thdd, aldd])


def energy(y, p: PenducobotParams):
    """Kinetic + potential energy, 1/2 q'^T M q' + g (gam_th sin th + gam_al sin al),
    of the state `y` = (th, al, th', al') for parameters `p`."""
    q, qd = y[:2], y[2:]
    _, _, _, gam_th, gam_al = inertias(p)
    return 0.5 * qd @ mass_matrix(q, p) @ qd + p.g * (gam_th * jnp.sin(q[0])
                                                      + gam_al * jnp.sin(q[1]))


def phi_of(theta, alpha):
    """phi = `alpha` - `theta` - 3 pi/2 (model.md §2.3: alpha = theta + phi + 3 pi/2)."""
    return alpha - theta - _HANG


def alpha_of(theta, phi):
    """alpha = `theta` + `phi` + 3 pi/2."""
    return theta + phi + _HANG


def to_stated(y):
    """`y` = (th, al, th', al') -> (th, phi, th', phi')."""
    return jnp.stack([y[0], phi_of(y[0], y[1]), y[2], y[3] - y[2]])


def from_stated(x):
    """`x` = (th, phi, th', phi') -> (th, al, th', al')."""
    return jnp.stack([x[0], alpha_of(x[0], x[1]), x[2], x[3] + x[2]])


def equilibrium(theta0: float, p: PenducobotParams = PenducobotParams(),
                branch: str = "hanging"):
    """Equilibrium (y0, tau0) at arm angle `theta0` [rad] for parameters `p`.

    `branch`: alpha0 = 3 pi/2 (``"hanging"``) or pi/2 (``"upright"``); zero velocities,
    tau0 = gam_th g cos theta0.
    """
    if branch not in ("hanging", "upright"):
        raise InputError("branch", f"unknown branch '{branch}'; choose hanging or upright"
                                   f"{suggest(branch, ['hanging', 'upright'])}")
    al0 = _HANG if branch == "hanging" else 0.5 * math.pi
    _, _, _, gam_th, _ = inertias(p)
    y0 = np.array([theta0, al0, 0.0, 0.0], dtype=float)
    return y0, float(gam_th * p.g * math.cos(theta0))


# --------------------------------------------------------------------------- linearisation

#: State names per frame, in the order of the state vector (and of K).
FRAMES = {
    "natural": ("theta", "alpha", "theta_dot", "alpha_dot"),
    "stated": ("theta", "phi", "theta_dot", "phi_dot"),
    "paper": ("theta", "theta_plus_alpha", "theta_dot", "theta_dot_plus_alpha_dot"),
}


def _check_frame(frame, allowed=("natural", "stated", "paper")):
    if frame not in allowed:
        raise InputError("frame", f"unknown frame '{frame}'; choose one of "
                                  f"{', '.join(allowed)}{suggest(str(frame), allowed)}")
    return frame


def frame_transform(frame: str) -> np.ndarray:
    """T (4, 4) with z = T y for `frame`, y = (th, al, th', al') deviations.

    natural: I; stated: Pi (phi = al - th); paper: Pi^-1 (th + al).
    """
    _check_frame(frame)
    c = {"natural": 0.0, "stated": -1.0, "paper": 1.0}[frame]
    P = np.array([[1.0, 0.0], [c, 1.0]])
    return np.kron(np.eye(2), P)


@jax.jit
def _jacobians(y0, tau0, p):
    A = jax.jacfwd(dynamics, argnums=0)(y0, tau0, p)
    B = jax.jacfwd(dynamics, argnums=1)(y0, tau0, p)
    return A, B


@float64
def linearize(theta0: float = -math.pi / 4, p: PenducobotParams = PenducobotParams(),
              frame: str = "stated", branch: str = "hanging"):
    """A, B of the dynamics linearised (jax.jacfwd) at an equilibrium, in `frame`.

    **Arguments:** `theta0` arm angle [rad], `p` parameters, `frame` (``"natural"``,
    ``"stated"`` or ``"paper"``, see :data:`FRAMES`), `branch` (``"hanging"`` or
    ``"upright"``).

    **Returns:** ``(A, B)`` numpy float64, shapes (4, 4), (4, 1); state order FRAMES[frame],
    input the deviation of the arm torque from tau0. (The paper's printed eq. 8 is wrong
    in several entries: model.md §2.)
    """
    _check_frame(frame)
    y0, tau0 = equilibrium(theta0, p, branch)
    A, B = _jacobians(jnp.asarray(y0), jnp.asarray(tau0),
                      PenducobotParams(*map(jnp.asarray, p)))
    T = frame_transform(frame)
    A = np.asarray(A)
    B = np.asarray(B).reshape(4, 1)
    return T @ A @ np.linalg.inv(T), T @ B


def equilibrium_kind(theta0: float, p: PenducobotParams = PenducobotParams(),
                     branch: str = "hanging"):
    """Open-loop character of an equilibrium under the constant torque tau0.

    **Arguments:** `theta0` [rad], `p` parameters, `branch` (``"hanging"``/``"upright"``).

    **Returns:** ``(kind, eigenvalues)`` with kind "stable" (all Re < 0), "saddle" (some
    real eigenvalue > 0), "unstable" (otherwise with Re > 0) or "marginal".
    """
    A, _ = linearize(theta0, p, "natural", branch)
    ev = np.linalg.eigvals(A)
    tol = 1e-9 * max(1.0, np.abs(ev).max())
    if np.all(ev.real < -tol):
        kind = "stable"
    elif np.any((ev.real > tol) & (np.abs(ev.imag) <= tol)):
        kind = "saddle"
    elif np.any(ev.real > tol):
        kind = "unstable"
    else:
        kind = "marginal"
    return kind, ev


def controllability(A, B) -> dict:
    """Controllability of (`A`, `B`): rank of [B, AB, A^2B, A^3B] and the PBH margin
    min over eig(A) of
    sigma_min([lambda I - A, B]) / ||[A, B]|| (scale-free; 0 iff uncontrollable).

    **Returns:** dict ``rank`` (numerical, relative tolerance 1e-9 on the scaled matrix),
    ``controllable`` (full rank and PBH margin > 1e-10), ``pbh_margin``, ``ctrb``.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float).reshape(A.shape[0], -1)
    n = A.shape[0]
    ctrb = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(n)])
    scale = max(np.linalg.norm(np.hstack([A, B]), 2), 1e-300)
    margin = min(np.linalg.svd(np.hstack([lam * np.eye(n) - A, B]), compute_uv=False)[-1]
                 for lam in np.linalg.eigvals(A)) / scale
    # Rank after scaling block k by 1/(||A||^k ||B||): the columns grow like ||A||^k, and
    # normalising each column to 1 would blow a numerically zero A^k B up to a direction.
    nA = max(np.linalg.norm(A, 2), 1e-300)
    nB = max(np.linalg.norm(B, 2), 1e-300)
    cn = np.hstack([np.linalg.matrix_power(A / nA, k) @ (B / nB) for k in range(n)])
    rank = int(np.linalg.matrix_rank(cn, tol=1e-9))
    return {"rank": rank, "controllable": bool(rank == n and margin > 1e-10),
            "pbh_margin": float(margin), "ctrb": ctrb}


def controllability_condition(p: PenducobotParams = PenducobotParams()) -> dict:
    """The paper's sufficient condition f_A < 2 mu h sqrt(h g) (hanging branch) for `p`.

    **Returns:** dict ``f_A``, ``bound``, ``holds``.
    """
    bound = 2.0 * p.mu * p.h * math.sqrt(p.h * p.g)
    return {"f_A": float(p.f_A), "bound": float(bound), "holds": bool(p.f_A < bound)}


def uncontrollable_thetas(p: PenducobotParams = PenducobotParams(),
                          branch: str = "hanging") -> np.ndarray:
    """Arm angles th0 in (-pi, pi] at which the linearisation is not controllable.

    **Arguments:** `p` parameters, `branch` (``"hanging"`` or ``"upright"``).

    Closed form from the PBH test (module docstring): with K_al = +gam_al g (hanging) or
    -gam_al g (upright) and xi0 = cos(th0 - al0), controllability is lost iff
    xi0 = f_A / (J_ath s) for a real root s of J_al s^2 + f_A s + K_al, or, when f_A = 0,
    iff xi0 = 0. Sorted; empty when there is none.
    """
    y0, _ = equilibrium(0.0, p, branch)
    al0 = y0[1]
    _, J_ath, J_al, _, gam_al = inertias(p)
    K_al = gam_al * p.g * (1.0 if branch == "hanging" else -1.0)
    xis = []
    if p.f_A == 0:
        xis = [0.0]
    else:
        disc = p.f_A**2 - 4.0 * J_al * K_al
        if disc >= 0:
            for sg in (-1.0, 1.0):
                s = (-p.f_A + sg * math.sqrt(disc)) / (2.0 * J_al)
                if s != 0:
                    xis.append(p.f_A / (J_ath * s))
    th = []
    for xi in xis:
        if abs(xi) <= 1.0:
            # cos(th0 - al0) = xi  ->  th0 = al0 +- acos(xi)
            for sg in (-1.0, 1.0):
                th.append(math.remainder(al0 + sg * math.acos(xi), 2 * math.pi))
    th = np.unique(np.round(np.array(th, float), 12))
    th[th <= -math.pi] += 2 * math.pi
    return np.sort(th)


# --------------------------------------------------------------------------- LQR

#: The paper's two weightings (model.md §2): (Q diagonal, R).
PAPER_WEIGHTS = {
    1: ((1.0, 1e-11, 1e-8, 1e-1), 1e-9),  # balances theta and phi tracking
    2: ((1e4, 1e-6, 1e-3, 1e-3), 1e-9),  # favours theta
}


@dataclasses.dataclass(frozen=True)
class LQRDesign:
    """An LQR design u = -K z in the coordinates z of `frame` (state names `state`).

    ``K_stated`` is the same feedback on x = (th, phi, th', phi'); ``A``, ``B``, ``S``
    (Riccati solution) are in the frame's coordinates; ``eigenvalues`` are those of the
    closed loop A - B K (coordinate-free). :attr:`K_as_printed` is the quantity to set
    beside the paper's printed gains: the feedback on J14's stated coordinates, in its
    printed order (th, th', phi, phi') (model.md §2, "Which coordinates Q weights").
    """

    frame: str
    state: tuple
    Q: np.ndarray
    R: float
    g: float
    theta0: float
    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    S: np.ndarray
    K_stated: np.ndarray
    eigenvalues: np.ndarray
    controllable: bool
    ctrb_rank: int

    @property
    def K_as_printed(self):
        """The feedback on J14's stated coordinates in its printed order,
        ``K_stated`` on :data:`STATE_AS_PRINTED` = (theta, theta_dot, phi, phi_dot): what
        the paper prints, whichever frame Q was applied in."""
        return self.K_stated[[0, 2, 1, 3]]

    def to_dict(self) -> dict:
        """JSON-ready dict (complex eigenvalues as [re, im] pairs)."""
        return {
            "frame": self.frame,
            # each gain beside the states its entries multiply (u = -sum K_i state_i)
            "K": self.K.tolist(),
            "state": list(self.state),
            "K_stated": self.K_stated.tolist(),
            "state_stated": list(FRAMES["stated"]),
            "K_as_printed": self.K_as_printed.tolist(),
            "state_as_printed": list(STATE_AS_PRINTED),
            "Q": np.diag(self.Q).tolist(),
            "R": self.R,
            "g": self.g,
            "theta0_deg": math.degrees(self.theta0),
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "closed_loop_eigenvalues": [[float(e.real), float(e.imag)]
                                        for e in self.eigenvalues],
            "spectral_abscissa": float(np.max(self.eigenvalues.real)),
            "controllable": self.controllable,
            "ctrb_rank": self.ctrb_rank,
        }


#: The order in which J14 prints its gains: its stated coordinates, positions first.
STATE_AS_PRINTED = ("theta", "theta_dot", "phi", "phi_dot")


def _weights_field(q, r) -> str:
    # K(Q, R) depends on Q / R only: blame the weight farther from 1 in orders of magnitude.
    qs = np.abs(np.log10(q[q > 0])) if np.any(q > 0) else np.zeros(1)
    return "R" if abs(math.log10(r)) > qs.max() else "Q"


def _check_weights(Q, R):
    try:
        q = np.asarray(Q, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise InputError("Q", f"Q must be four numbers q1,q2,q3,q4, got {Q!r}") from None
    if q.shape != (4,) or not np.all(np.isfinite(q)) or np.any(q < 0):
        raise InputError("Q", f"Q must be four finite numbers >= 0, got {Q!r}")
    try:
        r = float(R)
    except (TypeError, ValueError):
        raise InputError("R", f"R must be a number, got {R!r}") from None
    if not (np.isfinite(r) and r > 0):
        raise InputError("R", f"R must be > 0, got {R!r}")
    return q, r


def lqr(Q=PAPER_WEIGHTS[1][0], R: float = PAPER_WEIGHTS[1][1], frame: str = "stated",
        p: PenducobotParams = PenducobotParams(), theta0: float = -math.pi / 4) -> LQRDesign:
    """LQR gain at the hanging equilibrium at `theta0` (python-control's ``control.lqr``).

    **Arguments:**

    - `Q`: the four diagonal weights of the frame's state (model.md §2; the paper's
      weightings are :data:`PAPER_WEIGHTS`).
    - `R`: the torque weight (> 0).
    - `frame`: ``"stated"`` (Q on (th, phi, th', phi'), the paper's text, default) or
      ``"paper"`` (Q on (th, th + al, th', th' + al'), the paper's actual computation).
    - `p`: physical parameters (g among them); `theta0`: design angle [rad] (-pi/4).

    **Returns:** an :class:`LQRDesign` whose closed loop is stable (every eigenvalue has
    Re < -1e-9 of the largest modulus).

    **Raises:** InputError on bad weights, an unknown frame, or when the design does not
    stabilise: the linearisation is not stabilisable at `theta0` (field ``theta0``), or
    the weights are beyond what the Riccati solver resolves or Q is not detectable (field
    ``Q`` or ``R``, whichever is farther from 1 in orders of magnitude); the message gives
    the offending closed-loop eigenvalue.
    """
    _check_frame(frame, ("stated", "paper"))
    q, r = _check_weights(Q, R)
    p = validate_params(p)
    pf = PenducobotParams(*(float(v) for v in p))
    if not math.isfinite(theta0):
        raise InputError("theta0", f"the design angle must be finite, got {theta0!r}")
    A, B = linearize(theta0, pf, frame)
    ctr = controllability(A, B)
    Qm = np.diag(q)
    field = _weights_field(q, r)
    try:
        # Extreme weights make scipy warn (e.g. an invalid cast) on the way to a result
        # that is checked below: the warning would be a second line on the CLI's stderr.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            K, S, E = control.lqr(A, B, Qm, np.array([[r]]))
    except Exception as exc:  # python-control raises several types
        raise InputError(field, f"no stabilising LQR solution for Q={q.tolist()}, R={r}: "
                                f"{exc}") from None
    K = np.asarray(K, float).ravel()
    ev = np.linalg.eigvals(A - B @ K[None, :])
    top = ev[np.argmax(ev.real)] if np.all(np.isfinite(ev)) else complex(np.nan, 0.0)
    # A marginal loop (an uncontrollable mode on the axis: Re ~ 1e-15) is not a design.
    if not (top.real < -1e-9 * max(1.0, float(np.abs(ev).max()))):
        where = f"closed-loop eigenvalue {top.real:.3g}{top.imag:+.3g}j is not in the open " \
                f"left half-plane"
        if not ctr["controllable"]:
            raise InputError("theta0", f"the linearisation at theta0 = "
                                       f"{math.degrees(theta0):g} deg (f_O = {pf.f_O:g}, "
                                       f"f_A = {pf.f_A:g}) is not controllable and no "
                                       f"stabilising gain exists: {where}")
        raise InputError(field, f"no stabilising LQR design for Q={q.tolist()}, R={r:g}: "
                                f"{where} (the weights' range is beyond what the Riccati "
                                f"solver resolves)")
    T = frame_transform(frame)
    Ts = frame_transform("stated")
    # u = -K z = -K T y = -K T Ts^-1 x
    K_stated = K @ T @ np.linalg.inv(Ts) if frame != "stated" else K.copy()
    return LQRDesign(frame, FRAMES[frame], Qm, r, pf.g, float(theta0), A, B, K,
                     np.asarray(S, float), K_stated, ev,
                     ctr["controllable"], ctr["rank"])


# --------------------------------------------------------------------------- closed loop


def feedforward(theta_d, theta_dot_d, theta_ddot_d, p: PenducobotParams):
    """Inverse dynamics of the actuated row on (theta_d, alpha_d = 3 pi/2):
    tau_ff = J_th th_d'' + gam_th g cos th_d + (f_O + f_A) th_d' (module docstring).

    **Arguments:** `theta_d`, `theta_dot_d`, `theta_ddot_d` (the reference and its two
    derivatives), `p` parameters.
    """
    J_th, _, _, gam_th, _ = inertias(p)
    return J_th * theta_ddot_d + gam_th * p.g * jnp.cos(theta_d) + (p.f_O + p.f_A) * theta_dot_d


def rk4_step(f, y, dt):
    """One classical Runge-Kutta step of y' = `f`(y) from `y` over `dt`."""
    k1 = f(y)
    k2 = f(y + 0.5 * dt * k1)
    k3 = f(y + 0.5 * dt * k2)
    k4 = f(y + dt * k3)
    return y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class _Acc(NamedTuple):
    e_th_max: jax.Array
    e_th_sq: jax.Array
    e_ph_max: jax.Array
    e_ph_sq: jax.Array
    tau_max: jax.Array
    u_max: jax.Array


def _closed_loop(force, dt, K_s, p, otg_prm, theta0, x0, push_gain, linear, record):
    """One closed loop over a 1-D push `force` (n,). Pure; `linear`, `record` static."""
    y_eq = jnp.stack([theta0, jnp.asarray(_HANG, dtype=force.dtype), 0.0 * theta0,
                      0.0 * theta0])
    _, _, _, gam_th, _ = inertias(p)
    tau_eq = gam_th * p.g * jnp.cos(theta0)
    A = jax.jacfwd(dynamics, argnums=0)(y_eq, tau_eq, p)
    B = jax.jacfwd(dynamics, argnums=1)(y_eq, tau_eq, p)

    def plant(y, tau):
        if linear:
            return A @ (y - y_eq) + B * (tau - tau_eq)
        return dynamics(y, tau, p)

    ks = jnp.arange(force.shape[0], dtype=jnp.int32)
    y_init = from_stated(x0)
    z = jnp.zeros((), dtype=force.dtype)

    def body(carry, xs):
        ostate, y, acc = carry
        k, F = xs
        ostate, o = _otg._step(ostate, k, jnp.stack([F, 0.0 * F]), otg_prm, dt)
        th_d = theta0 + o["position"][0]
        thd_d = o["velocity"][0]
        thdd_d = o["acceleration"][0]
        x_d = jnp.stack([th_d, -th_d, thd_d, -thd_d])
        tau_ff = feedforward(th_d, thd_d, thdd_d, p)
        tau_h = push_gain * p.L * F

        def torque(yy):
            return tau_ff - K_s @ (to_stated(yy) - x_d) + tau_h

        x = to_stated(y)
        tau = torque(y)
        e_th = x[0] - x_d[0]
        e_ph = x[1] - x_d[1]
        u = tau - tau_ff - tau_h
        acc = _Acc(jnp.maximum(acc.e_th_max, jnp.abs(e_th)), acc.e_th_sq + e_th**2,
                   jnp.maximum(acc.e_ph_max, jnp.abs(e_ph)), acc.e_ph_sq + e_ph**2,
                   jnp.maximum(acc.tau_max, jnp.abs(tau)), jnp.maximum(acc.u_max, jnp.abs(u)))
        y_next = rk4_step(lambda yy: plant(yy, torque(yy)), y, dt)
        out = None
        if record:
            out = {"theta": x[0], "phi": x[1], "theta_dot": x[2], "phi_dot": x[3],
                   "theta_d": th_d, "theta_dot_d": thd_d, "theta_ddot_d": thdd_d,
                   "phi_d": x_d[1], "tau": tau, "tau_ff": tau_ff, "u_fb": u,
                   "e_theta": e_th, "e_phi": e_ph, "phase": o["phase"]}
        return (ostate, y_next, acc), out

    acc0 = _Acc(z, z, z, z, z, z)
    (_, y_fin, acc), out = jax.lax.scan(body, (_otg._init_state(jnp.zeros(2)), y_init, acc0),
                                        (ks, force))
    n = force.shape[0]
    metrics = {"theta_err_peak": acc.e_th_max, "theta_err_rms": jnp.sqrt(acc.e_th_sq / n),
               "phi_err_peak": acc.e_ph_max, "phi_err_rms": jnp.sqrt(acc.e_ph_sq / n),
               "torque_peak": acc.tau_max, "feedback_torque_peak": acc.u_max,
               "final_state": to_stated(y_fin)}
    return metrics, out


@partial(jax.jit, static_argnames=("linear", "record"))
def _closed_loop_batch(force, dt, K_s, p, otg_prm, theta0, x0, push_gain, linear, record):
    f = partial(_closed_loop, linear=linear, record=record)
    return jax.vmap(f, in_axes=(0, None, 0, 0, 0, 0, 0, None))(
        force, dt, K_s, p, otg_prm, theta0, x0, push_gain)


def _check_plant(plant):
    if plant not in ("nonlinear", "linear"):
        raise InputError("plant", f"unknown plant '{plant}'; choose nonlinear or linear"
                                  f"{suggest(str(plant), ['nonlinear', 'linear'])}")
    return plant == "linear"


def _prepare(force, dt, K_stated, p, otg_params, theta0, x0):
    if not (np.isfinite(dt) and dt > 0):
        raise InputError("dt", f"the time step must be > 0, got {dt!r}")
    try:
        F = np.asarray(force, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("force", "force samples must be numbers") from None
    if F.ndim == 1:
        F = F[None]
    if F.ndim != 2 or F.shape[1] < 1 or not np.all(np.isfinite(F)):
        raise InputError("force", "the push must be a finite 1-D signal (n,) or batch (N, n)")
    K = np.atleast_2d(np.asarray(K_stated, dtype=np.float64))
    if K.shape[-1] != 4:
        raise InputError("K", f"the gain needs 4 entries (theta, phi, theta_dot, phi_dot), "
                              f"got shape {K.shape}")
    p = validate_params(p)
    o = _otg.validate_params(otg_params, dt)
    th0 = np.atleast_1d(np.asarray(theta0, dtype=np.float64))
    sizes = [F.shape[0], K.shape[0], th0.size] + [np.size(v) for v in p] + [np.size(v) for v in o]
    N = max(sizes)
    if x0 is None:
        x0 = np.stack([th0, -th0, 0 * th0, 0 * th0], axis=-1)  # hanging at rest
    x0 = np.asarray(x0, dtype=np.float64)
    try:
        args = (np.broadcast_to(F, (N, F.shape[1])), np.broadcast_to(K, (N, 4)),
                PenducobotParams(*(np.broadcast_to(v, (N,)) for v in p)),
                _otg.OTGParams(*(np.broadcast_to(v, (N,)) for v in o)),
                np.broadcast_to(th0, (N,)), np.broadcast_to(x0, (N, 4)))
    except ValueError:
        raise InputError("batch", "batched arguments must share one leading size") from None
    return N, args


@float64
def closed_loop_metrics(force, dt: float, K_stated, p: PenducobotParams = PenducobotParams(),
                        otg_params: _otg.OTGParams = _otg.OTGParams(),
                        theta0=-math.pi / 4, x0=None, plant: str = "nonlinear",
                        push_torque: bool = False) -> dict:
    """Batched tracking metrics, one compiled ``vmap`` over N closed loops.

    **Arguments:** as :func:`simulate_closed_loop` (`dt`, `plant`, `push_torque` too);
    any of `force` (N, n), `K_stated`
    (N, 4), the leaves of `p` and `otg_params`, `theta0` (N,), `x0` (N, 4) may carry the
    batch axis, the others broadcast.

    **Returns:** dict of (N,) arrays ``theta_err_peak``, ``theta_err_rms``,
    ``phi_err_peak``, ``phi_err_rms`` [rad], ``torque_peak``, ``feedback_torque_peak``
    [N m], and ``final_state`` (N, 4) in (th, phi, th', phi'). A diverged run gives
    NaN or inf.
    """
    linear = _check_plant(plant)
    N, args = _prepare(force, dt, K_stated, p, otg_params, theta0, x0)
    F, K, pp, oo, th0, xx = args
    m, _ = _closed_loop_batch(jnp.asarray(F), float(dt), jnp.asarray(K),
                              PenducobotParams(*map(jnp.asarray, pp)),
                              _otg.OTGParams(*map(jnp.asarray, oo)), jnp.asarray(th0),
                              jnp.asarray(xx), float(bool(push_torque)), linear, False)
    return {k: np.asarray(v) for k, v in m.items()}


@float64
def simulate_closed_loop(force, dt: float, K_stated, p: PenducobotParams = PenducobotParams(),
                         otg_params: _otg.OTGParams = _otg.OTGParams(),
                         theta0: float = -math.pi / 4, x0=None, plant: str = "nonlinear",
                         push_torque: bool = False) -> dict:
    """OTG reference + inverse-dynamics feed-forward + LQR feedback on one plant.

    **Arguments:**

    - `force`: the hand's push F_h (n,) [N] at t_k = k dt (1-D, perpendicular to the
      arm: positive values drive theta up).
    - `dt`: step [s]; fixed-step RK4 for the plant, the OTG sampled at the same dt.
    - `K_stated`: (4,) gain on x = (th, phi, th', phi') (``LQRDesign.K_stated``).
    - `p`, `otg_params`: physical and OTG parameters (V0 in rad/s here).
    - `theta0`: design and start angle [rad]; the reference starts there.
    - `x0`: initial state (th, phi, th', phi'); default hanging at rest at `theta0`
      (the paper's initial condition th = th_d = -45 deg, phi = 45 deg).
    - `plant`: ``"nonlinear"`` or ``"linear"`` (the linearisation at `theta0`).
    - `push_torque`: also apply the hand's torque L F_h to the arm (default False).

    **Returns:** dict of (n,) numpy arrays: ``t``, ``theta``, ``phi``, ``theta_dot``,
    ``phi_dot``, the reference ``theta_d``, ``theta_dot_d``, ``theta_ddot_d``, ``phi_d``,
    ``tau`` (total), ``tau_ff``, ``u_fb``, ``e_theta``, ``e_phi``, ``phase``, plus
    ``metrics`` (as :func:`closed_loop_metrics`, scalars).
    """
    linear = _check_plant(plant)
    N, args = _prepare(force, dt, K_stated, p, otg_params, theta0, x0)
    if N != 1:
        raise InputError("force", "simulate_closed_loop runs one closed loop; use "
                                  "closed_loop_metrics for a batch")
    F, K, pp, oo, th0, xx = args
    m, out = _closed_loop_batch(jnp.asarray(F), float(dt), jnp.asarray(K),
                                PenducobotParams(*map(jnp.asarray, pp)),
                                _otg.OTGParams(*map(jnp.asarray, oo)), jnp.asarray(th0),
                                jnp.asarray(xx), float(bool(push_torque)), linear, True)
    res = {k: np.asarray(v)[0] for k, v in out.items()}
    res["t"] = np.arange(F.shape[1]) * float(dt)
    res["metrics"] = {k: (np.asarray(v)[0] if k == "final_state" else float(np.asarray(v)[0]))
                      for k, v in m.items()}
    return res


def simulate_push(weights: int = 1, push: str = "sine", frame: str = "stated",
                  p: PenducobotParams = PenducobotParams(),
                  otg_params: _otg.OTGParams = _otg.OTGParams(), theta0: float = -math.pi / 4,
                  duration: float = 20.0, dt: float = 1e-3, amplitude: float = 10.0,
                  period: float = 10.0, push_torque: bool = False) -> dict:
    """The paper's experiment: a sine push, LQR weighting 1 or 2, both plants.

    **Arguments:**

    - `weights`: 1 or 2 (:data:`PAPER_WEIGHTS`); `frame`: ``"stated"`` or ``"paper"``.
    - `push`: only ``"sine"``: `amplitude` [N] and `period` [s] (see
      :func:`hrcmap.sim.otg.sine_force`), over `duration` [s] sampled every `dt` [s].
    - `p`, `otg_params`, `theta0`, `push_torque`: as :func:`simulate_closed_loop`.

    **Returns:** ``{"design": LQRDesign, "t", "force", "nonlinear": traj, "linear":
    traj}`` with the trajectories of :func:`simulate_closed_loop`.
    """
    if weights not in PAPER_WEIGHTS:
        raise InputError("weights", f"the paper's weightings are 1 and 2, got {weights!r}")
    if push != "sine":
        raise InputError("push", f"unknown push '{push}'; only 'sine' is built in")
    Q, R = PAPER_WEIGHTS[weights]
    design = lqr(Q, R, frame, p, theta0)
    t, F = _otg.sine_force(duration, dt, amplitude, period)
    res = {"design": design, "t": t, "force": F[:, 0]}
    for plant in ("nonlinear", "linear"):
        res[plant] = simulate_closed_loop(F[:, 0], dt, design.K_stated, p, otg_params, theta0,
                                          plant=plant, push_torque=push_torque)
    return res
