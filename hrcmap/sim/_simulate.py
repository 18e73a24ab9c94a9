"""Batched fixed-step simulation of the coupled model (model.md §1, §1.4, §1.5).

Two integrators, both float64, one ``lax.scan`` over time, ``vmap`` over points:

- ``"exact"``: zero-order-hold-exact discretisation of a linear time-invariant segment.
  The autonomous augmented state z = [X, x_r, v_r, 1] (references that ramp linearly in
  time, the environment's constant term) gives z(t + dt) = expm(M dt) z(t) exactly, so
  ramps are exact too. expm is a scaled-and-squared Taylor series per point (cheap next
  to the steps); the step stores Phi - I (increment form) to keep Phi ~ I from rounding.
- ``"rk4"``: classical Runge-Kutta for anything nonlinear (the unilateral wall) or
  switched. The supervisor of :mod:`hrcmap.sim._switching` decides at step starts, and
  the controller samples the fuzzy ramp theta(t) there too and holds its gains over the
  step (a digital controller's zero-order hold; the step is its sample period).

``"auto"`` picks ``exact`` for linear unswitched runs and ``rk4`` otherwise.

A state component beyond ``diverge_bound`` or non-finite marks the point ``diverged``: its
state is frozen from then on, so nothing overflows; that is a result, never an error.

Speed (issue 13): one kernel per batch, compiled with XLA's classic CPU loop emitter, one
step per loop iteration, the leaves shared by every point held as scalars, and the batch
run in tiles of :data:`TILE` points (their state stays in cache). The exact integrator's
time loop has its own batching rule (:func:`_exact_run`): a tile of :data:`TILE_EXACT`
points is one (5, points) array, stepped by one fused kernel per step. RK4 reads the
accelerations in collected form (S, D and the references' terms formed once per run, or
once per step where a switched controller holds its gains, those gains in memory).
Results are float64 to rounding; XLA contracts a*b + c into fused multiply-adds where its
fusion puts them together, so the last bits (about 1e-15 relative) can change with the JAX
version or with a leaf passed per point rather than shared.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel_call
from .._errors import InputError
from .._x64 import float64
from .._xla import cpu_compiler_options, keep
from ._coupled import (
    check_environment,
    collected_accelerations,
    coupling_force,
    environment_force,
    stiffness_damping,
)
from ._params import CoupledParams, SwitchRules
from ._switching import initial_state, reference, supervise, theta_at

__all__ = ["simulate", "INTEGRATORS", "SIM_VARIABLES", "TRAJECTORY_VARIABLES", "step_count"]

INTEGRATORS = ("auto", "exact", "rk4")
#: Steps per run beyond which a configuration is refused rather than left to run for days.
MAX_STEPS = 10**8

SIM_VARIABLES = {
    "force_peak": ("N", "largest |F| over all integration steps (up to the last stored "
                        "sample before divergence)"),
    "force_final": ("N", "coupling force F at t = duration (NaN if diverged)"),
    "x_R_final": ("m", "robot position at t = duration (NaN if diverged)"),
    "settling_time": ("s", "time after which x_R stays within 2 % of its largest deviation "
                           "from the final value, on the stored samples (NaN if diverged)"),
    "switches": ("", "number of mode changes made by the supervisor"),
    "diverged": ("", "a state component left diverge_bound or became non-finite"),
    "t_diverged": ("s", "time divergence was detected (NaN if never)"),
}

TRAJECTORY_VARIABLES = ("x_R", "x_H", "v_R", "v_H", "F", "F_E", "theta", "mode", "x_Rr_t")


def step_count(duration: float, dt: float) -> int:
    """Number of steps of size `dt` in `duration`, refusing a non-integer ratio."""
    if not (math.isfinite(duration) and duration > 0):
        raise InputError("simulate.duration", "must be a positive finite number of seconds")
    if not (math.isfinite(dt) and dt > 0):
        raise InputError("simulate.dt", "must be a positive finite number of seconds")
    ratio = duration / dt
    if ratio > MAX_STEPS:
        raise InputError("simulate.dt", f"{ratio:.3g} steps of {dt:g} s in {duration:g} s is "
                                        f"more than {MAX_STEPS:.0e}; raise dt or shorten "
                                        "duration")
    n = round(ratio)
    if n < 1 or abs(n * dt - duration) > 1e-9 * max(duration, 1.0):
        raise InputError("simulate.dt", f"duration {duration:g} s is not a whole number of "
                                        f"steps of {dt:g} s; choose dt dividing it")
    return int(n)


def _mm(X, Y):
    """Product of small matrices held as nested lists of (batched) scalars: elementwise
    arithmetic that XLA fuses, far faster on CPU than a batched dot_general. Written with
    ``jax.lax`` operations (the same primitives as ``*`` and ``+``, bit for bit): the
    matrix exponential's few thousand of them trace without jnp's per-call overhead."""
    mul, add = jax.lax.mul, jax.lax.add
    return [[functools.reduce(add, [mul(X[i][k], Y[k][j]) for k in range(len(Y))])
             for j in range(len(Y[0]))] for i in range(len(X))]


def _zoh_rows(M, dt, order=12, max_squarings=60):
    """Rows of X of expm(M dt) - I for the augmented M of :func:`_augmented`, using its
    block structure M = [[A, B], [0, N]] with N^2 = 0 (references ramp linearly):
    e^{N h} - I = N h exactly, so only the 4x4 and 4x5 blocks are multiplied, written
    elementwise. Taylor series of order 12 on M dt / 2^s (norm <= 1/4, truncation below
    1e-17), then s squarings; s is per point and a while loop stops squaring when every
    point of the batch is done, each point keeping its own result (what ``vmap`` makes of
    a per-point loop). Entries of M are scalars or arrays of one batch shape: one call
    serves a whole batch, without ``vmap``, whose batching of the two loops (tracing
    their bodies again until the batched carries settle) was most of the exact
    simulator's tracing (0.26 of 0.29 s)."""
    A = [[M[i][j] * dt for j in range(4)] for i in range(4)]
    B = [[M[i][4 + j] * dt for j in range(5)] for i in range(4)]
    col = [sum(jnp.abs(A[i][j]) for i in range(4)) for j in range(4)]
    col += [sum(jnp.abs(B[i][j]) for i in range(4)) for j in range(5)]
    nrm = functools.reduce(jnp.maximum, col + [jnp.asarray(dt)])
    s = jnp.clip(jnp.ceil(jnp.log2(jnp.maximum(nrm, 1e-300) / 0.25)), 0, max_squarings)
    scale = 2.0**-s
    As = [[a * scale for a in row] for row in A]
    Bs = [[b * scale for b in row] for row in B]
    h = dt * scale

    def times_N(Bm, c):  # Bm @ (c N): N moves v_Rr, v_Hr (cols 2, 3) into x_Rr, x_Hr (0, 1)
        return [[0.0, 0.0, c * r[0], c * r[1], 0.0] for r in Bm]

    def add(*Ms):
        return [[functools.reduce(jax.lax.add, [m[i][j] for m in Ms])
                 for j in range(len(Ms[0][0]))] for i in range(len(Ms[0]))]

    def smul(c, X):
        return [[jax.lax.mul(c, x) for x in row] for row in X]

    def horner(i, acc):  # acc <- (Ms / k)(I + acc), top rows only, k = order - 1 .. 1
        aA, aB = acc
        k = (order - 1 - i).astype(h.dtype)
        aB = smul(1.0 / k, add(_mm(As, aB), Bs, times_N(Bs, h / (k + 1))))
        aA = smul(1.0 / k, add(As, _mm(As, aA)))
        return aA, aB

    # A loop, not unrolled: the same arithmetic, but traced and compiled once instead of
    # eleven times (unrolled, tracing it was most of a simulated sweep's first chunk).
    aA, aB = jax.lax.fori_loop(0, order - 1, horner,
                               (smul(1.0 / order, As), smul(1.0 / order, Bs)))

    def body(carry):  # (I + E)^2 - I = 2E + E^2 by blocks, E_NN = hh N
        i, EA, EB, hh = carry
        nEB = add(smul(2.0, EB), _mm(EA, EB), times_N(EB, hh))
        nEA = add(smul(2.0, EA), _mm(EA, EA))
        go = i < s  # the points still squaring; the others keep their values
        return jax.tree_util.tree_map(lambda new, old: jnp.where(go, new, old),
                                      (i + 1, nEA, nEB, 2.0 * hh), carry)

    zero = jnp.zeros_like(s)
    aA = [[zero + x for x in row] for row in aA]
    aB = [[zero + x for x in row] for row in aB]
    _, EA, EB, _ = jax.lax.while_loop(lambda c: jnp.any(c[0] < s), body,
                                      (zero, aA, aB, zero + h))
    return [EA[i] + EB[i] for i in range(4)]


