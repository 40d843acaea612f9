"""`camloop reconstruct`: an RGB-D sequence folder -> SEQ_DIR/reconstruction/.

Outputs (all written atomically)::

    cloud.ply           fused coloured point cloud, one point per voxel (mean), normals with --normals
    voxels.npz          occupancy grid (origin, offset, voxel_size, occupancy[, free], colors)
    voxel_centres.ply   the occupied voxels' centres with their colours (to look at)
    voxel_cubes.ply     a mesh of the occupied voxels' cubes (with --cubes)
    mesh.ply            TSDF mesh with vertex colours (method tsdf; mesh.obj too with --obj)
    metrics.json        options, settings, sizes, timings and, when the sequence knows its scene, the evaluation
    error.png           source beside reconstruction, coloured by error (when evaluated)

Everything that can be wrong with the input is found by :func:`~.plan.plan_reconstruction` before the
output folder is created; :func:`run_plan` then fuses the frames (a frame that cannot be read fails
here, before anything is deleted or created), takes the folder (its lock; ``--overwrite`` deletes
only what its ``.camloop-owned`` record lists, :mod:`pipeline.jobs.ownership`), writes the products and
measures them.
"""
from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import trimesh

from pipeline.formats.io import atomic_write_bytes, atomic_write_text
from pipeline.formats.ply import write_ply
from pipeline.jobs import ownership
from pipeline.jobs.interrupts import check_interrupt
from pipeline.progress import progress_bar

from .backproject import backproject_frames
from .extract import extract_pieces
from .metrics import GB, ReconstructionMetrics, Settings, Sizes, Timings, write_metrics
from .options import ReconstructOptions
from .plan import ReconstructPlan, check_output_folder, input_paths, plan_reconstruction
from .tsdf import TSDFVolume
from .voxels import (
    PointAccumulator,
    VoxelGrid,
    carve_free_space,
    estimate_normals,
    occupancy_from_points,
    occupied_centres,
    save_voxels,
    voxel_cubes_mesh,
)

__all__ = ["Reconstruction", "Cloud", "Fusion", "reconstruct_sequence", "run_plan", "fuse_frames"]

_NORMALS_NEIGHBOURS = 16
_M_MMAP_THRESHOLD = -3  # glibc's mallopt parameter


@dataclass(frozen=True)
class Reconstruction:
    """A finished reconstruction: where its files are and what metrics.json says."""

    out_dir: Path
    metrics: ReconstructionMetrics


@dataclass(frozen=True)
class Cloud:
    """The fused point cloud: one row per occupied voxel (sorted by lattice key).

    Attributes
    ----------
    points : (M, 3) float64
        Mean position of the points in the voxel, world metres.
    colors : (M, 3) uint8
    view_dirs : (M, 3) float64 or None
        Mean unit direction towards the cameras that saw the voxel (not normalised); None once the
        cloud is written.
    ijk : (M, 3) int64
        Lattice index of the voxel.
    """

    points: np.ndarray
    colors: np.ndarray
    view_dirs: np.ndarray | None
    ijk: np.ndarray

    @classmethod
    def of(cls, accumulator: PointAccumulator) -> Cloud:
        """The accumulator's means (it is emptied: its arrays are freed as the cloud's are made)."""
        points, colors, view_dirs, ijk = accumulator.take()
        return cls(points=points, colors=colors, view_dirs=view_dirs, ijk=ijk)


@dataclass(frozen=True)
class Fusion:
    """The frames fused: the cloud, the TSDF (method tsdf) and the seconds each took."""

    cloud: Cloud
    volume: TSDFVolume | None
    seconds: float
    tsdf_seconds: float


def reconstruct_sequence(seq_dir: str | os.PathLike, options: ReconstructOptions | None = None, *,
                         out_dir: str | os.PathLike | None = None, overwrite: bool = False,
                         progress: bool = False, memory_limit: int | None = None) -> Reconstruction:
    """Reconstruct a sequence folder into ``out_dir`` (default ``SEQ_DIR/reconstruction``).

    Parameters
    ----------
    seq_dir : path
        A sequence folder (docs/CONVENTIONS.md layout, or TUM's with ``options.intrinsics``).
    options : ReconstructOptions, optional
        Default ``ReconstructOptions()``.
    out_dir : path, optional
    overwrite : bool
        Replace a non-empty output folder.
    progress : bool
        tqdm bars on a terminal.
    memory_limit : int, optional
        Bytes to plan against instead of the machine's available memory.

    Returns
    -------
    Reconstruction
        The output folder and the metrics written to its metrics.json.
    """
    _return_freed_arrays_to_the_os()
    plan = plan_reconstruction(seq_dir, options or ReconstructOptions(), out_dir=out_dir, overwrite=overwrite,
                               progress=progress, memory_limit=memory_limit)
    return run_plan(plan, progress=progress)


