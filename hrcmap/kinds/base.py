"""The model-kind protocol: what a kind declares and what the sweep, certify, validate and
report commands ask of it.

A kind is one object (a :class:`Kind` subclass instance) that declares

- its **parameters**: one :class:`ParamSpec` each (name, default, admissible range, unit,
  meaning); a config may fix or sweep any of them;
- its **outputs**: one :class:`Output` each (dtype, unit, description) — a bool stays a
  bool in every kind;
- its **options**: what its ``[simulate]`` table may hold (:meth:`Kind.options`);
- its **capabilities**: a subset of :data:`CAPABILITIES` (linear analysis, certificates,
  exact integrator, UR5 validation, ...). A command asked to do what a kind cannot exits 2
  naming the capability (:meth:`Kind.require`).

Adding a kind is one file in :mod:`hrcmap.kinds` and one line in its registry
(:data:`hrcmap.kinds.KINDS`); nothing else compares kind names. A kind defined by its
config (``kind = "linear"``) is *bound* to that config by :meth:`Kind.bind`, which consumes
the ``[model]`` keys that define it and returns a configured instance.

Evaluation is a pure function of the per-point parameter arrays: a chunk gives the same
numbers wherever and whenever it runs, the basis of resume and distributed execution.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from .._errors import InputError, suggest
from ..sim._params import ParamSpec

__all__ = ["Kind", "Output", "ParamSpec", "CAPABILITIES", "DTYPES", "check_ranges"]

#: What a kind may be able to do, and the phrase a refusal uses.
CAPABILITIES: dict[str, str] = {
    "linear": "give its linear model A(p), b(p) (n-state linear analysis)",
    "certificates": "be certified (hrcmap certify RUN_DIR)",
    "sampled_certificates": "be certified as a sampled-data loop (hrcmap certify --periods)",
    "simulation": "be simulated ([simulate] table)",
    "exact_integrator": "use the exact (ZOH) integrator",
    "validation": "be validated on the UR5 in MuJoCo (hrcmap validate)",
    "stability_report": "show stability maps and cross-checks in a report",
    "environment": "take an environment (model.environment)",
}

#: The dtypes a stored variable may have.
DTYPES = ("bool", "int8", "int32", "float64")


@dataclasses.dataclass(frozen=True)
class Output:
    """One stored output variable of a kind.

    **Arguments:**

    - `dtype`: one of :data:`DTYPES`.
    - `unit`: its unit (``""`` for none, ``"1"`` for a count).
    - `description`: one line saying what it is (shown in reports and the store).
    """

    dtype: str
    unit: str
    description: str

    def __post_init__(self):
        if self.dtype not in DTYPES:
            raise ValueError(f"dtype {self.dtype!r} is not one of {DTYPES}")


def check_ranges(params: Mapping[str, ParamSpec], fixed: Mapping[str, Any],
                 axes: Mapping[str, Any]) -> None:
    """Check fixed values and sweep axes against their :class:`ParamSpec` ranges.

    **Arguments:**

    - `params`: the kind's parameters.
    - `fixed`: ``[model]`` values by name; `axes`: swept values by name (arrays).

    Raises :class:`InputError` naming ``model.NAME`` or ``sweep.NAME``.
    """
    for table, values in (("model", fixed), ("sweep", axes)):
        for name, v in values.items():
            spec = params[name]
            arr = np.asarray(v, dtype=float)
            field = f"{table}.{name}"
            if not np.all(np.isfinite(arr)):
                raise InputError(field, "must be finite")
            low = (arr <= spec.lo) if spec.lo_open else (arr < spec.lo)
            if np.any(low | (arr > spec.hi)):
                rel = ">" if spec.lo_open else ">="
                raise InputError(field, f"must be {rel} {spec.lo:g} and <= {spec.hi:g}: "
                                        f"{spec.doc}")
            if spec.integer and np.any(arr != np.round(arr)):
                raise InputError(field, "must be a whole number")


class Kind:
    """Base class of a model kind (see the module docstring for the protocol).

    Subclasses set :attr:`name`, :attr:`description`, :attr:`capabilities` and implement
    :meth:`parameters`, :meth:`outputs` and :meth:`evaluate`; the rest has defaults.
    """

    #: The registry name (``[model] kind = NAME``).
    name: ClassVar[str] = ""
    #: One line for ``hrcmap params`` and reports.
    description: ClassVar[str] = ""
    #: A subset of :data:`CAPABILITIES`.
    capabilities: ClassVar[frozenset[str]] = frozenset()
    #: The environments ``[model] environment`` may name (``("none",)``: none).
    environments: ClassVar[tuple[str, ...]] = ("none",)
    #: Points per chunk of work (memory is set by this, not by the grid size).
    chunk_size: ClassVar[int] = 1 << 12
    #: Keys of ``[model]`` that configure the kind itself rather than give values.
    model_keys: ClassVar[tuple[str, ...]] = ()

    # ------------------------------------------------------------------ declarations

    def parameters(self) -> Mapping[str, ParamSpec]:
        """The kind's parameters by name."""
        raise NotImplementedError

    def outputs(self, cfg) -> dict[str, Output]:
        """The stored variables of a run with config `cfg` (they may depend on its
        ``[simulate]`` table or on which parameters are swept)."""
        raise NotImplementedError

    def evaluate(self, swept: dict[str, np.ndarray], cfg) -> dict[str, np.ndarray]:
        """The outputs at the points `swept` (flat arrays of equal length, one per swept
        parameter): one flat array per name of :meth:`outputs`."""
        raise NotImplementedError

    # ------------------------------------------------------------------ defaults

    def bind(self, model: dict) -> tuple[Kind, dict]:
        """Configure the kind from its ``[model]`` table (for kinds defined by their
        config). **Returns:** ``(kind, rest)``: the configured kind and the ``[model]``
        entries that are parameter values."""
        return self, model

    def validate(self, fixed: dict, axes: dict) -> None:
        """Check fixed values and axes beyond their names (ranges, combinations)."""
        check_ranges(self.parameters(), fixed, axes)

    def options(self, sim: Any) -> dict | None:
        """Parse the ``[simulate]`` table (None: absent). Raises :class:`InputError`."""
        if sim is not None:
            self.require("simulation", "simulate")
        return None

    def check_certify_table(self, certify: Any, environment: str, fixed: dict) -> None:
        """Check a sweep config's ``[certify]`` table (kinds that can be certified)."""
        self.require("certificates", "certify")

    def chunk_points(self, cfg) -> int:
        """Points per chunk for a run with config `cfg`."""
        return self.chunk_size

    def defaults(self) -> dict[str, float]:
        """Every parameter's default value."""
        return {n: s.default for n, s in self.parameters().items()}

    def point_values(self, cfg, swept: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Every parameter's value at the points `swept`: defaults < ``[model]`` < sweep.

        **Returns:** name -> flat float64 array of the points' length.
        """
        n = len(next(iter(swept.values())))
        values: dict[str, Any] = self.defaults()
        values.update(cfg.fixed)
        values.update(swept)
        return {k: np.broadcast_to(np.asarray(v, dtype=np.float64), (n,))
                for k, v in values.items()}

    def environment(self, cfg) -> str:
        """The environment the points are evaluated in."""
        return cfg.environment

    def can(self, capability: str) -> bool:
        """Whether the kind has `capability` (a key of :data:`CAPABILITIES`)."""
        if capability not in CAPABILITIES:
            raise KeyError(capability)
        return capability in self.capabilities

    def require(self, capability: str, field: str) -> None:
        """Raise :class:`InputError` on `field` unless the kind has `capability`."""
        if not self.can(capability):
            from . import KINDS

            able = [k for k, v in KINDS.items() if capability in v.capabilities]
            raise InputError(field, f"kind '{self.name}' cannot {CAPABILITIES[capability]}"
                             + (f"; kinds that can: {', '.join(able)}" if able else ""))

    def variables(self, cfg) -> dict[str, tuple[str, str, str]]:
        """:meth:`outputs` as ``name -> (dtype, unit, description)`` (the store's form)."""
        return {k: (o.dtype, o.unit, o.description) for k, o in self.outputs(cfg).items()}

    def unknown_parameter(self, name: str, field: str) -> InputError:
        """The error for a name that is not one of the kind's parameters."""
        return InputError(field, "unknown parameter"
                          + suggest(name, [*self.parameters(), "kind", "environment",
                                           *self.model_keys])
                          + f"; `hrcmap params --kind {self.name}` lists them")

    def __repr__(self) -> str:
        return f"<hrcmap kind {self.name!r}>"
