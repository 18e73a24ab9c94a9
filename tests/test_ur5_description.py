"""The community UR5 (example-robot-data's ur_description) in MuJoCo (issue 14).

Oracles: Pinocchio loading the same URDF (mass matrix, bias forces, flange Jacobian and
pose), the DH table of :func:`hrcmap.validation.dh_fk`, the URDF's own numbers, and the
reduced model's exact equilibrium force.
"""

from __future__ import annotations

import importlib.metadata
import json
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner

from hrcmap._errors import InputError
from hrcmap.analysis._stability import analyze
from hrcmap.sim._params import CoupledParams
from hrcmap.validation import HOME_Q, Ur5Rig, beam_insertion, dh_fk, validate_point
from hrcmap.validation._hand import apply_tool_force
from hrcmap.validation._ur5_description import (
    ARMATURE,
    DAMPING,
    EXTRA,
    build_description,
    build_robot,
    check_robot,
    default_robot,
    urdf_path,
)

ROT_PI_Z = np.diag([-1.0, -1.0, 1.0])   # world <- URDF base_link (module docstring)


def _pinocchio():
    model = pin.buildModelFromUrdf(str(urdf_path()))
    return model, model.createData(), model.getFrameId("tool0")


def test_dynamics_match_pinocchio_at_100_configurations():
    """M(q), C(q, q')q' + g(q) and the flange Jacobian: MuJoCo's import of the URDF vs
    Pinocchio's, 100 random states within the URDF's limits, relative error <= 1e-6 once
    the armature hrcmap adds is removed from MuJoCo's M."""
    pm, pd, fid = _pinocchio()
    assert pm.nv == 6 and np.allclose(pm.gravity.linear, [0, 0, -9.81])
    m, d, ids = build_description(tool_mass=0.0)
    assert np.allclose(m.opt.gravity, [0, 0, -9.81])
    lo, hi = m.jnt_range[:, 0], m.jnt_range[:, 1]
    np.testing.assert_allclose(hi, pm.upperPositionLimit)   # the URDF's limits, both sides
    np.testing.assert_allclose(lo, pm.lowerPositionLimit)
    rng = np.random.default_rng(14)
    M = np.zeros((6, 6))
    jp, jr = np.zeros((3, 6)), np.zeros((3, 6))
    worst = np.zeros(4)
    for _ in range(100):
        q, v = rng.uniform(lo, hi), rng.uniform(-3.0, 3.0, 6)
        d.qpos[ids.qpos], d.qvel[ids.dof] = q, v
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        Mp = pin.crba(pm, pd, q)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T            # crba fills the upper triangle
        bp = pin.rnea(pm, pd, q, v, np.zeros(6))         # C v + g
        pin.computeJointJacobians(pm, pd, q)
        pin.updateFramePlacements(pm, pd)
        # LOCAL_WORLD_ALIGNED: velocity of the frame's origin in world axes, as mj_jacSite.
        Jp = pin.getFrameJacobian(pm, pd, fid, pin.LOCAL_WORLD_ALIGNED)
        mujoco.mj_jacSite(m, d, jp, jr, ids.ft_site)
        Jw = np.vstack([ROT_PI_Z @ Jp[:3], ROT_PI_Z @ Jp[3:]])
        pose = pd.oMf[fid]
        errs = [np.linalg.norm(M - np.diag(ARMATURE) - Mp) / np.linalg.norm(Mp),
                np.linalg.norm(d.qfrc_bias[ids.dof] - bp) / np.linalg.norm(bp),
                np.linalg.norm(np.vstack([jp, jr]) - Jw) / np.linalg.norm(Jw),
                np.abs(d.site_xpos[ids.ft_site] - ROT_PI_Z @ pose.translation).max()
                + np.abs(d.site_xmat[ids.ft_site].reshape(3, 3)
                         - ROT_PI_Z @ pose.rotation).max()]
        worst = np.maximum(worst, errs)
    print("worst relative errors (M, bias, J, pose)", worst)
    assert worst.max() <= 1e-6, worst
    # The armature is the only difference: without removing it, M differs clearly.
    assert np.linalg.norm(M - Mp) / np.linalg.norm(Mp) > 1e-3


def test_flange_is_dh_frame_6():
    """The flange (tool0, site ft) is the DH frame 6 of ur5-light: both robots start at
    the same tool pose and share environments, hand and controllers."""
    m, d, ids = build_description()
    rng = np.random.default_rng(3)
    for q in [np.array(HOME_Q), np.zeros(6), *rng.uniform(-3.0, 3.0, (10, 6))]:
        d.qpos[ids.qpos] = q
        mujoco.mj_kinematics(m, d)
        T = dh_fk(q)
        np.testing.assert_allclose(d.site_xpos[ids.ft_site], T[:3, 3], atol=1e-9, rtol=0)
        np.testing.assert_allclose(d.site_xmat[ids.ft_site].reshape(3, 3), T[:3, :3],
                                   atol=1e-9, rtol=0)


