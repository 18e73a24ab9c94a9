"""The community UR5: ROS-Industrial ``ur_description`` from ``example-robot-data`` in MuJoCo.

The second robot of the validation (model.md §4), beside hrcmap's own DH model
(:mod:`._ur5`, ``ur5-light``). Nothing is downloaded at run time: the URDF and its
collision meshes come from the installed PyPI package ``example-robot-data`` (the ``ur5``
extra, ``pip install 'hrcmap[ur5]'``), file ``robots/ur_description/urdf/ur5_robot.urdf``
under its ``cmeel.prefix/share/example-robot-data`` data folder. Choices, all stated
here and in the README:

- **Import.** The URDF is compiled by MuJoCo's own URDF import (``mujoco.MjSpec``) at run
  time; its ``<visual>`` elements (COLLADA meshes, which MuJoCo cannot read) are dropped,
  its collision STL meshes are kept (as convex hulls, MuJoCo's collision model of a mesh).
  Kinematics and the inertial parameters (masses, centres of mass, inertia tensors) are
  the URDF's, unchanged; joint limits are the URDF's (elbow +-pi, the others +-2 pi);
  torque limits are its ``effort`` (150 N m joints 1-3, 28 N m joints 4-6), enforced on
  the total actuator force of each joint, as for ``ur5-light``.
- **Frames.** ``base_link`` is placed rotated by pi about z, so that the URDF's ``base``
  frame (the UR controller's base, the DH frame 0) is the world frame and ``tool0`` (the
  flange) coincides with DH frame 6 of :func:`._ur5.dh_fk`: both robots start at the same
  tool pose and share the environments, the hand and the controllers unchanged. The
  tool body of :func:`._ur5.tool_body_mjcf` (force/torque sensor site ``ft`` at the
  flange, ``tcp``) is attached at ``tool0``. Joints are renamed ``j1``..``j6`` (URDF order
  shoulder_pan ... wrist_3).
- **Added** (the URDF has none of them; the same values as ``ur5-light``): joint armature
  (reflected rotor inertia) :data:`ARMATURE`, 0.1 kg m^2 on joints 1-3 and 0.05 kg m^2 on
  4-6; joint damping :data:`DAMPING` (the URDF's is 0), 0.5 N m s/rad on joints 1-3 and
  0.1 on 4-6, which the torque controller compensates (it cancels MuJoCo's passive
  force, :class:`._controllers.ArmModel`); the torque motors and velocity servos of
  :func:`._ur5.scene_mjcf`; the flange force/torque sensor.
- **Contact.** The link meshes collide with the environment and workpieces (the tool's
  class, :data:`._environment.TOOL_CLASS`, with :data:`._environment.CONTACT`), never
  with each other; the URDF's 1 cm box on ``ee_link`` does not collide.
"""

from __future__ import annotations

import importlib.metadata
import re
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np

from .._errors import InputError
from ._environment import CONTACT
from ._ur5 import HOME_Q, TIMESTEP, Ur5Ids, build_ur5, scene_mjcf, tool_body_mjcf, ur5_mjcf

__all__ = [
    "ROBOTS",
    "ARMATURE",
    "DAMPING",
    "URDF_JOINTS",
    "EXTRA",
    "default_robot",
    "check_robot",
    "description_available",
    "description_root",
    "urdf_path",
    "description_spec",
    "build_description",
    "build_robot",
    "robot_xml",
]

ROBOTS = ("ur5-description", "ur5-light")
ARMATURE = (0.1, 0.1, 0.1, 0.05, 0.05, 0.05)
DAMPING = (0.5, 0.5, 0.5, 0.1, 0.1, 0.1)
URDF_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
               "wrist_2_joint", "wrist_3_joint")
EXTRA = ("ur5-description needs the 'ur5' extra (example-robot-data, pin): "
         "pip install 'hrcmap[ur5]'")
_SHARE = "cmeel.prefix/share/example-robot-data/robots/ur_description"
_PREFIX = "ur5description_"       # MuJoCo warns on attaching without a prefix; removed after


