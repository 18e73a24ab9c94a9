"""Shared test helpers and seeded fixture data (xarray-style)."""

from __future__ import annotations

import numpy as np

from hrcmap.sim import CoupledParams, system_matrices

PAPER = {"K_Hp": 10.0, "K_Hd": 50.0, "K_Hf": 10.0, "K_HR": 30.0}


def random_points(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Seeded random parameter points covering stable, divergent and flutter regions."""
    rng = np.random.default_rng(seed)
    return {
        "K_Rp": rng.uniform(0, 10, n), "K_Rf": rng.uniform(-5, 10, n),
        "K_Rd": rng.uniform(0.5, 60, n), "K_Hp": rng.uniform(1, 20, n),
        "K_Hd": rng.uniform(1, 80, n), "K_Hf": rng.uniform(0, 20, n),
        "K_HR": rng.uniform(1, 60, n), "x_Rr": rng.uniform(-0.2, 0.2, n),
        "x_Hr": rng.uniform(-0.2, 0.2, n),
    }


def point(values: dict, i: int) -> CoupledParams:
    return CoupledParams.create(**{k: float(v[i]) for k, v in values.items()})


def eig_abscissa(p: CoupledParams, environment: str = "none") -> float:
    A, _, _ = system_matrices(p, environment)
    return float(np.linalg.eigvals(A).real.max())


def assert_allclose(actual, desired, rtol=1e-9, atol=0.0, err_msg=""):
    np.testing.assert_allclose(np.asarray(actual), np.asarray(desired), rtol=rtol, atol=atol,
                               err_msg=err_msg)


#: A small analysis-only sweep (11 x 16 points of the paper's plane), shared by the run
#: integrity, Dask and parallel tests.
SMALL_SWEEP = """
[model]
K_Rd = 10.0
x_Hr = 0.1

[sweep.K_Rp]
start = 0.0
stop = 10.0
num = 11

[sweep.K_Rf]
start = -5.0
stop = 10.0
num = 16
"""

#: The issue's mass-spring-damper as a `linear` kind ([model] and its parameters; a test
#: appends its own [sweep] tables).
LINEAR_MODEL = """
[model]
kind = "linear"
states = ["x", "v"]
A = [["0", "1"], ["-k/m", "-c/m"]]
b = ["0", "k*x_r/m"]
x0 = [0.0, 0.0]

[model.parameters]
k = 100.0
m = 2.0
c = 5.0
x_r = 0.1
"""