def run_plan(plan: ReconstructPlan, progress: bool = False) -> Reconstruction:
    """Execute a plan from :func:`~.plan.plan_reconstruction`: fuse the frames (every frame is read, so a
    bad one fails here), then lock, clear (``--overwrite``: what camloop wrote there, nothing else) or
    create the output folder and write the products."""
    check_interrupt()
    _return_freed_arrays_to_the_os()
    fused = [fuse_frames(plan, progress)]  # handed over, so the TSDF is freed once meshed
    with ownership.locked_output(plan.out_dir) as out:
        files = product_files(plan)
        record = check_output_folder(out, plan.overwrite, input_paths(plan.seq, plan.options), files)  # locked
        if record is not None:
            ownership.clear(out, record)
        ownership.write_record(out, "reconstruction", files)
        return _write_products(plan, fused, out, progress)


def product_files(plan: ReconstructPlan) -> set[str]:
    """The files a plan writes (the folder's record)."""
    opts = plan.options
    files = {"cloud.ply", "metrics.json"}
    if opts.method in ("tsdf", "voxels"):
        files |= {"voxels.npz", "voxel_centres.ply"} | ({"voxel_cubes.ply"} if opts.cubes else set())
    if opts.method == "tsdf":
        files |= {"mesh.ply"} | ({"mesh.obj"} if opts.obj else set())
    if plan.scene_path is not None:
        files.add("error.png")
    return files


def _write_products(plan: ReconstructPlan, fused: list[Fusion], out: Path, progress: bool) -> Reconstruction:
    """Write every product; ``fused`` holds the one Fusion and is emptied (no reference to the TSDF
    outlives marching cubes)."""
    fusion = fused.pop()
    files: dict[str, str] = {}
    normals_s = _write_cloud(plan, fusion.cloud, out, files)
    fusion = replace(fusion, cloud=replace(fusion.cloud, view_dirs=None))  # only the normals needed them
    grid, free_space_s = _write_voxels(plan, fusion.cloud, out, files, progress)
    voxel_centres = _centres_later(grid, fusion.cloud.ijk) if grid is not None else None
    sizes = _sizes(plan, fusion, grid)
    grid = None  # written; the dense grid is not needed past here
    t0 = time.perf_counter()
    pieces = extract_pieces(fusion.volume) if fusion.volume is not None else None
    fusion = replace(fusion, volume=None)  # nor the TSDF past marching cubes (MemoryEstimate's phases)
    mesh = pieces.assemble() if pieces is not None else None
    marching_cubes_s = time.perf_counter() - t0 if pieces is not None else None
    del pieces
    if mesh is not None:
        sizes = replace(sizes, mesh_vertices=int(len(mesh.vertices)), mesh_faces=int(len(mesh.faces)))
    _write_mesh(plan, mesh, out, files)

    evaluation, evaluation_s = None, None
    if plan.scene_path is not None:
        from .scoring import evaluate_products

        t0 = time.perf_counter()
        evaluation, picture = evaluate_products(plan, mesh, fusion.cloud, voxel_centres)
        if picture is not None:
            atomic_write_bytes(out / "error.png", picture)
            files["picture"] = "error.png"
        evaluation_s = time.perf_counter() - t0
    metrics = ReconstructionMetrics(
        sequence=str(plan.seq.root), options=plan.options, settings=_settings(plan), sizes=sizes,
        memory_estimate_gb=plan.estimate, files=files,
        evaluation=evaluation, evaluation_skipped=plan.evaluation_skipped if evaluation is None else None,
        timings_s=Timings(fusion_s=fusion.seconds, tsdf_integration_s=fusion.tsdf_seconds, normals_s=normals_s,
                          free_space_s=free_space_s, marching_cubes_s=marching_cubes_s, evaluation_s=evaluation_s),
        peak_memory_gb=peak_memory_bytes() / GB)
    write_metrics(out / "metrics.json", metrics)
    return Reconstruction(out_dir=out, metrics=metrics)


