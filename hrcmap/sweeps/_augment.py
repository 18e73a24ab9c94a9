"""Adding per-point variables to a finished run, chunk by chunk (e.g. certificates).

The new variables use the run's own chunk plan, so memory stays bounded by a chunk and
each chunk is written to its own region, as in the sweep itself.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .._errors import InputError
from ._location import Location, location
from ._runs import (
    MARKERS,
    STORE,
    Run,
    chunk_record,
    run_lock,
    write_manifest,
    write_marker,
)
from ._zarr import add_variables, open_store, write_chunk

if TYPE_CHECKING:  # (xarray only where a dataset is returned: start-up time)
    import xarray as xr

__all__ = ["augment_run", "certify_run"]


def augment_run(run_dir: str | Path, compute: Callable[[dict, Run], dict[str, np.ndarray]],
                variables: dict[str, tuple[str, str, str]], progress: bool = True,
                capability: str = "certificates", desc: str = "augment") -> xr.Dataset:
    """Compute `variables` for every point of a complete run and add them to its store.

    Every root attribute and every existing variable stays byte-identical. The run's
    manifest lists the variables as ``augmenting`` until the last chunk is written, so a
    kill part-way leaves a readable run (readers do not see the partial variables) and
    the same call redoes them to the same result.

    **Arguments:**

    - `run_dir`: a run directory written by :func:`hrcmap.sweeps.run_sweep`.
    - `compute`: ``compute(values, run) -> {name: flat array}``, with `values` every
      parameter's flat per-point array (:meth:`Run.point_values`) and `run` the opened
      :class:`~hrcmap.sweeps._runs.Run` (its ``cfg``, ``environment``).
    - `variables`: name -> (dtype, unit, description) of what `compute` returns.
    - `progress`: show a progress bar over the run's chunks.
    - `capability`: what the run's kind must be able to do (:data:`hrcmap.kinds.CAPABILITIES`);
      a kind that cannot exits 2 naming the capability.
    - `desc`: the progress bar's label.

    **Returns:** the run's dataset, reopened.
    """
    from tqdm.auto import tqdm

    run_dir = location(run_dir)
    run = Run.open(run_dir, verify=False)  # refuse what is not a run before the lock file
    run.cfg.model.require(capability, "RUN_DIR")
    clash = [v for v in variables if v in run.cfg.model.variables(run.cfg)]
    if clash:
        raise InputError("variables", f"{clash[0]} is a variable of the sweep itself")
    with run_lock(run_dir):
        run = Run.open(run_dir)
        manifest = run.manifest
        manifest["augmenting"] = sorted(set(manifest.get("augmenting", [])) | set(variables))
        manifest["augmented"] = [v for v in manifest.get("augmented", []) if v not in variables]
        write_manifest(run_dir, manifest)
        for name in variables:  # a previous, possibly partial, pass
            (run_dir / STORE / name).rmtree()
        add_variables(run_dir, run.cfg.dims, run.cfg.shape, run.chunks, variables, run.attrs)
        for cid in tqdm(range(run.n_chunks), unit="chunk", disable=not progress, desc=desc):
            region, block, swept = run.chunk_inputs(cid)
            out = compute(run.point_values(swept), run)
            written = write_chunk(run_dir, run.cfg.dims, region,
                                  {k: np.asarray(out[k]).reshape(block) for k in variables})
            marker = run_dir / MARKERS / f"{cid}.done"
            record = _marker_record(marker)
            record.update(chunk_record(run_dir, variables, cid, run.grid, written))
            write_marker(run_dir, cid, record)
        manifest["augmenting"] = sorted(set(manifest["augmenting"]) - set(variables))
        manifest["augmented"] = manifest["augmented"] + list(variables)
        write_manifest(run_dir, manifest)
    return open_store(run_dir)


def _marker_record(path: Location) -> dict:
    import json

    return dict(json.loads(path.read_text())["variables"])


def certify_run(run_dir: str | Path, periods=None, law: str = "acceleration",
                progress: bool = True) -> xr.Dataset:
    """Add per-point certificates to a run: ``certified``, ``decay_rate`` and, with
    `periods`, ``max_stable_period`` (model.md §3; :func:`hrcmap.analysis.certify_points`).

    **Arguments:**

    - `run_dir`: a complete coupled-model run.
    - `periods`: increasing candidate sample periods (s), or None for continuous time only.
    - `law`: ``"acceleration"`` (Z23 eq. 2 held over a period) or ``"velocity"`` (the UR5
      speed law of model.md §1.6) for the sampled-data model.
    - `progress`: show a progress bar.

    **Returns:** the run's dataset with the new variables.
    """
    variables = {
        "certified": ("bool", "", "a float64-verified Lyapunov certificate exists (model.md §3)"),
        "decay_rate": ("float64", "1/s", "certified decay rate alpha (NaN: not certified)"),
    }
    if periods is not None:
        Run.open(run_dir, verify=False).cfg.model.require("sampled_certificates", "--periods")
        periods = np.asarray(periods, dtype=float)
        variables["max_stable_period"] = (
            "float64", "s", f"largest candidate sample period with a verified ZOH certificate "
                            f"({law} law; candidates {', '.join(f'{h:g}' for h in periods)})")

    def compute(values, run):
        return run.cfg.model.certify(values, run.cfg, periods=periods, law=law)

    return augment_run(run_dir, compute, variables, progress=progress, desc="certify")
