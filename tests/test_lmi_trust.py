"""Trust in the certificates (issue 9): marginal points, the one velocity law, the stated
regions, the robust box's scale and the one Mode IV limit. Every oracle here is written
independently of hrcmap (design.md section 1's matrix, numpy eigvals, scipy expm)."""

from __future__ import annotations

import math

import numpy as np

from hrcmap.analysis import certify_points

DEFAULTS = {"K_Rd": 10.0, "K_Hp": 10.0, "K_Hd": 50.0, "K_Hf": 10.0, "K_HR": 30.0}


def _A(K_Rp, K_Rf, K_Rd=10.0, K_Hp=10.0, K_Hd=50.0, K_Hf=10.0, K_HR=30.0):
    """design.md section 1's A, written out again (F = -K_HR (x_R + x_H))."""
    return np.array([
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [-K_Rp - K_Rf * K_HR, -K_Rf * K_HR, -K_Rd, 0.0],
        [-K_Hf * K_HR, -K_Hp - K_Hf * K_HR, 0.0, -K_Hd],
    ])


def _abscissa(**p):
    return float(np.linalg.eigvals(_A(**p)).real.max())


def _mode_iv_limit_numpy(K_nor=10.0, tol=1e-12):
    """First theta in (pi/2, pi) where numpy's eigenvalues reach Re >= 0 (bisection)."""
    def bad(t):
        return _abscissa(K_Rp=K_nor * math.sin(t), K_Rf=K_nor * math.cos(t)) >= 0

    th = np.linspace(math.pi / 2, math.pi, 2001)
    k = next(i for i, t in enumerate(th) if bad(t))
    a, b = th[k - 1], th[k]
    while b - a > tol:
        m = 0.5 * (a + b)
        a, b = (a, m) if bad(m) else (m, b)
    return a, b


# ------------------------------------------------------------- 1. marginal points


def _marginal_points():
    """Points on the imaginary axis or at the edge of the admissible set, by name."""
    pts = {
        # det S = 0 exactly (S singular: an eigenvalue 0), in exactly representable floats
        "detS0_KHR1": dict(K_Rp=1.0, K_Rf=-2.0, K_HR=1.0),
        "detS0_KHR0.5": dict(K_Rp=5.75, K_Rf=-17.25, K_HR=0.5),
        "detS0_KHR0.25": dict(K_Rp=8.5, K_Rf=-42.5, K_HR=0.25),
        "K_Rf0": dict(K_Rp=1.0, K_Rf=0.0),
        "K_Rp0": dict(K_Rp=0.0, K_Rf=1.0),
        "both0": dict(K_Rp=0.0, K_Rf=0.0),
        "theta_pi": dict(K_Rp=max(10.0 * math.sin(math.pi), 0.0), K_Rf=10.0 * math.cos(math.pi)),
        "human0": dict(K_Rp=1.0, K_Rf=1.0, K_Hp=0.0, K_Hd=0.0, K_Hf=0.0),
        "all0": dict(K_Rp=0.0, K_Rf=0.0, K_Rd=0.0, K_Hp=0.0, K_Hd=0.0, K_Hf=0.0),
    }
    # Delta_3 = 0 (a pure imaginary pair): both floats around the Mode IV flutter limit
    for side, t in zip(("below", "above"), _mode_iv_limit_numpy(tol=0.0 + 1e-15),
                       strict=True):
        pts[f"delta3_{side}"] = dict(K_Rp=10.0 * math.sin(t), K_Rf=10.0 * math.cos(t))
    return pts


def test_marginal_points_are_not_certified_and_never_crash():
    pts = _marginal_points()
    names = list(pts)
    cols = {k: np.array([{**DEFAULTS, **pts[n]}[k] for n in names])
            for k in ("K_Rp", "K_Rf", *DEFAULTS)}
    for law in ("acceleration", "velocity"):
        r = certify_points(cols, periods=[1e-3, 1e-2], law=law)
        assert set(np.unique(r["cert_status"])) <= {0, 1}  # never solver_failed/NaN chaos
        for i, n in enumerate(names):
            sa = _abscissa(**{**DEFAULTS, **pts[n]})
            if r["certified"][i]:
                # a certificate only where numpy sees a clear margin, within its bound
                assert sa < -1e-6, n
                assert 0 < r["decay_rate"][i] <= -sa * (1 + 1e-9), n
            else:
                assert np.isnan(r["decay_rate"][i]), n
            if n.startswith(("detS0", "delta3", "all0", "human0", "theta_pi")):
                assert not r["certified"][i], n
            if n.startswith(("detS0", "all0", "both0")):
                # an eigenvalue 0 of A: 1 of every ZOH loop matrix, no period certified
                assert r["max_stable_period"][i] == 0.0, (n, law)
    # the healthy edge points are certified (so the test is not vacuous)
    i = names.index("K_Rf0")
    assert r["certified"][i] and r["max_stable_period"][i] == 1e-2
