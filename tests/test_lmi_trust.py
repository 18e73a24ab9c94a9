"""Trust in the certificates (issue 9): marginal points, the one velocity law, the stated
regions, the robust box's scale and the one Mode IV limit. Every oracle here is written
independently of hrcmap (model.md §1's matrix, numpy eigvals, scipy expm)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.linalg as sla

from hrcmap._errors import InputError
from hrcmap.analysis import certify_points
from hrcmap.analysis._lmi_families import certificate_record
from hrcmap.analysis._lmi_sampled import (
    certify_sampled,
    max_stable_period,
    sampled_matrices,
    velocity_law_continuous,
)

DEFAULTS = {"K_Rd": 10.0, "K_Hp": 10.0, "K_Hd": 50.0, "K_Hf": 10.0, "K_HR": 30.0}


def _A(K_Rp, K_Rf, K_Rd=10.0, K_Hp=10.0, K_Hd=50.0, K_Hf=10.0, K_HR=30.0):
    """model.md §1's A, written out again (F = -K_HR (x_R + x_H))."""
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


# ------------------------------------------------- 2-3. the one sampled velocity law


def _velocity_zoh(h, K_Rp, K_Rf, d, K_Hp=10.0, K_Hd=50.0, K_Hf=10.0, K_HR=30.0):
    """Independent ZOH closed loop of model.md §1.6's law u = -K_Rp x - d x' + K_Rf f with
    the measured velocity x' = the previous (held) command, the hand continuous (eq. 3).
    State [x_R, x_H, v_H, u_prev]."""
    Ac = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0],
                   [-K_Hf * K_HR, -K_Hp - K_Hf * K_HR, -K_Hd]])
    aug = np.zeros((4, 4))
    aug[:3, :3], aug[0, 3] = Ac, 1.0  # x_R' = u
    E = sla.expm(aug * h)
    Phi, Gam = E[:3, :3], E[:3, 3:]
    g = np.array([[-K_Rp - K_Rf * K_HR, -K_Rf * K_HR, 0.0]])  # f = -K_HR (x_R + x_H)
    return np.block([[Phi + Gam @ g, -d * Gam], [g, -d * np.ones((1, 1))]])


def _rho(M):
    return float(np.abs(np.linalg.eigvals(M)).max())


def test_sampled_velocity_law_agrees_with_independent_zoh_loop():
    p = {"K_Rp": 1.0, "K_Rf": 0.05}
    hbars = {}
    for d in (0.0, 0.3, 0.6):
        hb = float(max_stable_period({k: np.array([v]) for k, v in p.items()},
                                     law="velocity", d_v=d)[0])
        hbars[d] = hb
        if hb < 1.0:  # h_max: stable on the whole search range
            assert _rho(_velocity_zoh(0.98 * hb, **p, d=d)) < 1 < _rho(
                _velocity_zoh(1.02 * hb, **p, d=d)), d
        else:
            assert all(_rho(_velocity_zoh(h, **p, d=d)) < 1 for h in (0.1, 0.5, 0.99))
    # damping that damps the continuous loop adds a pole near -d per sample: a larger d
    # lowers the largest stable period (with '+ d' it would raise it)
    assert hbars[0.0] > hbars[0.3] > hbars[0.6]
    # at h = 0.5 s the verdict flips between d = 0.3 and d = 0.6, as the oracle says
    for d, expect in ((0.3, True), (0.6, False)):
        c = certify_sampled(p, 0.5, law="velocity", d_v=d)
        assert (_rho(_velocity_zoh(0.5, **p, d=d)) < 1) is expect
        assert c.certified is expect, d
        assert c.details["spectral_radius"] == _approx(_rho(_velocity_zoh(0.5, **p, d=d)))


def _approx(x):
    return pytest.approx(x, rel=1e-9)


