"""The mode-switching supervisor and the fuzzy ramp (model.md §1.5, Z23 section 3).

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

F_s = F + F_E is what the robot's force sensor measures (model.md §1.4).

Fuzzy switch: on every change theta ramps linearly from its current value to the new
mode's angle over ``T_switch`` (model.md §1.5); a change during a ramp starts from where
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
    return jnp.where(mode == 1, rules.theta_I, jnp.where(
        mode == 2, rules.theta_II, jnp.where(mode == 3, rules.theta_III, rules.theta_IV)))


def initial_state(rules: SwitchRules) -> SupervisorState:
    # Everything is float64, the mode too (1.0-4.0): mixed int/bool/float lanes cost XLA
    # conversions on every step of every point.
    mode = jnp.asarray(rules.mode0, dtype=jnp.float64) + 0.0 * rules.theta_I
    th = mode_angle(rules, mode)
    zero = jnp.zeros_like(th)
    return (mode, th, th, zero, zero + 1.0, zero, zero, zero)


def theta_at(state: SupervisorState, t, rules: SwitchRules):
    """theta(t) = theta_from + clip((t - t_s)/T, 0, 1) (theta_to - theta_from) (model.md §1.5)."""
    _, th0, th1, ts, *_ = state
    # 1/T, with a hard switch (T = 0) as an instant ramp: frac = 1 for any t > t_s (and
    # supervise() itself returns the new angle at t = t_s). No division per step.
    inv_T = jnp.where(rules.T_switch > 0, 1.0 / jnp.where(rules.T_switch > 0, rules.T_switch,
                                                           1.0), 1e300)
    frac = jnp.clip((t - ts) * inv_T, 0.0, 1.0)
    return th0 + frac * (th1 - th0)


def reference(state: SupervisorState, t, x_Rr0, v_Rr, rules: SwitchRules):
    """Robot reference x_Rr(t): the ramp, a latched hold, or clipped to the workspace."""
    mode, *_, hold_on, hold_x, _ = state
    x = jnp.where(hold_on > 0, hold_x, x_Rr0 + v_Rr * t)
    lim = rules.x_ws1
    clip = (rules.workspace_on > 0) & (mode == 1)
    return jnp.where(clip, jnp.clip(x, -lim, lim), x)


def supervise(state: SupervisorState, t, x_R, F_s, F_E, rules: SwitchRules,
              enabled=(True, True, True, True)):
    """One supervisor decision at time t from the measured x_R, F_s = F + F_E and F_E.

    `enabled` (static: workspace, task, force requirement, safety) leaves out rules that
    no point of the batch switches on; the per-point ``*_on`` flags still apply.

    **Returns:** ``(state, theta)``: the new state and theta(t) under it (a change starts
    its ramp from the current angle; a hard switch, T_switch = 0, jumps to the new one).
    """
    mode, th0, th1, ts, armed, hold_on, hold_x, switches = state
    absF, ax = jnp.abs(F_s), jnp.abs(x_R)
    new = mode
    # Workspace limit (modes II-IV), thresholds lowered by ws_hyst for the level held.
    ws_on, task_on, force_on, safety_on = enabled
    if ws_on:
        h = rules.ws_hyst
        want = jnp.where(ax >= rules.x_ws2 - h * (new >= 4), 4.0,
                         jnp.where(ax >= rules.x_ws1 - h * (new >= 3), 3.0, 2.0))
        new = jnp.where((rules.workspace_on > 0) & (new != 1), want, new)
    if task_on:  # contact in drag-and-drop -> positive impedance
        new = jnp.where((rules.task_on > 0) & (new == 2) & (jnp.abs(F_E) > rules.F_contact),
                        3.0, new)
    if force_on:  # Mode IV until |F_s| reaches F_req
        reached = (rules.force_req_on > 0) & (new == 4) & (absF >= rules.F_req)
        new = jnp.where(reached, rules.force_req_target, new)
        hold_now = reached & (rules.force_req_target == 1)
        hold_x = jnp.where(hold_now, x_R, hold_x)
        hold_on = jnp.where(hold_now, 1.0, hold_on)
    if safety_on:  # soften one step on a rising crossing of F_safe; re-arm below F_safe - h
        fire = (rules.safety_on > 0) & (armed > 0) & (absF > rules.F_safe)
        new = jnp.where(fire, jnp.where((new == 4) | (new == 1), 3.0, 2.0), new)
        armed = jnp.where(fire, 0.0, jnp.where(absF < rules.F_safe - rules.safety_hyst, 1.0,
                                               armed))
    # A change starts a ramp from the current angle (continuous theta).
    changed = new != mode
    th_now = theta_at(state, t, rules)
    th0 = jnp.where(changed, th_now, th0)
    th1 = jnp.where(changed, mode_angle(rules, new), th1)
    ts = jnp.where(changed, t, ts)
    if force_on:
        hold_on = jnp.where(changed & (new != 1), 0.0, hold_on)
    th_out = jnp.where(changed & ~(rules.T_switch > 0), th1, th_now)
    return (new, th0, th1, ts, armed, hold_on, hold_x, switches + changed), th_out
