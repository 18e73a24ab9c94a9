"""Exact stability, the paper's criterion, instability type and equilibrium (model.md §1.2–1.3).

Everything here is elementwise arithmetic over a structure of arrays (one array per
parameter), which XLA fuses into a single loop; batched 4x4 ``eigvals`` or ``dot_general``
are far slower on CPU. The characteristic polynomial of A = [[0, I], [-S, -D]] is

    det(lambda^2 I + lambda D + S) = lambda^4 + a1 lambda^3 + a2 lambda^2 + a3 lambda + a4,
    a1 = d1 + d2, a2 = s11 + s22 + d1 d2, a3 = d1 s22 + d2 s11, a4 = det S,

and the quartic is Hurwitz iff a1, a3, a4 > 0, Delta2 = a1 a2 - a3 > 0 and
Delta3 = a3 Delta2 - a1^2 a4 > 0 (Routh-Hurwitz). The spectral abscissa comes from the
real factorisation of the quartic into two quadratics (Ferrari), polished by Newton steps;
its cube roots and cosine are vector arithmetic (:func:`_cbrt`, :func:`_cos_acos_third`),
which XLA:CPU runs ~5x faster than the scalar libm calls of ``jnp.cbrt`` and ``jnp.cos``.

Three different questions get three different variables (model.md §1.3):

- ``boundary``: the paper's criterion against the exact verdict at the point (0 stable,
  1 unstable and det S <= 0, so the criterion agrees, 2 unstable although det S > 0: the
  criterion calls it stable).
- ``instability``: how an unstable point departs (1 the rightmost eigenvalue is real:
  exponential growth, 2 it is a complex pair: growing oscillation). Deep inside
  ``boundary == 2`` it can be real: the complex pair that crossed the imaginary axis may
  have met again on the positive real axis (K_Rp = 2.4, K_Rf = -2.4 with the paper's
  values has lambda = 0.42 and 0.074, both real).
- the crossing type of the exact boundary, which needs a path from a stable to an
  unstable point: :func:`edge_crossing` bisects it and reports whether a real root passes
  through zero (a4 = det S = 0) or a complex pair through +-i omega (Delta3 = 0).
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel_call
from .._x64 import float64
from ..sim._coupled import check_environment, coupling_force, mode_of, stiffness_damping
from ..sim._params import CoupledParams

__all__ = [
    "stiffness_damping",
    "char_poly",
    "hurwitz",
    "spectral_abscissa",
    "paper_criterion",
    "critical_theta",
    "edge_crossing",
    "equilibrium",
    "analyze_point",
    "analyze",
    "ANALYSIS_VARIABLES",
]

#: ``boundary`` values: stable; unstable, the criterion agrees (det S <= 0); unstable,
#: although the criterion (det S > 0) calls it stable.
BOUNDARY_STABLE, BOUNDARY_CRITERION_AGREES, BOUNDARY_CRITERION_WRONG = 0, 1, 2
#: ``instability`` values: stable; rightmost eigenvalue real; rightmost a complex pair.
INSTABILITY_NONE, INSTABILITY_REAL, INSTABILITY_OSCILLATORY = 0, 1, 2
#: :func:`edge_crossing` kinds: not a stable-to-unstable pair; a real root through zero
#: (det S = 0); a complex pair through +-i omega (Delta3 = 0).
CROSSING_NONE, CROSSING_REAL, CROSSING_COMPLEX = 0, 1, 2


def char_poly(s11, s12, s21, s22, d1, d2):
    """Coefficients (a1, a2, a3, a4) of the monic characteristic quartic of A.

    det(lambda^2 I + lambda D + S) = lambda^4 + a1 lambda^3 + a2 lambda^2 + a3 lambda + a4
    with a1 = d1 + d2, a2 = s11 + s22 + d1 d2, a3 = d1 s22 + d2 s11, a4 = det S (see the
    module docstring; model.md §1.3).

    **Arguments:**

    - `s11`, `s12`, `s21`, `s22`: entries of the stiffness block S in 1/s^2, as returned
      by :func:`stiffness_damping`.
    - `d1`, `d2`: the diagonal of the damping block D in 1/s (robot, hand).

    All are scalars or arrays that broadcast together.

    **Returns:** ``(a1, a2, a3, a4)`` in 1/s, 1/s^2, 1/s^3, 1/s^4, broadcast shape.
    """
    a1 = d1 + d2
    a2 = s11 + s22 + d1 * d2
    a3 = d1 * s22 + d2 * s11
    a4 = s11 * s22 - s12 * s21
    return a1, a2, a3, a4


def hurwitz(a1, a2, a3, a4):
    """Routh-Hurwitz test of the monic quartic. **Returns:** ``(stable, Delta2, Delta3)``.

    The quartic lambda^4 + a1 lambda^3 + a2 lambda^2 + a3 lambda + a4 is Hurwitz iff
    a1, a3, a4 > 0, Delta2 = a1 a2 - a3 > 0 and Delta3 = a3 Delta2 - a1^2 a4 > 0
    (model.md §1.3; where the exact boundary has Delta3 = 0 a complex pair crosses the
    imaginary axis, where it has a4 = 0 a real root crosses zero).

    **Arguments:**

    - `a1`, `a2`, `a3`, `a4`: coefficients of the monic quartic, as returned by
      :func:`char_poly` (scalars or arrays that broadcast together).

    **Returns:** ``stable`` (bool array: every root has Re < 0) and the Hurwitz
    determinants ``Delta2``, ``Delta3``, all with the broadcast shape.
    """
    d2 = a1 * a2 - a3
    d3 = a3 * d2 - a1 * a1 * a4
    stable = (a1 > 0) & (a3 > 0) & (a4 > 0) & (d2 > 0) & (d3 > 0)
    return stable, d2, d3


def _cbrt(x):
    """Real cube root, to 3 ulp: XLA:CPU calls libm's scalar ``cbrt`` for jnp.cbrt (~15 ns
    a value here), this is vector arithmetic (~4 ns). fdlibm's first guess from the high
    word (5 %), scaled by the power of two s ~ 1/guess (exact), so that t^3 stays in range
    for any input; two Halley steps and a Newton step. Zero, inf and NaN are returned as
    given, and a subnormal gives zero (XLA:CPU's arithmetic flushes subnormals; its cube
    root would be a normal number).
    """
    ax = jnp.abs(x)
    hi = (jax.lax.bitcast_convert_type(ax, jnp.int64) >> 32).astype(jnp.int32)
    hi = (hi.astype(jnp.float64) * (1.0 / 3.0)).astype(jnp.int32) + 715094163
    bits = hi.astype(jnp.int64) << 32
    s = jax.lax.bitcast_convert_type((2046 << 52) - (bits & (2047 << 52)), jnp.float64)
    t = jax.lax.bitcast_convert_type(bits, jnp.float64) * s
    y = ax * s * s * s  # in [1/8, 8): no s^3, which can overflow
    for _ in range(2):
        t3 = t * t * t
        t = t * (t3 + 2.0 * y) / (2.0 * t3 + y)
    t = (t - (t - y / (t * t)) / 3.0) / s
    t = jnp.where(ax < 2.0**-1022, 0.0, jnp.where(jnp.isfinite(ax), t, ax))
    return jnp.copysign(t, x)


#: cos(2 acos(u) / 3) on u in [0, 1] as a polynomial in 2 u - 1 (Chebyshev interpolation
#: of degree 18 in 50-digit arithmetic, converted to powers; error below 0.51 ulp). The
#: function is analytic on [0, 1]: its branch point is at u = -1.
_COS_THIRD = (0.766044443118978, 0.2474090663228534, -0.015509188436485936,
              0.0024663528150656285, -0.0005041246911381233, 0.00011642545331824931,
              -2.891993630551945e-05, 7.541075563453027e-06, -2.0358696650818406e-06,
              5.641643328528482e-07, -1.5954336266674776e-07, 4.5826322066904776e-08,
              -1.334861626366851e-08, 3.982036064644077e-09, -1.1846250703174136e-09,
              3.093616173100703e-10, -9.309326514430476e-11, 5.11466452650849e-11,
              -1.5686102744613355e-11)


def _cos_acos_third(x):
    """cos(acos(x) / 3) for x in [-1, 1] without trigonometric calls (jnp.arccos + jnp.cos
    are ~15 ns a value on XLA:CPU, this ~2 ns): acos(x) = 2 acos(u) with
    u = sqrt((1 + x) / 2), and cos(2 acos(u) / 3) is :data:`_COS_THIRD`'s polynomial."""
    s = 2.0 * jnp.sqrt(jnp.maximum((1.0 + x) / 2.0, 0.0)) - 1.0
    c = _COS_THIRD[-1]
    for a in reversed(_COS_THIRD[:-1]):
        c = c * s + a
    return c


