"""``[model] kind = "otg" | "penducobot"`` through the same sweep engine and store."""

import numpy as np
import pytest
from click.testing import CliRunner

from hrcmap.cli import cli
from hrcmap.sim import otg
from hrcmap.sweeps import open_run


def sweep(tmp_path, body, *extra):
    cfg = tmp_path / "c.toml"
    cfg.write_text(body)
    out = tmp_path / "run"
    res = CliRunner().invoke(cli, ["sweep", str(cfg), "--out", str(out), "--quiet", *extra])
    return res, out


OTG = """
[model]
kind = "otg"
n_seeds = 4
noise = 0.2
[sweep.hysteresis]
values = [0.0, 1.5]
[simulate]
duration = 6.0
"""


def test_otg_chatter_sweep_matches_the_module(tmp_path):
    res, out = sweep(tmp_path, OTG, "--chunk-points", "1")
    assert res.exit_code == 0, res.output
    ds = open_run(out)
    assert list(ds.sizes) == ["hysteresis"]
    direct = otg.evaluate_sweep(
        {k: np.full(2, v[0]) for k, v in otg.SWEEP_PARAMETERS.items()}
        | {"hysteresis": np.array([0.0, 1.5]), "n_seeds": np.full(2, 4.0),
           "noise": np.full(2, 0.2)}, {"duration": 6.0})
    for k in otg.SWEEP_OUTPUTS:
        np.testing.assert_allclose(ds[k].values, direct[k], err_msg=k)
    # Hysteresis removes the chatter that noise near the threshold causes.
    assert ds["spurious_mean"].values[1] < ds["spurious_mean"].values[0]


def test_penducobot_lqr_sweep(tmp_path):
    res, out = sweep(tmp_path, """
[model]
kind = "penducobot"
[sweep.q1]
values = [1.0, 10000.0]
[simulate]
duration = 3.0
""")
    assert res.exit_code == 0, res.output
    ds = open_run(out)
    assert np.all(ds["spectral_abscissa"].values < 0)
    err = [v for v in ds.data_vars if v.startswith("theta") and "peak" in v][0]
    # A heavier weight on theta tracks theta more tightly.
    assert ds[err].values[1] < ds[err].values[0]


@pytest.mark.parametrize(("body", "needle"), [
    (OTG.replace("values = [0.0, 1.5]", "values = [0.0, 5.0]"), "hysteresis"),
    (OTG + "tail = -1.0\n", "simulate.tail"),
    (OTG + "dtt = 1.0\n", "simulate.dtt"),
    (OTG.replace("n_seeds = 4", "n_seeds = 2.5"), "model.n_seeds"),
    (OTG.replace("noise = 0.2", "eps_r = 0.0"), "model.eps_r"),
    (OTG.replace('kind = "otg"', 'kind = "otgg"'), "did you mean 'otg'"),
])
def test_bad_kind_config_exits_2_and_writes_nothing(tmp_path, body, needle):
    res, out = sweep(tmp_path, body)
    assert res.exit_code == 2 and needle in res.output, res.output
    assert not out.exists()
