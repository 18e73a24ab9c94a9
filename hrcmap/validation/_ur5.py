"""A UR5 as MJCF generated in code from its public DH parameters (model.md §4).

No model file is downloaded: the kinematics are the standard (distal) DH table of the
UR5, the link masses are the published ones, and the inertias are those of solid
cylinders along each DH segment (a "sensible" stand-in for the CAD inertias, which are not
public in a form this project can ship). Choices, all stated here and in the README:

- **Kinematics.** T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i), d = (0.089159, 0, 0, 0.10915,
  0.09465, 0.0823) m, a = (0, -0.425, -0.39225, 0, 0, 0) m, alpha = (pi/2, 0, 0, pi/2,
  -pi/2, 0). Body i carries joint i about its local z; its child sits at (a_i, 0, d_i)
  rotated by Rx(alpha_i). The flange site ``ft`` is DH frame 6 exactly.
- **Inertia.** Link i: mass m_i (3.7, 8.393, 2.275, 1.219, 1.219, 0.1879 kg) as a solid
  cylinder of radius r_i (0.06, 0.054, 0.045, 0.04, 0.04, 0.032 m) from the joint to the
  next frame, centre of mass at the segment's midpoint. Joint armature (reflected rotor
  inertia) 0.1 kg m^2 on joints 1-3 and 0.05 kg m^2 on joints 4-6.
- **Torque limits.** 150 N m (joints 1-3) and 28 N m (joints 4-6), the UR5's rated
  maxima, enforced on the total actuator force of each joint (``actuatorfrcrange``).
- **Actuators.** A torque motor per joint (operational-space control) and an implicit
  velocity servo per joint (``kv`` = 3000, 3000, 1500, 150, 150, 150 N m s/rad), whose gain
  is zeroed when the torque controller runs (:func:`set_servo_gains`).
- **Tool.** A body ``tool`` welded to the flange: a force-torque sensor at the flange
  (site ``ft``; MuJoCo's ``force``/``torque`` sensors, which read the wrench the tool
  subtree exerts through the flange), a capsule handle of mass ``tool_mass`` (default
  0.05 kg) and the tool-centre point ``tcp`` at ``tool_length`` (0.1 m) along the flange z.
- **Simulation.** Timestep 0.5 ms, ``implicitfast`` integrator, elliptic friction cones.
  Robot links do not collide (capsules are for looks and rendering); tool and payload
  geoms collide with environment geoms only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = [
    "DH_D",
    "DH_A",
    "DH_ALPHA",
    "LINK_MASSES",
    "LINK_RADII",
    "TORQUE_LIMITS",
    "SERVO_KV",
    "HOME_Q",
    "TIMESTEP",
    "dh_fk",
    "ur5_mjcf",
    "build_ur5",
    "Ur5Ids",
    "set_servo_gains",
    "scene_mjcf",
    "tool_body_mjcf",
]

DH_D = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)
DH_A = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)
DH_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
LINK_MASSES = (3.7, 8.393, 2.275, 1.219, 1.219, 0.1879)
LINK_RADII = (0.06, 0.054, 0.045, 0.04, 0.04, 0.032)
ARMATURE = (0.1, 0.1, 0.1, 0.05, 0.05, 0.05)
TORQUE_LIMITS = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
SERVO_KV = (30000.0, 30000.0, 15000.0, 1500.0, 1500.0, 1500.0)
#: Home pose: the tool points down, in front of the base, well away from singularities.
HOME_Q = (0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0)
TIMESTEP = 0.0005


def dh_fk(q) -> np.ndarray:
    """Flange pose (4x4 homogeneous) of the UR5 by its DH table (model.md §4).

    **Arguments:**

    - `q`: the six joint angles (rad), any sequence of length 6 (e.g. :data:`HOME_Q`);
      frames are chained as T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i) with the table of
      the module docstring.

    **Returns:** the 4x4 homogeneous transform of DH frame 6 (the flange site ``ft``) in
    the base frame, translation in m.
    """
    T = np.eye(4)
    for i in range(6):
        c, s = math.cos(q[i]), math.sin(q[i])
        ca, sa = math.cos(DH_ALPHA[i]), math.sin(DH_ALPHA[i])
        A = np.array([[c, -s * ca, s * sa, DH_A[i] * c],
                      [s, c * ca, -c * sa, DH_A[i] * s],
                      [0.0, sa, ca, DH_D[i]],
                      [0.0, 0.0, 0.0, 1.0]])
        T = T @ A
    return T


def _cyl_inertia(m: float, r: float, L: float, along: str) -> tuple[float, float, float]:
    """Principal inertia of a solid cylinder (mass m, radius r, length L) about its centre."""
    axial = 0.5 * m * r * r
    trans = m * (3.0 * r * r + L * L) / 12.0
    return {"x": (axial, trans, trans), "z": (trans, trans, axial)}[along]


def _f(v) -> str:
    return " ".join(f"{float(x):.17g}" for x in np.atleast_1d(v))


def ur5_mjcf(*, mass_scale: float = 1.0, tool_mass: float = 0.05, tool_length: float = 0.1,
             tool_geom: str | None = None, worldbody_extra: str = "", tool_extra: str = "",
             equality_extra: str = "", gravcomp: float = 0.0, timestep: float = TIMESTEP,
             option_extra: str = "") -> str:
    """MJCF text of the UR5 (see the module docstring for every choice).

    **Arguments:**

    - `mass_scale`: multiplies every link mass and inertia (a deliberately wrong model for
      a controller; 1 is the truth).
    - `tool_mass`: mass of the tool beyond the force sensor (0 gives a massless tool, as
      the controller's model sees it).
    - `tool_length`: distance flange -> ``tcp`` along the flange z axis (m).
    - `tool_geom`: MJCF of the tool's collision geom(s); default a capsule handle that
      does not collide.
    - `worldbody_extra`, `tool_extra`, `equality_extra`: MJCF spliced into the world body,
      the tool body and an ``<equality>`` block (environments, payloads, grasps).
    - `gravcomp`: MuJoCo ``gravcomp`` of the robot's bodies (the velocity servo's gravity
      compensation; ``mass_scale`` here makes it wrong on purpose).
    - `timestep`: physics timestep (s).
    - `option_extra`: MJCF spliced inside the ``<option>`` element (e.g. a ``<flag .../>``
      child); default none.

    **Returns:** the MJCF string.
    """
    bodies_open, bodies_close = [], []
    for i in range(6):
        a, d, al = DH_A[i], DH_D[i], DH_ALPHA[i]
        along = "x" if abs(a) > abs(d) else "z"
        L = abs(a) if along == "x" else abs(d)
        m = LINK_MASSES[i] * mass_scale
        r = LINK_RADII[i]
        inertia = np.array(_cyl_inertia(LINK_MASSES[i], r, L, along)) * mass_scale
        com = (a / 2.0, 0.0, d / 2.0)
        lo, hi = -TORQUE_LIMITS[i], TORQUE_LIMITS[i]
        bodies_open.append(
            f'<body name="link{i + 1}" gravcomp="{gravcomp:.17g}">'
            f'<joint name="j{i + 1}" type="hinge" axis="0 0 1" range="-6.2832 6.2832" '
            f'armature="{ARMATURE[i]}" actuatorfrclimited="true" '
            f'actuatorfrcrange="{lo} {hi}"/>'
            f'<inertial pos="{_f(com)}" mass="{m:.17g}" diaginertia="{_f(inertia)}"/>'
            f'<geom type="capsule" fromto="0 0 0 {_f((a, 0.0, d))}" size="{r}" '
            f'contype="0" conaffinity="0" rgba="0.6 0.65 0.7 1"/>'
        )
        quat = (math.cos(al / 2), math.sin(al / 2), 0.0, 0.0)
        # The next body (or the tool) sits at DH frame i: translate (a, 0, d), rotate Rx(al).
        bodies_open.append(f'<frame pos="{_f((a, 0.0, d))}" quat="{_f(quat)}">')
        bodies_close.append("</frame></body>")
    chain = "".join(bodies_open) + tool_body_mjcf(tool_mass, tool_length, tool_geom, tool_extra)
    chain += "".join(reversed(bodies_close))
    return scene_mjcf(chain, worldbody_extra=worldbody_extra, equality_extra=equality_extra,
                      timestep=timestep, option_extra=option_extra)


def tool_body_mjcf(tool_mass: float = 0.05, tool_length: float = 0.1,
                   tool_geom: str | None = None, tool_extra: str = "") -> str:
    """MJCF of the body ``tool`` welded to the flange (module docstring, "Tool").

    Shared by both robots (:mod:`._ur5_description` attaches it at ``tool0``).

    **Arguments:**

    - `tool_mass`: mass beyond the force sensor (kg); 0 gives no inertial (massless).
    - `tool_length`: distance flange -> ``tcp`` along the flange z axis (m).
    - `tool_geom`: MJCF of the tool's geom(s); default a capsule handle that does not
      collide.
    - `tool_extra`: more MJCF inside the tool body.

    **Returns:** the ``<body name="tool">`` element as text.
    """
    if tool_geom is None:
        tool_geom = (f'<geom name="handle" type="capsule" fromto="0 0 0.01 0 0 {tool_length}" '
                     f'size="0.02" contype="0" conaffinity="0" rgba="0.9 0.5 0.1 1"/>')
    tool_inertial = (f'<inertial pos="0 0 {tool_length / 2}" mass="{tool_mass:.17g}" '
                     f'diaginertia="{_f(np.array([1.0, 1.0, 0.2]) * 1e-4 * tool_mass / 0.05)}"/>'
                     if tool_mass > 0 else "")
    return (f'<body name="tool">{tool_inertial}'
            f'<site name="ft" pos="0 0 0" size="0.01"/>'
            f'<site name="tcp" pos="0 0 {tool_length}" size="0.01" rgba="1 0 0 1"/>'
            f'{tool_geom}{tool_extra}</body>')


def scene_mjcf(chain: str, *, worldbody_extra: str = "", equality_extra: str = "",
               timestep: float = TIMESTEP, option_extra: str = "") -> str:
    """The MJCF document around a robot: options, floor, actuators and the flange sensor.

    Both robots share it (module docstring, "Actuators", "Tool", "Simulation"): a torque
    motor ``m1..m6`` and a velocity servo ``v1..v6`` per joint ``j1..j6``, the
    ``ft_force``/``ft_torque`` sensors at site ``ft``.

    **Arguments:**

    - `chain`: MJCF placed in the world body: the robot's bodies, or a ``<frame>`` the
      robot is attached to (:mod:`._ur5_description`).
    - `worldbody_extra`, `equality_extra`: environment MJCF and an ``<equality>`` block.
    - `timestep`: physics timestep (s).
    - `option_extra`: MJCF inside ``<option>``.

    **Returns:** the MJCF string.
    """
    motors = "".join(f'<motor name="m{i + 1}" joint="j{i + 1}" gear="1"/>' for i in range(6))
    servos = "".join(f'<velocity name="v{i + 1}" joint="j{i + 1}" kv="{SERVO_KV[i]}"/>'
                     for i in range(6))
    eq = f"<equality>{equality_extra}</equality>" if equality_extra else ""
    return f"""<mujoco model="ur5_hrcmap">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{timestep:.17g}" integrator="implicitfast" cone="elliptic"
          gravity="0 0 -9.81">{option_extra}</option>
  <visual><global offwidth="640" offheight="480"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".2 .3 .4" rgb2=".3 .4 .5"
             width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" pos="0 0 -0.3" material="grid"
          contype="0" conaffinity="0"/>
    <geom name="pedestal" type="cylinder" size="0.07 0.15" pos="0 0 -0.15"
          contype="0" conaffinity="0" rgba="0.3 0.3 0.3 1"/>
    {chain}
    {worldbody_extra}
  </worldbody>
  {eq}
  <actuator>{motors}{servos}</actuator>
  <sensor>
    <force name="ft_force" site="ft"/>
    <torque name="ft_torque" site="ft"/>
  </sensor>
