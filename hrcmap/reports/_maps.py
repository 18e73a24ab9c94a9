"""Maps of a sweep: one variable over one or two swept parameters, with the exact
stability boundary, the paper's criterion boundary and the mode regions overlaid."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._errors import InputError, suggest
from .._io import atomic_path

__all__ = ["plot_map", "map_figure"]

_LABELS = {"force_eq": "|F_eq| (N)", "force_peak": "peak |F| (N)",
           "force_final": "|F(T)| (N)", "spectral_abscissa": "max Re λ (1/s)"}


def _matplotlib():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _values(ds, variable):
    da = ds[variable]
    v = np.asarray(da.values)
    if v.dtype == bool:
        v = v.astype(float)
    elif "force" in variable:
        v = np.abs(v.astype(float))
    return v.astype(float)


def map_figure(ds, variable: str):
    """Build the figure of `variable` (a matplotlib Figure). Fails clearly on bad input.

    **Arguments:**

    - `ds`: a run's dataset (:func:`hrcmap.sweeps.open_run`) with one or two swept
      dimensions of size > 1.
    - `variable`: the data variable to draw; the exact stability boundary, the paper's
      criterion boundary and the mode regions are overlaid where present.

    **Returns:** a matplotlib Figure. **Raises:** :class:`hrcmap.InputError` for an
    unknown variable or a wrong number of swept dimensions.
    """
    if variable not in ds.data_vars:
        raise InputError("VARIABLE", f"'{variable}' is not in the run"
                         + suggest(variable, list(ds.data_vars))
                         + f"; it has {', '.join(ds.data_vars)}")
    dims = [d for d in ds[variable].dims if ds.sizes[d] > 1]
    ds = ds.squeeze([d for d in ds[variable].dims if ds.sizes[d] == 1])
    plt = _matplotlib()
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    label = _LABELS.get(variable, f"{variable} ({ds[variable].attrs.get('units', '')})")
    if len(dims) == 2:
        x, y = dims
        v = _values(ds, variable).T if ds[variable].dims == (x, y) else _values(ds, variable)
        X, Y = ds[x].values, ds[y].values
        mesh = ax.pcolormesh(X, Y, np.ma.masked_invalid(v), shading="auto", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label=label)
        overlays = [("stable", "k", "-", "exact stability boundary"),
                    ("criterion_stable", "tab:red", "--", "paper criterion (det S = 0)")]
        handles = []
        for name, color, style, text in overlays:
            if name in ds and np.ptp(_values(ds, name)) > 0:
                ax.contour(X, Y, _values(ds, name).T, levels=[0.5], colors=color,
                           linestyles=style, linewidths=1.6)
                handles.append(plt.Line2D([], [], color=color, linestyle=style, label=text))
        if "mode" in ds:
            m = np.asarray(ds["mode"].values, dtype=float).T
            ax.contour(X, Y, m, levels=[0.5, 1.5, 2.5, 3.5], colors="w", linestyles=":",
                       linewidths=1.0)
            handles.append(plt.Line2D([], [], color="0.6", linestyle=":",
                                      label="mode boundaries"))
            for mode, name in [(1, "I"), (2, "II"), (3, "III"), (4, "IV")]:
                sel = m == mode
                if sel.any():
                    jj, ii = np.nonzero(sel)
                    k = len(ii) // 2
                    ax.text(X[ii[k]], Y[jj[k]], name, color="w", ha="center", va="center",
                            fontsize=11, weight="bold")
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        if handles:
            ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.8)
    elif len(dims) == 1:
        (x,) = dims
        X = ds[x].values
        ax.plot(X, _values(ds, variable), color="tab:blue", label=label)
        if "stable" in ds:
            st = _values(ds, "stable") > 0.5
            ax.fill_between(X, 0, 1, where=st, transform=ax.get_xaxis_transform(),
                            color="tab:green", alpha=0.12, label="exactly stable")
        if "criterion_stable" in ds:
            cr = _values(ds, "criterion_stable") > 0.5
            edges = X[1:][np.diff(cr.astype(int)) != 0]
            for i, e in enumerate(edges):
                ax.axvline(e, color="tab:red", linestyle="--",
                           label="paper criterion boundary" if i == 0 else None)
        ax.set_xlabel(x)
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
    else:
        raise InputError("VARIABLE", f"'{variable}' has {len(dims)} swept dimensions; plot "
                                     "maps of one or two (select a slice with --set)")
    ax.set_title(ds[variable].attrs.get("description", variable), fontsize=9)
    return fig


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
