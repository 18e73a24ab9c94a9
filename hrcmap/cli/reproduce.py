"""``hrcmap reproduce``: every run a paper's figures need, then one report."""

from __future__ import annotations

from pathlib import Path

import click

__all__ = ["command"]


@click.command("reproduce")
@click.argument("paper")
@click.option("--out", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="output folder (new, empty, or a reproduction of the same size: resumed)")
@click.option("--quick", is_flag=True, help="reduced grids (seconds, for tests)")
@click.option("--format", "formats", default="html,pdf", show_default=True,
              help="comma-separated report formats: html, pdf")
@click.option("--quiet", is_flag=True, help="print only the paths written")
def command(paper, out, quick, formats, quiet):
    """Reproduce PAPER's figures (zhao2023: Figs. 4a, 4b, 5, 6, 7, 8, 9) under --out and
    write OUT/report.html and OUT/report.pdf, each figure beside the paper's statement and
    what hrcmap finds beyond it."""
    from ..reports import reproduce

    progress = None if quiet else (lambda line: click.echo(line, err=True))
    paths = reproduce(paper, out, quick=quick, formats=formats, progress=progress)
    for key in ("html", "pdf"):
        if key in paths:
            click.echo(f"wrote {paths[key]}")
