"""The run format: one module owns a run directory (store, manifest, markers, lock).

Layout of ``RUN_DIR``::

    manifest.json        config hash, kind, dims, shape, chunk shape, progress, versions
    sweep.zarr/          the dataset (:mod:`._zarr`), one Zarr chunk per chunk of work
    chunks/<id>.done     the chunk's marker: size and sha256 of every variable's chunk file
    .hrcmap.lock         an OS lock (``flock``) held by every command that writes the run

Why each piece exists:

- A marker is written only after its chunk's data, atomically, and records what was
  written (per variable: the chunk file's size and sha256, or ``null`` where the chunk
  holds only the fill value and Zarr stores no file). ``--resume`` and ``hrcmap check``
  re-hash every chunk file, so a chunk file deleted, truncated or overwritten behind its
  marker is recomputed (resume) or reported (check), never read as a result.
- One writer at a time: ``sweep``, ``certify RUN_DIR`` and ``report`` hold an exclusive
  lock; readers (``plot``, ``validate``) hold a shared one, so they never see a store that
  is being written. A second writer exits 2 naming the holder's PID.
- A directory that holds only hrcmap's own temporary files (a kill during the very first
  manifest write, a lock file) counts as empty.
- Every reader asks :meth:`Run.open` for the dataset, the parsed config and the point
  values; nothing else re-derives the format.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import fcntl
import hashlib
import json
import math
import os
import shutil
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import InputError, RunError
from .._io import write_text_atomic
from ._zarr import STORE, open_store

__all__ = ["Run", "open_run", "run_lock", "check_out_path", "counts_as_empty", "read_manifest",
           "write_manifest", "chunk_record", "write_marker", "done_chunks", "verify_chunks",
           "MANIFEST", "STORE", "MARKERS", "LOCK", "RunError", "check_run", "read_root_attrs",
           "remove_store"]

MANIFEST = "manifest.json"
MARKERS = "chunks"
LOCK = ".hrcmap.lock"
#: Files hrcmap itself leaves in a run directory before anything is stored.
_OWN_TEMP = {LOCK, f".{MANIFEST}.tmp"}


# --------------------------------------------------------------------------- paths, lock


def check_out_path(out: Path, field: str = "--out") -> None:
    """Refuse an output path that cannot be a folder: beneath a regular file, or a link.

    **Arguments:**

    - `out`: the folder an output goes to (need not exist).
    - `field`: the option named in the error.
    """
    out = Path(out)
    if out.is_symlink():
        raise InputError(field, f"{out} is a symbolic link; give a real folder")
    if out.exists() and not out.is_dir():
        raise InputError(field, f"{out} exists and is not a folder")
    for parent in out.absolute().parents:
        if parent.exists() and not parent.is_dir():
            raise InputError(field, f"{out} lies beneath {parent}, which is a file, not a folder")


def counts_as_empty(out: Path) -> bool:
    """True if `out` is missing or holds only hrcmap's own temporary files."""
    out = Path(out)
    if not out.exists():
        return True
    return all(_own_temp(p.name) for p in out.iterdir())


def _own_temp(name: str) -> bool:
    # The lock, and a manifest's temporary file (hrcmap._io names it .manifest.*.tmp.json).
    return name in _OWN_TEMP or (name.startswith(f".{Path(MANIFEST).stem}.") and ".tmp" in name)


@contextlib.contextmanager
def run_lock(run_dir: Path, exclusive: bool = True, create: bool = True):
    """Hold the run directory's OS lock for the duration of the block.

    **Arguments:**

    - `run_dir`: the run directory (must exist when `create`).
    - `exclusive`: a writer's lock (one holder) or a reader's shared lock.
    - `create`: create the lock file if missing (writers); a reader without a lock file
      takes no lock (no writer can be active: writers always create it).

    Raises :class:`InputError` (field ``RUN_DIR``) naming the holder when the lock is taken.
    """
    path = Path(run_dir) / LOCK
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


# --------------------------------------------------------------------------- manifest


def read_manifest(run_dir: Path) -> dict:
    """The run's manifest. Raises :class:`InputError` if missing or unreadable."""
    path = Path(run_dir) / MANIFEST
    if not path.is_file():
        raise InputError("RUN_DIR", f"{run_dir} holds no hrcmap run (no {MANIFEST}); run "
                                    "`hrcmap sweep` first")
    try:
        manifest = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError):
        raise InputError("RUN_DIR", f"{path} is damaged (not JSON); `hrcmap sweep ... "
                                    "--resume` with the run's config rebuilds it") from None
    if not isinstance(manifest, dict) or "chunks" not in manifest:
        raise InputError("RUN_DIR", f"{path} is not an hrcmap manifest")
    return manifest


def write_manifest(run_dir: Path, manifest: dict) -> None:
    """Write the manifest atomically (a temporary file renamed over it)."""
    write_text_atomic(Path(run_dir) / MANIFEST, json.dumps(manifest, indent=2, allow_nan=False))


# --------------------------------------------------------------------------- markers


def _chunk_coords(chunk_id: int, grid: tuple[int, ...]) -> tuple[int, ...]:
    return tuple(int(i) for i in np.unravel_index(chunk_id, grid))


