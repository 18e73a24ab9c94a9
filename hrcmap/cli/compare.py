"""``hrcmap compare RUN_A RUN_B --out DIR``: where two runs on the same grid disagree on
stability, and how the exact boundary moved.

Writes, after every input has been checked (nothing is written on bad input):

- ``DIR/compare.png``: the grid coloured by agreement (both stable, both unstable, stable
  only in A, stable only in B) with each run's exact boundary, the level max Re λ = 0 of
  its spectral abscissa (sub-grid), and the mode regions;
- ``DIR/compare.csv``: one row per grid point where the verdicts differ (the swept
  parameters, both verdicts and both spectral abscissae);
- ``DIR/boundary.csv``: how the boundary moved: for each value of the first swept
  parameter, the crossings of the boundary along the second (one swept parameter: the
  crossings along it) in A and in B, and their shift B − A;
- ``DIR/summary.json``: the counts.

Runs on different grids (other swept parameters, sizes or values) are refused.
"""

from __future__ import annotations

import json
from pathlib import Path

import click
import numpy as np

from .._errors import InputError
from ._runpath import RunPath

__all__ = ["command", "compare_runs"]

_CLASSES = ("both stable", "both unstable", "stable only in A", "stable only in B")
_COLORS = ("#cfe8cf", "#d9d9d9", "#4daf4a", "#377eb8")


def _same_grid(ds_a, ds_b, name_a, name_b) -> None:
    da, db = list(ds_a.dims), list(ds_b.dims)
    if da != db:
        raise InputError("RUN_B", f"{name_b} sweeps ({', '.join(db)}) but {name_a} sweeps "
                                  f"({', '.join(da)}); compare runs on the same grid")
    for d in da:
        a, b = np.asarray(ds_a[d].values, float), np.asarray(ds_b[d].values, float)
        if a.shape != b.shape:
            raise InputError("RUN_B", f"{name_b} has {len(b)} values of {d}, {name_a} "
                                      f"{len(a)}; compare runs on the same grid")
        if not np.allclose(a, b, rtol=1e-12, atol=1e-12):
            k = int(np.argmax(~np.isclose(a, b, rtol=1e-12, atol=1e-12)))
            raise InputError("RUN_B", f"{name_b}'s grid of {d} differs from {name_a}'s "
                                      f"(value {k}: {b[k]:.6g} against {a[k]:.6g}); compare "
                                      "runs on the same grid")


def _need(ds, name, field):
    for v in ("stable", "spectral_abscissa"):
        if v not in ds.data_vars:
            raise InputError(field, f"{name} has no '{v}' (a '{ds.attrs.get('kind', '?')}' "
                                    "run); compare runs of the coupled model")


def _boundary_rows(ds_a, ds_b, dims):
    from ..reports._maps import zero_crossings

    rows = []
    sa_a = ds_a["spectral_abscissa"]
    sa_b = ds_b["spectral_abscissa"]
    if len(dims) == 1:
        (x,) = dims
        X = ds_a[x].values
        ca = zero_crossings(X, sa_a.values)
        cb = zero_crossings(X, sa_b.values)
        for k in range(max(len(ca), len(cb))):
            a = ca[k] if k < len(ca) else np.nan
            b = cb[k] if k < len(cb) else np.nan
            rows.append({"crossing": k, f"{x}_A": a, f"{x}_B": b, "shift": b - a})
        return rows
    x, y = dims[:2]
    Y = ds_a[y].values
    for i, xv in enumerate(ds_a[x].values):
        ca = zero_crossings(Y, sa_a.isel({x: i}).values)
        cb = zero_crossings(Y, sa_b.isel({x: i}).values)
        for k in range(max(len(ca), len(cb))):
            a = ca[k] if k < len(ca) else np.nan
            b = cb[k] if k < len(cb) else np.nan
            rows.append({x: float(xv), "crossing": k, f"{y}_A": a, f"{y}_B": b,
                         "shift": b - a})
    return rows


