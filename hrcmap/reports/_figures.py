"""Report figures: each function draws one matplotlib figure and returns it together with
the arrays it plotted, so that tests (and readers) can check a figure by its data.

Every figure is a :class:`ReportFigure`: a key, a title, a caption that says what is shown
and with which parameters, the matplotlib ``Figure`` (constrained layout, so the PDF writer
can re-flow it onto a page) and ``data``, a dict of the plotted arrays. Contour artists
carry a ``gid`` (``exact_boundary``, ``criterion_boundary``, ``certified_boundary``,
``mode_boundaries``) so that their paths can be found and compared with the dataset.
"""

from __future__ import annotations

import dataclasses
import io
import math
import tomllib
from typing import Any

import numpy as np

from . import _maps
from ._maps import _matplotlib, map_data

__all__ = [
    "ReportFigure",
    "plane",
    "run_fixed_values",
    "stability_figure",
    "force_figure",
    "variable_figure",
    "certified_figure",
    "theta_figure",
    "timeseries_figure",
    "bar_figure",
    "MODE_LABELS",
]

MODE_LABELS = {1: "I", 2: "II", 3: "III", 4: "IV"}

#: Colours of the classes of ``boundary`` (0 stable, 1 unstable and the criterion agrees,
#: 2 unstable although the paper's criterion says stable).
_CLASS_COLORS = ("#cfe8cf", "#d9d9d9", "#f4a259")
_CLASS_NAMES = ("exactly stable", "unstable, criterion agrees (det S <= 0)",
                "unstable, paper criterion says stable (det S > 0)")


@dataclasses.dataclass
class ReportFigure:
    """One figure of a report.

    **Fields:** ``key`` (an identifier, unique in a document), ``title``, ``caption`` (what
    is shown, with which parameters), ``figure`` (a matplotlib Figure) and ``data`` (the
    arrays plotted, by name).
    """

    key: str
    title: str
    caption: str
    figure: Any
    data: dict = dataclasses.field(default_factory=dict)
    _png: bytes | None = dataclasses.field(default=None, repr=False)

    def png(self, dpi: int = 110) -> bytes:
        """The figure as PNG bytes (rendered once, then cached)."""
        if self._png is None:
            buf = io.BytesIO()
            self.figure.savefig(buf, format="png", dpi=dpi)
            self._png = buf.getvalue()
        return self._png

    def close(self) -> None:
        """Release the matplotlib figure (the cached PNG stays)."""
        _matplotlib().close(self.figure)


# ----------------------------------------------------------------------------- helpers


def run_fixed_values(ds) -> dict[str, Any]:
    """The ``[model]`` values of the run's stored config (empty if there is none)."""
    from ..sweeps._config import resolve_numbers  # "pi/2" in [model] is a number

    text = ds.attrs.get("config_toml", "")
    try:
        return dict(resolve_numbers(tomllib.loads(text)).get("model", {})) if text else {}
    except tomllib.TOMLDecodeError:
        return {}


def _fmt(v) -> str:
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.4g}"
    return str(v)


