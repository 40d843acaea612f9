"""Command line: `camloop` and `python -m pipeline` (the same entry point).

Each subcommand lives in ``pipeline/cli/<name>.py`` with ``register(subparsers)``, which adds
its parser and sets ``func(args) -> int``. The exit codes (README "Exit codes", pipeline.errors):
0 success; 1 compare's "disagrees"; 2 every refusal -- a :class:`pipeline.errors.CamloopError` or an
``OSError`` escaping a command (disk full, read-only, permission denied), printed as one line on stderr
that names the path, the reason and how to continue, no traceback; 130 interrupted; 70 a genuine
internal error: its traceback, then one line asking to report it.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback

from pipeline import __version__
from pipeline.errors import (
    EXIT_INTERNAL,
    EXIT_REFUSED,
    INTERNAL_ERROR_LINE,
    CamloopError,
    environment_error,
    os_error_hint,
)
from pipeline.jobs.interrupts import check_interrupt, interrupted, interrupts_raise, report_interrupt

# Order is the order of `camloop --help`.
COMMANDS = ("render", "demo", "batch", "compare", "reconstruct", "verify", "export", "textbook")
# How each command is run again after an environment failure left its output folder part-written.
_AGAIN_WITH = {"render": "--resume", "demo": "--resume", "batch": "--resume", "reconstruct": "--overwrite"}


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """The one help layout of every command: descriptions as written in the command's docstring, and
    an option's default shown once -- only when it is a value (not None, not an on/off flag) and the
    help text does not already say it."""

    def __init__(self, prog: str) -> None:
        super().__init__(prog, max_help_position=30)

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (not action.option_strings or "default" in text or default is None or isinstance(default, bool)
                or default is argparse.SUPPRESS):
            return text
        return f"{text} (default %(default)s)"


class _Parser(argparse.ArgumentParser):
    """argparse exits 2 on bad usage already; keep its message to one line for consistency."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:
        self.exit(2, f"camloop: {message} (see camloop --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The `camloop` parser with every subcommand of :data:`COMMANDS` registered."""
    parser = _Parser(prog="camloop", description="Synthetic RGB-D sequences with exact ground truth.")
    parser.add_argument("--version", action="version", version=f"camloop {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        importlib.import_module(f"pipeline.cli.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run `camloop` with ``argv`` (default: sys.argv[1:]); returns the exit code (0, 1, 2, 70 or 130)."""
    # OpenGL picks its platform at import time: OSMesa (CPU, no display) unless the user chose.
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    args = None
    with interrupts_raise():   # Ctrl-C and SIGTERM: KeyboardInterrupt, from the first import on
        try:
            parser = build_parser()
            check_interrupt()   # trimesh's import swallows a KeyboardInterrupt
            args = parser.parse_args(argv)
            if not getattr(args, "func", None):
                parser.print_help(sys.stderr)
                return EXIT_REFUSED
            return int(args.func(args) or 0)
        except KeyboardInterrupt:
            return report_interrupt()
        except CamloopError as err:
            return report_interrupt() if interrupted() else _fault(str(err))
        except OSError as err:
            return report_interrupt() if interrupted() else _fault(str(_os_fault(err, args)))
        except MemoryError:
            return _fault("out of memory; use smaller settings (fewer points, a coarser voxel, a smaller "
                          "resolution) or free memory, then run again")
        except Exception:  # the last resort: a bug, said as one
            if interrupted():   # a library swallowed the interrupt and failed on what it left
                return report_interrupt()
            traceback.print_exc()
            print(INTERNAL_ERROR_LINE, file=sys.stderr)
            return EXIT_INTERNAL


def _fault(line: str) -> int:
    print(f"camloop: {line}", file=sys.stderr)
    return EXIT_REFUSED


def _os_fault(err: OSError, args: argparse.Namespace | None) -> CamloopError:
    """The one line of an OSError that escaped a command: the path (the error's, else the command's
    output), the OS's reason, and how to continue (render: "... then run again with --resume")."""
    path = err.filename if err.filename is not None else err.filename2
    if path is None and args is not None:
        path = next((getattr(args, k) for k in ("out", "out_dir", "seq_dir", "sequence", "scene")
                     if getattr(args, k, None)), None)
    hint = os_error_hint(err, again_with=_AGAIN_WITH.get(getattr(args, "command", None)))
    return environment_error(err, path, hint=hint)
