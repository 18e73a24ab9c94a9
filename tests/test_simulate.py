"""The simulator against scipy's solve_ivp (rtol 1e-10), with and without switching."""

import math

import numpy as np
import pytest
from helpers import PAPER, assert_allclose, point, random_points
from scipy.integrate import solve_ivp

from hrcmap import InputError
from hrcmap.sim import (
    PARAMETERS,
    SCENARIOS,
    CoupledParams,
    SwitchRules,
    simulate,
    simulate_axes,
    system_matrices,
    system_matrices_axes,
)
from hrcmap.sim._params import MODEL_FIELDS, SWITCH_FIELDS

TIGHT = {"rtol": 1e-10, "atol": 1e-13, "method": "DOP853"}


def _ivp_linear(p, t_eval, env="none"):
    A, E, e = system_matrices(p, env)

    def f(t, X):
        return A @ X + E @ np.array([p.x_Rr + p.v_Rr * t, p.x_Hr + p.v_Hr * t]) + e

    return solve_ivp(f, (0, t_eval[-1]), np.zeros(4), t_eval=t_eval, **TIGHT).y


@pytest.mark.parametrize("integrator", ["exact", "rk4"])
def test_linear_against_solve_ivp(integrator):
    vals = random_points(6, seed=11)
    vals["v_Rr"] = np.linspace(-0.02, 0.02, 6)
    vals["v_Hr"] = np.linspace(0.01, -0.01, 6)
    vals["K_Rf"] = np.abs(vals["K_Rf"])  # keep these points mostly stable
    _, tr = simulate(CoupledParams.create(**vals), duration=3.0, dt=1e-3,
                     integrator=integrator, trajectory=True, decimate=10)
    for i in range(6):
        y = _ivp_linear(point({**vals}, i), tr["t"])
        scale = 1 + np.abs(y).max()
        assert_allclose(tr["x_R"][i], y[0], atol=1e-8 * scale, rtol=0)
        assert_allclose(tr["x_H"][i], y[1], atol=1e-8 * scale, rtol=0)


def test_exact_discretisation_equals_rk4():
    vals = random_points(200, seed=12)
    p = CoupledParams.create(**vals)
    a, _ = simulate(p, duration=2.0, dt=5e-4, integrator="exact")
    b, _ = simulate(p, duration=2.0, dt=5e-4, integrator="rk4")
    ok = ~a["diverged"] & ~b["diverged"]
    assert ok.sum() > 100
    assert_allclose(a["x_R_final"][ok], b["x_R_final"][ok], rtol=1e-7, atol=1e-10)
    assert_allclose(a["force_peak"][ok], b["force_peak"][ok], rtol=1e-7, atol=1e-10)


def test_spring_environment_against_solve_ivp():
    p = CoupledParams.create(K_Rp=4.0, K_Rf=1.5, K_RE=300.0, D_RE=3.0, x_Er=0.02, **PAPER)
    _, tr = simulate(p, duration=2.0, dt=1e-3, environment="spring", trajectory=True)
    y = _ivp_linear(p, tr["t"], "spring")
    assert_allclose(tr["x_R"], y[0], atol=1e-9)


def test_wall_against_solve_ivp():
    p = CoupledParams.create(K_Rp=0.0, K_Rf=2.0, K_RE=400.0, D_RE=2.0, x_Er=0.01,
                             x_Hr=-0.1, **PAPER)
    _, tr = simulate(p, duration=3.0, dt=1e-4, environment="wall", trajectory=True,
                     decimate=100)

    def f(t, X):
        x_R, x_H, v_R, v_H = X
        F = -p.K_HR * (x_R + x_H)
        spring = -p.K_RE * (x_R - p.x_Er) - p.D_RE * v_R
        F_E = min(spring, 0.0) if x_R > p.x_Er else 0.0
        return [v_R, v_H, -p.K_Rd * v_R + p.K_Rf * (F + F_E),
                -p.K_Hp * (x_H - p.x_Hr) - p.K_Hd * v_H + p.K_Hf * F]

    y = solve_ivp(f, (0, 3.0), np.zeros(4), t_eval=tr["t"], max_step=1e-3, **TIGHT).y
    assert tr["x_R"].max() > p.x_Er  # it does touch the wall
    # The contact switch makes the right-hand side non-smooth: RK4 is first order there.
    assert_allclose(tr["x_R"], y[0], atol=2e-6)


