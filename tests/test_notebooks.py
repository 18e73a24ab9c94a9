"""The notebooks in notebooks/ run top to bottom (nbclient, kernel ``python3``) on this
environment's interpreter, and the numbers they print are right: each notebook's key
results are recomputed here from independent oracles (numpy eigenvalues of the model
written out anew, closed forms). Their speed belongs to the benchmarks, not here.

They show their figures: the kernel runs with the user's default matplotlib backend (the
test suite's ``MPLBACKEND=Agg`` is not passed on), so a figure only reaches the outputs as
``image/png`` if importing hrcmap leaves the backend alone (issue 12)."""

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import nbformat
import numpy as np
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))

# The paper's human values (Z23 section 4) and hrcmap's K_Rd, as the notebooks use them.
PAPER = dict(K_Hp=10.0, K_Hd=50.0, K_Hf=10.0, K_HR=30.0, K_Rd=10.0)


def _A(K_Rp, K_Rf, K_Rd, K_Hp, K_Hd, K_Hf, K_HR):
    """The coupled model's A (model.md §1), written out here rather than imported."""
    return np.array([[0.0, 0.0, 1.0, 0.0],
                     [0.0, 0.0, 0.0, 1.0],
                     [-K_Rp - K_Rf * K_HR, -K_Rf * K_HR, -K_Rd, 0.0],
                     [-K_Hf * K_HR, -K_Hp - K_Hf * K_HR, 0.0, -K_Hd]])


def _abscissa(K_Rp, K_Rf):
    return np.linalg.eigvals(_A(K_Rp, K_Rf, **PAPER)).real.max()


def _det_S(K_Rp, K_Rf):
    p = PAPER
    return (K_Rp + K_Rf * p["K_HR"]) * (p["K_Hp"] + p["K_Hf"] * p["K_HR"]) \
        - K_Rf * p["K_HR"] * p["K_Hf"] * p["K_HR"]


def _number(text, label):
    """The number printed right after `label` (a percentage as a fraction)."""
    m = re.search(re.escape(label) + r"\s*(-?\d+(?:\.\d+)?(?:e-?\d+)?)(%?)", text)
    assert m, f"{label!r} not printed; output was:\n{text}"
    return float(m.group(1)) / (100.0 if m.group(2) else 1.0)


def check_01(text):
    # The reduced zhao2023-fig4 grid of the notebook: 41 x 61 over [0, 10] x [-5, 10].
    kp, kf = np.linspace(0.0, 10.0, 41), np.linspace(-5.0, 10.0, 61)
    sa = np.array([[_abscissa(a, b) for b in kf] for a in kp])
    det = np.array([[_det_S(a, b) for b in kf] for a in kp])
    stable = sa < -1e-9  # a zero eigenvalue (K_Rp = K_Rf = 0) is not stable
    half_step = 0.0005 + 1e-9  # the notebook prints fractions to 0.1 %
    assert abs(_number(text, "exactly stable:") - stable.mean()) <= half_step
    assert abs(_number(text, "paper criterion stable:") - (det > 0).mean()) <= half_step
    flutter = (~stable & (det > 0)).mean()
    assert flutter > 0.01  # the map shows the paper's criterion wrong somewhere
    assert abs(_number(text, "(criterion wrong):") - flutter) <= half_step
    # The column at K_Rp = 8: first exactly stable K_Rf, first with det S > 0.
    j = int(np.argmin(abs(kp - 8.0)))
    exact = kf[np.argmax(stable[j])]
    criterion = kf[np.argmax(det[j] > 0)]
    assert f"exactly stable for K_Rf >= {exact:.2f}, criterion for K_Rf >= {criterion:.2f}" \
        in text
    assert "analyze() and the stored sweep agree" in text


def check_02(text):
    assert re.search(r"^certified decay rate \d", text, re.M), text
    theta_c = math.pi - math.atan(10.0 * 30.0 / (10.0 + 10.0 * 30.0))  # Z23 eq. 27
    assert abs(_number(text, "paper θ_c =") - theta_c) < 5e-5 + 1e-12
    th = np.linspace(math.pi / 2, math.pi, 2001)
    unstable = [_abscissa(10 * math.sin(t), 10 * math.cos(t)) >= 0 for t in th]
    assert abs(_number(text, "exact limit ≈") - th[int(np.argmax(unstable))]) < 5e-5 + 1e-12
    assert re.search(r"\[π/2, 1\.75\]: certified\s+\[1\.75, 2\.0\]: not_certified", text)


def check_03(text):
    # The sine push of J14 (hrcmap's 10 N, 10 s) against the 4.475 N threshold: every
    # push that lasts longer than the rise and ends before the run does is 4 transitions.
    dt = 1e-3
    t = np.arange(20001) * dt
    above = np.abs(10.0 * np.sin(2 * np.pi * t / 10.0)) >= 4.475
    pushes = int(np.sum(above[1:] & ~above[:-1]) + above[0])
    assert t[np.flatnonzero(above)[-1]] + 0.3 < t[-1]  # the last fall completes
    assert _number(text, "phase changes on the clean push:") == 4 * pushes
    assert _number(text, "cruise speed reached:") == pytest.approx(0.2, abs=1e-12)
    assert re.search(r"hysteresis 0\.00 N: +\d", text)


