"""Every sub-command over grids on the exact edges of the model (issue 9): det S = 0,
Delta_3 = 0 (a pure imaginary pair), K_Rf = 0, K_Rp = 0, theta = pi, zero human gains and
one-point grids. Each command answers with exit code 0 or 2 (one line), never a traceback."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from hrcmap.analysis import analyze, edge_crossing
from hrcmap.cli import cli
from hrcmap.sim import CoupledParams

PAPER = {"K_Hp": 10.0, "K_Hd": 50.0, "K_Hf": 10.0, "K_HR": 30.0, "K_Rd": 10.0}


def _delta3_zero() -> tuple[float, float]:
    """Both float64 neighbours of the Delta_3 = 0 crossing on K_Rp = 10 (paper values)."""
    res = edge_crossing(CoupledParams.create(K_Rp=10.0, K_Rf=0.0, **PAPER),
                        CoupledParams.create(K_Rp=10.0, K_Rf=-3.0, **PAPER))
    assert int(res["crossing"]) == 2  # a complex pair crosses here
    k = float(np.asarray(res["params"].K_Rf))
    return k, float(np.nextafter(k, 0.0))


def _values(v) -> str:
    return "[" + ", ".join(repr(x) if not isinstance(x, str) else f'"{x}"' for x in v) + "]"


def _grids() -> dict[str, str]:
    d3 = _delta3_zero()
    model = "\n".join(f"{k} = {v!r}" for k, v in PAPER.items())
    return {
        # det S = 0 exactly at (1, -2) and (2, -4) with K_HR = 1; K_Rp = 0 and K_Rf = 0 rows.
        "detS": "[model]\nK_Hp = 10.0\nK_Hf = 10.0\nK_HR = 1.0\nK_Rd = 10.0\n"
                "[sweep.K_Rp]\nvalues = [0.0, 1.0, 2.0]\n"
                "[sweep.K_Rf]\nvalues = [-4.0, -2.0, 0.0, 1.0]\n"
                "[simulate]\nduration = 0.5\ndt = 0.001\n",
        # Delta_3 = 0 (both neighbours of the crossing) on the paper's values.
        "delta3": f"[model]\n{model}\n[sweep.K_Rp]\nvalues = [10.0]\n"
                  f"[sweep.K_Rf]\nvalues = {_values([d3[0], d3[1], 0.0])}\n",
        # theta = pi (K_Rp = 0 from sin pi, mode undefined), pi/2 (I/IV seam) and 0.
        "theta": f"[model]\n{model}\nK_nor = 10.0\n"
                 f"[sweep.theta_mod]\nvalues = [\"pi\", \"pi/2\", 0.0, 1.7994]\n"
                 f"[simulate]\nduration = 0.5\n",
        # No human at all: the hand's gains are zero.
        "nohuman": "[model]\nK_Hp = 0.0\nK_Hd = 0.0\nK_Hf = 0.0\n"
                   "[sweep.K_Rp]\nvalues = [0.0, 1.0]\n[sweep.K_Rf]\nvalues = [0.0, 1.0]\n",
        # A one-point grid.
        "onepoint": "[sweep.K_Rp]\nvalues = [1.0]\n",
    }


GRIDS = _grids()


def _ok(res, what):
    assert res.exit_code in (0, 2), f"{what}: exit {res.exit_code}\n{res.output}\n" \
                                    f"{res.exception!r}"
    assert "Traceback" not in res.output, what
    if res.exit_code == 2:
        lines = [ln for ln in res.output.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), (what, res.output)
    return res


def test_the_edge_points_are_what_their_names_say():
    # det S = 0 at (1, -2) with K_HR = 1: an eigenvalue at the origin, not stable.
    p = CoupledParams.create(K_Rp=1.0, K_Rf=-2.0, K_Hp=10.0, K_Hf=10.0, K_HR=1.0)
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-1 + 2, 2, -10.0, 0], [-10, -10 - 10, 0, -50]])
    assert abs(np.linalg.det(A)) < 1e-9 and not bool(analyze(p)["stable"])
    # Delta_3 = 0: the two neighbours straddle a pure imaginary pair.
    hi, lo = _delta3_zero()
    sa = [float(analyze(CoupledParams.create(K_Rp=10.0, K_Rf=k, **PAPER))["spectral_abscissa"])
          for k in (hi, lo)]
    assert max(abs(s) for s in sa) < 1e-6


@pytest.mark.parametrize("name", sorted(GRIDS))
def test_every_sub_command_on_an_edge_grid(tmp_path, name):
    runner = CliRunner()
    cfg = tmp_path / f"{name}.toml"
    cfg.write_text(GRIDS[name])
    run = tmp_path / "run"
    res = _ok(runner.invoke(cli, ["sweep", str(cfg), "--out", str(run), "--quiet"]), "sweep")
    assert res.exit_code == 0, res.output  # every edge grid is admissible
    _ok(runner.invoke(cli, ["check", str(run)]), "check")
    for var in ("stable", "force_eq", "spectral_abscissa", "mode"):
        _ok(runner.invoke(cli, ["plot", str(run), var, "--out", str(tmp_path / f"{var}.png")]),
            f"plot {var}")
    res = _ok(runner.invoke(cli, ["certify", str(run), "--quiet", "--periods", "0.002,0.02"]),
              "certify RUN_DIR")
    assert res.exit_code == 0, res.output
    res = _ok(runner.invoke(cli, ["certify", str(run), "--quiet", "--law", "velocity",
                                  "--periods", "0.002"]), "certify --law velocity")
    assert res.exit_code == 0, res.output
    res = _ok(runner.invoke(cli, ["report", str(run)]), "report")
    assert res.exit_code == 0, res.output
    _ok(runner.invoke(cli, ["check", str(run)]), "check after certify")


@pytest.mark.parametrize("point", ["K_Rp=1,K_Rf=-2,K_HR=1", "K_Rp=0,K_Rf=0",
                                   "K_Rp=1,K_Rf=1,K_Hp=0,K_Hd=0,K_Hf=0"])
def test_validate_on_edge_points(tmp_path, point):
    pytest.importorskip("mujoco")
    runner = CliRunner()
    cfg = tmp_path / "c.toml"
    cfg.write_text("[sweep.K_Rp]\nvalues = [0.0, 1.0]\n[sweep.K_Rf]\nvalues = [-2.0, 0.0, 1.0]\n")
    run = tmp_path / "run"
    assert runner.invoke(cli, ["sweep", str(cfg), "--out", str(run), "--quiet"]).exit_code == 0
    _ok(runner.invoke(cli, ["validate", str(run), "--points", point, "--no-render", "--out",
                            str(tmp_path / "v")]), f"validate {point}")


def test_certify_config_on_edges(tmp_path):
    runner = CliRunner()
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        "[model]\nK_Hp = 10.0\nK_Hf = 10.0\nK_HR = 1.0\n"
        "[certify.dets0]\nkind = \"region\"\nK_Rp = [1.0, 2.0]\nK_Rf = [-2.0, -1.0]\n"
        "[certify.origin]\nkind = \"region\"\nK_Rp = [0.0, 1.0]\nK_Rf = [0.0, 1.0]\n"
        "[certify.pi]\nkind = \"region\"\nK_nor = 10.0\ntheta_mod = [2.0, 3.14159]\n"
        "[certify.sampled]\nkind = \"sampled\"\nperiod = 0.01\nlaw = \"velocity\"\n"
        "K_Rp = 1.0\nK_Rf = -2.0\n")
    res = _ok(runner.invoke(cli, ["certify", str(cfg), "--out", str(tmp_path / "o"),
                                  "--quiet"]), "certify CONFIG")
    assert res.exit_code == 0, res.output
