"""``hrcmap explore RUN_DIR``: a local web application over one run (Bokeh server).

Why Bokeh server: the page is built and updated from Python (a click runs hrcmap's own
API in the server process, no REST layer to keep in step), BokehJS ships inside the
``bokeh`` wheel and the server serves it from its own ``/static`` route (no CDN, works
with no network), and the same library writes self-contained standalone HTML. Panel sits
on top of it (more dependencies, same engine); Dash needs Flask plus plotly.js and a
callback graph of JSON, and its hover text lives in SVG only.

The pieces:

- :class:`Explorer`: what the page shows, without Bokeh: the run's grid as a plane
  (two swept dimensions; one gives a single row; further dimensions are held at their
  first value), every stored variable per grid point, the overlays (exact boundary as
  the zero contour of the spectral abscissa, the paper's criterion boundary, the mode
  regions as their rays on a (K_Rp, K_Rf) plane), and :meth:`Explorer.point`: one
  point's eigenvalues, response and certificate with one parameter overridden.
- :func:`make_document`: the Bokeh document of one browser session.
- :func:`check_address`, :func:`serve`: bind (refusing a busy port or a host that is not
  this machine's with :class:`hrcmap.InputError`) and run until interrupted.
"""

from __future__ import annotations

import errno
import html
import math
import signal
import socket
from collections.abc import Callable
from typing import Any

import numpy as np

from .._errors import InputError

__all__ = ["Explorer", "make_document", "check_address", "serve", "DEFAULT_PARAMETER"]

#: The parameter the slider moves first (Z23's question: what if the human is stiffer?).
DEFAULT_PARAMETER = "K_Hp"
#: Most samples of a response sent to the browser.
_MAX_SAMPLES = 2000


def _fmt(v) -> str:
    """A stored value as hover text: bools as True/False, ints whole, floats to 6 digits."""
    if isinstance(v, bool | np.bool_):
        return str(bool(v))
    if isinstance(v, int | np.integer):
        return str(int(v))
    v = float(v) + 0.0  # no "-0"
    return "NaN" if math.isnan(v) else f"{v:.6g}"


def _edges(c: np.ndarray, log: bool) -> np.ndarray:
    """Cell edges around grid coordinates `c` (midpoints; geometric on a log axis)."""
    c = np.asarray(c, dtype=float)
    if len(c) == 1:
        return np.array([c[0] * 0.5, c[0] * 2.0]) if log and c[0] > 0 else c[0] + np.array(
            [-0.5, 0.5])
    t = np.log(c) if log else c
    mid = (t[1:] + t[:-1]) / 2
    e = np.concatenate([[2 * t[0] - mid[0]], mid, [2 * t[-1] - mid[-1]]])
    return np.exp(e) if log else e


