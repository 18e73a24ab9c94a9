"""``hrcmap params``: list every parameter a config may set or sweep."""

from __future__ import annotations

import click

__all__ = ["command"]


@click.command("params")
def command():
    """List the model and switching parameters with defaults, ranges and meaning."""
    from ..sim._params import PARAMETERS, POLAR

    for spec in [*PARAMETERS.values(), *POLAR.values()]:
        lo = "(" if spec.lo_open else "["
        click.echo(f"{spec.name:18s} {spec.default:<10g} {lo}{spec.lo:g}, {spec.hi:g}]  "
                   f"{spec.unit:10s} {spec.doc}")
