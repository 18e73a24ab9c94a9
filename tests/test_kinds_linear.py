"""The linear kinds end to end: ``admittance`` (against numpy eigenvalues, solve_ivp and the
coupled kind under its mapping) and ``linear`` defined in the config; a kind defined in
Python; capabilities refused by name (issue 11)."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import LINEAR_MODEL
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from hrcmap.analysis import analyze
from hrcmap.cli import cli
from hrcmap.kinds import KINDS, register
from hrcmap.kinds._linear_kind import LinearKind
from hrcmap.kinds.base import ParamSpec
from hrcmap.sim import CoupledParams
from hrcmap.sweeps import open_run, parse_config, run_sweep

HAND = {"K_Hp": 10.0, "K_Hd": 50.0, "K_Hf": 10.0, "K_HR": 30.0, "x_Hr": 0.1}


def admittance_rhs(p):
    """The admittance loop written out independently of hrcmap (n = 5, or 4 without filter)."""
    def f(t, s):
        if p["tau_f"] > 0:
            xR, xH, vR, vH, Ff = s
        else:
            xR, xH, vR, vH = s
        F = -p["K_HR"] * (xR + xH)
        if p["tau_f"] == 0:
            Ff = F
        aR = (Ff - p["D_d"] * vR - p["K_d"] * (xR - p["x_Rr"])) / p["M_d"]
        aH = -p["K_Hp"] * (xH - p["x_Hr"]) - p["K_Hd"] * vH + p["K_Hf"] * F
        d = [vR, vH, aR, aH]
        if p["tau_f"] > 0:
            d.append((F - Ff) / p["tau_f"])
        return d
    return f


def jacobian(f, n):
    h = 1e-6
    z = np.zeros(n)
    return np.column_stack([(np.array(f(0, z + h * e)) - np.array(f(0, z - h * e))) / (2 * h)
                            for e in np.eye(n)])


def adm_config(axes: dict, fixed: dict, simulate=None):
    raw = {"model": {"kind": "admittance", **fixed},
           "sweep": {k: {"values": list(map(float, v))} for k, v in axes.items()}}
    if simulate:
        raw["simulate"] = simulate
    return parse_config(raw)


def test_admittance_verdict_and_abscissa_match_numpy():
    rng = np.random.default_rng(7)
    for tau in (0.0, 0.004, 0.05):
        M = np.geomspace(0.02, 20, 40) * rng.uniform(0.9, 1.1, 40)
        cfg = adm_config({"M_d": M}, {**HAND, "tau_f": tau, "D_d": 1.0, "K_d": 40.0,
                                      "K_HR": 3000.0})
        out = KINDS["admittance"].evaluate({"M_d": M}, cfg)
        for i, m in enumerate(M):
            p = {**HAND, "K_HR": 3000.0, "tau_f": tau, "D_d": 1.0, "K_d": 40.0, "x_Rr": 0.0,
                 "M_d": m}
            n = 5 if tau > 0 else 4
            A = jacobian(admittance_rhs(p), n)
            ev = np.linalg.eigvals(A)
            assert out["stable"][i] == (ev.real.max() < 0)
            np.testing.assert_allclose(out["spectral_abscissa"][i], ev.real.max(), rtol=1e-6,
                                       atol=1e-6)
        assert out["stable"].any() and (~out["stable"]).any() or tau == 0.0


@pytest.mark.parametrize("tau", [0.0, 0.02])
def test_admittance_simulation_matches_solve_ivp(tmp_path, tau):
    p = {**HAND, "M_d": 2.0, "D_d": 30.0, "K_d": 50.0, "x_Rr": 0.05, "tau_f": tau}
    cfg = adm_config({"K_d": [50.0]}, {k: v for k, v in p.items() if k != "K_d"},
                     simulate={"duration": 2.0, "dt": 1e-3, "integrator": "exact"})
    run_sweep(cfg, tmp_path / "r", progress=False)
    ds = open_run(tmp_path / "r")
    n = 5 if tau > 0 else 4
    ref = solve_ivp(admittance_rhs(p), (0, 2.0), np.zeros(n), method="DOP853", rtol=1e-11,
                    atol=1e-13)
    names = ["x_R", "x_H", "v_R", "v_H", "F_f"][:n]
    for j, s in enumerate(names):
        np.testing.assert_allclose(ds[f"{s}_final"].values[0], ref.y[j, -1], rtol=1e-7,
                                   atol=1e-10)
    if tau == 0:  # no filter: F_f is the coupling force itself
        F = -p["K_HR"] * (ref.y[0, -1] + ref.y[1, -1])
        np.testing.assert_allclose(ds["F_f_final"].values[0], F, rtol=1e-7)
    # At rest: the equilibrium the analysis reports.
    assert bool(ds["stable"].values[0])
    np.testing.assert_allclose(ds["force_eq"].values[0],
                               -p["K_HR"] * (ds["x_R_eq"].values[0] + ds["x_H_eq"].values[0]))


def test_admittance_without_filter_is_the_coupled_kind_under_the_mapping():
    rng = np.random.default_rng(11)
    K_Rp, K_Rf, K_Rd = rng.uniform(0, 10, 200), rng.uniform(0.05, 10, 200), rng.uniform(0, 40, 200)
    ref = analyze(CoupledParams.create(K_Rp=K_Rp, K_Rf=K_Rf, K_Rd=K_Rd, x_Rr=0.02, **HAND))
    sw = {"M_d": 1 / K_Rf, "K_d": K_Rp / K_Rf, "D_d": K_Rd / K_Rf}
    cfg = adm_config({"M_d": sw["M_d"][:1]}, {**HAND, "tau_f": 0.0, "x_Rr": 0.02})
    out = KINDS["admittance"].evaluate(sw, cfg)
    np.testing.assert_array_equal(out["stable"], ref["stable"])
    np.testing.assert_allclose(out["spectral_abscissa"], ref["spectral_abscissa"], rtol=1e-8,
                               atol=1e-10)
    for k in ("x_R_eq", "x_H_eq", "force_eq"):
        np.testing.assert_allclose(out[k], ref[k], rtol=1e-8, atol=1e-12, equal_nan=True)
    # boundary: a real root through zero is the coupled kind's divergence (det S <= 0).
    unstable = ~ref["stable"]
    np.testing.assert_array_equal(out["boundary"][unstable] == 1,
                                  ref["boundary"][unstable] == 1)


LINEAR = LINEAR_MODEL + """
[sweep.k]
start = 0.0
stop = 1000.0
num = 11

