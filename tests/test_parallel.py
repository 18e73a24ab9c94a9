"""The local executor on several threads (``--workers N``): the same store, bit for bit, as
one worker; chunks really run at the same time; a failing chunk stops the run cleanly and
``--resume`` finishes it; bad worker counts are one-line errors that write nothing."""

from __future__ import annotations

import errno
import hashlib
import json
import threading
from pathlib import Path

import pytest
import xarray as xr
from click.testing import CliRunner

from hrcmap.cli import cli
from hrcmap.sweeps import _run, open_run

SMALL = ["--set", "sweep.K_Rp.num=11", "--set", "sweep.K_Rf.num=16",
         "--set", "simulate.duration=0.5", "--chunk-points", "40"]  # 6 chunks, simulated


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def sweep(out, *extra, example="zhao2023-fig4"):
    return run("sweep", "--example", example, "--out", out, "--quiet", *SMALL, *extra)


def chunk_files(run_dir: Path) -> dict[str, str]:
    """sha256 of every file of the store but the root metadata (its attrs hold the version)."""
    store = run_dir / "sweep.zarr"
    return {str(p.relative_to(store)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(store.rglob("*")) if p.is_file()}


def one_line_error(res, code=2):
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == code, res.output
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    return lines[0]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "run"
    res = sweep(out, "--workers", 1)
    assert res.exit_code == 0, res.output
    return out


@pytest.mark.parametrize("workers", [2, 4])
def test_threads_give_the_same_store_bit_for_bit(reference, tmp_path, workers):
    out = tmp_path / "run"
    res = sweep(out, "--workers", workers)
    assert res.exit_code == 0, res.output
    ref_files, files = chunk_files(reference), chunk_files(out)
    assert len([f for f in files if "/c/" in f]) >= 6 * 12  # every variable's chunk files
    assert files == ref_files
    xr.testing.assert_identical(open_run(out).load(), open_run(reference).load())
    man = json.loads((out / "manifest.json").read_text())
    assert man["complete"] and man["last_session"]["workers"] == workers


def test_chunks_run_at_the_same_time(tmp_path, monkeypatch):
    """Two chunks wait for each other at a barrier: this only passes if they overlap."""
    barrier = threading.Barrier(2, timeout=60)
    threads = set()
    real = _run.run_chunk

    def meeting(run_dir, raw, chunks, cid):
        threads.add(threading.current_thread().name)
        if cid < 2:
            barrier.wait()
        return real(run_dir, raw, chunks, cid)

    monkeypatch.setattr(_run, "run_chunk", meeting)
    res = sweep(tmp_path / "run", "--workers", 2, example="zhao2023-fig4")
    assert res.exit_code == 0, res.output
    assert len(threads) == 2 and all(t.startswith("hrcmap-chunk") for t in threads)


def test_default_is_the_cores(tmp_path):
    assert _run.default_workers() >= 1
    res = sweep(tmp_path / "run")
    assert res.exit_code == 0, res.output
    man = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert man["last_session"]["workers"] == _run.default_workers()


def test_failing_chunk_stops_the_run_and_resume_finishes_it(reference, tmp_path, monkeypatch):
    real = _run.run_chunk

    def full_disk(run_dir, raw, chunks, cid):
        if cid == 3:
            raise OSError(errno.ENOSPC, "No space left on device", str(run_dir))
        return real(run_dir, raw, chunks, cid)

    monkeypatch.setattr(_run, "run_chunk", full_disk)
    out = tmp_path / "run"
    line = one_line_error(sweep(out, "--workers", 2))
    assert "No space left" in line
    assert not json.loads((out / "manifest.json").read_text()).get("complete")
    assert not (out / "chunks" / "3.done").exists()
    monkeypatch.setattr(_run, "run_chunk", real)
    res = sweep(out, "--workers", 2, "--resume")
    assert res.exit_code == 0, res.output
    assert chunk_files(out) == chunk_files(reference)


@pytest.mark.parametrize("extra, needle", [
    (["--workers", "0"], "at least 1"),
    (["--workers", "-3"], "at least 1"),
    (["--workers", "two"], "not a valid integer"),
    (["--workers", "2", "--executor", "dask"], "local executor"),
])
def test_bad_worker_count_is_one_line_and_writes_nothing(tmp_path, extra, needle):
    out = tmp_path / "run"
    line = one_line_error(sweep(out, *extra))
    assert line.startswith("error: --workers: ") and needle in line
    assert not out.exists()
