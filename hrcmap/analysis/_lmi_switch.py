"""Certificates under switching: a common P, mode-wise P's with a dwell time, and a
destabilising switching signal when the dwell time is violated (model.md §1.5 and §3,
family 3; Z23 section 3).

- **Arbitrary switching** (:func:`certify_switching`): one P for every vertex of every
  mode a rule can visit (:func:`hrcmap.analysis._lmi.common_lyapunov`). It then also
  covers any time variation of A inside the convex hull of those vertices. A hard switch
  jumps between the mode matrices; a *fuzzy* switch (model.md §1.5) moves theta along the
  arc between them, which the hull of the end points does not contain: certify the whole
  theta interval as one mode (a ``region``) to cover the ramps.
- **Dwell time** (:func:`certify_dwell`): Geromel & Colaneri (2006, Thm. 1): if there are
  P_i > 0 with A_i^T P_i + P_i A_i < 0 and exp(A_i T)^T P_j exp(A_i T) - P_i < 0 for every
  allowed switch i -> j, then every switching signal whose intervals all last at least T
  is globally asymptotically stable (V = x^T P_sigma x decreases from one switching
  instant to the next). The smallest such T is found by bisection; each trial is an LMI
  in the P_i with exp(A_i T) as a cvxpy Parameter (the congruence enters as the DPP
  product (Phi^T kron Phi^T) vec(P_j)). The result is an upper bound on the true minimum
  dwell time.
- **Destabilising signal** (:func:`destabilizing_signal`): periodic two-mode cycles
  i -> j -> i with durations on a grid up to the dwell time; a cycle whose monodromy
  exp(A_j t_j) exp(A_i t_i) has spectral radius > 1 destabilises, and is simulated
  exactly (matrix exponentials) from its dominant eigenvector. Found: the true minimum
  dwell time lies between the cycle's shorter duration and the certified T. Not found:
  nothing is proven either way (only two-mode cycles on a grid are searched).
"""

from __future__ import annotations

import functools
import itertools
import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from .._errors import InputError
from ..sim._coupled import check_environment
from ..sim._params import PARAMETERS
from ._lmi import (
    CERTIFIED,
    NOT_CERTIFIED,
    RTOL,
    SOLVER_FAILED,
    Certificate,
    Verification,
    _continuous_check,
    _discrete_check,
    _matrices_of,
    _solve_clarabel,
    _sym,
    common_lyapunov,
    family_vertices,
)

__all__ = [
    "MODE_THETA",
    "mode_vertices",
    "certify_switching",
    "certify_dwell",
    "verify_dwell",
    "destabilizing_signal",
]

#: The switch-rule parameter that holds each mode's theta_mod (model.md §1.1, §1.5).
MODE_THETA = {1: "theta_I", 2: "theta_II", 3: "theta_III", 4: "theta_IV"}
_ROMAN = {"I": 1, "II": 2, "III": 3, "IV": 4}


def _mode_number(m, field: str) -> int:
    if isinstance(m, str) and m.strip().upper() in _ROMAN:
        return _ROMAN[m.strip().upper()]
    if isinstance(m, (int, np.integer)) and not isinstance(m, bool) and 1 <= int(m) <= 4:
        return int(m)
    raise InputError(field, f"unknown mode {m!r}; use 1-4 or 'I'-'IV'")


def mode_vertices(modes: Sequence[Any], *, thetas: Mapping[str, float] | None = None,
                  K_nor: float | None = None, base: Mapping[str, Any] | None = None,
                  human: Mapping[str, Any] | None = None, max_overshoot: float = 5e-3,
                  field: str = "switching") -> list[list[dict[str, float]]]:
    """Vertex sets of the modes a switch rule visits (Z23 eq. 6, model.md §1.5).

    Mode m uses theta_mod = ``thetas[MODE_THETA[m]]`` (default: the registered switch
    parameter, e.g. theta_III = pi/4; a [lo, hi] interval makes the mode a theta range)
    and K_nor (default ``K_nor_switch`` = 10). `human` is an optional box of human
    parameters (robust switching). **Returns:** one list of complete parameter sets per
    mode.
    """
    if not modes:
        raise InputError(f"{field}.modes", "an empty family: name at least one mode")
    thetas = dict(thetas or {})
    K_nor = PARAMETERS["K_nor_switch"].default if K_nor is None else K_nor
    out = []
    for m in modes:
        k = _mode_number(m, f"{field}.modes")
        th = thetas.get(MODE_THETA[k], PARAMETERS[MODE_THETA[k]].default)
        out.append(family_vertices(human, theta_mod=th, K_nor=K_nor, base=base,
                                   max_overshoot=max_overshoot, field=field))
    return out


