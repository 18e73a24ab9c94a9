"""Maps of a sweep: one variable over one or two swept parameters, with the exact
stability boundary, the paper's criterion boundary and the mode regions overlaid.

How a map is drawn (issue 12, "readable figures"):

- both axes carry their parameter's unit (the coordinate's ``units`` attribute, else the
  registry's :class:`~hrcmap.sim.ParamSpec` unit) and a ``log = true`` grid gets a log axis;
- bool and integer variables (``stable``, ``boundary``, ``instability``, ``mode``,
  ``switches``, ...) get a discrete legend, one entry per value, never a 0-1 colour bar;
- the spectral abscissa uses a diverging colour map centred at 0 (red unstable, blue stable);
- forces use a log colour scale between stated percentiles, diverged points (and points
  without a stable equilibrium) masked in their own colours;
- ``settling_time`` shows "never settled" (still outside its band at the end of the run,
  or unstable and not diverged) as its own class rather than as the run's duration;
- the exact boundary is the level 0 of the continuous spectral abscissa (sub-grid, by
  linear interpolation), the paper's criterion boundary the level 0 of det S (Z23 eq. 26),
  the mode boundaries the exact rays θ = ε, π/2 − ε, π/2 (Z23 eqs. 6-14) where the axes are
  (K_Rp, K_Rf) or θ_mod.

:func:`map_data` returns the figure with the arrays and settings it drew, for tests.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np

from .._errors import InputError, suggest
from .._io import atomic_path

__all__ = ["plot_map", "map_figure", "map_data", "unit_text", "axis_label", "is_log_axis",
           "DISCRETE_LABELS"]

_LABELS = {"force_eq": "|F_eq|", "force_peak": "peak |F|", "force_final": "|F(T)|",
           "spectral_abscissa": "max Re λ"}

#: Names of the values of the discrete variables, in legend order.
DISCRETE_LABELS: dict[str, dict[int, str]] = {
    "stable": {0: "unstable", 1: "exactly stable"},
    "criterion_stable": {0: "det S ≤ 0 (criterion: unstable)",
                         1: "det S > 0 (criterion: stable)"},
    "boundary": {0: "exactly stable", 1: "unstable, criterion agrees (det S ≤ 0)",
                 2: "unstable, paper criterion says stable (det S > 0)"},
    "instability": {0: "stable", 1: "real eigenvalue rightmost (exponential)",
                    2: "complex pair rightmost (oscillatory)"},
    "mode": {0: "undefined", 1: "Mode I", 2: "Mode II", 3: "Mode III", 4: "Mode IV"},
    "diverged": {0: "bounded", 1: "diverged"},
    "eq_exists": {0: "no stable equilibrium", 1: "stable equilibrium"},
    "certified": {0: "not certified", 1: "certified (LMI)"},
}
_DISCRETE_COLORS = {
    "stable": ("#d9d9d9", "#cfe8cf"),
    "boundary": ("#cfe8cf", "#d9d9d9", "#f4a259"),
    "instability": ("#cfe8cf", "#9ecae1", "#f4a259"),
    "mode": ("#ffffff", "#fdd49e", "#c7e9c0", "#c6dbef", "#dadaeb"),
    "diverged": ("#cfe8cf", "#e7298a"),
}
#: A settling time beyond this fraction of the run's duration counts as "never settled".
NEVER_SETTLED_FRACTION = 0.95
#: Colours of the masked classes of continuous maps.
MASK_COLORS = {"diverged": "#e7298a", "no stable equilibrium": "#bdbdbd",
               "never settled": "#525252"}


def _matplotlib():
    # pyplot picks its own backend (inline in a notebook, Agg without a display); hrcmap
    # never forces one on the user.
    import matplotlib.pyplot as plt

    return plt


# ----------------------------------------------------------------------------- labels


def unit_text(unit: str) -> str:
    """A unit as printed on a figure: ``1/s^2`` -> ``1/s²``, ``m/(N s^2)`` -> ``m/(N·s²)``.

    **Arguments:** `unit`: a unit string of the registry (``^2`` powers, spaces between
    factors). **Returns:** the display form ("" for a dimensionless unit).
    """
    u = str(unit or "").strip()
    if u in ("", "1", "-"):
        return ""
    u = u.replace("^-1", "⁻¹").replace("^2", "²").replace("^3", "³")
    return re.sub(r"(?<=[\w)²³]) +(?=[\w(])", "·", u)


def _coord_unit(ds, dim: str) -> str:
    unit = ds[dim].attrs.get("units") if dim in ds.coords else None
    if unit is None:
        from ..sim._params import PARAMETERS, POLAR

        spec = PARAMETERS.get(dim) or POLAR.get(dim)
        unit = spec.unit if spec is not None else ""
    return unit_text(unit)


def axis_label(ds, dim: str) -> str:
    """``"K_Rp (1/s²)"``: a swept parameter with its unit (none when dimensionless).

    **Arguments:** `ds`: the run's dataset; `dim`: a dimension of it. **Returns:** the label.
    """
    u = _coord_unit(ds, dim)
    return f"{dim} ({u})" if u else dim


def value_label(ds, variable: str) -> str:
    """The colour-bar / y-axis label of `variable`, with its unit from its ``units`` attrs."""
    u = unit_text(ds[variable].attrs.get("units", ""))
    name = _LABELS.get(variable, variable)
    return f"{name} ({u})" if u else name


def _sweep_table(ds) -> dict:
    try:
        return dict(tomllib.loads(ds.attrs.get("config_toml", "")).get("sweep", {}))
    except tomllib.TOMLDecodeError:
        return {}


def is_log_axis(ds, dim: str) -> bool:
    """Whether `dim` was swept on a geometric grid (``log = true`` in its ``[sweep]`` table,
    or, without a stored config, positive values with constant ratio).

    **Arguments:** `ds`: the run's dataset; `dim`: a swept dimension. **Returns:** a bool.
    """
    spec = _sweep_table(ds).get(dim)
    if isinstance(spec, dict) and "log" in spec:
        return bool(spec["log"])
    if spec is not None or dim not in ds.coords:
        return False
    c = np.asarray(ds[dim].values, dtype=float)
    if len(c) < 3 or np.any(c <= 0):
        return False
    r = c[1:] / c[:-1]
    return bool(np.allclose(r, r[0], rtol=1e-9) and not np.allclose(np.diff(c), c[1] - c[0]))


def _simulate_duration(ds) -> float | None:
    try:
        sim = tomllib.loads(ds.attrs.get("config_toml", "")).get("simulate", {})
    except tomllib.TOMLDecodeError:
        return None
    d = sim.get("duration")
    return float(d) if isinstance(d, (int, float)) else None


# ----------------------------------------------------------------------------- geometry


def cell_edges(c, log: bool = False) -> np.ndarray:
    """Cell edges around grid values `c` (geometric midpoints on a log axis)."""
    c = np.asarray(c, dtype=float)
    if log:
        return np.exp(cell_edges(np.log(c)))
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def _grid(ds, var, x, y):
    """`var` as a float array of shape (len(y), len(x)) for pcolormesh/contour."""
    return np.asarray(ds[var].transpose(y, x).values).astype(float)


def _eps_of(ds) -> float:
    from ..sim._params import PARAMETERS

    if "eps" in ds.coords and ds["eps"].size == 1:
        return float(ds["eps"].values)
    try:
        model = tomllib.loads(ds.attrs.get("config_toml", "")).get("model", {})
    except tomllib.TOMLDecodeError:
        model = {}
    eps = model.get("eps")
    return float(eps) if isinstance(eps, (int, float)) else PARAMETERS["eps"].default


MODE_LABELS = {1: "I", 2: "II", 3: "III", 4: "IV"}


def _sectors(eps):
    return {2: (0.0, eps), 3: (eps, math.pi / 2 - eps), 1: (math.pi / 2 - eps, math.pi / 2),
            4: (math.pi / 2, math.pi)}


def _to_frac(v, lo, hi, log):
    if log:
        return (math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo))
    return (v - lo) / (hi - lo)


def mode_overlay(ax, ds, x, y, handles) -> dict:
    """Mode regions on a map over (x, y): where the axes are (K_Rp, K_Rf), the exact rays
    θ = ε, π/2 − ε, π/2 from the origin (θ = atan2(K_Rp, K_Rf)); where one axis is θ_mod,
    lines at those angles; otherwise the cell edges where the stored ``mode`` changes.
    Labels I-IV sit inside their regions and at least 6 % of the axes apart.

    **Arguments:** `ax`: the axes; `ds`: the plane's dataset; `x`, `y`: its dimensions;
    `handles`: the legend handles (one is appended).

    **Returns:** ``{"mode_rays": [angles], "mode_labels": [(name, fx, fy)]}`` (label
    positions in axes fractions).
    """
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D

    plt = _matplotlib()
    eps = _eps_of(ds)
    xs, ys = np.asarray(ds[x].values, float), np.asarray(ds[y].values, float)
    logx, logy = is_log_axis(ds, x), is_log_axis(ds, y)
    ex, ey = cell_edges(xs, logx), cell_edges(ys, logy)
    box = ((ex[0], ex[-1]), (ey[0], ey[-1]))
    out: dict = {"mode_rays": [], "mode_labels": []}
    segs, cand = [], {}
    if {x, y} == {"K_Rp", "K_Rf"}:
        r = 2.0 * math.hypot(np.abs(ex).max(), np.abs(ey).max())
        # Sampled densely so the rays stay exact on log axes too.
        s = np.concatenate([[0.0], np.geomspace(1e-6 * r, r, 400)])
        for th in (eps, math.pi / 2 - eps, math.pi / 2):
            kp, kf = s * math.sin(th), s * math.cos(th)
            px, py = (kp, kf) if x == "K_Rp" else (kf, kp)
            segs.append(np.column_stack([px, py]))
            out["mode_rays"].append(th)
        for mode, (a, b) in _sectors(eps).items():
            th = (a + b) / 2
            pts = []
            for frac in (0.85, 0.7, 0.55, 0.4, 0.3, 0.2, 0.12, 0.06):
                kp, kf = frac * r * math.sin(th), frac * r * math.cos(th)
                pts.append((kp, kf) if x == "K_Rp" else (kf, kp))
            # Also points on a fine radial sweep: a sector may cross the box only far out.
            cand[mode] = pts + [((rr * math.sin(th), rr * math.cos(th)) if x == "K_Rp"
                                 else (rr * math.cos(th), rr * math.sin(th)))
                                for rr in np.geomspace(1e-3 * r, r, 60)[::-1]]
    elif "theta_mod" in (x, y):
        for th in (eps, math.pi / 2 - eps, math.pi / 2):
            if x == "theta_mod":
                segs.append(np.array([[th, box[1][0]], [th, box[1][1]]]))
            else:
                segs.append(np.array([[box[0][0], th], [box[0][1], th]]))
            out["mode_rays"].append(th)
        for mode, (a, b) in _sectors(eps).items():
            th = (a + b) / 2
            other = box[1] if x == "theta_mod" else box[0]
            lg = logy if x == "theta_mod" else logx
            vals = (np.geomspace(*other, 9) if lg else np.linspace(*other, 9))[1:-1][::-1]
            cand[mode] = [((th, v) if x == "theta_mod" else (v, th)) for v in vals]
    elif "mode" in ds:
        m = _grid(ds, "mode", x, y)
        for j in range(m.shape[0]):
            for i in range(m.shape[1] - 1):
                if m[j, i] != m[j, i + 1]:
                    segs.append(np.array([(ex[i + 1], ey[j]), (ex[i + 1], ey[j + 1])]))
        for j in range(m.shape[0] - 1):
            for i in range(m.shape[1]):
                if m[j, i] != m[j + 1, i]:
                    segs.append(np.array([(ex[i], ey[j + 1]), (ex[i + 1], ey[j + 1])]))
        for mode in MODE_LABELS:
            jj, ii = np.nonzero(m == mode)
            if len(ii):
                order = np.argsort((ii - ii.mean()) ** 2 + (jj - jj.mean()) ** 2)
                cand[mode] = [(xs[ii[k]], ys[jj[k]]) for k in order[:40]]
    if not segs and not cand:
        return out
    if segs:
        lc = LineCollection(segs, colors="0.25", linestyles=":", linewidths=1.1)
        lc.set_gid("mode_boundaries")
        ax.add_collection(lc, autolim=False)
        what = ("θ = ε, π/2 − ε, π/2" if out["mode_rays"] else "cell edges of 'mode'")
        handles.append(Line2D([], [], color="0.25", linestyle=":",
                              label=f"mode boundaries ({what})"))
    import matplotlib.patheffects as pe

    placed: list[tuple[float, float]] = []
    for mode in (3, 4, 1, 2):  # wide sectors first; the thin ones fit around them
        for px, py in cand.get(mode, []):
            if not (box[0][0] <= px <= box[0][1] and box[1][0] <= py <= box[1][1]):
                continue
            fx = _to_frac(px, *box[0], logx) if not (logx and px <= 0) else -1
            fy = _to_frac(py, *box[1], logy) if not (logy and py <= 0) else -1
            if not (0.04 <= fx <= 0.96 and 0.04 <= fy <= 0.96):
                continue
            if all(math.hypot(fx - a, fy - b) >= 0.06 for a, b in placed):
                placed.append((fx, fy))
                ax.text(fx, fy, MODE_LABELS[mode], transform=ax.transAxes, ha="center",
                        va="center", fontsize=11, weight="bold", color="0.1",
                        path_effects=[pe.withStroke(linewidth=2.5, foreground="w")])
                out["mode_labels"].append((MODE_LABELS[mode], fx, fy))
                break
    del plt
    return out


def _vertices(cs) -> set:
    """The contour's vertices, rounded to 1e-9 (a set of (x, y))."""
    if cs is None:
        return set()
    return {(round(float(a), 9), round(float(b), 9)) for p in cs.get_paths()
            for a, b in p.vertices}


