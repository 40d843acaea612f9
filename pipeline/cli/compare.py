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
import sys

from pipeline.compare.check import Tolerances

# Option -> Tolerances field; help strings carry the default.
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
)


def register(sub) -> None:
    parser = sub.add_parser("compare", help="check a sequence against the camera model (projected vs rendered)",
                            description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("seq_dir", metavar="SEQ_DIR", help="sequence folder (camloop render output)")
    parser.add_argument("--scene", help="scene file to compare against (default: manifest.json's scene_file)")
    parser.add_argument("--out", help="report folder (default SEQ_DIR/compare)")
    parser.add_argument("--pictures", type=int, default=3,
                        help="frames that get a picture, spread evenly; the worst failing frame is added (default 3)")
    parser.add_argument("--points", type=int, default=20000,
                        help="surface points projected per frame (default 20000)")
    parser.add_argument("--backend", default="auto", choices=("auto", "embree", "trimesh"),
                        help="ray casting: embree (embreex) or trimesh's pure numpy intersector (default auto)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the surface point sampling (default 0)")
    group = parser.add_argument_group("tolerances (the verdict's thresholds)")
    defaults = Tolerances()
    for flag, attr, text in _TOLERANCE_OPTIONS:
        group.add_argument(flag, dest=attr, type=float, default=getattr(defaults, attr),
                           help=f"{text} (default {getattr(defaults, attr):g})")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")
    parser.set_defaults(func=run)


def run(args) -> int:
    from pipeline.compare.check import compare_sequence
    from pipeline.errors import CamloopError

    try:
        tol = Tolerances(**{attr: getattr(args, attr) for _, attr, _ in _TOLERANCE_OPTIONS})
    except CamloopError as err:
        flag = next((f for f, a, _ in _TOLERANCE_OPTIONS if a == err.field), err.field)
        raise CamloopError(err.message, field=flag) from None
    report = compare_sequence(args.seq_dir, scene=args.scene, tolerances=tol, pictures=args.pictures,
                              points=args.points, backend=args.backend, out_dir=args.out, seed=args.seed,
                              progress=not args.quiet)
    if not args.quiet:
        s = report.summary
        verdict = "agrees" if report.agrees else "DISAGREES"
        print(f"camloop compare: {verdict} ({s['frames_ok']}/{s['frames']} frames): "
              f"p99 |dz| <= {_mm(s['depth_p99_mm']['max'])}, IoU >= {_f(s['iou']['min'])}, "
              f"displacement ({_f(s['displacement_px']['du_px'], '+.4f')}, "
              f"{_f(s['displacement_px']['dv_px'], '+.4f')}) px", file=sys.stderr)
        for reason in report.reasons:
            print(f"  - {reason}", file=sys.stderr)
        print(f"camloop: wrote {report.out_dir / 'report.md'}", file=sys.stderr)
    return 0 if report.agrees else 1


def _mm(x) -> str:
    return "n/a" if x is None else f"{x:.3f} mm"


def _f(x, spec: str = ".5f") -> str:
    return "n/a" if x is None else f"{x:{spec}}"
