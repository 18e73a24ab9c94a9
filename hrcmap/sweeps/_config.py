"""Sweep configuration: TOML in, a validated :class:`SweepConfig` out (nothing written).

Format::

    [model]                 # fixed values; any registered parameter, plus
    kind = "coupled"        # the model family (default "coupled")
    environment = "none"    # "none" | "spring" | "wall"
    K_Hp = 10.0

    [sweep.K_Rp]            # one table per swept parameter, in grid order
    start = 0.0             # linear: start, stop, num   (log = true: geometric)
    stop = 10.0
    num = 101
    # or: values = [0.0, 1.0, 5.0]

    [simulate]              # optional: adds simulated outputs
    duration = 10.0
    dt = 0.001
    scenario = "step"       # see hrcmap.sim.SCENARIOS
    integrator = "auto"     # "auto" | "exact" | "rk4"

Sweeping ``K_nor`` or ``theta_mod`` derives K_Rp and K_Rf per point (Z23 eq. 6).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import InputError, suggest
from ..sim._params import ENVIRONMENTS
from ..sim._scenarios import SCENARIOS
from ..sim._simulate import INTEGRATORS, step_count

__all__ = ["SweepConfig", "load_config", "parse_config", "EXAMPLES", "example_text",
           "apply_set", "to_toml"]

_TOP = ("model", "sweep", "simulate", "certify")
_MODEL_META = ("kind", "environment")
_SIM_KEYS = ("duration", "dt", "scenario", "integrator", "decimate")
_SWEEP_KEYS = ("start", "stop", "num", "values", "log")
EXAMPLES = ("zhao2023-fig4", "zhao2023-fig5", "zhao2023-fig8", "jlassi2014-chatter",
            "jlassi2014-lqr")


def _kinds() -> dict[str, Any]:
    from ._kinds import KINDS  # late: kinds import the simulators

    return KINDS


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A validated sweep: fixed values, grid axes in order, simulation settings."""

    kind: str
    environment: str
    fixed: dict[str, float]
    axes: dict[str, np.ndarray]
    simulate: dict[str, Any] | None
    raw: dict[str, Any]

    @property
    def dims(self) -> tuple[str, ...]:
        return tuple(self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.axes.values())

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @property
    def toml(self) -> str:
        return to_toml(self.raw)

    @property
    def hash(self) -> str:
        """sha256 of the canonical config (what a resumed run must match)."""
        canon = json.dumps(self.raw, sort_keys=True, separators=(",", ":"), default=float)
        return hashlib.sha256(canon.encode()).hexdigest()


