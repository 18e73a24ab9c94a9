"""Worker processes shared by the sweep executor and ``hrcmap validate``: a worker dies
with its parent and leaves Ctrl-C to it, and the parent can stop its pool at once; a
sweep's worker keeps the memory its chunks free for the next chunk."""

from __future__ import annotations

import contextlib
import os

__all__ = ["die_with_parent", "keep_freed_memory", "kill_workers", "one_malloc_arena"]


def die_with_parent(parent: int) -> None:
    """In a worker process: die when `parent` does, and ignore Ctrl-C (the parent stops
    the work, once).

    A parent killed mid-run (SIGKILL, out of memory) takes its workers with it, so that no
    orphan goes on writing. Linux's ``PR_SET_PDEATHSIG``; elsewhere a no-op.

    **Arguments:** `parent`: the parent's pid (a parent that died before this call, leaving
    the worker to another process, makes it exit at once).
    """
    import ctypes
    import signal

    with contextlib.suppress(OSError, AttributeError):  # Linux: PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)
    if os.getppid() != parent:  # the parent died before the line above
        os._exit(1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


#: glibc's ``mallopt`` parameters (``<malloc.h>``).
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD, _M_ARENA_MAX = -1, -3, -8


def _mallopt():
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc
        return None
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    return mallopt


def one_malloc_arena() -> bool:
    """In the ``hrcmap`` process, before any thread starts: every thread allocates from
    glibc's main arena (``M_ARENA_MAX`` = 1; elsewhere a no-op), it and the workers it forks.

    A thread's own arena is a chain of heaps of at most 64 MiB, and glibc unmaps a heap
    once it is empty, whatever the trim threshold (:func:`keep_freed_memory`) says: XLA's
    compute thread allocates a chunk's outputs (~30 MiB for a 2**19-point analysis chunk),
    and in about one worker run in eight its arena gave a heap back after each chunk, for
    ~3200 page faults a chunk (that worker ~20 % slower). The main arena is one heap that
    only the trim threshold shrinks. The threads allocate rarely and in large blocks, so
    sharing one arena's lock costs nothing measurable. Set before any thread starts
    (arenas already made stay, and a new thread may be given one of them).

    **Returns:** whether it was set.
    """
    mallopt = _mallopt()
    return bool(mallopt and mallopt(_M_ARENA_MAX, 1))


def keep_freed_memory(trim: int = 1 << 30, mmap: int = 32 << 20) -> bool:
    """In a worker process: keep freed memory for reuse instead of giving it back to the
    system (glibc's ``mallopt``; elsewhere a no-op).

    Every chunk allocates and frees the same buffers (an analysis chunk of 2**18 points:
    ~16 MiB of inputs and outputs in 2 MiB arrays; twice that at the default 2**19).
    glibc's adaptive thresholds, in the state a forked worker inherits, sometimes trim that
    memory back to the system after each chunk, and the next chunk faults it in again page
    by page: ~4200 page faults a 2**18-point chunk in about half the runs, which then took
    ~20 % longer (a 3.2e7-point analysis sweep on the 2-core machine, 2 workers: 5.6-5.9 s
    against 4.5-4.8 s). Fixed thresholds end that:
    blocks up to `mmap` bytes come from the heap, and up to `trim` bytes of freed heap stay
    mapped. A worker's peak memory is unchanged; it does not shrink between chunks.

    **Arguments:**

    - `trim`: ``M_TRIM_THRESHOLD``, the freed bytes at the heap's top kept mapped.
    - `mmap`: ``M_MMAP_THRESHOLD``, the size from which a block is mapped on its own (and
      unmapped when freed); glibc accepts at most 32 MiB.

    **Returns:** whether both thresholds were set.
    """
    mallopt = _mallopt()
    if mallopt is None:
        return False
    mapped, trimmed = mallopt(_M_MMAP_THRESHOLD, mmap), mallopt(_M_TRIM_THRESHOLD, trim)
    return bool(mapped and trimmed)


def kill_workers(pool) -> None:
    """Kill a ``ProcessPoolExecutor``'s workers now rather than after their running tasks.

    ``kill_workers`` is Python >= 3.14's; before it, the pool's process table.

    **Arguments:** `pool`: a :class:`concurrent.futures.ProcessPoolExecutor`.
    """
    kill = getattr(pool, "kill_workers", None)
    if kill is not None:
        kill()
        return
    procs = getattr(pool, "_processes", None) or {}
    for proc in list(procs.values()):
        with contextlib.suppress(Exception):
            proc.kill()
