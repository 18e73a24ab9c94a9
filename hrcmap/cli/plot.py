"""``hrcmap plot``: draw one variable of a run as a map with boundaries overlaid."""

from __future__ import annotations

from pathlib import Path

import click

from .._errors import InputError
from ._runpath import RunPath

__all__ = ["command"]


@click.command("plot")
@click.argument("run_dir", type=RunPath())
@click.argument("variable")
@click.option("--out", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="image file to write (.png, .pdf, .svg)")
def command(run_dir, variable, out):
    """Plot VARIABLE of RUN_DIR with the exact stability boundary, the paper-criterion
    boundary and the mode regions overlaid."""
    from ..reports import plot_map
    from ..sweeps import Run
    from ..sweeps._runs import check_out_path, location, run_lock

    check_out_path(out.parent, field="--out")
    if out.is_dir():
        raise InputError("--out", f"{out} is a folder; give an image file name")
    if not location(run_dir).is_dir():
        raise InputError("RUN_DIR", f"{run_dir} is not a folder holding an hrcmap run")
    with run_lock(run_dir, exclusive=False, create=False):
        ds = Run.open(run_dir).dataset()
        plot_map(ds, variable, out)
    click.echo(f"wrote {out}")
