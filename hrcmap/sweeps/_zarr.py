"""Zarr storage backend for sweep results (``RUN_DIR/sweep.zarr``).

The store is created once, with every variable's full shape and the chunk layout of the
run, and without data (through zarr, with the metadata xarray's ``to_zarr`` wrote). Each chunk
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
import base64
import dataclasses
import struct
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # xarray and zarr are imported where used (start-up time)
    import xarray as xr

from ._location import location

__all__ = ["create_store", "write_chunk", "open_store", "add_variables", "store_variables",
           "array_layout"]

STORE = "sweep.zarr"
_FILL = {"bool": False, "int8": -1, "int32": -1, "float64": np.nan}
#: Compressor of new stores: ``zarr.codecs.BloscCodec(**CODEC)`` (see the module docstring).
CODEC = {"cname": "lz4", "clevel": 5, "shuffle": "shuffle"}


def _compressors(like=None):
    """Zarr compressors for new arrays: those of the store's array `like`, else :data:`CODEC`."""
    import zarr.codecs as zc

    if like is not None:  # blosc's typesize is the new array's own (as xarray wrote it)
        return tuple(dataclasses.replace(c, typesize=None) if isinstance(c, zc.BloscCodec)
                     else c for c in like.compressors)
    return (zc.BloscCodec(**CODEC),)


def _target(run_dir) -> dict:
    """``to_zarr``/``open_zarr`` arguments for the run's store: a path, or URL + options."""
    loc = location(run_dir) / STORE
    if loc.is_local:
        return {"store": loc.path}
    return {"store": loc.url, "storage_options": dict(loc.options)}


def create_store(run_dir, dims, coords: dict[str, np.ndarray], chunks: tuple[int, ...],
                 variables: dict[str, tuple[str, str, str]], attrs: dict) -> None:
    """Write the store's metadata and coordinates (no data).

    Through zarr directly, writing the metadata ``xarray.Dataset.to_zarr(compute=False)``
    wrote for a dask-backed template (every ``zarr.json`` byte-identical; guarded by
    ``tests/test_zarr_metadata.py``), so a sweep need not import xarray, pandas or dask.
    """
    import zarr

    shape = tuple(len(coords[d]) for d in dims)
    group = zarr.open_group(**_target(run_dir), mode="w", zarr_format=3)
    group.attrs.put(dict(attrs))  # (xarray writes the root attributes as one put)
    for d in dims:
        values = np.asarray(coords[d])
        # As xarray writes an in-memory coordinate: zarr's default chunks and codecs.
        arr = _create_array(group, d, (d,), values.shape, values.dtype, "auto", "auto", {})
        arr[...] = values
    compressors = _compressors()
    for name, (dtype, unit, doc) in variables.items():
        _create_array(group, name, dims, shape, np.dtype(dtype), chunks, compressors,
                      {"units": unit, "description": doc})


def _create_array(group, name: str, dims, shape, dtype: np.dtype, chunks, compressors,
                  attrs: dict):
    """One array as xarray creates it: fill value NaN for floats (with the CF attribute
    ``_FillValue``, base64 of its little-endian bytes, after the variable's own attributes),
    None (zarr's default: 0/False) otherwise; then the attributes in one put."""
    attrs = dict(attrs)
    fill = None
    if dtype.kind == "f":
        fill = np.nan
        attrs["_FillValue"] = base64.standard_b64encode(struct.pack("<d", fill)).decode()
    arr = group.create(name, shape=shape, dtype=dtype, fill_value=fill, chunks=chunks,
                       compressors=compressors, dimension_names=tuple(dims), overwrite=True,
                       config={})
    arr.attrs.put(attrs)
    return arr