_COS = [(-1) ** k / math.factorial(2 * k) for k in range(12)]
_SIN = [(-1) ** k / math.factorial(2 * k + 1) for k in range(11)]


def _sincos_0_pi(theta):
    """(sin, cos) of theta in [0, pi] by Taylor series about pi/2 (|x| <= pi/2, error
    < 4e-16): six times faster than jnp.sin + jnp.cos, which the switched step calls once
    per step. theta_mod is validated to [0, pi] and a ramp stays between two such values."""
    x = theta - math.pi / 2
    x2 = x * x
    c = _COS[-1]
    for a in reversed(_COS[:-1]):
        c = c * x2 + a
    s = _SIN[-1]
    for a in reversed(_SIN[:-1]):
        s = s * x2 + a
    return c, -s * x


def _augmented(p: CoupledParams, environment: str):
    """M (9x9, nested lists) of z = [x_R, x_H, v_R, v_H, x_Rr, x_Hr, v_Rr, v_Hr, 1],
    zdot = M z; entries are scalars or arrays of `p`'s batch shape."""
    k_env = p.K_RE if environment == "spring" else 0.0
    s11, s12, s21, s22, d1, d2 = stiffness_damping(p, environment)
    z = jnp.zeros_like(s11)
    one = z + 1.0
    rows = [
        [z, z, one, z, z, z, z, z, z],
        [z, z, z, one, z, z, z, z, z],
        [-s11, -s12, -d1, z, p.K_Rp, z, z, z, p.K_Rf * k_env * p.x_Er],
        [-s21, -s22, z, -d2, z, p.K_Hp, z, z, z],
        [z, z, z, z, z, z, one, z, z],
        [z, z, z, z, z, z, z, one, z],
        [z] * 9, [z] * 9, [z] * 9,
    ]
    return rows