def _contour(ax, X, Y, Z, level, gid, **kw):
    """The `level` contour of Z with a gid; None when Z does not cross the level."""
    Zf = np.asarray(Z, dtype=float)
    fin = Zf[np.isfinite(Zf)]
    if fin.size == 0 or not (fin.min() < level < fin.max()):
        return None
    cs = ax.contour(X, Y, Zf, levels=[level], **kw)
    cs.set_gid(gid)
    return cs


#: (field, level, gid, data key, style, legend label): the boundaries drawn over a map.
#: The exact and criterion boundaries are levels of continuous fields (sub-grid).
BOUNDARIES = (
    ("spectral_abscissa", 0.0, "exact_boundary", "exact_vertices",
     {"colors": "k", "linewidths": 1.8}, "exact stability boundary (max Re λ = 0)"),
    ("det_S", 0.0, "criterion_boundary", "criterion_vertices",
     {"colors": "tab:red", "linestyles": "--", "linewidths": 1.6},
     "paper criterion boundary (det S = 0, Z23 eq. 26)"),
    ("certified", 0.5, "certified_boundary", "certified_vertices",
     {"colors": "tab:blue", "linestyles": "-.", "linewidths": 1.6},
     "certified region boundary (LMI)"),
)


def boundary_overlays(ax, ds, x, y, handles, certified: bool = True) -> dict:
    """Contours of the exact boundary (max Re λ = 0), the paper's criterion (det S = 0)
    and the certified region (level 0.5 of ``certified``) over a map.

    **Arguments:** `ax`, `ds`, `x`, `y`, `handles` as :func:`mode_overlay`; `certified`:
    draw the certified region's boundary when ``certified`` is stored.

    **Returns:** for each drawn boundary its field (shape (ny, nx)) under the field's name
    and its contour's vertices (``exact_vertices``, ``criterion_vertices``, ...).
    """
    from matplotlib.lines import Line2D

    X, Y = ds[x].values, ds[y].values
    data: dict = {}
    for var, level, gid, vkey, style, label in BOUNDARIES:
        if var not in ds or (var == "certified" and not certified):
            continue
        data[var] = _grid(ds, var, x, y)
        cs = _contour(ax, X, Y, data[var], level, gid, **style)
        data[vkey] = _vertices(cs)
        if cs is not None:
            handles.append(Line2D([], [], color=style["colors"],
                                  linestyle=style.get("linestyles", "-"), label=label))
    return data