def _scenario(name, **over):
    sc = SCENARIOS[name]
    vals = {n: s.default for n, s in PARAMETERS.items()}
    vals.update(sc.values)
    vals.update(over)
    p = CoupledParams.create(**{k: vals[k] for k in MODEL_FIELDS})
    r = SwitchRules.create(**{k: vals[k] for k in SWITCH_FIELDS})
    return p, r, sc


@pytest.mark.parametrize("T_switch", [0.0, 0.05])
def test_switched_against_solve_ivp(T_switch):
    # Fig. 7's workspace rule, sped up; solve_ivp integrates each step with the decisions
    # the supervisor made (mode per step), rebuilding the fuzzy ramp from model.md §1.5
    # and sampling it at the step start, as the digital controller does.
    p, r, _ = _scenario("fig7_workspace", v_Hr=-0.3, x_ws1=0.01, x_ws2=0.015,
                        T_switch=T_switch)
    dt, n = 1e-3, 1000
    out, tr = simulate(p, r, duration=n * dt, dt=dt, switched=True, trajectory=True,
                       decimate=1)
    assert out["switches"] >= 2
    ang = {1: r.theta_I, 2: r.theta_II, 3: r.theta_III, 4: r.theta_IV}
    modes = np.concatenate([[int(r.mode0)], tr["mode"].astype(int)])
    th_from = th_to = ang[int(r.mode0)]
    t_s = 0.0
    X = np.zeros(4)
    k_nor = r.K_nor_switch

    def theta(t):
        frac = 1.0 if T_switch == 0 else min(max((t - t_s) / T_switch, 0.0), 1.0)
        return th_from + frac * (th_to - th_from)

    for k in range(n):
        t0 = k * dt
        m = modes[k + 1]  # the mode decided at the start of step k
        if m != modes[k]:
            th_from, th_to, t_s = theta(t0), ang[m], t0

        th = theta(t0)  # the controller holds its gains over a step (zero-order hold)

        def f(t, X, th=th):
            x_R, x_H, v_R, v_H = X
            F = -p.K_HR * (x_R + x_H)
            return [v_R, v_H,
                    k_nor * (-math.sin(th) * (x_R - p.x_Rr) + math.cos(th) * F) - p.K_Rd * v_R,
                    -p.K_Hp * (x_H - (p.x_Hr + p.v_Hr * t)) - p.K_Hd * v_H + p.K_Hf * F]

        X = solve_ivp(f, (t0, t0 + dt), X, **TIGHT).y[:, -1]
        if k % 100 == 99:
            assert tr["x_R"][k] == pytest.approx(X[0], abs=1e-9)
    assert tr["x_R"][-1] == pytest.approx(X[0], abs=1e-9)


def test_safety_rule_walks_IV_III_II():
    p, r, sc = _scenario("fig6_safety")
    out, tr = simulate(p, r, duration=sc.duration, dt=1e-3, switched=True, trajectory=True)
    m = tr["mode"].astype(int)
    seq = [m[0]] + [x for i, x in enumerate(m[1:]) if x != m[i]]
    assert seq == [4, 3, 2]
    # Each switch happened when |F| crossed F_safe.
    assert out["force_peak"] == pytest.approx(r.F_safe, rel=0.01)


def test_fuzzy_switch_reduces_chattering():
    p, r, sc = _scenario("fig7_workspace")
    hard, _ = simulate(p, r, duration=sc.duration, dt=1e-3, switched=True)
    soft = []
    for T in (0.25, 1.0):
        _, r2, _ = _scenario("fig7_workspace", T_switch=T)
        o, _ = simulate(p, r2, duration=sc.duration, dt=1e-3, switched=True)
        soft.append(int(o["switches"]))
    assert int(hard["switches"]) > 20  # chatters between IV and III
    assert soft[0] < int(hard["switches"]) and soft[1] <= soft[0]


def test_workspace_hysteresis_reduces_chattering():
    p, r, sc = _scenario("fig7_workspace")
    _, r2, _ = _scenario("fig7_workspace", ws_hyst=0.01)
    a, _ = simulate(p, r, duration=sc.duration, dt=1e-3, switched=True)
    b, _ = simulate(p, r2, duration=sc.duration, dt=1e-3, switched=True)
    assert int(b["switches"]) < int(a["switches"])


