"""Zarr storage backend for sweep results (``RUN_DIR/sweep.zarr``).

The store is created once, with every variable's full shape and the chunk layout of the
run, and without data (a dask-backed template written with ``compute=False``). Each chunk
of work then writes exactly one Zarr chunk of every variable with
``to_zarr(region=...)``; the run layer (:mod:`._runs`) then records the chunk files'
checksums in the chunk's marker. Chunk writes are aligned to Zarr chunks, so independent
workers never write the same Zarr chunk file.
"""

from __future__ import annotations

from pathlib import Path

import dask.array as da
import numpy as np
import xarray as xr

__all__ = ["create_store", "write_chunk", "open_store", "add_variables"]

STORE = "sweep.zarr"
_FILL = {"bool": False, "int8": -1, "int32": -1, "float64": np.nan}


def create_store(run_dir: Path, dims, coords: dict[str, np.ndarray], chunks: tuple[int, ...],
                 variables: dict[str, tuple[str, str, str]], attrs: dict) -> None:
    """Write the store's metadata and coordinates (no data)."""
    shape = tuple(len(coords[d]) for d in dims)
    data_vars = {}
    for name, (dtype, unit, doc) in variables.items():
        arr = da.full(shape, _FILL[dtype], dtype=dtype, chunks=chunks)
        data_vars[name] = xr.Variable(dims, arr, attrs={"units": unit, "description": doc})
    ds = xr.Dataset(data_vars, coords={d: coords[d] for d in dims}, attrs=attrs)
    encoding = {name: {"chunks": chunks} for name in variables}
    ds.to_zarr(run_dir / STORE, mode="w", compute=False, encoding=encoding, consolidated=False)


def write_chunk(run_dir: Path, dims, region: tuple[slice, ...],
                values: dict[str, np.ndarray]) -> None:
    """Write one chunk of every variable into its region of the store."""
    ds = xr.Dataset({k: (dims, v) for k, v in values.items()})
    ds.to_zarr(run_dir / STORE, region=dict(zip(dims, region, strict=True)),
               consolidated=False)


def add_variables(run_dir: Path, dims, shape: tuple[int, ...], chunks: tuple[int, ...],
                  variables: dict[str, tuple[str, str, str]], attrs: dict) -> None:
    """Create new (empty) variables in an existing store, leaving everything else as it was.

    `attrs` must be the store's current root attributes: xarray rewrites the root group's
    attributes on every metadata write, so they are passed through unchanged.
    """
    tmpl = xr.Dataset(
        {name: (dims, da.full(shape, _FILL[dt], dtype=dt, chunks=chunks),
                {"units": unit, "description": doc})
         for name, (dt, unit, doc) in variables.items()}, attrs=dict(attrs))
    tmpl.to_zarr(run_dir / STORE, mode="a", compute=False, consolidated=False,
                 encoding={n: {"chunks": chunks} for n in variables})


def open_store(run_dir: Path) -> xr.Dataset:
    """Open a run's dataset lazily.

    **Arguments:**

    - `run_dir`: the run directory (str or :class:`~pathlib.Path`) holding ``sweep.zarr``.

    **Returns:** :class:`xarray.Dataset` backed by dask, one dimension per swept parameter
    (its values as coordinates); variables of unfinished chunks hold their fill values
    (NaN, -1 or False).
    """
    return xr.open_zarr(Path(run_dir) / STORE, consolidated=False)
