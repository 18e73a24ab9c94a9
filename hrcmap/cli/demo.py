"""``hrcmap demo``: the main job on the built-in defaults (a sweep plus its maps)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import click

__all__ = ["command"]


@click.command("demo")
@click.option("--out", default="runs/demo", show_default=True,
              type=click.Path(file_okay=False, path_type=Path))
def command(out):
    """Run the zhao2023-fig4 sweep (resuming it if present) and draw its maps."""
    from ..reports import plot_map
    from ..sweeps import example_text, parse_config, run_sweep

    cfg = parse_config(tomllib.loads(example_text("zhao2023-fig4")))
    run_dir = out / "zhao2023-fig4"
    ds = run_sweep(cfg, run_dir, resume=(run_dir / "manifest.json").exists())
    for var in ("stable", "spectral_abscissa", "force_eq", "force_peak"):
        click.echo(f"wrote {plot_map(ds, var, out / f'{var}.png')}")
    click.echo(f"run: {run_dir}")
