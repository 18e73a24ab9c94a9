"""The ``hrcmap`` command line: a thin layer over the package's public API.

click was chosen for the CLI (composable groups, usage errors already exit with 2, and
``CliRunner`` for in-process tests); tqdm for progress bars (no dependencies, degrades to
plain lines when stderr is not a terminal). Every :class:`hrcmap.InputError` raised below
becomes one line on stderr and exit code 2, with no traceback; so does an operating-system
error with a path (a full or read-only filesystem). A run that could not be completed
(:class:`hrcmap.sweeps.RunError`) is one line and exit code 1.
"""

from __future__ import annotations

import gc
import importlib
import os

import click

from .._errors import InputError, RunError

__all__ = ["cli", "main"]

#: True in the ``hrcmap`` process itself (:func:`main`), False where ``cli`` is called in
#: someone else's process (tests, a notebook).
_OWN_PROCESS = False

#: Sub-command modules; each defines a click object named ``command``.
_COMMAND_MODULES = ["sweep", "plot", "params", "demo", "certify", "validate", "penducobot", "otg",
                    "report", "reproduce", "check", "export", "examples", "compare"]


def _usage_line(exc: click.UsageError) -> str:
    """One line ``error: FIELD: MESSAGE`` for a click usage error (bad option value, missing
    or unknown option, unknown command, extra argument)."""
    param = getattr(exc, "param", None)
    path = exc.ctx.command_path if exc.ctx is not None else "hrcmap"
    if isinstance(exc, click.NoSuchOption):
        field, message = exc.option_name, exc.format_message().rstrip(".")
    elif isinstance(exc, click.BadParameter) and param is not None:
        field = (param.opts[0] if isinstance(param, click.Option) and param.opts
                 else param.human_readable_name)
        message = ("is required" if isinstance(exc, click.MissingParameter)
                   else exc.message.rstrip("."))
    else:
        message = exc.format_message().rstrip(".")
        field = "COMMAND" if message.startswith("No such command") else path.split()[-1]
    return f"error: {field}: {message}; see `{path} --help`"


class _Group(click.Group):
    def parse_args(self, ctx, args):
        try:
            return super().parse_args(ctx, args)
        except click.UsageError as exc:
            if isinstance(exc, getattr(click.exceptions, "NoArgsIsHelpError", ())):
                raise
            click.echo(_usage_line(exc), err=True)
            ctx.exit(2)

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except InputError as exc:
            click.echo(f"error: {exc.field}: {exc.message}", err=True)
            ctx.exit(2)
        except RunError as exc:
            click.echo(f"error: {exc.field}: {exc.message}", err=True)
            ctx.exit(1)
        except OSError as exc:
            # A full or read-only disk, a vanished folder: the path and the cause, one line.
            if exc.errno is None:
                raise
            where = exc.filename if exc.filename is not None else "I/O"
            click.echo(f"error: {where}: {exc.strerror or exc}", err=True)
            ctx.exit(2)
        except click.UsageError as exc:
            if isinstance(exc, getattr(click.exceptions, "NoArgsIsHelpError", ())):
                raise
            click.echo(_usage_line(exc), err=True)
            ctx.exit(2)
        except KeyboardInterrupt:
            # Ctrl-C: click would print "Aborted!" (exit 1). A sweep stops at once and keeps
            # every finished chunk (a marker is written after its chunk's files, so one cut
            # short is recomputed), so one line says how to go on; 130: the shell's SIGINT.
            hint = ("the chunks finished so far are kept; rerun it with --resume to finish"
                    if ctx.invoked_subcommand == "sweep" else "rerun it to finish")
            click.echo(f"error: interrupted: {hint}", err=True)
            ctx.exit(130)


@click.group(cls=_Group)
@click.version_option(package_name="hrcmap")
def cli():
    """hrcmap: stability, force and certificate maps of human-robot impedance control."""


_COMMAND_MODULES.append("explore")  # issue 12 (kept apart from the list: parallel edits)

for _name in _COMMAND_MODULES:
    cli.add_command(importlib.import_module(f"{__name__}.{_name}").command)


def _compilation_cache() -> None:
    """JAX's persistent compilation cache for the command line, unless the user set one.

    Compiling the analysis and simulation kernels costs about 1-2 s per process, more
    than a small sweep's compute; the cache (keyed by JAX on the program, the versions
    and the machine) turns that into a read. Set before JAX is imported (it reads the
    environment then); ``JAX_COMPILATION_CACHE_DIR=`` (empty) turns it off.
    """
    # JAX caches only programs that took >= 1 s to compile by default; ours take less.
    # Also under a cache folder of the user's own: with the default a worker compiled the
    # kernels on every run (~1.5 s of a simulated sweep's first chunk).
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")
    if "JAX_COMPILATION_CACHE_DIR" in os.environ:
        return
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = os.path.join(base, "hrcmap", "jax")


def freeze_imports() -> None:
    """In the ``hrcmap`` process only: mark every object made so far (by the imports, JAX's
    mostly) as permanent, so that no garbage collection walks them again: in this process,
    in its forked workers (whose pages stay shared) or at exit, where that walk took ~0.35 s
    (measured on the 2-core machine). Objects made later are collected and finalised as
    usual. Not in another program's process, whose objects it would keep for ever.
    """
    if _OWN_PROCESS:
        gc.freeze()


def main(argv=None):
    """Console-script entry point.

    **Arguments:**

    - `argv`: the arguments (default: ``sys.argv[1:]``).
    """
    from .._workers import one_malloc_arena

    global _OWN_PROCESS
    _OWN_PROCESS = True
    one_malloc_arena()  # before any thread starts (zarr's, JAX's)
    _compilation_cache()
    cli.main(args=argv, prog_name="hrcmap", standalone_mode=True)