def test_task_rule_switches_on_contact():
    p, r, sc = _scenario("fig9_peg")
    out, tr = simulate(p, r, duration=sc.duration, dt=1e-3, switched=True,
                       environment="wall", trajectory=True)
    first = np.argmax(tr["mode"] == 3)
    assert first > 0 and np.abs(tr["F_E"][first - 1]) > 0  # after contact, not before
    assert np.all(np.abs(tr["F_E"][: max(first - 20, 0)]) <= r.F_contact)


def test_force_requirement_then_hold():
    p, r, _ = _scenario("fig6_safety", safety_on=0, force_req_on=1, F_req=0.3,
                        force_req_target=1)
    out, tr = simulate(p, r, duration=20.0, dt=1e-3, switched=True, trajectory=True)
    m = tr["mode"].astype(int)
    k = np.argmax(m == 1)
    assert k > 0 and np.all(m[k:] == 1)
    # Mode I holds the position reached: the reference stops ramping.
    assert np.ptp(tr["x_Rr_t"][k + 1:]) < 1e-12


def test_divergence_is_flagged_not_raised():
    p = CoupledParams.create(K_Rp=8.0, K_Rf=-4.5, **PAPER)
    out, tr = simulate(p, duration=30.0, dt=1e-3, trajectory=True)
    assert bool(out["diverged"]) and np.isfinite(out["t_diverged"])
    assert np.isnan(out["force_final"]) and np.isfinite(out["force_peak"])
    assert np.all(np.isfinite(tr["x_R"]))


def test_vmap_batch_equals_point_by_point():
    vals = random_points(16, seed=13)
    batch, _ = simulate(CoupledParams.create(**vals), duration=1.0, dt=1e-3)
    for i in range(0, 16, 5):
        single, _ = simulate(point(vals, i), duration=1.0, dt=1e-3)
        for k in batch:
            assert_allclose(batch[k][i], single[k], rtol=1e-13, atol=1e-15, err_msg=k)


@pytest.mark.parametrize("ramps,dec", [(False, 3), (True, 3), (False, 4), (True, 4)])
def test_exact_run_batched_rule_equals_its_per_point_loop(ramps, dec):
    """The exact integrator's custom batching rule (one (5, points) array per step) gives
    the per-point loop's results: every point alone (no vmap) against the batch, with G
    and K_HR shared by every point (in_axes None) or per point, divergence and its freeze
    included."""
    import jax

    from hrcmap.sim import _simulate

    rng = np.random.default_rng(3)
    m, n_out, dt = 300, 12, 1e-3  # dec = 4: the rule's two-steps-a-pass loop
    G = [[rng.uniform(-2e-2, 2e-2, m) for _ in range(4)] for _ in range(4)]
    G[0][0] = G[0][0] + 0.3 * (rng.random(m) < 0.1)  # some points diverge
    c = [rng.uniform(-1e-4, 1e-4, m) for _ in range(4)]
    d = [rng.uniform(-1e-3, 1e-3, m) for _ in range(4)] if ramps else None
    K_HR, bound = rng.uniform(100, 400, m), 2.0
    X0 = tuple(rng.uniform(-1, 1, m) for _ in range(4))
    peak0 = np.abs(K_HR * (X0[0] + X0[1]))
    run = _simulate._exact_run(n_out, dec, dt, ramps, 4)
    G_shared = [[g[0] for g in row] for row in G]
    for shared in (False, True):
        Gs = G_shared if shared else G
        K = K_HR[0] if shared else K_HR
        axes = (None if shared else 0, 0, 0 if ramps else None, None if shared else 0,
                None, 0, 0)
        with jax.enable_x64(True):
            batch = jax.jit(jax.vmap(run, in_axes=axes))(Gs, c, d, K, bound, X0, peak0)
            for i in range(0, m, 37):
                def at(x, i=i, lead=True):
                    return jax.tree_util.tree_map(lambda v: v[i], x) if lead else x
                one = jax.jit(run)(at(Gs, lead=not shared), at(c),
                                   at(d) if ramps else None, K if shared else K[i], bound,
                                   at(X0), peak0[i])
                for a, b in zip(jax.tree_util.tree_leaves(one),
                                jax.tree_util.tree_leaves(at(batch)), strict=True):
                    a, b = np.asarray(a), np.asarray(b)
                    if ramps:  # FMA contraction may differ between the two fusions
                        assert_allclose(a, b, rtol=1e-14, atol=1e-300)
                    else:
                        assert np.array_equal(a, b, equal_nan=True), (shared, i)
        div = np.asarray(batch[2])
        assert div.any() and not div.all()