def _require_modes(modes, environment: str, field: str) -> None:
    """Check that a family given without matrices names its modes, and the environment
    its matrices are built for."""
    if modes is None:
        raise InputError(field, "give the modes or their matrices")
    check_environment(environment)


def certify_switching(matrix_sets: Sequence[Sequence[np.ndarray]] | None = None, *,
                      modes: Sequence[Any] | None = None, environment: str = "none",
                      maximize_decay: bool = True, rtol: float = RTOL,
                      **mode_kwargs) -> Certificate:
    """One P common to every matrix of every mode: stability under arbitrary switching.

    Give either `matrix_sets` (one sequence of matrices per mode) or `modes` (labels 1-4,
    with :func:`mode_vertices` keyword arguments). ``not_certified`` means no common
    quadratic Lyapunov function exists for these matrices (or none was found), which does
    not mean that some switching signal destabilises: see :func:`certify_dwell`.
    (model.md §3, family 3.)

    **Arguments:**

    - `matrix_sets`: one sequence of (n, n) system matrices per mode (default None: build
      them from `modes`).
    - `modes`: mode labels 1-4 or ``"I"``-``"IV"`` (used when `matrix_sets` is None);
      each mode's theta_mod, K_nor, base point and optional human box come from the
      keyword arguments of :func:`mode_vertices`.
    - `environment`: ``"none"`` (default), ``"spring"`` (in A) or ``"wall"`` (out of
      contact); used only with `modes`.
    - `maximize_decay`: also maximise the common decay rate (default True), see
      :func:`hrcmap.analysis.common_lyapunov`.
    - `rtol`: relative tolerance of the float64 re-check (default 1e-12).

    **Returns:** :class:`~hrcmap.analysis.Certificate` with one common ``P``;
    ``details["n_modes"]`` is the number of modes, and ``vertices`` carry a ``mode`` key
    when built from `modes`.
    """
    t0 = time.perf_counter()
    verts: list = []
    if matrix_sets is None:
        _require_modes(modes, environment, "switching")
        vsets = mode_vertices(modes, **mode_kwargs)
        matrix_sets = [_matrices_of(v, environment) for v in vsets]
        verts = [dict(v, mode=_mode_number(m, "switching.modes"))
                 for m, vs in zip(modes, vsets, strict=True) for v in vs]
    flat = [np.asarray(A, dtype=np.float64) for s in matrix_sets for A in s]
    if not flat:
        raise InputError("switching", "an empty family has nothing to certify")
    cert = common_lyapunov(flat, maximize_decay=maximize_decay, rtol=rtol, vertices=verts)
    cert.notes.append("stable under arbitrary switching among the modes (and any time "
                      "variation inside the convex hull of their matrices); a fuzzy ramp "
                      "along the theta arc is covered only if the arc is one of the modes")
    cert.details["n_modes"] = len(matrix_sets)
    cert.wall_time = time.perf_counter() - t0
    return cert


# ------------------------------------------------------------------------------- dwell


