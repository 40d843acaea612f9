"""One writer at a time: an exclusive ``fcntl.flock`` on ``.camloop.lock`` in the output folder.

The holder writes its PID into the file, so a second camloop process on the same folder is refused
with one line naming it. The kernel drops the lock of a process that dies (even by kill -9), so a lock
file left behind never blocks ``--resume``: the next holder takes it over. The holder removes the
file before it lets go, so a finished folder holds no lock file.
"""
from __future__ import annotations

import errno
import fcntl
import os
from pathlib import Path
from types import TracebackType

from pipeline.errors import CamloopError

__all__ = ["LOCK_FILE", "FolderLock", "check_unlocked"]

LOCK_FILE = ".camloop.lock"
_ATTEMPTS = 5   # the holder before us may remove the file between our open and our flock: try again


def _busy(folder: Path, fd: int) -> CamloopError:
    try:
        pid = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
    except OSError:
        pid = ""
    who = f"PID {pid}" if pid.isdigit() else "PID unknown"
    return CamloopError(f"is being written by another camloop process ({who}); wait for it or stop it",
                        file=str(folder))


def _open(path: Path, flags: int) -> int:
    try:
        return os.open(path, flags | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except OSError as err:
        if err.errno == errno.ELOOP:
            raise CamloopError("is a symlink; camloop never follows one it did not make", file=str(path)) from None
        raise


class FolderLock:
    """The exclusive lock of an output folder (which must exist); a context manager.

    Raises CamloopError "<folder>: is being written by another camloop process (PID 1234); wait for
    it or stop it" when another process holds it.
    """

    def __init__(self, folder: str | os.PathLike) -> None:
        self.folder = Path(folder)
        self.path = self.folder / LOCK_FILE
        self._fd: int | None = None

    def acquire(self) -> FolderLock:
        for _ in range(_ATTEMPTS):
            fd = _open(self.path, os.O_RDWR | os.O_CREAT)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                err = _busy(self.folder, fd)
                os.close(fd)
                raise err from None
            try:
                current = os.stat(self.path, follow_symlinks=False).st_ino
            except FileNotFoundError:
                current = None
            if current == os.fstat(fd).st_ino:
                os.ftruncate(fd, 0)
                os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
                self._fd = fd
                return self
            os.close(fd)   # we locked a file its holder had just removed
        raise CamloopError("the lock file keeps changing; is another camloop process starting?", file=str(self.path))

    def release(self) -> None:
        """Remove the lock file, then let go (a waiting process then finds no file, or a new one)."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            self.path.unlink(missing_ok=True)
        finally:
            os.close(fd)

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, kind: type | None, value: BaseException | None, tb: TracebackType | None) -> None:
        self.release()


def check_unlocked(folder: str | os.PathLike) -> None:
    """Raise the one-line CamloopError when another process holds ``folder``'s lock; touches nothing.

    For the early check of a command (before any work); the lock itself is taken by :class:`FolderLock`.
    """
    folder = Path(folder)
    try:
        fd = os.open(folder / LOCK_FILE, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError:
        return   # no lock file (or not a folder, or a symlink): nobody holds it; the writer says the rest
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        raise _busy(folder, fd) from None
    finally:
        os.close(fd)
