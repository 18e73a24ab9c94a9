"""``hrcmap plot``: draw one variable of a run as a map with boundaries overlaid."""

from __future__ import annotations

import json
from pathlib import Path

import click

from .._errors import InputError

__all__ = ["command"]


@click.command("plot")
@click.argument("run_dir", type=click.Path(path_type=Path))
@click.argument("variable")
@click.option("--out", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="image file to write (.png, .pdf, .svg)")
def command(run_dir, variable, out):
    """Plot VARIABLE of RUN_DIR with the exact stability boundary, the paper-criterion
    boundary and the mode regions overlaid."""
    from ..reports import plot_map
    from ..sweeps import open_run

    if not (run_dir / "sweep.zarr").exists():
        raise InputError("RUN_DIR", f"{run_dir} holds no sweep.zarr; run `hrcmap sweep` first")
    manifest = run_dir / "manifest.json"
    if manifest.is_file() and not json.loads(manifest.read_text()).get("complete"):
        raise InputError("RUN_DIR", f"{run_dir} is not complete; finish it with "
                                    "`hrcmap sweep ... --resume` first")
    ds = open_run(run_dir)
    plot_map(ds, variable, out)
    click.echo(f"wrote {out}")
