"""Core benchmarks: hrcmap against what a user would otherwise run, in the same process.

    .venv/bin/python benchmarks/bench_core.py            # full (a few minutes)
    .venv/bin/python benchmarks/bench_core.py --quick    # smaller sizes

Prints points (or point-steps) per second and ratios, compile time excluded (every
kernel is called once before it is timed; best of 3). Baselines:

- simulation: a per-point ``scipy.integrate.solve_ivp`` loop (DOP853) at a tolerance
  chosen so that its error against a tight reference is no larger than hrcmap's;
- analysis: ``numpy.linalg.eigvals`` on a batch of 4x4 matrices (numpy's batched path);
- memory: peak resident memory of a 10^7-point analysis sweep (subprocess).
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
            _analyze_jit(pc, "none", False, varying, n)))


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


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", help="also write the figures to this file")
    args = ap.parse_args()
    q = args.quick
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
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)


if __name__ == "__main__":
    main()
