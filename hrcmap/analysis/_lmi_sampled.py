"""Sampled-data certificates: the controller at a finite rate (model.md §1.6 and §3).

A UR5 takes commands at 125-500 Hz. Two discrete-time models of one axis, both exact
zero-order-hold discretisations (matrix exponential of the augmented system), with the
measurements (positions, velocities, force) sampled at the same instant as the command
is applied and no computation delay (hrcmap's choice; a one-period delay would be more
pessimistic):

- ``law="acceleration"``: the impedance law Z23 eq. 2 computed every h and held. The
  robot is the double integrator x_R'' = u, the human stays continuous (Z23 eq. 3, with
  the coupling F = -K_HR (x_R + x_H)), u_k = -K_Rp x_R,k - K_Rd v_R,k + K_Rf F_k (plus
  the spring environment through the sensor). State [x_R, x_H, v_R, v_H]; as h -> 0 the
  closed loop tends to exp(A h) with the A of model.md §1.
- ``law="velocity"``: the speed-control law of Z23 eq. 33 in model.md §1.6's form,
  u_k = -K_Rp (x_R,k - x_Rr) - d_v v_R,k + K_Rf F_k with d_v >= 0 (damping that damps),
  defined once in :func:`hrcmap.sim._velocity_law.velocity_command` (the UR5 velocity
  controller of the validation evaluates the same function), with the robot an ideal
  velocity servo (x_R' = u_k over the period, so the measured v_R,k = u_{k-1}) and the
  human continuous. K_Rp = k sin(theta) (1/s) and K_Rf = k cos(theta) (m/(N s)) are the
  point's gains reinterpreted as velocity gains; d_v defaults to 0 (the paper gives
  none). State [x_R, x_H, v_H, u_{k-1}]; the term -d_v u_{k-1} puts a pole near -d_v at
  small h, so d_v >= 1 is not Schur stable there (a result, not an input error). Its
  continuous counterpart (:func:`velocity_law_continuous`) solves the algebraic loop
  exactly and can call stable what the sampled loop makes chatter: with the hand's damping
  b_h = K_Hd / K_Hf (N s/m) in the loop, the per-sample loop gain is about
  K_Rf b_h (reported as ``loop_gain``; None for K_Hf = 0, a hand that does not yield
  to force), and the hand-robot spring adds h K_Rf K_HR.

A discrete certificate is P > 0 with Ad^T P Ad - P < 0 for the one Ad of one h: the
discrete Lyapunov equation Ad^T P Ad - P = -I has such a solution exactly when Ad is
Schur, so per point no SDP is needed (batched Kronecker solve, re-verified in float64).
Ad depends on the parameters through a matrix exponential, which is not multi-affine:
vertices of a box do *not* suffice here, so sampled certificates are per point.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.linalg as sla

from .._errors import InputError
from ..sim._coupled import check_environment
from ..sim._velocity_law import velocity_law_coefficients, velocity_law_matrices
from ._lmi import (
    CERTIFIED,
    NOT_CERTIFIED,
    RTOL,
    SOLVER_FAILED,
    Certificate,
    _columns,
    _discrete_check,
    _full_point,
    _normalise,
    _spectral_radius,
    _sym,
    coupled_matrices,
    discrete_lyapunov_batch,
    verify_discrete,
)

__all__ = [
    "LAWS",
    "sampled_matrices",
    "velocity_law_continuous",
    "certify_discrete_batch",
    "certify_periods",
    "max_stable_period",
    "certify_sampled",
]

LAWS = ("acceleration", "velocity")


def _check_law(law: str) -> None:
    if law not in LAWS:
        raise InputError("sampled.law", f"unknown law '{law}'; choose one of "
                         + ", ".join(LAWS))


def _open_loop(params, law, environment, d_v):
    """(A0, B, K) with the closed loop x_{k+1} = (Phi + Gamma K) x_k, batched."""
    A = coupled_matrices(params, environment)
    N = A.shape[0]
    if law == "acceleration":
        A0 = A.copy()
        K = A[:, 2:3, :].copy()  # u = row 2 of A applied to the sampled state
        A0[:, 2, :] = 0.0
        B = np.zeros((N, 4, 1))
        B[:, 2, 0] = 1.0
        return A0, B, K
    _check_law(law)
    c = _columns(params)
    # State [x_R, x_H, v_H, u_prev]; continuous part x_R' = u, human as in A.
    A0 = np.zeros((N, 4, 4))
    A0[:, 1, 2] = 1.0
    A0[:, 2, 0] = A[:, 3, 0]
    A0[:, 2, 1] = A[:, 3, 1]
    A0[:, 2, 2] = A[:, 3, 3]
    B = np.zeros((N, 4, 1))
    B[:, 0, 0] = 1.0
    # u_k: the one velocity law (model.md §1.6) at the sampled state, the measured robot
    # velocity being the held previous command u_prev; no grip damping in this model.
    spring = environment == "spring"
    cx, ch, cv, cr = velocity_law_coefficients(
        c["K_Rp"], c["K_Rf"], d_v, c["K_HR"], 0.0, c["K_RE"] if spring else 0.0,
        c["D_RE"] if spring else 0.0)
    K = np.zeros((N, 1, 4))
    K[:, 0, 0], K[:, 0, 1], K[:, 0, 2], K[:, 0, 3] = cx, ch, cv, cr
    return A0, B, K


def sampled_matrices(params: Mapping[str, Any], h, law: str = "acceleration",
                     environment: str = "none", d_v: float = 0.0) -> np.ndarray:
    """Closed-loop ZOH matrices Ad (N, 4, 4) at period(s) `h` (scalar or shape (N,)).

    Phi = exp(A0 h) and Gamma = int_0^h exp(A0 s) ds B from one exponential of the
    augmented matrix [[A0, B], [0, 0]] h; Ad = Phi + Gamma K. For the velocity law the
    last state is the previous command (its row is Ad[3] = K).

    **Arguments:**

    - `params`: parameter name -> scalar or array (broadcast together and flattened to N
      points); missing :class:`~hrcmap.sim.CoupledParams` fields take their registered
      defaults.
    - `h`: sample period in s, a scalar or shape (N,) (one period per point).
    - `law`: ``"acceleration"`` (default; Z23 eq. 2 computed every period and held) or
      ``"velocity"`` (the speed-control law of Z23 eq. 33, model.md §1.6), see the module
      docstring.
    - `environment`: ``"none"`` (default), ``"spring"`` (through the force sensor) or
      ``"wall"`` (out of contact).
    - `d_v`: dimensionless damping gain d >= 0 of the velocity law, the ``- d xi'`` of
      model.md §1.6 (default 0; the paper gives none); ignored by the acceleration law.

    **Returns:** Ad, shape (N, 4, 4): the one-period closed-loop transition matrix, state
    [x_R, x_H, v_R, v_H] (acceleration law) or [x_R, x_H, v_H, u_{k-1}] (velocity law).
    """
    check_environment(environment)
    A0, B, K = _open_loop(params, law, environment, d_v)
    N = A0.shape[0]
    h = np.broadcast_to(np.asarray(h, dtype=np.float64), (N,))
    aug = np.zeros((N, 5, 5))
    aug[:, :4, :4] = A0
    aug[:, :4, 4:] = B
    E = sla.expm(aug * h[:, None, None])
    Ad = E[:, :4, :4] + E[:, :4, 4:] @ K
    if law == "velocity":
        Ad[:, 3, :] = K[:, 0, :]
    return Ad


def velocity_law_continuous(params: Mapping[str, Any], environment: str = "none",
                            d_v: float = 0.0) -> np.ndarray:
    """The continuous-time counterpart of the velocity law, state [x_R, x_H, v_H]:
    x_R' = (-K_Rp x_R + K_Rf F) / (1 + d_v), human as in model.md §1
    (:func:`hrcmap.sim._velocity_law.velocity_law_matrices` without grip damping).

    **Arguments:** `params`, `environment` as for :func:`sampled_matrices`; `d_v` the
    damping gain d >= 0 (default 0).

    **Returns:** (N, 3, 3) array.
    """
    check_environment(environment)
    _check_damping(d_v)
    c = _columns(params)
    spring = environment == "spring"
    return velocity_law_matrices(c["K_Rp"], c["K_Rf"], d_v, c["K_Hp"], c["K_Hd"], c["K_Hf"],
                                 c["K_HR"], 0.0, c["K_RE"] if spring else 0.0,
                                 c["D_RE"] if spring else 0.0)


def _check_damping(d_v, field: str = "sampled.d_v") -> None:
    if not (math.isfinite(d_v) and d_v >= 0):
        raise InputError(field, f"the damping gain d must be a number >= 0 (model.md §1.6), "
                                f"got {d_v!r}")


def certify_discrete_batch(Ad: np.ndarray, rtol: float = RTOL) -> dict[str, np.ndarray]:
    """Per-matrix discrete certificates: P from Ad^T P Ad - P = -I where the spectral
    radius is < 1, verified in float64 (eigenvalues of P and of Ad^T P Ad - P, thresholds
    of :func:`hrcmap.analysis._lmi.verify_discrete`).

    **Returns:** ``certified``, ``status`` (int8), ``spectral_radius``, ``P``, ``margin_P``,
    ``margin_lyapunov``.
    """
    Ad = np.asarray(Ad, dtype=np.float64)
    N, n, _ = Ad.shape
    finite = np.all(np.isfinite(Ad), axis=(1, 2))
    Af = np.where(finite[:, None, None], Ad, 0.0)
    rho = np.abs(np.linalg.eigvals(Af)).max(axis=1)
    out = {"certified": np.zeros(N, bool), "status": np.ones(N, np.int8),
           "spectral_radius": np.where(finite, rho, np.nan),
           "P": np.full((N, n, n), np.nan), "margin_P": np.full(N, np.nan),
           "margin_lyapunov": np.full(N, np.nan)}
    out["status"][~finite] = 2
    idx = np.flatnonzero(finite & (rho < 1.0))
    if idx.size:
        P = _normalise(discrete_lyapunov_batch(Af[idx]))
        ok, pmin, lmax, _ = _discrete_check(P, Af[idx], rtol)
        j = idx[ok]
        out["certified"][j] = True
        out["status"][j] = 0
        out["P"][j] = P[ok]
        out["margin_P"][j] = pmin[ok]
        out["margin_lyapunov"][j] = -lmax[ok]
    return out


def certify_periods(params: Mapping[str, Any], periods, law: str = "acceleration",
                    environment: str = "none", d_v: float = 0.0) -> dict[str, np.ndarray]:
    """Discrete certificates of every point at every candidate period.

    **Returns:** ``period_certified`` (N, m) and ``max_stable_period`` (N,): the largest
    candidate h such that every candidate up to it is certified (0 if the first is not).
    """
    periods = np.asarray(periods, dtype=np.float64).ravel()
    if periods.size == 0 or np.any(periods <= 0) or np.any(np.diff(periods) <= 0):
        raise InputError("periods", "candidate periods must be positive and increasing")
    cols = _columns(params)
    N, m = cols["K_Rp"].shape[0], periods.size
    rep = {k: np.repeat(v, m) for k, v in cols.items()}
    Ad = sampled_matrices(rep, np.tile(periods, N), law, environment, d_v)
    cert = certify_discrete_batch(Ad)["certified"].reshape(N, m)
    run = np.cumprod(cert, axis=1).astype(bool)
    last = np.where(run.any(axis=1), m - 1 - np.argmax(run[:, ::-1], axis=1), -1)
    maxh = np.where(last >= 0, periods[np.maximum(last, 0)], 0.0)
    return {"period_certified": cert, "max_stable_period": maxh}


def max_stable_period(params: Mapping[str, Any], law: str = "acceleration",
                      environment: str = "none", d_v: float = 0.0, h_min: float = 1e-5,
                      h_max: float = 1.0, n_grid: int = 80, bisect: int = 30
                      ) -> np.ndarray:
    """First loss of Schur stability along h (eigenvalues, not a certificate), per point.

    Scans a geometric grid of h in [h_min, h_max], then bisects between the last stable
    and the first unstable grid period. NaN where already unstable at h_min (e.g. the
    continuous loop is unstable), h_max where stable on the whole grid. An instability
    window narrower than the grid step can be missed.

    **Arguments:**

    - `params`, `law`, `environment`, `d_v`: the points and the sampled loop, as for
      :func:`sampled_matrices` (defaults ``"acceleration"``, ``"none"``, 0).
    - `h_min`: smallest period of the grid in s (default 1e-5).
    - `h_max`: largest period of the grid in s (default 1.0).
    - `n_grid`: number of geometrically spaced grid periods (default 80).
    - `bisect`: number of (geometric) bisection steps after the grid (default 30).

    **Returns:** array of shape (N,): the largest Schur-stable period in s per point (NaN
    or `h_max` as above).
    """
    cols = _columns(params)
    N = cols["K_Rp"].shape[0]
    grid = np.geomspace(h_min, h_max, n_grid)
    rep = {k: np.repeat(v, n_grid) for k, v in cols.items()}
    Ad = sampled_matrices(rep, np.tile(grid, N), law, environment, d_v)
    rho = _spectral_radius(Ad).reshape(N, n_grid)
    unstable = ~(rho < 1.0)
    first = np.where(unstable.any(axis=1), np.argmax(unstable, axis=1), n_grid)
    out = np.where(first == n_grid, h_max, np.nan)
    todo = np.flatnonzero((first > 0) & (first < n_grid))
    if todo.size:
        lo, hi = grid[first[todo] - 1], grid[first[todo]]
        sub = {k: v[todo] for k, v in cols.items()}
        for _ in range(bisect):
            mid = np.sqrt(lo * hi)
            r = _spectral_radius(sampled_matrices(sub, mid, law, environment, d_v))
            st = r < 1.0
            lo, hi = np.where(st, mid, lo), np.where(st, hi, mid)
        out[todo] = lo
    return out


def certify_sampled(point: Mapping[str, Any], period: float, *, law: str = "acceleration",
                    environment: str = "none", d_v: float = 0.0, h_max: float = 1.0,
                    rtol: float = RTOL) -> Certificate:
    """Discrete certificate of one parameter point at sample period `period` (s).

    ``details`` adds the spectral radius, ``max_stable_period`` (first loss of stability
    along h, :func:`max_stable_period`), a verified certificate at 0.999 of it, the
    continuous-time verdict of the same law (max Re lambda) and, for the velocity law,
    ``loop_gain`` = K_Rf K_Hd / K_Hf (None for K_Hf = 0: the hand does not yield to force,
    so its damping is not in the loop).

    **Arguments:**

    - `point`: parameter name -> number for one point (missing fields take their
      registered defaults; ``K_nor``/``theta_mod`` are resolved to K_Rp/K_Rf, Z23 eq. 6).
    - `period`: sample period h in s, positive and finite.
    - `law`, `environment`, `d_v`: the sampled loop, as for :func:`sampled_matrices`
      (defaults ``"acceleration"``, ``"none"``, 0).
    - `h_max`: upper end of the search for ``max_stable_period`` in s (default 1.0).
    - `rtol`: relative tolerance of the float64 re-check, as in
      :func:`hrcmap.analysis.verify_discrete` (default 1e-12).

    **Returns:** :class:`~hrcmap.analysis.Certificate` with ``period`` set; when certified
    its ``decay_rate`` (1/s) is -ln(rho_P) / h, rho_P the per-sample contraction of
    |x|_P.
    """
    t0 = time.perf_counter()
    if not (period > 0 and math.isfinite(period)):
        raise InputError("sampled.period", f"the period must be a positive number of "
                         f"seconds, got {period!r}")
    _check_law(law)
    _check_damping(d_v)
    full = _full_point(point)
    Ad = sampled_matrices(full, period, law, environment, d_v)
    r = certify_discrete_batch(Ad, rtol)
    hbar = float(max_stable_period(full, law, environment, d_v, h_max=h_max)[0])
    if law == "velocity":
        Ac = velocity_law_continuous(full, environment, d_v)[0]
    else:
        Ac = coupled_matrices(full, environment)[0]
    details = {"law": law, "spectral_radius": float(r["spectral_radius"][0]),
               "max_stable_period": hbar,
               "continuous_spectral_abscissa": float(np.linalg.eigvals(Ac).real.max())}
    if math.isfinite(hbar) and hbar > 0:
        Ah = sampled_matrices(full, 0.999 * hbar, law, environment, d_v)
        details["certified_at_0.999_max_period"] = bool(
            certify_discrete_batch(Ah, rtol)["certified"][0])
    if law == "velocity":
        # b_h = K_Hd / K_Hf is the force per hand velocity; K_Hf = 0 (admissible) is a hand
        # that does not yield, whose damping never enters the loop: no such gain.
        details["loop_gain"] = (full["K_Rf"] * full["K_Hd"] / full["K_Hf"]
                                if full["K_Hf"] != 0 else None)
        details["d_v"] = d_v
    notes = [f"exponential stability of the {law}-command loop sampled at h = {period:g} s "
             "with zero-order hold, no delay, this one parameter point; other periods, "
             "delays, jitter and quantisation are not covered"]
    st = int(r["status"][0])
    status = {0: CERTIFIED, 1: NOT_CERTIFIED, 2: SOLVER_FAILED}[st]
    cert = Certificate(status, "closed_form", None, None, {}, vertices=[full],
                       matrices=[Ad[0]], period=float(period), notes=notes, details=details)
    if status == CERTIFIED:
        ver = verify_discrete(r["P"][0], Ad, rtol)
        cert.P = r["P"][0]
        cert.margins = ver.margins()
        # Discrete decay: |x_k|_P <= rho_P^k |x_0|_P, rho_P^2 = lambda_max(P^-1 Ad^T P Ad).
        P = r["P"][0]
        q = float(sla.eigh(_sym(Ad[0].T @ P @ Ad[0]), P, eigvals_only=True)[-1])
        cert.decay_rate = float(-math.log(max(q, 1e-300)) / (2.0 * period))
    cert.wall_time = time.perf_counter() - t0
    return cert
