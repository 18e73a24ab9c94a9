"""The click type of ``RUN_DIR`` arguments and ``sweep --out``: a local path or a URL.

A local path is converted as :class:`click.Path` converts it (a :class:`~pathlib.Path`);
``SCHEME://...`` stays a string (``Path`` would fold its ``//``) after its scheme and the
package that serves it are checked, so a bad scheme or a missing ``s3fs`` is one usage
line naming the option and the fix (exit 2) before anything is read or written.
"""

from __future__ import annotations

import re
from pathlib import Path

import click

from .._errors import InputError

# As hrcmap.sweeps._location.is_url; kept here so that `hrcmap --help` imports no sweeps.
_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.\-]*://")

__all__ = ["RunPath"]


class RunPath(click.ParamType):
    """A run directory: a local path (:class:`click.Path` options apply) or an fsspec URL.

    **Arguments:**

    - `path_kwargs`: passed to :class:`click.Path` for local paths (e.g. ``file_okay``).
    """

    name = "path"

    def __init__(self, **path_kwargs):
        self._path = click.Path(path_type=Path, **path_kwargs)

    def convert(self, value, param, ctx):
        """A :class:`~pathlib.Path` for a local path, the URL itself (str) for a URL.

        **Arguments:** `value`, `param`, `ctx`: as for any :class:`click.ParamType`.
        """
        if isinstance(value, str) and _URL.match(value):
            from ..sweeps._location import location

            field = param.opts[0] if isinstance(param, click.Option) and param.opts else (
                param.human_readable_name if param is not None else "RUN_DIR")
            try:
                location(value, field)
            except InputError as exc:
                self.fail(exc.message, param, ctx)
            return value
        return self._path.convert(value, param, ctx)
