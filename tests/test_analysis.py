"""Exact stability against numpy eigenvalues; criterion, theta_c and equilibria in closed form."""

import math
import os

import numpy as np
import pytest
from helpers import PAPER, assert_allclose, eig_abscissa, point, random_points
from hypothesis import given, settings
from hypothesis import strategies as st

from hrcmap.analysis import (
    analyze,
    analyze_point,
    critical_theta,
    edge_crossing,
    spectral_abscissa,
)
from hrcmap.sim import CoupledParams, system_matrices


def test_abscissa_and_verdict_match_numpy_eigenvalues():
    vals = random_points(3000, seed=3)
    out = analyze(CoupledParams.create(**vals))
    ref = np.array([eig_abscissa(point(vals, i)) for i in range(3000)])
    assert_allclose(out["spectral_abscissa"], ref, rtol=1e-8, atol=1e-9)
    clear = np.abs(ref) > 1e-7
    assert np.array_equal(out["stable"][clear], ref[clear] < 0)
    # The sample covers every outcome.
    assert set(np.unique(out["boundary"])) == {0, 1, 2}


def test_spring_environment_analysis_matches_eigenvalues():
    vals = random_points(300, seed=4)
    vals.update(K_RE=np.linspace(0, 500, 300), D_RE=np.linspace(0, 10, 300))
    out = analyze(CoupledParams.create(**vals), environment="spring")
    ref = np.array([eig_abscissa(point(vals, i), "spring") for i in range(300)])
    assert_allclose(out["spectral_abscissa"], ref, rtol=1e-8, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-50, 50, allow_nan=False), min_size=4, max_size=4))
def test_spectral_abscissa_of_any_quartic(coeffs):
    import jax

    a1, a2, a3, a4 = coeffs
    roots = np.roots([1.0, a1, a2, a3, a4])
    with jax.enable_x64(True):
        ours = float(spectral_abscissa(a1, a2, a3, a4))
    # Multiple roots are ill-conditioned (error ~ eps^(1/m)); compare at that accuracy.
    assert ours == pytest.approx(roots.real.max(), abs=2e-4 * (1 + np.abs(roots).max()))


def test_vector_cube_root_is_within_3_ulp_of_libm():
    import jax

    from hrcmap.analysis._stability import _cbrt

    rng = np.random.default_rng(8)
    x = rng.standard_normal(200_000) * 10.0 ** rng.uniform(-307, 307, 200_000)
    x = x[np.abs(x) >= np.finfo(float).tiny]
    exact = [8.0, -27.0, 0.125, 1.0, -1.0]
    edges = [1.7e308, -2.3e-308, 2.0, 3.0]
    special = [0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, -1e-310]
    with jax.enable_x64(True):
        ours, ex, ed, sp = (np.asarray(jax.jit(_cbrt)(np.asarray(v)))
                            for v in (x, exact, edges, special))
    ref = np.cbrt(x)
    assert (np.abs(ours - ref) <= 3 * np.spacing(np.abs(ref))).all()
    assert np.array_equal(np.signbit(ours), np.signbit(x))
    assert np.array_equal(ex, [2.0, -3.0, 0.5, 1.0, -1.0])
    assert_allclose(ed, np.cbrt(edges), rtol=1e-15)
    # zero and infinities as given, NaN stays NaN, subnormals flush to a signed zero
    assert np.array_equal(sp[[0, 1, 2, 3, 5, 6]], [0.0, -0.0, np.inf, -np.inf, 0.0, -0.0])
    assert np.isnan(sp[4]) and np.array_equal(np.signbit(sp[[0, 1, 5, 6]]), [0, 1, 0, 1])


def test_cos_of_a_third_of_arccos_matches_numpy_on_minus_one_to_one():
    import jax

    from hrcmap.analysis._stability import _cos_acos_third

    x = np.concatenate([np.linspace(-1.0, 1.0, 100_001), [-1.0 + 1e-15, 1.0 - 1e-15]])
    with jax.enable_x64(True):
        ours = np.asarray(jax.jit(_cos_acos_third)(x))
    ref = np.cos(np.arccos(x) / 3.0)
    assert np.abs(ours - ref).max() <= 4e-16
    assert ours[0] == pytest.approx(0.5, abs=4e-16) and ours[-3] == pytest.approx(1.0, abs=4e-16)