class _DwellSDP:
    """Geromel-Colaneri LMIs for N modes at one dwell time T (DPP in exp(A_i T))."""

    def __init__(self, n: int, N: int, transitions: tuple[tuple[int, int], ...]):
        eye = np.eye(n)
        self.A = [cp.Parameter((n, n)) for _ in range(N)]
        self.K = [cp.Parameter((n * n, n * n)) for _ in range(N)]
        self.P = [cp.Variable((n, n), symmetric=True) for _ in range(N)]
        cons = []
        for i in range(N):
            M = self.A[i].T @ self.P[i]
            cons += [self.P[i] >> eye, M + M.T << -eye]
        for i, j in transitions:
            X = cp.reshape(self.K[i] @ cp.vec(self.P[j], order="F"), (n, n), order="F")
            cons.append(0.5 * (X + X.T) - self.P[i] << -eye)
        self.problem = cp.Problem(cp.Minimize(sum(cp.trace(P) for P in self.P)), cons)

    def solve(self, matrices, T: float):
        for i, A in enumerate(matrices):
            Phi = sla.expm(A * T)
            self.A[i].value = A
            self.K[i].value = np.kron(Phi.T, Phi.T)
        error = _solve_clarabel(self.problem)
        if error is not None:
            return error, None
        st = self.problem.status
        if st in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and all(P.value is not None
                                                              for P in self.P):
            return st, [np.array(P.value, dtype=np.float64) for P in self.P]
        return str(st), None


@functools.lru_cache(maxsize=32)
def _dwell_sdp(n, N, transitions):
    return _DwellSDP(n, N, transitions)


def verify_dwell(Ps: Sequence[np.ndarray], matrices: Sequence[np.ndarray], T: float,
                 transitions: Sequence[tuple[int, int]], rtol: float = RTOL) -> Verification:
    """Independent float64 check of the Geromel-Colaneri conditions at dwell time T.

    The P_i are symmetrised and scaled together (largest lambda_max = 1); exp(A_i T) is
    recomputed with ``scipy.linalg.expm``. ``lyapunov_max_eig`` lists lambda_max of
    A_i^T P_i + P_i A_i for every mode, then of exp(A_i T)^T P_j exp(A_i T) - P_i for every
    transition, in that order.
    """
    Ps = [_sym(np.asarray(P, dtype=np.float64)) for P in Ps]
    # eigvalsh raises on a NaN matrix: a non-finite candidate simply fails
    if not all(np.all(np.isfinite(P)) for P in Ps):
        return Verification(False, math.nan, [], [], rtol)
    scale = max(float(np.linalg.eigvalsh(P)[-1]) for P in Ps)
    if not (math.isfinite(scale) and scale > 0):
        return Verification(False, math.nan, [], [], rtol)
    Ps = [P / scale for P in Ps]
    oks, pmins, lmax, tols = [], [], [], []
    for A, P in zip(matrices, Ps, strict=True):
        ok, pm, lm, tl = _continuous_check(P, A, 0.0, rtol)
        oks.append(bool(ok))
        pmins.append(float(pm))
        lmax.append(float(lm))
        tols.append(float(tl))
    for i, j in transitions:
        Phi = sla.expm(np.asarray(matrices[i]) * T)
        ok, _, lm, tl = _discrete_check(Ps[i], Phi, rtol, P_next=Ps[j])
        oks.append(bool(ok))
        lmax.append(float(lm))
        tols.append(float(tl))
    return Verification(all(oks), min(pmins), lmax, tols, rtol)


