"""``hrcmap reproduce PAPER --out DIR``: every run a paper's figures need, then one report.

**zhao2023** (Z23; docs/model.md §1). Runs, under ``DIR``:

- ``fig4/``: the ``zhao2023-fig4`` sweep over (K_Rp, K_Rf) with the step simulation;
- ``fig5/``: the ``zhao2023-fig5`` sweep over θ_mod at K_nor = 10;
- ``fig8/``: the ``zhao2023-fig8`` sweep over the fuzzy-switch duration T_switch (scenario
  ``fig7_workspace``);
- ``trajectories/*.zarr``: time series of the scenarios ``fig6_safety``,
  ``fig7_workspace`` for several T_switch (T = 0 is Fig. 7, T > 0 Fig. 8, plus one run
  with a workspace hysteresis band) and ``fig9_peg``, as xarray datasets (dims ``case``,
  ``t``);

and writes ``DIR/report.html`` and ``DIR/report.pdf``: one section per paper figure
(4a, 4b, 5, 6, 7, 8, 9), each with the figure, the paper's statement it reproduces
(paraphrased) and what hrcmap finds beyond it, computed from the runs (where the
criterion is wrong, exact limits, hysteresis; certified regions and sampled-data limits
when certificates are present, see :func:`_certificate_notes`).

Re-running on the same ``DIR`` with the same size resumes the sweeps (only missing chunks
run); another size is refused. ``quick=True`` uses reduced grids and shorter step
simulations (same scenarios) for tests.

Other papers are added to :data:`PAPERS` (name -> function ``(out, quick, formats,
progress) -> dict``).
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .._errors import InputError, suggest
from ._document import (
    FORMATS,
    Document,
    Section,
    Table,
    check_formats,
    load_certificates,
    load_validation,
    pdf_plan,
    write_document,
)
from ._figures import (
    EQ26_CONVENTION,
    MODE_LABELS,
    certified_figure,
    force_figure,
    stability_figure,
    theta_figure,
    timeseries_figure,
)

__all__ = ["PAPERS", "reproduce", "reproduce_zhao2023", "reproduce_jlassi2014", "ZHAO2023_SIZES",
           "JLASSI2014_SIZES", "scenario_params"]

#: The paper's human values (Z23 section 4) and hrcmap's K_Rd (the paper gives none).
PAPER_VALUES = {"K_Hp": 10.0, "K_Hd": 50.0, "K_Hf": 10.0, "K_HR": 30.0, "K_Rd": 10.0}

#: ``--set`` overrides of the example sweeps for each size.
ZHAO2023_SIZES = {
    "full": {"fig4": [], "fig5": [], "fig8": []},
    "quick": {"fig4": ["sweep.K_Rp.num=21", "sweep.K_Rf.num=31", "simulate.duration=2.0"],
              "fig5": ["sweep.theta_mod.num=121", "simulate.duration=2.0"],
              "fig8": ["sweep.T_switch.values=[0.0, 0.5, 2.0]"]},
}

#: Fuzzy-switch durations drawn in Fig. 8 (T = 0 is the hard switch of Fig. 7).
FIG8_T = (0.0, 0.25, 0.5, 1.0, 2.0)
#: Workspace hysteresis band of the extra run beside Fig. 7 (m).
FIG7_HYST = 0.01

_MARKER = "reproduce.json"


def scenario_params(name: str, **over):
    """(CoupledParams, SwitchRules, Scenario) of a built-in scenario at the paper's values:
    registry defaults < scenario < :data:`PAPER_VALUES` < `over` (arrays broadcast)."""
    from ..sim import PARAMETERS, SCENARIOS, CoupledParams, SwitchRules
    from ..sim._params import MODEL_FIELDS, SWITCH_FIELDS

    sc = SCENARIOS[name]
    vals = {n: s.default for n, s in PARAMETERS.items()}
    vals.update(sc.values)
    vals.update(PAPER_VALUES)
    vals.update(over)
    p = CoupledParams.create(**{k: vals[k] for k in MODEL_FIELDS})
    r = SwitchRules.create(**{k: vals[k] for k in SWITCH_FIELDS})
    return p, r, sc


def _simulate_cases(name: str, cases: dict[str, dict], dt: float = 1e-3,
                    decimate: int = 5):
    """Simulate `cases` (label -> overrides, arrays not allowed) of scenario `name` in one
    batch; returns an xarray Dataset with dims (case, t) and the per-case outputs."""
    import xarray as xr

    from ..sim import TRAJECTORY_VARIABLES, simulate

    labels = list(cases)
    keys = sorted({k for c in cases.values() for k in c})
    from ..sim import PARAMETERS, SCENARIOS

    base = {n: s.default for n, s in PARAMETERS.items()}
    base.update(SCENARIOS[name].values)
    base.update(PAPER_VALUES)
    over = {k: np.array([cases[c].get(k, base[k]) for c in labels], dtype=float)
            for k in keys}
    p, r, sc = scenario_params(name, **over)
    out, tr = simulate(p, r, duration=sc.duration, dt=dt, switched=sc.switched,
                       environment=sc.environment or "none", trajectory=True,
                       decimate=decimate)
    t = tr.pop("t")
    data = {k: (("case", "t"), np.broadcast_to(tr[k], (len(labels), len(t))))
            for k in TRAJECTORY_VARIABLES}
    data.update({k: (("case",), np.broadcast_to(v, (len(labels),))) for k, v in out.items()})
    data.update({k: (("case",), v) for k, v in over.items() if k not in data})
    data.update({k: ((), float(v)) for k, v in base.items() if k not in data})
    return xr.Dataset(data, coords={"case": labels, "t": t},
                      attrs={"scenario": name, "doc": sc.doc, "dt": dt,
                             "duration": sc.duration})


def _save(ds, path: Path) -> None:
    """Store a trajectory dataset (case labels as an attribute: Zarr v3 has no string
    dtype specification yet)."""
    labels = [str(c) for c in ds.case.values]
    ds = ds.assign_coords(case=np.arange(len(labels))).assign_attrs(
        case_labels=json.dumps(labels))
    ds.to_zarr(path, mode="w", consolidated=False)


def _run_example(name: str, sets: list[str], run_dir: Path, progress):
    from ..sweeps import apply_set, example_text, parse_config, run_sweep

    raw = apply_set(tomllib.loads(example_text(name)), sets)
    cfg = parse_config(raw)
    resume = (run_dir / "manifest.json").is_file()
    if progress:
        progress(f"{'resuming' if resume else 'running'} {name} ({cfg.size} points) "
                 f"in {run_dir}")
    try:
        ds = run_sweep(cfg, run_dir, resume=resume, progress=False)
    except InputError as exc:
        if exc.field == "--resume":
            raise InputError("--out", f"{run_dir.parent} holds a reproduction of another "
                                      "size (--quick or not); choose a new --out") from None
        raise
    return ds.load()


def _check_out(out: Path, paper: str, size: str) -> None:
    marker = out / _MARKER
    if marker.is_file():
        prev = json.loads(marker.read_text())
        if prev.get("paper") != paper or prev.get("size") != size:
            raise InputError("--out", f"{out} holds a reproduction of {prev.get('paper')} "
                                      f"({prev.get('size')}); choose a new --out")
        return
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError("--out", f"{out} is not empty and holds no reproduction; choose a "
                                  "new folder")


# ----------------------------------------------------------------------------- findings


def _limits_per_column(ds, var):
    """For each K_Rp, the smallest K_Rf at which `var` holds continuously up to K_Rf max."""
    v = np.asarray(ds[var].transpose("K_Rp", "K_Rf").values, dtype=bool)
    kf = ds.K_Rf.values
    out = np.full(len(ds.K_Rp), np.nan)
    for i in range(v.shape[0]):
        col = v[i]
        if col[-1]:
            j = len(col) - 1
            while j > 0 and col[j - 1]:
                j -= 1
            out[i] = kf[j]
    return out


def _mode_stable_fraction(ds) -> dict[int, float]:
    m = np.asarray(ds["mode"].values)
    st = np.asarray(ds["stable"].values, dtype=bool)
    return {k: float(st[m == k].mean()) for k in (1, 2, 3, 4) if (m == k).any()}


def _certificate_notes(certs: list[dict] | None) -> dict[str, str]:
    """Sentences about certificates.json records, keyed by topic (``modes``, ``mode_iv``,
    ``switching``, ``sampled``); empty when there are none."""
    if not certs:
        return {}
    from ..analysis._lmi_families import box_text, status_text

    notes: dict[str, list[str]] = {}
    for r in certs:
        kind, name, status = r.get("kind"), r.get("name", "?"), r.get("status", "?")
        det = r.get("details") or {}
        if kind == "region" and det.get("interval"):
            lo, hi = det["interval"]
            notes.setdefault("mode_iv", []).append(
                f"{name}: one Lyapunov matrix certifies θ_mod ∈ [{lo:.4f}, {hi:.4f}]"
                + (f" (exact limit θ* = {det['theta_exact']:.4f}, paper θ_c "
                   f"{det['theta_c']:.4f})" if "theta_exact" in det and "theta_c" in det
                   else ""))
        elif kind in ("region", "robust"):
            box = box_text(r)
            notes.setdefault("modes", []).append(
                f"{name}: {status_text(r)}" + (f" ({box})" if box else ""))
        elif kind in ("switching", "dwell"):
            dwell = r.get("dwell_time")
            notes.setdefault("switching", []).append(
                f"{name}: {status}" + (f", dwell time {dwell:.3g} s" if dwell else ""))
        elif kind == "sampled":
            mx = det.get("max_stable_period")
            notes.setdefault("sampled", []).append(
                f"{name}: {status} at h = {r.get('period')} s"
                + (f" (largest stable period {mx})" if mx is not None else ""))
    return {k: "; ".join(v) + "." for k, v in notes.items()}


def _certified_interval(certs) -> tuple[float, float] | None:
    for r in certs or []:
        det = r.get("details") or {}
        if r.get("kind") == "region" and det.get("interval") and r.get("status") == "certified":
            lo, hi = det["interval"]
            if lo >= math.pi / 2 - 1e-9:
                return float(lo), float(hi)
    return None


def _transitions(mode) -> list[tuple[int, int, int]]:
    """(index, from, to) of every change of a mode sequence."""
    m = np.asarray(mode).astype(int)
    idx = np.nonzero(np.diff(m) != 0)[0] + 1
    return [(int(i), int(m[i - 1]), int(m[i])) for i in idx]


def _seq(mode) -> str:
    m = np.asarray(mode).astype(int)
    seq = [m[0]] + [b for _, _, b in _transitions(m)]
    if len(seq) > 8:
        return " → ".join(MODE_LABELS[s] for s in seq[:6]) + f" → … ({len(seq) - 1} changes)"
    return " → ".join(MODE_LABELS[s] for s in seq)


def _exact_K_Rf_limit(K_Rp: float) -> float:
    """The exact stability limit on K_Rf at fixed K_Rp (paper values; grid of 1e-3)."""
    from ..analysis import analyze
    from ..sim import CoupledParams

    kf = np.linspace(-20.0, 0.0, 20001)
    st = analyze(CoupledParams.create(K_Rp=K_Rp, K_Rf=kf, **PAPER_VALUES))["stable"]
    k = int(np.argmax(st))
    return float((kf[k - 1] + kf[k]) / 2) if k > 0 else float(kf[0])


def _crossing(K_Rp: float) -> int:
    """How the exact limit on K_Rf is crossed at fixed K_Rp (1 real root, 2 complex pair)."""
    from ..analysis import edge_crossing
    from ..sim import CoupledParams

    return int(edge_crossing(CoupledParams.create(K_Rp=K_Rp, K_Rf=0.0, **PAPER_VALUES),
                             CoupledParams.create(K_Rp=K_Rp, K_Rf=-20.0, **PAPER_VALUES)
                             )["crossing"])


def _exact_theta_limit(K_nor=10.0) -> float:
    """The exact stability limit on θ_mod in Mode IV at the paper's values: the one value
    of :func:`hrcmap.analysis.mode_iv_limit` (to ``THETA_BOUNDARY_TOL``), printed with its
    tolerance in Fig. 5 and referred to elsewhere."""
    from ..analysis import mode_iv_limit

    return mode_iv_limit(K_nor, base=PAPER_VALUES)


# ----------------------------------------------------------------------------- sections


def _fig4a(ds, certs, validation) -> Section:
    from ..analysis import critical_theta

    fig = stability_figure(ds, key="z23_fig4a", title="Fig. 4a — stability map (K_Rp, K_Rf)")
    frac = _mode_stable_fraction(ds)
    kp = float(ds.K_Rp.values.max())
    ex = _exact_K_Rf_limit(kp)
    # det S > 0 at the paper's values: K_Rf > -K_Rp (K_Hp + K_Hf K_HR) / (K_Hp K_HR).
    cr = -kp * (10.0 + 10.0 * 30.0) / (10.0 * 30.0)
    kf_min = float(ds.K_Rf.values.min())
    thc = float(critical_theta(10.0, 10.0, 30.0))
    stable3 = ", ".join(f"{MODE_LABELS[k]} {v:.0%}" for k, v in frac.items() if k != 4)
    found = (f"Exactly stable grid points by mode: {stable3}; Mode IV {frac.get(4, 0):.0%}. "
             f"At K_Rp = {kp:.3g} the exact limit is K_Rf > {ex:.3f}, while the paper's "
             f"criterion allows K_Rf > {cr:.3f}"
             + (" (beyond the map's edge)" if cr < kf_min else "")
             + f": between them ({fig.data['flutter_fraction']:.1%} of the map) the system "
             f"is unstable while det S > 0; at K_Rp = {kp:.3g} the exact limit is crossed "
             + ("by a complex pair of eigenvalues (Hurwitz Δ3 = 0)" if _crossing(kp) == 2
                else "by a real eigenvalue through zero (det S = 0)")
             + ". The criterion's boundary is the ray θ = θ_c "
             f"= {thc:.4f} rad (eq. 27); the exact boundary is not a ray: it follows the "
             f"criterion for small K_Rp and then flattens (K_Rd = 10).")
    paras = [("The paper (Fig. 4a, eqs. 26–27)",
              "The stable region in the (K_Rp, K_Rf) plane is bounded by the determinant "
              "condition K_Rp K_Hp + (K_Rp K_Hf + K_Hp K_Rf) K_HR > 0: Modes I, II and III "
              "are stable, and Mode IV is stable up to the critical angle θ_c. "
              + EQ26_CONVENTION),
             ("hrcmap finds", found)]
    if "certified" in ds:
        c = np.asarray(ds["certified"].values, dtype=bool)
        paras.append(("Certified region", f"{c.mean():.1%} of the map carries an LMI "
                      f"certificate (dash-dotted blue boundary)."))
    if "max_stable_period" in ds:
        h = np.asarray(ds["max_stable_period"].values, dtype=float)
        if np.isfinite(h).any():
            paras.append(("Sampled-data limit", f"the largest certified sample period on "
                          f"the map ranges from {np.nanmin(h):.3g} to {np.nanmax(h):.3g} s."))
    if validation:
        n_ok = sum(bool(r.get("agree")) for r in validation)
        paras.append(("Physics engine", f"{n_ok} of {len(validation)} points re-run on the "
                      f"UR5 in MuJoCo agree with the reduced model."))
    figs = [fig]
    if "certified" in ds:
        figs.append(certified_figure(ds, key="z23_fig4a_certified"))
    return Section("Fig. 4a: stability map", paras, figs)


def _fig4b(ds) -> Section:
    fig = force_figure(ds, key="z23_fig4b", title="Fig. 4b — equilibrium interaction force")
    m = np.asarray(ds["mode"].values)
    F = np.abs(np.asarray(ds["force_eq"].values, dtype=float))
    f2 = np.nanmax(F[m == 2]) if np.isfinite(F[m == 2]).any() else float("nan")
    stable = np.asarray(ds["stable"].values, dtype=bool)
    peak = np.asarray(ds["force_peak"].values, dtype=float) if "force_peak" in ds else None
    text = (f"In Mode II (drag and drop) |F_eq| ≤ {f2:.2g} N: the robot follows the hand "
            f"until the force vanishes. |F_eq| is largest ({np.nanmax(F):.3g} N on this grid) "
            f"next to the divergence boundary, where S becomes singular; past the exact "
            f"boundary (det S > 0 included) there is no equilibrium to speak of, and the map "
            f"is blank there rather than showing the paper's formula.")
    if peak is not None:
        over = peak[stable] - F[stable]
        if np.isfinite(over).any():
            text += (f" The step simulations' peak |F| exceeds the equilibrium force by up "
                     f"to {np.nanmax(over):.3g} N on the stable points (transient "
                     f"overshoot).")
    return Section("Fig. 4b: interaction force map", [
        ("The paper (Fig. 4b, eqs. 28–30)",
         "The interaction force at equilibrium over the same plane: zero in drag-and-drop, "
         "growing as the robot's stiffness and negative force gain grow, unbounded at the "
         "stability boundary."),
        ("hrcmap finds", text)], [fig])


def _fig5(ds, certs) -> Section:
    from ..analysis import critical_theta

    thc = float(critical_theta(10.0, 10.0, 30.0))
    fig = theta_figure(ds, key="z23_fig5", title="Fig. 5 — equilibrium against θ_mod "
                       "(K_nor = 10)", theta_c=thc, certified_interval=_certified_interval(certs))
    from ..analysis._lmi import THETA_BOUNDARY_TOL

    th, F = fig.data["theta"], fig.data["force"]
    lim = _exact_theta_limit()
    below = th < lim
    fmax = np.nanmax(F[below]) if np.isfinite(F[below]).any() else float("nan")
    xr = fig.data["x_R"]
    i2 = int(np.argmin(np.abs(th - 0.0)))
    i1 = int(np.argmin(np.abs(th - math.pi / 2)))
    text = (f"The exact stability limit is θ* = {lim:.6f} rad (bisection on the exact "
            f"verdict to {THETA_BOUNDARY_TOL:g} rad; θ* below is this value), "
            f"{thc - lim:.3f} rad before "
            f"the paper's θ_c = {thc:.4f}: between them the equilibrium of eq. 30 exists but "
            f"is unstable (det S > 0 yet not Hurwitz), so |F_eq| stays bounded "
            f"({fmax:.3g} N at most) instead "
            f"of blowing up at θ_c. At θ = {th[i2]:.3g} (Mode II) F_eq = {F[i2]:.2g} N and "
            f"x_R,eq = {xr[i2]:.3g} m = −x_H,eq; towards the I/IV seam (θ = {th[i1]:.4g}) "
            f"x_R,eq = {xr[i1]:.2g} m → x_Rr = 0, as eqs. 28–29 say.")
    notes = _certificate_notes(certs)
    paras = [("The paper (Fig. 5, eqs. 27–30)",
              "|F_eq| grows with θ_mod and blows up at the critical angle θ_c = π − "
              "atan(K_Hp K_HR / (K_Hp + K_Hf K_HR)), independent of K_nor."),
             ("hrcmap finds", text)]
    if "mode_iv" in notes:
        paras.append(("Certified interval", notes["mode_iv"]))
    return Section("Fig. 5: force and equilibrium position against θ_mod", paras, [fig])


def _fig6(tr) -> Section:
    c = tr.sel(case="fig6")
    t = tr.t.values
    F = np.abs(c.F.values)
    F_safe, hyst = float(c.F_safe), float(c.safety_hyst) if "safety_hyst" in c else 0.0
    tran = _transitions(c["mode"].values)
    events = [(t[i], f"{MODE_LABELS[a]}→{MODE_LABELS[b]}") for i, a, b in tran]
    fig = timeseries_figure(t, [
        {"ylabel": "position (m)", "lines": [("x_R", c.x_R.values), ("x_Rr(t)",
                                              c.x_Rr_t.values, {"linestyle": "--"})]},
        {"ylabel": "|F| (N)", "lines": [("|F|", F)],
         "hlines": [(F_safe, f"F_safe = {F_safe:g} N")]},
        {"ylabel": "mode", "lines": [("mode", c["mode"].values)], "mode": True},
    ], key="z23_fig6", title="Fig. 6 — safety rule: Mode IV → III → II", events=events,
        caption=(f"Scenario fig6_safety: {tr.attrs['doc']}. Robot position and reference "
                 f"(top), interaction force |F| with the threshold F_safe (middle), the mode "
                 f"(bottom); dotted lines mark the switches. K_nor = 10, paper human values, "
                 f"K_Rd = 10, dt = {tr.attrs['dt']:g} s (RK4, supervisor sampled every step)."))
    from ..analysis import analyze

    th4 = float(c.theta_IV) if "theta_IV" in c else 1.75
    from ..sim import CoupledParams

    sa = float(analyze(CoupledParams.create(K_nor=10.0, theta_mod=th4, **PAPER_VALUES))
               ["spectral_abscissa"])
    lim = _exact_theta_limit()
    text = (f"Mode sequence {_seq(c['mode'].values)}, switches at "
            f"{', '.join(f'{t[i]:.2f} s' for i, _, _ in tran)}; the peak |F| is "
            f"{float(c.force_peak):.3f} N against F_safe = {F_safe:g} N (re-armed "
            f"{hyst:g} N below). Beyond the paper: the starting Mode IV angle θ_IV = {th4:g} "
            f"has max Re λ = {sa:.3f} 1/s, only {lim - th4:.3f} rad below the exact stability "
            f"limit θ = {lim:.4f}: the safety rule also keeps the robot away from it.")
    return Section("Fig. 6: safety rule", [
        ("The paper (Fig. 6)", "The robot's reference grows with time in Mode IV; the "
         "interaction force rises and each time it exceeds the critical value the safety "
         "rule lowers the robot's stiffness, IV → III → II, and the force stays bounded."),
        ("hrcmap finds", text)], [fig])


def _fig7(tr) -> Section:
    t = tr.t.values
    c = tr.sel(case="T=0")
    h = tr.sel(case=f"hyst={FIG7_HYST:g}")
    m = c["mode"].values
    tran = _transitions(m)
    n43 = sum(1 for _, a, b in tran if {a, b} == {3, 4})
    x1, x2 = float(c.x_ws1), float(c.x_ws2)
    first4 = next((t[i] for i, _, b in tran if b == 4), None)
    fig = timeseries_figure(t, [
        {"ylabel": "x_R (m)", "lines": [("x_R", c.x_R.values)],
         "hlines": [(x1, f"x_ws1 = {x1:g} m"), (x2, f"x_ws2 = {x2:g} m")]},
        {"ylabel": "|F| (N)", "lines": [("|F|", np.abs(c.F.values))]},
        {"ylabel": "mode", "lines": [("hard switch", m),
                                     (f"hysteresis {FIG7_HYST:g} m", h["mode"].values,
                                      {"alpha": 0.6, "linestyle": "--"})], "mode": True},
    ], key="z23_fig7", title="Fig. 7 — workspace limit: II → III → IV, chattering IV ↔ III",
        caption=(f"Scenario fig7_workspace: {tr.attrs['doc']}. Robot position with the two "
                 f"workspace thresholds (top), |F| (middle), mode (bottom) for the hard switch "
                 f"(T_switch = 0) and, dashed, the same run with a {FIG7_HYST:g} m hysteresis "
                 f"band (ws_hyst). K_nor = 10, paper human values, K_Rd = 10, dt = "
                 f"{tr.attrs['dt']:g} s, samples every {tr.attrs['dt'] * 5:g} s."))
    text = (f"Sequence {_seq(m)}: Mode IV is first reached at "
            f"{first4:.2f} s" if first4 is not None else f"Sequence {_seq(m)}")
    text += (f", and the supervisor then makes {n43} IV ↔ III switches ({int(c.switches)} "
             f"in all) while x_R sits on x_ws2 = {x2:g} m. Beyond the paper: a hysteresis "
             f"band of {FIG7_HYST * 100:g} cm on the thresholds cuts this to "
             f"{int(h.switches)} switches; the chattering is a property of the hard "
             f"threshold, not of the modes (both are stable at their angles).")
    return Section("Fig. 7: workspace limit with a hard switch", [
        ("The paper (Fig. 7)", "In drag-and-drop the hand pushes the robot towards the "
         "workspace limit; the workspace rule switches II → III and further out to IV, "
         "pushing the human back, and the system chatters between Modes IV and III."),
        ("hrcmap finds", text)], [fig])


def _fig8(tr, sweep) -> Section:
    t = tr.t.values
    cases = [f"T={T:g}" for T in FIG8_T]
    lines_x = [(f"T = {T:g} s", tr.sel(case=k).x_R.values,
                {"linewidth": 1.0, "alpha": 0.9} if T else {"color": "0.6", "linewidth": 0.8})
               for T, k in zip(FIG8_T, cases, strict=True)]
    lines_th = [(f"T = {T:g} s", tr.sel(case=k).theta.values,
                 {"linewidth": 1.0} if T else {"color": "0.6", "linewidth": 0.8})
                for T, k in zip(FIG8_T, cases, strict=True)]
    lines_F = [(f"T = {T:g} s", np.abs(tr.sel(case=k).F.values),
                {"linewidth": 1.0} if T else {"color": "0.6", "linewidth": 0.8})
               for T, k in zip(FIG8_T, cases, strict=True)]
    fig = timeseries_figure(t, [
        {"ylabel": "x_R (m)", "lines": lines_x},
        {"ylabel": "θ_mod (rad)", "lines": lines_th},
        {"ylabel": "|F| (N)", "lines": lines_F},
    ], key="z23_fig8", title="Fig. 8 — fuzzy switch for several ramp durations T",
        caption=("Scenario fig7_workspace with the fuzzy switch (θ_mod ramps linearly over "
                 "T_switch, docs/model.md §1.5): robot position (top), θ_mod (middle) and the "
                 "interaction force |F| (bottom) for T = "
                 + ", ".join(f"{T:g}" for T in FIG8_T) + " s (grey: the hard switch of "
                 "Fig. 7). K_nor = 10, paper human values, K_Rd = 10."))
    dt_s = float(t[1] - t[0])
    peaks = {T: float(np.abs(tr.sel(case=k).F.values).max())
             for T, k in zip(FIG8_T, cases, strict=True)}
    rates = {T: float(np.abs(np.diff(tr.sel(case=k).F.values)).max() / dt_s)
             for T, k in zip(FIG8_T, cases, strict=True)}
    fig.data.update(force_peaks=peaks, force_rates=rates)
    hard, longest = peaks[FIG8_T[0]], peaks[FIG8_T[-1]]
    force_text = (" Measured on the trajectories, the peak |F| is "
                  + ", ".join(f"{peaks[T]:.3f} N (T = {T:g} s)" for T in FIG8_T)
                  + "; the steepest change of F is "
                  + ", ".join(f"{rates[T]:.3g} N/s" for T in FIG8_T)
                  + f" in the same order: the {FIG8_T[-1]:g} s ramp "
                  + ("lowers" if longest < hard else "does not lower")
                  + f" the hard switch's peak ({longest:.3f} N against {hard:.3f} N)"
                  + (" and " if (rates[FIG8_T[-1]] < rates[FIG8_T[0]]) == (longest < hard)
                     else " but ")
                  + ("softens" if rates[FIG8_T[-1]] < rates[FIG8_T[0]] else "does not soften")
                  + " its force jump.")
    rows = []
    sw_tr = {T: int(tr.sel(case=k).switches) for T, k in zip(FIG8_T, cases, strict=True)}
    for T in sweep.T_switch.values:
        s = sweep.sel(T_switch=T)
        rows.append([f"{T:g}", str(int(s.switches)), f"{float(s.force_peak):.3f}",
                     f"{float(s.settling_time):.2f}",
                     str(sw_tr.get(float(T), "—"))])
    sw = [int(sweep.sel(T_switch=T).switches) for T in sweep.T_switch.values]
    mono = all(b <= a for a, b in zip(sw, sw[1:], strict=False))
    common = [float(T) for T in sweep.T_switch.values if float(T) in sw_tr]
    same = all(sw_tr[T] == int(sweep.sel(T_switch=T).switches) for T in common)
    text = ("Switches against T (sweep zhao2023-fig8): "
            + ", ".join(f"T = {T:g} s: {n}" for T, n in zip(sweep.T_switch.values, sw,
                                                             strict=True))
            + (". They fall monotonically with T" if mono else ". They do not fall "
               "monotonically with T")
            + "; a longer ramp is smoother but reaches the new mode later (see θ_mod). The "
            "trajectories' own switch counts (last column) "
            + ("agree with the sweep's." if same else "differ from the sweep's: check.")
            + force_text)
    return Section("Fig. 8: the fuzzy switch", [
        ("The paper (Fig. 8)", "The same workspace scenario with the fuzzy switch: the "
         "oscillation is smaller and the force no longer jumps at the switch; a longer "
         "switch duration T gives a smoother but slower transition."),
        ("hrcmap finds", text)], [fig],
        tables=[Table("Fig. 8 sweep (zhao2023-fig8)", ["T_switch (s)", "switches",
                                                      "peak |F| (N)", "settling (s)",
                                                      "switches (trajectory)"], rows)])


def _fig9(tr) -> Section:
    from ..analysis import analyze

    c = tr.sel(case="fig9")
    t = tr.t.values
    FE = np.abs(c.F_E.values)
    Fc = float(c.F_contact)
    x_Er = float(c.x_Er)
    contact = next((float(t[i]) for i in range(len(t)) if FE[i] > 0), None)
    tran = _transitions(c["mode"].values)
    events = [(t[i], f"{MODE_LABELS[a]}→{MODE_LABELS[b]}") for i, a, b in tran]
    fig = timeseries_figure(t, [
        {"ylabel": "position (m)", "lines": [("x_R (peg)", c.x_R.values),
                                             ("−x_H (hand)", -c.x_H.values,
                                              {"linestyle": "--"})],
         "hlines": [(x_Er, f"constraint x_Er = {x_Er:g} m")]},
        {"ylabel": "force (N)", "lines": [("|F| hand", np.abs(c.F.values)),
                                          ("|F_E| constraint", FE)],
         "hlines": [(Fc, f"F_contact = {Fc:g} N")]},
        {"ylabel": "mode", "lines": [("mode", c["mode"].values)], "mode": True},
    ], key="z23_fig9", title="Fig. 9 — peg-in-hole by task requirement", events=events,
        caption=(f"Scenario fig9_peg: {tr.attrs['doc']}. Peg and hand positions with the "
                 f"constraint (top), hand and constraint forces (middle), mode (bottom). "
                 f"K_nor = 10, paper human values, K_Rd = 10, T_switch = "
                 f"{float(c.T_switch):g} s, RK4 with dt = {tr.attrs['dt']:g} s."))
    p, r, _ = scenario_params("fig9_peg")
    from ..sim import CoupledParams

    vals = {k: float(v) for k, v in p.as_dict().items() if k not in ("K_Rp", "K_Rf")}
    th3 = float(r.theta_III)
    spring = analyze(CoupledParams.create(**{**vals, "K_Rp": 10 * math.sin(th3),
                                             "K_Rf": 10 * math.cos(th3)}),
                     environment="spring")
    pen = float(c.x_R.values[-1]) - x_Er
    sw = next((t[i] for i, a, b in tran if b == 3), None)
    text = (f"Contact at {contact:.2f} s" if contact is not None else "No contact")
    text += (f", Mode III from {sw:.2f} s" if sw is not None else ", no switch to Mode III")
    text += (f"; the peg ends {pen * 1000:.2f} mm past the constraint surface with "
             f"|F_E| = {FE[-1]:.3f} N and hand force |F| = {abs(float(c.F.values[-1])):.3f} N. "
             f"Beyond the paper: in contact the constraint acts as the 'spring' environment; "
             f"the exact analysis of Mode III (θ = {th3:.3f}) with K_RE = {vals['K_RE']:g} "
             f"N/m gives max Re λ = {float(spring['spectral_abscissa']):.3f} 1/s "
             f"({'stable' if bool(spring['stable']) else 'unstable'}).")
    return Section("Fig. 9: peg-in-hole", [
        ("The paper (Fig. 9)", "The operator drags the peg in Mode II; on contact with the "
         "workpiece the task rule switches to Mode III, whose positive impedance complies "
         "with the hole's constraint, which guides the peg."),
        ("hrcmap finds", text)], [fig])


def _beyond(certs) -> list[Section]:
    notes = _certificate_notes(certs)
    if not notes:
        return []
    paras = [(k.replace("_", " ").capitalize(), v) for k, v in notes.items()]
    from ..analysis._lmi_families import status_text

    rows = [[str(r.get("name", "")), str(r.get("kind", "")), status_text(r),
             "—" if r.get("decay_rate") is None else f"{r['decay_rate']:.4g}",
             "—" if r.get("dwell_time") is None else f"{r['dwell_time']:.4g}",
             "—" if r.get("period") is None else f"{r['period']:.4g}"] for r in certs]
    return [Section("Beyond the paper: certificates and sampled-data limits", paras,
                    tables=[Table("certificates.json", ["family", "kind", "status",
                                                        "decay (1/s)", "dwell (s)",
                                                        "period (s)"], rows)])]


#: Candidate controller periods (s) for the sampled-data map: 1 kHz down to 125 Hz.
PERIODS = (0.001, 0.002, 0.004, 0.008)


def _zhao2023_checks(out: Path, run4: Path, ds4, quick: bool, progress):
    """Certificates and MuJoCo validation of the fig4 run, each computed once (kept when a
    reproduction is resumed): per-point certificates with sampled-data periods, the
    ``zhao2023-modes`` certificate families, and (not in quick mode) ``auto`` points on the
    UR5 with the operational-space controller."""
    from ..analysis._lmi_families import example_config, run_config
    from ..sweeps import certify_run, open_run

    if "certified" not in ds4:
        if progress:
            progress("certifying every point of fig4 (LMI, re-verified)")
        certify_run(run4, periods=PERIODS, progress=False)
        ds4 = open_run(run4)
    if not (out / "certificates.json").is_file():
        if progress:
            progress("certifying Modes I-IV, robust and switching (zhao2023-modes)")
        records = run_config(example_config("zhao2023-modes"))
        tmp = out / ".certificates.json.tmp"
        tmp.write_text(json.dumps(records, indent=1))
        tmp.replace(out / "certificates.json")
    if not quick and not (run4 / "validation" / "validation.json").is_file():
        from ..validation import validate_run

        if progress:
            progress("validating chosen fig4 points on a MuJoCo UR5")
        validate_run(run4, run4 / "validation", points="auto", render=False)
    return ds4


def reproduce_zhao2023(out: str | Path, quick: bool = False,
                       formats=FORMATS, progress: Callable[[str], None] | None = None
                       ) -> dict[str, Path]:
    """Reproduce Z23's Figs. 4a, 4b, 5, 6, 7, 8 and 9 under `out` and write the report.

    **Arguments:**

    - `out`: the output folder (new, empty, or a previous reproduction of the same size,
      which is resumed).
    - `quick`: reduced grids (:data:`ZHAO2023_SIZES`) for tests.
    - `formats`: ``"html"``, ``"pdf"`` or both.
    - `progress`: called with one line per step.

    Certificates (``OUT/certificates.json``, or ``certified``/``decay_rate``/
    ``max_stable_period`` in ``OUT/fig4/sweep.zarr``) and validation
    (``OUT/fig4/validation.json``) are included when present.

    **Returns:** ``{"html": path, "pdf": path, "runs": {name: run dir}, "document":
    the Document (figures closed; their ``data`` kept), "pdf_pages": page count}``.
    """
    from .. import __version__

    formats = check_formats(formats)
    out = Path(out)
    size = "quick" if quick else "full"
    _check_out(out, "zhao2023", size)
    out.mkdir(parents=True, exist_ok=True)
    (out / _MARKER).write_text(json.dumps({"paper": "zhao2023", "size": size,
                                           "hrcmap": __version__}, indent=1))
    sets = ZHAO2023_SIZES[size]
    runs = {name: out / name for name in ("fig4", "fig5", "fig8")}
    ds4 = _run_example("zhao2023-fig4", sets["fig4"], runs["fig4"], progress)
    ds5 = _run_example("zhao2023-fig5", sets["fig5"], runs["fig5"], progress)
    ds8 = _run_example("zhao2023-fig8", sets["fig8"], runs["fig8"], progress)
    if progress:
        progress("simulating the scenarios of Figs. 6-9")
    traj_dir = out / "trajectories"
    traj_dir.mkdir(exist_ok=True)
    tr6 = _simulate_cases("fig6_safety", {"fig6": {}})
    cases7 = {f"T={T:g}": {"T_switch": T, "ws_hyst": 0.0} for T in FIG8_T}
    cases7[f"hyst={FIG7_HYST:g}"] = {"T_switch": 0.0, "ws_hyst": FIG7_HYST}
    tr7 = _simulate_cases("fig7_workspace", cases7)
    tr9 = _simulate_cases("fig9_peg", {"fig9": {}})
    for name, tr in (("fig6_safety", tr6), ("fig7_fig8_workspace", tr7), ("fig9_peg", tr9)):
        _save(tr, traj_dir / f"{name}.zarr")
    ds4 = _zhao2023_checks(out, runs["fig4"], ds4, quick, progress)
    certs = load_certificates(out)
    validation = load_validation(runs["fig4"])
    sections = [_fig4a(ds4, certs, validation), _fig4b(ds4), _fig5(ds5, certs), _fig6(tr6),
                _fig7(tr7), _fig8(tr7, ds8), _fig9(tr9)] + _beyond(certs)
    runs_rows = [[n, str(p), ", ".join(f"{d} ({ds.sizes[d]})" for d in ds.dims)]
                 for (n, p), ds in zip(runs.items(), (ds4, ds5, ds8), strict=True)]
    runs_rows += [[f"trajectories/{n}.zarr", str(traj_dir / f"{n}.zarr"),
                   f"{tr.sizes['case']} case(s) × {tr.sizes['t']} samples"]
                  for n, tr in (("fig6_safety", tr6), ("fig7_fig8_workspace", tr7),
                                ("fig9_peg", tr9))]
    sections.insert(0, Section("Runs", [
        ("", "Zhao et al. 2023 (Z23), Engineering, doi 10.1016/j.eng.2022.08.022, "
             "reproduced with hrcmap's reading of the model (docs/model.md §1: F = −K_HR (x_R + "
             "x_H), so drag-and-drop moves along the applied force). Human values of Z23 "
             "section 4 (K_Hp = 10, K_Hd = 50, K_Hf = 10, K_HR = 30); K_Rd = 10, x_Hr = "
             "0.1 m, ε = 0.1 rad and the scenario thresholds are hrcmap's defaults (the "
             "paper gives none). Each section sets the paper's statement beside what "
             "hrcmap computes." + (" Reduced grids (--quick)." if quick else ""))],
        tables=[Table("Runs", ["run", "folder", "grid"], runs_rows)]))
    meta = [("paper", "Zhao et al. 2023, Engineering (Z23)"), ("hrcmap", __version__),
            ("size", size), ("output", str(out))]
    doc = Document("hrcmap reproduction: Zhao et al. 2023, Figs. 4–9",
                   "Human–robot collaboration framework based on impedance control in "
                   "robotic assembly: stability and force maps, θ_mod sweep, switching "
                   "scenarios.", meta, sections)
    if progress:
        progress("writing the report")
    try:
        paths = write_document(doc, out, formats)
    finally:
        doc.close()
    return {**paths, "runs": runs, "document": doc, "pdf_pages": len(pdf_plan(doc))}


#: Reproducible papers: name -> function(out, quick, formats, progress) -> paths.
PAPERS: dict[str, Callable[..., dict]] = {"zhao2023": reproduce_zhao2023}


def reproduce(paper: str, out: str | Path, quick: bool = False, formats=FORMATS,
              progress=None) -> dict:
    """Run everything `paper`'s figures need under `out` and write its report.

    **Arguments:** `paper` (a key of :data:`PAPERS`), `out`, `quick`, `formats`,
    `progress` as :func:`reproduce_zhao2023`. **Returns:** the paths written.
    """
    if paper not in PAPERS:
        raise InputError("PAPER", f"unknown paper '{paper}'{suggest(paper, PAPERS)}; "
                                  f"choose one of {', '.join(PAPERS)}")
    return PAPERS[paper](out, quick=quick, formats=formats, progress=progress)


# =============================================================================== jlassi2014

#: Sizes of the jlassi2014 reproduction: push duration (s), chatter grid and noise seeds.
JLASSI2014_SIZES = {
    "full": {"duration": 20.0, "hysteresis": np.linspace(0.0, 1.5, 7),
             "noise": np.linspace(0.0, 0.6, 7), "seeds": 8},
    "quick": {"duration": 10.0, "hysteresis": np.array([0.0, 0.5, 1.0]),
              "noise": np.array([0.0, 0.3, 0.6]), "seeds": 2},
}


def _phase_names():
    from ..sim import otg

    return {i: n for i, n in enumerate(otg.PHASES)}


def _j14_fig7(size) -> Section:
    from ..sim import otg

    dt = 1e-3
    t, F = otg.sine_force(duration=size["duration"], dt=dt)
    prm = otg.OTGParams()
    r = otg.simulate(F, dt, prm)
    phase = np.asarray(r["phase"]).astype(int)
    names = _phase_names()
    tran = [(int(i), int(phase[i - 1]), int(phase[i]))
            for i in np.nonzero(np.diff(phase) != 0)[0] + 1]
    v = np.asarray(r["velocity"])[:, 0]
    fig = _j14_fig7_figure(t, F[:, 0], v, phase, prm)
    fig.caption = (f"The event-controlled trajectory generator on a sine push (amplitude 10 N, "
                   f"period 10 s, hrcmap's choice) over {size['duration']:g} s, laid out as "
                   f"J14 Fig. 7: the force F_h / max |F_h| and the velocity V / V0 overlaid on "
                   f"one normalised axis, with the thresholds ±f_th = ±{prm.f_th_up:g} N "
                   f"(normalised) and the phases shaded behind them (top), and the phase "
                   f"itself (bottom), numbered as otg.PHASES and the phase column of `hrcmap "
                   f"otg simulate`'s CSV: "
                   + ", ".join(f"{k} {n}" for k, n in names.items())
                   + f". ε_r = {prm.eps_r:g} s, ε_f = {prm.eps_f:g} s, V0 = {prm.V0:g} m/s, "
                   f"dt = {dt:g} s, no hysteresis.")
    seq = " → ".join(f"{b} {names[b]}" for _, _, b in tran[:8])
    text = (f"{len(tran)} phase changes ({seq}{' …' if len(tran) > 8 else ''}); the speed "
            f"never exceeds V0 = {np.abs(v).max():.3g} m/s and the velocity is continuous "
            f"(largest step {np.abs(np.diff(v)).max():.2e} m/s per sample).")
    return Section("Fig. 7: velocity generated from the force", [
        ("The paper (Fig. 7)", "A rising crossing of the force threshold starts a "
         "minimum-jerk rise to the cruise speed, a falling crossing a fall to rest; the "
         "velocity stays collinear with the push and smooth."),
        ("hrcmap finds", text)], [fig])


#: Phase colours (codes of otg.PHASES: 0 stop, 1 rise, 2 cruise, 3 fall).
_PHASE_COLORS = ("#eeeeee", "#c6dbef", "#c7e9c0", "#fdd0a2")


def _j14_fig7_figure(t, F, v, phase, prm):
    """J14 Fig. 7's layout: normalised force and velocity overlaid, phases shaded."""
    from matplotlib.patches import Patch

    from ..sim import otg
    from ._figures import ReportFigure
    from ._maps import _matplotlib

    plt = _matplotlib()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5.2), sharex=True, constrained_layout=True,
                                 gridspec_kw={"height_ratios": [3, 1]})
    fmax = float(np.abs(F).max()) or 1.0
    Fn, Vn = F / fmax, v / prm.V0
    a1.plot(t, Fn, color="k", linewidth=1.0, label="F_h / max |F_h|")
    a1.plot(t, Vn, color="tab:blue", linewidth=1.4, label="V / V0")
    for sgn in (1, -1):
        a1.axhline(sgn * prm.f_th_up / fmax, color="tab:red", linestyle="--", linewidth=0.8,
                   label="±f_th / max |F_h|" if sgn > 0 else None)
    edges = np.flatnonzero(np.diff(phase)) + 1
    starts, ends = np.r_[0, edges], np.r_[edges, len(phase)]
    for s0, e0 in zip(starts, ends, strict=True):
        for ax in (a1, a2):
            ax.axvspan(t[s0], t[min(e0, len(t) - 1)], color=_PHASE_COLORS[phase[s0]],
                       linewidth=0, zorder=0)
    handles = a1.get_legend_handles_labels()[0] + [
        Patch(color=c, label=f"{k} {n}")
        for k, (c, n) in enumerate(zip(_PHASE_COLORS, otg.PHASES, strict=True))]
    a1.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    a1.set_ylabel("normalised")
    a1.set_ylim(-1.1, 1.1)
    a2.step(t, phase, where="post", color="k", linewidth=1.0)
    ticks = list(range(len(otg.PHASES)))
    a2.set_yticks(ticks, [f"{k} {n}" for k, n in enumerate(otg.PHASES)])
    a2.set_ylim(-0.5, len(otg.PHASES) - 0.5)
    a2.set_xlabel("t (s)")
    a2.set_ylabel("phase")
    a1.set_title("Fig. 7 — generated velocity against the force (normalised)", fontsize=10)
    data = {"t": np.asarray(t), "force_normalised": Fn, "velocity_normalised": Vn,
            "velocity": np.asarray(v), "phase": np.asarray(phase),
            "phase_labels": [f"{k} {n}" for k, n in enumerate(otg.PHASES)],
            "phase_bands": [(float(t[s0]), int(phase[s0])) for s0 in starts]}
    return ReportFigure("j14_fig7", "Fig. 7 — generated velocity against the force", "",
                        fig, data)


