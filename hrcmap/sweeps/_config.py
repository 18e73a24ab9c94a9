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

A number in ``[model]`` or in a sweep's ``start``/``stop``/``values`` may also be written as
a string expression of numbers, ``pi``, ``+ - * /`` and parentheses (``"pi"``, ``"pi/2"``,
``"3*pi/4"``, ``"-pi/6"``); it is evaluated by :func:`number_value` (a whitelist over the
``ast`` tree, never ``eval``). The stored config and its hash keep the string as written.

An optional ``[certify.NAME]`` table per family (coupled kind only) is checked here with
the parser of ``hrcmap certify`` (:func:`hrcmap.analysis._lmi_families.parse_config`), so
a bad family fails before a sweep writes anything. Keys that are not bare TOML words are
quoted, ``[certify."mode I"]``; :func:`to_toml` (``tomli_w``) writes them back so that the
stored config reads back to the same document.

:func:`estimate_store_bytes` and :func:`check_store_size` size a run's store before it is
created (above :data:`STORE_LIMIT_BYTES` needs ``--allow-large``; never above the free
space of the target filesystem).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import shutil
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from .._errors import InputError, suggest, toml_key
from .._numbers import number_value
from ..kinds import get as get_kind
from ..kinds.coupled import SIM_KEYS  # the shorthand `--set dt=...` means simulate.dt

__all__ = ["SweepConfig", "load_config", "parse_config", "EXAMPLES", "example_text",
           "apply_set", "to_toml", "number_value", "resolve_numbers", "estimate_store_bytes",
           "check_store_size", "STORE_LIMIT_BYTES", "MAX_AXIS_POINTS"]

