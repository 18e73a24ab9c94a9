"""Runs on object storage (issue 13): ``--out s3://BUCKET/RUN`` against a real S3 API that
the test serves on 127.0.0.1 (moto's server mode) through s3fs, configured only by the
standard environment (``AWS_ENDPOINT_URL_S3``, ``AWS_ACCESS_KEY_ID``, ...).

A sweep there, a SIGKILL mid-run and ``--resume``, the readers, the lock object (a live
holder refuses a second writer, a dead one is taken over), ``file://`` URLs, and the bad
inputs; every finished run is compared with a local run: the decoded arrays, every Zarr
chunk object's bytes and every marker's checksums."""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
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
from hrcmap.sweeps import _runs as runs
from hrcmap.sweeps import open_run
from hrcmap.sweeps._runs import LOCK, run_lock

ROOT = Path(__file__).resolve().parents[1]
BUCKET = "runs"
CHUNK = ["--chunk-points", "40"]  # (2, 16) chunks: 6 of them
N_CHUNKS = 6


def cli_run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def one_line_error(res, code=2) -> str:
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == code, res.output
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    assert "Traceback" not in res.output
    return lines[0]


@pytest.fixture(scope="module")
def s3():
    """A moto S3 server on 127.0.0.1 (a port the OS picks), one bucket, and the AWS
    environment pointing at it (inherited by the subprocesses below)."""
    from moto.server import ThreadedMotoServer

    logging.getLogger("werkzeug").setLevel(logging.ERROR)  # one line per request otherwise
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    mp = pytest.MonkeyPatch()
    for k, v in {"AWS_ENDPOINT_URL_S3": f"http://{host}:{port}", "AWS_ACCESS_KEY_ID": "test",
                 "AWS_SECRET_ACCESS_KEY": "test", "AWS_DEFAULT_REGION": "us-east-1"}.items():
        mp.setenv(k, v)
    mp.delenv("AWS_PROFILE", raising=False)
    import s3fs

    fs = s3fs.S3FileSystem(use_listings_cache=False, skip_instance_cache=True)
    fs.mkdir(BUCKET)
    try:
        yield fs
    finally:
        mp.undo()
        server.stop()


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "sweep.toml"
    path.write_text(SMALL_SWEEP)
    return path


@pytest.fixture(scope="module")
def reference(config, tmp_path_factory):
    """A complete local run with the same chunking, that every S3 run must equal."""
    out = tmp_path_factory.mktemp("ref") / "run"
    res = cli_run("sweep", config, "--out", out, "--quiet", *CHUNK)
    assert res.exit_code == 0, res.output
    return out


def local_tree(root: Path) -> dict[str, str]:
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def s3_tree(fs, root: str) -> dict[str, str]:
    return {p[len(root) + 1:]: hashlib.sha256(fs.cat_file(p)).hexdigest()
            for p in sorted(fs.find(root))}


def assert_same_run(fs, url: str, reference: Path):
    """Decoded arrays, every Zarr object's bytes (chunks and metadata) and every marker."""
    xr.testing.assert_identical(open_run(url).load(), open_run(reference).load())
    root = url.removeprefix("s3://")
    want = local_tree(reference / "sweep.zarr")
    assert len([k for k in want if "/c/" in k]) >= N_CHUNKS  # chunk files compared too
    assert s3_tree(fs, f"{root}/sweep.zarr") == want
    markers = {Path(p).name: json.loads(fs.cat_file(p)) for p in fs.find(f"{root}/chunks")}
    assert markers == {p.name: json.loads(p.read_text())
                       for p in (reference / "chunks").glob("*.done")}
    assert len(markers) == N_CHUNKS