def _j14_tracking(size) -> list[Section]:
    from ..sim import penducobot as pb

    out = []
    for w in (1, 2):
        r = pb.simulate_push(weights=w, duration=size["duration"])
        t = r["t"]
        nl, li = r["nonlinear"], r["linear"]
        d = r["design"]
        paper = pb.lqr(*pb.PAPER_WEIGHTS[w], frame="paper")
        fig = timeseries_figure(t, [
            {"ylabel": "θ (rad)", "lines": [("θ_d", nl["theta_d"], {"color": "k",
                                                                     "linestyle": ":"}),
                                            ("θ nonlinear", nl["theta"]),
                                            ("θ linearised", li["theta"],
                                             {"linestyle": "--"})]},
            {"ylabel": "φ (rad)", "lines": [("φ_d", nl["phi_d"], {"color": "k",
                                                                   "linestyle": ":"}),
                                            ("φ nonlinear", nl["phi"]),
                                            ("φ linearised", li["phi"],
                                             {"linestyle": "--"})]},
            {"ylabel": "τ (N m)", "lines": [("τ nonlinear", nl["tau"])]},
        ], key=f"j14_fig{7 + w}", title=f"Fig. {7 + w} — tracking with LQR weighting {w}",
            caption=(f"Penducobot tracking the generated trajectory (feed-forward plus LQR "
                     f"feedback u = −K x, weighting {w}: Q = diag("
                     + ", ".join(f"{q:g}" for q in np.diagonal(d.Q)) + "), "
                     f"R = {d.R:g}, designed as the text states on (θ, φ, dθ/dt, dφ/dt) at θ0 = "
                     f"−45°, pendulum hanging): θ and φ against their references for the "
                     f"nonlinear plant and its linearisation, and the torque. g = {d.g:g} "
                     f"m/s², sine push as Fig. 7, {size['duration']:g} s."))
        m = nl["metrics"]
        text = (f"Peak |θ − θ_d| = {np.abs(nl['e_theta']).max():.3g} rad (linearised "
                f"{np.abs(li['e_theta']).max():.3g}), peak |φ − φ_d| = "
                f"{np.abs(nl['e_phi']).max():.3g} rad (linearised "
                f"{np.abs(li['e_phi']).max():.3g}), peak torque {np.abs(nl['tau']).max():.3g} "
                f"N m. Closed-loop eigenvalues of the design: slowest real part "
                f"{np.max(d.eigenvalues.real):.3g} 1/s. The paper's own computation (Q "
                f"applied in the wrong coordinates, docs/model.md §2) gives a slowest real part "
                f"of {np.max(paper.eigenvalues.real):.3g} 1/s and gains on (θ, dθ/dt, φ, "
                f"dφ/dt), as the paper prints them, {np.round(paper.K_as_printed, 1).tolist()} "
                f"against {np.round(d.K_as_printed, 1).tolist()}.")
        if "diverged" in m:
            text += f" Diverged: {bool(m['diverged'])}."
        out.append(Section(f"Fig. {7 + w}: tracking with weighting {w}", [
            ("The paper (Figs. 8–9)", "With the first weighting the controller balances the "
             "tracking of θ and φ; with the second it favours θ, which tracks closely while "
             "the pendulum swings more. Linearised and nonlinear responses are close."),
            ("hrcmap finds", text)], [fig]))
    return out


