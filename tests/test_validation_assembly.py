"""The two UR5 assembly workflows of model.md §1.6 (issue 4)."""

from __future__ import annotations

import json
import math

import pytest

pytest.importorskip("mujoco")

from hrcmap.validation import beam_insertion, pin_press, run_assembly  # noqa: E402
from hrcmap.validation._assembly import CLEARANCE  # noqa: E402


def test_pin_press_reaches_80N_then_holds():
    r = pin_press(rate=500)
    assert r["completed"]
    assert r["peak_force_N"] >= 80.0
    assert r["peak_force_N"] < 90.0            # the switch to Mode I does not overshoot much
    assert [p[1] for p in r["phases"]] == ["press (IV)", "hold (I)"]
    assert r["hold_drift_mm"] < 0.1


def test_beam_insertion_completes_at_stated_clearance():
    r = beam_insertion(CLEARANCE, rate=500, t_max=40.0)
    assert r["completed"], r
    names = [p[1] for p in r["phases"]]
    assert names == ["dock", "grasp", "lift", "drag", "transport", "insert", "done"]
    assert r["peak_force_by_phase_N"]["insert"] < 10.0
    json.dumps(r)


def test_run_assembly_writes_json(tmp_path, monkeypatch):
    import hrcmap.validation._assembly as asm

    monkeypatch.setattr(asm, "beam_insertion", lambda *a, **k: {"task": "beam insertion",
                                                               "completed": True,
                                                               "time_s": 1.0,
                                                               "peak_force_N": 1.0,
                                                               "time_to_force_s": math.nan})
    (tmp_path / "victim").write_text("precious")
    (tmp_path / "assembly.json").symlink_to(tmp_path / "victim")
    res = run_assembly(tmp_path, rate=500)
    assert len(res) == 2
    assert (tmp_path / "victim").read_text() == "precious"  # the link is replaced

    def refuse(name):
        raise AssertionError(f"assembly.json holds the non-JSON literal {name}")

    recs = json.loads((tmp_path / "assembly.json").read_text(), parse_constant=refuse)
    assert recs[1]["completed"] and recs[0]["time_to_force_s"] is None


def test_chamfer_is_a_45_degree_bevel_of_the_stated_width():
    """Rays cast down onto the hole: the surface height is top - c + (n - h) across the
    bevel (n the distance from the axis, h the half-opening), top beyond it, and nothing
    inside the opening (the hole stays open at its clearance below the chamfer)."""
    import mujoco
    import numpy as np

    from hrcmap.validation._environment import peg_hole_mjcf

    half, clr, c, top = 0.02, 8e-5, 2e-3, 0.1
    h = half + clr
    xml = ("<mujoco><worldbody>" + peg_hole_mjcf((0.3, -0.2, top), peg_half=half,
                                                 clearance=clr, chamfer=c)
           + "</worldbody></mujoco>")
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    gid = np.array([-1], dtype=np.int32)
    for axis in (0, 1):
        for sign in (1.0, -1.0):
            for n in (0.0, h - 2e-5, h + 1e-5, h + 0.7e-3, h + 1.5e-3, h + c + 1e-4, 0.05):
                p = np.array([0.3, -0.2, top + 0.1])
                p[axis] += sign * n
                dist = mujoco.mj_ray(m, d, p, np.array([0.0, 0.0, -1.0]), None, 1, -1, gid)
                if n < h:
                    assert dist < 0, (axis, sign, n)        # open: the clearance is kept
                    continue
                want = top - c + (n - h) if n < h + c else top
                assert abs(p[2] - dist - want) < 1e-9, (axis, sign, n, p[2] - dist, want)
