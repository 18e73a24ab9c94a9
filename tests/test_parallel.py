"""The local executor (``--workers N``): forked one-core processes from the command line,
threads where JAX already runs in the process. Either way the same store, bit for bit, as
one worker; chunks really run at the same time (in distinct processes, each with one XLA
compute thread); a failing chunk or a dead worker stops the run with one line and
``--resume`` finishes it; bad worker counts are one-line errors that write nothing. New
stores use the blosc-lz4 codec, a resumed older run keeps the codec its store declares."""

from __future__ import annotations

import errno
import hashlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
import xarray as xr
from click.testing import CliRunner

from hrcmap.cli import cli
from hrcmap.sweeps import _run, _zarr, open_run

ROOT = Path(__file__).resolve().parents[1]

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


@pytest.fixture(scope="module", autouse=True)
def threads_in_process():
    """Sweeps run in this (pytest) process take the thread path whatever the environment
    (a JAX_COMPILATION_CACHE_DIR would send them to forked workers); the process path is
    tested in fresh interpreters below."""
    with pytest.MonkeyPatch.context() as m:
        m.setattr(_run, "_fork_safe", lambda: False)
        yield


@pytest.fixture(scope="module")
def reference(tmp_path_factory, threads_in_process):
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


# ----------------------------------------------- worker processes (the command line's path)

#: Runs the CLI in a fresh interpreter (JAX not started: chunks go to forked workers) with
#: run_chunk wrapped to log each chunk's process and XLA compute threads, and to meet,
#: fail or die on demand (HRCMAP_TEST_MODE).
_PROBE = textwrap.dedent("""
    import errno, json, os, sys, time
    from pathlib import Path
    from hrcmap.sweeps import _run

    LOG, MODE, REAL = Path(os.environ["TEST_LOG"]), os.environ.get("TEST_MODE"), _run.run_chunk

    def probe(run_dir, raw, chunks, cid):
        if MODE == "meet" and cid < 2:  # both chunks wait for each other: they overlap
            (LOG / f"at-{cid}").touch()
            t0 = time.monotonic()
            while not (LOG / f"at-{1 - cid}").exists():
                assert time.monotonic() - t0 < 120, "the other chunk never started"
                time.sleep(0.01)
        if MODE == "enospc" and cid == 3:
            raise OSError(errno.ENOSPC, "No space left on device", str(run_dir))
        if MODE == "die" and cid == 3:
            os._exit(3)  # a worker killed mid-run
        if MODE == "pause" and cid == 1:  # the test interrupts the run meanwhile
            (LOG / f"hang-{cid}").write_text(str(os.getpid()))
            time.sleep(600)
        if MODE == "hang" and cid < 2:  # the test kills the parent meanwhile
            (LOG / f"hang-{cid}").write_text(str(os.getpid()))
            time.sleep(600)
        n = REAL(run_dir, raw, chunks, cid)
        eigen = sum(open(f"/proc/self/task/{t}/comm").read().strip() == "tf_XLAEigen"
                    for t in os.listdir("/proc/self/task"))
        (LOG / f"{cid}.json").write_text(json.dumps({"pid": os.getpid(), "eigen": eigen}))
        return n

    _run.run_chunk = probe
    (LOG / "main.json").write_text(json.dumps({"pid": os.getpid()}))
    from hrcmap.cli import main
    main(sys.argv[1:])
""")


@pytest.fixture(scope="module")
def jax_cache(tmp_path_factory):
    """One compilation cache for the module's CLI processes (compiled once, then read)."""
    return tmp_path_factory.mktemp("jax-cache")


def cli_process(out, log, jax_cache, *extra, mode="", wait=True, session=False):
    log.mkdir(exist_ok=True)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]),
        "JAX_COMPILATION_CACHE_DIR": str(jax_cache), "TEST_LOG": str(log), "TEST_MODE": mode}
    cmd = [sys.executable, "-c", _PROBE, "sweep", "--example", "zhao2023-fig4", "--out",
           str(out), "--quiet", *SMALL, *map(str, extra)]
    if not wait:
        return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, start_new_session=session)
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)


def one_line_stderr(proc, code):
    lines = [ln for ln in (proc.stdout + proc.stderr).splitlines() if ln.strip()]
    assert proc.returncode == code, proc.stdout + proc.stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stdout + proc.stderr
    return lines[0]


