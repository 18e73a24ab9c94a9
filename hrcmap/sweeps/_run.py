"""Running a sweep: chunk plan, store set-up, execution (local or Dask), manifest.

Data flow: config -> chunk plan -> (per chunk) grid points -> kind evaluator -> region
write + marker. Each chunk is an independent task :func:`run_chunk`; the local executor
runs them in order in this process, the Dask executor submits them to a cluster whose
workers share the run directory.
"""

from __future__ import annotations

import dataclasses
import json
import math
import platform
import shutil
import time
from pathlib import Path

import numpy as np

from .._errors import InputError
from ._config import SweepConfig, parse_config
from ._kinds import KINDS
from ._zarr import STORE, create_store, done_chunks, mark_done, open_store, write_chunk

__all__ = ["ChunkPlan", "plan_chunks", "run_sweep", "run_chunk", "check_out_dir", "EXECUTORS"]

MANIFEST = "manifest.json"
EXECUTORS = ("local", "dask")


@dataclasses.dataclass(frozen=True)
class ChunkPlan:
    """Regular block decomposition of the grid, blocks numbered in C order."""

    shape: tuple[int, ...]
    chunks: tuple[int, ...]

    @property
    def grid(self) -> tuple[int, ...]:
        return tuple(math.ceil(s / c) for s, c in zip(self.shape, self.chunks, strict=True))

    @property
    def count(self) -> int:
        return int(np.prod(self.grid))

    def region(self, chunk_id: int) -> tuple[slice, ...]:
        idx = np.unravel_index(chunk_id, self.grid)
        return tuple(slice(i * c, min((i + 1) * c, s))
                     for i, c, s in zip(idx, self.chunks, self.shape, strict=True))


def plan_chunks(shape: tuple[int, ...], target_points: int) -> ChunkPlan:
    """Blocks of at most `target_points` points: whole trailing dims first, then a slab.

    **Arguments:**

    - `shape`: the grid's shape, one length per swept parameter in grid order
      (:attr:`SweepConfig.shape`).
    - `target_points`: largest number of grid points per chunk (values below 1 count as 1).

    **Returns:** :class:`ChunkPlan` with the grid shape and the chunk shape.
    """
    chunks = [1] * len(shape)
    budget = max(1, int(target_points))
    for i in reversed(range(len(shape))):
        take = min(shape[i], budget)
        chunks[i] = take
        budget //= take
        if take < shape[i] or budget <= 1:
            break
    return ChunkPlan(tuple(shape), tuple(chunks))


def _versions() -> dict[str, str]:
    import jax
    import xarray
    import zarr

    from .. import __version__

    return {"hrcmap": __version__, "python": platform.python_version(), "jax": jax.__version__,
            "numpy": np.__version__, "xarray": xarray.__version__, "zarr": zarr.__version__}


def check_out_dir(out: Path, resume: bool, cfg: SweepConfig) -> dict | None:
    """Refuse an output folder that holds something else; return the manifest on resume."""
    manifest_path = out / MANIFEST
    if resume:
        if not manifest_path.is_file():
            raise InputError("--resume", f"{out} holds no hrcmap run to resume; drop --resume "
                                         "to start one")
        manifest = json.loads(manifest_path.read_text())
        if manifest.get("config_hash") != cfg.hash:
            raise InputError("--resume", f"the config differs from the one {out} was started "
                                         "with; resume with the same config and --set values, "
                                         "or choose a new --out")
        return manifest
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        what = "holds an hrcmap run" if manifest_path.is_file() else "is not empty"
        raise InputError("--out", f"{out} {what}; pass --resume to continue a run, or choose "
                                  "a new folder")
    return None


def _chunk_inputs(cfg: SweepConfig, plan: ChunkPlan, chunk_id: int):
    region = plan.region(chunk_id)
    axes = [cfg.axes[d][r] for d, r in zip(cfg.dims, region, strict=True)]
    mesh = np.meshgrid(*axes, indexing="ij")
    block = mesh[0].shape
    return region, block, {d: m.ravel() for d, m in zip(cfg.dims, mesh, strict=True)}


def run_chunk(run_dir: str | Path, raw_config: dict, chunks: tuple[int, ...],
              chunk_id: int) -> int:
    """Compute one chunk and write it (an independent task; returns its point count).

    Blocks smaller than a full chunk (at the grid's edges) are padded to the full size
    so that every chunk reuses one compiled kernel, then trimmed.

    **Arguments:**

    - `run_dir`: the run directory, whose store was created by :func:`run_sweep` (shared
      by every worker).
    - `raw_config`: the raw config document (:attr:`SweepConfig.raw`, overrides applied);
      re-validated here so that a task is self-contained.
    - `chunks`: the chunk shape of the run (:attr:`ChunkPlan.chunks`), one entry per
      grid dimension.
    - `chunk_id`: index of the chunk, in C order over the chunk grid
      (0 .. :attr:`ChunkPlan.count` - 1).

    **Returns:** the number of grid points written (the chunk's unpadded size).
    """
    run_dir = Path(run_dir)
    cfg = parse_config(raw_config)
    plan = ChunkPlan(cfg.shape, tuple(chunks))
    region, block, swept = _chunk_inputs(cfg, plan, chunk_id)
    n = int(np.prod(block))
    full = int(np.prod(plan.chunks))
    if n < full:
        swept = {k: np.concatenate([v, np.full(full - n, v[-1])]) for k, v in swept.items()}
    out = KINDS[cfg.kind].evaluate(swept, cfg)
    values = {k: np.asarray(v)[:n].reshape(block) for k, v in out.items()}
    write_chunk(run_dir, cfg.dims, region, values)
    mark_done(run_dir, chunk_id)
    return n


