"""A Dask worker that dies mid-sweep costs nothing: a scheduler and two worker processes
(``dask scheduler``, ``dask worker``, loopback only), one worker SIGKILLed once the first
chunk is written; the scheduler reruns its tasks on the other, and the store is the same
as a local run's."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import xarray as xr
from click.testing import CliRunner
from helpers import SMALL_SWEEP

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
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
