"""The run format's integrity: lock, checksummed markers, repair by --resume, ``hrcmap check``,
augmentation that keeps every attribute and variable, and one-line errors (issues 9, 10)."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner
from helpers import SMALL_SWEEP

from hrcmap.cli import cli
from hrcmap.sweeps import open_run
from hrcmap.sweeps._runs import LOCK, run_lock

CONFIG = SMALL_SWEEP
CHUNK = ["--chunk-points", "40"]  # (2, 16) chunks: 6 of them


def cli_run(*args):
    res = CliRunner().invoke(cli, [str(a) for a in args])
    return res


def one_line_error(res, code=2):
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == code, res.output
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    assert "Traceback" not in res.output
    return lines[0]


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "sweep.toml"
    path.write_text(CONFIG)
    return path


@pytest.fixture(scope="module")
def reference(config, tmp_path_factory):
    """A complete run, computed once, that every repaired run must equal."""
    out = tmp_path_factory.mktemp("ref") / "run"
    res = cli_run("sweep", config, "--out", out, "--quiet", *CHUNK)
    assert res.exit_code == 0, res.output
    return out


def sweep(config, out, *extra):
    return cli_run("sweep", config, "--out", out, "--quiet", *CHUNK, *extra)


def assert_same(a: Path, b: Path):
    xr.testing.assert_identical(open_run(a).load(), open_run(b).load())


def copy_run(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    (dst / LOCK).unlink(missing_ok=True)
    return dst


def chunk_file(run: Path, var: str, i: int) -> Path:
    return run / "sweep.zarr" / var / "c" / str(i) / "0"


def tree_digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def root_attrs(run: Path) -> dict:
    return json.loads((run / "sweep.zarr" / "zarr.json").read_text())["attributes"]


# ------------------------------------------------------------------- markers and repair


@pytest.mark.parametrize("damage", ["delete", "truncate", "garbage"])
def test_damaged_chunk_file_is_reported_and_recomputed(config, reference, tmp_path, damage):
    run = copy_run(reference, tmp_path / "run")
    target = chunk_file(run, "spectral_abscissa", 1)
    if damage == "delete":
        target.unlink()
    elif damage == "truncate":
        target.write_bytes(target.read_bytes()[:7])
    else:
        target.write_bytes(os.urandom(target.stat().st_size))
    res = cli_run("check", run)
    assert res.exit_code == 1 and "chunk 1:" in res.output and "spectral_abscissa" in res.output
    # Readers refuse the damaged run with one line instead of showing fill values.
    line = one_line_error(cli_run("plot", run, "spectral_abscissa", "--out", tmp_path / "a.png"))
    assert "damaged" in line and not (tmp_path / "a.png").exists()
    res = sweep(config, run, "--resume")
    assert res.exit_code == 0, res.output
    assert "recomputed" in res.output
    assert_same(reference, run)
    assert cli_run("check", run).exit_code == 0


def test_marker_directory_removed_resumes_everything(config, reference, tmp_path):
    run = copy_run(reference, tmp_path / "run")
    shutil.rmtree(run / "chunks")
    res = cli_run("check", run)
    assert res.exit_code == 1 and "6 of 6 chunks not computed" in res.output
    assert sweep(config, run, "--resume").exit_code == 0
    assert_same(reference, run)


def test_stray_markers_are_reported_and_removed(config, reference, tmp_path):
    run = copy_run(reference, tmp_path / "run")
    (run / "chunks" / "abc.done").write_text("")
    (run / "chunks" / "999.done").write_text("")
    res = cli_run("check", run)
    assert res.exit_code == 1
    assert "abc.done" in res.output and "999.done" in res.output
    assert sweep(config, run, "--resume").exit_code == 0
    assert not (run / "chunks" / "abc.done").exists()
    assert not (run / "chunks" / "999.done").exists()
    assert cli_run("check", run).exit_code == 0
    assert_same(reference, run)


def test_half_written_chunk_file_of_a_killed_worker_is_removed_by_resume(config, reference,
                                                                         tmp_path):
    """A worker killed between writing a chunk file's temporary copy and renaming it
    leaves ``*.partial`` beside the chunk files (its chunk has no marker): --resume removes
    it and recomputes the chunk, so the store's files are those of an uninterrupted run."""
    run = copy_run(reference, tmp_path / "run")
    target = chunk_file(run, "spectral_abscissa", 4)
    stale = target.with_name(f"{target.name}.0123456789abcdef.partial")
    stale.write_bytes(target.read_bytes()[:5])
    target.unlink()
    (run / "chunks" / "4.done").unlink()
    assert sweep(config, run, "--resume").exit_code == 0
    assert not list((run / "sweep.zarr").rglob("*.partial"))
    assert tree_digest(run / "sweep.zarr") == tree_digest(reference / "sweep.zarr")
    assert cli_run("check", run).exit_code == 0


