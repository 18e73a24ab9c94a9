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

from hrcmap import InputError
from hrcmap.cli import _Group  # noqa: E402  (InputError -> one line, exit 2)
from hrcmap.cli import otg as otg_cli
from hrcmap.cli import penducobot as pb_cli
from hrcmap.sim import otg as otg_sim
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
    _fails_with_one_line(["penducobot", "lqr", "--q", "1,2,3"], "--q")
    _fails_with_one_line(["penducobot", "lqr", "--Q", "1,a,3,4"], "--q")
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


# --------------------------------------------------------------------------- gain naming


def test_lqr_json_names_the_gain_the_paper_prints():
    r = _run(["penducobot", "lqr", "--frame", "paper", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert "K_printed_order" not in out
    # every gain sits beside the states its entries multiply
    for k, s in (("K", "state"), ("K_stated", "state_stated"), ("K_as_printed",
                                                                 "state_as_printed")):
        assert len(out[k]) == len(out[s]) == 4
    assert out["state_as_printed"] == ["theta", "theta_dot", "phi", "phi_dot"]
    assert out["state"] == ["theta", "theta_plus_alpha", "theta_dot", "theta_dot_plus_alpha_dot"]
    # The same feedback u = -K.state whatever the coordinates: written by hand from a
    # deviation (theta, phi, theta', phi'), alpha = theta + phi (deviations).
    th, ph, thd, phd = 0.1, -0.2, 0.3, 0.05
    named = {"theta": th, "phi": ph, "theta_dot": thd, "phi_dot": phd,
             "theta_plus_alpha": 2 * th + ph, "theta_dot_plus_alpha_dot": 2 * thd + phd}
    u = [sum(g * named[n] for g, n in zip(out[k], out[s], strict=True))
         for k, s in (("K", "state"), ("K_stated", "state_stated"),
                      ("K_as_printed", "state_as_printed"))]
    assert u[1] == pytest.approx(u[0], rel=1e-10) and u[2] == pytest.approx(u[0], rel=1e-10)
    # and it is not the paper frame's own gain merely reordered
    assert not np.allclose(out["K_as_printed"], np.array(out["K"])[[0, 2, 1, 3]], rtol=1e-3)
    r = _run(["penducobot", "lqr", "--frame", "paper"])
    assert "as J14 prints it" in r.stdout and "K[theta_dot] = " in r.stdout


# --------------------------------------------------------------------------- no stable loop


@pytest.mark.filterwarnings("error")  # a warning would be a second line on stderr
def test_lqr_without_a_stable_closed_loop_exits_2():
    line = _fails_with_one_line(["penducobot", "lqr", "--Q", "1e300,1,1,1"], "eigenvalue")
    assert line.startswith("error: --q: ")
    line = _fails_with_one_line(["penducobot", "lqr", "--theta0-deg", "0", "--f-O", "0",
                                 "--f-A", "0"], "not controllable")
    assert line.startswith("error: --theta0-deg: ") and "eigenvalue" in line
    # independent check: arm horizontal, no friction: the controllability matrix is singular
    A, B = pb.linearize(0.0, pb.PenducobotParams(f_O=0.0, f_A=0.0))
    ctrb = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(4)])
    assert np.linalg.svd(ctrb, compute_uv=False)[-1] < 1e-9 * np.linalg.norm(ctrb)
    _fails_with_one_line(["penducobot", "lqr", "--r", "1e-300"], "error: --r: ")
    with pytest.raises(InputError) as exc:
        pb.lqr((1e300, 1, 1, 1), 1e-9)
    assert exc.value.field == "Q"
    with pytest.raises(InputError) as exc:
        pb.lqr(pb.PAPER_WEIGHTS[1][0], 1e-300)
    assert exc.value.field == "R"


# --------------------------------------------------------------------------- --out


def _nothing_written(root, before):
    assert sorted(p.relative_to(root) for p in root.rglob("*")) == before


SIMS = {
    "otg": ["otg", "simulate", "--force", "sine", "--duration", "2"],
    "penducobot": ["penducobot", "simulate", "--duration", "0.5", "--dt", "5e-3"],
}


@pytest.mark.parametrize("kind", sorted(SIMS))
def test_out_beneath_a_file_or_at_a_dangling_link_exits_2(tmp_path, kind):
    (tmp_path / "file").write_text("x")
    (tmp_path / "link").symlink_to(tmp_path / "missing")
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    for out, needle in ((tmp_path / "file" / "sub", "beneath the file"),
                        (tmp_path / "link", "dangling"),
                        (tmp_path / "link" / "sub", "dangling")):
        _fails_with_one_line([*SIMS[kind], "--out", str(out)], needle)
        _nothing_written(tmp_path, before)
        assert not (tmp_path / "missing").exists()


