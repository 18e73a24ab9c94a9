"""The event-controlled trajectory generator [J14] (model.md §2): oracles, not self-agreement."""

from __future__ import annotations

import math

import jax
import numpy as np
import pytest

from hrcmap._errors import InputError
from hrcmap._x64 import float64
from hrcmap.kinds import otg as otg_kind
from hrcmap.sim import otg

DT = 1e-3
V0 = 0.2
EPS_R, EPS_F = 0.6, 0.3

# q(s) = 10 s^3 - 15 s^4 + 6 s^5 as numpy polynomial coefficients (highest power first):
# the derivative oracle below is numpy's polyder, independent of hrcmap's closed forms.
QUINTIC = np.array([6.0, -15.0, 10.0, 0.0, 0.0, 0.0])


def _step_push(t, t_on, t_off, level=10.0):
    return np.where((t >= t_on) & (t < t_off), level, 0.0)


# --------------------------------------------------------------------------- profile


def test_quintic_boundary_values_and_derivatives():
    s = np.array([0.0, 1.0])
    np.testing.assert_allclose(np.asarray(otg.quintic(s)), [0.0, 1.0], atol=0)
    grid = np.linspace(0, 1, 101)
    for fn, order in ((otg.quintic, 0), (otg.quintic_ds, 1), (otg.quintic_ds2, 2)):
        oracle = np.polyval(np.polyder(QUINTIC, order) if order else QUINTIC, grid)
        np.testing.assert_allclose(float64(lambda f=fn: np.asarray(f(grid)))(), oracle,
                                   atol=1e-12)
    # First and second derivatives vanish at both ends (zero acceleration and jerk there).
    for order in (1, 2):
        np.testing.assert_allclose(np.polyval(np.polyder(QUINTIC, order), s), 0.0, atol=0)
    # autodiff agrees with the closed-form derivative in the interior
    d = float64(lambda: float(jax.grad(otg.quintic)(0.3)))()
    assert d == pytest.approx(np.polyval(np.polyder(QUINTIC), 0.3), rel=1e-12)


def test_profile_extrema_against_polynomial_oracle():
    dv, T = 0.7, 0.45
    ext = otg.profile_extrema(dv, T)
    s = np.linspace(0, 1, 200001)
    acc = dv / T * np.polyval(np.polyder(QUINTIC, 1), s)
    jerk = dv / T**2 * np.polyval(np.polyder(QUINTIC, 2), s)
    snap = dv / T**3 * np.polyval(np.polyder(QUINTIC, 3), s)
    assert ext["acc_max"] == pytest.approx(acc.max(), rel=1e-9)
    assert ext["jerk_max"] == pytest.approx(np.abs(jerk).max(), rel=1e-9)
    assert ext["snap_max"] == pytest.approx(np.abs(snap).max(), rel=1e-9)
    assert s[np.argmax(jerk)] == pytest.approx(ext["jerk_s"][0], abs=1e-5)
    assert s[np.argmin(jerk)] == pytest.approx(ext["jerk_s"][1], abs=1e-5)
    # the numbers themselves: 15/8, 10/sqrt(3), 60
    assert ext["jerk_max"] == pytest.approx(10 / math.sqrt(3) * dv / T**2)


def test_generated_rise_jerk_matches_closed_form():
    t = np.arange(3001) * DT
    r = otg.simulate(_step_push(t, 0.5, 10.0), DT)
    k0 = int(round(0.5 / DT))
    n = int(round(EPS_R / DT))
    v = r["speed"][k0:k0 + n + 1]
    jerk = np.diff(v, 2) / DT**2
    ext = otg.profile_extrema(V0, EPS_R)
    assert np.abs(jerk).max() == pytest.approx(ext["jerk_max"], rel=2e-3)
    acc = np.diff(v) / DT
    assert acc.max() == pytest.approx(ext["acc_max"], rel=1e-4)


# --------------------------------------------------------------------------- automaton


