"""Parameters of the coupled robot-human-environment model as immutable pytrees.

Every numeric parameter is registered once in :data:`PARAMETERS` with its default, its
admissible range and a line of documentation. The registry drives validation, the
config parser (unknown keys get the closest name), sweeps (any registered name can be
swept) and the docs. Defaults that the papers do not give are hrcmap's choice and are
marked "(hrcmap default)".
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import jax
import numpy as np

from .._errors import InputError, suggest

__all__ = [
    "PARAMETERS",
    "ParamSpec",
    "CoupledParams",
    "SwitchRules",
    "ENVIRONMENTS",
    "validate_values",
    "resolve_gains",
    "model_defaults",
]


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """One registered parameter: default, admissible interval and meaning."""

    name: str
    default: float
    doc: str
    unit: str = ""
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    integer: bool = False
    group: str = "model"


_PI = math.pi


def _p(name, default, doc, unit="", lo=-math.inf, hi=math.inf, lo_open=False, integer=False,
       group="model"):
    return ParamSpec(name, float(default), doc, unit, lo, hi, lo_open, integer, group)


#: All numeric per-point parameters (model, environment, switching), by name.
PARAMETERS: dict[str, ParamSpec] = {
    s.name: s
    for s in [
        # Robot impedance law, Z23 eq. 2.
        _p("K_Rp", 5.0, "robot position stiffness (per unit mass), Z23 eq. 2", "1/s^2", lo=0.0),
        _p("K_Rf", 1.0, "robot force-feedback gain, Z23 eq. 2", "m/(N s^2)"),
        _p("K_Rd", 10.0, "robot damping (hrcmap default; the paper gives none)", "1/s", lo=0.0),
        # Human arm, Z23 eq. 3, values of Z23 section 4.
        _p("K_Hp", 10.0, "human arm stiffness, Z23 eq. 3", "1/s^2", lo=0.0),
        _p("K_Hd", 50.0, "human arm damping, Z23 eq. 3", "1/s", lo=0.0),
        _p("K_Hf", 10.0, "human reflex (force) gain, Z23 eq. 3", "m/(N s^2)", lo=0.0),
        _p("K_HR", 30.0, "hand-robot coupling stiffness; F = -K_HR (x_R + x_H)", "N/m", lo=0.0),
        _p("x_Rr", 0.0, "robot reference position at t = 0 (hrcmap default)", "m"),
        _p("x_Hr", 0.1, "human intended position at t = 0 (hrcmap default)", "m"),
        _p("v_Rr", 0.0, "slope of the robot reference, x_Rr(t) = x_Rr + v_Rr t", "m/s"),
        _p("v_Hr", 0.0, "slope of the human intent, x_Hr(t) = x_Hr + v_Hr t", "m/s"),
        # Environment, Z23 eqs. 15-16 (a spring at x_Er; 'wall' pushes only).
        _p("K_RE", 0.0, "environment stiffness (used when environment != 'none')", "N/m", lo=0.0),
        _p("D_RE", 0.0, "environment damping", "N s/m", lo=0.0),
        _p("x_Er", 0.2, "environment constraint position (wall surface)", "m"),
        # Mode parameterisation, Z23 eqs. 6-14.
        _p("eps", 0.1, "mode band half-width epsilon of Z23 table (hrcmap default)", "rad",
           lo=0.0, hi=_PI / 4, lo_open=True),
        # Switching supervisor, Z23 section 3 (all hrcmap defaults; the paper gives none).
        _p("mode0", 3, "initial mode of a switched scenario (1-4)", lo=1, hi=4, integer=True,
           group="switch"),
        _p("theta_I", 1.5, "theta_mod used in Mode I", "rad", lo=0.0, hi=_PI, group="switch"),
        _p("theta_II", 0.0, "theta_mod used in Mode II", "rad", lo=0.0, hi=_PI, group="switch"),
        _p("theta_III", _PI / 4, "theta_mod used in Mode III", "rad", lo=0.0, hi=_PI,
           group="switch"),
        _p("theta_IV", 1.75, "theta_mod used in Mode IV", "rad", lo=0.0, hi=_PI, group="switch"),
        _p("K_nor_switch", 10.0, "K_nor of the switched control law (model.md §1.5)", "1/s^2",
           lo=0.0, group="switch"),
        _p("T_switch", 0.0, "fuzzy switch ramp duration T (0: hard switch)", "s", lo=0.0,
           group="switch"),
        _p("safety_on", 0, "enable the safety rule (0/1)", lo=0, hi=1, integer=True,
           group="switch"),
        _p("F_safe", 5.0, "safety rule: critical |F|", "N", lo=0.0, lo_open=True, group="switch"),
        _p("safety_hyst", 0.5, "safety rule: re-arm when |F| < F_safe - safety_hyst", "N",
           lo=0.0, group="switch"),
        _p("workspace_on", 0, "enable the workspace-limit rule (0/1)", lo=0, hi=1, integer=True,
           group="switch"),
        _p("x_ws1", 0.1, "workspace rule: |x_R| beyond which Mode II becomes III", "m", lo=0.0,
           group="switch"),
        _p("x_ws2", 0.15, "workspace rule: |x_R| beyond which III becomes IV", "m", lo=0.0,
           group="switch"),
        _p("ws_hyst", 0.0, "workspace rule hysteresis on |x_R|", "m", lo=0.0, group="switch"),
        _p("force_req_on", 0, "enable the force-requirement rule (0/1)", lo=0, hi=1,
           integer=True, group="switch"),
        _p("F_req", 8.0, "force requirement: |F| that ends Mode IV", "N", lo=0.0, lo_open=True,
           group="switch"),
        _p("force_req_target", 1, "mode entered when F_req is reached (1 holds x_R)", lo=1,
           hi=2, integer=True, group="switch"),
        _p("task_on", 0, "enable the task rule: contact force switches to Mode III (0/1)", lo=0,
           hi=1, integer=True, group="switch"),
        _p("F_contact", 0.5, "task rule: environment |F_E| that signals contact", "N", lo=0.0,
           lo_open=True, group="switch"),
        _p("diverge_bound", 1e6, "a state component beyond this is 'diverged'", lo=0.0,
           lo_open=True, group="switch"),
    ]
}

#: Parameters that replace (K_Rp, K_Rf) through K_Rp = K_nor sin(theta), K_Rf = K_nor cos(theta).
POLAR = {
    "K_nor": ParamSpec("K_nor", 10.0, "gain magnitude, Z23 eq. 6", "1/s^2", lo=0.0),
    "theta_mod": ParamSpec("theta_mod", _PI / 4, "switch angle, Z23 eq. 6", "rad", lo=0.0,
                           hi=_PI),
}

ENVIRONMENTS = ("none", "spring", "wall")

_MODEL_FIELDS = ("K_Rp", "K_Rf", "K_Rd", "K_Hp", "K_Hd", "K_Hf", "K_HR", "x_Rr", "x_Hr",
                 "v_Rr", "v_Hr", "K_RE", "D_RE", "x_Er", "eps")
_SWITCH_FIELDS = tuple(n for n, s in PARAMETERS.items() if s.group == "switch")


def model_defaults() -> dict[str, float]:
    """Defaults of every registered parameter, by name."""
    return {n: s.default for n, s in PARAMETERS.items()}


def _check_one(spec: ParamSpec, value, field: str) -> None:
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise InputError(field, "must be a finite number (got a NaN or infinity)")
    bad = (arr <= spec.lo) if spec.lo_open else (arr < spec.lo)
    bad = bad | (arr > spec.hi)
    if np.any(bad):
        v = arr[bad].flat[0] if arr.ndim else float(arr)
        lo = "(" if spec.lo_open else "["
        raise InputError(field, f"{v:g} is outside the admissible range {lo}{spec.lo:g}, "
                                f"{spec.hi:g}]; {spec.doc}")
    if spec.integer and np.any(arr != np.round(arr)):
        raise InputError(field, "must be a whole number")


def validate_values(values: Mapping[str, Any], prefix: str = "model") -> None:
    """Check names and ranges of user-supplied parameter values.

    **Arguments:**

    - `values`: parameter name to a number or array of numbers.
    - `prefix`: the config table, used in the error's field name.

    **Raises:** :class:`hrcmap.InputError` naming the first bad field.
    """
    known = {**PARAMETERS, **POLAR}
    for name, value in values.items():
        if name not in known:
            raise InputError(f"{prefix}.{name}",
                             "unknown parameter" + suggest(name, known) + "; see `hrcmap params`")
        _check_one(known[name], value, f"{prefix}.{name}")


def resolve_gains(values: Mapping[str, Any], prefix: str = "model") -> dict[str, Any]:
    """Derive (K_Rp, K_Rf) from (K_nor, theta_mod) where those are given (Z23 eq. 6).

    Giving both a polar parameter and a Cartesian gain is ambiguous and refused.
    """
    out = dict(values)
    polar = [k for k in POLAR if k in out]
    if not polar:
        return out
    for cart in ("K_Rp", "K_Rf"):
        if cart in out:
            raise InputError(f"{prefix}.{cart}", f"give either {cart} or K_nor/theta_mod, "
                                                 "not both")
    k_nor = np.asarray(out.pop("K_nor", POLAR["K_nor"].default), dtype=float)
    theta = np.asarray(out.pop("theta_mod", POLAR["theta_mod"].default), dtype=float)
    out["K_Rp"] = k_nor * np.sin(theta)
    out["K_Rf"] = k_nor * np.cos(theta)
    # sin(pi) is 1e-16, not 0: keep K_Rp admissible at the end of the theta range.
    out["K_Rp"] = np.maximum(out["K_Rp"], 0.0)
    return out


def _pytree(cls):
    """Register a frozen dataclass whose fields are all pytree leaves."""
    names = [f.name for f in dataclasses.fields(cls)]
    jax.tree_util.register_pytree_node(
        cls,
        lambda obj: ([getattr(obj, n) for n in names], None),
        lambda _, leaves: cls(*leaves),
    )
    return cls


@_pytree
@dataclasses.dataclass(frozen=True)
class CoupledParams:
    """Parameters of one axis of the coupled model (model.md §1).

    Leaves may be Python floats or arrays of a common (broadcastable) shape, so one
    object describes one point or a whole batch. Build with :meth:`create`, which
    validates; the plain constructor is for JAX's pytree machinery.
    """

    K_Rp: Any
    K_Rf: Any
    K_Rd: Any
    K_Hp: Any
    K_Hd: Any
    K_Hf: Any
    K_HR: Any
    x_Rr: Any
    x_Hr: Any
    v_Rr: Any
    v_Hr: Any
    K_RE: Any
    D_RE: Any
    x_Er: Any
    eps: Any

    @classmethod
    def create(cls, **values) -> CoupledParams:
        """Validated construction from keyword values (defaults for the rest).

        Accepts ``K_nor``/``theta_mod`` instead of ``K_Rp``/``K_Rf`` (Z23 eq. 6).
        Switching parameters are refused here: they belong to :class:`SwitchRules`.
        """
        validate_values(values)
        values = resolve_gains(values)
        for name in values:
            if name not in _MODEL_FIELDS:
                raise InputError(f"model.{name}", "is a switching parameter; pass it to "
                                                  "SwitchRules.create")
        full = {n: PARAMETERS[n].default for n in _MODEL_FIELDS}
        full.update(values)
        return cls(**{n: full[n] for n in _MODEL_FIELDS})

    def replace(self, **changes) -> CoupledParams:
        """A copy with some fields changed (validated)."""
        validate_values(changes)
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


@_pytree
@dataclasses.dataclass(frozen=True)
class SwitchRules:
    """The switching supervisor's data (model.md §1.5): rule switches, thresholds,
    hysteresis, the mode angles and the fuzzy ramp duration ``T_switch``."""

    mode0: Any
    theta_I: Any
    theta_II: Any
    theta_III: Any
    theta_IV: Any
    K_nor_switch: Any
    T_switch: Any
    safety_on: Any
    F_safe: Any
    safety_hyst: Any
    workspace_on: Any
    x_ws1: Any
    x_ws2: Any
    ws_hyst: Any
    force_req_on: Any
    F_req: Any
    force_req_target: Any
    task_on: Any
    F_contact: Any
    diverge_bound: Any

    @classmethod
    def create(cls, **values) -> SwitchRules:
        """Validated construction from keyword values (defaults for the rest)."""
        validate_values(values, prefix="switch")
        for name in values:
            if name not in _SWITCH_FIELDS:
                raise InputError(f"switch.{name}", "is a model parameter; pass it to "
                                                   "CoupledParams.create")
        full = {n: PARAMETERS[n].default for n in _SWITCH_FIELDS}
        full.update(values)
        return cls(**{n: full[n] for n in _SWITCH_FIELDS})

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


MODEL_FIELDS = _MODEL_FIELDS
SWITCH_FIELDS = _SWITCH_FIELDS