@pytest.mark.parametrize("workers", [1, 2])
def test_processes_give_the_same_store_and_overlap(reference, tmp_path, jax_cache, workers):
    out, log = tmp_path / "run", tmp_path / "log"
    proc = cli_process(out, log, jax_cache, "--workers", workers,
                       mode="meet" if workers == 2 else "")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert chunk_files(out) == chunk_files(reference)
    man = json.loads((out / "manifest.json").read_text())
    assert man["complete"] and man["last_session"]["workers"] == workers
    main = json.loads((log / "main.json").read_text())["pid"]
    chunks = [json.loads((log / f"{c}.json").read_text()) for c in range(6)]
    pids = {c["pid"] for c in chunks}
    assert main not in pids and len(pids) == workers  # forked workers, one per --workers
    assert all(c["eigen"] == 1 for c in chunks)  # each worker is one core of XLA


def test_process_failure_and_dead_worker_are_one_line_and_resume(reference, tmp_path,
                                                                  jax_cache):
    out, log = tmp_path / "run", tmp_path / "log"
    line = one_line_stderr(cli_process(out, log, jax_cache, "--workers", 2, mode="enospc"), 2)
    assert "No space left" in line
    assert not (out / "chunks" / "3.done").exists()
    line = one_line_stderr(cli_process(out, log, jax_cache, "--workers", 2, "--resume",
                                       mode="die"), 1)
    assert line.startswith("error: --workers: a worker process died") and "--resume" in line
    assert not json.loads((out / "manifest.json").read_text()).get("complete")
    proc = cli_process(out, log, jax_cache, "--workers", 2, "--resume")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert chunk_files(out) == chunk_files(reference)


def test_killed_parent_takes_its_workers_and_the_lock_with_it(reference, tmp_path,
                                                                jax_cache):
    out, log = tmp_path / "run", tmp_path / "log"
    proc = cli_process(out, log, jax_cache, "--workers", 2, mode="hang", wait=False)
    hung = [log / "hang-0", log / "hang-1"]
    deadline = time.monotonic() + 300
    while not all(h.exists() and h.read_text() for h in hung):
        assert time.monotonic() < deadline and proc.poll() is None, "workers never started"
        time.sleep(0.05)
    workers = [int(h.read_text()) for h in hung]
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 30
    while any(Path(f"/proc/{w}").exists() for w in workers):  # gone, not orphaned
        assert time.monotonic() < deadline, "a worker outlived its parent"
        time.sleep(0.05)
    done = cli_process(out, log, jax_cache, "--workers", 2, "--resume")
    assert done.returncode == 0, done.stdout + done.stderr  # the lock went with them
    assert chunk_files(out) == chunk_files(reference)


# ----------------------------------------------------------------------------- the codec

def codecs(run_dir: Path) -> dict[str, list[str]]:
    """Each data variable's codec names, as its zarr.json declares them."""
    store = run_dir / "sweep.zarr"
    return {p.parent.name: [c["name"] for c in json.loads(p.read_text())["codecs"]]
            for p in store.glob("*/zarr.json") if p.parent.name not in ("K_Rp", "K_Rf")}


def test_new_stores_use_blosc_lz4(reference):
    found = codecs(reference)
    assert len(found) >= 12 and all(c == ["bytes", "blosc"] for c in found.values())
    meta = json.loads((reference / "sweep.zarr" / "stable" / "zarr.json").read_text())
    assert meta["codecs"][1]["configuration"]["cname"] == "lz4"
    assert meta["codecs"][1]["configuration"]["shuffle"] == "shuffle"


def test_resumed_old_run_keeps_its_codec(reference, tmp_path, monkeypatch):
    """A run started by hrcmap 0.1 (zstd level 0) goes on writing zstd when resumed: its
    chunks are those of a whole zstd run, and they read back as the blosc run's values."""
    import zarr.codecs as zc

    old = [zc.ZstdCodec(level=0)]
    with monkeypatch.context() as m:
        m.setattr(_zarr, "_compressors", lambda like=None: old)
        whole = tmp_path / "whole"
        assert sweep(whole, "--workers", 1).exit_code == 0
        part = tmp_path / "part"
        assert sweep(part, "--workers", 1, "--max-chunks", 2).exit_code == 0
    assert len(list((part / "chunks").glob("*.done"))) == 2
    res = sweep(part, "--workers", 2, "--resume")  # today's code, default codec blosc
    assert res.exit_code == 0, res.output
    assert all(c == ["bytes", "zstd"] for c in codecs(part).values())
    assert chunk_files(part) == chunk_files(whole)
    xr.testing.assert_identical(open_run(part).load(), open_run(reference).load())


