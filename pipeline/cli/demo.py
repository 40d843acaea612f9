"""`camloop demo`: render the default scene (assets/default) into outputs/demo with its flythrough video."""
from __future__ import annotations

import sys
from pathlib import Path

from pipeline.cli.render import add_render_options, run_render

REPO = Path(__file__).resolve().parents[2]
DEFAULT_SCENE = REPO / "assets" / "default" / "scene.yaml"
DEFAULT_OUT = REPO / "outputs" / "demo"


def register(sub) -> None:
    parser = sub.add_parser("demo", help="render the default scene into outputs/demo", description=__doc__)
    parser.add_argument("--out", default=str(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT})")
    add_render_options(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    # The demo is meant to be re-run: replace its own previous output unless asked to resume.
    if not args.resume:
        args.overwrite = True
    code = run_render(DEFAULT_SCENE, args.out, args)
    if code == 0:
        # Close the loop by hand: the two tools that check and rebuild what was just rendered.
        print(f"camloop: next: camloop compare {args.out}   |   camloop reconstruct {args.out} --voxel 0.01",
              file=sys.stderr)
    return code
