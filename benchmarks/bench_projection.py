"""Per-chunk cost on this machine, and what it projects for 10^8- and 10^9-point sweeps on
1, 16 and 256 workers (issue 13, "Beyond this machine, on paper"; written up in
docs/scale.md).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_projection.py           # ~5 min
    PYTHONPATH=. .venv/bin/python benchmarks/bench_projection.py --quick   # ~1 min
    ... --json out.json                                                    # raw figures

Measured, in this process on one thread (compile excluded: each store's first chunk is
computed before timing), for three workloads at two chunk sizes each:

- compute: grid points -> kind evaluator -> numpy arrays (``run_chunk``'s first half);
- write: the chunk's Zarr writes, its checksums and its marker (the second half);
- bytes a point added to the store, and files a chunk creates;
- Dask's cost per task: no-op tasks submitted one by one (as ``_execute_dask`` does) to the
  in-process loopback cluster of ``--executor dask`` and to a one-process ``tcp://``
  LocalCluster on 127.0.0.1.

Each figure is the best of 3 chunks (the closest to an uncontended core on a shared
machine). Per chunk, time = fixed + per-point x points (a line through the two sizes, the
larger being the kind's default chunk size, which the projection uses). It assumes,
stated in the output:

- workers scale linearly: each computes and writes at this core's measured rate, one chunk
  at a time, with nothing shared but the scheduler and the storage;
- the scheduler handles tasks one after another at the measured ``tcp://`` cost per task;
- storage: a shared file system of STORAGE["shared_fs"] aggregate bandwidth and file
  creations a second, or an object store with STORAGE["object_store"] per-prefix PUT rate
  (each variable's chunks live under one prefix) and per-worker bandwidth.

Wall time = the largest of: compute+write / workers, scheduler, storage bandwidth, file
creations / requests. Figures move by +-15 % on the shared 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np
from bench_core import _GRID  # the same Fig. 4 grid as bench_core

from hrcmap.sweeps import parse_config, plan_chunks, run_sweep
from hrcmap.sweeps._run import _chunk_inputs, _loopback_cluster
from hrcmap.sweeps._runs import MARKERS, STORE, chunk_record, write_marker
from hrcmap.sweeps._zarr import write_chunk

#: name -> (extra TOML, the two chunk sizes measured, (a, b) grid shape).
WORKLOADS = {
    "analysis": ("", (1 << 17, 1 << 19), (2048, 1280)),
    "step": ('[simulate]\nduration = 5.0\ndt = 0.001\nscenario = "step"\n',
             (1 << 11, 1 << 13), (256, 160)),
    "switched": ('[simulate]\nduration = 5.0\ndt = 0.001\nscenario = "fig7_workspace"\n',
                 (1 << 11, 1 << 13), (256, 160)),
}

#: Assumed storage figures (not measured here): a shared file system (an NFS server or a
#: small parallel file system) and an object store (S3's documented per-prefix PUT rate).
STORAGE = {
    "shared_fs": {"bandwidth_Bps": 2e9, "creates_per_s": 5e3},
    "object_store": {"bandwidth_Bps_per_worker": 1e8, "puts_per_s_per_prefix": 3.5e3},
}

SIZES = (1e8, 1e9)
WORKERS = (1, 16, 256)


def _store_bytes(run: Path) -> int:
    return sum(p.stat().st_size for p in (run / STORE).rglob("*") if p.is_file())


def _store_files(run: Path) -> int:
    return sum(1 for p in run.rglob("*") if p.is_file())


def measure_chunks(name: str, chunk_points: int, reps: int, tmp: Path) -> dict:
    """Best (least) compute and write seconds of `reps` chunks of `chunk_points` points:
    on a shared machine the least is the closest to an uncontended core."""
    extra, _, (a, b) = WORKLOADS[name]
    cfg = parse_config(tomllib.loads(_GRID.format(a=a, b=b, sim="") + extra))
    run = tmp / f"{name}-{chunk_points}"
    # Creates the store and computes chunk 0: the kernel compiles there, not below.
    run_sweep(cfg, run, chunk_points=chunk_points, max_chunks=1, progress=False,
              allow_large=True)
    plan = plan_chunks(cfg.shape, chunk_points)
    assert plan.count > reps, (name, plan)
    bytes0, files0 = _store_bytes(run), _store_files(run)
    compute, write, points = [], [], 0
    for cid in range(1, reps + 1):
        t0 = time.perf_counter()
        region, block, swept = _chunk_inputs(cfg, plan, cid)
        out = cfg.model.evaluate(swept, cfg)
        values = {k: np.asarray(v).reshape(block) for k, v in out.items()}  # waits for XLA
        t1 = time.perf_counter()
        write_chunk(run, cfg.dims, region, values)
        write_marker(run, cid, chunk_record(run, values, cid, plan.grid))
        t2 = time.perf_counter()
        compute.append(t1 - t0)
        write.append(t2 - t1)
        points += int(np.prod(block))
    assert (run / MARKERS / f"{reps}.done").is_file()
    return {"chunk_points": points // reps, "compute_s": min(compute), "write_s": min(write),
            "bytes_per_point": (_store_bytes(run) - bytes0) / points,
            "files_per_chunk": (_store_files(run) - files0) / reps,
            "variables": len(values), "steps": _steps(cfg)}


def _steps(cfg) -> int:
    sim = cfg.simulate
    return round(sim["duration"] / sim["dt"]) if sim else 0


def _noop(i):
    return i


def _per_task(client, n: int) -> float:
    """Seconds a task: `n` no-op tasks submitted one by one, waited for together."""
    from distributed import wait

    wait([client.submit(_noop, i, pure=False) for i in range(50)])  # warm up
    t0 = time.perf_counter()
    futures = [client.submit(_noop, i, pure=False) for i in range(n)]
    wait(futures)
    return (time.perf_counter() - t0) / n


def measure_dask(n: int) -> dict:
    from distributed import Client, LocalCluster

    client, cluster = _loopback_cluster()
    try:
        inproc = _per_task(client, n)
    finally:
        client.close()
        cluster.close()
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, protocol="tcp://",
                      host="127.0.0.1", dashboard_address=None,
                      worker_dashboard_address="127.0.0.1:0",
                      scheduler_kwargs={"dashboard": False,
                                        "dashboard_address": "127.0.0.1:0"}) as cluster, \
            Client(cluster) as client:
        tcp = _per_task(client, n)
    return {"inproc_s_per_task": inproc, "tcp_s_per_task": tcp, "tasks": n}


def fit(small: dict, large: dict) -> tuple[float, float]:
    """(fixed seconds a chunk, seconds a point) through two chunk sizes' total times."""
    n0, n1 = small["chunk_points"], large["chunk_points"]
    t0, t1 = small["compute_s"] + small["write_s"], large["compute_s"] + large["write_s"]
    per_point = (t1 - t0) / (n1 - n0)
    fixed = t0 - per_point * n0
    if fixed < 0:  # noise larger than the fixed cost: proportional through the large one
        return 0.0, t1 / n1
    return fixed, per_point