def set_axes(ax, ds, x, y=None) -> None:
    """Units on the axes, log scales for ``log = true`` grids, limits at the cell edges."""
    ax.set_xlabel(axis_label(ds, x))
    if is_log_axis(ds, x):
        ax.set_xscale("log")
    if y is not None:
        ax.set_ylabel(axis_label(ds, y))
        if is_log_axis(ds, y):
            ax.set_yscale("log")
        ex = cell_edges(ds[x].values, is_log_axis(ds, x))
        ey = cell_edges(ds[y].values, is_log_axis(ds, y))
        ax.set_xlim(ex[0], ex[-1])
        ax.set_ylim(ey[0], ey[-1])


def legend_below(ax, handles, ncol: int = 2) -> None:
    """The legend under the axes (never over the map)."""
    if handles:
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.13),
                  ncol=ncol, fontsize=7.5, frameon=False)


# ----------------------------------------------------------------------------- colour


def is_discrete(ds, variable: str) -> bool:
    """Bool and integer variables are drawn with a discrete legend."""
    dt = ds[variable].dtype
    return bool(np.issubdtype(dt, np.bool_) or np.issubdtype(dt, np.integer))


def _discrete(ax, ds, variable, v, X, Y, handles) -> dict:
    """Cells coloured by value with one legend entry per value (no colour bar)."""
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    plt = _matplotlib()
    fin = v[np.isfinite(v)]
    values = sorted({int(a) for a in np.unique(fin)})
    names = DISCRETE_LABELS.get(variable, {})
    fixed = _DISCRETE_COLORS.get(variable)
    if fixed is not None and max(values, default=0) < len(fixed) and min(values, default=0) >= 0:
        colors = [fixed[k] for k in values]
    else:
        cmap = plt.get_cmap("tab10" if len(values) <= 10 else "tab20")
        colors = [cmap(i % cmap.N) for i in range(len(values))]
    if len(values) > 20:  # many integer values: bins of equal width, still a legend
        edges = np.unique(np.round(np.linspace(min(values) - 0.5, max(values) + 0.5, 11)))
        cmap = plt.get_cmap("viridis", len(edges) - 1)
        colors = [cmap(i) for i in range(len(edges) - 1)]
        labels = [f"{math.ceil(a)}–{math.floor(b)}" for a, b in zip(edges, edges[1:],
                                                                   strict=False)]
    else:
        edges = np.array([k - 0.5 for k in values] + [values[-1] + 0.5]) if values else \
            np.array([-0.5, 0.5])
        labels = [names.get(k, f"{variable} = {k}") for k in values]
    mesh = ax.pcolormesh(X, Y, np.ma.masked_invalid(v), shading="nearest",
                         cmap=ListedColormap(colors or ["#ffffff"]),
                         norm=BoundaryNorm(edges, max(len(edges) - 1, 1)),
                         edgecolors="none")
    mesh.set_gid("values")
    for c, lab in zip(colors, labels, strict=False):
        handles.append(Patch(facecolor=c, edgecolor="0.5", label=lab))
    return {"legend": labels, "colorbar": None, "mesh": mesh}


