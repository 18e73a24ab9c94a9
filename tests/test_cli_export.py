"""``hrcmap export``, ``hrcmap examples``, ``hrcmap compare`` (issue 12): the tables hold
the run's values (checked against the dataset and against numpy eigenvalues), the
templates parse to the examples, bad input is one line, exit 2, nothing written."""

import tomllib

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from hrcmap.cli import cli
from hrcmap.sweeps import EXAMPLES, example_text, open_run, parse_config, run_sweep

PAPER = dict(K_Hp=10.0, K_Hd=50.0, K_Hf=10.0, K_HR=30.0)


def _abscissa(K_Rp, K_Rf, K_Rd, K_Hp=10.0, K_Hd=50.0, K_Hf=10.0, K_HR=30.0):
    """max Re λ of the coupled model's A (model.md §1), written out here, numpy eigvals."""
    A = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0],
                  [-K_Rp - K_Rf * K_HR, -K_Rf * K_HR, -K_Rd, 0.0],
                  [-K_Hf * K_HR, -K_Hp - K_Hf * K_HR, 0.0, -K_Hd]])
    return float(np.linalg.eigvals(A).real.max())


def _sweep(out, K_Rd=10.0, nkp=9, nkf=31):
    cfg = tomllib.loads(example_text("zhao2023-fig4"))
    cfg.pop("simulate")  # analysis only: fast
    cfg["model"]["K_Rd"] = K_Rd
    cfg["sweep"]["K_Rp"]["num"] = nkp
    cfg["sweep"]["K_Rf"]["num"] = nkf
    run_sweep(parse_config(cfg), out, progress=False)
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("cli_export")
    return {"a": _sweep(base / "a"), "b": _sweep(base / "b", K_Rd=3.0),
            "other": _sweep(base / "other", nkp=7)}


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def one_line_error(res, field):
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {field}:"), res.stderr
    assert "Traceback" not in res.output


# --------------------------------------------------------------------------- export


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_export_one_row_per_grid_point(runs, tmp_path, fmt):
    out = tmp_path / f"t.{fmt}"
    res = invoke("export", runs["a"], "--format", fmt, "--out", out)
    assert res.exit_code == 0, res.output
    df = pd.read_csv(out) if fmt == "csv" else pd.read_parquet(out)
    ds = open_run(runs["a"]).load()
    assert list(df.columns) == ["K_Rp", "K_Rf"] + sorted(ds.data_vars)
    assert len(df) == 9 * 31 and f"{len(df)} rows" in res.output
    # Row k is grid point (i, j) in C order; each column is the stored variable there.
    kp, kf = np.meshgrid(ds.K_Rp.values, ds.K_Rf.values, indexing="ij")
    np.testing.assert_array_equal(df["K_Rp"], kp.ravel())
    np.testing.assert_array_equal(df["K_Rf"], kf.ravel())
    for v in ds.data_vars:
        np.testing.assert_array_equal(df[v].to_numpy(), ds[v].values.ravel(), err_msg=v)
    # Against an independent oracle: the stable column is numpy's verdict.
    want = [_abscissa(a, b, 10.0) < -1e-9 for a, b in zip(df.K_Rp, df.K_Rf, strict=True)]
    np.testing.assert_array_equal(df["stable"].to_numpy(bool), want)
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind


def test_export_selected_variables(runs, tmp_path):
    out = tmp_path / "sel.csv"
    res = invoke("export", runs["a"], "--vars", "stable,force_eq", "--vars", "mode",
                 "--out", out)
    assert res.exit_code == 0, res.output
    assert list(pd.read_csv(out).columns) == ["K_Rp", "K_Rf", "stable", "force_eq", "mode"]


def test_export_bad_input_writes_nothing(runs, tmp_path):
    out = tmp_path / "x.csv"
    one_line_error(invoke("export", runs["a"], "--vars", "stabel", "--out", out), "--vars")
    one_line_error(invoke("export", runs["a"], "--format", "xlsx", "--out", out), "--format")
    one_line_error(invoke("export", tmp_path / "nothing", "--out", out), "RUN_DIR")
    one_line_error(invoke("export", runs["a"], "--out", tmp_path), "--out")
    one_line_error(invoke("export", runs["a"], "--out", tmp_path / "no" / "x.csv"), "--out")
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- examples


def test_examples_lists_every_builtin():
    res = invoke("examples")
    assert res.exit_code == 0, res.output
    names = [ln.split()[0] for ln in res.output.splitlines()]
    assert set(EXAMPLES) | {"zhao2023-modes"} <= set(names)


@pytest.mark.parametrize("name", EXAMPLES)
def test_examples_template_is_the_example_commented(name, tmp_path):
    out = tmp_path / "study.toml"
    res = invoke("examples", name, "--out", out)
    assert res.exit_code == 0, res.output
    text = out.read_text()
    assert tomllib.loads(text) == tomllib.loads(example_text(name))  # same config
    assert text.count("#") > tomllib.loads(example_text(name)).__len__() + 2
    parse_config(tomllib.loads(text))
    if name.startswith("zhao2023"):
        assert "# human arm stiffness, Z23 eq. 3 [1/s^2]" in text


