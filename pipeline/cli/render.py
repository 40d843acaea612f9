"""`camloop render SCENE.yaml --out DIR`: render a scene's camera path into an RGB-D sequence folder."""
from __future__ import annotations

import argparse
import sys

from pipeline.render.options import RenderOptions


def add_render_options(parser: argparse.ArgumentParser, *, per_sequence: bool = True) -> None:
    """Options shared by `render`, `demo` and `batch`: the fields of pipeline.render.options.RenderOptions
    (``per_sequence=False``, a batch's: not --frames and --seed, which its dataset file gives, and
    --workers auto by default: a batch is a long job)."""
    default = RenderOptions()
    if per_sequence:
        parser.add_argument("--frames", type=int, help="number of frames (overrides trajectory.frames)")
    parser.add_argument("--fps", type=float, help="frame rate for timestamps and the video (default: scene's, else 30)")
    parser.add_argument("--width", type=int, help="image width; intrinsics are rescaled exactly")
    parser.add_argument("--height", type=int, help="image height; intrinsics are rescaled exactly")
    if per_sequence:
        parser.add_argument("--seed", type=int, default=default.seed,
                            help="seed of the random pose samplers and of the noise unless the scene sets one "
                                 "(default %(default)s)")
    parser.add_argument("--no-video", dest="video", action="store_false", default=default.video,
                        help="skip the flythrough video")
    local_default = default.workers if per_sequence else "auto"
    # Not given: the local default, or every CPU of the cluster with --ray (options_from_args).
    parser.add_argument("--workers", type=workers_arg, default=local_default, action=_GivenAction, metavar="N|auto",
                        help=f"render processes, each with its own OSMesa contexts, auto: one per core; with --ray: "
                             f"Ray actors, auto: one per CPU of the cluster (default {local_default}, with --ray auto)")
    parser.add_argument("--ray", metavar="ADDRESS",
                        help="render on a Ray cluster: its address (HOST:6379), auto (the running cluster) or "
                             "local (start one for this command); see README, Many machines")
    parser.add_argument("--shared-storage", action="store_true",
                        help="with --ray: --out is the same folder on every node (a shared file system); the "
                             "Ray workers write the PNGs there instead of sending them to this machine")
    parser.add_argument("--root", help="confine mesh paths to this folder (for untrusted scene files)")
    parser.add_argument("--cull-back-faces", action="store_true",
                        help="cull back faces like stock OpenGL, in every camera (faster; exact for closed meshes "
                             "seen from outside); default: two-sided surfaces, as `camloop compare` ray-casts them, "
                             "but for the side of a closed mesh that no camera sees first")
    parser.add_argument("--allow-missing-textures", action="store_true",
                        help="render the parts whose texture is missing or does not decode with their material "
                             "colour instead of refusing the scene (recorded in manifest.json)")
    parser.add_argument("--outputs", type=_output_list, metavar="LIST",
                        help="optional ground-truth channels, comma-separated: normal, normal_shading, flow, "
                             "flow_forward, flow_backward; '' for none (default: the scene's outputs: key)")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--overwrite", action="store_true", help="replace an existing sequence folder")
    group.add_argument("--resume", action="store_true", help="finish an interrupted job in the folder")


def workers_arg(text: str) -> int | None:
    """``--workers``: a count, or ``auto`` (None: one per core, or per CPU of a Ray cluster)."""
    if text.strip().lower() == "auto":
        return None
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number or auto, got {text!r}") from None


def _output_list(text: str) -> tuple[str, ...]:
    """``normal,flow`` -> ("normal", "flow"); blanks ignored, so "" is the empty list."""
    return tuple(name.strip() for name in text.split(",") if name.strip())


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("render", help="render a scene file into an RGB-D sequence",
                            description=__doc__)
    parser.add_argument("scene", help="YAML scene file")
    parser.add_argument("--out", required=True, help="output sequence folder")
    add_render_options(parser)
    parser.set_defaults(func=run)


class _GivenAction(argparse.Action):
    """Stores the value and notes that the option was given (``args.<dest>_given``)."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: object,
                 option_string: str | None = None) -> None:
        setattr(namespace, self.dest, values)
        setattr(namespace, f"{self.dest}_given", True)


def options_from_args(args: argparse.Namespace) -> RenderOptions:
    """The RenderOptions of a parser made by :func:`add_render_options`; ``--workers`` not given means
    the default locally and every CPU of the cluster with ``--ray``."""
    options = RenderOptions.from_args(args)
    if options.ray is not None and not getattr(args, "workers_given", False):
        options = options.replace(workers=None)
    return options


def run_render(scene, out, args: argparse.Namespace) -> int:
    """Render ``scene`` into ``out`` with the options of a parser made by :func:`add_render_options`."""
    from pipeline.render.job import render_sequence

    path = render_sequence(scene, out, options_from_args(args), progress=True)
    print(f"camloop: wrote {path}", file=sys.stderr)
    return 0


def run(args: argparse.Namespace) -> int:
    return run_render(args.scene, args.out, args)