def write_chunk(run_dir, dims, region: tuple[slice, ...],
                values: dict[str, np.ndarray]) -> dict[str, bytes | None]:
    """Write one chunk of every variable into its region of the store.

    **Returns:** the bytes written as each local chunk file, by variable (None: an
    all-fill chunk, no file), for the run layer's checksums without reading the files
    back; variables written through zarr (object storage, layouts
    :func:`_write_local_chunk` does not handle) are not in it.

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
        return {}
    group = None
    written = {}
    for name, value in values.items():
        data = _write_local_chunk(loc.path / STORE / name, region, value)
        if data is False:
            group = group if group is not None else _open_group(run_dir, "r+")
            group[name][region] = value
        else:
            written[name] = data
    return written


def remove_partial_writes(run_dir) -> int:
    """Remove the temporary files of chunk writes cut short (a worker killed between
    :func:`_write_local_chunk`'s write and its rename leaves ``*.partial`` beside the
    chunk files); the chunk itself is recomputed, its marker being missing.

    **Returns:** how many were removed (0 for a store on object storage, which has none).
    """
    loc = location(run_dir)
    if not loc.is_local or not (loc.path / STORE).is_dir():
        return 0
    stale = list((loc.path / STORE).rglob("*.partial"))
    for p in stale:
        p.unlink(missing_ok=True)
    return len(stale)


#: Per array folder: (zarr.json's mtime and size, its :func:`_local_layout`).
_LAYOUTS: dict = {}


def _local_layout(array_dir):
    """What :func:`_write_local_chunk` needs from a local array's ``zarr.json`` (cached
    while the file is unchanged), or None for a layout it leaves to zarr."""
    meta = array_dir / "zarr.json"
    try:
        st = meta.stat()
    except OSError:
        return None
    key = (st.st_mtime_ns, st.st_size)
    hit = _LAYOUTS.get(array_dir)
    if hit is not None and hit[0] == key:
        return hit[1]
    layout = _parse_layout(meta.read_text())
    _LAYOUTS[array_dir] = (key, layout)
    return layout


def _parse_layout(text: str):
    """(array shape, chunk shape, dtype, fill value, chunk key separator, blosc encoder or
    None) of an array whose chunks are plain little-endian bytes, optionally blosc-compressed, in a
    regular grid with zarr's default chunk keys; None for anything else (zarr writes it)."""
    import json

    import zarr.codecs as zc

    m = json.loads(text)
    grid, keys = m.get("chunk_grid", {}), m.get("chunk_key_encoding", {})
    if (m.get("zarr_format") != 3 or m.get("node_type") != "array"
            or m.get("storage_transformers") or grid.get("name") != "regular"
            or keys.get("name") != "default" or not isinstance(m.get("data_type"), str)):
        return None
    codecs = m.get("codecs") or []
    if not codecs or codecs[0].get("name") != "bytes" or len(codecs) > 2:
        return None
    if (codecs[0].get("configuration") or {}).get("endian", "little") != "little":
        return None
    blosc = None
    if len(codecs) == 2:
        if codecs[1].get("name") != "blosc":
            return None
        # zarr's own encoder for this configuration, so that the bytes are zarr's.
        blosc = getattr(zc.BloscCodec.from_dict(codecs[1]), "_blosc_codec", None)
        if blosc is None:
            return None
    try:
        dtype = np.dtype(m["data_type"]).newbyteorder("<")
    except TypeError:
        return None
    fill = m.get("fill_value")
    if isinstance(fill, str):
        fill = {"NaN": np.nan, "Infinity": np.inf, "-Infinity": -np.inf}.get(fill)
    if dtype.kind not in "biuf" or isinstance(fill, str | list | dict) or fill is None:
        return None
    shape = tuple(grid["configuration"]["chunk_shape"])
    sep = (keys.get("configuration") or {}).get("separator", "/")
    return tuple(m["shape"]), shape, dtype, np.asarray(fill, dtype=dtype), sep, blosc