def _chunk_file(run_dir: Path, name: str, coords: tuple[int, ...]) -> Path:
    # Zarr v3's default chunk key encoding ("c/i/j", separator "/"), which _zarr creates.
    return Path(run_dir) / STORE / name / "c" / Path(*map(str, coords))


def _digest(path: Path) -> dict | None:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    return {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def chunk_record(run_dir: Path, names, chunk_id: int, grid: tuple[int, ...]) -> dict:
    """Size and sha256 of each variable's file for one chunk (``None``: no file, all fill)."""
    coords = _chunk_coords(chunk_id, grid)
    return {n: _digest(_chunk_file(run_dir, n, coords)) for n in names}


def write_marker(run_dir: Path, chunk_id: int, record: dict) -> None:
    """Atomically write (or replace) chunk `chunk_id`'s marker with its `record`."""
    write_text_atomic(Path(run_dir) / MARKERS / f"{chunk_id}.done",
                      json.dumps({"chunk": chunk_id, "variables": record}, sort_keys=True))


def _read_marker(path: Path) -> dict | None:
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return doc.get("variables") if isinstance(doc, dict) else None


def done_chunks(run_dir: Path, n_chunks: int) -> set[int]:
    """Ids of the chunks that have a marker file (not yet verified), in 0 .. n_chunks - 1."""
    d = Path(run_dir) / MARKERS
    if not d.is_dir():
        return set()
    ids = set()
    for p in d.glob("*.done"):
        if p.stem.isdigit() and int(p.stem) < n_chunks:
            ids.add(int(p.stem))
    return ids


def verify_chunks(run_dir: Path, names, n_chunks: int, grid: tuple[int, ...],
                  ids=None) -> dict[int, str]:
    """Re-hash the chunk files of every marked chunk; ``{chunk id: what is wrong}``.

    **Arguments:**

    - `run_dir`: the run directory.
    - `names`: the variables every marker must cover.
    - `n_chunks`, `grid`: the chunk plan's count and chunk-grid shape.
    - `ids`: the chunk ids to verify (default: every marked chunk).

    **Returns:** one entry per chunk that fails: a marker without checksums (written by an
    older hrcmap), a variable missing from it, or a chunk file whose size or sha256 differs.
    """
    bad: dict[int, str] = {}
    ids = sorted(done_chunks(run_dir, n_chunks) if ids is None else ids)
    for cid in ids:
        record = _read_marker(Path(run_dir) / MARKERS / f"{cid}.done")
        if record is None:
            bad[cid] = "its marker holds no checksums"
            continue
        coords = _chunk_coords(cid, grid)
        for name in names:
            if name not in record:
                bad[cid] = f"variable {name} is not recorded in its marker"
                break
            got = _digest(_chunk_file(run_dir, name, coords))
            if got != record[name]:
                what = ("is missing" if got is None else "is not what was written"
                        if record[name] is not None else "should not exist")
                bad[cid] = f"the chunk file of {name} {what}"
                break
    return bad


# --------------------------------------------------------------------------- reading a run


@dataclasses.dataclass
class Run:
    """An opened run directory: manifest, parsed config, chunk plan and dataset.

    Open one with :meth:`Run.open`; every reader (plot, report, certify, validate) goes
    through it.
    """

    path: Path
    manifest: dict
    cfg: Any  # SweepConfig
    attrs: dict

    @classmethod
    def open(cls, run_dir, *, require_complete: bool = True, verify: bool = True) -> Run:
        """Open `run_dir` for reading, refusing what is not a whole, intact run.

        **Arguments:**

        - `run_dir`: a directory written by ``hrcmap sweep``.
        - `require_complete`: refuse a run whose chunks are not all marked done.
        - `verify`: re-hash every chunk file against its marker and refuse on a mismatch.

        **Returns:** the :class:`Run`. Raises :class:`InputError` (field ``RUN_DIR``) with
        one line saying what is wrong and how to repair it.
        """
        from ._config import parse_config

        path = Path(run_dir)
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


def read_root_attrs(run_dir: Path) -> dict:
    """The store's root attributes, read from its metadata without opening the arrays."""
    meta = Path(run_dir) / STORE / "zarr.json"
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


def remove_store(run_dir: Path) -> None:
    """Delete the store and every marker (before a store is recreated)."""
    shutil.rmtree(Path(run_dir) / STORE, ignore_errors=True)
    shutil.rmtree(Path(run_dir) / MARKERS, ignore_errors=True)


def open_run(run_dir, *, require_complete: bool = False, verify: bool = False):
    """A run's dataset (xarray, lazily loaded), without half-written augmentations.

    **Arguments:**

    - `run_dir`: a directory written by ``hrcmap sweep`` (str or :class:`~pathlib.Path`).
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

    - `run_dir`: the run directory.

    **Returns:** ``(problems, n_verified)``: one line per problem found (a damaged
    manifest or store, a stray marker, an unfinished or damaged chunk, a coordinate that
    differs from the config, an interrupted augmentation) and the number of chunks whose
    files matched their checksums. Raises :class:`InputError` if `run_dir` holds no run.
    """
    path = Path(run_dir)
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
        for p in sorted((path / MARKERS).glob("*.done")) if (path / MARKERS).is_dir() else []:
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