def _figure(ds_a, ds_b, dims, label_a, label_b):
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from ..reports import _maps

    plt = _maps._matplotlib()
    sa, sb = (np.asarray(d["stable"].values, bool) for d in (ds_a, ds_b))
    if len(dims) == 1:
        (x,) = dims
        fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
        X = ds_a[x].values
        ax.plot(X, ds_a["spectral_abscissa"].values, color="k", label=f"A: {label_a}")
        ax.plot(X, ds_b["spectral_abscissa"].values, color="tab:blue", linestyle="--",
                label=f"B: {label_b}")
        ax.axhline(0.0, color="0.5", linewidth=0.8)
        ax.fill_between(X, 0, 1, where=sa != sb, transform=ax.get_xaxis_transform(),
                        color="#f4a259", alpha=0.5, step="mid", label="verdicts differ")
        _maps.set_axes(ax, ds_a, x)
        ax.set_ylabel("max Re λ (1/s)")
        ax.legend(fontsize=7.5)
        return fig
    x, y = dims[:2]
    cls = np.where(sa & sb, 0, np.where(~sa & ~sb, 1, np.where(sa, 2, 3)))
    grid = ds_a[["stable"]].assign(cls=(ds_a["stable"].dims, cls))
    cls2 = np.asarray(grid["cls"].transpose(y, x).values, float)
    fig, ax = plt.subplots(figsize=(7, 5.6), constrained_layout=True)
    X, Y = ds_a[x].values, ds_a[y].values
    mesh = ax.pcolormesh(X, Y, cls2, shading="nearest", cmap=ListedColormap(_COLORS),
                         norm=BoundaryNorm([-0.5, 0.5, 1.5, 2.5, 3.5], 4))
    mesh.set_gid("values")
    handles = [Patch(facecolor=c, edgecolor="0.5", label=n)
               for c, n, k in zip(_COLORS, _CLASSES, range(4), strict=True) if np.any(cls2 == k)]
    for ds, color, style, lab, gid in ((ds_a, "k", "-", label_a, "boundary_A"),
                                       (ds_b, "tab:blue", "--", label_b, "boundary_B")):
        Z = np.asarray(ds["spectral_abscissa"].transpose(y, x).values, float)
        cs = _maps._contour(ax, X, Y, Z, 0.0, gid, colors=color, linestyles=style,
                            linewidths=1.6)
        if cs is not None:
            handles.append(Line2D([], [], color=color, linestyle=style,
                                  label=f"exact boundary of {lab}"))
    _maps.mode_overlay(ax, ds_a, x, y, handles)
    _maps.set_axes(ax, ds_a, x, y)
    _maps.legend_below(ax, handles)
    ax.set_title(f"Stability: A = {label_a} against B = {label_b}", fontsize=10)
    return fig


