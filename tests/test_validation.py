"""Validation on the simulated UR5 (issue 4; model.md §1.6 and §4).

Simulated spans are kept to a few seconds: the Python control loop runs about 4-9x
faster than real time on the CI machine.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

pytest.importorskip("mujoco")

import mujoco  # noqa: E402

from hrcmap._errors import InputError  # noqa: E402
from hrcmap.analysis._stability import analyze  # noqa: E402
from hrcmap.sim._coupled import system_matrices  # noqa: E402
from hrcmap.sim._params import CoupledParams  # noqa: E402
from hrcmap.validation import (  # noqa: E402
    HOME_Q,
    Ur5Rig,
    build_ur5,
    dh_fk,
    parse_points,
    pick_points,
    run_config,
    validate_point,
    velocity_chatter,
)
from hrcmap.validation._hand import SimHand  # noqa: E402

# A fast human (slow pole K_Hp/K_Hd = 2 1/s) so that every mode settles within 3 s.
FAST_HUMAN = {"K_Hp": 40.0, "K_Hd": 20.0}
MODE_POINTS = {
    1: {"K_Rp": 30.0, "K_Rf": 1.0},
    2: {"K_Rp": 0.0, "K_Rf": 10.0},
    3: {"K_Rp": 10.0, "K_Rf": 10.0},
    4: {"K_Rp": 25.0, "K_Rf": -1.0},
}


def test_fk_matches_dh():
    m, d, ids = build_ur5()
    rng = np.random.default_rng(1)
    for q in [np.array(HOME_Q), np.zeros(6), *rng.uniform(-np.pi, np.pi, (20, 6))]:
        d.qpos[ids.qpos] = q
        mujoco.mj_kinematics(m, d)
        T = dh_fk(q)
        np.testing.assert_allclose(d.site_xpos[ids.ft_site], T[:3, 3], atol=1e-9, rtol=0)
        np.testing.assert_allclose(d.site_xmat[ids.ft_site].reshape(3, 3), T[:3, :3],
                                   atol=1e-9, rtol=0)


def test_model_data():
    m, _, ids = build_ur5()
    masses = [m.body_mass[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"link{i}")]
              for i in range(1, 7)]
    np.testing.assert_allclose(masses, [3.7, 8.393, 2.275, 1.219, 1.219, 0.1879])
    lim = m.jnt_actfrcrange[[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"j{i}")
                             for i in range(1, 7)]]
    np.testing.assert_allclose(lim[:, 1], [150, 150, 150, 28, 28, 28])


def test_sensor_reads_applied_force():
    """The flange sensor, held still, reads an applied tool force (model.md §1.4)."""
    rig = Ur5Rig("osc")
    from hrcmap.validation._hand import apply_tool_force

    mujoco.mj_forward(rig.m, rig.d)
    apply_tool_force(rig.m, rig.d, rig.ids, [3.0, -2.0, 1.0])
    w = rig.sensor.external(rig.static_wrench())
    np.testing.assert_allclose(w[:3], [3.0, -2.0, 1.0], atol=1e-9)


@pytest.mark.parametrize("controller,tol", [("osc", 1e-6), ("velocity", 1e-4)])
def test_hold(controller, tol):
    """Without the hand, each controller holds the home pose against gravity."""
    rig = Ur5Rig(controller, rate=1000)
    x0 = rig.ctrl.x0.copy()
    R0 = rig.ctrl.R0.copy()
    rig.run(1.0)
    x, v = rig.tcp()
    assert np.abs(x - x0).max() < tol
    R = rig.d.site_xmat[rig.ids.tcp_site].reshape(3, 3)
    assert np.abs(R - R0).max() < 10 * tol


def test_wrong_model_is_not_perfect():
    """A 30 % mass error moves the held pose (so validation is not exact by construction)."""
    rig = Ur5Rig("osc", rate=500, mass_scale=1.3)
    x0 = rig.ctrl.x0.copy()
    rig.run(0.5)
    assert np.abs(rig.tcp()[0] - x0).max() > 1e-4


@pytest.mark.parametrize("mode", [1, 2, 3, 4])
def test_mode_equilibrium_force(mode):
    """Each mode's equilibrium force on MuJoCo matches the reduced model's analyze()."""
    pt = {**MODE_POINTS[mode], **FAST_HUMAN}
    res = analyze(CoupledParams.create(**pt))
    assert int(res["mode"]) == mode and bool(res["stable"])
    rec = validate_point(pt, duration=3.0, rate=500)
    F_red = float(res["force_eq"])
    assert rec["reduced"]["force_eq"] == pytest.approx(F_red)
    assert rec["mujoco"]["stable"]
    assert abs(rec["mujoco"]["force_eq"] - F_red) <= 0.02 * abs(F_red) + 3e-3
    assert rec["agree"]


def test_unstable_growth_rate():
    """An unstable (divergence) point diverges at the reduced model's eigenvalue, 5 %."""
    pt = {"K_Rp": 2.0, "K_Rf": -3.0}
    lam = np.linalg.eigvals(system_matrices(CoupledParams.create(**pt))[0]).real.max()
    assert lam > 0
    rec = validate_point(pt, rate=1000)
    mj = rec["mujoco"]
    assert not mj["stable"] and mj["diverged"]
    assert abs(mj["growth_rate"] - lam) <= 0.05 * lam
    assert abs(rec["reduced"]["growth_rate"] - lam) <= 0.02 * lam
    assert rec["agree"]
    json.dumps(rec)  # serialisable (NaN as the JSON literal)


