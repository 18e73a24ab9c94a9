"""The two UR5 experiments of Z23 section 5 (model.md §1.6) as mode-switch workflows.

Both run the speed-control law (:class:`._controllers.VelocityController`, Z23 eq. 33,
500 Hz by default) on the UR5 in MuJoCo, with a scripted human and the switching rules
of model.md §1.5 written out as the phases of a state machine. Every number below is a
choice of hrcmap's (the paper does not give them) and is stated in the README.

**Servo and payload.** The joint velocity servos are 10x softer here than for point
validation (``SERVO_SCALE``): with the stiff servo the 2 kg beam, held by a MuJoCo weld,
rings at a few hundred hertz and the sensor reads +-100 N. After the grasp the robot
carries the beam's weight by a feed-forward joint torque (a UR's payload setting); the
sensor still measures it and eq. 34 removes it from the force feedback.

**(1) Beam insertion** (:func:`beam_insertion`): a 2 kg square beam (40 x 40 x 300 mm)
stands on a table below the tool; a square hole of radial clearance ``clearance``
(default :data:`CLEARANCE`, the paper's 0.08 mm; four boxes,
:func:`._environment.peg_hole_mjcf`, 30 mm deep) with a 45 degree chamfer of width
``chamfer`` (default :data:`CHAMFER`, 2 mm) on its top edge stands 0.12 m away in x and
y. The chamfer is what real assembly uses when the position error exceeds the gap: the
error here (estimate 0.36 mm plus the servo's) is several times the 0.08 mm clearance, so
the beam lands on the bevel, whose reaction the x-y compliance turns into a motion
towards the centre. Phases:

1. ``dock`` - Mode IV in z (K_Rp = 0.2 1/s, K_Rf = -2e-4 m/(N s), reference 5 cm below):
   the human pulls up lightly (3 N) and the robot moves against the force onto the
   beam's top until the contact force reaches 15 N (force-requirement rule);
2. ``grasp`` - the gripper closes (a MuJoCo weld is activated at the current relative
   pose), Mode III in z for 0.3 s relieves the docking force;
3. ``lift`` - Mode I, 8 cm up at 4 cm/s, then 0.5 s still and the sensor is tared: the
   beam's weight is removed as the force measured after pick-up (Z23 eq. 34);
4. ``drag`` - Mode II in x, y (K_Rf = 4e-4 m/(N s)), z held; the human's hand is a
   1000 N/m spring (force capped at 60 N) to an anchor that walks to above the hole at
   2 cm/s (a pulling anchor); ends when the anchor has arrived and the tool is within
   5 mm of the spot. The admittance is low because the 2 kg beam hangs beyond the
   sensor: the sampled velocity law sees its inertia, loop gain about K_Rf m / T, and
   chatters for K_Rf above about 1e-3 m/(N s) at 500 Hz (the same effect as the hand's
   damping, model.md §1.6);
5. ``transport`` - Mode I to the *estimated* hole centre, which is off by (0.3, -0.2) mm
   (the UR5's absolute accuracy is about 0.2 mm), and down to 5 mm above the hole;
6. ``insert`` - Mode III with the insertion laws (Z23 eqs. 35-37): in x, y compliance
   (K_Rf = 1e-4 m/(N s); more chatters against the walls) with a weak restraint towards
   the estimated centre (K_Rp = 0.5 1/s); in alpha, beta the robot yields to torque
   (0.01 rad/(N m s)); in z the reference descends, z_r = z_0 - v_0 t with v_0 = 5 mm/s,
   only while |f_xy| < 2 N, |m_xy| < 0.3 N m and f_z < 3 N (otherwise it waits, and
   yields upwards in z). While the beam rests on the rim the human pushes it with 2 N
   towards the true centre (the human sees the hole). Done when the beam's bottom is 20
   mm inside the hole.

**(2) Interference-fit pin** (:func:`pin_press`): a pin on the tool above a press-fit
hole; the fit is an analytic resisting force on the tool, F = k_fit depth + c_fit
(insertion speed) with k_fit = 8000 N/m and c_fit = 200 N s/m (80 N at 1 cm depth:
friction growing with the engaged length). Mode IV in z (K_Rp = 0.1 1/s,
K_Rf = -5e-4 m/(N s), reference 5 cm below) while the human pulls up with 3 N, until the
measured force reaches 80 N (force-requirement rule), then Mode I holds the position for
1.2 s. Completed when 80 N was reached and the pin stays put (drift < 0.1 mm) over the
last second of the hold; the force then relaxes to the fit's elastic part (the human's
pull and the viscous part vanish), which is reported.

Each returns ``{"task", "completed", "time_s", "peak_force_N", "phases", ...}``; time is
simulated time; the peak force is the largest |f| the sensor measured (tared).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .._errors import InputError
from .._io import check_output_dir, write_text_atomic
from ._controllers import Ur5Rig
from ._environment import TOOL_CLASS, _contact_attrs, box_mjcf, peg_hole_mjcf
from ._ur5 import HOME_Q, dh_fk

__all__ = ["EXAMPLES", "beam_insertion", "pin_press", "run_assembly", "CLEARANCE", "CHAMFER"]

EXAMPLES = ("ur5-assembly",)
#: Radial clearance (m) of the beam's hole: the paper's 0.08 mm. With the chamfer
#: (:data:`CHAMFER`) both robots complete it in about 24 s of simulated time; with sharp
#: edges (``chamfer=0``) the light robot does not (the beam lands on the rim: the position
#: error, 0.36 mm estimate plus the servo's steady error under load, exceeds the
#: clearance, and the rim search does not recover; 0.5 mm was its smallest), see the
#: README and ``benchmarks/bench_validation.py``.
CLEARANCE = 8e-5
#: Width (m) of the 45 degree chamfer on the hole's top edge.
CHAMFER = 2e-3
BEAM_HALF = (0.02, 0.02, 0.15)
BEAM_MASS = 2.0
DRAG_SPEED = 0.02
DRAG_KRF = 4e-4
INSERT_KRF = 1e-4
SERVO_SCALE = 0.1


def _home_tcp(tool_length=0.1):
    T = dh_fk(HOME_Q)
    return T[:3, 3] + T[:3, 2] * tool_length


class _Logger:
    def __init__(self):
        self.phases = []
        self.peak = 0.0
        self.peak_by_phase = {}
        self.t = []
        self.f = []
        self.z = []

    def phase(self, t, name):
        self.phases.append((round(float(t), 4), name))


def beam_insertion(clearance: float = CLEARANCE, *, rate: int = 500, t_max: float = 60.0,
                   est_error=(3e-4, -2e-4), frame_path=None, robot: str = "ur5-light",
                   chamfer: float = CHAMFER) -> dict:
    """Pick up, drag, transport and insert the 2 kg beam (module docstring).

    The support-beam experiment of model.md §1.6 (Z23 section 5) under the
    velocity law, with the switching rules of model.md §1.5 as its phases.

    **Arguments:**

    - `clearance`: radial clearance of the square hole, the gap on each side (m);
      default :data:`CLEARANCE` (the paper's 0.08 mm).
    - `rate`: control rate (Hz), a divisor of the 2000 Hz physics rate.
    - `t_max`: simulated time (s) after which the task is abandoned as not completed.
    - `est_error`: ``(dx, dy)`` error of the estimated hole centre that the transport and
      insertion phases aim at, relative to the true centre (m); default (0.3, -0.2) mm,
      about the UR5's absolute accuracy.
    - `frame_path`: PNG path for one rendered frame of the final state
      (:func:`._validate.render_frame`, reported under ``"render"``); None renders nothing.
    - `robot`: ``"ur5-light"`` (default) or ``"ur5-description"`` (:mod:`._ur5_description`).
    - `chamfer`: width (m) of the 45 degree chamfer on the hole's top edge
      (:func:`._environment.peg_hole_mjcf`); default :data:`CHAMFER` (2 mm), 0 gives
      sharp edges.

    **Returns:** ``{"task", "completed", "time_s", "peak_force_N", "clearance_mm",
    "estimate_error_mm", "beam_offset_in_hole_mm", "phases", "peak_force_by_phase_N",
    "rate", "robot", "chamfer_mm", "max_penetration_mm", "bottom_depth_mm", "tilt_mrad",
    "insert_start_error_mm", "real_time_factor"}`` (plus
    ``"render"``); ``phases`` lists ``(t, name)`` of each phase's start, forces are the
    tared sensor's; ``beam_offset_in_hole_mm`` is the x-y offset of the centre of the
    beam's bottom face from the hole's axis at the end, ``max_penetration_mm`` the
    deepest beam-hole contact penetration of the insert phase (MuJoCo's soft contact:
    how far the walls gave way), ``bottom_depth_mm`` how far the bottom face is below the
    hole's top (negative: above it) and ``tilt_mrad`` the beam axis' angle to vertical,
    both at the end; ``insert_start_error_mm`` the beam's x-y offset from the hole's axis
    when the insertion phase starts (estimate error plus servo error).
    """
    tcp0 = _home_tcp()
    bx, by, bz = BEAM_HALF
    top = tcp0[2] - 0.02                      # the beam's top, 2 cm below the tool
    table = top - 2 * bz                      # table surface
    A = tcp0[:2].copy()
    B = A + np.array([0.12, 0.12])
    hole_depth = 0.03
    hole_top = table + hole_depth
    pad = (f'<geom name="pad" type="box" pos="0 0 0.095" size="0.025 0.025 0.005" '
           f'rgba="0.9 0.5 0.1 1" {TOOL_CLASS} {_contact_attrs()}/>')
    beam = (f'<body name="beam" pos="{A[0]:.17g} {A[1]:.17g} {top - bz:.17g}"><freejoint/>'
            f'<inertial pos="0 0 0" mass="{BEAM_MASS}" diaginertia="'
            f'{BEAM_MASS * (4 * by**2 + 4 * bz**2) / 12:.6g} '
            f'{BEAM_MASS * (4 * bx**2 + 4 * bz**2) / 12:.6g} '
            f'{BEAM_MASS * (4 * bx**2 + 4 * by**2) / 12:.6g}"/>'
            + box_mjcf("beam_geom", (0, 0, 0), BEAM_HALF, rgba="0.2 0.6 0.9 1", payload=True)
            + "</body>")
    table_geom = box_mjcf("table", ((A[0] + B[0]) / 2, (A[1] + B[1]) / 2, table - 0.02),
                          (0.25, 0.25, 0.02), rgba="0.45 0.35 0.25 1")
    hole = peg_hole_mjcf((B[0], B[1], hole_top), peg_half=bx, clearance=clearance,
                         depth=hole_depth, chamfer=chamfer)
    eq = ('<weld name="grasp" body1="tool" body2="beam" active="false" '
          'solref="0.004 1" solimp="0.99 0.999 0.001"/>')
    rig = Ur5Rig("velocity", rate=rate, mjcf=dict(
        tool_mass=0.0, tool_geom=pad, worldbody_extra=table_geom + hole + beam,
        equality_extra=eq), robot=robot)
    m, d, c = rig.m, rig.d, rig.ctrl
    for a in rig.ids.servos:                  # a softer servo for the payload (README)
        m.actuator_gainprm[a, 0] *= SERVO_SCALE
        m.actuator_biasprm[a, 2] *= SERVO_SCALE
    beam_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "beam")
    pad_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "pad")
    beam_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "beam_geom")
    hole_geoms = {g for g in range(m.ngeom) if (m.geom(g).name or "").startswith("hole_")}
    log = _Logger()
    B_est = B + np.asarray(est_error)
    st = {"phase": "dock", "t0": 0.0, "anchor": None, "z_ref": None, "done": False}

    def set_phase(name):
        st["phase"], st["t0"] = name, rig.t
        log.phase(rig.t, name)

    def hold_xy():
        for ax in (0, 1):
            c.set_axis(ax, K_Rp=20.0, K_Rf=0.0, x_r=c.arm.x[ax] - c.x0[ax], v_r=0.0)

    # dock: Mode IV in z, x/y held.
    c.set_axis(2, K_Rp=0.2, K_Rf=-2e-4, x_r=-0.05)
    log.phase(0.0, "dock")

    def human(rig_, x, v):
        ph = st["phase"]
        f = np.zeros(3)
        if ph == "dock":
            f[2] = 3.0
        elif ph == "drag":
            s = min(1.0, (rig_.t - st["t0"]) * DRAG_SPEED / max(st["drag_len"], 1e-9))
            anchor = st["drag_from"] + s * (st["drag_to"] - st["drag_from"])
            f[:2] = 1000.0 * (anchor - x[:2])
            n = np.linalg.norm(f[:2])
            if n > 60.0:
                f[:2] *= 60.0 / n
        elif ph == "insert" and st.get("on_rim"):
            e = B - x[:2]
            n = np.linalg.norm(e)
            if n > 2e-5:
                f[:2] = 2.0 * e / n
        return f

    jac = np.zeros((3, m.nv))

    def payload_feedforward():
        # The robot's payload setting: joint torques that carry the grasped beam's weight
        # (the sensor still measures it; eq. 34 removes it from the force feedback).
        mujoco.mj_jac(m, d, jac, None, d.xipos[beam_id], rig_ids.tool_body)
        d.qfrc_applied[rig_ids.dof] = jac[:, rig_ids.dof].T @ np.array(
            [0.0, 0.0, BEAM_MASS * 9.81])

    rig_ids = rig.ids

    def tick(rig_):
        t = rig_.t
        arm = c.arm
        f = rig_.f_ext
        if d.eq_active[0]:
            payload_feedforward()
        log.peak = max(log.peak, float(np.linalg.norm(f)))
        ph = st["phase"]
        log.peak_by_phase[ph] = max(log.peak_by_phase.get(ph, 0.0), float(np.linalg.norm(f)))
        if ph == "dock":
            if f[2] >= 15.0:
                # Close the gripper: weld at the current relative pose.
                tq, bq = d.xquat[rig_.ids.tool_body], d.xquat[beam_id]
                Rt = d.xmat[rig_.ids.tool_body].reshape(3, 3)
                m.eq_data[0, 3:6] = Rt.T @ (d.xpos[beam_id] - d.xpos[rig_.ids.tool_body])
                neg, rq = np.zeros(4), np.zeros(4)
                mujoco.mju_negQuat(neg, tq)
                mujoco.mju_mulQuat(rq, neg, bq)
                m.eq_data[0, 6:10] = rq
                d.eq_active[0] = 1
                # The gripper holds the beam now: the pad stops colliding with it (a weld
                # and a contact between the same two bodies would fight).
                m.geom_contype[pad_id] = 0
                m.geom_conaffinity[pad_id] = 0
                c.set_axis(2, K_Rp=0.5, K_Rf=5e-5, x_r=arm.x[2] - c.x0[2])
                set_phase("grasp")
        elif ph == "grasp":
            if t - st["t0"] >= 0.3:
                c.set_axis(2, K_Rp=10.0, K_Rf=0.0, x_r=arm.x[2] - c.x0[2])
                st["lift_to"] = arm.x[2] + 0.08
                set_phase("lift")
        elif ph == "lift":
            cur = c.x0[2] + c.x_r[2]
            c.x_r[2] += float(np.clip(st["lift_to"] - cur, -0.04 / rig_.rate, 0.04 / rig_.rate))
            if abs(st["lift_to"] - cur) < 1e-9 and "rest_until" not in st:
                st["rest_until"] = t + 0.5
            if t >= st.get("rest_until", math.inf):
                # Z23 eq. 34: the force measured after pick-up (the beam's weight) is the
                # bias removed from now on.
                rig_.sensor.tare_wrench = rig_.sensor.raw(d)
                st["drag_from"] = arm.x[:2].copy()
                st["drag_to"] = B.copy()
                st["drag_len"] = float(np.linalg.norm(B - arm.x[:2]))
                for ax in (0, 1):
                    c.set_axis(ax, K_Rp=0.0, K_Rf=DRAG_KRF, x_r=0.0, v_r=0.0)
                set_phase("drag")
        elif ph == "drag":
            arrived = (t - st["t0"]) * DRAG_SPEED >= st["drag_len"]
            if arrived and np.linalg.norm(arm.x[:2] - B) < 5e-3:
                st["target_z"] = hole_top + 0.005 + 2 * bz + 0.0  # tcp when bottom is 5 mm up
                set_phase("transport")
                hold_xy()
        elif ph == "transport":
            # Mode I: rate-limited references towards the estimated centre and height.
            step = 0.03 / rig_.rate
            for ax, goal in ((0, B_est[0]), (1, B_est[1]), (2, st["target_z"])):
                cur = c.x0[ax] + c.x_r[ax]
                c.x_r[ax] += float(np.clip(goal - cur, -step, step))
                c.K_Rp[ax], c.K_Rf[ax] = 10.0, 0.0
            err = np.abs(arm.x - np.array([B_est[0], B_est[1], st["target_z"]]))
            # Settled (the servo leaves a steady error of a few 0.1 mm under the beam's
            # weight: the robot's own position accuracy).
            if err.max() < 1e-3 and np.linalg.norm(arm.xd) < 1e-4:
                for ax in (0, 1):
                    c.set_axis(ax, K_Rp=0.5, K_Rf=INSERT_KRF, x_r=B_est[ax] - c.x0[ax])
                c.set_axis(2, K_Rp=20.0, K_Rf=INSERT_KRF)
                c.rot_hold[:2] = 2.0
                c.rot_Kf[:2] = 0.01
                # The position error the insertion starts with (estimate + servo), m.
                st["start_err"] = (d.xpos[beam_id][:2] - B).tolist()
                set_phase("insert")
        elif ph == "insert":
            for k in range(d.ncon):           # deepest beam-hole penetration (contact model)
                con = d.contact[k]
                if {con.geom1, con.geom2} & hole_geoms and beam_geom in (con.geom1,
                                                                          con.geom2):
                    st["pen"] = max(st.get("pen", 0.0), -float(con.dist))
            tq = rig_.w_ext[3:5]
            quiet = (np.linalg.norm(f[:2]) < 2.0 and np.linalg.norm(tq) < 0.3 and f[2] < 3.0)
            st["on_rim"] = f[2] > 1.0
            if quiet:
                c.x_r[2] -= 0.005 / rig_.rate     # z_r = z_0 - v_0 t while quiet (eq. 36)
            bottom = d.xpos[beam_id][2] - bz
            if bottom <= hole_top - 0.02:
                st["done"] = True
                set_phase("done")
                return True
        return t >= t_max

    rig.run(t_max + 1.0, external=human, on_tick=tick)
    bottom_c = d.xpos[beam_id] + d.xmat[beam_id].reshape(3, 3) @ np.array([0.0, 0.0, -bz])
    beam_xy = bottom_c[:2] - B
    res = {"task": "beam insertion", "completed": bool(st["done"]), "time_s": float(rig.t),
           "peak_force_N": log.peak, "clearance_mm": clearance * 1e3,
           "estimate_error_mm": [e * 1e3 for e in est_error],
           "beam_offset_in_hole_mm": (beam_xy * 1e3).tolist(),
           "phases": log.phases, "peak_force_by_phase_N": log.peak_by_phase, "rate": rig.rate,
           "robot": robot, "chamfer_mm": chamfer * 1e3,
           "bottom_depth_mm": float((hole_top - bottom_c[2]) * 1e3),
           "insert_start_error_mm": [e * 1e3 for e in st.get("start_err", [math.nan] * 2)],
           "tilt_mrad": float(math.acos(min(1.0, d.xmat[beam_id][8])) * 1e3),
           "max_penetration_mm": st.get("pen", 0.0) * 1e3,
           "real_time_factor": rig.t / max(rig.wall_time, 1e-9)}
    if frame_path is not None:
        from ._validate import render_frame

        res["render"] = render_frame(rig.xml, d.qpos, frame_path)
    return res


def pin_press(*, rate: int = 500, F_req: float = 80.0, k_fit: float = 8000.0,
              c_fit: float = 200.0, t_max: float = 20.0, robot: str = "ur5-light") -> dict:
    """Interference-fit pin pushed in Mode IV to `F_req`, then Mode I (module docstring).

    The pin experiment of model.md §1.6 (Z23 section 5): the force-requirement
    rule of model.md §1.5 switches IV -> I.

    **Arguments:**

    - `rate`: control rate (Hz), a divisor of the 2000 Hz physics rate.
    - `F_req`: the required force (N) of the tared sensor's z reading that ends Mode IV.
    - `k_fit`: stiffness of the fit's resisting force per depth of insertion (N/m).
    - `c_fit`: viscous coefficient of the fit on the insertion speed (N s/m).
    - `t_max`: simulated time (s) after which the run stops, whether or not `F_req` was
      reached.
    - `robot`: ``"ur5-light"`` (default) or ``"ur5-description"``.

    **Returns:** ``{"task", "completed", "time_s", "time_to_force_s", "peak_force_N",
    "hold_force_N", "depth_mm", "hold_drift_mm", "phases", "rate", "real_time_factor"}``;
    ``hold_force_N`` is the ``[min, max]`` of the z force over the hold after its first
    0.2 s, ``time_to_force_s`` NaN when `F_req` was not reached.
    """
    tcp0 = _home_tcp()
    entry = tcp0[2] - 0.01                    # the pin's tip is 1 cm above the fit
    pin = ('<geom name="pin" type="cylinder" pos="0 0 0.08" size="0.004 0.02" '
           'contype="0" conaffinity="0" rgba="0.8 0.8 0.2 1"/>')
    block = (f'<geom name="block" type="box" pos="{tcp0[0]:.17g} {tcp0[1]:.17g} '
             f'{entry - 0.02:.17g}" size="0.03 0.03 0.02" contype="0" conaffinity="0" '
             f'rgba="0.5 0.5 0.55 1"/>')
    rig = Ur5Rig("velocity", rate=rate, mjcf=dict(tool_mass=0.0, tool_geom=pin,
                                                  worldbody_extra=block), robot=robot)
    c = rig.ctrl
    c.set_axis(2, K_Rp=0.1, K_Rf=-5e-4, x_r=-0.05)
    st = {"phase": "press", "t0": 0.0, "hold": [], "z_hold": [], "t_req": math.nan}
    log = _Logger()
    log.phase(0.0, "press (IV)")

    def world(rig_, x, v):
        f = np.zeros(3)
        depth = entry - x[2]
        if depth > 0:
            f[2] = k_fit * depth + c_fit * max(-v[2], 0.0)
        if st["phase"] == "press":
            f[2] += 3.0                           # the human pulls up lightly
        return f

    def tick(rig_):
        f = rig_.f_ext
        log.peak = max(log.peak, float(np.linalg.norm(f)))
        if st["phase"] == "press" and f[2] >= F_req:
            st["t_req"] = rig_.t
            c.set_axis(2, K_Rp=20.0, K_Rf=0.0, x_r=c.arm.x[2] - c.x0[2])
            st["phase"], st["t0"] = "hold", rig_.t
            log.phase(rig_.t, "hold (I)")
        elif st["phase"] == "hold":
            if rig_.t - st["t0"] >= 0.2:          # after the stop transient
                st["hold"].append(float(f[2]))
                st["z_hold"].append(float(c.arm.x[2]))
            if rig_.t - st["t0"] >= 1.2:
                return True
        return rig_.t >= t_max

    rig.run(t_max + 1.0, external=world, on_tick=tick)
    hold = np.asarray(st["hold"])
    z_hold = np.asarray(st["z_hold"])
    drift = float(np.ptp(z_hold)) if len(z_hold) else math.nan
    ok = bool(np.isfinite(st["t_req"]) and len(hold) and drift < 1e-4)
    return {"task": "interference-fit pin", "completed": ok, "time_s": float(rig.t),
            "time_to_force_s": float(st["t_req"]), "peak_force_N": log.peak,
            "hold_force_N": [float(hold.min()) if len(hold) else math.nan,
                             float(hold.max()) if len(hold) else math.nan],
            "depth_mm": float((entry - (c.arm.x[2])) * 1e3), "hold_drift_mm": drift * 1e3,
            "phases": log.phases,
            "rate": rig.rate, "real_time_factor": rig.t / max(rig.wall_time, 1e-9)}


def run_assembly(out_dir, *, rate: int = 500, clearance: float = CLEARANCE,
                 progress=None, robot: str = "ur5-light", chamfer: float = CHAMFER) -> list:
    """``hrcmap validate --example ur5-assembly``: both experiments; writes
    ``OUT/assembly.json`` (strict JSON, NaN as null), ``OUT/assembly_frame.png`` and, only
    when MuJoCo warned, ``OUT/MUJOCO_LOG.TXT``; each through a temporary file renamed over
    its name (:mod:`hrcmap._io`), after the output folder was checked.

    The two UR5 experiments of model.md §1.6, run in MuJoCo (§4).

    **Arguments:**

    - `out_dir`: output directory, created if missing; existing files are replaced.
    - `rate`: control rate (Hz) of both experiments, a divisor of 2000.
    - `clearance`: radial clearance of the beam's hole (m), :func:`beam_insertion`.
    - `progress`: callable taking one message string per experiment, or None (silent).
    - `robot`: the robot of both experiments (each result records it under ``"robot"``).
    - `chamfer`: the hole's chamfer width (m), :func:`beam_insertion`.

    **Returns:** the two results, ``[beam_insertion(...), pin_press(...)]`` (the pin with
    its defaults besides `rate`).
    """
    from ._validate import _dumps, capture_mujoco_warnings, write_mujoco_log

    out = check_output_dir(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError("--out", f"cannot create {out}: {exc.strerror or exc}") from None
    with capture_mujoco_warnings() as warnings:
        if progress:
            progress(f"beam insertion (clearance {clearance * 1e3:g} mm, chamfer "
                     f"{chamfer * 1e3:g} mm, {robot}) ...")
        beam = beam_insertion(clearance, rate=rate, frame_path=out / "assembly_frame.png",
                              robot=robot, chamfer=chamfer)
        if progress:
            progress("interference-fit pin ...")
        pin = pin_press(rate=rate, robot=robot)
    res = [{**r, "robot": robot} for r in (beam, pin)]
    write_mujoco_log(out, warnings)
    write_text_atomic(out / "assembly.json", _dumps(res))
    return res
