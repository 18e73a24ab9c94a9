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

import importlib
from collections.abc import Iterator, MutableMapping

from .._errors import InputError, suggest
from .base import CAPABILITIES, Kind, Output, ParamSpec

__all__ = ["KINDS", "get", "register", "Kind", "Output", "ParamSpec", "CAPABILITIES"]

#: Built-in kinds: name -> (module, class). A kind's module is imported when the kind is
#: first used, so that a coupled sweep never pays for the penducobot's imports (scipy,
#: control, matplotlib) nor ``hrcmap --help`` for any kind's.
_BUILTIN = {
    "coupled": ("coupled", "Coupled"),
    "admittance": ("admittance", "Admittance"),
    "linear": ("linear", "Linear"),
    "otg": ("otg", "Otg"),
    "penducobot": ("penducobot", "Penducobot"),
}


class _Registry(MutableMapping):
    """name -> :class:`Kind`; built-in kinds are instantiated on first access."""

    def __init__(self, builtin: dict[str, tuple[str, str]]):
        self._lazy = dict(builtin)
        self._kinds: dict[str, Kind] = {}
        self._order = list(builtin)

    def __getitem__(self, name: str) -> Kind:
        if name not in self._kinds:
            if name not in self._lazy:
                raise KeyError(name)
            module, cls = self._lazy[name]
            self._kinds[name] = getattr(importlib.import_module(f"{__name__}.{module}"), cls)()
        return self._kinds[name]

    def __setitem__(self, name: str, kind: Kind) -> None:
        self._lazy.pop(name, None)
        self._kinds[name] = kind
        if name not in self._order:
            self._order.append(name)

    def __delitem__(self, name: str) -> None:
        if name not in self:
            raise KeyError(name)
        self._lazy.pop(name, None)
        self._kinds.pop(name, None)
        self._order.remove(name)

    def __contains__(self, name) -> bool:  # no import for a membership test
        return name in self._kinds or name in self._lazy

    def __iter__(self) -> Iterator[str]:
        return iter(list(self._order))

    def __len__(self) -> int:
        return len(self._order)

    def __repr__(self) -> str:
        return f"KINDS({', '.join(self._order)})"


#: The registry: name -> kind (a mapping; built-in kinds are imported on first access).
KINDS: MutableMapping[str, Kind] = _Registry(_BUILTIN)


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