def test_ctrl_c_stops_at_once_says_one_line_and_resume_completes(reference, tmp_path,
                                                                 jax_cache):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it) while a worker is
    inside a long chunk: the run stops at once, with one line and exit code 130; the chunks
    finished before it are kept, the one cut short has no marker, and --resume computes
    only what is missing, giving the store of an uninterrupted run."""
    out, log = tmp_path / "run", tmp_path / "log"
    proc = cli_process(out, log, jax_cache, "--workers", 2, mode="pause", wait=False,
                       session=True)
    deadline = time.monotonic() + 300
    hung = log / "hang-1"  # its pid is written just after the file is made
    while not (hung.exists() and hung.read_text() and (out / "chunks" / "0.done").exists()):
        assert time.monotonic() < deadline and proc.poll() is None, "chunks never ran"
        time.sleep(0.05)
    paused = int(hung.read_text())
    os.killpg(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)  # not the paused chunk's 600 s
    lines = [ln for ln in (stdout + stderr).splitlines() if ln.strip()]
    assert proc.returncode == 130, stdout + stderr
    assert lines == ["error: interrupted: the chunks finished so far are kept; rerun it with "
                     "--resume to finish"], stdout + stderr
    assert not Path(f"/proc/{paused}").exists()  # the worker went with the run
    # (a marker being written when the worker was killed leaves its temporary ".N.*.done")
    done = {int(p.stem) for p in (out / "chunks").glob("*.done") if p.stem.isdigit()}
    assert 0 in done and 1 not in done
    res = cli_process(out, log, jax_cache, "--workers", 2, "--resume")
    assert res.returncode == 0, res.stdout + res.stderr
    man = json.loads((out / "manifest.json").read_text())
    assert man["complete"] and man["last_session"]["chunks"] == 6 - len(done)
    assert chunk_files(out) == chunk_files(reference)


#: In a fresh interpreter, after a sweep worker's set-up (``worker``: the command's
#: one_malloc_arena, then the pool's initialiser), after the initialiser alone
#: (``initialiser``) or after none (``control``): the page faults of allocating and freeing
#: 100 MiB in 2 MiB blocks on this thread, then 80 MiB in 4 MiB blocks on a new thread each
#: round (as XLA's compute thread makes a chunk's outputs), four rounds each.
_FAULTS = textwrap.dedent("""
    import json, os, resource, sys, threading
    import numpy as np
    from hrcmap import _workers
    from hrcmap.sweeps import _run

    if sys.argv[1] == "worker":
        _workers.one_malloc_arena()
    if sys.argv[1] in ("worker", "initialiser"):
        _run._one_core_worker(os.getppid(), "/no/such/lock")

    def faults(make):
        f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        blocks = make()
        del blocks
        return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0

    def on_a_thread():
        box = []
        t = threading.Thread(target=lambda: box.append([np.ones(1 << 19) for _ in range(20)]))
        t.start()
        t.join()
        return box.pop()

    here = [faults(lambda: [np.ones(1 << 18) for _ in range(50)]) for _ in range(4)]
    print(json.dumps({"here": here, "thread": [faults(on_a_thread) for _ in range(4)]}))
""")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_a_worker_reuses_the_memory_its_chunks_free():
    """A chunk's freed buffers stay mapped in a worker (hrcmap._workers): the same
    allocations again fault no page in, on the worker's thread and on a new thread, where
    glibc's defaults give the memory back and fault it in again (the controls: without
    any set-up, each round; with the initialiser's thresholds but a thread's own arena,
    whose emptied 64 MiB heaps glibc unmaps, in some rounds)."""
    def rounds(how):
        proc = subprocess.run([sys.executable, "-c", _FAULTS, how], capture_output=True,
                              text=True, timeout=300, env={**os.environ, "PYTHONPATH": str(ROOT)})
        assert proc.returncode == 0, proc.stderr
        return json.loads(proc.stdout.splitlines()[-1])

    page = os.sysconf("SC_PAGE_SIZE")
    here, thread = 100 * 2**20 // page, 80 * 2**20 // page
    worker, initialiser, control = rounds("worker"), rounds("initialiser"), rounds("control")
    assert all(f < here // 20 for f in worker["here"][1:]), worker
    assert all(f < thread // 20 for f in worker["thread"][1:]), worker
    assert all(f > here // 2 for f in control["here"][1:]), control
    assert sum(initialiser["thread"][1:]) > thread // 20, initialiser