@pytest.mark.parametrize("kind", sorted(SIMS))
def test_out_refuses_a_foreign_non_empty_folder(tmp_path, kind):
    # an unrelated summary.json, and a sweep's RUN_DIR
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "summary.json").write_text('{"mine": 1}')
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "manifest.json").write_text("{}")
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    for d in ("a", "run"):
        _fails_with_one_line([*SIMS[kind], "--out", str(tmp_path / d)], "not empty")
        _nothing_written(tmp_path, before)
    assert (tmp_path / "a" / "summary.json").read_text() == '{"mine": 1}'
    # its own earlier output may be overwritten
    r = _run([*SIMS[kind], "--out", str(tmp_path / "own")])
    assert r.exit_code == 0, r.output
    r = _run([*SIMS[kind], "--out", str(tmp_path / "own")])
    assert r.exit_code == 0, r.output


def test_otg_force_beyond_representable_exits_2(tmp_path):
    f = tmp_path / "f.csv"
    f.write_text("t,Fx,Fy\n0,1,0\n0.1,1e300,0\n0.2,1,0\n")
    line = _fails_with_one_line(["otg", "simulate", "--force", str(f), "--out",
                                 str(tmp_path / "o")], "row 2")
    assert "f.csv" in line and "'Fx'" in line
    assert not (tmp_path / "o").exists()
    # below the bound |F| stays finite and the speed is what the automaton commands
    f.write_text("t,F\n" + "".join(f"{k * 0.01:.2f},{1e150 if 10 <= k < 200 else 0}\n"
                                   for k in range(300)))
    r = _run(["otg", "simulate", "--force", str(f), "--out", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    df = pd.read_csv(tmp_path / "o" / "otg.csv")
    assert np.isfinite(df["F_mag"]).all()
    assert np.allclose(np.hypot(df["vx"], df["vy"]), df["speed"])
    _fails_with_one_line(["otg", "simulate", "--force", "sine", "--amplitude", "1e300",
                          "--out", str(tmp_path / "p")], "amplitude")
    with pytest.raises(InputError):
        otg_sim.simulate(np.full(10, 1e300), 0.01)


# --------------------------------------------------------------------------- sweep options


def _sweep(tmp_path, body):
    from hrcmap.cli import cli as main_cli

    cfg = tmp_path / "c.toml"
    cfg.write_text(body)
    out = tmp_path / "run"
    return CliRunner().invoke(main_cli, ["sweep", str(cfg), "--out", str(out), "--quiet"]), out


OTG_SWEEP = """
[model]
kind = "otg"
n_seeds = 2
[sweep.hysteresis]
values = [0.0, 1.0]
[simulate]
duration = 6.0
"""


def test_otg_sweep_tail_zero_is_allowed(tmp_path):
    res, out = _sweep(tmp_path, OTG_SWEEP + "tail = 0\n")
    assert res.exit_code == 0, res.output
    from hrcmap.sweeps import open_run

    # no quiet tail: the second push is cut at 6 s, its fall ends at 6.3 s, past the end
    ds = open_run(out)
    assert np.all(ds["transitions_clean"].values == 5)


@pytest.mark.parametrize(("extra", "needle"), [
    ("seed = 1e30\n", "simulate.seed"), ("seed = -1\n", "simulate.seed"),
    ("seed = 4294967296\n", "simulate.seed"), ("tail = -1.0\n", "simulate.tail"),
])
def test_otg_sweep_bad_options_write_nothing(tmp_path, extra, needle):
    res, out = _sweep(tmp_path, OTG_SWEEP + extra)
    assert res.exit_code == 2 and needle in res.output, res.output
    assert not out.exists()


def test_penducobot_sweep_geometry_checked_before_writing(tmp_path):
    res, out = _sweep(tmp_path, '[model]\nkind = "penducobot"\n[sweep.q1]\n'
                                'values = [1.0, 2.0]\n[simulate]\nduration = 1.0\nl = 6.0\n')
    assert res.exit_code == 2 and "simulate.l" in res.output, res.output
    assert not out.exists()


@pytest.mark.parametrize("kind", ["otg", "penducobot"])
def test_sweep_force_beyond_representable_is_refused_before_writing(tmp_path, kind):
    res, out = _sweep(tmp_path, f'[model]\nkind = "{kind}"\namplitude = 1e300\n'
                                '[sweep.eps_r]\nvalues = [0.5, 0.6]\n'
                                '[simulate]\nduration = 1.0\n')
    assert res.exit_code == 2 and "model.amplitude" in res.output, res.output
    assert not out.exists()