def compare_runs(run_a, run_b, out) -> dict:
    """Compare the exact stability of two runs on the same grid (module docstring).

    **Arguments:** `run_a`, `run_b`: complete coupled-model runs (:meth:`hrcmap.sweeps.Run.open`)
    on the same grid; `out`: the output folder (created; files in it replaced atomically).

    **Returns:** the summary dict (``points``, ``differ``, ``stable_only_a``,
    ``stable_only_b``, ``max_shift``, ``files``).

    **Raises:** :class:`InputError` before anything is written: a missing or incomplete
    run, runs on different grids, runs without a stability verdict, a bad `out`.
    """
    import pandas as pd

    from .._io import atomic_path, check_output_dir, write_text_atomic
    from ..reports._maps import _matplotlib
    from ..sweeps import Run

    def opened(run, field):  # Run.open names RUN_DIR; here the argument is RUN_A or RUN_B
        try:
            return Run.open(run)
        except InputError as exc:
            raise InputError(field, exc.message) from None

    ra = opened(run_a, "RUN_A")
    rb = opened(run_b, "RUN_B")
    name_a, name_b = str(run_a), str(run_b)
    ds_a, ds_b = ra.dataset(), rb.dataset()
    _need(ds_a, name_a, "RUN_A")
    _need(ds_b, name_b, "RUN_B")
    _same_grid(ds_a, ds_b, name_a, name_b)
    out = check_output_dir(Path(out))
    keep = [v for v in ("stable", "spectral_abscissa", "mode", "det_S") if v in ds_a and v in ds_b]
    ds_a, ds_b = ds_a[keep].load(), ds_b[keep].load()
    # The swept plane: dimensions of size > 1 (others squeezed; more than two refused).
    one = [d for d in ds_a.dims if ds_a.sizes[d] == 1]
    ds_a, ds_b = ds_a.squeeze(one), ds_b.squeeze(one)
    dims = [d for d in ds_a.dims if ds_a.sizes[d] > 1]
    if not 1 <= len(dims) <= 2:
        raise InputError("RUN_A", f"{name_a} sweeps {len(dims)} parameters of size > 1; "
                                  "compare runs over one or two")
    sa, sb = (np.asarray(d["stable"].values, bool) for d in (ds_a, ds_b))
    differ = sa != sb
    table = pd.DataFrame({d: np.broadcast_to(
        ds_a[d].values.reshape([-1 if e == d else 1 for e in dims]), sa.shape)[differ]
        for d in dims})
    table["stable_A"] = sa[differ]
    table["stable_B"] = sb[differ]
    table["spectral_abscissa_A"] = np.asarray(ds_a["spectral_abscissa"].values)[differ]
    table["spectral_abscissa_B"] = np.asarray(ds_b["spectral_abscissa"].values)[differ]
    moved = pd.DataFrame(_boundary_rows(ds_a, ds_b, dims))
    shifts = moved["shift"].to_numpy(float) if len(moved) else np.array([])
    fin = shifts[np.isfinite(shifts)]
    # A run's folder name (a URL's last part too) labels its map.
    label_a, label_b = (Path(str(run_a)).name or name_a), (Path(str(run_b)).name or name_b)
    fig = _figure(ds_a, ds_b, dims, label_a, label_b)
    out.mkdir(parents=True, exist_ok=True)
    files = {"map": out / "compare.png", "table": out / "compare.csv",
             "boundary": out / "boundary.csv", "summary": out / "summary.json"}
    try:
        with atomic_path(files["map"]) as tmp:
            fig.savefig(tmp, dpi=120, format="png")
    finally:
        _matplotlib().close(fig)
    with atomic_path(files["table"]) as tmp:
        table.to_csv(tmp, index=False)
    with atomic_path(files["boundary"]) as tmp:
        moved.to_csv(tmp, index=False)
    summary = {"run_a": name_a, "run_b": name_b, "dims": dims, "points": int(sa.size),
               "differ": int(differ.sum()), "stable_only_a": int((sa & ~sb).sum()),
               "stable_only_b": int((sb & ~sa).sum()),
               "max_shift": float(np.abs(fin).max()) if fin.size else None,
               "files": {k: str(v) for k, v in files.items()}}
    write_text_atomic(files["summary"], json.dumps(summary, indent=1))
    return summary


@click.command("compare")
@click.argument("run_a", type=RunPath())
@click.argument("run_b", type=RunPath())
@click.option("--out", required=True, type=click.Path(path_type=Path),
              help="folder for compare.png, compare.csv, boundary.csv, summary.json")
def command(run_a, run_b, out):
    """Where RUN_A and RUN_B (same grid) disagree on exact stability, and how the
    boundary moved: a map and tables in --out."""
    from ..reports._maps import axis_label

    s = compare_runs(run_a, run_b, out)
    pct = s["differ"] / s["points"] if s["points"] else 0.0
    moved = ""
    if s["max_shift"] is not None:
        along = s["dims"][-1]
        from ..sweeps import Run

        unit = axis_label(Run.open(run_a).dataset(), along)
        moved = f"; the boundary moved by up to {s['max_shift']:.3g} along {unit}"
    click.echo(f"{s['differ']} of {s['points']} points differ ({pct:.1%}): "
               f"{s['stable_only_a']} stable only in A, {s['stable_only_b']} only in B"
               f"{moved}; wrote {Path(out) / 'compare.png'}, compare.csv, boundary.csv")
