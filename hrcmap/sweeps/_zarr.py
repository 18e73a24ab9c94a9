"""Zarr storage backend for sweep results (``RUN_DIR/sweep.zarr``).

The store is created once, with every variable's full shape and the chunk layout of the
run, and without data (a dask-backed template written with ``compute=False``). Each chunk
of work then writes exactly one Zarr chunk of every variable, through zarr directly (the
store's own array metadata: its codec, fill values); the run layer (:mod:`._runs`) then
records the chunk files' checksums in the chunk's marker. Chunk writes are aligned to
Zarr chunks, so independent workers never write the same Zarr chunk file.

New stores compress with blosc lz4 and byte shuffle (:data:`CODEC`): on the 12 analysis
variables it wrote ~2x faster than zstd level 0 (hrcmap 0.1's codec) and a quarter
smaller (27.7 against 37.5 bytes a point; ``benchmarks/bench_core.py --only scale``). A
store keeps the codec its metadata declares: chunks are written through that metadata, so
a resumed older run goes on writing zstd, and variables added later take the store's codec.

`run_dir` is a local path or an fsspec URL (:mod:`._location`); on object storage the
store is the URL ``RUN_DIR/sweep.zarr`` opened by zarr's ``FsspecStore``, whose chunk
objects hold the same bytes as a local store's chunk files.
"""

from __future__ import annotations

import asyncio
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # xarray, dask and zarr are imported where used (start-up time)
    import xarray as xr

from ._location import location

__all__ = ["create_store", "write_chunk", "open_store", "add_variables"]

STORE = "sweep.zarr"
_FILL = {"bool": False, "int8": -1, "int32": -1, "float64": np.nan}
#: Compressor of new stores: ``zarr.codecs.BloscCodec(**CODEC)`` (see the module docstring).
CODEC = {"cname": "lz4", "clevel": 5, "shuffle": "shuffle"}


def _compressors(like=None):
    """Zarr compressors for new arrays: those of the store's array `like`, else :data:`CODEC`."""
    import zarr.codecs as zc

    if like is not None:
        return like.compressors
    return (zc.BloscCodec(**CODEC),)


def _target(run_dir) -> dict:
    """``to_zarr``/``open_zarr`` arguments for the run's store: a path, or URL + options."""
    loc = location(run_dir) / STORE
    if loc.is_local:
        return {"store": loc.path}
    return {"store": loc.url, "storage_options": dict(loc.options)}


def create_store(run_dir, dims, coords: dict[str, np.ndarray], chunks: tuple[int, ...],
                 variables: dict[str, tuple[str, str, str]], attrs: dict) -> None:
    """Write the store's metadata and coordinates (no data)."""
    import dask.array as da
    import xarray as xr

    shape = tuple(len(coords[d]) for d in dims)
    data_vars = {}
    for name, (dtype, unit, doc) in variables.items():
        arr = da.full(shape, _FILL[dtype], dtype=dtype, chunks=chunks)
        data_vars[name] = xr.Variable(dims, arr, attrs={"units": unit, "description": doc})
    ds = xr.Dataset(data_vars, coords={d: coords[d] for d in dims}, attrs=attrs)
    encoding = {name: {"chunks": chunks, "compressors": _compressors()} for name in variables}
    ds.to_zarr(**_target(run_dir), mode="w", compute=False, encoding=encoding,
               consolidated=False)


def write_chunk(run_dir, dims, region: tuple[slice, ...],
                values: dict[str, np.ndarray]) -> None:
    """Write one chunk of every variable into its region of the store.

    Through zarr, not ``xarray.to_zarr(region=...)``: the same chunk files (the arrays'
    metadata sets dtype, codec and fill value; xarray adds no encoding to these variables)
    at a fraction of xarray's per-write cost, which was as large as the analysis itself.
    On object storage, xarray's region write also re-reads and checks the whole group one
    round trip after another (about 110 requests a chunk of the 12 analysis variables,
    against 50 here, most of them concurrent).
    """
    loc = location(run_dir)
    if not loc.is_local:
        from zarr.core.sync import sync

        sync(_write_remote(_target(loc), region, values))
        return
    group = _open_group(run_dir, "r+")
    for name, value in values.items():
        group[name][region] = value


def _open_group(run_dir, mode: str):
    """The store's root group, through zarr (a local path or an fsspec URL + options)."""
    import zarr

    return zarr.open_group(**_target(run_dir), mode=mode, zarr_format=3)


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
    attributes on every metadata write, so they are passed through unchanged. The new
    variables take the codec of the store's existing ones.
    """
    import dask.array as da
    import xarray as xr
    group = _open_group(run_dir, "r")
    like = next((a for n, a in group.arrays() if n not in dims), None)
    tmpl = xr.Dataset(
        {name: (dims, da.full(shape, _FILL[dt], dtype=dt, chunks=chunks),
                {"units": unit, "description": doc})
         for name, (dt, unit, doc) in variables.items()}, attrs=dict(attrs))
    tmpl.to_zarr(**_target(run_dir), mode="a", compute=False, consolidated=False,
                 encoding={n: {"chunks": chunks, "compressors": _compressors(like)}
                           for n in variables})


def open_store(run_dir) -> xr.Dataset:
    """Open a run's dataset lazily.

    **Arguments:**

    - `run_dir`: the run directory holding ``sweep.zarr``: str or :class:`~pathlib.Path`,
      or an fsspec URL such as ``s3://bucket/run``.

    **Returns:** :class:`xarray.Dataset` backed by dask, one dimension per swept parameter
    (its values as coordinates); variables of unfinished chunks hold their fill values
    (NaN, -1 or False).
    """
    import xarray as xr

    return xr.open_zarr(**_target(run_dir), consolidated=False)
