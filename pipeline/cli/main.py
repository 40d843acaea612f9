"""Command line: `camloop` and `python -m pipeline` (the same entry point).

Each subcommand lives in ``pipeline/cli/<name>.py`` with ``register(subparsers)``, which adds
its parser and sets ``func(args) -> int``. User errors are :class:`pipeline.errors.CamloopError`:
printed as one line on stderr, exit code 2, no traceback, and (the commands' job) nothing written.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

from pipeline import __version__
from pipeline.errors import CamloopError
from pipeline.jobs.interrupts import check_interrupt, interrupted, interrupts_raise, report_interrupt

# Order is the order of `camloop --help`.
COMMANDS = ("render", "demo", "batch", "compare", "reconstruct", "textbook")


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
    """Run `camloop` with ``argv`` (default: sys.argv[1:]); returns the exit code (0, 1, 2 or 130)."""
    # OpenGL picks its platform at import time: OSMesa (CPU, no display) unless the user chose.
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    with interrupts_raise():   # Ctrl-C and SIGTERM: KeyboardInterrupt, from the first import on
        try:
            parser = build_parser()
            check_interrupt()   # trimesh's import swallows a KeyboardInterrupt
            args = parser.parse_args(argv)
            if not getattr(args, "func", None):
                parser.print_help(sys.stderr)
                return 2
            return int(args.func(args) or 0)
        except KeyboardInterrupt:
            return report_interrupt()
        except CamloopError as err:
            if interrupted():
                return report_interrupt()
            print(f"camloop: {err}", file=sys.stderr)
            return 2
        except Exception:
            if interrupted():   # a library swallowed the interrupt and failed on what it left
                return report_interrupt()
            raise

