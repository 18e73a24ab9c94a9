"""Validation of ``admittance`` runs on the UR5 (docs/model.md §7.2, issue #11).

The experiment, summaries and comparison are those of :mod:`._validate` (its module
docstring); what differs is the law and the reduced model:

- **MuJoCo**: the admittance law runs at the control rate on the x axis
  (:class:`._controllers.AdmittanceController`: exact first-order filter and exact
  virtual dynamics per tick, tracked by the computed-torque inner loop of the ``osc``
  controller), coupled to the same simulated hand (:class:`._hand.SimHand`, Z23 eq. 3,
  F = -K_HR (x_R + x_H) unfiltered).
- **Reduced**: the kind's own linear model, :data:`hrcmap.kinds.KINDS` ``["admittance"]``
  (states x_R, x_H, v_R, v_H, F_f; without the filter, tau_f = 0, the first four), its
  analysis (verdict, spectral abscissa, boundary, force_eq: the stored variables of a
  run) and its trajectory integrated exactly (matrix exponential of the system augmented
  by b).

A stable point starts at rest with the hand relaxed (all states 0, so F = F_f = 0); an
unstable one at its equilibrium A x + b = 0 with x_R displaced by :data:`PERTURB` = 10 um
(the filter at the equilibrium force), on both models. The unstable MuJoCo run also ends
(as diverged) when a joint torque reaches :data:`TORQUE_STOP` = 0.8 of its limit: a light
virtual mass on a stiff hand oscillates at tens of Hz, where the wrist torques saturate at
a few newtons of hand force, after which the law is no longer what the model says; the
small start leaves two to three decades of growth to fit before that.

``--controller``: an admittance run is always validated with its own law; its inner loop
is the ``osc`` computed torque, so ``osc`` (the default) is accepted and ``velocity`` is
refused with one line (:func:`check_admittance_controller`).
"""

from __future__ import annotations

import math
import types

import numpy as np
import scipy.linalg

from .._errors import InputError
from ..kinds import KINDS
from ..kinds.admittance import Admittance
from ..kinds.base import check_ranges
from ..sim._params import CoupledParams

__all__ = ["is_admittance", "check_admittance_controller", "check_admittance_values",
           "admittance_reduced", "simulate_reduced_admittance", "validate_admittance_point"]

_HAND = ("K_Hp", "K_Hd", "K_Hf", "K_HR", "x_Hr", "x_Rr")
PERTURB = 1e-5      # m: displacement of an unstable point's start from its equilibrium
TORQUE_STOP = 0.8   # fraction of the torque limits that ends an unstable run


def is_admittance(kind) -> bool:
    """Whether `kind` (a :class:`hrcmap.kinds.Kind`) is validated by this module."""
    return isinstance(kind, Admittance)


def check_admittance_controller(controller: str) -> None:
    """Refuse ``--controller velocity`` for an admittance run (module docstring).

    **Arguments:** `controller`: the ``--controller`` value.
    """
    if controller == "velocity":
        raise InputError("controller", "an admittance run is validated with its own law on "
                                       "the computed-torque inner loop; use --controller osc "
                                       "(the default)")


def check_admittance_values(values: dict, prefix: str = "points") -> dict:
    """Check an admittance point's values against the kind's ranges.

    **Arguments:** `values`: ``{name: float}`` (names of the kind's parameters);
    `prefix`: the field prefix of an error.

    **Returns:** every parameter of the kind (defaults for the rest) as floats.
    """
    kind = KINDS["admittance"]
    params = kind.parameters()
    for name in values:
        if name not in params:
            raise InputError(f"{prefix}.{name}", "is not a parameter of kind 'admittance'")
    try:
        check_ranges(params, values, {})
    except InputError as exc:
        raise InputError(f"{prefix}.{exc.field.split('.', 1)[1]}", exc.message) from None
    return {**kind.defaults(), **{k: float(v) for k, v in values.items()}}


def _one(values: dict) -> dict:
    return {k: np.array([float(v)]) for k, v in values.items()}


def admittance_reduced(values: dict) -> dict:
    """The kind's analysis of one point and its linear model.

    **Arguments:** `values`: every parameter of the admittance kind (floats).

    **Returns:** ``{"stable", "spectral_abscissa", "boundary", "force_eq", "x_R_eq",
    "A", "b", "filter"}``: the kind's outputs (:meth:`Admittance.evaluate`, as a run
    stores them) and the matrices of its state (n = 5 with the filter, 4 without).
    """
    kind = KINDS["admittance"]
    # evaluate() reads only these two fields of a SweepConfig; every parameter is given.
    cfg = types.SimpleNamespace(fixed={}, simulate=None)
    out = kind.evaluate(_one(values), cfg)
    filt = float(values["tau_f"]) > 0
    A, b = kind._matrices(_one(values), filt)
    res = {k: float(out[k][0]) for k in ("spectral_abscissa", "force_eq", "x_R_eq")}
    res.update(stable=bool(out["stable"][0]), boundary=int(out["boundary"][0]),
               A=A[0], b=b[0], filter=filt)
    return res


