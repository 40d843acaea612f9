"""`camloop reconstruct SEQ_DIR --voxel 0.004`: back-project a sequence into a point cloud, voxels and a
TSDF mesh in SEQ_DIR/reconstruction/, and measure them against the source scene when it is known."""
from __future__ import annotations

import sys


def register(sub) -> None:
    parser = sub.add_parser("reconstruct", help="fuse a sequence into a point cloud, voxels and a mesh",
                            description=__doc__)
    parser.add_argument("sequence", metavar="SEQ_DIR", help="sequence folder (camloop or TUM layout)")
    parser.add_argument("--voxel", type=float, default=0.004, help="voxel edge in metres")
    parser.add_argument("--method", choices=("tsdf", "voxels", "points"), default="tsdf",
                        help="tsdf: cloud + voxels + mesh; voxels: cloud + voxels; points: cloud only")
    parser.add_argument("--truncation", type=float, default=None,
                        help="TSDF truncation in metres (default: 4 voxels)")
    parser.add_argument("--stride", type=int, default=1, help="use every N-th frame")
    parser.add_argument("--min-depth", type=float, default=0.0, help="ignore depth at or below this (metres)")
    parser.add_argument("--max-depth", type=float, default=None, help="ignore depth beyond this (metres)")
    parser.add_argument("--intrinsics", default=None, metavar="CAMERA_JSON",
                        help="camera (camera.json fields) for a folder without camera.json, e.g. TUM's own")
    parser.add_argument("--out", default=None, help="output folder (default: SEQ_DIR/reconstruction)")
    parser.add_argument("--overwrite", action="store_true", help="replace a non-empty output folder")
    parser.add_argument("--scene", default=None, help="scene file to evaluate against (default: the manifest's)")
    parser.add_argument("--no-eval", dest="evaluate", action="store_false", help="skip the evaluation")
    parser.add_argument("--tau", type=float, default=None, help="F-score threshold in metres (default: 2 voxels)")
    parser.add_argument("--normals", action="store_true", help="estimate normals for cloud.ply (PCA, k = 16)")
    parser.add_argument("--free-space", action="store_true", help="carve free space into voxels.npz")
    parser.add_argument("--cubes", action="store_true", help="also write voxel_cubes.ply (a mesh of the voxels)")
    parser.add_argument("--obj", action="store_true", help="also write mesh.obj")
    parser.add_argument("--layout", choices=("auto", "dense", "sparse"), default="auto",
                        help="TSDF storage: dense box or sparse blocks near the surface")
    free = parser.add_mutually_exclusive_group()
    free.add_argument("--empty-is-free", dest="empty_is_free", action="store_true", default=None,
                      help="depth 0 means a free ray (default for camloop-rendered sequences)")
    free.add_argument("--no-empty-is-free", dest="empty_is_free", action="store_false",
                      help="depth 0 means no measurement (default for other sequences, e.g. TUM)")
    parser.set_defaults(func=run)


def run(args) -> int:
    from pipeline.reconstruct.job import reconstruct_sequence

    metrics = reconstruct_sequence(
        args.sequence, args.voxel, method=args.method, truncation=args.truncation, stride=args.stride,
        min_depth=args.min_depth, max_depth=args.max_depth, out_dir=args.out, overwrite=args.overwrite,
        scene=args.scene, empty_is_free=args.empty_is_free, free_space=args.free_space, normals=args.normals,
        cubes=args.cubes, obj=args.obj, tau=args.tau, layout=args.layout, evaluate=args.evaluate, progress=True,
        intrinsics=args.intrinsics)
    ev = metrics.get("evaluation") or {}
    best = ev.get("mesh") or ev.get("cloud")
    summary = ""
    if best:
        summary = (f"; median accuracy {best['accuracy']['median_mm']:.3g} mm, completeness "
                   f"{best['completeness']['median_mm']:.3g} mm, F-score {best['fscore']:.3f} "
                   f"at {best['tau_mm']:.3g} mm")
    print(f"camloop: wrote {metrics['out_dir']}{summary}", file=sys.stderr)
    return 0
