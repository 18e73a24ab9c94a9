"""UR5 controllers computed once per control tick (Z23 eq. 2 and model.md §1.6).

Both controllers act on the tool-centre point ``tcp``; each of the three Cartesian axes
x, y, z (world frame) has its own gains (K_Rp, K_Rf, K_Rd), set from a mode angle through
K_Rp = K_nor sin(theta_mod), K_Rf = K_nor cos(theta_mod) (Z23 eq. 6, :func:`axis_gains`),
and its own reference x_r(t) relative to the home position. The orientation is held.
The gains are plain arrays that a mode-switch workflow may change between ticks.

**(a) Operational-space computed torque** (:class:`OSCController`), realising Z23 eq. 2
per axis,

    a_j = -K_Rp,j (x_j - x_r,j) - K_Rd,j x_j' + K_Rf,j f_j            (Z23 eq. 2, model.md §1)
    tau = M J^-1 (a - J' q') + h - J_ft^T w,

where f is the tared sensor force plus the tool's inertia m_tool a (the previous tick's
commanded acceleration; the sensor sees F - m_tool a): the estimated external force on
the tool, w the
sensor's full wrench on the arm, M and h = C q' + g the inertia matrix and bias forces
of the controller's model of the arm (the tool beyond the sensor is massless to it) and
J the 6x6 ``tcp`` Jacobian. With an exact model the tool then obeys eq. 2 exactly (up to
the zero-order hold of the tick); the physical force F acts on the robot and is cancelled
by the measured one, so that only K_Rf F remains. Orientation: a_rot = K_rot e_R -
D_rot omega. Held axes use K_Rp = 400 1/s^2, K_Rd = 40 1/s, K_Rf = 0.

**(b) Velocity commands** (:class:`VelocityController`), the UR5 experiments' speed
control (Z23 eq. 33 in model.md §1's sign convention, so that the position term
restores, the force term moves along the push and the velocity term damps; the law is
:func:`hrcmap.sim._velocity_law.velocity_command`, the one the sampled-data certificates
use):

    u_j = -K_Rp,j (x_j - x_r,j) - K_Rd,j x_j' + K_Rf,j f_j,          q'_cmd = J^-1 u,

u is a Cartesian *velocity* sent, held over the tick, to the implicit joint velocity
servos (:data:`._ur5.SERVO_KV`); gravity is compensated by MuJoCo's ``gravcomp`` of the
robot's bodies, scaled by the mass error. Here K_Rp has units 1/s, K_Rf m/(N s) and the
damping K_Rd of this law is a dimensionless gain d (x_j' is the measured velocity, in
practice the previous command; validation uses d = 0 unless told, because the sampled
law needs d < 1 and a sweep's K_Rd, an acceleration-law damping in 1/s, does not carry
over). The sampled law has a loop gain K_Rd + K_Rf b over one tick when the
hand's grip damping b is in the loop (``SimHand.b_HR``): it chatters at the Nyquist
frequency when that exceeds 1, although its continuous model
(:func:`velocity_law_matrices`) is stable. Held axes: u = -20 (x - x_0), rotation 20 e_R.

**(c) Admittance** (:class:`AdmittanceController`, docs/model.md §7.2, the kind
``admittance``): per admittance axis, on every tick of length h = 1 / rate, the sensor
force f (as (a): tared, plus the tool's inertia) is filtered by the first-order filter
tau_f F_f' = f - F_f, discretised exactly for a force held over the tick,

    F_f <- F_f + (1 - exp(-h / tau_f)) (f - F_f)          (tau_f = 0: F_f = f),

and the virtual dynamics M_d x_c'' + D_d x_c' + K_d (x_c - x_Rr) = F_f are integrated
*exactly* over the tick together with the filter, f held (the zero-order hold of the
reading; a 4x4 matrix exponential computed once). The
robot tracks the commanded motion with the computed-torque inner loop of (a), only the
outer law changing: a = a_ff + K_tr (x_c - x) + D_tr (v_c - x'), a_ff the tick's mean
virtual acceleration (v_c(t + h) - v_c(t)) / h, so that under the zero-order hold the
tool's velocity at the next tick is the virtual one; the PD terms (2500 1/s^2, 100 1/s)
only correct the model's and the hold's small errors. f is the force on the robot,
F = -K_HR (x_R + x_H) (docs/model.md §1). Other axes and the orientation are held as in (a).

**Wrong model.** ``mass_scale`` != 1 builds the controller's model (a) or the gravity
compensation (b) with every link mass and inertia scaled, so validation is not perfect by
construction.

**Sample rate.** ``rate`` (Hz) must divide the physics rate 2000 Hz (0.5 ms timestep):
500 Hz and 1 kHz are the intended choices.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import mujoco
import numpy as np

from .._errors import InputError
from ..sim._velocity_law import velocity_command, velocity_law_matrices
from ._hand import ForceSensor, apply_tool_force
from ._ur5 import HOME_Q, TIMESTEP, set_servo_gains
from ._ur5_description import build_robot, check_robot, robot_xml

__all__ = [
    "axis_gains",
    "check_rate",
    "orientation_error",
    "ArmModel",
    "OSCController",
    "VelocityController",
    "AdmittanceController",
    "velocity_law_matrices",
    "CONTROLLERS",
    "Ur5Rig",
    "check_controller",
    "HOLD_KP",
    "HOLD_KD",
]

CONTROLLERS = ("osc", "velocity", "admittance")
HOLD_KP, HOLD_KD = 400.0, 40.0
ROT_KP, ROT_KD = 400.0, 40.0
VEL_HOLD = 20.0


def axis_gains(K_nor, theta_mod):
    """(K_Rp, K_Rf) of a mode angle: K_nor sin(theta), K_nor cos(theta) (Z23 eq. 6).

    The parametrisation of model.md §1.1 (modes I-IV by the angle).

    **Arguments:**

    - `K_nor`: the gain norm, scalar or array; its unit is that of the law the gains are
      for (eq. 2: K_Rp in 1/s^2, K_Rf in 1/kg; the velocity law of model.md §1.6: 1/s and
      m/(N s)).
    - `theta_mod`: the mode angle (rad), scalar or array broadcastable with `K_nor`.

    **Returns:** ``(K_Rp, K_Rf)`` as float arrays of the broadcast shape. K_Rp is clipped
    at 0 (so theta_mod slightly outside [0, pi] gives drag-and-drop rather than a negative
    stiffness); K_Rf keeps its sign (negative in Mode IV).
    """
    K_nor = np.asarray(K_nor, dtype=float)
    th = np.asarray(theta_mod, dtype=float)
    return np.maximum(K_nor * np.sin(th), 0.0), K_nor * np.cos(th)


def check_rate(rate) -> int:
    """Validate a control rate (Hz): a positive divisor of the 2000 Hz physics rate."""
    try:
        r = int(rate)
    except (TypeError, ValueError):
        raise InputError("rate", f"'{rate}' is not a whole number of Hz") from None
    phys = round(1.0 / TIMESTEP)
    if r <= 0 or r != float(rate) or phys % r:
        raise InputError("rate", f"{rate} Hz must divide the physics rate {phys} Hz "
                                 "(use 500 or 1000)")
    return r


def orientation_error(R, R_des) -> np.ndarray:
    """Rotation vector (small-angle) that turns R towards R_des, world frame."""
    return 0.5 * sum(np.cross(R[:, i], R_des[:, i]) for i in range(3))


class ArmModel:
    """The controller's own model of the arm: the UR5 with every link mass and inertia
    times `mass_scale` and a massless tool (the tool is beyond the sensor). `robot`:
    ``"ur5-light"`` (default) or ``"ur5-description"`` (:mod:`._ur5_description`).

    :meth:`update` evaluates, at the measured joint state, the tcp pose and velocity,
    the 6x6 Jacobians of ``tcp`` and ``ft``, J' q', the inertia matrix and the bias forces.
    """

    def __init__(self, mass_scale: float = 1.0, tool_length: float = 0.1,
                 robot: str = "ur5-light"):
        self.m, self.d, self.ids = build_robot(robot, mass_scale=mass_scale, tool_mass=0.0,
                                               tool_length=tool_length)
        nv = self.m.nv
        self.M = np.zeros((nv, nv))
        self._jp, self._jr = np.zeros((3, nv)), np.zeros((3, nv))
        self._fp, self._fr = np.zeros((3, nv)), np.zeros((3, nv))
        self._dp, self._dr = np.zeros((3, nv)), np.zeros((3, nv))

    def update(self, q, qd, need_dynamics: bool = True) -> None:
        m, d, ids = self.m, self.d, self.ids
        d.qpos[:] = q
        d.qvel[:] = qd
        if need_dynamics:
            mujoco.mj_forward(m, d)
            mujoco.mj_fullM(m, d, self.M)
        else:
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
        mujoco.mj_jacSite(m, d, self._jp, self._jr, ids.tcp_site)
        self.J = np.vstack([self._jp, self._jr])
        if need_dynamics:
            mujoco.mj_jacSite(m, d, self._fp, self._fr, ids.ft_site)
            self.J_ft = np.vstack([self._fp, self._fr])
            mujoco.mj_jacDot(m, d, self._dp, self._dr, d.site_xpos[ids.tcp_site],
                             ids.tool_body)
            self.Jdot_qd = np.concatenate([self._dp @ qd, self._dr @ qd])
            # Known joint damping (the description's) is compensated with the bias forces.
            self.bias = d.qfrc_bias - d.qfrc_passive
        self.x = d.site_xpos[ids.tcp_site].copy()
        self.R = d.site_xmat[ids.tcp_site].reshape(3, 3).copy()
        twist = self.J @ qd
        self.xd, self.omega = twist[:3], twist[3:]


class _Cartesian:
    """Shared state: per-axis gains and references, home pose, the arm model."""

    def __init__(self, x0, R0, *, mass_scale: float = 1.0, rate: int = 1000,
                 tool_length: float = 0.1, tool_mass: float = 0.0, robot: str = "ur5-light"):
        self.rate = check_rate(rate)
        self.tool_mass = float(tool_mass)
        self.a_prev = np.zeros(3)
        self.f_used = np.zeros(3)
        self.dt = 1.0 / self.rate
        self.arm = ArmModel(mass_scale, tool_length, robot)
        self.x0 = np.asarray(x0, dtype=float).copy()
        self.R0 = np.asarray(R0, dtype=float).copy()
        self.K_Rp = np.full(3, HOLD_KP)
        self.K_Rf = np.zeros(3)
        self.K_Rd = np.full(3, HOLD_KD)
        self.x_r = np.zeros(3)        # reference offset from x0 at t = 0
        self.v_r = np.zeros(3)        # reference slope

    def set_axis(self, axis: int, *, K_Rp=None, K_Rf=None, K_Rd=None, x_r=None, v_r=None):
        """Set one axis' gains / reference (K_Rp, K_Rf as of Z23 eq. 2, model.md §1)."""
        for name, val in (("K_Rp", K_Rp), ("K_Rf", K_Rf), ("K_Rd", K_Rd), ("x_r", x_r),
                          ("v_r", v_r)):
            if val is not None:
                getattr(self, name)[axis] = float(val)

    def set_mode(self, axis: int, K_nor: float, theta_mod: float, K_Rd: float | None = None):
        """Set one axis' gains from a mode angle (Z23 eq. 6)."""
        kp, kf = axis_gains(K_nor, theta_mod)
        self.set_axis(axis, K_Rp=float(kp), K_Rf=float(kf), K_Rd=K_Rd)

    def reference(self, t: float) -> np.ndarray:
        return self.x0 + self.x_r + self.v_r * t


