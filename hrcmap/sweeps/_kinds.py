"""Model kinds a sweep can run: their parameters, output variables and chunk evaluator.

A kind turns flat per-point parameter arrays (one entry per grid point) into flat output
arrays. It is a pure function of its inputs, so a chunk gives the same numbers wherever
and whenever it runs: the basis of resume and of distributed execution.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from .._errors import InputError, suggest, toml_key
from ..analysis._stability import ANALYSIS_VARIABLES, analyze
from ..sim._params import (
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
from ..sim._simulate import SIM_VARIABLES, simulate

__all__ = ["KindSpec", "KINDS", "point_values", "effective_environment"]

_BOOL = {"stable", "criterion_stable", "eq_exists", "diverged"}
_INT = {"mode": "int8", "boundary": "int8", "instability": "int8", "switches": "int32"}


@dataclasses.dataclass(frozen=True)
class KindSpec:
    """What the sweep engine needs to know about one model kind."""

    name: str
    parameters: dict[str, Any]
    validate: Callable[[dict, dict], None]
    variables: Callable[[Any], dict[str, tuple[str, str, str]]]  # name -> (dtype, unit, doc)
    evaluate: Callable[[dict[str, np.ndarray], Any], dict[str, np.ndarray]]
    chunk_points: Callable[[Any], int]
    #: For kinds whose [simulate] table holds free options: their names and defaults.
    options: dict[str, Any] | None = None
    check_options: Callable[[dict], dict] | None = None


def _dtype(name: str) -> str:
    if name in _BOOL:
        return "bool"
    return _INT.get(name, "float64")


def _coupled_validate(fixed: dict, axes: dict) -> None:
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


def _coupled_variables(cfg) -> dict[str, tuple[str, str, str]]:
    out = {k: (_dtype(k), u, d) for k, (u, d) in ANALYSIS_VARIABLES.items()}
    if {"K_nor", "theta_mod"} & (set(cfg.axes) | set(cfg.fixed)):
        out["K_Rp"] = ("float64", PARAMETERS["K_Rp"].unit, "K_Rp = K_nor sin(theta_mod)")
        out["K_Rf"] = ("float64", PARAMETERS["K_Rf"].unit, "K_Rf = K_nor cos(theta_mod)")
    if cfg.simulate is not None:
        out.update({k: (_dtype(k), u, d) for k, (u, d) in SIM_VARIABLES.items()})
    return out


def point_values(cfg, swept: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], Any]:
    """Every parameter's per-point value: registry defaults < scenario < [model] < sweep."""
    scen = SCENARIOS[cfg.simulate["scenario"]] if cfg.simulate else None
    values: dict[str, Any] = {n: s.default for n, s in PARAMETERS.items()}
    if scen is not None:
        values.update(scen.values)
    values.update(cfg.fixed)
    values.update(swept)
    for cart in ("K_Rp", "K_Rf"):
        if ({"K_nor", "theta_mod"} & (set(cfg.fixed) | set(swept))) and cart not in (
                set(cfg.fixed) | set(swept)):
            values.pop(cart)
    values = resolve_gains(values)
    n = len(next(iter(swept.values())))
    return {k: np.broadcast_to(np.asarray(v, dtype=np.float64), (n,)) for k, v in
            values.items()}, scen


def effective_environment(cfg) -> str:
    """The environment a run's points are evaluated in: [model] environment, or the
    scenario's own where [model] leaves it at "none" (one rule for sweep, certify, validate).
    """
    env = cfg.environment
    if cfg.kind != "coupled":
        return env
    scen = SCENARIOS[cfg.simulate["scenario"]] if cfg.simulate else None
    if scen is not None and scen.environment is not None and env == "none":
        env = scen.environment
    return env


def _coupled_evaluate(swept: dict[str, np.ndarray], cfg) -> dict[str, np.ndarray]:
    values, scen = point_values(cfg, swept)
    env = effective_environment(cfg)
    p = CoupledParams(**{k: values[k] for k in MODEL_FIELDS})
    out = analyze(p, environment=env)
    if {"K_nor", "theta_mod"} & (set(cfg.axes) | set(cfg.fixed)):
        out["K_Rp"], out["K_Rf"] = values["K_Rp"].copy(), values["K_Rf"].copy()
    if cfg.simulate is not None:
        rules = SwitchRules(**{k: values[k] for k in SWITCH_FIELDS})
        sim, _ = simulate(p, rules, duration=cfg.simulate["duration"], dt=cfg.simulate["dt"],
                          environment=env, integrator=cfg.simulate["integrator"],
                          switched=scen.switched, decimate=cfg.simulate["decimate"])
        out.update(sim)
    return out


