"""``hrcmap demo``: the main job on the built-in defaults (the zhao2023 reproduction)."""

from __future__ import annotations

from pathlib import Path

import click

__all__ = ["command"]


@click.command("demo")
@click.option("--out", default="runs/demo", show_default=True,
              type=click.Path(file_okay=False, path_type=Path))
@click.option("--quick", is_flag=True, help="reduced grids (seconds instead of a minute)")
def command(out, quick):
    """Reproduce Zhao et al. 2023 on the built-in defaults: the sweeps, certificates,
    MuJoCo validation of chosen points, and one HTML + PDF report (resumed if present)."""
    from ..reports import reproduce_zhao2023

    paths = reproduce_zhao2023(out / "zhao2023", quick=quick, progress=click.echo)
    click.echo(f"report: {paths['html']}")
    click.echo(f"report: {paths['pdf']}")