def description_root() -> Path:
    """The installed ``ur_description`` folder of ``example-robot-data``.

    **Returns:** the folder holding ``urdf/`` and ``meshes/``.

    **Raises:** :class:`InputError` (field ``robot``, the one line :data:`EXTRA`) when the
    package is not installed.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise InputError("robot", EXTRA) from None
    root = Path(str(dist.locate_file(_SHARE)))
    if not (root / "urdf" / "ur5_robot.urdf").is_file():
        raise InputError("robot", f"{EXTRA} (no ur5_robot.urdf under {root})")
    return root


def description_available() -> bool:
    """Whether ``example-robot-data`` is installed (:func:`description_root` succeeds)."""
    try:
        description_root()
    except InputError:
        return False
    return True


def default_robot() -> str:
    """``"ur5-description"`` where the ``ur5`` extra is installed, else ``"ur5-light"``."""
    return ROBOTS[0] if description_available() else ROBOTS[1]


def check_robot(robot: str) -> str:
    """Validate a robot name (one of :data:`ROBOTS`); the description needs its package.

    **Arguments:** `robot`: ``"ur5-description"`` or ``"ur5-light"``.

    **Returns:** `robot`. **Raises:** :class:`InputError` (field ``robot``).
    """
    if robot not in ROBOTS:
        raise InputError("robot", f"unknown robot '{robot}'; choose one of {', '.join(ROBOTS)}")
    if robot == ROBOTS[0]:
        description_root()
    return robot


def urdf_path() -> Path:
    """Path of the UR5 URDF that both MuJoCo and Pinocchio load (the tests' cross-check).

    **Returns:** ``.../ur_description/urdf/ur5_robot.urdf``.
    """
    return description_root() / "urdf" / "ur5_robot.urdf"


@lru_cache(maxsize=1)
def _urdf_text() -> str:
    """The URDF without visuals, with MuJoCo's compiler options for the import."""
    root = description_root()
    text = urdf_path().read_text(encoding="utf-8")
    text = re.sub(r"<visual>.*?</visual>", "", text, flags=re.S)
    ext = (f'<mujoco><compiler meshdir="{root / "meshes" / "ur5" / "collision"}" '
           'discardvisual="true" fusestatic="false" balanceinertia="false" '
           'strippath="true"/></mujoco>')
    return re.sub(r"(<robot [^>]*>)", lambda mt: mt.group(1) + ext, text, count=1)


def _robot_spec(mass_scale: float, gravcomp: float) -> mujoco.MjSpec:
    rob = mujoco.MjSpec.from_string(_urdf_text())
    meshdir = description_root() / "meshes" / "ur5" / "collision"
    for me in rob.meshes:          # absolute: the spec is attached into another one
        me.file = str(meshdir / Path(me.file).name)
    for i, name in enumerate(URDF_JOINTS):
        j = rob.joint(name)
        j.name = f"j{i + 1}"
        j.armature = ARMATURE[i]
        j.damping = [DAMPING[i], 0.0, 0.0]   # MuJoCo 4: linear coefficient first
    for b in rob.bodies:
        b.gravcomp = gravcomp
        if mass_scale != 1.0:
            b.mass *= mass_scale
            b.inertia = np.asarray(b.inertia) * mass_scale
            if np.any(np.asarray(b.fullinertia)):
                b.fullinertia = np.asarray(b.fullinertia) * mass_scale
    c = CONTACT
    for g in rob.geoms:
        if g.type == mujoco.mjtGeom.mjGEOM_MESH:
            g.contype, g.conaffinity = 2, 1        # _environment.TOOL_CLASS
            g.solref = c["solref"]
            g.solimp = [*c["solimp"], 0.5, 2.0]
            g.friction = c["friction"]
            g.condim = c["condim"]
            g.margin = c["margin"]
            g.rgba = [0.6, 0.65, 0.7, 1.0]
        else:
            g.contype = g.conaffinity = 0
    return rob


def description_spec(*, mass_scale: float = 1.0, tool_mass: float = 0.05,
                     tool_length: float = 0.1, tool_geom: str | None = None,
                     worldbody_extra: str = "", tool_extra: str = "", equality_extra: str = "",
                     gravcomp: float = 0.0, timestep: float = TIMESTEP,
                     option_extra: str = "") -> mujoco.MjSpec:
    """The community UR5 in hrcmap's scene, as an uncompiled ``mujoco.MjSpec``.

    The arguments are those of :func:`._ur5.ur5_mjcf` (the same tool, environment and
    scene), so that either robot is built from one set of keyword arguments.

    **Arguments:**

    - `mass_scale`: multiplies every link mass and inertia of the URDF (a wrong model).
    - `tool_mass`, `tool_length`, `tool_geom`, `tool_extra`: the tool at ``tool0``
      (:func:`._ur5.tool_body_mjcf`).
    - `worldbody_extra`, `equality_extra`: environment MJCF and equality constraints.
    - `gravcomp`: MuJoCo ``gravcomp`` of the robot's bodies.
    - `timestep`: physics timestep (s).
    - `option_extra`: MJCF inside ``<option>``.

    **Returns:** the spec (compile it with ``spec.compile()``); robot and tool elements keep
    their plain names (``j1``, ``tool``, ``ft``, ``tcp``), meshes are prefixed.
    """
    rob = _robot_spec(float(mass_scale), float(gravcomp))
    tool = mujoco.MjSpec.from_string(
        '<mujoco><compiler angle="radian" inertiafromgeom="false" autolimits="true"/>'
        f"<worldbody>{tool_body_mjcf(tool_mass, tool_length, tool_geom, tool_extra)}"
        "</worldbody></mujoco>")
    rob.body("tool0").add_frame().attach_body(tool.body("tool"), _PREFIX, "")
    # Rz(pi): the URDF's `base` frame (DH frame 0) becomes the world frame (module doc).
    chain = '<frame name="ur5_mount" quat="0 0 0 1"/>'
    scene = mujoco.MjSpec.from_string(scene_mjcf(
        chain, worldbody_extra=worldbody_extra, equality_extra=equality_extra,
        timestep=timestep, option_extra=option_extra))
    scene.frame("ur5_mount").attach_body(rob.body("base_link"), _PREFIX, "")
    for coll in (scene.bodies, scene.joints, scene.sites, scene.geoms):
        for e in coll:
            while e.name.startswith(_PREFIX):
                e.name = e.name[len(_PREFIX):]
    return scene


def build_description(q0=HOME_Q, **kwargs) -> tuple[mujoco.MjModel, mujoco.MjData, Ur5Ids]:
    """Compile :func:`description_spec` (keyword arguments passed on), set the pose `q0`.

    **Arguments:**

    - `q0`: initial joint angles (rad), length 6; default :data:`._ur5.HOME_Q`.
    - `**kwargs`: passed to :func:`description_spec`.

    **Returns:** ``(model, data, ids)`` with kinematics computed (``mj_forward``).
    """
    m = description_spec(**kwargs).compile()
    d = mujoco.MjData(m)
    ids = Ur5Ids.of(m)
    d.qpos[ids.qpos] = q0
    mujoco.mj_forward(m, d)
    return m, d, ids


def build_robot(robot: str, q0=HOME_Q, **kwargs) -> tuple[mujoco.MjModel, mujoco.MjData,
                                                           Ur5Ids]:
    """Either robot, from the same keyword arguments (:func:`._ur5.ur5_mjcf`).

    **Arguments:**

    - `robot`: ``"ur5-description"`` (:func:`build_description`) or ``"ur5-light"``
      (:func:`._ur5.build_ur5`).
    - `q0`: initial joint angles (rad).
    - `**kwargs`: the model's keyword arguments (tool, environment, gravcomp, ...).

    **Returns:** ``(model, data, ids)``.
    """
    check_robot(robot)
    if robot == ROBOTS[0]:
        return build_description(q0, **kwargs)
    return build_ur5(q0, **kwargs)


def robot_xml(robot: str, **kwargs) -> str:
    """MJCF text of either robot, for rendering (:func:`._validate.render_frame`).

    **Arguments:** `robot`: one of :data:`ROBOTS`; `**kwargs`: as :func:`build_robot`.

    **Returns:** the MJCF string (the description's written by MuJoCo from the spec, with
    6 significant digits: for pictures, not for dynamics).
    """
    check_robot(robot)
    if robot == ROBOTS[0]:
        return description_spec(**kwargs).to_xml()
    return ur5_mjcf(**kwargs)