def _all_fill(chunk: np.ndarray, fill: np.ndarray) -> bool:
    """zarr's test for a chunk it does not store (``NDBuffer.all_equal``): bit for bit
    against a zero fill (-0.0 is stored), else equal with NaN equal to NaN."""
    flat = chunk.reshape(-1)
    # Most chunks are decided by ~64 values (the first among them); only a chunk that may
    # be all fill is read whole.
    if not _all_fill_at(flat[::max(1, flat.size // 64)], fill):
        return False
    return _all_fill_at(chunk, fill)


def _all_fill_at(chunk: np.ndarray, fill: np.ndarray) -> bool:
    if fill.dtype.kind == "f" and fill == 0.0:
        void = "V" + str(chunk.dtype.itemsize)
        return bool(np.all(chunk.view(void) == fill.reshape(1).view(void)[0]))
    return bool(np.array_equal(chunk, np.broadcast_to(fill, chunk.shape), equal_nan=True))


def _write_local_chunk(array_dir, region: tuple[slice, ...], value) -> bool:
    """Write one whole Zarr chunk of a local array as zarr does, without zarr.

    zarr's write path (a thread hop per call, its asyncio codec pipeline) cost ~4x the blosc
    encoding itself for a 250k-point chunk of the 12 analysis variables (~70 against ~15 ms
    on one core of the 2-core machine). The same bytes: zarr's blosc encoder for the
    array's configuration, the chunk padded with the fill value past the grid's edge, an
    all-fill chunk not stored (and an old file removed) unless zarr's
    ``array.write_empty_chunks`` is set, the file replaced atomically
    (``tests/test_zarr_metadata.py`` compares every byte with zarr's own writes).

    **Returns:** the bytes of the chunk file written, None where the chunk is all fill
    (no file), or False, having written nothing, where the array's layout or the region
    is not one this handles (the caller writes it through zarr).
    """
    import os
    import uuid

    layout = _local_layout(array_dir)
    if layout is None:
        return False
    full, shape, dtype, fill, sep, blosc = layout
    value = np.asarray(value)
    if value.ndim != len(shape) or len(region) != len(shape):
        return False
    index = []
    for r, c, n, s in zip(region, shape, value.shape, full, strict=True):
        if r.step not in (None, 1) or r.start is None or r.start % c or r.stop - r.start != n:
            return False
        # a whole chunk, or the rest of the grid at its edge: never part of a chunk
        # (zarr would merge that with the chunk's stored values)
        if not (n == c or (n < c and r.stop == s)):
            return False
        index.append(r.start // c)
    if value.shape == shape:
        chunk = np.ascontiguousarray(value, dtype=dtype)
    else:  # the grid's edge: zarr pads the chunk with the fill value
        chunk = np.full(shape, fill, dtype=dtype)
        chunk[tuple(slice(0, n) for n in value.shape)] = value
    import zarr

    path = array_dir / sep.join(["c", *map(str, index)])
    if not zarr.config.get("array.write_empty_chunks") and _all_fill(chunk, fill):
        path.unlink(missing_ok=True)
        return None
    data = chunk.reshape(-1).view(np.uint8)
    encoded = blosc.encode(data) if blosc is not None else data
    if path.parent not in _FOLDERS:  # one mkdir a folder and process, not one a chunk file
        path.parent.mkdir(parents=True, exist_ok=True)
        _FOLDERS.add(path.parent)
    tmp = path.with_name(f"{path.name}.{uuid.uuid4().hex}.partial")
    try:
        try:
            tmp.write_bytes(encoded)
        except FileNotFoundError:  # the folder was removed since (a store made again)
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp.write_bytes(encoded)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return bytes(encoded)


#: Chunk folders this process made or found (a failed mkdir of an existing folder was
#: ~0.13 ms, 12 a chunk of the analysis variables: ~3 % of a chunk's time).
_FOLDERS: set = set()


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

    Through zarr, with the metadata xarray's ``to_zarr(mode="a", compute=False)`` wrote
    (:func:`_create_array`). `attrs` are the store's current root attributes: xarray
    rewrote them on every metadata write, zarr leaves the root ``zarr.json`` untouched;
    either way it keeps its bytes. The new variables take the codec of the store's
    existing ones.
    """
    del attrs  # (kept in the signature: the root attributes are not rewritten)
    group = _open_group(run_dir, "r+")
    like = next((a for n, a in group.arrays() if n not in dims), None)
    compressors = _compressors(like)
    for name, (dt, unit, doc) in variables.items():
        _create_array(group, name, dims, shape, np.dtype(dt), chunks, compressors,
                      {"units": unit, "description": doc})


def store_variables(run_dir, dims) -> list[str]:
    """The names of the store's variables (its arrays other than the coordinates `dims`),
    read through zarr: what ``open_store(run_dir).data_vars`` lists, without xarray.

    **Arguments:**

    - `run_dir`: the run directory holding ``sweep.zarr`` (a path or an fsspec URL).
    - `dims`: the run's dimension names (its coordinate arrays).

    **Returns:** list of variable names, sorted.
    """
    return sorted(n for n in array_layout(run_dir) if n not in dims)


def array_layout(run_dir) -> dict[str, tuple[tuple[int, ...], tuple[int, ...]]]:
    """Every array of the store (variables and coordinates) with its shape and chunk shape,
    through zarr (each array's metadata is parsed: damage to any raises).

    **Arguments:**

    - `run_dir`: the run directory holding ``sweep.zarr`` (a path or an fsspec URL).

    **Returns:** dict name -> (shape, chunks).
    """
    return {n: (tuple(a.shape), tuple(a.chunks)) for n, a in _open_group(run_dir, "r").arrays()}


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