def _masks(ds, variable, v):
    """Classes of a continuous variable that get their own colour: (name, bool mask)."""
    masks = []
    diverged = (np.asarray(ds["diverged"].values, dtype=bool) if "diverged" in ds
                and ds["diverged"].dims == ds[variable].dims else None)
    if variable in ("force_peak", "force_final", "settling_time", "x_R_final") and \
            diverged is not None:
        masks.append(("diverged", diverged))
    if variable == "force_eq":
        masks.append(("no stable equilibrium", ~np.isfinite(v)))
    if variable == "settling_time":
        dur = _simulate_duration(ds)
        if dur is not None:
            # Settled only in the last 5 % of the run (too late to confirm that it stays),
            # or unstable and not (yet) diverged: the "settling time" then only says how
            # close the run's end came, since the band is relative to the final value.
            never = np.isfinite(v) & (v >= NEVER_SETTLED_FRACTION * dur)
            if "stable" in ds and ds["stable"].dims == ds[variable].dims:
                never |= np.isfinite(v) & ~np.asarray(ds["stable"].values, dtype=bool)
            masks.append(("never settled", never))
    return masks


def _continuous(fig, ax, ds, variable, v, X, Y, handles) -> dict:
    """A continuous variable: colour scale by variable, masked classes on top."""
    from matplotlib.colors import ListedColormap, LogNorm, TwoSlopeNorm
    from matplotlib.patches import Patch

    plt = _matplotlib()
    shown = np.array(v, dtype=float)
    masks = _masks(ds, variable, v)
    hidden = np.zeros(v.shape, dtype=bool)
    for _, m in masks:
        hidden |= m
    shown[hidden] = np.nan
    fin = shown[np.isfinite(shown)]
    info: dict = {"norm": "linear", "clip": None}
    extend = "neither"
    label = value_label(ds, variable)
    if variable == "spectral_abscissa":
        lo = float(min(fin.min(), -1e-9)) if fin.size else -1.0
        hi = float(max(fin.max(), 1e-9)) if fin.size else 1.0
        norm, cmap = TwoSlopeNorm(vcenter=0.0, vmin=lo, vmax=hi), "RdBu_r"
        info.update(norm="diverging", vcenter=0.0)
    elif "force" in variable:
        shown = np.abs(shown)
        fin = np.abs(fin)
        pos = fin[fin > 0]
        if pos.size:
            vmax = float(np.percentile(pos, 99))
            vmin = float(max(np.percentile(pos, 1), vmax * 1e-4))
            if vmin >= vmax:
                vmin = vmax / 10
        else:
            vmin, vmax = 1e-3, 1.0
        # Zeros (a force that vanishes, Mode II) and the low tail are drawn at vmin.
        shown = np.where(np.isfinite(shown), np.maximum(shown, vmin), np.nan)
        norm, cmap = LogNorm(vmin=vmin, vmax=vmax), "viridis"
        info.update(norm="log", clip=(vmin, vmax))
        extend = "both"
    else:
        norm, cmap = None, "viridis"
    mesh = ax.pcolormesh(X, Y, np.ma.masked_invalid(shown), shading="nearest", cmap=cmap,
                         norm=norm)
    mesh.set_gid("values")
    cb = fig.colorbar(mesh, ax=ax, label=label, extend=extend)
    info["colorbar"] = cb
    info["colorbar_label"] = label
    info["mesh"] = mesh
    info["shown"] = shown
    legend = []
    present = [(n, m) for n, m in masks if m.any()]
    if present:
        cls = np.full(v.shape, np.nan)
        for k, (_, m) in enumerate(present):
            cls[m & np.isnan(cls)] = k
        overlay = ax.pcolormesh(X, Y, np.ma.masked_invalid(cls), shading="nearest",
                                cmap=ListedColormap([MASK_COLORS[n] for n, _ in present]),
                                vmin=-0.5, vmax=len(present) - 0.5)
        overlay.set_gid("masked_classes")
        for n, _ in present:
            text = n if n != "never settled" else (
                f"never settled (not by {NEVER_SETTLED_FRACTION:.0%} of the run)")
            handles.append(Patch(facecolor=MASK_COLORS[n], edgecolor="0.5", label=text))
            legend.append(text)
    info["legend"] = legend
    info["masks"] = {n: m for n, m in present}
    del plt
    return info


