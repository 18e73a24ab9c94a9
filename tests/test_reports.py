"""Reports (issue 5): ``hrcmap report`` (HTML + PDF), ``hrcmap reproduce zhao2023``, and
figures checked by the data they draw, not by pixels."""

import base64
import html
import json
import re
import shutil
import tomllib
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pypdf
import pytest
from click.testing import CliRunner

from hrcmap._errors import InputError
from hrcmap.analysis import critical_theta
from hrcmap.reports import (
    force_figure,
    pdf_plan,
    reproduce_zhao2023,
    run_document,
    stability_figure,
    theta_figure,
    write_document,
)
from hrcmap.sweeps import apply_set, example_text, open_run, parse_config, run_sweep

# --------------------------------------------------------------------------- fixtures


def _sweep(example, sets, out):
    cfg = parse_config(apply_set(tomllib.loads(example_text(example)), sets))
    run_sweep(cfg, out, progress=False)
    return out


@pytest.fixture(scope="module")
def run4(tmp_path_factory):
    """A reduced zhao2023-fig4 run (11 x 16, 1 s step simulation; a state beyond 1 m counts
    as diverged, so that the fast-growing points diverge within the second)."""
    return _sweep("zhao2023-fig4", ["sweep.K_Rp.num=11", "sweep.K_Rf.num=16",
                                    "simulate.duration=1.0", "diverge_bound=1.0"],
                  tmp_path_factory.mktemp("reports") / "fig4")


@pytest.fixture(scope="module")
def run5(tmp_path_factory):
    """A reduced zhao2023-fig5 run (theta_mod only, no simulation)."""
    cfg = tomllib.loads(example_text("zhao2023-fig5"))
    cfg.pop("simulate")
    cfg["sweep"]["theta_mod"]["num"] = 61
    out = tmp_path_factory.mktemp("reports") / "fig5"
    run_sweep(parse_config(cfg), out, progress=False)
    return out


def _cli():
    """A group like hrcmap.cli's (InputError -> one stderr line, exit 2) with our commands."""
    from hrcmap.cli import _Group, report, reproduce

    group = _Group()
    group.add_command(report.command)
    group.add_command(reproduce.command)
    return group


def invoke(*args):
    return CliRunner().invoke(_cli(), [str(a) for a in args], catch_exceptions=False)


# --------------------------------------------------------------------------- checkers


class _Html(HTMLParser):
    def __init__(self):
        super().__init__()
        self.imgs, self.urls, self.ids, self.text = [], [], set(), []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.imgs.append(a)
        for k in ("src", "href"):
            if k in a:
                self.urls.append(a[k])
        if "id" in a:
            self.ids.add(a["id"])

    def handle_data(self, data):
        self.text.append(data)


def _norm(s):
    return " ".join(str(s).split())


