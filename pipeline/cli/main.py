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

# Order is the order of `camloop --help`.
COMMANDS = ("render", "demo", "compare", "reconstruct")


class _Parser(argparse.ArgumentParser):
    """argparse exits 2 on bad usage already; keep its message to one line for consistency."""

    def error(self, message: str) -> None:  # pragma: no cover - exercised via the CLI tests
        self.exit(2, f"camloop: {message} (see camloop --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="camloop", description="Synthetic RGB-D sequences with exact ground truth.")
    parser.add_argument("--version", action="version", version=f"camloop {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        importlib.import_module(f"pipeline.cli.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    # OpenGL picks its platform at import time: OSMesa (CPU, no display) unless the user chose.
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except CamloopError as err:
        print(f"camloop: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("camloop: interrupted; run again with --resume to finish", file=sys.stderr)
        return 130
