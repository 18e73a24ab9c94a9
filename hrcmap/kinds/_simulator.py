"""A kind whose points are runs of a simulator with free ``[simulate]`` options (the
trajectory generator and the penducobot): the shared part of :mod:`.otg` and
:mod:`.penducobot`."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from .._errors import InputError, suggest, toml_key
from .base import Kind, Output, ParamSpec, check_ranges

__all__ = ["SimulatorKind", "param_specs"]


def param_specs(table: dict[str, tuple[float, float, float, str]], unit: dict[str, str],
                positive=(), integer=()) -> dict[str, ParamSpec]:
    """ParamSpecs from ``name -> (default, lo, hi, doc)``; `positive` names exclude `lo`."""
    return {k: ParamSpec(k, float(d), doc, unit.get(k, ""), float(lo), float(hi),
                         lo_open=k in positive, integer=k in integer)
            for k, (d, lo, hi, doc) in table.items()}


class SimulatorKind(Kind):
    """A kind defined by a parameter table, an output table, option defaults, an option
    check and a batched evaluator ``evaluate_points(values, options) -> outputs``."""

    #: name -> ParamSpec.
    PARAMS: ClassVar[dict[str, ParamSpec]] = {}
    #: name -> (unit, description); every output is float64 (counts and flags included).
    OUTPUTS: ClassVar[dict[str, tuple[str, str]]] = {}
    #: ``[simulate]`` options and their defaults.
    OPTIONS: ClassVar[dict[str, Any]] = {}
    #: Float options that may be 0 (the others must be > 0).
    NONNEGATIVE: ClassVar[tuple[str, ...]] = ()
    capabilities = frozenset({"simulation"})

    #: ``check(options, field)``: the simulator's own full check (types, step counts).
    check: ClassVar[Callable[[dict, str], None] | None] = None
    #: ``evaluate_points(values, options) -> {name: (N,) array}``.
    evaluate_points: ClassVar[Callable[[dict, dict], dict]]

    def parameters(self):
        return self.PARAMS

    def validate(self, fixed: dict, axes: dict) -> None:
        check_ranges(self.PARAMS, fixed, axes)
        if "hysteresis" in self.PARAMS:  # the fall threshold f_th - hysteresis stays >= 0
            def lo(k):
                return np.min(axes[k]) if k in axes else fixed.get(k, self.PARAMS[k].default)

            def hi(k):
                return np.max(axes[k]) if k in axes else fixed.get(k, self.PARAMS[k].default)

            if hi("hysteresis") > lo("f_th"):
                raise InputError("sweep.hysteresis" if "hysteresis" in axes
                                 else "model.hysteresis",
                                 "must not exceed f_th (the fall threshold f_th - hysteresis "
                                 "would be negative)")

    def options(self, sim: Any) -> dict | None:
        if sim is None:  # the evaluator's defaults
            return None
        if not isinstance(sim, dict):
            raise InputError("simulate", "must be a table")
        for k, v in sim.items():
            if k not in self.OPTIONS:
                raise InputError(f"simulate.{toml_key(k)}", f"unknown option for kind "
                                 f"'{self.name}'" + suggest(k, self.OPTIONS)
                                 + f"; options: {', '.join(self.OPTIONS)}")
            if isinstance(self.OPTIONS[k], float) and (
                    isinstance(v, bool) or not isinstance(v, int | float)
                    or not math.isfinite(v) or v < 0 or (v == 0 and k not in self.NONNEGATIVE)):
                rel = "non-negative" if k in self.NONNEGATIVE else "positive"
                raise InputError(f"simulate.{toml_key(k)}", f"must be a {rel} finite number")
        opts = {**self.OPTIONS, **sim}
        if type(self).check is not None:
            type(self).check(sim)
        return opts

    def outputs(self, cfg) -> dict[str, Output]:
        return {k: Output("float64", u, d) for k, (u, d) in self.OUTPUTS.items()}

    def evaluate(self, swept: dict[str, np.ndarray], cfg) -> dict[str, np.ndarray]:
        values = {k: np.array(v, dtype=float) for k, v in
                  self.point_values(cfg, swept).items()}
        opts = dict(cfg.simulate) if cfg.simulate is not None else {}
        out = type(self).evaluate_points(values, opts)
        return {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}
