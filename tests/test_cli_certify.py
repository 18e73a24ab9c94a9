"""``hrcmap certify`` through click's CliRunner on a group built like the real one."""

from __future__ import annotations

import json

import click
import numpy as np
import pytest
import scipy.linalg as sla
from click.testing import CliRunner

from hrcmap.analysis._lmi_sampled import sampled_matrices
from hrcmap.cli import _Group
from hrcmap.cli.certify import command
from hrcmap.sim._coupled import system_matrices
from hrcmap.sim._params import CoupledParams

KEYS = {"name", "kind", "status", "solver_status", "P", "margins", "decay_rate",
        "dwell_time", "period", "vertices", "wall_time_s"}

ISSUE_CONFIG = """
[model]
K_Hd = 50.0

[certify.mode3_box]
kind = "region"
K_Rp = [1.0, 10.0]
K_Rf = [0.5, 10.0]

[certify.mode3_robust]
kind = "robust"
K_Rp = [1.0, 10.0]
K_Rf = [0.5, 10.0]
K_Hp = [5.0, 15.0]
K_HR = [15.0, 45.0]
"""


@pytest.fixture
def cli():
    @click.group(cls=_Group)
    def group():
        pass

    group.add_command(command)
    return group


def _run(cli, args):
    return CliRunner().invoke(cli, args, catch_exceptions=False)


def _model_params(v):
    return CoupledParams.create(**{k: x for k, x in v.items() if k != "mode"})


def _recheck(rec):
    """Rebuild every A from the record's vertices and re-check P (plain numpy); for a
    certified_scaled record the vertices are those of the certified (shrunk) box."""
    if rec["status"] not in ("certified", "certified_scaled"):
        return
    alpha = rec["decay_rate"] or 0.0
    if rec["kind"] == "sampled":
        v = rec["vertices"][0]
        Ad = sampled_matrices(v, rec["period"], law=rec["details"]["law"])[0]
        P = np.array(rec["P"])
        L = Ad.T @ P @ Ad - P
        assert np.linalg.eigvalsh(0.5 * (L + L.T))[-1] < 0
        return
    Ps = rec["P"] if rec["kind"] == "dwell" else [rec["P"]] * len(rec["vertices"])
    if rec["kind"] == "dwell":
        alpha = 0.0
    for P, v in zip(Ps, rec["vertices"], strict=True):
        P = np.array(P)
        A = system_matrices(_model_params(v))[0]
        assert np.linalg.eigvalsh(P)[0] > 0
        L = A.T @ P + P @ A + 2 * alpha * P
        assert np.linalg.eigvalsh(0.5 * (L + L.T))[-1] < 0
    if rec["kind"] == "dwell" and rec["dwell_time"]:
        As = [system_matrices(_model_params(v))[0] for v in rec["vertices"]]
        for i, j in rec["details"]["transitions"]:
            Phi = sla.expm(As[i] * rec["dwell_time"])
            G = Phi.T @ np.array(Ps[j]) @ Phi - np.array(Ps[i])
            assert np.linalg.eigvalsh(0.5 * (G + G.T))[-1] < 0


def test_example_runs_and_records_recheck(cli, tmp_path):
    out = tmp_path / "ex"
    r = _run(cli, ["certify", "--example", "zhao2023-modes", "--out", str(out)])
    assert r.exit_code == 0, r.output
    recs = json.loads((out / "certificates.json").read_text())
    assert len(recs) >= 10
    by = {x["name"]: x for x in recs}
    for rec in recs:
        assert set(rec) >= KEYS
        assert rec["status"] in ("certified", "certified_scaled", "not_certified",
                                 "solver_failed")
        assert rec["vertices"]
        _recheck(rec)
        # certified_scaled exactly when a box search certified less than the whole box
        scale = rec["details"].get("scale")
        if rec["details"].get("box_requested"):
            assert (rec["status"] == "certified_scaled") == (scale is not None and scale < 1)
    # Mode IV's 50 % human box is certified only on a smaller box: it says so, everywhere
    iv = by["mode_IV_robust_50pct"]
    assert iv["status"] == "certified_scaled" and 0 < iv["details"]["scale"] < 1
    lines = {ln.split()[0]: ln for ln in r.output.splitlines() if ln.strip()}
    assert "certified_scaled (box × " in lines["mode_IV_robust_50pct"]
    assert "requested K_Hp [5, 15]" in lines["mode_IV_robust_50pct"]
    assert by["mode_I_robust_50pct"]["status"] == "certified"
    assert " only on a smaller box (certified_scaled)" in r.output
    assert by["mode_IV_2.0_flutter"]["status"] == "not_certified"
    d = by["mode_IV_largest_interval"]["details"]
    assert d["interval"][1] <= d["theta_exact"] <= d["theta_c"]
    assert by["switch_I_II_III"]["status"] == "certified"


def test_config_file(cli, tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(ISSUE_CONFIG)
    r = _run(cli, ["certify", str(cfg), "--out", str(tmp_path / "o"), "--quiet"])
    assert r.exit_code == 0, r.output
    recs = json.loads((tmp_path / "o" / "certificates.json").read_text())
    assert [x["name"] for x in recs] == ["mode3_box", "mode3_robust"]
    assert len(recs[0]["vertices"]) == 4 and len(recs[1]["vertices"]) == 16
    for rec in recs:
        _recheck(rec)


BAD = {
    "lo_gt_hi": ('[certify.a]\nkind = "region"\nK_Rp = [10.0, 1.0]\n', "lo > hi"),
    "unknown_kind": ('[certify.a]\nkind = "regoin"\nK_Rp = [1.0, 2.0]\n', "did you mean"),
    "empty_family": ('[certify.a]\nkind = "region"\n', "empty family"),
    "empty_modes": ('[certify.a]\nkind = "switching"\nmodes = []\n', "empty family"),
    "unknown_key": ('[certify.a]\nkind = "region"\nK_Rpp = [1.0, 2.0]\n', "unknown key"),
    "no_families": ('[model]\nK_Hp = 10.0\n', "no families"),
    "bad_model": ('[model]\nK_Hpp = 1.0\n[certify.a]\nkind = "region"\nK_Rp = [1, 2]\n',
                  "unknown parameter"),
    "human_in_region": ('[certify.a]\nkind = "region"\nK_Hp = [1.0, 2.0]\n', "robust"),
    "negative_damping": ('[certify.a]\nkind = "sampled"\nperiod = 0.01\nlaw = "velocity"\n'
                         'd_v = -0.1\n', "d_v"),
    "late_bad_family": ('[certify.a]\nkind = "region"\nK_Rp = [1.0, 2.0]\n'
                        '[certify.b]\nkind = "sampled"\nperiod = -1.0\n', "positive"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_exits_2_and_writes_nothing(cli, tmp_path, case):
    text, msg = BAD[case]
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["certify", str(cfg), "--out", str(out)])
    assert r.exit_code == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and msg in lines[0]
    assert not out.exists()


def test_unknown_example_and_missing_out(cli, tmp_path):
    r = CliRunner().invoke(cli, ["certify", "--example", "nope", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and not (tmp_path / "x").exists()
    r = CliRunner().invoke(cli, ["certify", "--example", "zhao2023-modes"])
    assert r.exit_code == 2 and "--out" in r.stderr
