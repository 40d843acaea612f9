"""`camloop reconstruct`: an RGB-D sequence folder -> SEQ_DIR/reconstruction/.

Outputs (all written atomically)::

    cloud.ply           fused coloured point cloud, one point per voxel (mean), normals with --normals
    voxels.npz          occupancy grid (origin, offset, voxel_size, occupancy[, free], colors)
    voxel_centres.ply   the occupied voxels' centres with their colours (to look at)
    voxel_cubes.ply     a mesh of the occupied voxels' cubes (with --cubes)
    mesh.ply            TSDF mesh with vertex colours (method tsdf; mesh.obj too with --obj)
    metrics.json        settings, sizes, timings and, when the sequence knows its scene, the evaluation
    error.png           source beside reconstruction, coloured by error (when evaluated)

Everything that can be wrong with the input is found before the output folder is created: the sequence
(empty, unreadable), the options (voxel <= 0, bad depth range), the depth (all zero or out of range in
every frame used) and the memory the grids would need (estimated from a scan of the depth frames and
refused, with the estimate in GB, when larger than the memory available).
"""
from __future__ import annotations

import json
import math
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import CamloopError
from pipeline.formats.io import atomic_write_bytes, atomic_write_text
from pipeline.formats.ply import write_ply
from pipeline.formats.sequence import FORMAT_NAME, Sequence, read_sequence
from pipeline.geometry.camera import Intrinsics
from pipeline.progress import progress_bar

from .backproject import backproject_frames
from .tsdf import DEFAULT_BLOCK_SIZE, DEFAULT_TRUNCATION_VOXELS, TSDFVolume, blocks_near_points
from .voxels import (
    PointAccumulator,
    VoxelGrid,
    carve_free_space,
    estimate_normals,
    grid_bytes,
    occupancy_from_points,
    pack_keys,
    save_voxels,
    unpack_keys,
    voxel_cubes_mesh,
)

__all__ = ["METHODS", "ReconstructPlan", "plan_reconstruction", "reconstruct_sequence", "available_memory_bytes"]

METHODS = ("tsdf", "voxels", "points")
OUT_NAME = "reconstruction"
GB = 1e9
_DENSE_BUDGET = 2 << 30  # a dense TSDF up to 2 GiB (and a quarter of the free memory); sparse blocks above
_ACC_BYTES_PER_ROW = 160  # PointAccumulator row (88 B) + np.unique / bincount temporaries
_PIXEL_BYTES = 96  # per-pixel working set of one frame (depth, colour, points, keys)
_MAX_VISIBILITY_FRAMES = 100
_MAX_RERENDER_FRAMES = 12
_MAX_SOURCE_SAMPLES = 500_000
_MAX_ACCURACY_POINTS = 1_000_000  # reconstructed points measured (a fixed random subset beyond this)


