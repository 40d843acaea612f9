"""`camloop render SCENE.yaml --out DIR`: render a scene's camera path into an RGB-D sequence folder."""
from __future__ import annotations

import argparse
import sys

from pipeline.render.options import RenderOptions


def add_render_options(parser: argparse.ArgumentParser) -> None:
    """Options shared by `render` and `demo`: the fields of pipeline.render.options.RenderOptions."""
    default = RenderOptions()
    parser.add_argument("--frames", type=int, help="number of frames (overrides trajectory.frames)")
    parser.add_argument("--fps", type=float, help="frame rate for timestamps and the video (default: scene's, else 30)")
    parser.add_argument("--width", type=int, help="image width; intrinsics are rescaled exactly")
    parser.add_argument("--height", type=int, help="image height; intrinsics are rescaled exactly")
    parser.add_argument("--seed", type=int, default=default.seed,
                        help="seed of the random pose samplers and of the noise unless the scene sets one "
                             "(default %(default)s)")
    parser.add_argument("--no-video", dest="video", action="store_false", default=default.video,
                        help="skip the flythrough video")
    parser.add_argument("--workers", type=int, default=default.workers,
                        help="render processes, each with its own OSMesa contexts (default %(default)s)")
    parser.add_argument("--root", help="confine mesh paths to this folder (for untrusted scene files)")
    parser.add_argument("--cull-back-faces", action="store_true",
                        help="cull back faces like stock OpenGL, in every camera (faster; exact for closed meshes "
                             "seen from outside); default: two-sided surfaces, as `camloop compare` ray-casts them, "
                             "but for the side of a closed mesh that no camera sees first")
    parser.add_argument("--allow-missing-textures", action="store_true",
                        help="render the parts whose texture is missing or does not decode with their material "
                             "colour instead of refusing the scene (recorded in manifest.json)")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--overwrite", action="store_true", help="replace an existing sequence folder")
    group.add_argument("--resume", action="store_true", help="finish an interrupted job in the folder")


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("render", help="render a scene file into an RGB-D sequence",
                            description=__doc__)
    parser.add_argument("scene", help="YAML scene file")
    parser.add_argument("--out", required=True, help="output sequence folder")
    add_render_options(parser)
    parser.set_defaults(func=run)


def run_render(scene, out, args: argparse.Namespace) -> int:
    """Render ``scene`` into ``out`` with the options of a parser made by :func:`add_render_options`."""
    from pipeline.render.job import render_sequence

    path = render_sequence(scene, out, RenderOptions.from_args(args), progress=True)
    print(f"camloop: wrote {path}", file=sys.stderr)
    return 0


def run(args: argparse.Namespace) -> int:
    return run_render(args.scene, args.out, args)