def test_stated_additions_and_the_urdfs_numbers():
    """Masses and inertias are the URDF's; armature, damping, torque limits, actuators and
    the flange sensor are the stated additions; visuals dropped, collision meshes kept."""
    root = ET.parse(urdf_path()).getroot()
    m, _, ids = build_description(tool_mass=0.0)
    for link in root.iter("link"):
        inert = link.find("inertial")
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, link.get("name"))
        if inert is None or b < 0:
            continue
        assert m.body_mass[b] == pytest.approx(float(inert.find("mass").get("value")))
        I = inert.find("inertia")
        diag = sorted(float(I.get(k)) for k in ("ixx", "iyy", "izz"))
        np.testing.assert_allclose(sorted(m.body_inertia[b]), diag, rtol=1e-12)
    efforts = [float(j.find("limit").get("effort")) for j in root.iter("joint")
               if j.get("type") == "revolute"]
    jids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"j{i}") for i in range(1, 7)]
    np.testing.assert_allclose(m.jnt_actfrcrange[jids, 1], efforts)
    np.testing.assert_allclose(efforts, [150, 150, 150, 28, 28, 28])
    np.testing.assert_allclose(m.dof_armature[ids.dof], ARMATURE)
    np.testing.assert_allclose(m.dof_damping[ids.dof], DAMPING)
    assert m.nu == 12 and m.nmesh == 7
    meshes = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]
    assert len(meshes) == 7
    assert all(m.geom_contype[g] == 2 and m.geom_conaffinity[g] == 1 for g in meshes)
    assert ids.force_adr >= 0 and ids.torque_adr >= 0


def test_mass_scale_scales_the_urdfs_links():
    m1, _, _ = build_description()
    m2, _, _ = build_description(mass_scale=1.3)
    links = [mujoco.mj_name2id(m1, mujoco.mjtObj.mjOBJ_BODY, n)
             for n in ("shoulder_link", "upper_arm_link", "wrist_3_link")]
    np.testing.assert_allclose(m2.body_mass[links], 1.3 * m1.body_mass[links])
    np.testing.assert_allclose(m2.body_inertia[links], 1.3 * m1.body_inertia[links])


@pytest.mark.parametrize("controller,tol", [("osc", 1e-6), ("velocity", 1e-4)])
def test_hold_and_sensor_on_the_description(controller, tol):
    """Both controllers hold the home pose on the community robot (the torque controller
    cancels the added joint damping); the sensor reads an applied tool force."""
    rig = Ur5Rig(controller, rate=1000, robot="ur5-description")
    x0 = rig.ctrl.x0.copy()
    np.testing.assert_allclose(x0, dh_fk(HOME_Q)[:3, 3] + 0.1 * dh_fk(HOME_Q)[:3, 2],
                               atol=1e-9)
    rig.run(0.5)
    assert np.abs(rig.tcp()[0] - x0).max() < tol
    apply_tool_force(rig.m, rig.d, rig.ids, [3.0, -2.0, 1.0])
    w = rig.sensor.external(rig.static_wrench())
    np.testing.assert_allclose(w[:3], [3.0, -2.0, 1.0], atol=1e-6)


def test_mode_point_agrees_on_both_robots():
    """A Mode III point: the equilibrium force of both robots is the reduced model's."""
    pt = {"K_Rp": 10.0, "K_Rf": 10.0, "K_Hp": 40.0, "K_Hd": 20.0}
    F = float(analyze(CoupledParams.create(**pt))["force_eq"])
    for robot in ("ur5-light", "ur5-description"):
        rec = validate_point(pt, duration=2.0, rate=500, robot=robot)
        assert rec["robot"] == robot and rec["agree"], rec
        assert abs(rec["mujoco"]["force_eq"] - F) <= 0.02 * abs(F) + 3e-3


def test_build_robot_dispatch_and_bad_name():
    m, _, _ = build_robot("ur5-light")
    assert m.nmesh == 0
    with pytest.raises(InputError, match="unknown robot") as exc:
        check_robot("ur10")
    assert exc.value.field == "robot"


def _without_package(monkeypatch):
    real = importlib.metadata.distribution

    def fake(name):
        if name == "example-robot-data":
            raise importlib.metadata.PackageNotFoundError(name)
        return real(name)

    monkeypatch.setattr(importlib.metadata, "distribution", fake)