def check_html(path, doc):
    text = Path(path).read_text(encoding="utf-8")
    p = _Html()
    p.feed(text)
    p.close()
    figs = doc.figures
    assert len(p.imgs) == len(figs)
    for img in p.imgs:
        assert img["src"].startswith("data:image/png;base64,")
        assert base64.b64decode(img["src"].split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    for url in p.urls:
        assert not url.lower().startswith(("http://", "https://", "//")), url
    # Outside the inline scripts (Bokeh's bundled JavaScript names URLs it never loads).
    markup = re.sub(r"<script\b.*?</script>", "", text, flags=re.S)
    assert "http://" not in markup.replace('"http://www.w3.org', "") and "https://" not in markup
    body = _norm(html.unescape(" ".join(p.text)))
    for f in figs:
        assert f"fig-{f.key}" in p.ids
        assert _norm(f.caption) in body
    return body


def check_pdf(path, doc, n_pages=None):
    reader = pypdf.PdfReader(str(path))
    plan = pdf_plan(doc) if n_pages is None else None
    expected = len(plan) if plan is not None else n_pages
    assert len(reader.pages) == expected
    assert expected >= 1 + len(doc.figures)
    text = _norm(" ".join(pg.extract_text() for pg in reader.pages))
    for f in doc.figures:
        assert _norm(f.caption) in text, f.key
    return text


def text_page_fill(doc):
    """How full each text page of the PDF plan is (fraction of a page's text height)."""
    from hrcmap.reports import _document as doc_mod

    cap = doc_mod._TEXT_TOP - doc_mod._TEXT_BOTTOM
    return [doc_mod._height(p["lines"]) / cap for p in pdf_plan(doc) if p["kind"] == "text"]


def check_css(path):
    """Tables scroll inside their box and long cells wrap: nothing overflows a narrow
    (800 px) window."""
    text = Path(path).read_text(encoding="utf-8")
    css = text[text.index("<style>"):text.index("</style>")]
    rules = {sel.strip(): body for sel, body in
             (r.split("{", 1) for r in css.replace("<style>", "").split("}") if "{" in r)}
    table = rules["table"].replace(" ", "")
    assert "display:block" in table and "max-width:100%" in table
    assert "overflow-x:auto" in table
    assert "overflow-wrap:anywhere" in rules["th, td"].replace(" ", "")
    assert "max-width:100%" in rules["img"].replace(" ", "")


def contour_vertices(fig, gid):
    ax = fig.axes[0]
    cs = [c for c in ax.collections if c.get_gid() == gid]
    assert len(cs) == 1, gid
    return {(round(a, 9), round(b, 9)) for p in cs[0].get_paths() for a, b in p.vertices}


def level_set_midpoints(ds, var, x, y):
    """Midpoints of the grid edges across which the 0/1 field `var` changes: where a
    level-0.5 contour of it must pass."""
    X, Y = ds[x].values, ds[y].values
    S = np.asarray(ds[var].transpose(y, x).values).astype(int)
    mids = set()
    for j in range(S.shape[0]):
        for i in range(S.shape[1] - 1):
            if S[j, i] != S[j, i + 1]:
                mids.add((round((X[i] + X[i + 1]) / 2, 9), round(Y[j], 9)))
    for j in range(S.shape[0] - 1):
        for i in range(S.shape[1]):
            if S[j, i] != S[j + 1, i]:
                mids.add((round(X[i], 9), round((Y[j] + Y[j + 1]) / 2, 9)))
    return mids


# --------------------------------------------------------------------------- figures


#: The paper's human values (Z23 section 4) and hrcmap's K_Rd, as the fig4/fig5 examples.
PAPER = dict(K_Hp=10.0, K_Hd=50.0, K_Hf=10.0, K_HR=30.0, K_Rd=10.0)


def _abscissa(K_Rp, K_Rf, K_Rd=10.0, K_Hp=10.0, K_Hd=50.0, K_Hf=10.0, K_HR=30.0):
    """max Re λ of the coupled model's A (model.md §1), written out here, numpy eigvals."""
    A = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0],
                  [-K_Rp - K_Rf * K_HR, -K_Rf * K_HR, -K_Rd, 0.0],
                  [-K_Hf * K_HR, -K_Hp - K_Hf * K_HR, 0.0, -K_Hd]])
    return float(np.linalg.eigvals(A).real.max())


def _root(g, lo, hi):
    """Bisection of a sign change of g on [lo, hi] (to 1e-12 of the interval)."""
    glo = np.sign(g(lo))
    assert glo != np.sign(g(hi))
    for _ in range(60):
        m = (lo + hi) / 2
        lo, hi = (m, hi) if np.sign(g(m)) == glo else (lo, m)
    return (lo + hi) / 2


def _edge_errors(ds, vertices, x="K_Rp", y="K_Rf"):
    """For each contour vertex on a grid edge: the distance to the true root of max Re λ
    on that edge, in units of the edge's length, and the same for the edge's midpoint."""
    X, Y = ds[x].values, ds[y].values
    st = ds["stable"].transpose(y, x).values
    errs, mids = [], []
    for a, b in vertices:
        if np.isclose(X, a, atol=1e-9).any() and np.isclose(Y, b, atol=1e-9).any():
            assert abs(_abscissa(a, b)) < 1e-9  # a grid point on the boundary (the origin)
            continue
        if np.isclose(X, a, atol=1e-9).any():
            i = int(np.argmin(abs(X - a)))
            j = int(np.searchsorted(Y, b))
            assert st[j - 1, i] != st[j, i]  # the vertex sits where the verdict changes
            lo, hi, pt = Y[j - 1], Y[j], b
            r = _root(lambda t, a=a: _abscissa(a, t), lo, hi)
        else:
            j = int(np.argmin(abs(Y - b)))
            i = int(np.searchsorted(X, a))
            assert st[j, i - 1] != st[j, i]
            lo, hi, pt = X[i - 1], X[i], a
            r = _root(lambda t, b=b: _abscissa(t, b), lo, hi)
        errs.append(abs(pt - r) / (hi - lo))
        mids.append(abs((lo + hi) / 2 - r) / (hi - lo))
    return np.array(errs), np.array(mids)


