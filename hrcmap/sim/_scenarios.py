"""Built-in simulation scenarios: the step response and the paper's Figs. 6-9 (Z23 s. 4).

A scenario is data: parameter values that override the registry's defaults (explicit
values in a config's ``[model]`` table override the scenario's), whether the switching
supervisor runs, and the environment it needs. The paper gives no numbers for these
runs; the values below are hrcmap's, chosen so that each run shows what the paper's
figure shows, and are stated in each docstring line.
"""

from __future__ import annotations

import dataclasses
import math

__all__ = ["Scenario", "SCENARIOS"]


@dataclasses.dataclass(frozen=True)
class Scenario:
    name: str
    doc: str
    values: dict
    switched: bool = False
    environment: str | None = None
    duration: float = 10.0


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in [
        Scenario("step", "rest at X = 0, x_Rr and x_Hr held constant from t = 0", {}),
        Scenario(
            "fig6_safety",
            "Z23 Fig. 6: x_Rr grows at 0.05 m/s in Mode IV (theta = 1.75) against a still "
            "hand (x_Hr = 0); each rising crossing of F_safe = 0.5 N (re-armed 0.05 N below) "
            "walks the safety rule one step, IV -> III -> II",
            {"mode0": 4, "safety_on": 1, "F_safe": 0.5, "safety_hyst": 0.05, "x_Rr": 0.0,
             "v_Rr": 0.05, "x_Hr": 0.0, "theta_IV": 1.75, "theta_III": math.pi / 4,
             "theta_II": 0.0},
            switched=True, duration=30.0,
        ),
        Scenario(
            "fig7_workspace",
            "Z23 Fig. 7: drag-and-drop (Mode II) while the hand's intent x_Hr moves out at "
            "0.02 m/s; the workspace rule switches II -> III at |x_R| = 0.1 m and III -> IV at "
            "0.15 m, and the robot chatters between IV and III (hard switch, no hysteresis)",
            {"mode0": 2, "workspace_on": 1, "x_ws1": 0.1, "x_ws2": 0.15, "ws_hyst": 0.0,
             "x_Hr": 0.0, "v_Hr": -0.02, "x_Rr": 0.0, "T_switch": 0.0},
            switched=True, duration=20.0,
        ),
        Scenario(
            "fig8_fuzzy",
            "Z23 Fig. 8: Fig. 7 with the fuzzy switch, T_switch = 0.5 s (sweep T_switch to "
            "compare durations)",
            {"mode0": 2, "workspace_on": 1, "x_ws1": 0.1, "x_ws2": 0.15, "ws_hyst": 0.0,
             "x_Hr": 0.0, "v_Hr": -0.02, "x_Rr": 0.0, "T_switch": 0.5},
            switched=True, duration=20.0,
        ),
        Scenario(
            "fig9_peg",
            "Z23 Fig. 9: peg-in-hole; the hand drags the peg in Mode II towards a unilateral "
            "constraint at x_Er = 0.1 m (K_RE = 500 N/m, D_RE = 5 N s/m); contact "
            "(|F_E| > 0.1 N) switches to Mode III, which complies with the constraint",
            {"mode0": 2, "task_on": 1, "F_contact": 0.1, "x_Hr": 0.0, "v_Hr": -0.02,
             "x_Rr": 0.0, "K_RE": 500.0, "D_RE": 5.0, "x_Er": 0.1, "T_switch": 0.2},
            switched=True, environment="wall", duration=15.0,
        ),
    ]
}