def _cubic_max_root(B, C, D):
    """Largest real root of t^3 + B t^2 + C t + D (Cardano / trigonometric), Newton-polished."""
    P = C - B * B / 3.0
    Q = 2.0 * B**3 / 27.0 - B * C / 3.0 + D
    disc = (Q / 2.0) ** 2 + (P / 3.0) ** 3
    sq = jnp.sqrt(jnp.maximum(disc, 0.0))
    one = _cbrt(-Q / 2.0 + sq) + _cbrt(-Q / 2.0 - sq)
    Pn = jnp.minimum(P, -1e-300)
    arg = jnp.clip((3.0 * Q / (2.0 * Pn)) * jnp.sqrt(-3.0 / Pn), -1.0, 1.0)
    three = 2.0 * jnp.sqrt(-Pn / 3.0) * _cos_acos_third(arg)
    t = jnp.where(disc > 0, one, three) - B / 3.0
    for _ in range(2):
        f = ((t + B) * t + C) * t + D
        fp = (3.0 * t + 2.0 * B) * t + C
        t = jnp.where(jnp.abs(fp) > 1e-300, t - f / jnp.where(fp == 0, 1.0, fp), t)
    return t


def _quad_right_root(u, v):
    """The root of y^2 + u y + v with the largest real part (complex128)."""
    disc = u * u - 4.0 * v
    sq = jnp.sqrt(jnp.abs(disc))
    re = jnp.where(disc >= 0, (-u + sq) / 2.0, -u / 2.0)
    im = jnp.where(disc >= 0, 0.0, sq / 2.0)
    return jax.lax.complex(re, im)