def test_stability_map_draws_the_exact_boundary_sub_grid(run4):
    ds = open_run(run4).load()
    f = stability_figure(ds)
    try:
        # The exact boundary is the level 0 of the continuous max Re λ: each vertex lies
        # within a fifth of a cell of the true root (numpy eigvals, bisection); the cell
        # midpoints (a contour of the 0/1 verdict) are 3 times worse on average.
        v = contour_vertices(f.figure, "exact_boundary")
        assert len(v) >= 10 and v == f.data["exact_vertices"]
        errs, mids = _edge_errors(ds, v)
        assert errs.max() < 0.2 and errs.mean() < 0.1 and mids.mean() > 3 * errs.mean()
        # The paper's criterion det S = 0 (Z23 eq. 26, closed form, linear in the gains):
        # its contour is exact.
        p = PAPER
        for a, b in contour_vertices(f.figure, "criterion_boundary"):
            det = (a + b * p["K_HR"]) * (p["K_Hp"] + p["K_Hf"] * p["K_HR"]) \
                - b * p["K_HR"] * p["K_Hf"] * p["K_HR"]
            assert abs(det) < 1e-9 * (1 + abs(a) + abs(b)) * 400
        # The colour field is the dataset's boundary class, with a discrete legend.
        ax = f.figure.axes[0]
        assert len(f.figure.axes) == 1  # no colour bar
        mesh = [c for c in ax.collections if type(c).__name__ == "QuadMesh"][0]
        b = ds["boundary"].transpose("K_Rf", "K_Rp").values
        np.testing.assert_array_equal(np.asarray(mesh.get_array()).reshape(b.shape), b)
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert {"exactly stable", "unstable, criterion agrees (det S ≤ 0)",
                "unstable, paper criterion says stable (det S > 0)"} <= set(labels)
        flutter = ds["criterion_stable"].values & ~ds["stable"].values
        assert flutter.any() and f.data["flutter_fraction"] == pytest.approx(flutter.mean())
        # Mode boundaries: the rays theta = eps, pi/2 - eps, pi/2 from the origin.
        rays = [c for c in ax.collections if c.get_gid() == "mode_boundaries"][0]
        for seg, th in zip(rays.get_segments(), [0.1, np.pi / 2 - 0.1, np.pi / 2],
                           strict=True):
            ang = np.arctan2(seg[1:, 0], seg[1:, 1])
            np.testing.assert_allclose(ang, th, atol=1e-12)
        # Units on both axes; the mode labels do not overlap.
        assert ax.get_xlabel() == "K_Rp (1/s²)" and ax.get_ylabel() == "K_Rf (m/(N·s²))"
        pos = [(fx, fy) for _, fx, fy in f.data["mode_labels"]]
        assert len(pos) == 4
        assert min(np.hypot(a[0] - b[0], a[1] - b[1]) for k, a in enumerate(pos)
                   for b in pos[k + 1:]) >= 0.06
    finally:
        f.close()


def test_force_map_log_scale_with_masked_classes(run4):
    from matplotlib.colors import LogNorm

    ds = open_run(run4).load()
    f = force_figure(ds)
    try:
        ax = f.figure.axes[0]
        mesh = [c for c in ax.collections if c.get_gid() == "values"][0]
        want = np.abs(ds["force_eq"].transpose("K_Rf", "K_Rp").values)
        vmin, vmax = f.data["vmin"], f.data["vmax"]
        pos = want[np.isfinite(want) & (want > 0)]
        assert vmax == pytest.approx(np.percentile(pos, 99)) and 0 < vmin < vmax
        assert isinstance(mesh.norm, LogNorm) and (mesh.norm.vmin, mesh.norm.vmax) == (vmin,
                                                                                      vmax)
        got = np.ma.filled(np.ma.asarray(mesh.get_array()).astype(float), np.nan)
        np.testing.assert_allclose(got.reshape(want.shape), np.maximum(want, vmin),
                                   equal_nan=True)
        # No stable equilibrium: its own colour and legend entry, exactly where eq_exists
        # is false.
        over = [c for c in ax.collections if c.get_gid() == "masked_classes"][0]
        cls = np.ma.getmaskarray(np.ma.asarray(over.get_array())).reshape(want.shape)
        assert np.array_equal(~cls, ~ds["eq_exists"].transpose("K_Rf", "K_Rp").values)
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert "no stable equilibrium" in labels
        assert f.figure.axes[1].get_ylabel() == "|F_eq| (N)"  # the colour bar
        assert f"{vmin:.3g} N to {vmax:.3g} N" in f.caption
    finally:
        f.close()


