"""``[model] kind = "otg" | "penducobot"`` through the same sweep engine and store."""

import math
from functools import partial

import numpy as np
import pytest
from click.testing import CliRunner

from hrcmap.cli import cli
from hrcmap.kinds import otg as otg_kind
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


def _count_phase_changes(Fx, Fy, up, down, eps_r, eps_f, dt):
    """The automaton of model.md §2 as a plain loop: stop -> rise when |F| >= up; rise ->
    fall when |F| < down, -> cruise after eps_r; cruise -> fall when |F| < down; fall ->
    stop after eps_f (a ramp lasts round(eps / dt) samples). Returns (changes, rises)."""
    n_r, n_f = round(eps_r / dt), round(eps_f / dt)
    phase, k0, changes, rises = "stop", 0, 0, 0
    for k, (x, y) in enumerate(zip(Fx.tolist(), Fy.tolist(), strict=True)):
        mag = math.sqrt(x * x + y * y)
        new = phase
        if phase == "stop" and mag >= up:
            new = "rise"
        elif phase == "rise" and mag < down:
            new = "fall"
        elif phase == "rise" and k - k0 >= n_r:
            new = "cruise"
        elif phase == "cruise" and mag < down:
            new = "fall"
        elif phase == "fall" and k - k0 >= n_f:
            new = "stop"
        if new != phase:
            phase, k0, changes, rises = new, k, changes + 1, rises + (new == "rise")
    return changes, rises


def test_otg_chatter_sweep_matches_the_module(tmp_path):
    res, out = sweep(tmp_path, OTG, "--chunk-points", "1")
    assert res.exit_code == 0, res.output
    ds = open_run(out)
    assert list(ds.sizes) == ["hysteresis"]
    # Independent count: the same push and noise samples through a plain-python automaton.
    import jax

    dt, duration, tail, f_th = 1e-3, 6.0, 2.0, otg_kind.SWEEP_PARAMETERS["f_th"][0]
    t = np.arange(round((duration + tail) / dt) + 1) * dt
    clean = 10.0 * np.sin(2 * np.pi * t / 10.0) * (t <= duration + 0.5 * dt)
    with jax.enable_x64(True):
        noise = np.asarray(otg._noise(0, 4, t.size))  # the input, not the automaton
    for i, hyst in enumerate((0.0, 1.5)):
        count = partial(_count_phase_changes, up=f_th, down=f_th - hyst, eps_r=0.6,
                        eps_f=0.3, dt=dt)
        c0, r0 = count(clean, np.zeros_like(clean))
        noisy = [count(clean + 0.2 * noise[j, :, 0], 0.2 * noise[j, :, 1]) for j in range(4)]
        spur = np.array([c for c, _ in noisy]) - c0
        # first push: rise, cruise, fall, stop; the second is cut at 6 s while still
        # rising: rise, fall, stop
        assert ds["transitions_clean"].values[i] == c0 == 7
        assert ds["rises_clean"].values[i] == r0 == 2
        assert ds["spurious_mean"].values[i] == pytest.approx(spur.mean(), abs=1e-12)
        assert ds["spurious_max"].values[i] == spur.max()
        assert ds["chatter_fraction"].values[i] == pytest.approx(np.mean(spur != 0), abs=1e-12)
        assert ds["rises_mean"].values[i] == pytest.approx(np.mean([r for _, r in noisy]))
    assert ds["spurious_mean"].values[0] > 0  # the noise does make it chatter
    direct = otg_kind.evaluate_sweep(
        {k: np.full(2, v[0]) for k, v in otg_kind.SWEEP_PARAMETERS.items()}
        | {"hysteresis": np.array([0.0, 1.5]), "n_seeds": np.full(2, 4.0),
           "noise": np.full(2, 0.2)}, {"duration": 6.0})
    for k in otg_kind.SWEEP_OUTPUTS:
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