def test_certify_and_validate_use_one_velocity_law():
    from hrcmap.validation import velocity_law_matrices

    p = {"K_Rp": 2.0, "K_Rf": 0.3, **DEFAULTS}
    for d in (0.0, 0.3, 2.0):
        Ac = velocity_law_continuous({k: np.array([v]) for k, v in p.items()}, d_v=d)[0]
        Av = velocity_law_matrices(p["K_Rp"], p["K_Rf"], d, p["K_Hp"], p["K_Hd"],
                                   p["K_Hf"], p["K_HR"])
        np.testing.assert_allclose(Ac, Av, rtol=1e-14, atol=0)
        # closed form: (1 + d) x_R' = -(K_Rp + K_Rf K_HR) x_R - K_Rf K_HR x_H
        np.testing.assert_allclose(Ac[0], np.array([-(2.0 + 0.3 * 30.0), -0.3 * 30.0, 0.0])
                                   / (1.0 + d), rtol=1e-14)
    # and the sampled certificate's Ad is the independent ZOH loop at d != 0
    Ad = sampled_matrices({"K_Rp": 1.0, "K_Rf": 0.05}, 0.01, law="velocity", d_v=0.3)[0]
    Mi = _velocity_zoh(0.01, 1.0, 0.05, 0.3)
    # hrcmap's state is [x_R, x_H, v_H, u_prev] too
    np.testing.assert_allclose(Ad, Mi, rtol=1e-10, atol=1e-12)
    with pytest.raises(InputError, match="d_v"):
        certify_sampled({"K_Rp": 1.0}, 0.01, law="velocity", d_v=-0.1)


def test_sampled_velocity_law_with_hand_force_gain_zero():
    # K_Hf = 0 is admissible (a hand that does not yield to force): no division by zero
    p = {"K_Rp": 1.0, "K_Rf": 0.05, "K_Hf": 0.0}
    for h in (0.01, 0.2):
        c = certify_sampled(p, h, law="velocity", d_v=0.3)
        assert c.details["loop_gain"] is None
        expect = _rho(_velocity_zoh(h, 1.0, 0.05, 0.3, K_Hf=0.0)) < 1
        assert c.certified is expect
        json.dumps(certificate_record("kHf0", "sampled", c), allow_nan=False)
    assert certify_sampled({**p, "K_Hf": 10.0}, 0.01, law="velocity").details[
        "loop_gain"] == _approx(0.05 * 50.0 / 10.0)


# ------------------------------------------- 7. one tolerance for every re-verification


def test_every_verification_uses_the_one_tolerance():
    from hrcmap.analysis._lmi import RTOL, verify_continuous, verify_discrete
    from hrcmap.analysis._lmi_sampled import certify_discrete_batch
    from hrcmap.analysis._lmi_switch import verify_dwell

    # A = -c I + skew: with P = I, A^T P + P A = -2c I exactly, |A|_2 = sqrt(c^2 + w^2);
    # the threshold is RTOL (2 |A|_2): c on either side of it flips every verdict alike.
    w = 50.0
    for factor, expect in ((0.5, False), (2.0, True)):
        c = factor * RTOL * w
        A = np.array([[-c, w], [-w, -c]])
        v = verify_continuous(np.eye(2), [A])
        assert v.ok is expect
        assert v.tolerances[0] == pytest.approx(RTOL * 2 * np.linalg.norm(A, 2), rel=1e-12)
        assert verify_dwell([np.eye(2)], [A], 1.0, []).ok is expect
    # Ad = rho R: Ad^T Ad - I = (rho^2 - 1) I, threshold RTOL (rho^2 + 1) ~ 2 RTOL; the
    # Lyapunov solution is a multiple of I, so the batch check sees the same P.
    for gap, expect in ((1.0 * RTOL, False), (4.0 * RTOL, True)):
        rho = math.sqrt(1.0 - gap)
        R = np.array([[math.cos(1.0), -math.sin(1.0)], [math.sin(1.0), math.cos(1.0)]])
        Ad = rho * R
        assert verify_discrete(np.eye(2), [Ad]).ok is expect
        assert bool(certify_discrete_batch(Ad[None])["certified"][0]) is expect


# ------------------------------------------------------ 6. the one Mode IV limit


