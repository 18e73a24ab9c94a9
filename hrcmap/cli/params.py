"""``hrcmap params``: list every parameter a config of one kind may set or sweep."""

from __future__ import annotations

import click

__all__ = ["command"]


@click.command("params")
@click.option("--kind", "kind", default="coupled", show_default=True, metavar="NAME",
              help="the model kind ([model] kind = ...) to list: coupled, admittance, "
                   "linear, otg, penducobot")
def command(kind):
    """List a kind's parameters with defaults, admissible ranges, units and meaning."""
    from ..kinds import get

    k = get(kind, field="--kind")  # checked here: the registry is not imported at start-up
    click.echo(f"# {k.name}: {k.description}")
    if not k.parameters():
        click.echo("# its parameters are declared by the config, in [model.parameters]")
    for spec in k.parameters().values():
        lo = "(" if spec.lo_open else "["
        click.echo(f"{spec.name:18s} {spec.default:<10g} {lo}{spec.lo:g}, {spec.hi:g}]  "
                   f"{spec.unit:10s} {spec.doc}")