def test_examples_prints_the_template_without_out():
    res = invoke("examples", "zhao2023-fig5")
    assert res.exit_code == 0
    assert tomllib.loads(res.output) == tomllib.loads(example_text("zhao2023-fig5"))
    assert "# swept: mode angle θ = atan2(K_Rp, K_Rf) [rad]" in res.output
    assert "K_nor = 10.0                 # gain magnitude" in res.output


def test_examples_certificate_template(tmp_path):
    from hrcmap.analysis._lmi_families import example_config
    from hrcmap.analysis._lmi_families import parse_config as parse_cert

    out = tmp_path / "modes.toml"
    assert invoke("examples", "zhao2023-modes", "--out", out).exit_code == 0
    doc = tomllib.loads(out.read_text())
    assert doc == example_config("zhao2023-modes")
    parse_cert(doc)


def test_examples_bad_input_writes_nothing(tmp_path):
    one_line_error(invoke("examples", "zhao2023-fig44", "--out", tmp_path / "a.toml"), "NAME")
    one_line_error(invoke("examples", "--out", tmp_path / "a.toml"), "--out")
    one_line_error(invoke("examples", "zhao2023-fig4", "--out", tmp_path / "a.txt"), "--out")
    one_line_error(invoke("examples", "zhao2023-fig4", "--out", tmp_path), "--out")
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- compare


def test_compare_finds_where_and_how_far_the_boundary_moved(runs, tmp_path):
    out = tmp_path / "cmp"
    res = invoke("compare", runs["a"], runs["b"], "--out", out)
    assert res.exit_code == 0, res.output
    ds = open_run(runs["a"])
    kp, kf = np.meshgrid(ds.K_Rp.values, ds.K_Rf.values, indexing="ij")
    sa = np.array([_abscissa(a, b, 10.0) for a, b in zip(kp.ravel(), kf.ravel(),
                                                         strict=True)]) < -1e-9
    sb = np.array([_abscissa(a, b, 3.0) for a, b in zip(kp.ravel(), kf.ravel(),
                                                        strict=True)]) < -1e-9
    assert (sa != sb).sum() > 0  # K_Rd = 3 moves the flutter boundary
    table = pd.read_csv(out / "compare.csv")
    assert len(table) == (sa != sb).sum()
    assert set(zip(table.K_Rp, table.K_Rf, strict=True)) == set(
        zip(kp.ravel()[sa != sb], kf.ravel()[sa != sb], strict=True))
    np.testing.assert_array_equal(table["stable_A"], sa[sa != sb])
    assert f"{(sa != sb).sum()} of {sa.size} points differ" in res.output
    assert f"{(sa & ~sb).sum()} stable only in A, {(sb & ~sa).sum()} only in B" in res.output
    # How it moved: per K_Rp, the boundary in K_Rf of each run, within a fifth of a cell
    # of the true root (numpy, bisection), and the shift between them.
    moved = pd.read_csv(out / "boundary.csv")
    step = float(np.diff(ds.K_Rf.values)[0])
    errs = []
    for _, r in moved.iterrows():
        for col, K_Rd in (("K_Rf_A", 10.0), ("K_Rf_B", 3.0)):
            if np.isfinite(r[col]):
                lo = ds.K_Rf.values[ds.K_Rf.values <= r[col]].max()
                hi, g = lo + step, (lambda t, K_Rd=K_Rd, kp=r.K_Rp: _abscissa(kp, t, K_Rd))
                for _ in range(50):
                    m = (lo + hi) / 2
                    lo, hi = (m, hi) if np.sign(g(m)) == np.sign(g(lo)) else (lo, m)
                errs.append(abs(r[col] - lo) / step)
        if np.isfinite(r.K_Rf_A) and np.isfinite(r.K_Rf_B):
            assert r["shift"] == pytest.approx(r.K_Rf_B - r.K_Rf_A)
    assert len(errs) >= 10 and max(errs) < 0.25 and np.mean(errs) < 0.1
    assert (out / "compare.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_compare_same_run_agrees(runs, tmp_path):
    res = invoke("compare", runs["a"], runs["a"], "--out", tmp_path / "same")
    assert res.exit_code == 0 and res.output.startswith("0 of 279 points differ")
    assert len(pd.read_csv(tmp_path / "same" / "compare.csv")) == 0


def test_compare_bad_input_writes_nothing(runs, tmp_path):
    out = tmp_path / "cmp"
    one_line_error(invoke("compare", runs["a"], runs["other"], "--out", out), "RUN_B")
    one_line_error(invoke("compare", runs["a"], tmp_path / "none", "--out", out), "RUN_B")
    (tmp_path / "file").write_text("")
    one_line_error(invoke("compare", runs["a"], runs["b"], "--out", tmp_path / "file"),
                   "--out")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


# --------------------------------------------------------------------------- digits


#: A number printed with more digits than it means (0.1177743139445909, 2.1999999999999997).
LONG_NUMBER = r"\d\.\d{8,}"


def test_cli_output_prints_meaningful_digits(runs, tmp_path):
    import re

    outputs = [invoke("compare", runs["a"], runs["b"], "--out", tmp_path / "c").output,
               invoke("export", runs["a"], "--out", tmp_path / "e.csv").output,
               invoke("examples").output,
               invoke("penducobot", "lqr", "--theta0-deg", "-45.00000000001").output]
    for text in outputs:
        assert text and not re.search(LONG_NUMBER, text), text
