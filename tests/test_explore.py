"""``hrcmap explore`` (issue 12): the page in headless Chromium (hover, click, slider) against
independent oracles (numpy eigvals, hrcmap.sim.simulate), the page model for every kind,
and the command's refusals (one line, exit 2)."""

import contextlib
import math
import os
import re
import signal
import socket
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from bokeh.document import Document
from browser import DEEP_QUERY, chrome, severe_console, wait_for
from click.testing import CliRunner
from helpers import LINEAR_MODEL
from selenium.webdriver import ActionChains
from selenium.webdriver.common.actions.action_builder import ActionBuilder
from selenium.webdriver.support.ui import Select

from hrcmap.cli import cli
from hrcmap.reports._explore import Explorer, make_document
from hrcmap.sim import CoupledParams, SwitchRules, system_matrices
from hrcmap.sim._params import MODEL_FIELDS, SWITCH_FIELDS
from hrcmap.sim._simulate import simulate
from hrcmap.sweeps import Run, apply_set, example_text, parse_config, run_sweep

ROOT = Path(__file__).resolve().parents[1]


def _sweep(example_or_toml, sets, out):
    raw = (tomllib.loads(example_text(example_or_toml)) if "\n" not in example_or_toml
           else tomllib.loads(example_or_toml))
    run_sweep(parse_config(apply_set(raw, sets)), out, progress=False)
    return out


@pytest.fixture(scope="module")
def run4(tmp_path_factory):
    """A reduced zhao2023-fig4 run (7 x 9, 1 s step simulation)."""
    return _sweep("zhao2023-fig4", ["sweep.K_Rp.num=7", "sweep.K_Rf.num=9",
                                    "simulate.duration=1.0"],
                  tmp_path_factory.mktemp("explore") / "fig4")


# --------------------------------------------------------------------------- the server


