"""A Dask worker that dies mid-sweep costs nothing: a scheduler and two worker processes
(``dask scheduler``, ``dask worker``, loopback only), one worker SIGKILLed once the first
chunk is written; the scheduler reruns its tasks on the other, and the store is the same
as a local run's. A scheduler that hangs or dies mid-sweep ends the sweep with one line
(exit 1), and ``--resume`` completes the same store."""

from __future__ import annotations

import hashlib
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import xarray as xr
from click.testing import CliRunner
from helpers import SMALL_SWEEP

from hrcmap import InputError
from hrcmap.cli import cli
from hrcmap.sweeps import open_run

ROOT = Path(__file__).resolve().parents[1]
DASK = Path(sys.executable).with_name("dask")
# Analysis only (the workers compile one kernel, not the simulator's): 22 chunks.
CONFIG = SMALL_SWEEP


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(*args, env):
    return subprocess.Popen([str(DASK), *args], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)


def wait_for_workers(address: str, n: int, timeout: float = 120) -> None:
    from distributed import Client

    with Client(address, timeout="30s") as client:
        client.wait_for_workers(n, timeout=timeout)


def test_worker_killed_mid_sweep_gives_the_same_store(tmp_path):
    config = tmp_path / "sweep.toml"
    config.write_text(CONFIG)
    SMALL = [config, "--chunk-points", "8"]  # noqa: N806 - the other tests' name
    local = tmp_path / "local"
    res = run("sweep", *SMALL, "--out", local, "--quiet", "--workers", 1)
    assert res.exit_code == 0, res.output

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    procs = [start("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard",
                   env=env)]
    try:
        # --no-nanny: a killed worker stays dead (a nanny would restart it).
        workers = [start("worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                         "--no-nanny", "--no-dashboard", "--name", f"w{i}", env=env)
                   for i in range(2)]
        procs += workers
        wait_for_workers(address, 2)

        out = tmp_path / "dask"
        markers = out / "chunks"
        killed = {}

        def kill_after_first_chunk():
            deadline = time.time() + 300
            while time.time() < deadline and not list(markers.glob("*.done")):
                time.sleep(0.005)
            killed["done_before"] = len(list(markers.glob("*.done")))
            os.kill(workers[0].pid, signal.SIGKILL)
            workers[0].wait()
            killed["at"] = time.time()

        watcher = threading.Thread(target=kill_after_first_chunk, daemon=True)
        watcher.start()
        res = run("sweep", *SMALL, "--out", out, "--quiet", "--executor", "dask",
                  "--scheduler", address)
        watcher.join(timeout=60)
        assert res.exit_code == 0, res.output
        # The kill landed mid-sweep: one worker gone, chunks still to do when it went.
        assert "at" in killed and workers[0].returncode == -signal.SIGKILL
        assert 1 <= killed["done_before"] < 22
        assert workers[1].poll() is None
        xr.testing.assert_identical(open_run(out).load(), open_run(local).load())
        assert run("check", out).exit_code == 0
    finally:
        stop(procs)


def chunk_files(run_dir: Path) -> dict[str, str]:
    """sha256 of every file of the store but the root metadata (its attrs hold the version)."""
    store = run_dir / "sweep.zarr"
    return {str(p.relative_to(store)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(store.rglob("*")) if p.is_file() and p.name != "zarr.json"}


def stop(procs) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)


def cluster(env, n_workers: int = 1):
    """A ``dask scheduler`` and `n_workers` ``dask worker`` processes on 127.0.0.1."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [start("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard",
                   env=env)]
    procs += [start("worker", address, "--host", "127.0.0.1", "--nthreads", "1", "--no-nanny",
                    "--no-dashboard", env=env) for _ in range(n_workers)]
    try:
        wait_for_workers(address, n_workers)
    except BaseException:
        stop(procs)
        raise
    return address, procs


def sweep_and_stop_scheduler(args, out, address, procs, signum, env):
    """Start `hrcmap sweep` on the cluster, send its scheduler `signum` once a chunk more
    than the run had is written; (exit code, stdout, stderr, chunks written at the end)."""
    markers = out / "chunks"
    before = len(list(markers.glob("*.done")))
    try:
        sweep = subprocess.Popen(
            [sys.executable, "-m", "hrcmap.cli", "sweep", *map(str, args), "--out", str(out),
             "--executor", "dask", "--scheduler", address], env=env, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True, start_new_session=True)
        procs.append(sweep)
        deadline = time.time() + 300
        while (time.time() < deadline and sweep.poll() is None
               and len(list(markers.glob("*.done"))) <= before):
            time.sleep(0.005)
        os.kill(procs[0].pid, signum)
        # A hang guard, not a timing assertion: without one the sweep would wait forever.
        stdout, stderr = sweep.communicate(timeout=120)
        os.kill(procs[0].pid, signal.SIGKILL)  # a stopped scheduler too
        procs[1].wait(timeout=60)  # a worker without a nanny leaves with its scheduler
        written = len(list(markers.glob("*.done")))  # its task in flight may have finished
    finally:
        stop(procs)
    assert before < written < 40  # the signal landed mid-sweep
    return sweep.returncode, stdout, stderr, written


def one_line(rc, stdout, stderr, address, what, written, n_chunks):
    assert rc == 1, stderr  # a run failure, not bad input
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, stderr
    said = re.match(rf"error: --scheduler: {what} {address} with (\d+) of {n_chunks} chunks "
                    "written to ", lines[0])
    assert said and int(said[1]) <= written, stderr
    assert "--resume" in lines[0] and "Traceback" not in stderr and stdout == ""


def test_scheduler_hung_or_killed_mid_sweep_is_one_line_and_resume_completes(tmp_path):
    config = tmp_path / "sweep.toml"
    # 20 x 16 points in chunks of 8: 40 chunks, still running when the first is written.
    config.write_text(CONFIG.replace("num = 11", "num = 20"))
    n_chunks = 40
    args = [config, "--chunk-points", "8", "--quiet"]
    local = tmp_path / "local"
    res = run("sweep", *args, "--out", local, "--workers", 1)
    assert res.exit_code == 0, res.output

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    out = tmp_path / "dask"
    # A hung scheduler (SIGSTOP: its connections stay open) is asked whether it lives after
    # a heartbeat without a finished chunk, and given the connect timeout to answer.
    hung_env = {**env, "DASK_DISTRIBUTED__CLIENT__HEARTBEAT": "1s",
                "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "5s"}
    address, procs = cluster(env)
    *said, written = sweep_and_stop_scheduler(args, out, address, procs, signal.SIGSTOP,
                                              hung_env)
    one_line(*said, address, "got no answer from", written, n_chunks)
    # A killed one, while resuming on a fresh cluster.
    address, procs = cluster(env)
    *said, written = sweep_and_stop_scheduler([*args, "--resume"], out, address, procs,
                                              signal.SIGKILL, env)
    one_line(*said, address, "lost the connection to", written, n_chunks)

    # What was written is a readable, verified, unfinished run.
    partial = open_run(out, verify=True)["spectral_abscissa"].load()
    ref = open_run(local)["spectral_abscissa"].load()
    assert bool(ref.notnull().all())  # so NaN in `partial` marks an unwritten chunk only
    assert int(partial.notnull().sum()) == 8 * written
    xr.testing.assert_identical(partial, ref.where(partial.notnull()))
    with pytest.raises(InputError):
        open_run(out, require_complete=True)
    res = run("check", out)
    assert res.exit_code == 1
    assert f"{n_chunks - written} of {n_chunks} chunks not computed" in res.output, res.output

    # Resume (here with the local executor: the Dask path is the other test's and the one
    # above): only the missing chunks run, and the store is the local run's, byte for byte.
    res = run("sweep", *args, "--out", out, "--resume", "--workers", 1)
    assert res.exit_code == 0, res.output
    assert run("check", out).exit_code == 0
    assert chunk_files(out) == chunk_files(local)
    xr.testing.assert_identical(open_run(out).load(), open_run(local).load())


def test_no_worker_within_the_schedulers_timeout_is_one_line(tmp_path):
    """A cluster whose workers never come (a queue that holds the jobs) and whose scheduler
    sets ``no-workers-timeout``: the tasks fail there, and the sweep says so in one line."""
    import dask
    from distributed import LocalCluster

    config = tmp_path / "sweep.toml"
    config.write_text(CONFIG)
    out = tmp_path / "run"
    with dask.config.set({"distributed.scheduler.no-workers-timeout": "1s"}), \
            LocalCluster(n_workers=0, processes=False, protocol="tcp://", host="127.0.0.1",
                         dashboard_address=None,
                         scheduler_kwargs={"dashboard": False,
                                           "dashboard_address": "127.0.0.1:0"}) as cluster:
        res = run("sweep", config, "--out", out, "--quiet", "--chunk-points", "40",
                  "--executor", "dask", "--scheduler", cluster.scheduler_address)
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == 1, res.output
    assert len(lines) == 1 and lines[0].startswith(
        "error: --executor: a chunk's task found no worker to run it"), res.output
    res = run("check", out)
    assert res.exit_code == 1 and "6 of 6 chunks not computed" in res.output, res.output