def _rightmost_eig(p):
    ev = np.linalg.eigvals(system_matrices(p)[0])
    return ev[np.argmax(ev.real)], np.sort(ev.real)


def test_instability_kind_matches_numpy_eigenvalues():
    vals = random_points(3000, seed=11)
    out = analyze(CoupledParams.create(**vals))
    checked = {1: 0, 2: 0}
    for i in np.nonzero(~out["stable"])[0]:
        top, re = _rightmost_eig(point(vals, i))
        scale = max(1.0, np.abs(re).max())
        # skip ambiguous points: a real root about to meet another, or a real root and a
        # complex pair with almost the same real part
        second = re[-2] if abs(top.imag) < 1e-9 else re[-3]
        if 1e-4 * scale > abs(top.imag) > 1e-9 or re[-1] - second < 1e-6 * scale:
            continue
        want = 2 if abs(top.imag) > 1e-9 else 1
        assert out["instability"][i] == want, (i, top)
        checked[want] += 1
    assert checked[1] > 100 and checked[2] > 30, checked
    assert np.array_equal(out["instability"] == 0, out["stable"])


def test_criterion_wrong_region_can_grow_through_real_eigenvalues():
    # Paper values, K_Rd = 10: det S > 0 and unstable, but lambda = 0.42 and 0.074, both real.
    p = CoupledParams.create(K_Rp=2.4, K_Rf=-2.4, **PAPER)
    out = analyze(p)
    ev = np.linalg.eigvals(system_matrices(p)[0])
    pos = ev[ev.real > 0]
    assert len(pos) == 2 and np.all(pos.imag == 0)
    assert np.sort(pos.real) == pytest.approx([0.0738, 0.4219], abs=1e-4)
    assert int(out["boundary"]) == 2 and int(out["instability"]) == 1
    # ... while at (8, -3) the rightmost pair is complex: oscillatory.
    assert int(analyze(CoupledParams.create(K_Rp=8.0, K_Rf=-3.0, **PAPER))["instability"]) == 2


def test_edge_crossing_type_against_eigenvalues():
    # Straight paths from stable to unstable random points; at the bisected crossing numpy's
    # rightmost eigenvalue sits on the imaginary axis: at 0 (real) or at +-i omega (pair).
    vals = random_points(400, seed=12)
    out = analyze(CoupledParams.create(**vals))
    st, un = np.nonzero(out["stable"])[0], np.nonzero(~out["stable"])[0]
    n = min(len(st), len(un), 150)
    a = {k: v[st[:n]] for k, v in vals.items()}
    b = {k: v[un[:n]] for k, v in vals.items()}
    r = edge_crossing(CoupledParams.create(**a), CoupledParams.create(**b))
    assert np.all(r["crossing"] > 0) and np.all((r["s"] > 0) & (r["s"] <= 1))
    kinds = set()
    for i in range(n):
        pc = CoupledParams.create(**{k: float(getattr(r["params"], k)[i]) for k in a})
        ev = np.linalg.eigvals(system_matrices(pc)[0])
        top = ev[np.argmax(ev.real)]
        scale = np.abs(ev).max()
        assert abs(top.real) < 1e-6 * scale, (i, ev)
        if r["crossing"][i] == 1:
            assert abs(top) < 1e-5 * scale and r["omega"][i] == 0
        else:
            assert abs(top.imag) == pytest.approx(r["omega"][i], rel=1e-5)
            assert r["omega"][i] > 1e-3 * scale
        kinds.add(int(r["crossing"][i]))
        # just past the crossing the point's instability is the crossing's kind
        s2 = min(1.0, r["s"][i] + 1e-7)
        past = {k: a[k][i] + s2 * (b[k][i] - a[k][i]) for k in a}
        assert int(analyze(CoupledParams.create(**past))["instability"]) == r["crossing"][i]
    assert kinds == {1, 2}
    # not a stable -> unstable pair: flagged, no crossing
    bad = edge_crossing(CoupledParams.create(**b), CoupledParams.create(**a))
    assert np.all(bad["crossing"] == 0) and np.all(np.isnan(bad["s"]))