def map_data(ds, variable: str):
    """Draw the map of `variable` and return it with what it drew.

    **Arguments:** `ds`, `variable` as :func:`map_figure`.

    **Returns:** ``(figure, data)``; ``data`` holds ``value`` (the plotted field, shape
    (ny, nx) for a map), ``x``/``y``, ``dims``, ``legend`` (the legend entries of the
    values, discrete variables and masked classes), ``colorbar_label`` (None for discrete
    variables), ``norm`` (``linear``, ``log``, ``diverging``), ``clip`` (the colour range
    of a log scale), the boundaries' vertices (``exact_vertices``, ...) and mode rays.
    """
    if variable not in ds.data_vars:
        raise InputError("VARIABLE", f"'{variable}' is not in the run"
                         + suggest(variable, list(ds.data_vars))
                         + f"; it has {', '.join(ds.data_vars)}")
    dims = [d for d in ds[variable].dims if ds.sizes[d] > 1]
    if len(dims) not in (1, 2):
        raise InputError("VARIABLE", f"'{variable}' has {len(dims)} swept dimensions; plot "
                                     "maps of one or two (select a slice with --set)")
    ds = ds.squeeze([d for d in ds[variable].dims if ds.sizes[d] == 1])
    plt = _matplotlib()
    data: dict = {"dims": dims}
    if len(dims) == 2:
        x, y = dims
        fig, ax = plt.subplots(figsize=(7, 5.6), constrained_layout=True)
        v = _grid(ds, variable, x, y)
        X, Y = ds[x].values, ds[y].values
        handles: list = []
        if is_discrete(ds, variable):
            info = _discrete(ax, ds, variable, v, X, Y, handles)
            info["colorbar_label"] = None
            info["norm"] = "discrete"
        else:
            # Masks need the (ny, nx) orientation too.
            ds_t = ds.transpose(y, x, ...)
            info = _continuous(fig, ax, ds_t, variable, v, X, Y, handles)
        data.update(boundary_overlays(ax, ds, x, y, handles))
        data.update(mode_overlay(ax, ds, x, y, handles))
        set_axes(ax, ds, x, y)
        legend_below(ax, handles)
        data.update(x=X, y=Y, value=v)
    else:
        (x,) = dims
        fig, ax = plt.subplots(figsize=(7, 4.4), constrained_layout=True)
        X = np.asarray(ds[x].values, dtype=float)
        v = np.asarray(ds[variable].values, dtype=float)
        info = {"colorbar_label": None, "norm": "linear", "legend": []}
        if is_discrete(ds, variable):
            names = DISCRETE_LABELS.get(variable, {})
            ax.step(X, v, where="mid", color="tab:blue")
            ticks = sorted({int(a) for a in v[np.isfinite(v)]})
            ax.set_yticks(ticks, [names.get(k, str(k)) for k in ticks])
            info["legend"] = [names.get(k, str(k)) for k in ticks]
        else:
            ax.plot(X, np.abs(v) if "force" in variable else v, color="tab:blue")
            ax.set_ylabel(value_label(ds, variable))
            if variable == "spectral_abscissa":
                ax.axhline(0.0, color="0.4", linewidth=0.8)
        if "stable" in ds:
            st = np.asarray(ds["stable"].values, dtype=bool)
            ax.fill_between(X, 0, 1, where=st, transform=ax.get_xaxis_transform(),
                            color="tab:green", alpha=0.12, label="exactly stable", step="mid")
        for field, color, style, text, key in (
                ("spectral_abscissa", "k", "-", "exact boundary (max Re λ = 0)", "exact"),
                ("det_S", "tab:red", "--", "paper criterion (det S = 0)", "criterion")):
            if field in ds:
                edges = zero_crossings(X, np.asarray(ds[field].values, dtype=float))
                data[f"{key}_crossings"] = edges
                for i, e in enumerate(edges):
                    ax.axvline(e, color=color, linestyle=style, label=text if i == 0 else None)
        set_axes(ax, ds, x)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7.5, loc="best")
        data.update(x=X, value=v)
    data.update({k: info.get(k) for k in ("legend", "colorbar_label", "norm", "clip")})
    data["vcenter"] = info.get("vcenter")
    data["masks"] = info.get("masks", {})
    import textwrap

    ax.set_title("\n".join(textwrap.wrap(ds[variable].attrs.get("description", variable),
                                         80)), fontsize=9)
    return fig, data