def _stable_fraction(K_Rd, K_Hp=10.0):
    """Stable fraction of the 101 x 151 grid of notebook 04, numpy eigenvalues."""
    kp, kf = np.meshgrid(np.linspace(0.0, 10.0, 101), np.linspace(-5.0, 10.0, 151),
                         indexing="ij")
    p = dict(PAPER, K_Rd=K_Rd, K_Hp=K_Hp)
    A = np.zeros(kp.shape + (4, 4))
    A[..., 0, 2] = A[..., 1, 3] = 1.0
    A[..., 2, 0] = -kp - kf * p["K_HR"]
    A[..., 2, 1] = -kf * p["K_HR"]
    A[..., 2, 2] = -p["K_Rd"]
    A[..., 3, 0] = -p["K_Hf"] * p["K_HR"]
    A[..., 3, 1] = -p["K_Hp"] - p["K_Hf"] * p["K_HR"]
    A[..., 3, 3] = -p["K_Hd"]
    return float((np.linalg.eigvals(A).real.max(axis=-1) < -1e-9).mean())


def check_04(text):
    assert re.search(r"analysis of 15251 points: \d+ ms", text), text
    half_step = 0.0005 + 1e-9
    assert abs(_number(text, "exactly stable at K_Rd = 10, K_Hp = 10:")
               - _stable_fraction(10.0)) <= half_step
    assert abs(_number(text, "stable fraction at K_Rd = 4:") - _stable_fraction(4.0)) \
        <= half_step
    assert _stable_fraction(4.0) < _stable_fraction(10.0)  # the slider changes the map


CHECKS = {"01": check_01, "02": check_02, "03": check_03, "04": check_04}
#: Figures (image/png outputs) each notebook must show, at least.
FIGURES = {"01": 1, "02": 1, "03": 1, "04": 2}


def test_there_are_four_notebooks():
    assert [p.name[:2] for p in NOTEBOOKS] == sorted(CHECKS)


def test_hrcmap_never_forces_a_matplotlib_backend(tmp_path):
    # No source file picks a backend...
    root = Path(__file__).resolve().parent.parent / "hrcmap"
    for path in root.rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        assert "matplotlib.use(" not in text and "MPLBACKEND" not in text, path
    # ...and drawing maps and reports keeps the one the user chose.
    code = ("import matplotlib, numpy as np, xarray as xr\n"
            "import hrcmap, hrcmap.reports, hrcmap.validation\n"
            "from hrcmap.reports import map_figure\n"
            "ds = xr.Dataset({'stable': (('K_Rp', 'K_Rf'), np.eye(3, dtype=bool))},\n"
            "                coords={'K_Rp': [1.0, 2.0, 3.0], 'K_Rf': [0.0, 1.0, 2.0]})\n"
            "map_figure(ds, 'stable')\n"
            "print(matplotlib.get_backend())\n")
    env = dict(os.environ, MPLBACKEND="svg")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True, cwd=tmp_path)
    assert out.stdout.strip().lower() == "svg"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_and_prints_the_right_numbers(path, tmp_path):
    from nbclient.exceptions import CellTimeoutError, DeadKernelError

    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    for attempt in (1, 2):
        nb = nbformat.read(path, as_version=4)
        # First cell: prove the kernel is this interpreter (jupyter_client runs a kernelspec
        # whose argv starts with "python" with sys.executable).
        nb.cells.insert(0, nbformat.v4.new_code_cell("import sys; print(sys.prefix)"))
        # A whole notebook runs in 4-8 s here; a cell's 120 s bound is for a kernel that
        # stopped answering, which cost 300 s of a CI run before its retry.
        client = NotebookClient(nb, timeout=120, kernel_name="python3",
                                resources={"metadata": {"path": str(tmp_path)}})
        try:
            client.execute(env=env)
            break
        except (CellTimeoutError, DeadKernelError, TimeoutError):
            # A kernel that stops answering (seen once: an idle kernel, no cell running)
            # is the kernel machinery's fault, not the notebook's: one fresh kernel more.
            if attempt == 2:
                raise
    first = nb.cells[0].outputs[0]["text"].strip()
    assert first == sys.prefix  # the venv's prefix, not the base interpreter's
    text, figures, widgets = [], 0, 0
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        assert cell.execution_count is not None  # every cell ran
        for out in cell.get("outputs", []):
            assert out.get("output_type") != "error", out
            if out.get("output_type") == "stream":
                text.append(out["text"])
            elif "text/plain" in out.get("data", {}):
                text.append(out["data"]["text/plain"] + "\n")
            data = out.get("data", {})
            if "image/png" in data:
                import base64

                assert base64.b64decode(data["image/png"])[:8] == b"\x89PNG\r\n\x1a\n"
                figures += 1
            widgets += "application/vnd.jupyter.widget-view+json" in data
        # Every cell of these notebooks shows something (a print or a value).
        assert cell.get("outputs"), cell.source
    assert figures >= FIGURES[path.name[:2]], f"{path.name}: {figures} figure(s) shown"
    if path.name.startswith("04"):
        assert widgets >= 1  # the sliders
    CHECKS[path.name[:2]]("".join(text))