def _init_store(out: Path, cfg: SweepConfig, plan: ChunkPlan) -> None:
    from .. import __version__

    variables = KINDS[cfg.kind].variables(cfg)
    attrs = {"config_toml": cfg.toml, "config_hash": cfg.hash, "hrcmap_version": __version__,
             "kind": cfg.kind, "environment": cfg.environment}
    if (out / STORE).exists():
        shutil.rmtree(out / STORE)
    create_store(out, cfg.dims, cfg.axes, plan.chunks, variables, attrs)


def run_sweep(cfg: SweepConfig, out: str | Path, *, resume: bool = False,
              chunk_points: int | None = None, executor: str = "local",
              scheduler: str | None = None, progress: bool = True,
              max_chunks: int | None = None):
    """Run (or resume) a sweep into ``out``; returns the dataset (lazily opened).

    **Arguments:**

    - `cfg`: a validated :class:`SweepConfig`.
    - `out`: the run directory (created; must be new or empty unless `resume`).
    - `resume`: continue a run started with the same config; only missing chunks run.
    - `chunk_points`: points per chunk (memory is set by this, not by the grid size);
      default depends on the kind. A resumed run keeps the chunking it started with.
    - `executor`: ``"local"`` or ``"dask"`` (`scheduler`: a ``distributed`` scheduler
      address; without one a local cluster is started).
    - `progress`: show a progress bar on stderr.
    - `max_chunks`: stop after this many chunks (for tests of interruption).
    """
    if executor not in EXECUTORS:
        raise InputError("--executor", f"unknown executor '{executor}'; choose one of "
                                       f"{', '.join(EXECUTORS)}")
    if chunk_points is not None and chunk_points < 1:
        raise InputError("--chunk-points", "must be at least 1")
    if max_chunks is not None and max_chunks < 1:
        raise InputError("--max-chunks", "must be at least 1")
    out = Path(out)
    manifest = check_out_dir(out, resume, cfg)
    if manifest is not None and manifest.get("initialized"):
        plan = ChunkPlan(cfg.shape, tuple(manifest["chunks"]))
    else:
        target = chunk_points or KINDS[cfg.kind].chunk_points(cfg)
        plan = plan_chunks(cfg.shape, target)
        out.mkdir(parents=True, exist_ok=True)
        manifest = {"config_hash": cfg.hash, "kind": cfg.kind, "dims": list(cfg.dims),
                    "shape": list(cfg.shape), "chunks": list(plan.chunks),
                    "n_chunks": plan.count, "initialized": False, "versions": _versions()}
        _write_manifest(out, manifest)
        _init_store(out, cfg, plan)
        manifest["initialized"] = True
        _write_manifest(out, manifest)
    todo = [i for i in range(plan.count) if i not in done_chunks(out)]
    if max_chunks is not None:
        todo = todo[:max_chunks]
    t0 = time.perf_counter()
    points = _execute(out, cfg, plan, todo, executor, scheduler, progress)
    wall = time.perf_counter() - t0
    done = done_chunks(out)
    manifest.update({
        "completed_chunks": len(done), "complete": len(done) == plan.count,
        "wall_time_s": manifest.get("wall_time_s", 0.0) + wall,
        "last_session": {"chunks": len(todo), "points": points, "wall_time_s": wall,
                         "points_per_second": points / wall if wall > 0 else None,
                         "executor": executor},
    })
    total_wall = manifest["wall_time_s"]
    manifest["points_per_second"] = (cfg.size * len(done) / plan.count / total_wall
                                     if total_wall > 0 else None)
    _write_manifest(out, manifest)
    return open_store(out)


def _write_manifest(out: Path, manifest: dict) -> None:
    tmp = out / f".{MANIFEST}.tmp"
    tmp.write_text(json.dumps(manifest, indent=2))
    tmp.replace(out / MANIFEST)


def _execute(out, cfg, plan, todo, executor, scheduler, progress) -> int:
    from tqdm.auto import tqdm

    bar = tqdm(total=len(todo), unit="chunk", disable=not progress, desc="sweep",
               dynamic_ncols=True)
    points = 0
    try:
        if executor == "local":
            for cid in todo:
                points += run_chunk(out, cfg.raw, plan.chunks, cid)
                bar.update(1)
                bar.set_postfix(points=points)
        else:
            points = _execute_dask(out, cfg, plan, todo, scheduler, bar)
    finally:
        bar.close()
    return points


def _execute_dask(out, cfg, plan, todo, scheduler, bar) -> int:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:  # pragma: no cover - depends on the install
        raise InputError("--executor", "dask needs the 'distributed' package: "
                                       "pip install 'hrcmap[dask]'") from None
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    points = 0
    try:
        futures = [client.submit(run_chunk, str(out.resolve()), cfg.raw, plan.chunks, cid,
                                 pure=False) for cid in todo]
        for fut in as_completed(futures):
            points += fut.result()
            bar.update(1)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return points

