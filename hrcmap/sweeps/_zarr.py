"""Zarr storage backend for sweep results (``RUN_DIR/sweep.zarr``).

The store is created once, with every variable's full shape and the chunk layout of the
run, and without data (a dask-backed template written with ``compute=False``). Each chunk
of work then writes exactly one Zarr chunk of every variable with
``to_zarr(region=...)``, and only after that its completion marker
``RUN_DIR/chunks/<id>.done``. A run killed at any moment therefore leaves finished
chunks marked and unfinished ones unmarked; a resumed run recomputes only the latter,
and since chunk writes are aligned to Zarr chunks, independent workers never write the
same Zarr chunk.
"""

from __future__ import annotations

import os
from pathlib import Path

import dask.array as da
import numpy as np
import xarray as xr

__all__ = ["create_store", "write_chunk", "open_store", "done_chunks", "mark_done"]

STORE = "sweep.zarr"
MARKERS = "chunks"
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
    (run_dir / MARKERS).mkdir(exist_ok=True)


def write_chunk(run_dir: Path, dims, region: tuple[slice, ...],
                values: dict[str, np.ndarray]) -> None:
    """Write one chunk of every variable into its region of the store."""
    ds = xr.Dataset({k: (dims, v) for k, v in values.items()})
    ds.to_zarr(run_dir / STORE, region=dict(zip(dims, region, strict=True)),
               consolidated=False)


def mark_done(run_dir: Path, chunk_id: int) -> None:
    """Atomically mark a chunk finished (rename is atomic on POSIX)."""
    tmp = run_dir / MARKERS / f".{chunk_id}.tmp"
    tmp.write_text("")
    os.replace(tmp, run_dir / MARKERS / f"{chunk_id}.done")


def done_chunks(run_dir: Path) -> set[int]:
    d = run_dir / MARKERS
    if not d.is_dir():
        return set()
    return {int(p.stem) for p in d.glob("*.done")}


def open_store(run_dir: Path) -> xr.Dataset:
    """Open a run's dataset lazily.

    **Arguments:**

    - `run_dir`: the run directory (str or :class:`~pathlib.Path`) holding ``sweep.zarr``.

    **Returns:** :class:`xarray.Dataset` backed by dask, one dimension per swept parameter
    (its values as coordinates); variables of unfinished chunks hold their fill values
    (NaN, -1 or False).
    """
    return xr.open_zarr(Path(run_dir) / STORE, consolidated=False)