def test_maps_units_legends_and_scales(run4):
    from matplotlib.colors import TwoSlopeNorm

    from hrcmap.reports._maps import map_data

    ds = open_run(run4).load()
    for var in ("stable", "boundary", "instability", "mode", "switches", "diverged"):
        fig, d = map_data(ds, var)
        try:
            assert d["colorbar_label"] is None and len(fig.axes) == 1, var  # no colour bar
            labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
            vals = np.unique(ds[var].values.astype(int))
            assert len(d["legend"]) == len(vals) and set(d["legend"]) <= set(labels), var
        finally:
            plt_close(fig)
    fig, d = map_data(ds, "spectral_abscissa")
    try:
        mesh = [c for c in fig.axes[0].collections if c.get_gid() == "values"][0]
        assert isinstance(mesh.norm, TwoSlopeNorm) and mesh.norm.vcenter == 0.0
        assert mesh.cmap.name == "RdBu_r"
        assert fig.axes[1].get_ylabel() == "max Re λ (1/s)"
        assert fig.axes[0].get_xlabel() == "K_Rp (1/s²)"
    finally:
        plt_close(fig)
    fig, d = map_data(ds, "force_peak")
    try:
        assert fig.axes[1].get_ylabel() == "peak |F| (N)" and d["norm"] == "log"
        dv = ds["diverged"].transpose("K_Rf", "K_Rp").values
        assert dv.any() and not dv.all()  # diverged points are masked in their own colour
        np.testing.assert_array_equal(d["masks"]["diverged"], dv)
        assert "diverged" in d["legend"]
        mesh = [c for c in fig.axes[0].collections if c.get_gid() == "values"][0]
        shown = np.ma.filled(np.ma.asarray(mesh.get_array()).astype(float), np.nan)
        assert np.all(np.isnan(shown.reshape(dv.shape)[dv]))  # not on the colour scale
        assert np.all(np.isfinite(shown.reshape(dv.shape)[~dv]))
    finally:
        plt_close(fig)
    # settling_time: "never settled" is a class of its own, not the run's duration.
    fig, d = map_data(ds, "settling_time")
    try:
        ts = ds["settling_time"].transpose("K_Rf", "K_Rp").values
        st = ds["stable"].transpose("K_Rf", "K_Rp").values
        # duration = 1.0 s in run4; an unstable point that has not diverged never settles.
        never = np.isfinite(ts) & ((ts >= 0.95) | ~st)
        assert never.any() and not never.all()
        np.testing.assert_array_equal(d["masks"]["never settled"], never)
        assert "never settled (not by 95% of the run)" in d["legend"]
        mesh = [c for c in fig.axes[0].collections if c.get_gid() == "values"][0]
        shown = np.ma.filled(np.ma.asarray(mesh.get_array()).astype(float), np.nan)
        assert np.all(np.isnan(shown.reshape(ts.shape)[never]))
        assert fig.axes[1].get_ylabel() == "settling_time (s)"
    finally:
        plt_close(fig)


def plt_close(fig):
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_log_grid_gets_log_axes(tmp_path):
    from hrcmap.reports._maps import map_data

    cfg = tomllib.loads(example_text("zhao2023-fig4"))
    cfg.pop("simulate")
    cfg["sweep"]["K_Rp"] = {"start": 0.1, "stop": 10.0, "num": 9, "log": True}
    cfg["sweep"]["K_Rf"]["num"] = 7
    run = tmp_path / "log"
    run_sweep(parse_config(cfg), run, progress=False)
    ds = open_run(run).load()
    fig, d = map_data(ds, "stable")
    try:
        ax = fig.axes[0]
        assert ax.get_xscale() == "log" and ax.get_yscale() == "linear"
        # Cells reach the geometric midpoints: the first cell's left edge is
        # 0.1 / sqrt(ratio).
        ratio = 100.0 ** (1 / 8)
        assert ax.get_xlim()[0] == pytest.approx(0.1 / np.sqrt(ratio))
        # The rays stay exact: each drawn point of a ray satisfies atan2(K_Rp, K_Rf) = θ.
        rays = [c for c in ax.collections if c.get_gid() == "mode_boundaries"][0]
        seg = rays.get_segments()[1]
        np.testing.assert_allclose(np.arctan2(seg[1:, 0], seg[1:, 1]), np.pi / 2 - 0.1)
    finally:
        plt_close(fig)


