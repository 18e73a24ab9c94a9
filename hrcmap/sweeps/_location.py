"""Where a run lives: a local folder or a folder-like prefix on an fsspec filesystem.

``hrcmap sweep --out`` and every reader's ``RUN_DIR`` take either a local path or a URL
(``s3://bucket/run``, ``gs://bucket/run``, ``file:///abs/path``, any protocol fsspec
knows). :func:`location` turns that into a :class:`Location`, which offers the few
path operations the run layer needs (``/``, ``exists``, ``is_dir``, ``read_bytes``,
``write_bytes`` ...). A local folder (a plain path or a ``file://`` URL) keeps exactly
the behaviour of :class:`pathlib.Path`, and writes go through :mod:`hrcmap._io` (a
temporary file renamed over the target); on object storage one PUT replaces an object
whole, so a reader sees the old or the new bytes, never a mixture.

Object-storage credentials and endpoints come from the filesystem's own configuration,
nothing hrcmap-specific: for S3 (s3fs, botocore) ``AWS_ENDPOINT_URL_S3`` or
``AWS_ENDPOINT_URL``, ``AWS_ACCESS_KEY_ID`` / ``AWS_SECRET_ACCESS_KEY``, ``AWS_PROFILE``,
``~/.aws/config``; for any protocol, fsspec's configuration (``FSSPEC_S3_ENDPOINT_URL``,
``FSSPEC_S3='{"key": ...}'`` or ``~/.config/fsspec/*.json``). A Dask worker opens the
same URL with its own environment.
"""

from __future__ import annotations

import contextlib
import fnmatch
import os
import re
import shutil
from pathlib import Path

from .._errors import InputError
from .._io import write_bytes_atomic

__all__ = ["Location", "location", "is_url"]

_URL = re.compile(r"^([A-Za-z][A-Za-z0-9+.\-]*)://")


def is_url(text) -> bool:
    """True if `text` is a string of the form ``SCHEME://...``.

    **Arguments:**

    - `text`: a path, a URL or a :class:`Location`.
    """
    return isinstance(text, str) and _URL.match(text) is not None


def location(where, field: str = "RUN_DIR") -> Location:
    """The :class:`Location` of a run directory given as a path, a URL or a Location.

    **Arguments:**

    - `where`: a local path (str or :class:`~pathlib.Path`), a ``file://`` URL (a local
      folder), an fsspec URL such as ``s3://bucket/run``, or a :class:`Location`.
    - `field`: the option named in an error (``--out``, ``RUN_DIR``).

    **Returns:** the :class:`Location`. **Raises:** :class:`InputError` (field `field`) for
    an unknown scheme, a protocol whose package is missing (naming the extra to install),
    or a URL without a bucket or path.
    """
    if isinstance(where, Location):
        return where
    if not is_url(where):
        return Location(path=Path(where), field=field)
    protocol = _URL.match(where).group(1).lower()
    if protocol in ("file", "local"):
        rest = where[len(protocol) + 3:]
        if not rest:
            raise InputError(field, f"'{where}' names no folder; give file:///ABSOLUTE/PATH")
        return Location(path=Path(rest), field=field)
    try:
        import fsspec
    except ImportError:  # pragma: no cover - fsspec comes with s3fs and most of xarray's I/O
        raise InputError(field, f"{protocol}:// needs fsspec; pip install 'hrcmap[s3]' for "
                                "S3") from None
    try:
        cls = fsspec.get_filesystem_class(protocol)
    except ValueError:
        raise InputError(field, f"'{protocol}://' is not a storage scheme fsspec knows; give a "
                                "local folder or a URL such as s3://BUCKET/PATH, gs://BUCKET/"
                                "PATH or file:///PATH") from None
    except ImportError as exc:
        extra = "pip install 'hrcmap[s3]' (s3fs)" if protocol in ("s3", "s3a") else (
            f"install the fsspec package for {protocol}://")
        raise InputError(field, f"{protocol}:// needs a package that is not installed "
                                f"({str(exc).splitlines()[0]}); {extra}") from None
    root = cls._strip_protocol(where).rstrip("/")
    if not root or "/" not in root and protocol in ("s3", "s3a", "gs", "gcs", "az", "abfs"):
        raise InputError(field, f"'{where}' names a bucket, not a folder in it; give "
                                f"{protocol}://BUCKET/RUN")
    options = {"use_listings_cache": False}  # other processes write the run: never cache
    try:
        fs = cls(**options)
    except TypeError:  # a filesystem that takes no such option
        options = {}
        fs = cls()
    return Location(fs=fs, root=root, protocol=protocol, options=options, field=field)


