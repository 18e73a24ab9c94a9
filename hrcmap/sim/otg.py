"""The event-controlled online trajectory generator of [J14] (model.md §2).

A force-threshold automaton turns a human's push into a smooth, bounded velocity:

    stop --(|F| >= f_th_up)--> rise --(t - t0 >= eps_r)--> cruise
      ^                          |                            |
      |                   (|F| < f_th_down)            (|F| < f_th_down)
      |                          v                            v
      +-----(t - t0 >= eps_f)-- fall <------------------------+

The speed follows the quintic (minimum-jerk) profile of model.md §2,

    V_p(t) = V_i + (V_f - V_i) q(s),   q(s) = 10 s^3 - 15 s^4 + 6 s^5,   s = (t - t0)/T,

with ``(V_i, V_f, T) = (0, V0, eps_r)`` in rise and ``(V_start, 0, eps_f)`` in fall, 0 in
stop and V0 in cruise. The velocity is V_p times the unit vector of the force, so it stays
collinear with the push (theta_h = atan2(F_y, F_x)); the position is its explicit-Euler
integral and the acceleration its backward difference, as in [J14].

Choices that are ours (the paper is silent; model.md §2.1–2.2 lists them too):

- **Hysteresis.** Two thresholds on |F|: rise starts at |F| >= ``f_th_up``, fall at
  |F| < ``f_th_down`` <= ``f_th_up``. With ``f_th_down == f_th_up`` this is the paper's
  single-threshold automaton. The paper lists +4.475 N and -4.45 N; we read them as the
  thresholds of a push in the positive and in the negative direction of its 1-D test
  (almost equal magnitudes) and default both of ours to 4.475 N on |F|.
- **Fall from a partial rise** starts from the speed the rise has reached (velocity is
  continuous; the acceleration jumps) and still lasts ``eps_f``.
- **Fixed cycle.** A push during fall is ignored until the fall has ended; stop is
  level-triggered, so a push that is still above ``f_th_up`` when the fall ends starts a new
  rise at the next sample. At most one transition happens per sample.
- **Direction** follows the force while the automaton is in rise or cruise and is frozen
  at its last value in fall and stop (the force is then below threshold and its
  direction is mostly noise). Before any push it is +x.
- **Time is discrete**: samples t_k = k dt, the force is read at t_k, the transition is
  taken at t_k and the output at t_k already belongs to the new phase. A ramp is over at
  the first sample with t - t0 >= T (its speed is then exactly V_f).
- **Noise** in the chatter sweep is white, Gaussian, per sample, with the same standard
  deviation on both force components (an isotropic 2-D sensor).

Everything numeric is JAX, float64 (public entry points are wrapped with
:func:`hrcmap._x64.float64`), ``jax.lax.scan`` over time and ``jax.vmap`` over batches of
force signals and parameter sets.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from .._x64 import float64

__all__ = [
    "PHASES",
    "STOP",
    "RISE",
    "CRUISE",
    "FALL",
    "OTGParams",
    "validate_params",
    "quintic",
    "quintic_ds",
    "quintic_ds2",
    "velocity_profile",
    "profile_extrema",
    "sine_force",
    "as_force_2d",
    "MAX_FORCE",
    "MAX_SEED",
    "run",
    "simulate",
    "count_transitions",
    "transition_times",
    "chatter",
]

#: Phase names in the order of their integer codes.
PHASES = ("stop", "rise", "cruise", "fall")
STOP, RISE, CRUISE, FALL = 0, 1, 2, 3


class OTGParams(NamedTuple):
    """Parameters of the automaton (a pytree: leaves may be scalars or (B,) arrays).

    **Arguments:**

    - `f_th_up`: rise threshold on |F| [N] (paper: 4.475 N).
    - `f_th_down`: fall threshold on |F| [N], <= `f_th_up`; the hysteresis width is
      `f_th_up - f_th_down` (paper: no hysteresis).
    - `eps_r`: rise duration [s] (paper: 0.6 s).
    - `eps_f`: fall duration [s] (paper: 0.3 s).
    - `V0`: cruise speed [m/s, or rad/s for the penducobot's joint] (the paper gives no
      value; 0.2 is ours).
    """

    f_th_up: float = 4.475
    f_th_down: float = 4.475
    eps_r: float = 0.6
    eps_f: float = 0.3
    V0: float = 0.2


def validate_params(params: OTGParams, dt: float | None = None, prefix: str = "otg") -> OTGParams:
    """Check `params` (scalars or arrays) and return them as float64 numpy leaves.

    **Arguments:** `params` (:class:`OTGParams`), `dt` (sample time, checked when given),
    `prefix` (the field-name prefix in error messages, ``"otg"``).

    **Raises:** :class:`hrcmap.InputError` naming the field: a fall threshold above the
    rise threshold, a negative threshold, non-positive durations or cruise speed, a
    non-positive time step, or non-finite values.
    """
    leaves = {}
    for name, value in params._asdict().items():
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(f"{prefix}.{name}", f"must be a number, got {value!r}") from None
        if not np.all(np.isfinite(arr)):
            raise InputError(f"{prefix}.{name}", "must be finite")
        leaves[name] = arr
    if np.any(leaves["f_th_down"] < 0):
        raise InputError(f"{prefix}.f_th_down", "thresholds must be >= 0")
    if np.any(leaves["f_th_down"] > leaves["f_th_up"]):
        raise InputError(f"{prefix}.f_th_down",
                         "the fall threshold must not exceed the rise threshold f_th_up "
                         "(the hysteresis width f_th_up - f_th_down must be >= 0)")
    for name in ("eps_r", "eps_f", "V0"):
        if np.any(leaves[name] <= 0):
            raise InputError(f"{prefix}.{name}", "must be > 0")
    if dt is not None and not (np.isfinite(dt) and dt > 0):
        raise InputError(f"{prefix}.dt", f"the time step must be > 0, got {dt!r}")
    return OTGParams(**leaves)


# --------------------------------------------------------------------------- profile


def quintic(s):
    """q(s) = 10 s^3 - 15 s^4 + 6 s^5 on `s` clipped to [0, 1] (model.md §2).

    q(0) = 0, q(1) = 1 and q', q'' vanish at both ends (zero velocity change rate and zero
    jerk-free start/end of the speed's derivative).
    """
    s = jnp.clip(s, 0.0, 1.0)
    return s**3 * (10.0 + s * (-15.0 + 6.0 * s))


def quintic_ds(s):
    """dq/ds = 30 s^2 (1 - s)^2 at `s` (0 outside [0, 1]); its maximum is 15/8 at s = 1/2."""
    inside = (s >= 0.0) & (s <= 1.0)
    return jnp.where(inside, 30.0 * s**2 * (1.0 - s) ** 2, 0.0)


def quintic_ds2(s):
    """d^2q/ds^2 = 60 s (1 - s)(1 - 2 s) (0 outside [0, 1]); max |.| = 10/sqrt(3)."""
    inside = (s >= 0.0) & (s <= 1.0)
    return jnp.where(inside, 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s), 0.0)


def velocity_profile(t, t0, T, V_i, V_f):
    """Speed and its time derivative of one ramp, V_i + (V_f - V_i) q((t - t0)/T).

    **Arguments:** `t` (time), `t0` (start of the ramp), `T` (its duration), `V_i`
    (initial speed), `V_f` (final speed).

    **Returns:** ``(V, dV/dt)``; before t0 the speed is V_i, after t0 + T it is V_f.
    """
    s = (t - t0) / T
    dv = V_f - V_i
    return V_i + dv * quintic(s), dv * quintic_ds(s) / T


def profile_extrema(delta_v, T):
    """Closed-form extrema of one quintic ramp of speed change `delta_v` over `T`.

    With V = dv q(s): acceleration dV/dt = dv q'(s)/T, maximal at s = 1/2 where
    q' = 30/16; jerk d^2V/dt^2 = dv q''(s)/T^2 with q'' = 60 s(1-s)(1-2s), extremal where
    q''' = 60 - 360 s + 360 s^2 = 0, i.e. s = 1/2 -+ sqrt(3)/6, where s(1-s) = 1/6 and
    |1-2s| = 1/sqrt(3), so |q''|max = 10/sqrt(3); snap d^3V/dt^3 = dv q'''/T^3 is
    largest at the ends, |q'''(0)| = |q'''(1)| = 60.

    **Returns:** dict with ``acc_max = 15/8 |dv|/T``, ``jerk_max = 10/sqrt(3) |dv|/T^2``,
    ``jerk_s`` (the two s of the jerk extrema), ``snap_max = 60 |dv|/T^3``.
    """
    dv = abs(float(delta_v))
    T = float(T)
    r3 = math.sqrt(3.0)
    return {
        "acc_max": 15.0 / 8.0 * dv / T,
        "jerk_max": 10.0 / r3 * dv / T**2,
        "jerk_s": (0.5 - r3 / 6.0, 0.5 + r3 / 6.0),
        "snap_max": 60.0 * dv / T**3,
    }


# --------------------------------------------------------------------------- forces


def sine_force(duration: float = 20.0, dt: float = 1e-3, amplitude: float = 10.0,
               period: float = 10.0, direction_deg: float = 0.0):
    """A sine push F(t) = A sin(2 pi t / P) along a fixed direction, sampled at k dt.

    The test push of [J14] is a sine; the paper gives neither amplitude nor period, so
    10 N and 10 s (two pushes per period, one each way, well above the 4.475 N
    threshold) are ours.

    **Arguments:** `duration` [s], `dt` sample time [s], `amplitude` A [N], `period`
    P [s], `direction_deg` direction of the push in the plane [deg].

    **Returns:** ``(t, F)`` with shapes (n,) and (n, 2), n = round(duration/dt) + 1.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise InputError("force.dt", f"the time step must be > 0, got {dt!r}")
    if not (np.isfinite(duration) and duration > 0):
        raise InputError("force.duration", f"must be > 0, got {duration!r}")
    if not (np.isfinite(period) and period > 0):
        raise InputError("force.period", f"must be > 0, got {period!r}")
    if not (np.isfinite(amplitude) and abs(amplitude) <= MAX_FORCE):
        raise InputError("force.amplitude", f"must be finite and at most {MAX_FORCE:g} N in "
                                            f"size (|F| stays representable), got {amplitude!r}")
    if not np.isfinite(direction_deg):
        raise InputError("force.direction_deg", f"must be finite, got {direction_deg!r}")
    n = int(round(duration / dt)) + 1
    if n < 2:
        raise InputError("force.dt", f"{dt!r} s leaves no step in the duration {duration!r} s; "
                                     "choose dt <= duration")
    t = np.arange(n) * dt
    mag = amplitude * np.sin(2.0 * np.pi * t / period)
    ang = np.deg2rad(direction_deg)
    return t, np.stack([mag * np.cos(ang), mag * np.sin(ang)], axis=-1)


