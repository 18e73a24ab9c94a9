"""Compiled kernels kept across processes, so that a new process neither traces nor lowers.

JAX's persistent compilation cache is keyed by the lowered program, so every new process
(every sweep worker) still traces and lowers a kernel before it can look it up: measured on
the 2-core machine, ~0.3 s for the analysis kernel and ~0.35 s for the simulator's in each
worker, before its first chunk computes. This module keeps each kernel's compiled
executable (:mod:`jax.experimental.serialize_executable`) under a key of everything that
determines the program without building it: hrcmap's source and version, JAX's versions
and configuration (as the calling thread sees it), the CPU, ``XLA_FLAGS``, the kernel's
static arguments, the module globals it reads while traced (``trace_globals``), its
arguments' tree, shapes, dtypes and weak types, and their device. A process that finds
its key loads the executable (~0.1 s), runs it once waiting for the result, and keeps it.

A stored kernel is compiled afresh once: an executable that JAX read from its own cache
serializes without its functions ("Function ... not found" when run), so the compile
carries an XLA option at its default value, which JAX's cache has no entry for, and is
not written to JAX's cache; what is stored is loaded back and run before it is kept.
Where hrcmap's source changed after the process imported it (checked by modification and
change times at each new key), nothing is loaded or stored: the code running may not be
the code on disk. Files are written readable by their owner alone, and a file another
user owns or may write is not loaded.

It is used where JAX's persistent cache is (the command line keeps one; an API caller may
set ``jax_compilation_cache_dir``), in the folder ``hrcmap-aot`` inside it, and trusted
as that cache is: both hold machine code that the process runs, so the folder must be
the user's own. ``HRCMAP_AOT=0`` turns it off (every process traces and lowers again, as
JAX alone does). Anything unexpected (a static argument without a stable key, a file that
does not load or run, a JAX without the API) falls back to the kernel's ``jax.jit``; a
kernel that could not be stored leaves an empty ``<key>.jit`` file, so that later processes
go to the jit at once.
"""

from __future__ import annotations

import contextlib
import functools
import os
import pickle
import sys
import threading
from pathlib import Path

import numpy as np

__all__ = ["kernel_call"]

#: The folder inside JAX's compilation cache.
FOLDER = "hrcmap-aot"
#: Files kept in it; older ones are removed when a new one is written (each ~0.3-0.5 MB;
#: every change of hrcmap's source or of JAX makes new keys).
KEEP = 64
_MAGIC = b"hrcmap-aot 1\n"
#: An XLA option at its default value: it changes JAX's cache key (the compile options are
#: part of it, but not the dump options, which JAX leaves out), not the code, so the
#: kernel is compiled afresh instead of read from JAX's cache (an executable that JAX read
#: from its cache serializes without its functions: "Function ... not found" when run).
_FRESH = {"xla_cpu_enable_fast_math": False}

_LOADED: dict[bytes, object] = {}
_LOCK = threading.Lock()
_JIT = object()  # in _LOADED: this key's executable could not be stored; use the jit


class _UnkeyableError(Exception):
    pass


def _canon(v):
    """A static argument as a value whose repr is the same in every process, or raise."""
    if v is None or isinstance(v, (bool, int, float, str)):
        return (type(v).__name__, v)
    if isinstance(v, (tuple, list)):
        return (type(v).__name__, tuple(_canon(x) for x in v))
    if isinstance(v, (frozenset, set)):  # its order follows the process's string hashing
        return (type(v).__name__, tuple(sorted((_canon(x) for x in v), key=repr)))
    if isinstance(v, dict):
        return ("dict", tuple(sorted((k, _canon(x)) for k, x in v.items())))
    key = getattr(type(v), "_aot_key", None)  # an object that says what its program is
    if key is not None:
        return (type(v).__module__ + "." + type(v).__qualname__, _canon(key(v)))
    raise _UnkeyableError(type(v).__name__)


def _changed_since(files, since: float) -> bool:
    """Whether a file was written after `since` (a time.time()). The inode's change time
    too: a copy that keeps the old modification time (``cp -p``, ``rsync -a``) cannot keep
    it."""
    for f in files:
        st = f.stat()
        if max(st.st_mtime, st.st_ctime) > since:
            return True
    return False


def _sources(root: Path) -> list[Path]:
    return sorted(root.rglob("*.py"))


def _source_digest(root: Path) -> bytes | None:
    """Every module's path and bytes under `root`; None where there is none (an install
    without sources)."""
    import xxhash

    files = _sources(root)
    if not files:
        return None
    h = xxhash.xxh3_128()
    for f in files:
        h.update(str(f.relative_to(root)).encode() + b"\0")
        h.update(f.read_bytes() + b"\0")
    return h.digest()