class Location:
    """A run directory, or a file or folder in it, on the local disk or object storage.

    Local locations delegate to :class:`pathlib.Path` (:attr:`path`); remote ones hold an
    fsspec filesystem (:attr:`fs`) and a path in it (:attr:`root`). Build one with
    :func:`location`.
    """

    __slots__ = ("path", "fs", "root", "protocol", "options", "field")

    def __init__(self, path: Path | None = None, *, fs=None, root: str | None = None,
                 protocol: str | None = None, options: dict | None = None,
                 field: str = "RUN_DIR"):
        self.path = Path(path) if path is not None else None
        self.fs, self.root, self.protocol = fs, root, protocol
        self.options = dict(options or {})
        self.field = field

    # ------------------------------------------------------------------ naming
    @property
    def is_local(self) -> bool:
        """True for a folder of this machine's filesystem (flock, atomic rename)."""
        return self.path is not None

    @property
    def url(self) -> str:
        """The path (local) or ``PROTOCOL://ROOT`` (remote), as given to zarr and workers."""
        return str(self.path) if self.is_local else f"{self.protocol}://{self.root}"

    def __str__(self) -> str:
        return self.url

    def __repr__(self) -> str:
        return f"Location({self.url!r})"

    def __fspath__(self) -> str:
        if not self.is_local:
            raise TypeError(f"{self.url} is not a local path")
        return str(self.path)

    def __eq__(self, other) -> bool:
        return isinstance(other, Location) and self.url == other.url

    def __hash__(self) -> int:
        return hash(self.url)

    def __truediv__(self, part) -> Location:
        if self.is_local:
            return Location(self.path / part, field=self.field)
        return Location(fs=self.fs, root=f"{self.root}/{str(part).strip('/')}",
                        protocol=self.protocol, options=self.options, field=self.field)

    @property
    def name(self) -> str:
        return self.path.name if self.is_local else self.root.rsplit("/", 1)[-1]

    @property
    def stem(self) -> str:
        return Path(self.name).stem

    @property
    def suffix(self) -> str:
        return Path(self.name).suffix

    def resolve(self) -> Location:
        """The absolute location (a local path resolved; a URL is already absolute)."""
        return Location(self.path.resolve(), field=self.field) if self.is_local else self

    # ------------------------------------------------------------------ queries
    def _remote(self, call, *args, **kwargs):
        """Run a filesystem call; a failure that is not about a file (no endpoint, no
        credentials) becomes one line naming the run and where the settings go."""
        try:
            return call(*args, **kwargs)
        except OSError:
            raise
        except Exception as exc:  # botocore/aiohttp errors: no endpoint, no credentials ...
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise InputError(self.field, f"cannot reach {self.url} ({reason}); check the "
                                         "endpoint and credentials (for S3: "
                                         "AWS_ENDPOINT_URL_S3, AWS_ACCESS_KEY_ID, "
                                         "AWS_SECRET_ACCESS_KEY)") from None

    def exists(self) -> bool:
        return self.path.exists() if self.is_local else self._remote(self.fs.exists, self.root)

    def is_dir(self) -> bool:
        return self.path.is_dir() if self.is_local else self._remote(self.fs.isdir, self.root)

    def is_file(self) -> bool:
        return self.path.is_file() if self.is_local else self._remote(self.fs.isfile, self.root)

    def is_symlink(self) -> bool:
        return self.path.is_symlink() if self.is_local else False

    def names(self) -> list[str]:
        """The names of the entries in this folder (none if it does not exist)."""
        if self.is_local:
            try:
                return [p.name for p in self.path.iterdir()]
            except (FileNotFoundError, NotADirectoryError):
                return []
        try:
            listing = self._remote(self.fs.ls, self.root, detail=False)
        except FileNotFoundError:
            return []
        return [p.rstrip("/").rsplit("/", 1)[-1] for p in listing
                if p.rstrip("/") != self.root]

    def iterdir(self):
        """The entries of this folder, as locations."""
        return [self / n for n in self.names()]

    def glob(self, pattern: str):
        """The entries of this folder whose names match `pattern` (no recursion)."""
        return [self / n for n in sorted(self.names()) if fnmatch.fnmatchcase(n, pattern)]

    # ------------------------------------------------------------------ reading
    def read_bytes(self) -> bytes:
        """The file's bytes; raises :class:`FileNotFoundError` if it is missing."""
        return self.path.read_bytes() if self.is_local else self._remote(self.fs.cat_file,
                                                                           self.root)

    def read_text(self, encoding: str = "utf-8") -> str:
        return self.read_bytes().decode(encoding)

    # ------------------------------------------------------------------ writing
    def mkdir(self, parents: bool = False, exist_ok: bool = False) -> None:
        """Create the folder (local); object storage has no folders, nothing to do."""
        if self.is_local:
            self.path.mkdir(parents=parents, exist_ok=exist_ok)

    def write_bytes(self, data: bytes, sync: bool = True) -> None:
        """Replace the file with `data` atomically (local: :mod:`hrcmap._io`, with ``fsync``
        unless `sync` is False; remote: one PUT, which replaces the object whole)."""
        if self.is_local:
            write_bytes_atomic(self.path, data, sync=sync)
        else:
            self._remote(self.fs.pipe_file, self.root, data)

    def write_text(self, text: str, encoding: str = "utf-8", sync: bool = True) -> None:
        self.write_bytes(text.encode(encoding), sync=sync)

    def unlink(self, missing_ok: bool = False) -> None:
        if self.is_local:
            self.path.unlink(missing_ok=missing_ok)
            return
        try:
            self._remote(self.fs.rm_file, self.root)
        except FileNotFoundError:
            if not missing_ok:
                raise

    def rmtree(self) -> None:
        """Remove the folder and everything in it; nothing if it is missing."""
        if self.is_local:
            shutil.rmtree(self.path, ignore_errors=True)
            return
        with contextlib.suppress(FileNotFoundError):
            self._remote(self.fs.rm, self.root, recursive=True)

    def upload(self, local: str | os.PathLike) -> None:
        """Copy the local file `local` to this location (replacing it whole)."""
        if self.is_local:
            write_bytes_atomic(self.path, Path(local).read_bytes())
        else:
            self._remote(self.fs.put_file, os.fspath(local), self.root)