_TOP = ("model", "sweep", "simulate", "certify")
_SWEEP_KEYS = ("start", "stop", "num", "values", "log")
_MODEL_META = ("kind", "environment")
#: A store estimated above this many bytes (uncompressed) needs ``--allow-large``.
STORE_LIMIT_BYTES = 2 * 10**9
#: At most this many points on one axis: its coordinates (8 B each) are built in memory.
MAX_AXIS_POINTS = 10**9
EXAMPLES = ("zhao2023-fig4", "zhao2023-fig5", "zhao2023-fig8", "jlassi2014-chatter",
            "jlassi2014-lqr", "admittance-filter")


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A validated sweep: fixed values, grid axes in order, simulation settings."""

    kind: str
    environment: str
    fixed: dict[str, float]
    axes: dict[str, np.ndarray]
    simulate: dict[str, Any] | None
    raw: dict[str, Any]
    #: The kind (:class:`hrcmap.kinds.Kind`), bound to this config for config-defined kinds.
    model: Any = dataclasses.field(default=None, compare=False, repr=False)

    @property
    def dims(self) -> tuple[str, ...]:
        return tuple(self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.axes.values())

    @property
    def size(self) -> int:
        return math.prod(self.shape)  # exact: np.prod wraps around int64 on huge grids

    @property
    def toml(self) -> str:
        return to_toml(self.raw)

    @property
    def hash(self) -> str:
        """sha256 of the canonical config (what a resumed run must match)."""
        canon = json.dumps(self.raw, sort_keys=True, separators=(",", ":"), default=float)
        return hashlib.sha256(canon.encode()).hexdigest()


def _f(*parts) -> str:
    """A config key as the user writes it (``sweep.K_Rp.num``, ``certify."mode I"``)."""
    return ".".join(toml_key(p) for p in parts)


def _axis(name: str, spec: Any) -> np.ndarray:
    field = _f("sweep", name)
    if not isinstance(spec, dict):
        raise InputError(field, "must be a table with start/stop/num or values")
    for key in spec:
        if key not in _SWEEP_KEYS:
            raise InputError(_f("sweep", name, key), "unknown key" + suggest(key, _SWEEP_KEYS))
    if "values" in spec:
        if any(k in spec for k in ("start", "stop", "num", "log")):
            raise InputError(field, "give either values or start/stop/num, not both")
        vals = spec["values"]
        if not isinstance(vals, list) or not vals:
            raise InputError(f"{field}.values", "must be a non-empty list of numbers")
        return np.array([number_value(v, f"{field}.values") for v in vals], dtype=np.float64)
    missing = [k for k in ("start", "stop", "num") if k not in spec]
    if missing:
        raise InputError(f"{field}.{missing[0]}", "is required (or give values = [...])")
    start = number_value(spec["start"], f"{field}.start")
    stop = number_value(spec["stop"], f"{field}.stop")
    num = spec["num"]
    if isinstance(num, bool) or not isinstance(num, int):
        raise InputError(f"{field}.num", f"must be a whole number, got {num!r}")
    if num < 1:
        raise InputError(f"{field}.num", f"must be at least 1, got {num}")
    if num > MAX_AXIS_POINTS:
        # Checked before np.linspace allocates num float64 coordinates.
        raise InputError(f"{field}.num", f"{num} points on one axis are more than the "
                                         f"{MAX_AXIS_POINTS:,} whose coordinates fit in "
                                         "memory; choose a smaller num")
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


def _check_types(node: Any, path: tuple[str, ...]) -> None:
    """Refuse what TOML can hold but a config never uses (dates, times; arrays of tables
    where a table is expected are refused by the table checks), so that the stored config
    can be written, hashed and read back."""
    if isinstance(node, dict):
        for k, v in node.items():
            _check_types(v, (*path, k))
    elif isinstance(node, list | tuple):
        for v in node:
            _check_types(v, path)
    elif not isinstance(node, str | bool | int | float):
        raise InputError(_f(*path), f"a {type(node).__name__} is not a config value; give a "
                                    "number, string, boolean, list or table")


def _table(raw: dict[str, Any], key: str) -> dict[str, Any]:
    value = raw.get(key, {})
    if not isinstance(value, dict):
        raise InputError(key, f"must be a table [{key}], got {value!r}")
    return value


def parse_config(raw: dict[str, Any]) -> SweepConfig:
    """Validate a parsed TOML document. Raises :class:`InputError` on the first problem.

    Every table is checked (``[certify]`` too, with the parser of ``hrcmap certify``)
    before anything is returned, so nothing is written for a bad config.

    **Arguments:**

    - `raw`: the parsed document (``tomllib`` output, overrides already applied with
      :func:`apply_set`): tables ``model``, ``sweep``, optional ``simulate`` and
      ``certify``, in the format of the module docstring. Not modified (a deep copy is
      validated and kept as :attr:`SweepConfig.raw`).

    **Returns:** the validated :class:`SweepConfig`.
    """
    if not isinstance(raw, dict):
        raise InputError("CONFIG", "must be a TOML document of tables")
    raw = copy.deepcopy(raw)
    for key in raw:
        if key not in _TOP:
            raise InputError(_f(key), "unknown table" + suggest(str(key), _TOP))
    _check_types(raw, ())
    model = dict(_table(raw, "model"))
    sweep = _table(raw, "sweep")
    kspec, model = get_kind(model.pop("kind", "coupled")).bind(model)
    kind = kspec.name
    environment = model.pop("environment", "none")
    envs = kspec.environments
    if not isinstance(environment, str) or environment not in envs:
        if not kspec.can("environment"):
            raise InputError("model.environment", f"kind '{kind}' has no environment (got "
                                                  f"{environment!r}); remove it or give \"none\"")
        raise InputError("model.environment", f"unknown environment {environment!r}"
                         + suggest(str(environment), envs) + f"; choose one of {', '.join(envs)}")
    params = kspec.parameters()
    fixed = {}
    for name, value in model.items():
        if name not in params:
            raise kspec.unknown_parameter(name, _f("model", name))
        fixed[name] = number_value(value, _f("model", name))
    if not sweep:
        raise InputError("sweep", "needs at least one swept parameter, e.g. [sweep.K_Rp]")
    axes = {}
    for name, spec in sweep.items():
        if name not in params:
            raise kspec.unknown_parameter(name, _f("sweep", name))
        if name in fixed:
            raise InputError(_f("sweep", name), "is also fixed in [model]; remove one of them")
        axes[name] = _axis(name, spec)
    kspec.validate(fixed, axes)
    sim = kspec.options(raw.get("simulate"))
    if "certify" in raw:
        kspec.check_certify_table(raw["certify"], environment, fixed)
    return SweepConfig(kind=kind, environment=str(environment), fixed=fixed, axes=axes,
                       simulate=sim, raw=raw, model=kspec)


def load_config(path: str | Path, sets: list[str] | tuple[str, ...] = ()) -> SweepConfig:
    """Read a TOML file, apply ``--set NAME=VALUE`` overrides, validate.

    **Arguments:**

    - `path`: the TOML config file (str or :class:`~pathlib.Path`).
    - `sets`: ``NAME=VALUE`` override strings, applied in order by :func:`apply_set`
      (default: none).

    **Returns:** the validated :class:`SweepConfig`. **Raises:** :class:`InputError` if
    the file is missing, unreadable, not UTF-8, not valid TOML, or fails validation.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("CONFIG", f"no such file: {path}")
    try:
        raw = tomllib.loads(path.read_bytes().decode("utf-8"))
    except OSError as exc:
        raise InputError("CONFIG", f"cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise InputError("CONFIG", f"{path} is not UTF-8 text (byte {exc.start}); save the "
                                   "TOML file as UTF-8") from None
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




