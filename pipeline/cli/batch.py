"""`camloop batch DATASET.yaml --out DIR`: render a dataset -- many scenes x seeded sequences -- into one
sequence folder per item and DIR/index.json (the dataset file: pipeline/scene/dataset.py, README).

Frames are scheduled across all sequences, on local worker processes (--workers) or a Ray cluster (--ray).
"""
from __future__ import annotations

import argparse
import sys

from pipeline.cli.render import add_render_options, options_from_args


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("batch", help="render a dataset file (scenes x seeded sequences) into sequence folders",
                            description=__doc__)
    parser.add_argument("dataset", help="YAML dataset file (seed, frames, scenes: [{path, sequences}])")
    parser.add_argument("--out", required=True, help="output folder: one sequence folder per item + index.json")
    add_render_options(parser, per_sequence=False)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.render.batch import run_batch

    path = run_batch(args.dataset, args.out, options_from_args(args), progress=True)
    print(f"camloop: wrote {path}", file=sys.stderr)
    return 0
