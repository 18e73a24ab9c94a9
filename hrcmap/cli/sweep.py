"""``hrcmap sweep``: run or resume a parameter sweep into a run directory."""

from __future__ import annotations

import tomllib
from pathlib import Path

import click

from .._errors import InputError
from ._runpath import RunPath

__all__ = ["command"]


@click.command("sweep")
@click.argument("config", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--example", help="a built-in config instead of CONFIG (zhao2023-fig4, ...)")
@click.option("--out", required=True, type=RunPath(file_okay=False),
              help="run directory (new or empty; with --resume, the run to continue): a "
                   "folder or a URL such as s3://BUCKET/RUN (pip install 'hrcmap[s3]')")
@click.option("--set", "sets", multiple=True, metavar="NAME=VALUE",
              help="override a config value, e.g. K_Hd=40 or sweep.K_Rp.num=11")
@click.option("--resume", is_flag=True, help="finish an interrupted run (same config)")
@click.option("--chunk-points", type=int, default=None, help="points per chunk (memory)")
@click.option("--executor", type=click.Choice(["local", "dask"]), default="local",
              show_default=True, help="local or dask")
@click.option("--scheduler", default=None, help="Dask scheduler address (executor dask)")
@click.option("--workers", type=int, default=None,
              help="chunks computed at once by the local executor  [default: the cores]")
@click.option("--tls-ca", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="CA certificate (PEM) for a tls:// --scheduler")
@click.option("--tls-cert", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="this client's certificate (PEM) for a tls:// --scheduler")
@click.option("--tls-key", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="this client's private key (PEM) for a tls:// --scheduler")
@click.option("--allow-large", is_flag=True,
              help="start even if the estimated store is above 2 GB or the free space")
@click.option("--quiet", is_flag=True, help="no progress bar")
@click.option("--max-chunks", type=int, default=None, hidden=True)
def command(config, example, out, sets, resume, chunk_points, executor, scheduler, workers,
            tls_ca, tls_cert, tls_key, allow_large, quiet, max_chunks):
    """Sweep the parameters of CONFIG.toml over their grid and store the maps.

    Writes RUN_DIR/sweep.zarr (an xarray Dataset, dimensions named after the swept
    parameters) and RUN_DIR/manifest.json. Interrupt at any time; --resume computes only
    the chunks that are missing.

    A Dask scheduler runs whatever code it is sent: expose one beyond this machine only
    with TLS (--scheduler tls://HOST:PORT with --tls-ca, --tls-cert, --tls-key).
    """
    from ..sweeps import example_text, load_config, parse_config, run_sweep
    from ..sweeps._config import apply_set
    from ..sweeps._location import location
    from ..sweeps._zarr import store_variables
    from . import freeze_imports

    freeze_imports()
    if (config is None) == (example is None):
        raise InputError("CONFIG", "give a CONFIG.toml file or --example NAME (not both)")
    if example is not None:
        cfg = parse_config(apply_set(tomllib.loads(example_text(example)), sets))
    else:
        cfg = load_config(config, sets)
    run_sweep(cfg, out, resume=resume, chunk_points=chunk_points, executor=executor,
              scheduler=scheduler, progress=not quiet, max_chunks=max_chunks,
              allow_large=allow_large, workers=workers,
              tls={"ca": tls_ca, "cert": tls_cert, "key": tls_key}, dataset=False)
    n_vars = len(store_variables(out, cfg.dims))  # (through zarr: no xarray at start-up)
    click.echo(f"wrote {location(out) / 'sweep.zarr'}: {' x '.join(map(str, cfg.shape))} points "
               f"({', '.join(cfg.dims)}), {n_vars} variables")