def zero_crossings(X, v) -> np.ndarray:
    """Where a sampled continuous field crosses 0, by linear interpolation between grid
    values (sub-grid). **Arguments:** `X` (grid), `v` (values). **Returns:** the crossings."""
    X, v = np.asarray(X, dtype=float), np.asarray(v, dtype=float)
    s = np.sign(v)
    idx = np.nonzero((s[:-1] * s[1:] < 0) & np.isfinite(v[:-1]) & np.isfinite(v[1:]))[0]
    return X[idx] - v[idx] * (X[idx + 1] - X[idx]) / (v[idx + 1] - v[idx])


def map_figure(ds, variable: str):
    """Build the figure of `variable` (a matplotlib Figure). Fails clearly on bad input.

    **Arguments:**

    - `ds`: a run's dataset (:func:`hrcmap.sweeps.open_run`) with one or two swept
      dimensions of size > 1.
    - `variable`: the data variable to draw; the exact stability boundary, the paper's
      criterion boundary and the mode regions are overlaid where present.

    **Returns:** a matplotlib Figure (module docstring: units, scales, legends).
    **Raises:** :class:`hrcmap.InputError` for an unknown variable or a wrong number of
    swept dimensions.
    """
    return map_data(ds, variable)[0]


def plot_map(ds, variable: str, out: str | Path) -> Path:
    """Write the map of `variable` to `out` (format from the suffix).

    **Arguments:** `ds` and `variable` as :func:`map_figure`; `out`: a ``.png``, ``.pdf``
    or ``.svg`` file name. **Returns:** the path written.
    """
    out = Path(out)
    if out.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise InputError("--out", "use a .png, .pdf or .svg file name")
    fig = map_figure(ds, variable)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:  # replaces a link at `out`, never writes through it
        fig.savefig(tmp, dpi=130, format=out.suffix.lower()[1:])
    _matplotlib().close(fig)
    return out