def _quad_max_re(u, v):
    """Largest real part of the roots of y^2 + u y + v."""
    disc = u * u - 4.0 * v
    return jnp.where(disc >= 0, (-u + jnp.sqrt(jnp.maximum(disc, 0.0))) / 2.0, -u / 2.0)


def spectral_abscissa(a1, a2, a3, a4):
    """max Re(lambda) over the roots (the real part of :func:`_rightmost_root`).

    **Arguments:**

    - `a1`, `a2`, `a3`, `a4`: coefficients of the monic quartic, as returned by
      :func:`char_poly` (scalars or arrays that broadcast together).

    **Returns:** the spectral abscissa max Re(lambda) in 1/s, with the broadcast shape
    (negative iff the point is exponentially stable).
    """
    return _rightmost_root(a1, a2, a3, a4).real


def _rightmost_root(a1, a2, a3, a4):
    """The root of lambda^4 + a1 l^3 + a2 l^2 + a3 l + a4 with the largest real part
    (complex; Im >= 0 for a complex pair).

    Ferrari: with lambda = y - a1/4 the depressed quartic y^4 + p y^2 + q y + r factors as
    (y^2 - w y + p/2 + m + q/(2w)) (y^2 + w y + p/2 + m - q/(2w)), w = sqrt(2m), m the
    largest root of the resolvent m^3 + p m^2 + (p^2/4 - r) m - q^2/8 = 0. For q = 0 it is
    biquadratic. The rightmost root is then refined by Newton steps on the quartic.
    """
    return _root_from_resolvent(a1, a2, a3, a4, _resolvent_root(a1, a2, a3, a4))


def _root_scale(a1, a2, a3, a4):
    """max(|a1|, |a2|^1/2, |a3|^1/3, |a4|^1/4): the scale of the quartic's roots (1 where
    every coefficient is 0)."""
    sig = jnp.maximum(jnp.maximum(jnp.abs(a1), jnp.sqrt(jnp.abs(a2))),
                      jnp.maximum(_cbrt(jnp.abs(a3)), jnp.sqrt(jnp.sqrt(jnp.abs(a4)))))
    return jnp.where(sig > 0, sig, 1.0)


def _scaled(a1, a2, a3, a4):
    """The scale sigma, the scaled coefficients and the depressed quartic's p, q, r."""
    # Work on lambda = sigma mu with sigma the polynomial's root scale, so that the
    # thresholds below are relative and nothing under- or overflows.
    sig = _root_scale(a1, a2, a3, a4)
    # Repeated division: sig**4 may underflow where a4 / sig / sig / sig / sig does not.
    a = a1 / sig
    b = a2 / sig / sig
    c = a3 / sig / sig / sig
    d = a4 / sig / sig / sig / sig
    p = b - 3.0 * a * a / 8.0
    q = c - a * b / 2.0 + a**3 / 8.0
    r = d - a * c / 4.0 + a * a * b / 16.0 - 3.0 * a**4 / 256.0
    return sig, a, b, c, d, p, q, r


def _resolvent_root(a1, a2, a3, a4):
    """m of :func:`_rightmost_root`: the resolvent cubic's largest root, clipped at 0.

    Its own function (and, in the batch kernel, its own loop): XLA otherwise recomputes
    its cosine and cube roots in each of the some ten loops that read m.
    """
    _, _, _, _, _, p, q, r = _scaled(a1, a2, a3, a4)
    return jnp.maximum(_cubic_max_root(p, p * p / 4.0 - r, -q * q / 8.0), 0.0)