def test_mode_iv_limit_agrees_with_numpy_bisection():
    from hrcmap.analysis import mode_iv_limit
    from hrcmap.analysis._lmi import THETA_BOUNDARY_TOL

    lim = mode_iv_limit(10.0, base=DEFAULTS)
    a, b = _mode_iv_limit_numpy(10.0)
    # stable, and the true boundary within the stated tolerance above it
    assert _abscissa(K_Rp=10 * math.sin(lim), K_Rf=10 * math.cos(lim)) < 0
    assert lim <= b and a - lim <= THETA_BOUNDARY_TOL
    assert mode_iv_limit() == lim  # the registered defaults are the paper's values
    # the certificate's exact boundary is the same number
    from hrcmap.analysis import largest_certified_interval

    c = largest_certified_interval(K_nor=10.0, base=DEFAULTS, tol=1e-2)
    assert c.details["theta_exact"] == lim


def test_reproduce_prints_the_mode_iv_limit_once_with_its_tolerance(tmp_path):
    import re
    import tomllib

    from hrcmap.analysis import mode_iv_limit
    from hrcmap.reports import _reproduce
    from hrcmap.sweeps import example_text, open_run, parse_config, run_sweep

    cfg = tomllib.loads(example_text("zhao2023-fig5"))
    cfg.pop("simulate")
    cfg["sweep"]["theta_mod"]["num"] = 41
    run_sweep(parse_config(cfg), tmp_path / "fig5", progress=False)
    lim = mode_iv_limit(10.0, base=DEFAULTS)
    certs = [{"kind": "region", "name": "mode_IV_largest_interval", "status": "certified",
              "details": {"interval": [math.pi / 2, 1.79], "theta_exact": lim,
                          "theta_c": 1.9}}]
    sec = _reproduce._fig5(open_run(tmp_path / "fig5").load(), certs)
    text = " ".join(t for _, t in sec.paragraphs)
    assert text.count(f"θ* = {lim:.6f} rad") == 1 and "1e-06 rad" in text
    # every other mention of the limit is the same value rounded, never a grid estimate
    mentions = re.findall(r"θ\* = (\d\.\d+)", text)
    assert len(mentions) == 2 and all(abs(float(m) - lim) < 5e-5 for m in mentions)


# ------------------------------------------- 5. a shrunk robust box says so everywhere


def _robust_records():
    from hrcmap.analysis._lmi_families import example_config, run_config

    cfg = example_config("zhao2023-modes")
    keep = ("mode_I_robust_50pct", "mode_IV_robust_50pct")
    cfg["certify"] = {k: v for k, v in cfg["certify"].items() if k in keep}
    return {r["name"]: r for r in run_config(cfg)}


