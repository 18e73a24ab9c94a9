"""Issue 12, interactive reports: the HTML report's maps are inline Bokeh plots (no network
request, all script inline) carrying the run's values, a report without Bokeh falls back
to the PNGs, and ``hrcmap report --validation DIR`` shows the MuJoCo validation."""

import base64
import builtins
import gzip
import json
import re
import tomllib
from html.parser import HTMLParser

import numpy as np
import pytest
from click.testing import CliRunner

from hrcmap.cli import cli
from hrcmap.reports import run_document, write_report
from hrcmap.reports._document import write_html
from hrcmap.sweeps import Run, apply_set, example_text, parse_config, run_sweep


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A reduced zhao2023-fig4 run (5 x 6, 0.5 s of simulation)."""
    run = tmp_path_factory.mktemp("irep") / "fig4"
    raw = apply_set(tomllib.loads(example_text("zhao2023-fig4")),
                    ["sweep.K_Rp.num=5", "sweep.K_Rf.num=6", "simulate.duration=0.5"])
    run_sweep(parse_config(raw), run, progress=False)
    return run


class _Refs(HTMLParser):
    """Every src/href of the page and every <script> (with or without src)."""

    def __init__(self):
        super().__init__()
        self.refs, self.scripts = [], 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "script":
            self.scripts += 1
        for k in ("src", "href"):
            if a.get(k):
                self.refs.append((tag, a[k]))


def _docs_json(html):
    """The Bokeh documents embedded by bokeh.embed.components."""
    m = re.search(r"docs_json = '(.*?)';\n", html, re.S)
    assert m, "no inline Bokeh document"
    return json.loads(m.group(1).encode().decode("unicode_escape"))


def _sources(node, out):
    """ColumnDataSources by name, their columns decoded (gzip+base64 ndarrays, lists)."""
    if isinstance(node, dict):
        attrs = node.get("attributes", {})
        if node.get("name") == "ColumnDataSource" and "data" in attrs:
            cols = {}
            for k, v in attrs["data"]["entries"]:
                if isinstance(v, dict) and v.get("type") == "ndarray":
                    raw = base64.b64decode(v["array"]["data"])
                    if raw[:2] == b"\x1f\x8b":
                        raw = gzip.decompress(raw)
                    cols[k] = np.frombuffer(raw, dtype=v["dtype"])
                else:
                    cols[k] = v
            out[attrs.get("name")] = cols
        for v in node.values():
            _sources(v, out)
    elif isinstance(node, list):
        for v in node:
            _sources(v, out)
    return out


def test_report_html_maps_are_inline_bokeh_with_the_runs_values(run):
    html = write_report(run, "html")["html"].read_text()
    p = _Refs()
    p.feed(html)
    outside = [r for r in p.refs if re.match(r"(https?:)?//", r[1])]
    assert outside == [], outside  # no script, link or image from the network
    assert p.scripts >= 2 and "Bokeh" in html
    srcs = _sources(_docs_json(html), {})
    # Every map of the run is interactive: stability, spectral abscissa, forces, ...
    for key in ("stability_map", "map_spectral_abscissa", "force_map"):
        assert f"cells_{key}" in srcs, sorted(srcs)
    ds = Run.open(run).dataset().load()
    nx, ny = ds.sizes["K_Rp"], ds.sizes["K_Rf"]
    sa = srcs["cells_map_spectral_abscissa"]
    assert len(sa["value"]) == nx * ny
    # A known grid point (x fastest): its position, the plotted value, and every stored
    # variable in the hover, all equal to the dataset.
    i, j = 3, 4
    k = j * nx + i
    pt = ds.isel(K_Rp=i, K_Rf=j)
    assert sa["cx"][k] == pytest.approx(float(pt.K_Rp))
    assert sa["cy"][k] == pytest.approx(float(pt.K_Rf))
    assert sa["value"][k] == pytest.approx(float(pt.spectral_abscissa), rel=1e-12)
    st = srcs["cells_stability_map"]
    assert float(st[f"s_{'stable'}"][k] == "True") == float(bool(pt.stable))
    for name in ds.data_vars:
        if set(ds[name].dims) <= {"K_Rp", "K_Rf"} and ds[name].dtype.kind == "f":
            v = float(pt[name])
            assert (st[f"s_{name}"][k] == "NaN" if np.isnan(v)
                    else float(st[f"s_{name}"][k]) == pytest.approx(v, rel=1e-5)), name


def test_report_without_bokeh_falls_back_to_pngs(run, tmp_path, monkeypatch):
    real = builtins.__import__

    def no_bokeh(name, *a, **kw):
        if name == "bokeh" or name.startswith("bokeh."):
            raise ImportError("no bokeh")
        return real(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", no_bokeh)
    doc = run_document(run)
    try:
        html = write_html(doc, tmp_path / "r.html").read_text()
    finally:
        doc.close()
    assert "docs_json" not in html and "Bokeh is not installed" in html
    p = _Refs()
    p.feed(html)
    imgs = [r for t, r in p.refs if t == "img"]
    assert len(imgs) == len(doc.figures) and all(r.startswith("data:image/png") for r in imgs)


def test_report_validation_folder_shows_points_and_cross_check(run, tmp_path):
    val = tmp_path / "val"
    res = CliRunner().invoke(cli, ["validate", str(run), "--points", "K_Rp=5,K_Rf=1",
                                   "--no-render", "--robot", "ur5-light", "--out", str(val)],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    rec = json.loads((val / "validation.json").read_text())
    rec = rec[0] if isinstance(rec, list) else rec["records"][0]
    res = CliRunner().invoke(cli, ["report", str(run), "--format", "html",
                                   "--validation", str(val)], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    html = (run / "report.html").read_text()
    assert "Validation in MuJoCo" in html and 'id="fig-validation_0"' in html
    row = re.search(r"<td>eigenvalues vs MuJoCo \(validated points\)</td><td>(\d+)</td>"
                    r"<td>(\d+)</td>", html)
    assert row and row.groups() == ("1", str(int(bool(rec["agree"])))), row
    # A folder without validation.json: one error line, nothing written.
    before = (run / "report.html").stat().st_mtime_ns
    res = CliRunner().invoke(cli, ["report", str(run), "--validation", str(tmp_path / "no")])
    assert res.exit_code == 2 and res.output.startswith("error: --validation:"), res.output
    assert (run / "report.html").stat().st_mtime_ns == before
    assert not (tmp_path / "no").exists()