def _j14_chatter(size, out_dir: Path) -> Section:
    import xarray as xr

    from ..sim import otg
    from ._figures import ReportFigure
    from ._maps import map_figure

    dt = 1e-3
    _, F = otg.sine_force(duration=size["duration"], dt=dt)
    H, S = np.meshgrid(size["hysteresis"], size["noise"], indexing="ij")
    up = otg.OTGParams().f_th_up
    N = H.size
    prm = otg.OTGParams(f_th_up=np.full(N, up), f_th_down=up - H.ravel())
    res = otg.chatter(np.broadcast_to(F, (N,) + F.shape), dt, prm, noise_std=S.ravel(),
                      n_seeds=np.full(N, size["seeds"]))
    dims = ("hysteresis", "noise_std")
    ds = xr.Dataset({k: (dims, np.asarray(v).reshape(H.shape)) for k, v in res.items()},
                    coords={"hysteresis": size["hysteresis"], "noise_std": size["noise"]})
    ds["spurious_mean"].attrs.update(units="", description="mean spurious phase changes "
                                     "per run (beyond the clean push's)")
    ds["hysteresis"].attrs["units"] = "N"  # f_th_up - f_th_down
    ds["noise_std"].attrs["units"] = "N"
    ds.to_zarr(out_dir / "chatter.zarr", mode="w", consolidated=False)
    fig = map_figure(ds, "spurious_mean")
    caption = (f"Threshold–hysteresis–noise chatter map: mean number of spurious phase "
               f"changes of the trajectory generator over {size['seeds']} noise seeds, "
               f"against the hysteresis width f_th_up − f_th_down (f_th_up = {up:g} N) and "
               f"the standard deviation of white force noise; sine push as Fig. 7.")
    sp = ds["spurious_mean"].values
    quiet = [float(h) for h, row in zip(ds.hysteresis.values, sp, strict=True)
             if np.all(row == 0)]
    text = ("Without hysteresis any noise makes the automaton chatter near the threshold; "
            + (f"a band of {quiet[0]:g} N removes every spurious change up to "
               f"{ds.noise_std.values.max():g} N of noise." if quiet else
               "no band tried removes every spurious change at the largest noise."))
    rf = ReportFigure("j14_chatter", "Chatter map", caption, fig,
                      {"value": sp, "hysteresis": ds.hysteresis.values,
                       "noise_std": ds.noise_std.values})
    return Section("Beyond the paper: chatter against hysteresis and noise", [
        ("The paper", "A single threshold on the measured force (noise not discussed)."),
        ("hrcmap finds", text)], [rf])