def _coupled_chunk_points(cfg) -> int:
    # Analysis: ~200 B a point; simulation keeps a few hundred samples a point.
    return 1 << 13 if cfg.simulate is not None else 1 << 18


class _Spec:
    """A registry entry built from a module's SWEEP_PARAMETERS tuple (default, lo, hi, doc)."""

    def __init__(self, name, default, lo, hi, doc, positive):
        self.name, self.default, self.lo, self.hi, self.doc = name, default, lo, hi, doc
        self.positive = positive


def _module_kind(name: str, module_name: str, positive: set[str], chunk: int,
                 integer: set[str] = frozenset()) -> KindSpec:
    """A sweep kind from a simulator module exposing SWEEP_PARAMETERS / SWEEP_OUTPUTS /
    evaluate_sweep (hrcmap.sim.otg, hrcmap.sim.penducobot)."""
    import importlib

    mod = importlib.import_module(module_name)
    params = {k: _Spec(k, *v, positive=k in positive) for k, v in mod.SWEEP_PARAMETERS.items()}
    options = dict(mod._SWEEP_OPTIONS)

    def check(values: dict, field: str) -> None:
        for k, v in values.items():
            spec = params[k]
            arr = np.asarray(v, dtype=float)
            f = f"{field}.{k}" if field == "model" else f"sweep.{k}"
            if not np.all(np.isfinite(arr)):
                raise InputError(f, "must be finite")
            low_bad = (arr <= spec.lo) if spec.positive else (arr < spec.lo)
            if np.any(low_bad | (arr > spec.hi)):
                rel = ">" if spec.positive else ">="
                raise InputError(f, f"must be {rel} {spec.lo:g} and <= {spec.hi:g}: {spec.doc}")
            if k in integer and np.any(arr != np.round(arr)):
                raise InputError(f, "must be a whole number")

    def validate(fixed: dict, axes: dict) -> None:
        check(fixed, "model")
        check(axes, "sweep")
        if "hysteresis" in params:  # the fall threshold f_th - hysteresis must stay >= 0
            lo = lambda k: np.min(axes[k]) if k in axes else fixed.get(k, params[k].default)  # noqa: E731
            hi = lambda k: np.max(axes[k]) if k in axes else fixed.get(k, params[k].default)  # noqa: E731
            if hi("hysteresis") > lo("f_th"):
                raise InputError("sweep.hysteresis" if "hysteresis" in axes
                                 else "model.hysteresis",
                                 "must not exceed f_th (the fall threshold f_th - hysteresis "
                                 "would be negative)")

    def check_options(sim: dict) -> dict:
        if not isinstance(sim, dict):
            raise InputError("simulate", "must be a table")
        for k, v in sim.items():
            if k not in options:
                raise InputError(f"simulate.{toml_key(k)}", f"unknown option for kind '{name}'"
                                 + suggest(k, options) + f"; options: {', '.join(options)}")
            if isinstance(options[k], float) and (isinstance(v, bool)
                                                  or not isinstance(v, int | float)
                                                  or not np.isfinite(v) or v <= 0):
                raise InputError(f"simulate.{toml_key(k)}", "must be a positive finite number")
        return {**options, **sim}

    def variables(cfg) -> dict[str, tuple[str, str, str]]:
        return {k: ("float64", u, d) for k, (u, d) in mod.SWEEP_OUTPUTS.items()}

    def evaluate(swept: dict[str, np.ndarray], cfg) -> dict[str, np.ndarray]:
        n = len(next(iter(swept.values())))
        values = {k: np.full(n, float(cfg.fixed.get(k, s.default))) for k, s in params.items()}
        values.update({k: np.asarray(v, dtype=float) for k, v in swept.items()})
        opts = dict(cfg.simulate) if cfg.simulate is not None else {}
        out = mod.evaluate_sweep(values, opts)
        return {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}

    return KindSpec(name=name, parameters=params, validate=validate, variables=variables,
                    evaluate=evaluate, chunk_points=lambda cfg: chunk, options=options,
                    check_options=check_options)


KINDS: dict[str, KindSpec] = {
    "coupled": KindSpec(
        name="coupled",
        parameters={**PARAMETERS, **POLAR},
        validate=_coupled_validate,
        variables=_coupled_variables,
        evaluate=_coupled_evaluate,
        chunk_points=_coupled_chunk_points,
    ),
    "otg": _module_kind("otg", "hrcmap.sim.otg", chunk=64, integer={"n_seeds"},
                        positive={"eps_r", "eps_f", "V0", "period", "n_seeds"}),
    "penducobot": _module_kind("penducobot", "hrcmap.sim.penducobot", chunk=32, integer={"frame"},
                               positive={"r", "g", "eps_r", "eps_f", "V0", "period"}),
}