def simulate_reduced_admittance(A, b, z0, t, K_HR: float) -> dict:
    """The kind's linear model x' = A x + b from `z0`, exactly at the evenly spaced times `t`.

    **Arguments:** `A` (n, n), `b` (n,), `z0` (n,): the model and its initial state (states
    as the kind's, x_R, x_H, v_R, v_H[, F_f]); `t`: sample times (s); `K_HR`: the coupling
    stiffness (N/m) for F.

    **Returns:** ``{"t", "x_R", "v_R", "x_H", "F"}`` as :func:`._validate.simulate_reduced`;
    samples after |x_R| exceeds 1e6 m are NaN.
    """
    n = A.shape[0]
    Z = np.zeros((n + 1, n + 1))
    Z[:n, :n] = A
    Z[:n, n] = b
    t = np.asarray(t, dtype=float)
    z = np.append(np.asarray(z0, dtype=float), 1.0)
    out = np.full((len(t), n + 1), np.nan)
    if len(t):
        out[0] = z
    if len(t) > 1:
        Phi = scipy.linalg.expm(Z * (t[1] - t[0]))
        for i in range(1, len(t)):
            z = Phi @ z
            if np.abs(z[0]) > 1e6:
                break
            out[i] = z
    return {"t": t, "x_R": out[:, 0], "v_R": out[:, 2], "x_H": out[:, 1],
            "F": -K_HR * (out[:, 0] + out[:, 1])}


def _start(res: dict):
    """Initial state of both models (module docstring)."""
    n = res["A"].shape[0]
    if res["stable"]:
        return np.zeros(n)
    try:
        xe = np.linalg.solve(res["A"], -res["b"])
    except np.linalg.LinAlgError:
        xe = np.zeros(n)
    if not np.all(np.isfinite(xe)) or np.abs(xe).max() > 1e3:
        xe = np.zeros(n)
    xe[2:4] = 0.0
    xe[0] += PERTURB
    return xe


def validate_admittance_point(values: dict, *, rate=1000, mass_scale=1.0, noise_std=0.0,
                              bias=0.0, b_HR=0.0, duration=None, label="point",
                              keep_runs=False, robot="ur5-light") -> dict:
    """One admittance point on MuJoCo and on the kind's model; a ``validation.json`` record.

    **Arguments:**

    - `values`: the point's admittance parameters (others take the kind's defaults).
    - `rate`, `mass_scale`, `noise_std`, `bias`, `b_HR`, `robot`: the MuJoCo set-up
      (:func:`._validate.simulate_mujoco`).
    - `duration`: simulated seconds (default from the kind's spectral abscissa, as
      :mod:`._validate`).
    - `label`, `keep_runs`: as :func:`._validate.validate_point`.

    **Returns:** the record of :func:`._validate.validate_point` with ``controller =
    "admittance"``, ``inner_loop = "osc"``, ``kind = "admittance"`` and the kind's
    parameters under ``params``.
    """
    from ._validate import _agree, _duration, simulate_mujoco, summarise

    v = check_admittance_values(values, prefix="point")
    res = admittance_reduced(v)
    z0 = _start(res)
    T = _duration(res) if duration is None else float(duration)
    hand = CoupledParams.create(**{k: v[k] for k in _HAND})
    F_f0 = float(z0[4]) if res["filter"] else 0.0
    mj = simulate_mujoco(hand, T, x_R0=float(z0[0]), x_H0=float(z0[1]), rate=rate,
                         mass_scale=mass_scale, noise_std=noise_std, bias=bias, b_HR=b_HR,
                         robot=robot, admittance={k: v[k] for k in ("M_d", "D_d", "K_d",
                                                                     "tau_f")}
                         | {"F_f0": F_f0},
                         torque_stop=None if res["stable"] else TORQUE_STOP)
    red_run = simulate_reduced_admittance(res["A"], res["b"], z0, mj["t"], v["K_HR"])
    if mj["diverged"]:
        dev = np.abs(red_run["x_R"] - z0[0])
        red_run["diverged"] = bool(np.nanmax(dev, initial=0.0) > 0.9 * _bound())
    red_s = summarise(red_run)
    red = {"stable": res["stable"], "force_eq": res["force_eq"],
           "force_eq_analysis": res["force_eq"],
           "growth_rate": red_s["growth_rate"] if not res["stable"] else math.nan,
           "spectral_abscissa": res["spectral_abscissa"], "boundary": res["boundary"],
           "trajectory_stable": red_s["stable"]}
    mj_s = summarise(mj, force_key="f_meas")
    mj_s.update(duration_s=float(mj["t"][-1]) if len(mj["t"]) else 0.0,
                diverged=bool(mj["diverged"]), max_torque_fraction=mj["tau_max_frac"],
                real_time_factor=mj["real_time_factor"],
                mujoco_warnings=len(mj["mujoco_warnings"]))
    rec = {"label": label, "robot": robot, "kind": "admittance", "params": dict(v),
           "environment": "none", "controller": "admittance", "inner_loop": "osc",
           "rate": rate, "mass_scale": float(mass_scale), "b_HR": float(b_HR),
           "reduced": red, "mujoco": mj_s, "agree": _agree(red, mj_s)}
    if keep_runs:
        rec["_runs"] = {"mujoco": mj, "reduced": red_run}
    return rec


def _bound() -> float:
    from ._validate import BOUND

    return BOUND