def _root_from_resolvent(a1, a2, a3, a4, m):
    """:func:`_rightmost_root` from its resolvent root `m` (:func:`_resolvent_root`)."""
    sig, a, b, c, d, p, q, r = _scaled(a1, a2, a3, a4)
    w = jnp.sqrt(2.0 * m)
    # Below this the resolvent root is rounding noise: treat q as 0 (Newton fixes it up).
    tiny = w <= 1e-6
    ws = jnp.where(tiny, 1.0, w)
    # Depressed factors y^2 + u_i y + v_i, then shifted back to lambda^2 + U_i lambda + V_i.
    u1, v1 = -ws, p / 2.0 + m + q / (2.0 * ws)
    u2, v2 = ws, p / 2.0 + m - q / (2.0 * ws)
    # Biquadratic y^4 + p y^2 + r = (y^2 - z1)(y^2 - z2): factor as (y^2 + s y + t)(...).
    # Handled by the general path via the real factorisation of each z below.
    disc = p * p - 4.0 * r
    sqd = jnp.sqrt(jnp.abs(disc))
    # Real factor pair when disc >= 0: v = -z_i, u = 0; complex z = re +- i im: use
    # (y^2 - 2 Re(sqrt z) y + |z|)(y^2 + 2 Re(sqrt z) y + |z|).
    z1 = (-p + sqd) / 2.0
    z2 = (-p - sqd) / 2.0
    mod = jnp.sqrt(jnp.maximum(r, 0.0))
    re_sqrt = jnp.sqrt(jnp.maximum((mod - p / 2.0) / 2.0, 0.0))  # Re sqrt(z), z = -p/2 + i..
    bu1 = jnp.where(disc >= 0, 0.0, -2.0 * re_sqrt)
    bv1 = jnp.where(disc >= 0, -z1, mod)
    bu2 = jnp.where(disc >= 0, 0.0, 2.0 * re_sqrt)
    bv2 = jnp.where(disc >= 0, -z2, mod)
    u1, v1 = jnp.where(tiny, bu1, u1), jnp.where(tiny, bv1, v1)
    u2, v2 = jnp.where(tiny, bu2, u2), jnp.where(tiny, bv2, v2)
    # Shift y = lambda + a/4: y^2 + u y + v -> lambda^2 + (u + a/2) lambda + (v + u a/4 + a^2/16)
    U1, V1 = u1 + a / 2.0, v1 + u1 * a / 4.0 + a * a / 16.0
    U2, V2 = u2 + a / 2.0, v2 + u2 * a / 4.0 + a * a / 16.0
    # The rightmost root of the two factors, refined by complex Newton steps on the quartic
    # itself (removes the resolvent's cancellation error; a multiple root, where p' ~ 0,
    # keeps the unrefined value, which is as good as its conditioning allows).
    r1, r2 = _quad_right_root(U1, V1), _quad_right_root(U2, V2)
    r = jnp.where(r1.real >= r2.real, r1, r2)
    def poly(r):
        return (((r + a) * r + b) * r + c) * r + d

    pr = poly(r)
    for _ in range(2):
        dp = ((4.0 * r + 3.0 * a) * r + 2.0 * b) * r + c
        rn = r - _cdiv(pr, jnp.where(dp == 0, 1.0, dp))
        pn = poly(rn)
        good = (dp != 0) & jnp.isfinite(rn) & (_abs2(pn) < _abs2(pr))
        r, pr = jnp.where(good, rn, r), jnp.where(good, pn, pr)
    return r * sig


def _cdiv(x, y):
    """x / y for complex arrays by the textbook formula: XLA's complex division guards
    against overflow and underflow with scalings and branches, which cost a sixth of the
    kernel here; the scaled quartic's values (:func:`_scaled`) are of order one."""
    yr, yi = y.real, y.imag
    den = yr * yr + yi * yi
    return jax.lax.complex((x.real * yr + x.imag * yi) / den, (x.imag * yr - x.real * yi) / den)


def _abs2(z):
    """|z|^2: compares as |z| does, without complex abs's scaled square root."""
    return z.real * z.real + z.imag * z.imag


def _instability(stable, root, a1, a2, a3, a4):
    """``instability`` from the rightmost root: real where |Im| is below 1e-6 of the root
    scale (two real roots about to meet, or just split, are ill-conditioned to ~sqrt(eps)).
    """
    real = jnp.abs(root.imag) <= 1e-6 * _root_scale(a1, a2, a3, a4)
    return jnp.where(stable, INSTABILITY_NONE,
                     jnp.where(real, INSTABILITY_REAL, INSTABILITY_OSCILLATORY)).astype(jnp.int8)


def paper_criterion(p: CoupledParams, environment: str = "none"):
    """The paper's "S negative definite" determinant test, Z23 eq. 26 in model.md §1's sign.

    K_Rp K_Hp + (K_Rp K_Hf + K_Hp K_Rf) K_HR > 0 (plus the spring environment's term).
    Necessary for stability, not sufficient (model.md §1.3).

    **Arguments:**

    - `p`: :class:`CoupledParams` with scalar or jax-array leaves (broadcast elementwise).
    - `environment`: ``"none"`` (default), ``"spring"`` (its K_RE and D_RE enter through the
      force sensor) or ``"wall"`` (analysed out of contact, like ``"none"``).

    **Returns:** bool array, broadcast shape of `p`'s leaves: det S > 0.
    """
    s11, s12, s21, s22, _, _ = stiffness_damping(p, environment)
    return s11 * s22 - s12 * s21 > 0