def project(chunk: dict, fixed: float, per_point: float, task_s: float, n_points: float,
            workers: int) -> dict:
    """Wall-time bounds (s) and storage (bytes) of an `n_points` sweep on `workers`."""
    c = chunk["chunk_points"]
    tasks = math.ceil(n_points / c)
    files = tasks * chunk["files_per_chunk"]
    stored = n_points * chunk["bytes_per_point"]
    fs, obj = STORAGE["shared_fs"], STORAGE["object_store"]
    bounds = {
        "compute+write": tasks * (fixed + per_point * c) / workers,
        "scheduler": tasks * task_s,
        "fs bandwidth": stored / fs["bandwidth_Bps"],
        "fs creates": files / fs["creates_per_s"],
        "object bandwidth": stored / (obj["bandwidth_Bps_per_worker"] * workers),
        # One prefix a variable: each variable's PUTs share one prefix's rate.
        "object PUTs": tasks / obj["puts_per_s_per_prefix"],
    }
    fs_wall = max(bounds[k] for k in ("compute+write", "scheduler", "fs bandwidth",
                                      "fs creates"))
    obj_wall = max(bounds[k] for k in ("compute+write", "scheduler", "object bandwidth",
                                       "object PUTs"))
    return {"tasks": tasks, "files": files, "stored_bytes": stored, "bounds": bounds,
            "wall_shared_fs": fs_wall, "wall_object_store": obj_wall,
            "limit_shared_fs": max(bounds, key=lambda k: bounds[k] if "object" not in k
                                   else -1),
            "limit_object_store": max(bounds, key=lambda k: bounds[k] if "fs" not in k
                                      else -1)}