class OSCController(_Cartesian):
    """Operational-space computed torque realising Z23 eq. 2 (model.md §1) per axis (module doc).

    **Arguments:** `x0`, `R0` (home tcp position and orientation), `mass_scale`, `rate`
    (Hz), `tool_length`. :meth:`torque` is called once per tick.
    """

    kind = "osc"

    def accel(self, f_ext, t):
        arm = self.arm
        a = np.empty(6)
        a[:3] = (-self.K_Rp * (arm.x - self.reference(t)) - self.K_Rd * arm.xd
                 + self.K_Rf * f_ext[:3])
        a[3:] = ROT_KP * orientation_error(arm.R, self.R0) - ROT_KD * arm.omega
        return a

    def torque(self, q, qd, wrench, f_ext, t) -> np.ndarray:
        """Joint torques for the measured state, sensor wrench and tared force at time t."""
        arm = self.arm
        arm.update(q, qd, need_dynamics=True)
        self.f_used = f_ext[:3] + self.tool_mass * self.a_prev
        a = self.accel(self.f_used, t)
        self.a_prev = a[:3].copy()
        qdd = np.linalg.solve(arm.J, a - arm.Jdot_qd)
        return arm.M @ qdd + arm.bias - arm.J_ft.T @ wrench


class AdmittanceController(OSCController):
    """Admittance control on the computed-torque inner loop of :class:`OSCController`
    (module docstring, (c)); axes not set by :meth:`set_admittance` behave as in
    :class:`OSCController` (held unless set otherwise).

    **Arguments:** as :class:`OSCController`.
    """

    kind = "admittance"
    #: Inner-loop tracking gains (1/s^2, 1/s): critically damped at 50 rad/s.
    TRACK_KP, TRACK_KD = 2500.0, 100.0

    def __init__(self, x0, R0, **kw):
        super().__init__(x0, R0, **kw)
        self.admit = np.zeros(3, dtype=bool)
        self.x_c = self.x0.copy()     # the virtual (commanded) position, world frame
        self.v_c = np.zeros(3)
        self.F_f = np.zeros(3)        # the filtered force
        self._alpha = np.ones(3)
        self._phi = [None] * 3

    def set_admittance(self, axis: int, *, M_d, D_d, K_d, tau_f, x_r=0.0, F_f0=0.0):
        """Make `axis` an admittance axis (docs/model.md §7.2).

        **Arguments:**

        - `axis`: 0, 1 or 2 (world x, y, z).
        - `M_d` (kg, > 0), `D_d` (N s/m, >= 0), `K_d` (N/m, >= 0): the virtual mass,
          damping and stiffness; `tau_f` (s, >= 0): the filter's time constant (0: none).
        - `x_r`: the virtual spring's reference x_Rr as an offset from the home position (m).
        - `F_f0`: the filter's initial state (N), e.g. the force of an equilibrium start.

        The virtual state starts at the home position, at rest.
        """
        M, D, K, tau = (float(v) for v in (M_d, D_d, K_d, tau_f))
        for name, v, lo in (("M_d", M, 0.0), ("D_d", D, -1e-300), ("K_d", K, -1e-300),
                            ("tau_f", tau, -1e-300)):
            if not np.isfinite(v) or v <= lo:
                raise InputError(name, f"must be {'> 0' if lo == 0 else '>= 0'} and finite, "
                                       f"got {v}")
        import scipy.linalg

        h = self.dt
        # z = (x_c - x_Rr, v_c, F_f, f) with f held over the tick: z(t + h) = Phi z(t).
        Z = np.zeros((4, 4))
        Z[0, 1] = 1.0
        Z[1, :2] = -K / M, -D / M
        if tau > 0:
            Z[1, 2] = 1.0 / M
            Z[2, 2:] = -1.0 / tau, 1.0 / tau
        else:  # F_f is f itself
            Z[1, 3] = 1.0 / M
        self._phi[axis] = scipy.linalg.expm(Z * h)
        self._alpha[axis] = -np.expm1(-h / tau) if tau > 0 else 1.0
        self.set_axis(axis, x_r=x_r, v_r=0.0)
        self.x_c[axis] = self.x0[axis]
        self.v_c[axis] = 0.0
        self.F_f[axis] = float(F_f0)
        self.admit[axis] = True

    def accel(self, f_ext, t):
        a = super().accel(f_ext, t)
        arm = self.arm
        ref = self.reference(t)
        for j in np.flatnonzero(self.admit):
            z = self._phi[j] @ np.array([self.x_c[j] - ref[j], self.v_c[j], self.F_f[j],
                                         f_ext[j]])
            self.F_f[j] += self._alpha[j] * (f_ext[j] - self.F_f[j])  # = z[2] (tau_f > 0)
            a[j] = ((z[1] - self.v_c[j]) / self.dt + self.TRACK_KP * (self.x_c[j] - arm.x[j])
                    + self.TRACK_KD * (self.v_c[j] - arm.xd[j]))
            self.x_c[j], self.v_c[j] = ref[j] + z[0], z[1]
        return a