[sweep.c]
values = [-1.0, 0.0, 5.0]
"""


def test_linear_kind_end_to_end(tmp_path):
    runner = CliRunner()
    cfg = tmp_path / "lin.toml"
    cfg.write_text(LINEAR + "\n[simulate]\nduration = 3.0\ndt = 0.001\n")
    run = tmp_path / "run"
    res = runner.invoke(cli, ["sweep", str(cfg), "--out", str(run), "--quiet"])
    assert res.exit_code == 0, res.output
    ds = open_run(run).load()
    k, c = np.meshgrid(ds.k.values, ds.c.values, indexing="ij")
    m = 2.0
    assert ds["stable"].dtype == bool and ds["boundary"].dtype == np.int8
    np.testing.assert_array_equal(ds["stable"].values, (k > 0) & (c > 0))
    # The closed forms of m x'' + c x' + k x = k x_r.
    disc = c ** 2 - 4 * m * k
    sa = np.where(disc >= 0, (-c + np.sqrt(np.abs(disc))) / (2 * m), -c / (2 * m))
    np.testing.assert_allclose(ds["spectral_abscissa"].values, sa, atol=1e-8)
    st = ds["stable"].values
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = np.where(disc < 0, c / (2 * np.sqrt(k * m)), 1.0)
    np.testing.assert_allclose(ds["damping_ratio"].values[st], zeta[st], rtol=1e-7)
    np.testing.assert_allclose(ds["x_eq"].values[st], 0.1, rtol=1e-12)
    assert np.isnan(ds["x_eq"].values[~st]).all()
    # x(3 s) from the matrix exponential of [[A, b], [0, 0]], computed here with scipy.
    for i, j in zip(*np.nonzero(st), strict=True):
        M = np.zeros((3, 3))
        M[:2, :2] = [[0, 1], [-k[i, j] / m, -c[i, j] / m]]
        M[:2, 2] = [0, k[i, j] * 0.1 / m]
        ref = expm(3.0 * M)[:2, 2]
        np.testing.assert_allclose([ds["x_final"].values[i, j], ds["v_final"].values[i, j]],
                                   ref, rtol=1e-9, atol=1e-12)
    assert ds["boundary"].values[0, 2] == 1  # k = 0: a root at zero
    assert ds["boundary"].values[5, 0] == 2  # c < 0: a complex pair in the right half-plane
    for args in (["plot", str(run), "stable", "--out", str(tmp_path / "s.png")],
                 ["certify", str(run), "--quiet"], ["report", str(run)], ["check", str(run)]):
        res = runner.invoke(cli, args)
        assert res.exit_code == 0, (args, res.output)
    ds = open_run(run).load()
    assert not np.any(ds["certified"].values & ~ds["stable"].values)
    assert np.all(ds["certified"].values[st])
    for args, needle in ((["validate", str(run), "--out", str(tmp_path / "v")], "validated"),
                         (["certify", str(run), "--periods", "0.01"], "sampled-data")):
        res = runner.invoke(cli, args)
        lines = [ln for ln in res.output.splitlines() if ln.strip()]
        assert res.exit_code == 2 and len(lines) == 1 and needle in lines[0], res.output


@pytest.mark.parametrize("entry, token", [("__import__('os')", "__import__"),
                                          ("k.real", "real"), ("kk/m", "kk")])
def test_bad_entry_names_the_entry_and_the_token(tmp_path, entry, token):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(LINEAR.replace('"-k/m"', '"' + entry + '"'))
    res = CliRunner().invoke(cli, ["sweep", str(cfg), "--out", str(tmp_path / "r")])
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == 2 and len(lines) == 1, res.output
    assert lines[0].startswith("error: model.A[1][0]") and token in lines[0]
    assert not (tmp_path / "r").exists()


class Oscillator(LinearKind):
    """A damped oscillator written in Python (a user's own kind)."""

    name = "test-oscillator"
    description = "x'' + 2 zeta w x' + w^2 x = 0"
    state_names = ("x", "v")

    def parameters(self):
        return {"w": ParamSpec("w", 1.0, "natural frequency", "rad/s", 0.0, 100.0, True),
                "zeta": ParamSpec("zeta", 0.1, "damping ratio", "", -1.0, 10.0)}

    def matrices(self, values):
        w, z = np.asarray(values["w"]), np.asarray(values["zeta"])
        A = np.zeros(w.shape + (2, 2))
        A[..., 0, 1] = 1
        A[..., 1, 0], A[..., 1, 1] = -w ** 2, -2 * z * w
        return A, np.zeros(w.shape + (2,))


def test_a_kind_defined_in_python_runs_through_the_sweep_api(tmp_path):
    register(Oscillator(), replace=True)
    try:
        cfg = parse_config({"model": {"kind": "test-oscillator", "w": 3.0},
                            "sweep": {"zeta": {"values": [-0.5, 0.0, 0.3, 2.0]}}})
        ds = run_sweep(cfg, tmp_path / "r", progress=False).load()
        np.testing.assert_array_equal(ds["stable"].values, [False, False, True, True])
        np.testing.assert_allclose(ds["damping_ratio"].values[2], 0.3, rtol=1e-9)
        np.testing.assert_allclose(ds["spectral_abscissa"].values[3],
                                   -3.0 * (2.0 - np.sqrt(3.0)), rtol=1e-9)
    finally:
        KINDS.pop("test-oscillator")


def test_admittance_report_shows_the_filter_map_and_the_coupled_check(tmp_path):
    from hrcmap.reports._admittance import coupled_mapping_check
    from hrcmap.sweeps import Run

    cfg = parse_config({
        "model": {"kind": "admittance", "D_d": 1.0, "K_d": 40.0, "K_Hd": 5.0},
        "sweep": {"K_HR": {"values": [300.0, 3000.0]},
                  "M_d": {"start": 0.02, "stop": 20.0, "num": 7, "log": True},
                  "tau_f": {"values": [0.0, 0.01, 0.03]}}})
    run_sweep(cfg, tmp_path / "r", progress=False)
    ds = open_run(tmp_path / "r").load()
    st = ds["stable"].sel(K_HR=3000.0)
    assert bool(st.sel(tau_f=0.0).all())  # no filter: every virtual mass is stable here
    assert not bool(st.sel(tau_f=0.03).isel(M_d=0))  # filter + light mass + stiff hand
    assert bool(st.sel(tau_f=0.03).isel(M_d=-1))
    n, agree, diff = coupled_mapping_check(Run.open(tmp_path / "r"))
    assert (n, agree) == (14, 14) and diff < 1e-9
    res = CliRunner().invoke(cli, ["report", str(tmp_path / "r"), "--format", "html"])
    assert res.exit_code == 0, res.output
    html = (tmp_path / "r" / "report.html").read_text()
    assert "Force filter and coupled stability" in html
    assert "14 of 14 verdicts agree" in html and "K_HR = 3000" in html