def available_memory_bytes() -> int:
    """Memory the process can use now: MemAvailable of /proc/meminfo, else total physical memory."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))


@dataclass
class ReconstructPlan:
    """A validated reconstruction job (nothing on disk touched yet)."""

    seq: Sequence
    frames: np.ndarray
    out_dir: Path
    overwrite: bool
    voxel_size: float
    truncation: float
    method: str
    min_depth: float
    max_depth: float
    empty_is_free: bool
    free_space: bool
    normals: bool
    cubes: bool
    obj: bool
    tau: float
    scene_path: Path | None
    scene_note: str | None
    grid_offset: np.ndarray
    grid_shape: tuple
    bounds: tuple = ()
    tsdf_layout: str | None = None
    tsdf_blocks: np.ndarray | None = None
    estimate: dict = field(default_factory=dict)
    valid_points: int = 0


def _positive(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise CamloopError(f"must be a number > 0, got {value!r}", field=name) from None
    if not (math.isfinite(v) and v > 0):
        raise CamloopError(f"must be a number > 0, got {value}", field=name)
    return v


def plan_reconstruction(seq_dir, voxel_size, *, method: str = "tsdf", truncation: float | None = None,
                        stride: int = 1, min_depth: float = 0.0, max_depth: float | None = None,
                        out_dir=None, overwrite: bool = False, scene=None, empty_is_free: bool | None = None,
                        free_space: bool = False, normals: bool = False, cubes: bool = False, obj: bool = False,
                        tau: float | None = None, layout: str = "auto", evaluate: bool = True,
                        progress: bool = False, memory_limit: int | None = None,
                        intrinsics=None) -> ReconstructPlan:
    """Validate a reconstruction job and size its grids (reads the depth frames; writes nothing).

    Parameters are those of :func:`reconstruct_sequence`. Raises CamloopError (one line) for bad input.
    """
    h = _positive(voxel_size, "--voxel")
    if method not in METHODS:
        raise CamloopError(f"must be one of {', '.join(METHODS)}, got {method!r}", field="--method")
    trunc = DEFAULT_TRUNCATION_VOXELS * h if truncation is None else _positive(truncation, "--truncation")
    if isinstance(stride, bool) or int(stride) != stride or int(stride) < 1:
        raise CamloopError(f"must be an integer >= 1, got {stride}", field="--stride")
    min_depth = float(min_depth)
    if not (math.isfinite(min_depth) and min_depth >= 0):
        raise CamloopError(f"must be a number >= 0, got {min_depth}", field="--min-depth")
    max_depth = math.inf if max_depth is None else float(max_depth)
    if not max_depth > min_depth:
        raise CamloopError(f"must be > --min-depth ({min_depth}), got {max_depth}", field="--max-depth")
    tau = 2.0 * h if tau is None else _positive(tau, "--tau")
    if layout not in ("auto", "dense", "sparse"):
        raise CamloopError(f"must be auto, dense or sparse, got {layout!r}", field="--layout")

    if intrinsics is not None and not isinstance(intrinsics, Intrinsics):
        intrinsics = _read_intrinsics(intrinsics)
    seq = read_sequence(seq_dir, intrinsics=intrinsics)
    if len(seq) == 0:
        raise CamloopError("empty sequence: no frames to reconstruct", file=str(seq.root))
    frames = np.arange(0, len(seq), int(stride))
    out = Path(out_dir) if out_dir is not None else seq.root / OUT_NAME
    if out.exists() and not out.is_dir():
        raise CamloopError("exists and is not a folder", file=str(out))
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise CamloopError("output folder is not empty; pass --overwrite to replace it", file=str(out))
    if empty_is_free is None:
        # camloop renders write 0 where nothing was hit (a free ray); other sources write 0 for "no reading".
        empty_is_free = bool(seq.manifest and seq.manifest.get("format") == FORMAT_NAME)

    scene_path, scene_note = None, None
    if evaluate:
        if scene is not None:
            scene_path = Path(scene)
            if not scene_path.is_file():
                raise CamloopError("scene file not found", file=str(scene_path), field="--scene")
        elif seq.scene_file is not None and Path(seq.scene_file).is_file():
            scene_path = Path(seq.scene_file)
        else:
            scene_note = ("the sequence names no scene file" if seq.scene_file is None
                          else f"the scene file {seq.scene_file} is missing")
        if scene_path is not None:
            from pipeline.scene import load_scene

            load_scene(scene_path)  # fail now (CamloopError naming the key), not after writing

    # Scan 1: the extent of the valid depth (bounds the occupancy grid and a dense TSDF).
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    n_valid = 0
    bar = progress_bar(len(frames), "scan", progress, leave=False)
    for i in frames:
        pts = backproject_frames(seq.load_depth(i), seq.intrinsics, seq.T_world_cam[i], min_depth=min_depth,
                                 max_depth=max_depth).points
        bar.update()
        if pts.shape[0]:
            n_valid += pts.shape[0]
            lo = np.minimum(lo, pts.min(axis=0))
            hi = np.maximum(hi, pts.max(axis=0))
    bar.close()
    if n_valid == 0:
        rng = f"({min_depth:g}, {max_depth:g}] m"
        raise CamloopError(f"all depth is zero or outside the depth range {rng} in the {len(frames)} frames used; "
                           f"nothing to reconstruct", file=str(seq.root))

    avail = available_memory_bytes() if memory_limit is None else int(memory_limit)
    grid_offset = np.floor(lo / h).astype(np.int64)
    shape_f = np.floor(hi / h) - grid_offset + 1
    grid_shape = tuple(int(s) for s in shape_f) if np.all(shape_f < 2 ** 40) else tuple(shape_f)
    frame_bytes = seq.intrinsics.width * seq.intrinsics.height * _PIXEL_BYTES
    estimate = {"voxel_grid_bytes": 0.0, "tsdf_bytes": 0.0, "cloud_bytes": 0.0, "frame_bytes": float(frame_bytes)}
    if method != "points":
        estimate["voxel_grid_bytes"] = float(grid_bytes(shape_f, free_space))
    _refuse_if_too_big(estimate, avail, h, seq)

    tsdf_layout, tsdf_blocks = None, None
    B = DEFAULT_BLOCK_SIZE
    pad = trunc + h
    side = B * h
    dense_blocks = float(np.prod(np.floor((hi + pad) / side) - np.floor((lo - pad) / side) + 1))
    dense_bytes = dense_blocks * B ** 3 * 24
    too_big_for_dense = dense_bytes > min(_DENSE_BUDGET, avail / 4)
    need_blocks = method == "tsdf" and (layout == "sparse" or (layout == "auto" and too_big_for_dense))
    if method == "tsdf" and layout == "dense":
        estimate["tsdf_bytes"] = dense_bytes
        _refuse_if_too_big(estimate, avail, h, seq)
    # Scan 2 (sparse layout, or to size the cloud): the blocks within the truncation band of any point.
    _check_lattice(lo - pad, hi + pad, side, h)
    keys = np.zeros(0, np.int64)
    bar = progress_bar(len(frames), "blocks", progress, leave=False)
    pending = []
    for n, i in enumerate(frames):
        pts = backproject_frames(seq.load_depth(i), seq.intrinsics, seq.T_world_cam[i], min_depth=min_depth,
                                 max_depth=max_depth).points
        pending.append(pack_keys(blocks_near_points(pts, h, trunc, B)))
        bar.update()
        if len(pending) >= 16 or n == len(frames) - 1:
            keys = np.unique(np.concatenate([keys] + pending))
            pending = []
    bar.close()
    blocks = unpack_keys(keys)
    estimate["cloud_bytes"] = float(blocks.shape[0]) * B * B * _ACC_BYTES_PER_ROW
    if method == "tsdf":
        if need_blocks:
            tsdf_layout, tsdf_blocks = "sparse", blocks
            estimate["tsdf_bytes"] = float(blocks.shape[0]) * B ** 3 * 24
        else:
            tsdf_layout = "dense"
            estimate["tsdf_bytes"] = dense_bytes
    _refuse_if_too_big(estimate, avail, h, seq)
    estimate["available_bytes"] = float(avail)
    return ReconstructPlan(seq=seq, frames=frames, out_dir=out, overwrite=overwrite, voxel_size=h, truncation=trunc,
                           method=method, min_depth=min_depth, max_depth=max_depth, empty_is_free=empty_is_free,
                           free_space=free_space, normals=normals, cubes=cubes, obj=obj, tau=tau,
                           scene_path=scene_path, scene_note=scene_note, grid_offset=grid_offset,
                           grid_shape=grid_shape, bounds=(lo, hi), tsdf_layout=tsdf_layout, tsdf_blocks=tsdf_blocks,
                           estimate=estimate, valid_points=n_valid)


def _read_intrinsics(path) -> Intrinsics:
    """A camera.json-style file (width, height, fx, fy, cx, cy[, distortion, skew]) -> Intrinsics."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CamloopError("file not found", file=str(path), field="--intrinsics") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise CamloopError(f"not valid JSON ({err})", file=str(path)) from None
    try:
        return Intrinsics.from_dict(data)
    except CamloopError as err:
        raise CamloopError(err.message, file=str(path), field=err.field) from None