def _exact_lin(G, c, d, X, t):
    """G x + c (+ d t) of one exact step of one point, row by row (:func:`_exact_run`'s
    per-point form; its batching rule does the same operations in the same order on
    (4, points) rows)."""
    lin = [G[i][0] * X[0] + G[i][1] * X[1] + G[i][2] * X[2] + G[i][3] * X[3] + c[i]
           for i in range(4)]
    if d is not None:  # static: the ramp term costs as much as the rest of the step
        lin = [lin[i] + d[i] * t for i in range(4)]
    return lin


def _diverged(Xn, bound, div, t_div, t):
    """A stored sample's divergence check: ``(div, t_div)`` after it. A component beyond
    `bound` or non-finite (``|x| <= bound`` is False for NaN and infinities too) marks the
    point diverged at `t`, once; the callers then keep its last good state."""
    ok = functools.reduce(jnp.logical_and, [jnp.abs(x) <= bound for x in Xn])
    newly = (~div) & (~ok)
    return div | newly, jnp.where(newly, t, t_div)


@functools.cache
def _exact_run(n_out: int, decimate: int, dt: float, ramps: bool, states: int):
    """The exact integrator's time loop: ``f(G, c, d, K_HR, bound, X0, peak0)`` ->
    ``(X, peak, diverged, t_diverged, samples)``.

    `n_out` stored samples of `decimate` steps X <- X + (G X + c (+ d t)), the peak |F|
    after each step, and per sample the divergence check of :func:`_simulate_point` (a
    sample with a component beyond `bound` or non-finite keeps the last good state and
    peak from then on); `samples` holds the first `states` state components per sample.

    Per point it is a loop over four scalars. Under ``vmap`` (:func:`jax.custom_batching.
    custom_vmap`) a batch runs as one (5, points) array [x_R, x_H, v_R, v_H, peak] with the
    points contiguous: per step one fused kernel and one copy of the array, where XLA made
    five kernels and four copies of the vmapped loop, and a tile of :data:`TILE_EXACT`
    points stays in the first-level cache (issue 13). Both forms do the same operations in
    the same order (bit for bit without ramps; with them XLA may contract a*b + c into a
    fused multiply-add in one form and not the other: ~1e-15 relative)."""

    def per_point(G, c, d, K_HR, bound, X0, peak0):
        def one(k, carry):
            X, peak = carry
            lin = _exact_lin(G, c, d if ramps else None, X, k * dt)
            X = tuple(X[i] + lin[i] for i in range(4))
            return X, jnp.maximum(peak, jnp.abs(coupling_force(X[0], X[1], K_HR)))

        def sample(carry, j):
            X, peak, div, t_div = carry
            Xn, pk = jax.lax.fori_loop(0, decimate, lambda i, c: one(j * decimate + i, c),
                                       (X, peak))
            div, t_div = _diverged(Xn, bound, div, t_div, (j + 1) * decimate * dt)
            X = tuple(jnp.where(div, o, n) for o, n in zip(X, Xn, strict=True))
            peak = jnp.where(div, peak, pk)
            return (X, peak, div, t_div), X[:states]

        carry0 = (tuple(X0), peak0, jnp.asarray(False), jnp.asarray(jnp.nan))
        (X, peak, div, t_div), rec = jax.lax.scan(sample, carry0, jnp.arange(n_out))
        return X, peak, div, t_div, rec

    run = jax.custom_batching.custom_vmap(per_point)

    @run.def_vmap
    def batched(size, in_batched, G, c, d, K_HR, bound, X0, peak0):
        def full(x, b):  # a leaf shared by every point, as a row of the batch
            return x if b else jnp.broadcast_to(x, (size,))

        def rows(xs, bs):  # (len(xs), size): one row per component
            return jnp.stack([full(x, b) for x, b in zip(xs, bs, strict=True)])

        Gc = [rows([G[i][j] for i in range(4)], [in_batched[0][i][j] for i in range(4)])
              for j in range(4)]
        cc = rows(c, in_batched[1])
        dd = rows(d, in_batched[2]) if ramps else None

        def advance(k, Z):  # one step of the (5, points) state
            lin = Gc[0] * Z[0] + Gc[1] * Z[1] + Gc[2] * Z[2] + Gc[3] * Z[3] + cc
            if ramps:
                lin = lin + dd * (k * dt)
            new = Z[:4] + lin
            return new, jnp.maximum(Z[4], jnp.abs(coupling_force(new[0], new[1], K_HR)))

        def one(k, Z):
            new, peak = advance(k, Z)
            return jnp.concatenate([new, peak[None]])

        # Two steps per loop pass where the sample's steps pair up: 5-8 % faster from 4
        # steps a sample on (one loop-carried copy per two steps); slower at 2 and at odd
        # counts, where XLA peels the remainder.
        unroll = 2 if decimate % 2 == 0 and decimate >= 4 else 1

        def sample(carry, j):
            Z, div, t_div = carry
            Zn = jax.lax.fori_loop(0, decimate, lambda i, Z: one(j * decimate + i, Z), Z,
                                   unroll=unroll)
            div, t_div = _diverged([Zn[i] for i in range(4)], bound, div, t_div,
                                   (j + 1) * decimate * dt)
            Z = jnp.where(div, Z, Zn)
            return (Z, div, t_div), (Z[0] if states == 1 else Z[:states])

        carry0 = (rows([*X0, peak0], [*in_batched[5], in_batched[6]]),
                  jnp.zeros(size, bool), jnp.full(size, jnp.nan))
        (Z, div, t_div), rec = jax.lax.scan(sample, carry0, jnp.arange(n_out))
        # (n_out, size) -> (size, n_out)
        rec = (rec.T,) if states == 1 else tuple(rec[:, i].T for i in range(states))
        out = ((Z[0], Z[1], Z[2], Z[3]), Z[4], div, t_div, rec)
        return out, jax.tree_util.tree_map(lambda _: True, out)

    return run