def _dur(s: float) -> str:
    for unit, size in (("d", 86400), ("h", 3600), ("min", 60)):
        if s >= size:
            return f"{s / size:.1f} {unit}"
    return f"{s:.2g} s"


def _bytes(b: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if b >= size:
            return f"{b / size:.1f} {unit}"
    return f"{b:.0f} B"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer chunks and tasks")
    ap.add_argument("--json", type=Path, help="write the raw figures here")
    args = ap.parse_args()
    reps = 1 if args.quick else 3
    load0 = os.getloadavg()[0]
    result = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                          "load_before": load0}, "workloads": {}, "storage": STORAGE}
    with tempfile.TemporaryDirectory(prefix="hrcmap-proj-") as tmp:
        for name, (_, sizes, _) in WORKLOADS.items():
            small, large = (measure_chunks(name, c, reps, Path(tmp)) for c in sizes)
            fixed, per_point = fit(small, large)
            result["workloads"][name] = {"small": small, "large": large,
                                         "fixed_s": fixed, "per_point_s": per_point}
    result["dask"] = measure_dask(300 if args.quick else 2000)
    result["machine"]["load_after"] = os.getloadavg()[0]
    task_s = result["dask"]["tcp_s_per_task"]

    print(f"machine: {os.cpu_count()} cores, load average {load0:.1f} before, "
          f"{result['machine']['load_after']:.1f} after (1 min)")
    print("\nper chunk, one thread (best of %d chunks):" % reps)
    print(f"{'workload':10} {'points':>7} {'compute s':>10} {'write s':>8} {'compute/pt':>11} "
          f"{'write/pt':>9} {'B/pt':>6} {'files':>5}")
    for name, w in result["workloads"].items():
        for m in (w["small"], w["large"]):
            c = m["chunk_points"]
            print(f"{name:10} {c:7d} {m['compute_s']:10.4f} {m['write_s']:8.4f} "
                  f"{m['compute_s'] / c:11.3e} {m['write_s'] / c:9.3e} "
                  f"{m['bytes_per_point']:6.1f} {m['files_per_chunk']:5.0f}")
        steps = w["large"]["steps"]
        rate = (f", {steps / w['per_point_s']:.3g} point-steps/s ({steps} steps a point)"
                if steps else "")
        print(f"{'':10} fit: {w['fixed_s'] * 1e3:.1f} ms a chunk + {w['per_point_s']:.3e} s a "
              f"point = {1 / w['per_point_s']:.3g} points/s{rate}")
    d = result["dask"]
    print(f"\nDask, per task ({d['tasks']} no-op tasks): in-process loopback cluster "
          f"{d['inproc_s_per_task'] * 1e3:.2f} ms, tcp:// LocalCluster on 127.0.0.1 "
          f"{d['tcp_s_per_task'] * 1e3:.2f} ms ({1 / d['tcp_s_per_task']:.0f} tasks/s)")
    print(f"\nassumed: {json.dumps(STORAGE)}; linear scaling per worker; the scheduler at "
          f"{task_s * 1e3:.2f} ms a task")
    result["projection"] = {}
    print(f"\n{'workload':10} {'points':>6} {'workers':>7} {'chunks':>8} {'stored':>8} "
          f"{'shared FS':>10} {'(limit)':16} {'object store':>12} {'(limit)':16}")
    for name, w in result["workloads"].items():
        for n in SIZES:
            for workers in WORKERS:
                p = project(w["large"], w["fixed_s"], w["per_point_s"], task_s, n, workers)
                result["projection"][f"{name}/{n:.0e}/{workers}"] = p
                print(f"{name:10} {n:6.0e} {workers:7d} {p['tasks']:8d} "
                      f"{_bytes(p['stored_bytes']):>8} {_dur(p['wall_shared_fs']):>10} "
                      f"{p['limit_shared_fs']:16} {_dur(p['wall_object_store']):>12} "
                      f"{p['limit_object_store']:16}")
    print("\nsmallest --chunk-points that keeps the scheduler off the critical path "
          "(tasks x task cost <= tasks x chunk time / workers):")
    for name, w in result["workloads"].items():
        need = {k: max(0.0, (k * task_s - w["fixed_s"]) / w["per_point_s"]) for k in WORKERS}
        print(f"  {name:10} default {w['large']['chunk_points']}: "
              + ", ".join(f"{k} workers >= {v:.3g}" for k, v in need.items()))
        result["workloads"][name]["min_chunk_points"] = need
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
