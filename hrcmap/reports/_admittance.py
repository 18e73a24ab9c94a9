"""Report section of an ``admittance`` run: what the force-sensor filter does to coupled
stability (a map over M_d x tau_f per hand stiffness), and the check that without the
filter the loop is the coupled kind's under M_d = 1/K_Rf, K_d = K_Rp/K_Rf, D_d = K_Rd/K_Rf
(docs/model.md §7.2)."""

from __future__ import annotations

import numpy as np

__all__ = ["admittance_sections", "coupled_mapping_check"]


def coupled_mapping_check(run) -> tuple[int, int, float]:
    """Recompute the run's points without a filter (tau_f = 0) with the coupled kind.

    **Arguments:** `run`: an opened admittance :class:`hrcmap.sweeps.Run`.

    **Returns:** ``(points compared, verdicts that agree, largest |Δ spectral abscissa|)``;
    ``(0, 0, nan)`` where the run has no point with tau_f = 0.
    """
    from ..analysis import analyze
    from ..kinds import KINDS
    from ..sim import CoupledParams

    ds = run.dataset()
    dims = list(ds.dims)
    grids = np.meshgrid(*[ds[d].values for d in dims], indexing="ij")
    values = run.point_values({d: g.ravel() for d, g in zip(dims, grids, strict=True)})
    sel = values["tau_f"] == 0
    if not sel.any():
        return 0, 0, float("nan")
    v = {k: np.asarray(a)[sel] for k, a in values.items()}
    K_Rf = 1.0 / v["M_d"]
    coupled = analyze(CoupledParams.create(
        K_Rp=v["K_d"] * K_Rf, K_Rf=K_Rf, K_Rd=v["D_d"] * K_Rf, x_Rr=v["x_Rr"],
        **{k: v[k] for k in ("K_Hp", "K_Hd", "K_Hf", "K_HR", "x_Hr")}))
    mine = KINDS["admittance"].evaluate({k: v[k] for k in dims}, run.cfg)
    agree = int(np.sum(mine["stable"] == coupled["stable"]))
    diff = float(np.nanmax(np.abs(mine["spectral_abscissa"] - coupled["spectral_abscissa"])))
    return int(sel.sum()), agree, diff


def admittance_sections(run, ds) -> list:
    """The admittance section: maps of the exact verdict over (M_d, tau_f), one per value of
    any other swept parameter (e.g. two hand stiffnesses), the smallest stable virtual mass
    per filter constant, and the no-filter check against the coupled kind."""
    from ._document import Section, Table
    from ._figures import ReportFigure, _matplotlib

    if not {"M_d", "tau_f"} <= set(ds.dims):
        return []
    plt = _matplotlib()
    others = [d for d in ds.dims if d not in ("M_d", "tau_f")]
    slices = [{}] if not others else [{others[0]: x} for x in ds[others[0]].values]
    figs, rows = [], []
    for sl in slices:
        sub = ds.sel(sl) if sl else ds
        for d in others[1:]:
            sub = sub.isel({d: 0})
        st = np.asarray(sub["stable"].transpose("tau_f", "M_d").values, dtype=bool)
        M, tau = sub["M_d"].values, sub["tau_f"].values
        fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
        ax.pcolormesh(M, tau, st.astype(float), shading="nearest", cmap="RdYlGn", vmin=0,
                      vmax=1)
        ax.set_xscale("log")
        ax.set_xlabel("virtual mass M_d (kg)")
        ax.set_ylabel("filter time constant τ_f (s)")
        label = ", ".join(f"{k} = {float(v):g}" for k, v in sl.items()) or "as configured"
        ax.set_title(f"Exact verdict (green stable, red unstable), {label}", fontsize=9)
        for j in np.unique(np.linspace(0, tau.size - 1, min(tau.size, 6)).round().astype(int)):
            t, ok = tau[j], M[st[j]]
            rows.append([label, f"{t:g}", f"{ok.min():.3g}" if ok.size else "none stable"])
        figs.append(ReportFigure(
            f"admittance_map_{len(figs)}", f"Stability over M_d × τ_f ({label})",
            f"Exact verdict of the admittance loop with the hand ({label}) over the virtual "
            f"mass M_d ({M.size} values, log axis) and the force filter's time constant τ_f "
            f"({tau.size} values; τ_f = 0: no filter). A filter delays the force the virtual "
            "mass reacts to; against a stiff hand a light virtual mass then loses stability.",
            fig, {"stable": st, "M_d": M, "tau_f": tau}))
    n, agree, diff = coupled_mapping_check(run)
    text = ("Without the filter the admittance loop is the coupled model's impedance law "
            "with K_Rf = 1/M_d, K_Rp = K_d/M_d, K_Rd = D_d/M_d (Z23 eq. 2 times M_d). "
            + (f"Recomputed with the coupled kind at the run's {n} points with τ_f = 0: "
               f"{agree} of {n} verdicts agree; the spectral abscissae differ by at most "
               f"{diff:.2g} 1/s." if n else "The run has no point with τ_f = 0 to check it."))
    table = Table("Smallest stable virtual mass", ["slice", "τ_f (s)", "smallest stable M_d (kg)"],
                  rows, "At six of the swept filter time constants, over the swept virtual "
                  "masses.")
    return [Section("Force filter and coupled stability", [("", text)], figs, [table])]