def _mode_iv_edge(K_Rp):
    # Paper values, K_Rd = 10: walk K_Rf down from 0 (stable) to -5 (unstable).
    return edge_crossing(CoupledParams.create(K_Rp=K_Rp, K_Rf=0.0, **PAPER),
                         CoupledParams.create(K_Rp=K_Rp, K_Rf=-5.0, **PAPER))


def test_readme_states_the_mode_iv_boundary_exactly():
    import pathlib
    import re

    text = (pathlib.Path(__file__).parents[1] / "README.md").read_text()
    text = text.replace("\u2212", "-").replace("\n", " ")
    pairs = re.findall(r"K_Rf = (-\d+\.\d+) at K_Rp = (\d+)", text)
    assert {kp for _, kp in pairs} == {"2", "3", "10"}, pairs
    for kf, kp in pairs:
        r = _mode_iv_edge(float(kp))
        digits = len(kf.split(".")[1])
        assert kf == f"{float(r['params'].K_Rf):.{digits}f}", (kp, kf)
        kind = "real" if int(r["crossing"]) == 1 else "complex"
        assert kind == ("real" if kp == "2" else "complex"), kp
    # where the crossing changes from a real root to a complex pair
    m = re.search(r"complex pair crosses first for K_Rp > (\d+\.\d+)", text)
    assert m, "README: the K_Rp where the crossing changes"
    lo, hi = 1.0, 5.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if int(_mode_iv_edge(mid)["crossing"]) == 1 else (lo, mid)
    assert m.group(1) == f"{hi:.{len(m.group(1).split('.')[1])}f}"


def test_criterion_is_eq26_and_boundary_labels():
    vals = random_points(2000, seed=5)
    out = analyze(CoupledParams.create(**vals))
    K_Rp, K_Rf, K_Hp, K_Hf, K_HR = (vals[k] for k in ("K_Rp", "K_Rf", "K_Hp", "K_Hf", "K_HR"))
    eq26 = K_Rp * K_Hp + (K_Rp * K_Hf + K_Hp * K_Rf) * K_HR > 0
    assert np.array_equal(out["criterion_stable"], eq26)
    # Necessary, not sufficient; boundary 2 is exactly "criterion holds, exact test fails".
    assert not np.any(out["stable"] & ~eq26)
    assert np.array_equal(out["boundary"] == 2, eq26 & ~out["stable"])
    assert np.array_equal(out["boundary"] == 1, ~eq26)


def test_oscillatory_instability_exists_on_the_paper_map():
    # Paper values, K_Rd = 10: Mode IV loses stability by oscillation before det S = 0.
    p = CoupledParams.create(K_Rp=8.0, K_Rf=-3.0, **PAPER)
    out = analyze(p)
    assert bool(out["criterion_stable"]) and not bool(out["stable"])
    ev = np.linalg.eigvals(system_matrices(p)[0])
    top = ev[np.argmax(ev.real)]
    assert top.real > 0 and abs(top.imag) > 0  # a complex pair: oscillatory


def test_critical_theta_closed_form():
    K_Hp, K_Hf, K_HR = 10.0, 10.0, 30.0
    th_c = float(critical_theta(K_Hp, K_Hf, K_HR))
    assert th_c == pytest.approx(math.pi - math.atan(300.0 / 310.0))
    for k_nor in (0.5, 10.0, 300.0):  # independent of K_nor
        below = analyze(CoupledParams.create(K_nor=k_nor, theta_mod=th_c - 1e-6, **PAPER))
        above = analyze(CoupledParams.create(K_nor=k_nor, theta_mod=th_c + 1e-6, **PAPER))
        assert bool(below["criterion_stable"]) and not bool(above["criterion_stable"])


def test_mode_II_equilibrium_force_is_zero():
    p = CoupledParams.create(K_Rp=0.0, K_Rf=2.0, x_Hr=0.1, **PAPER)
    out = analyze(p)
    assert bool(out["stable"])
    assert float(out["force_eq"]) == pytest.approx(0.0, abs=1e-14)
    assert float(out["x_R_eq"]) == pytest.approx(-float(out["x_H_eq"]))
    assert float(out["x_H_eq"]) == pytest.approx(0.1)


