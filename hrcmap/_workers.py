"""Worker processes shared by the sweep executor and ``hrcmap validate``: a worker dies
with its parent and leaves Ctrl-C to it, and the parent can stop its pool at once."""

from __future__ import annotations

import contextlib
import os

__all__ = ["die_with_parent", "kill_workers"]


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