def plane(ds, max_dims: int = 2):
    """Reduce a run to at most `max_dims` swept dimensions.

    Size-1 dimensions are squeezed; further dimensions beyond the first `max_dims` are
    fixed at their middle index. **Returns:** ``(dataset, dims, fixed)`` where ``fixed``
    says which values were held (``"K_Hd = 50"``), for captions.
    """
    dims = [d for d in ds.dims if ds.sizes[d] > 1]
    one = [d for d in ds.dims if ds.sizes[d] == 1]
    fixed = [f"{d} = {_fmt(ds[d].values[0])}" for d in one if d in ds.coords]
    ds = ds.isel({d: 0 for d in one})
    keep, extra = dims[:max_dims], dims[max_dims:]
    for d in extra:
        i = ds.sizes[d] // 2
        fixed.append(f"{d} = {_fmt(ds[d].values[i])} (middle of its sweep)")
    ds = ds.isel({d: ds.sizes[d] // 2 for d in extra})
    return ds, keep, fixed


def _grid(ds, var, x, y):
    """`var` as a float array of shape (len(y), len(x)) for pcolormesh/contour."""
    v = np.asarray(ds[var].transpose(y, x).values)
    return v.astype(float)


def _params_text(ds, fixed_extra=()) -> str:
    model = run_fixed_values(ds)
    parts = [f"{k} = {_fmt(v)}" for k, v in model.items() if k not in ds.dims]
    parts += list(fixed_extra)
    return ", ".join(parts) if parts else "registry defaults"


def _contour(ax, X, Y, Z, gid, **kw):
    """Level-0.5 contour of a 0/1 field with a gid; None when the field is constant."""
    return _maps._contour(ax, X, Y, Z, 0.5, gid, **kw)


_eps_of = _maps._eps_of
_edges = _maps.cell_edges
_vertices = _maps._vertices


def _mode_overlay(ax, ds, x, y, handles, plt=None):
    """Mode regions (:func:`hrcmap.reports._maps.mode_overlay`)."""
    return _maps.mode_overlay(ax, ds, x, y, handles)


def _boundary_overlays(ax, ds, x, y, handles, plt=None, certified=True):
    """The exact, criterion and certified boundaries
    (:func:`hrcmap.reports._maps.boundary_overlays`); ``data`` gets each field (shape
    (ny, nx)) and its contour's vertices (``exact_vertices``, ...)."""
    return _maps.boundary_overlays(ax, ds, x, y, handles, certified=certified)


def _finish_plane(ax, ds, x, y, handles, plt=None, modes: bool = True) -> dict:
    """Axis labels with units, log scales, limits at the cell edges and the legend
    (`handles`) below a map over (x, y); with `modes`, first the mode regions."""
    data = _maps.mode_overlay(ax, ds, x, y, handles) if modes else {}
    _maps.set_axes(ax, ds, x, y)
    _maps.legend_below(ax, handles)
    return data


# ----------------------------------------------------------------------------- maps


#: Said wherever a report shows the paper's criterion: it is not the paper's literal sign.
EQ26_CONVENTION = ("Z23 eq. 26 (and θ_c of eq. 27) is shown in hrcmap's sign convention, "
                   "F = −K_HR (x_R + x_H), i.e. with the paper's K_HR read as −K_HR "
                   "(docs/model.md §1.3).")


def stability_figure(ds, key: str = "stability_map", title: str | None = None,
                     caption_prefix: str = "") -> ReportFigure:
    """Stability map: exact verdict by boundary class, with the exact boundary, the paper's
    criterion boundary, the mode regions and (when present) the certified region.

    Two swept dimensions give a map; one gives the spectral abscissa against the swept
    parameter with the classes shaded (further dimensions are held at their middle).

    **Arguments:**

    - `ds`: a run's dataset (loaded) with ``stable``, ``criterion_stable``, ``boundary``,
      ``spectral_abscissa`` and ``mode`` (``certified`` drawn when present).
    - `key`: the figure's identifier in a document; `title`: its title (a default when
      None); `caption_prefix`: text put before the generated caption.

    **Returns:** a :class:`ReportFigure` whose ``data``
    holds the plotted ``stable``, ``criterion_stable``, ``boundary`` (and ``certified``)
    arrays, ``x``/``y`` coordinates and ``flutter_fraction``.
    """
    plt = _matplotlib()
    ds, dims, fixed = plane(ds)
    title = title or "Stability map"
    params = _params_text(ds, fixed)
    if len(dims) == 2:
        x, y = dims
        fig, ax = plt.subplots(figsize=(7, 5.6), constrained_layout=True)
        b = _grid(ds, "boundary", x, y)
        handles: list = []
        legend = _maps._discrete(ax, ds, "boundary", b, ds[x].values, ds[y].values, handles)
        data = _boundary_overlays(ax, ds, x, y, handles)
        data.update(_finish_plane(ax, ds, x, y, handles))
        data.update(x=ds[x].values, y=ds[y].values, boundary=b, legend=legend["legend"],
                    stable=_grid(ds, "stable", x, y),
                    criterion_stable=_grid(ds, "criterion_stable", x, y))
        shape = f"{ds.sizes[x]} × {ds.sizes[y]} grid over ({x}, {y})"
    elif len(dims) == 1:
        (x,) = dims
        fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
        X = ds[x].values
        sa = np.asarray(ds["spectral_abscissa"].values, dtype=float)
        b = np.asarray(ds["boundary"].values, dtype=float)
        ax.plot(X, sa, color="k", label="max Re λ (exact)")
        ax.axhline(0, color="0.5", linewidth=0.8)
        for cls in (0, 1, 2):
            ax.fill_between(X, 0, 1, where=b == cls, transform=ax.get_xaxis_transform(),
                            color=_CLASS_COLORS[cls], alpha=0.7, label=_CLASS_NAMES[cls],
                            step="mid")
        data = {"x": X, "spectral_abscissa": sa, "boundary": b,
                "stable": np.asarray(ds["stable"].values, dtype=float),
                "criterion_stable": np.asarray(ds["criterion_stable"].values, dtype=float)}
        # Sub-grid: where max Re λ and det S cross 0 (linear interpolation).
        for name, field, color, style, label in (
                ("stable", "spectral_abscissa", "k", "-", "exact boundary (max Re λ = 0)"),
                ("criterion_stable", "det_S", "tab:red", "--",
                 "paper criterion boundary (det S = 0)")):
            edges = (_maps.zero_crossings(X, np.asarray(ds[field].values, dtype=float))
                     if field in ds else _crossings(X, data[name]))
            data[f"{name}_edges"] = edges
            for i, e in enumerate(edges):
                ax.axvline(e, color=color, linestyle=style, label=label if i == 0 else None)
        _maps.set_axes(ax, ds, x)
        ax.set_ylabel("max Re λ (1/s)")
        ax.legend(fontsize=7.5, loc="best")
        shape = f"{ds.sizes[x]} values of {x}"
    else:
        raise ValueError("a stability figure needs one or two swept dimensions")
    flutter = float(np.mean(np.asarray(ds["boundary"].values) == 2))
    data["flutter_fraction"] = flutter
    ax.set_title(title, fontsize=10)
    caption = (f"{caption_prefix}Exact stability (every eigenvalue of A in the open left "
               f"half-plane, Routh–Hurwitz) on a {shape}; colour gives the class "
               f"(stable; unstable with det S ≤ 0, where the criterion agrees; unstable "
               f"with det S > 0). Solid black: exact boundary; dashed red: the paper's "
               f"criterion det S = 0 (Z23 eq. 26); orange cells ({flutter:.1%} of the grid) "
               f"are where the criterion says stable and the exact test does not."
               + (" Dash-dotted blue: boundary of the LMI-certified region."
                  if "certified" in ds else "")
               + f" {EQ26_CONVENTION} Parameters: {params}.")
    return ReportFigure(key, title, caption, fig, data)


def _crossings(X, v):
    """Midpoints between grid values where a 0/1 array changes."""
    v = np.asarray(v) > 0.5
    idx = np.nonzero(np.diff(v.astype(int)) != 0)[0]
    return (np.asarray(X)[idx] + np.asarray(X)[idx + 1]) / 2


def force_figure(ds, variable: str = "force_eq", key: str = "force_map",
                 title: str | None = None, caption_prefix: str = "") -> ReportFigure:
    """Map of an interaction force magnitude (default |F_eq|) with the exact and criterion
    boundaries.

    **Arguments:**

    - `ds`: a run's dataset (loaded).
    - `variable`: ``force_eq``, ``force_peak`` or ``force_final`` (its magnitude is drawn).
    - `key`: the figure's identifier in a document; `title`: its title (a default when
      None); `caption_prefix`: text put before the generated caption.

    **Returns:** a :class:`ReportFigure`; ``data["value"]`` is the plotted |force| (NaN
    where none, shape (len(y), len(x)) for maps).
    """
    plt = _matplotlib()
    ds, dims, fixed = plane(ds)
    name = {"force_eq": "|F_eq|", "force_peak": "peak |F|",
            "force_final": "|F(T)|"}.get(variable, variable)
    title = title or f"Interaction force {name}"
    params = _params_text(ds, fixed)
    if len(dims) == 2:
        x, y = dims
        fig, data = map_data(ds, variable)
        ax = fig.axes[0]
        data["value"] = np.abs(data["value"])
        vmin, vmax = data["clip"]
        data["vmin"], data["vmax"] = vmin, vmax
        where = f"a {ds.sizes[x]} × {ds.sizes[y]} grid over ({x}, {y})"
        clip = (f" Log colour scale from {vmin:.3g} N to {vmax:.3g} N (the 1st and 99th "
                f"percentiles; smaller forces, zero included, take the lowest colour, larger "
                f"ones the highest).")
        if "diverged" in data["masks"]:
            clip += (f" Magenta: diverged in the simulation "
                     f"({int(data['masks']['diverged'].sum())} points).")
    else:
        (x,) = dims
        fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
        v = np.abs(np.asarray(ds[variable].values, dtype=float))
        ax.plot(ds[x].values, v, color="tab:blue")
        _maps.set_axes(ax, ds, x)
        if variable == "force_peak" or np.nanmax(v, initial=0) > 100 * max(
                np.nanmedian(v[v > 0]) if (v > 0).any() else 1.0, 1e-12):
            ax.set_yscale("log")
        ax.set_ylabel(f"{name} (N)")
        data = {"x": ds[x].values, "value": v}
        where = f"{ds.sizes[x]} values of {x}"
        clip = ""
    ax.set_title(title, fontsize=10)
    blank = (" Grey where there is no stable equilibrium." if variable == "force_eq"
             else "")
    caption = (f"{caption_prefix}{name}: {ds[variable].attrs.get('description', variable)}, "
               f"on {where}.{blank}{clip} Parameters: {params}.")
    return ReportFigure(key, title, caption, fig, data)


def variable_figure(ds, variable: str, key: str | None = None,
                    caption_prefix: str = "") -> ReportFigure:
    """Any stored variable drawn by :func:`hrcmap.reports.map_figure` (boundaries and mode
    regions overlaid).

    **Arguments:** `ds`: a run's dataset; `variable`: the variable to draw; `key`: the
    figure's identifier (default ``map_<variable>``); `caption_prefix`: text put before
    the generated caption. **Returns:** a :class:`ReportFigure`; ``data["value"]`` is the
    variable's values on the plotted plane.
    """
    ds, dims, fixed = plane(ds)
    fig, data = map_data(ds, variable)
    da = ds[variable]
    desc = da.attrs.get("description", variable)
    units = _maps.unit_text(da.attrs.get("units", ""))
    title = f"{variable}" + (f" ({units})" if units else "")
    scale = ""
    if data.get("norm") == "diverging":
        scale = " Diverging colours centred at 0: red unstable, blue stable."
    elif data.get("norm") == "log" and data.get("clip"):
        scale = (f" Log colour scale from {data['clip'][0]:.3g} to {data['clip'][1]:.3g} "
                 f"(1st and 99th percentiles).")
    if "never settled" in data.get("masks", {}):
        scale += (f" Dark grey: never settled (not by {_maps.NEVER_SETTLED_FRACTION:.0%} of "
                  f"the run, or unstable without diverging) "
                  f"({int(data['masks']['never settled'].sum())} points).")
    if "diverged" in data.get("masks", {}):
        scale += f" Magenta: diverged ({int(data['masks']['diverged'].sum())} points)."
    caption = (f"{caption_prefix}{variable}: {desc}; over "
               + " × ".join(f"{d} ({ds.sizes[d]} values)" for d in dims)
               + "." + scale + " Solid black: exact stability boundary (max Re λ = 0); "
               "dashed red: paper criterion (det S = 0)."
               + f" Parameters: {_params_text(ds, fixed)}.")
    data["value"] = np.asarray(da.values)
    return ReportFigure(key or f"map_{variable}", title, caption, fig, data)


def certified_figure(ds, key: str = "certified_map") -> ReportFigure:
    """Where the exact test, the paper's criterion and the LMI certificate agree: classes
    certified / stable-not-certified / unstable, with the boundaries. Needs ``certified``
    in `ds`; ``decay_rate`` is summarised in the caption when present.

    **Arguments:** `ds`: a run's dataset with ``certified`` and ``stable``; `key`: the
    figure's identifier. **Returns:** a :class:`ReportFigure`; ``data["classes"]`` is 0
    certified, 1 stable not certified, 2 unstable; ``data["certified_not_stable"]`` counts
    certified points that are exactly unstable (must be 0).
    """
    plt = _matplotlib()
    ds, dims, fixed = plane(ds)
    cert = np.asarray(ds["certified"].values, dtype=bool)
    stable = np.asarray(ds["stable"].values, dtype=bool)
    cls = np.where(cert, 0, np.where(stable, 1, 2)).astype(float)
    colors = ("#9ecae1", "#cfe8cf", "#d9d9d9")
    names = ("certified (LMI)", "exactly stable, not certified", "unstable")
    from matplotlib.colors import BoundaryNorm, ListedColormap

    if len(dims) == 2:
        x, y = dims
        fig, ax = plt.subplots(figsize=(7, 5.2), constrained_layout=True)
        c2 = np.asarray(ds["certified"].transpose(y, x).values, dtype=bool)
        s2 = np.asarray(ds["stable"].transpose(y, x).values, dtype=bool)
        grid = np.where(c2, 0, np.where(s2, 1, 2)).astype(float)
        ax.pcolormesh(ds[x].values, ds[y].values, grid, shading="auto",
                      cmap=ListedColormap(colors), norm=BoundaryNorm([-0.5, 0.5, 1.5, 2.5], 3))
        handles = [plt.Rectangle((0, 0), 1, 1, color=c, label=n)
                   for c, n in zip(colors, names, strict=True)]
        data = _boundary_overlays(ax, ds, x, y, handles, plt)
        _finish_plane(ax, ds, x, y, handles, plt, modes=False)
        data["classes"] = grid
    else:
        (x,) = dims
        fig, ax = plt.subplots(figsize=(7, 3.5), constrained_layout=True)
        X = ds[x].values
        for k in range(3):
            ax.fill_between(X, 0, 1, where=cls == k, color=colors[k], label=names[k],
                            step="mid")
        ax.set_xlabel(x)
        ax.set_yticks([])
        ax.legend(fontsize=7.5)
        data = {"classes": cls, "x": X}
    bad = int(np.sum(cert & ~stable))
    extra = ""
    if "decay_rate" in ds:
        dr = np.asarray(ds["decay_rate"].values, dtype=float)
        if np.isfinite(dr).any():
            extra = (f" Certified decay rates range from {np.nanmin(dr):.3g} to "
                     f"{np.nanmax(dr):.3g} 1/s.")
    caption = (f"LMI certificates per point: {cert.mean():.1%} of the grid is certified, "
               f"{stable.mean():.1%} exactly stable; {bad} certified point(s) are exactly "
               f"unstable (must be 0).{extra} Parameters: {_params_text(ds, fixed)}.")
    data.update(certified_not_stable=bad)
    ax.set_title("Certified region", fontsize=10)
    return ReportFigure(key, "Certified region", caption, fig, data)


def theta_figure(ds, key: str = "theta_sweep", title: str | None = None,
                 theta_c: float | None = None, certified_interval=None,
                 caption_prefix: str = "") -> ReportFigure:
    """Equilibrium force |F_eq| and positions x_R,eq, x_H,eq against θ_mod (Z23 Fig. 5),
    with the mode bands, the paper's critical angle θ_c and the exact stability limit.

    **Arguments:**

    - `ds`: a run's dataset swept over θ_mod (one dimension of size > 1).
    - `theta_c`: the paper's critical angle (eq. 27) to mark, or None.
    - `certified_interval`: a certified ``(lo, hi)`` θ interval to shade, or None.
    - `key`: the figure's identifier in a document; `title`: its title (a default when
      None); `caption_prefix`: text put before the generated caption.

    **Returns:** a :class:`ReportFigure`; ``data`` holds ``theta``, ``force`` (|F_eq|),
    ``x_R``, ``x_H``, ``theta_c`` and ``theta_exact`` (the exact boundary crossings).
    """
    plt = _matplotlib()
    ds, dims, fixed = plane(ds, max_dims=1)
    (x,) = dims
    th = np.asarray(ds[x].values, dtype=float)
    F = np.abs(np.asarray(ds["force_eq"].values, dtype=float))
    xR = np.asarray(ds["x_R_eq"].values, dtype=float)
    xH = np.asarray(ds["x_H_eq"].values, dtype=float)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, constrained_layout=True)
    a1.plot(th, F, color="tab:blue", label="|F_eq|")
    a1.set_ylabel("|F_eq| (N)")
    a2.plot(th, xR, color="tab:green", label="x_R,eq")
    a2.plot(th, xH, color="tab:purple", linestyle="--", label="x_H,eq")
    a2.set_ylabel("equilibrium position (m)")
    a2.set_xlabel(f"{x} (rad)")
    # Sub-grid: where max Re λ crosses 0 (the 0/1 verdict only gives the cell).
    exact = (_maps.zero_crossings(th, np.asarray(ds["spectral_abscissa"].values, dtype=float))
             if "spectral_abscissa" in ds
             else _crossings(th, np.asarray(ds["stable"].values, dtype=float)))
    eps = _eps_of(ds)
    for ax in (a1, a2):
        for mode, (lo, hi) in {2: (0, eps), 3: (eps, math.pi / 2 - eps),
                               1: (math.pi / 2 - eps, math.pi / 2),
                               4: (math.pi / 2, math.pi)}.items():
            if mode in (2, 1):
                ax.axvspan(lo, hi, color="0.85", alpha=0.6, linewidth=0)
        if theta_c is not None:
            ax.axvline(theta_c, color="tab:red", linestyle="--",
                       label=f"paper θ_c = {theta_c:.4f}")
        for i, e in enumerate(exact):
            ax.axvline(e, color="k", linewidth=1.2,
                       label=f"exact limit θ ≈ {e:.3f} (interpolated)" if i == 0 else None)
        if certified_interval is not None:
            ax.axvspan(*certified_interval, color="tab:blue", alpha=0.12,
                       label="certified θ interval")
    # Mode labels at the top, in axes coordinates, each inside its band and as far as the
    # band allows from the vertical lines (θ_c, exact limit) so that they do not overlap.
    import matplotlib.patheffects as pe

    lines_at = [e for e in exact] + ([theta_c] if theta_c is not None else [])
    labels = []
    for mode, (lo, hi) in {2: (0, eps), 3: (eps, math.pi / 2 - eps),
                           1: (math.pi / 2 - eps, math.pi / 2),
                           4: (math.pi / 2, math.pi)}.items():
        lo, hi = max(lo, th.min()), min(hi, th.max())
        if hi <= lo:
            continue
        cand = np.linspace(lo, hi, 41)[1:-1]
        gap = [min(abs(c - v) for v in [*lines_at, lo, hi]) for c in cand]
        pos = float(cand[int(np.argmax(gap))])
        a1.text(pos, 0.95, MODE_LABELS[mode], ha="center", va="top", fontsize=10,
                weight="bold", transform=a1.get_xaxis_transform(),
                path_effects=[pe.withStroke(linewidth=2.5, foreground="w")])
        labels.append((MODE_LABELS[mode], pos))
    a1.set_xlim(th.min(), th.max())  # the swept range, also where |F_eq| is blank
    a1.legend(fontsize=7.5, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    a2.legend(fontsize=7.5, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    title = title or "Equilibrium against θ_mod"
    a1.set_title(title, fontsize=10)
    kn = run_fixed_values(ds).get("K_nor")
    caption = (f"{caption_prefix}Equilibrium interaction force |F_eq| (top) and positions "
               f"(bottom) against θ_mod on {len(th)} values in [{th.min():.3g}, "
               f"{th.max():.3g}] rad"
               + (f" at K_nor = {_fmt(kn)}" if kn is not None else "")
               + "; blank where no stable equilibrium exists. Grey bands: Modes II and I."
               + (f" Dashed red: the paper's critical angle θ_c = {theta_c:.4f} (eq. 27);"
                  if theta_c is not None else "")
               + " solid black: the exact stability limit."
               + f" Parameters: {_params_text(ds, fixed)}.")
    data = {"theta": th, "force": F, "x_R": xR, "x_H": xH, "theta_c": theta_c,
            "theta_exact": exact, "mode_labels": labels}
    return ReportFigure(key, title, caption, fig, data)


def timeseries_figure(t, panels: list[dict], key: str, title: str, caption: str,
                      events=()) -> ReportFigure:
    """Stacked time-series panels sharing the time axis.

    **Arguments:**

    - `t`: sample times (s).
    - `panels`: each a dict with ``ylabel``, ``lines`` (a list of ``(label, y)`` or
      ``(label, y, style_dict)``), optional ``hlines`` (``(value, label)``), ``mode``
      (True: y is a mode label 1-4, drawn as steps with I-IV ticks).
    - `key`, `title`, `caption`: the figure's identifier, title and caption.
    - `events`: ``(time, label)`` pairs drawn as vertical dotted lines on every panel.

    **Returns:** a :class:`ReportFigure`; ``data[f"{panel index}:{label}"]`` is each
    plotted line and ``data["t"]`` the times.
    """
    plt = _matplotlib()
    n = len(panels)
    fig, axes = plt.subplots(n, 1, figsize=(7, 1.9 * n + 0.8), sharex=True,
                             constrained_layout=True, squeeze=False)
    data: dict[str, Any] = {"t": np.asarray(t)}
    for i, (ax, panel) in enumerate(zip(axes[:, 0], panels, strict=True)):
        for line in panel["lines"]:
            label, y = line[0], np.asarray(line[1])
            style = dict(line[2]) if len(line) > 2 else {}
            tt = np.asarray(style.pop("t", t))
            if panel.get("mode"):
                ax.step(tt, y, where="post", label=label, **style)
            else:
                ax.plot(tt, y, label=label, **style)
            data[f"{i}:{label}"] = y
        for value, label in panel.get("hlines", ()):
            ax.axhline(value, color="tab:red", linestyle="--", linewidth=1.0, label=label)
        for te, _ in events:
            ax.axvline(te, color="0.4", linestyle=":", linewidth=1.0)
        if i == 0:
            for te, label in _spaced(events, np.asarray(t)):
                ax.text(te, 1.0, f" {label}", transform=ax.get_xaxis_transform(),
                        fontsize=7, va="bottom", rotation=0)
                data.setdefault("event_labels", []).append((float(te), label))
        if panel.get("mode"):
            ax.set_yticks([1, 2, 3, 4], ["I", "II", "III", "IV"])
            ax.set_ylim(0.5, 4.5)
        ax.set_ylabel(panel["ylabel"])
        if panel["lines"] and (len(panel["lines"]) > 1 or panel.get("hlines")):
            ax.legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("t (s)")
    axes[0, 0].set_title(title, fontsize=10, pad=14 if events else 6)
    return ReportFigure(key, title, caption, fig, data)


def _spaced(events, t, frac: float = 0.06):
    """The events whose labels fit: each at least `frac` of the time span after the last
    labelled one (a label is about that wide at 7 pt); the rest keep their line only."""
    span = float(np.ptp(t)) if len(t) > 1 else 1.0
    out, last = [], -math.inf
    for te, label in events:
        if te - last >= frac * span:
            out.append((te, label))
            last = te
    return out


def bar_figure(labels, values, key: str, title: str, ylabel: str, caption: str
               ) -> ReportFigure:
    """A bar chart (e.g. mode switches against the fuzzy-switch duration)."""
    plt = _matplotlib()
    fig, ax = plt.subplots(figsize=(7, 3.6), constrained_layout=True)
    ax.bar([str(v) for v in labels], values, color="tab:blue")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    return ReportFigure(key, title, caption, fig, {"labels": list(labels),
                                                   "values": np.asarray(values)})