def _check_lattice(lo, hi, side, h) -> None:
    if np.max(np.abs(np.r_[lo, hi])) / side >= 2 ** 20:
        raise CamloopError(f"voxel size {h:g} m is too small for a scene this far from the origin "
                           f"(lattice indices beyond 2^20 per axis)", field="--voxel")


def _refuse_if_too_big(estimate: dict, avail: int, h: float, seq: Sequence) -> None:
    total = sum(v for k, v in estimate.items() if k.endswith("_bytes") and k != "available_bytes")
    if total > avail:
        parts = ", ".join(f"{k.replace('_bytes', '').replace('_', ' ')} {v / GB:.3g} GB"
                          for k, v in estimate.items() if k.endswith("_bytes") and v > 0.01 * GB)
        raise CamloopError(f"at voxel size {h:g} m the reconstruction needs about {total / GB:.3g} GB ({parts}), "
                           f"more than the {avail / GB:.3g} GB of memory available; use a larger --voxel or a "
                           f"smaller --max-depth", file=str(seq.root))


def reconstruct_sequence(seq_dir, voxel_size, *, method: str = "tsdf", truncation: float | None = None,
                         stride: int = 1, min_depth: float = 0.0, max_depth: float | None = None, out_dir=None,
                         overwrite: bool = False, scene=None, empty_is_free: bool | None = None,
                         free_space: bool = False, normals: bool = False, cubes: bool = False, obj: bool = False,
                         tau: float | None = None, layout: str = "auto", evaluate: bool = True,
                         progress: bool = False, memory_limit: int | None = None,
                         intrinsics=None) -> dict[str, Any]:
    """Reconstruct a sequence folder into ``out_dir`` (default ``SEQ_DIR/reconstruction``).

    Parameters
    ----------
    seq_dir : path
        A sequence folder (CONVENTIONS.md layout, or TUM's with camera.json).
    voxel_size : float
        Voxel edge in metres (> 0): cloud downsampling, occupancy grid and TSDF.
    method : {"tsdf", "voxels", "points"}
        tsdf: cloud + voxels + TSDF mesh; voxels: cloud + voxels; points: cloud only.
    truncation : float, optional
        TSDF truncation in metres; default 4 voxels.
    stride : int
        Use every ``stride``-th frame.
    min_depth, max_depth : float
        Valid depth range ``(min_depth, max_depth]`` metres; default all positive depth.
    out_dir : path, optional
    overwrite : bool
        Replace a non-empty output folder.
    scene : path, optional
        Scene file to evaluate against; default the one the sequence's manifest names.
    empty_is_free : bool, optional
        Depth 0 = free ray for the TSDF; default: True for camloop-rendered sequences, else False.
    free_space : bool
        Also carve free space into the voxel grid.
    normals : bool
        PCA normals in cloud.ply (oriented towards the cameras).
    cubes, obj : bool
        Also write voxel_cubes.ply / mesh.obj.
    tau : float, optional
        F-score threshold in metres; default 2 voxels.
    layout : {"auto", "dense", "sparse"}
        TSDF storage (auto: dense while it takes <= 2 GiB and a quarter of the free memory).
    evaluate : bool
        Compare with the source scene when there is one.
    progress : bool
        tqdm bars on a terminal.
    memory_limit : int, optional
        Bytes to plan against instead of the machine's available memory.
    intrinsics : Intrinsics or path, optional
        The camera (or a camera.json-style file) for folders without camera.json (TUM's own).

    Returns
    -------
    dict
        The metrics.json content (``out_dir`` under ``"out_dir"``).
    """
    plan = plan_reconstruction(seq_dir, voxel_size, method=method, truncation=truncation, stride=stride,
                               min_depth=min_depth, max_depth=max_depth, out_dir=out_dir, overwrite=overwrite,
                               scene=scene, empty_is_free=empty_is_free, free_space=free_space, normals=normals,
                               cubes=cubes, obj=obj, tau=tau, layout=layout, evaluate=evaluate, progress=progress,
                               memory_limit=memory_limit, intrinsics=intrinsics)
    return run_plan(plan, progress=progress)


