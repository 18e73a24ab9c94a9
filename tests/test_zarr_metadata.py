"""The sweep's store, written through zarr directly (:func:`hrcmap.sweeps._zarr.create_store`,
:func:`~hrcmap.sweeps._zarr.add_variables`), is byte for byte the store xarray's
``Dataset.to_zarr(compute=False)`` of a dask-backed template wrote before (issue 13): every
file, every ``zarr.json`` (dimension names, attributes and their order, ``_FillValue``,
fill values, codecs) and the coordinates' chunks.

The oracle is the xarray path itself, kept here as it was in hrcmap/sweeps/_zarr.py.
"""

from __future__ import annotations

from pathlib import Path

import dask.array as da
import numpy as np
import xarray as xr
import zarr.codecs as zc

from hrcmap.sweeps._zarr import (
    CODEC,
    STORE,
    add_variables,
    array_layout,
    create_store,
    open_store,
    store_variables,
    write_chunk,
)

_FILL = {"bool": False, "int8": -1, "int32": -1, "float64": np.nan}
DIMS = ("K_Rp", "K_Rf", "tau_f")
COORDS = {"K_Rp": np.linspace(0.0, 10.0, 7), "K_Rf": np.logspace(-3.0, 2.0, 5),
          "tau_f": np.array([0.01])}  # a linear, a log-spaced and a one-point axis
CHUNKS = (4, 5, 1)
VARIABLES = {"stable": ("bool", "", "exact verdict: every Re(lambda) < 0"),
             "mode": ("int8", "", "mode label 1-4; 0 undefined"),
             "switches": ("int32", "", "number of mode changes"),
             "spectral_abscissa": ("float64", "1/s", "max Re(lambda) of A")}
ATTRS = {"config_toml": "[model]\nK_Hp = 10.0\n", "config_hash": "ab" * 32,
         "hrcmap_version": "0.1.0", "kind": "coupled", "environment": "none"}


def _xarray_create(run_dir, dims, coords, chunks, variables, attrs):
    """hrcmap's create_store before issue 13: a dask template, ``to_zarr(compute=False)``."""
    shape = tuple(len(coords[d]) for d in dims)
    data_vars = {name: xr.Variable(dims, da.full(shape, _FILL[dt], dtype=dt, chunks=chunks),
                                   attrs={"units": unit, "description": doc})
                 for name, (dt, unit, doc) in variables.items()}
    ds = xr.Dataset(data_vars, coords={d: coords[d] for d in dims}, attrs=attrs)
    ds.to_zarr(Path(run_dir) / STORE, mode="w", compute=False, consolidated=False,
               encoding={n: {"chunks": chunks, "compressors": (zc.BloscCodec(**CODEC),)}
                         for n in variables})


def _xarray_add(run_dir, dims, shape, chunks, variables, attrs):
    """hrcmap's add_variables before issue 13 (codec: blosc, as the store's variables)."""
    tmpl = xr.Dataset(
        {name: (dims, da.full(shape, _FILL[dt], dtype=dt, chunks=chunks),
                {"units": unit, "description": doc})
         for name, (dt, unit, doc) in variables.items()}, attrs=dict(attrs))
    tmpl.to_zarr(Path(run_dir) / STORE, mode="a", compute=False, consolidated=False,
                 encoding={n: {"chunks": chunks, "compressors": (zc.BloscCodec(**CODEC),)}
                           for n in variables})


def _files(run_dir) -> dict[str, bytes]:
    root = Path(run_dir) / STORE
    return {str(p.relative_to(root)): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file()}


def _assert_same(ref, new):
    a, b = _files(ref), _files(new)
    assert sorted(a) == sorted(b)
    assert [k for k in a if a[k] != b[k]] == []


def test_create_store_writes_xarrays_bytes(tmp_path):
    ref, new = tmp_path / "ref", tmp_path / "new"
    _xarray_create(ref, DIMS, COORDS, CHUNKS, VARIABLES, ATTRS)
    create_store(new, DIMS, COORDS, CHUNKS, VARIABLES, ATTRS)
    files = _files(new)
    # every variable and coordinate has its metadata, the coordinates their one chunk
    assert {f"{n}/zarr.json" for n in [*VARIABLES, *DIMS]} | {"zarr.json"} <= set(files)
    assert {f"{d}/c/0" for d in DIMS} <= set(files)
    _assert_same(ref, new)
    # ... and reads back through xarray as before: coordinates, fill values, attributes
    ds = open_store(new)
    for d in DIMS:
        np.testing.assert_array_equal(ds[d].values, COORDS[d])
    assert ds.attrs == ATTRS and list(ds.attrs) == list(ATTRS)
    assert np.isnan(ds["spectral_abscissa"].values).all()
    assert ds["spectral_abscissa"].attrs == {"units": "1/s",
                                             "description": "max Re(lambda) of A"}
    assert ds["stable"].dtype == bool and ds["switches"].dtype == np.int32
    assert store_variables(new, DIMS) == sorted(VARIABLES)
    assert array_layout(new)["mode"] == ((7, 5, 1), CHUNKS)


def test_chunks_written_into_either_store_are_identical(tmp_path):
    ref, new = tmp_path / "ref", tmp_path / "new"
    _xarray_create(ref, DIMS, COORDS, CHUNKS, VARIABLES, ATTRS)
    create_store(new, DIMS, COORDS, CHUNKS, VARIABLES, ATTRS)
    rng = np.random.default_rng(0)
    region = (slice(4, 7), slice(0, 5), slice(0, 1))
    values = {"stable": rng.random((3, 5, 1)) > 0.5,
              "mode": rng.integers(0, 5, (3, 5, 1)).astype(np.int8),
              "switches": rng.integers(0, 1000, (3, 5, 1)).astype(np.int32),
              "spectral_abscissa": rng.normal(size=(3, 5, 1))}
    for run in (ref, new):
        write_chunk(run, DIMS, region, values)
    _assert_same(ref, new)
    np.testing.assert_array_equal(open_store(new)["switches"].values[4:], values["switches"])


def test_add_variables_writes_xarrays_bytes(tmp_path):
    extra = {"certified": ("bool", "", "an LMI certificate was found"),
             "margin": ("float64", "", "certificate margin"),
             "family": ("int8", "", "certificate family"),
             "iterations": ("int32", "", "solver iterations")}
    ref, new = tmp_path / "ref", tmp_path / "new"
    for run in (ref, new):
        create_store(run, DIMS, COORDS, CHUNKS, VARIABLES, ATTRS)
    _xarray_add(ref, DIMS, (7, 5, 1), CHUNKS, extra, ATTRS)
    add_variables(new, DIMS, (7, 5, 1), CHUNKS, extra, ATTRS)
    assert {f"{n}/zarr.json" for n in extra} <= set(_files(new))
    _assert_same(ref, new)
