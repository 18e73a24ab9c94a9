"""Zarr storage backend for sweep results (``RUN_DIR/sweep.zarr``).

The store is created once, with every variable's full shape and the chunk layout of the
run, and without data (a dask-backed template written with ``compute=False``). Each chunk
of work then writes exactly one Zarr chunk of every variable with
``to_zarr(region=...)``; the run layer (:mod:`._runs`) then records the chunk files'
checksums in the chunk's marker. Chunk writes are aligned to Zarr chunks, so independent
workers never write the same Zarr chunk file.

`run_dir` is a local path or an fsspec URL (:mod:`._location`); on object storage the
store is the URL ``RUN_DIR/sweep.zarr`` opened by zarr's ``FsspecStore``, whose chunk
objects hold the same bytes as a local store's chunk files.
"""

from __future__ import annotations

import asyncio

import dask.array as da
import numpy as np
import xarray as xr

from ._location import location

__all__ = ["create_store", "write_chunk", "open_store", "add_variables"]

STORE = "sweep.zarr"
_FILL = {"bool": False, "int8": -1, "int32": -1, "float64": np.nan}


def _target(run_dir) -> dict:
    """``to_zarr``/``open_zarr`` arguments for the run's store: a path, or URL + options."""
    loc = location(run_dir) / STORE
    if loc.is_local:
        return {"store": loc.path}
    return {"store": loc.url, "storage_options": dict(loc.options)}


def create_store(run_dir, dims, coords: dict[str, np.ndarray], chunks: tuple[int, ...],
                 variables: dict[str, tuple[str, str, str]], attrs: dict) -> None:
    """Write the store's metadata and coordinates (no data)."""
    shape = tuple(len(coords[d]) for d in dims)
    data_vars = {}
    for name, (dtype, unit, doc) in variables.items():
        arr = da.full(shape, _FILL[dtype], dtype=dtype, chunks=chunks)
        data_vars[name] = xr.Variable(dims, arr, attrs={"units": unit, "description": doc})
    ds = xr.Dataset(data_vars, coords={d: coords[d] for d in dims}, attrs=attrs)
    encoding = {name: {"chunks": chunks} for name in variables}
    ds.to_zarr(**_target(run_dir), mode="w", compute=False, encoding=encoding,
               consolidated=False)


def write_chunk(run_dir, dims, region: tuple[slice, ...],
                values: dict[str, np.ndarray]) -> None:
    """Write one chunk of every variable into its region of the store.

    On object storage the arrays are written with zarr directly, all at once: xarray's
    region write first re-reads and checks the whole group, one round trip after another
    (about 110 requests a chunk of the 12 analysis variables, against 50 here, most of
    them concurrent). The chunk objects are the same bytes either way: the values are
    plain numpy arrays of the stored dtypes, with no encoding to apply.
    """
    loc = location(run_dir)
    if not loc.is_local:
        from zarr.core.sync import sync

        sync(_write_remote(_target(loc), region, values))
        return
    ds = xr.Dataset({k: (dims, v) for k, v in values.items()})
    ds.to_zarr(**_target(run_dir), region=dict(zip(dims, region, strict=True)),
               consolidated=False)


async def _write_remote(target: dict, region, values) -> None:
    from zarr.api.asynchronous import open_group

    group = await open_group(store=target["store"], mode="r+",
                             storage_options=target["storage_options"])

    async def one(name, v):
        arr = await group.getitem(name)
        await arr.setitem(region, np.asarray(v, dtype=arr.dtype))

    await asyncio.gather(*(one(n, v) for n, v in values.items()))


def add_variables(run_dir, dims, shape: tuple[int, ...], chunks: tuple[int, ...],
                  variables: dict[str, tuple[str, str, str]], attrs: dict) -> None:
    """Create new (empty) variables in an existing store, leaving everything else as it was.

    `attrs` must be the store's current root attributes: xarray rewrites the root group's
    attributes on every metadata write, so they are passed through unchanged.
    """
    tmpl = xr.Dataset(
        {name: (dims, da.full(shape, _FILL[dt], dtype=dt, chunks=chunks),
                {"units": unit, "description": doc})
         for name, (dt, unit, doc) in variables.items()}, attrs=dict(attrs))
    tmpl.to_zarr(**_target(run_dir), mode="a", compute=False, consolidated=False,
                 encoding={n: {"chunks": chunks} for n in variables})


def open_store(run_dir) -> xr.Dataset:
    """Open a run's dataset lazily.

    **Arguments:**

    - `run_dir`: the run directory holding ``sweep.zarr``: str or :class:`~pathlib.Path`,
      or an fsspec URL such as ``s3://bucket/run``.

    **Returns:** :class:`xarray.Dataset` backed by dask, one dimension per swept parameter
    (its values as coordinates); variables of unfinished chunks hold their fill values
    (NaN, -1 or False).
    """
    return xr.open_zarr(**_target(run_dir), consolidated=False)