#: Largest force component accepted [N]: beyond it F_x^2 + F_y^2 overflows to inf and |F|
#: with it (a push of 1e300 N would read as infinite and move nothing).
MAX_FORCE = 1e150


def as_force_2d(force) -> np.ndarray:
    """`force` samples as float64 (..., n, 2): a 1-D signal (n,) or (B, n) becomes (F, 0).

    A last axis of length 2 is read as (F_x, F_y).

    **Arguments:** `force`: array-like of shape (n,), (n, 2), (B, n) or (B, n, 2) [N].

    **Returns:** float64 array (n, 2) or (B, n, 2). **Raises:** InputError naming
    ``force`` on non-numbers, a bad shape, non-finite samples or a component beyond
    :data:`MAX_FORCE` (its |F| would not be representable).
    """
    try:
        F = np.asarray(force, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("force", "force samples must be numbers") from None
    if F.ndim == 0:
        raise InputError("force", "a force signal needs at least one sample")
    if F.shape[-1] != 2 or F.ndim == 1:
        F = np.stack([F, np.zeros_like(F)], axis=-1)
    if F.ndim not in (2, 3) or F.shape[-2] < 1:
        raise InputError("force", f"expected shape (n,), (n, 2), (B, n) or (B, n, 2), "
                                  f"got {np.shape(force)}")
    if not np.all(np.isfinite(F)):
        raise InputError("force", "force samples must be finite")
    big = np.abs(F) > MAX_FORCE
    if big.any():
        k = np.unravel_index(np.argmax(big), F.shape)
        raise InputError("force", f"force sample {k[:-1]} = {F[k]:g} N is beyond "
                                  f"{MAX_FORCE:g} N: its magnitude |F| is not representable")
    return F


# --------------------------------------------------------------------------- automaton


class _State(NamedTuple):
    phase: jax.Array  # int32 code
    k0: jax.Array  # int32 sample index at which the current phase began
    v_start: jax.Array  # speed at the start of the current ramp (fall)
    direction: jax.Array  # (2,) unit vector of the velocity
    pos: jax.Array  # (2,) position at the current sample
    vel: jax.Array  # (2,) velocity at the previous sample (for the backward difference)


def _init_state(p0):
    z = jnp.zeros((), dtype=jnp.int32)
    return _State(z, z, jnp.zeros(()), jnp.array([1.0, 0.0]), jnp.asarray(p0, dtype=float),
                  jnp.zeros(2))


def _n_steps(T, dt):
    # Samples a ramp lasts: first k with k dt >= T. The tiny slack keeps 0.6/1e-3 = 600
    # from rounding to 601.
    return jnp.ceil(T / dt - 1e-9)


def _step(state: _State, k, F, prm: OTGParams, dt):
    """One sample of the automaton. Pure; returns ``(new_state, outputs)``."""
    fmag = jnp.sqrt(F[0] ** 2 + F[1] ** 2)
    n = (k - state.k0).astype(F.dtype)  # samples since the phase began
    up = fmag >= prm.f_th_up
    down = fmag < prm.f_th_down
    rise_done = n >= _n_steps(prm.eps_r, dt)
    fall_done = n >= _n_steps(prm.eps_f, dt)
    rise_speed = prm.V0 * quintic(n * dt / prm.eps_r)

    ph = state.phase
    new_phase = jnp.select(
        [(ph == STOP) & up, (ph == RISE) & down, (ph == RISE) & rise_done,
         (ph == CRUISE) & down, (ph == FALL) & fall_done],
        [RISE, FALL, CRUISE, FALL, STOP],
        default=ph,
    ).astype(jnp.int32)
    changed = new_phase != ph
    k0 = jnp.where(changed, k, state.k0).astype(jnp.int32)
    # A fall inherits the speed reached so far: V0 from cruise, the ramp's value from rise.
    v_start = jnp.where(changed & (new_phase == FALL),
                        jnp.where(ph == CRUISE, prm.V0, rise_speed), state.v_start)

    # Speed of the (possibly new) phase at this sample.
    tau = (k - k0).astype(F.dtype) * dt
    s_r = tau / prm.eps_r
    s_f = tau / prm.eps_f
    speed = jnp.select(
        [new_phase == RISE, new_phase == CRUISE, new_phase == FALL],
        [prm.V0 * quintic(s_r), prm.V0, v_start * (1.0 - quintic(s_f))],
        default=0.0,
    )
    speed_dot = jnp.select(
        [new_phase == RISE, new_phase == FALL],
        [prm.V0 * quintic_ds(s_r) / prm.eps_r, -v_start * quintic_ds(s_f) / prm.eps_f],
        default=0.0,
    )
    steer = ((new_phase == RISE) | (new_phase == CRUISE)) & (fmag > 0)
    direction = jnp.where(steer, F / jnp.where(fmag > 0, fmag, 1.0), state.direction)

    vel = speed * direction
    acc = (vel - state.vel) / dt
    out = {
        "phase": new_phase,
        "speed": speed,
        "velocity": vel,
        "position": state.pos,
        "acceleration": acc,
        "acceleration_profile": speed_dot * direction,
        "direction": direction,
        "theta_h": jnp.arctan2(direction[1], direction[0]),
    }
    new_state = _State(new_phase, k0, v_start, direction, state.pos + dt * vel, vel)
    return new_state, out


def run(force, prm: OTGParams, dt, p0=(0.0, 0.0)):
    """Pure JAX kernel: the automaton over one force signal (n, 2). Traceable, vmappable.

    **Arguments:** `force` (n, 2) samples, `prm` (:class:`OTGParams` of scalars), `dt`
    sample time, `p0` (2,) initial position. Runs in the caller's precision.

    **Returns:** dict of per-sample arrays (see :func:`simulate`).
    """
    ks = jnp.arange(force.shape[0], dtype=jnp.int32)

    def body(state, xs):
        k, F = xs
        return _step(state, k, F, prm, dt)

    _, out = jax.lax.scan(body, _init_state(p0), (ks, force))
    return out


@jax.jit
def _run_batch(force, prm, dt, p0):
    return jax.vmap(run, in_axes=(0, 0, None, 0))(force, prm, dt, p0)


@float64
def simulate(force, dt: float, params: OTGParams = OTGParams(), p0=None) -> dict:
    """Run the automaton on one force signal or a batch of them, in one call.

    **Arguments:**

    - `force`: samples at t_k = k dt, shape (n,), (n, 2), (B, n) or (B, n, 2); a 1-D
      force acts along +x (negative values push along -x).
    - `dt`: sample time [s].
    - `params`: :class:`OTGParams`; each leaf a scalar or a (B,) array (broadcast against
      the batch, so one signal with B parameter sets works too).
    - `p0`: initial position, (2,) or (B, 2); default the origin.

    **Returns:** dict of numpy float64 arrays, with a leading batch axis iff the input had
    one (or params were arrays): ``t`` (n,), ``phase`` (int, codes of :data:`PHASES`),
    ``speed``, ``velocity`` (.., n, 2), ``position`` (explicit Euler), ``acceleration``
    (backward difference of the velocity, as [J14]), ``acceleration_profile`` (the
    profile's exact derivative along the current direction), ``direction`` (unit vector)
    and ``theta_h`` (its angle, atan2(F_y, F_x) of the last steering force).
    """
    prm = validate_params(params, dt)
    F = as_force_2d(force)
    batched = F.ndim == 3 or any(np.ndim(v) > 0 for v in prm)
    Fb = F if F.ndim == 3 else F[None]
    B = max([Fb.shape[0]] + [np.size(v) for v in prm])
    if Fb.shape[0] not in (1, B):
        raise InputError("force", f"batch of {Fb.shape[0]} signals but {B} parameter sets")
    Fb = np.broadcast_to(Fb, (B,) + Fb.shape[1:])
    try:
        prm_b = OTGParams(*(np.broadcast_to(v, (B,)).astype(np.float64) for v in prm))
    except ValueError:
        raise InputError("otg", "parameter arrays must all have the batch size") from None
    p0b = np.broadcast_to(np.zeros(2) if p0 is None else np.asarray(p0, float), (B, 2))
    out = _run_batch(jnp.asarray(Fb), OTGParams(*map(jnp.asarray, prm_b)), float(dt),
                     jnp.asarray(p0b))
    res = {k: np.asarray(v) for k, v in out.items()}
    res["t"] = np.arange(Fb.shape[1]) * float(dt)
    if not batched:
        res = {k: (v if k == "t" else v[0]) for k, v in res.items()}
    return res


def count_transitions(phase) -> np.ndarray:
    """Number of phase changes along the last axis of a `phase`-code array."""
    ph = np.asarray(phase)
    return np.sum(ph[..., 1:] != ph[..., :-1], axis=-1)


def transition_times(phase, dt: float):
    """The list ``[(t, from_phase, to_phase), ...]`` of one `phase`-code signal (n,)
    sampled every `dt` seconds."""
    ph = np.asarray(phase)
    idx = np.nonzero(ph[1:] != ph[:-1])[0] + 1
    return [(float(i * dt), PHASES[ph[i - 1]], PHASES[ph[i]]) for i in idx]


# --------------------------------------------------------------------------- chatter


class _Stats(NamedTuple):
    n_trans: jax.Array
    n_rise: jax.Array


def _run_stats(clean, noise, sigma, prm, dt):
    """Automaton on clean + sigma * noise, keeping only counts and the final position."""
    ks = jnp.arange(clean.shape[0], dtype=jnp.int32)

    def body(carry, xs):
        state, st = carry
        k, Fc, nz = xs
        new, _ = _step(state, k, Fc + sigma * nz, prm, dt)
        ch = (new.phase != state.phase).astype(jnp.int32)
        rs = (ch == 1) & (new.phase == RISE)
        return (new, _Stats(st.n_trans + ch, st.n_rise + rs.astype(jnp.int32))), None

    z = jnp.zeros((), dtype=jnp.int32)
    (final, st), _ = jax.lax.scan(body, (_init_state(jnp.zeros(2)), _Stats(z, z)),
                                  (ks, clean, noise))
    return st.n_trans, st.n_rise, final.pos


@jax.jit
def _chatter_kernel(clean, noise, sigma, prm, dt):
    # Points (clean signal, sigma, params) x seeds (noise); the noise is shared by all
    # points (common random numbers) so maps are smooth in the swept parameters.
    per_seed = jax.vmap(_run_stats, in_axes=(None, 0, None, None, None))
    noisy = jax.vmap(per_seed, in_axes=(0, None, 0, 0, None))(clean, noise, sigma, prm, dt)
    ref = jax.vmap(_run_stats, in_axes=(0, None, None, 0, None))(
        clean, jnp.zeros_like(noise[0]), 0.0, prm, dt)
    return noisy, ref


def _noise(seed: int, n_seeds: int, n: int):
    # fold_in(seed j) makes seed j's noise independent of how many seeds a batch uses.
    key = jax.random.PRNGKey(seed)
    return jnp.stack([jax.random.normal(jax.random.fold_in(key, j), (n, 2))
                      for j in range(n_seeds)])


@float64
def chatter(clean_force, dt: float, params: OTGParams, noise_std, n_seeds,
            seed: int = 0, max_seeds: int | None = None) -> dict:
    """Spurious mode changes caused by force noise, for a batch of points.

    Each point i runs the automaton on ``clean_force[i] + noise_std[i] * w_j`` for seeds
    j < ``n_seeds[i]`` (w_j white standard normal, 2-D, per sample, from
    ``PRNGKey(seed)`` folded with j) and on the clean force alone; a spurious change is a
    phase transition beyond the clean run's count.

    **Arguments:**

    - `clean_force`: (n,), (n, 2), or a batch (N, n[, 2]) of noise-free signals.
    - `dt`: sample time; `params`: :class:`OTGParams` with scalar or (N,) leaves.
    - `noise_std`: (N,) or scalar standard deviation per component [N].
    - `n_seeds`: (N,) or scalar number of noise realisations per point (>= 1).
    - `seed`: base seed, a whole number in [0, :data:`MAX_SEED`] (the same seed gives the
      same numbers: sweeps resume identically).
    - `max_seeds`: realisations to draw (default ``max(n_seeds)``); seeds beyond a point's
      own count are masked. Fixing it keeps one compiled shape across chunks.

    **Returns:** dict of (N,) float64 arrays: ``transitions_clean``, ``transitions_mean``,
    ``spurious_mean`` (mean over seeds of transitions - transitions_clean),
    ``spurious_max``, ``chatter_fraction`` (share of seeds whose count differs from the
    clean one), ``rises_mean``, ``rises_clean``, ``displacement_error_mean`` (mean
    distance between the noisy and the clean final positions).
    """
    prm = validate_params(params, dt)
    F = as_force_2d(clean_force)
    sizes = [np.size(v) for v in prm] + [np.size(noise_std), np.size(n_seeds)]
    N = max(sizes + [F.shape[0] if F.ndim == 3 else 1])
    Fb = np.broadcast_to(F if F.ndim == 3 else F[None], (N,) + F.shape[-2:])
    sig = np.broadcast_to(np.asarray(noise_std, float), (N,))
    ns = np.broadcast_to(np.asarray(n_seeds, float), (N,))
    if np.any(~np.isfinite(sig)) or np.any(sig < 0):
        raise InputError("otg.noise", "the noise level must be >= 0")
    if np.any(~np.isfinite(ns)) or np.any(np.round(ns) < 1):
        raise InputError("otg.n_seeds", "at least one seed per point is needed")
    ns = np.round(ns).astype(int)
    S = max(int(ns.max()), int(max_seeds or 0))
    prm_b = OTGParams(*(jnp.asarray(np.broadcast_to(v, (N,))) for v in prm))
    noise = _noise(_whole(seed, "otg.seed", 0, MAX_SEED), S, Fb.shape[1])
    (nt, nr, pos), (nt0, nr0, pos0) = _chatter_kernel(jnp.asarray(Fb), noise, jnp.asarray(sig),
                                                      prm_b, float(dt))
    nt, nr, pos = np.asarray(nt, float), np.asarray(nr, float), np.asarray(pos)
    nt0, nr0, pos0 = np.asarray(nt0, float), np.asarray(nr0, float), np.asarray(pos0)
    mask = np.arange(S)[None, :] < ns[:, None]
    w = mask / ns[:, None]
    spur = nt - nt0[:, None]
    disp = np.linalg.norm(pos - pos0[:, None, :], axis=-1)
    return {
        "transitions_clean": nt0,
        "transitions_mean": np.sum(w * nt, axis=1),
        "spurious_mean": np.sum(w * spur, axis=1),
        "spurious_max": np.max(np.where(mask, spur, -np.inf), axis=1),
        "chatter_fraction": np.sum(w * (spur != 0), axis=1),
        "rises_mean": np.sum(w * nr, axis=1),
        "rises_clean": nr0,
        "displacement_error_mean": np.sum(w * disp, axis=1),
    }


#: Largest noise seed (jax.random.PRNGKey takes a 32-bit seed reliably).
MAX_SEED = 2**32 - 1


def _whole(value, field: str, lo: int, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int | float) or value != value \
            or value in (math.inf, -math.inf) or value != round(value) or value < lo \
            or (hi is not None and value > hi):
        rng = f"in [{lo}, {hi}]" if hi is not None else f">= {lo}"
        raise InputError(field, f"must be a whole number {rng}, got {value!r}")
    return int(value)