def explore_serves(url: str) -> None:
    """`hrcmap explore URL --port 0` reads the run (before it prints its address), serves
    the page (HTTP 200) and stops on SIGTERM with exit code 0."""
    import urllib.request

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    proc = subprocess.Popen([sys.executable, "-m", "hrcmap.cli", "explore", url, "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = proc.stdout.readline()
        assert line.startswith(f"serving {url} at http://127.0.0.1:"), (
            line, proc.stderr.read() if proc.poll() is not None else "")
        page = line.split(" at ")[1].split()[0]
        with urllib.request.urlopen(page, timeout=60) as resp:
            assert resp.status == 200 and b"bokeh" in resp.read().lower()
    finally:
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0 and "Traceback" not in err, err

def test_sweep_and_every_reader_on_s3(s3, config, reference, tmp_path):
    url = f"s3://{BUCKET}/whole"
    res = cli_run("sweep", config, "--out", url, "--quiet", *CHUNK)
    assert res.exit_code == 0, res.output
    assert f"wrote {url}/sweep.zarr" in res.output
    assert_same_run(s3, url, reference)
    assert not s3.exists(f"{BUCKET}/whole/{LOCK}")  # the writer's lock object is released

    res = cli_run("check", url)
    assert res.exit_code == 0 and f"{N_CHUNKS} chunks verified" in res.output, res.output
    res = cli_run("plot", url, "stable", "--out", tmp_path / "s.png")
    assert res.exit_code == 0 and (tmp_path / "s.png").stat().st_size > 1000, res.output
    res = cli_run("export", url, "--out", tmp_path / "t.csv", "--vars", "stable")
    assert res.exit_code == 0, res.output
    table = (tmp_path / "t.csv").read_text().splitlines()
    assert len(table) == 1 + 11 * 16
    res = cli_run("report", url, "--format", "html")
    assert res.exit_code == 0 and f"wrote {url}/report.html" in res.output, res.output
    html = s3.cat_file(f"{BUCKET}/whole/report.html").decode()
    assert "<html" in html.lower() and "K_Rp" in html
    # compare: the run on S3 against the local one (the same values: nothing differs)
    res = cli_run("compare", url, reference, "--out", tmp_path / "cmp")
    assert res.exit_code == 0 and res.output.startswith("0 of 176 points differ"), res.output
    assert json.loads((tmp_path / "cmp" / "summary.json").read_text())["run_a"] == url
    explore_serves(url)
    # validate: a swept point of the S3 run on the MuJoCo UR5; the record's analysis is the
    # run's stored one at that point (read from S3)
    val = tmp_path / "val"
    res = cli_run("validate", url, "--points", "K_Rp=5,K_Rf=5", "--rate", "500",
                  "--no-render", "--out", val)
    assert res.exit_code == 0, res.output
    (rec,) = json.loads((val / "validation.json").read_text())
    stored = open_run(reference).sel(K_Rp=5.0, K_Rf=5.0).load()
    assert rec["reduced"]["spectral_abscissa"] == float(stored["spectral_abscissa"])
    assert rec["reduced"]["stable"] == bool(stored["stable"]) and "mujoco" in rec

    # certify RUN_DIR adds its variables and leaves the sweep's objects byte-identical.
    res = cli_run("certify", url, "--quiet")
    assert res.exit_code == 0, res.output
    ds = open_run(url, require_complete=True, verify=True)
    assert {"certified", "decay_rate"} <= set(ds.data_vars)
    stable, cert = ds["stable"].values, ds["certified"].values
    assert cert.any() and not (cert & ~stable).any()  # a certificate implies stability
    tree = s3_tree(s3, f"{BUCKET}/whole/sweep.zarr")
    for k, digest in local_tree(reference / "sweep.zarr").items():
        if k != "zarr.json":  # the root group lists the new variables' metadata too
            assert tree[k] == digest, k


def test_sigkill_mid_run_then_resume_on_s3(s3, config, reference):
    url = f"s3://{BUCKET}/killed"
    cmd = [sys.executable, "-m", "hrcmap.cli", "sweep", str(config), "--out", url, "--quiet",
           *CHUNK]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    markers = f"{BUCKET}/killed/chunks"
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if s3.exists(markers) and s3.ls(markers):
            break
        time.sleep(0.05)  # the server runs in this process: poll gently
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(s3.ls(markers))
    manifest = json.loads(s3.cat_file(f"{BUCKET}/killed/manifest.json"))
    assert 1 <= done < manifest["n_chunks"] and not manifest.get("complete")  # mid-run
    held = json.loads(s3.cat_file(f"{BUCKET}/killed/{LOCK}"))  # the kill left its lock
    assert held["pid"] == proc.pid and held["host"] == socket.gethostname()

    res = cli_run("sweep", config, "--out", url, "--quiet", "--resume")
    assert res.exit_code == 0, res.output
    assert f"took over the lock of {url} (PID {proc.pid} on this host" in res.output
    assert_same_run(s3, url, reference)


def test_lock_object_live_holder_stale_holder_heartbeat_and_repair(s3, config, reference,
                                                                   monkeypatch):
    url = f"s3://{BUCKET}/locked"
    res = cli_run("sweep", config, "--out", url, "--quiet", *CHUNK, "--max-chunks", "1")
    assert res.exit_code == 0, res.output
    before = s3_tree(s3, f"{BUCKET}/locked")
    lock_key = f"{BUCKET}/locked/{LOCK}"
    monkeypatch.setattr(runs, "HEARTBEAT_S", 0.05)
    with run_lock(url):
        first = json.loads(s3.cat_file(lock_key))
        assert first["pid"] == os.getpid()
        line = one_line_error(cli_run("sweep", config, "--out", url, "--quiet", "--resume"))
        assert f"PID {os.getpid()} on {socket.gethostname()}" in line and "being written" in line
        deadline = time.time() + 30
        while json.loads(s3.cat_file(lock_key))["heartbeat"] == first["heartbeat"]:
            assert time.time() < deadline, "the heartbeat was never refreshed"
            time.sleep(0.05)
        assert json.loads(s3.cat_file(lock_key))["token"] == first["token"]
    assert not s3.exists(lock_key)
    assert s3_tree(s3, f"{BUCKET}/locked") == before  # the refused writer wrote nothing

    # A holder on another machine whose heartbeat stopped longer ago than the TTL is gone.
    old = time.time() - runs.LOCK_TTL_S - 5
    s3.pipe_file(lock_key, json.dumps({"host": "elsewhere", "pid": 1, "token": "x",
                                       "started": old, "heartbeat": old}).encode())
    res = cli_run("sweep", config, "--out", url, "--quiet", "--resume")
    assert res.exit_code == 0, res.output
    assert "took over the lock" in res.output and "heartbeat is" in res.output
    # ... but one whose heartbeat is fresh is not, though its PID means nothing here.
    now = time.time()
    s3.pipe_file(lock_key, json.dumps({"host": "elsewhere", "pid": 1, "token": "x",
                                       "started": now, "heartbeat": now}).encode())
    line = one_line_error(cli_run("certify", url, "--quiet"))
    assert "PID 1 on elsewhere" in line
    s3.rm_file(lock_key)

    # A damaged chunk object is found by check and recomputed by --resume.
    key = f"{BUCKET}/locked/sweep.zarr/stable/c/2/0"
    s3.pipe_file(key, s3.cat_file(key)[:-1])
    res = cli_run("check", url)
    assert res.exit_code == 1 and "chunk 2: the chunk file of stable" in res.output
    res = cli_run("sweep", config, "--out", url, "--quiet", "--resume")
    assert res.exit_code == 0 and "1 chunk(s) failed verification" in res.output, res.output
    assert_same_run(s3, url, reference)


@pytest.mark.parametrize("stale", [False, True])
def test_two_writers_racing_for_the_lock_object_one_wins(s3, stale):
    """Eight threads take the lock of one run at once (a free lock, or a stale one to
    take over): the conditional PUTs let exactly one of them hold it."""
    url = f"s3://{BUCKET}/race-{stale}"
    key = f"{BUCKET}/race-{stale}/{LOCK}"
    if stale:
        old = time.time() - runs.LOCK_TTL_S - 5
        s3.pipe_file(key, json.dumps({"host": "elsewhere", "pid": 1, "token": "x",
                                      "started": old, "heartbeat": old}).encode())
    barrier, release = threading.Barrier(8), threading.Event()
    won, refused = [], []

    def writer(i):
        barrier.wait()
        try:
            with run_lock(url):
                won.append(i)
                release.wait(30)
        except InputError as exc:
            refused.append(exc.message)

    threads = [threading.Thread(target=writer, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    deadline = time.time() + 30
    while len(won) + len(refused) < 8 and time.time() < deadline:
        time.sleep(0.02)
    assert len(won) == 1 and len(refused) == 7, (won, refused)
    assert all("being written" in m or "taken over by another" in m for m in refused)
    release.set()
    for t in threads:
        t.join()
    assert not s3.exists(key)


def test_file_url_is_a_local_run(config, reference, tmp_path):
    run = tmp_path / "run"
    url = f"file://{run}"
    res = cli_run("sweep", config, "--out", url, "--quiet", *CHUNK, "--max-chunks", "3")
    assert res.exit_code == 0, res.output
    assert len(list((run / "chunks").glob("*.done"))) == 3
    with run_lock(run):  # the flock of the local folder: the file:// writer sees it
        line = one_line_error(cli_run("sweep", config, "--out", url, "--quiet", "--resume"))
        assert f"PID {os.getpid()}" in line
    res = cli_run("sweep", config, "--out", url, "--quiet", "--resume")
    assert res.exit_code == 0, res.output
    assert cli_run("check", url).exit_code == 0
    xr.testing.assert_identical(open_run(url).load(), open_run(reference).load())
    assert local_tree(run / "sweep.zarr") == local_tree(reference / "sweep.zarr")
    res = cli_run("report", url, "--format", "html")
    assert res.exit_code == 0 and f"wrote {run / 'report.html'}" in res.output, res.output
    assert not list(run.glob(".report*"))  # the local atomic write, no temporary left


@pytest.mark.parametrize("out, needle", [
    ("nosuch://b/run", "is not a storage scheme fsspec knows"),
    (f"s3://{BUCKET}", "names a bucket, not a folder"),
    ("s3://no-such-bucket/run", "bucket no-such-bucket does not exist"),
])
def test_bad_out_url_is_one_line_and_writes_nothing(s3, config, out, needle):
    before = s3.find(BUCKET)
    line = one_line_error(cli_run("sweep", config, "--out", out, "--quiet"))
    assert line.startswith("error: --out: ") and needle in line
    assert s3.find(BUCKET) == before and not s3.exists("no-such-bucket")


def test_missing_s3fs_names_the_extra(monkeypatch, config):
    import fsspec

    def no_s3fs(protocol):
        raise ImportError("Install s3fs to access S3")

    monkeypatch.setattr(fsspec, "get_filesystem_class", no_s3fs)
    line = one_line_error(cli_run("sweep", config, "--out", "s3://b/run", "--quiet"))
    assert line.startswith("error: --out: ") and "pip install 'hrcmap[s3]'" in line
    line = one_line_error(cli_run("check", "s3://b/run"))
    assert line.startswith("error: RUN_DIR: ") and "hrcmap[s3]" in line


@pytest.mark.parametrize("cmd", [["check"], ["plot", "_", "stable", "--out", "x.png"],
                                 ["export", "_", "--out", "x.csv"], ["report"],
                                 ["certify"], ["validate", "_", "--out", "v", "--no-render"],
                                 ["compare", "_", "_", "--out", "v"],
                                 ["explore", "_", "--port", "0"]])
def test_missing_s3_run_is_one_line(s3, cmd, tmp_path):
    args = [f"s3://{BUCKET}/missing" if a == "_" else a for a in cmd]
    if len(args) == 1:
        args.append(f"s3://{BUCKET}/missing")
    args = [str(tmp_path / a) if a in ("x.png", "x.csv", "v") else a for a in args]
    line = one_line_error(cli_run(*args))
    assert f"s3://{BUCKET}/missing" in line
    assert not s3.exists(f"{BUCKET}/missing") and not list(tmp_path.iterdir())


# ------------------------------------------------------------------- Dask workers


def test_dask_worker_processes_write_to_s3(s3, config, reference, tmp_path):
    """A scheduler and two ``dask worker`` processes (loopback), which know the bucket
    only from their environment: the run they write equals a local one."""
    from distributed import Client

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    dask = Path(sys.executable).with_name("dask")

    def start(*args):
        return subprocess.Popen([str(dask), *args], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True)

    procs = [start("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard")]
    try:
        procs += [start("worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                        "--no-dashboard", "--name", f"w{i}") for i in range(2)]
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        url = f"s3://{BUCKET}/dask"
        res = cli_run("sweep", config, "--out", url, "--quiet", *CHUNK, "--executor", "dask",
                      "--scheduler", address)
        assert res.exit_code == 0, res.output
        manifest = json.loads(s3.cat_file(f"{BUCKET}/dask/manifest.json"))
        assert manifest["last_session"]["executor"] == "dask"
        assert_same_run(s3, url, reference)
    finally:
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            p.wait()
