"""Interrupts: Ctrl-C (SIGINT) and SIGTERM end a command the same way, quickly, leaving it resumable.

In the main process both raise KeyboardInterrupt (:func:`interrupts_raise`); the command's job stops its
worker processes (:mod:`pipeline.jobs.workers`) and the CLI prints one line and exits 130. A worker
process never reacts to Ctrl-C itself (the terminal sends it to the whole process group, and a worker
interrupted half-way through its start-up is what hung ``concurrent.futures``): it starts with both
signals blocked (:func:`signals_blocked` around the start, inherited), then ignores SIGINT, dies on
SIGTERM and, on Linux, with the main process (:func:`worker_signals`); the main process stops it with
SIGKILL.

A KeyboardInterrupt can be swallowed by a library (trimesh catches any exception of an optional
import) or wait behind a long call, so the first signal also starts a watchdog: if the command has not
ended :data:`WATCHDOG_SECONDS` later, the line is printed and the process exits 130 at once (its
workers die with it; every write is atomic, so the folder stays resumable).
"""
from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["INTERRUPTED", "EXIT_INTERRUPTED", "WATCHDOG_SECONDS", "interrupts_raise", "interrupted",
           "check_interrupt", "report_interrupt", "signals_blocked", "worker_signals"]

INTERRUPTED = "interrupted; run again with --resume to finish"
EXIT_INTERRUPTED = 130
WATCHDOG_SECONDS = 3.5
_SIGNALS = {signal.SIGINT, signal.SIGTERM}
_PR_SET_PDEATHSIG = 1
_STATE: dict = {"pending": False, "reported": False, "watchdog": None}
_REPORT = threading.Lock()


def report_interrupt() -> int:
    """Print ``camloop: interrupted; ...`` on stderr (once per command); returns the exit code 130.

    An interrupt that landed inside a string ``exec``/``eval`` (dataclasses and namedtuple build their
    methods that way) leaves CPython's "unhandled KeyboardInterrupt" flag set even though it was
    handled, and under ``python -m`` the interpreter would then kill itself with SIGINT on exit instead
    of returning 130; every string eval clears the flag first, so one that completes clears it for good.
    """
    with _REPORT:
        if not _STATE["reported"]:
            _STATE["reported"] = True
            print(f"camloop: {INTERRUPTED}", file=sys.stderr, flush=True)
    exec("pass", {})   # clears the flag (see above)
    return EXIT_INTERRUPTED


def _hard_exit() -> None:
    report_interrupt()
    os._exit(EXIT_INTERRUPTED)


def _raise_interrupt(signum: int, frame: object) -> None:
    if not _STATE["pending"]:
        _STATE["pending"] = True
        watchdog = threading.Timer(WATCHDOG_SECONDS, _hard_exit)
        watchdog.daemon = True
        watchdog.start()
        _STATE["watchdog"] = watchdog
    raise KeyboardInterrupt


def interrupted() -> bool:
    """True once SIGINT or SIGTERM arrived while :func:`interrupts_raise` was open.

    Some libraries swallow KeyboardInterrupt (trimesh wraps any exception of an optional import), so an
    interrupt can vanish or resurface as another error; the CLI asks this to answer 130 all the same.
    """
    return _STATE["pending"]


def check_interrupt() -> None:
    """Raise KeyboardInterrupt when an interrupt arrived and was swallowed (call before a job writes)."""
    if _STATE["pending"]:
        raise KeyboardInterrupt


@contextmanager
def interrupts_raise() -> Iterator[None]:
    """SIGINT and SIGTERM raise KeyboardInterrupt in the main thread while the context is open (and
    mark :func:`interrupted`). A signal the process was started ignoring stays ignored (``nohup``).

    Outside the main thread (where Python cannot set handlers) it does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _STATE.update(pending=False, reported=False, watchdog=None)
    previous = {}
    for signum in _SIGNALS:
        if signal.getsignal(signum) is not signal.SIG_IGN:
            previous[signum] = signal.signal(signum, _raise_interrupt)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if _STATE["watchdog"] is not None:
            _STATE["watchdog"].cancel()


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