class VelocityController(_Cartesian):
    """The speed-control law of the UR5 experiments (Z23 eq. 33; module doc).

    :meth:`qdot` returns the joint velocity command of one tick.
    """

    kind = "velocity"

    def __init__(self, x0, R0, **kw):
        super().__init__(x0, R0, **kw)
        self.K_Rp[:] = VEL_HOLD
        self.K_Rd[:] = 0.0
        #: orientation: u_rot = rot_hold e_R + rot_Kf m (m the tared sensor torque), so
        #: that alpha, beta can yield to torque during an insertion (Z23 eq. 35).
        self.rot_hold = np.full(3, VEL_HOLD)
        self.rot_Kf = np.zeros(3)

    def cart_velocity(self, f_ext, t, torque=None):
        arm = self.arm
        u = np.empty(6)
        # The one definition of the law, shared with the sampled-data certificates.
        u[:3] = velocity_command(self.K_Rp, self.K_Rf, self.K_Rd, arm.x, self.reference(t),
                                 arm.xd, f_ext[:3])
        u[3:] = self.rot_hold * orientation_error(arm.R, self.R0)
        if torque is not None:
            u[3:] += self.rot_Kf * torque
        return u

    def qdot(self, q, qd, f_ext, t, torque=None) -> np.ndarray:
        arm = self.arm
        arm.update(q, qd, need_dynamics=False)
        # No tool-inertia compensation: the servo settles within a fraction of a tick, so
        # the tool is at constant velocity when the sensor is read.
        self.f_used = f_ext[:3].copy()
        return np.linalg.solve(arm.J, self.cart_velocity(self.f_used, t, torque))