def test_one_dimensional_map_units_and_sub_grid_boundary(run5):
    from hrcmap.reports._maps import map_data

    ds = open_run(run5).load()
    fig, d = map_data(ds, "spectral_abscissa")
    try:
        ax = fig.axes[0]
        assert ax.get_xlabel() == "theta_mod (rad)" and ax.get_ylabel() == "max Re λ (1/s)"
        true = _root(lambda t: _abscissa(10 * np.sin(t), 10 * np.cos(t)), np.pi / 2, 2.0)
        step = float(np.diff(ds.theta_mod.values)[0])
        (exact,) = d["exact_crossings"]
        assert abs(exact - true) < 0.2 * step
        # det S = 0 at the paper's θ_c (Z23 eq. 27): linear interpolation of det S, which
        # is smooth in θ, lands within 1e-3 of a step.
        (crit,) = d["criterion_crossings"]
        assert abs(crit - float(critical_theta(10.0, 10.0, 30.0))) < 1e-2 * step
    finally:
        plt_close(fig)


def test_theta_figure_marks_criterion_and_exact_limits(run5):
    ds = open_run(run5).load()
    thc = float(critical_theta(10.0, 10.0, 30.0))
    f = theta_figure(ds, theta_c=thc)
    try:
        top = f.figure.axes[0]
        line = [ln for ln in top.get_lines() if ln.get_label() == "|F_eq|"][0]
        np.testing.assert_allclose(line.get_ydata(), np.abs(ds["force_eq"].values),
                                   equal_nan=True)
        vert = {round(float(ln.get_xdata()[0]), 9) for ln in top.get_lines()
                if len(set(np.asarray(ln.get_xdata(), float))) == 1}
        exact = f.data["theta_exact"]
        assert round(thc, 9) in vert and {round(float(e), 9) for e in exact} <= vert
        assert len(exact) == 1 and exact[0] < thc  # flutter comes first
        # Sub-grid: within a fifth of a grid step of the true limit (numpy, bisection).
        true = _root(lambda t: _abscissa(10 * np.sin(t), 10 * np.cos(t)), np.pi / 2, thc)
        step = float(np.diff(ds.theta_mod.values)[0])
        assert abs(exact[0] - true) < 0.2 * step
        assert f.figure.axes[1].get_xlabel() == "theta_mod (rad)"
        # Mode labels inside their bands, clear of the vertical lines and of each other.
        bands = {"II": (0, 0.1), "III": (0.1, np.pi / 2 - 0.1), "I": (np.pi / 2 - 0.1,
                                                                      np.pi / 2),
                 "IV": (np.pi / 2, np.pi)}
        pos = dict(f.data["mode_labels"])
        assert set(pos) == set(bands)
        for name, x in pos.items():
            lo, hi = bands[name]
            assert lo < x < hi and min(abs(x - v) for v in [thc, *exact]) > 0.04, name
        assert top.get_xlim() == pytest.approx((0.0, np.pi))
    finally:
        f.close()


# --------------------------------------------------------------------------- report


def test_report_html_and_pdf(run4):
    doc = run_document(run4)
    try:
        titles = [s.title for s in doc.sections]
        assert "Simulation" in titles and "Cross-checks" in titles
        assert not {"Certificates (per point)", "Certificate families",
                    "Validation in MuJoCo"} & set(titles)
        keys = [f.key for f in doc.figures]
        assert {"stability_map", "force_map", "map_spectral_abscissa",
                "map_force_peak"} <= set(keys)
        paths = write_document(doc, run4)
        body = check_html(paths["html"], doc)
        check_css(paths["html"])
        assert "[sweep.K_Rp]" in body and "jax" in body  # configuration and versions
        text = check_pdf(paths["pdf"], doc)
        # No near-empty text pages: short sections share a page (the title page, or the
        # space under a figure).
        assert min(text_page_fill(doc), default=1.0) >= 0.2
        assert "Cross-checks" in text
        checks = [s for s in doc.sections if s.title == "Cross-checks"][0].tables[0].rows
        necessity = [r for r in checks if r[0].startswith("eigenvalues ⇒ paper")][0]
        assert necessity[1] == necessity[2]  # det S > 0 is necessary: 100 %
    finally:
        doc.close()


