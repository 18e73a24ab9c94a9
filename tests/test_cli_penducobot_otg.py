"""``hrcmap penducobot`` and ``hrcmap otg`` through click's CliRunner."""

from __future__ import annotations

import json
import math

import click
import numpy as np
import pandas as pd
import pytest
import scipy.linalg
from click.testing import CliRunner

from hrcmap.cli import _Group  # noqa: E402  (InputError -> one line, exit 2)
from hrcmap.cli import otg as otg_cli
from hrcmap.cli import penducobot as pb_cli
from hrcmap.sim import penducobot as pb


@click.group(cls=_Group)
def cli():
    pass


cli.add_command(pb_cli.command)
cli.add_command(otg_cli.command)


def _run(args):
    return CliRunner().invoke(cli, args, catch_exceptions=False)


def _fails_with_one_line(args, needle):
    r = _run(args)
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], lines
    return lines[0]


@pytest.mark.parametrize("frame", ["stated", "paper"])
def test_lqr_json(frame):
    r = _run(["penducobot", "lqr", "--Q", "1,1e-11,1e-8,0.1", "--R", "1e-9", "--frame", frame,
              "--g", "9.81", "--theta0-deg", "-45", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["frame"] == frame and out["g"] == 9.81 and out["controllable"] is True
    assert out["state"] == list(pb.FRAMES[frame])
    assert np.shape(out["A"]) == (4, 4) and np.shape(out["B"]) == (4, 1)
    A, B, K = np.array(out["A"]), np.array(out["B"]), np.array(out["K"])
    # the printed gain solves the Riccati equation of the printed A, B
    S = scipy.linalg.solve_continuous_are(A, B, np.diag([1, 1e-11, 1e-8, 0.1]), [[1e-9]])
    np.testing.assert_allclose(K, (B.T @ S).ravel() / 1e-9, rtol=1e-5)
    ev = np.array([complex(*e) for e in out["closed_loop_eigenvalues"]])
    closed = np.linalg.eigvals(A - B @ K[None])
    np.testing.assert_allclose(np.sort_complex(ev), np.sort_complex(closed), rtol=1e-8)
    assert np.all(ev.real < 0)
    # A, B really are the linearisation at -45 deg in that frame
    A_api, _ = pb.linearize(-math.pi / 4, pb.PenducobotParams(), frame)
    np.testing.assert_allclose(A, A_api)


def test_lqr_plain_text_and_bad_input():
    r = _run(["penducobot", "lqr"])
    assert r.exit_code == 0 and "K[theta]" in r.stdout
    _fails_with_one_line(["penducobot", "lqr", "--frame", "polar"], "frame")
    _fails_with_one_line(["penducobot", "lqr", "--Q", "1,2,3"], "--Q")
    _fails_with_one_line(["penducobot", "lqr", "--Q", "1,a,3,4"], "--Q")
    _fails_with_one_line(["penducobot", "lqr", "--R", "0"], "R")
    _fails_with_one_line(["penducobot", "lqr", "--g", "-1"], "g")


def test_penducobot_simulate_writes_csv_png_summary(tmp_path):
    r = _run(["penducobot", "simulate", "--push", "sine", "--weights", "2", "--out",
              str(tmp_path), "--duration", "6", "--dt", "2e-3"])
    assert r.exit_code == 0, r.output
    df = pd.read_csv(tmp_path / "trajectory.csv")
    assert len(df) == 3001
    for c in ("t", "F_h", "theta_d", "theta_nl", "phi_nl", "tau_nl", "theta_lin", "tau_lin"):
        assert c in df.columns
    assert (tmp_path / "trajectory.png").stat().st_size > 1000
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["weights"] == 2 and s["metrics"]["nonlinear"]["theta_err_peak"] < 1e-3
    assert s["metrics"]["nonlinear"]["theta_err_peak"] == pytest.approx(
        np.abs(df["theta_nl"] - df["theta_d"]).max(), rel=1e-6)
    _fails_with_one_line(["penducobot", "simulate", "--weights", "3", "--out", str(tmp_path)],
                         "weights")
    _fails_with_one_line(["penducobot", "simulate", "--push", "step", "--out", str(tmp_path)],
                         "push")


def test_otg_simulate_sine_and_csv(tmp_path):
    r = _run(["otg", "simulate", "--force", "sine", "--out", str(tmp_path / "a"),
              "--duration", "10"])
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert s["transitions"] == 8
    assert [e["to"] for e in s["events"][:4]] == ["rise", "cruise", "fall", "stop"]
    df = pd.read_csv(tmp_path / "a" / "otg.csv")
    assert df["speed"].max() == pytest.approx(0.2)
    assert (tmp_path / "a" / "otg.png").exists()
    # a recorded force: a 1-D push column 'F'
    t = np.arange(0, 3.0, 0.01)
    pd.DataFrame({"t": t, "F": np.where((t > 0.5) & (t < 2.0), 8.0, 0.0)}).to_csv(
        tmp_path / "f.csv", index=False)
    r = _run(["otg", "simulate", "--force", str(tmp_path / "f.csv"), "--out",
              str(tmp_path / "b"), "--f-th-down", "3"])
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert s["dt"] == pytest.approx(0.01)
    assert [(round(e["t"], 6), e["to"]) for e in s["events"]] == [
        (0.51, "rise"), (1.11, "cruise"), (2.0, "fall"), (2.3, "stop")]


def test_otg_bad_input_exits_2(tmp_path):
    out = str(tmp_path / "o")
    _fails_with_one_line(["otg", "simulate", "--force", "sine", "--out", out,
                          "--f-th-up", "3", "--f-th-down", "4"], "f_th_down")
    _fails_with_one_line(["otg", "simulate", "--force", "sine", "--out", out,
                          "--eps-r", "0"], "eps_r")
    _fails_with_one_line(["otg", "simulate", "--force", "sine", "--out", out,
                          "--eps-f", "-0.1"], "eps_f")
    _fails_with_one_line(["otg", "simulate", "--force", str(tmp_path / "none.csv"), "--out",
                          out], "no such file")
    bad = tmp_path / "bad.csv"
    bad.write_text("t,G\n0,1\n0.1,2\n")
    _fails_with_one_line(["otg", "simulate", "--force", str(bad), "--out", out], "'Fx'")
    bad.write_text("time,Fx\n0,1\n0.1,2\n")
    _fails_with_one_line(["otg", "simulate", "--force", str(bad), "--out", out], "'t'")
    bad.write_text("t,Fx,Fy\n0,1,0\n0.1,abc,0\n0.2,1,0\n")
    _fails_with_one_line(["otg", "simulate", "--force", str(bad), "--out", out], "row 2")
    bad.write_text("t,Fx\n0,1\n0.1,\n0.2,1\n")
    _fails_with_one_line(["otg", "simulate", "--force", str(bad), "--out", out], "missing")
    bad.write_text("t,Fx\n0,1\n0.1,1\n0.3,1\n")
    _fails_with_one_line(["otg", "simulate", "--force", str(bad), "--out", out], "equal steps")