def certify_dwell(matrices: Sequence[np.ndarray] | None = None, *,
                  modes: Sequence[Any] | None = None,
                  transitions: Sequence[tuple[int, int]] | None = None,
                  environment: str = "none", dwell_rtol: float = 1e-3, rtol: float = RTOL,
                  search_signal: bool = True, **mode_kwargs) -> Certificate:
    """Mode-wise P's and a certified minimum dwell time (Geromel & Colaneri 2006).

    Give one matrix per mode (`matrices`) or `modes` (labels 1-4, one parameter point
    each: a dwell certificate is not vertex-checkable, exp(A T) is not multi-affine).
    `transitions`: allowed switches (i, j) by position; default every ordered pair.
    (model.md §3, family 3.)

    **Arguments:**

    - `matrices`: one (n, n) system matrix per mode (default None: build them from
      `modes`).
    - `modes`: mode labels 1-4 or ``"I"``-``"IV"``, with a single theta_mod each (keyword
      arguments of :func:`mode_vertices`, no ``human`` box).
    - `transitions`: allowed switches as (i, j) index pairs into the mode list, i != j
      (default None: every ordered pair).
    - `environment`: ``"none"`` (default), ``"spring"`` (in A) or ``"wall"`` (out of
      contact); used only with `modes`.
    - `dwell_rtol`: relative width of the dwell-time bracket at which the bisection stops
      (default 1e-3).
    - `rtol`: relative tolerance of the float64 re-check, :func:`verify_dwell` (default
      1e-12).
    - `search_signal`: also search for a destabilising switching signal below the dwell
      time (default True).

    First tries a common P (dwell time 0: arbitrary switching). Otherwise doubles T from
    the slowest mode's time constant until the LMIs are feasible, then bisects to
    `dwell_rtol`. **Returns:** :class:`Certificate` with ``P`` a list (one per mode),
    ``dwell_time`` and, when `search_signal`, ``details["destabilizing_signal"]`` from
    :func:`destabilizing_signal` searched below the dwell time.
    """
    t0 = time.perf_counter()
    verts: list = []
    if matrices is None:
        _require_modes(modes, environment, "dwell")
        if mode_kwargs.get("human"):
            raise InputError("dwell.human", "a dwell-time certificate is per parameter "
                             "point (exp(A T) is not multi-affine): give fixed values")
        vsets = mode_vertices(modes, field="dwell", **mode_kwargs)
        for m, vs in zip(modes, vsets, strict=True):
            if len(vs) != 1:
                raise InputError("dwell.modes", f"mode {m}: a dwell family needs one theta "
                                 "per mode, not an interval")
        verts = [dict(vs[0], mode=_mode_number(m, "dwell.modes"))
                 for m, vs in zip(modes, vsets, strict=True)]
        matrices = [_matrices_of(vs, environment)[0] for vs in vsets]
    As = [np.asarray(A, dtype=np.float64) for A in matrices]
    N = len(As)
    if N == 0:
        raise InputError("dwell", "an empty family has nothing to certify")
    if transitions is None:
        transitions = [(i, j) for i in range(N) for j in range(N) if i != j]
    transitions = tuple((int(i), int(j)) for i, j in transitions)
    for i, j in transitions:
        if not (0 <= i < N and 0 <= j < N) or i == j:
            raise InputError("dwell.transitions", f"bad transition ({i}, {j})")
    note = ("stable for every switching signal whose intervals all last at least the dwell "
            "time (allowed transitions only); says nothing about faster switching")
    common = common_lyapunov(As, maximize_decay=False, rtol=rtol)
    if common.certified:
        common.P = [common.P] * N
        common.dwell_time = 0.0
        common.vertices = verts
        common.notes.append("a common P exists: stable under arbitrary switching "
                            "(dwell time 0)")
        common.wall_time = time.perf_counter() - t0
        return common
    bounds = -np.array([np.linalg.eigvals(A).real.max() for A in As])
    if np.any(bounds <= 0) or not np.all(np.isfinite(bounds)):
        k = int(np.argmin(bounds))
        return Certificate(NOT_CERTIFIED, f"not_attempted: mode {k} has spectral abscissa "
                           f"{-bounds[k]:.6g} >= 0", vertices=verts, matrices=As,
                           wall_time=time.perf_counter() - t0, notes=[note],
                           details={"common_P": common.solver_status})
    n = As[0].shape[0]
    sdp = _dwell_sdp(n, N, transitions)
    T = 1.0 / float(bounds.min())
    lo, best, status, solves = 0.0, None, "", 0
    for _ in range(40):
        status, Ps = sdp.solve(As, T)
        solves += 1
        if Ps is not None and verify_dwell(Ps, As, T, transitions, rtol).ok:
            best = (T, Ps, status)
            break
        lo = T
        T *= 2.0
    if best is None:
        kind = SOLVER_FAILED if status.startswith("solver_error") else NOT_CERTIFIED
        return Certificate(kind, status, vertices=verts, matrices=As, notes=[note],
                           wall_time=time.perf_counter() - t0,
                           details={"common_P": common.solver_status, "solves": solves})
    hi = best[0]
    while hi - lo > dwell_rtol * hi:
        mid = 0.5 * (lo + hi)
        st, Ps = sdp.solve(As, mid)
        solves += 1
        if Ps is not None and verify_dwell(Ps, As, mid, transitions, rtol).ok:
            best, hi = (mid, Ps, st), mid
        else:
            lo = mid
    T, Ps, st = best
    ver = verify_dwell(Ps, As, T, transitions, rtol)
    scale = max(float(np.linalg.eigvalsh(_sym(P))[-1]) for P in Ps)
    cert = Certificate(CERTIFIED, st, [_sym(P) / scale for P in Ps], None, ver.margins(),
                       vertices=verts, matrices=As, dwell_time=T, notes=[note],
                       details={"common_P": common.solver_status, "solves": solves,
                                "dwell_lower_bracket": lo,
                                "transitions": [list(t) for t in transitions]})
    if search_signal:
        cert.details["destabilizing_signal"] = destabilizing_signal(As, T, transitions)
    cert.wall_time = time.perf_counter() - t0
    return cert


