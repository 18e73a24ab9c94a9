"""Validation of chosen sweep points on the simulated UR5 (model.md §4).

For a point (a full set of model parameters) the same experiment is run twice: on the
UR5 in MuJoCo (:class:`._controllers.Ur5Rig` with the simulated hand of
:mod:`._hand`, axis x of the world) and on the reduced model of model.md §1
(the linear system X' = A X + E X_r(t) + e, integrated exactly by a matrix exponential).
Both are summarised in the same way and compared.

**The experiment.** A stable point starts at rest at the home pose (x_R = 0) with the
hand relaxed (x_H = 0, so F = 0) and the references of the point (x_Rr, x_Hr, v_Rr,
v_Hr); it runs for clip(7 / |sigma|, 3 s, 20 s), sigma the reduced model's spectral
abscissa, so that the slowest mode has decayed to about 0.1 %. An unstable point starts
at its (unstable) equilibrium with x_R displaced by 1 mm (the home pose is taken as that
x_R; no inverse kinematics needed), and runs until the tool has moved 0.15 m from its
start or clip(8 / sigma, 2 s, 20 s) has passed.

**Summaries** (:func:`summarise`), the same for both models:

- ``growth_rate`` (1/s): least-squares slope of log |v_R - v_ss| over the last half of
  the record (v_ss the steady ramp velocity of the reduced model, 0 without ramps). The
  robot's velocity is used instead of its position so that no equilibrium has to be
  known (the MuJoCo one may differ). If at least three local maxima of |v_R - v_ss| fall
  in that window the fit uses only them: the envelope of an oscillation. NaN where the
  run settles, i.e. the fitted slope is below +0.02 1/s or the window's largest
  |v_R - v_ss| is below 1e-6 m/s, and the run did not leave the 0.15 m bound.
- ``stable``: the run settles (above).
- ``force_eq`` (N): for a stable run the mean force on the robot along the axis over
  the last 5 % of the run (MuJoCo: the tared sensor reading the controller sees; reduced:
  its F), NaN for an unstable run. The reduced record reports ``analyze``'s exact
  force_eq (NaN where there is no stable equilibrium) and its spectral abscissa. Under
  ramp references (v_Rr or v_Hr nonzero, e.g. scenario ``fig7_workspace``) the force
  keeps changing and there is no rest force: the reduced ``force_eq`` is then its
  trajectory's mean force over the same last 5 %, ``analyze``'s value is kept as
  ``force_eq_analysis``.

**Agreement** (``agree``): the verdicts are equal, and, when both are stable,
|F_mj - F_red| <= 0.05 |F_red| + 0.02 N; when both are unstable,
|g_mj - g_red| <= 0.10 |g_red| + 0.05 1/s (g the fitted growth rates).

**Points** ``auto`` (:func:`pick_points`): deep stable (the stable grid point farthest,
in grid coordinates normalised to [0, 1] per dimension, from every unstable one), near
the divergence boundary and near the flutter boundary (the stable point closest to a
``boundary == 1`` / ``== 2`` point among those with spectral abscissa <= -0.25 1/s and
|x_R,eq| <= 0.09 m (0.6 of the bound, room for overshoot), so that the run settles
within 20 s inside the workspace; a point is
used once), and one unstable point per boundary kind (``unstable (divergence side)``:
det S <= 0; ``unstable (det S > 0 side)``: which need not oscillate), the one
closest to the stable set among those with growth rate 0.3 ... 6 1/s, so that it grows
measurably within the bound.

**Environment.** A ``spring`` or ``wall`` environment of the run is applied to the tool
as the analytic force of :func:`hrcmap.sim._coupled.environment_force`, so that the
comparison isolates the robot's dynamics; MuJoCo contact is exercised by the assembly
workflows (:mod:`._assembly`).

**Rendering** (:func:`render_frame`): one frame of the first point's final state,
offscreen, in a subprocess with ``MUJOCO_GL=egl``, falling back to ``osmesa``.

**Velocity controller.** ``reduced`` is still the sweep's model (eq. 2); each record gets
a ``velocity_law`` entry with the verdict of the velocity law's own continuous model
(:func:`._controllers.velocity_law_matrices`), and :func:`velocity_chatter` shows the
sampled law chattering in Mode II for K_Rf b_HR above about 1.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import math
import os
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import numpy as np
import scipy.linalg
from scipy import ndimage

from .._errors import InputError, suggest
from .._io import atomic_path, check_output_dir, write_text_atomic
from ..analysis._stability import analyze
from ..sim._coupled import check_environment, environment_force
from ..sim._params import MODEL_FIELDS, POLAR, CoupledParams, resolve_gains, validate_values
from ._controllers import Ur5Rig, check_controller, check_rate, velocity_law_matrices
from ._hand import SimHand
from ._ur5_description import check_robot

__all__ = [
    "AXIS",
    "BOUND",
    "CHATTER_AMPLITUDE",
    "TOLERANCES",
    "load_run",
    "run_config",
    "point_params",
    "capture_mujoco_warnings",
    "write_mujoco_log",
    "parse_points",
    "pick_points",
    "simulate_mujoco",
    "simulate_reduced",
    "fit_growth",
    "summarise",
    "validate_point",
    "validate_run",
    "velocity_chatter",
    "render_frame",
]

AXIS = 0                 # the validated axis: world x
BOUND = 0.15             # m: a run that moves the tool this far from its start diverged
CHATTER_AMPLITUDE = 1e-3  # m/s: tick-to-tick alternation that counts as chatter
PERTURB = 1e-3           # m: displacement of an unstable point's start from its equilibrium
TOLERANCES = {
    "force_rel": 0.05, "force_abs_N": 0.02,
    "growth_rel": 0.10, "growth_abs_per_s": 0.05,
    "settle_growth_per_s": 0.02, "settle_floor_m_per_s": 1e-6,
}


# -- reading a run ----------------------------------------------------------------------
def load_run(run_dir) -> tuple:
    """Open a complete sweep run of a kind that can be validated (``coupled``,
    ``admittance``): ``(xarray.Dataset, SweepConfig)``.

    Checks the run (:meth:`hrcmap.sweeps.Run.open`: manifest present,
    readable and complete, ``sweep.zarr`` present), opens ``RUN_DIR/sweep.zarr``
    (:func:`hrcmap.sweeps.open_run`) and parses the configuration stored with it
    (:func:`run_config`), from which :func:`point_params` computes a point's values.

    **Arguments:**

    - `run_dir`: directory of a run written by ``hrcmap sweep`` (str or path).

    **Returns:** ``(ds, cfg)``: the lazily opened dataset and the run's
    :class:`hrcmap.sweeps.SweepConfig`.

    **Raises:** :class:`InputError` (field ``RUN_DIR``) for a folder that is not a complete
    run, a stored configuration that does not parse, or a run of a kind without the
    ``validation`` capability (the UR5 validation models ``coupled`` and ``admittance``,
    :mod:`._admittance`).
    """
    from ..sweeps import Run

    run = Run.open(run_dir)  # the run layer's one completeness and checksum check
    ds = run.dataset()
    cfg = run_config(ds)
    cfg.model.require("validation", "RUN_DIR")
    return ds, cfg


def run_config(ds):
    """The run's :class:`hrcmap.sweeps.SweepConfig`, parsed from the TOML stored with it.

    The one parse of ``ds.attrs["config_toml"]`` (:func:`hrcmap.sweeps.parse_config`).

    **Arguments:**

    - `ds`: a run's dataset (:func:`load_run`).

    **Returns:** the :class:`~hrcmap.sweeps.SweepConfig` the sweep ran with.

    **Raises:** :class:`InputError` (field ``RUN_DIR``) when there is no stored
    configuration or it does not parse.
    """
    from ..sweeps import parse_config

    text = ds.attrs.get("config_toml")
    if not text:
        raise InputError("RUN_DIR", "the sweep store holds no configuration (config_toml); "
                                    "run `hrcmap sweep` again")
    try:
        return parse_config(tomllib.loads(text))
    except tomllib.TOMLDecodeError as exc:
        raise InputError("RUN_DIR", f"the stored configuration is not TOML: {exc}") from None
    except InputError as exc:
        raise InputError("RUN_DIR", f"the stored configuration is not valid: {exc}") from None


def point_params(cfg, point: dict) -> tuple[dict, str]:
    """The model values of a point of a run, merged as the sweep merged them.

    Uses the sweep's own merge, :meth:`hrcmap.kinds.Kind.point_values`: registry
    defaults < the scenario's values (e.g. ``fig7_workspace``: x_Hr = 0, v_Hr = -0.02) <
    ``[model]`` < the point; K_nor/theta_mod become K_Rp/K_Rf (Z23 eq. 6). The
    environment is the run's, or the scenario's when the run sets none (as the sweep).

    **Arguments:**

    - `cfg`: the run's :class:`~hrcmap.sweeps.SweepConfig` (:func:`run_config`).
    - `point`: ``{name: value}``, values scalars or arrays of one shape (a grid); names
      swept parameters or other model parameters.

    **Returns:** ``(values, environment)``: every model field of
    :data:`hrcmap.sim._params.MODEL_FIELDS` (an ``admittance`` run: every parameter of
    the kind) as a float (scalar `point`) or an array of
    the point's shape, and ``"none"``, ``"spring"`` or ``"wall"``.
    """
    if not point:
        raise InputError("points", "no parameter given")
    arrs = {k: np.asarray(v, dtype=float) for k, v in point.items()}
    shape = np.broadcast_shapes(*(a.shape for a in arrs.values()))
    flat = {k: np.broadcast_to(a, shape).ravel() for k, a in arrs.items()}
    values = cfg.model.point_values(cfg, flat)
    env = cfg.model.environment(cfg)
    from ._admittance import is_admittance

    fields = tuple(cfg.model.parameters()) if is_admittance(cfg.model) else MODEL_FIELDS
    out = {k: np.asarray(values[k]).reshape(shape) for k in fields}
    if shape == ():
        out = {k: float(v) for k, v in out.items()}
    return out, env


def _params(fixed: dict, point: dict) -> tuple[CoupledParams, str]:
    vals = {k: v for k, v in {**fixed, **point}.items() if k != "environment"}
    env = check_environment(fixed.get("environment", "none"))
    vals = resolve_gains(vals)
    vals = {k: v for k, v in vals.items() if k in MODEL_FIELDS}
    return CoupledParams.create(**vals), env


@contextlib.contextmanager
def capture_mujoco_warnings():
    """Collect MuJoCo's warnings instead of its default handling, which prints them and
    appends them to ``MUJOCO_LOG.TXT`` in the current directory.

    Installs a handler with ``mujoco.set_mju_user_warning`` and restores the previous one
    on exit; a previous Python handler (an enclosing capture) also receives every message.

    **Yields:** the list the messages are appended to (str, in order).
    """
    import mujoco

    prev = mujoco.get_mju_user_warning()
    messages: list[str] = []

    def handler(msg):
        messages.append(str(msg))
        if callable(prev):
            prev(msg)

    mujoco.set_mju_user_warning(handler)
    try:
        yield messages
    finally:
        mujoco.set_mju_user_warning(prev)


# -- choosing points ----------------------------------------------------------------------
def parse_points(text: str, ds, cfg=None) -> list[dict]:
    """Parse ``"K_Rp=1,K_Rf=2;K_Rp=3,K_Rf=-1"`` against the sweep's dimensions.

    Every swept dimension must be given, within its range; other model parameters may be
    overridden, within their admissible ranges (:func:`hrcmap.sim._params.validate_values`),
    except K_Rp/K_Rf in a run that sets K_nor/theta_mod. Nothing is run or written.

    **Arguments:**

    - `text`: the points, separated by ``;``, each a comma-separated list of
      ``NAME=VALUE`` (the ``--points`` option of ``hrcmap validate``).
    - `ds`: the sweep's dataset (:func:`load_run`); the dimensions of its ``stable``
      variable are the swept parameters, and its coordinates give their ranges.
    - `cfg`: the run's :class:`~hrcmap.sweeps.SweepConfig`; default :func:`run_config`
      of `ds`.

    **Returns:** one ``{name: float}`` dict per point, in the order given.

    **Raises:** :class:`InputError` (field ``points``, or ``points.NAME`` for a value out
    of its range).
    """
    from ._admittance import check_admittance_values, is_admittance

    cfg = run_config(ds) if cfg is None else cfg
    dims = list(ds["stable"].dims)
    polar = bool(set(POLAR) & (set(dims) | set(cfg.fixed)))
    admit = is_admittance(cfg.model)
    fields = tuple(cfg.model.parameters()) if admit else MODEL_FIELDS
    allowed = dims + [n for n in fields if n not in dims
                      and not (polar and n in ("K_Rp", "K_Rf"))]
    out = []
    for chunk in [c for c in text.split(";") if c.strip()]:
        pt = {}
        for item in chunk.split(","):
            if "=" not in item:
                raise InputError("points", f"'{item.strip()}' is not NAME=VALUE")
            name, val = (s.strip() for s in item.split("=", 1))
            if polar and name in ("K_Rp", "K_Rf") and name not in dims:
                raise InputError("points", f"the run derives {name} from K_nor/theta_mod; "
                                           "it cannot be overridden")
            if name not in allowed:
                raise InputError("points", f"unknown parameter '{name}'"
                                           + suggest(name, allowed))
            if name in pt:
                raise InputError("points", f"{name} is given twice in one point")
            try:
                pt[name] = float(val)
            except ValueError:
                raise InputError("points", f"{name}: '{val}' is not a number") from None
            if not math.isfinite(pt[name]):
                raise InputError("points", f"{name}={val} is not a finite number")
            if name not in dims and admit:
                check_admittance_values({name: pt[name]}, prefix="points")
            elif name not in dims:
                validate_values({name: pt[name]}, prefix="points")
            else:
                c = np.asarray(ds[name].values, dtype=float)
                lo, hi = float(c.min()), float(c.max())
                tol = 1e-9 * max(1.0, abs(lo), abs(hi))
                if not lo - tol <= pt[name] <= hi + tol:
                    raise InputError("points", f"{name}={pt[name]:g} is outside the sweep's "
                                               f"range [{lo:g}, {hi:g}]")
        missing = [d for d in dims if d not in pt]
        if missing:
            raise InputError("points", f"give every swept parameter; missing {missing}")
        out.append(pt)
    if not out:
        raise InputError("points", "no point given")
    return out


def pick_points(ds, cfg=None) -> list[tuple[str, dict]]:
    """The ``auto`` choice of points (module docstring; model.md §4: stable, near a
    boundary, unstable).

    **Arguments:**

    - `ds`: the sweep's dataset (:func:`load_run`) with the ``stable``,
      ``spectral_abscissa`` and ``boundary`` variables over the swept grid.
    - `cfg`: the run's :class:`~hrcmap.sweeps.SweepConfig` (default :func:`run_config` of
      `ds`), whose values (:func:`point_params`) are used with every grid point to
      compute the reduced equilibrium x_R,eq that screens the stable picks.

    **Returns:** a list of ``(label, point)``, label one of ``"deep stable"``,
    ``"near divergence boundary"``, ``"unstable (divergence side)"``, ``"near flutter
    boundary"``, ``"unstable (det S > 0 side)"`` (those the grid offers), point a
    ``{dimension: float}`` dict of grid values. Empty when no point qualifies.
    """
    dims = list(ds["stable"].dims)
    coords = [np.asarray(ds[d].values, dtype=float) for d in dims]
    grids = np.meshgrid(*coords, indexing="ij")
    stable = np.asarray(ds["stable"].values, dtype=bool)
    sa = np.asarray(ds["spectral_abscissa"].values, dtype=float)
    boundary = np.asarray(ds["boundary"].values)
    cfg = run_config(ds) if cfg is None else cfg
    from ._admittance import is_admittance

    if is_admittance(cfg.model):  # the kind's own analysis, as the run stored it
        x_eq = np.asarray(ds["x_R_eq"].values, dtype=float)
    else:
        vals, env = point_params(cfg, {d: g for d, g in zip(dims, grids, strict=True)})
        x_eq = analyze(CoupledParams(**vals), env)["x_R_eq"]
    sampling = [1.0 / max(len(c) - 1, 1) for c in coords]

    def dist_to(mask):
        if not mask.any():
            return None
        return ndimage.distance_transform_edt(~mask, sampling=sampling)

    taken = np.zeros(stable.shape, dtype=bool)

    def point_at(idx):
        taken[idx] = True
        return {d: float(g[idx]) for d, g in zip(dims, grids, strict=True)}

    picks = []
    # Leave room for the transient's overshoot: the rest point well inside the bound.
    feasible = stable & (np.abs(np.nan_to_num(x_eq, nan=np.inf)) <= 0.6 * BOUND)
    d_unst = dist_to(~stable)
    if feasible.any():
        score = np.where(feasible, d_unst if d_unst is not None else -sa, -np.inf)
        picks.append(("deep stable", point_at(np.unravel_index(np.argmax(score), score.shape))))
    settle = feasible & (sa <= -0.25)
    for code, name in ((1, "divergence"), (2, "flutter")):
        dd = dist_to(boundary == code)
        if dd is None:
            continue
        if (settle & ~taken).any():
            score = np.where(settle & ~taken, dd, np.inf)
            picks.append((f"near {name} boundary",
                          point_at(np.unravel_index(np.argmin(score), score.shape))))
        ds_ = dist_to(stable)
        grow = (boundary == code) & (sa >= 0.3) & (sa <= 6.0)
        if not grow.any():
            grow = (boundary == code) & (sa > 0.05)
        grow &= ~taken
        if grow.any():
            score = np.where(grow, ds_ if ds_ is not None else sa, np.inf)
            # boundary 2 deep in may grow through real roots: name it by det S, not "flutter"
            side = name if code == 1 else "det S > 0"
            picks.append((f"unstable ({side} side)",
                          point_at(np.unravel_index(np.argmin(score), score.shape))))
    return picks


# -- the two simulations ----------------------------------------------------------------
def _start(p: CoupledParams, env: str):
    """Initial (x_R, x_H) and the reduced analysis of a point (module docstring)."""
    res = {k: float(v) for k, v in analyze(p, env).items()}
    A, E, e = _system(p, env)
    if res["stable"]:
        return 0.0, 0.0, res
    S = -A[2:, :2]
    b = E[2:] @ [float(p.x_Rr), float(p.x_Hr)] + e[2:]
    try:
        xe = np.linalg.solve(S, b)
    except np.linalg.LinAlgError:
        return PERTURB, 0.0, res
    if not np.all(np.isfinite(xe)) or np.abs(xe).max() > 1e3:
        return PERTURB, 0.0, res
    return float(xe[0]) + PERTURB, float(xe[1]), res


def _system(p, env):
    from ..sim._coupled import system_matrices

    return system_matrices(p, "spring" if env == "spring" else "none")


def _duration(res: dict) -> float:
    s = res["spectral_abscissa"]
    if res["stable"]:
        return float(np.clip(7.0 / max(abs(s), 1e-9), 3.0, 20.0))
    return float(np.clip(8.0 / max(s, 1e-9), 2.0, 20.0))


def _ramp_velocity(p, env) -> float:
    """Steady velocity of x_R under ramp references (0 without ramps, or A singular)."""
    A, E, _ = _system(p, env)
    r1 = np.array([float(p.v_Rr), float(p.v_Hr)])
    if not r1.any():
        return 0.0
    try:
        return float(-np.linalg.solve(A, E @ r1)[0])
    except np.linalg.LinAlgError:
        return 0.0


def simulate_reduced(p: CoupledParams, t, x_R0=0.0, x_H0=0.0, environment="none") -> dict:
    """The reduced model (model.md §1) from rest at (x_R0, x_H0), sampled at times `t`.

    Integrated exactly (matrix exponential of the system augmented by the ramp
    references x_Rr + v_Rr t, x_Hr + v_Hr t).

    **Arguments:**

    - `p`: :class:`CoupledParams` of one point (scalar leaves).
    - `t`: sample times (s), shape (n,), starting at the initial state; evenly spaced
      times reuse one matrix exponential.
    - `x_R0`, `x_H0`: initial positions of robot and hand (m); both velocities start at 0.
    - `environment`: ``"none"``, ``"spring"`` or ``"wall"``; only ``"spring"`` enters the
      linear model, ``"wall"`` is integrated out of contact like ``"none"``
      (:func:`hrcmap.sim._coupled.system_matrices`).

    **Returns:** ``{"t", "x_R", "v_R", "x_H", "F"}``, numpy arrays of shape (n,) (m, m/s,
    m, N); ``F = -K_HR (x_R + x_H)`` is the force on the robot. Samples after |x_R|
    exceeds 1e6 m are NaN.
    """
    A, E, e = _system(p, environment)
    Z = np.zeros((9, 9))
    Z[:4, :4] = A
    Z[:4, 4:6] = E
    Z[:4, 8] = e
    Z[4:6, 6:8] = np.eye(2)
    t = np.asarray(t, dtype=float)
    z = np.array([x_R0, x_H0, 0.0, 0.0, float(p.x_Rr), float(p.x_Hr), float(p.v_Rr),
                  float(p.v_Hr), 1.0])
    out = np.empty((len(t), 9))
    out[0] = z
    if len(t) > 1:
        h = np.diff(t)
        if np.allclose(h, h[0]):
            Phi = scipy.linalg.expm(Z * h[0])
            for i in range(1, len(t)):
                z = Phi @ z
                out[i] = z
                if np.abs(z[0]) > 1e6:
                    out[i:] = np.nan
                    break
        else:
            for i in range(1, len(t)):
                z = scipy.linalg.expm(Z * h[i - 1]) @ z
                out[i] = z
    K_HR = float(p.K_HR)
    return {"t": t, "x_R": out[:, 0], "v_R": out[:, 2], "x_H": out[:, 1],
            "F": -K_HR * (out[:, 0] + out[:, 1])}


def simulate_mujoco(p: CoupledParams, duration: float, *, x_R0=0.0, x_H0=0.0,
                    environment="none", controller="osc", rate=1000, mass_scale=1.0,
                    noise_std=0.0, bias=0.0, b_HR=0.0, d_vel=0.0, seed=0, attached=True,
                    bound=BOUND, tool_mass=0.0, robot="ur5-light",
                    admittance: dict | None = None, torque_stop: float | None = None) -> dict:
    """Run the point on the UR5 in MuJoCo along world x (module docstring).

    The robot's coordinate is x_R = x_R0 + (tcp - home) . e_x, its reference x_Rr + v_Rr t
    in the same coordinate; the other axes and the orientation are held. The run stops
    when the tool has moved `bound` from its start. The velocity controller uses the
    dimensionless damping `d_vel` in place of K_Rd (:mod:`._controllers`). The handle
    beyond the sensor is massless by default (`tool_mass`, kg): at 1 kHz the sensor is read
    0.5 ms after a new velocity command, inside the servo's transient, and a handle's
    inertia (about m / 0.5 ms, 100 N s/m for 50 g) would add to the velocity law's loop
    gain; with the torque controller it is compensated (:mod:`._controllers`).

    **Arguments:**

    - `p`: :class:`CoupledParams` of one point (scalar leaves): K_Rp, K_Rf, K_Rd, x_Rr,
      v_Rr set the x axis of the controller, the human fields drive :class:`SimHand`.
    - `duration`: longest simulated time (s); the run ends earlier at the `bound`.
    - `x_R0`: robot coordinate of the home pose, where the tool starts (m).
    - `x_H0`: initial hand position (m); the hand starts at rest.
    - `environment`: ``"none"``, ``"spring"`` or ``"wall"``: ``"spring"`` and ``"wall"``
      add the analytic force of :func:`hrcmap.sim._coupled.environment_force` (with p's
      K_RE, D_RE, x_Er) to the hand's at the tcp; no MuJoCo contact geom is added.
    - `controller`: ``"osc"`` (computed torque, Z23 eq. 2, model.md §1) or ``"velocity"`` (the
      speed control of model.md §1.6).
    - `rate`: control rate (Hz), a divisor of the 2000 Hz physics rate.
    - `mass_scale`: link-mass error of the controller's model (1: exact).
    - `noise_std`: standard deviation of the sensor's Gaussian force noise (N).
    - `bias`: constant force bias of the sensor after the tare (N, scalar or 3-vector).
    - `b_HR`: damping of the hand's grip (N s/m); 0 matches the reduced model.
    - `d_vel`: dimensionless damping d of the velocity law (unused by ``"osc"``).
    - `seed`: seed of the sensor noise.
    - `attached`: False detaches the hand (F = 0), for hold tests.
    - `bound`: distance of the tool from its start (m) at which the run counts as
      diverged and stops; default :data:`BOUND`.
    - `tool_mass`: mass of the handle beyond the sensor (kg); default 0.
    - `robot`: ``"ur5-light"`` (default) or ``"ur5-description"``
      (:mod:`._ur5_description`).
    - `admittance`: ``{"M_d", "D_d", "K_d", "tau_f", "F_f0"}`` runs the admittance law
      (:class:`._controllers.AdmittanceController`) on the x axis instead of eq. 2 (then
      `controller` is ignored and p's K_Rp, K_Rf, K_Rd, v_Rr are unused; x_Rr is the
      virtual spring's reference).
    - `torque_stop`: a fraction of the joint torque limits; a tick whose largest
      |torque| / limit reaches it ends the run as diverged (the law is no longer realised
      once the torques saturate). None (default): no such stop.

    **Returns:** ``{"t", "x_R", "v_R", "x_H", "F", "f_meas", "tau_max_frac", "diverged",
    "real_time_factor", "mujoco_warnings", "rig"}``; ``F`` is the force applied by the
    hand, ``f_meas`` the tared sensor force the controller used, both along the axis,
    sampled per control tick; ``mujoco_warnings`` the messages MuJoCo raised during the
    run (:func:`capture_mujoco_warnings`: none goes to ``MUJOCO_LOG.TXT``).
    """
    if admittance is not None:
        controller = "admittance"
    rig = Ur5Rig(controller, rate=rate, mass_scale=mass_scale, noise_std=noise_std,
                 bias=bias, seed=seed, mjcf={"tool_mass": tool_mass}, robot=robot)
    g = {k: float(np.asarray(v)) for k, v in p.as_dict().items()}
    ctrl = rig.ctrl
    if admittance is not None:
        ctrl.set_admittance(AXIS, x_r=g["x_Rr"] - x_R0, **admittance)
    else:
        ctrl.set_axis(AXIS, K_Rp=g["K_Rp"], K_Rf=g["K_Rf"],
                      K_Rd=g["K_Rd"] if controller == "osc" else d_vel,
                      x_r=g["x_Rr"] - x_R0, v_r=g["v_Rr"])
    hand = SimHand(p, b_HR=b_HR, x_H0=x_H0, attached=attached)
    x_home = ctrl.x0[AXIS]
    log = {k: [] for k in ("t", "x_R", "v_R", "x_H", "F", "f_meas", "tau")}
    state = {"F": 0.0, "diverged": False}
    dt = 1.0 / 2000.0
    env_p = p if environment in ("spring", "wall") else None

    def external(rig, x, v):
        x_R = x_R0 + x[AXIS] - x_home
        F = hand.force(x_R, v[AXIS])
        hand.step(dt, rig.t, x_R, v[AXIS])
        state["F"] = F
        f = np.zeros(3)
        f[AXIS] = F
        if env_p is not None:
            f[AXIS] += float(environment_force(x_R, v[AXIS], env_p, environment))
        return f

    lim = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])

    def on_tick(rig):
        arm = rig.ctrl.arm
        x_R = x_R0 + arm.x[AXIS] - x_home
        log["t"].append(rig.t)
        log["x_R"].append(x_R)
        log["v_R"].append(arm.xd[AXIS])
        log["x_H"].append(hand.x_H)
        log["F"].append(state["F"])
        log["f_meas"].append(rig.f_ext[AXIS])
        log["tau"].append(float(np.max(np.abs(rig.joint_torque()) / lim)))
        if abs(x_R - x_R0) > bound or (torque_stop is not None
                                       and log["tau"][-1] >= torque_stop):
            state["diverged"] = True
            return True
        return False

    with capture_mujoco_warnings() as warnings:
        rig.run(duration, external=external, on_tick=on_tick)
    out = {k: np.asarray(v) for k, v in log.items()}
    out["mujoco_warnings"] = list(warnings)
    out["tau_max_frac"] = float(out.pop("tau").max(initial=0.0))
    out["diverged"] = state["diverged"] or not np.all(np.isfinite(out["x_R"]))
    out["real_time_factor"] = rig.t / max(rig.wall_time, 1e-9)
    out["rig"] = rig
    return out


# -- summaries and comparison -------------------------------------------------------------
def fit_growth(t, y, diverged: bool = False) -> tuple[float, bool]:
    """Growth rate of the envelope of `y` (module docstring, "Summaries").

    A least-squares fit of log |y| against t over the second half of the record (over
    its local maxima only, when there are at least three).

    **Arguments:**

    - `t`: sample times (s), shape (n,).
    - `y`: the signal, same shape (the robot's velocity minus its steady value, m/s, in
      :func:`summarise`); non-finite samples are dropped.
    - `diverged`: the run left the bound or blew up: it is then never settled, and the
      amplitude floor of :data:`TOLERANCES` is not applied.

    **Returns:** ``(rate, settled)``: the fitted slope (1/s; NaN with fewer than 8 finite
    samples, with fewer than two positive ones, or below the amplitude floor) and whether
    the run settles (slope below ``TOLERANCES["settle_growth_per_s"]`` or below the
    floor, and not `diverged`).
    """
    t = np.asarray(t, dtype=float)
    a = np.abs(np.asarray(y, dtype=float))
    ok = np.isfinite(a)
    t, a = t[ok], a[ok]
    if len(t) < 8:
        return math.nan, not diverged
    w = t >= t[0] + 0.5 * (t[-1] - t[0])
    tw, aw = t[w], a[w]
    if not diverged and aw.max() < TOLERANCES["settle_floor_m_per_s"]:
        return math.nan, True
    inner = (aw[1:-1] > aw[:-2]) & (aw[1:-1] >= aw[2:])
    peaks = np.flatnonzero(inner) + 1
    if len(peaks) >= 3:
        tw, aw = tw[peaks], aw[peaks]
    pos = aw > 0
    if pos.sum() < 2:
        return math.nan, not diverged
    slope = float(np.polyfit(tw[pos], np.log(aw[pos]), 1)[0])
    settled = (not diverged) and slope < TOLERANCES["settle_growth_per_s"]
    return slope, settled


def summarise(run: dict, v_ss: float = 0.0, force_key: str = "F") -> dict:
    """``stable``, ``growth_rate`` and ``force_eq`` of a trajectory (module docstring)."""
    diverged = bool(run.get("diverged", False))
    rate, settled = fit_growth(run["t"], run["v_R"] - v_ss, diverged)
    stable = bool(settled)
    if stable:
        n = max(1, int(0.05 * len(run["t"])))
        force = float(np.mean(run[force_key][-n:]))
    else:
        force = math.nan
    return {"stable": stable, "force_eq": force,
            "growth_rate": math.nan if stable else rate}


def _agree(red: dict, mj: dict) -> bool:
    T = TOLERANCES
    if red["stable"] != mj["stable"]:
        return False
    if red["stable"]:
        if math.isnan(red["force_eq"]) or math.isnan(mj["force_eq"]):
            return math.isnan(red["force_eq"]) == math.isnan(mj["force_eq"])
        return abs(mj["force_eq"] - red["force_eq"]) <= (T["force_rel"] * abs(red["force_eq"])
                                                         + T["force_abs_N"])
    g_r, g_m = red["growth_rate"], mj["growth_rate"]
    if math.isnan(g_r) or math.isnan(g_m):
        return False
    return abs(g_m - g_r) <= T["growth_rel"] * abs(g_r) + T["growth_abs_per_s"]


def validate_point(point: dict, fixed: dict | None = None, *, controller="osc", rate=1000,
                   mass_scale=1.0, noise_std=0.0, bias=0.0, b_HR=0.0, d_vel=0.0,
                   duration=None, label="point", keep_runs=False, robot="ur5-light") -> dict:
    """Run one point on MuJoCo and on the reduced model; the ``validation.json`` record.

    The comparison of model.md §4: the verdict and the equilibrium force of the
    reduced model against the UR5's, with the tolerances of :data:`TOLERANCES`.

    **Arguments:**

    - `point`, `fixed`: parameter values (the point's override the fixed ones); names as
      :data:`hrcmap.sim._params.PARAMETERS`, K_nor/theta_mod accepted. ``fixed["kind"] =
      "admittance"`` validates an admittance point instead (names the kind's parameters;
      :func:`._admittance.validate_admittance_point`; `controller` must not be
      ``"velocity"``, `d_vel` is unused).
    - `controller`, `rate`, `mass_scale`, `noise_std`, `bias`, `b_HR`, `d_vel`: the MuJoCo
      set-up (:func:`simulate_mujoco`).
    - `duration`: simulated seconds (default from the reduced model, module docstring).
    - `label`: the record's ``"label"`` (:func:`pick_points` names such as
      ``"deep stable"``); default ``"point"``.
    - `keep_runs`: also return both trajectories under ``"_runs"`` (not JSON).
    - `robot`: the MuJoCo robot, ``"ur5-light"`` (default) or ``"ur5-description"``.

    **Returns:** ``{"label", "robot", "params", "environment", "controller", "rate",
    "mass_scale", "reduced", "mujoco", "agree"}``.
    """
    check_controller(controller)
    rate = check_rate(rate)
    fixed = dict(fixed or {})
    if fixed.pop("kind", "coupled") == "admittance":
        from ._admittance import check_admittance_controller, validate_admittance_point

        check_admittance_controller(controller)
        fixed.pop("environment", None)  # the kind has none
        return validate_admittance_point({**fixed, **point}, rate=rate, mass_scale=mass_scale,
                                         noise_std=noise_std, bias=bias, b_HR=b_HR,
                                         duration=duration, label=label, keep_runs=keep_runs,
                                         robot=robot)
    p, env = _params(fixed, point)
    x_R0, x_H0, res = _start(p, env)
    T = _duration(res) if duration is None else float(duration)
    mj = simulate_mujoco(p, T, x_R0=x_R0, x_H0=x_H0, environment=env, controller=controller,
                         rate=rate, mass_scale=mass_scale, noise_std=noise_std, bias=bias,
                         b_HR=b_HR, d_vel=d_vel, robot=robot)
    red_run = simulate_reduced(p, mj["t"], x_R0, x_H0, env)
    if mj["diverged"]:
        dev = np.abs(red_run["x_R"] - x_R0)
        red_run["diverged"] = bool(np.nanmax(dev) > 0.9 * BOUND)
    v_ss = _ramp_velocity(p, env)
    red_s = summarise(red_run, v_ss)
    ramp = bool(float(p.v_Rr) or float(p.v_Hr))  # no rest force: compare the same window
    red = {"stable": bool(res["stable"]),
           "force_eq": red_s["force_eq"] if ramp and res["stable"] else res["force_eq"],
           "force_eq_analysis": res["force_eq"],
           "growth_rate": red_s["growth_rate"] if not res["stable"] else math.nan,
           "spectral_abscissa": res["spectral_abscissa"],
           "boundary": int(res["boundary"]), "mode": int(res["mode"]),
           "trajectory_stable": red_s["stable"]}
    mj_s = summarise(mj, v_ss, force_key="f_meas")
    mj_s.update(duration_s=float(mj["t"][-1]) if len(mj["t"]) else 0.0,
                diverged=bool(mj["diverged"]), max_torque_fraction=mj["tau_max_frac"],
                real_time_factor=mj["real_time_factor"],
                mujoco_warnings=len(mj["mujoco_warnings"]))
    rec = {"label": label, "robot": robot,
           "params": {k: float(np.asarray(v)) for k, v in p.as_dict().items()},
           "environment": env, "controller": controller, "rate": rate,
           "mass_scale": float(mass_scale), "b_HR": float(b_HR),
           "reduced": red, "mujoco": mj_s, "agree": _agree(red, mj_s)}
    if controller == "velocity":
        g = rec["params"]
        Av = velocity_law_matrices(g["K_Rp"], g["K_Rf"], d_vel, g["K_Hp"], g["K_Hd"],
                                   g["K_Hf"], g["K_HR"], b_HR)
        sv = float(np.linalg.eigvals(Av).real.max())
        rec["velocity_law"] = {"stable": bool(sv < 0), "spectral_abscissa": sv, "d": d_vel,
                               "sampled_loop_gain": d_vel + g["K_Rf"] * b_HR}
    if keep_runs:
        rec["_runs"] = {"mujoco": mj, "reduced": red_run}
    return rec


def velocity_chatter(loop_gains=(0.5, 1.5), *, K_Rf=0.1, rate=500, duration=1.0,
                     robot="ur5-light") -> list:
    """Mode II under the velocity law with grip damping b_HR = gain / K_Rf (model.md §1.6).

    The continuous model (:func:`._controllers.velocity_law_matrices`) is stable for every
    gain; the sampled law chatters (grows at the Nyquist frequency) above about 1.
    Chatter is measured on the tick-to-tick alternating part of the tool velocity,
    c_k = v_k - (v_(k-1) + v_(k+1)) / 2: the law chatters when max |c_k| over the last
    10 % of the run exceeds :data:`CHATTER_AMPLITUDE` (1 mm/s).

    **Arguments:**

    - `loop_gains`: the sampled loop gains K_Rf b_HR (dimensionless) to run, one run
      each; the default has one below 1 (quiet) and one above (chatters).
    - `K_Rf`: force gain of the Mode II law (m/(N s)); K_Rp = 0, d = 0 and the other
      parameters are :meth:`CoupledParams.create`'s defaults.
    - `rate`: control rate (Hz), a divisor of 2000.
    - `duration`: simulated seconds per run.
    - `robot`: ``"ur5-light"`` (default) or ``"ur5-description"``.

    **Returns:** one dict per gain: ``loop_gain``, ``b_HR``, ``continuous_stable``,
    ``chatter_growth_rate`` (1/s), ``chatter_amplitude`` (m/s, last 10 %), ``chatters``.
    """
    out = []
    for gain in loop_gains:
        b = gain / K_Rf
        p = CoupledParams.create(K_Rp=0.0, K_Rf=K_Rf, K_Rd=0.0)
        g = {k: float(np.asarray(v)) for k, v in p.as_dict().items()}
        Av = velocity_law_matrices(0.0, K_Rf, 0.0, g["K_Hp"], g["K_Hd"], g["K_Hf"],
                                   g["K_HR"], b)
        mj = simulate_mujoco(p, duration, controller="velocity", rate=rate, b_HR=b,
                             robot=robot)
        v = mj["v_R"]
        c = v[1:-1] - 0.5 * (v[:-2] + v[2:])
        rate_c, _ = fit_growth(mj["t"][1:-1], c, diverged=mj["diverged"])
        amp = float(np.abs(c[-max(1, len(c) // 10):]).max()) if len(c) else math.nan
        chat = bool(mj["diverged"] or amp > CHATTER_AMPLITUDE)
        out.append({"loop_gain": float(gain), "b_HR": b, "K_Rf": K_Rf, "rate": rate,
                    "continuous_stable": bool(np.linalg.eigvals(Av).real.max() < 0),
                    "chatter_growth_rate": rate_c, "chatter_amplitude": amp,
                    "chatters": chat})
    return out


# -- outputs ---------------------------------------------------------------------------------
def _plot(rec: dict, path: Path) -> None:
    import matplotlib.pyplot as plt  # no matplotlib.use: never switch a notebook's backend

    mj, red = rec["_runs"]["mujoco"], rec["_runs"]["reduced"]
    fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    ax[0].plot(mj["t"], mj["x_R"], label="MuJoCo UR5")
    ax[0].plot(red["t"], red["x_R"], "--", label="reduced model")
    ax[0].set_ylabel("x_R (m)")
    ax[0].legend(loc="best")
    ax[1].plot(mj["t"], mj["f_meas"], label="MuJoCo (sensor)")
    ax[1].plot(red["t"], red["F"], "--", label="reduced model")
    ax[1].set_ylabel("F (N)")
    ax[1].set_xlabel("t (s)")
    g = rec["params"]
    shown = ("M_d", "K_d") if rec["controller"] == "admittance" else ("K_Rp", "K_Rf")
    ax[0].set_title(f"{rec['label']}: " + ", ".join(f"{k}={g[k]:.3g}" for k in shown)
                    + f", {rec['controller']} {rec['rate']} Hz, agree={rec['agree']}")
    fig.tight_layout()
    with atomic_path(path) as tmp:  # never through a link planted at the target
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


_RENDER_CODE = """
import sys, mujoco, numpy as np
from PIL import Image
xml, qpos, out = sys.argv[1], sys.argv[2], sys.argv[3]
m = mujoco.MjModel.from_xml_path(xml)
d = mujoco.MjData(m)
d.qpos[:] = np.load(qpos)
mujoco.mj_forward(m, d)
cam = mujoco.MjvCamera()
cam.lookat[:] = [-0.3, 0.0, 0.25]
cam.distance, cam.azimuth, cam.elevation = 1.9, 135.0, -25.0
with mujoco.Renderer(m, 480, 640) as r:
    r.update_scene(d, camera=cam)
    Image.fromarray(r.render()).save(out)
"""


def render_frame(xml: str, qpos, path, backends=("egl", "osmesa")) -> dict:
    """Render one frame of the MJCF `xml` at joint positions `qpos` to `path` (PNG).

    Runs in a subprocess per backend, because ``MUJOCO_GL`` is read when mujoco is
    imported, with a temporary working directory (a ``MUJOCO_LOG.TXT`` stays there). The
    frame is written to a temporary file and renamed over `path` (:mod:`hrcmap._io`).

    **Arguments:**

    - `xml`: the MJCF text of the model.
    - `qpos`: its joint positions (array of the model's nq).
    - `path`: the PNG file to write; its folder must exist.
    - `backends`: ``MUJOCO_GL`` values to try in order.

    **Returns:** ``{"backend": name or None, "errors": {name: message}}``.
    """
    errors = {}
    with tempfile.TemporaryDirectory() as tmp, atomic_path(path) as part:
        xml_path = Path(tmp) / "model.xml"
        xml_path.write_text(xml)
        qpos_path = Path(tmp) / "qpos.npy"
        np.save(qpos_path, np.asarray(qpos))
        for be in backends:
            env = {**os.environ, "MUJOCO_GL": be}
            if be == "osmesa":
                env["PYOPENGL_PLATFORM"] = "osmesa"
            elif be == "egl":
                env["PYOPENGL_PLATFORM"] = "egl"
            try:
                r = subprocess.run([sys.executable, "-c", _RENDER_CODE, str(xml_path),
                                    str(qpos_path), str(part)], env=env, cwd=tmp,
                                   capture_output=True, text=True, timeout=120)
            except subprocess.TimeoutExpired:
                errors[be] = "timed out"
                continue
            if r.returncode == 0 and part.stat().st_size > 0:
                return {"backend": be, "errors": errors}
            errors[be] = (r.stderr.strip().splitlines() or ["failed"])[-1]
        part.unlink()  # nothing rendered: leave `path` as it was
    return {"backend": None, "errors": errors}


def _json_safe(x):
    """Strict-JSON data: keys starting with ``_`` dropped, NaN and infinities as null."""
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items() if not k.startswith("_")}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _dumps(data) -> str:
    """Strict JSON (``allow_nan=False``), as ``certificates.json``."""
    return json.dumps(_json_safe(data), indent=2, allow_nan=False) + "\n"


def write_mujoco_log(out: Path, messages) -> Path | None:
    """Write MuJoCo's warnings (:func:`capture_mujoco_warnings`) to ``OUT/MUJOCO_LOG.TXT``.

    **Arguments:** `out`: the output folder (exists); `messages`: the warning strings.
    **Returns:** the file written, or None when there is no message (nothing written).
    """
    if not messages:
        return None
    stamp = datetime.datetime.now().strftime("%a %b %d %H:%M:%S %Y")
    return write_text_atomic(Path(out) / "MUJOCO_LOG.TXT",
                             "".join(f"WARNING {stamp}: {m}\n" for m in messages))


def _validate_task(task) -> tuple:
    """One point of :func:`validate_run`: its record (JSON-safe), its plot written, and
    for the first point the MuJoCo model and final joint positions to render."""
    i, label, pt, vals, env, admit, kw, out, first = task
    fixed = {"environment": env, **({"kind": "admittance"} if admit else {})}
    rec = validate_point(vals, fixed, label=label, keep_runs=True, **kw)
    rec["point"] = pt
    rec["plot"] = f"point_{i}.png"
    _plot(rec, out / rec["plot"])
    rig = rec["_runs"]["mujoco"]["rig"]
    return _json_safe(rec), ((rig.xml, np.array(rig.d.qpos)) if first else None)


def _validate_in_worker(task) -> tuple:
    """:func:`_validate_task` in a worker process, with MuJoCo's warnings collected there."""
    with capture_mujoco_warnings() as caught:
        rec, frame = _validate_task(task)
    return rec, frame, caught


def _validate_in_processes(tasks, workers: int, progress) -> list:
    """:func:`_validate_in_worker` over `tasks` on `workers` spawned processes; the results
    in the tasks' order. Spawned, not forked: this process may have started JAX's or
    MuJoCo's threads, which a forked child would not have. A point takes seconds of
    MuJoCo in Python, a worker's start ~2 s (its imports), so points run at once gain."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from .._workers import die_with_parent, kill_workers

    pool = ProcessPoolExecutor(max_workers=workers,
                               mp_context=multiprocessing.get_context("spawn"),
                               initializer=die_with_parent, initargs=(os.getpid(),))
    results = [None] * len(tasks)
    try:
        futures = {pool.submit(_validate_in_worker, t): t for t in tasks}
        for n, fut in enumerate(as_completed(futures), 1):
            task = futures[fut]
            results[task[0]] = fut.result()  # a point's error is raised here
            if progress:
                progress(f"point {task[0] + 1}/{len(tasks)} ({task[1]}): {task[2]} "
                         f"[{n}/{len(tasks)} done]")
    except BaseException:
        kill_workers(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return results


def validate_run(run_dir, out_dir, *, points="auto", controller="osc", rate=1000,
                 mass_scale=1.0, noise_std=0.0, bias=0.0, b_HR=0.0, render=True,
                 progress=None, robot="ur5-light", workers: int | None = None) -> list:
    """``hrcmap validate``: validate points of a sweep run and write the outputs.

    Writes ``OUT/validation.json`` (one record per point, :func:`validate_point`; strict
    JSON, NaN and infinities as ``null``), ``OUT/point_<i>.png`` (both trajectories),
    ``OUT/frame.png`` (one rendered frame), ``OUT/summary.json`` (tolerances, render
    backend, the velocity law's chatter check) and, only when MuJoCo warned,
    ``OUT/MUJOCO_LOG.TXT``. model.md §4.

    Everything is checked first (the run, the points and their values, the output
    folder); only then is OUT created. Each file is written to a temporary file in OUT and
    renamed over its name (:mod:`hrcmap._io`): a link planted there is replaced, never
    written through. The point's values are the sweep's (:func:`point_params`).

    **Arguments:**

    - `run_dir`: the sweep run (:func:`load_run`).
    - `out_dir`: output directory, created if missing; existing files are replaced.
    - `points`: ``"auto"`` (:func:`pick_points`) or the ``NAME=VALUE`` text of
      :func:`parse_points` (records labelled ``"user"``).
    - `controller`: ``"osc"`` or ``"velocity"`` (:func:`simulate_mujoco`); with
      ``"velocity"`` the summary also holds :func:`velocity_chatter` at `rate`. An
      ``admittance`` run is validated with its own law on the ``osc`` inner loop
      (:mod:`._admittance`): ``"osc"`` means that, ``"velocity"`` is refused.
    - `rate`: control rate (Hz), a divisor of 2000.
    - `mass_scale`: link-mass error of the controller's model (1: exact).
    - `noise_std`, `bias`: sensor noise standard deviation and bias (N).
    - `b_HR`: damping of the hand's grip (N s/m).
    - `render`: also render ``frame.png`` of the first point's final state
      (:func:`render_frame`); False skips it.
    - `progress`: callable taking one message string per point, or None (silent).
    - `robot`: ``"ur5-light"`` (default) or ``"ur5-description"``; recorded as ``robot`` in
      every record and in the summary.
    - `workers`: points simulated at once, each in a process of its own (spawned: a fresh
      interpreter, whatever this process has started); default the cores this process may
      run on, at most one per point. 1 runs them one after another here. The records and
      files are the same for any count (each point's simulation is deterministic, its
      sensor noise seeded).

    **Returns:** the list of records (JSON-safe: no trajectories), as written.
    """
    check_controller(controller)
    rate = check_rate(rate)
    check_robot(robot)
    if workers is None:
        from ..sweeps._run import default_workers

        workers = default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError("--workers", f"must be a whole number of at least 1, got {workers!r}")
    ds, cfg = load_run(run_dir)
    from ._admittance import check_admittance_controller, check_admittance_values, is_admittance

    admit = is_admittance(cfg.model)
    if admit:
        check_admittance_controller(controller)
    if points == "auto":
        chosen = pick_points(ds, cfg)
        if not chosen:
            raise InputError("points", "the sweep has no point that `auto` can use")
    else:
        chosen = [("user", pt) for pt in parse_points(points, ds, cfg)]
    runs = []
    for label, pt in chosen:
        vals, env = point_params(cfg, pt)
        if admit:
            check_admittance_values(vals)
        else:
            CoupledParams.create(**vals)  # refuse an inadmissible point before writing
        runs.append((label, pt, vals, env))
    out = check_output_dir(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError("--out", f"cannot create {out}: {exc.strerror or exc}") from None
    kw = dict(controller=controller, rate=rate, mass_scale=mass_scale, noise_std=noise_std,
              bias=bias, b_HR=b_HR, robot=robot)
    tasks = [(i, label, pt, vals, env, admit, kw, out, i == 0)
             for i, (label, pt, vals, env) in enumerate(runs)]
    with capture_mujoco_warnings() as warnings:
        if workers > 1 and len(tasks) > 1:
            done = _validate_in_processes(tasks, min(workers, len(tasks)), progress)
            for _, _, caught in done:  # MuJoCo's warnings in the workers, in point order
                warnings.extend(caught)
        else:
            done = []
            for task in tasks:
                if progress:
                    progress(f"point {task[0] + 1}/{len(tasks)} ({task[1]}): {task[2]}")
                done.append(_validate_task(task) + ([],))
        records = [rec for rec, _, _ in done]
        frame = done[0][1] if done else None
        write_text_atomic(out / "validation.json", _dumps(records))
        summary = {"tolerances": TOLERANCES, "bound_m": BOUND, "axis": "x", "robot": robot,
                   "controller": "admittance" if admit else controller, "rate": rate,
                   "mass_scale": mass_scale,
                   "n_points": len(records), "n_agree": sum(r["agree"] for r in records)}
        if controller == "velocity":
            summary["chatter"] = velocity_chatter(rate=rate, robot=robot)
        if render and frame is not None:
            summary["render"] = render_frame(*frame, out / "frame.png")
    summary["mujoco_warnings"] = len(warnings)
    if write_mujoco_log(out, warnings) and progress:
        progress(f"MuJoCo warned {len(warnings)} times; see {out / 'MUJOCO_LOG.TXT'}")
    write_text_atomic(out / "summary.json", _dumps(summary))
    return records
