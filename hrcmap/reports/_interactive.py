"""Interactive maps for the HTML report (issue 12): every :class:`ReportFigure` whose data
holds a 2-D field over the run's two swept dimensions gets a Bokeh version (pan, zoom, hover
showing the value and every stored variable at the grid point, as ``hrcmap explore`` does).
All JavaScript is inlined (``bokeh.resources.INLINE``), so the report stays one offline
file; the PDF keeps the static PNGs. Without Bokeh, :func:`interactive_maps` returns no
maps and the report keeps its PNGs.
"""

from __future__ import annotations

import numpy as np

from ._explore import _edges, _fmt, _palette
from ._figures import _CLASS_COLORS, plane
from ._maps import axis_label, is_log_axis

__all__ = ["bokeh_available", "map_field", "interactive_maps"]

#: Keys of ``ReportFigure.data`` that may hold the plotted 2-D field, in order of preference.
_FIELDS = ("value", "boundary", "classes")
#: Boundary artists of the static figure (their ``gid``) redrawn on the interactive map.
_LINES = {"exact_boundary": ("black", "solid"), "criterion_boundary": ("#d62728", "dashed"),
          "certified_boundary": ("#1f77b4", "dashdot")}


def bokeh_available() -> bool:
    """Whether Bokeh can be imported. **Returns:** True or False."""
    try:
        import bokeh.embed  # noqa: F401
        import bokeh.resources  # noqa: F401
    except ImportError:
        return False
    return True


def map_field(fig, x: np.ndarray, y: np.ndarray, p=None) -> np.ndarray | None:
    """The 2-D field of `fig` over the plane (`x`, `y`), shape (len(y), len(x)), or None.

    **Arguments:** `fig`: a :class:`ReportFigure`; `x`, `y`: the plane's coordinates;
    `p`: the plane's dataset (to recognise a field in the dataset's order). **Returns:**
    the field of ``fig.data`` (``value``, ``boundary`` or ``classes``) when
    the figure's ``x``/``y`` are these coordinates; a field stored in the dataset's (x, y)
    order (``variable_figure``'s ``value``, with ``dims``) is transposed.
    """
    d = fig.data
    if "x" not in d or "y" not in d:
        return None
    fx, fy = np.asarray(d["x"]), np.asarray(d["y"])
    if fx.shape != x.shape or fy.shape != y.shape:
        return None
    if not (np.allclose(fx.astype(float), x) and np.allclose(fy.astype(float), y)):
        return None
    for k in _FIELDS:
        if k not in d:
            continue
        v = np.asarray(d[k])
        # variable_figure keeps the dataset's (x, y) order; the others draw (y, x).
        var = fig.key[4:]
        if (k == "value" and p is not None and var in p.data_vars and p[var].ndim == 2
                and v.shape == (len(x), len(y))
                and list(p[var].dims) == list(d.get("dims", []))
                and np.array_equal(v, np.asarray(p[var].values), equal_nan=True)):
            return v.T
        if v.shape == (len(y), len(x)):
            return v
    return None


def _variables(p, x: str, y: str) -> dict[str, np.ndarray]:
    """Every stored per-point variable of the plane dataset `p` as a (ny, nx) array."""
    out = {}
    for name, da in p.data_vars.items():
        if set(da.dims) - {x, y}:
            continue
        order = [d for d in (y, x) if d in da.dims]
        v = np.asarray(da.transpose(*order).values)
        if y not in da.dims:
            v = v.reshape(1, -1) if x in da.dims else v.reshape(1, 1)
        elif x not in da.dims:
            v = v.reshape(-1, 1)
        out[name] = np.broadcast_to(v, (p.sizes[y], p.sizes[x]))
    return out


def _boundary_lines(fig) -> dict[str, tuple[list, list]]:
    """The vertices of the static figure's boundary contours (by ``gid``), as the
    ``xs``/``ys`` of a Bokeh ``multi_line`` (one list per connected piece)."""
    out: dict[str, tuple[list, list]] = {}
    for ax in fig.figure.axes:
        for a in ax.get_children():
            gid = a.get_gid()
            if gid not in _LINES or not hasattr(a, "get_paths"):
                continue
            xs, ys = out.setdefault(gid, ([], []))
            for path in a.get_paths():
                for poly in path.to_polygons(closed_only=False):
                    if len(poly) > 1:
                        xs.append(poly[:, 0].tolist())
                        ys.append(poly[:, 1].tolist())
    return out