def _exact_terms(p: CoupledParams, environment, dt, ramps):
    """(G, c, d) of the exact step X <- X + G X + c + d t (G 4x4 nested lists) of one
    point, or of a batch where `p`'s leaves are scalars and arrays of one batch shape."""
    G = _zoh_rows(_augmented(p, environment), dt)
    # References ramp linearly, so their contribution over a step is c + d t.
    zr = (p.x_Rr, p.x_Hr, p.v_Rr, p.v_Hr, 1.0)
    c = [sum(G[i][4 + j] * zr[j] for j in range(5)) for i in range(4)]
    d = [G[i][4] * p.v_Rr + G[i][5] * p.v_Hr for i in range(4)] if ramps else None
    return [r[:4] for r in G], c, d


def _simulate_point(p: CoupledParams, rules: SwitchRules, X0, terms=None, *, environment,
                    integrator, switched, dt, n_steps, decimate, ramps=True,
                    enabled=(True, True, True, True), trajectory=True):
    """One point: scan over n_steps // decimate stored samples of `decimate` steps each
    (`terms`: the exact step's :func:`_exact_terms`, computed here when None)."""
    bound = rules.diverge_bound
    x_Rr0, x_Hr0 = p.x_Rr, p.x_Hr
    if integrator == "exact" and terms is None:
        terms = _exact_terms(p, environment, dt, ramps)

    def refs(t, sup):
        x_Rr = reference(sup, t, x_Rr0, p.v_Rr, rules) if switched else x_Rr0 + p.v_Rr * t
        return x_Rr, x_Hr0 + p.v_Hr * t

    def gains(th):
        if not switched:
            return p.K_Rp, p.K_Rf
        s, c = _sincos_0_pi(th)
        return rules.K_nor_switch * s, rules.K_nor_switch * c

    # The accelerations in collected form (model.md §1, A X + E X_r + e): S, D and the
    # references' terms are formed once per run (constant gains) or once per step (the
    # switched controller's held gains), not at each of the four evaluations of a step.
    def u_ref(K_Rp, K_Rf, x_Rr):  # K_Rp x_Rr and a spring's rest position through the sensor
        return K_Rp * x_Rr + K_Rf * p.K_RE * p.x_Er if environment == "spring" else K_Rp * x_Rr

    def form(K_Rp, K_Rf):  # S and D (model.md §1) under the gains K_Rp, K_Rf
        s11, s12, s21, s22, d1, d2 = stiffness_damping(p, environment, K_Rp=K_Rp, K_Rf=K_Rf)
        # Without a spring D's robot entry is K_Rd (stiffness_damping adds K_Rf * 0, a form
        # the analysis' last bits depend on): a shared K_Rd stays one scalar instead of a
        # row per point that the step reads at every evaluation.
        return s11, s12, s21, s22, d1 if environment == "spring" else p.K_Rd, d2

    uH0, uH1 = p.K_Hp * x_Hr0, p.K_Hp * p.v_Hr  # the human's intent is continuous
    if not switched:  # an unswitched reference ramps continuously (exact integrator too)
        SD0 = form(p.K_Rp, p.K_Rf)
        uR0, uR1 = u_ref(p.K_Rp, p.K_Rf, x_Rr0), p.K_Rp * p.v_Rr

    def f(t, X, u_R, SD, K_Rf):
        u_H = uH0 + uH1 * t if ramps else uH0
        a_R, a_H = collected_accelerations(*X, u_R(t), u_H, SD, K_Rf, p, environment)
        return (X[2], X[3], a_R, a_H)

    def step(t, X, sup, th=None):  # RK4 (the exact map is _exact_run's)
        if switched:
            # The controller samples theta (and so its gains) at the step start and holds
            # them over the step, like the supervisor's decision: a digital controller's
            # ZOH; it samples its reference the same way.
            # The gains in memory, computed once a step (keep): otherwise XLA recomputes
            # theta, its sine and cosine and the supervisor's decision inside each of the
            # step's four per-component loops (~120 of each loop's ~180 operations).
            # Measured, one core, Fig. 7's workspace rule: 2.5e7 -> 3.5e7 point-steps/s.
            K_Rp, K_Rf = keep(gains(th))
            held = u_ref(K_Rp, K_Rf, refs(t, sup)[0])
            SD = form(K_Rp, K_Rf)

            def u_R(_):
                return held
        else:
            K_Rf, SD = p.K_Rf, SD0

            def u_R(tt):
                return uR0 + uR1 * tt if ramps else uR0
        k1 = f(t, X, u_R, SD, K_Rf)
        k2 = f(t + dt / 2, tuple(x + dt / 2 * k for x, k in zip(X, k1, strict=True)), u_R,
               SD, K_Rf)
        k3 = f(t + dt / 2, tuple(x + dt / 2 * k for x, k in zip(X, k2, strict=True)), u_R,
               SD, K_Rf)
        k4 = f(t + dt, tuple(x + dt * k for x, k in zip(X, k3, strict=True)), u_R, SD, K_Rf)
        return tuple(x + dt / 6 * (a + 2 * b + 2 * c + d)
                     for x, a, b, c, d in zip(X, k1, k2, k3, k4, strict=True))

    def forces(X):
        F = coupling_force(X[0], X[1], p.K_HR)
        F_E = environment_force(X[0], X[2], p, environment)
        return F, F_E

    def inner(k, carry):
        X, sup, peak = carry
        t = k * dt
        th = None
        if switched:
            F, F_E = forces(X)
            sup, th = supervise(sup, t, X[0], F + F_E, F_E, rules, enabled)
        X = step(t, X, sup, th)
        peak = jnp.maximum(peak, jnp.abs(coupling_force(X[0], X[1], p.K_HR)))
        return X, sup, peak

    def outer(carry, j):
        # Divergence is checked once per stored sample, not per step (the check costs as
        # much as the step); a sample that fails keeps the last good state and peak.
        X, sup, peak, div, t_div = carry
        # Not unrolled: XLA would fuse the unrolled steps into one kernel per state
        # component, each recomputing all four components of every step.
        block = jax.lax.fori_loop(0, decimate, lambda i, c: inner(j * decimate + i, c),
                                  (X, sup, peak))
        t = (j + 1) * decimate * dt
        div, t_div = _diverged(block[0], bound, div, t_div, t)
        X, sup, peak = jax.tree_util.tree_map(lambda old, new: jnp.where(div, old, new),
                                              (X, sup, peak), block)
        F, F_E = forces(X)
        th = theta_at(sup, t, rules) if switched else jnp.arctan2(jnp.abs(p.K_Rp), p.K_Rf)
        x_Rr_t, _ = refs(t, sup)
        rec = (*X, F, F_E, th, sup[0].astype(jnp.int8), x_Rr_t)
        return (X, sup, peak, div, t_div), rec

    X0 = tuple(X0)
    sup0 = initial_state(rules)
    F0, _ = forces(X0)
    carry0 = (X0, sup0, jnp.abs(F0), jnp.asarray(False), jnp.asarray(jnp.nan))
    n_out = n_steps // decimate
    if integrator == "exact":  # the same loop, batched as one array per tile: _exact_run
        run = _exact_run(n_out, decimate, dt, ramps, 4 if trajectory else 1)
        X, peak, div, t_div, xs = run(*terms, p.K_HR, bound, X0, carry0[2])
        sup = sup0
        t = (jnp.arange(n_out) + 1) * decimate * dt
        if trajectory:  # what `outer` records, from the stored states
            F, F_E = forces(xs)
            theta = jnp.arctan2(jnp.abs(p.K_Rp), p.K_Rf)
            rec = (*xs, F, F_E, jnp.broadcast_to(theta, (n_out,)),
                   jnp.broadcast_to(sup[0].astype(jnp.int8), (n_out,)), refs(t, sup)[0])
        else:
            rec = xs
    else:
        (X, sup, peak, div, t_div), rec = jax.lax.scan(outer, carry0, jnp.arange(n_out))
    F_fin, _ = forces(X)
    # Settling on the stored samples, relative to the final value.
    xs = jnp.concatenate([jnp.reshape(X0[0], (1,)), rec[0]])
    dev = jnp.abs(xs - X[0])
    band = 0.02 * jnp.max(dev)
    times = jnp.arange(n_out + 1) * (decimate * dt)
    outside = dev > band
    last = jnp.max(jnp.where(outside, jnp.arange(n_out + 1), -1))
    settle = jnp.where(last < 0, 0.0, times[jnp.minimum(last + 1, n_out)])
    nan = jnp.nan
    out = {
        "force_peak": peak,
        "force_final": jnp.where(div, nan, F_fin),
        "x_R_final": jnp.where(div, nan, X[0]),
        "settling_time": jnp.where(div, nan, settle),
        "switches": sup[-1].astype(jnp.int32),
        "diverged": div,
        "t_diverged": t_div,
    }
    traj = dict(zip(TRAJECTORY_VARIABLES, rec, strict=True)) if trajectory else None
    return out, traj


