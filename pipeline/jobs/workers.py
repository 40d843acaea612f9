"""Worker processes that stop when told: a small pool with one task in flight per worker.

:class:`WorkerPool` spawns ``workers`` processes (``spawn``, never ``fork``: a forked GL context is
undefined), sets each up once with ``init(*init_args)`` and hands out items one at a time over a pipe
per worker. Leaving the ``with`` block for any reason (an error, Ctrl-C, SIGTERM) kills the workers
and joins them, so nothing outlives the command. A worker's CamloopError is raised in the main
process as it was; another error as a RuntimeError carrying the worker's traceback; a worker that
dies is an error naming its exit code.
"""
from __future__ import annotations

import multiprocessing
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from multiprocessing.connection import Connection, wait
from types import TracebackType
from typing import Any

from pipeline.errors import CamloopError
from pipeline.jobs.interrupts import signals_blocked, worker_signals

__all__ = ["WorkerPool", "STOP_SECONDS"]

STOP_SECONDS = 2.0
_END = object()


def _portable(err: BaseException) -> BaseException:
    """An exception that survives pickling to the main process."""
    if isinstance(err, CamloopError):
        return err
    return RuntimeError("in a worker process:\n" + "".join(traceback.format_exception(err)).rstrip())


def _worker_main(conn: Connection, parent_pid: int, init: Callable, init_args: tuple,
                 task: Callable[[Any], Any]) -> None:
    worker_signals(parent_pid)
    try:
        init(*init_args)
        while True:
            item = conn.recv()
            if item is None:
                # Everything is delivered: skip the interpreter's teardown (seconds with GL and numba loaded;
                # GL objects finalised then print errors).
                sys.stdout.flush()
                sys.stderr.flush()
                os._exit(0)
            conn.send(("ok", task(item)))
    except (EOFError, BrokenPipeError):
        return   # the main process is gone
    except BaseException as err:
        try:
            conn.send(("error", _portable(err)))
        except Exception:
            pass


class WorkerPool:
    """``with WorkerPool(2, init, (plan,), task) as pool: for result in pool.run(items): ...``.

    Parameters
    ----------
    workers : int
        Processes, >= 1.
    init : callable
        Run once in each worker with ``init_args`` (picklable, module-level).
    init_args : tuple
    task : callable
        ``task(item) -> result`` in a worker (module-level); items and results are pickled.
    """

    def __init__(self, workers: int, init: Callable, init_args: tuple, task: Callable[[Any], Any]) -> None:
        if workers < 1:
            raise ValueError(f"workers: must be >= 1, got {workers}")
        self._spec = (workers, init, init_args, task)
        self._procs: list = []
        self._conns: list[Connection] = []

    def __enter__(self) -> WorkerPool:
        workers, init, init_args, task = self._spec
        ctx = multiprocessing.get_context("spawn")
        if os.name == "posix":
            # Started lazily by the first Process.start(), the resource tracker unblocks SIGINT and SIGTERM
            # in this thread when it is launched, which would expose the workers started after it.
            from multiprocessing import resource_tracker

            resource_tracker.ensure_running()
        try:
            with signals_blocked():   # inherited: a Ctrl-C cannot reach a worker while it starts up
                for _ in range(workers):
                    mine, theirs = ctx.Pipe()
                    proc = ctx.Process(target=_worker_main, args=(theirs, os.getpid(), init, init_args, task),
                                       daemon=True)
                    proc.start()
                    theirs.close()
                    self._procs.append(proc)
                    self._conns.append(mine)
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, kind: type | None, value: BaseException | None, tb: TracebackType | None) -> None:
        if kind is None:
            for conn in self._conns:
                try:
                    conn.send(None)
                except OSError:
                    pass
        self.stop(graceful=kind is None)

    def run(self, items: Iterable[Any]) -> Iterator[Any]:
        """Yield ``task(item)`` for every item, in the order they finish."""
        items = iter(items)
        busy: dict[int, Any] = {}

        def feed(k: int) -> None:
            item = next(items, _END)
            if item is not _END:
                self._conns[k].send(item)
                busy[k] = item

        for k in range(len(self._procs)):
            feed(k)
        while busy:
            ready = set(wait([self._conns[k] for k in busy] + [self._procs[k].sentinel for k in busy]))
            for k in list(busy):
                if self._conns[k] in ready:
                    try:
                        status, value = self._conns[k].recv()
                    except EOFError:
                        raise self._died(k, busy[k]) from None
                    if status == "error":
                        raise value
                    del busy[k]
                    yield value
                    feed(k)
                elif self._procs[k].sentinel in ready:
                    raise self._died(k, busy[k])

    def _died(self, k: int, item: Any) -> RuntimeError:
        proc = self._procs[k]
        proc.join(STOP_SECONDS)
        return RuntimeError(f"worker process {proc.pid} exited unexpectedly (exit code {proc.exitcode}) "
                            f"while working on {item!r}")

    def stop(self, graceful: bool = False) -> None:
        """End every worker: let them finish on their own when ``graceful``, else kill them at once (their
        writes are atomic: a killed write leaves only a temporary file, which --resume removes; and SIGKILL
        also ends a worker still starting with its signals blocked); join within :data:`STOP_SECONDS`."""
        if not graceful:
            for proc in self._procs:
                if proc.exitcode is None:
                    proc.kill()
        deadline = time.monotonic() + STOP_SECONDS
        for proc in self._procs:
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.exitcode is None:
                proc.kill()
                proc.join(STOP_SECONDS)
        for conn in self._conns:
            conn.close()
        self._procs, self._conns = [], []
