"""Validation of the reduced model on a simulated UR5 in MuJoCo (model.md §1.6, §4).

Public API:

- :func:`ur5_mjcf`, :func:`build_ur5`, :func:`dh_fk`: the UR5 generated from its DH table
  (``ur5-light``).
- :func:`build_robot`, :data:`ROBOTS`, :func:`default_robot`: either robot by name; the
  community UR5 (``ur5-description``, the ``ur5`` extra) is
  :func:`._ur5_description.build_description`, its URDF :func:`urdf_path`.
- :class:`OSCController`, :class:`VelocityController`, :class:`Ur5Rig`: the two controllers
  (Z23 eq. 2 by computed torque; the speed-control law of model.md §1.6) and the loop.
- :class:`SimHand`, :class:`ForceSensor`: the human arm of eq. 3 and the flange sensor.
- :func:`wall_mjcf`, :func:`peg_hole_mjcf`, :data:`CONTACT`: environments with contact.
- :func:`validate_point`, :func:`validate_run`, :func:`load_run`, :func:`run_config`,
  :func:`point_params`, :func:`pick_points`, :func:`velocity_chatter`: point validation
  (``hrcmap validate``); :func:`capture_mujoco_warnings`: MuJoCo's warnings collected
  instead of written to ``MUJOCO_LOG.TXT`` in the current directory.
- :func:`run_assembly`: the two UR5 assembly experiments (``hrcmap validate --example``).

Requires ``mujoco>=4.0.1`` (the ``mujoco`` extra).
"""

from ._assembly import EXAMPLES, beam_insertion, pin_press, run_assembly
from ._controllers import (
    OSCController,
    Ur5Rig,
    VelocityController,
    axis_gains,
    velocity_law_matrices,
)
from ._environment import CONTACT, peg_hole_mjcf, wall_mjcf
from ._hand import ForceSensor, SimHand
from ._ur5 import HOME_Q, build_ur5, dh_fk, ur5_mjcf
from ._ur5_description import ROBOTS, build_robot, default_robot, urdf_path
from ._validate import (
    TOLERANCES,
    capture_mujoco_warnings,
    fit_growth,
    load_run,
    parse_points,
    pick_points,
    point_params,
    run_config,
    simulate_mujoco,
    simulate_reduced,
    validate_point,
    validate_run,
    velocity_chatter,
)

__all__ = [
    "EXAMPLES",
    "beam_insertion",
    "pin_press",
    "run_assembly",
    "OSCController",
    "Ur5Rig",
    "VelocityController",
    "axis_gains",
    "velocity_law_matrices",
    "CONTACT",
    "peg_hole_mjcf",
    "wall_mjcf",
    "ForceSensor",
    "SimHand",
    "HOME_Q",
    "build_ur5",
    "dh_fk",
    "ur5_mjcf",
    "ROBOTS",
    "build_robot",
    "default_robot",
    "urdf_path",
    "TOLERANCES",
    "capture_mujoco_warnings",
    "fit_growth",
    "load_run",
    "parse_points",
    "pick_points",
    "point_params",
    "run_config",
    "simulate_mujoco",
    "simulate_reduced",
    "validate_point",
    "validate_run",
    "velocity_chatter",
]
