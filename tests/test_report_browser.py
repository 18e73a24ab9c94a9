"""The HTML report (issue 12) renders in headless Chromium with the network blocked and
issues no request: every script, style and image is inside the one file."""

import base64
import json
import tomllib

import pytest
from browser import chrome, severe_console, wait_for
from click.testing import CliRunner

from hrcmap.cli import cli
from hrcmap.sweeps import apply_set, example_text, parse_config, run_sweep

#: URL schemes a self-contained page may load from (itself and its inline data).
_LOCAL = ("file://", "data:", "blob:", "about:")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """`hrcmap report RUN --format html` of a reduced zhao2023-fig4 run (5 x 6, 0.5 s)."""
    run = tmp_path_factory.mktemp("report_browser") / "fig4"
    raw = apply_set(tomllib.loads(example_text("zhao2023-fig4")),
                    ["sweep.K_Rp.num=5", "sweep.K_Rf.num=6", "simulate.duration=0.5"])
    run_sweep(parse_config(raw), run, progress=False)
    res = CliRunner().invoke(cli, ["report", str(run), "--format", "html"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return run / "report.html"


def _requests(perf_log):
    """URLs of every request the page sent (DevTools Network.requestWillBeSent)."""
    urls = []
    for entry in perf_log:
        msg = json.loads(entry["message"])["message"]
        if msg["method"] == "Network.requestWillBeSent":
            urls.append(msg["params"]["request"]["url"])
    return urls


def test_report_html_renders_offline_and_requests_nothing(report, tmp_path):
    d = chrome(proxy_dead=True)  # any request that leaves the file would fail
    try:
        d.get(report.as_uri())
        wait_for(lambda: d.execute_script(
            "return document.readyState === 'complete' && [...document.images].every("
            "(i) => i.complete)"), 60, "the report to load")
        d.save_screenshot(str(tmp_path / "report.png"))
        shot = d.execute_cdp_cmd("Page.captureScreenshot", {"format": "png",
                                                             "captureBeyondViewport": True})
        (tmp_path / "report_full.png").write_bytes(base64.b64decode(shot["data"]))
        assert severe_console(d.get_log("browser")) == []
        urls = _requests(d.get_log("performance"))
        assert report.as_uri() in urls
        assert [u for u in urls if not u.startswith(_LOCAL)] == []
        resources = d.execute_script(
            "return performance.getEntriesByType('resource').map((e) => e.name)")
        assert [u for u in resources if not u.startswith(_LOCAL)] == []
        # It rendered: a title, and every figure decoded to a real image.
        assert d.execute_script("return document.body.innerText.length") > 500
        sizes = d.execute_script("return [...document.images].map((i) => i.naturalWidth)")
        canvases = d.execute_script("return document.querySelectorAll('canvas').length")
        assert (sizes and min(sizes) > 100) or canvases, (sizes, canvases)
        # No element points outside the file.
        refs = d.execute_script(
            "return [...document.querySelectorAll('[src],[href]')].map("
            "(e) => e.getAttribute('src') || e.getAttribute('href'))")
        outside = [r for r in refs if r and not r.startswith(("#", "data:", "blob:"))
                   and ("//" in r or r.startswith("/"))]
        assert outside == [], outside
    finally:
        d.quit()


def test_report_interactive_maps_render_offline(report):
    """Every map's inline Bokeh plot draws (a canvas per plot) with the network blocked,
    the page logs no error, and a map's data source holds the grid's points."""
    from browser import DEEP_QUERY

    d = chrome(proxy_dead=True)
    try:
        d.get(report.as_uri())
        n = wait_for(lambda: d.execute_script(
            "return window.Bokeh && Bokeh.documents.length && "
            "Bokeh.documents[0].roots().length"), 60, "the Bokeh maps to build")
        assert n >= 4  # stability, spectral abscissa, force and simulated maps
        wait_for(lambda: len(d.execute_script(DEEP_QUERY + "return found;", "canvas")) >= n,
                 60, "a canvas per map")
        cells = d.execute_script(
            "return Bokeh.documents[0].get_model_by_name('cells_stability_map')"
            ".data['cx'].length")
        assert cells == 5 * 6
        # Hovering a cell of the stability map shows every stored variable of that point.
        from selenium.webdriver import ActionChains

        from hrcmap.sweeps import Run

        box = d.execute_script("return document.querySelector('#fig-stability_map .imap')")
        d.execute_script("arguments[0].scrollIntoView()", box)
        w, h = d.execute_script("const r = arguments[0].getBoundingClientRect();"
                                "return [r.width, r.height]", box)
        ActionChains(d).move_to_element_with_offset(box, int(300 - w / 2),
                                                    int(150 - h / 2)).perform()
        text = wait_for(lambda: d.execute_script(
            DEEP_QUERY + "return found.map((e) => e.innerText).join('\\n');",
            ".bk-tooltip-content") or None, 30, "the hover tooltip")
        tip = dict(line.split(":\t", 1) for line in text.splitlines() if ":\t" in line)
        ds = Run.open(report.parent).dataset().load()
        pt = ds.sel(K_Rp=float(tip["K_Rp"]), K_Rf=float(tip["K_Rf"]))
        assert float(tip["spectral_abscissa"]) == pytest.approx(
            float(pt.spectral_abscissa), rel=1e-5)
        assert tip["stable"] == str(bool(pt.stable))
        assert set(ds.data_vars) <= set(tip)
        assert severe_console(d.get_log("browser")) == []
        urls = [u for u in _requests(d.get_log("performance")) if not u.startswith(_LOCAL)]
        assert urls == []
    finally:
        d.quit()
