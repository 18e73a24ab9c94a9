"""``hrcmap export RUN_DIR --format csv|parquet``: a run as one table, one row per grid point.

pandas builds the table (``Dataset.to_dataframe``: the swept parameters become columns, in
the run's dimension order, then the variables); Parquet goes through pyarrow (the
``hrcmap[export]`` extra). The file is written to a temporary name beside ``--out`` and
renamed over it (:mod:`hrcmap._io`), after every input has been checked.
"""

from __future__ import annotations

from pathlib import Path

import click

from .._errors import InputError, suggest
from ._runpath import RunPath

__all__ = ["command", "export_table", "run_table"]

FORMATS = ("csv", "parquet")


def _split(values) -> list[str]:
    out = []
    for v in values:
        out += [p.strip() for p in str(v).split(",") if p.strip()]
    return list(dict.fromkeys(out))


def run_table(ds, variables=None):
    """One row per grid point: the swept parameters, then `variables`.

    **Arguments:**

    - `ds`: a run's dataset (:meth:`hrcmap.sweeps.Run.dataset`).
    - `variables`: names of data variables (default: every one, sorted by name: the
      store does not keep an order).

    **Returns:** a :class:`pandas.DataFrame` with ``len = prod(grid)`` rows.

    **Raises:** :class:`InputError` (``--vars``) for a name that is not in the run.
    """
    names = sorted(ds.data_vars) if not variables else list(variables)
    for v in names:
        if v not in ds.data_vars:
            raise InputError("--vars", f"'{v}' is not a variable of the run"
                             + suggest(v, list(ds.data_vars))
                             + f"; it has {', '.join(ds.data_vars)}")
    dims = list(ds.dims)
    df = ds[names].to_dataframe(dim_order=dims).reset_index()
    return df[dims + names]


def export_table(run_dir, out, fmt: str = "csv", variables=None) -> tuple[Path, int, int]:
    """Write a run's table (:func:`run_table`) to `out` as CSV or Parquet, atomically.

    **Arguments:**

    - `run_dir`: a complete run folder (:meth:`hrcmap.sweeps.Run.open`).
    - `out`: the file to write; its folder must exist.
    - `fmt`: ``"csv"`` or ``"parquet"`` (needs pyarrow).
    - `variables`: the variables to export (default every one).

    **Returns:** ``(path, rows, columns)``. **Raises:** :class:`InputError` before anything
    is written.
    """
    from .._io import atomic_path, check_output_dir
    from ..sweeps import Run

    fmt = str(fmt).lower()
    if fmt not in FORMATS:
        raise InputError("--format", f"unknown format '{fmt}'; choose csv or parquet")
    out = Path(out)
    if out.is_dir():
        raise InputError("--out", f"{out} is a folder; give a file name")
    if not out.parent.is_dir():
        raise InputError("--out", f"{out.parent} is not a folder; create it first")
    check_output_dir(out.parent)
    if fmt == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise InputError("--format", "parquet needs pyarrow; pip install "
                                         "'hrcmap[export]', or use --format csv") from None
    ds = Run.open(run_dir).dataset()
    df = run_table(ds, variables)
    with atomic_path(out) as tmp:
        if fmt == "csv":
            df.to_csv(tmp, index=False)
        else:
            df.to_parquet(tmp, index=False, engine="pyarrow")
    return out, len(df), df.shape[1]


@click.command("export")
@click.argument("run_dir", type=RunPath())
@click.option("--format", "fmt", type=click.Choice(FORMATS), default="csv",
              show_default=True, help="file format (parquet needs pyarrow)")
@click.option("--vars", "variables", multiple=True, metavar="NAME[,NAME...]",
              help="variables to export (repeat or comma-separate; default: all)")
@click.option("--out", required=True, type=click.Path(path_type=Path),
              help="the file to write (.csv or .parquet)")
def command(run_dir, fmt, variables, out):
    """Export RUN_DIR as one table: a row per grid point, the swept parameters and the
    variables as columns."""
    path, rows, cols = export_table(run_dir, out, fmt, _split(variables) or None)
    click.echo(f"wrote {path}: {rows} rows x {cols} columns ({fmt})")
