"""Exact stability analysis of any linear model x' = A x + b with 2 <= n <= 12 states.

The generic counterpart of :mod:`hrcmap.analysis._stability` (whose quartic path is
specialised to the coupled model, model.md §1.3) for model kinds that declare themselves
linear: A(p) and a constant input b(p). Like the quartic path, everything is elementwise
arithmetic with the points along the trailing axis (A as an (n, n, points) array, in
blocks of 1024 points that stay in cache), which XLA fuses into a few loops; batched
``jnp.linalg.eigvals`` per point is far slower on CPU. Per point:

1. **Scaling.** A is divided by the power of two s = 2^round(log2 max |A_ij|) (exact, so
   roots scale by s and signs are unchanged): nothing over- or underflows for n = 12.
2. **Hessenberg reduction** by Householder reflectors, H = Q^T A Q (backward stable:
   H is exactly similar to A + E with |E| ~ n eps |A|).
3. **Characteristic polynomial** det(lambda I - H) = lambda^n + a_1 lambda^(n-1) + ... + a_n
   by La Budde's (Hyman's) recursion on the Hessenberg form,
   p_k = (lambda - h_kk) p_(k-1) - sum_(i<k) h_ik (h_(i+1,i) ... h_(k,k-1)) p_(i-1).
   Chosen over Faddeev-LeVerrier, whose traces of matrix powers and Newton identities
   lose about a digit per degree to cancellation (no backward stability, catastrophic by
   n ~ 10), and over products of eigenvalues (which would need the eigenvalues). The same
   recursion on |H| gives a_bar_k >= |a_k|, the size of the terms that cancel in a_k,
   which scales the tolerance below.
4. **Routh array** on the coefficients: pivots r_1 = a_1, r_k = Delta_k / Delta_(k-1)
   (Delta_k the Hurwitz determinants), with a running bound s_k of the size of the terms
   each pivot is computed from (first order, from a_bar). Hurwitz iff r_1..r_(n-1) > 0
   and a_n > 0 (Routh-Hurwitz; Delta_n = a_n Delta_(n-1)).
5. **Spectral abscissa** by bisection on alpha with a Routh sign test on the
   shifted polynomial p(lambda + alpha) (Hurwitz iff alpha > max Re lambda: a bracket
   that is guaranteed, from lo = -a_1/n, the mean real part, to a Gershgorin bound of H),
   then complex Newton steps on p from the bracket's midpoint; a complex start
   alpha + i omega takes omega^2 from the Routh auxiliary polynomial (row n-2), a real
   start is used when p(lo) < 0 (an odd number of real roots in the bracket). A point
   whose Newton iterate leaves the bracket or has not converged is recomputed with
   ``numpy.linalg.eigvals`` by :func:`linear_analysis` (close to multiple roots; rare).
   The Newton root is accepted only if it converged, lies in the bracket and one more
   Routh test shows no root right of x + 1e-10 |z| (a near tie in the bracket can pull
   Newton to a root that is not the rightmost). Aberth-Ehrlich iterations on all n roots
   were measured too: about 4x slower at n = 6 for the same accuracy.
   The sign test is fraction-free (row k+1 = r_k[0] row_(k-1) - r_(k-1)[0] row_k,
   shifted: a positive multiple of the standard row while the pivots are positive, so
   the same signs, without divisions), each row renormalised by the power of two of its
   first entry; an over- or underflow there can only make it say "not Hurwitz", which
   sends the point to numpy (``_hurwitz_sign``). 24 bisection steps: on a model whose
   Gershgorin bracket is wide against the gaps between its dominant pairs (a 6-state
   chain of masses swept over a spring and a damper, three pairs within 2 % of the
   spectral radius), 12 steps left Newton a bracket wide enough to converge to the wrong
   pair at 10 % of the points (up to 25 % of a chunk), all then computed by numpy; 24
   steps leave 0.2 % (random n = 6 matrices: 0.3 % -> 0.01 %); the kernel's time grew by
   less than the machine's noise at n = 6, 3 % at n = 12 and 7 % at n = 4.
   ``damping_ratio`` is -Re z / |z| of that dominant root z: in (0, 1) for a stable
   complex pair, 1 for a real negative root, -1 for a real positive one, NaN at z = 0.
6. **Equilibrium** x_eq = -A^-1 b from the same Hessenberg form: Givens QR of H (no
   pivoting needed), back substitution, the reflectors applied back.

**Fusion.** XLA's CPU backend makes no multi-output fusions: an elementwise value
with several consumers is recomputed in each consumer's loop, with everything back to
the last value in memory. The stages' results (Hessenberg steps, Routh pivots, Newton
iterates, Givens rotations, the abscissa, the solution) are therefore put in memory
(``_keep``), and the bisection carries (lo, width) so that its test has one consumer.

**Compiled size.** Up to :data:`UNROLL_MAX` = 8 states the loops over columns, Givens
rotations and Newton steps are unrolled at trace time (the fastest code); above it they
are ``lax.fori_loop`` bodies on whole rows and columns (the same arithmetic plus exact
zeros), because XLA's compile time grows steeply with the unrolled program: the first
call at n = 12 went from about 40 s to about 15 s (bench_linear.py), at about half the
speed per point. The characteristic polynomial stays unrolled (its loop form ran 40x
slower).

**Tolerance policy (boundary points).** With ``tol`` (default 1e-10, relative):

- ``stable``: r_k > tol s_k for k = 1..n-1 and a_n > tol a_bar_n;
- ``marginal``: not stable, r_k > tol s_k for k = 1..n-2, and the failing condition(s)
  are within tolerance of zero: |a_n| <= tol a_bar_n (a zero eigenvalue; det A = 0) or
  |r_(n-1)| <= tol s_(n-1) (Delta_(n-1) = 0: a pure imaginary pair), neither clearly
  negative. These are the two generic ways the Hurwitz region is left (its boundary);
  the point is reported ``stable = False`` and flagged, never guessed.
- ``crossing`` (int8): 0 stable; 1 "real root through zero": a_n <= tol a_bar_n, i.e.
  det(-A) <= 0 to tolerance (an odd number of real eigenvalues in Re >= 0, or a zero
  eigenvalue); 2 "complex pair": unstable with a_n > tol a_bar_n (an even number of
  eigenvalues in Re >= 0, so a path from the stable region on which det(-A) stays
  positive leaves it where Delta_(n-1) = 0, through a pure imaginary pair); -1 undefined
  (non-finite A). At n = 4 on the coupled model 1/2 are its ``boundary`` 1 (divergence,
  det S <= 0) and 2 (flutter).
- ``eq_exists`` is ``stable`` (which implies |det A| > tol a_bar_n: A nonsingular to the
  tolerance) with a finite solution, as in ``analyze`` (model.md §1.2): equilibria of
  unstable or singular points are NaN.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel_call
from .._errors import InputError
from .._x64 import float64
from .._xla import keep as _keep

__all__ = [
    "LINEAR_ANALYSIS_VARIABLES",
    "MIN_STATES",
    "MAX_STATES",
    "TOL",
    "linear_char_poly",
    "linear_analysis_point",
    "linear_analysis",
]

MIN_STATES, MAX_STATES = 2, 12
#: Default relative tolerance of the boundary tests (module docstring).
TOL = 1e-10
CROSSING_STABLE, CROSSING_REAL, CROSSING_COMPLEX, CROSSING_UNDEFINED = 0, 1, 2, -1
#: Bisection steps of the abscissa bracket and Newton steps after it (bench_linear.py;
#: module docstring, step 5).
BISECTION_STEPS, NEWTON_STEPS = 24, 6

LINEAR_ANALYSIS_VARIABLES = {
    "stable": ("", "exact verdict: every eigenvalue of A has Re < 0 (Routh-Hurwitz, to tol)"),
    "marginal": ("", "on the stability boundary to tol: a zero root or an imaginary pair"),
    "spectral_abscissa": ("1/s", "max Re(lambda) of A"),
    "crossing": ("", "0 stable, 1 real root through zero (det(-A) <= 0), 2 complex pair "
                     "(det(-A) > 0, unstable), -1 undefined"),
    "damping_ratio": ("", "-Re/|lambda| of the dominant eigenvalue (1 if real negative)"),
    "det_neg_A": ("", "det(-A) = a_n, the characteristic polynomial's constant term"),
    "hurwitz_margin": ("", "Routh pivot r_(n-1) = Delta_(n-1)/Delta_(n-2) relative to its "
                           "term size (imaginary-pair boundary at 0)"),
    "x_eq": ("", "equilibrium x solving A x + b = 0, shape (..., n) (NaN: none, or unstable)"),
    "eq_exists": ("", "a stable equilibrium exists"),
}


# ------------------------------------------------------------------ elementwise pieces


def _hessenberg(H):
    """Householder reduction of H (n, n, ...) (points last) to upper Hessenberg Q^T H Q.

    Array operations on whole rows and columns, unrolled over the columns.
    **Returns:** ``(H, reflectors)``; reflector k is ``(v, beta)``, v of shape
    (n-k-1, ...), acting on indices k+1..n-1 as I - beta v v^T (beta = 0 where the
    column is already reduced). Above :data:`UNROLL_MAX` states: :func:`_hessenberg_loop`.
    """
    n = H.shape[0]
    if n > UNROLL_MAX:
        return _hessenberg_loop(H)
    refl = []
    for k in range(n - 2):
        x = H[k + 1:, k]
        nrm = jnp.sqrt(jnp.sum(x * x, 0))
        alpha = jnp.where(x[0] >= 0, -nrm, nrm)  # -sign(x0) |x|: no cancellation in v0
        v = x.at[0].add(-alpha)
        vtv = jnp.sum(v * v, 0)
        live = vtv > 0
        beta = jnp.where(live, 2.0 / jnp.where(live, vtv, 1.0), 0.0)
        w = beta * jnp.sum(v[:, None] * H[k + 1:, k + 1:], 0)
        H = H.at[k + 1:, k + 1:].add(-v[:, None] * w[None])
        # Column k becomes alpha e_1 exactly (no rounding residue below the subdiagonal).
        col = jnp.zeros_like(x).at[0].set(alpha)
        H = H.at[k + 1:, k].set(jnp.where(live, col, x))
        u = beta * jnp.sum(H[:, k + 1:] * v[None], 1)
        H = H.at[:, k + 1:].add(-u[:, None] * v[None])
        H, v, beta = _keep((H, v, beta))
        refl.append((v, beta))
    return H, refl


def _entries(H):
    """H (n, n, ...) as a list of lists of its entries (each an array over the points);
    a list of lists is returned as it is."""
    if isinstance(H, list):
        return H
    n = H.shape[0]
    return [[H[i, j] for j in range(n)] for i in range(n)]


def _total(xs):
    """Sum of a list of arrays, pairwise (elementwise adds that fuse, unlike a reduction
    over a small leading axis)."""
    xs = list(xs)
    while len(xs) > 1:
        xs = [xs[i] + xs[i + 1] if i + 1 < len(xs) else xs[i] for i in range(0, len(xs), 2)]
    return xs[0]


def _index_shape(n, H, axis):
    """arange(n) shaped to broadcast along `axis` of H (n, n, ...) or H[0] (n, ...)."""
    shape = [1] * H.ndim
    shape[axis] = n
    return jnp.arange(n).reshape(shape)


def _hessenberg_loop(H):
    """:func:`_hessenberg` as a ``lax.fori_loop`` over the columns: each step works on
    the whole matrix with the reflector's vector zero outside rows k+1..n-1 (the same
    arithmetic plus exact zeros; about twice the flops, a compiled program independent
    of n). **Returns:** ``(H, (V, B))``: V (n - 2, n, ...) the full-length vectors,
    B (n - 2, ...) their betas."""
    n = H.shape[0]
    rows, cols = _index_shape(n, H, 0), _index_shape(n, H, 1)
    r1 = rows[:, 0]

    def step(k, s):
        H, V, B = s
        x = jax.lax.dynamic_index_in_dim(H, k, 1, keepdims=False)  # column k, (n, ...)
        xm = jnp.where(r1 > k, x, 0.0)
        x0 = jax.lax.dynamic_index_in_dim(x, k + 1, 0, keepdims=False)
        nrm = jnp.sqrt(jnp.sum(xm * xm, 0))
        alpha = jnp.where(x0 >= 0, -nrm, nrm)  # -sign(x0) |x|: no cancellation in v0
        v = jnp.where(r1 == k + 1, x0 - alpha, xm)
        vtv = jnp.sum(v * v, 0)
        live = vtv > 0
        beta = jnp.where(live, 2.0 / jnp.where(live, vtv, 1.0), 0.0)
        w = beta * jnp.sum(v[:, None] * H, 0)
        H = H - v[:, None] * jnp.where(cols[0] > k, w, 0.0)[None]
        # Column k becomes alpha e_1 exactly (no rounding residue below the subdiagonal).
        col = jnp.where(r1 == k + 1, alpha, 0.0)
        newcol = jnp.where(r1 > k, jnp.where(live, col, x), x)
        H = jnp.where(cols == k, newcol[:, None], H)
        u = beta * jnp.sum(H * v[None], 1)
        H = H - u[:, None] * v[None]
        V = jax.lax.dynamic_update_index_in_dim(V, v, k, 0)
        B = jax.lax.dynamic_update_index_in_dim(B, beta, k, 0)
        return H, V, B

    V = jnp.zeros((n - 2,) + H.shape[:1] + H.shape[2:], H.dtype)
    B = jnp.zeros((n - 2,) + H.shape[2:], H.dtype)
    H, V, B = _fori(0, n - 2, step, (H, V, B))
    return H, (V, B)


def _char_poly(H, absolute=False):
    """Coefficients [1, a_1, ..., a_n] of det(lambda I - H), H (n, n, ...) upper
    Hessenberg (an array or the list of lists of :func:`_hessenberg`), by La Budde's
    recursion (module docstring, step 3).

    ``absolute=True`` runs the recursion on |H| with every sign +: coefficients a_bar_k
    bounding the terms summed in a_k (the cancellation scale of the tolerance).

    Unrolled at every n, on the entries: a loop form (p_k right-aligned in vectors of
    length n + 1, one masked weighted sum per k) compiled faster at n = 12 but ran 40x
    slower."""
    h = _entries(H)
    n = len(h)
    if absolute:
        h = [[jnp.abs(e) for e in row] for row in h]
    sg = 1.0 if absolute else -1.0
    one = jnp.ones_like(h[0][0])
    P = [[one]]  # P[k]: coefficients of p_k, k + 1 of them, highest degree first
    for k in range(1, n + 1):
        m = k - 1
        prev = P[k - 1]
        hm = sg * h[m][m]
        new = [prev[0]] + [prev[j] + hm * prev[j - 1] for j in range(1, k)] + [hm * prev[k - 1]]
        prod = None  # h_(i0+1, i0) ... h_(m, m-1), built from the bottom
        for i0 in range(m - 1, -1, -1):
            prod = h[i0 + 1][i0] if prod is None else prod * h[i0 + 1][i0]
            t = sg * h[i0][m] * prod
            for j in range(i0 + 1):
                new[k - i0 + j] = new[k - i0 + j] + t * P[i0][j]
        P.append(_keep(new))
    return P[n]


def _routh(c, cs):
    """Routh pivots r_1..r_(n-1) of the monic polynomial `c` and their term sizes.

    ``cs`` are the coefficients' term sizes (a_bar). Row k+1 = row k-1 shifted minus
    q row k with q = r_(k-1) / r_k; the size of each entry bounds, to first order, the
    terms it is computed from (its rounding error is ~eps times it)."""
    n = len(c) - 1
    L = n // 2 + 1

    def row(seq, start):
        return [seq[i] if i <= n else 0.0 for i in range(start, start + 2 * L, 2)]

    r0, r1, s0, s1 = row(c, 0), row(c, 1), row(cs, 0), row(cs, 1)
    piv, size = [r1[0]], [s1[0]]
    for _ in range(1, n - 1):
        d = jnp.where(r1[0] != 0, r1[0], 1.0)
        q = r0[0] / d
        aq = jnp.abs(q)
        sq = aq * (s0[0] / jnp.where(r0[0] != 0, jnp.abs(r0[0]), 1.0)
                   + s1[0] / jnp.abs(d))
        r2 = [r0[j + 1] - q * r1[j + 1] for j in range(L - 1)] + [0.0]
        s2 = [s0[j + 1] + aq * s1[j + 1] + sq * jnp.abs(r1[j + 1]) for j in range(L - 1)] + [0.0]
        r0, r1, s0, s1 = r1, r2, s1, s2
        piv.append(r1[0])
        size.append(s1[0])
    return piv, size, r0


def _hurwitz_sign(c):
    """Strict Routh-Hurwitz sign test of the monic polynomial `c` (no tolerance),
    fraction-free: row k+1 = r_k[0] row_(k-1) shifted - r_(k-1)[0] row_k shifted, which
    is r_k[0] times the standard row (no division), renormalised by the power of two
    of its first entry (exact).

    While every first entry so far is positive each row is a positive multiple of the
    standard one, so the signs tested are those of the standard array. Over- and
    underflow can only make it say "not Hurwitz": a first entry that is not a normal
    positive number (an underflow to a subnormal or zero, an infinity or NaN from an
    overflow) fails the test, and a row with any non-finite entry (an infinity carries
    its sign but not its size) fails it too, checked through the row's sum (whose
    overflow fails it as well). A "not Hurwitz" in the bisection (module docstring,
    step 5) only moves the bracket's upper end down, and the Newton root is then
    rejected by the bracket or the final test: the point goes to numpy.

    **Returns:** ``(hurwitz, row)``, row n-2 of the array (the auxiliary polynomial's
    coefficients, up to a positive factor: r_(n-2) mu^2 + row[1] where the last pivot
    vanishes; only the ratio row[1] / row[0] is used)."""
    n = len(c) - 1
    L = n // 2 + 1
    r0 = [c[i] if i <= n else 0.0 for i in range(0, 2 * L, 2)]
    r1 = [c[i] if i <= n else 0.0 for i in range(1, 2 * L, 2)]
    ok = (c[n] > 0) & (r1[0] > 0)
    for _ in range(1, n - 1):
        r2 = [r1[0] * r0[j + 1] - r0[0] * r1[j + 1] for j in range(L - 1)]
        lead = r2[0]
        ok = ok & (lead >= jnp.finfo(lead.dtype).tiny) & jnp.isfinite(_total(r2))
        sc = _inverse_pow2(lead)
        r2 = [x * sc for x in r2]
        r0, r1 = r1, r2 + [0.0]
    return ok, r0


def _inverse_pow2(x):
    """2^-e with e the exponent of x (floor log2 |x|), clipped so that 2^-e is a normal
    number; exact. From the exponent bits in float64 (``jnp.frexp`` costs more)."""
    if x.dtype != jnp.float64 or jax.dtypes.canonicalize_dtype(jnp.int64) != np.int64:
        return jnp.ldexp(jnp.ones_like(x), -jnp.clip(jnp.frexp(x)[1] - 1, -126, 126))
    bits = jax.lax.bitcast_convert_type(x, jnp.int64)
    return _pow2(-jnp.clip(((bits >> 52) & 0x7FF) - 1023, -1022, 1022))


def _taylor_shift(c, a):
    """Coefficients of p(mu + a) from those of p (descending; Horner's scheme)."""
    b = list(c)
    n = len(c) - 1
    for i in range(n):
        for j in range(1, n - i + 1):
            b[j] = b[j] + a * b[j - 1]
    return b


def _horner_complex(c, x, y):
    """p(z) and p'(z) at z = x + i y, as real and imaginary parts."""
    pr, pi = jnp.ones_like(x), jnp.zeros_like(x)
    dr, di = jnp.zeros_like(x), jnp.zeros_like(x)
    for ck in c[1:]:
        dr, di = dr * x - di * y + pr, dr * y + di * x + pi
        pr, pi = pr * x - pi * y + ck, pr * y + pi * x
    return pr, pi, dr, di


def _abscissa(c, H, steps=None, newton=None):
    """Dominant root (x, y >= 0) of the monic polynomial `c` (the characteristic
    polynomial of H) and whether it is trustworthy (module docstring, step 5)."""
    steps = BISECTION_STEPS if steps is None else steps
    newton = NEWTON_STEPS if newton is None else newton
    n = len(c) - 1
    lo = -c[1] / n  # mean real part <= max real part
    h = _entries(H)
    aH = [[jnp.abs(e) for e in row] for row in h]
    rows = functools.reduce(jnp.maximum, [
        h[i][i] + _total([aH[i][j] for j in range(n) if j != i]) for i in range(n)])
    cols = functools.reduce(jnp.maximum, [
        h[j][j] + _total([aH[i][j] for i in range(n) if i != j]) for j in range(n)])
    # Gershgorin (rows or columns) bounds every Re lambda; nudged so hi > lo.
    hi = jnp.maximum(jnp.minimum(rows, cols), lo) + 1e-12 * (1.0 + jnp.abs(lo))

    # The loop carries lo and the width w only: the test then has one consumer (XLA
    # fuses a value into each of its consumers, so lo and hi as two outputs computed the
    # whole test twice per step); hi = lo + w to rounding (far below the slack below).
    def body(_, s):
        lo, w = s
        w = 0.5 * w
        mid = lo + w
        return jnp.where(_hurwitz_sign(_taylor_shift(c, mid))[0], lo, mid), w

    lo, w = jax.lax.fori_loop(0, steps, body, (lo, hi - lo))
    hi = lo + w
    mid = 0.5 * (lo + hi)
    _, aux = _hurwitz_sign(_taylor_shift(c, mid))
    w2 = aux[1] / jnp.where(aux[0] != 0, aux[0], 1.0)
    p_lo = _horner_complex(c, lo, jnp.zeros_like(lo))[0]
    x = mid
    y = jnp.where(p_lo < 0, 0.0, jnp.sqrt(jnp.maximum(w2, 0.0)))

    def newton_step(_, s):
        x, y, _ = s
        pr, pi, dr, di = _horner_complex(c, x, y)
        m = dr * dr + di * di
        inv = 1.0 / jnp.where(m > 0, m, 1.0)
        ux, uy = (pr * dr + pi * di) * inv, (pi * dr - pr * di) * inv
        ux, uy = jnp.where(m > 0, ux, 0.0), jnp.where(m > 0, uy, 0.0)
        out = x - ux, y - uy, jnp.where(m > 0, jnp.hypot(ux, uy), jnp.inf)
        return _keep(out) if n <= UNROLL_MAX else out

    x, y, step = _loop(0, newton, newton_step, (x, y, jnp.full_like(x, jnp.inf)), n)
    size = 1.0 + jnp.abs(x) + jnp.abs(y)
    slack = 1e-12 * size
    # Newton may have found a root that is not the rightmost (a near tie in the bracket):
    # accept only if nothing lies right of x + 1e-10 |z| (one more Routh test).
    right = _hurwitz_sign(_taylor_shift(c, x + 1e-10 * size))[0]
    conv = (step <= slack) & (x >= lo - slack) & (x <= hi + slack) & jnp.isfinite(x) & right
    return x, jnp.abs(y), conv


def _solve_hessenberg(H, refl, rhs):
    """x with Q H Q^T x = rhs (H (n, n, ...) Hessenberg, rhs (n, ...)): reflect, Givens QR
    of H (backward stable, no pivoting needed), back substitution, reflect back.

    The Givens and substitution steps are :func:`_loop` bodies on whole rows (entries
    left of the diagonal are rotated too, never read), so that a large n compiles as a
    loop."""
    n = H.shape[0]
    rhs = _reflect(refl, rhs, forward=True)

    def givens(k, s):
        R, rhs = s
        rows = jax.lax.dynamic_slice_in_dim(R, k, 2, 0)  # rows k, k + 1
        a = jax.lax.dynamic_index_in_dim(rows[0], k, 0, keepdims=False)
        b = jax.lax.dynamic_index_in_dim(rows[1], k, 0, keepdims=False)
        r = jnp.hypot(a, b)
        live = r > 0
        c = jnp.where(live, a / jnp.where(live, r, 1.0), 1.0)
        s = jnp.where(live, b / jnp.where(live, r, 1.0), 0.0)
        x, y = rows[0], rows[1]
        R = jax.lax.dynamic_update_slice_in_dim(
            R, jnp.stack([c * x + s * y, c * y - s * x]), k, 0)
        f = jax.lax.dynamic_slice_in_dim(rhs, k, 2, 0)
        rhs = jax.lax.dynamic_update_slice_in_dim(
            rhs, jnp.stack([c * f[0] + s * f[1], c * f[1] - s * f[0]]), k, 0)
        return _keep((R, rhs)) if n <= UNROLL_MAX else (R, rhs)

    R, rhs = _loop(0, n - 1, givens, (H, rhs), n)
    cols = jnp.arange(n).reshape((n,) + (1,) * (H.ndim - 2))

    def substitute(j, y):
        i = n - 1 - j
        row = jax.lax.dynamic_index_in_dim(R, i, 0, keepdims=False)
        rii = jax.lax.dynamic_index_in_dim(row, i, 0, keepdims=False)
        acc = jax.lax.dynamic_index_in_dim(rhs, i, 0, keepdims=False) - jnp.sum(
            jnp.where(cols > i, row, 0.0) * y, 0)
        y = jax.lax.dynamic_update_index_in_dim(y, acc / jnp.where(rii != 0, rii, 1.0), i, 0)
        return _keep(y) if n <= UNROLL_MAX else y

    y = _loop(0, n, substitute, jnp.zeros_like(rhs), n)
    return _reflect(refl, y, forward=False)


def _reflect(refl, y, forward):
    """Q^T y (forward) or Q y with the reflectors of :func:`_hessenberg` (a list) or of
    :func:`_hessenberg_loop` (stacked full-length vectors)."""
    if isinstance(refl, list):
        order = range(len(refl)) if forward else range(len(refl) - 1, -1, -1)
        for k in order:
            v, beta = refl[k]
            w = beta * jnp.sum(v * y[k + 1:], 0)
            y = _keep(y.at[k + 1:].add(-v * w))
        return y
    V, B = refl
    m = V.shape[0]

    def step(j, y):
        k = j if forward else m - 1 - j
        v = jax.lax.dynamic_index_in_dim(V, k, 0, keepdims=False)
        beta = jax.lax.dynamic_index_in_dim(B, k, 0, keepdims=False)
        return y - v * (beta * jnp.sum(v * y, 0))

    return _fori(0, m, step, y)


#: Largest n whose loops are unrolled at trace time (fastest code); above it they are
#: ``lax.fori_loop`` (a compiled program that does not grow with n: seconds, not a minute).
UNROLL_MAX = 8


def _fori(lo, hi, body, init):
    """``lax.fori_loop`` whose trip count XLA cannot see: it would unroll a short loop
    (and compile for a minute at n = 12), which is what the loop is there to avoid."""
    hi = jax.lax.optimization_barrier(jnp.asarray(hi, jnp.int32))
    return jax.lax.fori_loop(jnp.asarray(lo, jnp.int32), hi, body, init)


def _loop(lo, hi, body, init, n):
    """``body(i, state)`` for i = lo .. hi-1: unrolled for n <= UNROLL_MAX, else a
    ``lax.fori_loop`` (same arithmetic either way)."""
    if n > UNROLL_MAX:
        return _fori(lo, hi, body, init)
    for i in range(lo, hi):
        init = body(i, init)
    return init


_SQRT2 = float(np.sqrt(2.0))


def _pow2(e):
    """2.0**e as float64 for integer arrays e in [-1022, 1023], exact (the exponent bits
    set directly: ``jnp.ldexp`` costs several times more)."""
    return jax.lax.bitcast_convert_type((e.astype(jnp.int64) + 1023) << 52, jnp.float64)


def _scale(At):
    """A (n, n, ...) divided by the power of two 2^e ~ max |A_ij| (module docstring,
    step 1). **Returns:** ``(A 2^-e, down, up)``: down(x) = x 2^-e and up(x, k) =
    x 2^(k e), exact where the result is representable."""
    big = jnp.max(jnp.abs(At), axis=(0, 1))
    pos = big > 0
    if At.dtype != jnp.float64 or jax.dtypes.canonicalize_dtype(jnp.int64) != np.int64:
        # float32, or x64 disabled: the generic, slower route
        e = jnp.where(pos, jnp.round(jnp.log2(jnp.where(pos, big, 1.0))), 0.0
                      ).astype(jnp.int32)
        return (jnp.ldexp(At, -e), lambda x: jnp.ldexp(x, -e),
                lambda x, k: jnp.ldexp(x, k * e))
    # e = round(log2 big) from the exponent bits: floor(log2 big), plus 1 at or above
    # sqrt(2) 2^floor; clipped so that 2^-e and 2^e are normal floats.
    bits = jax.lax.bitcast_convert_type(big, jnp.int64)
    e = jnp.clip(((bits >> 52) & 0x7FF) - 1023, -1022, 1022)
    e = jnp.where(pos, jnp.minimum(e + (big * _pow2(-e) >= _SQRT2), 1022), 0)
    # Materialised once: otherwise XLA recomputes e inside every consumer's loop.
    down, up = jax.lax.optimization_barrier((_pow2(-e), _pow2(e)))

    def rescale(x, k):
        # 2^(k e) for k > 1 may leave the float range: ldexp (one array, rarely)
        return x * up if k == 1 else jnp.ldexp(x, k * e.astype(jnp.int32))

    return At * down, lambda x: x * down, rescale


def _analysis(At, bt, tol, abscissa):
    """The analysis variables from A (n, n, ...) and b (n, ...) or None, points last."""
    n = At.shape[0]
    As, down, rescale = _scale(At)
    # Each stage's results in memory (see _keep): every later one reads them.
    H, refl = _hessenberg(As)
    c = _char_poly(H)
    cs = _char_poly(H, absolute=True)
    piv, size, _ = _keep(_routh(c, cs))
    inner = jnp.ones_like(c[n], dtype=bool)
    for r, s in zip(piv[:-1], size[:-1], strict=True):
        inner = inner & (r > tol * s)
    rl, sl = piv[-1], size[-1]
    an, san = c[n], cs[n]
    stable = inner & (rl > tol * sl) & (an > tol * san)
    near = (jnp.abs(rl) <= tol * sl) | (jnp.abs(an) <= tol * san)
    marginal = ~stable & inner & (rl >= -tol * sl) & (an >= -tol * san) & near
    crossing = jnp.where(stable, CROSSING_STABLE,
                         jnp.where(an > tol * san, CROSSING_COMPLEX, CROSSING_REAL))
    out = {
        "stable": stable,
        "marginal": marginal,
        "crossing": crossing.astype(jnp.int8),
        "det_neg_A": rescale(an, n),
        "hurwitz_margin": rl / jnp.where(sl > 0, sl, 1.0),
    }
    if abscissa:
        x, y, conv = _keep(_abscissa(c, H))
        r = jnp.hypot(x, y)
        out["spectral_abscissa"] = rescale(x, 1)
        out["damping_ratio"] = jnp.where(r > 0, -x / jnp.where(r > 0, r, 1.0), jnp.nan)
        out["dominant_imag"] = rescale(y, 1)
        out["converged"] = conv
    if bt is None:
        bt = jnp.zeros_like(At[0])
    xs = _keep(_solve_hessenberg(H, refl, -down(bt)))
    ok = stable & jnp.all(jnp.isfinite(xs), 0)
    out["x_eq"] = jnp.moveaxis(jnp.where(ok, xs, jnp.nan), 0, -1)
    out["eq_exists"] = ok
    return out


def linear_char_poly(A):
    """Characteristic polynomial det(lambda I - A) = lambda^n + a_1 lambda^(n-1) + ... + a_n
    (Householder Hessenberg form, then La Budde's recursion; module docstring, steps 2-3).

    Pure JAX and elementwise over the leading axes (jit/vmap-friendly); call it with
    float64 enabled (``jax.enable_x64``) for float64 results.

    **Arguments:**

    - `A`: array of shape (..., n, n).

    **Returns:** array (..., n + 1) of [1, a_1, ..., a_n] (a_1 = -trace A,
    a_n = det(-A)).
    """
    At = jnp.moveaxis(jnp.asarray(A), (-2, -1), (0, 1))
    As, _, rescale = _scale(At)
    H, _ = _hessenberg(As)
    c = _char_poly(H)
    one = jnp.ones_like(c[-1])
    return jnp.stack([one if k == 0 else rescale(one * ck, k) for k, ck in enumerate(c)],
                     axis=-1)


def linear_analysis_point(A, b=None, tol: float = TOL, abscissa: bool = True) -> dict:
    """Analysis variables of :data:`LINEAR_ANALYSIS_VARIABLES` for x' = A x + b, pure JAX.

    Elementwise over the leading axes of `A` (one point or a batch) and ``jax.vmap``-able.
    The spectral abscissa here is the fast path only: ``converged`` says where it is
    trustworthy (:func:`linear_analysis` recomputes the others with numpy). Call with
    float64 enabled (``jax.enable_x64``).

    **Arguments:**

    - `A`: array (..., n, n), 2 <= n <= 12 (not checked here).
    - `b`: constant input (..., n), or None for b = 0.
    - `tol`: relative tolerance of the boundary tests (module docstring; default 1e-10).
    - `abscissa`: also compute ``spectral_abscissa``, ``damping_ratio``,
      ``dominant_imag`` (|Im| of the dominant eigenvalue) and ``converged``.

    **Returns:** dict of arrays with the leading shape (``x_eq``: (..., n)).
    """
    At = jnp.moveaxis(jnp.asarray(A), (-2, -1), (0, 1))
    bt = None if b is None else jnp.moveaxis(jnp.asarray(b), -1, 0)
    return _analysis(At, bt, tol, abscissa)


#: Points per block inside a kernel call: the working set of one block stays in cache.
BLOCK = 1024


@functools.partial(jax.jit, static_argnames=("tol", "abscissa", "has_b"))
def _linear_jit(A, b, *, tol, abscissa, has_b):
    def block(Ab):
        A, b = Ab
        # Non-finite points are results (module docstring of linear_analysis), masked
        # here rather than on the host (a pass over A that competes with the kernels):
        # computed on zeros, then reported as undefined.
        bad = ~jnp.all(jnp.isfinite(A), axis=(1, 2))
        if has_b:
            bad = bad | ~jnp.all(jnp.isfinite(b), axis=1)
            b = jnp.where(bad[:, None], 0.0, b)
        A = jnp.where(bad[:, None, None], 0.0, A)
        # Points last: every entry is a contiguous array, so each elementwise step is one
        # vectorised loop.
        out = _analysis(jnp.moveaxis(A, 0, -1), jnp.moveaxis(b, 0, -1) if has_b else None,
                        tol, abscissa)
        return {k: _undefined(k, v, bad) for k, v in out.items()}

    size, n = A.shape[0], A.shape[-1]
    if size <= BLOCK or size % BLOCK:
        return block((A, b))
    nb = size // BLOCK
    out = jax.lax.map(block, (A.reshape(nb, BLOCK, n, n),
                              b.reshape(nb, BLOCK, n) if has_b else None))
    return {k: v.reshape((size,) + v.shape[2:]) for k, v in out.items()}


def _undefined(key, v, bad):
    """Output `key` with the points `bad` (non-finite input) set to undefined: False,
    crossing -1, NaN; ``converged`` True (nothing for the numpy fallback to redo)."""
    mask = bad.reshape(bad.shape + (1,) * (v.ndim - 1))
    if key == "converged":
        fill = True
    elif v.dtype == jnp.bool_:
        fill = False
    elif key == "crossing":
        fill = CROSSING_UNDEFINED
    else:
        fill = jnp.nan
    return jnp.where(mask, jnp.asarray(fill, v.dtype), v)


def _devices():
    """The default backend's local devices. Chunks go to them in turn: XLA runs one
    kernel call on one CPU thread, so a process that asks for one CPU device per core
    (``jax.config.update("jax_num_cpu_devices", 2)`` before JAX starts, or XLA_FLAGS
    ``--xla_force_host_platform_device_count=2``) computes on both cores (docs/model.md
    §7.4). Each device compiles the kernel once."""
    return jax.local_devices()


def _check(A, b):
    """A as float64 (N, n, n) and b as (N, n) or None, with the leading shape."""
    try:
        A = np.asarray(A, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("A", "expected an array of numbers of shape (..., n, n)") from None
    if A.ndim < 2 or A.shape[-1] != A.shape[-2]:
        raise InputError("A", f"expected shape (..., n, n), got {A.shape}")
    n = A.shape[-1]
    if not MIN_STATES <= n <= MAX_STATES:
        raise InputError("A", f"{n} states; the linear analysis takes {MIN_STATES} to "
                         f"{MAX_STATES}")
    lead = A.shape[:-2]
    if b is not None:
        try:
            b = np.asarray(b, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError("b", "expected an array of numbers of shape (..., n)") from None
        if b.ndim < 1 or b.shape[-1] != n:
            raise InputError("b", f"expected shape (..., {n}), got {b.shape}")
        try:
            lead = np.broadcast_shapes(lead, b.shape[:-1])
        except ValueError:
            raise InputError("b", f"shape {b.shape} does not broadcast with A's "
                             f"{A.shape}") from None
        b = np.broadcast_to(b, lead + (n,)).reshape(-1, n)
    A = np.broadcast_to(A, lead + (n, n)).reshape(-1, n, n)
    return A, b, lead


def _dominant(ev):
    """Per row: the eigenvalue with the largest real part (the one with Im >= 0 of a
    pair)."""
    i = np.lexsort((ev.imag, ev.real), axis=-1)[..., -1]
    return np.take_along_axis(ev, i[..., None], -1)[..., 0]


@float64
def linear_analysis(A, b=None, *, tol: float = TOL, abscissa: bool = True,
                    chunk: int = 1 << 14) -> dict[str, np.ndarray]:
    """Batched exact analysis of x' = A x + b (jit, float64) for 2 <= n <= 12 states.

    Verdict, boundary and equilibrium as the module docstring defines them; the spectral
    abscissa is the fast path's where it converged and inside its guaranteed bracket,
    ``numpy.linalg.eigvals`` elsewhere (close to multiple eigenvalues). Points with
    non-finite entries are results, not errors: ``stable``/``marginal``/``eq_exists``
    False, ``crossing`` -1, floats NaN.

    **Arguments:**

    - `A`: system matrices, shape (..., n, n), 2 <= n <= 12.
    - `b`: constant input, shape (..., n) broadcastable against A's leading shape, or
      None (b = 0: x_eq = 0 where it exists).
    - `tol`: relative tolerance of the boundary tests (default :data:`TOL` = 1e-10).
    - `abscissa`: also compute ``spectral_abscissa`` and ``damping_ratio`` (default True).
    - `chunk`: points per kernel call (memory is bounded by it; default 16384, in
      blocks of 1024 that stay in cache).

    **Returns:** dict of numpy arrays with A's (broadcast) leading shape, keys as
    :data:`LINEAR_ANALYSIS_VARIABLES` (without the abscissa's when `abscissa` is False);
    ``x_eq`` has a trailing axis of length n.

    **Raises:** :class:`hrcmap.InputError` for a shape that is not (..., n, n) with
    2 <= n <= 12, or a `b` that does not match.
    """
    if not (isinstance(chunk, (int, np.integer)) and chunk >= 1):
        raise InputError("chunk", f"expected a positive integer, got {chunk!r}")
    if not (isinstance(tol, (int, float)) and 0.0 <= tol < 1.0):
        raise InputError("tol", f"expected a number in [0, 1), got {tol!r}")
    A, b, lead = _check(A, b)
    N, n, _ = A.shape
    # Two kernel sizes per n (a block, or a whole chunk of blocks): compiled once each.
    size = min(int(chunk), BLOCK) if N <= BLOCK else int(chunk)
    devices = _devices() if size < N else _devices()[:1]
    # b = 0: one zero chunk per device (one compiled kernel per n, with or without b)
    zeros = None if b is not None else [jax.device_put(np.zeros((size, n)), d)
                                        for d in devices]
    res, pending = None, []
    for i, lo in enumerate(range(0, N, size)):
        m = min(size, N - lo)
        sel = slice(lo, lo + m) if m == size else np.minimum(np.arange(lo, lo + size), N - 1)
        k = i % len(devices)
        dev = devices[k]
        bd = zeros[k] if b is None else jax.device_put(b[sel], dev)
        pending.append((lo, m, kernel_call(lambda: _linear_jit, "linear-analysis",
                                           jax.device_put(A[sel], dev), bd, tol=float(tol),
                                           abscissa=bool(abscissa), has_b=True,
                                           trace_globals=(BLOCK, UNROLL_MAX))))
        # One chunk per device plus one in flight: the host prepares one while the
        # kernels run, and memory stays bounded by the chunk size. A finished chunk's
        # numpy fallback runs here too, while the other devices compute.
        while pending and (lo + size >= N or len(pending) > len(devices) + 1):
            lo0, m0, out = pending.pop(0)
            part = {k: np.asarray(v)[:m0] for k, v in out.items()}
            if res is None:
                # views of the first chunk where it is all (copied: written below)
                res = {k: np.array(v) if m0 == N else np.empty((N,) + v.shape[1:], v.dtype)
                       for k, v in part.items()}
            if m0 < N:
                for k, v in part.items():
                    res[k][lo0:lo0 + m0] = v
            if abscissa:
                _fallback(A, res, lo0, m0)
    if abscissa:
        res.pop("converged")
        res.pop("dominant_imag")
    return {k: v.reshape(lead + v.shape[1:]) for k, v in res.items()}


def _fallback(A, res, lo, m):
    """Points lo..lo+m-1 of `res` whose fast abscissa is not trustworthy (not converged,
    or its sign contradicts the verdict) recomputed with ``numpy.linalg.eigvals``
    (non-finite points come back converged, NaN: left alone)."""
    part = slice(lo, lo + m)
    sa, stable = res["spectral_abscissa"][part], res["stable"][part]
    odd = ~res["converged"][part] | (stable & (sa >= 0)) | (
        ~stable & ~res["marginal"][part] & (sa < 0))
    idx = np.flatnonzero(odd)
    if idx.size:
        lam = _dominant(np.linalg.eigvals(A[lo + idx]))
        sa[idx] = lam.real
        r = np.abs(lam)
        with np.errstate(invalid="ignore", divide="ignore"):
            res["damping_ratio"][lo + idx] = np.where(r > 0, -lam.real / r, np.nan)