class Explorer:
    """The data of one run as the explore page shows it (no Bokeh here).

    **Arguments:**

    - `run`: an opened, complete :class:`hrcmap.sweeps.Run`.
    """

    def __init__(self, run):
        self.run = run
        self.cfg = run.cfg
        self.kind = run.cfg.model
        ds = run.dataset().load()
        dims = list(self.cfg.dims)
        big = [d for d in dims if ds.sizes[d] > 1]
        plane = big[:2] if big else dims[:1]
        #: Dimensions held at their first value (shown in the page's header).
        self.held = {d: float(ds[d].values[0]) for d in dims if d not in plane}
        ds = ds.isel({d: 0 for d in self.held})
        self.x = plane[0]
        self.y = plane[1] if len(plane) > 1 else None
        self.xs = np.asarray(ds[self.x].values, dtype=float)
        self.ys = np.asarray(ds[self.y].values, dtype=float) if self.y else np.zeros(1)
        sweep = self.cfg.raw.get("sweep", {})
        self.xlog = bool(sweep.get(self.x, {}).get("log", False))
        self.ylog = bool(self.y and sweep.get(self.y, {}).get("log", False))
        self.variables: dict[str, np.ndarray] = {}
        self.units: dict[str, str] = {}
        for name, da in ds.data_vars.items():
            if set(da.dims) - {self.x, self.y}:
                continue  # not a per-point scalar of this plane
            order = [d for d in (self.y, self.x) if d is not None and d in da.dims]
            v = np.asarray(da.transpose(*order).values)
            if self.y is None or self.y not in da.dims:
                v = v.reshape(1, -1) if self.x in da.dims else v.reshape(1, 1)
            v = np.broadcast_to(v, (len(self.ys), len(self.xs)))
            self.variables[name] = v
            self.units[name] = str(da.attrs.get("units", ""))
        self.environment = self.kind.environment(self.cfg)
        self.coupled = self.kind.can("stability_report")
        self.linear = self.kind.can("linear")

    # ---------------------------------------------------------------- the map

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx) of the plane."""
        return len(self.ys), len(self.xs)

    def default_variable(self) -> str:
        """The variable shown first: the exact verdict if stored, else the first one."""
        for name in ("stable", "spectral_abscissa"):
            if name in self.variables:
                return name
        return next(iter(self.variables))

    def cells(self) -> dict[str, np.ndarray]:
        """One row per grid point (flattened (ny, nx), x fastest): the quad's edges, the
        indices ``i`` (x) and ``j`` (y), the coordinates and every variable as hover text
        (``s_NAME``)."""
        ex, ey = _edges(self.xs, self.xlog), _edges(self.ys, self.ylog)
        J, I = np.meshgrid(np.arange(len(self.ys)), np.arange(len(self.xs)), indexing="ij")
        I, J = I.ravel(), J.ravel()
        out = {"left": ex[I], "right": ex[I + 1], "bottom": ey[J], "top": ey[J + 1],
               "i": I, "j": J, "cx": self.xs[I], "cy": self.ys[J]}
        for name, v in self.variables.items():
            out[f"s_{name}"] = np.array([_fmt(a) for a in v.ravel()], dtype=object)
        return out

    def colour_values(self, name: str) -> tuple[np.ndarray, float, float, str]:
        """(values flat, low, high, palette kind) for colouring the map by `name`.

        Bools and small integer sets get a discrete palette; the spectral abscissa a
        diverging one centred at 0; anything else the 2nd-98th percentile of its finite
        values (so one diverged point does not flatten the rest).
        """
        v = np.asarray(self.variables[name])
        if v.dtype == bool:
            return v.ravel().astype(float), 0.0, 1.0, "bool"
        f = v.ravel().astype(float)
        finite = f[np.isfinite(f)]
        if finite.size == 0:
            return f, 0.0, 1.0, "seq"
        if np.issubdtype(v.dtype, np.integer):
            return f, float(finite.min()) - 0.5, float(finite.max()) + 0.5, "int"
        if name == "spectral_abscissa":
            m = float(np.percentile(np.abs(finite), 98)) or 1.0
            return f, -m, m, "div"
        lo, hi = (float(a) for a in np.percentile(finite, [2, 98]))
        if hi <= lo:
            lo, hi = lo - 0.5, hi + 0.5
        return f, lo, hi, "seq"

    def overlays(self) -> dict[str, dict[str, list]]:
        """Line overlays by name (``exact``, ``criterion``, ``modes``): ``{"xs", "ys"}``
        lists of polylines in data coordinates; empty where the run has no such field.

        The exact boundary is the zero contour of the stored spectral abscissa (sub-grid,
        not a staircase of the verdict); the criterion's the zero contour of ``det_S``
        (Z23 eq. 26); each falls back to the 0.5 contour of its boolean. Mode regions are
        the rays theta = eps, pi/2 - eps, pi/2 (docs/model.md §1.5) on a (K_Rp, K_Rf) plane,
        else the contours of ``mode``.
        """
        out = {k: {"xs": [], "ys": []} for k in ("exact", "criterion", "modes")}
        if self.y is None or not self.coupled:
            return out
        for key, choices in (("exact", (("spectral_abscissa", 0.0), ("stable", 0.5))),
                             ("criterion", (("det_S", 0.0), ("criterion_stable", 0.5)))):
            for var, level in choices:
                if var in self.variables:
                    out[key] = self._contour(self.variables[var].astype(float), [level])
                    break
        if {self.x, self.y} == {"K_Rp", "K_Rf"}:
            eps = float(self.base_values(0, 0)["eps"])
            r = 2.0 * math.hypot(np.abs(self.xs).max() + 1e-12, np.abs(self.ys).max() + 1e-12)
            for th in (eps, math.pi / 2 - eps, math.pi / 2):
                kp, kf = r * math.sin(th), r * math.cos(th)
                px, py = (kp, kf) if self.x == "K_Rp" else (kf, kp)
                out["modes"]["xs"].append([0.0, px])
                out["modes"]["ys"].append([0.0, py])
        elif "mode" in self.variables:
            out["modes"] = self._contour(self.variables["mode"].astype(float),
                                         [0.5, 1.5, 2.5, 3.5])
        return out

    def mode_labels(self) -> dict[str, list]:
        """Where the mode names I-IV go: ``{"x", "y", "text"}`` (coupled kind, 2-D plane):
        inside each sector at its middle angle on a (K_Rp, K_Rf) plane, else at the middle
        grid point of each mode's cells."""
        out = {"x": [], "y": [], "text": []}
        names = {1: "I", 2: "II", 3: "III", 4: "IV"}
        if self.y is None or not self.coupled:
            return out
        if {self.x, self.y} == {"K_Rp", "K_Rf"}:
            eps = float(self.base_values(0, 0)["eps"])
            xl, yl = (self.xs.min(), self.xs.max()), (self.ys.min(), self.ys.max())
            sectors = {2: (0, eps), 3: (eps, math.pi / 2 - eps), 1: (math.pi / 2 - eps,
                                                                     math.pi / 2),
                       4: (math.pi / 2, math.pi)}
            for mode, (a, b) in sectors.items():
                th = (a + b) / 2
                mx, my = 0.05 * (xl[1] - xl[0]), 0.05 * (yl[1] - yl[0])
                for frac in (0.7, 0.5, 0.4, 0.3, 0.2, 0.1):  # the first point well inside
                    r = frac * math.hypot(max(map(abs, xl)), max(map(abs, yl)))
                    kp, kf = r * math.sin(th), r * math.cos(th)
                    px, py = (kp, kf) if self.x == "K_Rp" else (kf, kp)
                    if xl[0] + mx <= px <= xl[1] - mx and yl[0] + my <= py <= yl[1] - my:
                        out["x"].append(px)
                        out["y"].append(py)
                        out["text"].append(names[mode])
                        break
        elif "mode" in self.variables:
            m = self.variables["mode"]
            for mode, name in names.items():
                jj, ii = np.nonzero(m == mode)
                if len(ii):
                    k = len(ii) // 2
                    out["x"].append(float(self.xs[ii[k]]))
                    out["y"].append(float(self.ys[jj[k]]))
                    out["text"].append(name)
        return out

    def _contour(self, z: np.ndarray, levels) -> dict[str, list]:
        import contourpy

        xs, ys = [], []
        if z.shape[0] < 2 or z.shape[1] < 2:
            return {"xs": xs, "ys": ys}
        z = np.ma.masked_invalid(z)
        gen = contourpy.contour_generator(self.xs, self.ys, z)
        for level in levels:
            for line in gen.lines(level):
                xs.append(line[:, 0].tolist())
                ys.append(line[:, 1].tolist())
        return {"xs": xs, "ys": ys}

    # ---------------------------------------------------------------- one point

    def swept(self, i: int, j: int) -> dict[str, np.ndarray]:
        """The swept values of grid point (i, j) (x index, y index) as length-1 arrays."""
        out = {d: np.array([v]) for d, v in self.held.items()}
        out[self.x] = np.array([self.xs[i]])
        if self.y is not None:
            out[self.y] = np.array([self.ys[j]])
        return out

    def base_values(self, i: int, j: int, override: dict[str, float] | None = None
                    ) -> dict[str, float]:
        """Every parameter's value at grid point (i, j), exactly as the sweep used them
        (:meth:`hrcmap.kinds.Kind.point_values`), with `override` applied as if swept."""
        swept = self.swept(i, j)
        for k, v in (override or {}).items():
            swept[k] = np.array([float(v)])
        vals = self.kind.point_values(self.cfg, swept)
        return {k: float(np.asarray(v).ravel()[0]) for k, v in vals.items()}

    def slider_parameters(self) -> list[str]:
        """The parameters the slider may move: the kind's, less the other spelling of the
        robot gains (K_nor/theta_mod or K_Rp/K_Rf, whichever the run does not use) and
        the integer ones."""
        # Flags and counts (integer parameters, e.g. a rule's on/off) are not slid.
        names = [n for n, spec in self.kind.parameters().items() if not spec.integer]
        given = set(self.cfg.axes) | set(self.cfg.fixed)
        drop = {"K_Rp", "K_Rf"} if {"K_nor", "theta_mod"} & given else {"K_nor", "theta_mod"}
        return [n for n in names if n not in drop]

    def slider_range(self, name: str, value: float) -> tuple[float, float]:
        """(start, end) of the slider for parameter `name` around `value`, in its range."""
        spec = self.kind.parameters()[name]
        lo, hi = (value - 3 * abs(value), value + 3 * abs(value)) if value else (-1.0, 1.0)
        lo = max(lo, spec.lo if math.isfinite(spec.lo) else lo)
        hi = min(hi, spec.hi if math.isfinite(spec.hi) else hi)
        if spec.lo_open and lo <= spec.lo:
            lo = spec.lo + (hi - spec.lo) * 1e-3
        if hi <= lo:
            hi = lo + 1.0
        return float(lo), float(hi)

    def point(self, i: int, j: int, override: dict[str, float] | None = None) -> dict:
        """What a click on grid point (i, j) shows, with `override` (one parameter moved).

        **Arguments:**

        - `i`, `j`: the grid point's x and y indices.
        - `override`: parameter values replacing the point's (the slider).

        **Returns:** dict with ``values`` (every parameter), ``stored`` (the run's
        variables at the grid point), ``eigenvalues`` (complex array, from
        :func:`numpy.linalg.eigvals` of :func:`hrcmap.sim.system_matrices` or the linear
        kind's A), ``response`` (``t`` and one array per state / ``F``; the run's scenario,
        through :func:`hrcmap.sim.simulate` or the linear kind's exact ZOH), ``certificate``
        (:func:`hrcmap.analysis.certify_point`: status, decay rate, P) and ``notes``
        (what the kind cannot show). Entries the kind cannot give are None.
        """
        values = self.base_values(i, j, override)
        out = {"values": values, "eigenvalues": None, "response": None, "certificate": None,
               "notes": [], "scenario": None,
               "stored": {k: v[j, i] for k, v in self.variables.items()}}
        A = None
        if self.coupled:
            from ..sim import CoupledParams, system_matrices
            from ..sim._params import MODEL_FIELDS

            p = CoupledParams(**{k: values[k] for k in MODEL_FIELDS})
            A = system_matrices(p, self.environment)[0]
            out["response"], out["scenario"] = self._coupled_response(values)
            if self.cfg.simulate is not None and self.kind.scenario(self.cfg).switched:
                out["notes"].append("eigenvalues and certificate are of the point's own gains; "
                                    "the switched scenario moves them over time")
        elif self.linear:
            A, b, x0, states = self._linear_matrices(values)
            if A is not None and self.cfg.simulate is not None:
                out["response"] = self._linear_response(A, b, x0, states)
                out["scenario"] = (f"x' = A x + b from x0, {self.cfg.simulate['duration']:g} s "
                                   f"at dt = {self.cfg.simulate['dt']:g} s")
            elif A is not None:
                out["notes"].append("the run has no [simulate] table: no response")
        else:
            out["notes"].append(f"kind '{self.kind.name}' gives no linear model: no "
                                "eigenvalues, response or certificate")
        if A is not None:
            from ..analysis import certify_point

            out["A"] = A
            out["eigenvalues"] = np.linalg.eigvals(A)
            if self.kind.can("certificates"):
                c = certify_point(A)
                out["certificate"] = {"status": c.status, "decay_rate": c.decay_rate,
                                      "decay_bound": c.details.get("decay_bound"),
                                      "P": None if c.P is None else np.asarray(c.P)}
        return out

    def scenario_options(self) -> tuple[dict, str]:
        """The run's ``[simulate]`` settings, or the kind's defaults (a step) if it has
        none; and a phrase saying which."""
        if self.cfg.simulate is not None:
            return self.cfg.simulate, f"the run's scenario '{self.cfg.simulate['scenario']}'"
        return self.kind.options({}), "the default step scenario (the run stores no [simulate])"

    def _coupled_response(self, values: dict[str, float]):
        from ..sim import CoupledParams, SwitchRules
        from ..sim._params import MODEL_FIELDS, SWITCH_FIELDS
        from ..sim._scenarios import SCENARIOS
        from ..sim._simulate import simulate

        opts, phrase = self.scenario_options()
        scen = SCENARIOS[opts["scenario"]]
        p = CoupledParams(**{k: np.array([values[k]]) for k in MODEL_FIELDS})
        rules = SwitchRules(**{k: np.array([values[k]]) for k in SWITCH_FIELDS})
        _, traj = simulate(p, rules, duration=opts["duration"], dt=opts["dt"],
                           environment=self.environment, integrator=opts["integrator"],
                           switched=scen.switched, decimate=opts.get("decimate"),
                           trajectory=True)
        resp = {"t": np.asarray(traj["t"], dtype=float)}
        for k in ("x_R", "x_H", "F"):
            resp[k] = np.asarray(traj[k], dtype=float).reshape(-1)
        return resp, phrase

    def _linear_matrices(self, values):
        vals = {k: np.array([v]) for k, v in values.items()}
        states = self.kind.states(self.cfg)
        for g in self.kind.groups(vals, self.cfg):
            if len(g.index):
                names = [s for s, c in zip(states, g.columns, strict=True) if c is not None]
                return (np.asarray(g.A[0], float), np.asarray(g.b[0], float),
                        np.asarray(g.x0[0], float), names)
        return None, None, None, []

    def _linear_response(self, A, b, x0, states):
        from scipy.linalg import expm

        dur, dt = self.cfg.simulate["duration"], self.cfg.simulate["dt"]
        n_steps = int(round(dur / dt))
        dec = max(1, math.ceil(n_steps / _MAX_SAMPLES))
        n = len(x0)
        M = np.zeros((n + 1, n + 1))
        M[:n, :n], M[:n, n] = A * dt * dec, b * dt * dec
        E = expm(M)  # exact zero-order hold over `dec` steps (x' = A x + b, b constant)
        xs = [x0]
        for _ in range(n_steps // dec):
            xs.append(E[:n, :n] @ xs[-1] + E[:n, n])
        X = np.array(xs)
        resp = {"t": np.arange(len(xs)) * dt * dec}
        for k, s in enumerate(states):
            resp[s] = X[:, k]
        return resp


# --------------------------------------------------------------------------- the page


def _palette(kind: str, n_int: int = 2):
    from bokeh.palettes import Category10, RdBu11, Viridis256

    if kind == "bool":
        return ("#d62728", "#2ca02c")
    if kind == "int":
        return tuple(Category10[10][k % 10] for k in range(max(n_int, 1)))
    if kind == "div":
        return RdBu11  # Bokeh's order: low (negative, decaying) blue, high red
    return Viridis256


def _table(rows) -> str:
    body = "".join(f"<tr><th style='text-align:left;padding-right:8px'>{html.escape(a)}</th>"
                   f"<td style='font-family:monospace'>{b}</td></tr>" for a, b in rows)
    return f"<table style='font-size:12px;border-collapse:collapse'>{body}</table>"


def _complex(z: complex) -> str:
    z = complex(z)
    return f"{z.real!r} {'+' if z.imag >= 0 else '-'} {abs(z.imag)!r}j"


def make_document(doc, ex: Explorer) -> None:
    """Fill the Bokeh document `doc` of one browser session with the explore page.

    **Arguments:**

    - `doc`: the session's :class:`bokeh.document.Document`.
    - `ex`: the run's :class:`Explorer` (shared by every session; read only).

    Models carry names the browser tests look up: ``map``, ``cells``, ``eigs``,
    ``eig_plot``, ``response``, ``force``, ``info``, ``variable``, ``parameter``,
    ``slider``.
    """
    from bokeh.events import Tap
    from bokeh.layouts import column, row
    from bokeh.models import (
        ColorBar,
        ColumnDataSource,
        Div,
        FixedTicker,
        HoverTool,
        LinearColorMapper,
        Range1d,
        Select,
        Slider,
        Span,
    )
    from bokeh.plotting import figure

    var0 = ex.default_variable()
    cells = ex.cells()
    vals, lo, hi, pk = ex.colour_values(var0)
    cells["color"] = vals
    src = ColumnDataSource(cells, name="cells")
    mapper = LinearColorMapper(palette=_palette(pk, int(hi - lo)), low=lo, high=hi,
                               nan_color="#bbbbbb")
    ylabel = ex.y if ex.y else ""
    fig = figure(name="map", width=620, height=500, x_axis_label=_axis_label(ex, ex.x),
                 y_axis_label=_axis_label(ex, ex.y) if ex.y else "",
                 x_axis_type="log" if ex.xlog else "linear",
                 y_axis_type="log" if ex.ylog else "linear",
                 tools="pan,wheel_zoom,box_zoom,reset,save", title=f"{var0}",
                 x_range=(float(cells["left"].min()), float(cells["right"].max())),
                 y_range=(float(cells["bottom"].min()), float(cells["top"].max())))
    if not ex.y:
        fig.yaxis.visible = False
    quads = fig.quad(left="left", right="right", bottom="bottom", top="top", source=src,
                     fill_color={"field": "color", "transform": mapper}, line_color=None)
    tips = [(ex.x, "@cx{%0.6g}")] + ([(ylabel, "@cy{%0.6g}")] if ex.y else [])
    tips += [(k, f"@{{s_{k}}}") for k in ex.variables]
    fig.add_tools(HoverTool(renderers=[quads], tooltips=tips,
                            formatters={"@cx": "printf", "@cy": "printf"}))
    bar = ColorBar(color_mapper=mapper, title=_unit_title(ex, var0), width=12,
                   ticker=FixedTicker(ticks=[]))
    _bar_ticks(bar, pk, lo, hi)
    fig.add_layout(bar, "right")
    styles = {"exact": ("black", "solid", "exact stability boundary"),
              "criterion": ("#d62728", "dashed", "paper criterion boundary (det S = 0)"),
              "modes": ("#444444", "dotted", "mode boundaries")}
    for key, lines in ex.overlays().items():
        if lines["xs"]:
            color, dash, label = styles[key]
            fig.multi_line(xs=lines["xs"], ys=lines["ys"], line_color=color, line_dash=dash,
                           line_width=2, legend_label=label, name=f"overlay_{key}")
    if fig.legend:
        fig.legend.label_text_font_size = "9pt"
        fig.add_layout(fig.legend[0], "below")  # off the map, which it would hide
    labels = ex.mode_labels()
    if labels["text"]:
        fig.text("x", "y", text="text", source=ColumnDataSource(labels, name="mode_labels"),
                 text_align="center", text_baseline="middle", text_font_style="bold",
                 text_font_size="13pt", text_color="#222222")
    sel = ColumnDataSource({"x": [], "y": []}, name="selected")
    fig.scatter("x", "y", source=sel, size=14, fill_color=None, line_color="white",
                line_width=3)

    eigs = ColumnDataSource({"re": [], "im": []}, name="eigs")
    # Explicit ranges, set on each update: empty auto-ranges warn in the browser console.
    efig = figure(name="eig_plot", width=420, height=300, title="eigenvalues of A",
                  x_axis_label="Re λ (1/s)", y_axis_label="Im λ (1/s)",
                  tools="pan,wheel_zoom,reset", x_range=Range1d(-1, 1), y_range=Range1d(-1, 1))
    efig.add_layout(Span(location=0, dimension="height", line_color="#888", line_dash="dashed"))
    efig.scatter("re", "im", source=eigs, size=9, marker="x", line_width=2)
    resp = ColumnDataSource({"xs": [], "ys": [], "label": [], "color": []}, name="response")
    rfig = figure(name="response_plot", width=420, height=230, title="response",
                  x_axis_label="t (s)", y_axis_label="position (m)", tools="pan,wheel_zoom,reset",
                  x_range=Range1d(0, 1), y_range=Range1d(-1, 1))
    rfig.multi_line("xs", "ys", source=resp, line_color="color", legend_field="label",
                    line_width=2)
    force = ColumnDataSource({"t": [], "F": []}, name="force")
    ffig = figure(name="force_plot", width=420, height=200, x_axis_label="t (s)",
                  y_axis_label="F (N)", tools="pan,wheel_zoom,reset", x_range=rfig.x_range,
                  y_range=Range1d(-1, 1))
    ffig.line("t", "F", source=force, line_width=2, color="#9467bd")
    ffig.visible = ex.coupled
    efig.visible = rfig.visible = ex.coupled or ex.linear  # what the kind can show

    info = Div(name="info", width=420, text=_intro(ex))
    variable = Select(name="variable", title="variable", value=var0,
                      options=list(ex.variables), width=200)
    params = ex.slider_parameters()
    p0 = DEFAULT_PARAMETER if DEFAULT_PARAMETER in params else params[0]
    parameter = Select(name="parameter", title="slider moves", value=p0, options=params,
                       width=140)
    slider = Slider(name="slider", title=p0, start=0.0, end=1.0, value=0.5, step=0.01,
                    width=260, disabled=True, format="0[.]0000")
    state = {"ij": None, "busy": False}
    colors = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#8c564b", "#e377c2")

    def show(override=None):
        i, j = state["ij"]
        r = ex.point(i, j, override)
        ev = r["eigenvalues"]
        eigs.data = ({"re": ev.real.tolist(), "im": ev.imag.tolist()} if ev is not None
                     else {"re": [], "im": []})
        if ev is not None:
            _fit(efig.x_range, np.append(ev.real, 0.0))
            _fit(efig.y_range, np.append(ev.imag, [-1.0, 1.0]))
        rs = r["response"]
        if rs is not None:
            names = [k for k in rs if k not in ("t", "F")]
            resp.data = {"xs": [rs["t"]] * len(names), "ys": [rs[k] for k in names],
                         "label": names, "color": list(colors[:len(names)])}
            force.data = ({"t": rs["t"], "F": rs["F"]} if "F" in rs
                          else {"t": [], "F": []})
            _fit(rfig.x_range, rs["t"], pad=0.0)
            _fit(rfig.y_range, np.concatenate([rs[k] for k in names] or [[0.0]]))
            if "F" in rs:
                _fit(ffig.y_range, rs["F"])
        else:
            resp.data = {"xs": [], "ys": [], "label": [], "color": []}
            force.data = {"t": [], "F": []}
        info.text = _point_html(ex, i, j, r, override)

    def on_tap(event):
        i = _nearest(ex.xs, event.x, ex.xlog)
        j = _nearest(ex.ys, event.y, ex.ylog) if ex.y else 0
        state["ij"] = (i, j)
        sel.data = {"x": [ex.xs[i]], "y": [ex.ys[j]]}
        reset_slider()
        show()

    def reset_slider():
        i, j = state["ij"]
        name = parameter.value
        v = ex.base_values(i, j)[name]
        start, end = ex.slider_range(name, v)
        state["busy"] = True  # the range and value below are not a user's move
        slider.update(title=name, start=start, end=end, step=(end - start) / 200,
                      value=v, disabled=False)
        state["busy"] = False

    def on_slider(attr, old, new):
        if state["busy"] or state["ij"] is None:
            return
        show({parameter.value: float(new)})

    def on_parameter(attr, old, new):
        if state["ij"] is not None:
            reset_slider()
            show()

    def on_variable(attr, old, new):
        v, low, high, kind = ex.colour_values(new)
        src.data["color"] = v
        mapper.update(palette=_palette(kind, int(high - low)), low=low, high=high)
        bar.title = _unit_title(ex, new)
        _bar_ticks(bar, kind, low, high)
        fig.title.text = new

    parameter.visible = slider.visible = ex.coupled or ex.linear
    fig.on_event(Tap, on_tap)
    slider.on_change("value_throttled", on_slider)
    parameter.on_change("value", on_parameter)
    variable.on_change("value", on_variable)
    header = Div(text=_header(ex), width=1060)
    doc.title = f"hrcmap explore: {ex.run.path.name}"
    doc.add_root(column(header, row(column(variable, fig),
                                    column(row(parameter, slider), efig, rfig, ffig, info))))


def _fit(rng, v, pad: float = 0.08) -> None:
    """Set a Range1d to the finite extent of `v` with a margin."""
    v = np.asarray(v, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return
    lo, hi = float(v.min()), float(v.max())
    d = (hi - lo) or max(abs(hi), 1.0)
    rng.update(start=lo - pad * d, end=hi + pad * d)


def _bar_ticks(bar, kind: str, low: float, high: float) -> None:
    """Ticks of the colour bar (one FixedTicker, updated in place): a bool map names its
    two colours False/True; any other gets about six round values in [low, high]."""
    from matplotlib.ticker import MaxNLocator

    if kind == "bool":
        ticks, names = [0.25, 0.75], {0.25: "False", 0.75: "True"}
    else:
        steps = [1, 2, 5, 10]
        ticks = [float(t) for t in MaxNLocator(6, steps=steps, integer=kind == "int")
                 .tick_values(low, high) if low <= t <= high]
        names = {}
    bar.ticker.ticks = ticks
    bar.major_label_overrides = names


def _axis_label(ex: Explorer, name: str | None) -> str:
    if not name:
        return ""
    unit = ex.kind.parameters()[name].unit if name in ex.kind.parameters() else ""
    return f"{name} ({unit})" if unit else name


def _unit_title(ex: Explorer, var: str) -> str:
    u = ex.units.get(var, "")
    return f"{var} ({u})" if u and u != "1" else var


def _nearest(c: np.ndarray, v: float, log: bool) -> int:
    if log and v > 0:
        return int(np.argmin(np.abs(np.log(c) - math.log(v))))
    return int(np.argmin(np.abs(c - v)))


def _header(ex: Explorer) -> str:
    held = ", ".join(f"{k} = {v:g}" for k, v in ex.held.items())
    able = []
    if ex.coupled or ex.linear:
        able.append("click a point for its eigenvalues, response and certificate; the slider "
                    "moves one parameter")
    else:
        able.append(f"kind '{ex.kind.name}' has no linear model: the map and hover only")
    return (f"<h3 style='margin:4px 0'>hrcmap explore: {html.escape(str(ex.run.path))}</h3>"
            f"<div style='font-size:12px'>kind <b>{html.escape(ex.kind.name)}</b>, "
            f"environment {html.escape(ex.environment)}, grid "
            f"{' × '.join(str(n) for n in ex.cfg.shape)} over {', '.join(ex.cfg.dims)}"
            + (f"; held at {html.escape(held)}" if held else "")
            + f". Hover shows every stored variable; {able[0]}.</div>")


def _intro(ex: Explorer) -> str:
    return "<i>click a grid point on the map</i>"


def _point_html(ex: Explorer, i: int, j: int, r: dict, override) -> str:
    where = f"{ex.x} = {float(ex.xs[i])!r}" + (f", {ex.y} = {float(ex.ys[j])!r}" if ex.y else "")
    rows = [("grid point", html.escape(f"i = {i}, j = {j}: {where}"))]
    if override:
        rows.append(("moved", html.escape(", ".join(f"{k} = {v!r}" for k, v in
                                                     override.items()))))
    ev = r["eigenvalues"]
    if ev is not None:
        order = np.lexsort((ev.imag, ev.real))
        rows.append(("eigenvalues", "<br>".join(
            f"<span class='eig'>{_complex(z)}</span>" for z in ev[order])))
    c = r["certificate"]
    if c is not None:
        rows.append(("certificate", html.escape(str(c["status"]))))
        rows.append(("decay rate", "none" if c["decay_rate"] is None
                     else f"{c['decay_rate']:.6g} 1/s (sup {c['decay_bound']:.6g})"))
        if c["P"] is not None:
            rows.append(("P", "<br>".join(" ".join(f"{a: .4g}" for a in row)
                                          for row in c["P"])))
    if r["scenario"]:
        rows.append(("response", html.escape(r["scenario"])))
    for n in r["notes"]:
        rows.append(("note", html.escape(n)))
    return _table(rows)


# --------------------------------------------------------------------------- serving


def check_address(host: str, port: int) -> tuple[str, int]:
    """Check that `host`:`port` can be listened on now, before anything is served.

    **Arguments:**

    - `host`: a name or address of this machine (127.0.0.1 by default on the CLI).
    - `port`: a TCP port; 0 picks a free one.

    **Returns:** ``(host, port)`` with the port resolved. Raises :class:`InputError`
    (``--host``: unknown or not this machine's; ``--port``: in use or not allowed).
    """
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise InputError("--host", f"cannot resolve '{host}' ({exc.args[-1]})") from None
    family, _, _, _, addr = infos[0]
    s = socket.socket(family, socket.SOCK_STREAM)
    try:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(addr)
        port = s.getsockname()[1]
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise InputError("--port", f"port {port} on {host} is in use; give another "
                                       "(--port 0 picks a free one)") from None
        if exc.errno == errno.EACCES:
            raise InputError("--port", f"port {port} needs privileges; use one above "
                                       "1023") from None
        raise InputError("--host", f"cannot listen on '{host}': {exc.strerror}") from None
    finally:
        s.close()
    return host, port


def serve(ex: Explorer, host: str = "127.0.0.1", port: int = 8050,
          ready: Callable[[str], Any] | None = None) -> None:
    """Serve the explore page of `ex` at http://HOST:PORT/ until SIGINT or SIGTERM.

    **Arguments:**

    - `ex`: the run's :class:`Explorer`.
    - `host`, `port`: where to listen (checked by :func:`check_address`).
    - `ready`: called with the page's URL once the server listens.
    """
    from bokeh.application import Application
    from bokeh.application.handlers.function import FunctionHandler
    from bokeh.server.server import Server

    host, port = check_address(host, port)
    origins = sorted({f"{host}:{port}", f"localhost:{port}", f"127.0.0.1:{port}"})
    try:
        server = Server({"/": Application(FunctionHandler(lambda doc: make_document(doc, ex)))},
                        address=host, port=port, allow_websocket_origin=origins,
                        num_procs=1)
    except SystemExit:  # bokeh exits when it cannot bind (taken since the check)
        raise InputError("--port", f"port {port} on {host} is in use; give another") from None
    server.start()
    loop = server.io_loop

    def stop(signum, frame):
        loop.add_callback_from_signal(loop.stop)

    # Explicit handlers: a process started in the background inherits SIGINT ignored, and
    # SIGTERM (a service manager, a test) should stop the server cleanly too.
    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    url_host = f"[{host}]" if ":" in host else host
    try:
        if ready is not None:
            ready(f"http://{url_host}:{port}/")
        loop.start()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        server.stop()