def _centres_later(grid: VoxelGrid, ijk: np.ndarray) -> Callable[[], np.ndarray]:
    """:func:`~.voxels.occupied_centres` of ``grid``, made when called: (M, 3) float64 rows of ``ijk``.
    Holds only ``ijk`` when every voxel lies in the grid (always, for the plan's grid), so the dense
    grid and the centres are not alive at once through the evaluation."""
    h, lo, hi = grid.voxel_size, grid.offset, grid.offset + np.asarray(grid.shape)
    if ijk.size == 0 or (np.all(ijk.min(axis=0) >= lo) and np.all(ijk.max(axis=0) < hi)):
        return lambda: (ijk + 0.5) * h
    centres = occupied_centres(grid, ijk)
    return lambda: centres


def _return_freed_arrays_to_the_os() -> None:
    """Keep glibc from raising its mmap threshold as large arrays are freed (its default): above 1 MiB
    every allocation stays its own mapping, so a freed grid or TSDF leaves the process at once and the
    peak is the live arrays, not the allocator's high-water mark. No-op without glibc."""
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name) if name else None
        if libc is not None and hasattr(libc, "mallopt"):
            libc.mallopt(_M_MMAP_THRESHOLD, 1 << 20)
    except OSError:
        pass


def peak_memory_bytes() -> int:
    """The process's peak resident memory so far (``getrusage`` ``ru_maxrss``; kilobytes on Linux)."""
    import resource
    import sys

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak) if sys.platform == "darwin" else int(peak) * 1024


def _new_volume(plan: ReconstructPlan) -> TSDFVolume | None:
    if plan.options.method != "tsdf":
        return None
    h, trunc = plan.voxel_size, plan.options.truncation_m
    kwargs = dict(truncation=trunc, color=True, empty_is_free=plan.empty_is_free)
    if plan.tsdf_layout == "dense":
        pad = trunc + h
        return TSDFVolume.dense(plan.extent.lo - pad, plan.extent.hi + pad, h, **kwargs)
    return TSDFVolume(h, plan.tsdf_blocks, **kwargs)