def test_shrunk_robust_box_is_certified_scaled_in_record_and_tables():
    import types

    import xarray as xr

    from hrcmap.cli.certify import _summary
    from hrcmap.reports import _document, _reproduce

    recs = _robust_records()
    iv, one = recs["mode_IV_robust_50pct"], recs["mode_I_robust_50pct"]
    assert one["status"] == "certified" and one["details"]["scale"] == 1.0
    assert iv["status"] == "certified_scaled"
    s = iv["details"]["scale"]
    assert 0 < s < 1
    req, got = iv["details"]["box_requested"], iv["details"]["box_certified"]
    for k, (lo, hi) in req.items():
        c, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        assert got[k] == pytest.approx([c - s * half, c + s * half], rel=1e-12)
    # the P truly certifies the stated (shrunk) box: Lyapunov inequality at random points
    # inside it, with A built here (theta_IV fixed, human parameters sampled)
    P = np.array(iv["P"])
    th = iv["vertices"][0]
    K_Rp, K_Rf = th["K_Rp"], th["K_Rf"]
    rng = np.random.default_rng(1)
    for _ in range(2000):
        h = {k: rng.uniform(*got[k]) for k in got}
        A = _A(K_Rp, K_Rf, K_Rd=10.0, **h)
        L = A.T @ P + P @ A
        assert np.linalg.eigvalsh(0.5 * (L + L.T))[-1] < 0
    # ... and the requested box is not certified by it: some vertex of the requested box
    # breaks the inequality (so "certified" would be false)
    worst = max(np.linalg.eigvalsh(_sym_lyap(_A(K_Rp, K_Rf, **{
        k: req[k][int(b)] for k, b in zip(req, f"{i:04b}", strict=True)}), P))[-1]
        for i in range(16))
    assert worst >= 0
    # every table: the CLI summary line, the report's families table, the reproduction's
    line = _summary(iv)
    assert f"certified_scaled (box × {s:.3g})" in line and "requested K_Hp [5, 15]" in line
    ctx = types.SimpleNamespace(ds=xr.Dataset(), swept=False, certificates=[one, iv])
    (sec,) = _document._certificate_sections(ctx)
    rows = {r[0]: r for r in sec.tables[0].rows}
    assert rows["mode_IV_robust_50pct"][2] == f"certified_scaled (box × {s:.3g})"
    assert "requested K_Hp [5, 15]" in rows["mode_IV_robust_50pct"][-1]
    assert rows["mode_I_robust_50pct"][2] == "certified"
    (bsec,) = _reproduce._beyond([one, iv])
    brows = {r[0]: r for r in bsec.tables[0].rows}
    assert brows["mode_IV_robust_50pct"][2] == f"certified_scaled (box × {s:.3g})"
    text = " ".join(t for _, t in bsec.paragraphs)
    assert "mode_IV_robust_50pct: certified_scaled" in text
    assert "mode_IV_robust_50pct: certified " not in text


def _sym_lyap(A, P):
    L = A.T @ P + P @ A
    return 0.5 * (L + L.T)


# ------------------------------------------- 4. the stated annular sector is certified


def test_arc_certificates_hold_on_the_stated_annular_sector():
    from scipy.spatial import ConvexHull

    from hrcmap.analysis import certify_region
    from hrcmap.sim._params import PARAMETERS

    eps = PARAMETERS["eps"].default
    rng = np.random.default_rng(4)
    cases = [  # (theta_mod, K_nor): Mode II, Mode IV near its limit, a real sector
        ([0.0, eps], 10.0),
        ([math.pi / 2, 1.75], 10.0),
        ([math.pi / 2, 1.7], [9.0, 11.0]),
        ([eps, math.pi / 2 - eps], [5.0, 10.0]),
    ]
    for th, kn in cases:
        c = certify_region(theta_mod=th, K_nor=kn, base=DEFAULTS)
        assert c.certified, (th, kn)
        cs = c.details["certified_set"]
        klo, khi = (kn, kn) if np.isscalar(kn) else kn
        assert cs == {"K_nor": [klo, khi], "theta_mod": th}
        assert any("certified set: K_nor in" in n for n in c.notes)
        assert not any("beyond K_nor are covered" in n for n in c.notes)
        # 3000 points of the stated sector, the ends of the arc and its outer rim included
        n = 3000
        t = np.r_[rng.uniform(*th, n - 4), th[0], th[1], th[0], th[1]]
        r = np.r_[rng.uniform(klo, khi, n - 4), khi, khi, klo, klo]
        P, a = np.array(c.P), c.decay_rate
        for rr, tt in zip(r, t, strict=True):
            A = _A(max(rr * math.sin(tt), 0.0), rr * math.cos(tt), **DEFAULTS)
            L = A.T @ P + P @ A + 2 * a * P
            assert np.linalg.eigvalsh(0.5 * (L + L.T))[-1] < 0, (th, kn, rr, tt)
        # the sector lies in the convex hull of the gain vertices that were certified
        V = np.unique(np.array([[v["K_Rp"], v["K_Rf"]] for v in c.vertices]), axis=0)
        pts = np.c_[r * np.sin(t), r * np.cos(t)]
        hull = ConvexHull(V)
        scale = np.abs(V).max()
        assert np.all(hull.equations[:, :2] @ pts.T + hull.equations[:, 2:]
                      <= 1e-12 * scale)