def critical_theta(K_Hp, K_Hf, K_HR):
    """Mode IV's critical switch angle, Z23 eq. 27: pi - atan(K_Hp K_HR / (K_Hp + K_Hf K_HR)).

    det S > 0 at fixed K_nor > 0 exactly for theta < theta_c (theta in [0, pi]).
    Independent of K_nor (model.md §1.3).

    **Arguments:**

    - `K_Hp`: human arm stiffness in 1/s^2 (Z23 eq. 3).
    - `K_Hf`: human reflex (force) gain in m/(N s^2) (Z23 eq. 3).
    - `K_HR`: hand-robot coupling stiffness in N/m.

    All are scalars or arrays (numpy or jax) that broadcast together.

    **Returns:** theta_c in rad as numpy float64 (a 0-d array for scalar input) whatever
    the caller's JAX precision, in (pi/2, pi] for non-negative gains, broadcast shape.
    """
    # numpy, not jnp: outside an x64 context jnp would round theta_c to float32 (2.4e-8).
    K_Hp, K_Hf, K_HR = (np.asarray(v, dtype=np.float64) for v in (K_Hp, K_Hf, K_HR))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray(math.pi - np.arctan(K_Hp * K_HR / (K_Hp + K_Hf * K_HR)))


def equilibrium(p: CoupledParams, environment: str = "none"):
    """Rest point of S [x_R; x_H] = [K_Rp x_Rr + K_Rf K_RE x_Er; K_Hp x_Hr] (Z23 eqs. 28-30).

    **Arguments:**

    - `p`: :class:`CoupledParams` with scalar or jax-array leaves (broadcast elementwise).
    - `environment`: ``"none"`` (default), ``"spring"`` (its K_RE and D_RE enter through the
      force sensor, and its rest term K_Rf K_RE x_Er the right-hand side) or ``"wall"``
      (analysed out of contact, like ``"none"``).

    **Returns:** ``(x_R, x_H, F, exists)``; F = -K_HR (x_R + x_H). Positions in m, F in N,
    each with the broadcast shape of `p`'s leaves. Where S is singular
    (|det S| below 1e-12 of its scale) the values are NaN and ``exists`` is False. Stability
    is not checked here; :func:`analyze_point` also blanks unstable points.
    """
    s11, s12, s21, s22, _, _ = stiffness_damping(p, environment)
    k_env = p.K_RE if environment == "spring" else 0.0
    b1 = p.K_Rp * p.x_Rr + p.K_Rf * k_env * p.x_Er
    b2 = p.K_Hp * p.x_Hr
    det = s11 * s22 - s12 * s21
    scale = jnp.abs(s11 * s22) + jnp.abs(s12 * s21) + 1e-300
    exists = jnp.abs(det) > 1e-12 * scale
    safe = jnp.where(exists, det, 1.0)
    x_R = jnp.where(exists, (b1 * s22 - s12 * b2) / safe, jnp.nan)
    x_H = jnp.where(exists, (s11 * b2 - s21 * b1) / safe, jnp.nan)
    return x_R, x_H, coupling_force(x_R, x_H, p.K_HR), exists


ANALYSIS_VARIABLES = {
    "mode": ("", "mode label 1-4 derived from theta = atan2(K_Rp, K_Rf); 0 undefined"),
    "stable": ("", "exact verdict: every eigenvalue of A has Re < 0 (Routh-Hurwitz)"),
    "spectral_abscissa": ("1/s", "max Re(lambda) of A"),
    "criterion_stable": ("", "the paper's criterion det S > 0 (Z23 eq. 26)"),
    # (descriptions are plot titles: keep them under ~100 characters)
    "boundary": ("", "criterion vs exact: 0 stable, 1 unstable with det S <= 0 (agrees), "
                     "2 unstable with det S > 0"),
    "instability": ("", "0 stable, 1 real (rightmost eigenvalue real: exponential), "
                        "2 oscillatory (complex pair rightmost)"),
    "hurwitz_delta3": ("", "Hurwitz determinant Delta3 (0 where a complex pair is on the "
                           "imaginary axis)"),
    "det_S": ("", "det S = a4 (0 where a real eigenvalue is at zero)"),
    "x_R_eq": ("m", "robot equilibrium position (NaN: none, or unstable)"),
    "x_H_eq": ("m", "hand equilibrium position (NaN: none, or unstable)"),
    "force_eq": ("N", "equilibrium coupling force F = -K_HR (x_R + x_H) (NaN: none)"),
    "eq_exists": ("", "a stable equilibrium exists"),
}


