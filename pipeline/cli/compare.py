"""`camloop compare SEQ_DIR`: check a sequence's depth PNGs against the camera model and the scene.

Casts one ray per pixel centre through the camera model (camera.json, distortion included) against the
scene's triangles, projects surface points with the camera model, and compares both with the depth
PNGs on disk. Writes SEQ_DIR/compare/ (report.md, report.json, pictures).
The error budget a correct render may have at each pixel is 0.5 / depth_scale (PNG rounding) + two steps
of the renderer's 24-bit depth buffer (--znear, --zfar) + --position-px times the depth slope.
Exit code: 0 the sequence agrees, 1 it does not (report.md says why), 2 bad input (nothing written).
"""
from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import fields
from typing import Any

from pipeline.compare.figures import figure_text
from pipeline.compare.options import CompareOptions, Tolerances
from pipeline.compare.raycast import BACKENDS
from pipeline.errors import CamloopError
from pipeline.render.renderer import DEFAULT_ZFAR, DEFAULT_ZNEAR

# Option -> CompareOptions field, argparse keywords; the default is the field's, appended to the help.
_RUN_OPTIONS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("--scene", "scene", {"metavar": "PATH",
                          "help": "scene file to compare against (default: manifest.json's scene_file)"}),
    ("--out", "out_dir", {"metavar": "DIR", "help": "report folder (default SEQ_DIR/compare)"}),
    ("--pictures", "pictures", {"type": int, "metavar": "N",
                                "help": "frames that get a picture, spread evenly; the worst failing frame is added"}),
    ("--points", "points", {"type": int, "metavar": "N", "help": "surface points projected per frame"}),
    ("--backend", "backend", {"choices": BACKENDS,
                              "help": "ray casting: embree (embreex) or trimesh's pure numpy intersector"}),
    ("--seed", "seed", {"type": int, "metavar": "N", "help": "seed of the surface point sampling"}),
)

# Option -> Tolerances field, help text (the default is appended).
_TOLERANCE_OPTIONS = (
    ("--depth-median-mm", "depth_median_mm", "max per-frame median of |dz| beyond the error budget, mm"),
    ("--depth-p99-mm", "depth_p99_mm", "max per-frame p99 of |dz| beyond the error budget (edge pixels left out), mm"),
    ("--iou-min", "iou_min", "min silhouette IoU per frame (edge pixels left out)"),
    ("--shift-px", "shift_px", "max best-fit displacement component, pixels"),
    ("--points-p99-mm", "points_p99_mm", "max p99 of |z projected - z PNG| beyond the budget, visible points, mm"),
    ("--points-recall-min", "points_recall_min", "min fraction of model-visible points the PNG shows visible"),
    ("--visibility-mm", "visibility_mm", "z-test tolerance of projected points, mm"),
    ("--edge-eps-px", "edge_eps_px", "jitter of the edge-pixel test, pixels"),
    ("--edge-step-mm", "edge_step_mm", "depth step that separates surfaces in the edge test, mm"),
    ("--position-px", "position_px", "sample-position allowance for resampled (distorted) images, pixels"),
    ("--znear", "znear_m", "the renderer's near plane, m (24-bit depth-buffer term of the budget)"),
    ("--zfar", "zfar_m", "the renderer's far plane, m"),
    ("--normal-median-deg", "normal_median_deg", "max per-frame median angle of normals beyond the encoding, deg"),
    ("--normal-p99-deg", "normal_p99_deg", "max per-frame p99 angle of normals beyond the encoding, deg"),
    ("--flow-epe-median-px", "flow_epe_median_px", "max per-frame median flow end-point error beyond float32, px"),
    ("--flow-epe-p99-px", "flow_epe_p99_px", "max per-frame p99 flow end-point error beyond float32, px"),
    ("--channel-wrong-max", "channel_wrong_max", "max fraction of normals (flow vectors) 0.1 deg (px) beyond budget"),
    ("--flow-unknown-max", "flow_unknown_max", "max fraction of pixels whose flow is known in file or ray cast only"),
    ("--flow-valid-min", "flow_valid_min", "min fraction of validity-mask pixels agreeing with ray-cast visibility"),
)
# Tolerances whose default (None) is read from the sequence.
_FROM_SEQUENCE = {
    "position_px": "0.5 for a camloop render with lens distortion, else 0",
    "znear_m": f"manifest.json's renderer record, else {DEFAULT_ZNEAR:g}",
    "zfar_m": f"manifest.json's renderer record, else {DEFAULT_ZFAR:g}",
}
_FLAGS = {attr: flag for flag, attr, _ in _RUN_OPTIONS + _TOLERANCE_OPTIONS}
# Field names a message may mention (``must be > znear_m (0.2)``), as the options they are.
_FIELD_WORDS = re.compile(r"\b(" + "|".join(sorted((a for a in _FLAGS if "_" in a), key=len, reverse=True)) + r")\b")


