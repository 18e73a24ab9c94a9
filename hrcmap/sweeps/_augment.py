"""Adding per-point variables to a finished run, chunk by chunk (e.g. certificates).

The new variables use the run's own chunk plan, so memory stays bounded by a chunk and
each chunk is written to its own region, as in the sweep itself.
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Callable
from pathlib import Path

import dask.array as da
import numpy as np
import xarray as xr

from .._errors import InputError
from ._config import parse_config
from ._kinds import point_values
from ._run import MANIFEST, ChunkPlan, _chunk_inputs
from ._zarr import _FILL, STORE, open_store

__all__ = ["augment_run", "certify_run"]


def augment_run(run_dir: str | Path, compute: Callable[[dict, object], dict[str, np.ndarray]],
                variables: dict[str, tuple[str, str, str]], progress: bool = True) -> xr.Dataset:
    """Compute `variables` for every point of a complete run and add them to its store.

    **Arguments:**

    - `run_dir`: a run directory written by :func:`hrcmap.sweeps.run_sweep`.
    - `compute`: ``compute(values, cfg) -> {name: flat array}``, with `values` every
      parameter's flat per-point array and `cfg` the run's :class:`SweepConfig`.
    - `variables`: name -> (dtype, unit, description) of what `compute` returns.
    - `progress`: show a progress bar over the run's chunks.

    **Returns:** the run's dataset, reopened.
    """
    from tqdm.auto import tqdm

    run_dir = Path(run_dir)
    man_path = run_dir / MANIFEST
    if not man_path.is_file() or not (run_dir / STORE).exists():
        raise InputError("RUN_DIR", f"{run_dir} holds no hrcmap run")
    manifest = json.loads(man_path.read_text())
    if not manifest.get("complete"):
        raise InputError("RUN_DIR", f"{run_dir} is not complete; finish it with "
                                    "`hrcmap sweep ... --resume` first")
    ds = open_store(run_dir)
    cfg = parse_config(tomllib.loads(ds.attrs["config_toml"]))
    if cfg.kind != "coupled":
        raise InputError("RUN_DIR", f"certificates apply to the coupled model, not '{cfg.kind}'")
    plan = ChunkPlan(cfg.shape, tuple(manifest["chunks"]))
    template = xr.Dataset(
        {name: (cfg.dims, da.full(cfg.shape, _FILL[dt], dtype=dt, chunks=plan.chunks),
                {"units": unit, "description": doc})
         for name, (dt, unit, doc) in variables.items()})
    template.to_zarr(run_dir / STORE, mode="a", compute=False, consolidated=False,
                     encoding={n: {"chunks": plan.chunks} for n in variables})
    for cid in tqdm(range(plan.count), unit="chunk", disable=not progress, desc="certify"):
        region, block, swept = _chunk_inputs(cfg, plan, cid)
        values, _ = point_values(cfg, swept)
        out = compute(values, cfg)
        part = xr.Dataset({k: (cfg.dims, np.asarray(out[k]).reshape(block)) for k in variables})
        part.to_zarr(run_dir / STORE, region=dict(zip(cfg.dims, region, strict=True)),
                     consolidated=False)
    return open_store(run_dir)


def certify_run(run_dir: str | Path, periods=None, law: str = "acceleration",
                progress: bool = True) -> xr.Dataset:
    """Add per-point certificates to a run: ``certified``, ``decay_rate`` and, with
    `periods`, ``max_stable_period`` (design.md 3; :func:`hrcmap.analysis.certify_points`).

    **Arguments:**

    - `run_dir`: a complete coupled-model run.
    - `periods`: increasing candidate sample periods (s), or None for continuous time only.
    - `law`: ``"acceleration"`` (Z23 eq. 2 held over a period) or ``"velocity"`` (the UR5
      speed law of design.md 1.6) for the sampled-data model.
    - `progress`: show a progress bar.

    **Returns:** the run's dataset with the new variables.
    """
    from ..analysis import certify_points

    variables = {
        "certified": ("bool", "", "a float64-verified Lyapunov certificate exists (design 3)"),
        "decay_rate": ("float64", "1/s", "certified decay rate alpha (NaN: not certified)"),
    }
    if periods is not None:
        periods = np.asarray(periods, dtype=float)
        variables["max_stable_period"] = (
            "float64", "s", f"largest candidate sample period with a verified ZOH certificate "
                            f"({law} law; candidates {', '.join(f'{h:g}' for h in periods)})")

    def compute(values, cfg):
        return certify_points(values, environment=cfg.environment, periods=periods, law=law)

    return augment_run(run_dir, compute, variables, progress=progress)