def test_hand_convention():
    """The hand's force is model.md §1's F = -K_HR (x_R + x_H)."""
    h = SimHand(CoupledParams.create(K_HR=30.0), x_H0=0.02)
    assert h.force(0.01, 0.0) == pytest.approx(-30.0 * 0.03)


def test_velocity_law_chatters_above_one():
    """The sampled velocity law chatters in Mode II for K_Rf b > 1, though the continuous
    model is stable (model.md §1.6)."""
    low, high = velocity_chatter((0.5, 1.5), rate=500, duration=0.6)
    assert low["continuous_stable"] and high["continuous_stable"]
    assert not low["chatters"]
    assert high["chatters"]


# -- choosing points and bad input ---------------------------------------------------------
def _fake_sweep():
    xr = pytest.importorskip("xarray")
    kp = np.linspace(0.0, 10.0, 11)
    kf = np.linspace(-5.0, 10.0, 16)
    KP, KF = np.meshgrid(kp, kf, indexing="ij")
    res = analyze(CoupledParams.create(K_Rp=KP, K_Rf=KF))
    dims = ("K_Rp", "K_Rf")
    ds = xr.Dataset({k: (dims, res[k]) for k in ("stable", "spectral_abscissa", "boundary",
                                                  "force_eq", "mode")},
                    coords={"K_Rp": kp, "K_Rf": kf})
    ds.attrs["config_toml"] = ("[model]\nK_Hp = 10.0\nK_Hd = 50.0\n"
                               "[sweep.K_Rp]\nstart = 0.0\nstop = 10.0\nnum = 11\n"
                               "[sweep.K_Rf]\nstart = -5.0\nstop = 10.0\nnum = 16\n")
    ds.attrs["kind"] = "coupled"
    return ds


def test_pick_points_auto():
    ds = _fake_sweep()
    picks = dict(pick_points(ds))
    assert "deep stable" in picks and "unstable (divergence side)" in picks
    assert "near divergence boundary" in picks
    for label, pt in picks.items():
        r = analyze(CoupledParams.create(**pt))
        assert bool(r["stable"]) == (not label.startswith("unstable"))


def test_parse_points():
    ds = _fake_sweep()
    assert parse_points("K_Rp=1,K_Rf=2;K_Rp=3,K_Rf=-1", ds) == [
        {"K_Rp": 1.0, "K_Rf": 2.0}, {"K_Rp": 3.0, "K_Rf": -1.0}]
    with pytest.raises(InputError, match="outside"):
        parse_points("K_Rp=11,K_Rf=2", ds)
    with pytest.raises(InputError, match="unknown"):
        parse_points("K_Rq=1,K_Rf=2", ds)
    with pytest.raises(InputError, match="missing"):
        parse_points("K_Rp=1", ds)