#: What a report must say wherever it shows the paper's criterion (issue 9).
EQ26_SIGN = "Z23 eq. 26 (and θ_c of eq. 27) is shown in hrcmap's sign convention, F = −K_HR"


def test_report_says_eq26_is_in_hrcmaps_sign_convention(run4, tmp_path):
    doc = run_document(run4)
    try:
        stability = [s for s in doc.sections if s.title == "Stability"][0]
        assert any(EQ26_SIGN in text for _, text in stability.paragraphs)
        caption = [f for f in doc.figures if f.key == "stability_map"][0].caption
        assert EQ26_SIGN in caption and "docs/model.md §1.3" in caption
        body = check_html(write_document(doc, tmp_path, "html")["html"], doc)
        assert body.count(EQ26_SIGN) >= 2  # the section's text and the map's caption
    finally:
        doc.close()


def test_report_cli_and_bad_input(run4, tmp_path):
    res = invoke("report", run4, "--format", "html")
    assert res.exit_code == 0, res.output
    assert (run4 / "report.html").is_file() and f"wrote {run4 / 'report.html'}" in res.output
    res = invoke("report", run4, "--format", "docx")
    assert res.exit_code == 2 and res.stderr.strip().startswith("error: --format:")
    assert len(res.stderr.strip().splitlines()) == 1
    res = invoke("report", tmp_path / "nothing")
    assert res.exit_code == 2 and "error: RUN_DIR:" in res.stderr


def test_report_includes_certificates_and_validation_when_present(run4, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(run4, run)
    ds = open_run(run).load()
    # Per-point certificates as issue 3 writes them: certified implies stable.
    cert = ds["stable"].values & (ds["spectral_abscissa"].values < -0.3)
    decay = np.where(cert, -ds["spectral_abscissa"].values * 0.9, np.nan)
    extra = ds[[]].assign(certified=(ds["stable"].dims, cert),
                          decay_rate=(ds["stable"].dims, decay))
    extra.to_zarr(run / "sweep.zarr", mode="a", consolidated=False)
    (run / "certificates.json").write_text(json.dumps([
        {"name": "mode_III", "kind": "region", "status": "certified", "decay_rate": 0.41,
         "dwell_time": None, "period": None, "notes": "", "details": {}},
        {"name": "switch_I_IV", "kind": "switching", "status": "not_certified",
         "decay_rate": None, "dwell_time": None, "period": None, "notes": ["no common P"],
         "details": {}}]))
    (run / "validation.json").write_text(json.dumps([
        {"label": "deep_stable", "point": {"K_Rp": 5.0, "K_Rf": 3.0},
         "reduced": {"stable": True, "force_eq": 0.05, "growth_rate": float("nan")},
         "mujoco": {"stable": True, "force_eq": 0.051, "growth_rate": float("nan")},
         "agree": True},
        {"label": "flutter_unstable", "point": {"K_Rp": 8.0, "K_Rf": -3.0},
         "reduced": {"stable": False, "force_eq": float("nan"), "growth_rate": 0.8},
         "mujoco": {"stable": False, "force_eq": float("nan"), "growth_rate": 1.5},
         "agree": False}]))
    doc = run_document(run)
    try:
        titles = [s.title for s in doc.sections]
        assert {"Certificates (per point)", "Certificate families",
                "Validation in MuJoCo"} <= set(titles)
        cf = [f for f in doc.figures if f.key == "certified_map"][0]
        classes = cf.data["classes"]
        np.testing.assert_array_equal(classes == 0, cert.T)
        assert cf.data["certified_not_stable"] == 0
        rows = {r[0]: r for r in
                [s for s in doc.sections if s.title == "Cross-checks"][0].tables[0].rows}
        r = rows["certificates ⇒ eigenvalues (certified points)"]
        assert r[1] == str(int(cert.sum())) == r[2]
        assert rows["eigenvalues vs MuJoCo (validated points)"][1:3] == ["2", "1"]
        assert rows["certificate families certified"][1:3] == ["2", "1"]
        # The stability map now also outlines the certified region.
        sf = [f for f in doc.figures if f.key == "stability_map"][0]
        assert contour_vertices(sf.figure, "certified_boundary") == level_set_midpoints(
            ds.assign(certified=(ds["stable"].dims, cert)), "certified", "K_Rp", "K_Rf")
        paths = write_document(doc, run, ["html", "pdf"])
        check_html(paths["html"], doc)
        text = check_pdf(paths["pdf"], doc)
        assert "flutter_unstable" in text and "switch_I_IV" in text
    finally:
        doc.close()


# --------------------------------------------------------------------------- reproduce


def test_reproduce_cli_bad_input(tmp_path):
    res = invoke("reproduce", "zhao2024", "--out", tmp_path / "x", "--quick")
    assert res.exit_code == 2 and "error: PAPER:" in res.stderr and "zhao2023" in res.stderr
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "file").write_text("")
    res = invoke("reproduce", "zhao2023", "--out", tmp_path / "busy", "--quick")
    assert res.exit_code == 2 and "error: --out:" in res.stderr
    assert sorted(p.name for p in (tmp_path / "busy").iterdir()) == ["file"]


