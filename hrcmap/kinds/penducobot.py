"""The ``penducobot`` kind: J14's LQR-tracked arm under a push, tracking error and torque
per grid point (docs/model.md §2). The dynamics, linearisation and LQR are
:mod:`hrcmap.sim.penducobot`; this file is what a sweep needs of them."""

from __future__ import annotations

import math

import numpy as np

from .._errors import InputError, suggest
from ..sim import otg as _otg
from ..sim.otg import _whole
from ..sim.penducobot import (
    PenducobotParams,
    _check_plant,
    closed_loop_metrics,
    controllability,
    linearize,
    lqr,
    validate_params,
)
from . import otg as _otg_kind
from ._simulator import SimulatorKind, param_specs

__all__ = ["Penducobot", "SWEEP_PARAMETERS", "SWEEP_OUTPUTS", "evaluate_sweep",
           "check_sweep_options"]

#: Sweepable per-point parameters: name -> (default, lo, hi, doc).
SWEEP_PARAMETERS: dict[str, tuple[float, float, float, str]] = {
    "q1": (1.0, 0.0, math.inf, "Q weight on the frame's 1st state (theta) (J14 Q1)"),
    "q2": (1e-11, 0.0, math.inf, "Q weight on the 2nd state (phi, or theta+alpha) (J14 Q1)"),
    "q3": (1e-8, 0.0, math.inf, "Q weight on the 3rd state (theta_dot) (J14 Q1)"),
    "q4": (1e-1, 0.0, math.inf, "Q weight on the 4th state (phi_dot or theta_dot+alpha_dot)"),
    "r": (1e-9, 0.0, math.inf, "R weight on the torque, > 0 (J14: 1e-9)"),
    "frame": (0.0, 0.0, 1.0, "LQR frame: 0 = stated (theta, phi, ...), 1 = paper "
                             "(theta, theta+alpha, ...) (rounded)"),
    "g": (9.81, 0.0, math.inf, "gravity [m/s^2] (the paper's figures: 9.8)"),
    "theta0_deg": (-45.0, -180.0, 180.0, "design and start angle of the arm [deg]"),
    "dtheta0_deg": (0.0, -180.0, 180.0, "initial offset of theta from theta0 [deg]"),
    "dphi0_deg": (0.0, -180.0, 180.0, "initial offset of phi from hanging [deg]"),
    "f_O": (0.8, 0.0, math.inf, "viscous friction at O [N m s/rad]"),
    "f_A": (0.8, 0.0, math.inf, "viscous friction at A [N m s/rad]"),
    # The push and the trajectory generator's settings are the OTG sweep's own entries.
    **{k: _otg_kind.SWEEP_PARAMETERS[k] for k in ("amplitude", "period", "f_th", "hysteresis",
                                              "eps_r", "eps_f")},
    "V0": (0.2, 0.0, math.inf, "OTG cruise speed of the joint [rad/s] (hrcmap default)"),
}

#: Outputs of :func:`evaluate_sweep`: name -> (unit, doc).
SWEEP_OUTPUTS: dict[str, tuple[str, str]] = {
    "theta_err_peak": ("rad", "peak |theta - theta_d|"),
    "theta_err_rms": ("rad", "RMS of theta - theta_d over the run"),
    "phi_err_peak": ("rad", "peak |phi - phi_d| (phi_d = -theta_d, pendulum hanging)"),
    "phi_err_rms": ("rad", "RMS of phi - phi_d"),
    "torque_peak": ("N m", "peak |tau| (feed-forward + feedback)"),
    "feedback_torque_peak": ("N m", "peak |u| of the LQR feedback alone"),
    "spectral_abscissa": ("1/s", "max Re of the design's closed-loop eigenvalues"),
    "fastest_pole": ("1/s", "max |eigenvalue| of the design's closed loop (RK4 needs "
                            "fastest_pole * dt below about 2.8, else the run diverges)"),
    "controllable": ("1", "1 if the linearisation at theta0 is controllable"),
    "diverged": ("1", "1 if the simulation left the finite range (or no LQR solution)"),
}