def destabilizing_signal(matrices: Sequence[np.ndarray], tau_max: float,
                         transitions: Sequence[tuple[int, int]] | None = None,
                         n_grid: int = 40, cycles: int = 20) -> dict | None:
    """Search periodic two-mode cycles i -> j -> i with durations in
    [tau_max / 1000, tau_max] (geometric grid) for one that destabilises.

    Among the destabilising cycles, returns the one with the longest shorter duration
    (the slowest switching that still destabilises), simulated exactly for `cycles`
    periods from the real part of the monodromy's dominant eigenvector. **Returns:**
    ``None`` if no cycle on the grid destabilises, else a dict with ``modes`` (indices),
    ``durations`` (s), ``spectral_radius`` (per period), ``growth_rate`` (1/s),
    ``min_duration``, ``norms`` (|x| at the switching instants) and ``growth``
    (|x_end| / |x_0|).

    **Arguments:**

    - `matrices`: one (n, n) system matrix per mode.
    - `tau_max`: longest duration searched in s (typically the certified dwell time).
    - `transitions`: allowed switches as (i, j) index pairs (default None: every ordered
      pair); a pair of modes is searched only if both i -> j and j -> i are allowed.
    - `n_grid`: number of geometrically spaced durations per mode (default 40).
    - `cycles`: number of periods simulated for the returned signal (default 20).
    """
    As = [np.asarray(A, dtype=np.float64) for A in matrices]
    N = len(As)
    if transitions is None:
        transitions = [(i, j) for i in range(N) for j in range(N) if i != j]
    allowed = {(int(i), int(j)) for i, j in transitions}
    pairs = [(i, j) for i, j in itertools.combinations(range(N), 2)
             if (i, j) in allowed and (j, i) in allowed]
    if not pairs or not (tau_max > 0):
        return None
    taus = np.geomspace(tau_max / 1000.0, tau_max, n_grid)
    flows = {i: sla.expm(As[i][None] * taus[:, None, None]) for i in range(N)}
    best = None
    for i, j in pairs:
        M = flows[j][None, :] @ flows[i][:, None]  # M[a, b] = e^{A_j t_b} e^{A_i t_a}
        rho = np.abs(np.linalg.eigvals(M)).max(axis=-1)
        bad = np.argwhere(rho > 1.0 + 1e-9)
        for a, b in bad:
            key = min(taus[a], taus[b])
            if best is None or key > best[0] or (key == best[0] and rho[a, b] > best[4]):
                best = (key, i, j, (taus[a], taus[b]), rho[a, b])
    if best is None:
        return None
    _, i, j, (ti, tj), rho = best
    Ei, Ej = sla.expm(As[i] * ti), sla.expm(As[j] * tj)
    w, V = np.linalg.eig(Ej @ Ei)
    x = np.real(V[:, int(np.argmax(np.abs(w)))])
    if np.linalg.norm(x) < 1e-12:
        x = np.imag(V[:, int(np.argmax(np.abs(w)))])
    x = x / np.linalg.norm(x)
    norms = [1.0]
    for _ in range(cycles):
        x = Ei @ x
        norms.append(float(np.linalg.norm(x)))
        x = Ej @ x
        norms.append(float(np.linalg.norm(x)))
    return {"modes": [i, j], "durations": [float(ti), float(tj)],
            "min_duration": float(min(ti, tj)), "spectral_radius": float(rho),
            "growth_rate": float(math.log(rho) / (ti + tj)), "cycles": cycles,
            "norms": norms, "growth": norms[-1] / norms[0]}
