"""``hrcmap sweep`` / ``plot`` end to end: examples, store layout, bad input, resume."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

from hrcmap.analysis import analyze
from hrcmap.cli import cli
from hrcmap.sim import CoupledParams
from hrcmap.sweeps import open_run

SMALL = ["--set", "sweep.K_Rp.num=11", "--set", "sweep.K_Rf.num=16",
         "--set", "simulate.duration=1.0"]


def run(*args):
    result = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    return result


def test_example_fig4_builds_the_maps(tmp_path):
    out = tmp_path / "run"
    res = run("sweep", "--example", "zhao2023-fig4", "--out", out, "--quiet", *SMALL)
    assert res.exit_code == 0, res.output
    ds = open_run(out)
    assert list(ds.sizes) == ["K_Rp", "K_Rf"] and ds.sizes["K_Rp"] == 11
    for v in ["mode", "stable", "spectral_abscissa", "criterion_stable", "boundary", "x_R_eq",
              "x_H_eq", "force_eq", "force_peak", "force_final", "diverged", "switches"]:
        assert v in ds, v
    assert ds["stable"].dtype == bool and ds["mode"].dtype == np.int8
    assert ds.attrs["config_hash"] and "[sweep.K_Rp]" in ds.attrs["config_toml"]
    assert ds.attrs["hrcmap_version"]
    # The stored numbers are the analysis of the grid points.
    KRp, KRf = np.meshgrid(ds.K_Rp.values, ds.K_Rf.values, indexing="ij")
    ref = analyze(CoupledParams.create(K_Rp=KRp, K_Rf=KRf, K_Rd=10.0, x_Hr=0.1))
    np.testing.assert_array_equal(ds["stable"].values, ref["stable"])
    np.testing.assert_allclose(ds["force_eq"].values, ref["force_eq"], equal_nan=True)
    man = json.loads((out / "manifest.json").read_text())
    assert man["config_hash"] == ds.attrs["config_hash"] and man["complete"]
    assert man["points_per_second"] > 0 and "jax" in man["versions"] and man["chunks"]


def test_example_fig5_sweeps_theta(tmp_path):
    out = tmp_path / "run"
    res = run("sweep", "--example", "zhao2023-fig5", "--out", out, "--quiet",
              "--set", "sweep.theta_mod.num=37", "--set", "simulate.duration=0.5")
    assert res.exit_code == 0, res.output
    ds = open_run(out)
    assert list(ds.sizes) == ["theta_mod"]
    np.testing.assert_allclose(ds["K_Rp"].values, 10 * np.sin(ds.theta_mod.values), atol=1e-12)
    assert set(np.unique(ds["mode"].values)) >= {1, 2, 3, 4}


def test_config_file_with_log_axis_and_values(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("""
[model]
K_Rf = 1.0
[sweep.K_Rp]
start = 0.1
stop = 10.0
num = 5
log = true
[sweep.K_Hd]
values = [10.0, 50.0]
""")
    out = tmp_path / "run"
    assert run("sweep", cfg, "--out", out, "--quiet").exit_code == 0
    ds = open_run(out)
    np.testing.assert_allclose(ds.K_Rp.values, np.geomspace(0.1, 10, 5))
    assert list(ds.K_Hd.values) == [10.0, 50.0] and "force_peak" not in ds


@pytest.mark.parametrize(("body", "needle"), [
    ("[model]\nK_Hpp = 1.0\n[sweep.K_Rp]\nvalues=[1.0]\n", "model.K_Hpp: unknown parameter"),
    ("[model]\nK_Hd = nan\n[sweep.K_Rp]\nvalues=[1.0]\n", "model.K_Hd"),
    ("[model]\nK_Hd = -2.0\n[sweep.K_Rp]\nvalues=[1.0]\n", "model.K_Hd"),
    ("[sweep.K_Rp]\nstart=0.0\nstop=1.0\nnum=0\n", "sweep.K_Rp.num"),
    ("[sweep.K_Rp]\nvalues=[]\n", "sweep.K_Rp.values"),
    ("[sweep.K_Rp]\nvalues=[1.0]\n[simulate]\nscenario='fig99'\n", "simulate.scenario"),
    ("[sweep.K_Rp]\nvalues=[1.0]\n[simulat]\n", "did you mean 'simulate'"),
    ("[model]\nK_Rp = 1.0\n[sweep.K_Rp]\nvalues=[1.0]\n", "sweep.K_Rp"),
    ("[sweep.theta_mod]\nvalues=[1.0]\n[sweep.K_Rp]\nvalues=[1.0]\n", "K_nor/theta_mod"),
    ("[model]\n", "sweep"),
])
def test_bad_config_exits_2_and_writes_nothing(tmp_path, body, needle):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(body)
    out = tmp_path / "run"
    res = CliRunner().invoke(cli, ["sweep", str(cfg), "--out", str(out)])
    assert res.exit_code == 2
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in res.output
    assert not out.exists()


def test_unknown_key_suggests_the_closest_name(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[model]\nK_hd = 40.0\n[sweep.K_Rp]\nvalues=[1.0]\n")
    res = CliRunner().invoke(cli, ["sweep", str(cfg), "--out", str(tmp_path / "r")])
    assert res.exit_code == 2 and "did you mean 'K_Hd'" in res.output


def test_out_dir_holding_something_else_is_refused(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    res = CliRunner().invoke(cli, ["sweep", "--example", "zhao2023-fig4", "--out", str(out)])
    assert res.exit_code == 2 and "--out" in res.output
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def _grid(out, *extra):
    return run("sweep", "--example", "zhao2023-fig4", "--out", out, "--quiet",
               "--chunk-points", 40, *SMALL, *extra)


def _assert_same(a: Path, b: Path):
    da, db = open_run(a).load(), open_run(b).load()
    xr.testing.assert_identical(da, db)


def test_resume_after_stop_is_identical(tmp_path):
    full, part = tmp_path / "full", tmp_path / "part"
    assert _grid(full).exit_code == 0
    assert _grid(part, "--max-chunks", 2).exit_code == 0
    man = json.loads((part / "manifest.json").read_text())
    assert man["completed_chunks"] == 2 and not man["complete"]
    assert _grid(part, "--resume").exit_code == 0
    assert json.loads((part / "manifest.json").read_text())["complete"]
    _assert_same(full, part)


def test_resume_refuses_a_different_config(tmp_path):
    out = tmp_path / "run"
    assert _grid(out, "--max-chunks", 1).exit_code == 0
    res = CliRunner().invoke(cli, ["sweep", "--example", "zhao2023-fig4", "--out", str(out),
                                   "--resume", *SMALL, "--set", "K_Hd=40"])
    assert res.exit_code == 2 and "config differs" in res.output
    res = CliRunner().invoke(cli, ["sweep", "--example", "zhao2023-fig4", "--out", str(out),
                                   *SMALL])
    assert res.exit_code == 2 and "holds an hrcmap run" in res.output


def test_killed_run_resumes_to_the_same_store(tmp_path):
    full, part = tmp_path / "full", tmp_path / "part"
    assert _grid(full).exit_code == 0
    cmd = [sys.executable, "-m", "hrcmap.cli", "sweep", "--example", "zhao2023-fig4", "--out",
           str(part), "--quiet", "--chunk-points", "40", *SMALL]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list((part / "chunks").glob("*.done"))) < 1:
        time.sleep(0.002)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(list((part / "chunks").glob("*.done")))
    manifest = json.loads((part / "manifest.json").read_text())
    # The kill landed mid-run: some chunks done, not all, the run not marked complete.
    assert 1 <= done < manifest["n_chunks"] and not manifest.get("complete")
    res = _grid(part, "--resume")
    assert res.exit_code == 0, res.output
    _assert_same(full, part)


def test_dask_executor_gives_the_same_store(tmp_path):
    pytest.importorskip("distributed")
    a, b = tmp_path / "a", tmp_path / "b"
    assert _grid(a).exit_code == 0
    assert _grid(b, "--executor", "dask").exit_code == 0
    _assert_same(a, b)


def test_plot_writes_a_map(tmp_path):
    out = tmp_path / "run"
    assert _grid(out).exit_code == 0
    png = tmp_path / "stable.png"
    res = run("plot", out, "stable", "--out", png)
    assert res.exit_code == 0 and png.stat().st_size > 10_000
    res = CliRunner().invoke(cli, ["plot", str(out), "stabel", "--out", str(png)])
    assert res.exit_code == 2 and "did you mean 'stable'" in res.output
