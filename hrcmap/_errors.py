"""Errors raised on bad input. The CLI turns them into one line and exit code 2."""

from __future__ import annotations

import difflib
import json
import re

__all__ = ["InputError", "RunError", "suggest", "toml_key"]

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _one_line(text: str) -> str:
    """`text` with newlines and other unprintable characters escaped (``\\n``), so that an
    error message stays on one line whatever key or value it quotes."""
    text = str(text)
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class InputError(ValueError):
    """Bad user input: names the offending field and how to fix it.

    **Arguments:**

    - `field`: the configuration key or argument at fault (e.g. ``"model.K_Hd"``).
    - `message`: what is wrong and what to do about it.
    """

    def __init__(self, field: str, message: str):
        # One line whatever the input quotes (a TOML key may hold a newline).
        self.field = _one_line(field)
        self.message = _one_line(message)
        super().__init__(f"{self.field}: {self.message}")

    def __reduce__(self):  # pickled by worker processes: rebuilt from both fields
        return type(self), (self.field, self.message)


class RunError(Exception):
    """A run that could not be completed as asked (not bad input): one line, exit code 1.

    **Arguments:**

    - `field`: what is at fault (e.g. ``"--executor"``).
    - `message`: what happened and what to do.
    """

    def __init__(self, field: str, message: str):
        self.field = _one_line(field)
        self.message = _one_line(message)
        super().__init__(f"{self.field}: {self.message}")

    def __reduce__(self):
        return type(self), (self.field, self.message)


def suggest(name: str, choices) -> str:
    """Return ``" (did you mean 'x'?)"`` for the closest of `choices`, or ``""``."""
    choices = list(choices)
    same_case = [c for c in choices if c.lower() == name.lower()]
    close = same_case or difflib.get_close_matches(name, choices, n=1, cutoff=0.5)
    return f" (did you mean '{close[0]}'?)" if close else ""


def toml_key(key: str) -> str:
    """One part of a dotted TOML key as the user writes it: bare (``K_Rp``) or quoted
    (``"mode I"``, with TOML escapes), for naming a field in an error.

    **Arguments:**

    - `key`: the key, as parsed.

    **Returns:** the key as TOML text.
    """
    key = str(key)
    # JSON string escapes are valid TOML basic-string escapes.
    return key if _BARE_KEY.fullmatch(key) else json.dumps(key, ensure_ascii=False)
