"""``hrcmap explore``: a local web page over one run (map, hover, click, slider)."""

from __future__ import annotations

from pathlib import Path

import click

from .._errors import InputError
from ._runpath import RunPath

__all__ = ["command"]


@click.command("explore")
@click.argument("run_dir", type=RunPath())
@click.option("--port", default=8050, show_default=True, type=click.IntRange(0, 65535),
              help="TCP port to listen on (0: any free one; the URL is printed)")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="address to bind; the default keeps the page on this machine")
def command(run_dir, port, host):
    """Serve an interactive page over RUN_DIR: the map of any stored variable with the
    exact and criterion boundaries and mode regions, hover values, and for a clicked
    point its eigenvalues, simulated response and certificate, with a parameter slider.
    Stops with Ctrl+C."""
    try:
        import bokeh  # noqa: F401
    except ImportError:
        raise InputError("explore", "needs Bokeh: pip install 'hrcmap[explore]'") from None
    from ..reports._explore import Explorer, check_address, serve
    from ..sweeps import Run
    from ..sweeps._runs import run_lock

    # A URL (object storage) is checked by Run.open below, with the other readers' message.
    if isinstance(run_dir, Path) and not run_dir.is_dir():
        raise InputError("RUN_DIR", f"{run_dir} is not a folder holding an hrcmap run")
    check_address(host, port)  # a busy port or a foreign host: before the run is loaded
    with run_lock(run_dir, exclusive=False, create=False):
        ex = Explorer(Run.open(run_dir))  # the page works from this in-memory copy
    serve(ex, host, port, ready=lambda url: click.echo(
        f"serving {run_dir} at {url} (Ctrl+C stops)"))  # returns on Ctrl+C or SIGTERM
    click.echo("stopped")
