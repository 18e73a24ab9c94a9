"""Errors raised on bad input. The CLI turns them into one line and exit code 2."""

from __future__ import annotations

import difflib

__all__ = ["InputError", "RunError", "suggest"]


class InputError(ValueError):
    """Bad user input: names the offending field and how to fix it.

    **Arguments:**

    - `field`: the configuration key or argument at fault (e.g. ``"model.K_Hd"``).
    - `message`: what is wrong and what to do about it.
    """

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")


class RunError(Exception):
    """A run that could not be completed as asked (not bad input): one line, exit code 1.

    **Arguments:**

    - `field`: what is at fault (e.g. ``"--executor"``).
    - `message`: what happened and what to do.
    """

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")


def suggest(name: str, choices) -> str:
    """Return ``" (did you mean 'x'?)"`` for the closest of `choices`, or ``""``."""
    choices = list(choices)
    same_case = [c for c in choices if c.lower() == name.lower()]
    close = same_case or difflib.get_close_matches(name, choices, n=1, cutoff=0.5)
    return f" (did you mean '{close[0]}'?)" if close else ""
