"""UR5 validation of the ``admittance`` kind (issue #11): the admittance law at the control
rate against independent oracles (solve_ivp of the virtual dynamics, closed-form rest force,
numpy eigenvalues of the model written out from docs/model.md §7.2), and ``hrcmap validate``
on an admittance run."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.integrate import solve_ivp

pytest.importorskip("mujoco")

from hrcmap.cli import cli  # noqa: E402
from hrcmap.kinds import KINDS  # noqa: E402
from hrcmap.validation._controllers import Ur5Rig  # noqa: E402
from hrcmap.validation._validate import validate_point  # noqa: E402

DEFAULTS = KINDS["admittance"].defaults()


def model_A(p):
    """The 5-state admittance model (x_R, x_H, v_R, v_H, F_f) written out from the kind's
    equations: M x_R'' + D x_R' + K (x_R - x_Rr) = F_f, tau F_f' = F - F_f,
    x_H'' = -K_Hp (x_H - x_Hr) - K_Hd x_H' + K_Hf F, F = -K_HR (x_R + x_H)."""
    p = {**DEFAULTS, **p}
    M, D, K, tau = p["M_d"], p["D_d"], p["K_d"], p["tau_f"]
    Hp, Hd, Hf, HR = p["K_Hp"], p["K_Hd"], p["K_Hf"], p["K_HR"]
    F = np.array([-HR, -HR, 0.0, 0.0, 0.0])  # F as a row acting on the state
    A = np.zeros((5, 5))
    A[0, 2] = A[1, 3] = 1.0
    A[2] = [-K / M, 0.0, -D / M, 0.0, 1.0 / M]
    A[3] = Hf * F + [0.0, -Hp, 0.0, -Hd, 0.0]
    A[4] = (F - [0.0, 0.0, 0.0, 0.0, 1.0]) / tau
    return A


def rest_force(p):
    """Closed form: K (x_R - x_Rr) = F, K_Hp (x_H - x_Hr) = K_Hf F, F = -K_HR (x_R + x_H)."""
    p = {**DEFAULTS, **p}
    HR = p["K_HR"]
    return -HR * (p["x_Rr"] + p["x_Hr"]) / (1.0 + HR / p["K_d"] + HR * p["K_Hf"] / p["K_Hp"])


@pytest.mark.parametrize("tau_f", [0.0, 0.05])
def test_admittance_law_follows_virtual_dynamics(tau_f):
    """A constant push F0 on the tool moves it as M x'' + D x' + K x = F_f,
    tau_f F_f' = F0 - F_f (solve_ivp), along +x: the sign and the filter of the law."""
    M, D, K, F0 = 2.0, 20.0, 40.0, 2.0
    rig = Ur5Rig("admittance", rate=500, robot="ur5-light")
    rig.ctrl.set_admittance(0, M_d=M, D_d=D, K_d=K, tau_f=tau_f)
    x0 = rig.ctrl.x0[0]
    log = []

    def on_tick(r):  # the state the tick's controller read
        log.append((r.t, r.ctrl.arm.x[0] - x0))

    rig.run(1.2, external=lambda r, x, v: np.array([F0, 0.0, 0.0]), on_tick=on_tick)
    t, x = np.array(log).T

    def rhs(_, z):
        F_f = z[2] if tau_f > 0 else F0
        return [z[1], (F_f - D * z[1] - K * z[0]) / M, (F0 - z[2]) / tau_f if tau_f else 0.0]

    ref = solve_ivp(rhs, (0.0, t[-1]), [0.0, 0.0, 0.0], t_eval=t, rtol=1e-10, atol=1e-12)
    x_ref = ref.y[0]
    assert x_ref[-1] > 0.02  # moved along the push
    err = np.abs(x - x_ref).max()
    assert err <= 0.01 * np.abs(x_ref).max(), err