# -- the simulation loop shared by point validation and the assembly workflows -----------
#
# One Ur5Rig holds the physics model (the true UR5 plus any environment), a controller,
# the force sensor and a callback for the forces that "the world" applies to the tool (the
# simulated hand, an analytic environment). Per physics step (0.5 ms): mj_step1
# (positions, velocities), the callback's force applied at the tcp, on control ticks the
# controller reads the sensor and sets the actuators (zero-order hold until the next
# tick), mj_step2 (forces, sensors, integration). The sensor value a tick uses is the
# one of the previous physics step (0.5 ms old).

def check_controller(controller: str) -> str:
    if controller not in CONTROLLERS:
        raise InputError("controller", f"unknown controller '{controller}'; choose one of "
                                       f"{', '.join(CONTROLLERS)}")
    return controller


class Ur5Rig:
    """A UR5 in MuJoCo with a controller, a force sensor and external tool forces.

    **Arguments:**

    - `controller`: ``"osc"``, ``"velocity"`` or ``"admittance"`` (:mod:`._controllers`;
      the admittance axes are set with :meth:`AdmittanceController.set_admittance`).
    - `rate`: control rate (Hz), dividing 2000.
    - `mass_scale`: mass error of the controller's model (1: exact).
    - `noise_std`, `bias`, `seed`: sensor noise (N), bias (N) and noise seed.
    - `q0`: initial joint angles (default :data:`._ur5.HOME_Q`).
    - `mjcf`: keyword arguments of :func:`._ur5.ur5_mjcf` for the physics model
      (environment, payload, grasp), e.g. ``tool_mass``.
    - `robot`: ``"ur5-light"`` (default, :mod:`._ur5`) or ``"ur5-description"`` (the
      community URDF, :mod:`._ur5_description`); plant and controller model alike.
    """

    def __init__(self, controller: str = "osc", *, rate: int = 1000, mass_scale: float = 1.0,
                 noise_std: float = 0.0, bias=0.0, seed: int = 0, q0=HOME_Q,
                 mjcf: dict | None = None, robot: str = "ur5-light"):
        check_controller(controller)
        self.robot = check_robot(robot)
        self.rate = check_rate(rate)
        if not np.isfinite(mass_scale) or mass_scale <= 0:
            raise InputError("mass_scale", f"must be a positive number, got {mass_scale}")
        mjcf = dict(mjcf or {})
        tool_length = mjcf.get("tool_length", 0.1)
        grav = mass_scale if controller == "velocity" else 0.0
        self.m, self.d, self.ids = build_robot(robot, q0, gravcomp=grav, **mjcf)
        self.xml = robot_xml(robot, gravcomp=grav, **mjcf)
        set_servo_gains(self.m, self.ids, controller == "velocity")
        self.sensor = ForceSensor(self.ids, noise_std=noise_std, bias=bias, seed=seed)
        x0 = self.d.site_xpos[self.ids.tcp_site].copy()
        R0 = self.d.site_xmat[self.ids.tcp_site].reshape(3, 3).copy()
        cls = {"osc": OSCController, "velocity": VelocityController,
               "admittance": AdmittanceController}[controller]
        self.ctrl = cls(x0, R0, mass_scale=mass_scale, rate=self.rate, tool_length=tool_length,
                        tool_mass=mjcf.get("tool_mass", 0.05) * mass_scale, robot=robot)
        self.controller = controller
        self.n_sub = round(1.0 / (TIMESTEP * self.rate))
        self.t = 0.0
        self.k = 0
        self._vel = np.zeros(6)
        self.wrench = np.zeros(6)
        self.f_ext = np.zeros(3)
        self.w_ext = np.zeros(6)
        self.tare()
        self.wall_time = 0.0

    # -- state ------------------------------------------------------------------------
    @property
    def q(self):
        return self.d.qpos[self.ids.qpos]

    @property
    def qd(self):
        return self.d.qvel[self.ids.dof]

    def tcp(self):
        """Position and linear velocity of the tcp (world), valid after ``mj_step1``."""
        mujoco.mj_objectVelocity(self.m, self.d, mujoco.mjtObj.mjOBJ_SITE, self.ids.tcp_site,
                                 self._vel, 0)
        return self.d.site_xpos[self.ids.tcp_site].copy(), self._vel[3:].copy()

    def static_wrench(self) -> np.ndarray:
        """The sensor's wrench with the robot held still (``mj_inverse``, qacc = 0)."""
        d = self.d
        qacc = d.qacc.copy()
        d.qacc[:] = 0.0
        mujoco.mj_inverse(self.m, d)
        w = self.sensor.raw(d)
        d.qacc[:] = qacc
        return w

    def _static_sensordata(self) -> np.ndarray:
        d = self.d
        qacc = d.qacc.copy()
        d.qacc[:] = 0.0
        mujoco.mj_inverse(self.m, d)
        d.qacc[:] = qacc
        return d.sensordata.copy()

    def tare(self) -> None:
        """Tare the sensor at the current pose, at rest (Z23 eq. 34)."""
        self.sensor.tare(self.d, self.static_wrench())

    # -- stepping ---------------------------------------------------------------------
    def run(self, duration: float, external: Callable | None = None,
            on_tick: Callable | None = None) -> None:
        """Advance by `duration` seconds.

        `external(rig, x_tcp, v_tcp)` returns the world force (3,) on the tool at the tcp
        and may advance its own state (it is called once per physics step, after which
        the step has length :data:`._ur5.TIMESTEP`); `on_tick(rig)` is called on each
        control tick after the controller ran (for logging or switching). Returning True
        from `on_tick` stops the run.
        """
        m, d, ids, ctrl = self.m, self.d, self.ids, self.ctrl
        n = int(round(duration / TIMESTEP))
        start = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step1(m, d)
            x, v = self.tcp()
            if external is not None:
                apply_tool_force(m, d, ids, external(self, x, v))
            stop = False
            if self.k % self.n_sub == 0:
                if self.k == 0:
                    # No step has produced sensor data yet: the held-still reading with
                    # the external force just applied.
                    d.sensordata[:] = self._static_sensordata()
                self.wrench = self.sensor.read(d)
                self.w_ext = self.sensor.external(self.wrench)
                self.f_ext = self.w_ext[:3]
                if self.controller != "velocity":  # osc, admittance: computed torque
                    tau = ctrl.torque(self.q, self.qd, self.wrench, self.f_ext, self.t)
                    d.ctrl[ids.motors] = tau
                else:
                    d.ctrl[ids.servos] = ctrl.qdot(self.q, self.qd, self.f_ext, self.t,
                                                   self.w_ext[3:])
                    d.ctrl[ids.motors] = 0.0
                self.f_ext = ctrl.f_used
                if on_tick is not None:
                    stop = bool(on_tick(self))
            mujoco.mj_step2(m, d)
            self.t += TIMESTEP
            self.k += 1
            if stop or not np.all(np.isfinite(d.qpos)):
                break
        self.wall_time += time.perf_counter() - start

    def joint_torque(self) -> np.ndarray:
        """Total actuator torque per joint at the last step (N m)."""
        return self.d.qfrc_actuator[self.ids.dof].copy()
