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
import pytest
import xarray as xr
import zarr.codecs as zc
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hrcmap.sweeps import _zarr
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


def _zarr_write(run_dir, region, values):
    """The oracle: zarr's own write of each variable's region (what write_chunk did)."""
    import zarr

    group = zarr.open_group(Path(run_dir) / STORE, mode="r+", zarr_format=3)
    for name, value in values.items():
        group[name][region] = value


def _chunk_values(rng, shape, nan=0.0, fill=False):
    """Values of the four test variables over `shape`; `fill`: every one its fill value
    (NaN, False, 0, 0: zarr stores no such chunk)."""
    if fill:
        return {"stable": np.zeros(shape, bool), "mode": np.zeros(shape, np.int8),
                "switches": np.zeros(shape, np.int32),
                "spectral_abscissa": np.full(shape, np.nan)}
    x = rng.normal(size=shape)
    x[rng.random(shape) < nan] = np.nan
    return {"stable": rng.random(shape) > 0.5,
            "mode": rng.integers(0, 5, shape).astype(np.int8),
            "switches": rng.integers(-1000, 1000, shape).astype(np.int32),
            "spectral_abscissa": x}


def test_local_chunk_writes_are_zarrs_bytes(tmp_path, monkeypatch):
    """write_chunk writes a local store's chunk files without zarr (speed): every file is
    the one zarr writes, for whole chunks, the grid's edge (padded with the fill value),
    chunks all of the fill value (not stored; a stored one removed), -0.0 against a NaN
    fill, and after overwriting a chunk."""
    ref, new = tmp_path / "ref", tmp_path / "new"
    for run in (ref, new):
        create_store(run, DIMS, COORDS, CHUNKS, VARIABLES, ATTRS)
    # every write below must take the direct path: zarr's is not there to fall back on
    monkeypatch.setattr(_zarr, "_open_group", lambda *a: pytest.fail("went through zarr"))
    rng = np.random.default_rng(1)
    whole, edge = (slice(0, 4), slice(0, 5), slice(0, 1)), (slice(4, 7), slice(0, 5), slice(0, 1))
    steps = [(whole, _chunk_values(rng, (4, 5, 1), nan=0.3)),
             (edge, _chunk_values(rng, (3, 5, 1), nan=1.0)),   # float part all NaN
             (whole, _chunk_values(rng, (4, 5, 1), fill=True)),  # removes the files above
             (edge, {"spectral_abscissa": np.full((3, 5, 1), -0.0),
                     "stable": np.ones((3, 5, 1), bool)})]
    for i, (region, values) in enumerate(steps):
        _zarr_write(ref, region, values)
        written = write_chunk(new, DIMS, region, values)
        _assert_same(ref, new)
        # what write_chunk answers is each file's bytes (None: not stored), for checksums
        key = "/".join(["c", *(str(r.start // c) for r, c in zip(region, CHUNKS, strict=True))])
        assert set(written) == set(values)
        for name, data in written.items():
            path = new / STORE / name / key
            assert (data is None and not path.exists()) or data == path.read_bytes()
        if i == 2:
            assert not any(k.endswith("c/0/0/0") for k in _files(new) if "/zarr.json" not in k)
    ds = open_store(new)
    np.testing.assert_array_equal(ds["spectral_abscissa"].values[4:], -0.0)
    assert np.signbit(ds["spectral_abscissa"].values[4:]).all()


def test_local_chunk_writes_follow_zarrs_write_empty_chunks(tmp_path):
    import zarr

    ref, new = tmp_path / "ref", tmp_path / "new"
    for run in (ref, new):
        create_store(run, DIMS, COORDS, CHUNKS, VARIABLES, ATTRS)
    region = (slice(0, 4), slice(0, 5), slice(0, 1))
    values = _chunk_values(None, (4, 5, 1), fill=True)
    with zarr.config.set({"array.write_empty_chunks": True}):
        _zarr_write(ref, region, values)
        write_chunk(new, DIMS, region, values)
    _assert_same(ref, new)
    assert "stable/c/0/0/0" in _files(new)


def test_a_chunk_folder_removed_after_a_write_is_made_again(tmp_path):
    """Chunk folders are made once per process: a store removed and made again at the
    same path (a folder the process made before is gone) is still written, the same
    bytes as zarr's."""
    import shutil

    ref, new = tmp_path / "ref", tmp_path / "new"
    region = (slice(0, 4), slice(0, 5), slice(0, 1))
    values = _chunk_values(np.random.default_rng(3), (4, 5, 1))
    create_store(new, DIMS, COORDS, CHUNKS, VARIABLES, ATTRS)
    write_chunk(new, DIMS, region, values)
    assert (new / STORE / "stable" / "c" / "0" / "0") in _zarr._FOLDERS
    shutil.rmtree(new)
    for run in (ref, new):
        create_store(run, DIMS, COORDS, CHUNKS, VARIABLES, ATTRS)
    _zarr_write(ref, region, values)
    write_chunk(new, DIMS, region, values)
    _assert_same(ref, new)
    assert "stable/c/0/0/0" in _files(new)


def test_a_zstd_store_is_written_by_zarr(tmp_path):
    """A layout the direct writer does not handle (an older run's zstd) goes through zarr."""
    import zarr

    ref, new = tmp_path / "ref", tmp_path / "new"
    for run in (ref, new):
        group = zarr.open_group(run / STORE, mode="w", zarr_format=3)
        group.create("x", shape=(7, 5), chunks=(4, 5), dtype="float64", fill_value=np.nan,
                     compressors=(zc.ZstdCodec(level=0),), dimension_names=("a", "b"))
    values = {"x": np.random.default_rng(2).normal(size=(3, 5))}
    _zarr_write(ref, (slice(4, 7), slice(0, 5)), values)
    write_chunk(new, ("a", "b"), (slice(4, 7), slice(0, 5)), values)
    _assert_same(ref, new)
    np.testing.assert_array_equal(open_store(new)["x"].values[4:], values["x"])


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_direct_chunk_writes_match_zarr_on_random_layouts(tmp_path_factory, data):
    """Property: for any grid (1-3 dimensions, edges included), chunk shape, dtype and
    values (NaN, fill values, -0.0 mixed in), writing every chunk in a random order, some
    twice, leaves the same files as zarr's own writes."""
    import zarr

    ndim = data.draw(st.integers(1, 3))
    shape = tuple(data.draw(st.lists(st.integers(1, 9), min_size=ndim, max_size=ndim)))
    chunks = tuple(data.draw(st.integers(1, s)) for s in shape)
    dtype = np.dtype(data.draw(st.sampled_from(["bool", "int8", "int32", "float64"])))
    dims = tuple(f"d{i}" for i in range(ndim))
    tmp = tmp_path_factory.mktemp("layout")
    ref, new = tmp / "ref", tmp / "new"
    for run in (ref, new):
        create_store(run, dims, {d: np.arange(float(s)) for d, s in zip(dims, shape,
                                                                         strict=True)},
                     chunks, {"v": (dtype.name, "", "")}, {})
    grid = [range(0, s, c) for s, c in zip(shape, chunks, strict=True)]
    regions = [tuple(slice(o, min(o + c, s)) for o, c, s in zip(origin, chunks, shape,
                                                                strict=True))
               for origin in np.array(np.meshgrid(*grid, indexing="ij")).reshape(ndim, -1).T]
    order = data.draw(st.permutations(list(range(len(regions)))))
    order += data.draw(st.lists(st.sampled_from(range(len(regions))), max_size=3))
    seed = data.draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    for i in order:
        region = regions[i]
        sub = tuple(r.stop - r.start for r in region)
        kind = rng.integers(3)  # 0 random, 1 all fill, 2 mixed with fill and -0.0
        if dtype.kind == "f":
            v = rng.normal(size=sub)
            if kind == 1:
                v[...] = np.nan
            elif kind == 2:
                v[rng.random(sub) < 0.5] = np.nan
                v[rng.random(sub) < 0.3] = -0.0
        elif dtype.kind == "b":
            v = (rng.random(sub) < 0.5) if kind != 1 else np.zeros(sub, bool)
        else:
            v = rng.integers(-100, 100, sub).astype(dtype) if kind != 1 else np.zeros(sub,
                                                                                       dtype)
        zarr.open_group(ref / STORE, mode="r+", zarr_format=3)["v"][region] = v
        write_chunk(new, dims, region, {"v": v})
    _assert_same(ref, new)


def test_part_of_a_chunk_is_merged_by_zarr(tmp_path):
    """A region that is part of a chunk inside the grid is not a whole chunk: it goes
    through zarr, which keeps the rest of the chunk's stored values."""
    ref, new = tmp_path / "ref", tmp_path / "new"
    for run in (ref, new):
        create_store(run, DIMS, COORDS, CHUNKS, VARIABLES, ATTRS)
    rng = np.random.default_rng(3)
    whole = (slice(0, 4), slice(0, 5), slice(0, 1))
    part = (slice(0, 4), slice(0, 2), slice(0, 1))  # starts on the chunk, ends inside it
    first, second = _chunk_values(rng, (4, 5, 1)), _chunk_values(rng, (4, 2, 1))
    for region, values in ((whole, first), (part, second)):
        _zarr_write(ref, region, values)
        write_chunk(new, DIMS, region, values)
    _assert_same(ref, new)
    got = open_store(new)["switches"].values[:4]
    np.testing.assert_array_equal(got[:, :2], second["switches"])
    np.testing.assert_array_equal(got[:, 2:], first["switches"][:, 2:])
