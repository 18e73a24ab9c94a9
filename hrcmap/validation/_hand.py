"""The simulated human hand and the force-torque sensor reading (Z23 eq. 3, model.md §1 and §1.4).

The hand is the human-arm model of Z23 eq. 3, integrated alongside MuJoCo with the
physics timestep,

    x_H'' = -K_Hp (x_H - x_Hr(t)) - K_Hd x_H' + K_Hf F,     x_Hr(t) = x_Hr + v_Hr t,

with x_H measured opposite to the robot's axis, and coupled to the tool-centre point by
the interaction spring of model.md §1,

    F = -K_HR (x_R + x_H) - b_HR (x_R' + x_H'),

the force on the robot along the axis (the same F acts on the hand in its own
coordinate). ``b_HR`` (default 0, so the reduced model is matched exactly) is the
damping of the hand's grip: it puts the hand's damping into a velocity-commanded loop,
where it makes the sampled law chatter (model.md §1.6; see :mod:`._controllers`).

The force is applied to the tool at the ``tcp`` site (MuJoCo ``xfrc_applied``, with the
moment of the offset from the tool's centre of mass) and reaches the controller only
through the force-torque sensor at the flange, :class:`ForceSensor`, with optional
Gaussian noise and a constant bias. The hand is integrated with a semi-implicit Euler
step (damping implicit), accurate to O(dt) = 0.5 ms.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..sim._coupled import coupling_force
from ..sim._params import CoupledParams
from ._ur5 import Ur5Ids

__all__ = ["SimHand", "ForceSensor", "apply_tool_force"]


class SimHand:
    """The human arm of Z23 eq. 3 coupled to the robot's tool along one axis.

    **Arguments:**

    - `p`: model parameters (K_Hp, K_Hd, K_Hf, K_HR, x_Hr, v_Hr are used).
    - `b_HR`: damping of the hand-tool coupling (N s/m, default 0).
    - `x_H0`, `v_H0`: initial state of the hand (m, m/s).
    - `attached`: False detaches the hand (F = 0), for hold tests.
    """

    def __init__(self, p: CoupledParams, *, b_HR: float = 0.0, x_H0: float = 0.0,
                 v_H0: float = 0.0, attached: bool = True):
        g = {k: float(np.asarray(v)) for k, v in p.as_dict().items()}
        self.K_Hp, self.K_Hd, self.K_Hf = g["K_Hp"], g["K_Hd"], g["K_Hf"]
        self.K_HR, self.x_Hr, self.v_Hr = g["K_HR"], g["x_Hr"], g["v_Hr"]
        self.b_HR = float(b_HR)
        self.x_H, self.v_H = float(x_H0), float(v_H0)
        self.attached = attached

    def force(self, x_R: float, v_R: float) -> float:
        """Force on the robot along its axis: model.md §1's F = -K_HR (x_R + x_H), plus grip
        damping -b_HR (v_R + v_H)."""
        if not self.attached:
            return 0.0
        return float(coupling_force(x_R, self.x_H, self.K_HR)) - self.b_HR * (v_R + self.v_H)

    def step(self, dt: float, t: float, x_R: float, v_R: float) -> None:
        """Advance Z23 eq. 3 by `dt` with the robot at (x_R, v_R) over the step.

        Semi-implicit Euler: the hand's damping K_Hd and the grip damping b_HR act on the
        new velocity (stable for any b_HR), the springs on the old position.
        """
        if not self.attached:
            return
        x_Hr = self.x_Hr + self.v_Hr * t
        F_old = -self.K_HR * (x_R + self.x_H) - self.b_HR * v_R
        acc = -self.K_Hp * (self.x_H - x_Hr) + self.K_Hf * F_old
        self.v_H = (self.v_H + dt * acc) / (1.0 + dt * (self.K_Hd + self.K_Hf * self.b_HR))
        self.x_H += dt * self.v_H


def apply_tool_force(m: mujoco.MjModel, d: mujoco.MjData, ids: Ur5Ids, force,
                     point=None) -> None:
    """Apply a world-frame force at `point` (default the ``tcp`` site) on the tool body.

    Uses ``xfrc_applied`` (which MuJoCo's force sensor sees, unlike ``qfrc_applied``): the
    force acts at the body's centre of mass, so the moment of the offset is added.
    """
    f = np.asarray(force, dtype=float)
    pt = d.site_xpos[ids.tcp_site] if point is None else np.asarray(point, dtype=float)
    r = pt - d.xipos[ids.tool_body]
    d.xfrc_applied[ids.tool_body, :3] = f
    d.xfrc_applied[ids.tool_body, 3:] = np.cross(r, f)


class ForceSensor:
    """The flange force-torque sensor as the controller sees it.

    MuJoCo's ``force``/``torque`` sensors report, in the site frame, the wrench the arm
    exerts on the tool subtree; :meth:`raw` returns its negative in world coordinates,
    i.e. the wrench the tool (with whatever the hand, the environment and a payload do to
    it) exerts on the arm at the flange. :meth:`read` adds the bias and noise, and
    :meth:`external` subtracts the tare taken by :meth:`tare` (Z23 eq. 34: the force
    measured when a workpiece was picked up is removed).

    **Arguments:**

    - `noise_std`: standard deviation of white Gaussian noise on each force component (N);
      torques get `noise_std` times 0.1 m.
    - `bias`: constant force bias (N, 3-vector or scalar on every axis).
    - `seed`: seed of the noise generator.
    """

    def __init__(self, ids: Ur5Ids, *, noise_std: float = 0.0, bias=0.0, seed: int = 0):
        self.ids = ids
        self.noise_std = float(noise_std)
        self.bias = np.broadcast_to(np.asarray(bias, dtype=float), (3,)).copy()
        self.rng = np.random.default_rng(seed)
        self.tare_wrench = np.zeros(6)

    def raw(self, d: mujoco.MjData) -> np.ndarray:
        """Noise-free wrench [f, m] on the arm at the flange, world frame (N, N m)."""
        R = d.site_xmat[self.ids.ft_site].reshape(3, 3)
        f = d.sensordata[self.ids.force_adr:self.ids.force_adr + 3]
        tq = d.sensordata[self.ids.torque_adr:self.ids.torque_adr + 3]
        return -np.concatenate([R @ f, R @ tq])

    def read(self, d: mujoco.MjData) -> np.ndarray:
        """What the controller measures: :meth:`raw` plus bias plus noise."""
        w = self.raw(d)
        w[:3] += self.bias
        if self.noise_std > 0:
            w[:3] += self.rng.normal(0.0, self.noise_std, 3)
            w[3:] += self.rng.normal(0.0, 0.1 * self.noise_std, 3)
        return w

    def tare(self, d: mujoco.MjData, wrench=None) -> None:
        """Store the current wrench (or `wrench`) as the offset to subtract (Z23 eq. 34).

        The tare is the noise-free :meth:`raw` wrench (a real tare averages many samples)
        and excludes ``bias``: the bias models an offset that appears after the tare
        (drift, a miscalibration) and that the controller therefore does not remove.
        """
        self.tare_wrench = self.raw(d) if wrench is None else np.asarray(wrench, float)

    def external(self, wrench: np.ndarray) -> np.ndarray:
        """A reading minus the tare: the estimated external wrench."""
        return wrench - self.tare_wrench
