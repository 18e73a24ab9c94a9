"""The simulator on whatever backend JAX runs on (a GPU where one is present), its code
unchanged: point-steps per second of ``hrcmap.sim.simulate`` for the exact map, RK4 and
the switched controller, at several batch sizes, compile excluded, best of 3.

    .venv/bin/python benchmarks/bench_gpu.py            # the sizes for a GPU
    .venv/bin/python benchmarks/bench_gpu.py --quick    # small sizes (a CPU check)
    .venv/bin/python benchmarks/bench_gpu.py --json out.json

On a GPU machine (issue 13, "a GPU benchmark of the simulator, never in tests"), run it as
one prepared script with JAX's CUDA wheels installed; the CPU figure to compare with is
``bench_core.py --only kernels`` on the same machine (one core) or this script with
``JAX_PLATFORMS=cpu`` (all cores: XLA spreads one kernel over them).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from hrcmap.sim import CoupledParams, SwitchRules, simulate

PAPER = {"K_Hp": 10.0, "K_Hd": 50.0, "K_Hf": 10.0, "K_HR": 30.0, "K_Rd": 10.0, "x_Hr": 0.1}

#: (name, simulate's keyword arguments, switching rules or None)
CASES = [
    ("exact", {"integrator": "exact"}, None),
    ("rk4", {"integrator": "rk4"}, None),
    ("switched rk4 (Fig. 7 workspace rule)", {"integrator": "rk4", "switched": True},
     {"workspace_on": 1.0}),
]


def _points(n: int, seed: int = 0) -> CoupledParams:
    rng = np.random.default_rng(seed)
    return CoupledParams.create(K_Rp=rng.uniform(0.5, 10, n), K_Rf=rng.uniform(0.0, 10, n),
                                **PAPER)


def run_case(kwargs: dict, rules: dict | None, n: int, steps: int, dt: float = 1e-3,
             reps: int = 3) -> float:
    """Best-of-`reps` point-steps/s of one simulate call over n points x steps."""
    p = _points(n)
    r = SwitchRules.create(**rules) if rules else None
    call = dict(duration=steps * dt, dt=dt, chunk=n, decimate=steps, **kwargs)
    simulate(p, r, **call)  # compile
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        simulate(p, r, **call)  # returns numpy arrays: the device has finished
        best = min(best, time.perf_counter() - t0)
    return n * steps / best


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (a CPU check)")
    ap.add_argument("--json", help="also write the figures to this file")
    args = ap.parse_args()
    import jax

    devices = jax.devices()
    print("backend %s: %s" % (jax.default_backend(), ", ".join(d.device_kind for d in devices)))
    sizes = [1 << 12, 1 << 14] if args.quick else [1 << 14, 1 << 16, 1 << 18, 1 << 20]
    steps = 200 if args.quick else 2000
    res = {"backend": jax.default_backend(), "devices": [d.device_kind for d in devices],
           "steps": steps, "cases": {}}
    for name, kwargs, rules in CASES:
        res["cases"][name] = {}
        for n in sizes:
            rate = run_case(kwargs, rules, n, steps)
            res["cases"][name][n] = rate
            print("  %s, %d points x %d steps: %.3g point-steps/s" % (name, n, steps, rate))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1)


if __name__ == "__main__":
    main()
