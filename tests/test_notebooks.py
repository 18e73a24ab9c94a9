"""The notebooks in notebooks/ run top to bottom (nbclient, kernel ``python3``) in under a
minute each, on this environment's interpreter."""

import sys
import time
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))


def test_there_are_three_notebooks():
    assert [p.name[:2] for p in NOTEBOOKS] == ["01", "02", "03"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(path, tmp_path):
    nb = nbformat.read(path, as_version=4)
    # First cell: prove the kernel is this interpreter (jupyter_client runs a kernelspec
    # whose argv starts with "python" with sys.executable).
    nb.cells.insert(0, nbformat.v4.new_code_cell("import sys; print(sys.prefix)"))
    client = NotebookClient(nb, timeout=120, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}})
    t0 = time.perf_counter()
    client.execute()
    wall = time.perf_counter() - t0
    first = nb.cells[0].outputs[0]["text"].strip()
    assert first == sys.prefix  # the venv's prefix, not the base interpreter's
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            assert out.get("output_type") != "error", out
    assert wall < 60, f"{path.name} took {wall:.0f} s"
