"""``hrcmap validate`` and ``hrcmap report`` on real sweep runs (issues #9, #10): the point
validated is the one swept, strict JSON, input checked before anything is written, the kinds
each command supports, MuJoCo's log kept out of the working directory, outputs never written
through symbolic links, and one completeness check of a run."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from click.testing import CliRunner

pytest.importorskip("mujoco")

import mujoco  # noqa: E402

from hrcmap.cli import cli  # noqa: E402
from hrcmap.sweeps import open_run  # noqa: E402
from hrcmap.validation import capture_mujoco_warnings  # noqa: E402

# Z23 Fig. 7's scenario sets x_Hr = 0 and v_Hr = -0.02 over the registry's x_Hr = 0.1.
FIG7 = """
[sweep.K_Rp]
values = [20.0, 30.0]
[sweep.K_Rf]
values = [0.5, 1.0]
[simulate]
scenario = "fig7_workspace"
duration = 0.5
dt = 0.01
"""
OTG = """
[model]
kind = "otg"
n_seeds = 2
noise = 0.2
[sweep.hysteresis]
values = [0.0, 1.5]
[simulate]
duration = 2.0
"""
PENDUCOBOT = """
[model]
kind = "penducobot"
[sweep.q1]
values = [1.0, 10000.0]
[simulate]
duration = 1.0
"""
POINT = "K_Rp=30,K_Rf=1"


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def _sweep(tmp_path_factory, name, body, *extra):
    d = tmp_path_factory.mktemp(name)
    (d / "c.toml").write_text(body)
    res = invoke("sweep", d / "c.toml", "--out", d / "run", "--quiet", *extra)
    assert res.exit_code == 0, res.output
    return d / "run"


@pytest.fixture(scope="module")
def fig7(tmp_path_factory):
    return _sweep(tmp_path_factory, "fig7", FIG7)


@pytest.fixture(scope="module")
def kind_runs(tmp_path_factory):
    return {"otg": _sweep(tmp_path_factory, "otg", OTG),
            "penducobot": _sweep(tmp_path_factory, "pendu", PENDUCOBOT)}


def strict_json(path):
    """Parse `path`, refusing the non-standard NaN / Infinity literals."""

    def refuse(name):
        raise AssertionError(f"{path.name} holds the non-JSON literal {name}")

    return json.loads(path.read_text(), parse_constant=refuse)


def one_error_line(res, field):
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {field}"), res.stderr
    return lines[0]


def provoke_mujoco_warning():
    """A real MuJoCo warning: a free body stepped with a huge velocity."""
    m = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><freejoint/><geom size="0.1"/></body></worldbody></mujoco>')
    d = mujoco.MjData(m)
    d.qvel[:] = 1e300
    mujoco.mj_step(m, d)


# --------------------------------------------------------------------------- item 1, 3


def test_validate_runs_the_swept_point_with_the_scenarios_values(fig7, tmp_path):
    out = tmp_path / "val"
    res = invoke("validate", fig7, "--points", POINT, "--rate", "500", "--no-render",
                 "--out", out)
    assert res.exit_code == 0, res.output
    (rec,) = strict_json(out / "validation.json")
    strict_json(out / "summary.json")
    g = rec["params"]
    assert g["x_Hr"] == 0.0 and g["v_Hr"] == -0.02  # the scenario's, not the registry's 0.1
    assert (g["K_Rp"], g["K_Rf"]) == (30.0, 1.0)
    # Independent oracle: the sweep's stored analysis of that grid point.
    ds = open_run(fig7).sel(K_Rp=30.0, K_Rf=1.0).load()
    red = rec["reduced"]
    assert red["spectral_abscissa"] == float(ds["spectral_abscissa"])
    assert red["force_eq_analysis"] == float(ds["force_eq"]) == 0.0
    assert red["mode"] == int(ds["mode"]) and red["stable"] == bool(ds["stable"])
    # Under the ramp both models are compared over the same window, and agree.
    assert rec["mujoco"]["stable"] and rec["agree"]
    assert abs(rec["mujoco"]["force_eq"] - red["force_eq"]) < 0.05 * abs(red["force_eq"])


# --------------------------------------------------------------------------- item 4


@pytest.mark.parametrize("points,field", [
    (POINT + ",K_Hd=nan", "points"), (POINT + ",K_Hd=-5", "points.K_Hd"),
    (POINT + ",eps=5", "points.eps"), (POINT + ",K_Hd=inf", "points"),
    ("K_Rp=31,K_Rf=1", "points"), ("K_Rp=nan,K_Rf=1", "points"),
    (POINT + ",K_Rp=20", "points"), (POINT + ";K_Rp=20,K_Rf=0.5,K_HR=-1", "points.K_HR")])
def test_bad_point_values_write_nothing(fig7, tmp_path, points, field):
    out = tmp_path / "val"
    one_error_line(invoke("validate", fig7, "--points", points, "--out", out), field)
    assert not out.exists()


def test_bad_out_folder_writes_nothing(fig7, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("keep")
    one_error_line(invoke("validate", fig7, "--points", POINT, "--out", blocker / "sub"),
                   "--out")
    assert blocker.read_text() == "keep"
    link = tmp_path / "dangling"
    link.symlink_to(tmp_path / "nowhere")
    one_error_line(invoke("validate", fig7, "--points", POINT, "--out", link), "--out")
    one_error_line(invoke("validate", "--example", "ur5-assembly", "--out", link / "x"),
                   "--out")
    assert link.is_symlink() and not (tmp_path / "nowhere").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling", "file"]


# --------------------------------------------------------------------------- item 2


@pytest.mark.parametrize("kind", ["otg", "penducobot"])
def test_report_and_validate_on_other_kinds(kind_runs, tmp_path, kind):
    run = tmp_path / "run"
    shutil.copytree(kind_runs[kind], run)
    res = invoke("report", run)
    assert res.exit_code == 0, res.output
    html = (run / "report.html").read_text()
    assert "Configuration and versions" in html and "[sweep." in html
    ds = open_run(run)
    assert html.count("data:image/png;base64,") == len(ds.data_vars)  # one map a variable
    for v in ds.data_vars:
        assert f"<td>{v}</td>" in html  # the table of stored variables
    assert (run / "report.pdf").stat().st_size > 0
    out = tmp_path / "val"
    line = one_error_line(invoke("validate", run, "--out", out), "RUN_DIR")
    assert f"kind '{kind}' cannot be validated" in line and "kinds that can: coupled" in line
    assert not out.exists()


# --------------------------------------------------------------------------- item 5, 7


def test_capture_keeps_mujoco_log_out_of_the_cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with capture_mujoco_warnings() as got:
        provoke_mujoco_warning()
        with capture_mujoco_warnings() as inner:  # as simulate_mujoco inside validate_run
            provoke_mujoco_warning()
    assert len(inner) == 1 and len(got) == 2 and "QVEL" in got[0]
    assert list(tmp_path.iterdir()) == []
    provoke_mujoco_warning()  # the oracle: without the capture MuJoCo writes to the cwd
    assert [p.name for p in tmp_path.iterdir()] == ["MUJOCO_LOG.TXT"]


def test_validate_outputs_replace_links_and_keep_mujoco_log_in_out(fig7, tmp_path,
                                                                   monkeypatch):
    from hrcmap.validation import _validate

    real = _validate.simulate_mujoco

    def warning_run(*a, **k):
        out = real(*a, **k)
        provoke_mujoco_warning()
        return out

    monkeypatch.setattr(_validate, "simulate_mujoco", warning_run)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    out = tmp_path / "val"
    out.mkdir()
    names = ["validation.json", "summary.json", "point_0.png", "frame.png",
             "MUJOCO_LOG.TXT"]
    for n in names:
        (tmp_path / f"victim_{n}").write_text("precious")
        (out / n).symlink_to(tmp_path / f"victim_{n}")
    res = invoke("validate", fig7, "--points", POINT, "--rate", "500", "--out", out)
    assert res.exit_code == 0, res.output
    for n in names:
        assert (tmp_path / f"victim_{n}").read_text() == "precious", n
    summary = strict_json(out / "summary.json")
    written = names if summary["render"]["backend"] else names[:3] + names[4:]
    for n in written:
        assert (out / n).is_file() and not (out / n).is_symlink(), n
    assert summary["mujoco_warnings"] == 1
    assert "QVEL" in (out / "MUJOCO_LOG.TXT").read_text()
    assert list(cwd.iterdir()) == []
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary left


def test_report_replaces_planted_links(kind_runs, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(kind_runs["otg"], run)
    for n in ("report.html", "report.pdf"):
        (tmp_path / f"victim_{n}").write_text("precious")
        (run / n).symlink_to(tmp_path / f"victim_{n}")
    assert invoke("report", run).exit_code == 0
    for n in ("report.html", "report.pdf"):
        assert (tmp_path / f"victim_{n}").read_text() == "precious"
        assert (run / n).is_file() and not (run / n).is_symlink()
    assert (run / "report.pdf").read_bytes().startswith(b"%PDF")


# --------------------------------------------------------------------------- item 8


def _break(run, how):
    m = run / "manifest.json"
    if how == "no manifest":
        m.unlink()
    elif how == "manifest not JSON":
        m.write_text("{not json")
    elif how == "manifest not an object":
        m.write_text("[1, 2]")
    elif how == "incomplete":
        m.write_text(json.dumps({**json.loads(m.read_text()), "complete": False}))
    elif how == "no sweep.zarr":
        shutil.rmtree(run / "sweep.zarr")


@pytest.mark.parametrize("how", ["no manifest", "manifest not JSON", "manifest not an object",
                                 "incomplete", "no sweep.zarr"])
def test_report_and_validate_refuse_runs_that_are_not_complete(fig7, tmp_path, how):
    run = tmp_path / "run"
    shutil.copytree(fig7, run)
    _break(run, how)
    before = sorted(p.name for p in run.iterdir())
    one_error_line(invoke("report", run), "RUN_DIR")
    out = tmp_path / "val"
    one_error_line(invoke("validate", run, "--points", POINT, "--out", out), "RUN_DIR")
    assert sorted(p.name for p in run.iterdir()) == before and not out.exists()


def test_interrupted_sweep_is_refused(tmp_path):
    (tmp_path / "c.toml").write_text("[sweep.K_Rp]\nvalues = [1.0, 2.0]\n")
    res = invoke("sweep", tmp_path / "c.toml", "--out", tmp_path / "run", "--quiet",
                 "--chunk-points", "1", "--max-chunks", "1")
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "run" / "manifest.json").read_text())["complete"] is False
    line = one_error_line(invoke("report", tmp_path / "run"), "RUN_DIR")
    assert "not complete" in line
    assert not (tmp_path / "run" / "report.html").exists()
    assert np.isfinite(open_run(tmp_path / "run")["spectral_abscissa"].values).sum() == 1


def test_points_in_worker_processes_write_what_one_process_writes(fig7, tmp_path):
    """Points validated at once in spawned workers give the records, plots, frame and
    summary of the same points one after another in this process (all but the measured
    real-time factor); the progress names every point."""
    from hrcmap.validation import validate_run

    pts = "K_Rp=30,K_Rf=1;K_Rp=20,K_Rf=0.5;K_Rp=30,K_Rf=0.5"
    said = {1: [], 2: []}
    for w in (1, 2):
        validate_run(fig7, tmp_path / f"w{w}", points=pts, rate=500, workers=w,
                     progress=said[w].append)
    one, two = (strict_json(tmp_path / f"w{w}" / "validation.json") for w in (1, 2))
    assert len(one) == 3
    for a, b in zip(one, two, strict=True):
        a["mujoco"].pop("real_time_factor"), b["mujoco"].pop("real_time_factor")
        assert a == b
    files = sorted(p.name for p in (tmp_path / "w1").iterdir())
    assert files == sorted(p.name for p in (tmp_path / "w2").iterdir())
    for name in files:
        if name != "validation.json":
            assert ((tmp_path / "w1" / name).read_bytes()
                    == (tmp_path / "w2" / name).read_bytes()), name
    assert len(said[2]) == 3 and all("/3 (user): {'K_Rp'" in s for s in said[2])


def test_bad_worker_counts_write_nothing(fig7, tmp_path):
    out = tmp_path / "val"
    res = invoke("validate", fig7, "--points", POINT, "--workers", "0", "--out", out)
    one_error_line(res, "--workers")
    assert not out.exists()