def _bokeh_map(fig, field: np.ndarray, p, x: str, y: str, variables, log: dict):
    """One Bokeh map of `field` (of `fig`) with hover over every stored variable."""
    from bokeh.models import ColorBar, ColumnDataSource, HoverTool, LinearColorMapper
    from bokeh.palettes import Viridis256
    from bokeh.plotting import figure

    X, Y = np.asarray(p[x].values, float), np.asarray(p[y].values, float)
    ex, ey = _edges(X, log[x]), _edges(Y, log[y])
    J, I = np.meshgrid(np.arange(len(Y)), np.arange(len(X)), indexing="ij")
    I, J = I.ravel(), J.ravel()
    v = np.asarray(field, dtype=float).ravel()
    src = {"left": ex[I], "right": ex[I + 1], "bottom": ey[J], "top": ey[J + 1],
           "cx": X[I], "cy": Y[J], "value": v}
    for name, a in variables.items():
        src[f"s_{name}"] = [_fmt(b) for b in a.ravel()]
    finite = v[np.isfinite(v)]
    if fig.data.get("norm") == "log" and "clip" in fig.data:
        lo, hi = (float(np.log10(c)) for c in fig.data["clip"])
        src["color"] = np.log10(np.where(v > 0, v, np.nan))
    else:
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        src["color"] = v
    palette, classes = Viridis256, "boundary" in fig.data and field is fig.data["boundary"]
    if classes:
        palette, lo, hi = _CLASS_COLORS, -0.5, 2.5  # the static map's class colours
    elif fig.data.get("norm") == "diverging" and finite.size:
        m = float(np.max(np.abs(finite))) or 1.0  # centred at 0, as the static map
        palette, lo, hi = _palette("div"), -m, m
    elif fig.data.get("norm") == "discrete" and finite.size:
        lo, hi = lo - 0.5, hi + 0.5
        palette = _palette("int", int(hi - lo))
    if hi <= lo:
        lo, hi = lo - 0.5, hi + 0.5
    mapper = LinearColorMapper(palette=palette, low=lo, high=hi, nan_color="#bbbbbb")
    b = figure(name=f"imap_{fig.key}", width=620, height=500, title=fig.title,
               x_axis_label=axis_label(p, x), y_axis_label=axis_label(p, y),
               x_axis_type="log" if log[x] else "linear",
               y_axis_type="log" if log[y] else "linear",
               tools="pan,wheel_zoom,box_zoom,reset,save",
               x_range=(float(ex[0]), float(ex[-1])), y_range=(float(ey[0]), float(ey[-1])))
    quads = b.quad(left="left", right="right", bottom="bottom", top="top",
                   source=ColumnDataSource(src, name=f"cells_{fig.key}"),
                   fill_color={"field": "color", "transform": mapper}, line_color=None)
    tips = [(x, "@cx{%0.6g}"), (y, "@cy{%0.6g}"), ("shown", "@value{%0.6g}")]
    tips += [(k, f"@{{s_{k}}}") for k in variables]
    b.add_tools(HoverTool(renderers=[quads], tooltips=tips,
                          formatters={"@cx": "printf", "@cy": "printf", "@value": "printf"}))
    for gid, (xs, ys) in _boundary_lines(fig).items():
        if xs:
            color, dash = _LINES[gid]
            b.multi_line(xs=xs, ys=ys, line_color=color, line_dash=dash, line_width=2,
                         legend_label=gid.replace("_", " "), name=f"{gid}_{fig.key}")
    if b.legend:
        b.legend.label_text_font_size = "8pt"
        b.add_layout(b.legend[0], "below")
    title = "log10 of the value" if fig.data.get("norm") == "log" else ""
    if not classes:  # the classes are named in the caption and the static legend
        b.add_layout(ColorBar(color_mapper=mapper, title=title, width=12), "right")
    return b


def interactive_maps(figures, ds) -> tuple[str, dict[str, str]]:
    """Bokeh versions of the maps among `figures`, ready to inline in one HTML file.

    **Arguments:** `figures`: the document's :class:`ReportFigure` s; `ds`: the run's
    dataset (its stored variables go into every map's hover), or None.

    **Returns:** ``(head, divs)``: the inline Bokeh JavaScript and the scripts that build the
    maps (``head``, for the page's ``<head>``), and the ``<div>`` of each map by figure key.
    ``("", {})`` without Bokeh, without a dataset or without a 2-D plane.
    """
    if ds is None or not bokeh_available():
        return "", {}
    from bokeh.embed import components
    from bokeh.resources import INLINE

    p, dims, _ = plane(ds)
    if len(dims) != 2:
        return "", {}
    x, y = dims
    X, Y = np.asarray(p[x].values, float), np.asarray(p[y].values, float)
    log = {d: bool(is_log_axis(p, d)) for d in (x, y)}
    variables = _variables(p, x, y)
    plots = {}
    for f in figures:
        field = map_field(f, X, Y, p)
        if field is not None:
            plots[f.key] = _bokeh_map(f, field, p, x, y, variables, log)
    if not plots:
        return "", {}
    script, divs = components(plots)
    return INLINE.render_js() + "\n" + script, dict(divs)