_SWEEP_OPTIONS = {"duration": 20.0, "dt": 1e-3, "plant": "nonlinear", "push_torque": False,
                  "batch_size": 64, "m": 10.0, "mu": 2.0, "l": 4.0, "L": 5.0, "h": 0.5}


def check_sweep_options(options: dict, field: str = "simulate") -> None:
    """Check the options of :func:`evaluate_sweep` (types, choices, step count and the
    geometry m, mu, l <= L, h) without running anything. **Raises:** InputError naming
    ``simulate.NAME``."""
    opt = {**_SWEEP_OPTIONS, **options}
    if not isinstance(opt["plant"], str) or opt["plant"] not in ("nonlinear", "linear"):
        raise InputError(f"{field}.plant", f"unknown plant {opt['plant']!r}; choose "
                                           "nonlinear or linear"
                                           f"{suggest(str(opt['plant']), ['nonlinear', 'linear'])}")
    if not isinstance(opt["push_torque"], bool):
        raise InputError(f"{field}.push_torque", f"must be true or false, got "
                                                 f"{opt['push_torque']!r}")
    _whole(opt["batch_size"], f"{field}.batch_size", 1)
    if opt["duration"] / opt["dt"] > _MAX_SAMPLES:
        raise InputError(f"{field}.dt", f"duration / dt = {opt['duration'] / opt['dt']:.3g} "
                                        f"steps is more than {_MAX_SAMPLES:.0e}; choose a "
                                        "larger dt or a shorter run")
    if opt["dt"] > opt["duration"]:
        raise InputError(f"{field}.dt", "must not exceed the duration")
    # The geometry too (l <= L, ...): refused here, before the sweep writes its store.
    validate_params(PenducobotParams(**{k: opt[k] for k in ("m", "mu", "l", "L", "h")}),
                    prefix=field)


_MAX_SAMPLES = 10**8  # RK4 steps per push; beyond this the batch does not fit in memory


