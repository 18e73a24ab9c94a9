"""Core benchmarks: hrcmap against what a user would otherwise run, in the same process.

    .venv/bin/python benchmarks/bench_core.py            # full (a few minutes)
    .venv/bin/python benchmarks/bench_core.py --quick    # smaller sizes

Prints points (or point-steps) per second and ratios, compile time excluded (every
kernel is called once before it is timed; best of 3). Baselines:

- simulation: a per-point ``scipy.integrate.solve_ivp`` loop (DOP853) at a tolerance
  chosen so that its error against a tight reference is no larger than hrcmap's;
- analysis: ``numpy.linalg.eigvals`` on a batch of 4x4 matrices (numpy's batched path);
- memory: peak resident memory of a 10^7-point analysis sweep (subprocess).

Issue 13 (``--only scale``): whole-process ``hrcmap --help`` and a 4e6-point analysis
sweep against ``numpy.linalg.eigvals`` on the same points, ``--workers`` speed-up for
analysis-only and simulated sweeps (against one worker pinned to one CPU, and against one
free worker; CPU seconds of the process and its workers), Zarr write throughput by codec
and chunk size, and the kernels beside the figures the issue quotes (and diffrax, where
installed); each beside the figures measured before (:data:`BEFORE13`).
``--only workers``: the same speed-up on sweeps large enough for the compute to
outweigh each worker's start-up (3.2e7 analysis points; 65536 and 262144 points x 25000
steps).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.integrate import solve_ivp

from hrcmap.analysis import analyze
from hrcmap.sim import PARAMETERS, SCENARIOS, CoupledParams, SwitchRules, simulate
from hrcmap.sim._params import MODEL_FIELDS, SWITCH_FIELDS

PAPER = {"K_Hp": 10.0, "K_Hd": 50.0, "K_Hf": 10.0, "K_HR": 30.0, "K_Rd": 10.0, "x_Hr": 0.1}


def best_of(fn, reps=3):
    fn()  # compile / warm up
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def grid_points(n, seed=0, stable=False):
    rng = np.random.default_rng(seed)
    K_Rp = rng.uniform(0.5, 10, n)
    K_Rf = rng.uniform(0.0 if stable else -5.0, 10, n)
    return CoupledParams.create(K_Rp=K_Rp, K_Rf=K_Rf, **PAPER)


def bench_simulation(n, duration, dt):
    steps = round(duration / dt)
    p = grid_points(n)
    out = {}
    for integ in ("exact", "rk4"):
        t = best_of(lambda integ=integ: simulate(p, duration=duration, dt=dt,
                                                 integrator=integ))
        out[integ] = n * steps / t
    sc = SCENARIOS["fig7_workspace"]
    vals = {k: s.default for k, s in PARAMETERS.items()} | sc.values | PAPER
    vals["x_Hr"] = 0.0
    rng = np.random.default_rng(1)
    vals["T_switch"] = rng.uniform(0, 1, n)
    vals["x_ws1"] = rng.uniform(0.05, 0.1, n)
    pm = CoupledParams.create(**{k: vals[k] for k in MODEL_FIELDS})
    rm = SwitchRules.create(**{k: vals[k] for k in SWITCH_FIELDS})
    t = best_of(lambda: simulate(pm, rm, duration=duration, dt=dt, switched=True))
    out["switched"] = n * steps / t
    return out


def bench_solve_ivp(n_points, duration, dt):
    """hrcmap vs a per-point solve_ivp loop at matched accuracy, 201 output samples.

    Two hrcmap set-ups a user would pick: the exact (ZOH) integrator stepping at the
    output interval (it is exact for any step), and RK4 at `dt`. For each, solve_ivp's
    tolerance is the loosest of 1e-4 ... 1e-12 whose error (against a DOP853 reference
    at rtol 1e-13) is no larger than hrcmap's.
    """
    from hrcmap.sim import system_matrices

    p = grid_points(n_points, seed=2, stable=True)
    t_eval = np.linspace(0, duration, 201)
    refs, fns = [], []
    for i in range(n_points):
        q = CoupledParams.create(K_Rp=float(p.K_Rp[i]), K_Rf=float(p.K_Rf[i]), **PAPER)
        A, E, e = system_matrices(q)
        b = E @ np.array([q.x_Rr, q.x_Hr]) + e
        fns.append(lambda t, X, A=A, b=b: A @ X + b)
        refs.append(solve_ivp(fns[-1], (0, duration), np.zeros(4), method="DOP853",
                              rtol=1e-13, atol=1e-15, t_eval=t_eval).y[0])
    refs = np.array(refs)

    def ivp_error(rtol):
        return max(np.abs(solve_ivp(f, (0, duration), np.zeros(4), method="DOP853",
                                    rtol=rtol, atol=rtol * 1e-3, t_eval=t_eval).y[0] - r).max()
                   for f, r in zip(fns, refs, strict=True))

    n_big = 16384
    pb = grid_points(n_big, seed=3, stable=True)
    rows = {}
    for label, integ, step in (("exact", "exact", duration / 200), ("rk4", "rk4", dt)):
        n_steps = round(duration / step)
        _, tr = simulate(p, duration=duration, dt=step, integrator=integ, trajectory=True,
                         decimate=n_steps // 200)
        err_h = float(np.abs(tr["x_R"] - refs[:, 1:]).max())
        chosen = next((r for r in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12)
                       if ivp_error(r) <= max(err_h, 1e-13)), 1e-12)

        def loop(chosen=chosen):
            for f in fns:
                solve_ivp(f, (0, duration), np.zeros(4), method="DOP853", rtol=chosen,
                          atol=chosen * 1e-3, t_eval=t_eval)

        t_ivp = best_of(loop, reps=2)
        t_h = best_of(lambda integ=integ, step=step, n_steps=n_steps: simulate(
            pb, duration=duration, dt=step, integrator=integ, decimate=n_steps // 200))
        rows[label] = {"dt": step, "hrcmap_points_per_s": n_big / t_h,
                       "solve_ivp_points_per_s": n_points / t_ivp, "hrcmap_error": err_h,
                       "solve_ivp_rtol": chosen,
                       "ratio": (n_big / t_h) / (n_points / t_ivp)}
    return rows


def bench_analysis(n):
    p = grid_points(n, seed=4)
    t_fast = best_of(lambda: analyze(p, abscissa=False))
    t_full = best_of(lambda: analyze(p))
    m = min(n, 1 << 17)
    K_Rp, K_Rf = np.asarray(p.K_Rp)[:m], np.asarray(p.K_Rf)[:m]

    def numpy_eigs():
        A = np.zeros((m, 4, 4))
        A[:, 0, 2] = A[:, 1, 3] = 1.0
        A[:, 2, 0] = -(K_Rp + K_Rf * 30.0)
        A[:, 2, 1] = -K_Rf * 30.0
        A[:, 3, 0] = -300.0
        A[:, 3, 1] = -310.0
        A[:, 2, 2], A[:, 3, 3] = -10.0, -50.0
        ev = np.linalg.eigvals(A)
        return ev.real.max(axis=1) < 0

    t_np = best_of(numpy_eigs)
    t_kernel = _kernel_time(p, n)
    return {"verdict_map_points_per_s": n / t_fast, "full_map_points_per_s": n / t_full,
            "verdict_kernel_points_per_s": n / t_kernel,
            "numpy_eigvals_points_per_s": m / t_np}


def _kernel_time(p, n):
    """Compute only: the jitted verdict kernel on arrays already in JAX (no numpy in/out)."""
    import jax
    import jax.numpy as jnp

    from hrcmap.analysis._stability import _analyze_jit

    with jax.enable_x64(True):
        leaves = {k: np.asarray(v, dtype=np.float64) for k, v in p.as_dict().items()}
        varying = frozenset(k for k, v in leaves.items() if v.size > 1)
        pc = CoupledParams(**{k: jnp.asarray(v if k in varying else v.reshape(-1)[0])
                              for k, v in leaves.items()})
        return best_of(lambda: jax.block_until_ready(
            _analyze_jit(pc, environment="none", abscissa=False, batched=varying, size=n)))


_MEM_SCRIPT = """
import resource, sys, tomllib
from hrcmap.sweeps import parse_config, run_sweep
cfg = parse_config(tomllib.loads('''
[model]
K_Rd = 10.0
[sweep.K_Rp]
start = 0.0
stop = 10.0
num = {side}
[sweep.K_Rf]
start = -5.0
stop = 10.0
num = {side}
'''))
import time
t0 = time.perf_counter()
run_sweep(cfg, sys.argv[1], progress=False)
wall = time.perf_counter() - t0
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, cfg.size, wall)
"""


def bench_memory(side):
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run([sys.executable, "-c", _MEM_SCRIPT.format(side=side),
                              os.path.join(tmp, "run")], capture_output=True, text=True,
                             check=True).stdout.split()
    rss_mb, size, wall = float(out[0]), int(out[1]), float(out[2])
    return {"points": size, "peak_rss_mb": rss_mb, "wall_s": wall,
            "points_per_s_incl_storage": size / wall}



# ------------------------------------------------------------------- scale (issue 13)

#: Figures quoted by issue 13 (measured on this 2-core machine when it was filed).
ISSUE13 = {
    "exact_then": 1.47e8, "rk4_then": 7.4e7,  # hrcmap, point-steps/s, one core
    "exact_c": 4.9e8, "rk4_c": 1.17e8,  # a plain C loop over the same ensemble, one core
    "exact_target": 2e8, "rk4_target": 1e8,
    "diffrax_tsit5": 1.9e6,  # vmapped Tsit5 at constant step, same ODE
    "sweep_4e6_s": 4.9, "sweep_over_eigvals": 2.4,  # whole process, and its speed-up
}

#: Measured on this machine just before the local executor became one-core worker
#: processes (threads of one process, zstd-0 codec, xarray region writes; main at 77b7238).
BEFORE13 = {"analysis_speedup": 1.08, "sim_speedup": 1.04, "cores_busy": 1.15,
            "analysis_points_per_s": 6.98e5, "sweep_1e6_s": 3.82, "eigvals_1e6_s": 2.47}

_GRID = """
[model]
K_Hp = 10.0
K_Hd = 50.0
K_Hf = 10.0
K_HR = 30.0
K_Rd = 10.0
x_Hr = 0.1
[sweep.K_Rp]
start = 0.0
stop = 10.0
num = {a}
[sweep.K_Rf]
start = -5.0
stop = 10.0
num = {b}
{sim}
"""


def _hrcmap(*args, env=None, cpu=None, with_cpu=False):
    """Wall time of a whole `hrcmap` process (interpreter start and imports included);
    with `with_cpu`, also the CPU seconds of it and its worker processes. `cpu`: run it on
    that one CPU only (a one-core machine)."""
    # taskset, not a preexec_fn: this process runs JAX's threads, a fork must exec at once.
    pin = ["taskset", "-c", str(cpu)] if cpu is not None else []
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([*pin, sys.executable, "-m", "hrcmap.cli", *map(str, args)], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    used = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return (wall, used) if with_cpu else wall


def _sweep(tmp, name, toml, *extra, cpu=None, env=None):
    """(whole-process wall, the executor's own wall from the manifest, CPU seconds of the
    process and its workers) of one sweep; `cpu`: pinned to that one CPU; `env`: more
    environment variables."""
    cfg = os.path.join(tmp, name + ".toml")
    with open(cfg, "w") as fh:
        fh.write(toml)
    out = os.path.join(tmp, name + "-run")
    # A cache of the benchmark's own: the first call pays the compilation, later ones
    # read it back as a user's second run does.
    env = {**os.environ, "JAX_COMPILATION_CACHE_DIR": os.path.join(tmp, "jax-cache"),
           **(env or {})}
    wall, used = _hrcmap("sweep", cfg, "--out", out, "--quiet", *extra, env=env, cpu=cpu,
                         with_cpu=True)
    with open(os.path.join(out, "manifest.json")) as fh:
        inner = json.load(fh)["last_session"]["wall_time_s"]
    subprocess.run(["rm", "-rf", out], check=True)
    return wall, inner, used


def _cores_used(toml, workers, chunk_points=None, reps=2):
    """(wall, CPU seconds of all threads) of an in-process sweep: CPU / wall is the number
    of cores the run kept busy, which the machine's other load does not inflate."""
    import tomllib

    from hrcmap.sweeps import parse_config, run_sweep

    cfg = parse_config(tomllib.loads(toml))
    best = None
    for _ in range(reps + 1):  # the first compiles
        with tempfile.TemporaryDirectory() as tmp:
            r0 = resource.getrusage(resource.RUSAGE_SELF)
            t0 = time.perf_counter()
            run_sweep(cfg, os.path.join(tmp, "run"), progress=False, workers=workers,
                      chunk_points=chunk_points)
            wall = time.perf_counter() - t0
            r1 = resource.getrusage(resource.RUSAGE_SELF)
        cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
        best = (wall, cpu) if best is None or wall < best[0] else best
    return best


