"""The mode-switching supervisor and the fuzzy ramp (design.md 1.5, Z23 section 3).

The supervisor is a sampled-data controller: it reads the sensor at the start of every
integration step, may change the target mode, and holds its decision over the step. All
rules are data (:class:`~hrcmap.sim.SwitchRules`), so a sweep can vary thresholds,
hysteresis and the ramp duration. Rules are applied in a fixed order each step, the last
one having the final say: workspace limit, task requirement, force requirement, safety.

- **workspace limit** (modes II-IV): |x_R| >= x_ws1 selects III, |x_R| >= x_ws2 selects IV,
  each threshold lowered by ``ws_hyst`` for staying in the level already held (hysteresis);
  below both, II. In Mode I the reference is clipped to +-x_ws1 ("stays on the boundary").
- **task requirement**: in Mode II, environment contact |F_E| > F_contact selects III.
- **force requirement**: in Mode IV, |F_s| >= F_req selects ``force_req_target``; with
  target I the reference latches to the current x_R (the robot holds where it got to).
- **safety**: on a rising crossing |F_s| > F_safe the robot softens one step
  (IV -> III, I -> III, III -> II); the rule re-arms once |F_s| < F_safe - safety_hyst.

F_s = F + F_E is what the robot's force sensor measures (design.md 1.4).

Fuzzy switch: on every change theta ramps linearly from its current value to the new
mode's angle over ``T_switch`` (design.md 1.5); a change during a ramp starts from where
the ramp is, so theta(t) is continuous. ``T_switch = 0`` is a hard switch.
"""

from __future__ import annotations

import jax.numpy as jnp

from ._params import SwitchRules

__all__ = ["SupervisorState", "initial_state", "theta_at", "supervise", "mode_angle"]

# Supervisor state: a tuple of scalars so it vmaps and scans without a pytree class.
#   (mode, theta_from, theta_to, t_start, armed_safety, hold_on, hold_x, switches)
SupervisorState = tuple


def mode_angle(rules: SwitchRules, mode):
    """The theta_mod a rule set assigns to a mode (1-4)."""
    return jnp.select([mode == 1, mode == 2, mode == 3],
                      [rules.theta_I, rules.theta_II, rules.theta_III], rules.theta_IV)


def initial_state(rules: SwitchRules) -> SupervisorState:
    mode = jnp.asarray(rules.mode0).astype(jnp.int32)
    th = mode_angle(rules, mode)
    zero = jnp.zeros_like(th)
    return (mode, th, th, zero, jnp.ones_like(th, dtype=bool), jnp.zeros_like(th, dtype=bool),
            zero, jnp.zeros_like(mode))


def theta_at(state: SupervisorState, t, rules: SwitchRules):
    """theta(t) = theta_from + clip((t - t_s)/T, 0, 1) (theta_to - theta_from) (design 1.5)."""
    _, th0, th1, ts, *_ = state
    T = rules.T_switch
    frac = jnp.where(T > 0, jnp.clip((t - ts) / jnp.where(T > 0, T, 1.0), 0.0, 1.0), 1.0)
    return th0 + frac * (th1 - th0)


def reference(state: SupervisorState, t, x_Rr0, v_Rr, rules: SwitchRules):
    """Robot reference x_Rr(t): the ramp, a latched hold, or clipped to the workspace."""
    mode, *_, hold_on, hold_x, _ = state
    x = jnp.where(hold_on, hold_x, x_Rr0 + v_Rr * t)
    lim = rules.x_ws1
    clip = (rules.workspace_on > 0) & (mode == 1)
    return jnp.where(clip, jnp.clip(x, -lim, lim), x)


def supervise(state: SupervisorState, t, x_R, F_s, F_E, rules: SwitchRules) -> SupervisorState:
    """One supervisor decision at time t from the measured x_R, F_s = F + F_E and F_E."""
    mode, th0, th1, ts, armed, hold_on, hold_x, switches = state
    absF, ax = jnp.abs(F_s), jnp.abs(x_R)
    new = mode
    # Workspace limit (modes II-IV), thresholds lowered by ws_hyst for the level held.
    level = jnp.select([new == 4, new == 3], [2, 1], 0)
    h = rules.ws_hyst
    want = jnp.where(ax >= rules.x_ws2 - h * (level >= 2), 2,
                     jnp.where(ax >= rules.x_ws1 - h * (level >= 1), 1, 0))
    ws_mode = jnp.select([want == 2, want == 1], [4, 3], 2)
    new = jnp.where((rules.workspace_on > 0) & (new != 1), ws_mode, new)
    # Task requirement: contact in drag-and-drop -> positive impedance.
    new = jnp.where((rules.task_on > 0) & (new == 2) & (jnp.abs(F_E) > rules.F_contact), 3, new)
    # Force requirement: Mode IV until |F_s| reaches F_req.
    reached = (rules.force_req_on > 0) & (new == 4) & (absF >= rules.F_req)
    target = jnp.asarray(rules.force_req_target).astype(jnp.int32)
    new = jnp.where(reached, target, new)
    hold_now = reached & (target == 1)
    hold_x = jnp.where(hold_now, x_R, hold_x)
    hold_on = hold_on | hold_now
    # Safety: soften one step on a rising crossing of F_safe; re-arm below F_safe - hyst.
    fire = (rules.safety_on > 0) & armed & (absF > rules.F_safe)
    softer = jnp.select([new == 4, new == 1, new == 3], [3, 3, 2], 2)
    new = jnp.where(fire, softer, new)
    armed = jnp.where(fire, False, armed | (absF < rules.F_safe - rules.safety_hyst))
    # A change starts a ramp from the current angle (continuous theta).
    changed = new != mode
    th_now = theta_at(state, t, rules)
    th0 = jnp.where(changed, th_now, th0)
    th1 = jnp.where(changed, mode_angle(rules, new), th1)
    ts = jnp.where(changed, t, ts)
    hold_on = hold_on & ~(changed & (new != 1))
    return (new.astype(mode.dtype), th0, th1, ts, armed, hold_on, hold_x,
            switches + changed.astype(switches.dtype))
