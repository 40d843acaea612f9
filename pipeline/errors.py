"""User-facing errors and the exit-code contract (README "Exit codes").

The CLI prints a :class:`CamloopError` as one line and exits 2 (no traceback). An ``OSError`` that
escapes a command (disk full, read-only file system, permission denied, a path through a file) becomes
such a line too, through :func:`environment_error`: the path, the OS's reason and how to continue.
"""
from __future__ import annotations

import errno
import os

EXIT_OK = 0
EXIT_DISAGREES = 1
"""Only `camloop compare`: the sequence does not agree with the camera model."""
EXIT_REFUSED = 2
"""Every refusal: bad input, a folder that is not camloop's, a held lock, an environment failure."""
EXIT_INTERNAL = 70
"""EX_SOFTWARE (sysexits.h): a genuine internal error, printed with its traceback."""
EXIT_INTERRUPTED = 130
"""128 + SIGINT: Ctrl-C or SIGTERM."""

INTERNAL_ERROR_LINE = "camloop: internal error (this is a bug); please report it with the lines above"


class CamloopError(ValueError):
    """Bad input from the user (a file, a field, a value). Subclass of ValueError.

    ``str(err)`` is the one line the CLI prints, e.g.
    ``scene.yaml: camera.fx: must be > 0, got -3``.
    """

    def __init__(self, message: str, *, file: str | None = None, field: str | None = None):
        self.file = file
        self.field = field
        self.message = message
        parts = [p for p in (file, field) if p]
        super().__init__(": ".join(parts + [message]))


# errno -> (what was being done, how to continue); "run again" is where a caller may add "with --resume".
_WRITE_FULL = ("writing", "free space, then run again")
_HINTS: dict[int, tuple[str | None, str]] = {
    errno.ENOSPC: _WRITE_FULL,
    errno.EDQUOT: ("writing", "free space or raise the disk quota, then run again"),
    errno.EFBIG: ("writing", "the file system's file-size limit was reached; write elsewhere, then run again"),
    errno.EROFS: ("writing", "remount it read-write or choose another folder, then run again"),
    errno.EACCES: (None, "check the permissions of the path (or choose another folder), then run again"),
    errno.EPERM: (None, "check the permissions of the path (or choose another folder), then run again"),
    errno.ENOTDIR: (None, "a part of the path is a file, not a folder; choose another path"),
    errno.EISDIR: (None, "the path is a folder, not a file; choose another path"),
    errno.ENOENT: (None, "check the path"),
    errno.EEXIST: (None, "the path exists already; choose another path"),
    errno.ELOOP: (None, "the path has a symbolic-link loop; choose another path"),
    errno.ENAMETOOLONG: (None, "use a shorter path"),
    errno.EMFILE: (None, "too many open files; raise the limit (ulimit -n), then run again"),
    errno.ENFILE: (None, "too many open files on the system; close some programs, then run again"),
    errno.ENOMEM: (None, "not enough memory; close other programs or use smaller settings, then run again"),
    errno.EIO: (None, "the disk reported an input/output error; check it, then run again"),
}
_DEFAULT_HINT = "check the path and the disk, then run again"


def os_error_hint(err: OSError, *, again_with: str | None = None) -> str:
    """How to continue after ``err``: "free space, then run again" (+ " with --resume" for
    ``again_with="--resume"``)."""
    if err.errno is None:  # no OS reason (a library's own OSError): nothing to add but the path
        return "check the path"
    hint = _HINTS.get(err.errno, (None, _DEFAULT_HINT))[1]
    if again_with and hint.endswith("run again"):
        hint += f" with {again_with}"
    return hint


def environment_error(err: OSError, path: str | os.PathLike | None = None, action: str | None = None,
                      hint: str | None = None) -> CamloopError:
    """The one line of an environment failure: the path, the OS's reason, how to continue.

    Parameters
    ----------
    err : OSError
        The failure (its ``strerror`` is the OS's reason).
    path : str or PathLike, optional
        The file or folder concerned; default ``err.filename`` (then ``err.filename2``).
    action : str, optional
        What was being done ("writing"); default from the errno (ENOSPC, EROFS, ...: "writing").
    hint : str, optional
        How to continue; default :func:`os_error_hint`.

    Returns
    -------
    CamloopError
        e.g. ``outputs/seq/rgb/000012.png: No space left on device while writing; free space, then run
        again with --resume``.
    """
    if path is None:
        path = err.filename if err.filename is not None else err.filename2
    if isinstance(path, bytes):
        path = os.fsdecode(path)
    reason = err.strerror or (str(err).splitlines() or [""])[0] or type(err).__name__
    if action is None:
        action = _HINTS.get(err.errno or -1, (None, ""))[0]
    message = f"{reason} while {action}" if action else reason
    message += f"; {hint if hint is not None else os_error_hint(err)}"
    return CamloopError(message, file=None if path is None else str(path))