@pytest.mark.parametrize("integrator", ["exact", "rk4"])
def test_tiles_equal_the_whole_batch_bit_for_bit(monkeypatch, integrator):
    """A chunk of several tiles (_simulate.TILE or TILE_EXACT points each, run one after
    another) gives the bits of the same chunk as one batch, trajectories and divergence
    included."""
    from hrcmap.sim import _simulate

    tile = 64
    vals = random_points(3 * tile, seed=31)
    vals["K_Rf"][::7] = -40.0  # some points diverge
    p = CoupledParams.create(**vals)
    kw = dict(duration=0.5, dt=1e-3, integrator=integrator, trajectory=True, decimate=10)
    runs = []
    for size in (tile, 10**9):  # tiled, then the whole chunk at once
        monkeypatch.setattr(_simulate, "TILE", size)
        monkeypatch.setattr(_simulate, "TILE_EXACT", size)
        _simulate._batch_kernel.cache_clear()  # a new jit, traced with this TILE
        runs.append(simulate(p, **kw))
    _simulate._batch_kernel.cache_clear()
    (out_t, traj_t), (out_w, traj_w) = runs
    assert out_t["diverged"].any() and not out_t["diverged"].all()
    for a, b in ((out_t, out_w), (traj_t, traj_w)):
        for k in b:
            assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f"), k


@pytest.mark.parametrize("integrator", ["exact", "rk4"])
def test_a_batch_of_part_tiles_runs_in_whole_tiles(monkeypatch, integrator):
    """A batch of more than one tile that is not a whole number of them (most grids'
    chunks) is padded to whole tiles, so that it runs tiled (in cache) rather than all at
    once, and a batch of at most a tile to one of a few sizes: the kernel sees those
    sizes, and the outputs are the bits of the same points as one batch."""
    from hrcmap.sim import _simulate

    tile = 64
    vals = random_points(3 * tile + 5, seed=31)
    vals["K_Rf"][::7] = -40.0  # some points diverge
    p = CoupledParams.create(**vals)
    kw = dict(duration=0.5, dt=1e-3, integrator=integrator, trajectory=True, decimate=10)
    sizes, real = [], _simulate._simulate_batch

    def recorded(pb, rb, X0, **static):
        sizes.append(X0.shape[0])
        return real(pb, rb, X0, **static)

    monkeypatch.setattr(_simulate, "_simulate_batch", recorded)
    runs = []
    for size in (tile, 10**9):  # tiles of 64 points, then the whole batch at once
        monkeypatch.setattr(_simulate, "TILE", size)
        monkeypatch.setattr(_simulate, "TILE_EXACT", size)
        _simulate._batch_kernel.cache_clear()
        runs.append(simulate(p, **kw))
    _simulate._batch_kernel.cache_clear()
    # the whole batch at once: 197 points padded to a multiple of 128 (one of a few sizes)
    assert sizes == [4 * tile, 256]
    (out_t, traj_t), (out_w, traj_w) = runs
    assert out_t["diverged"].any() and not out_t["diverged"].all()
    for a, b in ((out_t, out_w), (traj_t, traj_w)):
        for k in b:
            assert a[k].shape == b[k].shape, k
            assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f"), k


@pytest.mark.parametrize("integrator", ["exact", "rk4"])
def test_small_batches_share_a_few_kernel_sizes(monkeypatch, integrator):
    """A batch of at most a tile is padded to a power of two up to 128 points and to a
    multiple of 128 beyond (a few compiled programs for grids of any size), with the
    bits of the same points in a batch of another size."""
    from hrcmap.sim import _simulate

    sizes, real = [], _simulate._simulate_batch

    def recorded(pb, rb, X0, **static):
        sizes.append(X0.shape[0])
        return real(pb, rb, X0, **static)

    monkeypatch.setattr(_simulate, "_simulate_batch", recorded)
    vals = random_points(700, seed=33)
    kw = dict(duration=0.05, dt=1e-3, integrator=integrator)
    runs = {n: simulate(CoupledParams.create(**{k: v[:n] for k, v in vals.items()}), **kw)[0]
            for n in (1, 5, 100, 700)}
    assert sizes == [1, 8, 128, 768]
    for n, out in runs.items():
        for k, v in out.items():
            assert np.array_equal(v, runs[700][k][:n], equal_nan=v.dtype.kind == "f"), (n, k)


