"""Interrupts: Ctrl-C (SIGINT) and SIGTERM end a command the same way, quickly, leaving it resumable.

In the main process both raise KeyboardInterrupt (:func:`interrupts_raise`); the command's job stops its
worker processes (:mod:`pipeline.jobs.workers`) and the CLI prints one line and exits 130. A worker
process never reacts to Ctrl-C itself (the terminal sends it to the whole process group): it starts
with both signals blocked (:func:`signals_blocked` around the start, inherited), then ignores SIGINT
and dies on SIGTERM -- which is how the main process stops it -- and with the main process
(:func:`worker_signals`).
"""
from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["INTERRUPTED", "interrupts_raise", "signals_blocked", "worker_signals"]

INTERRUPTED = "interrupted; run again with --resume to finish"
_SIGNALS = {signal.SIGINT, signal.SIGTERM}
_PR_SET_PDEATHSIG = 1


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


@contextmanager
def interrupts_raise() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt (as SIGINT does) in the main thread while the context is open.

    Outside the main thread (where Python cannot set handlers) it does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def signals_blocked() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back from this thread (and from processes it starts, which inherit the
    mask) until the context closes; one that arrived meanwhile is delivered then."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def worker_signals(parent_pid: int) -> None:
    """In a worker process: ignore SIGINT, die on SIGTERM and (Linux) when the main process dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        except (OSError, AttributeError):
            pass
        if os.getppid() != parent_pid:   # it died before prctl took effect
            os._exit(1)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)