def _burn(n):
    x = 0
    for i in range(n):
        x += i * i
    return x


def _machine_parallelism(workers, n=10_000_000):
    """Throughput of `workers` pure-Python CPU loops in forked processes against one: the
    most any speed-up against one worker can show on this machine at its present load."""
    import multiprocessing

    t0 = time.perf_counter()
    _burn(n)
    one = time.perf_counter() - t0
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        pool.map(_burn, [1000] * workers)  # started
        t0 = time.perf_counter()
        pool.map(_burn, [n] * workers)
        many = time.perf_counter() - t0
    return workers * one / many


def _stream(n, size=64 << 20):
    """Seconds for n copies of a `size`-byte array (memory-bound: a chunk's kernel,
    blosc and checksum each stream tens of MB)."""
    a = np.ones(size // 8)
    b = np.empty_like(a)
    np.copyto(b, a)
    t0 = time.perf_counter()
    for _ in range(n):
        np.copyto(b, a)
    return time.perf_counter() - t0


def _memory_parallelism(workers, n=150):
    """Throughput of `workers` memory-bound copy loops (64 MiB arrays, beyond the caches)
    in processes against one: what a memory-heavy workload such as an analysis sweep can
    gain from more cores here (the cores share the memory bus and last-level cache)."""
    import multiprocessing

    one = _stream(n)
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        pool.map(_stream, [1] * workers)  # started
        many = max(pool.map(_stream, [n] * workers))
    return workers * one / many


def _eigvals_grid(a, b, block=1 << 18):
    """numpy.linalg.eigvals verdicts on the same a x b grid as the sweep (time in s)."""
    K_Rp, K_Rf = (v.ravel() for v in np.meshgrid(np.linspace(0, 10, a), np.linspace(-5, 10, b),
                                                 indexing="ij"))
    t0 = time.perf_counter()
    for lo in range(0, K_Rp.size, block):
        kp, kf = K_Rp[lo:lo + block], K_Rf[lo:lo + block]
        A = np.zeros((kp.size, 4, 4))
        A[:, 0, 2] = A[:, 1, 3] = 1.0
        A[:, 2, 0] = -(kp + kf * 30.0)
        A[:, 2, 1] = -kf * 30.0
        A[:, 3, 0] = -300.0
        A[:, 3, 1] = -310.0
        A[:, 2, 2], A[:, 3, 3] = -10.0, -50.0
        np.linalg.eigvals(A).real.max(axis=1)
    return time.perf_counter() - t0


def _zarr_writes(n=1 << 20):
    """Points/s of writing the 12 analysis variables of `n` points, by codec and chunk size."""
    import xarray as xr
    import zarr.codecs as zc

    from hrcmap.analysis._stability import ANALYSIS_VARIABLES
    from hrcmap.kinds.coupled import _dtype
    from hrcmap.sweeps._zarr import _FILL

    rng = np.random.default_rng(5)
    values = {}
    for name in ANALYSIS_VARIABLES:
        dt = _dtype(name)
        # Maps are smooth: a sorted random field compresses like a real one.
        raw = np.sort(rng.uniform(-5, 5, n))
        values[name] = (raw > 0 if dt == "bool" else raw.astype(dt) if dt != "float64"
                        else raw)
    codecs = {"zstd-0 (hrcmap 0.1)": [zc.ZstdCodec(level=0)], "none": None,
              "blosc-lz4-shuffle": [zc.BloscCodec(cname="lz4", clevel=5, shuffle="shuffle")],
              "zstd-3": [zc.ZstdCodec(level=3)]}
    rows = {}
    for chunk in (1 << 16, 1 << 18, 1 << 20):
        for label, comp in codecs.items():
            with tempfile.TemporaryDirectory() as tmp:
                import dask.array as da

                store = os.path.join(tmp, "s.zarr")
                tmpl = xr.Dataset({k: ("p", da.full(n, _FILL[_dtype(k)], dtype=v.dtype,
                                                    chunks=chunk)) for k, v in values.items()})
                tmpl.to_zarr(store, mode="w", compute=False, consolidated=False,
                             encoding={k: {"chunks": (chunk,), "compressors": comp}
                                       for k in values})
                t0 = time.perf_counter()
                for lo in range(0, n, chunk):
                    xr.Dataset({k: ("p", v[lo:lo + chunk]) for k, v in values.items()}).to_zarr(
                        store, region={"p": slice(lo, lo + chunk)}, consolidated=False)
                wall = time.perf_counter() - t0
                size = sum(os.path.getsize(os.path.join(d, f))
                           for d, _, fs in os.walk(store) for f in fs)
            rows[f"{label}, {chunk} points/chunk"] = {"points_per_s": n / wall,
                                                       "bytes_per_point": size / n}
    # Through zarr directly (no xarray Dataset per chunk), as hrcmap writes since issue 13:
    # zarr's default codec (zstd level 0, hrcmap 0.1's) and hrcmap's CODEC (blosc lz4).
    import zarr

    from hrcmap.sweeps._zarr import _compressors

    chunk = 1 << 18
    for label, comp in (("zstd-0", [zc.ZstdCodec(level=0)]), ("blosc-lz4-shuffle (default)",
                                                               list(_compressors()))):
        with tempfile.TemporaryDirectory() as tmp:
            store = os.path.join(tmp, "s.zarr")
            group = zarr.open_group(store, mode="w")
            arrays = {k: group.create_array(k, shape=(n,), chunks=(chunk,), dtype=v.dtype,
                                            compressors=comp) for k, v in values.items()}
            t0 = time.perf_counter()
            for lo in range(0, n, chunk):
                for k, v in values.items():
                    arrays[k][lo:lo + chunk] = v[lo:lo + chunk]
            wall = time.perf_counter() - t0
            size = sum(os.path.getsize(os.path.join(d, f))
                       for d, _, fs in os.walk(store) for f in fs)
        rows[f"{label} through zarr directly (hrcmap's path), {chunk} points/chunk"] = {
            "points_per_s": n / wall, "bytes_per_point": size / n}
    return rows


def _checksums(size=16 << 20, reps=5):
    """GB/s on one core of the markers' checksum (hrcmap.sweeps._runs.DIGEST, xxh3_128)
    and of sha256 (the markers' checksum before, still read from older runs)."""
    import hashlib

    import xxhash

    data = np.random.default_rng(6).bytes(size)
    out = {}
    for name, fn in (("xxh3_128", xxhash.xxh3_128_hexdigest),
                     ("sha256", lambda b: hashlib.sha256(b).hexdigest())):
        fn(data)
        t0 = time.perf_counter()
        for _ in range(reps):
            fn(data)
        out[name] = reps * size / (time.perf_counter() - t0) / 1e9
    return out


def _diffrax(n=4096, steps=1000, dt=1e-3):
    """Point-steps/s of diffrax's vmapped Tsit5 at constant step (None if not installed)."""
    try:
        import diffrax
    except ImportError:
        return None
    import jax
    import jax.numpy as jnp

    from hrcmap.sim import system_matrices

    with jax.enable_x64(True):
        p = grid_points(n, stable=True)
        A, E, e = system_matrices(p)
        A = jnp.asarray(np.broadcast_to(A, (n, 4, 4)))
        b = jnp.asarray(np.broadcast_to(
            np.einsum("...ij,...j->...i", E, np.stack([np.asarray(p.x_Rr) * np.ones(n),
                                                      np.asarray(p.x_Hr) * np.ones(n)], -1))
            + e, (n, 4)))

        def one(A, b):
            term = diffrax.ODETerm(lambda t, y, args: args[0] @ y + args[1])
            return diffrax.diffeqsolve(term, diffrax.Tsit5(), 0.0, steps * dt, dt,
                                       jnp.zeros(4), args=(A, b), max_steps=steps + 1).ys

        f = jax.jit(jax.vmap(one))
        t = best_of(lambda: jax.block_until_ready(f(A, b)), reps=2)
    return n * steps / t


def bench_scale(quick: bool, kernels: dict | None):
    """Issue 13's figures: start-up, whole-process sweep vs numpy, workers, Zarr writes."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    res = {"cores": cores, "load_before": os.getloadavg()}
    res["help_s"] = min(_hrcmap("--help") for _ in range(3))
    res["machine_parallelism"] = [_machine_parallelism(cores)]
    side = 1000 if quick else 2000
    with tempfile.TemporaryDirectory() as tmp:
        toml = _GRID.format(a=side, b=side, sim="")
        res["analysis_points"] = side * side
        res["analysis_cold_s"] = _sweep(tmp, "an", toml)[0]  # empty compilation cache
        one = min(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
        # Alternate the runs so that a change in the machine's load hits all of them.
        # "1 on 1 core": one worker pinned to one CPU, what a second core is measured
        # against; "1": one worker free to use every core (XLA parallelises one kernel).
        runs = {"w1_core": [], "w1": [], "wN": []}
        for _ in range(2):
            runs["w1_core"].append(_sweep(tmp, "an", toml, "--workers", 1, cpu=one))
            runs["w1"].append(_sweep(tmp, "an", toml, "--workers", 1))
            runs["wN"].append(_sweep(tmp, "an", toml))
        for key, rs in runs.items():
            best = min(rs)
            res[f"analysis_{key}"] = {"whole_s": best[0], "inner_s": min(r[1] for r in rs),
                                      "cpu_s": best[2]}
        sim = "[simulate]\nduration = 2.0\ndt = 0.001\n"
        a, b = (128, 64) if quick else (256, 128)
        stoml = _GRID.format(a=a, b=b, sim=sim)
        res["sim_points"] = a * b
        ck = str(a * b // 8)  # 8 chunks
        _sweep(tmp, "sim", stoml, "--chunk-points", ck)  # compile into the cache
        runs = {"w1_core": [], "w1": [], "wN": []}
        for _ in range(2):
            runs["w1_core"].append(_sweep(tmp, "sim", stoml, "--workers", 1,
                                          "--chunk-points", ck, cpu=one))
            runs["w1"].append(_sweep(tmp, "sim", stoml, "--workers", 1, "--chunk-points", ck))
            runs["wN"].append(_sweep(tmp, "sim", stoml, "--chunk-points", ck))
        for key, rs in runs.items():
            best = min(rs, key=lambda r: r[1])
            res[f"sim_{key}"] = {"whole_s": best[0], "inner_s": best[1], "cpu_s": best[2]}
        res["stored_kernels"] = _stored_kernels(tmp, {
            "analysis": ("an", toml, ()), "simulated": ("sim", stoml, ("--chunk-points", ck))})
        small = _GRID.format(a=side // 2, b=side // 2, sim="")
        res["cores_used"] = {
            "analysis_1": _cores_used(small, 1), f"analysis_{cores}": _cores_used(small, cores),
            "sim_1": _cores_used(stoml, 1, a * b // 8),
            f"sim_{cores}": _cores_used(stoml, cores, a * b // 8)}
    res["eigvals_s"] = _eigvals_grid(side, side)
    res["zarr_writes"] = _zarr_writes(1 << (18 if quick else 20))
    res["checksums_gb_per_s"] = _checksums()
    res["diffrax_point_steps_per_s"] = _diffrax()
    res["kernels"] = kernels
    res["machine_parallelism"].append(_machine_parallelism(cores))
    res["load_after"] = os.getloadavg()
    return res



def _stored_kernels(tmp, cases):
    """Whole-process sweeps with the stored kernels (hrcmap._aot) and without
    (``HRCMAP_AOT=0``: each worker traces and lowers the kernels and reads them from JAX's
    cache), alternated, 3 pairs each: {case: (best on, best off, every pair's off - on)}."""
    out = {}
    off = {"HRCMAP_AOT": "0"}
    for label, (name, toml, extra) in cases.items():
        _sweep(tmp, name, toml, *extra, env=off)  # JAX's cache for the jit path
        on_s, off_s = [], []
        for _ in range(3):
            on_s.append(_sweep(tmp, name, toml, *extra)[0])
            off_s.append(_sweep(tmp, name, toml, *extra, env=off)[0])
        out[label] = (min(on_s), min(off_s), [b - a for a, b in zip(on_s, off_s, strict=True)])
    return out


def bench_workers(quick: bool):
    """--workers speed-up on sweeps whose compute outweighs the workers' start-up.

    Each forked worker pays a fixed cost before its first chunk (it loads the stored
    kernels, hrcmap._aot: ~0.1 s each here; JAX alone traced and lowered them and read them
    from its cache, ~0.3-0.35 s each), on top of the parent's start-up; on the scale
    section's sweeps (1e6-4e6 analysis points, 32768 simulated points of 2 s) that cost is
    as large as the compute. Here: an analysis-only
    map of 3.2e7 points and simulated maps of 65536 and 262144 points x 25000 steps
    (about 6, 7 and 26 s on one core of the 2-core machine; at 8e6 points and 5000 steps,
    the sizes before the exact integrator got faster, the start-up was still a fifth of
    one worker's time), each as one worker pinned to one CPU (what a second core is
    measured against) and as `cores` workers, alternated, best of 3; the executor's own
    wall time (manifest) and the whole process. A simulated worker's start-up (the
    analysis and simulator kernels: ~0.2 s loaded, ~0.7 s traced, lowered and read from
    JAX's cache) is paid by each worker at once, so it bounded the speed-up of the 8-chunk
    map near 1.75x on 2 cores before the kernels were stored; the 32-chunk map shows the
    steady state. Beside the machine's parallelism for CPU loops, its parallelism for
    memory-bound copies: an analysis chunk streams its ~50 MB through the kernel, blosc
    and the checksum, so its speed-up is bounded by the memory bus's. ``--quick``: 2e6 points, 16384
    points x 2000 steps.
    """
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    one = min(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    res = {"cores": cores, "load_before": os.getloadavg(),
           "machine_parallelism": [_machine_parallelism(cores)],
           "memory_parallelism": [_memory_parallelism(cores)]}
    side = 1414 if quick else 5657
    a, b, dur = (128, 128, 2.0) if quick else (256, 256, 25.0)
    sim = f"[simulate]\nduration = {dur}\ndt = 0.001\n"
    cases = {"analysis": (_GRID.format(a=side, b=side, sim=""), side * side, []),
             "simulated": (_GRID.format(a=a, b=b, sim=sim), a * b,
                           ["--chunk-points", str(a * b // 8)])}
    if not quick:  # the same chunks, four times as many
        cases["simulated, 32 chunks"] = (_GRID.format(a=2 * a, b=2 * b, sim=sim), 4 * a * b,
                                         ["--chunk-points", str(a * b // 8)])
    with tempfile.TemporaryDirectory() as tmp:
        for name, (toml, points, extra) in cases.items():
            _sweep(tmp, name, toml, *extra)  # compile into the benchmark's cache
            runs = {"w1_core": [], "wN": []}
            host = []  # the machine's own parallelism just before each pair
            for _ in range(3):  # best of 3: this shared host varies by 20 % from run to run
                host.append(_machine_parallelism(cores))
                runs["w1_core"].append(_sweep(tmp, name, toml, "--workers", 1, *extra,
                                              cpu=one))
                runs["wN"].append(_sweep(tmp, name, toml, "--workers", cores, *extra))
            res[name] = {"points": points, "host_parallelism": host,
                         **{k: {"whole_s": min(r[0] for r in rs),
                                "inner_s": min(r[1] for r in rs),
                                "inner_runs": [r[1] for r in rs]} for k, rs in runs.items()}}
    res["machine_parallelism"].append(_machine_parallelism(cores))
    res["memory_parallelism"].append(_memory_parallelism(cores))
    res["load_after"] = os.getloadavg()
    return res


def print_workers(r):
    print("workers: %d cores, load average %.1f before, %.1f after; machine parallelism "
          "(%d CPU loops against one) %s; memory parallelism (%d copy loops of 64 MiB "
          "arrays against one) %s"
          % (r["cores"], r["load_before"][0], r["load_after"][0], r["cores"],
             " and ".join("%.2f" % x for x in r["machine_parallelism"]), r["cores"],
             " and ".join("%.2f" % x for x in r.get("memory_parallelism", []))))
    for name in ("analysis", "simulated", "simulated, 32 chunks"):
        if name not in r:
            continue
        x = r[name]
        one, many = x["w1_core"], x["wN"]
        print("  %s, %.3g points: executor %.2f s on 1 worker on 1 core, %.2f s on %d workers "
              "(%.3g points/s): speed-up %.2fx (target 1.8x); whole process %.2f s vs %.2f s "
              "(%.2fx)"
              % (name, x["points"], one["inner_s"], many["inner_s"], r["cores"],
                 x["points"] / many["inner_s"],
                 one["inner_s"] / many["inner_s"], one["whole_s"], many["whole_s"],
                 one["whole_s"] / many["whole_s"]))
        if "inner_runs" in one:
            # Each 1-worker run and the parallel run after it share the host's state (it
            # drifts over minutes here): their ratio is the least noisy speed-up figure.
            pairs = [a / b for a, b in zip(one["inner_runs"], many["inner_runs"], strict=True)]
            print("    every run, executor: %s s on 1 worker; %s s on %d workers; speed-up of "
                  "each alternated pair %s (median %.2fx); the machine's own %d loops just "
                  "before each pair: %s"
                  % (", ".join("%.2f" % t for t in one["inner_runs"]),
                     ", ".join("%.2f" % t for t in many["inner_runs"]), r["cores"],
                     ", ".join("%.2fx" % q for q in pairs), float(np.median(pairs)),
                     r["cores"], ", ".join("%.2fx" % h for h in x.get("host_parallelism", []))))

def print_scale(r):
    q = ISSUE13
    print("scale: %d cores, load average %.1f before, %.1f after (1 min)"
          % (r["cores"], r["load_before"][0], r["load_after"][0]))
    print("machine: %d CPU loops in processes ran %s times one loop's throughput (before, "
          "after): the most a speed-up against one worker can show at this load"
          % (r["cores"], " and ".join("%.2f" % x for x in r["machine_parallelism"])))
    print("start-up: `hrcmap --help` %.2f s (whole process)" % r["help_s"])
    b = BEFORE13
    n = r["analysis_points"]
    an, an1, anc = r["analysis_wN"], r["analysis_w1"], r["analysis_w1_core"]
    print("analysis sweep, %.3g points, whole process: %.2f s (%.2f s with an empty "
          "compilation cache; issue: %.1f s for 4e6, before: %.2f s for 1e6), numpy eigvals on "
          "the same points (in process, no imports) %.2f s: %.1fx faster (issue: %.1fx, "
          "before: %.1fx, target 5x)"
          % (n, an["whole_s"], r["analysis_cold_s"], q["sweep_4e6_s"], b["sweep_1e6_s"],
             r["eigvals_s"], r["eigvals_s"] / an["whole_s"], q["sweep_over_eigvals"],
             b["eigvals_1e6_s"] / b["sweep_1e6_s"]))
    print("analysis sweep incl. Zarr writes (executor only): %.3g points/s on %d workers "
          "(before: %.3g; target 1e7), %.3g on 1 worker, %.3g on 1 worker on 1 core: "
          "speed-up %.2fx against 1 worker on 1 core (target 1.8x on 2 cores), %.2fx against "
          "1 worker (before: %.2fx)"
          % (n / an["inner_s"], r["cores"], b["analysis_points_per_s"], n / an1["inner_s"],
             n / anc["inner_s"], anc["inner_s"] / an["inner_s"], an1["inner_s"] / an["inner_s"],
             b["analysis_speedup"]))
    sn, s1, sc = r["sim_wN"], r["sim_w1"], r["sim_w1_core"]
    print("simulated sweep (%d points, 2000 steps, executor only): %.2f s on %d workers, "
          "%.2f s on 1, %.2f s on 1 on 1 core: speed-up %.2fx against 1 on 1 core (target "
          "1.8x), %.2fx against 1 (before: %.2fx)"
          % (r["sim_points"], sn["inner_s"], r["cores"], s1["inner_s"], sc["inner_s"],
             sc["inner_s"] / sn["inner_s"], s1["inner_s"] / sn["inner_s"], b["sim_speedup"]))
    for label, x in (("analysis", an), ("analysis, 1 worker", an1),
                     ("analysis, 1 worker on 1 core", anc), ("simulated", sn),
                     ("simulated, 1 worker", s1), ("simulated, 1 worker on 1 core", sc)):
        print("  whole process, %s: %.2f s, %.2f CPU s (it and its workers): %.2f cores kept "
              "busy (before: %.2f with %d workers)"
              % (label, x["whole_s"], x["cpu_s"], x["cpu_s"] / x["whole_s"], b["cores_busy"],
                 r["cores"]))
    for label, (on, off, gains) in r.get("stored_kernels", {}).items():
        print("  stored kernels, %s sweep on %d workers, whole process: %.2f s, %.2f s with "
              "HRCMAP_AOT=0 (best of 3 alternated; each pair's difference %s s)"
              % (label, r["cores"], on, off, ", ".join("%.2f" % g for g in gains)))
    for label, (wall, cpu) in r["cores_used"].items():
        print("  in process (threads: JAX runs here), %s workers: %.2f s, %.2f CPU s: %.2f "
              "cores kept busy"
              % (label.replace("_", ", "), wall, cpu, cpu / wall))
    for label, z in r["zarr_writes"].items():
        print("  zarr writes, %s: %.3g points/s, %.1f bytes/point"
              % (label, z["points_per_s"], z["bytes_per_point"]))
    c = r["checksums_gb_per_s"]
    print("  chunk markers' checksum, one core: xxh3_128 %.1f GB/s, sha256 (before) %.1f GB/s "
          "(%.0fx)" % (c["xxh3_128"], c["sha256"], c["xxh3_128"] / c["sha256"]))
    if r["kernels"]:
        print_kernels(r["kernels"], r["diffrax_point_steps_per_s"])


# ----------------------------------------------------------------- kernels (issue 13)

_C_SOURCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "c_kernels.c")


def _c_kernels(tmp):
    """benchmarks/c_kernels.c compiled here (cc -O3 -march=native), or None without cc."""
    import ctypes
    import shutil

    cc = shutil.which("cc") or shutil.which("gcc")
    so = os.path.join(tmp, "c_kernels.so")
    if cc is None or subprocess.run([cc, "-O3", "-march=native", "-shared", "-fPIC", "-o", so,
                                     _C_SOURCE], capture_output=True).returncode:
        return None
    lib = ctypes.CDLL(so)
    ptr, size, dbl = ctypes.POINTER(ctypes.c_double), ctypes.c_size_t, ctypes.c_double
    lib.exact_map.argtypes = [size, size, ptr, ptr, dbl, ptr, ptr]
    lib.rk4.argtypes = [size, size, dbl, ptr, ptr] + [dbl] * 7 + [ptr, ptr]
    return lib


def _cpu_best(fn, reps=3):
    """Least CPU time of `reps` calls after a warm-up: on a shared machine the CPU time of
    a process pinned to one core is what that core gave it, whoever else queued there."""
    fn()
    times = []
    for _ in range(reps):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return min(times)


def kernel_worker(n, steps, dt=1e-3):
    """Point-steps/s of hrcmap's exact and rk4 `simulate` on this process's CPUs, beside
    the C loops of c_kernels.c and a numpy loop of the exact map, all in this process."""
    p = grid_points(n)
    res = {}
    for integ in ("exact", "rk4"):
        res[integ] = n * steps / _cpu_best(lambda integ=integ: simulate(
            p, duration=steps * dt, dt=dt, integrator=integ))
    rng = np.random.default_rng(6)
    G = rng.uniform(-1e-3, 1e-3, (16, n))
    c = rng.uniform(-1e-6, 1e-6, (4, n))
    x, peak = np.zeros((4, n)), np.zeros(n)
    with tempfile.TemporaryDirectory() as tmp:
        lib = _c_kernels(tmp)
        if lib is not None:
            import ctypes

            def ptr(a):
                return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

            kp, kf = np.asarray(p.K_Rp, float), np.asarray(p.K_Rf, float)
            res["c_exact"] = n * steps / _cpu_best(lambda: lib.exact_map(
                n, steps, ptr(G), ptr(c), 30.0, ptr(x), ptr(peak)), reps=5)
            res["c_rk4"] = n * steps / _cpu_best(lambda: lib.rk4(
                n, steps, dt, ptr(kp), ptr(kf), 10.0, 10.0, 50.0, 10.0, 30.0, 0.0, 0.1, ptr(x),
                ptr(peak)), reps=5)
    tmp1, tmp2 = np.empty(n), np.empty(n)

    def numpy_exact(k=max(steps // 10, 1)):  # what a user writes without a kernel compiler
        X = np.zeros((4, n))
        pk = np.zeros(n)
        for _ in range(k):
            new = []
            for i in range(4):
                acc = np.multiply(G[4 * i], X[0])
                for j in range(1, 4):
                    acc += np.multiply(G[4 * i + j], X[j], out=tmp1)
                acc += c[i]
                new.append(acc)
            for i in range(4):
                X[i] += new[i]
            np.abs(np.multiply(X[0] + X[1], 30.0, out=tmp2), out=tmp2)
            np.maximum(pk, tmp2, out=pk)
        return k

    res["numpy_exact"] = n * max(steps // 10, 1) / _cpu_best(numpy_exact)
    return res


def bench_kernels(quick: bool):
    """Per-core kernel figures: `kernel_worker` in a child pinned to one core, XLA's CPU
    client single-threaded; the machine's load average is recorded beside them."""
    n, steps = (4096, 1000) if quick else (16384, 2000)
    env = {**os.environ, "XLA_FLAGS": (os.environ.get("XLA_FLAGS", "")
                                       + " --xla_cpu_multi_thread_eigen=false").strip()}
    core = min(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    pin = (lambda: os.sched_setaffinity(0, {core})) if core is not None else None
    load = os.getloadavg()
    out = subprocess.run([sys.executable, os.path.abspath(__file__), "--kernel-worker",
                          f"{n},{steps}"], env=env, preexec_fn=pin, capture_output=True,
                         text=True, check=True).stdout
    res = json.loads(out.strip().splitlines()[-1])
    res.update(points=n, steps=steps, core=core, load=load, load_after=os.getloadavg())
    return res


def print_kernels(k, diffrax_figure):
    """hrcmap's kernels beside the C loops (measured now, and as issue 13 quotes them)."""
    q = ISSUE13
    print("kernels, one core (core %s, XLA single-threaded, CPU time), %d points x %d steps, "
          "load average %.1f before, %.1f after (1 min):"
          % (k["core"], k["points"], k["steps"], k["load"][0], k["load_after"][0]))
    for integ in ("exact", "rk4"):
        here = k.get(f"c_{integ}")
        print("  %s: %.3g point-steps/s = %.2fx the issue's hrcmap %.3g, %.2fx its target %.3g, "
              "%.2fx its C loop %.3g; %s"
              % (integ, k[integ], k[integ] / q[f"{integ}_then"], q[f"{integ}_then"],
                 k[integ] / q[f"{integ}_target"], q[f"{integ}_target"],
                 k[integ] / q[f"{integ}_c"], q[f"{integ}_c"],
                 "C loop here %.3g (hrcmap %.2fx)" % (here, k[integ] / here) if here
                 else "no C compiler here"))
    print("  numpy loop of the exact map here: %.3g point-steps/s (hrcmap exact %.0fx)"
          % (k["numpy_exact"], k["exact"] / k["numpy_exact"]))
    if diffrax_figure:
        print("  diffrax Tsit5 (measured here, both cores): %.3g point-steps/s; hrcmap rk4 / "
              "diffrax %.0fx" % (diffrax_figure, k["rk4"] / diffrax_figure))
    else:
        print("  diffrax not installed; the issue quotes %.3g point-steps/s for it: hrcmap rk4 "
              "/ that %.0fx" % (q["diffrax_tsit5"], k["rk4"] / q["diffrax_tsit5"]))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", help="also write the figures to this file")
    ap.add_argument("--only", choices=["all", "core", "scale", "kernels", "workers"],
                    default="all",
                    help="core: the figures above; scale: issue 13's (start-up, workers, Zarr); "
                         "kernels: issue 13's per-core kernel figures only; workers: the "
                         "--workers speed-up on larger sweeps")
    ap.add_argument("--kernel-worker", help=argparse.SUPPRESS)  # POINTS,STEPS: bench_kernels
    args = ap.parse_args()
    q = args.quick
    if args.kernel_worker:
        print(json.dumps(kernel_worker(*map(int, args.kernel_worker.split(",")))))
        return
    if args.only == "kernels":
        print_kernels(bench_kernels(q), _diffrax())
        return
    if args.only == "workers":
        print_workers(bench_workers(q))
        return
    if args.only == "scale":
        res = {"scale": bench_scale(q, bench_kernels(q))}
        print_scale(res["scale"])
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(res, fh, indent=2)
        return
    res = {
        "simulation_point_steps_per_s": bench_simulation(4096 if q else 16384, 1.0 if q else 2.0,
                                                         1e-3),
        "vs_solve_ivp": bench_solve_ivp(10 if q else 40, 5.0, 1e-3),
        "analysis": bench_analysis(1 << (18 if q else 20)),
        "memory": bench_memory(1000 if q else 3163),
    }
    s, v, a, m = (res[k] for k in ("simulation_point_steps_per_s", "vs_solve_ivp", "analysis",
                                   "memory"))
    print("simulation (point-steps/s): exact %.3g, rk4 %.3g, switched %.3g (switched/rk4 %.2f)"
          % (s["exact"], s["rk4"], s["switched"], s["switched"] / s["rk4"]))
    for label, r in v.items():
        print("vs solve_ivp, %s dt %g (points/s, 5 s, 201 samples): hrcmap %.3g, solve_ivp "
              "%.3g (rtol %g): ratio %.0fx; hrcmap max error %.2g"
              % (label, r["dt"], r["hrcmap_points_per_s"], r["solve_ivp_points_per_s"],
                 r["solve_ivp_rtol"], r["ratio"], r["hrcmap_error"]))
    print("analysis (points/s): verdict map %.3g (compute only %.3g), with spectral abscissa "
          "%.3g, numpy eigvals %.3g: ratios %.0fx / %.0fx"
          % (a["verdict_map_points_per_s"], a["verdict_kernel_points_per_s"],
             a["full_map_points_per_s"],
             a["numpy_eigvals_points_per_s"],
             a["verdict_map_points_per_s"] / a["numpy_eigvals_points_per_s"],
             a["full_map_points_per_s"] / a["numpy_eigvals_points_per_s"]))
    print("memory: %d-point analysis sweep, peak RSS %.0f MB, %.1f s (%.3g points/s incl. "
          "Zarr writes)" % (m["points"], m["peak_rss_mb"], m["wall_s"],
                            m["points_per_s_incl_storage"]))
    print("this process peak RSS %.0f MB" % (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
                                            / 1024))
    if args.only == "all":
        res["scale"] = bench_scale(q, bench_kernels(q))
        print_scale(res["scale"])
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)


if __name__ == "__main__":
    main()
