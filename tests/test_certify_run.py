"""``hrcmap certify RUN_DIR``: per-point certificates added to a sweep store."""

import numpy as np
from click.testing import CliRunner

from hrcmap.cli import cli
from hrcmap.sweeps import open_run


def test_certify_run_dir_adds_verified_variables(tmp_path):
    out = tmp_path / "run"
    runner = CliRunner()
    res = runner.invoke(cli, ["sweep", "--example", "zhao2023-fig4", "--out", str(out),
                              "--quiet", "--chunk-points", "60", "--set", "sweep.K_Rp.num=9",
                              "--set", "sweep.K_Rf.num=13", "--set", "simulate.duration=0.5"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(cli, ["certify", str(out), "--quiet", "--periods", "0.002,0.008,0.05"])
    assert res.exit_code == 0, res.output
    ds = open_run(out)
    cert, stable = ds["certified"].values, ds["stable"].values
    # A certified point must be stable; on this grid every stable point is certified.
    assert not np.any(cert & ~stable) and np.all(cert[stable])
    alpha = ds["decay_rate"].values
    assert np.all(alpha[cert] > 0) and np.all(np.isnan(alpha[~cert]))
    # The decay rate never exceeds what the eigenvalues allow.
    assert np.all(alpha[cert] <= -ds["spectral_abscissa"].values[cert] * (1 + 1e-9))
    h = ds["max_stable_period"].values
    assert np.all(np.isin(h[cert], [0.0, 0.002, 0.008, 0.05]))


def test_certify_run_dir_bad_input(tmp_path):
    runner = CliRunner()
    empty = tmp_path / "empty"
    empty.mkdir()
    res = runner.invoke(cli, ["certify", str(empty)])
    assert res.exit_code == 2 and "holds no hrcmap run" in res.output
    res = runner.invoke(cli, ["certify", str(empty), "--periods", "x"])
    assert res.exit_code == 2 and "--periods" in res.output
