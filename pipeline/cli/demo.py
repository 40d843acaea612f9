"""`camloop demo`: render the default scene (package data, assets/default) into outputs/demo with its video."""
from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from importlib.resources import as_file, files
from pathlib import Path

from pipeline.cli.render import add_render_options, run_render

DEFAULT_OUT = Path("outputs") / "demo"
"""Relative to the current folder (scripts/demo runs from the checkout, so there it is the repo's outputs/)."""


@contextmanager
def default_scene() -> Iterator[Path]:
    """Path of the default scene's scene.yaml (beside its .glb meshes) while the context is open.

    The scene is package data of ``pipeline.assets`` (the top-level ``assets/`` folder, shipped in
    the wheel), so the demo runs the same from a checkout and from an installed package.
    """
    with as_file(files("pipeline.assets").joinpath("default")) as folder:
        yield Path(folder) / "scene.yaml"


def register(sub) -> None:
    parser = sub.add_parser("demo", help="render the default scene into outputs/demo",
                            description=__doc__)
    parser.add_argument("--out", default=str(DEFAULT_OUT),
                        help=f"output folder (default: {DEFAULT_OUT} in the current folder)")
    add_render_options(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    # The demo is meant to be re-run: replace its own previous output unless asked to resume.
    if not args.resume:
        args.overwrite = True
    with default_scene() as scene:
        code = run_render(scene, args.out, args)
    if code == 0:
        # Close the loop by hand: the two tools that check and rebuild what was just rendered.
        print(f"camloop: next: camloop compare {args.out}   |   camloop reconstruct {args.out} --voxel 0.01",
              file=sys.stderr)
    return code
