"""Local process pools whose workers end with their parent (core layer).

A spawned worker of :class:`concurrent.futures.ProcessPoolExecutor` or
:class:`multiprocessing.pool.Pool` waits on a task queue whose write end it holds
itself, so when the parent dies without shutting the pool down (``kill -9``, the
OOM killer) nothing ever wakes it: it stays, idle, with all it imported. Every pool
made here runs :func:`exit_with_parent` in each worker first: a daemon thread that
ends the worker (``os._exit``) once its parent process is gone.

The watch polls ``os.getppid()`` against the parent's pid. A dead parent's children
are re-parented (to init or a subreaper), so the value changes whatever killed the
parent. ``prctl(PR_SET_PDEATHSIG)`` is not used: it fires when the *thread* that
started the worker ends, and both pool types start replacement workers from their
own threads (``max_tasks_per_child``, a worker that died), which end while
the parent lives on; a pool started from a short-lived thread would lose its
workers the same way.

The watch needs the GIL, so a worker inside one long C call that holds it exits when
that call returns; the workers here run Python loops over short calls.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor

__all__ = ["POLL_S", "exit_with_parent", "spawn_executor", "spawn_pool"]

#: seconds between two looks at the parent
POLL_S = 0.25


def exit_with_parent(parent_pid: int, poll_s: float = POLL_S) -> None:
    """Pool initializer: end this process as soon as ``parent_pid`` is no longer its parent.

    Call it in the worker (``initializer=exit_with_parent, initargs=(os.getpid(),)``,
    from the process that starts the pool with the ``spawn`` or ``fork`` context).
    A parent already gone when the worker starts ends it at once."""
    if os.getppid() != parent_pid:
        os._exit(1)
    threading.Thread(target=_watch, args=(parent_pid, poll_s), name="encomp-parent-watch", daemon=True).start()


def _watch(parent_pid: int, poll_s: float) -> None:
    while os.getppid() == parent_pid:
        time.sleep(poll_s)
    os._exit(1)


def spawn_executor(max_workers: int) -> ProcessPoolExecutor:
    """A ``spawn`` :class:`ProcessPoolExecutor` of ``max_workers`` whose workers end with this process."""
    return ProcessPoolExecutor(max_workers=max_workers, mp_context=mp.get_context("spawn"),
                               initializer=exit_with_parent, initargs=(os.getpid(),))


def spawn_pool(processes: int):
    """A ``spawn`` :class:`multiprocessing.pool.Pool` of ``processes`` whose workers end with this process."""
    return mp.get_context("spawn").Pool(processes, initializer=exit_with_parent, initargs=(os.getpid(),))
