"""Atomic output files that are never written through a symbolic link.

Every output goes first to a temporary file in the target's own folder and is then renamed
over the target with :func:`os.replace`. The rename replaces whatever entry has the
target's name (a file, or a symbolic link planted there) and never follows it, so a link
``RUN/report.html -> elsewhere`` is replaced by a regular file and ``elsewhere`` is left
alone; a reader never sees a half-written file; an error leaves the old target in place
and removes the temporary file.

Public API: :func:`write_bytes_atomic`, :func:`write_text_atomic`, :func:`atomic_path`
(for libraries that want a file name: matplotlib ``savefig``, ``PdfPages``, subprocesses),
and :func:`check_output_dir`, the check of an output folder before anything is created.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from ._errors import InputError

__all__ = ["atomic_path", "check_output_dir", "write_bytes_atomic", "write_text_atomic"]


def _file_mode() -> int:
    # mkstemp creates files 0600; give outputs the mode open() would (0666 & ~umask).
    # os.umask can only be read by setting it: done once, at import.
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


_MODE = _file_mode()


@contextlib.contextmanager
def atomic_path(path: str | Path, mode: int | None = None) -> Iterator[Path]:
    """A temporary file name next to `path`, renamed over `path` when the block succeeds.

    The temporary name keeps `path`'s suffix (matplotlib picks the format from it) and
    starts with a dot. On an exception inside the block the temporary file is removed and
    `path` is left as it was; so it is when the block itself removes the temporary file
    (nothing to write).

    **Arguments:**

    - `path`: the final file; its folder must exist. A symbolic link at `path` is
      replaced, its destination is not touched.
    - `mode`: the file's permissions (default: those ``open`` gives, 0666 less the umask).

    **Yields:** the temporary path (an existing, empty file the caller overwrites).
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}",
                               dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        if not os.path.lexists(tmp):
            return
        os.chmod(tmp, _MODE if mode is None else mode)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_bytes_atomic(path: str | Path, data: bytes, sync: bool = True,
                       mode: int | None = None) -> Path:
    """Write `data` to `path` atomically (a temporary file renamed over it, module docstring).

    **Arguments:**

    - `path`: the file to write; its folder must exist; a symbolic link there is replaced.
    - `data`: the bytes.
    - `sync`: ``fsync`` the file before the rename (default), so that a crash of the
      machine leaves the old file or the whole new one; without it (a file whose loss
      costs only recomputation) the rename can outlive the data.
    - `mode`: the file's permissions (default: 0666 less the umask, as ``open``).

    **Returns:** `path` as a :class:`~pathlib.Path`.
    """
    path = Path(path)
    with atomic_path(path, mode) as tmp, open(tmp, "wb") as fh:
        fh.write(data)
        if sync:
            fh.flush()
            os.fsync(fh.fileno())
    return path


def write_text_atomic(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """Write `text` to `path` atomically (:func:`write_bytes_atomic`).

    **Arguments:**

    - `path`: the file to write; its folder must exist; a symbolic link there is replaced.
    - `text`: the text.
    - `encoding`: its encoding (default UTF-8).

    **Returns:** `path` as a :class:`~pathlib.Path`.
    """
    return write_bytes_atomic(path, text.encode(encoding))


def check_output_dir(path: str | Path, field: str = "--out") -> Path:
    """Check that `path` can be an output folder, creating nothing.

    It may exist as a folder (or a link to one) that is writable; if it is missing, its
    nearest existing ancestor must be a writable folder, so that ``mkdir(parents=True)``
    succeeds. Refused: a regular file at `path` or above it, and a dangling link at `path`
    or above it.

    **Arguments:**

    - `path`: the output folder.
    - `field`: the option named in the error (default ``"--out"``).

    **Returns:** `path` as a :class:`~pathlib.Path`.

    **Raises:** :class:`InputError` (field `field`).
    """
    path = Path(path)
    p = path
    while not os.path.lexists(p) and p != p.parent:
        p = p.parent
    if p.is_symlink() and not p.exists():
        raise InputError(field, f"{p} is a dangling symbolic link; remove it or choose "
                                "another folder")
    if not p.is_dir():
        where = "is" if p == path else f"is beneath {p}, which is"
        raise InputError(field, f"{path} {where} not a folder; choose another folder")
    if not os.access(p, os.W_OK | os.X_OK):
        raise InputError(field, f"cannot write into {p} (permission denied)")
    return path