def test_stable_admittance_point_agrees():
    """A stable point settles on the UR5 at the closed-form rest force (1 %)."""
    pt = {"K_d": 40.0, "K_Hf": 0.5, "K_Hd": 5.0, "x_Rr": 0.02}
    assert np.linalg.eigvals(model_A(pt)).real.max() < 0
    F_cf = rest_force(pt)
    rec = validate_point(pt, {"kind": "admittance"}, rate=500)
    assert rec["controller"] == "admittance" and rec["kind"] == "admittance"
    assert rec["reduced"]["stable"] and rec["mujoco"]["stable"]
    assert rec["reduced"]["force_eq"] == pytest.approx(F_cf, rel=1e-9)
    assert abs(rec["mujoco"]["force_eq"] - F_cf) <= 0.01 * abs(F_cf), rec["mujoco"]
    assert rec["agree"]


def test_unstable_admittance_point_grows_at_spectral_abscissa():
    """Light virtual mass, filter, stiff hand: unstable; the UR5 grows at the model's
    spectral abscissa within 8 % (measured +4 % at 1 kHz: the sampled loop's half-tick
    hold and 0.5 ms sensor lag, about 0.5 ms of delay, raise it to about 31.8 1/s)."""
    pt = {"M_d": 0.05, "tau_f": 0.02, "D_d": 1.0, "K_d": 40.0, "K_HR": 3000.0, "K_Hd": 5.0}
    sigma = float(np.linalg.eigvals(model_A(pt)).real.max())
    assert sigma > 1.0
    rec = validate_point(pt, {"kind": "admittance"}, rate=1000)
    red, mj = rec["reduced"], rec["mujoco"]
    assert not red["stable"] and red["spectral_abscissa"] == pytest.approx(sigma, rel=1e-9)
    assert not mj["stable"] and mj["diverged"]
    assert abs(mj["growth_rate"] - sigma) <= 0.08 * sigma, mj["growth_rate"]
    assert rec["agree"]


def _strict_json(path):
    def refuse(name):
        raise AssertionError(f"{path.name} holds the non-JSON literal {name}")

    return json.loads(path.read_text(), parse_constant=refuse)


def test_cli_validates_admittance_run(tmp_path):
    """`hrcmap validate` on an admittance run: validation.json with agreeing records; the
    velocity controller and out-of-range point values are refused with one line, before
    anything is written."""
    assert KINDS["admittance"].can("validation")
    (tmp_path / "c.toml").write_text(
        '[model]\nkind = "admittance"\nM_d = 0.05\ntau_f = 0.02\nK_d = 40.0\n'
        "K_HR = 3000.0\nK_Hd = 5.0\nK_Hf = 0.5\n[sweep.D_d]\nvalues = [1.0, 20.0]\n")
    run, out = tmp_path / "run", tmp_path / "val"

    def invoke(*args):
        return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)

    assert invoke("sweep", tmp_path / "c.toml", "--out", run, "--quiet").exit_code == 0
    for args, field in ((["--controller", "velocity"], "controller"),
                        (["--points", "D_d=1,K_d=-1"], "points.K_d")):
        bad = invoke("validate", run, *args, "--no-render", "--robot", "ur5-light",
                     "--out", out)
        assert bad.exit_code == 2
        assert bad.output.strip().splitlines() == [bad.output.strip()]
        assert bad.output.startswith(f"error: {field}:"), bad.output
        assert not out.exists()
    res = invoke("validate", run, "--rate", "500", "--no-render", "--robot", "ur5-light",
                 "--out", out)
    assert res.exit_code == 0, res.output
    recs = _strict_json(out / "validation.json")
    assert {r["label"] for r in recs} == {"deep stable", "unstable (det S > 0 side)"}
    for r in recs:
        assert r["agree"] and r["controller"] == "admittance"
        p = {k: r["params"][k] for k in DEFAULTS}
        sigma = np.linalg.eigvals(model_A(p)).real.max()
        assert r["reduced"]["stable"] == (sigma < 0) == r["mujoco"]["stable"]
    assert _strict_json(out / "summary.json")["n_agree"] == 2
