"""``hrcmap params``: list every parameter a config of one kind may set or sweep."""

from __future__ import annotations

import click

__all__ = ["command"]


#: The names of hrcmap.sweeps._kinds.KINDS, spelled out so that loading the CLI does not
#: import the simulators (tests/test_config.py checks they agree).
KIND_NAMES = ("coupled", "otg", "penducobot")


@click.command("params")
@click.option("--kind", "kind", type=click.Choice(KIND_NAMES), default="coupled",
              show_default=True, help="the model kind ([model] kind = ...) to list")
def command(kind):
    """List a kind's model and switching parameters with defaults, ranges and meaning."""
    from ..sweeps._kinds import KINDS

    for spec in KINDS[kind].parameters.values():
        # Coupled parameters carry unit and open/closed lower bound; module kinds a
        # 'positive' flag (lower bound excluded) and no unit.
        lo_open = getattr(spec, "lo_open", getattr(spec, "positive", False))
        lo = "(" if lo_open else "["
        click.echo(f"{spec.name:18s} {spec.default:<10g} {lo}{spec.lo:g}, {spec.hi:g}]  "
                   f"{getattr(spec, 'unit', ''):10s} {spec.doc}")