</mujoco>
"""


@dataclass(frozen=True)
class Ur5Ids:
    """Indices into a compiled UR5 model: the robot's dofs come first in qpos/qvel."""

    qpos: np.ndarray
    dof: np.ndarray
    motors: np.ndarray
    servos: np.ndarray
    tool_body: int
    ft_site: int
    tcp_site: int
    force_adr: int
    torque_adr: int

    @classmethod
    def of(cls, m: mujoco.MjModel) -> Ur5Ids:
        jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"j{i + 1}") for i in range(6)]
        act = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n)  # noqa: E731
        sens = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, n)  # noqa: E731
        return cls(
            qpos=np.array([m.jnt_qposadr[j] for j in jid]),
            dof=np.array([m.jnt_dofadr[j] for j in jid]),
            motors=np.array([act(f"m{i + 1}") for i in range(6)]),
            servos=np.array([act(f"v{i + 1}") for i in range(6)]),
            tool_body=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "tool"),
            ft_site=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ft"),
            tcp_site=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp"),
            force_adr=int(m.sensor_adr[sens("ft_force")]),
            torque_adr=int(m.sensor_adr[sens("ft_torque")]),
        )


def set_servo_gains(m: mujoco.MjModel, ids: Ur5Ids, on: bool) -> None:
    """Switch the joint velocity servos on (gains :data:`SERVO_KV`) or off (pure torque)."""
    for i, a in enumerate(ids.servos):
        kv = SERVO_KV[i] if on else 0.0
        m.actuator_gainprm[a, 0] = kv
        m.actuator_biasprm[a, 2] = -kv


def build_ur5(q0=HOME_Q, **kwargs) -> tuple[mujoco.MjModel, mujoco.MjData, Ur5Ids]:
    """Compile :func:`ur5_mjcf` (keyword arguments passed on) and set the pose `q0`.

    **Arguments:**

    - `q0`: initial joint angles (rad), length 6; default :data:`HOME_Q` (tool pointing
      down in front of the base).
    - `**kwargs`: passed to :func:`ur5_mjcf` (``mass_scale``, ``tool_mass``, environment
      MJCF, ...).

    **Returns:** ``(model, data, ids)`` with kinematics computed (``mj_forward``).
    """
    m = mujoco.MjModel.from_xml_string(ur5_mjcf(**kwargs))
    d = mujoco.MjData(m)
    ids = Ur5Ids.of(m)
    d.qpos[ids.qpos] = q0
    mujoco.mj_forward(m, d)
    return m, d, ids
