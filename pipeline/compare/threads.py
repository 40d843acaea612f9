"""The worker threads of the ray casters: one pool per process, one thread per ``numba.get_num_threads()``.

The kernels they run release the GIL (numba ``nogil`` functions, embreex's ``run``); the threads wait on
futures, not in spin loops, so a busy machine slows a cast down gracefully instead of stalling it.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache

import numba

__all__ = ["thread_pool", "thread_count"]


@lru_cache(maxsize=1)
def thread_pool() -> ThreadPoolExecutor:
    """The shared pool (``NUMBA_NUM_THREADS`` workers, created on first use)."""
    return ThreadPoolExecutor(max_workers=numba.config.NUMBA_NUM_THREADS, thread_name_prefix="camloop-cast")


def thread_count(work: int, per_thread: int) -> int:
    """Threads for ``work`` items when each thread should get at least ``per_thread``: between 1 and
    ``numba.get_num_threads()``."""
    return max(1, min(numba.get_num_threads(), work // per_thread))
