"""Lyapunov certificates for n-state linear models (model.md §3, any 2 <= n <= 12).

The n-state counterparts of the coupled model's per-point and region certificates in
:mod:`hrcmap.analysis._lmi`, whose machinery they reuse (batched Kronecker Lyapunov
solve and its float64 check in :func:`~hrcmap.analysis._lmi.certify_matrices`, the
Clarabel SDP and its re-verification in :func:`~hrcmap.analysis._lmi.common_lyapunov`):

- :func:`certify_linear_points`: one P per matrix, with a decay rate within a back-off of
  the supremum -max Re(lambda(A)), re-verified a second time here from the original A;
- :func:`certify_linear_box`: one P for every A(p), p in a box, from the 2^k vertices.

**Why vertices prove a box only for multi-affine A.** For a fixed P, x^T (A(p)^T P +
P A(p) + 2 alpha P) x is affine in each coordinate of p separately when A is
multi-affine (affine in each parameter with the others fixed; bilinear terms such as
k1 k2 allowed, squares not), and such a function attains its maximum over a box at a
vertex (see :mod:`hrcmap.analysis._lmi`). For any other A (a square, a product with
itself, a ratio) the vertices say nothing about the interior, so the model kind must
declare the property and :func:`certify_linear_box` refuses otherwise.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .._errors import InputError
from ._linear import TOL, _check, linear_analysis
from ._lmi import (
    NOT_CERTIFIED,
    RTOL,
    SOLVER_FAILED,
    STATUS_CODES,
    Certificate,
    certify_matrices,
    common_lyapunov,
)

__all__ = ["certify_linear_points", "certify_linear_box", "MAX_BOX_PARAMETERS"]

#: At most 2^12 = 4096 vertices in one SDP.
MAX_BOX_PARAMETERS = 12
#: Bytes of Kronecker systems per batch (n^4 doubles per point, a few copies).
_KRON_BYTES = 1 << 26


def _reverify(A, P, alpha, rtol):
    """Second float64 check from the original A: lambda_min(P) > rtol and
    lambda_max(A^T P + P A + 2 alpha P) < -rtol (2 |A|_2 + 2 alpha), P scaled to
    lambda_max = 1 (the thresholds of :func:`hrcmap.analysis.verify_continuous`)."""
    P = 0.5 * (P + np.swapaxes(P, -1, -2))
    ev = np.linalg.eigvalsh(P)
    P = P / ev[:, -1:, None]
    M = np.swapaxes(A, -1, -2) @ P
    L = M + np.swapaxes(M, -1, -2) + 2.0 * alpha[:, None, None] * P
    lmax = np.linalg.eigvalsh(0.5 * (L + np.swapaxes(L, -1, -2)))[:, -1]
    tol = rtol * (2.0 * np.linalg.norm(A, ord=2, axis=(-2, -1)) + 2.0 * np.abs(alpha))
    return (ev[:, 0] / ev[:, -1] > rtol) & (lmax < -tol)


def certify_linear_points(A, *, backoff: float = 1e-3, rtol: float = RTOL,
                          tol: float = TOL) -> dict[str, np.ndarray]:
    """Per-point Lyapunov certificates with a decay rate for n-state matrices (batched).

    For each A: alpha* = -max Re(lambda(A)) is the supremum of the certifiable decay
    rates; P solves (A + alpha I)^T P + P (A + alpha I) = -I (Kronecker form, batched)
    at alpha = alpha* (1 - backoff), else alpha* / 2, else 0, and must pass the float64
    check of :func:`hrcmap.analysis.certify_matrices`; every certificate is then checked
    again here from the original A (eigenvalues of P and of A^T P + P A + 2 alpha P, numpy).
    Points that :func:`linear_analysis` flags ``marginal`` (an eigenvalue on the
    imaginary axis to `tol`, e.g. a singular A) are never certified; non-finite
    entries give ``solver_failed``. Nothing raises for admissible shapes.

    **Arguments:**

    - `A`: matrices (..., n, n), 2 <= n <= 12.
    - `backoff`: relative back-off of the first decay rate below alpha*, in (0, 1)
      (default 1e-3).
    - `rtol`: relative tolerance of the float64 checks (default 1e-12, as ``_lmi``).
    - `tol`: boundary tolerance of the marginal test (default 1e-10, as
      :func:`linear_analysis`).

    **Returns:** dict of arrays with A's leading shape: ``certified`` (bool),
    ``status`` (int8 :data:`hrcmap.analysis._lmi.STATUS_CODES`), ``decay_rate`` (1/s;
    NaN where not certified), ``decay_bound`` (alpha*), ``marginal`` (bool),
    ``margin_P``, ``margin_lyapunov`` and ``P`` (..., n, n), scaled to lambda_max = 1
    (NaN where not certified).

    **Raises:** :class:`hrcmap.InputError` for a shape that is not (..., n, n) with
    2 <= n <= 12, or `backoff` outside (0, 1).
    """
    if not (isinstance(backoff, (int, float)) and 0.0 < backoff < 1.0):
        raise InputError("backoff", f"expected a number in (0, 1), got {backoff!r}")
    A, _, lead = _check(A, None)
    N, n, _ = A.shape
    marginal = linear_analysis(A, tol=tol)["marginal"]
    out = {"certified": np.zeros(N, bool),
           "status": np.full(N, STATUS_CODES[NOT_CERTIFIED], np.int8),
           "decay_rate": np.full(N, np.nan), "decay_bound": np.full(N, np.nan),
           "P": np.full((N, n, n), np.nan), "margin_P": np.full(N, np.nan),
           "margin_lyapunov": np.full(N, np.nan)}
    todo = np.flatnonzero(~marginal)
    step = max(1, _KRON_BYTES // (8 * n**4 * 4))
    for i in range(0, todo.size, step):
        idx = todo[i:i + step]
        r = _certify_chunk(A[idx], backoff, rtol)
        for k, v in r.items():
            out[k][idx] = v
    out["decay_bound"][marginal] = -np.linalg.eigvals(A[marginal]).real.max(-1) \
        if marginal.any() else np.zeros(0)
    done = out["certified"].copy()
    if done.any():
        idx = np.flatnonzero(done)
        good = _reverify(A[idx], out["P"][idx], out["decay_rate"][idx], rtol)
        done[idx[~good]] = False
    drop = out["certified"] & (~done | marginal)
    out["certified"][drop] = False
    out["status"][drop] = STATUS_CODES[NOT_CERTIFIED]
    for k in ("decay_rate", "margin_P", "margin_lyapunov"):
        out[k][drop] = np.nan
    out["P"][drop] = np.nan
    out["marginal"] = marginal
    return {k: v.reshape(lead + v.shape[1:]) for k, v in out.items()}


def _certify_chunk(A, backoff, rtol):
    """:func:`certify_matrices` on a batch; a batch whose float64 check raises (P
    overflows next to the imaginary axis) is redone point by point, and a point that
    still raises is ``solver_failed``: a result, never an exception."""
    try:
        return certify_matrices(A, backoff=backoff, rtol=rtol)
    except np.linalg.LinAlgError:
        pass
    rows = []
    for a in A:
        try:
            rows.append(certify_matrices(a[None], backoff=backoff, rtol=rtol))
        except np.linalg.LinAlgError:
            n = a.shape[-1]
            rows.append({"certified": np.zeros(1, bool),
                         "status": np.full(1, STATUS_CODES[SOLVER_FAILED], np.int8),
                         "decay_rate": np.full(1, np.nan),
                         "decay_bound": -np.linalg.eigvals(a).real.max(keepdims=True),
                         "P": np.full((1, n, n), np.nan), "margin_P": np.full(1, np.nan),
                         "margin_lyapunov": np.full(1, np.nan)})
    return {k: np.concatenate([r[k] for r in rows]) for k in rows[0]}


def _box(box, field):
    """{name: (lo, hi)} checked: finite numbers, lo <= hi, at most 12 names."""
    if not isinstance(box, Mapping) or not box:
        raise InputError(field, "expected a non-empty mapping name -> [lo, hi]")
    if len(box) > MAX_BOX_PARAMETERS:
        raise InputError(field, f"{len(box)} parameters give 2^{len(box)} vertices; at "
                         f"most {MAX_BOX_PARAMETERS}")
    out = {}
    for name, value in box.items():
        try:
            lo, hi = (float(v) for v in value)
        except (TypeError, ValueError):
            raise InputError(f"{field}.{name}", f"an interval is [lo, hi] of numbers, got "
                             f"{value!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise InputError(f"{field}.{name}", "interval ends must be finite numbers")
        if lo > hi:
            raise InputError(f"{field}.{name}", f"interval [{lo:g}, {hi:g}] has lo > hi")
        out[str(name)] = (lo, hi)
    return out


def certify_linear_box(A_of: Callable[[dict], Any], box: Mapping[str, Any], *,
                       multi_affine: bool, base: Mapping[str, Any] | None = None,
                       maximize_decay: bool = True, rtol: float = RTOL,
                       field: str = "box") -> Certificate:
    """One P for every A(p) with p in a box (quadratic stability), from its vertices.

    Valid only when the model kind declares A multi-affine in the box's parameters
    (module docstring); then one P with A_v^T P + P A_v <= -2 alpha P at the 2^k vertices
    v (cvxpy + Clarabel, bisection on alpha, each candidate re-verified in float64 by
    :func:`hrcmap.analysis.common_lyapunov`) proves it on the whole box, parameters
    fixed or time-varying within it.

    **Arguments:**

    - `A_of`: callable taking a dict name -> 1-D array (the vertices, plus `base`) and
      returning the matrices, shape (m, n, n) or (n, n) (numpy or JAX).
    - `box`: name -> [lo, hi] (lo == hi fixes a parameter).
    - `multi_affine`: whether A is multi-affine in the box's names, declared by the
      model kind; False raises (vertices would prove nothing).
    - `base`: name -> fixed value passed to `A_of` with the vertices (default None).
    - `maximize_decay`: also maximise the common decay rate (default True).
    - `rtol`: relative tolerance of the float64 re-check (default 1e-12).
    - `field`: prefix of the field named in an :class:`InputError` (default ``"box"``).

    **Returns:** :class:`hrcmap.analysis.Certificate` (``vertices``: the parameter sets
    checked; ``not_certified`` where no common P exists or a vertex is unstable; the
    solver's word is never taken without the float64 re-check).

    **Raises:** :class:`hrcmap.InputError` (field ``"certify"``) if `multi_affine` is
    False; for a malformed box; for matrices of the wrong shape or with non-finite
    entries.
    """
    ranges = _box(box, field)
    names = list(ranges)
    if not multi_affine:
        raise InputError("certify", f"A is not declared multi-affine in {', '.join(names)}; "
                         "vertices do not prove the box")
    grids = [sorted(set(ranges[k])) for k in names]
    verts = [dict(zip(names, c, strict=True)) for c in itertools.product(*grids)]
    m = len(verts)
    params = {k: np.array([v[k] for v in verts], dtype=np.float64) for k in names}
    for k, v in dict(base or {}).items():
        if k not in params:
            params[k] = np.asarray(v, dtype=np.float64)
    mats = np.asarray(A_of(params), dtype=np.float64)
    if mats.ndim == 2:
        mats = np.broadcast_to(mats, (m,) + mats.shape)
    if mats.ndim != 3 or mats.shape[0] != m or mats.shape[1] != mats.shape[2]:
        raise InputError("A", f"A(p) for {m} vertices must have shape ({m}, n, n), got "
                         f"{mats.shape}")
    if not np.all(np.isfinite(mats)):
        raise InputError("A", "A(p) has non-finite entries at a vertex of the box")
    _check(mats, None)
    base_full = {k: float(np.asarray(v)) for k, v in dict(base or {}).items()
                 if np.ndim(v) == 0}
    cert = common_lyapunov(list(mats), maximize_decay=maximize_decay, rtol=rtol,
                           vertices=[{**base_full, **v} for v in verts])
    cert.notes.append(
        f"quadratic stability of the linear model for every ({', '.join(names)}) in the "
        "box, fixed or time-varying within it; proven by the vertices because the model "
        "kind declares A multi-affine in these parameters")
    return cert