def test_mode_I_holds_its_reference():
    p = CoupledParams.create(K_Rp=6.0, K_Rf=0.0, x_Rr=0.07, x_Hr=0.1, **PAPER)
    out = analyze(p)
    assert float(out["x_R_eq"]) == pytest.approx(0.07, rel=1e-12)


def test_equilibrium_solves_the_linear_system():
    vals = random_points(500, seed=6)
    out = analyze(CoupledParams.create(**vals))
    for i in np.nonzero(out["eq_exists"])[0][:100]:
        p = point(vals, i)
        A, E, e = system_matrices(p)
        X = np.array([out["x_R_eq"][i], out["x_H_eq"][i], 0.0, 0.0])
        assert_allclose(A @ X + E @ [p.x_Rr, p.x_Hr] + e, np.zeros(4), atol=1e-10)


def test_unstable_and_singular_points_have_no_equilibrium():
    out = analyze(CoupledParams.create(K_Rp=0.0, K_Rf=0.0, **PAPER))  # det S = 0
    assert not bool(out["eq_exists"]) and np.isnan(out["force_eq"])
    out = analyze(CoupledParams.create(K_Rp=8.0, K_Rf=-4.0, **PAPER))  # unstable
    assert not bool(out["eq_exists"]) and np.isnan(out["x_R_eq"])


def test_force_grows_towards_the_divergence_boundary():
    # Z23 Fig. 5: |F_eq| grows with theta and blows up at the boundary.
    th = np.linspace(0.3, 2.2, 50)
    out = analyze(CoupledParams.create(K_nor=10.0, theta_mod=th, K_Rd=60.0, **PAPER))
    f = np.abs(out["force_eq"])
    ok = out["eq_exists"]
    assert np.all(np.diff(f[ok]) > 0)


def test_vmap_equals_point_by_point():
    import jax

    vals = random_points(64, seed=7)
    batch = analyze(CoupledParams.create(**vals))
    with jax.enable_x64(True):
        for i in range(0, 64, 7):
            single = analyze_point(point(vals, i))
            for k, v in single.items():
                assert_allclose(batch[k][i], np.asarray(v), rtol=1e-12, atol=1e-14, err_msg=k)


def test_a_nan_leaf_is_not_taken_for_a_constant_one():
    """CoupledParams built directly (no create() checks) with a NaN in a leaf: the other
    points keep their own values (np.ptp of such a leaf is NaN, not > 0)."""
    vals = random_points(5, seed=3)
    good = analyze(CoupledParams.create(**vals))
    bad = dict(vals, K_Hd=vals["K_Hd"].copy())
    bad["K_Hd"][2] = np.nan
    defaults = CoupledParams.create().as_dict()
    res = analyze(CoupledParams(**{**defaults, **bad}))
    keep = np.arange(5) != 2
    for k in ("stable", "spectral_abscissa", "x_R_eq"):
        assert_allclose(res[k][keep], good[k][keep], rtol=1e-12, err_msg=k)
    assert np.isnan(res["spectral_abscissa"][2]) and not res["stable"][2]


def test_float64_does_not_leak_into_user_config():
    # A fresh interpreter with x64 off (this process's flag may be anything): analyze runs in
    # float64 and afterwards the user's config and default dtype are untouched.
    import subprocess
    import sys

    code = ("import jax, jax.numpy as jnp\n"
            "jax.config.update('jax_enable_x64', False)\n"
            "from hrcmap.analysis import analyze, critical_theta\n"
            "from hrcmap.sim import CoupledParams\n"
            "out = analyze(CoupledParams.create(K_Rp=[1.0, 2.0]))\n"
            "assert out['spectral_abscissa'].dtype.name == 'float64'\n"
            "assert critical_theta(10.0, 10.0, 30.0).dtype.name == 'float64'\n"
            "print(jax.config.jax_enable_x64, jnp.ones(1).dtype)\n")
    env = {**os.environ, "JAX_ENABLE_X64": "0", "JAX_PLATFORMS": "cpu"}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["False", "float32"]


def test_critical_theta_is_float64_outside_x64():
    import jax

    with jax.enable_x64(False):
        th_c = critical_theta(10.0, 10.0, 30.0)
        arr = critical_theta(np.array([10.0, 5.0]), 10.0, np.array([30.0, 3.0]))
    assert th_c.dtype == np.float64 and arr.dtype == np.float64
    # float32 would be off by ~2.4e-8 here
    assert float(th_c) == math.pi - math.atan(300.0 / 310.0)
    assert arr[1] == math.pi - math.atan(15.0 / 35.0)


