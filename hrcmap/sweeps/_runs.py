"""The run format: one module owns a run directory (store, manifest, markers, lock).

Layout of ``RUN_DIR``::

    manifest.json        config hash, kind, dims, shape, chunk shape, progress, versions
    sweep.zarr/          the dataset (:mod:`._zarr`), one Zarr chunk per chunk of work
    chunks/<id>.done     the chunk's marker: size and checksum of every variable's chunk file
    .hrcmap.lock         an OS lock (``flock``) held by every command that writes the run;
                         on object storage an exclusive-create lock object (see below)

Why each piece exists:

- A marker is written only after its chunk's data, atomically, and records what was
  written (per variable: the chunk file's size and its xxh3_128 checksum, :data:`DIGEST`,
  or ``null`` where the chunk holds only the fill value and Zarr stores no file; markers of
  hrcmap before 2026-12-23 hold sha256 instead, and are verified with it). A checksum
  detects a chunk file damaged or replaced by accident, not by someone who can also
  rewrite its marker. ``--resume`` and ``hrcmap check``
  re-hash every chunk file, so a chunk file deleted, truncated or overwritten behind its
  marker is recomputed (resume) or reported (check), never read as a result.
- One writer at a time: ``sweep``, ``certify RUN_DIR`` and ``report`` hold an exclusive
  lock; readers (``plot``, ``validate``) hold a shared one, so they never see a store that
  is being written. A second writer exits 2 naming the holder's PID.
- A directory that holds only hrcmap's own temporary files (a kill during the very first
  manifest write, a lock file) counts as empty.
- Every reader asks :meth:`Run.open` for the dataset, the parsed config and the point
  values; nothing else re-derives the format.
- ``RUN_DIR`` may be an fsspec URL (``s3://bucket/run``; :mod:`._location`): every file
  operation here goes through a :class:`~._location.Location`. A local folder (a path or
  ``file://``) keeps the ``flock`` lock. On object storage there is no ``flock``: a writer
  creates ``.hrcmap.lock`` with a conditional PUT (``If-None-Match: *``) holding host, PID,
  token and a heartbeat that a thread refreshes (``If-Match`` its last ETag) every
  :data:`HEARTBEAT_S`; a lock whose holder is gone (same host and PID not alive, or
  heartbeat older than :data:`LOCK_TTL_S`) is taken over with a warning, again by a
  conditional PUT, so exactly one of two racing writers wins. Readers on object storage
  take no lock; they rely on the manifest's ``complete`` flag and the checksums.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import fcntl
import hashlib
import itertools
import json
import math
import os
import socket
import sys
import threading
import time
import tomllib
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import xxhash

from .._errors import InputError, RunError
from ._location import Location, location
from ._zarr import STORE, open_store

__all__ = ["Run", "open_run", "run_lock", "check_out_path", "counts_as_empty", "read_manifest",
           "write_manifest", "chunk_record", "write_marker", "done_chunks", "verify_chunks",
           "MANIFEST", "STORE", "MARKERS", "LOCK", "RunError", "check_run", "read_root_attrs",
           "remove_store", "location", "Location", "LOCK_TTL_S", "HEARTBEAT_S"]

MANIFEST = "manifest.json"
MARKERS = "chunks"
LOCK = ".hrcmap.lock"
#: Files hrcmap itself leaves in a run directory before anything is stored.
_OWN_TEMP = {LOCK, f".{MANIFEST}.tmp"}


# --------------------------------------------------------------------------- paths, lock


def check_out_path(out, field: str = "--out") -> None:
    """Refuse an output path that cannot be a folder: beneath a regular file, or a link
    (local); an object at the very key, or a missing bucket (object storage).

    **Arguments:**

    - `out`: the folder an output goes to (need not exist): a path, URL or
      :class:`~._location.Location`.
    - `field`: the option named in the error.
    """
    loc = location(out, field)
    if not loc.is_local:
        if loc.is_file():
            raise InputError(field, f"{loc} exists and is an object, not a folder")
        bucket = loc.root.split("/", 1)[0]
        if loc.protocol in ("s3", "s3a", "gs", "gcs") and not loc._remote(loc.fs.exists,
                                                                          bucket):
            raise InputError(field, f"bucket {bucket} does not exist or cannot be reached; "
                                    "create it first (hrcmap creates no buckets)")
        return
    out = loc.path
    if out.is_symlink():
        raise InputError(field, f"{out} is a symbolic link; give a real folder")
    if out.exists() and not out.is_dir():
        raise InputError(field, f"{out} exists and is not a folder")
    for parent in out.absolute().parents:
        if parent.exists() and not parent.is_dir():
            raise InputError(field, f"{out} lies beneath {parent}, which is a file, not a folder")


def counts_as_empty(out) -> bool:
    """True if `out` is missing or holds only hrcmap's own temporary files."""
    loc = location(out)
    if not loc.exists():
        return True
    return all(_own_temp(n) for n in loc.names())