_STATIC = ("environment", "integrator", "switched", "dt", "n_steps", "decimate", "trajectory",
           "ramps", "enabled", "varying")


def _simulate_batch_impl(p, rules, X0, *, environment, integrator, switched, dt, n_steps,
                         decimate, trajectory, ramps, enabled, varying):
    fn = functools.partial(_simulate_point, environment=environment, integrator=integrator,
                           switched=switched, dt=dt, n_steps=n_steps, decimate=decimate,
                           ramps=ramps, enabled=enabled, trajectory=trajectory)
    # Leaves that are the same for every point stay scalars: the step reads only what
    # varies (two gains in a K_Rp x K_Rf map instead of some thirty arrays).
    axes = [type(tree)(**{k: 0 if pre + k in varying else None for k in tree.as_dict()})
            for pre, tree in (("p.", p), ("r.", rules))]
    batch = jax.vmap(fn, in_axes=(*axes, 0, 0))
    n = X0.shape[0]
    terms = None
    if integrator == "exact":
        # The step's matrices for the whole batch at once, before the tiles: expm is a few
        # dozen small kernels per loop pass, paid once per chunk rather than once per tile.
        # Elementwise over the batch, without vmap (_zoh_rows); shared values broadcast.
        terms = jax.tree_util.tree_map(lambda v: jnp.broadcast_to(v, (n,)),
                                       _exact_terms(p, environment, dt, ramps))
    size = TILE_EXACT if integrator == "exact" else TILE
    if n <= size or n % size:
        out, traj = batch(p, rules, X0, terms)
    else:
        # Tiles of `size` points, one after another, each through the whole time loop: the
        # state and the step's temporaries stay in cache (per point the same arithmetic).
        def split(tree, pre):  # the varying leaves, as (tiles, size)
            return {k: v.reshape((n // size, size)) for k, v in tree.as_dict().items()
                    if pre + k in varying}

        def tile(args):
            pk, rk, x, tm = args
            return batch(type(p)(**{**p.as_dict(), **pk}),
                         type(rules)(**{**rules.as_dict(), **rk}), x, tm)

        out, traj = jax.lax.map(tile, (split(p, "p."), split(rules, "r."),
                                       X0.reshape((n // size, size) + X0.shape[1:]),
                                       jax.tree_util.tree_map(
                                           lambda v: v.reshape((n // size, size)), terms)))
        out, traj = jax.tree_util.tree_map(lambda v: v.reshape((n,) + v.shape[2:]), (out, traj))
    return (out, traj) if trajectory else (out, None)


#: Points per tile inside one kernel call (:func:`_simulate_batch_impl`): measured on
#: the 2-core machine, 2048-point tiles ran the exact map ~1.15x and RK4 ~1.4x faster per
#: core than 16384 points at once.
TILE = 2048
#: The exact map's tile (:func:`_exact_run`): the rows a step reads (G, c, the state, the
#: peak: about 30 rows of 1 KiB) of 128 points stay in the first-level data cache. Measured
#: on the 2-core machine (one core, 4096 points x 1000 steps, one sample kept per 1000
#: steps): 2.0-2.2e8 point-steps/s at 128 points, 1.8-1.9e8 at 256, 1.2-1.5e8 at 512-2048
#: (rows a multiple of 4 KiB apart share cache sets; padded to break that, still ~1.4e8).
TILE_EXACT = 128


@functools.cache
def _batch_kernel():
    # Only the simulator's own kernel (and the analysis kernels) use the classic emitter.
    return jax.jit(_simulate_batch_impl, static_argnames=_STATIC,
                   compiler_options=cpu_compiler_options())


def _simulate_batch(p, rules, X0, **static):
    # From the stored executable where there is one (hrcmap._aot): no tracing, lowering
    # or compile-options probe in a new process.
    return kernel_call(_batch_kernel, "simulate", p, rules, X0,
                       trace_globals=(TILE, TILE_EXACT), **static)


def _default_decimate(n_steps: int, target: int = 200) -> int:
    """Largest divisor of n_steps giving at least `target` stored samples (or every step)."""
    if n_steps <= target:
        return 1
    best = 1
    for d in range(1, n_steps // target + 1):
        if n_steps % d == 0:
            best = d
    return best


@float64
def simulate(p: CoupledParams, rules: SwitchRules | None = None, *, duration: float,
             dt: float, environment: str = "none", integrator: str = "auto",
             switched: bool = False, decimate: int | None = None, trajectory: bool = False,
             X0=None, chunk: int = 16384):
    """Simulate a batch of points of the coupled model from X0 (default rest at 0).

    **Arguments:**

    - `p`: :class:`CoupledParams` with scalar or broadcastable array leaves. A leaf that is
      a scalar or a broadcast view (``np.broadcast_to``, stride 0) is shared by every point
      and read once, not per point.
    - `rules`: :class:`SwitchRules` (only used with ``switched=True``; defaults otherwise);
      also carries ``diverge_bound``.
    - `duration`, `dt`: span and fixed step in seconds; `duration` must be whole steps.
    - `environment`: ``"none"``, ``"spring"`` or ``"wall"`` (model.md §1.4).
    - `integrator`: ``"auto"``, ``"exact"`` (linear, unswitched only) or ``"rk4"``.
    - `switched`: run the supervisor of model.md §1.5 (theta from the rules, not K_Rp/K_Rf).
    - `decimate`: steps between stored samples (must divide the step count); default keeps
      at least 200 samples. Divergence is checked, and the trajectory stored, per sample.
    - `trajectory`: also return the stored samples.
    - `X0`: initial state [x_R, x_H, v_R, v_H], broadcastable to the batch.
    - `chunk`: points per kernel call; memory is bounded by it, not by the batch (the
      last chunk is padded so that one compiled kernel serves every call). A call of more
      than one tile (:data:`TILE`, :data:`TILE_EXACT` for the exact map) is rounded up to
      whole tiles, a smaller one to a power of two up to :data:`TILE_EXACT` points and to
      a multiple of it beyond, padded the same way.

    **Returns:** ``(outputs, trajectory)``: dicts of numpy arrays; outputs keyed as
    :data:`SIM_VARIABLES` with the batch shape, trajectory (or None) keyed as
    :data:`TRAJECTORY_VARIABLES` with shape batch + (samples,) and a ``"t"`` entry.
    """
    check_environment(environment)
    if integrator not in INTEGRATORS:
        raise InputError("simulate.integrator", f"unknown integrator '{integrator}'; choose "
                                                f"one of {', '.join(INTEGRATORS)}")
    linear = environment != "wall" and not switched
    if integrator == "auto":
        integrator = "exact" if linear else "rk4"
    if integrator == "exact" and not linear:
        raise InputError("simulate.integrator", "'exact' needs a linear unswitched model; use "
                                                "'rk4' with a wall or with switching")
    n_steps = step_count(float(duration), float(dt))
    if decimate is None:
        decimate = _default_decimate(n_steps)
    if decimate < 1 or n_steps % decimate:
        raise InputError("simulate.decimate", f"must be a positive divisor of the step count "
                                              f"{n_steps}")
    rules = SwitchRules.create() if rules is None else rules
    leaves = {**{f"p.{k}": v for k, v in p.as_dict().items()},
              **{f"r.{k}": v for k, v in rules.as_dict().items()}}
    leaves = {k: np.asarray(v, dtype=np.float64) for k, v in leaves.items()}
    X0 = np.zeros(4) if X0 is None else np.asarray(X0, dtype=np.float64)
    shape = np.broadcast_shapes(*(v.shape for v in leaves.values()), X0.shape[:-1])
    n = int(np.prod(shape))
    # A leaf is shared by all points when it is a scalar or a broadcast view (stride 0:
    # how the sweeps pass fixed values); those go to the kernel as scalars.
    varying = frozenset(k for k, v in leaves.items() if v.size > 1 and any(v.strides))
    flat = {k: (np.broadcast_to(v, shape).reshape(n) if k in varying else v.reshape(-1)[0])
            for k, v in leaves.items()}
    X0f = np.broadcast_to(X0, shape + (4,)).reshape(n, 4)
    ramps = bool(np.any(flat["p.v_Rr"] != 0) or np.any(flat["p.v_Hr"] != 0))
    # Rules that no point switches on are compiled out (static, like `ramps`).
    enabled = tuple(bool(np.any(flat[f"r.{k}"] > 0)) for k in
                    ("workspace_on", "task_on", "force_req_on", "safety_on"))
    if chunk < 1:
        raise InputError("simulate.chunk", "must be at least 1")
    size = min(int(chunk), n)
    # More than one tile runs tiled only as a whole number of tiles (_simulate_batch_impl);
    # otherwise the batch runs at once, out of cache: measured on one core of the 2-core
    # machine, 8127 points ran the exact map 1.8x and RK4 1.3x slower than 8192. So the
    # kernel's size is rounded up to whole tiles, padded as the last chunk is; and a
    # batch of at most a tile to a few sizes (each size is a compiled program, ~1.5 s:
    # grids of nearby sizes then share one from JAX's persistent cache).
    tile = TILE_EXACT if integrator == "exact" else TILE
    step = tile if size > tile else min(TILE_EXACT, 1 << (size - 1).bit_length())
    size = -(-size // step) * step
    static = dict(environment=environment, integrator=integrator, switched=bool(switched),
                  dt=float(dt), n_steps=n_steps, decimate=int(decimate),
                  trajectory=bool(trajectory), ramps=ramps, enabled=enabled, varying=varying)
    outs, trajs, running = [], [], None

    def collect(m, res):
        o, tj = res
        outs.append({k: np.asarray(v)[:m] for k, v in o.items()})
        if tj is not None:
            trajs.append({k: np.asarray(v)[:m] for k, v in tj.items()})

    for lo in range(0, n, size):
        m = min(size, n - lo)
        # The last chunk is padded so that one compiled kernel serves every call.
        sel = slice(lo, lo + size) if m == size else np.minimum(np.arange(lo, lo + size), n - 1)
        pb = CoupledParams(**{k[2:]: v[sel] if k in varying else v for k, v in flat.items()
                              if k.startswith("p.")})
        rb = SwitchRules(**{k[2:]: v[sel] if k in varying else v for k, v in flat.items()
                            if k.startswith("r.")})
        res = _simulate_batch(pb, rb, X0f[sel], **static)
        if running is not None:  # dispatch is asynchronous: collect the previous chunk now
            collect(*running)
        running = (m, res)
    collect(*running)
    out = {k: np.concatenate([o[k] for o in outs]).reshape(shape) for k in outs[0]}
    traj = None
    if trajectory:
        samples = n_steps // decimate
        traj = {k: np.concatenate([t[k] for t in trajs]).reshape(shape + (samples,))
                for k in trajs[0]}
        traj["t"] = np.arange(1, samples + 1) * decimate * float(dt)
    return out, traj