def reproduce_jlassi2014(out: str | Path, quick: bool = False, formats=FORMATS,
                         progress: Callable[[str], None] | None = None) -> dict:
    """Reproduce J14's Fig. 7 (velocity from force, phases marked), Figs. 8–9 (tracking of
    θ and φ, linearised and nonlinear, for both LQR weightings) and a chatter map.

    **Arguments:** `out` (new or empty folder, or a previous reproduction of the same
    size), `quick` (shorter push, smaller chatter grid: :data:`JLASSI2014_SIZES`),
    `formats` (``"html"``, ``"pdf"``), `progress` (called with one line per step).

    **Returns:** as :func:`reproduce_zhao2023` (without ``runs``; the chatter map is
    stored as ``OUT/chatter.zarr``).
    """
    from .. import __version__

    formats = check_formats(formats)
    out = Path(out)
    size_name = "quick" if quick else "full"
    _check_out(out, "jlassi2014", size_name)
    out.mkdir(parents=True, exist_ok=True)
    (out / _MARKER).write_text(json.dumps({"paper": "jlassi2014", "size": size_name,
                                           "hrcmap": __version__}, indent=1))
    size = JLASSI2014_SIZES[size_name]
    if progress:
        progress("trajectory generator (Fig. 7)")
    sections = [_j14_fig7(size)]
    if progress:
        progress("penducobot tracking, weightings 1 and 2 (Figs. 8-9)")
    sections += _j14_tracking(size)
    if progress:
        progress("chatter map")
    sections.append(_j14_chatter(size, out))
    sections.insert(0, Section("Setting", [
        ("", "Jlassi, Tliba, Chitour 2014 (J14), Industrial Robot 41(1), reproduced with "
             "hrcmap's reading (docs/model.md §2): the event-controlled trajectory generator and "
             "the penducobot stabilised by LQR, m = 10 kg, μ = 2 kg, l = 4 m, L = 5 m, "
             "h = 0.5 m, f_O = f_A = 0.8 N m s/rad, thresholds 4.475 N, ε_r = 0.6 s, "
             "ε_f = 0.3 s, start θ = −45°, pendulum hanging. The push's amplitude and "
             "period and V0 are hrcmap's (the paper gives none)."
             + (" Reduced size (--quick)." if quick else ""))]))
    doc = Document("hrcmap reproduction: Jlassi et al. 2014, Figs. 7–9",
                   "An event-controlled online trajectory generator based on the human–robot "
                   "interaction force processing.",
                   [("paper", "Jlassi et al. 2014, Industrial Robot (J14)"),
                    ("hrcmap", __version__), ("size", size_name), ("output", str(out))],
                   sections)
    if progress:
        progress("writing the report")
    try:
        paths = write_document(doc, out, formats)
    finally:
        doc.close()
    return {**paths, "document": doc, "pdf_pages": len(pdf_plan(doc))}


PAPERS["jlassi2014"] = reproduce_jlassi2014