@functools.cache
def _environment() -> bytes | None:
    """What every key shares: hrcmap's source, the versions, the backend, the CPU (~4 ms,
    once per process); None without sources: then every kernel runs its jit. (A source
    changed since the import is caught at each new key, :func:`_source_unchanged`.)"""
    import jax
    import jaxlib

    import hrcmap

    source = _source_digest(Path(__file__).resolve().parent)
    if source is None:
        return None
    client = jax.devices()[0].client
    return source + repr((
        hrcmap.__version__, jax.__version__, jaxlib.__version__, np.__version__,
        sys.version, client.platform, client.platform_version,
        os.environ.get("XLA_FLAGS", ""), _cpu())).encode()


def _cpu() -> str:
    # XLA compiles for the host CPU's features; a cache folder shared by several machines
    # (a home directory on NFS) must not hand one's code to another.
    try:
        with open("/proc/cpuinfo") as f:
            lines = [ln for ln in f if ln.startswith(("model name", "flags", "Features"))]
        return "".join(sorted(set(lines)))
    except OSError:
        import platform
        return platform.machine() + " " + platform.processor()


_DTYPES: dict = {}


def _dtype(dt) -> str:
    # str(dtype), once per dtype (~7 us each time); .str alone names several ml_dtypes
    # types alike (bfloat16 and others are '<V2').
    name = _DTYPES.get(dt)
    if name is None:
        name = _DTYPES[dt] = str(dt)
    return name


def _aval(a):
    """What jit's cache sees of an argument: shape, dtype, weak type."""
    aval = getattr(a, "aval", None)  # a jax.Array
    if aval is not None:
        return (aval.shape, _dtype(aval.dtype), aval.weak_type)
    if isinstance(a, (np.ndarray, np.generic)):
        return (a.shape, _dtype(a.dtype), False)
    if type(a) in (bool, int, float, complex):  # Python numbers are weakly typed
        return ((), type(a).__name__, True)
    raise _UnkeyableError(type(a).__name__)


def _device(leaves):
    """The device the kernel runs on: that of its committed arguments (a chunk sent to
    one of several CPU devices), else the default one. An executable is loaded for the
    device it was compiled for."""
    import jax

    for a in leaves:
        if getattr(a, "committed", False):
            devices = a.devices()
            if len(devices) != 1:  # sharded: not what these kernels are given
                raise _UnkeyableError("sharded argument")
            return next(iter(devices))
    default = jax.config.jax_default_device
    if default is None:
        return jax.local_devices()[0]
    if isinstance(default, str):
        return jax.local_devices(backend=default)[0]
    return default


#: Options that change where and whether programs are cached or logged, not a program
#: (_compile_uncached sets one while other threads may be making keys).
_NOT_PROGRAM = ("jax_compilation_cache", "jax_persistent_cache", "jax_enable_compilation_cache",
                "jax_log_compiles", "jax_explain_cache_misses", "jax_logging_level")

#: (configuration, its text): one tuple, replaced whole, so that a thread reads a pair
#: that belongs together.
_CONFIG: tuple = (None, "")


def _config() -> str:
    """JAX's configuration as this thread sees it (context managers such as
    ``jax.enable_x64`` included), as text, rebuilt only when a value changed (~50 us for
    its 130-odd flags)."""
    global _CONFIG
    import jax

    now = tuple(jax.config.values.items())
    last = _CONFIG
    if now == last[0]:
        return last[1]
    text = repr(sorted((k, repr(v)) for k, v in now if not k.startswith(_NOT_PROGRAM)))
    _CONFIG = (now, text)
    return text


def _key(name: str, args: tuple, static: dict, device=None) -> bytes:
    import jax
    import xxhash

    leaves, tree = jax.tree_util.tree_flatten(args)
    avals = [_aval(a) for a in leaves]
    h = xxhash.xxh3_128(_environment())
    device = _device(leaves) if device is None else device
    h.update(repr((name, _canon(static), str(tree), avals, device.platform, device.id,
                   device.device_kind, getattr(device, "compute_capability", None))).encode())
    h.update(_config().encode())
    return h.digest()


def _folder() -> Path | None:
    import jax

    if os.environ.get("HRCMAP_AOT", "1") == "0":
        return None
    base = jax.config.jax_compilation_cache_dir
    return Path(base) / FOLDER if base else None


def _load(path: Path, device):
    from jax.experimental.serialize_executable import deserialize_and_load

    try:
        st = path.stat()
        # Only a file of this user's own (or root's), writable by nobody else: loading
        # one runs its code.
        if st.st_uid not in (os.getuid(), 0) or st.st_mode & 0o022:
            return None
        data = path.read_bytes()
        os.utime(path)  # recently used: kept by _prune
    except (OSError, AttributeError):  # AttributeError: no os.getuid (Windows)
        return None
    if not data.startswith(_MAGIC):
        return None
    try:
        payload, in_tree, out_tree = pickle.loads(data[len(_MAGIC):])
        return deserialize_and_load(payload, in_tree, out_tree, execution_devices=[device])
    except Exception:  # noqa: BLE001 - a file of another JAX, cut short: compile again
        return None