def test_step_push_follows_hand_written_event_sequence():
    t = np.arange(7001) * DT
    r = otg.simulate(_step_push(t, 1.0, 4.0), DT)
    assert otg.transition_times(r["phase"], DT) == [
        pytest.approx((1.0, "stop", "rise")), pytest.approx((1.6, "rise", "cruise")),
        pytest.approx((4.0, "cruise", "fall")), pytest.approx((4.3, "fall", "stop"))]
    k = {name: int(round(x / DT)) for name, x in
         (("rise", 1.0), ("cruise", 1.6), ("fall", 4.0), ("stop", 4.3))}
    sp, ap = r["speed"], r["acceleration_profile"][:, 0]
    # boundary values of each ramp and zero acceleration at every phase end
    assert sp[k["rise"]] == 0.0 and sp[k["cruise"]] == pytest.approx(V0, abs=1e-15)
    assert sp[k["fall"]] == pytest.approx(V0) and sp[k["stop"]] == pytest.approx(0, abs=1e-15)
    for idx in k.values():
        assert ap[idx] == pytest.approx(0.0, abs=1e-12)
    # halfway through the rise, q(1/2) = 1/2
    assert sp[k["rise"] + 300] == pytest.approx(V0 / 2, abs=1e-14)
    # finite-difference acceleration near the phase ends is ~0 (one sample of the ramp)
    a = r["acceleration"][:, 0]
    assert abs(a[k["rise"]]) < 1e-3 and abs(a[k["cruise"]]) < 1e-3
    # displacement: V0 (eps_r/2 + cruise + eps_f/2), since the mean of q over [0, 1] is 1/2
    expected = V0 * (EPS_R / 2 + (4.0 - 1.6) + EPS_F / 2)
    assert r["position"][-1, 0] == pytest.approx(expected, abs=V0 * DT)
    assert r["position"][-1, 1] == 0.0
    # explicit Euler: p_{k+1} = p_k + dt v_k
    np.testing.assert_allclose(np.diff(r["position"][:, 0]), DT * r["velocity"][:-1, 0],
                               atol=1e-15)


def test_push_ending_during_rise_gives_a_continuous_fall():
    t = np.arange(3001) * DT
    r = otg.simulate(_step_push(t, 1.0, 1.3), DT)
    assert [e[1:] for e in otg.transition_times(r["phase"], DT)] == [
        ("stop", "rise"), ("rise", "fall"), ("fall", "stop")]
    k_fall = int(round(1.3 / DT))
    # the fall starts at the rise's speed, V0 q(0.3/0.6) = V0/2 ...
    assert r["speed"][k_fall] == pytest.approx(V0 / 2, abs=1e-14)
    # ... lasts eps_f ...
    assert otg.transition_times(r["phase"], DT)[2][0] == pytest.approx(1.3 + EPS_F)
    # ... and the speed is continuous: no jump larger than the profile's slope allows
    bound = otg.profile_extrema(V0, EPS_R)["acc_max"] * DT * 1.01
    assert np.abs(np.diff(r["speed"])).max() <= bound


def test_negative_push_and_two_dimensional_collinearity():
    t = np.arange(4001) * DT
    r = otg.simulate(-_step_push(t, 0.2, 3.0), DT)
    assert r["velocity"][:, 0].min() == pytest.approx(-V0) and r["velocity"][:, 0].max() == 0
    # a push whose direction turns slowly: the velocity stays collinear with it
    ang = 0.4 * t
    F = 10.0 * np.stack([np.cos(ang), np.sin(ang)], axis=-1) * (t[:, None] < 3.0)
    r = otg.simulate(F, DT)
    moving = np.isin(r["phase"], (otg.RISE, otg.CRUISE)) & (r["speed"] > 0)
    v, Fm = r["velocity"][moving], F[moving]
    cross = v[:, 0] * Fm[:, 1] - v[:, 1] * Fm[:, 0]
    assert np.abs(cross).max() < 1e-12
    assert np.all(np.einsum("ij,ij->i", v, Fm) > 0)
    np.testing.assert_allclose(np.arctan2(v[:, 1], v[:, 0]), np.arctan2(Fm[:, 1], Fm[:, 0]),
                               atol=1e-12)
    np.testing.assert_allclose(r["theta_h"][moving], np.arctan2(Fm[:, 1], Fm[:, 0]),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), r["speed"][moving], rtol=1e-12)


def _alternating(t, f_th, delta=0.05, t_on=1.0):
    k = np.arange(t.size)
    k_on = int(round(t_on / DT))
    sign = np.where((k - k_on) % 2 == 0, 1.0, -1.0)
    return np.where(k >= k_on, f_th + delta * sign, 0.0)


def test_chatter_without_hysteresis_hand_written_sequence():
    # |F| alternates f_th +- 0.05 sample by sample from t = 1 s. Single threshold: rise at
    # k=1000, fall at 1001 (next sample is below), the fall lasts 300 samples -> stop at
    # 1301 (odd offset, below), rise at 1302, fall at 1303, ... : period 302 samples.
    f_th = 4.475
    t = np.arange(2500) * DT
    r = otg.simulate(_alternating(t, f_th), DT, otg.OTGParams(f_th, f_th))
    expected = []
    k = 1000
    while True:
        ev = [(k, "stop", "rise"), (k + 1, "rise", "fall"), (k + 301, "fall", "stop")]
        if ev[0][0] >= t.size:
            break
        expected += [e for e in ev if e[0] < t.size]
        k += 302
    got = [(int(round(x / DT)), a, b) for x, a, b in otg.transition_times(r["phase"], DT)]
    assert got == expected
    # the first fall starts from the speed one sample into the rise
    s = DT / EPS_R
    assert r["speed"][1001] == pytest.approx(V0 * (10 * s**3 - 15 * s**4 + 6 * s**5), rel=1e-12)


