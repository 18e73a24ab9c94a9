"""Benchmark of the LMI certificates (issue 3). Run: .venv/bin/python benchmarks/bench_certify.py

Prints: re-verified per-point certificates per second (batched closed form) against a loop
that builds a fresh cvxpy problem per point (and a DPP problem re-solved), the time of
robust families with 16 and 64 vertices, the fraction of stable points certified on the
paper's (K_Rp, K_Rf) grid, and the wall time of ``hrcmap certify --example
zhao2023-modes``.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time

import cvxpy as cp
import numpy as np

from hrcmap.analysis._lmi import certify_points, certify_region, coupled_matrices
from hrcmap.analysis._stability import analyze
from hrcmap.sim._params import CoupledParams


def _points(n, seed=0):
    rng = np.random.default_rng(seed)
    return {"K_Rp": rng.uniform(0.5, 10, n), "K_Rf": rng.uniform(0.0, 10, n),
            "K_Hp": rng.uniform(5, 15, n), "K_HR": rng.uniform(15, 45, n)}


def fresh_cvxpy(A, alpha):
    n = A.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    M = A.T @ P
    prob = cp.Problem(cp.Minimize(cp.trace(P)),
                      [P >> np.eye(n), M + M.T + 2 * alpha * P << -np.eye(n)])
    prob.solve(solver=cp.CLARABEL)
    return prob.status


def dpp_problem(n):
    Ap, al = cp.Parameter((n, n)), cp.Parameter()
    P = cp.Variable((n, n), symmetric=True)
    M = Ap.T @ P
    prob = cp.Problem(cp.Minimize(cp.trace(P)),
                      [P >> np.eye(n), M + M.T + 2 * al * P << -np.eye(n)])
    return prob, Ap, al


def main():
    N = 50_000
    pts = _points(N)
    certify_points(_points(100))  # warm-up
    t = time.perf_counter()
    r = certify_points(pts)
    dt = time.perf_counter() - t
    rate = N / dt
    print(f"per point, batched closed form + float64 re-verification: {rate:,.0f} /s "
          f"({N} points in {dt:.2f} s; {r['certified'].mean():.1%} certified)")

    A = coupled_matrices(pts)
    m = 60
    idx = np.flatnonzero(r["certified"])[:m]
    t = time.perf_counter()
    for i in idx:
        fresh_cvxpy(A[i], 0.0)
    fresh = m / (time.perf_counter() - t)
    prob, Ap, al = dpp_problem(4)
    t = time.perf_counter()
    for i in idx:
        Ap.value, al.value = A[i], 0.0
        prob.solve(solver=cp.CLARABEL)
    dpp = m / (time.perf_counter() - t)
    print(f"fresh cvxpy problem per point (one feasibility solve, no decay search, no "
          f"re-verification): {fresh:,.0f} /s -> ratio {rate / fresh:,.0f}x")
    print(f"DPP problem re-solved per point (same): {dpp:,.0f} /s -> ratio {rate / dpp:,.0f}x")

    gains = {"K_Rp": [1.0, 10.0], "K_Rf": [0.5, 10.0]}
    h2 = {"K_Hf": [9.5, 10.5], "K_HR": [28.5, 31.5]}
    h4 = {**h2, "K_Hp": [9.5, 10.5], "K_Hd": [47.5, 52.5]}
    for label, box in (("16", {**gains, **h2}), ("64", {**gains, **h4})):
        for decay in (False, True):
            certify_region(box, maximize_decay=decay)  # build / cache the DPP problem
            t = time.perf_counter()
            c = certify_region(box, maximize_decay=decay)
            print(f"robust family, {label} vertices, maximise decay={decay}: "
                  f"{time.perf_counter() - t:.3f} s ({c.status}, "
                  f"{len(c.vertices)} vertices, decay {c.decay_rate})")

    krp, krf = np.meshgrid(np.linspace(0, 10, 101), np.linspace(-5, 10, 151), indexing="ij")
    grid = {"K_Rp": krp.ravel(), "K_Rf": krf.ravel()}
    r = certify_points(grid)
    base = CoupledParams.create().as_dict()
    ex = analyze(CoupledParams(**{**base, **grid}))
    st = ex["stable"]
    print(f"paper grid (K_Rp 0..10 x K_Rf -5..10, 101 x 151, Z23 values): "
          f"{st.sum()} stable, {(r['certified'] & st).sum()} certified "
          f"({(r['certified'] & st).sum() / st.sum():.4%}); certified but unstable: "
          f"{(r['certified'] & ~st).sum()}")

    with tempfile.TemporaryDirectory() as d:
        code = ("import sys; from hrcmap.cli.certify import command; "
                "command.main(['--example', 'zhao2023-modes', '--out', sys.argv[1], "
                "'--quiet'], standalone_mode=False)")
        t = time.perf_counter()
        subprocess.run([sys.executable, "-c", code, d], check=True)
        print(f"hrcmap certify --example zhao2023-modes: {time.perf_counter() - t:.1f} s "
              "(including interpreter start and imports)")


if __name__ == "__main__":
    main()