def test_missing_extra_is_one_line_and_light_keeps_working(monkeypatch, tmp_path):
    from hrcmap.cli import _Group
    from hrcmap.cli import validate as mod

    assert default_robot() == "ur5-description"
    _without_package(monkeypatch)
    assert default_robot() == "ur5-light"
    with pytest.raises(InputError) as exc:
        check_robot("ur5-description")
    assert exc.value.field == "robot" and str(EXTRA) in str(exc.value)
    grp = _Group()
    grp.add_command(mod.command)
    out = tmp_path / "o"
    r = CliRunner().invoke(grp, ["validate", "--example", "ur5-assembly", "--robot",
                                 "ur5-description", "--out", str(out)])
    assert r.exit_code == 2, r.output
    assert r.output.strip().count("\n") == 0 and "pip install 'hrcmap[ur5]'" in r.output
    assert not out.exists()
    r = CliRunner().invoke(grp, ["validate", "--example", "ur5-assembly", "--robot", "ur10",
                                 "--out", str(out)])
    assert r.exit_code == 2 and r.output.strip().count("\n") == 0, r.output
    assert not out.exists()
    # The light robot without the extra: a real (short) run.
    rig = Ur5Rig("osc", robot="ur5-light")
    rig.run(0.05)
    assert np.isfinite(rig.q).all()


def test_cli_records_the_robot(monkeypatch, tmp_path):
    """`hrcmap validate RUN --points ...` defaults to the description and records it."""
    from test_validation import _fake_sweep

    from hrcmap.cli import _Group
    from hrcmap.cli import validate as mod
    from hrcmap.validation import run_config

    ds = _fake_sweep()
    run = tmp_path / "run"
    (run / "sweep.zarr").mkdir(parents=True)
    monkeypatch.setattr("hrcmap.validation._validate.load_run",
                        lambda run_dir: (ds, run_config(ds)))
    grp = _Group()
    grp.add_command(mod.command)
    out = tmp_path / "o"
    r = CliRunner().invoke(grp, ["validate", str(run), "--points", "K_Rp=8,K_Rf=0",
                                 "--rate", "500", "--no-render", "--out", str(out)])
    assert r.exit_code == 0, r.output
    recs = json.loads((out / "validation.json").read_text())
    summary = json.loads((out / "summary.json").read_text())
    assert recs[0]["robot"] == summary["robot"] == "ur5-description"
    assert recs[0]["agree"]


def test_beam_insertion_at_the_papers_clearance_on_the_description():
    """The paper's 0.08 mm clearance, with the 2 mm chamfer, on the community robot,
    within 60 s of simulated time: the beam's bottom ends 20 mm deep inside the gap (its
    offset from the axis within clearance + penetration), the walls barely give way."""
    from hrcmap.validation._assembly import CHAMFER, CLEARANCE

    assert CLEARANCE == 8e-5 and CHAMFER == 2e-3
    r = beam_insertion(CLEARANCE, rate=500, t_max=60.0, robot="ur5-description")
    assert r["completed"] and r["time_s"] <= 60.0, r
    assert [p[1] for p in r["phases"]][-2:] == ["insert", "done"]
    assert r["max_penetration_mm"] < 0.1 * CLEARANCE * 1e3   # a fit, not a squeeze
    off = np.abs(r["beam_offset_in_hole_mm"])
    assert off.max() <= CLEARANCE * 1e3 + r["max_penetration_mm"] + 1e-6
    assert r["peak_force_by_phase_N"]["insert"] < 10.0
    assert r["robot"] == "ur5-description"


def test_report_names_the_robot_of_each_validated_point():
    from types import SimpleNamespace

    from hrcmap.reports._document import _validation_sections

    recs = [{"label": "deep stable", "robot": "ur5-description", "point": {"K_Rp": 1.0},
             "reduced": {"stable": True}, "mujoco": {"stable": True}, "agree": True},
            {"label": "deep stable", "point": {"K_Rp": 1.0}, "reduced": {"stable": True},
             "mujoco": {"stable": True}, "agree": True}]          # written before issue 14
    (sec,) = _validation_sections(SimpleNamespace(validation=recs, validation_dir=None))
    table = sec.tables[0]
    col = table.columns.index("robot")
    assert [row[col] for row in table.rows] == ["ur5-description", "ur5-light"]
    assert "(ur5-description, ur5-light)" in sec.paragraphs[0][1]


def test_velocity_law_chatters_above_one_on_the_description():
    """The sampled velocity law's chatter (model.md §1.6) is a property of the law, not of
    the robot: quiet at loop gain 0.5, chattering at 1.5, continuous model stable."""
    from hrcmap.validation import velocity_chatter

    quiet, loud = velocity_chatter((0.5, 1.5), duration=0.6, robot="ur5-description")
    assert quiet["continuous_stable"] and loud["continuous_stable"]
    assert not quiet["chatters"] and loud["chatters"]