def test_shared_leaves_as_scalars_equal_point_by_point():
    """Leaves shared by every point (scalars, stride-0 broadcast views) reach the kernel as
    scalars, the others per point: a mixed batch, padded chunks, per-point switching rules
    and initial states agree with simulating each point alone."""
    n, rng = 7, np.random.default_rng(21)
    sc = SCENARIOS["fig7_workspace"]
    vals = {k: s.default for k, s in PARAMETERS.items()} | sc.values | PAPER
    vals["x_Hr"] = 0.0
    vals["K_Hd"] = np.broadcast_to(np.float64(50.0), (n,))  # a sweep's fixed value
    vals["K_HR"] = rng.uniform(20, 40, n)
    vals["T_switch"] = rng.uniform(0, 0.3, n)
    vals["x_ws1"] = rng.uniform(0.002, 0.01, n)
    X0 = np.zeros((n, 4))
    X0[:, 0] = rng.uniform(-0.01, 0.01, n)
    pm = CoupledParams.create(**{k: vals[k] for k in MODEL_FIELDS})
    rm = SwitchRules.create(**{k: vals[k] for k in SWITCH_FIELDS})
    kw = dict(duration=0.5, dt=1e-3, switched=True)
    batch, _ = simulate(pm, rm, X0=X0, chunk=3, **kw)
    assert batch["switches"].max() > 0  # the rules act, so their per-point values matter
    for i in range(n):
        one = {k: float(np.asarray(v).reshape(-1)[i % np.size(v)]) for k, v in vals.items()}
        p1 = CoupledParams.create(**{k: one[k] for k in MODEL_FIELDS})
        r1 = SwitchRules.create(**{k: one[k] for k in SWITCH_FIELDS})
        single, _ = simulate(p1, r1, X0=X0[i], **kw)
        for k in batch:
            assert_allclose(batch[k][i], single[k], rtol=1e-12, atol=1e-14, err_msg=k)
    # A shared value held as a real array (per point) gives the same maps.
    vals["K_Hd"] = np.full(n, 50.0)
    pm2 = CoupledParams.create(**{k: vals[k] for k in MODEL_FIELDS})
    again, _ = simulate(pm2, rm, X0=X0, chunk=3, **kw)
    for k in batch:
        assert_allclose(again[k], batch[k], rtol=1e-12, atol=1e-14, err_msg=k)


def test_settling_time_of_a_first_order_like_response():
    p = CoupledParams.create(K_Rp=6.0, K_Rf=0.0, x_Rr=0.1, **PAPER)
    out, tr = simulate(p, duration=10.0, dt=1e-3, trajectory=True, decimate=1)
    dev = np.abs(tr["x_R"] - tr["x_R"][-1])
    band = 0.02 * max(dev.max(), abs(tr["x_R"][-1]))
    after = tr["t"] >= out["settling_time"]
    assert np.all(dev[after] <= band + 1e-12)
    assert np.any(dev[tr["t"] < out["settling_time"] - 2e-3] > band)