def _compile(jitted, path: Path, device, args: tuple, static: dict):
    """The kernel compiled afresh, stored, and loaded back from what was stored (so that
    the code that runs is the code the next process will load), with its outputs for
    `args`; or None where any step fails."""
    from jax.experimental.serialize_executable import deserialize_and_load, serialize

    try:
        compiled = _compile_uncached(jitted.lower(*args, **static))
        blob = _MAGIC + pickle.dumps(serialize(compiled))
        loaded = deserialize_and_load(*pickle.loads(blob[len(_MAGIC):]),
                                      execution_devices=[device])
    except Exception:  # noqa: BLE001 - the kernel's jit instead
        return None, None
    out = _run_checked(loaded, args)
    if out is None:
        return None, None
    try:
        path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        _write(path, blob)
        _prune(path.parent)
    except OSError:  # a read-only cache: this process still runs the loaded kernel
        pass
    return loaded, out


def _write(path: Path, blob: bytes) -> None:
    # Readable and writable by this user alone, whatever the umask: _load refuses a file
    # others may write.
    from ._io import write_bytes_atomic

    write_bytes_atomic(path, blob, sync=False, mode=0o600)


def _compile_uncached(lowered):
    """`lowered` compiled with the option (_FRESH) that JAX's cache has no entry for, and
    not written to that cache: its entry, read by a later process, would serialize
    broken, so a kernel whose file is gone (pruned) would never be stored again."""
    import jax

    floor = jax.config.jax_persistent_cache_min_compile_time_secs
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float("inf"))
    try:
        return lowered.compile(compiler_options=_FRESH)
    finally:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", floor)


def _prune(folder: Path) -> None:
    """Keep the :data:`KEEP` most recently used files (a load touches its file; files
    being written start with a dot)."""
    files = sorted((f for f in folder.glob("*.bin") if not f.name.startswith(".")),
                   key=lambda f: f.stat().st_mtime)
    for f in files[:-KEEP]:
        f.unlink(missing_ok=True)


def _run_checked(compiled, args):
    """`compiled(*args)`, waited for (a broken executable fails when it runs), or None."""
    import jax

    try:
        out = compiled(*args)
        jax.block_until_ready(out)
    except Exception:  # noqa: BLE001 - the caller compiles afresh or runs the jit
        return None
    return out


def _source_unchanged() -> bool:
    """hrcmap's source still as this process imported it (checked at each new key: a
    module reloaded or imported after an edit would otherwise get the old key)."""
    import hrcmap

    return not _changed_since(_sources(Path(__file__).resolve().parent),
                              hrcmap._IMPORTED_AT)


def kernel_call(jitted, name: str, *args, trace_globals: tuple = (), **static):
    """``jitted(*args, **static)``, from the stored executable where there is one.

    **Arguments:**

    - `jitted`: a zero-argument callable returning the kernel's :func:`jax.jit` (called
      only where the stored executable cannot serve: building it may compile).
    - `name`: the kernel's name, part of its key.
    - `args`: the kernel's array arguments (pytrees of :class:`jax.Array`).
    - `trace_globals`: the values of module globals that the kernel reads while it is
      traced and that a caller may change at run time (a tile size), part of its key.
    - `static`: the kernel's static arguments (``static_argnames``): None, bool, int,
      float, str, tuples, frozensets and dicts of them, and objects whose class has an
      ``_aot_key(self)`` method returning such values that determine the program.

    **Returns:** the kernel's outputs, the same values as ``jitted()(*args, **static)``.
    """
    folder = _folder()
    if folder is None or _environment() is None:
        return jitted()(*args, **static)
    import jax

    try:
        device = _device(jax.tree_util.tree_leaves(args))
        key = _key(name, args, {**static, " trace_globals": trace_globals}, device)
    except _UnkeyableError:
        return jitted()(*args, **static)
    hit = _LOADED.get(key)
    if hit is None:
        with _LOCK:  # threads of one process: one of them compiles or loads
            hit = _LOADED.get(key)
            if hit is None:
                if not _source_unchanged():
                    _LOADED[key] = _JIT
                    return jitted()(*args, **static)
                path = folder / (key.hex() + ".bin")
                skip = path.with_suffix(".jit")
                if skip.exists():  # an earlier process could not store it: the jit
                    _LOADED[key] = _JIT
                    return jitted()(*args, **static)
                loaded = _load(path, device)
                out = None if loaded is None else _run_checked(loaded, args)
                if out is not None:
                    _LOADED[key] = loaded
                    return out
                if loaded is not None:  # loads but does not run: not kept
                    with contextlib.suppress(OSError):
                        path.unlink()
                hit, out = _compile(jitted(), path, device, args, static)
                _LOADED[key] = _JIT if hit is None else hit
                if hit is not None:
                    return out
                # Not tried again by later processes (each try costs a compile): an empty
                # file says so; removing the folder (or HRCMAP_AOT=0) starts afresh.
                with contextlib.suppress(OSError):
                    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
                    _write(skip, b"")
                hit = _JIT
    if hit is _JIT:
        return jitted()(*args, **static)
    return hit(*args)