@contextlib.contextmanager
def _serving(run_dir):
    """`hrcmap explore RUN --port 0` in a subprocess; yields its URL; stopped by SIGTERM,
    after which it must have exited 0 and freed its port."""
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH",
                                                                                   "")}
    proc = subprocess.Popen([sys.executable, "-m", "hrcmap.cli", "explore", str(run_dir),
                             "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)
    try:
        line = proc.stdout.readline()  # blocks until the server listens (or the process ends)
        m = re.search(r"at (http://127\.0\.0\.1:(\d+)/)", line)
        assert m, f"no URL line: {line!r}; stderr: {proc.stderr.read() if proc.poll() else ''}"
        yield m.group(1)
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            out, err = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "stopped" in out
    with socket.socket() as s:  # nothing listens there any more: the test stopped it
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # browser's TIME_WAITs
        s.bind(("127.0.0.1", int(m.group(2))))


@pytest.fixture(scope="module")
def server(run4):
    with _serving(run4) as url:
        yield url


@pytest.fixture(scope="module")
def browser():
    d = chrome()
    yield d
    d.quit()


def _js_source(driver, name, *cols):
    return driver.execute_script(
        "const s = Bokeh.documents[0].get_model_by_name(arguments[0]);"
        "return arguments[1].map((c) => Array.from(s.data[c]).map("
        "(v) => (v && typeof v === 'object') ? Array.from(v) : v));", name, list(cols))


def _screen(driver, x, y):
    """Viewport pixel of data point (x, y) on the map (through Bokeh's own scales)."""
    return driver.execute_script(
        "const v = Bokeh.index.find_one(Bokeh.documents[0].get_model_by_name('map'));"
        "const r = v.el.getBoundingClientRect();"
        "return [r.left + v.frame.x_scale.compute(arguments[0]),"
        "        r.top + v.frame.y_scale.compute(arguments[1])];", x, y)


def _pointer(driver, x, y, click=False):
    a = ActionBuilder(driver)
    a.pointer_action.move_to_location(int(round(x)), int(round(y)))
    if click:
        a.pointer_action.click()
    a.perform()


def _oracle(run_dir, coords, override=None):
    """numpy eigenvalues and hrcmap.sim.simulate's trajectory at one point of the run."""
    run = Run.open(run_dir)
    swept = {k: np.array([v]) for k, v in {**coords, **(override or {})}.items()}
    vals = run.cfg.model.point_values(run.cfg, swept)
    env = run.cfg.model.environment(run.cfg)
    scalars = {k: float(vals[k][0]) for k in MODEL_FIELDS}
    A = system_matrices(CoupledParams.create(**scalars), env)[0]
    sim = run.cfg.simulate
    _, traj = simulate(CoupledParams(**{k: vals[k] for k in MODEL_FIELDS}),
                       SwitchRules(**{k: vals[k] for k in SWITCH_FIELDS}),
                       duration=sim["duration"], dt=sim["dt"], environment=env,
                       integrator=sim["integrator"], decimate=sim["decimate"], trajectory=True)
    return np.linalg.eigvals(A), {k: np.asarray(traj[k]).reshape(-1) for k in
                                  ("t", "x_R", "x_H", "F")}


def _assert_eigs(got_re, got_im, want):
    got = np.sort_complex(np.asarray(got_re) + 1j * np.asarray(got_im))
    np.testing.assert_allclose(got, np.sort_complex(want), rtol=0, atol=1e-9)


def _assert_response(driver, want):
    xs, ys, labels = _js_source(driver, "response", "xs", "ys", "label")
    assert labels == ["x_R", "x_H"]
    for k, lab in enumerate(labels):
        np.testing.assert_allclose(xs[k], want["t"], rtol=1e-12, atol=0)
        np.testing.assert_allclose(ys[k], want[lab], rtol=1e-12, atol=1e-15)
    t, F = _js_source(driver, "force", "t", "F")
    np.testing.assert_allclose(F, want["F"], rtol=1e-12, atol=1e-15)


def _load(d, url):
    d.get(url)
    wait_for(lambda: d.execute_script(
        "const doc = window.Bokeh && Bokeh.documents[0];"
        "const m = doc && doc.get_model_by_name('map');"
        "return m && Bokeh.index.find_one(m) && doc.is_idle;"), 60, "the map to render")


def _info(d):
    """The text of the page's info table (the clicked point's results)."""
    return " ".join(d.execute_script(DEEP_QUERY + "return found.map((e) => e.textContent);",
                                     "table"))


def _tooltip(d):
    labels = wait_for(lambda: d.execute_script(
        DEEP_QUERY + "return found.map((e) => e.textContent.trim());", ".bk-tooltip-row-label"),
        20, "the hover tooltip")
    values = d.execute_script(DEEP_QUERY + "return found.map((e) => e.textContent.trim());",
                              ".bk-tooltip-row-value")
    return {a.rstrip(": "): b for a, b in zip(labels, values, strict=True)}


def test_explore_page_hover_click_and_slider(server, run4, browser, tmp_path):
    d = browser
    _load(d, server)
    d.save_screenshot(str(tmp_path / "explore_loaded.png"))
    assert severe_console(d.get_log("browser")) == []
    # Every script came from the server itself (BokehJS served locally, no CDN).
    srcs = d.execute_script("return [...document.scripts].map((s) => s.src).filter(Boolean)")
    assert srcs and all(s.startswith(server) for s in srcs), srcs

    ds = Run.open(run4).dataset().load()
    i, j = 3, 6  # K_Rp = 5, K_Rf = 6.25: a stable point in mode III
    x, y = float(ds["K_Rp"][i]), float(ds["K_Rf"][j])
    px, py = _screen(d, x, y)
    _pointer(d, px, py)
    shown = _tooltip(d)
    d.save_screenshot(str(tmp_path / "explore_hover.png"))
    assert float(shown["K_Rp"]) == x and math.isclose(float(shown["K_Rf"]), y, rel_tol=1e-6)
    assert set(shown) == {"K_Rp", "K_Rf", *ds.data_vars}
    for name in ds.data_vars:
        v = ds[name].values[i, j]
        if v.dtype == bool:
            assert shown[name] == str(bool(v)), name
        elif np.isnan(v):
            assert shown[name] == "NaN", name
        else:
            assert math.isclose(float(shown[name]), float(v), rel_tol=1e-5, abs_tol=1e-300), name

    _pointer(d, px, py, click=True)
    # The info table is the last thing a click updates (patches arrive in order).
    wait_for(lambda: "certificate" in _info(d), 120, "the clicked point's results")
    want_eig, want_resp = _oracle(run4, {"K_Rp": x, "K_Rf": y})
    re_, im_ = _js_source(d, "eigs", "re", "im")
    _assert_eigs(re_, im_, want_eig)
    # The eigenvalues printed on the page are numpy's too (full precision).
    text = d.execute_script(DEEP_QUERY + "return found.map((e) => e.textContent);", ".eig")
    printed = [complex(s.replace(" ", "")) for s in text]
    _assert_eigs(np.real(printed), np.imag(printed), want_eig)
    _assert_response(d, want_resp)
    info = _info(d)
    assert "certified" in info and "decay rate" in info and "P" in info
    d.save_screenshot(str(tmp_path / "explore_clicked.png"))

    # Drag the slider (K_Hp): the eigenvalues and the response move, to numpy's and
    # simulate's at the new value.
    before = (re_, im_)
    handle = d.execute_script(DEEP_QUERY + "return found;", ".noUi-handle")[0]
    ActionChains(d).click_and_hold(handle).move_by_offset(60, 0).release().perform()
    number = r"(-?\d+(?:\.\d*)?(?:e[-+]?\d+)?)"
    moved = wait_for(lambda: re.search(r"K_Hp = " + number, _info(d)), 120, "the move")
    k_hp = float(moved.group(1))
    assert k_hp == d.execute_script("return Bokeh.documents[0].get_model_by_name('slider')"
                                    ".value_throttled")
    assert k_hp > 10.0  # moved right from the paper's K_Hp = 10
    assert _js_source(d, "eigs", "re", "im") != before
    want_eig, want_resp = _oracle(run4, {"K_Rp": x, "K_Rf": y}, {"K_Hp": k_hp})
    _assert_eigs(*_js_source(d, "eigs", "re", "im"), want_eig)
    _assert_response(d, want_resp)
    d.save_screenshot(str(tmp_path / "explore_slider.png"))

    # The selector recolours the map by another stored variable.
    select = next(e for e in d.execute_script(DEEP_QUERY + "return found;", "select")
                  if "spectral_abscissa" in e.get_attribute("innerHTML"))
    Select(select).select_by_value("spectral_abscissa")
    want = ds["spectral_abscissa"].transpose("K_Rf", "K_Rp").values.ravel()
    wait_for(lambda: np.allclose(_js_source(d, "cells", "color")[0], want, rtol=1e-12), 60,
             "the map to show spectral_abscissa")
    assert d.execute_script("return Bokeh.documents[0].get_model_by_name('map').title.text"
                            ) == "spectral_abscissa"
    d.save_screenshot(str(tmp_path / "explore_variable.png"))
    assert severe_console(d.get_log("browser")) == []


# --------------------------------------------------------------------------- every kind


LINEAR = LINEAR_MODEL + """
[sweep.k]
start = 10.0
stop = 200.0
num = 4
[sweep.c]
start = -1.0
stop = 5.0
num = 3
[simulate]
duration = 2.0
dt = 0.001
"""

OTG = """
[model]
kind = "otg"
n_seeds = 2
noise = 0.2
[sweep.hysteresis]
values = [0.0, 1.5]
[simulate]
duration = 2.0
"""


class _StubRun:
    """A run of the linear kind, its dataset made here from numpy (the linear kind's own
    sweep is not what is under test)."""

    def __init__(self, path):
        import xarray as xr

        self.path = Path(path)
        self.cfg = parse_config(tomllib.loads(LINEAR))
        k, c = self.cfg.axes["k"], self.cfg.axes["c"]
        K, C = np.meshgrid(k, c, indexing="ij")
        abscissa = np.array([[np.roots([2.0, cc, kk]).real.max() for cc in c] for kk in k])
        self._ds = xr.Dataset({"stable": (("k", "c"), abscissa < 0),
                               "spectral_abscissa": (("k", "c"), abscissa)},
                              coords={"k": k, "c": c})

    def dataset(self):
        return self._ds


def test_linear_kind_point_is_numpys_and_follows_solve_ivp(tmp_path):
    from scipy.integrate import solve_ivp

    ex = Explorer(_StubRun(tmp_path / "lin"))
    assert (ex.x, ex.y) == ("k", "c") and not ex.coupled and ex.linear
    m, x_r = 2.0, 0.1
    for i, j in ((0, 0), (3, 2), (2, 1)):
        r = ex.point(i, j)
        k, c = ex.xs[i], ex.ys[j]
        want = np.roots([m, c, k]).astype(complex)  # m s^2 + c s + k
        np.testing.assert_allclose(np.sort_complex(r["eigenvalues"]), np.sort_complex(want),
                                   atol=1e-9)
        resp = r["response"]
        ref = solve_ivp(lambda t, z, k=k, c=c: [z[1], (k * (x_r - z[0]) - c * z[1]) / m],
                        (0, 2.0),
                        [0.0, 0.0], t_eval=resp["t"], rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(resp["x"], ref.y[0], rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(resp["v"], ref.y[1], rtol=1e-6, atol=1e-9)
        assert resp["t"][-1] == pytest.approx(2.0)
        assert (r["certificate"]["status"] == "certified") == bool(ex.variables["stable"][j, i])
    moved = ex.point(3, 2, {"m": 8.0})
    np.testing.assert_allclose(np.sort_complex(moved["eigenvalues"]),
                               np.sort_complex(np.roots([8.0, ex.ys[2], ex.xs[3]])), atol=1e-9)
    doc = Document()
    make_document(doc, ex)
    assert doc.get_model_by_name("map") is not None


@pytest.fixture(scope="module")
def otg_run(tmp_path_factory):
    return _sweep(OTG, [], tmp_path_factory.mktemp("explore") / "otg")


def test_kind_without_linear_model_shows_the_map_only(otg_run):
    ex = Explorer(Run.open(otg_run))
    assert not ex.linear and not ex.coupled and ex.y is None
    r = ex.point(1, 0)
    assert r["eigenvalues"] is None and r["response"] is None and r["certificate"] is None
    assert "no linear model" in r["notes"][0]
    assert all(not v["xs"] for v in ex.overlays().values())
    cells = ex.cells()
    assert len(cells["i"]) == 2 and set(cells) >= {f"s_{k}" for k in ex.variables}
    doc = Document()
    make_document(doc, ex)
    assert doc.get_model_by_name("map") is not None


def test_coupled_overlays_are_the_stored_fields_zero_contours(run4):
    ex = Explorer(Run.open(run4))
    ov = ex.overlays()
    sa = ex.variables["spectral_abscissa"]
    # Each vertex of the exact boundary lies where the bilinear interpolant of the
    # spectral abscissa vanishes: between grid values of opposite sign.
    for xs, ys in zip(ov["exact"]["xs"], ov["exact"]["ys"], strict=True):
        for a, b in zip(xs, ys, strict=True):
            i = min(np.searchsorted(ex.xs, a, side="right") - 1, len(ex.xs) - 2)
            j = min(np.searchsorted(ex.ys, b, side="right") - 1, len(ex.ys) - 2)
            cell = sa[j:j + 2, i:i + 2]
            assert cell.min() <= 1e-12 and cell.max() >= -1e-12
    assert ov["exact"]["xs"] and ov["criterion"]["xs"]
    eps = ex.base_values(0, 0)["eps"]
    angles = sorted(math.atan2(xs[1], ys[1]) for xs, ys in zip(ov["modes"]["xs"],
                                                                ov["modes"]["ys"], strict=True))
    np.testing.assert_allclose(angles, [eps, math.pi / 2 - eps, math.pi / 2], atol=1e-12)


def test_explore_page_of_a_kind_without_linear_model(otg_run, browser, tmp_path):
    d = browser
    ds = Run.open(otg_run).dataset().load()
    with _serving(otg_run) as url:
        _load(d, url)
        px, py = _screen(d, 1.5, 0.0)
        _pointer(d, px, py)
        shown = _tooltip(d)
        assert float(shown["hysteresis"]) == 1.5
        for name in ds.data_vars:
            assert math.isclose(float(shown[name]), float(ds[name].values[1]), rel_tol=1e-5,
                                abs_tol=1e-300), name
        _pointer(d, px, py, click=True)
        wait_for(lambda: "no linear model" in " ".join(d.execute_script(
            DEEP_QUERY + "return found.map((e) => e.textContent);", "table")), 60, "the note")
        hidden = d.execute_script(
            "const doc = Bokeh.documents[0];"
            "return ['eig_plot', 'response_plot', 'force_plot', 'slider'].map("
            "(n) => doc.get_model_by_name(n).visible);")
        assert hidden == [False] * 4
        d.save_screenshot(str(tmp_path / "explore_otg.png"))
        assert severe_console(d.get_log("browser")) == []


# --------------------------------------------------------------------------- refusals


def _invoke(*args):
    return CliRunner().invoke(cli, ["explore", *map(str, args)], catch_exceptions=False)


def _one_line(res, field):
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {field}:"), res.output


def test_explore_refuses_missing_incomplete_busy_and_bad_host(run4, tmp_path):
    _one_line(_invoke(tmp_path / "nothing"), "RUN_DIR")
    (tmp_path / "empty").mkdir()
    _one_line(_invoke(tmp_path / "empty"), "RUN_DIR")
    partial = tmp_path / "partial"
    import shutil

    shutil.copytree(run4, partial)
    next((partial / "chunks").glob("*.done")).unlink()
    _one_line(_invoke(partial), "RUN_DIR")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        _one_line(_invoke(run4, "--port", s.getsockname()[1]), "--port")
    _one_line(_invoke(run4, "--host", "no-such-host.invalid"), "--host")
    _one_line(_invoke(run4, "--host", "192.0.2.1"), "--host")  # TEST-NET-1: not this machine
    _one_line(_invoke(run4, "--port", "70000"), "--port")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty", "partial"]


def test_third_dimension_is_held_and_analysis_only_run_uses_the_default_step(tmp_path):
    raw = tomllib.loads(example_text("zhao2023-fig4"))
    raw.pop("simulate")
    raw["model"].pop("K_Rd")
    raw["sweep"] = {"K_Rp": {"start": 0.0, "stop": 10.0, "num": 4},
                    "K_Rf": {"start": 1.0, "stop": 100.0, "num": 3, "log": True},
                    "K_Rd": {"values": [5.0, 20.0]}}  # the plane is the first two
    run_sweep(parse_config(raw), tmp_path / "run", progress=False)
    ex = Explorer(Run.open(tmp_path / "run"))
    assert (ex.x, ex.y, ex.held) == ("K_Rp", "K_Rf", {"K_Rd": 5.0})
    assert ex.ylog and not ex.xlog
    cells = ex.cells()  # log axis: cell edges are geometric midpoints
    np.testing.assert_allclose(cells["top"][::4][:2], [10**0.5, 10**1.5], rtol=1e-12)
    r = ex.point(2, 1)
    want = dict(Run.open(tmp_path / "run").cfg.fixed, K_Rp=ex.xs[2], K_Rf=10.0, K_Rd=5.0)
    A = system_matrices(CoupledParams.create(**want), "none")[0]
    np.testing.assert_allclose(np.sort_complex(r["eigenvalues"]),
                               np.sort_complex(np.linalg.eigvals(A)), atol=1e-9)
    assert r["stored"]["stable"] == ex.variables["stable"][1, 2]
    _, traj = simulate(CoupledParams.create(**want), duration=10.0, dt=1e-3, trajectory=True)
    np.testing.assert_allclose(r["response"]["F"], np.asarray(traj["F"]).reshape(-1),
                               rtol=1e-12, atol=1e-15)
    assert "default step" in r["scenario"]


def test_clicked_point_certificate_is_a_lyapunov_proof(run4):
    ex = Explorer(Run.open(run4))
    stable = unstable = 0
    for i, j in ((3, 6), (0, 0), (6, 8), (1, 2)):
        r = ex.point(i, j)
        A, c = r["A"], r["certificate"]
        if not ex.variables["stable"][j, i]:
            assert c["status"] != "certified" and c["P"] is None
            unstable += 1
            continue
        P, alpha = c["P"], c["decay_rate"]
        assert 0 < alpha <= -r["eigenvalues"].real.max() + 1e-12
        np.testing.assert_allclose(P, P.T, rtol=1e-12)
        assert np.linalg.eigvalsh(P).min() > 0
        # V = x'Px decays at rate 2 alpha: A'P + PA + 2 alpha P is negative definite.
        assert np.linalg.eigvalsh(A.T @ P + P @ A + 2 * alpha * P).max() < 0
        stable += 1
    assert stable and unstable