def run_plan(plan: ReconstructPlan, progress: bool = False) -> dict[str, Any]:
    """Execute a plan from :func:`plan_reconstruction` (creates the output folder)."""
    seq, h, intr = plan.seq, plan.voxel_size, plan.seq.intrinsics
    out = plan.out_dir
    if plan.overwrite and out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}

    # Fusion: one pass over the frames feeds the cloud accumulator and the TSDF.
    t0 = time.perf_counter()
    acc = PointAccumulator(h, offset=plan.grid_offset)
    volume = None
    if plan.method == "tsdf":
        kwargs = dict(truncation=plan.truncation, color=True, empty_is_free=plan.empty_is_free)
        if plan.tsdf_layout == "dense":
            pad = plan.truncation + h
            volume = TSDFVolume.dense(plan.bounds[0] - pad, plan.bounds[1] + pad, h, **kwargs)
        else:
            volume = TSDFVolume(h, plan.tsdf_blocks, **kwargs)
    bar = progress_bar(len(plan.frames), "fuse", progress, leave=False)
    batch: list = []
    t_tsdf = 0.0
    for n, i in enumerate(plan.frames):
        depth, rgb, T = seq.load_depth(i), seq.load_rgb(i), seq.T_world_cam[i]
        bp = backproject_frames(depth, intr, T, rgb, min_depth=plan.min_depth, max_depth=plan.max_depth)
        view = T[:3, 3] - bp.points
        view /= np.maximum(np.linalg.norm(view, axis=1, keepdims=True), 1e-12)
        batch.append((bp.points, bp.colors, view))
        if len(batch) >= 8 or n == len(plan.frames) - 1:
            acc.add(np.concatenate([b[0] for b in batch]), np.concatenate([b[1] for b in batch]),
                    np.concatenate([b[2] for b in batch]))
            batch = []
        if volume is not None:
            ts = time.perf_counter()
            volume.integrate(depth, intr, T, rgb, min_depth=plan.min_depth, max_depth=plan.max_depth)
            t_tsdf += time.perf_counter() - ts
        bar.update()
    bar.close()
    timings["fusion_s"] = time.perf_counter() - t0
    timings["tsdf_integration_s"] = t_tsdf

    files: dict[str, str] = {}
    cloud_points, cloud_colors = acc.points, acc.colors
    cloud_normals = None
    if plan.normals:
        t0 = time.perf_counter()
        cloud_normals = estimate_normals(cloud_points, k=16, view_dirs=acc.view_dirs)
        timings["normals_s"] = time.perf_counter() - t0
    write_ply(out / "cloud.ply", cloud_points, cloud_colors, cloud_normals)
    files["cloud"] = "cloud.ply"

    grid = None
    if plan.method in ("tsdf", "voxels"):
        grid = occupancy_from_points(acc.ijk, h, colors=cloud_colors, offset=plan.grid_offset, shape=plan.grid_shape)
        if plan.free_space:
            t0 = time.perf_counter()
            bar = progress_bar(len(plan.frames), "carve", progress, leave=False)
            for i in plan.frames:
                carve_free_space(grid, seq.load_depth(i), intr, seq.T_world_cam[i], min_depth=plan.min_depth,
                                 max_depth=plan.max_depth)
                bar.update()
            bar.close()
            timings["free_space_s"] = time.perf_counter() - t0
        save_voxels(out / "voxels.npz", grid)
        write_ply(out / "voxel_centres.ply", grid.centres(), grid.colors)
        files.update(voxels="voxels.npz", voxel_centres="voxel_centres.ply")
        if plan.cubes:
            cubes = voxel_cubes_mesh(grid)
            write_ply(out / "voxel_cubes.ply", cubes.vertices, _rgb(cubes), faces=cubes.faces)
            files["voxel_cubes"] = "voxel_cubes.ply"

    mesh = None
    if volume is not None:
        t0 = time.perf_counter()
        mesh = volume.extract_mesh()
        timings["marching_cubes_s"] = time.perf_counter() - t0
        write_ply(out / "mesh.ply", mesh.vertices, _rgb(mesh), faces=mesh.faces)
        files["mesh"] = "mesh.ply"
        if plan.obj:
            from trimesh.exchange.obj import export_obj

            atomic_write_text(out / "mesh.obj", export_obj(mesh, include_color=True, include_normals=False))
            files["mesh_obj"] = "mesh.obj"

    metrics: dict[str, Any] = {
        "sequence": str(seq.root),
        "settings": {
            "method": plan.method, "voxel_size_m": h, "truncation_m": plan.truncation,
            "stride": int(plan.frames[1] - plan.frames[0]) if len(plan.frames) > 1 else 1,
            "frames_used": int(len(plan.frames)), "min_depth_m": plan.min_depth,
            "max_depth_m": None if math.isinf(plan.max_depth) else plan.max_depth,
            "empty_is_free": plan.empty_is_free, "free_space": plan.free_space, "tsdf_layout": plan.tsdf_layout,
            "tau_m": plan.tau,
        },
        "sizes": {
            "valid_depth_points": int(plan.valid_points), "cloud_points": int(cloud_points.shape[0]),
            "occupied_voxels": int(grid.occupancy.sum()) if grid is not None else None,
            "free_voxels": int(grid.free.sum()) if grid is not None and grid.free is not None else None,
            "voxel_grid_shape": list(grid.shape) if grid is not None else None,
            "tsdf_voxels": int(volume.n_voxels) if volume is not None else None,
            "tsdf_gb": volume.nbytes / GB if volume is not None else None,
            "mesh_vertices": int(len(mesh.vertices)) if mesh is not None else None,
            "mesh_faces": int(len(mesh.faces)) if mesh is not None else None,
        },
        "memory_estimate_gb": {k.replace("_bytes", ""): v / GB for k, v in plan.estimate.items()},
        "files": files,
    }
    if plan.scene_path is not None:
        t0 = time.perf_counter()
        metrics["evaluation"] = _evaluate(plan, mesh, cloud_points, grid, out, files)
        timings["evaluation_s"] = time.perf_counter() - t0
    else:
        metrics["evaluation"] = None
        metrics["evaluation_skipped"] = plan.scene_note or "not requested"
    metrics["timings_s"] = timings
    atomic_write_text(out / "metrics.json", json.dumps(_clean(metrics), indent=2, sort_keys=True) + "\n")
    metrics["out_dir"] = str(out)
    return metrics


