"""The coupled robot-human(-environment) impedance model of Z23 (docs/model.md §1).

Exact stability analysis (Routh-Hurwitz on the quartic, :func:`hrcmap.analysis.analyze`),
equilibria, per-point certificates, fixed-step simulation of a scenario (switching
included) and UR5 validation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._errors import InputError, suggest, toml_key
from ..sim._params import (
    ENVIRONMENTS,
    MODEL_FIELDS,
    PARAMETERS,
    POLAR,
    SWITCH_FIELDS,
    CoupledParams,
    SwitchRules,
    resolve_gains,
    validate_values,
)
from ..sim._scenarios import SCENARIOS
from .base import Kind, Output

__all__ = ["Coupled", "SIM_KEYS", "INTEGER_OUTPUTS"]

#: Keys of the coupled kind's ``[simulate]`` table.
SIM_KEYS = ("duration", "dt", "scenario", "integrator", "decimate")
_BOOL = {"stable", "criterion_stable", "eq_exists", "diverged"}
#: Integer outputs and their dtypes (everything else is float64 or bool).
INTEGER_OUTPUTS = {"mode": "int8", "boundary": "int8", "instability": "int8",
                   "switches": "int32"}


def _dtype(name: str) -> str:
    return "bool" if name in _BOOL else INTEGER_OUTPUTS.get(name, "float64")


def _polar(cfg) -> bool:
    return bool({"K_nor", "theta_mod"} & (set(cfg.axes) | set(cfg.fixed)))


class Coupled(Kind):
    """Z23's coupled model, one axis: robot (eq. 2) and hand (eq. 3) through
    F = -K_HR (x_R + x_H), optionally against an environment (eqs. 15-16)."""

    name = "coupled"
    description = "Z23 impedance control coupled to a human arm (and an environment)"
    capabilities = frozenset({"certificates", "sampled_certificates", "simulation",
                              "exact_integrator", "validation", "stability_report",
                              "environment"})
    environments = ENVIRONMENTS

    def parameters(self):
        return {**PARAMETERS, **POLAR}

    def validate(self, fixed: dict, axes: dict) -> None:
        validate_values(fixed, prefix="model")
        for name, values in axes.items():
            validate_values({name: values}, prefix="sweep")
        names = set(fixed) | set(axes)
        polar = names & set(POLAR)
        cart = names & {"K_Rp", "K_Rf"}
        if polar and cart:
            raise InputError(f"sweep.{sorted(polar)[0]}" if polar & set(axes)
                             else f"model.{sorted(polar)[0]}",
                             f"K_nor/theta_mod derive K_Rp and K_Rf; do not also give "
                             f"{', '.join(sorted(cart))}")

    def options(self, sim: Any) -> dict | None:
        if sim is None:
            return None
        from ..sim._simulate import INTEGRATORS, step_count

        if not isinstance(sim, dict):
            raise InputError("simulate", "must be a table")
        for key in sim:
            if key not in SIM_KEYS:
                raise InputError(f"simulate.{toml_key(key)}", "unknown key"
                                 + suggest(key, SIM_KEYS))
        out = {"duration": 10.0, "dt": 1e-3, "scenario": "step", "integrator": "auto",
               "decimate": None}
        out.update(sim)
        out["duration"] = _number(out["duration"], "simulate.duration")
        out["dt"] = _number(out["dt"], "simulate.dt")
        n = step_count(out["duration"], out["dt"])
        if not isinstance(out["scenario"], str) or out["scenario"] not in SCENARIOS:
            raise InputError("simulate.scenario", f"unknown scenario '{out['scenario']}'"
                             + suggest(str(out["scenario"]), SCENARIOS)
                             + f"; choose one of {', '.join(SCENARIOS)}")
        if not isinstance(out["integrator"], str) or out["integrator"] not in INTEGRATORS:
            raise InputError("simulate.integrator", f"unknown integrator "
                             f"'{out['integrator']}'; choose one of {', '.join(INTEGRATORS)}")
        dec = out["decimate"]
        if dec is not None and (isinstance(dec, bool) or not isinstance(dec, int) or dec < 1
                                or n % dec):
            raise InputError("simulate.decimate",
                             f"must be a positive divisor of the step count {n}")
        return out

    def check_certify_table(self, certify: Any, environment: str, fixed: dict) -> None:
        if not isinstance(certify, dict):
            raise InputError("certify", f"must be a table of [certify.NAME] families, got "
                                        f"{certify!r}")
        from ..analysis._lmi_families import parse_config as parse_families

        parse_families({"model": {"environment": environment, **fixed}, "certify": certify})

    def outputs(self, cfg) -> dict[str, Output]:
        from ..analysis._stability import ANALYSIS_VARIABLES

        out = {k: Output(_dtype(k), u, d) for k, (u, d) in ANALYSIS_VARIABLES.items()}
        if _polar(cfg):
            out["K_Rp"] = Output("float64", PARAMETERS["K_Rp"].unit, "K_Rp = K_nor sin(theta_mod)")
            out["K_Rf"] = Output("float64", PARAMETERS["K_Rf"].unit, "K_Rf = K_nor cos(theta_mod)")
        if cfg.simulate is not None:
            from ..sim._simulate import SIM_VARIABLES

            out.update({k: Output(_dtype(k), u, d) for k, (u, d) in SIM_VARIABLES.items()})
        return out

    def chunk_points(self, cfg) -> int:
        # Analysis: ~200 B a point; simulation keeps a few hundred samples a point. An
        # analysis chunk's fixed costs (a kernel call, 12 files and a marker) made 2**18
        # points ~12 % slower a point than 2**19 on one core; 2**20 gained ~2 % more, with
        # half as many chunks to share between workers.
        return 1 << 13 if cfg.simulate is not None else 1 << 19

    def scenario(self, cfg):
        """The run's :class:`hrcmap.sim.Scenario` (None for an analysis-only run)."""
        return SCENARIOS[cfg.simulate["scenario"]] if cfg.simulate else None

    def point_values(self, cfg, swept: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Registry defaults < scenario < ``[model]`` < sweep; K_nor/theta_mod become
        K_Rp/K_Rf (Z23 eq. 6). The one merge that sweep, certify, validate and the
        reports use."""
        scen = self.scenario(cfg)
        values: dict[str, Any] = {n: s.default for n, s in PARAMETERS.items()}
        if scen is not None:
            values.update(scen.values)
        values.update(cfg.fixed)
        values.update(swept)
        given = set(cfg.fixed) | set(swept)
        if {"K_nor", "theta_mod"} & given:
            for cart in ("K_Rp", "K_Rf"):
                if cart not in given:
                    values.pop(cart)
        values = resolve_gains(values)
        n = len(next(iter(swept.values())))
        return {k: np.broadcast_to(np.asarray(v, dtype=np.float64), (n,))
                for k, v in values.items()}

    def environment(self, cfg) -> str:
        """``[model] environment``, or the scenario's own where it is left at "none"."""
        env = cfg.environment
        scen = self.scenario(cfg)
        if scen is not None and scen.environment is not None and env == "none":
            env = scen.environment
        return env

    def params(self, values: dict[str, np.ndarray]) -> CoupledParams:
        """The :class:`CoupledParams` of point values (:meth:`point_values`)."""
        return CoupledParams(**{k: values[k] for k in MODEL_FIELDS})

    def certify(self, values: dict[str, np.ndarray], cfg, periods=None,
                law: str = "acceleration") -> dict[str, np.ndarray]:
        """Per-point certificates (:func:`hrcmap.analysis.certify_points`)."""
        from ..analysis import certify_points

        return certify_points(values, environment=self.environment(cfg), periods=periods,
                              law=law)

    def evaluate(self, swept: dict[str, np.ndarray], cfg) -> dict[str, np.ndarray]:
        from ..analysis._stability import analyze

        values = self.point_values(cfg, swept)
        env = self.environment(cfg)
        p = self.params(values)
        out = analyze(p, environment=env)
        if _polar(cfg):
            out["K_Rp"], out["K_Rf"] = values["K_Rp"].copy(), values["K_Rf"].copy()
        if cfg.simulate is not None:
            from ..sim._simulate import simulate

            rules = SwitchRules(**{k: values[k] for k in SWITCH_FIELDS})
            sim, _ = simulate(p, rules, duration=cfg.simulate["duration"],
                              dt=cfg.simulate["dt"], environment=env,
                              integrator=cfg.simulate["integrator"],
                              switched=self.scenario(cfg).switched,
                              decimate=cfg.simulate["decimate"])
            out.update(sim)
        return out


def _number(value, field: str) -> float:
    import math

    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(field, f"must be a number, got {value!r}")
    if not math.isfinite(value):
        raise InputError(field, "must be finite (got a NaN or infinity)")
    return float(value)
