"""`camloop reconstruct SEQ_DIR --voxel 0.004`: back-project a sequence into a point cloud, voxels and a
TSDF mesh in SEQ_DIR/reconstruction/, and measure them against the source scene when it is known."""
from __future__ import annotations

import argparse
import sys

from pipeline.reconstruct.options import DEFAULT_TAU_VOXELS, LAYOUTS, METHODS, ReconstructOptions
from pipeline.reconstruct.tsdf import DEFAULT_TRUNCATION_VOXELS

# Every option's dest is its ReconstructOptions field (ReconstructOptions.from_namespace reads them);
# the defaults shown come from the dataclass.
_DEFAULTS = ReconstructOptions()


def register(sub: argparse._SubParsersAction) -> None:
    d = _DEFAULTS
    parser = sub.add_parser("reconstruct", help="fuse a sequence into a point cloud, voxels and a mesh",
                            description=__doc__)
    parser.add_argument("sequence", metavar="SEQ_DIR", help="sequence folder (camloop or TUM layout)")
    parser.add_argument("--voxel", dest="voxel_size", type=float, default=d.voxel_size, metavar="M",
                        help=f"voxel edge in metres (default: {d.voxel_size:g})")
    parser.add_argument("--method", choices=METHODS, default=d.method,
                        help=f"tsdf: cloud + voxels + mesh; voxels: cloud + voxels; points: cloud only "
                             f"(default: {d.method})")
    parser.add_argument("--truncation", type=float, default=d.truncation, metavar="M",
                        help=f"TSDF truncation in metres (default: {DEFAULT_TRUNCATION_VOXELS:g} voxels)")
    parser.add_argument("--stride", type=int, default=d.stride, metavar="N",
                        help=f"use every N-th frame (default: {d.stride})")
    parser.add_argument("--min-depth", type=float, default=d.min_depth, metavar="M",
                        help=f"ignore depth at or below this, metres (default: {d.min_depth:g})")
    parser.add_argument("--max-depth", type=float, default=d.max_depth, metavar="M",
                        help="ignore depth beyond this, metres (default: no limit)")
    parser.add_argument("--intrinsics", default=d.intrinsics, metavar="CAMERA_JSON",
                        help="camera (camera.json fields) for a folder without camera.json, e.g. TUM's own")
    parser.add_argument("--out", default=None, metavar="DIR", help="output folder (default: SEQ_DIR/reconstruction)")
    parser.add_argument("--overwrite", action="store_true", help="replace a non-empty output folder")
    parser.add_argument("--scene", default=d.scene, metavar="SCENE_YAML",
                        help="scene file to evaluate against (default: the one the sequence's manifest names)")
    parser.add_argument("--no-eval", dest="evaluate", action="store_false", default=d.evaluate,
                        help="do not measure the products against the source scene")
    parser.add_argument("--tau", type=float, default=d.tau, metavar="M",
                        help=f"F-score threshold in metres (default: {DEFAULT_TAU_VOXELS:g} voxels)")
    parser.add_argument("--normals", action="store_true", default=d.normals,
                        help="estimate normals for cloud.ply (PCA, k = 16)")
    parser.add_argument("--free-space", action="store_true", default=d.free_space,
                        help="carve free space into voxels.npz")
    parser.add_argument("--cubes", action="store_true", default=d.cubes,
                        help="also write voxel_cubes.ply (a mesh of the voxels)")
    parser.add_argument("--obj", action="store_true", default=d.obj, help="also write mesh.obj")
    parser.add_argument("--layout", choices=LAYOUTS, default=d.layout,
                        help=f"TSDF storage: a dense box, sparse blocks near the surface, or auto: the sparse "
                             f"blocks unless the dense box has fewer (default: {d.layout})")
    free = parser.add_mutually_exclusive_group()
    free.add_argument("--empty-is-free", dest="empty_is_free", action="store_true", default=d.empty_is_free,
                      help="depth 0 means a free ray (default for camloop-rendered sequences)")
    free.add_argument("--no-empty-is-free", dest="empty_is_free", action="store_false",
                      help="depth 0 means no measurement (default for other sequences, e.g. TUM)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.reconstruct.job import reconstruct_sequence

    options = ReconstructOptions.from_namespace(args)
    result = reconstruct_sequence(args.sequence, options, out_dir=args.out, overwrite=args.overwrite, progress=True)
    evaluation = result.metrics.evaluation
    best = evaluation.best() if evaluation is not None else None
    summary = ""
    if best is not None:
        summary = (f"; median accuracy {best.accuracy.median_mm:.3g} mm, completeness "
                   f"{best.completeness.median_mm:.3g} mm, F-score {best.fscore:.3f} at {best.tau_mm:.3g} mm")
    print(f"camloop: wrote {result.out_dir}{summary}", file=sys.stderr)
    return 0