def test_sweep_stores_instability_as_int8_with_the_analysis_values(tmp_path):
    from click.testing import CliRunner

    from hrcmap.cli import cli
    from hrcmap.sweeps import open_run

    cfg = tmp_path / "c.toml"
    cfg.write_text("[model]\nK_Hp = 10.0\nK_Hd = 50.0\nK_Hf = 10.0\nK_HR = 30.0\n"
                   "[sweep.K_Rp]\nvalues = [2.4, 8.0, 5.0]\n"
                   "[sweep.K_Rf]\nvalues = [-2.4, -3.0, 1.0]\n")
    res = CliRunner().invoke(cli, ["sweep", str(cfg), "--out", str(tmp_path / "run"),
                                   "--quiet"])
    assert res.exit_code == 0, res.output
    ds = open_run(tmp_path / "run")
    assert ds["instability"].dtype == np.int8
    kp, kf = np.meshgrid(ds.K_Rp.values, ds.K_Rf.values, indexing="ij")
    ref = analyze(CoupledParams.create(K_Rp=kp, K_Rf=kf, **PAPER))["instability"]
    np.testing.assert_array_equal(ds["instability"].transpose("K_Rp", "K_Rf").values, ref)
    assert {1, 2} <= set(np.unique(ref))
    assert "criterion" in ds["boundary"].attrs["description"]
    assert "flutter" not in ds["boundary"].attrs["description"]


@pytest.mark.parametrize("environment", ["none", "spring"])
def test_tiled_root_kernel_equals_the_untiled_one_and_numpy(environment):
    # Kernels of more than _TILE points find the root by tiles (padded at the end): the
    # same bits as kernels of at most _TILE points, and the numpy eigenvalues' abscissa.
    # (Only the root's variables: XLA's code for the cheap ones depends on the kernel's
    # size, and with it their last bits, tiles or not.)
    from hrcmap.analysis._stability import _TILE

    n = 2 * _TILE + 77
    vals = random_points(n, seed=11)
    if environment == "spring":
        vals.update(K_RE=np.linspace(0, 500, n), D_RE=np.linspace(0, 10, n))
    p = CoupledParams.create(**vals)
    tiled = analyze(p, environment=environment)
    small = analyze(p, environment=environment, chunk=_TILE // 2)
    assert np.array_equal(tiled["spectral_abscissa"], small["spectral_abscissa"])
    assert np.array_equal(tiled["instability"], small["instability"])
    assert {0, 1} <= set(np.unique(tiled["instability"]).tolist())
    idx = np.arange(0, n, 41)
    ref = np.array([eig_abscissa(point(vals, i), environment) for i in idx])
    assert_allclose(tiled["spectral_abscissa"][idx], ref, rtol=1e-8, atol=1e-9)


def test_batches_of_many_sizes_share_a_few_kernels(monkeypatch):
    """Each kernel size is a compiled program (~1.2 s): a batch is padded to the next
    power of two up to a tile and to whole tiles beyond, so that grids of many sizes
    share a few programs; padding changes no value (the root's bits, the cheap variables
    to rounding: XLA's code for them depends on the kernel's size)."""
    from hrcmap.analysis import _stability

    sizes, real = [], _stability._analyze_jit
    monkeypatch.setattr(_stability, "_analyze_jit", lambda p, **static: (
        sizes.append(static["size"]), real(p, **static))[1])
    tile = _stability._TILE
    vals = random_points(tile + 2, seed=13)
    whole = analyze(CoupledParams.create(**vals))
    for n in (1, 3, 700, 1000, tile, tile + 1):
        part = analyze(CoupledParams.create(**{k: v[:n] for k, v in vals.items()}))
        for k, v in part.items():
            if k in ("spectral_abscissa", "instability") or v.dtype.kind != "f":
                assert np.array_equal(v, whole[k][:n], equal_nan=True), (n, k)
            else:
                assert_allclose(v, whole[k][:n], rtol=1e-15, atol=0)
    assert sizes == [2 * tile, 1, 4, 1024, 1024, tile, 2 * tile]