def _num(value, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(field, f"must be a number, got {value!r}")
    if not math.isfinite(value):
        raise InputError(field, "must be finite (got a NaN or infinity)")
    return float(value)


def _axis(name: str, spec: Any) -> np.ndarray:
    field = f"sweep.{name}"
    if not isinstance(spec, dict):
        raise InputError(field, "must be a table with start/stop/num or values")
    for key in spec:
        if key not in _SWEEP_KEYS:
            raise InputError(f"{field}.{key}", "unknown key" + suggest(key, _SWEEP_KEYS))
    if "values" in spec:
        if any(k in spec for k in ("start", "stop", "num", "log")):
            raise InputError(field, "give either values or start/stop/num, not both")
        vals = spec["values"]
        if not isinstance(vals, list) or not vals:
            raise InputError(f"{field}.values", "must be a non-empty list of numbers")
        return np.array([_num(v, f"{field}.values") for v in vals], dtype=np.float64)
    missing = [k for k in ("start", "stop", "num") if k not in spec]
    if missing:
        raise InputError(f"{field}.{missing[0]}", "is required (or give values = [...])")
    start, stop = _num(spec["start"], f"{field}.start"), _num(spec["stop"], f"{field}.stop")
    num = spec["num"]
    if isinstance(num, bool) or not isinstance(num, int):
        raise InputError(f"{field}.num", f"must be a whole number, got {num!r}")
    if num < 1:
        raise InputError(f"{field}.num", f"must be at least 1, got {num}")
    log = spec.get("log", False)
    if not isinstance(log, bool):
        raise InputError(f"{field}.log", "must be true or false")
    if log and (start <= 0 or stop <= 0):
        raise InputError(f"{field}.start", "log = true needs start > 0 and stop > 0")
    try:
        with np.errstate(all="ignore"):
            grid = np.geomspace(start, stop, num) if log else np.linspace(start, stop, num)
    except (MemoryError, ValueError):
        raise InputError(f"{field}.num", f"{num} points do not fit in memory; choose a "
                                         "smaller num") from None
    if not np.all(np.isfinite(grid)):
        raise InputError(field, "start and stop are too far apart: the grid overflows "
                                "float64; choose a smaller range")
    return grid


def parse_config(raw: dict[str, Any]) -> SweepConfig:
    """Validate a parsed TOML document. Raises :class:`InputError` on the first problem.

    **Arguments:**

    - `raw`: the parsed document (``tomllib`` output, overrides already applied with
      :func:`apply_set`): tables ``model``, ``sweep``, optional ``simulate`` and
      ``certify``, in the format of the module docstring. Not modified (a deep copy is
      validated and kept as :attr:`SweepConfig.raw`).

    **Returns:** the validated :class:`SweepConfig`.
    """
    raw = copy.deepcopy(raw)
    for key in raw:
        if key not in _TOP:
            raise InputError(key, "unknown table" + suggest(key, _TOP))
    model = dict(raw.get("model", {}))
    kind = model.pop("kind", "coupled")
    kinds = _kinds()
    if not isinstance(kind, str) or kind not in kinds:
        raise InputError("model.kind", f"unknown kind '{kind}'" + suggest(str(kind), kinds)
                         + f"; choose one of {', '.join(kinds)}")
    kspec = kinds[kind]
    environment = model.pop("environment", "none")
    if kind == "coupled" and environment not in ENVIRONMENTS:
        raise InputError("model.environment", f"unknown environment '{environment}'"
                         + suggest(str(environment), ENVIRONMENTS))
    fixed = {}
    for name, value in model.items():
        if name not in kspec.parameters:
            raise InputError(f"model.{name}", "unknown parameter"
                             + suggest(name, list(kspec.parameters) + list(_MODEL_META))
                             + "; `hrcmap params` lists them")
        fixed[name] = _num(value, f"model.{name}")
    sweep = raw.get("sweep", {})
    if not isinstance(sweep, dict) or not sweep:
        raise InputError("sweep", "needs at least one swept parameter, e.g. [sweep.K_Rp]")
    axes = {}
    for name, spec in sweep.items():
        if name not in kspec.parameters:
            raise InputError(f"sweep.{name}", "unknown parameter"
                             + suggest(name, kspec.parameters))
        if name in fixed:
            raise InputError(f"sweep.{name}", "is also fixed in [model]; remove one of them")
        axes[name] = _axis(name, spec)
    kspec.validate(fixed, axes)
    sim = raw.get("simulate")
    if sim is not None:
        sim = (_simulate_table(sim, kind) if kspec.options is None
               else _module_options(kspec.check_options(sim), kind))
    return SweepConfig(kind=kind, environment=str(environment), fixed=fixed, axes=axes,
                       simulate=sim, raw=raw)


def _module_options(sim: dict[str, Any], kind: str) -> dict[str, Any]:
    """Check a module kind's [simulate] options as fully as its evaluator will (types,
    choices, step counts), so that a bad option fails before anything is written."""
    import importlib

    check = getattr(importlib.import_module(f"hrcmap.sim.{kind}"), "check_sweep_options", None)
    if check is not None:
        check(sim)
    return sim


def _simulate_table(sim: Any, kind: str) -> dict[str, Any]:
    if not isinstance(sim, dict):
        raise InputError("simulate", "must be a table")
    for key in sim:
        if key not in _SIM_KEYS:
            raise InputError(f"simulate.{key}", "unknown key" + suggest(key, _SIM_KEYS))
    out = {"duration": 10.0, "dt": 1e-3, "scenario": "step", "integrator": "auto",
           "decimate": None}
    out.update(sim)
    out["duration"] = _num(out["duration"], "simulate.duration")
    out["dt"] = _num(out["dt"], "simulate.dt")
    n = step_count(out["duration"], out["dt"])
    if kind == "coupled" and (not isinstance(out["scenario"], str)
                              or out["scenario"] not in SCENARIOS):
        raise InputError("simulate.scenario", f"unknown scenario '{out['scenario']}'"
                         + suggest(str(out["scenario"]), SCENARIOS)
                         + f"; choose one of {', '.join(SCENARIOS)}")
    if not isinstance(out["integrator"], str) or out["integrator"] not in INTEGRATORS:
        raise InputError("simulate.integrator", f"unknown integrator '{out['integrator']}'; "
                         f"choose one of {', '.join(INTEGRATORS)}")
    dec = out["decimate"]
    if dec is not None and (isinstance(dec, bool) or not isinstance(dec, int) or dec < 1
                            or n % dec):
        raise InputError("simulate.decimate", f"must be a positive divisor of the step count {n}")
    return out


def load_config(path: str | Path, sets: list[str] | tuple[str, ...] = ()) -> SweepConfig:
    """Read a TOML file, apply ``--set NAME=VALUE`` overrides, validate.

    **Arguments:**

    - `path`: the TOML config file (str or :class:`~pathlib.Path`).
    - `sets`: ``NAME=VALUE`` override strings, applied in order by :func:`apply_set`
      (default: none).

    **Returns:** the validated :class:`SweepConfig`. **Raises:** :class:`InputError` if
    the file is missing, is not valid TOML, or fails validation.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("CONFIG", f"no such file: {path}")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise InputError("CONFIG", f"{path} is not valid TOML: {exc}") from None
    return parse_config(apply_set(raw, sets))


def example_text(name: str) -> str:
    """The TOML text of a built-in example config.

    **Arguments:**

    - `name`: one of :data:`EXAMPLES` (e.g. ``"zhao2023-fig4"``); anything else raises
      :class:`InputError` with the closest name.

    **Returns:** the file's text, ready for :func:`parse_config` after ``tomllib.loads``.
    """
    if name not in EXAMPLES:
        raise InputError("--example", f"unknown example '{name}'" + suggest(name, EXAMPLES)
                         + f"; choose one of {', '.join(EXAMPLES)}")
    return resources.files("hrcmap.examples").joinpath(f"{name}.toml").read_text()


def apply_set(raw: dict[str, Any], sets) -> dict[str, Any]:
    """Apply ``NAME=VALUE`` overrides. NAME is ``table.key`` (``sweep.K_Rp.num``) or a bare
    parameter name, which means ``model.NAME`` and un-sweeps it if it was swept.

    A bare ``[simulate]`` key (``dt``, ``duration``, ...) means ``simulate.NAME``. VALUE
    is read as a TOML value; a bare word that is not valid TOML is taken as a string.

    **Arguments:**

    - `raw`: the parsed config document (not modified).
    - `sets`: iterable of ``NAME=VALUE`` strings, applied in order (later ones win).

    **Returns:** a modified deep copy of `raw` (not yet validated).
    """
    raw = copy.deepcopy(raw)
    for item in sets:
        if "=" not in item:
            raise InputError("--set", f"'{item}' is not NAME=VALUE")
        name, text = item.split("=", 1)
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text  # a bare word: a string such as scenario=fig6_safety
        parts = name.strip().split(".")
        if len(parts) == 1 or parts[0] not in _TOP:
            parts = ["model", *parts] if parts[0] not in _SIM_KEYS else ["simulate", *parts]
        if parts[0] == "model" and len(parts) == 2:
            raw.get("sweep", {}).pop(parts[1], None)
        node = raw
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise InputError(f"--set {name}", "does not name a table entry")
        node[parts[-1]] = value
    return raw


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v) if isinstance(v, int) or math.isfinite(v) else "nan"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(type(v))


def to_toml(raw: dict[str, Any]) -> str:
    """Serialise a config (tables of scalars, one level of sub-tables) as TOML."""
    lines: list[str] = []

    def table(name, body):
        scalars = {k: v for k, v in body.items() if not isinstance(v, dict)}
        subs = {k: v for k, v in body.items() if isinstance(v, dict)}
        if scalars or not subs:
            lines.append(f"[{name}]")
            lines.extend(f"{k} = {_toml_value(v)}" for k, v in scalars.items())
            lines.append("")
        for k, v in subs.items():
            table(f"{name}.{k}", v)

    for key in _TOP:
        if key in raw:
            table(key, raw[key])
    return "\n".join(lines)