def _rgb(mesh) -> np.ndarray | None:
    if mesh.visual is not None and mesh.visual.kind == "vertex" and len(mesh.vertices):
        return np.asarray(mesh.visual.vertex_colors)[:, :3]
    return None


def _clean(value):
    """JSON-safe: numpy scalars to Python, NaN/inf to None."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def _subsample(points: np.ndarray, n: int) -> np.ndarray:
    """At most ``n`` rows, a fixed (seeded) random subset, in their original order."""
    if len(points) <= n:
        return np.asarray(points)
    keep = np.sort(np.random.default_rng(0).choice(len(points), n, replace=False))
    return np.asarray(points)[keep]


def _evaluate(plan: ReconstructPlan, mesh, cloud_points, grid: VoxelGrid | None, out: Path,
              files: dict) -> dict[str, Any]:
    """Accuracy / completeness / F-score of each product, re-rendered depth, and the error picture."""
    from scipy.spatial import cKDTree

    from pipeline.scene import load_scene

    from .evaluate import (
        SurfaceDistance,
        error_picture,
        reconstruction_metrics,
        rerender_depth_figures,
        sample_surface,
        visible_from_frames,
    )

    seq, h, intr, tau = plan.seq, plan.voxel_size, plan.seq.intrinsics, plan.tau
    source = load_scene(plan.scene_path).world_mesh()
    spacing = h / 2
    n_samples = int(min(_MAX_SOURCE_SAMPLES, max(20_000, source.area / spacing ** 2)))
    samples, sample_faces = sample_surface(source, n_samples, seed=0)
    sample_normals = np.asarray(source.face_normals)[sample_faces]
    vis_frames = plan.frames[np.unique(np.linspace(0, len(plan.frames) - 1,
                                                   min(len(plan.frames), _MAX_VISIBILITY_FRAMES)).astype(int))]
    T_vis = seq.T_world_cam[vis_frames]

    def depth_iter():
        return (seq.load_depth(i) for i in vis_frames)

    vis_tol = h
    seen = visible_from_frames(samples, sample_normals, T_vis, depth_iter(), intr, vis_tol,
                               min_depth=plan.min_depth, max_depth=plan.max_depth)
    seen_vertices = visible_from_frames(source.vertices, source.vertex_normals, T_vis, depth_iter(), intr, vis_tol,
                                        min_depth=plan.min_depth, max_depth=plan.max_depth)
    to_source = SurfaceDistance(source, h)  # candidate index: one sample per voxel area is plenty
    result: dict[str, Any] = {
        "scene_file": str(plan.scene_path),
        "source": {"triangles": int(len(source.faces)), "area_m2": float(source.area), "samples": n_samples,
                   "samples_seen": int(seen.sum()), "vertices": int(len(source.vertices)),
                   "vertices_seen": int(seen_vertices.sum()), "visibility_frames": int(len(vis_frames)),
                   "visibility_tolerance_m": vis_tol},
        "distance_method": "cKDTree over dense surface samples, then exact point-triangle distance to the "
                           "candidate triangles (trimesh.triangles.closest_point)",
    }
    pic_points, pic_error, src_error = None, None, None
    if mesh is not None and len(mesh.faces):
        acc_points = _subsample(mesh.vertices, _MAX_ACCURACY_POINTS)
        acc = to_source(acc_points)
        to_mesh = SurfaceDistance(mesh, h)
        comp = to_mesh(samples[seen])
        figures = reconstruction_metrics(acc, comp, tau)
        vert_dist = to_mesh(source.vertices[seen_vertices])
        figures["seen_source_vertices_within_tau"] = float(np.mean(vert_dist < tau)) if vert_dist.size else None
        result["mesh"] = figures
        pic_points, pic_error = acc_points, acc
        src_error = np.full(samples.shape[0], np.nan)
        src_error[seen] = comp
        if intr.distortion is None and intr.skew == 0:
            ids = plan.frames[np.unique(np.linspace(0, len(plan.frames) - 1,
                                                    min(len(plan.frames), _MAX_RERENDER_FRAMES)).astype(int))]
            result["mesh_depth"] = rerender_depth_figures(mesh, intr, seq.T_world_cam[ids],
                                                          (seq.load_depth(i) for i in ids), ids)
        else:
            result["mesh_depth"] = None
            result["mesh_depth_skipped"] = "the renderer draws pinhole cameras only (this one has distortion or skew)"
    elif mesh is not None:
        result["mesh"] = None
        result["mesh_skipped"] = "the TSDF produced no surface"
    for name, pts in (("cloud", cloud_points), ("voxels", grid.centres() if grid is not None else None)):
        if pts is None or len(pts) == 0:
            continue
        acc = to_source(_subsample(pts, _MAX_ACCURACY_POINTS))
        comp, _ = cKDTree(pts).query(samples[seen], workers=-1)
        result[name] = reconstruction_metrics(acc, comp, tau)
        if pic_points is None:
            pic_points, pic_error = _subsample(pts, _MAX_ACCURACY_POINTS), acc
            src_error = np.full(samples.shape[0], np.nan)
            src_error[seen] = comp
    if pic_points is not None:
        view_index = int(plan.frames[len(plan.frames) // 2])
        pic_intr = intr if intr.width <= 800 else intr.resized(800, max(1, round(intr.height * 800 / intr.width)))
        best = result.get("mesh") or result.get("cloud")
        title = (f"{seq.root.name}: frame {view_index}; median accuracy {best['accuracy']['median_mm']:.3g} mm, "
                 f"F-score {best['fscore']:.3f} at tau = {tau * 1000:.3g} mm") if best else seq.root.name
        area = mesh.area if mesh is not None and len(mesh.faces) else source.area
        png = error_picture(samples, src_error, pic_points, pic_error, seq.T_world_cam[view_index], pic_intr, tau,
                            title=title, source_spacing=float(np.sqrt(source.area / len(samples))),
                            recon_spacing=float(np.sqrt(area / len(pic_points))))
        atomic_write_bytes(out / "error.png", png)
        files["picture"] = "error.png"
    return result