def evaluate_sweep(params: dict, options: dict) -> dict:
    """Tracking error and torque of the LQR-tracked push, one value per grid point.

    Per point: LQR design in numpy (python-control), then all closed loops batched in JAX
    (chunks of ``batch_size``; the numbers do not depend on it). Points with no
    stabilising LQR solution get NaN metrics and ``diverged = 1``.

    **Arguments:**

    - `params`: every name of :data:`SWEEP_PARAMETERS` -> (N,) float64 array.
    - `options`: ``duration`` (20 s), ``dt`` (1e-3 s), ``plant`` ("nonlinear" or
      "linear"), ``push_torque`` (False), ``batch_size`` (64), and the fixed geometry
      ``m``, ``mu``, ``l``, ``L``, ``h``.

    **Returns:** every name of :data:`SWEEP_OUTPUTS` -> (N,) float64 array. Deterministic.
    """
    unknown = set(options) - set(_SWEEP_OPTIONS)
    if unknown:
        raise InputError("options", f"unknown penducobot sweep option(s) {sorted(unknown)}; "
                                    f"known: {sorted(_SWEEP_OPTIONS)}")
    opt = {**_SWEEP_OPTIONS, **options}
    _check_plant(opt["plant"])
    missing = set(SWEEP_PARAMETERS) - set(params)
    if missing:
        raise InputError("params", f"missing penducobot sweep parameter(s) {sorted(missing)}")
    P = {k: np.atleast_1d(np.asarray(params[k], dtype=np.float64)) for k in SWEEP_PARAMETERS}
    N = P["q1"].shape[0]
    for k, v in P.items():
        if v.shape != (N,):
            raise InputError("params", "all parameter arrays must be 1-D of equal length")
        if not np.all(np.isfinite(v)):
            raise InputError(f"model.{k}", "must be finite")
    if np.any(P["hysteresis"] > P["f_th"]):
        raise InputError("model.hysteresis", "the hysteresis width must not exceed f_th")
    if np.any(P["period"] <= 0):
        raise InputError("model.period", "must be > 0")
    dt, duration = float(opt["dt"]), float(opt["duration"])
    t, _ = _otg.sine_force(duration, dt)
    geo = {k: float(opt[k]) for k in ("m", "mu", "l", "L", "h")}

    out = {k: np.full(N, np.nan) for k in SWEEP_OUTPUTS}
    K = np.zeros((N, 4))
    ok = np.zeros(N, bool)
    for i in range(N):
        p_i = PenducobotParams(**geo, f_O=P["f_O"][i], f_A=P["f_A"][i], g=P["g"][i])
        frame = "paper" if round(P["frame"][i]) == 1 else "stated"
        try:
            d = lqr([P[f"q{j}"][i] for j in (1, 2, 3, 4)], P["r"][i], frame, p_i,
                    math.radians(P["theta0_deg"][i]))
        except InputError as exc:
            if exc.field in ("Q", "R", "theta0") and "no stabilising" in exc.message:
                out["controllable"][i] = float(controllability(
                    *linearize(math.radians(P["theta0_deg"][i]), p_i, "stated"))["controllable"])
                continue
            raise
        K[i] = d.K_stated
        ok[i] = True
        out["spectral_abscissa"][i] = float(np.max(d.eigenvalues.real))
        out["fastest_pole"][i] = float(np.max(np.abs(d.eigenvalues)))
        out["controllable"][i] = float(d.controllable)

    th0 = np.radians(P["theta0_deg"])
    x0 = np.stack([th0 + np.radians(P["dtheta0_deg"]), -th0 + np.radians(P["dphi0_deg"]),
                   0 * th0, 0 * th0], axis=-1)
    idx_ok = np.nonzero(ok)[0]
    n_ok = idx_ok.size
    metric_names = [k for k in SWEEP_OUTPUTS
                    if k not in ("spectral_abscissa", "fastest_pole", "controllable",
                                 "diverged")]
    if n_ok:
        bs = min(max(1, int(opt["batch_size"])), n_ok)
        for a in range(0, n_ok, bs):
            # Pad the last chunk with copies of its last point: one compiled shape.
            sel = idx_ok[np.minimum(np.arange(a, a + bs), n_ok - 1)]
            force = P["amplitude"][sel, None] * np.sin(2 * np.pi * t[None, :]
                                                       / P["period"][sel, None])
            pp = PenducobotParams(**{k: np.full(bs, v) for k, v in geo.items()},
                                  f_O=P["f_O"][sel], f_A=P["f_A"][sel], g=P["g"][sel])
            oo = _otg.OTGParams(P["f_th"][sel], P["f_th"][sel] - P["hysteresis"][sel],
                                P["eps_r"][sel], P["eps_f"][sel], P["V0"][sel])
            res = closed_loop_metrics(force, dt, K[sel], pp, oo, th0[sel], x0[sel],
                                      plant=opt["plant"], push_torque=bool(opt["push_torque"]))
            m = min(bs, n_ok - a)
            tgt = idx_ok[a:a + m]
            for k in metric_names:
                out[k][tgt] = res[k][:m]
    finite = np.all(np.isfinite(np.stack([out[k] for k in metric_names])), axis=0)
    out["diverged"] = (~finite).astype(float)
    return out


_UNITS = {"q1": "1", "q2": "1", "q3": "1", "q4": "1", "r": "1", "frame": "1", "g": "m/s^2",
          "theta0_deg": "deg", "dtheta0_deg": "deg", "dphi0_deg": "deg", "f_O": "N m s/rad",
          "f_A": "N m s/rad", "amplitude": "N", "period": "s", "f_th": "N", "hysteresis": "N",
          "eps_r": "s", "eps_f": "s", "V0": "rad/s"}


class Penducobot(SimulatorKind):
    """J14's penducobot tracking the generator's trajectory under LQR feedback."""

    name = "penducobot"
    description = "J14 penducobot: LQR tracking of the generated trajectory under a push"
    PARAMS = param_specs(SWEEP_PARAMETERS, _UNITS,
                         positive=("r", "g", "eps_r", "eps_f", "V0", "period"),
                         integer=("frame",))
    OUTPUTS = SWEEP_OUTPUTS
    OPTIONS = _SWEEP_OPTIONS
    chunk_size = 32
    check = staticmethod(check_sweep_options)
    evaluate_points = staticmethod(evaluate_sweep)
