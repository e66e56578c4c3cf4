"""A lazily started, fork-safe single worker thread per process (core layer).

Used by the optional threaded paths (``CandidateConfig.grid_seed_thread``,
``SweepCache.prefetch_threads``): their numba kernels release the GIL, so one extra
thread runs one kernel beside the calling thread.
"""
from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

__all__ = ["SingleWorker"]


class SingleWorker:
    """``get()`` returns this process's one-thread executor, started on first use.

    A forked child has no worker thread (and maybe a lock held at the fork), so it
    starts afresh: the executor and lock are reset after a fork.
    """

    def __init__(self, thread_name_prefix: str) -> None:
        self._name = thread_name_prefix
        self._lock = threading.Lock()
        self._pool: ThreadPoolExecutor | None = None
        if hasattr(os, "register_at_fork"):
            os.register_at_fork(after_in_child=self._after_fork_in_child)

    def _after_fork_in_child(self) -> None:
        self._lock = threading.Lock()
        self._pool = None

    def get(self) -> ThreadPoolExecutor:
        with self._lock:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix=self._name)
            return self._pool