def test_reproduce_zhao2023_quick_end_to_end(tmp_path):
    out = tmp_path / "z23"
    res = reproduce_zhao2023(out, quick=True)
    assert res["html"] == out / "report.html" and res["pdf"] == out / "report.pdf"
    keys = ["z23_fig4a", "z23_fig4b", "z23_fig5", "z23_fig6", "z23_fig7", "z23_fig8",
            "z23_fig9"]
    doc = res["document"]
    assert [f.key for f in doc.figures if f.key in keys] == keys
    by_key = {f.key: f for f in doc.figures}
    # The reproduction certifies every fig4 point (and certified implies stable).
    assert "z23_fig4a_certified" in by_key
    ds4c = open_run(out / "fig4")
    assert not np.any(ds4c["certified"].values & ~ds4c["stable"].values)
    assert (out / "certificates.json").is_file()
    check_html(res["html"], doc)
    text = check_pdf(res["pdf"], doc, n_pages=res["pdf_pages"])
    assert text.count("The paper (Fig.") == 7 and text.count("hrcmap finds") == 7
    # The paper's eq. 26, written out in Fig. 4a's text, is said to be in hrcmap's sign.
    sec4 = [s for s in doc.sections if s.title.startswith("Fig. 4a")][0]
    paper = [t for label, t in sec4.paragraphs if label.startswith("The paper")][0]
    assert "K_Rp K_Hp + (K_Rp K_Hf + K_Hp K_Rf) K_HR > 0" in paper and EQ26_SIGN in paper
    # Fig. 4a draws the fig4 run's exact boundary and criterion boundary.
    ds4 = open_run(out / "fig4").load()
    f4 = by_key["z23_fig4a"].data
    np.testing.assert_array_equal(f4["stable"], ds4["stable"].transpose("K_Rf", "K_Rp"))
    np.testing.assert_array_equal(f4["boundary"], ds4["boundary"].transpose("K_Rf", "K_Rp"))
    errs, _ = _edge_errors(ds4, f4["exact_vertices"])  # sub-grid, numpy oracle
    assert len(errs) >= 10 and errs.max() < 0.2
    # Fig. 5's exact limit comes before the paper's theta_c (flutter).
    f5 = by_key["z23_fig5"].data
    assert len(f5["theta_exact"]) == 1 and f5["theta_exact"][0] < f5["theta_c"]
    # Fig. 6: the safety rule walks IV -> III -> II.
    m6 = by_key["z23_fig6"].data["2:mode"].astype(int)
    assert [m6[0]] + [b for a, b in zip(m6, m6[1:], strict=False) if b != a] == [4, 3, 2]
    # Fig. 7 chatters between IV and III; the table of Fig. 8 is the fig8 sweep's.
    m7 = by_key["z23_fig7"].data["2:hard switch"].astype(int)
    assert sum(1 for a, b in zip(m7, m7[1:], strict=False) if {a, b} == {3, 4}) > 10
    ds8 = open_run(out / "fig8").load()
    sec8 = [s for s in doc.sections if s.title.startswith("Fig. 8")][0]
    rows = sec8.tables[0].rows
    assert [int(r[1]) for r in rows] == [int(v) for v in ds8["switches"].values]
    assert all(r[1] == r[4] for r in rows)  # trajectories agree with the sweep
    # Fig. 8 has its force panel, and its text gives the measured peak forces.
    import xarray as xr

    tr = xr.open_zarr(out / "trajectories" / "fig7_fig8_workspace.zarr",
                      consolidated=False).load()
    labels = json.loads(tr.attrs["case_labels"])
    f8 = by_key["z23_fig8"]
    assert f8.figure.axes[2].get_ylabel() == "|F| (N)"
    found = [t for label, t in sec8.paragraphs if label == "hrcmap finds"][0]
    for T in (0.0, 2.0):
        peak = float(np.abs(tr.F.values[labels.index(f"T={T:g}")]).max())
        np.testing.assert_array_equal(f8.data[f"2:T = {T:g} s"],
                                      np.abs(tr.F.values[labels.index(f"T={T:g}")]))
        assert f"{peak:.3f} N (T = {T:g} s)" in found
    # Event labels of the time series never overlap (Fig. 7's chattering has many).
    for key in ("z23_fig6", "z23_fig9"):
        ev = [te for te, _ in by_key[key].data.get("event_labels", [])]
        span = float(np.ptp(by_key[key].data["t"]))
        assert all(b - a >= 0.06 * span for a, b in zip(ev, ev[1:], strict=False))
    # Stored runs and trajectories are there; another size in the same folder is refused.
    for name in ("fig6_safety", "fig7_fig8_workspace", "fig9_peg"):
        assert (out / "trajectories" / f"{name}.zarr").is_dir()
    with pytest.raises(InputError) as exc:
        reproduce_zhao2023(out, quick=False)
    assert exc.value.field == "--out"


