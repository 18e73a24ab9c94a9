"""Certificate families from a configuration (``hrcmap certify CONFIG.toml``), their JSON
records, and the built-in example ``zhao2023-modes`` (model.md §3; issue 3).

A configuration has a ``[model]`` table of fixed values (as for ``hrcmap sweep``; it may
also hold ``environment`` and switch parameters such as ``theta_III``) and one
``[certify.NAME]`` table per family, each with a ``kind``:

``region``
    gains K_Rp, K_Rf, K_Rd as numbers or ``[lo, hi]``, or ``K_nor`` and ``theta_mod``;
    optional ``decay`` (maximise the decay rate, default true), ``search = "theta_mod"``
    (largest certified ``[lo, t]`` with t in the interval, by bisection; ``tol``),
    ``max_overshoot`` (arc cover, default 5e-3).
``robust``
    as ``region`` plus the human (K_Hp, K_Hd, K_Hf, K_HR) and environment (K_RE, D_RE)
    parameters; ``search = "box"`` finds the largest box shrunk about its centre.
``switching``
    ``modes`` (1-4 or "I"-"IV"), optional ``K_nor`` (default K_nor_switch), per-mode
    angles ``theta_I`` ... ``theta_IV`` (number or interval), human intervals.
``dwell``
    ``modes`` and angles as above (numbers only), optional ``transitions`` (pairs of
    mode labels) and ``search_signal`` (default true).
``sampled``
    ``period`` (s) or ``rate_hz``, ``law`` ("acceleration" or "velocity"), ``d_v`` (the
    damping gain d >= 0 of model.md §1.6), ``h_max``, and fixed gains (numbers).

Everything is checked before anything is computed, so bad input raises
:class:`hrcmap.InputError` and nothing is written.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from .._errors import InputError, suggest, toml_key
from ..sim._coupled import check_environment
from ..sim._params import PARAMETERS, POLAR, validate_values
from ._lmi import (
    A_PARAMETERS,
    CERTIFIED,
    CERTIFIED_SCALED,
    ENV_PARAMETERS,
    GAIN_PARAMETERS,
    HUMAN_PARAMETERS,
    Certificate,
    _interval,
    certify_region,
    largest_certified_box,
    largest_certified_interval,
    spot_check,
)
from ._lmi_sampled import LAWS, certify_sampled
from ._lmi_switch import MODE_THETA, _mode_number, certify_dwell, certify_switching

__all__ = ["KINDS", "EXAMPLES", "parse_config", "run_config", "certificate_record",
           "example_config", "status_text", "box_text"]

KINDS = ("region", "robust", "switching", "dwell", "sampled")
#: Top-level tables: [sweep]/[simulate] of a sweep config are accepted and ignored.
_TOP = ("model", "certify", "sweep", "simulate")

_POLAR = ("K_nor", "theta_mod")
_THETAS = tuple(MODE_THETA.values())
_KEYS = {
    "region": set(GAIN_PARAMETERS + _POLAR) | {"decay", "search", "tol", "max_overshoot"},
    "robust": set(A_PARAMETERS + _POLAR) | {"decay", "search", "tol", "max_overshoot"},
    "switching": set(A_PARAMETERS + _THETAS) | {"modes", "K_nor", "decay", "max_overshoot"},
    "dwell": set(A_PARAMETERS + _THETAS) | {"modes", "K_nor", "transitions", "search_signal"},
    "sampled": set(A_PARAMETERS + _POLAR) | {"period", "rate_hz", "law", "d_v", "h_max"},
}
_INTERVAL_OK = {
    "region": set(GAIN_PARAMETERS + _POLAR),
    "robust": set(A_PARAMETERS + _POLAR),
    "switching": set(HUMAN_PARAMETERS + ENV_PARAMETERS + _THETAS),
    "dwell": set(),
    "sampled": set(),
}


@dataclasses.dataclass
class Family:
    """One parsed, validated family: its name, kind and the call that certifies it."""

    name: str
    kind: str
    run: Any


def _is_interval(v) -> bool:
    return isinstance(v, (list, tuple))


def _number(v, field: str) -> float:
    if isinstance(v, str):  # "pi/2": the sweep config's number expressions
        from .._numbers import number_value

        return number_value(v, field)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(field, f"expected a number, got {v!r}")
    if not math.isfinite(float(v)):
        raise InputError(field, "must be a finite number")
    return float(v)


def _bool(v, field: str) -> bool:
    if not isinstance(v, bool):
        raise InputError(field, f"expected true or false, got {v!r}")
    return v


def _split_model(model: Mapping[str, Any]):
    model = dict(model)
    mkind = model.pop("kind", "coupled")
    if mkind != "coupled":
        raise InputError("model.kind", f"certificates exist for the coupled model only, "
                         f"not '{mkind}'")
    env = model.pop("environment", "none")
    if not isinstance(env, str):
        raise InputError("model.environment", "must be a string")
    try:
        check_environment(env)
    except InputError as exc:
        raise InputError("model.environment", exc.message) from None
    for k, v in model.items():
        if _is_interval(v):
            raise InputError(f"model.{k}", "[model] holds fixed values; put intervals in a "
                             "[certify.NAME] family")
        model[k] = _number(v, f"model.{k}")  # "pi/3" becomes its value
    validate_values(model)
    if any(k in model for k in _POLAR) and any(k in model for k in ("K_Rp", "K_Rf")):
        raise InputError("model.K_Rp", "give either K_Rp/K_Rf or K_nor/theta_mod, not both")
    base = {k: v for k, v in model.items() if k not in PARAMETERS
            or PARAMETERS[k].group == "model"}
    switch = {k: v for k, v in model.items() if k in PARAMETERS
              and PARAMETERS[k].group == "switch"}
    return base, switch, env


def _parse_family(name: str, spec: Mapping[str, Any], base, switch, env) -> Family:
    field = f"certify.{toml_key(name)}"
    if not isinstance(spec, Mapping):
        raise InputError(field, "each family is a table [certify.NAME] with a kind")
    spec = dict(spec)
    kind = spec.pop("kind", None)
    if kind is None:
        raise InputError(f"{field}.kind", "missing; choose one of " + ", ".join(KINDS))
    if kind not in KINDS:
        raise InputError(f"{field}.kind", f"unknown kind '{kind}'{suggest(str(kind), KINDS)}; "
                         "choose one of " + ", ".join(KINDS))
    allowed = _KEYS[kind]
    for k in spec:
        if k not in allowed:
            hint = suggest(k, allowed)
            if k in HUMAN_PARAMETERS and kind == "region":
                hint = "; human parameters make it kind = 'robust'"
            raise InputError(f"{field}.{k}", f"unknown key for kind '{kind}'{hint}")
    params = {}
    for k, v in spec.items():
        if k in PARAMETERS or k in POLAR:
            if _is_interval(v):
                if k not in _INTERVAL_OK[kind]:
                    raise InputError(f"{field}.{k}", f"kind '{kind}' takes a number here, "
                                     "not an interval")
                params[k] = list(_interval(k, v, f"{field}.{k}"))
            else:
                params[k] = _number(v, f"{field}.{k}")
                validate_values({k: params[k]}, prefix=field)
    model_over = {k: v for k, v in params.items() if k in A_PARAMETERS
                  and not _is_interval(v)}
    fam_base = {**base, **model_over}
    if any(k in params for k in _POLAR) and any(k in params for k in ("K_Rp", "K_Rf")):
        raise InputError(f"{field}.K_Rp", "give either K_Rp/K_Rf or K_nor/theta_mod, not both")
    if any(k in params for k in ("K_Rp", "K_Rf")):
        fam_base = {k: v for k, v in fam_base.items() if k not in _POLAR}
    if any(k in params for k in _POLAR):
        fam_base = {k: v for k, v in fam_base.items() if k not in ("K_Rp", "K_Rf")}
    decay = _bool(spec.get("decay", True), f"{field}.decay")
    overshoot = _number(spec.get("max_overshoot", 5e-3), f"{field}.max_overshoot")
    if not 0 < overshoot <= 0.5:
        raise InputError(f"{field}.max_overshoot", "must be in (0, 0.5]")

    if kind in ("region", "robust"):
        box = {k: v for k, v in params.items() if k in A_PARAMETERS and _is_interval(v)}
        th = params.get("theta_mod")
        kn = params.get("K_nor")
        if th is None and kn is not None:
            th = fam_base.get("theta_mod", POLAR["theta_mod"].default)
        if kn is None and th is not None:
            kn = fam_base.get("K_nor", POLAR["K_nor"].default)
        fam_base = {k: v for k, v in fam_base.items() if k not in _POLAR} if th is not None \
            else fam_base
        if th is None and not box:
            raise InputError(field, "an empty family: give at least one interval [lo, hi] "
                             "(e.g. K_Rp, K_Rf or theta_mod)")
        search = spec.get("search")
        tol = _number(spec.get("tol", 1e-4 if search == "theta_mod" else 1e-3),
                      f"{field}.tol")
        if not tol > 0:
            raise InputError(f"{field}.tol", "must be positive")
        if search not in (None, "theta_mod", "box"):
            raise InputError(f"{field}.search", f"unknown search '{search}'; choose "
                             "'theta_mod' (region/robust) or 'box' (robust)")
        if search == "theta_mod":
            if not _is_interval(th) or _is_interval(kn):
                raise InputError(f"{field}.theta_mod", "search = 'theta_mod' needs "
                                 "theta_mod = [lo, hi] and a single K_nor")

            def run():
                c = largest_certified_interval(th[0], th[1], K_nor=kn, base=fam_base,
                                               human=box, environment=env, tol=tol,
                                               max_overshoot=overshoot)
                if c.details.get("theta_certified") is not None:
                    c.details["interval"] = [th[0], c.details["theta_certified"]]
                    _spot(c, box, [th[0], c.details["theta_certified"]], kn, fam_base, env)
                return c
        elif search == "box":
            if kind != "robust" or not box:
                raise InputError(f"{field}.search", "search = 'box' needs kind = 'robust' "
                                 "and intervals of the box")

            def run():
                c = largest_certified_box(box, theta_mod=th, K_nor=kn, base=fam_base,
                                          environment=env, tol=tol,
                                          max_overshoot=overshoot, field=field)
                if c.details.get("box_certified"):
                    _spot(c, c.details["box_certified"], th, kn, fam_base, env)
                return c
        else:
            def run():
                c = certify_region(box, theta_mod=th, K_nor=kn, base=fam_base,
                                   environment=env, maximize_decay=decay,
                                   max_overshoot=overshoot, field=field)
                _spot(c, box, th, kn, fam_base, env)
                return c
        return Family(name, kind, run)

    if kind in ("switching", "dwell"):
        modes = spec.get("modes")
        if not isinstance(modes, list) or not modes:
            raise InputError(f"{field}.modes", "an empty family: list the modes, e.g. "
                             "modes = [1, 2, 3]")
        labels = [_mode_number(m, f"{field}.modes") for m in modes]
        if len(set(labels)) != len(labels):
            raise InputError(f"{field}.modes", "a mode is listed twice")
        thetas = {**{k: v for k, v in switch.items() if k in _THETAS},
                  **{k: v for k, v in params.items() if k in _THETAS}}
        kn = _number(spec.get("K_nor", switch.get("K_nor_switch",
                                                  PARAMETERS["K_nor_switch"].default)),
                     f"{field}.K_nor")
        validate_values({"K_nor": kn}, prefix=field)
        human = {k: v for k, v in params.items() if k in A_PARAMETERS and _is_interval(v)}
        gb = {k: v for k, v in fam_base.items() if k not in ("K_Rp", "K_Rf") + _POLAR}
        if kind == "switching":
            def run():
                return certify_switching(modes=labels, environment=env,
                                         maximize_decay=decay, thetas=thetas, K_nor=kn,
                                         base=gb, human=human, max_overshoot=overshoot)
            return Family(name, kind, run)
        trans = spec.get("transitions")
        pairs = None
        if trans is not None:
            if not isinstance(trans, list) or not all(
                    isinstance(t, list) and len(t) == 2 for t in trans):
                raise InputError(f"{field}.transitions", "a list of [from, to] mode pairs")
            pos = {m: i for i, m in enumerate(labels)}
            pairs = []
            for a, b in trans:
                a, b = (_mode_number(x, f"{field}.transitions") for x in (a, b))
                if a not in pos or b not in pos or a == b:
                    raise InputError(f"{field}.transitions", f"[{a}, {b}] is not a switch "
                                     "between two listed modes")
                pairs.append((pos[a], pos[b]))
        signal = _bool(spec.get("search_signal", True), f"{field}.search_signal")

        def run():
            return certify_dwell(modes=labels, transitions=pairs, environment=env,
                                 search_signal=signal, thetas=thetas, K_nor=kn, base=gb)
        return Family(name, kind, run)

    # sampled
    if ("period" in spec) == ("rate_hz" in spec):
        raise InputError(f"{field}.period", "give exactly one of period (s) or rate_hz")
    if "period" in spec:
        h = _number(spec["period"], f"{field}.period")
    else:
        r = _number(spec["rate_hz"], f"{field}.rate_hz")
        if not r > 0:
            raise InputError(f"{field}.rate_hz", "must be positive")
        h = 1.0 / r
    if not h > 0:
        raise InputError(f"{field}.period", "must be positive")
    law = spec.get("law", "acceleration")
    if law not in LAWS:
        raise InputError(f"{field}.law", f"unknown law '{law}'{suggest(str(law), LAWS)}; "
                         "choose one of " + ", ".join(LAWS))
    d_v = _number(spec.get("d_v", 0.0), f"{field}.d_v")
    if not d_v >= 0.0:
        raise InputError(f"{field}.d_v", "the damping gain d must be >= 0 (model.md §1.6)")
    h_max = _number(spec.get("h_max", 1.0), f"{field}.h_max")
    if not h_max > 0:
        raise InputError(f"{field}.h_max", "must be positive")
    point = {**fam_base, **{k: v for k, v in params.items() if k in _POLAR}}

    def run():
        return certify_sampled(point, h, law=law, environment=env, d_v=d_v, h_max=h_max)
    return Family(name, kind, run)


def _spot(c: Certificate, box, th, kn, base, env):
    if c.status in (CERTIFIED, CERTIFIED_SCALED) and c.P is not None:
        c.details["spot_check"] = spot_check(box, c.P, theta_mod=th, K_nor=kn, base=base,
                                             alpha=c.decay_rate or 0.0, environment=env)


def parse_config(config: Mapping[str, Any]) -> list[Family]:
    """Validate a parsed TOML configuration and return its families, in file order.

    **Raises:** :class:`InputError` for a missing or empty ``[certify]`` table, an unknown
    kind or key (with the closest name), an interval with lo > hi, a value out of range,
    an empty family.
    """
    if not isinstance(config, Mapping):
        raise InputError("config", "expected a TOML table")
    for key in config:
        if key not in _TOP:
            raise InputError(key, "unknown table" + suggest(key, _TOP))
    base, switch, env = _split_model(config.get("model", {}) or {})
    fams = config.get("certify")
    if not isinstance(fams, Mapping) or not fams:
        raise InputError("certify", "no families: add [certify.NAME] tables with a kind")
    return [_parse_family(str(n), s, base, switch, env) for n, s in fams.items()]


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    return x


def certificate_record(name: str, kind: str, cert: Certificate) -> dict[str, Any]:
    """The JSON record of one family (issue 3): name, kind, status, solver_status, P
    (nested list; a list of them for mode-wise P's), margins, decay_rate, dwell_time,
    period, vertices (complete parameter sets), wall_time_s, plus notes and details."""
    return _jsonable({
        "name": name,
        "kind": kind,
        "status": cert.status,
        "solver_status": cert.solver_status,
        "P": cert.P,
        "margins": cert.margins,
        "decay_rate": cert.decay_rate,
        "dwell_time": cert.dwell_time,
        "period": cert.period,
        "vertices": cert.vertices,
        "wall_time_s": cert.wall_time,
        "notes": cert.notes,
        "details": cert.details,
    })


def status_text(rec: Mapping[str, Any]) -> str:
    """A record's status as every table prints it: the status itself and, for
    ``certified_scaled`` (a robust box certified only after shrinking), the scale of the
    certified box, e.g. ``certified_scaled (box × 0.223)``.

    **Arguments:** `rec`: one record of :func:`certificate_record` (a dict).

    **Returns:** the cell text.
    """
    st = str(rec.get("status", ""))
    scale = (rec.get("details") or {}).get("scale")
    if st == CERTIFIED_SCALED and scale is not None:
        return f"{st} (box × {scale:.3g})"
    return st


def _intervals(box: Mapping[str, Any]) -> str:
    return ", ".join(f"{k} [{lo:.4g}, {hi:.4g}]" for k, (lo, hi) in box.items())


def box_text(rec: Mapping[str, Any]) -> str:
    """The requested and the certified box of a box-search record, for tables and
    sentences: ``requested K_Hp [5, 15], ...; certified K_Hp [8.89, 11.1], ...`` (or
    ``...; none certified``); empty for records without a box search.

    **Arguments:** `rec`: one record of :func:`certificate_record` (a dict).

    **Returns:** the text.
    """
    det = rec.get("details") or {}
    req = det.get("box_requested")
    if not req:
        return ""
    got = det.get("box_certified")
    return (f"requested {_intervals(req)}; "
            + (f"certified {_intervals(got)}" if got else "none certified"))


def run_config(config: Mapping[str, Any], progress=None) -> list[dict[str, Any]]:
    """Parse (everything first), then certify every family. `progress(record)` is called
    after each. **Returns:** the list of JSON records."""
    families = parse_config(config)
    out = []
    for fam in families:
        t0 = time.perf_counter()
        cert = fam.run()
        cert.wall_time = time.perf_counter() - t0
        rec = certificate_record(fam.name, fam.kind, cert)
        out.append(rec)
        if progress is not None:
            progress(rec)
    return out


_HALF = math.pi / 2
_EPS = PARAMETERS["eps"].default
_HUMAN_50 = {"K_Hp": [5.0, 15.0], "K_Hd": [25.0, 75.0], "K_Hf": [5.0, 15.0],
             "K_HR": [15.0, 45.0]}

#: Built-in configurations (``hrcmap certify --example NAME``).
EXAMPLES: dict[str, dict[str, Any]] = {
    "zhao2023-modes": {
        # Z23 section 4 values; K_Rd = 10 is hrcmap's default (the paper gives none).
        "model": {"K_Hp": 10.0, "K_Hd": 50.0, "K_Hf": 10.0, "K_HR": 30.0, "K_Rd": 10.0},
        "certify": {
            "mode_I": {"kind": "region", "K_nor": 10.0, "theta_mod": [_HALF - _EPS, _HALF]},
            "mode_II": {"kind": "region", "K_nor": 10.0, "theta_mod": [0.0, _EPS]},
            "mode_III": {"kind": "region", "K_nor": 10.0,
                         "theta_mod": [_EPS, _HALF - _EPS]},
            "mode_IV_largest_interval": {"kind": "region", "K_nor": 10.0,
                                         "theta_mod": [_HALF, math.pi], "search": "theta_mod"},
            "mode_I_robust_50pct": {"kind": "robust", "K_nor": 10.0,
                                    "theta_mod": PARAMETERS["theta_I"].default,
                                    **_HUMAN_50, "search": "box"},
            "mode_II_robust_50pct": {"kind": "robust", "K_nor": 10.0,
                                     "theta_mod": PARAMETERS["theta_II"].default,
                                     **_HUMAN_50, "search": "box"},
            "mode_III_robust_50pct": {"kind": "robust", "K_nor": 10.0,
                                      "theta_mod": PARAMETERS["theta_III"].default,
                                      **_HUMAN_50, "search": "box"},
            "mode_IV_robust_50pct": {"kind": "robust", "K_nor": 10.0,
                                     "theta_mod": PARAMETERS["theta_IV"].default,
                                     **_HUMAN_50, "search": "box"},
            "switch_I_II_III": {"kind": "switching", "modes": [1, 2, 3]},
            "switch_I_II_III_robust_20pct": {
                "kind": "switching", "modes": [1, 2, 3],
                **{k: [0.8 * (lo + hi) / 2, 1.2 * (lo + hi) / 2]
                   for k, (lo, hi) in _HUMAN_50.items()}},
            "switch_I_IV": {"kind": "switching", "modes": [1, 2, 3, 4]},
            "dwell_I_IV": {"kind": "dwell", "modes": [1, 2, 3, 4]},
            # theta = 2.0 is past the flutter boundary (~1.799 at K_Rd = 10): a known
            # unstable vertex, so this family must come out not certified.
            "mode_IV_2.0_flutter": {"kind": "region", "K_nor": 10.0, "theta_mod": [1.75, 2.0]},
            "switch_I_IV_theta_IV_2.0": {"kind": "switching", "modes": [1, 2, 3, 4],
                                         "theta_IV": 2.0},
            "sampled_III_125Hz": {"kind": "sampled", "K_nor": 10.0,
                                  "theta_mod": PARAMETERS["theta_III"].default,
                                  "rate_hz": 125.0},
            "sampled_III_velocity_125Hz": {"kind": "sampled", "K_nor": 10.0,
                                           "theta_mod": PARAMETERS["theta_III"].default,
                                           "rate_hz": 125.0, "law": "velocity"},
            "sampled_III_velocity_500Hz": {"kind": "sampled", "K_nor": 10.0,
                                           "theta_mod": PARAMETERS["theta_III"].default,
                                           "rate_hz": 500.0, "law": "velocity"},
        },
    },
}


def example_config(name: str) -> dict[str, Any]:
    """A built-in configuration by name (a deep copy)."""
    if name not in EXAMPLES:
        raise InputError("--example", f"unknown example '{name}'{suggest(name, EXAMPLES)}; "
                         "choose one of " + ", ".join(EXAMPLES))
    import copy

    return copy.deepcopy(EXAMPLES[name])
