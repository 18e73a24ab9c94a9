"""``hrcmap report``: an HTML and a PDF report of one sweep run."""

from __future__ import annotations

from pathlib import Path

import click

from ._runpath import RunPath

__all__ = ["command"]


@click.command("report")
@click.argument("run_dir", type=RunPath())
@click.option("--format", "formats", default="html,pdf", show_default=True,
              help="comma-separated output formats: html, pdf")
@click.option("--validation", type=click.Path(path_type=Path), default=None,
              help="output folder of hrcmap validate (validation.json, point_<i>.png) to "
                   "show; default: RUN_DIR or RUN_DIR/validation when they have one")
def command(run_dir, formats, validation):
    """Write RUN_DIR/report.html (self-contained) and RUN_DIR/report.pdf: configuration and
    versions, stability map with the exact and paper-criterion boundaries and the mode
    regions, flutter highlighted, equilibrium force, simulated maps, certificates and
    validation when present, and a table of cross-checks. Runs of kind otg or penducobot get
    their configuration, versions and a map of every stored variable. RUN_DIR must be a
    complete run (manifest.json says complete); each file replaces its target atomically."""
    from ..reports import write_report

    for path in write_report(run_dir, formats, validation).values():
        click.echo(f"wrote {path}")
