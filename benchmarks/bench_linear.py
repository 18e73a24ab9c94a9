"""Benchmark of the generic n-state linear analysis (issue 11).

    PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_linear.py [--quick] [--cpu-devices N]

Prints points per second (compile excluded: every kernel runs once before it is timed;
best of 3) for

- n = 4 on the coupled model's A: the generic path against the specialised quartic
  path (``hrcmap.analysis.analyze`` on CoupledParams) on the same points, both through
  their public numpy-in/numpy-out functions, and the generic jit kernel alone;
- n = 6 and n = 12 on random matrices (half stable): kernel alone and public function;
- numpy's batched ``eigvals`` on the same matrices (the per-point alternative);

- the n = 6 map as a user makes it: ``hrcmap sweep`` of ``benchmarks/chain6.toml`` (a
  linear-kind chain of masses, whole process, a worker per core) at two sizes, its points/s
  including the Zarr writes with and without the workers' one-time warm-up (the
  difference of the two runs), beside numpy ``eigvals`` on the same model's matrices;

with the accuracy against numpy eigvals (max |abscissa error| / spectral radius, verdict
mismatches away from the boundary) and the share of points the fast abscissa hands to
the numpy fallback; and the first-call wall time at n = 12 (compile included: the loop
form above UNROLL_MAX, docs/model.md §7.4), measured first, in a fresh process.

Every speed is also printed as a ratio against the issue's target (issue 11: the generic
path at n = 4 within 3x of the quartic path; n = 6 >= 1e6 points/s, compute), with the
1-minute load average before and after (the machine is shared: compare ratios from one
run, not absolute rates across runs).

``--cpu-devices`` (default: one per core) sets ``jax_num_cpu_devices``: the generic path
hands its chunks to the devices in turn (docs/model.md §7.4), so ``--cpu-devices 1`` is the
one-thread figure. The quartic ``analyze`` runs on one device either way, so at more than
one device the n = 4 ratio compares the generic path on every core with the quartic path
on one.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import jax
import numpy as np

from hrcmap.analysis import analyze, linear_analysis
from hrcmap.analysis._linear import _linear_jit
from hrcmap.analysis._lmi import coupled_matrices
from hrcmap.sim import CoupledParams

PAPER = {"K_Hp": 10.0, "K_Hd": 50.0, "K_Hf": 10.0, "K_HR": 30.0, "K_Rd": 10.0, "x_Hr": 0.1}


def best_of(fn, reps=3):
    fn()
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def random_matrices(n, N, seed=0):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((N, n, n))
    ev = np.linalg.eigvals(A)
    shift = ev.real.max(1) - np.abs(ev).max(1) * rng.uniform(-0.5, 0.5, N)
    return A - shift[:, None, None] * np.eye(n)


def kernel_rate(A, chunk):
    """Points/s of the jit kernel alone on device arrays (no numpy edge, no fallback)."""
    chunk = min(chunk, len(A))
    devs = jax.local_devices()
    with jax.enable_x64(True):
        # Chunks to the devices in turn, as linear_analysis does (one per CPU core when
        # the process has as many CPU devices: --cpu-devices).
        blocks = [jax.device_put(A[i:i + chunk], devs[k % len(devs)])
                  for k, i in enumerate(range(0, len(A) - chunk + 1, chunk))]
        bs = [jax.device_put(np.zeros((chunk, A.shape[-1])), d) for d in devs]

        def run():
            outs = [_linear_jit(blk, bs[k % len(devs)], 1e-10, True, True)
                    for k, blk in enumerate(blocks)]
            jax.block_until_ready(outs)

        t = best_of(run)
        conv = np.mean(np.asarray(_linear_jit(blocks[0], bs[0], 1e-10, True, True)
                                  ["converged"]))
    return len(blocks) * chunk / t, conv


def accuracy(A, r):
    ev = np.linalg.eigvals(A)
    sa, rho = ev.real.max(1), np.abs(ev).max(1)
    away = np.abs(sa) > 1e-6 * rho
    err = np.max(np.abs(r["spectral_abscissa"] - sa) / rho)
    return err, int(np.sum(r["stable"][away] != (sa[away] < 0)))


#: Issue 11's targets.
TARGET_N4_RATIO, TARGET_N6_RATE = 3.0, 1e6


def verdict(ok):
    return "meets target" if ok else "MISSES target"


def first_call_n12():
    """Wall time of the first linear_analysis call at n = 12 (one block of points, then a
    whole chunk: the two kernel sizes linear_analysis compiles per n)."""
    A = random_matrices(12, 1 << 14, seed=1)
    t0 = time.perf_counter()
    linear_analysis(A[:1000])
    t1 = time.perf_counter()
    linear_analysis(A)
    t2 = time.perf_counter()
    return t1 - t0, t2 - t1


CHAIN6 = os.path.join(os.path.dirname(os.path.abspath(__file__)), "chain6.toml")


def map_rate(quick: bool):
    """The n = 6 map as a user makes it: ``hrcmap sweep`` of benchmarks/chain6.toml (the
    linear kind, 6 states; its default workers, one per core) as a whole process, best of
    2 after a first run that fills the benchmark's own compilation cache, at two sizes.
    Each worker pays a fixed warm-up before its first chunk (tracing, lowering and loading
    the n = 6 kernel: ~1.5 s here); the difference of the two runs' executor times is the
    rate at which the map grows once that is paid (compute and Zarr writes). Returns
    {"small"/"large": (points, executor points/s incl. warm-up and writes, whole-process
    seconds)}, the incremental points/s, and numpy eigvals points/s on the model's
    matrices."""
    import subprocess
    import sys
    import tempfile
    import tomllib

    from hrcmap.sweeps import parse_config

    sizes = {"small": 500 if quick else 1000, "large": 1000 if quick else 2000}
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "JAX_COMPILATION_CACHE_DIR": os.path.join(tmp, "jax-cache")}
        for name, side in sizes.items():
            sets = ["--set", f"sweep.k1.num={side}", "--set", f"sweep.c1.num={side}"]
            best = None
            for _ in range(3):  # the first compiles into the benchmark's cache
                out = os.path.join(tmp, "run")
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "hrcmap.cli", "sweep", CHAIN6, "--out",
                                out, "--quiet", *sets], check=True, env=env,
                               stdout=subprocess.DEVNULL)
                wall = time.perf_counter() - t0
                with open(os.path.join(out, "manifest.json")) as fh:
                    inner = json.load(fh)["last_session"]["wall_time_s"]
                subprocess.run(["rm", "-rf", out], check=True)
                best = (inner, wall) if best is None or inner < best[0] else best
            res[name] = (side * side, side * side / best[0], best[1], best[0])
    (n1, _, _, t1), (n2, _, _, t2) = res["small"], res["large"]
    incremental = (n2 - n1) / (t2 - t1) if t2 > t1 else float("nan")
    with open(CHAIN6, "rb") as fh:
        cfg = parse_config(tomllib.load(fh))
    k1, c1 = np.meshgrid(cfg.axes["k1"], cfg.axes["c1"], indexing="ij")
    M = 1 << 16
    sel = np.random.default_rng(6).choice(k1.size, M, replace=False)
    A, _ = cfg.model.spec.matrices_numpy({"k1": k1.ravel()[sel], "c1": c1.ravel()[sel]})
    t_np = best_of(lambda: np.linalg.eigvals(A), reps=1)
    return {k: v[:3] for k, v in res.items()}, incremental, M / t_np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--cpu-devices", type=int, default=os.cpu_count(),
                    help="JAX CPU devices (jax_num_cpu_devices; default one per core); 1 "
                         "runs every kernel call on one thread, as before issue 11's fix")
    args = ap.parse_args()
    # Before JAX starts its backend: nothing above has created an array.
    jax.config.update("jax_num_cpu_devices", args.cpu_devices)
    N = 1 << (16 if args.quick else 18)
    chunk = 1 << 14
    load0 = os.getloadavg()[0]
    print(f"jax {jax.__version__}, devices {jax.devices()}, {N} points, kernel chunk {chunk}, "
          f"{os.cpu_count()} CPUs, load average {load0:.2f}")
    blk, whole = first_call_n12()
    print(f"n=12 first call (compile included): one block {blk:.1f} s, then a whole chunk "
          f"{whole:.1f} s (unrolled code before this loop form: 40-70 s under load)")

    rng = np.random.default_rng(0)
    pts = {"K_Rp": rng.uniform(0.5, 10, N), "K_Rf": rng.uniform(-5.0, 10, N), **PAPER}
    p = CoupledParams.create(**pts)
    A4 = coupled_matrices(pts)
    t_quartic = best_of(lambda: analyze(p))
    t_generic = best_of(lambda: linear_analysis(A4, chunk=chunk))
    k4, conv4 = kernel_rate(A4, chunk)
    err, mis = accuracy(A4, linear_analysis(A4, chunk=chunk))
    q, g = N / t_quartic, N / t_generic
    print(f"n=4 coupled: quartic analyze {q:,.0f}/s | generic linear_analysis {g:,.0f}/s "
          f"(quartic/generic {q / g:.2f}x) | generic kernel {k4:,.0f}/s "
          f"(quartic/kernel {q / k4:.2f}x) | fast-path converged {conv4:.4f} | "
          f"max |abscissa err|/rho {err:.1e}, verdict mismatches {mis}")
    print(f"  target: generic within {TARGET_N4_RATIO:.0f}x of quartic: public "
          f"{q / g / TARGET_N4_RATIO:.2f} of the allowed ratio "
          f"({verdict(q / g <= TARGET_N4_RATIO)}), kernel {q / k4 / TARGET_N4_RATIO:.2f} "
          f"({verdict(q / k4 <= TARGET_N4_RATIO)})")

    for n in (6, 12):
        M = N if n == 6 else N // 8
        A = random_matrices(n, M, seed=n)
        kr, conv = kernel_rate(A, chunk)
        t_pub = best_of(lambda A=A: linear_analysis(A, chunk=chunk))
        t_np = best_of(lambda A=A: np.linalg.eigvals(A), reps=1)
        err, mis = accuracy(A, linear_analysis(A, chunk=chunk))
        print(f"n={n}: kernel {kr:,.0f}/s | linear_analysis {M / t_pub:,.0f}/s | numpy eigvals "
              f"{M / t_np:,.0f}/s | fast-path converged {conv:.4f} | "
              f"max |abscissa err|/rho {err:.1e}, verdict mismatches {mis}")
        if n == 6:
            print(f"  target: >= {TARGET_N6_RATE:.0e} points/s: kernel "
                  f"{kr / TARGET_N6_RATE:.2f} of it ({verdict(kr >= TARGET_N6_RATE)}), "
                  f"linear_analysis {M / t_pub / TARGET_N6_RATE:.2f} "
                  f"({verdict(M / t_pub >= TARGET_N6_RATE)})")
    runs, incremental, np_rate = map_rate(args.quick)
    print("n=6 map (hrcmap sweep of benchmarks/chain6.toml, one worker per core): "
          + "; ".join(f"{pts:.1e} points {rate:,.0f}/s (executor, incl. warm-up and Zarr "
                      f"writes), whole process {wall:.1f} s"
                      for pts, rate, wall in runs.values()))
    print(f"  once the workers' warm-up is paid (difference of the two runs): "
          f"{incremental:,.0f} points/s incl. the Zarr writes | numpy eigvals on the model's "
          f"matrices {np_rate:,.0f}/s ({incremental / np_rate:.1f}x) | "
          f"{incremental / TARGET_N6_RATE:.2f} of the 1e6 target "
          f"({verdict(incremental >= TARGET_N6_RATE)})")
    print(f"load average {load0:.2f} before, {os.getloadavg()[0]:.2f} after")


if __name__ == "__main__":
    main()