def _with_default(text: str, default: Any) -> str:
    if default is None:
        return text
    return f"{text} (default {default:g})" if isinstance(default, float) else f"{text} (default {default})"


def register(sub) -> None:
    parser = sub.add_parser("compare", help="check a sequence against the camera model (projected vs rendered)",
                            description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("seq_dir", metavar="SEQ_DIR", help="sequence folder (camloop render output)")
    defaults = CompareOptions()
    for flag, attr, kwargs in _RUN_OPTIONS:
        default = getattr(defaults, attr)
        parser.add_argument(flag, dest=attr, default=default,
                            **{**kwargs, "help": _with_default(kwargs["help"], default)})
    group = parser.add_argument_group("tolerances (the verdict's thresholds)")
    for flag, attr, text in _TOLERANCE_OPTIONS:
        default = getattr(defaults.tolerances, attr)
        shown = f"{text} (default {_FROM_SEQUENCE[attr]})" if default is None else _with_default(text, default)
        group.add_argument(flag, dest=attr, type=float, default=default, metavar="X", help=shown)
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")
    parser.set_defaults(func=run)


def options_from_args(args: argparse.Namespace) -> CompareOptions:
    """The CompareOptions of the parsed command line (CamloopError naming the option)."""
    with _named_by_option():
        tolerances = Tolerances(**{f.name: getattr(args, f.name) for f in fields(Tolerances) if f.name in _FLAGS})
        return CompareOptions(**{attr: getattr(args, attr) for _, attr, _ in _RUN_OPTIONS},
                              progress=not args.quiet, tolerances=tolerances)


@contextmanager
def _named_by_option() -> Iterator[None]:
    """Re-raise a CamloopError about an option's field as one about the option (``--iou-min``)."""
    try:
        yield
    except CamloopError as err:
        if err.file is None and err.field in _FLAGS:
            message = _FIELD_WORDS.sub(lambda m: _FLAGS[m.group(1)], err.message)
            raise CamloopError(message, field=_FLAGS[err.field]) from None
        raise


def run(args: argparse.Namespace) -> int:
    from pipeline.compare.check import compare_sequence

    options = options_from_args(args)
    with _named_by_option():
        report = compare_sequence(args.seq_dir, options)
    if not args.quiet:
        s = report.summary
        print(f"camloop compare: {'agrees' if report.agrees else 'DISAGREES'} ({s.frames_ok}/{s.frames} frames): "
              f"p99 |dz| <= {figure_text(s.depth_p99_mm.max, '.3f', ' mm')}, IoU >= {figure_text(s.iou.min)}, "
              f"displacement ({figure_text(s.displacement_px.du_px, '+.4f')}, "
              f"{figure_text(s.displacement_px.dv_px, '+.4f')}) px", file=sys.stderr)
        for reason in report.reasons:
            print(f"  - {reason}", file=sys.stderr)
        print(f"camloop: wrote {report.out_dir / 'report.md'}", file=sys.stderr)
    return 0 if report.agrees else 1