def test_three_axes_with_full_coupling_against_solve_ivp():
    K_HR = np.array([[30.0, 5.0, 0.0], [5.0, 25.0, 3.0], [0.0, 3.0, 20.0]])
    gains = dict(K_Rp=[4.0, 5.0, 6.0], K_Rf=[1.0, 0.5, -0.5], K_Rd=[10.0, 12.0, 8.0],
                 K_Hp=10.0, K_Hd=50.0, K_Hf=10.0, K_HR=K_HR)
    res = simulate_axes(**gains, x_Rr=[0.0, 0.05, 0.0], x_Hr=[0.1, 0.0, -0.05],
                        duration=2.0, dt=1e-3, decimate=10)
    A, E = (np.asarray(m) for m in system_matrices_axes(**gains))
    xr = np.array([0.0, 0.05, 0.0, 0.1, 0.0, -0.05])
    y = solve_ivp(lambda t, X: A @ X + E @ xr, (0, 2.0), np.zeros(12), t_eval=res["t"],
                  **TIGHT).y
    assert_allclose(res["x_R"], y[:3].T, atol=1e-10)
    assert_allclose(res["F"], -(y[:3].T + y[3:6].T) @ K_HR, atol=1e-9)


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"duration": 1.0, "dt": 0.3}, "simulate.dt"),
    ({"duration": -1.0, "dt": 0.1}, "simulate.duration"),
    ({"duration": 1.0, "dt": 0.1, "integrator": "euler"}, "simulate.integrator"),
    ({"duration": 1.0, "dt": 0.1, "environment": "wall", "integrator": "exact"},
     "simulate.integrator"),
    ({"duration": 1.0, "dt": 0.1, "environment": "glass"}, "model.environment"),
])
def test_bad_simulation_input(kwargs, field):
    with pytest.raises(InputError) as exc:
        simulate(CoupledParams.create(), **kwargs)
    assert exc.value.field == field


def test_exact_discretisation_matches_scipy_expm(x64):
    import jax
    import jax.numpy as jnp
    from scipy.linalg import expm

    from hrcmap.sim._simulate import _augmented, _zoh_rows

    zoh = jax.jit(_zoh_rows, static_argnums=1)  # compiled: eager, its loops took 17 s
    rng = np.random.default_rng(21)
    for _ in range(10):
        p = CoupledParams.create(K_Rp=rng.uniform(0, 10), K_Rf=rng.uniform(-5, 10),
                                 K_RE=rng.uniform(0, 300), x_Er=0.05, v_Rr=rng.normal(),
                                 v_Hr=rng.normal(), x_Rr=0.3, x_Hr=-0.2)
        p = jax.tree_util.tree_map(lambda v: jnp.asarray(v, dtype=float), p)
        M = _augmented(p, "spring")
        for dt in (1e-3, 0.05, 0.7):
            ref = expm(np.asarray(M) * dt) - np.eye(9)
            ours = np.array([[float(v) for v in row] for row in zoh(M, dt)])
            assert_allclose(ours, ref[:4], atol=1e-14 * (1 + np.abs(ref).max()))


def test_exact_discretisation_of_a_batch_matches_scipy_expm_point_by_point(x64):
    """One call over a batch whose points need different numbers of squarings: each
    point stops at its own count, as if computed alone."""
    import jax.numpy as jnp
    from scipy.linalg import expm

    from hrcmap.sim._simulate import _augmented, _zoh_rows

    rng = np.random.default_rng(22)
    n = 12
    vals = dict(K_Rp=np.geomspace(1e-2, 1e4, n), K_Rf=rng.uniform(-5, 10, n),
                K_RE=rng.uniform(0, 300, n), v_Rr=rng.normal(size=n))
    p = CoupledParams.create(x_Er=0.05, v_Hr=0.3, x_Rr=0.3, x_Hr=-0.2, **vals)
    p = CoupledParams(**{k: jnp.asarray(v, dtype=float) for k, v in p.as_dict().items()})
    M = _augmented(p, "spring")
    dt = 0.05
    G = _zoh_rows(M, dt)
    Mn = np.stack([np.stack([np.broadcast_to(np.asarray(v), (n,)) for v in row])
                   for row in M])
    norms = []
    for k in range(n):
        ref = expm(Mn[:, :, k] * dt) - np.eye(9)
        ours = np.array([[float(np.broadcast_to(np.asarray(v), (n,))[k]) for v in row]
                         for row in G])
        assert_allclose(ours, ref[:4], atol=1e-14 * (1 + np.abs(ref).max()))
        norms.append(np.abs(Mn[:4, :, k] * dt).sum(axis=0).max())
    squarings = {max(0, math.ceil(math.log2(x / 0.25))) for x in norms}
    assert len(squarings) >= 3  # the points stop squaring at different counts


def test_absurd_step_counts_are_refused():
    with pytest.raises(InputError, match="raise dt") as exc:
        simulate(CoupledParams.create(), duration=0.1, dt=1e-12)
    assert exc.value.field == "simulate.dt"
