"""Quadratic Lyapunov certificates (LMIs) for the coupled model (model.md §3).

A *certificate* is a matrix P = P^T > 0 with A^T P + P A <= -2 alpha P for every matrix A
it covers; alpha >= 0 is its guaranteed decay rate (every trajectory satisfies
|x(t)|_P <= exp(-alpha t) |x(0)|_P). This module holds the pieces every family shares:

- **verification** (:func:`verify_continuous`, :func:`verify_discrete`): the float64
  check, independent of the solver, of the eigenvalues of P and of the Lyapunov
  expression at every matrix, with the margins;
- **per point** (:func:`certify_matrices`, :func:`certify_point`, :func:`certify_points`):
  for one A the supremum of the certifiable decay rates is exactly -max Re(lambda(A))
  (A + alpha I is Hurwitz iff a P exists), so no SDP is needed: alpha is backed off from
  the spectral abscissa and P solves the Lyapunov equation of the shifted matrix,
  batched as a Kronecker system;
- **families** (:func:`common_lyapunov`, :func:`certify_region`, :func:`certify_robust`,
  :func:`largest_certified_interval`): one P for many matrices, an SDP in cvxpy with
  Clarabel, built once per shape with ``cvxpy.Parameter`` (DPP) and re-solved during the
  bisection on alpha.

**Why the vertices of a box suffice (multi-affine parameters).** A = [[0, I], [-S, -D]]
with s11 = K_Rp + K_Rf (K_HR + K_RE), s12 = K_Rf K_HR, s21 = K_Hf K_HR,
s22 = K_Hp + K_Hf K_HR, D = diag(K_Rd + K_Rf D_RE, K_Hd) (model.md §1) is affine in
(K_Rp, K_Rf) jointly and affine in each other parameter separately, but *not* jointly
(K_Hf K_HR and K_Rf K_HR are bilinear): A is multi-affine. For a fixed P and a unit
vector x, q(theta) = x^T (A(theta)^T P + P A(theta) + 2 alpha P) x is then multi-affine
in theta, and a multi-affine function on a box attains its maximum at a vertex (it is
affine in each coordinate with the others fixed; induct on the coordinates). Hence
lambda_max(L(theta)) <= max over the vertices of lambda_max(L(v)) everywhere in the box:
the vertex margins hold on the whole box, bilinear terms included. The same holds for
a polytope in (K_Rp, K_Rf) times a box in the rest, because the expression is affine in
(K_Rp, K_Rf) jointly.

**theta_mod intervals.** K_Rp = K_nor sin(theta), K_Rf = K_nor cos(theta) is an arc, not
a box. :func:`arc_cover` replaces it by the circumscribed polygon (the arc's end points and
the intersections of the tangents at the ends of equal sub-arcs), which contains the arc
and its chord region; certifying the polygon's vertices certifies the arc. An interval
of K_nor gives the polygons at both radii: every point r u(theta) of the annular sector
is a convex combination of K_lo u(theta) and K_hi u(theta), which lie in the two
polygons, so the sector lies in their convex hull. **The certified set** is exactly that
annular sector K_nor in [K_lo, K_hi] x theta_mod in [theta_lo, theta_hi] (an arc when
K_nor is one number), stated in ``details["certified_set"]``. The polygon pokes up to
``max_overshoot`` beyond the circle only between the arc's ends (its end vertices lie on
the circle), so no gain beyond K_hi is claimed: a user who wants a margin in K_nor gives
K_nor = [lo, hi].

**Normalisation of the SDPs.** The constraints are homogeneous in P, so strict
feasibility is equivalent to feasibility of P >= I, A_k^T P + P A_k + 2 alpha P <= -I
(scale any strict solution up); trace(P) is minimised to keep P small. A solver's
"optimal" is only a candidate: the returned P is symmetrised, scaled to
lambda_max(P) = 1 and re-checked in float64 with numpy's symmetric eigensolver; it is a
certificate only if every eigenvalue clears a tolerance (``rtol`` times the matrix
scale, default 1e-12: the float64 rounding error of forming A^T P + P A and of a 4x4
symmetric eigensolve is below 2 n eps |A| |P| ~ 2e-15 |A|, so the threshold is some
500 times larger). An
infeasible SDP is reported as ``not_certified`` (no quadratic certificate of this kind
was found), never as "unstable"; a solver error as ``solver_failed``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import time
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from .._errors import InputError, suggest
from ..sim._coupled import check_environment
from ..sim._params import (
    MODEL_FIELDS,
    PARAMETERS,
    POLAR,
    CoupledParams,
    resolve_gains,
    validate_values,
)
from ._stability import char_poly, critical_theta, hurwitz, stiffness_damping

__all__ = [
    "CERTIFIED",
    "CERTIFIED_SCALED",
    "NOT_CERTIFIED",
    "SOLVER_FAILED",
    "STATUS_CODES",
    "A_PARAMETERS",
    "HUMAN_PARAMETERS",
    "GAIN_PARAMETERS",
    "Certificate",
    "Verification",
    "coupled_matrices",
    "lyapunov_batch",
    "discrete_lyapunov_batch",
    "verify_continuous",
    "verify_discrete",
    "achieved_decay",
    "certify_matrices",
    "certify_point",
    "certify_points",
    "common_lyapunov",
    "arc_cover",
    "family_vertices",
    "certify_region",
    "certify_robust",
    "exact_theta_boundary",
    "mode_iv_limit",
    "THETA_BOUNDARY_TOL",
    "largest_certified_interval",
    "largest_certified_box",
    "spot_check",
]

CERTIFIED, NOT_CERTIFIED, SOLVER_FAILED = "certified", "not_certified", "solver_failed"
#: Status of a :func:`largest_certified_box` record whose P certifies only the requested box
#: shrunk about its centre (``details["scale"]`` < 1, ``details["box_certified"]``): never
#: reported as plain ``certified``, which would claim the requested box.
CERTIFIED_SCALED = "certified_scaled"
#: Integer codes of the statuses (used in per-point arrays).
STATUS_CODES = {CERTIFIED: 0, NOT_CERTIFIED: 1, SOLVER_FAILED: 2}

#: Relative tolerance of the float64 re-verification (times the matrix scale).
RTOL = 1e-12

GAIN_PARAMETERS = ("K_Rp", "K_Rf", "K_Rd")
HUMAN_PARAMETERS = ("K_Hp", "K_Hd", "K_Hf", "K_HR")
ENV_PARAMETERS = ("K_RE", "D_RE")
#: The registered parameters that enter A (the others cannot change a certificate).
A_PARAMETERS = GAIN_PARAMETERS + HUMAN_PARAMETERS + ENV_PARAMETERS


# ----------------------------------------------------------------------------- results


@dataclasses.dataclass
class Verification:
    """Outcome of the independent float64 check of one P (or of mode-wise P's).

    Margins refer to P scaled to lambda_max(P) = 1 (for several P's: the largest
    lambda_max of them is 1). ``lyapunov_max_eig[k]`` is lambda_max of the k-th Lyapunov
    expression (negative is good); ``tolerances[k]`` the threshold it had to clear.
    """

    ok: bool
    P_min_eig: float
    lyapunov_max_eig: list[float]
    tolerances: list[float]
    tol_P: float

    def margins(self) -> dict[str, Any]:
        worst = max(self.lyapunov_max_eig) if self.lyapunov_max_eig else math.nan
        return {
            "P_min_eig": self.P_min_eig,
            "P_max_eig": 1.0,
            "P_tolerance": self.tol_P,
            "lyapunov_max_eig": worst,
            "lyapunov_max_eig_per_matrix": list(self.lyapunov_max_eig),
            "lyapunov_tolerance_per_matrix": list(self.tolerances),
        }


@dataclasses.dataclass
class Certificate:
    """One certificate (or the record of a failed attempt).

    **Fields:** ``status`` (``certified`` / ``not_certified`` / ``solver_failed``, or
    ``certified_scaled`` from :func:`largest_certified_box`: certified on a smaller box only),
    ``solver_status`` (cvxpy's own status, or ``closed_form`` / ``not_attempted: ...``),
    ``P`` (scaled to lambda_max = 1; a list for mode-wise matrices; ``None`` if none),
    ``decay_rate`` (verified alpha), ``margins`` (see :class:`Verification`),
    ``vertices`` (complete parameter sets of every matrix checked, when built from the
    model), ``matrices`` (the matrices checked), ``dwell_time``, ``period``,
    ``wall_time`` (s), ``notes`` (what the certificate does and does not prove) and
    ``details`` (kind-specific results).
    """

    status: str
    solver_status: str
    P: Any = None
    decay_rate: float | None = None
    margins: dict = dataclasses.field(default_factory=dict)
    vertices: list = dataclasses.field(default_factory=list)
    matrices: list = dataclasses.field(default_factory=list)
    dwell_time: float | None = None
    period: float | None = None
    wall_time: float = 0.0
    notes: list = dataclasses.field(default_factory=list)
    details: dict = dataclasses.field(default_factory=dict)

    @property
    def certified(self) -> bool:
        return self.status == CERTIFIED


# ------------------------------------------------------------------------ model matrices


def _columns(params: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """Every CoupledParams field as a flat float64 array, broadcast together (missing
    fields take their registered defaults)."""
    vals = {n: np.asarray(params.get(n, PARAMETERS[n].default), dtype=np.float64)
            for n in MODEL_FIELDS}
    shape = np.broadcast_shapes(*(v.shape for v in vals.values()))
    return {k: np.broadcast_to(v, shape).reshape(-1) for k, v in vals.items()}


def coupled_matrices(params: Mapping[str, Any], environment: str = "none") -> np.ndarray:
    """Stack of A matrices (N, 4, 4) of the coupled model for flat parameter arrays.

    Uses :func:`hrcmap.analysis._stability.stiffness_damping` (the single home of S and D,
    model.md §1), so it agrees with :func:`hrcmap.sim._coupled.system_matrices`. Missing
    fields take their registered defaults.

    **Arguments:**

    - `params`: parameter name to a scalar or a 1-D array (broadcast together).
    - `environment`: ``"none"``, ``"spring"`` (in A) or ``"wall"`` (out of contact).
    """
    check_environment(environment)
    vals = _columns(params)
    s11, s12, s21, s22, d1, d2 = stiffness_damping(CoupledParams(**vals), environment)
    N = vals["K_Rp"].shape[0]
    A = np.zeros((N, 4, 4))
    A[:, 0, 2] = A[:, 1, 3] = 1.0
    A[:, 2, 0], A[:, 2, 1], A[:, 3, 0], A[:, 3, 1] = -s11, -s12, -s21, -s22
    A[:, 2, 2], A[:, 3, 3] = -d1, -d2
    return A


def _full_point(values: Mapping[str, Any]) -> dict[str, float]:
    """A complete, plain-float parameter set (every CoupledParams field) by name.

    K_nor/theta_mod in `values` are resolved to K_Rp/K_Rf (Z23 eq. 6)."""
    values = resolve_gains(values)
    full = {n: float(PARAMETERS[n].default) for n in MODEL_FIELDS}
    full.update({k: float(v) for k, v in values.items() if k in full})
    return full


# ------------------------------------------------------------------ closed-form solvers


def _sym(M):
    return 0.5 * (M + np.swapaxes(M, -1, -2))


def lyapunov_batch(A: np.ndarray, Q: np.ndarray | None = None) -> np.ndarray:
    """Solve A^T P + P A = -Q for a stack of matrices (Kronecker form, batched LAPACK).

    vec(A^T P + P A) = (I kron A^T + A^T kron I) vec(P) with row-major vec. Equivalent to
    ``scipy.linalg.solve_continuous_lyapunov(A.T, -Q)`` per matrix. Q defaults to I.

    **Arguments:** `A` of shape (N, n, n) (or (n, n)); `Q` broadcastable to it.
    **Returns:** P of the same shape (NaN where the Kronecker system is singular).
    """
    def kron(At, n):
        eye = np.eye(n)
        # K[(i,j),(k,l)] = A_ki delta_jl + delta_ik A_lj  (coefficient of P_kl in L_ij)
        return (At[:, :, None, :, None] * eye[None, None, :, None, :]
                + eye[None, :, None, :, None] * At[:, None, :, None, :]
                ).reshape(-1, n * n, n * n)

    return _kronecker_solve(A, Q, kron)


def discrete_lyapunov_batch(Ad: np.ndarray, Q: np.ndarray | None = None) -> np.ndarray:
    """Solve Ad^T P Ad - P = -Q for a stack of matrices (Kronecker form, batched).

    Equivalent to ``scipy.linalg.solve_discrete_lyapunov(Ad.T, Q)`` per matrix.
    """
    def kron(At, n):
        # (Ad^T P Ad)_ij = sum_kl Ad_ki P_kl Ad_lj  ->  K[(i,j),(k,l)] = At_ik At_jl
        K = (At[:, :, None, :, None] * At[:, None, :, None, :]).reshape(-1, n * n, n * n)
        return K - np.eye(n * n)

    return _kronecker_solve(Ad, Q, kron)


def _kronecker_solve(A, Q, kron):
    """Solve L(P) = -Q for a stack of matrices A (or one (n, n) matrix), Q defaulting to
    I, where ``kron(A^T, n)`` is the (N, n^2, n^2) matrix of the linear map L on the
    row-major vec(P). **Returns:** the symmetrised P, of the shape of A."""
    A = np.asarray(A, dtype=np.float64)
    single = A.ndim == 2
    A = A[None] if single else A
    N, n, _ = A.shape
    Q = np.broadcast_to(np.eye(n) if Q is None else np.asarray(Q, dtype=np.float64),
                        (N, n, n))
    K = kron(np.swapaxes(A, 1, 2), n)
    P = _batched_solve(K, -Q.reshape(N, n * n))
    P = _sym(P.reshape(N, n, n))
    return P[0] if single else P


def _batched_solve(K, b):
    try:
        return np.linalg.solve(K, b[..., None])[..., 0]
    except np.linalg.LinAlgError:  # one singular system: solve one by one
        out = np.full(b.shape, np.nan)
        for i in range(K.shape[0]):
            with contextlib.suppress(np.linalg.LinAlgError):
                out[i] = np.linalg.solve(K[i], b[i])
        return out


# ------------------------------------------------------------------------- verification


def _normalise(P):
    """Symmetrise and scale to lambda_max = 1 (batched over leading axes); NaN where P is
    not finite (a singular Lyapunov system at a marginal point) or has no positive
    eigenvalue."""
    P = _sym(np.asarray(P, dtype=np.float64))
    finite = np.all(np.isfinite(P), axis=(-2, -1))
    # eigvalsh raises "Eigenvalues did not converge" on a NaN matrix: only finite ones.
    top = np.linalg.eigvalsh(np.where(finite[..., None, None], P, 0.0))[..., -1]
    with np.errstate(invalid="ignore", divide="ignore"):
        return P / np.where(finite & (top > 0), top, np.nan)[..., None, None]


def _spectral_radius(M):
    """max |lambda| per matrix of a stack; inf where a matrix is not finite (an overflowed
    matrix exponential) instead of numpy's LinAlgError."""
    M = np.asarray(M, dtype=np.float64)
    finite = np.all(np.isfinite(M), axis=(-2, -1))
    rho = np.abs(np.linalg.eigvals(np.where(finite[..., None, None], M, 0.0))).max(axis=-1)
    return np.where(finite, rho, np.inf)


def _spec_norm(A):
    return np.linalg.norm(A, ord=2, axis=(-2, -1))


def _continuous_check(P, A, alpha=0.0, rtol: float = RTOL):
    """The one float64 test of the continuous Lyapunov inequality, batched: P (..., n, n),
    already scaled to lambda_max = 1, on A (..., n, n) (broadcast), decay rate alpha
    (scalar or (...,)). Passes where lambda_min(P) > rtol and lambda_max(A^T P + P A +
    2 alpha P) < -rtol (2 |A|_2 + 2 |alpha|) (the thresholds of the module docstring).
    **Returns:** ``(ok, pmin, lmax, tol)`` arrays; ok is False where P is not finite."""
    P = np.asarray(P, dtype=np.float64)
    A = np.asarray(A, dtype=np.float64)
    alpha = np.asarray(alpha, dtype=np.float64)
    finite = np.all(np.isfinite(P), axis=(-2, -1))
    Ps = np.where(finite[..., None, None], P, np.eye(P.shape[-1]))
    pmin = np.linalg.eigvalsh(Ps)[..., 0]
    M = np.swapaxes(A, -1, -2) @ Ps
    lmax = np.linalg.eigvalsh(_sym(M + np.swapaxes(M, -1, -2)
                                   + 2.0 * alpha[..., None, None] * Ps))[..., -1]
    tol = rtol * (2.0 * _spec_norm(A) + 2.0 * np.abs(alpha))
    return finite & (pmin > rtol) & (lmax < -tol), pmin, lmax, tol


def _discrete_check(P, Ad, rtol: float = RTOL, P_next=None):
    """The one float64 test of the discrete Lyapunov inequality, batched like
    :func:`_continuous_check`: lambda_min(P) > rtol and lambda_max(Ad^T P_next Ad - P) <
    -rtol (|Ad|_2^2 + 1), P_next = P unless given (a switch i -> j of a dwell-time
    certificate). **Returns:** ``(ok, pmin, lmax, tol)``."""
    P = np.asarray(P, dtype=np.float64)
    Ad = np.asarray(Ad, dtype=np.float64)
    Pj = P if P_next is None else np.asarray(P_next, dtype=np.float64)
    finite = np.all(np.isfinite(P), axis=(-2, -1)) & np.all(np.isfinite(Pj), axis=(-2, -1))
    eye = np.eye(P.shape[-1])
    Ps = np.where(finite[..., None, None], P, eye)
    Pjs = np.where(finite[..., None, None], Pj, eye)
    pmin = np.linalg.eigvalsh(Ps)[..., 0]
    lmax = np.linalg.eigvalsh(_sym(np.swapaxes(Ad, -1, -2) @ Pjs @ Ad - Ps))[..., -1]
    tol = rtol * (_spec_norm(Ad) ** 2 + 1.0)
    return finite & (pmin > rtol) & (lmax < -tol), pmin, lmax, tol


def verify_continuous(P, matrices: Sequence[np.ndarray], alpha: float = 0.0,
                      rtol: float = RTOL) -> Verification:
    """Independent float64 check of A_k^T P + P A_k + 2 alpha P < 0 and P > 0.

    P is symmetrised and scaled to lambda_max(P) = 1. It passes if lambda_min(P) > rtol and,
    for every k, lambda_max(A_k^T P + P A_k + 2 alpha P) < -rtol (2 |A_k|_2 + 2 |alpha|);
    the thresholds exceed the Lyapunov expression's rounding error ~500 times (module
    docstring). This is model.md §3's numerical re-check after the solve.

    **Arguments:**

    - `P`: candidate certificate, shape (n, n) (n = 4 for the coupled model); need not be
      exactly symmetric or normalised.
    - `matrices`: the system matrices A_k it must cover, a sequence of (n, n) arrays (or
      one (m, n, n) array).
    - `alpha`: decay rate in 1/s that P must guarantee, A_k^T P + P A_k <= -2 alpha P
      (default 0: plain stability).
    - `rtol`: relative tolerance of the eigenvalue tests, times the matrix scale
      (default :data:`RTOL` = 1e-12).

    **Returns:** :class:`Verification` (``ok`` False, with NaN margins, if P is not finite
    after scaling).
    """
    Pn = _normalise(P)
    As = np.asarray(matrices, dtype=np.float64).reshape(-1, *Pn.shape)
    if not np.all(np.isfinite(Pn)):
        return Verification(False, math.nan, [math.nan] * len(As), [math.nan] * len(As), rtol)
    ok, pmin, lmax, tol = _continuous_check(Pn[None], As, alpha, rtol)
    return Verification(bool(np.all(ok)), float(pmin[0]), [float(x) for x in lmax],
                        [float(t) for t in tol], rtol)


def verify_discrete(P, matrices: Sequence[np.ndarray], rtol: float = RTOL) -> Verification:
    """Independent float64 check of Ad_k^T P Ad_k - P < 0 and P > 0 (P scaled as above).

    Threshold for the k-th expression: rtol (|Ad_k|_2^2 + 1).

    **Arguments:**

    - `P`: candidate certificate, shape (n, n); symmetrised and scaled to lambda_max = 1.
    - `matrices`: the discrete-time transition matrices Ad_k (one sample period each), a
      sequence of (n, n) arrays (or one (m, n, n) array).
    - `rtol`: relative tolerance (default :data:`RTOL` = 1e-12), as in
      :func:`verify_continuous`.

    **Returns:** :class:`Verification`.
    """
    Pn = _normalise(P)
    Ads = np.asarray(matrices, dtype=np.float64).reshape(-1, *Pn.shape)
    if not np.all(np.isfinite(Pn)):
        return Verification(False, math.nan, [math.nan] * len(Ads), [math.nan] * len(Ads),
                            rtol)
    ok, pmin, lmax, tol = _discrete_check(Pn[None], Ads, rtol)
    return Verification(bool(np.all(ok)), float(pmin[0]), [float(x) for x in lmax],
                        [float(t) for t in tol], rtol)


def achieved_decay(P, matrices: Sequence[np.ndarray]) -> float:
    """The largest alpha that `P` certifies on all `matrices` (no margin): the minimum over
    k of lambda_min(-(A_k^T P + P A_k), P) / 2, a symmetric-definite generalized
    eigenvalue. NaN if P is not positive definite."""
    Pn = _normalise(P)
    best = math.inf
    try:
        for A in np.asarray(matrices, dtype=np.float64).reshape(-1, *Pn.shape):
            L = _sym(A.T @ Pn + Pn @ A)
            best = min(best, float(sla.eigh(-L, Pn, eigvals_only=True)[0]) / 2.0)
    except (np.linalg.LinAlgError, ValueError):
        return math.nan
    return best


# --------------------------------------------------------------------------- per point


def certify_matrices(A: np.ndarray, backoff: float = 1e-3, rtol: float = RTOL) -> dict:
    """Batched per-point certificates with a near-optimal decay rate (closed form).

    For one A the certifiable decay rates are exactly alpha < alpha* = -max Re(lambda(A)).
    Each point tries alpha = alpha* (1 - backoff), then alpha* / 2, then 0, taking the first
    at which P, the solution of (A + alpha I)^T P + P (A + alpha I) = -I, passes the float64
    check (eigenvalues of P and of A^T P + P A + 2 alpha P, with the thresholds of
    :func:`verify_continuous`). A point with alpha* <= 0 is not certified (no P exists);
    a point with non-finite entries or a singular Kronecker system is ``solver_failed``.

    **Arguments:** `A` (N, n, n) float64; `backoff` in (0, 1); `rtol` as above.

    **Returns:** dict of arrays: ``certified`` (bool), ``status`` (int8, :data:`STATUS_CODES`),
    ``decay_rate`` (verified alpha; NaN if not certified), ``decay_bound`` (alpha*, the
    supremum; ``decay_rate`` is within ``backoff`` of it when the first try passes),
    ``P`` (N, n, n, scaled to lambda_max = 1; NaN if not certified), ``margin_P``
    (lambda_min of the scaled P) and ``margin_lyapunov`` (-lambda_max of the scaled
    Lyapunov expression).
    """
    A = np.asarray(A, dtype=np.float64)
    if A.ndim == 2:
        A = A[None]
    N, n, _ = A.shape
    finite = np.all(np.isfinite(A), axis=(1, 2))
    Af = np.where(finite[:, None, None], A, 0.0)
    bound = -np.linalg.eigvals(Af).real.max(axis=1)
    out = {
        "certified": np.zeros(N, bool),
        "status": np.full(N, STATUS_CODES[NOT_CERTIFIED], np.int8),
        "decay_rate": np.full(N, np.nan),
        "decay_bound": np.where(finite, bound, np.nan),
        "P": np.full((N, n, n), np.nan),
        "margin_P": np.full(N, np.nan),
        "margin_lyapunov": np.full(N, np.nan),
    }
    out["status"][~finite] = STATUS_CODES[SOLVER_FAILED]
    todo = np.flatnonzero(finite & (bound > 0))
    eye = np.eye(n)
    for frac in (1.0 - backoff, 0.5, 0.0):
        if todo.size == 0:
            break
        alpha = frac * bound[todo]
        P = _normalise(lyapunov_batch(Af[todo] + alpha[:, None, None] * eye))
        ok, pmin, lmax, _ = _continuous_check(P, Af[todo], alpha, rtol)
        idx = todo[ok]
        out["certified"][idx] = True
        out["status"][idx] = STATUS_CODES[CERTIFIED]
        out["decay_rate"][idx] = alpha[ok]
        out["P"][idx] = P[ok]
        out["margin_P"][idx] = pmin[ok]
        out["margin_lyapunov"][idx] = -lmax[ok]
        todo = todo[~ok]
    return out


def certify_point(A: np.ndarray, method: str = "lyapunov", backoff: float = 1e-3,
                  rtol: float = RTOL) -> Certificate:
    """Certificate with a guaranteed decay rate for one matrix (model.md §3, family 1).

    ``method="lyapunov"``: the closed form of :func:`certify_matrices`.
    ``method="sdp"``: maximise alpha by bisection on the LMI of :func:`common_lyapunov`
    (for comparison; same answer up to the bisection tolerance, 100x slower).

    **Arguments:**

    - `A`: the system matrix, shape (n, n) (n = 4 for the coupled model, e.g. from
      :func:`hrcmap.sim.system_matrices`).
    - `method`: ``"lyapunov"`` (default) or ``"sdp"``, see above.
    - `backoff`: relative back-off of the first decay rate tried below the supremum
      alpha* = -max Re(lambda(A)), in (0, 1) (default 1e-3); ``"lyapunov"`` only.
    - `rtol`: relative tolerance of the float64 re-check (default :data:`RTOL`).

    **Returns:** :class:`Certificate`; ``details["decay_bound"]`` is alpha* (1/s) for
    ``"lyapunov"``.
    """
    t0 = time.perf_counter()
    A = np.asarray(A, dtype=np.float64)
    if method == "sdp":
        return common_lyapunov([A], rtol=rtol)
    if method != "lyapunov":
        raise InputError("method", f"unknown method '{method}'; choose 'lyapunov' or 'sdp'")
    r = certify_matrices(A[None], backoff=backoff, rtol=rtol)
    status = [k for k, v in STATUS_CODES.items() if v == r["status"][0]][0]
    if status == CERTIFIED:
        ver = verify_continuous(r["P"][0], [A], float(r["decay_rate"][0]), rtol)
        return Certificate(status, "closed_form", r["P"][0], float(r["decay_rate"][0]),
                           ver.margins(), matrices=[A], wall_time=time.perf_counter() - t0,
                           details={"decay_bound": float(r["decay_bound"][0])})
    return Certificate(status, "closed_form", None, None, {}, matrices=[A],
                       wall_time=time.perf_counter() - t0,
                       details={"decay_bound": float(r["decay_bound"][0])})


def certify_points(params: Mapping[str, np.ndarray], environment: str = "none",
                   periods=None, law: str = "acceleration") -> dict[str, np.ndarray]:
    """Per-point certificates over flat arrays of parameters (one entry per grid point).

    **Arguments:**

    - `params`: every CoupledParams field (missing ones take defaults) as 1-D arrays of
      one length N (scalars broadcast).
    - `environment`: as :func:`hrcmap.analysis.analyze`.
    - `periods`: ``None`` (continuous time only) or an increasing 1-D array of candidate
      sample periods h (s) for the zero-order-hold model of `law` (see
      :mod:`hrcmap.analysis._lmi_sampled`).
    - `law`: ``"acceleration"`` (Z23 eq. 2 computed each period and held) or
      ``"velocity"`` (model.md §1.6).

    **Returns:** dict of arrays of length N: ``certified`` (bool), ``decay_rate`` (s^-1,
    NaN where not certified), ``decay_bound`` (-spectral abscissa), ``cert_status``
    (int8 :data:`STATUS_CODES`), ``margin_P``, ``margin_lyapunov``; with `periods` also
    ``period_certified`` (N, m) and ``max_stable_period`` (N,): the largest candidate h
    such that every candidate up to it has a verified discrete certificate (0 if the
    smallest fails). Grid-limited: it says nothing about periods between candidates.
    """
    A = coupled_matrices(params, environment)
    r = certify_matrices(A)
    out = {"certified": r["certified"], "decay_rate": r["decay_rate"],
           "decay_bound": r["decay_bound"], "cert_status": r["status"],
           "margin_P": r["margin_P"], "margin_lyapunov": r["margin_lyapunov"]}
    if periods is not None:
        from ._lmi_sampled import certify_periods

        out.update(certify_periods(params, periods, law=law, environment=environment))
    return out


# ------------------------------------------------------------------- common-P SDP (DPP)


def _solve_clarabel(problem: cp.Problem) -> str | None:
    """Solve `problem` with Clarabel, its "may be inaccurate" warnings silenced (every
    result is re-verified in float64 anyway). **Returns:** None, or on a solver error the
    one-line status ``"solver_error: ..."`` (at most 200 characters)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        return f"solver_error: {exc}".splitlines()[0][:200]
    return None


class _CommonLyapunovSDP:
    """min trace(P) s.t. P >= I, A_k^T P + P A_k + 2 alpha P <= -I (k = 1..m); DPP."""

    def __init__(self, n: int, m: int):
        eye = np.eye(n)
        self.A = [cp.Parameter((n, n)) for _ in range(m)]
        self.alpha = cp.Parameter()
        self.P = cp.Variable((n, n), symmetric=True)
        cons = [self.P >> eye]
        for Ak in self.A:
            M = Ak.T @ self.P
            cons.append(M + M.T + 2.0 * self.alpha * self.P << -eye)
        self.problem = cp.Problem(cp.Minimize(cp.trace(self.P)), cons)

    def solve(self, matrices, alpha: float):
        for par, Ak in zip(self.A, matrices, strict=True):
            par.value = Ak
        self.alpha.value = float(alpha)
        error = _solve_clarabel(self.problem)
        if error is not None:
            return error, None
        status = self.problem.status
        if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and self.P.value is not None:
            return status, np.array(self.P.value, dtype=np.float64)
        return str(status), None


@functools.lru_cache(maxsize=64)
def _common_sdp(n: int, m: int) -> _CommonLyapunovSDP:
    return _CommonLyapunovSDP(n, m)


def _classify(solver_status: str) -> str:
    if solver_status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        return NOT_CERTIFIED
    if solver_status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        return NOT_CERTIFIED  # solved but the float64 check failed
    return SOLVER_FAILED


def common_lyapunov(matrices: Sequence[np.ndarray], *, maximize_decay: bool = True,
                    decay_rtol: float = 1e-3, rtol: float = RTOL,
                    vertices: list | None = None) -> Certificate:
    """One P for all `matrices` (quadratic stability), with the largest common decay rate.

    First the LMI at alpha = 0 (is there a common P at all?), then bisection on alpha in
    [alpha_0, min_k alpha*_k] (each vertex's own bound is an upper bound), re-solving the
    same DPP problem; after each feasible solve the bracket jumps to the decay rate the
    returned P actually achieves (:func:`achieved_decay`). Stops when the bracket is below
    `decay_rtol` of its upper end. The reported P is the one of the best verified alpha.
    A matrix with max Re(lambda) >= 0 cannot share a P: reported without calling the
    solver (``solver_status = "not_attempted: ..."``).

    **Arguments:**

    - `matrices`: the family A_1..A_m, a non-empty sequence of (n, n) arrays of one size.
    - `maximize_decay`: bisect on alpha for the largest common decay rate (default True);
      False stops after the alpha = 0 LMI (model.md §3's plain existence question).
    - `decay_rtol`: relative width of the alpha bracket at which the bisection stops
      (default 1e-3).
    - `rtol`: relative tolerance of the float64 re-check (default :data:`RTOL`).
    - `vertices`: the complete parameter sets the matrices were built from, stored in the
      certificate for the record (default None: none).

    **Returns:** :class:`Certificate` with the margins of the final verification.
    """
    t0 = time.perf_counter()
    As = [np.asarray(A, dtype=np.float64) for A in matrices]
    if not As:
        raise InputError("matrices", "an empty family has nothing to certify")
    n = As[0].shape[0]
    stack = np.stack(As)
    vertices = vertices or []
    if not np.all(np.isfinite(stack)):
        return Certificate(SOLVER_FAILED, "not_attempted: non-finite matrix", matrices=As,
                           vertices=vertices, wall_time=time.perf_counter() - t0)
    bounds = -np.linalg.eigvals(stack).real.max(axis=1)
    if np.any(bounds <= 0):
        k = int(np.argmin(bounds))
        return Certificate(NOT_CERTIFIED, f"not_attempted: matrix {k} has spectral "
                           f"abscissa {-bounds[k]:.6g} >= 0", matrices=As, vertices=vertices,
                           wall_time=time.perf_counter() - t0,
                           details={"unstable_matrix": k, "decay_bounds": bounds.tolist()})
    sdp = _common_sdp(n, len(As))
    solver_status, P = sdp.solve(As, 0.0)
    solves = 1
    best = None  # (alpha, P, verification)
    if P is not None:
        ver = verify_continuous(P, As, 0.0, rtol)
        if ver.ok:
            best = (0.0, P, ver)
    if best is None:
        return Certificate(_classify(solver_status), solver_status, None, None,
                           matrices=As, vertices=vertices, wall_time=time.perf_counter() - t0,
                           details={"decay_bounds": bounds.tolist(), "solves": solves})
    lo, hi = 0.0, float(bounds.min())
    final_status = solver_status
    if maximize_decay:
        lo = _try_achieved(best, As, rtol)
        if lo > best[0]:
            best = (lo, best[1], verify_continuous(best[1], As, lo, rtol))
        while hi - lo > decay_rtol * hi and solves < 60:
            mid = 0.5 * (lo + hi)
            st, P = sdp.solve(As, mid)
            solves += 1
            ver = verify_continuous(P, As, mid, rtol) if P is not None else None
            if ver is not None and ver.ok:
                final_status = st
                best = (mid, P, ver)
                lo = mid
                a = _try_achieved(best, As, rtol)
                if a > lo:
                    best = (a, P, verify_continuous(P, As, a, rtol))
                    lo = a
            else:
                hi = mid
    alpha, P, ver = best
    return Certificate(CERTIFIED, final_status, _normalise(P), alpha, ver.margins(),
                       vertices=vertices, matrices=As, wall_time=time.perf_counter() - t0,
                       details={"decay_bound": hi, "decay_bounds": bounds.tolist(),
                                "solves": solves})


def _try_achieved(best, As, rtol):
    """The decay rate P really achieves, backed off by 1e-6 relative and verified."""
    a = achieved_decay(best[1], As)
    if not math.isfinite(a) or a <= best[0]:
        return best[0]
    a = a * (1.0 - 1e-6)
    return a if verify_continuous(best[1], As, a, rtol).ok else best[0]


# ----------------------------------------------------------------------------- vertices


def arc_cover(K_nor: float, theta_lo: float, theta_hi: float,
              max_overshoot: float = 5e-3) -> np.ndarray:
    """Vertices (K_Rp, K_Rf) of a polygon containing the arc K_nor (sin t, cos t),
    t in [theta_lo, theta_hi] (Z23 eq. 6).

    The arc is split into m equal sub-arcs of angle delta with 1/cos(delta/2) - 1 <=
    `max_overshoot`; the polygon's vertices are the arc's two end points and, for each
    sub-arc, the intersection of the tangents at its ends (radius K_nor / cos(delta/2), at
    the sub-arc's mid angle). Each sub-arc lies in the triangle of its end points and that
    intersection, so the polygon (the convex hull) contains the arc; it reaches at most
    ``max_overshoot`` K_nor beyond the circle.

    **Arguments:**

    - `K_nor`: gain magnitude (radius of the arc) in 1/s^2, Z23 eq. 6.
    - `theta_lo`, `theta_hi`: ends of the theta_mod interval in rad, theta_lo <= theta_hi.
    - `max_overshoot`: largest relative distance of the polygon beyond the circle
      (default 5e-3, i.e. 0.5 % of K_nor); smaller means more vertices.

    **Returns:** (m + 2, 2) array of (K_Rp, K_Rf) vertices in arc order, K_Rp clipped at 0
    (a single point when theta_lo == theta_hi).
    """
    if theta_hi < theta_lo:
        raise InputError("theta_mod", f"interval [{theta_lo:g}, {theta_hi:g}] has lo > hi")
    ends = [theta_lo] if theta_hi == theta_lo else [theta_lo, theta_hi]
    pts = [(K_nor * math.sin(t), K_nor * math.cos(t)) for t in ends]
    span = theta_hi - theta_lo
    if span > 0 and K_nor > 0:
        dmax = 2.0 * math.acos(1.0 / (1.0 + max_overshoot))
        m = max(1, math.ceil(span / dmax))
        delta = span / m
        r = K_nor / math.cos(delta / 2.0)
        for k in range(m):
            mid = theta_lo + (k + 0.5) * delta
            pts.insert(-1, (r * math.sin(mid), r * math.cos(mid)))
    out = np.array(pts)
    out[:, 0] = np.maximum(out[:, 0], 0.0)  # sin(pi) = 1e-16 -> K_Rp = 0
    return out


def _interval(name: str, value, field: str) -> tuple[float, float]:
    """A scalar or [lo, hi] as a (lo, hi) pair, checked."""
    if isinstance(value, (list, tuple, np.ndarray)):
        if any(isinstance(x, (bool, str)) for x in np.ravel(np.asarray(value, dtype=object))):
            raise InputError(field, f"an interval is [lo, hi] of numbers, got {value!r}")
        try:
            v = list(np.asarray(value, dtype=float).ravel())
        except (TypeError, ValueError):
            raise InputError(field, f"an interval is [lo, hi] of numbers, got {value!r}"
                             ) from None
        if len(v) != 2:
            raise InputError(field, f"an interval is [lo, hi]; got {len(v)} numbers")
        lo, hi = v
    else:
        try:
            lo = hi = float(value)
        except (TypeError, ValueError):
            raise InputError(field, f"expected a number or [lo, hi], got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise InputError(field, "interval ends must be finite numbers")
    if lo > hi:
        raise InputError(field, f"interval [{lo:g}, {hi:g}] has lo > hi")
    spec = PARAMETERS.get(name) or POLAR.get(name)
    if spec is not None:
        validate_values({name: np.array([lo, hi])}, prefix=field.rsplit(".", 1)[0])
    return lo, hi


def family_vertices(box: Mapping[str, Any] | None = None, *, theta_mod=None, K_nor=None,
                    base: Mapping[str, Any] | None = None, max_overshoot: float = 5e-3,
                    field: str = "family") -> list[dict[str, float]]:
    """Every vertex of a parameter set, each a complete parameter set by name.

    The set is (a polygon in (K_Rp, K_Rf)) x (a box in the other parameters of A):

    - `box`: name -> number or [lo, hi] for names in :data:`A_PARAMETERS`;
    - `theta_mod`, `K_nor`: number or [lo, hi]; with `theta_mod` the gain polygon is
      :func:`arc_cover` at each end of the K_nor interval (K_nor defaults to its
      registered default, 10); not combinable with K_Rp/K_Rf in `box`;
    - `base`: fixed values of everything else (defaults for what is missing).

    **Raises:** :class:`InputError` for unknown names (with the closest name), lo > hi,
    out-of-range ends, or a parameter that does not enter A.
    """
    box = dict(box or {})
    base = dict(base or {})
    for name in box:
        if name not in A_PARAMETERS:
            if name in PARAMETERS or name in POLAR:
                raise InputError(f"{field}.{name}", "does not enter A, so it cannot change "
                                 "a certificate; fix it in [model] instead")
            raise InputError(f"{field}.{name}", "unknown parameter"
                             + suggest(name, A_PARAMETERS + tuple(POLAR)))
    ranges = {k: _interval(k, v, f"{field}.{k}") for k, v in box.items()}
    if theta_mod is not None or K_nor is not None:
        for cart in ("K_Rp", "K_Rf"):
            if cart in ranges:
                raise InputError(f"{field}.{cart}", f"give either {cart} or "
                                 "K_nor/theta_mod, not both")
        th = _interval("theta_mod", POLAR["theta_mod"].default if theta_mod is None
                       else theta_mod, f"{field}.theta_mod")
        kn = _interval("K_nor", POLAR["K_nor"].default if K_nor is None else K_nor,
                       f"{field}.K_nor")
        gains = np.concatenate([arc_cover(r, th[0], th[1], max_overshoot)
                                for r in sorted(set(kn))])
    else:
        rp = ranges.pop("K_Rp", None)
        rf = ranges.pop("K_Rf", None)
        b = _full_point(base)
        rp = sorted(set(rp)) if rp else [b["K_Rp"]]
        rf = sorted(set(rf)) if rf else [b["K_Rf"]]
        gains = np.array([(x, y) for x in rp for y in rf])
    names = list(ranges)
    grids = [sorted(set(ranges[k])) for k in names]
    combos = np.array(np.meshgrid(*grids, indexing="ij")).reshape(len(names), -1).T \
        if names else np.zeros((1, 0))
    out, seen = [], set()
    for g in gains:
        for c in combos:
            v = _full_point(base)
            v["K_Rp"], v["K_Rf"] = float(g[0]), float(g[1])
            v.update({k: float(x) for k, x in zip(names, c, strict=True)})
            key = tuple(v[k] for k in MODEL_FIELDS)
            if key not in seen:
                seen.add(key)
                out.append(v)
    return out


def _matrices_of(vertices, environment):
    cols = {k: np.array([v[k] for v in vertices]) for k in MODEL_FIELDS}
    return list(coupled_matrices(cols, environment))


_REGION_NOTE = ("quadratic stability of the linear model: one P for every parameter value "
                "in the set, fixed or slowly or arbitrarily time-varying within it; it does "
                "not cover the wall environment in contact, saturation, sampling or delays")
_ARC_NOTE = ("certified set: K_nor in [{:.6g}, {:.6g}] x theta_mod in [{:.6g}, {:.6g}] rad "
             "(an annular sector; an arc when K_nor is one value), inside the convex hull "
             "of the certified polygon's vertices; no gain beyond that K_nor range is "
             "claimed")


def certify_region(box: Mapping[str, Any] | None = None, *, theta_mod=None, K_nor=None,
                   base: Mapping[str, Any] | None = None, environment: str = "none",
                   maximize_decay: bool = True, max_overshoot: float = 5e-3,
                   rtol: float = RTOL, field: str = "region") -> Certificate:
    """One P for a box of gains, or a theta_mod interval at fixed (or boxed) K_nor
    (model.md §3, family 4; Z23 eq. 6); human parameters in `box` make it robust.

    **Arguments:** see :func:`family_vertices`; `environment` as for ``analyze``.

    - `box`: parameter name -> number or [lo, hi] for names in :data:`A_PARAMETERS`
      (default None: no box, only the gains).
    - `theta_mod`: switch angle in rad, a number or [lo, hi] (Z23 eq. 6); its arc is
      replaced by :func:`arc_cover`; not combinable with K_Rp/K_Rf in `box`. Default
      None: the gains come from `box` or `base` (or, if `K_nor` is given, theta_mod takes
      its registered default, pi/4).
    - `K_nor`: gain magnitude in 1/s^2, a number or [lo, hi] (default None: its registered
      default, 10, when `theta_mod` is given).
    - `base`: parameter name -> fixed value for everything not in the set (default None:
      registered defaults).
    - `environment`: ``"none"`` (default), ``"spring"`` (in A) or ``"wall"`` (out of
      contact).
    - `maximize_decay`: also maximise the common decay rate (default True), see
      :func:`common_lyapunov`.
    - `max_overshoot`: relative overshoot of the arc's polygon, see :func:`arc_cover`
      (default 5e-3).
    - `rtol`: relative tolerance of the float64 re-check (default :data:`RTOL`).
    - `field`: prefix of the field named in an :class:`InputError` (default
      ``"region"``, the configuration section).

    **Returns:** :class:`Certificate` whose ``vertices`` list every vertex checked; with
    `theta_mod` or `K_nor`, ``details["certified_set"]`` is the annular sector certified,
    ``{"K_nor": [lo, hi], "theta_mod": [lo, hi]}`` (module docstring).
    """
    check_environment(environment)
    verts = family_vertices(box, theta_mod=theta_mod, K_nor=K_nor, base=base,
                            max_overshoot=max_overshoot, field=field)
    cert = common_lyapunov(_matrices_of(verts, environment), maximize_decay=maximize_decay,
                           rtol=rtol, vertices=verts)
    cert.notes.append(_REGION_NOTE)
    if theta_mod is not None or K_nor is not None:
        th = _interval("theta_mod", POLAR["theta_mod"].default if theta_mod is None
                       else theta_mod, f"{field}.theta_mod")
        kn = _interval("K_nor", POLAR["K_nor"].default if K_nor is None else K_nor,
                       f"{field}.K_nor")
        cert.details["certified_set"] = {"K_nor": list(kn), "theta_mod": list(th)}
        cert.notes.append(_ARC_NOTE.format(*kn, *th))
    return cert


def certify_robust(gains: Mapping[str, Any] | None = None,
                   human: Mapping[str, Any] | None = None, **kwargs) -> Certificate:
    """Robust certificate: one P for a gain set times a box of human parameters
    (K_Hp, K_Hd, K_Hf, K_HR; model.md §3, family 2). The certified set is the Cartesian
    product. Keyword arguments as :func:`certify_region`.

    **Arguments:**

    - `gains`: the gain set, name -> number or [lo, hi] for K_Rp, K_Rf, K_Rd (default
      None: the gains of `base` or their defaults; pass ``theta_mod``/``K_nor`` as keyword
      arguments for an arc instead).
    - `human`: the box of human parameters, name -> number or [lo, hi] for K_Hp, K_Hd,
      K_Hf, K_HR (the environment's K_RE, D_RE are accepted too); default None: nominal.

    **Returns:** :class:`Certificate`, as :func:`certify_region` (error field prefix
    ``"robust"`` unless ``field`` is given).
    """
    human = dict(human or {})
    for k in human:
        if k not in HUMAN_PARAMETERS + ENV_PARAMETERS:
            raise InputError(f"robust.{k}", "not a human parameter"
                             + suggest(k, HUMAN_PARAMETERS))
    kwargs.setdefault("field", "robust")
    return certify_region({**dict(gains or {}), **human}, **kwargs)


# ------------------------------------------------------------- largest theta_mod interval


#: Width (rad) of the final bracket of :func:`exact_theta_boundary`: the exact boundary
#: lies in [value, value + THETA_BOUNDARY_TOL].
THETA_BOUNDARY_TOL = 1e-6


def _exact_stable(theta, K_nor: float, base: Mapping[str, Any], environment: str):
    """The exact verdict (Routh-Hurwitz on the characteristic quartic, model.md §1.3, the
    maps' ``stable``) on the arc K_Rp = K_nor sin(theta), K_Rf = K_nor cos(theta)."""
    t = np.atleast_1d(np.asarray(theta, dtype=np.float64))
    cols = _columns({**base, "K_Rp": np.maximum(K_nor * np.sin(t), 0.0),
                     "K_Rf": K_nor * np.cos(t)})
    stable, _, _ = hurwitz(*char_poly(*stiffness_damping(CoupledParams(**cols),
                                                         environment)))
    return np.asarray(stable, dtype=bool)


def exact_theta_boundary(theta_lo: float, theta_hi: float, K_nor: float,
                         base: Mapping[str, Any] | None = None, environment: str = "none",
                         n_grid: int = 2001, tol: float = THETA_BOUNDARY_TOL) -> float:
    """The first loss of exact stability along theta_mod in [theta_lo, theta_hi] at fixed
    K_nor (Z23 eq. 6; model.md §1.3): the exact verdict on a grid of `n_grid` angles, then
    bisection on it until the bracket is narrower than `tol`.

    **Arguments:**

    - `theta_lo`, `theta_hi`: the search interval in rad.
    - `K_nor`: gain magnitude in 1/s^2.
    - `base`: parameter name -> value for everything else (default None: registered
      defaults).
    - `environment`: ``"none"`` (default), ``"spring"`` or ``"wall"`` (out of contact).
    - `n_grid`: grid points before the bisection (default 2001); a stable window
      narrower than the grid step can be missed.
    - `tol`: width of the final bracket in rad (default :data:`THETA_BOUNDARY_TOL`).

    **Returns:** the last stable theta of the bracket (the boundary lies within `tol`
    above it); `theta_hi` if the grid is stable throughout, `theta_lo` if it is not
    stable there.
    """
    base = dict(base or {})
    th = np.linspace(theta_lo, theta_hi, n_grid)
    bad = np.flatnonzero(~_exact_stable(th, K_nor, base, environment))
    if bad.size == 0:
        return float(theta_hi)
    k = bad[0]
    if k == 0:
        return float(theta_lo)
    a, b = th[k - 1], th[k]
    while b - a > tol:
        mid = 0.5 * (a + b)
        if mid <= a or mid >= b:  # float resolution reached
            break
        if _exact_stable(mid, K_nor, base, environment)[0]:
            a = mid
        else:
            b = mid
    return float(a)


def mode_iv_limit(K_nor: float | None = None, base: Mapping[str, Any] | None = None,
                  environment: str = "none", tol: float = THETA_BOUNDARY_TOL) -> float:
    """The exact Mode IV stability limit on theta_mod at fixed K_nor: the first theta in
    [pi/2, pi] where the coupled model loses stability (model.md §1.1, §1.3; at the paper's
    values and K_Rd = 10 a flutter boundary, Delta_3 = 0, before the paper's theta_c of
    Z23 eq. 27). The one computation of this number that reports and certificates quote.

    **Arguments:**

    - `K_nor`: gain magnitude in 1/s^2 (default None: its registered default, 10).
    - `base`: parameter name -> value for everything else (default None: registered
      defaults, which are the paper's human values with K_Rd = 10).
    - `environment`: ``"none"`` (default), ``"spring"`` or ``"wall"``.
    - `tol`: bisection tolerance in rad (default :data:`THETA_BOUNDARY_TOL` = 1e-6).

    **Returns:** theta in rad, stable, with the boundary within `tol` above it (pi if
    Mode IV is stable throughout).
    """
    check_environment(environment)
    K_nor = POLAR["K_nor"].default if K_nor is None else float(K_nor)
    return exact_theta_boundary(math.pi / 2, math.pi, K_nor, base, environment, tol=tol)


def _bisect_certified(attempt, a: float, b: float, tol: float, trials: list) -> float:
    """Bisection of [a, b], `a` certified and `b` not, for the largest value that
    ``attempt(value, False)`` certifies, to within `tol`; a failed solve counts as not
    certified (conservative either way). Each attempt is appended to `trials` as
    (value, status). **Returns:** the largest certified value found (`a` if none)."""
    while b - a > tol:
        mid = 0.5 * (a + b)
        c = attempt(mid, False)
        trials.append((mid, c.status))
        if c.certified:
            a = mid
        else:
            b = mid
    return a


def largest_certified_interval(theta_lo: float = math.pi / 2, theta_hi: float | None = None,
                               *, K_nor: float | None = None,
                               base: Mapping[str, Any] | None = None,
                               human: Mapping[str, Any] | None = None,
                               environment: str = "none", tol: float = 1e-4,
                               max_overshoot: float = 5e-3, rtol: float = RTOL
                               ) -> Certificate:
    """Largest [theta_lo, t] (default Mode IV, theta_lo = pi/2) that one P certifies, by
    bisection on t (model.md §3, family 4; Z23 eqs. 6, 27).

    Upper end of the search: `theta_hi` (default pi), cut at the first exactly unstable
    theta of the nominal model (no P can exist beyond). Each trial solves the alpha = 0
    LMI over :func:`arc_cover` (times the `human` box, if given); the final interval is
    re-solved for its decay rate. ``details`` holds ``theta_certified``, ``theta_exact``
    (nominal exact boundary), ``theta_c`` (the paper's eq. 27, nominal human values),
    ``tol`` and the trials. The certificate proves the interval, not that the next theta
    is unstable: certified <= exact <= theta_c.

    **Arguments:**

    - `theta_lo`: fixed lower end of the interval in rad (default pi/2, Mode IV's closed
      lower end, model.md §1.1).
    - `theta_hi`: upper end of the search in rad (default None: pi).
    - `K_nor`: gain magnitude in 1/s^2 (default None: its registered default, 10).
    - `base`: parameter name -> fixed value for everything else (default None: registered
      defaults; these are also the nominal values for ``theta_exact`` and ``theta_c``).
    - `human`: optional box of human parameters, name -> number or [lo, hi], certified
      together with the arc (default None: nominal human).
    - `environment`: ``"none"`` (default), ``"spring"`` (in A) or ``"wall"`` (out of
      contact).
    - `tol`: bisection tolerance on the interval's upper end in rad (default 1e-4).
    - `max_overshoot`: relative overshoot of the arc's polygon, see :func:`arc_cover`
      (default 5e-3).
    - `rtol`: relative tolerance of the float64 re-check (default :data:`RTOL`).

    **Returns:** :class:`Certificate` of the largest certified interval (of
    [theta_lo, theta_lo] if even that fails), with the ``details`` above.
    """
    t0 = time.perf_counter()
    check_environment(environment)
    base = dict(base or {})
    human = dict(human or {})
    K_nor = POLAR["K_nor"].default if K_nor is None else float(K_nor)
    theta_hi = math.pi if theta_hi is None else float(theta_hi)
    if theta_hi < theta_lo:
        raise InputError("theta_mod", f"interval [{theta_lo:g}, {theta_hi:g}] has lo > hi")
    nominal = _full_point(base)
    th_c = float(critical_theta(nominal["K_Hp"], nominal["K_Hf"], nominal["K_HR"]))
    th_exact = exact_theta_boundary(theta_lo, theta_hi, K_nor, base, environment)

    def attempt(t, decay):
        return certify_region(human, theta_mod=[theta_lo, t], K_nor=K_nor, base=base,
                              environment=environment, maximize_decay=decay,
                              max_overshoot=max_overshoot, rtol=rtol,
                              field="largest_interval")

    trials = []
    best = None
    first = attempt(theta_lo, False)
    trials.append((theta_lo, first.status))
    if first.certified:
        b = min(theta_hi, th_exact)
        c = attempt(b, False)
        trials.append((b, c.status))
        best = b if c.certified else _bisect_certified(attempt, theta_lo, b, tol, trials)
    cert = first if best is None else attempt(best, True)
    cert.wall_time = time.perf_counter() - t0
    cert.details.update({
        "theta_lo": theta_lo,
        "theta_certified": best,
        "theta_exact": th_exact,
        "theta_c": th_c,
        "K_nor": K_nor,
        "tol": tol,
        "trials": [[float(t), s] for t, s in trials],
    })
    return cert


# ------------------------------------------------------------------ largest certified box


def largest_certified_box(box: Mapping[str, Any], *, theta_mod=None, K_nor=None,
                          base: Mapping[str, Any] | None = None, environment: str = "none",
                          tol: float = 1e-3, max_overshoot: float = 5e-3,
                          rtol: float = RTOL, field: str = "robust") -> Certificate:
    """Largest s in [0, 1] such that the box shrunk about its centre,
    centre +- s (hi - lo) / 2 in every interval of `box`, is certified (bisection on s).

    The gain set (`theta_mod`/`K_nor`, or K_Rp/K_Rf given as numbers) is kept whole.
    ``details`` holds ``scale`` (s, None if not even the centre is certified),
    ``box_requested``, ``box_certified`` (the certified intervals) and the trials; the
    certificate is the one of the certified box, with its decay rate. Its status is
    ``certified`` only when the whole requested box is (s = 1); for 0 <= s < 1 it is
    :data:`CERTIFIED_SCALED`, with a note naming the certified box.

    **Arguments:**

    - `box`: parameter name -> number or [lo, hi] for names in :data:`A_PARAMETERS`; the
      intervals are shrunk together (a number stays fixed).
    - `theta_mod`, `K_nor`, `base`, `environment`: the gain set (an arc or K_Rp/K_Rf),
      the fixed values of everything else and the environment, passed on unchanged to
      :func:`certify_region` and documented there (defaults None, None, None,
      ``"none"``).
    - `tol`: bisection tolerance on the scale s (default 1e-3).
    - `max_overshoot`: relative overshoot of the arc's polygon, see :func:`arc_cover`
      (default 5e-3).
    - `rtol`: relative tolerance of the float64 re-check (default :data:`RTOL`).
    - `field`: prefix of the field named in an :class:`InputError` (default
      ``"robust"``).

    **Returns:** :class:`Certificate` of the largest certified box (or the failed attempt
    at the centre when none is certified), with the ``details`` above.
    """
    t0 = time.perf_counter()
    ranges = {k: _interval(k, v, f"{field}.{k}") for k, v in box.items()}

    def shrunk(s):
        return {k: [0.5 * (lo + hi) - s * 0.5 * (hi - lo), 0.5 * (lo + hi) + s * 0.5 * (hi - lo)]
                for k, (lo, hi) in ranges.items()}

    def attempt(s, decay):
        return certify_region(shrunk(s), theta_mod=theta_mod, K_nor=K_nor, base=base,
                              environment=environment, maximize_decay=decay,
                              max_overshoot=max_overshoot, rtol=rtol, field=field)

    trials, best = [], None
    c = attempt(1.0, False)
    trials.append((1.0, c.status))
    if c.certified:
        best = 1.0
    else:
        c0 = attempt(0.0, False)
        trials.append((0.0, c0.status))
        if c0.certified:
            best = _bisect_certified(attempt, 0.0, 1.0, tol, trials)
        else:
            c = c0
    cert = c if best is None else attempt(best, True)
    cert.wall_time = time.perf_counter() - t0
    if best is not None and best < 1.0 and cert.certified:
        cert.status = CERTIFIED_SCALED
        cert.notes.append(f"certified only on the requested box shrunk about its centre to "
                          f"scale {best:.3g} (details.box_certified); the requested box "
                          f"(details.box_requested) is not certified")
    cert.details.update({"scale": best, "box_requested": {k: list(v) for k, v in ranges.items()},
                         "box_certified": None if best is None else shrunk(best),
                         "tol": tol, "trials": [[float(s), st] for s, st in trials]})
    return cert


# ------------------------------------------------------------------------- spot checks


def spot_check(box: Mapping[str, Any] | None, P, *, theta_mod=None, K_nor=None,
               base: Mapping[str, Any] | None = None, alpha: float = 0.0,
               environment: str = "none", n: int = 256, seed: int = 0,
               rtol: float = RTOL) -> dict[str, Any]:
    """Cross-check of a family certificate at random points *inside* the set (not only the
    vertices): exact eigenvalues (every point must be stable) and the Lyapunov inequality
    A^T P + P A + 2 alpha P < 0 with the stored P. theta is sampled on the arc itself.

    **Returns:** ``points``, ``all_stable``, ``all_lyapunov``, ``max_spectral_abscissa``,
    ``worst_lyapunov_max_eig`` (for P scaled to lambda_max = 1).
    """
    rng = np.random.default_rng(seed)
    vals = {k: rng.uniform(*_interval(k, v, "spot_check." + k), size=n)
            for k, v in dict(box or {}).items()}
    if theta_mod is not None or K_nor is not None:
        th = _interval("theta_mod", POLAR["theta_mod"].default if theta_mod is None
                       else theta_mod, "spot_check.theta_mod")
        kn = _interval("K_nor", POLAR["K_nor"].default if K_nor is None else K_nor,
                       "spot_check.K_nor")
        t, r = rng.uniform(*th, size=n), rng.uniform(*kn, size=n)
        vals["K_Rp"], vals["K_Rf"] = np.maximum(r * np.sin(t), 0.0), r * np.cos(t)
    pars = {**_full_point(base or {}), **vals}
    A = coupled_matrices(pars, environment)
    if A.shape[0] == 1:
        A = np.repeat(A, n, axis=0)
    sa = np.linalg.eigvals(A).real.max(axis=1)
    ok, _, lmax, _ = _continuous_check(_normalise(P)[None], A, alpha, rtol)
    return {"points": int(n), "all_stable": bool(np.all(sa < 0)),
            "all_lyapunov": bool(np.all(ok)),
            "max_spectral_abscissa": float(sa.max()),
            "worst_lyapunov_max_eig": float(lmax.max())}
