"""``hrcmap check``: verify a run directory (markers, checksums, store, manifest)."""

from __future__ import annotations

import click

from ._runpath import RunPath

__all__ = ["command"]


@click.command("check")
@click.argument("run_dir", type=RunPath())
def command(run_dir):
    """Verify RUN_DIR without changing it: every finished chunk's files against the
    checksums in its marker, the store's metadata, the manifest and the coordinates.

    Exit 0 if the run is whole and intact, 1 with one line per problem otherwise
    (`hrcmap sweep ... --resume` recomputes damaged and missing chunks), 2 if RUN_DIR
    holds no run.
    """
    from ..sweeps import check_run

    problems, n_ok = check_run(run_dir)
    for line in problems:
        click.echo(f"{run_dir}: {line}", err=True)
    if problems:
        raise SystemExit(1)
    click.echo(f"ok: {run_dir}: {n_ok} chunks verified")