from hrcmap.cli import _Group  # noqa: E402  (InputError -> one line, exit 2)


@pytest.fixture()
def cli(tmp_path, monkeypatch):
    from hrcmap.cli import validate as mod

    ds = _fake_sweep()
    run = tmp_path / "run"
    run.mkdir()
    (run / "sweep.zarr").mkdir()
    monkeypatch.setattr("hrcmap.validation._validate.load_run",
                        lambda run_dir: (ds, run_config(ds)))
    grp = _Group()
    grp.add_command(mod.command)
    return grp, run


@pytest.mark.parametrize("args,field", [
    (["--points", "K_Rp=20,K_Rf=1"], "points"),
    (["--controller", "admittance"], "--controller"),
    (["--rate", "300"], "rate"),
    (["--mass-scale", "0"], "mass-scale"),
])
def test_bad_input_exits_2(cli, tmp_path, args, field):
    grp, run = cli
    res = CliRunner().invoke(grp, ["validate", str(run), *args, "--out", str(tmp_path / "o")])
    assert res.exit_code == 2, res.output
    assert f"error: {field}:" in res.output


def test_bad_example_and_missing_run(cli, tmp_path):
    grp, _ = cli
    r = CliRunner().invoke(grp, ["validate", "--example", "nope", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "error: example:" in r.output
    r = CliRunner().invoke(grp, ["validate", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "error: RUN_DIR:" in r.output


def test_missing_store(tmp_path):
    from hrcmap.validation import load_run

    with pytest.raises(InputError, match="no manifest.json") as exc:
        load_run(tmp_path)
    assert exc.value.field == "RUN_DIR"


def test_cli_one_point(cli, tmp_path):
    """`hrcmap validate RUN --points ...` writes validation.json and a plot."""
    grp, run = cli
    out = tmp_path / "o"
    r = CliRunner().invoke(grp, ["validate", str(run), "--points", "K_Rp=8,K_Rf=0",
                                 "--rate", "500", "--no-render", "--out", str(out)])
    assert r.exit_code == 0, r.output
    recs = _strict_json(out / "validation.json")
    assert len(recs) == 1
    rec = recs[0]
    for side in ("reduced", "mujoco"):
        assert set(rec[side]) >= {"stable", "force_eq", "growth_rate"}
    assert set(rec["params"]) >= {"K_Rp", "K_Rf", "K_Rd", "K_Hp", "K_HR", "x_Hr"}
    assert rec["agree"] and rec["reduced"]["stable"]
    assert rec["mujoco"]["growth_rate"] is None  # NaN written as null (strict JSON)
    assert (out / "point_0.png").exists()
    _strict_json(out / "summary.json")


def _strict_json(path):
    """Parse `path` refusing the non-standard NaN / Infinity literals."""

    def refuse(name):
        raise AssertionError(f"{path.name} holds the non-JSON literal {name}")

    return json.loads(path.read_text(), parse_constant=refuse)


def test_parse_points_polar_run_refuses_cartesian_override():
    """In a run that derives K_Rp/K_Rf from K_nor/theta_mod, a K_Rp override is refused
    (the sweep's merge would reject the mix later, after writing)."""
    ds = _fake_sweep().rename({"K_Rp": "K_nor", "K_Rf": "theta_mod"})
    ds = ds.assign_coords(K_nor=np.linspace(1.0, 10.0, 11),
                          theta_mod=np.linspace(0.0, 3.0, 16))
    ds.attrs["config_toml"] = ("[sweep.K_nor]\nstart = 1.0\nstop = 10.0\nnum = 11\n"
                               "[sweep.theta_mod]\nstart = 0.0\nstop = 3.0\nnum = 16\n")
    assert parse_points("K_nor=2,theta_mod=1", ds) == [{"K_nor": 2.0, "theta_mod": 1.0}]
    with pytest.raises(InputError, match="derives K_Rp"):
        parse_points("K_nor=2,theta_mod=1,K_Rp=3", ds)
