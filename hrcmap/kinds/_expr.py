"""The entry language of the ``linear`` kind (docs/model.md §7.3): a re-export of the
configuration's one safe arithmetic language, :mod:`hrcmap._numbers` (which also reads
numbers such as ``"pi/2"``), kept at this path for the kinds that use it."""

from __future__ import annotations

from .._numbers import (
    CONSTANTS,
    FUNCTIONS,
    MAX_DEPTH,
    MAX_LENGTH,
    OUTPUT_NAMES,
    RESERVED,
    STATE_SUFFIXES,
    Expr,
    check_name,
    compile_expr,
    reserved_names,
)

__all__ = ["Expr", "compile_expr", "check_name", "FUNCTIONS", "CONSTANTS", "RESERVED",
           "OUTPUT_NAMES", "STATE_SUFFIXES", "MAX_LENGTH", "MAX_DEPTH", "reserved_names"]