def test_reproduce_jlassi2014_quick_end_to_end(tmp_path):
    import xarray as xr

    from hrcmap.reports import reproduce
    from hrcmap.sim import otg

    out = tmp_path / "j14"
    res = reproduce("jlassi2014", out, quick=True)
    doc = res["document"]
    assert [f.key for f in doc.figures] == ["j14_fig7", "j14_fig8", "j14_fig9",
                                            "j14_chatter"]
    check_html(res["html"], doc)
    check_pdf(res["pdf"], doc, n_pages=res["pdf_pages"])
    assert min(text_page_fill(doc), default=1.0) >= 0.2
    # Fig. 7 plots the generator's own output on the sine push.
    t, F = otg.sine_force(duration=10.0, dt=1e-3)
    ref = otg.simulate(F, 1e-3, otg.OTGParams())
    f7 = doc.figures[0].data
    np.testing.assert_array_equal(f7["velocity"], ref["velocity"][:, 0])
    # Laid out like J14 Fig. 7: force and velocity normalised on one axis.
    np.testing.assert_allclose(f7["velocity_normalised"],
                               ref["velocity"][:, 0] / otg.OTGParams().V0)
    assert np.abs(f7["force_normalised"]).max() == pytest.approx(1.0)
    # Phases numbered as the CSV of `hrcmap otg simulate` (its phase / phase_name columns).
    from hrcmap.cli import otg as otg_cli

    group = _cli()
    group.add_command(otg_cli.command)
    res = CliRunner().invoke(group, ["otg", "simulate", "--force", "sine", "--duration", "10",
                                     "--out", str(tmp_path / "otg")], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    import pandas as pd

    csv = pd.read_csv(tmp_path / "otg" / "otg.csv")
    np.testing.assert_array_equal(f7["phase"], csv["phase"])
    names = dict(zip(csv["phase"], csv["phase_name"], strict=True))
    assert all(f7["phase_labels"][k] == f"{k} {n}" for k, n in names.items())
    ax_phase = doc.figures[0].figure.axes[1]
    assert [t.get_text() for t in ax_phase.get_yticklabels()] == f7["phase_labels"]
    for k, n in names.items():
        assert f"{k} {n}" in doc.figures[0].caption
    # The chatter map is the stored one; more hysteresis never adds spurious changes
    # at the largest noise level of the grid.
    ch = xr.open_zarr(out / "chatter.zarr", consolidated=False).load()
    np.testing.assert_array_equal(doc.figures[3].data["value"], ch["spurious_mean"].values)
    assert ch["spurious_mean"].values[0, 0] == 0  # no noise, no chatter