def analyze_point(p: CoupledParams, environment: str = "none", abscissa: bool = True) -> dict:
    """All analysis variables of :data:`ANALYSIS_VARIABLES` for one point (or elementwise).

    Pure and elementwise: works on scalars, on broadcast arrays and under ``jax.vmap``.
    ``abscissa=False`` skips the spectral abscissa and the instability kind (the only costly
    variables: they need the quartic's rightmost root), for verdict-only maps.

    **Arguments:**

    - `p`: :class:`CoupledParams` with scalar or jax-array leaves (broadcast elementwise).
    - `environment`: ``"none"`` (default), ``"spring"`` (its K_RE and D_RE enter through the
      force sensor) or ``"wall"`` (analysed out of contact, like ``"none"``).
    - `abscissa`: also compute ``spectral_abscissa`` and ``instability`` (default True).

    **Returns:** a dict keyed as :data:`ANALYSIS_VARIABLES` (without
    ``spectral_abscissa`` and ``instability`` when `abscissa` is False: both need the
    rightmost root), each entry with the broadcast shape of `p`'s leaves. Equilibrium
    entries are NaN where the point is unstable or S singular.
    """
    s11, s12, s21, s22, d1, d2 = stiffness_damping(p, environment)
    a1, a2, a3, a4 = char_poly(s11, s12, s21, s22, d1, d2)
    stable, _, delta3 = hurwitz(a1, a2, a3, a4)
    crit = a4 > 0
    x_R, x_H, F, exists = equilibrium(p, environment)
    ok = exists & stable
    nan = jnp.nan
    return {
        "mode": mode_of(p.K_Rp, p.K_Rf, p.eps),
        "stable": stable,
        "criterion_stable": crit,
        "boundary": jnp.where(stable, BOUNDARY_STABLE,
                              jnp.where(crit, BOUNDARY_CRITERION_WRONG,
                                        BOUNDARY_CRITERION_AGREES)).astype(jnp.int8),
        "hurwitz_delta3": delta3,
        "det_S": a4,
        "x_R_eq": jnp.where(ok, x_R, nan),
        "x_H_eq": jnp.where(ok, x_H, nan),
        "force_eq": jnp.where(ok, F, nan),
        "eq_exists": ok,
    } | (_abscissa_and_instability(stable, a1, a2, a3, a4) if abscissa else {})


def _abscissa_and_instability(stable, a1, a2, a3, a4) -> dict:
    root = _rightmost_root(a1, a2, a3, a4)
    return {"spectral_abscissa": root.real,
            "instability": _instability(stable, root, a1, a2, a3, a4)}


#: Points per tile of the batch kernel's root finder (lax.map over tiles): a tile's
#: intermediate arrays stay in cache, where a chunk's went through memory.
_TILE = 8192


def _coefficients(p, environment):
    return char_poly(*stiffness_damping(p, environment))


def _stage_resolvent(p, environment):
    return _resolvent_root(*_coefficients(p, environment))


def _stage_root(p, environment, m):
    """spectral abscissa + i instability (as a float): one output, so that one loop
    computes both from the same coefficients and root (a separate loop for the
    instability read the root back and computed the root scale again)."""
    a = _coefficients(p, environment)
    root = _root_from_resolvent(*a, m)
    kind = _instability(hurwitz(*a)[0], root, *a)
    return jax.lax.complex(root.real, kind.astype(root.real.dtype))