def _set_path(name: str) -> list[str]:
    """The parts of a ``--set`` NAME, read as a dotted TOML key (``certify."mode I".kind``)."""
    try:
        doc = tomllib.loads(f"{name} = 0")
    except tomllib.TOMLDecodeError:
        doc = None
    parts = []
    while isinstance(doc, dict) and len(doc) == 1:
        (key, doc), = doc.items()
        parts.append(key)
    if not parts or type(doc) is not int:  # e.g. a NAME that smuggles in a second line
        raise InputError("--set", f"{name!r} is not a key; quote parts that are not bare "
                                  "words, e.g. certify.\"mode I\".kind=...")
    return parts


def apply_set(raw: dict[str, Any], sets) -> dict[str, Any]:
    """Apply ``NAME=VALUE`` overrides. NAME is a dotted TOML key ``table.key``
    (``sweep.K_Rp.num``, ``certify."mode I".kind``), a bare table name (``certify=...``
    replaces the whole table), or a bare parameter name, which means ``model.NAME`` and
    un-sweeps it if it was swept.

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
            raise InputError("--set", f"{item!r} is not NAME=VALUE")
        name, text = item.split("=", 1)
        try:
            doc = tomllib.loads(f"v = {text}")
        except tomllib.TOMLDecodeError:
            doc = {"v": text}  # a bare word: a string such as scenario=fig6_safety
        if len(doc) != 1:
            raise InputError("--set", f"{item!r}: VALUE must be one TOML value (no new lines)")
        value = doc["v"]
        parts = _set_path(name.strip())
        if len(parts) > 1 or parts[0] not in _TOP:
            if parts[0] not in _TOP:
                parts = ["model", *parts] if parts[0] not in SIM_KEYS else ["simulate", *parts]
            if parts[0] == "model" and len(parts) == 2 and isinstance(raw.get("sweep"), dict):
                raw["sweep"].pop(parts[1], None)
        node = raw
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise InputError(f"--set {_f(*parts)}", "does not name a table entry")
        node[parts[-1]] = value
    return raw


def to_toml(raw: dict[str, Any]) -> str:
    """Serialise a config as TOML that reads back to the same document (``tomli_w``:
    keys that are not bare words are quoted, strings escaped).

    **Arguments:**

    - `raw`: the config document (as :attr:`SweepConfig.raw`: tables of numbers, strings,
      booleans, lists and sub-tables).

    **Returns:** the TOML text; ``tomllib.loads(to_toml(raw)) == raw``.
    """
    ordered = {k: raw[k] for k in _TOP if k in raw}
    ordered.update({k: v for k, v in raw.items() if k not in ordered})
    return tomli_w.dumps(ordered)


def resolve_numbers(raw: dict[str, Any]) -> dict[str, Any]:
    """A copy of a config document with its number expressions (``"pi/2"`` in ``[model]``
    and in a sweep's start/stop/values) replaced by their values, for code that reads a
    stored config's numbers directly.

    **Arguments:**

    - `raw`: a config document (e.g. ``tomllib.loads(ds.attrs["config_toml"])``).

    **Returns:** the copy; a string that is not a valid expression is left as it is.
    """
    out = copy.deepcopy(raw)

    def resolve(v):
        if not isinstance(v, str):
            return v
        try:
            return number_value(v, "")
        except InputError:
            return v

    model = out.get("model")
    if isinstance(model, dict):
        for k, v in model.items():
            if k not in _MODEL_META:
                model[k] = resolve(v)
    sweep = out.get("sweep")
    if isinstance(sweep, dict):
        for spec in sweep.values():
            if isinstance(spec, dict):
                for k in ("start", "stop"):
                    if k in spec:
                        spec[k] = resolve(spec[k])
                if isinstance(spec.get("values"), list):
                    spec["values"] = [resolve(v) for v in spec["values"]]
    return out


def _human(n: int | float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{int(n)} B"


def estimate_store_bytes(cfg: SweepConfig) -> int:
    """Uncompressed size of a run's store: grid points times the summed item sizes of the
    kind's output variables, plus the coordinates (float64 per axis value). Exact integer
    arithmetic, so a 10^10-point grid does not overflow.

    **Arguments:**

    - `cfg`: the validated config.

    **Returns:** the estimate in bytes (an upper bound before compression).
    """
    variables = cfg.model.variables(cfg)
    per_point = sum(np.dtype(dtype).itemsize for dtype, _unit, _doc in variables.values())
    points = math.prod(int(n) for n in cfg.shape)
    coords = 8 * sum(int(n) for n in cfg.shape)
    return points * per_point + coords


def check_store_size(cfg: SweepConfig, out_dir: str | Path, allow_large: bool) -> int:
    """Refuse a store that would not fit: above the free space of the filesystem holding
    `out_dir` (or its nearest existing parent) or above :data:`STORE_LIMIT_BYTES`, unless
    `allow_large` (the estimate is uncompressed, an upper bound). Creates nothing.

    **Arguments:**

    - `cfg`: the validated config.
    - `out_dir`: the run directory (it need not exist yet); None for object storage (no
      free space to compare with).
    - `allow_large`: the ``--allow-large`` flag: lift the :data:`STORE_LIMIT_BYTES` limit.

    **Returns:** the estimate in bytes (:func:`estimate_store_bytes`). **Raises:**
    :class:`InputError` on field ``--out`` (no room) or ``--allow-large`` (over the limit).
    """
    est = estimate_store_bytes(cfg)
    what = (f"{' x '.join(map(str, cfg.shape))} = {math.prod(cfg.shape)} points need about "
            f"{_human(est)} (uncompressed estimate)")
    parent = Path(out_dir).absolute() if out_dir is not None else None
    while parent is not None and not parent.exists() and parent != parent.parent:
        parent = parent.parent
    try:
        free = shutil.disk_usage(parent).free if parent is not None else None
    except OSError:  # cannot tell (e.g. no permission): the limit below still applies
        free = None
    if free is not None and est > free and not allow_large:
        # The estimate is an upper bound (chunks compress): the flag lifts this check too.
        raise InputError("--out", f"{what}, more than the {_human(free)} free on the "
                                  f"filesystem of {parent}; choose a smaller grid or another "
                                  "--out, or pass --allow-large if it compresses to fit")
    if est > STORE_LIMIT_BYTES and not allow_large:
        raise InputError("--allow-large", f"{what}, above the {_human(STORE_LIMIT_BYTES)} "
                                          "limit; pass --allow-large to write it anyway, or "
                                          "choose a smaller grid")
    return est
