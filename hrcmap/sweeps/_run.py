"""Running a sweep: chunk plan, store set-up, execution (local or Dask), manifest.

Data flow: config -> chunk plan -> (per chunk) grid points -> kind evaluator -> region
write + marker. Each chunk is an independent task :func:`run_chunk`; the local executor
runs them in ``--workers`` forked processes of one core each (threads of this process
where JAX already runs in it), the Dask executor submits them to a cluster whose workers
share the run directory. The run format itself (markers, manifest,
lock) is owned by :mod:`._runs`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from .._errors import InputError
from ._config import SweepConfig, check_store_size, parse_config
from ._location import location
from ._runs import (
    LOCK,
    MANIFEST,
    MARKERS,
    STORE,
    RunError,
    check_out_path,
    chunk_record,
    counts_as_empty,
    done_chunks,
    read_manifest,
    read_root_attrs,
    remove_store,
    run_lock,
    verify_chunks,
    write_manifest,
    write_marker,
)
from ._zarr import (
    array_layout,
    create_store,
    open_store,
    remove_partial_writes,
    write_chunk,
)

__all__ = ["ChunkPlan", "plan_chunks", "run_sweep", "run_chunk", "check_out_dir",
           "default_workers", "EXECUTORS"]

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
    from importlib.metadata import version

    import jax
    import zarr

    from .. import __version__

    # xarray's version from its installed metadata: a sweep does not import xarray (start-up).
    return {"hrcmap": __version__, "python": platform.python_version(), "jax": jax.__version__,
            "numpy": np.__version__, "xarray": version("xarray"), "zarr": zarr.__version__}


def check_out_dir(out: Path, resume: bool, cfg: SweepConfig) -> bool:
    """Refuse an output folder that cannot take this run (nothing is written).

    **Returns:** True if the run starts afresh, False if an existing run is resumed.
    """
    check_out_path(out)
    if resume:
        if not out.is_dir() or counts_as_empty(out):
            raise InputError("--resume", f"{out} holds no hrcmap run to resume; drop --resume "
                                         "to start one")
        try:  # refuse another config before anything (even the lock file) is touched
            manifest = read_manifest(out)
        except InputError:
            return False  # damaged: repaired under the lock if the store matches
        if manifest.get("config_hash") != cfg.hash:
            raise InputError("--resume", f"the config differs from the one {out} was started "
                                         "with; resume with the same config and --set values, "
                                         "or choose a new --out")
        return False
    if not counts_as_empty(out):
        what = "holds an hrcmap run" if (out / MANIFEST).is_file() else "is not empty"
        raise InputError("--out", f"{out} {what}; pass --resume to continue a run, or choose "
                                  "a new folder")
    return True


def _chunk_inputs(cfg: SweepConfig, plan: ChunkPlan, chunk_id: int):
    region = plan.region(chunk_id)
    axes = [cfg.axes[d][r] for d, r in zip(cfg.dims, region, strict=True)]
    mesh = np.meshgrid(*axes, indexing="ij")
    block = mesh[0].shape
    return region, block, {d: m.ravel() for d, m in zip(cfg.dims, mesh, strict=True)}


_PARSED: dict[str, SweepConfig] = {}


def _parsed(raw_config: dict) -> SweepConfig:
    """parse_config once per process and config (a task re-validates, but not per chunk)."""
    key = json.dumps(raw_config, sort_keys=True, default=float)
    cfg = _PARSED.get(key)
    if cfg is None:
        cfg = _PARSED[key] = parse_config(raw_config)
    return cfg


def run_chunk(run_dir: str | Path, raw_config: dict, chunks: tuple[int, ...],
              chunk_id: int) -> int:
    """Compute one chunk, write it, then record its checksums in its marker.

    Blocks smaller than a full chunk (at the grid's edges) are padded to the full size
    so that every chunk reuses one compiled kernel, then trimmed.

    **Arguments:**

    - `run_dir`: the run directory, whose store was created by :func:`run_sweep` (shared
      by every worker: a shared filesystem's path, or an fsspec URL such as
      ``s3://bucket/run`` that the worker opens with its own credentials).
    - `raw_config`: the raw config document (:attr:`SweepConfig.raw`, overrides applied);
      validated (once per process) so that a task is self-contained.
    - `chunks`: the chunk shape of the run (:attr:`ChunkPlan.chunks`), one entry per
      grid dimension.
    - `chunk_id`: index of the chunk, in C order over the chunk grid
      (0 .. :attr:`ChunkPlan.count` - 1).

    **Returns:** the number of grid points written (the chunk's unpadded size).
    """
    run_dir = location(run_dir)
    cfg = _parsed(raw_config)
    plan = ChunkPlan(cfg.shape, tuple(chunks))
    region, block, swept = _chunk_inputs(cfg, plan, chunk_id)
    n = int(np.prod(block))
    full = int(np.prod(plan.chunks))
    if n < full:
        swept = {k: np.concatenate([v, np.full(full - n, v[-1])]) for k, v in swept.items()}
    out = cfg.model.evaluate(swept, cfg)
    values = {k: np.asarray(v)[:n].reshape(block) for k, v in out.items()}
    written = write_chunk(run_dir, cfg.dims, region, values)
    write_marker(run_dir, chunk_id, chunk_record(run_dir, values, chunk_id, plan.grid,
                                                 written))
    return n


def _init_store(out: Path, cfg: SweepConfig, plan: ChunkPlan) -> None:
    from .. import __version__

    variables = cfg.model.variables(cfg)
    attrs = {"config_toml": cfg.toml, "config_hash": cfg.hash, "hrcmap_version": __version__,
             "kind": cfg.kind, "environment": cfg.environment}
    remove_store(out)
    create_store(out, cfg.dims, cfg.axes, plan.chunks, variables, attrs)
    (out / MARKERS).mkdir(exist_ok=True)


def _store_intact(out: Path, cfg: SweepConfig, plan: ChunkPlan) -> bool:
    """The store's metadata opens and holds every variable with the run's shape."""
    try:
        attrs = read_root_attrs(out)
        arrays = array_layout(out)  # (through zarr, as the sweep writes: no xarray)
    except Exception:  # any damage to the metadata: the store is rebuilt
        return False
    want = cfg.model.variables(cfg)
    return attrs.get("config_hash") == cfg.hash and all(
        d in arrays for d in cfg.dims) and all(
        v in arrays and arrays[v][0] == cfg.shape for v in want)


def _rebuild_manifest(out: Path, cfg: SweepConfig) -> dict | None:
    """A manifest from the store's own metadata, when manifest.json was lost or damaged."""
    try:
        attrs = read_root_attrs(out)
        chunks = array_layout(out)[next(iter(cfg.model.variables(cfg)))][1]
    except Exception:
        return None
    if attrs.get("config_hash") != cfg.hash:
        return None
    plan = ChunkPlan(cfg.shape, chunks)
    return {"config_hash": cfg.hash, "kind": cfg.kind, "dims": list(cfg.dims),
            "shape": list(cfg.shape), "chunks": list(plan.chunks), "n_chunks": plan.count,
            "initialized": True, "versions": _versions()}


def _warn(msg: str) -> None:
    print(f"resume: {msg}", file=sys.stderr)


def _prepare(out: Path, cfg: SweepConfig, fresh: bool, chunk_points: int | None):
    """Under the lock: create the run, or bring a resumed one to a verified state."""
    if fresh:
        if not counts_as_empty(out):  # another process started here since the check
            raise InputError("--out", f"{out} is not empty any more; choose a new folder")
        manifest = None
    else:
        try:
            manifest = read_manifest(out)
        except InputError:
            manifest = _rebuild_manifest(out, cfg)
            if manifest is None:
                raise InputError("--resume", f"{out / MANIFEST} is missing or damaged and the "
                                             "store does not match this config; start the run "
                                             "in a new folder") from None
            _warn(f"{MANIFEST} was damaged; rebuilt it from the store")
        if manifest.get("config_hash") != cfg.hash:
            raise InputError("--resume", f"the config differs from the one {out} was started "
                                         "with; resume with the same config and --set values, "
                                         "or choose a new --out")
    if manifest is not None and manifest.get("initialized"):
        plan = ChunkPlan(cfg.shape, tuple(manifest["chunks"]))
        if not _store_intact(out, cfg, plan):
            _warn(f"{STORE} was missing or damaged; recreating it and recomputing every chunk")
            _init_store(out, cfg, plan)
            manifest.pop("augmented", None)
            manifest.pop("augmenting", None)
        remove_partial_writes(out)  # a killed worker's half-written chunk file
        _repair_markers(out, cfg, plan, manifest)
        return manifest, plan
    target = chunk_points or cfg.model.chunk_points(cfg)
    plan = plan_chunks(cfg.shape, target)
    manifest = {"config_hash": cfg.hash, "kind": cfg.kind, "dims": list(cfg.dims),
                "shape": list(cfg.shape), "chunks": list(plan.chunks),
                "n_chunks": plan.count, "initialized": False, "versions": _versions()}
    write_manifest(out, manifest)
    _init_store(out, cfg, plan)
    manifest["initialized"] = True
    write_manifest(out, manifest)
    return manifest, plan


def _repair_markers(out: Path, cfg: SweepConfig, plan: ChunkPlan, manifest: dict) -> None:
    """Drop stray markers and those whose chunk files fail their checksum."""
    mdir = out / MARKERS
    mdir.mkdir(exist_ok=True)
    for p in mdir.iterdir():
        if p.name.startswith("."):  # a marker's temporary file, left by a kill
            p.unlink()
        elif p.suffix == ".done" and not (p.stem.isdigit() and int(p.stem) < plan.count):
            p.unlink()
            _warn(f"removed a stray marker {p.name}")
    names = list(cfg.model.variables(cfg)) + [
        v for v in manifest.get("augmented", []) if v not in cfg.model.variables(cfg)]
    bad = verify_chunks(out, names, plan.count, plan.grid)
    for cid in bad:
        (mdir / f"{cid}.done").unlink()
    if bad:
        _warn(f"{len(bad)} chunk(s) failed verification and are recomputed (e.g. chunk "
              f"{next(iter(bad))}: {next(iter(bad.values()))})")
        if manifest.get("augmented"):
            # Recomputed chunks hold no augmented values: those variables must be redone.
            _warn(f"variables {', '.join(manifest['augmented'])} must be recomputed "
                  "(e.g. `hrcmap certify RUN_DIR`) after the run completes")
            manifest["augmenting"] = sorted(set(manifest.get("augmenting", []))
                                            | set(manifest.pop("augmented")))


def default_workers() -> int:
    """The local executor's default worker count: the cores this process may run on.

    **Returns:** a positive integer (``os.sched_getaffinity`` where the platform has it,
    else ``os.cpu_count()``).
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - macOS, Windows
        return max(1, os.cpu_count() or 1)


def run_sweep(cfg: SweepConfig, out: str | Path, *, resume: bool = False,
              chunk_points: int | None = None, executor: str = "local",
              scheduler: str | None = None, progress: bool = True,
              max_chunks: int | None = None, allow_large: bool = False,
              workers: int | None = None, tls: dict | None = None, dataset: bool = True):
    """Run (or resume) a sweep into ``out``; returns the dataset (lazily opened).

    Holds the run directory's lock throughout; on resume every finished chunk's files
    are verified against their marker's checksums first, and what fails is recomputed.

    **Arguments:**

    - `cfg`: a validated :class:`SweepConfig`.
    - `out`: the run directory (created; must be new or empty unless `resume`): a path or
      an fsspec URL (``s3://bucket/run``, ``gs://...``, ``file://...``; :mod:`._location`).
    - `resume`: continue a run started with the same config; only missing chunks run.
    - `chunk_points`: points per chunk (memory is set by this, not by the grid size);
      default depends on the kind. A resumed run keeps the chunking it started with.
    - `executor`: ``"local"`` or ``"dask"`` (`scheduler`: a ``distributed`` scheduler
      address, connected to before anything is written; without one a cluster is started
      in this process, reachable from this machine only: in-process comms, its HTTP
      endpoints on 127.0.0.1).
    - `progress`: show a progress bar on stderr.
    - `max_chunks`: stop after this many chunks (for tests of interruption).
    - `allow_large`: start a run whose estimated store exceeds the size limit or the free
      space (:func:`~hrcmap.sweeps._config.check_store_size`).
    - `workers`: chunks computed at once by the local executor, each in a forked process
      of one core (threads of this process instead where JAX has already started in it:
      :func:`_fork_safe`); default :func:`default_workers`. The store is the same for any
      count: each chunk is computed and written by one worker.
    - `tls`: TLS files for a remote `scheduler`, ``{"ca": path, "cert": path, "key": path}``
      (a :class:`distributed.Security` with encryption required; the address must be
      ``tls://``).
    - `dataset`: open and return the run's dataset (this imports xarray, pandas and dask);
      False returns None, for callers that do not read the results (the ``hrcmap sweep``
      CLI, which counts the store's variables with :func:`~._zarr.store_variables`).

    **Returns:** the run's :class:`xarray.Dataset` (:func:`~._zarr.open_store`), or None
    where `dataset` is False.

    Raises :class:`InputError` for bad input (nothing written) and
    :class:`~hrcmap.sweeps._runs.RunError` when Dask workers left chunks unwritten or the
    scheduler was lost (the chunks written are kept for `resume`).
    """
    if executor not in EXECUTORS:
        raise InputError("--executor", f"unknown executor '{executor}'; choose one of "
                                       f"{', '.join(EXECUTORS)}")
    if chunk_points is not None and chunk_points < 1:
        raise InputError("--chunk-points", "must be at least 1")
    if max_chunks is not None and max_chunks < 1:
        raise InputError("--max-chunks", "must be at least 1")
    if workers is not None:
        if executor != "local":
            raise InputError("--workers", "only applies to the local executor; a Dask "
                                          "cluster's size is set where its workers start")
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise InputError("--workers", f"must be a whole number of at least 1, got "
                                          f"{workers!r}")
    security = _security(tls, executor, scheduler)
    out = location(out, "--out")
    fresh = check_out_dir(out, resume, cfg)
    if fresh:  # object storage: no free space to compare with, the size limit still applies
        check_store_size(cfg, out.path if out.is_local else None, allow_large)
    client, cluster = _connect(executor, scheduler, security)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with run_lock(out):
            manifest, plan = _prepare(out, cfg, fresh, chunk_points)
            done = done_chunks(out, plan.count)
            todo = [i for i in range(plan.count) if i not in done]
            if max_chunks is not None:
                todo = todo[:max_chunks]
            t0 = time.perf_counter()
            points = _execute(out, cfg, plan, todo, client, progress,
                              workers or default_workers())
            wall = time.perf_counter() - t0
            done = done_chunks(out, plan.count)
            if client is not None:
                _check_workers(out, cfg, plan, todo, done)
            manifest.update({
                "completed_chunks": len(done), "complete": len(done) == plan.count,
                "wall_time_s": manifest.get("wall_time_s", 0.0) + wall,
                "last_session": {"chunks": len(todo), "points": points, "wall_time_s": wall,
                                 "points_per_second": points / wall if wall > 0 else None,
                                 "executor": executor,
                                 **({"workers": workers or default_workers()}
                                    if client is None else {})},
            })
            total_wall = manifest["wall_time_s"]
            manifest["points_per_second"] = (cfg.size * len(done) / plan.count / total_wall
                                             if total_wall > 0 else None)
            write_manifest(out, manifest)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    return open_store(out) if dataset else None


def _check_workers(out: Path, cfg: SweepConfig, plan: ChunkPlan, todo, done) -> None:
    """After the Dask tasks return, every chunk they ran must be here and intact."""
    missing = [c for c in todo if c not in done]
    bad = verify_chunks(out, cfg.model.variables(cfg), plan.count, plan.grid,
                        [c for c in todo if c in done])
    for cid in bad:
        (out / MARKERS / f"{cid}.done").unlink()
    lost = len(missing) + len(bad)
    if lost:
        raise RunError("--executor", f"{lost} of {plan.count} chunks are missing or damaged in "
                                     f"{out} after the Dask tasks returned: the workers must "
                                     "share the run directory (same path on a shared "
                                     "filesystem); rerun with --resume")


_TLS_FIELDS = {"ca": "--tls-ca", "cert": "--tls-cert", "key": "--tls-key"}


def _security(tls: dict | None, executor: str, scheduler: str | None):
    """Check the TLS files (before anything is written); a ``distributed.Security`` or None."""
    if not tls or not any(tls.values()):
        return None
    unknown = set(tls) - set(_TLS_FIELDS)
    if unknown:
        raise InputError("tls", f"unknown key(s) {', '.join(sorted(unknown))}; give ca, "
                                "cert and key")
    if executor != "dask" or scheduler is None:
        raise InputError("--tls-ca", "TLS applies to a remote scheduler: use it with "
                                     "--executor dask --scheduler tls://HOST:PORT")
    for key, field in _TLS_FIELDS.items():
        path = tls.get(key)
        if not path:
            raise InputError(field, "missing: TLS needs --tls-ca, --tls-cert and --tls-key "
                                    "together")
        if not Path(path).is_file():
            raise InputError(field, f"{path} is not a file")
    if not str(scheduler).startswith("tls://"):
        raise InputError("--scheduler", f"'{scheduler}' is not a tls:// address; with "
                                        "--tls-* files give tls://HOST:PORT")
    try:
        from distributed import Security
    except ImportError:  # pragma: no cover - depends on the install
        raise InputError("--executor", "dask needs the 'distributed' package: "
                                       "pip install 'hrcmap[dask]'") from None
    try:
        return Security(tls_ca_file=str(tls["ca"]), tls_client_cert=str(tls["cert"]),
                        tls_client_key=str(tls["key"]), require_encryption=True)
    except Exception as exc:  # unreadable or malformed PEM files
        raise InputError("--tls-cert", f"cannot load the TLS files ({exc})") from None


def _loopback_cluster():
    """A cluster in this process that nothing outside this machine can reach.

    Scheduler and worker talk in-process (``inproc://``, no socket). Their HTTP servers
    (metrics, health) start whatever ``dashboard_address`` says, on every interface when
    it is None (distributed 2026.11), so both are given 127.0.0.1 explicitly; the worker
    subclass does so without turning on the Bokeh dashboard (about 1 s of imports).
    """
    from distributed import Client, LocalCluster, Worker

    class _LoopbackWorker(Worker):
        def __init__(self, *args, **kwargs):
            kwargs.update(dashboard=False, dashboard_address="127.0.0.1:0")
            super().__init__(*args, **kwargs)

    cluster = LocalCluster(n_workers=1, threads_per_worker=default_workers(), processes=False,
                           protocol="inproc://", worker_class=_LoopbackWorker,
                           dashboard_address=None,
                           scheduler_kwargs={"dashboard": False,
                                             "dashboard_address": "127.0.0.1:0"})
    return Client(cluster), cluster


_UNSET = object()


def _scheduler_config():
    import dask

    return dask.config.get("scheduler", _UNSET)


def _forget_client_config(before) -> None:
    """Undo the default-scheduler setting a Client makes before it fails to connect (it is
    never closed, so it never undoes it): later dask work in this process stays local."""
    import dask

    if before is _UNSET:
        dask.config.config.pop("scheduler", None)
    else:
        dask.config.set(scheduler=before)


def _connect(executor: str, scheduler: str | None, security=None):
    """A Dask client (and local cluster), connected before anything is written."""
    if executor != "dask":
        if scheduler is not None:
            raise InputError("--scheduler", "only applies with --executor dask")
        return None, None
    try:
        from distributed import Client
        from distributed.comm import parse_address
        from distributed.comm.registry import backends
    except ImportError:  # pragma: no cover - depends on the install
        raise InputError("--executor", "dask needs the 'distributed' package: "
                                       "pip install 'hrcmap[dask]'") from None
    if scheduler is None:
        return _loopback_cluster()
    try:
        scheme, loc = parse_address(scheduler)
        ok = scheme in backends and bool(loc)
    except (ValueError, TypeError):
        ok = False
    if not ok:
        raise InputError("--scheduler", f"'{scheduler}' is not a scheduler address; give "
                                        "tcp://HOST:PORT (or another scheme distributed "
                                        f"knows: {', '.join(sorted(backends))})")
    before = _scheduler_config()
    try:
        client = Client(scheduler, timeout="10s", security=security)
    except Exception as exc:  # an unreachable or refusing scheduler, whatever the cause
        _forget_client_config(before)
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError("--scheduler", f"cannot connect to {scheduler} ({reason}); start the "
                                        "scheduler or check the address"
                                        + (" and the TLS files" if security else "")) from None
    return client, None


def _execute(out, cfg, plan, todo, client, progress, workers: int = 1) -> int:
    from tqdm.auto import tqdm

    bar = tqdm(total=len(todo), unit="chunk", disable=not progress, desc="sweep",
               dynamic_ncols=True)
    points = 0
    try:
        if client is not None:
            points = _execute_dask(out, cfg, plan, todo, client, bar)
        elif todo and _fork_safe():
            points = _execute_processes(out, cfg, plan, todo, bar, workers)
        elif workers <= 1 or len(todo) <= 1:
            for cid in todo:
                points += run_chunk(out, cfg.raw, plan.chunks, cid)
                bar.update(1)
                bar.set_postfix(points=points)
        else:
            points = _execute_threads(out, cfg, plan, todo, bar, workers)
    finally:
        bar.close()
    return points


def _fork_safe() -> bool:
    """Chunks run in forked worker processes: Linux, JAX's runtime not started in this
    process, and a persistent compilation cache for the workers to read their kernels from.

    A forked child that used a runtime whose threads it did not inherit could deadlock;
    the command line never starts JAX before the chunks run, and keeps a compilation cache.
    Without a cache every worker would compile the kernels again (1-2 s each), more than
    a small sweep's compute. Otherwise (a notebook or test session that has used JAX, an
    API caller without a cache) chunks run on threads of this process. ``_backends`` is
    JAX's private registry of started runtimes: if it goes away this answers False
    (threads), which is always safe.
    """
    if not sys.platform.startswith("linux"):
        return False
    bridge = sys.modules.get("jax._src.xla_bridge")
    if bridge is not None and getattr(bridge, "_backends", True):
        return False
    jax = sys.modules.get("jax")
    cache = (jax.config.jax_compilation_cache_dir if jax is not None
             else os.environ.get("JAX_COMPILATION_CACHE_DIR"))
    return bool(cache)


def _one_core_worker(parent: int, lock: str) -> None:
    """Initialise a worker process: it dies with its parent, does not hold the run's lock,
    leaves Ctrl-C to the parent, runs one core's worth of JAX, and keeps the memory a chunk
    frees for the next one (:func:`hrcmap._workers.keep_freed_memory`).

    A parent killed mid-run (SIGKILL, out of memory) takes its workers with it, so that no
    orphan goes on writing while ``--resume`` runs; and the lock's file descriptor, which a
    fork copies, is closed here, so that the lock ends with the parent (it is the parent's
    ``flock``; closing a copy does not release it). XLA sizes its compute pool by the CPUs
    this process may run on when its runtime starts, and uses all of them for one kernel;
    a worker is one core, so the runtime starts under a one-CPU affinity, which is then
    given back to every thread (the scheduler keeps moving workers to idle cores).
    """
    from .._workers import die_with_parent, keep_freed_memory

    die_with_parent(parent)
    keep_freed_memory()
    for fd in os.listdir("/proc/self/fd"):
        with contextlib.suppress(OSError):
            if os.readlink(f"/proc/self/fd/{fd}") == lock:
                os.close(int(fd))
    cpus = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(cpus)})
    try:
        import jax

        jax.devices()  # starts the CPU runtime: its compute pool has one thread
    finally:
        for tid in os.listdir("/proc/self/task"):
            with contextlib.suppress(OSError):  # a thread that has just ended
                os.sched_setaffinity(int(tid), cpus)


def _execute_processes(out, cfg, plan, todo, bar, workers: int) -> int:
    """Chunks in `workers` forked processes of one core each (:func:`_one_core_worker`).

    Forked, not spawned: a child inherits the imported modules and the parsed config
    (no second start-up), and compiles nothing when JAX's persistent compilation cache
    holds the kernel (the command line keeps one). Each chunk is computed and written by
    exactly one process, its marker after its files, so the store is the one a single
    worker writes. A worker that dies (killed, out of memory) stops the run with a
    :class:`RunError`; ``--resume`` recomputes what it left unfinished.

    Why processes (measured on the 2-core machine): threads of one process kept ~1.15
    cores busy with 2 workers, because XLA already spreads one kernel over both cores and
    the chunks' host work (xarray/Zarr writes, NumPy) holds the GIL; with one-core
    processes the chunks' CPU splits evenly between the workers (4e6-point analysis sweep:
    1.74 + 1.73 CPU s against 2.81 on one worker).
    """
    import multiprocessing
    import warnings
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    _parsed(cfg.raw)  # parsed once, here: every child inherits it
    pool = ProcessPoolExecutor(max_workers=max(1, min(workers, len(todo))),
                               mp_context=multiprocessing.get_context("fork"),
                               initializer=_one_core_worker,
                               initargs=(os.getpid(), str((out / LOCK).resolve())))
    try:
        with warnings.catch_warnings():
            # Python >= 3.12 warns on any fork of a process with threads; here the only
            # ones are Zarr's idle I/O loop and its pool, which Zarr resets in the child.
            warnings.filterwarnings("ignore", message=r".*use of fork\(\) may lead to "
                                    r"deadlocks", category=DeprecationWarning)
            return _run_pool(pool, out, cfg, plan, todo, bar, workers)
    except BrokenProcessPool:
        raise RunError("--workers", f"a worker process died during the run ({out}); rerun "
                                    "with --resume to compute the chunks it left") from None
    except KeyboardInterrupt:
        _kill_workers(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _kill_workers(pool) -> None:
    """Ctrl-C stops the run at once rather than after the running chunks (a simulated
    chunk can take minutes): a chunk cut short has no marker, so ``--resume`` recomputes
    it, as after a SIGKILL (:func:`hrcmap._workers.kill_workers`)."""
    from .._workers import kill_workers

    kill_workers(pool)


def _execute_threads(out, cfg, plan, todo, bar, workers: int) -> int:
    """Chunks on `workers` threads of this process (where workers cannot be forked).

    JAX already runs each kernel on every core here, and the chunks' host work (Zarr
    writes, NumPy) overlaps across threads only where it releases the GIL. Each chunk is
    written by exactly one thread, and its marker after its files, as in the serial loop.
    """
    from concurrent.futures import ThreadPoolExecutor

    cfg = _parsed(cfg.raw)  # parse once here, not in two threads at the same time
    pool = ThreadPoolExecutor(max_workers=min(workers, len(todo)),
                              thread_name_prefix="hrcmap-chunk")
    try:
        return _run_pool(pool, out, cfg, plan, todo, bar, workers)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_pool(pool, out, cfg, plan, todo, bar, workers: int) -> int:
    """Feed `todo` to `pool`; the first failure re-raises here (the caller cancels the rest).

    At most 2 chunks a worker are in flight: memory stays set by ``--chunk-points``.
    """
    from concurrent.futures import FIRST_COMPLETED, wait

    points = 0
    pending = set()
    it = iter(todo)
    for cid in it:
        pending.add(pool.submit(run_chunk, out, cfg.raw, plan.chunks, cid))
        if len(pending) >= 2 * workers:
            break
    while pending:
        finished, pending = wait(pending, return_when=FIRST_COMPLETED)
        for fut in finished:
            points += fut.result()  # re-raises a chunk's error here
            bar.update(1)
            bar.set_postfix(points=points)
            nxt = next(it, None)
            if nxt is not None:
                pending.add(pool.submit(run_chunk, out, cfg.raw, plan.chunks, nxt))
    return points


def _execute_dask(out, cfg, plan, todo, client, bar) -> int:
    """Submit every chunk to the cluster and wait for them, never longer than the cluster
    lives.

    A scheduler that dies (or whose connection breaks: ``distributed.comm.timeouts.tcp``,
    30 s by default, bounds how long a silent one goes unnoticed) makes the client cancel
    every future at once; one that hangs fails to answer a ping sent after
    ``distributed.client.heartbeat`` (5 s) without a finished chunk, within
    ``distributed.comm.timeouts.connect`` (30 s by default). A task that killed
    ``distributed.scheduler.allowed-failures`` workers fails with ``KilledWorker``, and one
    with no worker to run it for ``distributed.scheduler.no-workers-timeout`` (a scheduler
    setting, off by default) with ``NoWorkerError``. Each is a :class:`RunError` (one
    line, exit 1): the chunks already written keep their markers, and ``--resume`` runs
    the rest.
    """
    import queue

    from distributed.scheduler import KilledWorker, NoValidWorkerError, NoWorkerError

    points = 0
    address = client.scheduler.address
    finished: queue.SimpleQueue = queue.SimpleQueue()
    futures = [client.submit(run_chunk, str(out.resolve()), cfg.raw, plan.chunks, cid,
                             pure=False) for cid in todo]
    for fut in futures:
        fut.add_done_callback(finished.put)  # also called when the future is cancelled
    ping_after = _seconds("distributed.client.heartbeat")
    heard = time.monotonic()
    for _ in futures:
        while True:
            try:
                fut = finished.get(timeout=1.0)
                heard = time.monotonic()
                break
            except queue.Empty:
                ping = time.monotonic() - heard > ping_after
                _require_scheduler(client, address, out, plan, ping)
                if ping:
                    heard = time.monotonic()
        if fut.status == "cancelled":
            _lost_scheduler(client, address, out, plan)
        try:
            points += _result(fut, client, address, out, plan)
        except (KilledWorker, NoValidWorkerError, NoWorkerError) as exc:
            _close_quietly(client)
            why = ("was lost with every worker that ran it (see the workers' logs, e.g. for "
                   "memory)" if isinstance(exc, KilledWorker) else
                   "found no worker to run it within the scheduler's no-workers-timeout")
            raise RunError("--executor", f"a chunk's task {why}; the chunks written are kept "
                                         f"in {out}: rerun with --resume") from None
        bar.update(1)
    return points


def _result(fut, client, address, out, plan):
    """A finished future's result, never waiting longer than the scheduler lives: the
    value sits on the worker that ran the task and is fetched through the scheduler, so a
    scheduler that hangs after the task finished (stopped, its event loop blocked) would
    keep ``fut.result()`` waiting for ever, and one killed during that fetch breaks it."""
    from distributed.comm.core import CommClosedError

    if fut.status == "error":  # the task's own exception, held here: nothing to fetch
        return fut.result()
    wait = _seconds("distributed.comm.timeouts.connect")
    while True:
        try:
            return fut.result(timeout=wait)
        except CommClosedError:  # the scheduler went away while the value was fetched
            _lost_scheduler(client, address, out, plan)
        except TimeoutError:
            _require_scheduler(client, address, out, plan, ping=True)


def _require_scheduler(client, address, out, plan, ping: bool) -> None:
    """The one-line :class:`RunError` when the client has lost its scheduler (a future
    submitted while the client was already reconnecting is never cancelled: the client's
    state is the ground truth) or, with `ping`, when the scheduler does not answer."""
    if client.status != "running":
        _lost_scheduler(client, address, out, plan)
    if ping and not _scheduler_answers(client):
        _lost_scheduler(client, address, out, plan, "got no answer from")


def _seconds(key: str) -> float:
    import dask
    from dask.utils import parse_timedelta

    return parse_timedelta(dask.config.get(key), "s")


def _scheduler_answers(client) -> bool:
    """Whether the scheduler answers within ``distributed.comm.timeouts.connect``.

    A hung scheduler (stopped, or its event loop blocked) keeps its connections open, and
    on one machine the kernel acknowledges for it, so no TCP timeout notices it.
    """
    try:
        client.sync(client.scheduler.identity,
                    callback_timeout=_seconds("distributed.comm.timeouts.connect"))
    except Exception:  # a timeout, a closed comm: either way no scheduler to wait for
        return False
    return True


class _CancelledReconnect:
    """A logging filter: drops distributed's record of its own reconnection task being
    cancelled (a client closed after its scheduler was lost), and nothing else."""

    def filter(self, record) -> bool:
        import asyncio

        exc = record.exc_info[1] if record.exc_info else None
        return not isinstance(exc, asyncio.CancelledError)


def _close_quietly(client) -> None:
    """Close a client whose scheduler is gone without distributed's log tracebacks (its
    reconnection loop logs its own cancellation): the caller reports one line."""
    import logging

    names = ["distributed"] + [n for n in logging.root.manager.loggerDict
                               if n.startswith("distributed.")]
    levels = {n: logging.getLogger(n).level for n in names}
    # The cancelled reconnection task logs from the client's event loop thread, which may
    # be after close() returns and the levels are back: that record is dropped for good.
    client_log = logging.getLogger("distributed.client")
    if not any(isinstance(f, _CancelledReconnect) for f in client_log.filters):
        client_log.addFilter(_CancelledReconnect())
    try:
        for n in names:
            logging.getLogger(n).setLevel(logging.CRITICAL + 1)
        client.close(timeout=10)
    except Exception:  # closing a broken client: its errors say nothing new
        pass
    finally:
        for n, level in levels.items():
            logging.getLogger(n).setLevel(level)


def _lost_scheduler(client, address: str, out, plan, what: str = "lost the connection to"):
    _close_quietly(client)
    written = len(done_chunks(out, plan.count))
    raise RunError("--scheduler", f"{what} {address} with {written} of "
                                  f"{plan.count} chunks written to {out}; restart the "
                                  "scheduler and its workers (or use the local "
                                  "executor) and rerun with --resume")
