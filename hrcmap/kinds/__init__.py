"""Model kinds: one file per kind, one line each in :data:`KINDS` (docs/model.md).

A kind declares its parameters, outputs, options and capabilities
(:class:`~hrcmap.kinds.base.Kind`); the sweep, certify, validate and report commands ask
the kind, never its name. To add one: write ``hrcmap/kinds/NAME.py`` with a :class:`Kind`
subclass and add one line below. From Python, :func:`register` adds a kind for the
session (e.g. a controller defined in a notebook) so that the sweep API can run it.

Public API: :data:`KINDS`, :func:`get`, :func:`register`, :class:`Kind`, :class:`Output`,
:class:`ParamSpec`, :data:`CAPABILITIES`.
"""

from __future__ import annotations

from .._errors import InputError, suggest
from .admittance import Admittance
from .base import CAPABILITIES, Kind, Output, ParamSpec
from .coupled import Coupled
from .linear import Linear
from .otg import Otg
from .penducobot import Penducobot

__all__ = ["KINDS", "get", "register", "Kind", "Output", "ParamSpec", "CAPABILITIES"]

#: The registry: name -> kind.
KINDS: dict[str, Kind] = {
    "coupled": Coupled(),
    "admittance": Admittance(),
    "linear": Linear(),
    "otg": Otg(),
    "penducobot": Penducobot(),
}


def get(name, field: str = "model.kind") -> Kind:
    """The registered kind called `name`; :class:`InputError` on `field` otherwise."""
    if not isinstance(name, str) or name not in KINDS:
        raise InputError(field, f"unknown kind {name!r}" + suggest(str(name), KINDS)
                         + f"; choose one of {', '.join(KINDS)}")
    return KINDS[name]


def register(kind: Kind, *, replace: bool = False) -> Kind:
    """Add `kind` (an instance of a :class:`Kind` subclass) to :data:`KINDS`.

    **Arguments:**

    - `kind`: the kind; its ``name`` is its key (``[model] kind = NAME``).
    - `replace`: allow replacing a registered kind of the same name.

    **Returns:** `kind`. A run made with a registered kind is read back in a later
    session only after the same kind is registered again.
    """
    if not isinstance(kind, Kind) or not kind.name:
        raise TypeError("register() takes an instance of a hrcmap.kinds.Kind subclass "
                        "with a name")
    if kind.name in KINDS and not replace:
        raise ValueError(f"kind {kind.name!r} is registered already; pass replace=True")
    KINDS[kind.name] = kind
    return kind