def test_legacy_empty_marker_is_not_trusted(config, reference, tmp_path):
    run = copy_run(reference, tmp_path / "run")
    (run / "chunks" / "2.done").write_text("")  # what hrcmap < 0.2 wrote
    res = cli_run("check", run)
    assert res.exit_code == 1 and "chunk 2: its marker holds no checksums" in res.output
    assert sweep(config, run, "--resume").exit_code == 0
    assert cli_run("check", run).exit_code == 0


def test_marker_cut_short_by_a_crash_is_recomputed(config, reference, tmp_path):
    """Markers are written without fsync (write_marker): a machine's crash can leave one
    cut short, or one whose chunk files never reached the disk; --resume recomputes both."""
    run = copy_run(reference, tmp_path / "run")
    text = (run / "chunks" / "1.done").read_text()
    (run / "chunks" / "1.done").write_text(text[: len(text) // 3])
    man = json.loads((run / "manifest.json").read_text())
    grid = [-(-n // c) for n, c in zip(man["shape"], man["chunks"], strict=True)]
    key = "/".join(["c", *map(str, np.unravel_index(3, grid))])  # chunk 3, C order
    lost = run / "sweep.zarr" / "det_S" / key
    assert lost.stat().st_size > 0
    lost.write_bytes(b"")  # its data lost, its marker kept
    res = cli_run("check", run)
    assert res.exit_code == 1 and "chunk 1: its marker holds no checksums" in res.output
    assert "chunk 3: the chunk file of det_S is not what was written" in res.output
    assert sweep(config, run, "--resume").exit_code == 0
    assert tree_digest(run / "sweep.zarr") == tree_digest(reference / "sweep.zarr")
    assert cli_run("check", run).exit_code == 0


def _marker(run: Path, cid: int) -> dict:
    return json.loads((run / "chunks" / f"{cid}.done").read_text())


def test_a_marker_holds_each_chunk_file_size_and_xxh3_128(reference):
    """The checksum is of the file's bytes as stored (xxhash's reference implementation
    of XXH3-128 on them), null where the chunk is all fill and has no file."""
    import xxhash

    files = 0
    for cid in range(6):
        doc = _marker(reference, cid)
        assert doc["chunk"] == cid
        for var, entry in doc["variables"].items():
            path = chunk_file(reference, var, cid)
            if entry is None:
                assert not path.exists()
                continue
            data = path.read_bytes()
            assert entry == {"size": len(data), "xxh3_128": xxhash.xxh3_128(data).hexdigest()}
            files += 1
    assert files >= 6 * 10


def test_markers_of_older_runs_with_sha256_still_verify(config, reference, tmp_path):
    """Runs marked before the switch to xxh3_128 hold sha256: check and --resume verify
    them with it, keep what matches, and recompute a chunk whose file does not match."""
    run = copy_run(reference, tmp_path / "run")
    for cid in range(6):
        doc = _marker(run, cid)
        doc["variables"] = {
            var: None if e is None else {
                "size": e["size"],
                "sha256": hashlib.sha256(chunk_file(run, var, cid).read_bytes()).hexdigest()}
            for var, e in doc["variables"].items()}
        (run / "chunks" / f"{cid}.done").write_text(json.dumps(doc, sort_keys=True))
    res = cli_run("check", run)
    assert res.exit_code == 0, res.output
    target = chunk_file(run, "det_S", 4)
    target.write_bytes(os.urandom(target.stat().st_size))  # same size, other bytes
    res = cli_run("check", run)
    assert res.exit_code == 1 and "chunk 4: the chunk file of det_S is not what" in res.output
    res = sweep(config, run, "--resume")
    assert res.exit_code == 0 and "1 chunk(s) failed verification" in res.output, res.output
    assert tree_digest(run / "sweep.zarr") == tree_digest(reference / "sweep.zarr")
    assert "sha256" in json.dumps(_marker(run, 0)) and "xxh3_128" in json.dumps(_marker(run, 4))
    assert cli_run("check", run).exit_code == 0


def test_a_checksum_hrcmap_does_not_know_is_not_trusted(config, reference, tmp_path):
    run = copy_run(reference, tmp_path / "run")
    doc = _marker(run, 2)
    doc["variables"]["det_S"] = {"size": doc["variables"]["det_S"]["size"], "md5": "0" * 32}
    (run / "chunks" / "2.done").write_text(json.dumps(doc))
    res = cli_run("check", run)
    assert res.exit_code == 1 and "chunk 2: the chunk file of det_S is not what" in res.output
    assert sweep(config, run, "--resume").exit_code == 0
    assert cli_run("check", run).exit_code == 0


def test_truncated_manifest(config, reference, tmp_path):
    run = copy_run(reference, tmp_path / "run")
    text = (run / "manifest.json").read_text()
    (run / "manifest.json").write_text(text[: len(text) // 2])
    res = cli_run("check", run)
    assert res.exit_code == 1 and "manifest.json" in res.output
    line = one_line_error(cli_run("plot", run, "stable", "--out", tmp_path / "s.png"))
    assert "manifest.json" in line and "damaged" in line
    line = one_line_error(cli_run("certify", run, "--quiet"))
    assert "manifest.json" in line
    res = sweep(config, run, "--resume")
    assert res.exit_code == 0, res.output
    assert json.loads((run / "manifest.json").read_text())["complete"]
    assert_same(reference, run)


@pytest.mark.parametrize("where", ["root", "variable", "deleted"])
def test_damaged_or_deleted_store_is_rebuilt_by_resume(config, reference, tmp_path, where):
    run = copy_run(reference, tmp_path / "run")
    if where == "root":
        (run / "sweep.zarr" / "zarr.json").write_text("{not json")
    elif where == "variable":
        (run / "sweep.zarr" / "stable" / "zarr.json").write_text("\x00\x01")
    else:
        shutil.rmtree(run / "sweep.zarr")
    res = cli_run("check", run)
    assert res.exit_code == 1 and "Traceback" not in res.output
    assert len([ln for ln in res.output.splitlines() if ln.strip()]) >= 1
    one_line_error(cli_run("plot", run, "stable", "--out", tmp_path / "s.png"))
    res = sweep(config, run, "--resume")
    assert res.exit_code == 0, res.output
    assert_same(reference, run)
    assert cli_run("check", run).exit_code == 0


def test_folder_with_only_a_temporary_manifest_counts_as_empty(config, reference, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / ".manifest.k2j1x.tmp.json").write_text('{"config_ha')  # killed mid-write
    (run / LOCK).write_text("12345\n")
    line = one_line_error(sweep(config, run, "--resume"))  # nothing to resume: say so
    assert "holds no hrcmap run" in line and "drop --resume" in line
    res = sweep(config, run)
    assert res.exit_code == 0, res.output
    assert_same(reference, run)


def test_killed_run_resumes_after_a_kill_mid_run(config, reference, tmp_path):
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "hrcmap.cli", "sweep", str(config), "--out", str(run),
           "--quiet", "--chunk-points", "16"]  # 11 chunks
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not list((run / "chunks").glob("*.done")):
        time.sleep(0.002)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(list((run / "chunks").glob("*.done")))
    manifest = json.loads((run / "manifest.json").read_text())
    assert 1 <= done < manifest["n_chunks"] and not manifest.get("complete")  # mid-run
    res = cli_run("sweep", config, "--out", run, "--quiet", "--resume")
    assert res.exit_code == 0, res.output
    assert_same(reference, run)


# ------------------------------------------------------------------- the lock


def test_second_writer_exits_2_naming_the_holder(config, reference, tmp_path):
    run = copy_run(reference, tmp_path / "run")
    before = tree_digest(run / "sweep.zarr")
    with run_lock(run):
        line = one_line_error(sweep(config, run, "--resume"))
        assert f"PID {os.getpid()}" in line
        line = one_line_error(cli_run("certify", run, "--quiet"))
        assert f"PID {os.getpid()}" in line
        line = one_line_error(cli_run("plot", run, "stable", "--out", tmp_path / "s.png"))
        assert "being written" in line
    with run_lock(run, exclusive=False):  # a reader blocks writers, not other readers
        line = one_line_error(cli_run("certify", run, "--quiet"))
        assert "being read" in line
        assert cli_run("plot", run, "stable", "--out", tmp_path / "s.png").exit_code == 0
    assert tree_digest(run / "sweep.zarr") == before


def test_two_sweeps_started_at_once_leave_one_good_run(config, reference, tmp_path):
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "hrcmap.cli", "sweep", str(config), "--out", str(run),
           "--quiet", "--chunk-points", "16"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    results = [(p.wait(), p.stderr.read()) for p in procs]
    codes = sorted(code for code, _ in results)
    assert codes == [0, 2], results
    loser = next(err for code, err in results if code == 2)
    assert "Traceback" not in loser and len(loser.strip().splitlines()) == 1
    assert "being written" in loser or "holds an hrcmap run" in loser
    assert cli_run("check", run).exit_code == 0
    assert_same(reference, run)


# ------------------------------------------------------------------- augmentation


def test_certify_keeps_attributes_and_variables_byte_identical(config, tmp_path):
    run = tmp_path / "run"
    assert sweep(config, run).exit_code == 0
    attrs = root_attrs(run)
    assert attrs["config_toml"] and attrs["config_hash"] and attrs["kind"] == "coupled"
    original = {v: tree_digest(run / "sweep.zarr" / v) for v in open_run(run).data_vars}
    coords = {c: tree_digest(run / "sweep.zarr" / c) for c in ("K_Rp", "K_Rf")}

    def unchanged():
        assert root_attrs(run) == attrs
        for v, digest in original.items():
            assert tree_digest(run / "sweep.zarr" / v) == digest, v
        for c, digest in coords.items():
            assert tree_digest(run / "sweep.zarr" / c) == digest, c

    assert cli_run("certify", run, "--quiet").exit_code == 0
    unchanged()
    cert1 = tree_digest(run / "sweep.zarr" / "certified")
    res = cli_run("certify", run, "--quiet", "--periods", "0.002,0.01")
    assert res.exit_code == 0, res.output
    unchanged()
    assert tree_digest(run / "sweep.zarr" / "certified") == cert1
    assert "max_stable_period" in open_run(run)
    assert cli_run("check", run).exit_code == 0
    res = cli_run("report", run, "--format", "html")
    assert res.exit_code == 0, res.output
    unchanged()
    html = (run / "report.html").read_text()
    assert attrs["config_hash"][:16] in html and "(no configuration stored)" not in html


def test_certify_killed_mid_way_leaves_a_readable_run(config, tmp_path):
    clean, run = tmp_path / "clean", tmp_path / "run"
    assert cli_run("sweep", config, "--out", clean, "--quiet", "--chunk-points", "16"
                   ).exit_code == 0
    copy_run(clean, run)
    assert cli_run("certify", clean, "--quiet").exit_code == 0
    attrs = root_attrs(run)
    proc = subprocess.Popen([sys.executable, "-m", "hrcmap.cli", "certify", str(run),
                             "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def certified_chunks():
        n = 0
        for p in (run / "chunks").glob("*.done"):
            with contextlib.suppress(ValueError, OSError):
                n += "certified" in json.loads(p.read_text())["variables"]
        return n

    deadline = time.time() + 120
    while time.time() < deadline and certified_chunks() < 1:
        time.sleep(0.002)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 1 <= certified_chunks() < 11  # killed mid-way
    assert root_attrs(run) == attrs
    ds = open_run(run)
    assert "certified" not in ds and "stable" in ds  # the partial variable is not shown
    res = cli_run("check", run)
    assert res.exit_code == 1 and "interrupted" in res.output
    assert cli_run("certify", run, "--quiet").exit_code == 0
    assert root_attrs(run) == attrs
    assert_same(clean, run)
    assert cli_run("check", run).exit_code == 0


# ------------------------------------------------------------------- Dask


def test_dask_workers_that_do_not_share_the_run_fail_loudly(config, tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    from hrcmap.sweeps import _run

    elsewhere = tmp_path / "elsewhere"
    real = _run.run_chunk

    def misplaced(run_dir, raw, chunks, cid):  # a worker that sees another copy of the path
        if cid % 3 == 0:
            return real(run_dir, raw, chunks, cid)
        if not elsewhere.exists():
            # Whole before any chunk uses it: Dask runs chunks on threads, and one that
            # saw a half-made copy wrote through zarr into an array not copied yet.
            part = tmp_path / f"copy-{cid}"
            shutil.copytree(run_dir, part)
            try:
                os.rename(part, elsewhere)
            except OSError:  # another thread's copy is there
                shutil.rmtree(part)
        return real(elsewhere, raw, chunks, cid)

    monkeypatch.setattr(_run, "run_chunk", misplaced)
    run = tmp_path / "run"
    line = one_line_error(sweep(config, run, "--executor", "dask"), code=1)
    assert "4 of 6 chunks are missing" in line and "share the run directory" in line
    assert not json.loads((run / "manifest.json").read_text()).get("complete")
    monkeypatch.setattr(_run, "run_chunk", real)
    assert sweep(config, run, "--resume").exit_code == 0
    assert cli_run("check", run).exit_code == 0


@pytest.mark.parametrize("address", ["garbage://x", "tcp://127.0.0.1:1"])
def test_bad_or_unreachable_scheduler_writes_nothing(config, tmp_path, address):
    pytest.importorskip("distributed")
    run = tmp_path / "run"
    line = one_line_error(sweep(config, run, "--executor", "dask", "--scheduler", address))
    assert "--scheduler" in line
    assert not run.exists()


# ------------------------------------------------------------------- filesystem errors


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EROFS])
def test_full_or_read_only_disk_is_one_line_and_resumable(config, reference, tmp_path,
                                                          monkeypatch, code):
    from hrcmap.sweeps import _run

    real, calls = _run.write_chunk, []

    def failing(run_dir, dims, region, values):
        calls.append(1)
        if len(calls) == 3:
            raise OSError(code, os.strerror(code), str(run_dir / "sweep.zarr"))
        return real(run_dir, dims, region, values)

    monkeypatch.setattr(_run, "write_chunk", failing)
    run = tmp_path / "run"
    line = one_line_error(sweep(config, run, "--workers", 1))  # one: the 3rd write is chunk 2
    assert os.strerror(code) in line and "sweep.zarr" in line
    assert len(list((run / "chunks").glob("*.done"))) == 2  # nothing marked that failed
    monkeypatch.setattr(_run, "write_chunk", real)
    assert sweep(config, run, "--resume").exit_code == 0
    assert_same(reference, run)


@pytest.mark.parametrize("how", ["beneath-file", "dangling-link"])
def test_out_that_cannot_be_a_folder(config, tmp_path, how):
    afile = tmp_path / "afile"
    afile.write_text("x")
    if how == "beneath-file":
        out = afile / "run"
    else:
        out = tmp_path / "link"
        out.symlink_to(tmp_path / "nowhere")
    before = sorted(p.name for p in tmp_path.iterdir())
    one_line_error(sweep(config, out))
    one_line_error(cli_run("plot", tmp_path, "stable", "--out", afile / "x.png"))
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_plot_refuses_a_partial_run_without_manifest(config, tmp_path):
    run = tmp_path / "run"
    assert sweep(config, run, "--max-chunks", "2").exit_code == 0
    (run / "manifest.json").unlink()
    line = one_line_error(cli_run("plot", run, "stable", "--out", tmp_path / "s.png"))
    assert "RUN_DIR" in line
    assert not (tmp_path / "s.png").exists()


def test_resume_lists_the_markers_once(config, reference, tmp_path, monkeypatch):
    from hrcmap.sweeps import _run

    run = tmp_path / "run"
    assert sweep(config, run, "--max-chunks", "1").exit_code == 0
    calls = []
    real = _run.done_chunks
    monkeypatch.setattr(_run, "done_chunks", lambda *a: calls.append(1) or real(*a))
    assert sweep(config, run, "--resume").exit_code == 0
    assert len(calls) <= 2  # once before and once after the work, not once per chunk
    assert_same(reference, run)


def test_lock_is_released_when_a_command_fails(config, reference, tmp_path):
    run = copy_run(reference, tmp_path / "run")
    assert sweep(config, run, "--resume", "--set", "K_Hd=40").exit_code == 2
    box = {}
    t = threading.Thread(target=lambda: box.update(r=cli_run("check", run)))
    t.start()
    t.join(60)
    assert box["r"].exit_code == 0


def test_huge_grid_is_refused_with_the_estimate_and_the_flag(config, tmp_path):
    run = tmp_path / "run"
    line = one_line_error(sweep(config, run, "--set", "sweep.K_Rp.num=100000000"))
    assert "--allow-large" in line and "GB" in line
    assert not run.exists()
