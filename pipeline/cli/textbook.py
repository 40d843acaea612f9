"""`camloop textbook [SECTION] [--out DIR] [--list]`: the textbook companion.

Runs the sections of the seed textbook (3D-Vision Learning By Doing) with camloop: each prints the
book's formulas with the numbers camloop computes, checks them against an independent computation
(scipy, OpenCV, the formula by hand) and writes its figures into DIR. SECTION is a number such as
2.2.4 (with its subsections), an exercise such as 2.4.4 (exercise 2.4 #4), A.1, errata or
differences; without it every section runs and DIR/index.md (the gallery) is written.
Guide: docs/textbook/README.md.
Exit code: 0 every check passed; 70 a check failed (a bug in camloop); 2 bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DEFAULT_OUT = Path("outputs") / "textbook"
EXIT_CHECK_FAILED = 70  # EX_SOFTWARE: 1 is compare's "disagrees", 2 a refused input


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "textbook", help="the textbook companion: formulas, checks and figures", description=__doc__
    )
    parser.add_argument(
        "section",
        nargs="?",
        default=None,
        metavar="SECTION",
        help="section to run, e.g. 2.2.4.1, 2.4 or A.1 (default: all, and DIR/index.md)",
    )
    parser.add_argument(
        "--out",
        default=str(DEFAULT_OUT),
        metavar="DIR",
        help=f"folder for the figures (default: {DEFAULT_OUT} in the current folder)",
    )
    parser.add_argument("--list", action="store_true", help="list the sections and exit")
    parser.set_defaults(func=run)


def list_line(module) -> str:
    """``2.2.4.1  Interpolation  (eq. 2.3, 2.4, 2.5, 2.6; 1 figure)``."""
    from pipeline.textbook.common import equation_labels

    eqs = f"{equation_labels(module.EQUATIONS)}; " if module.EQUATIONS else ""
    n = len(module.FIGURES)
    return f"{module.SECTION:<9} {module.TITLE}  ({eqs}{n} figure{'s' if n != 1 else ''})"


def run(args: argparse.Namespace) -> int:
    from pipeline import textbook
    from pipeline.textbook.gallery import write_index

    modules = textbook.sections()
    if args.list:
        for module in modules.values():
            print(list_line(module))
        return 0
    chosen = textbook.select(args.section)
    out_dir = Path(args.out)
    results = []
    for number in chosen:
        results.append(modules[number].run(out_dir, print))
        print()
    if args.section is None:
        index = write_index(results, out_dir)
        print(f"camloop: wrote {index} ({sum(len(r.figures) for r in results)} figures)", file=sys.stderr)
    failed = [(r.section, c) for r in results for c in r.failed]
    for section, check in failed:
        print(f"FAIL {section}: {check.line()}", file=sys.stderr)
    if failed:
        n = len(failed)
        print(
            f"camloop textbook: {n} check{'s' if n != 1 else ''} failed; this is a bug in camloop, please report it",
            file=sys.stderr,
        )
        return EXIT_CHECK_FAILED
    total = sum(len(r.checks) for r in results)
    print(f"camloop textbook: {len(results)} sections, {total} checks passed, figures in {out_dir}", file=sys.stderr)
    return 0