def test_hysteresis_removes_the_chatter():
    f_th = 4.475
    t = np.arange(2500) * DT
    r = otg.simulate(_alternating(t, f_th), DT, otg.OTGParams(f_th, f_th - 0.5))
    assert [(round(x, 9), a, b) for x, a, b in otg.transition_times(r["phase"], DT)] == [
        (1.0, "stop", "rise"), (1.6, "rise", "cruise")]


def test_seeded_noise_near_threshold_with_and_without_hysteresis():
    sigma = 0.1
    t, F = otg.sine_force(duration=10.0, dt=DT)
    kw = dict(noise_std=sigma, n_seeds=4, seed=3)
    no_h = otg.chatter(F, DT, otg.OTGParams(4.475, 4.475), **kw)
    wide = otg.chatter(F, DT, otg.OTGParams(4.475, 4.475 - 10 * sigma), **kw)
    # a clean sine: two pushes, each stop -> rise -> cruise -> fall -> stop
    assert no_h["transitions_clean"][0] == 8 and wide["transitions_clean"][0] == 8
    assert no_h["spurious_mean"][0] > 0 and no_h["chatter_fraction"][0] > 0
    assert wide["spurious_mean"][0] == 0 and wide["chatter_fraction"][0] == 0
    assert wide["rises_mean"][0] == 2
    # same seed, same numbers; another seed, other noise
    again = otg.chatter(F, DT, otg.OTGParams(4.475, 4.475), **kw)
    for key in no_h:
        np.testing.assert_array_equal(again[key], no_h[key])
    # one seed: the batched statistics equal a plain run on that same noisy signal
    one = otg.chatter(F, DT, otg.OTGParams(4.475, 4.475), noise_std=sigma, n_seeds=1, seed=3)
    r = otg.simulate(F + sigma * np.asarray(otg._noise(3, 1, F.shape[0]))[0], DT)
    assert one["transitions_mean"][0] == otg.count_transitions(r["phase"])


def test_batched_equals_point_by_point():
    t = np.arange(3000) * DT
    forces = np.stack([_step_push(t, 0.3, 2.0), 5.0 * np.sin(3 * t), -_step_push(t, 1, 1.2)])
    prm = otg.OTGParams(np.array([4.475, 3.0, 2.0]), np.array([4.475, 2.0, 1.0]),
                        np.array([0.6, 0.2, 0.5]), np.array([0.3, 0.4, 0.1]),
                        np.array([0.2, 1.0, 0.5]))
    batch = otg.simulate(forces, DT, prm)
    for i in range(3):
        one = otg.simulate(forces[i], DT, otg.OTGParams(*(float(v[i]) for v in prm)))
        for key in ("phase", "speed", "velocity", "position", "acceleration"):
            np.testing.assert_array_equal(batch[key][i], one[key])
    assert batch["speed"].dtype == np.float64


def test_bad_input_raises_input_error():
    F = np.zeros(10)
    with pytest.raises(InputError) as e:
        otg.simulate(F, DT, otg.OTGParams(f_th_up=3.0, f_th_down=4.0))
    assert e.value.field == "otg.f_th_down"
    for bad in ({"eps_r": 0.0}, {"eps_f": -1.0}, {"V0": 0.0}):
        with pytest.raises(InputError, match="must be > 0"):
            otg.simulate(F, DT, otg.OTGParams()._replace(**bad))
    with pytest.raises(InputError):
        otg.simulate(F, 0.0)
    with pytest.raises(InputError):
        otg.simulate(np.array([1.0, np.nan]), DT)


def _sweep_params(n, **over):
    P = {k: np.full(n, v[0]) for k, v in otg_kind.SWEEP_PARAMETERS.items()}
    P.update({k: np.asarray(v, float) for k, v in over.items()})
    return P


def test_sweep_adapter_shapes_determinism_and_trend():
    P = _sweep_params(4, hysteresis=[0.0, 0.5, 1.5, 2.0], n_seeds=[4, 4, 2, 3])
    opts = {"duration": 10.0}
    out = otg_kind.evaluate_sweep(P, opts)
    assert set(out) == set(otg_kind.SWEEP_OUTPUTS)
    assert all(v.shape == (4,) and v.dtype == np.float64 for v in out.values())
    # every fall ends inside the horizon (2 s of quiet tail): two pushes, 8 transitions
    assert np.all(out["transitions_clean"] == 8)
    assert out["spurious_mean"][0] > 0
    assert out["spurious_mean"][2] == 0 and out["spurious_mean"][3] == 0
    # chunking does not change the numbers (a resumed sweep is identical)
    chunked = otg_kind.evaluate_sweep(P, {**opts, "batch_size": 3})
    for k in out:
        np.testing.assert_array_equal(out[k], chunked[k])
    with pytest.raises(InputError):
        otg_kind.evaluate_sweep(_sweep_params(1, hysteresis=[5.0]), opts)
    with pytest.raises(InputError):
        otg_kind.evaluate_sweep(P, {"nonsense": 1})
