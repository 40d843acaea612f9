"""`camloop verify SEQ_DIR`: check a sequence folder against its manifest.json.

Every file the manifest lists must be present with its sha256 (PNGs also intact), its frame count must
match the frames it lists, and nothing camloop writes in such a sequence may be missing from it; a folder
that passes is then opened as compare and reconstruct open it. Prints one line per problem (the first 20)
and a summary line. Exit code: 0 the folder matches its manifest, 2 it does not (or is not a sequence).
"""
from __future__ import annotations

import argparse
import sys

from pipeline.errors import EXIT_OK, EXIT_REFUSED


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("verify", help="check a sequence folder against its manifest (sha256, frames)",
                            description=__doc__)
    parser.add_argument("seq_dir", metavar="SEQ_DIR", help="sequence folder (camloop render output)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.formats.integrity import MAX_LISTED_PROBLEMS, verify_sequence

    result = verify_sequence(args.seq_dir)
    for problem in result.problems[:MAX_LISTED_PROBLEMS]:
        print(f"camloop: {problem.line(result.root)}", file=sys.stderr)
    frames = "" if result.frames is None else f"{result.frames} frames, "
    listed = f" ({frames}{result.files_checked} files listed in manifest.json)" if result.files_checked else ""
    if result.ok:
        print(f"camloop verify: {result.root}: ok ({frames}{result.files_checked} files match manifest.json)",
              file=sys.stderr)
        return EXIT_OK
    shown = len(result.problems)
    more = f", the first {MAX_LISTED_PROBLEMS} above" if shown > MAX_LISTED_PROBLEMS else ""
    print(f"camloop verify: {result.root}: {shown} problem{'s' if shown != 1 else ''}{more}{listed}",
          file=sys.stderr)
    return EXIT_REFUSED