@functools.partial(jax.jit, static_argnames=("environment", "abscissa", "batched", "size"))
def _analyze_jit(p, *, environment, abscissa, batched, size):
    # Parameters that are the same for every point stay scalars: no broadcast copies to
    # read, which dominated the cost of the cheap variables. analyze_point is elementwise,
    # so it runs on the batch's arrays as they are: under vmap (the same operations)
    # tracing took twice as long, each jnp function's batching rule traced again per call.
    leaves = p.as_dict()

    def batch(fn, n, *args):  # fn's outputs over n points (a shared value broadcast)
        return jax.tree_util.tree_map(lambda v: jnp.broadcast_to(v, (n,)), fn(*args))

    out = batch(analyze_point, size, p, environment, abscissa and size <= _TILE)
    if not abscissa or size <= _TILE:
        return out
    # The root in two loops over tiles, each with one output (m; the abscissa and the
    # instability packed as one complex array): XLA fuses a one-output loop body into one
    # pass (a third loop for the instability read the root and recomputed the root
    # scale: 87 -> 81 ns a point without it, the same bits), where in one
    # function it splits the root finder into some thirty loops and recomputes the
    # costly values (the resolvent's cosine: 9 times) in each loop that reads them.
    # Only the root: tiling the cheap variables changes XLA's fusion of them, hence
    # their last bits (x_R_eq, Delta3). The values are those of _abscissa_and_instability.
    tiles = -(-size // _TILE)
    pad = tiles * _TILE - size
    # Edge padding: the padded points are real points (no NaN paths), then dropped.
    # Sorted: a frozenset's order follows the process's string hashing, and the order of
    # these ops is part of the program, hence of its compilation-cache key.
    xs = {k: jnp.pad(leaves[k], (0, pad), mode="edge").reshape(tiles, _TILE)
          for k in sorted(batched)}

    def stage(fn, *carry):
        def body(t):
            return batch(fn, _TILE, CoupledParams(**(leaves | t[0])), environment, *t[1:])
        return jax.lax.map(body, (xs, *carry))

    m = stage(_stage_resolvent)
    both = stage(_stage_root, m).reshape(tiles * _TILE)[:size]
    return out | {"spectral_abscissa": both.real, "instability": both.imag.astype(jnp.int8)}


def _analyze(p, **static):
    """The analysis kernel, from the stored executable where there is one (hrcmap._aot)."""
    return kernel_call(lambda: _analyze_jit, "analyze", p, trace_globals=(_TILE,), **static)


def _kernel_size(m: int) -> int:
    """Points of the kernel call for a batch of `m`: the next power of two up to a tile,
    whole tiles beyond (the batch is edge-padded, as the last chunk is). Each size is a
    compiled program; grids of many sizes share a few, so that JAX's persistent cache
    serves a user's next grid too (a compilation is ~1.2 s, padding a few microseconds)."""
    m = max(1, m)
    if m <= _TILE:
        return 1 << (m - 1).bit_length()
    return -(-m // _TILE) * _TILE


def _padded(v: np.ndarray, lo: int, m: int, size: int) -> np.ndarray:
    """`v[lo:lo + m]` repeated at its last value up to `size` points: the last chunk runs
    the kernel compiled for all of them. A slice needs no copy; the padding is two block
    copies (a fancy index that repeated the last index cost ~2.5 ms a 2**19-point chunk)."""
    part = v[lo:lo + m]
    if m == size:
        return part
    out = np.empty(size, dtype=v.dtype)
    out[:m] = part
    out[m:] = part[-1]
    return out


#: Shared values as JAX scalars, by their bits: a sweep's chunks pass the same dozen
#: fixed parameters to every kernel call, and converting one costs ~70 us. Converted by
#: ``jax.device_put``, a copy: ``jnp.asarray`` compiles a small program in each new
#: process (~20 ms for a scalar, ~50 ms for an array: a sweep worker's first chunk).
_SCALARS: dict = {}


def _scalar(v):
    key = np.float64(v).tobytes()
    hit = _SCALARS.get(key)
    if hit is None:
        if len(_SCALARS) > 4096:  # a bound for a long-lived process of many values
            _SCALARS.clear()
        hit = _SCALARS[key] = jax.device_put(np.float64(v))
    return hit


@float64
def analyze(p: CoupledParams, environment: str = "none",
            abscissa: bool = True, chunk: int = 1 << 20) -> dict[str, np.ndarray]:
    """Batched analysis (``jit`` + ``vmap``, float64) over the broadcast shape of `p`.

    **Arguments:**

    - `p`: parameters whose leaves are scalars or arrays of broadcastable shapes.
    - `environment`: ``"none"``, ``"spring"`` (included in A) or ``"wall"`` (out of contact).
    - `abscissa`: also compute ``spectral_abscissa`` and ``instability`` (the costly part,
      the quartic's rightmost root; sweeps always do).
    - `chunk`: points per kernel call (memory is bounded by it, not by the batch),
      rounded up to a power of two up to 8192 points and to whole 8192-point tiles beyond.

    **Returns:** a dict of numpy arrays of the broadcast shape, keys as
    :data:`ANALYSIS_VARIABLES`.
    """
    check_environment(environment)
    leaves = {k: np.asarray(v, dtype=np.float64) for k, v in p.as_dict().items()}
    shape = np.broadcast_shapes(*(v.shape for v in leaves.values()))
    n = int(np.prod(shape))
    # A broadcast view of one value (stride 0, as sweeps pass fixed parameters) is constant
    # without a pass over it (np.ptp over 15 of them was ~10% of a chunk's analysis).
    # `ptp != 0`: a NaN among the values (CoupledParams built without create's
    # checks) makes the leaf varying, so no point silently takes another point's value.
    varying = {k for k, v in leaves.items()
               if v.size > 1 and any(v.strides) and np.ptp(v) != 0}
    flat = {k: (np.broadcast_to(v, shape).reshape(n) if k in varying else v.reshape(-1)[0])
            for k, v in leaves.items()}
    size = _kernel_size(min(int(chunk), n))
    parts = []
    for lo in range(0, n, size):
        m = min(size, n - lo)
        pc = CoupledParams(**{k: jax.device_put(_padded(v, lo, m, size)) if k in varying
                              else _scalar(v) for k, v in flat.items()})
        out = _analyze(pc, environment=environment, abscissa=bool(abscissa),
                       batched=frozenset(varying), size=size)
        parts.append({k: np.asarray(v)[:m] for k, v in out.items()})
    if len(parts) == 1:
        return {k: v.reshape(shape) for k, v in parts[0].items()}
    return {k: np.concatenate([q[k] for q in parts]).reshape(shape) for k in parts[0]}


@float64
def edge_crossing(p_stable: CoupledParams, p_unstable: CoupledParams,
                  environment: str = "none", iterations: int = 60) -> dict[str, np.ndarray]:
    """Where and how the straight path from a stable to an unstable point leaves stability.

    The parameters move linearly, p(s) = p_stable + s (p_unstable - p_stable), s in [0, 1];
    `iterations` bisection steps on the exact verdict (Routh-Hurwitz, :func:`hurwitz`) find
    the first crossing s* (the last one, if the path crosses several times, is not
    guaranteed). The roots move continuously and the quartic is monic, so they can leave
    the open left half-plane only through 0 or through +-i omega (model.md §1.3):

    - ``crossing == 1`` (real): a real eigenvalue passes through zero, a4 = det S = 0 at
      s*: the paper's criterion boundary;
    - ``crossing == 2`` (complex): a complex pair passes through +-i omega with
      omega^2 = a3 / a1 and Delta3 = 0 at s*, while det S > 0: the criterion misses it.

    Just past a crossing the unstable point's ``instability`` equals ``crossing``; deeper
    in it need not (a pair that crossed may become two real roots).

    **Arguments:**

    - `p_stable`, `p_unstable`: :class:`CoupledParams` (scalar or array leaves that
      broadcast together): the two ends of each path.
    - `environment`: ``"none"``, ``"spring"`` or ``"wall"`` as in :func:`analyze`.
    - `iterations`: bisection steps (60 reaches float64 resolution of s).

    **Returns:** dict of numpy arrays with the broadcast shape: ``s`` (the crossing's
    fraction of the path, the unstable side of the final bracket), ``crossing`` (int8:
    1 real, 2 complex; 0 with ``s`` NaN where `p_stable` is not stable or `p_unstable`
    not unstable), ``omega`` (the crossing frequency in rad/s: sqrt(a3 / a1) for a
    complex pair, 0 for a real root, NaN where ``crossing == 0``) and ``params`` (a
    :class:`CoupledParams` of numpy arrays: the point p(s)).
    """
    check_environment(environment)
    a = {k: np.asarray(v, dtype=np.float64) for k, v in p_stable.as_dict().items()}
    b = {k: np.asarray(v, dtype=np.float64) for k, v in p_unstable.as_dict().items()}
    shape = np.broadcast_shapes(*(v.shape for v in (*a.values(), *b.values())))

    def at(s):
        return CoupledParams(**{k: jnp.asarray(a[k] + s * (b[k] - a[k])) for k in a})

    def verdict(s):
        s11, s12, s21, s22, d1, d2 = stiffness_damping(at(s), environment)
        coeffs = char_poly(s11, s12, s21, s22, d1, d2)
        return np.broadcast_to(np.asarray(hurwitz(*coeffs)[0]), shape), coeffs

    valid = verdict(np.zeros(shape))[0] & ~verdict(np.ones(shape))[0]
    lo, hi = np.zeros(shape), np.ones(shape)
    for _ in range(int(iterations)):
        mid = 0.5 * (lo + hi)
        ok = verdict(mid)[0]
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    _, (a1, _, a3, a4) = verdict(hi)
    a1, a3, a4 = (np.broadcast_to(np.asarray(v), shape) for v in (a1, a3, a4))
    # Past the crossing a4 <= 0 means a real root went through 0; otherwise Delta3 <= 0
    # (a1, a3, Delta2 cannot be the first to fail: Delta3 fails before them).
    real = a4 <= 0
    kind = np.where(valid, np.where(real, CROSSING_REAL, CROSSING_COMPLEX), CROSSING_NONE)
    with np.errstate(invalid="ignore", divide="ignore"):
        omega = np.where(real, 0.0, np.sqrt(np.maximum(a3 / a1, 0.0)))
    s = np.where(valid, hi, np.nan)
    params = CoupledParams(**{k: np.asarray(a[k] + s * (b[k] - a[k])) for k in a})
    return {"s": s, "crossing": kind.astype(np.int8),
            "omega": np.where(valid, omega, np.nan), "params": params}