def fuse_frames(plan: ReconstructPlan, progress: bool = False) -> Fusion:
    """One pass over the frames feeds the cloud accumulator and the TSDF."""
    seq, intr, opts = plan.seq, plan.seq.intrinsics, plan.options
    depth_range = dict(min_depth=opts.min_depth, max_depth=opts.max_depth_m)
    t0 = time.perf_counter()
    rows = int(plan.estimate.cloud // PointAccumulator.estimate_bytes(1))  # the plan's estimate
    accumulator = PointAccumulator(plan.voxel_size, offset=plan.grid_offset, capacity=rows,
                                   directions=plan.options.normals)  # only the normals use them
    volume = _new_volume(plan)
    bar = progress_bar(len(plan.frames), "fuse", progress, leave=False)
    t_tsdf = 0.0
    for i in plan.frames:
        depth, rgb, T = seq.load_depth(i), seq.load_rgb(i), seq.T_world_cam[i]
        bp = backproject_frames(depth, intr, T, rgb, **depth_range)
        accumulator.add(bp.points, bp.colors, camera_centre=T[:3, 3])
        del bp
        if volume is not None:
            ts = time.perf_counter()
            volume.integrate(depth, intr, T, rgb, **depth_range)
            t_tsdf += time.perf_counter() - ts
        bar.update()
    bar.close()
    seconds = time.perf_counter() - t0
    return Fusion(cloud=Cloud.of(accumulator), volume=volume, seconds=seconds, tsdf_seconds=t_tsdf)


def _write_cloud(plan: ReconstructPlan, cloud: Cloud, out: Path, files: dict[str, str]) -> float | None:
    """cloud.ply (with normals when asked); returns the seconds the normals took, or None."""
    normals, normals_s = None, None
    if plan.options.normals:
        t0 = time.perf_counter()
        normals = estimate_normals(cloud.points, k=_NORMALS_NEIGHBOURS, view_dirs=cloud.view_dirs)
        normals_s = time.perf_counter() - t0
    write_ply(out / "cloud.ply", cloud.points, cloud.colors, normals)
    files["cloud"] = "cloud.ply"
    return normals_s


def _carve(plan: ReconstructPlan, grid: VoxelGrid, progress: bool) -> float:
    """Free space of every frame into ``grid``; returns the seconds it took."""
    seq, opts = plan.seq, plan.options
    t0 = time.perf_counter()
    bar = progress_bar(len(plan.frames), "carve", progress, leave=False)
    for i in plan.frames:
        carve_free_space(grid, seq.load_depth(i), seq.intrinsics, seq.T_world_cam[i], min_depth=opts.min_depth,
                         max_depth=opts.max_depth_m)
        bar.update()
    bar.close()
    return time.perf_counter() - t0


def _write_voxels(plan: ReconstructPlan, cloud: Cloud, out: Path, files: dict[str, str],
                  progress: bool) -> tuple[VoxelGrid | None, float | None]:
    """voxels.npz, voxel_centres.ply (and voxel_cubes.ply); returns the grid and the carving seconds."""
    if plan.options.method not in ("tsdf", "voxels"):
        return None, None
    lo, hi = plan.grid_offset, plan.grid_offset + np.asarray(plan.grid_shape)
    in_grid = cloud.ijk.size == 0 or (np.all(cloud.ijk.min(axis=0) >= lo) and np.all(cloud.ijk.max(axis=0) < hi))
    if in_grid:  # the grid's rows are the cloud's (key order = row-major order): written before the grid exists
        write_ply(out / "voxel_centres.ply", (cloud.ijk + 0.5) * plan.voxel_size, cloud.colors)
    grid = occupancy_from_points(cloud.ijk, plan.voxel_size, colors=cloud.colors, offset=plan.grid_offset,
                                 shape=plan.grid_shape)
    free_space_s = _carve(plan, grid, progress) if plan.options.free_space else None
    save_voxels(out / "voxels.npz", grid)
    if not in_grid:
        write_ply(out / "voxel_centres.ply", occupied_centres(grid, cloud.ijk), grid.colors)  # (rows of the grid)
    files.update(voxels="voxels.npz", voxel_centres="voxel_centres.ply")
    if plan.options.cubes:
        cubes = voxel_cubes_mesh(grid)
        write_ply(out / "voxel_cubes.ply", cubes.vertices, _rgb(cubes), faces=cubes.faces)
        files["voxel_cubes"] = "voxel_cubes.ply"
    return grid, free_space_s


def _write_mesh(plan: ReconstructPlan, mesh: trimesh.Trimesh | None, out: Path, files: dict[str, str]) -> None:
    """mesh.ply (and mesh.obj)."""
    if mesh is None:
        return
    write_ply(out / "mesh.ply", mesh.vertices, _rgb(mesh), faces=mesh.faces)
    files["mesh"] = "mesh.ply"
    if plan.options.obj:
        from trimesh.exchange.obj import export_obj

        atomic_write_text(out / "mesh.obj", export_obj(mesh, include_color=True, include_normals=False))
        files["mesh_obj"] = "mesh.obj"


def _rgb(mesh: trimesh.Trimesh) -> np.ndarray | None:
    """(V, 3) uint8 vertex colours, or None."""
    if mesh.visual is not None and mesh.visual.kind == "vertex" and len(mesh.vertices):
        return np.asarray(mesh.visual.vertex_colors)[:, :3]
    return None


def _settings(plan: ReconstructPlan) -> Settings:
    opts, frames = plan.options, plan.frames
    return Settings(method=opts.method, voxel_size_m=opts.voxel_size, truncation_m=opts.truncation_m,
                    stride=int(frames[1] - frames[0]) if len(frames) > 1 else 1, frames_used=int(len(frames)),
                    min_depth_m=opts.min_depth, max_depth_m=opts.max_depth, empty_is_free=plan.empty_is_free,
                    free_space=opts.free_space, tsdf_layout=plan.tsdf_layout, tau_m=opts.tau_m)


def _sizes(plan: ReconstructPlan, fusion: Fusion, grid: VoxelGrid | None) -> Sizes:
    """The sizes of the cloud, the grid and the TSDF (the mesh's are added once it exists)."""
    sizes = Sizes(valid_depth_points=int(plan.extent.valid_points), cloud_points=int(fusion.cloud.points.shape[0]))
    if grid is not None:
        sizes = replace(sizes, occupied_voxels=int(grid.occupancy.sum()), voxel_grid_shape=tuple(grid.shape),
                         free_voxels=int(grid.free.sum()) if grid.free is not None else None)
    if fusion.volume is not None:
        sizes = replace(sizes, tsdf_voxels=int(fusion.volume.n_voxels), tsdf_gb=fusion.volume.nbytes / GB)
    return sizes