def _own_temp(name: str) -> bool:
    # The lock, and a manifest's temporary file (hrcmap._io names it .manifest.*.tmp.json).
    return name in _OWN_TEMP or (name.startswith(f".{Path(MANIFEST).stem}.") and ".tmp" in name)


#: Object storage: a lock whose heartbeat is older than this (s) belongs to a writer that
#: is gone (killed, machine lost) and is taken over. Clocks must agree to well within it.
LOCK_TTL_S = 120.0
#: Object storage: how often (s) the writer's thread refreshes the lock's heartbeat.
HEARTBEAT_S = 15.0


@contextlib.contextmanager
def run_lock(run_dir, exclusive: bool = True, create: bool = True):
    """Hold the run directory's lock for the duration of the block.

    **Arguments:**

    - `run_dir`: the run directory (must exist when `create`), a path or URL.
    - `exclusive`: a writer's lock (one holder) or a reader's shared lock.
    - `create`: create the lock file if missing (writers); a reader without a lock file
      takes no lock (no writer can be active: writers always create it).

    A local folder gets an OS lock (``flock``); object storage a lock object
    (:func:`_object_lock`, writers only: readers there take no lock). Raises
    :class:`InputError` (field ``RUN_DIR``) naming the holder when the lock is taken.
    """
    loc = location(run_dir)
    if not loc.is_local:
        if exclusive:
            with _object_lock(loc):
                yield
        else:
            yield
        return
    run_dir = loc.path
    path = run_dir / LOCK
    if not path.exists() and not create:
        yield
        return
    try:
        fd = os.open(path, (os.O_RDWR | os.O_CREAT) if exclusive else os.O_RDONLY, 0o644)
    except OSError as exc:
        if exclusive or exc.errno not in (errno.EACCES, errno.EROFS):
            raise
        yield  # a read-only run cannot be written by anyone
        return
    try:
        try:
            fcntl.flock(fd, (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError("RUN_DIR", _holder(fd, run_dir)) from None
        if exclusive:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def _holder(fd: int, run_dir: Path) -> str:
    try:  # a shared lock that succeeds means the holder is a reader
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        fcntl.flock(fd, fcntl.LOCK_UN)
        return (f"{run_dir} is being read by another hrcmap process; wait for it to finish")
    except BlockingIOError:
        pid = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        return (f"{run_dir} is being written by another hrcmap process (PID {pid}); wait for "
                "it to finish or stop it")


def _pid_alive(pid) -> bool:
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, ValueError, TypeError, OverflowError):
        return True  # someone else's process, or a PID we cannot judge: assume alive
    return True


def _lock_state(loc: Location):
    """(holder document or None if unreadable, its ETag) of the lock object."""
    try:
        info = loc._remote(loc.fs.info, loc.root)
        doc = json.loads(loc.read_bytes())
        return (doc if isinstance(doc, dict) else None), info.get("ETag")
    except FileNotFoundError:
        return None, None
    except (ValueError, UnicodeDecodeError):
        return None, info.get("ETag")


def _put(loc: Location, doc: dict, **cond):
    """One conditional PUT of the lock document; its new ETag (None if not reported)."""
    out = loc._remote(loc.fs.pipe_file, loc.root, json.dumps(doc).encode(), **cond)
    return out.get("ETag") if isinstance(out, dict) else None


def _stale_reason(doc: dict | None, now: float) -> str | None:
    """Why the lock's holder is gone, or None if it may still be writing."""
    if doc is None:
        return "an unreadable lock object"
    age = now - float(doc.get("heartbeat", 0) or 0)
    if doc.get("host") == socket.gethostname() and not _pid_alive(doc.get("pid")):
        return f"PID {doc.get('pid')} on this host ({doc.get('host')}) is not running"
    if age > LOCK_TTL_S:
        return f"its heartbeat is {age:.0f} s old (more than {LOCK_TTL_S:.0f} s)"
    return None


@contextlib.contextmanager
def _object_lock(loc: Location):
    """The writer's lock on object storage: ``RUN_DIR/.hrcmap.lock`` created exclusively.

    The document holds host, PID, a random token, start time and a heartbeat (Unix
    seconds) that a daemon thread rewrites every :data:`HEARTBEAT_S`, each write
    conditional on the ETag of the previous one. A stale lock (:func:`_stale_reason`) is
    replaced by a PUT conditional on the stale ETag, so two writers cannot both take it
    over. On filesystems without conditional writes (fsspec's ``mode="create"`` falls back
    to check-then-write) the exclusion is best effort.
    """
    lock = loc / LOCK
    s3 = loc.protocol in ("s3", "s3a")
    now = time.time()
    me = {"host": socket.gethostname(), "pid": os.getpid(), "token": uuid.uuid4().hex,
          "started": now, "heartbeat": now}
    try:
        etag = _put(lock, me, mode="create")
    except FileExistsError:
        held, old = _lock_state(lock)
        why = _stale_reason(held, time.time())
        if why is None:
            age = time.time() - float(held.get("heartbeat", 0) or 0)
            raise InputError("RUN_DIR", f"{loc} is being written by another hrcmap process "
                                        f"(PID {held.get('pid')} on {held.get('host')}, "
                                        f"heartbeat {age:.0f} s ago); wait for it to finish "
                                        "or stop it") from None
        try:
            if s3 and old:
                etag = _put(lock, me, IfMatch=old)
            else:  # best effort where the store has no conditional overwrite
                lock.unlink(missing_ok=True)
                etag = _put(lock, me, mode="create")
        except (FileExistsError, OSError):
            raise InputError("RUN_DIR", f"{loc} was taken over by another hrcmap process "
                                        "just now; wait for it to finish") from None
        print(f"warning: took over the lock of {loc} ({why})", file=sys.stderr)
    stop = threading.Event()
    state = {"etag": etag}

    def beat():
        while not stop.wait(HEARTBEAT_S):
            me["heartbeat"] = time.time()
            try:
                cond = {"IfMatch": state["etag"]} if s3 and state["etag"] else {}
                state["etag"] = _put(lock, me, **cond)
            except Exception as exc:  # lost to a taker, or the store is unreachable
                print(f"warning: could not refresh the lock of {loc} ({exc}); another "
                      "writer may take it over", file=sys.stderr)
                if isinstance(exc, OSError) and exc.errno == errno.EINVAL:
                    return  # a failed If-Match: the lock is no longer ours

    thread = threading.Thread(target=beat, name="hrcmap-lock-heartbeat", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
        held, _ = _lock_state(lock)
        if held is not None and held.get("token") == me["token"]:
            with contextlib.suppress(FileNotFoundError, InputError):
                lock.unlink(missing_ok=True)


# --------------------------------------------------------------------------- manifest


def read_manifest(run_dir) -> dict:
    """The run's manifest. Raises :class:`InputError` if missing or unreadable."""
    path = location(run_dir) / MANIFEST
    try:
        text = path.read_bytes()
    except (FileNotFoundError, IsADirectoryError):
        raise InputError("RUN_DIR", f"{run_dir} holds no hrcmap run (no {MANIFEST}); run "
                                    "`hrcmap sweep` first") from None
    try:
        manifest = json.loads(text.decode())
    except (ValueError, UnicodeDecodeError):
        raise InputError("RUN_DIR", f"{path} is damaged (not JSON); `hrcmap sweep ... "
                                    "--resume` with the run's config rebuilds it") from None
    if not isinstance(manifest, dict) or "chunks" not in manifest:
        raise InputError("RUN_DIR", f"{path} is not an hrcmap manifest")
    return manifest


def write_manifest(run_dir, manifest: dict) -> None:
    """Write the manifest atomically (a temporary file renamed over it; one PUT remotely)."""
    (location(run_dir) / MANIFEST).write_text(json.dumps(manifest, indent=2, allow_nan=False))


# --------------------------------------------------------------------------- markers


def _chunk_coords(chunk_id: int, grid: tuple[int, ...]) -> tuple[int, ...]:
    return tuple(int(i) for i in np.unravel_index(chunk_id, grid))


def _chunk_file(run_dir, name: str, coords: tuple[int, ...]) -> Location:
    # Zarr v3's default chunk key encoding ("c/i/j", separator "/"), which _zarr creates.
    return location(run_dir) / STORE / name / "c" / "/".join(map(str, coords))


#: The checksum of the chunk files in new markers. xxh3_128 hashes ~16 GB/s on one core
#: of the 2-core machine against 1.5 for sha256, which was ~10 % of a 2**19-point analysis
#: chunk's CPU time (and most of ``check``'s and ``--resume``'s, which re-hash every chunk).
DIGEST = "xxh3_128"
#: The checksums a marker may hold (sha256: markers written before 2026-12-23).
_HASHES = {"xxh3_128": xxhash.xxh3_128_hexdigest,
           "sha256": lambda data: hashlib.sha256(data).hexdigest()}


def _digest_of(data: bytes, algo: str = DIGEST) -> dict:
    return {"size": len(data), algo: _HASHES[algo](data)}


def _algo(entry) -> str:
    """The checksum a marker's entry holds (:data:`DIGEST` for an all-fill chunk's None, or
    an entry of no checksum hrcmap knows, which then fails verification)."""
    if isinstance(entry, dict):
        return next((k for k in entry if k in _HASHES), DIGEST)
    return DIGEST


def _digest(path: Location, algo: str = DIGEST) -> dict | None:
    try:
        data = path.read_bytes()
    except (FileNotFoundError, IsADirectoryError):
        return None
    return _digest_of(data, algo)


def _digests(files: list[Location], algos: list[str] | None = None) -> list[dict | None]:
    """:func:`_digest` of each file (with its checksum of `algos`, default :data:`DIGEST`);
    on object storage the reads are concurrent."""
    algos = algos or [DIGEST] * len(files)
    if not files or files[0].is_local:
        return [_digest(f, a) for f, a in zip(files, algos, strict=True)]
    fs = files[0].fs
    # s3fs asks for each object's size first unless told to read it in one request.
    opts = {"max_concurrency": 1} if files[0].protocol in ("s3", "s3a") else {}
    got = files[0]._remote(fs.cat, [f.root for f in files], on_error="return", **opts)
    out = []
    for f, algo in zip(files, algos, strict=True):
        data = got.get(f.root) if isinstance(got, dict) else None
        if data is None or isinstance(data, FileNotFoundError):
            out.append(None)
        elif isinstance(data, BaseException):
            raise data
        else:
            out.append(_digest_of(data, algo))
    return out


def chunk_record(run_dir, names, chunk_id: int, grid: tuple[int, ...],
                 written: dict[str, bytes | None] | None = None) -> dict:
    """Size and checksum (:data:`DIGEST`) of each variable's file for one chunk (``None``: no
    file, all fill).

    `written`: the bytes just written as some of these files (``write_chunk``'s answer),
    checksummed as they are rather than read back; the other files are read.
    """
    coords = _chunk_coords(chunk_id, grid)
    written = written or {}
    names = list(names)
    rest = [n for n in names if n not in written]
    read = dict(zip(rest, _digests([_chunk_file(run_dir, n, coords) for n in rest]),
                    strict=True))
    return {n: (read[n] if n in read else
                None if written[n] is None else _digest_of(written[n])) for n in names}


def write_marker(run_dir, chunk_id: int, record: dict) -> None:
    """Atomically write (or replace) chunk `chunk_id`'s marker with its `record`.

    Without ``fsync``, as the chunk files it vouches for: a crash of the machine can leave
    a marker missing or empty, or one whose files were lost, and ``--resume`` (which
    re-hashes every marked chunk) recomputes those chunks; syncing each marker made a
    2-worker analysis sweep 3-6 % slower and guaranteed nothing more.
    """
    (location(run_dir) / MARKERS / f"{chunk_id}.done").write_text(
        json.dumps({"chunk": chunk_id, "variables": record}, sort_keys=True), sync=False)


def _read_marker(path: Location) -> dict | None:
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return doc.get("variables") if isinstance(doc, dict) else None


def done_chunks(run_dir, n_chunks: int) -> set[int]:
    """Ids of the chunks that have a marker file (not yet verified), in 0 .. n_chunks - 1."""
    ids = set()
    for name in (location(run_dir) / MARKERS).names():
        stem, dot, ext = name.partition(".")
        if dot and ext == "done" and stem.isdigit() and int(stem) < n_chunks:
            ids.add(int(stem))
    return ids


def verify_chunks(run_dir, names, n_chunks: int, grid: tuple[int, ...],
                  ids=None) -> dict[int, str]:
    """Re-hash the chunk files of every marked chunk; ``{chunk id: what is wrong}``.

    **Arguments:**

    - `run_dir`: the run directory (path or URL).
    - `names`: the variables every marker must cover.
    - `n_chunks`, `grid`: the chunk plan's count and chunk-grid shape.
    - `ids`: the chunk ids to verify (default: every marked chunk).

    **Returns:** one entry per chunk that fails: a marker without checksums (written by an
    older hrcmap), a variable missing from it, or a chunk file whose size or checksum
    differs (each checked with the checksum its marker holds: sha256 in older runs).
    """
    bad: dict[int, str] = {}
    names = list(names)
    ids = sorted(done_chunks(run_dir, n_chunks) if ids is None else ids)
    for cid in ids:
        record = _read_marker(location(run_dir) / MARKERS / f"{cid}.done")
        if record is None:
            bad[cid] = "its marker holds no checksums"
            continue
        coords = _chunk_coords(cid, grid)
        # The first problem in `names` order: a mismatch, or a variable the marker lacks.
        listed = list(itertools.takewhile(record.__contains__, names))
        digests = _digests([_chunk_file(run_dir, n, coords) for n in listed],
                           [_algo(record[n]) for n in listed])
        for name, got in zip(listed, digests, strict=True):
            if got != record[name]:
                what = ("is missing" if got is None else "is not what was written"
                        if record[name] is not None else "should not exist")
                bad[cid] = f"the chunk file of {name} {what}"
                break
        else:
            if len(listed) < len(names):
                bad[cid] = f"variable {names[len(listed)]} is not recorded in its marker"
    return bad


# --------------------------------------------------------------------------- reading a run


@dataclasses.dataclass
class Run:
    """An opened run directory: manifest, parsed config, chunk plan and dataset.

    Open one with :meth:`Run.open`; every reader (plot, report, certify, validate) goes
    through it.
    """

    path: Location
    manifest: dict
    cfg: Any  # SweepConfig
    attrs: dict

    @classmethod
    def open(cls, run_dir, *, require_complete: bool = True, verify: bool = True) -> Run:
        """Open `run_dir` for reading, refusing what is not a whole, intact run.

        **Arguments:**

        - `run_dir`: a directory written by ``hrcmap sweep``: a path, an fsspec URL
          (``s3://bucket/run``) or a :class:`~._location.Location`.
        - `require_complete`: refuse a run whose chunks are not all marked done.
        - `verify`: re-hash every chunk file against its marker and refuse on a mismatch.

        **Returns:** the :class:`Run`. Raises :class:`InputError` (field ``RUN_DIR``) with
        one line saying what is wrong and how to repair it.
        """
        from ._config import parse_config

        path = location(run_dir)
        if not path.is_dir():
            raise InputError("RUN_DIR", f"{path} is not a folder holding an hrcmap run")
        manifest = read_manifest(path)
        attrs = read_root_attrs(path)
        try:
            raw = tomllib.loads(attrs["config_toml"])
        except (KeyError, TypeError, tomllib.TOMLDecodeError):
            raise InputError("RUN_DIR", f"{path / STORE} has no readable stored config; "
                                        "rerun the sweep") from None
        cfg = parse_config(raw)
        run = cls(path, manifest, cfg, attrs)
        if require_complete:
            run.require_complete(verify=verify)
        return run

    # The chunk plan the run was written with.
    @property
    def chunks(self) -> tuple[int, ...]:
        return tuple(self.manifest["chunks"])

    @property
    def grid(self) -> tuple[int, ...]:
        return tuple(math.ceil(s / c) for s, c in zip(self.cfg.shape, self.chunks, strict=True))

    @property
    def n_chunks(self) -> int:
        return int(np.prod(self.grid))

    @property
    def kind(self) -> str:
        return self.cfg.kind

    @property
    def environment(self) -> str:
        """The environment the run's points were evaluated in (scenario's if none given)."""
        return self.cfg.model.environment(self.cfg)

    @property
    def variables(self) -> list[str]:
        """The stored variables whose every chunk is recorded in the markers."""
        base = list(self.cfg.model.variables(self.cfg))
        extra = [v for v in self.manifest.get("augmented", []) if v not in base]
        return base + extra

    def require_complete(self, verify: bool = True) -> None:
        """Raise :class:`InputError` unless every chunk is done (and intact, with `verify`)."""
        done = done_chunks(self.path, self.n_chunks)
        if len(done) < self.n_chunks or not self.manifest.get("complete"):
            raise InputError("RUN_DIR", f"{self.path} is not complete ({len(done)} of "
                                        f"{self.n_chunks} chunks); finish it with `hrcmap "
                                        "sweep ... --resume` first")
        if verify:
            bad = verify_chunks(self.path, self.variables, self.n_chunks, self.grid, done)
            if bad:
                cid, why = next(iter(bad.items()))
                raise InputError("RUN_DIR", f"{self.path} is damaged: {len(bad)} chunk(s) fail "
                                            f"their checksum (chunk {cid}: {why}); `hrcmap "
                                            "check` lists them, `hrcmap sweep ... --resume` "
                                            "recomputes them")

    def dataset(self):
        """The run's :class:`xarray.Dataset` (lazy), without half-written augmentations."""
        try:
            ds = open_store(self.path)
            missing = [v for v in self.variables if v not in ds]
        except Exception as exc:  # damaged metadata: whatever zarr/xarray raise
            raise InputError("RUN_DIR", f"{self.path / STORE} cannot be opened ("
                                        f"{type(exc).__name__}); `hrcmap sweep ... --resume` "
                                        "recreates it") from None
        if missing:
            raise InputError("RUN_DIR", f"{self.path / STORE} has lost variable {missing[0]}; "
                                        "`hrcmap sweep ... --resume` recreates it")
        partial = [v for v in self.manifest.get("augmenting", []) if v in ds]
        return ds.drop_vars(partial) if partial else ds

    def chunk_inputs(self, chunk_id: int):
        """(region, block shape, swept values flat) of one chunk of the run's grid."""
        from ._run import ChunkPlan, _chunk_inputs

        return _chunk_inputs(self.cfg, ChunkPlan(self.cfg.shape, self.chunks), chunk_id)

    def point_values(self, swept: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Every parameter's value at the given points, exactly as the sweep used them."""
        return self.cfg.model.point_values(self.cfg, swept)


def read_root_attrs(run_dir) -> dict:
    """The store's root attributes, read from its metadata without opening the arrays."""
    meta = location(run_dir) / STORE / "zarr.json"
    try:
        doc = json.loads(meta.read_text())
        attrs = doc["attributes"]
        if not isinstance(attrs, dict):
            raise TypeError
    except FileNotFoundError:
        raise InputError("RUN_DIR", f"{run_dir} holds no {STORE}; `hrcmap sweep ... "
                                    "--resume` recreates it") from None
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
        raise InputError("RUN_DIR", f"{meta} is damaged; `hrcmap sweep ... --resume` "
                                    "recreates the store") from None
    return attrs


def remove_store(run_dir) -> None:
    """Delete the store and every marker (before a store is recreated)."""
    (location(run_dir) / STORE).rmtree()
    (location(run_dir) / MARKERS).rmtree()


def open_run(run_dir, *, require_complete: bool = False, verify: bool = False):
    """A run's dataset (xarray, lazily loaded), without half-written augmentations.

    **Arguments:**

    - `run_dir`: a directory written by ``hrcmap sweep``: str or :class:`~pathlib.Path`,
      or an fsspec URL such as ``s3://bucket/run`` (credentials and endpoint from the
      environment, e.g. ``AWS_ENDPOINT_URL_S3``; README "Runs on object storage").
    - `require_complete`: refuse (:class:`InputError`) a run that is not finished; by
      default an unfinished run opens, its missing chunks holding fill values (NaN, -1,
      False).
    - `verify`: re-hash every chunk file against its marker first (refuse on a mismatch).

    **Returns:** :class:`xarray.Dataset`, one dimension per swept parameter (its values as
    coordinates); the root attributes hold the config (``config_toml``), its hash, the
    kind and the hrcmap version.
    """
    return Run.open(run_dir, require_complete=require_complete, verify=verify).dataset()


def check_run(run_dir) -> tuple[list[str], int]:
    """Verify a run directory without changing it.

    **Arguments:**

    - `run_dir`: the run directory (path or URL).

    **Returns:** ``(problems, n_verified)``: one line per problem found (a damaged
    manifest or store, a stray marker, an unfinished or damaged chunk, a coordinate that
    differs from the config, an interrupted augmentation) and the number of chunks whose
    files matched their checksums. Raises :class:`InputError` if `run_dir` holds no run.
    """
    path = location(run_dir)
    if not path.is_dir():
        raise InputError("RUN_DIR", f"{path} is not a folder")
    problems: list[str] = []
    with run_lock(path, exclusive=False, create=False):
        try:
            run = Run.open(path, require_complete=False)
        except InputError as exc:
            return [exc.message], 0
        try:
            ds = open_store(path)
        except Exception as exc:  # any damage to the store's metadata
            return [f"{path / STORE} cannot be opened: {type(exc).__name__}: "
                    f"{str(exc).splitlines()[0] if str(exc) else ''}".rstrip(": ")], 0
        for name in run.variables:
            if name not in ds:
                problems.append(f"variable {name} is missing from {STORE}")
        for d in run.cfg.dims:
            if d not in ds.coords or not np.array_equal(ds[d].values, run.cfg.axes[d]):
                problems.append(f"coordinate {d} differs from the stored config")
        for p in (path / MARKERS).glob("*.done"):
            if not p.name.startswith(".") and not (p.stem.isdigit() and int(p.stem) < run.n_chunks):
                problems.append(f"stray marker {MARKERS}/{p.name} (no such chunk)")
        done = done_chunks(path, run.n_chunks)
        bad = verify_chunks(path, run.variables, run.n_chunks, run.grid, done)
        problems += [f"chunk {cid}: {why}" for cid, why in sorted(bad.items())]
        missing = run.n_chunks - len(done)
        if missing:
            problems.append(f"{missing} of {run.n_chunks} chunks not computed; finish with "
                            "`hrcmap sweep ... --resume`")
        if run.manifest.get("augmenting"):
            problems.append(f"variables {', '.join(run.manifest['augmenting'])} were being "
                            "added when a command was interrupted; rerun it (e.g. `hrcmap "
                            "certify RUN_DIR`)")
    return problems, len(done) - len(bad)
