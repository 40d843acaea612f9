"""Planning a reconstruction: everything that can be wrong is found here, before anything is written.

The sequence (empty, unreadable), the output folder, the scene to evaluate against, the depth (all
zero or out of range in every frame used) and the memory the job would need: one scan of the depth
frames sizes the occupancy grid, the TSDF (dense box or sparse blocks), the cloud, the mesh and the
evaluation, and a job that needs more than the memory available is refused with the estimate in GB.
"""
from __future__ import annotations

import json
import os
from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.checks import available_memory_bytes
from pipeline.errors import CamloopError
from pipeline.formats.sequence import FORMAT_NAME, Sequence, read_sequence
from pipeline.geometry.camera import Intrinsics
from pipeline.jobs import ownership
from pipeline.jobs.lock import check_unlocked
from pipeline.progress import progress_bar

from .backproject import backproject_frames
from .evaluate import evaluation_bytes
from .extract import marching_cubes_slab_bytes
from .metrics import GB, SKIP_NO_SCENE_FILE, SKIP_NOT_REQUESTED, SKIP_SCENE_FILE_MISSING, MemoryEstimate
from .options import ReconstructOptions
from .scoring import MAX_ACCURACY_POINTS, MAX_SOURCE_SAMPLES
from .tsdf import DEFAULT_BLOCK_SIZE, TSDFVolume, blocks_near_points
from .voxels import PointAccumulator, grid_bytes, pack_keys, unpack_keys

__all__ = ["OUT_NAME", "DepthExtent", "ReconstructPlan", "plan_reconstruction", "available_memory_bytes",
           "check_output_folder", "input_paths"]

OUT_NAME = "reconstruction"
_PIXEL_BYTES = 96  # per-pixel working set of one frame (depth, colour, points, keys)
_KEY_BATCH = 16  # frames of block keys merged per np.unique
# Mesh size from the blocks near the surface: a surface crossing a block of B^3 voxels makes about
# B^2 vertices; blocks lie ~2-3 deep along it, so one vertex per B^2 of each block (observed: 0.4-0.5).
_MESH_VERTICES_PER_BLOCK_FACE = 1.0
_MESH_BYTES_PER_VERTEX = 24 + 4 + 2 * 24 + 16  # float64 xyz, RGBA, ~2 int64 faces, skimage's float32 copies


@dataclass(frozen=True)
class DepthExtent:
    """World bounding box of the valid depth of the frames used.

    Attributes
    ----------
    lo, hi : (3,) float64
        Min and max corner, metres.
    valid_points : int
        Pixels with depth in the valid range, over all frames used.
    """

    lo: np.ndarray
    hi: np.ndarray
    valid_points: int


@dataclass(frozen=True)
class ReconstructPlan:
    """A validated reconstruction job (nothing on disk touched yet).

    Attributes
    ----------
    options : ReconstructOptions
    seq : Sequence
    frames : (F,) int64
        Indices of the frames used.
    out_dir : Path
    overwrite : bool
        Replace a non-empty ``out_dir``.
    empty_is_free : bool
        ``options.empty_is_free`` resolved for this sequence.
    scene_path : Path or None
        The scene to evaluate against; None with ``evaluation_skipped`` naming why.
    evaluation_skipped : str or None
        A reason code (``metrics.SKIP_*``).
    extent : DepthExtent
    grid_offset : (3,) int64
        Occupancy grid's min voxel on the lattice.
    grid_shape : tuple of 3 ints
    tsdf_layout : {"dense", "sparse"} or None
        None when the method makes no TSDF.
    tsdf_blocks : (M, 3) int64 or None
        The sparse layout's blocks.
    estimate : MemoryEstimate
    """

    options: ReconstructOptions
    seq: Sequence
    frames: np.ndarray
    out_dir: Path
    overwrite: bool
    empty_is_free: bool
    scene_path: Path | None
    evaluation_skipped: str | None
    extent: DepthExtent
    grid_offset: np.ndarray
    grid_shape: tuple
    tsdf_layout: str | None
    tsdf_blocks: np.ndarray | None
    estimate: MemoryEstimate

    @property
    def voxel_size(self) -> float:
        return self.options.voxel_size


def plan_reconstruction(seq_dir: str | os.PathLike, options: ReconstructOptions, *,
                        out_dir: str | os.PathLike | None = None, overwrite: bool = False, progress: bool = False,
                        memory_limit: int | None = None) -> ReconstructPlan:
    """Validate a reconstruction job and size its grids (reads the depth frames; writes nothing).

    Parameters
    ----------
    seq_dir : path
        A sequence folder (docs/CONVENTIONS.md layout, or TUM's with ``options.intrinsics``).
    options : ReconstructOptions
    out_dir : path, optional
        Default ``SEQ_DIR/reconstruction``.
    overwrite : bool
        Replace a non-empty output folder.
    progress : bool
        tqdm bars on a terminal.
    memory_limit : int, optional
        Bytes to plan against instead of the machine's available memory.

    Raises CamloopError (one line) for bad input.
    """
    seq = _read_input(seq_dir, options.intrinsics)
    frames = np.arange(0, len(seq), options.stride)
    out = _output_folder(seq, out_dir, options, overwrite)
    empty_is_free = options.empty_is_free
    if empty_is_free is None:
        # camloop renders write 0 where nothing was hit (a free ray); other sources write 0 for "no reading".
        empty_is_free = bool(seq.manifest and seq.manifest.get("format") == FORMAT_NAME)
    scene_path, skipped, source_triangles = _scene_to_evaluate(seq, options)
    avail = available_memory_bytes() if memory_limit is None else int(memory_limit)
    extent, blocks = scan_frames(seq, frames, options, avail, progress)
    h = options.voxel_size
    grid_offset, shape_f = _grid_box(extent.lo, extent.hi, h)
    grid_shape = tuple(int(s) for s in shape_f)
    tsdf_layout, estimate = _size_products(seq, options, extent, blocks, empty_is_free, source_triangles)
    _refuse_if_too_big(estimate, avail, h, seq)
    return ReconstructPlan(options=options, seq=seq, frames=frames, out_dir=out, overwrite=overwrite,
                           empty_is_free=empty_is_free, scene_path=scene_path, evaluation_skipped=skipped,
                           extent=extent, grid_offset=grid_offset, grid_shape=grid_shape, tsdf_layout=tsdf_layout,
                           tsdf_blocks=blocks if tsdf_layout == "sparse" else None,
                           estimate=replace(estimate, available=float(avail)))


def _read_input(seq_dir: Any, intrinsics: Path | Intrinsics | None) -> Sequence:
    if intrinsics is not None and not isinstance(intrinsics, Intrinsics):
        intrinsics = _read_intrinsics(intrinsics)
    seq = read_sequence(seq_dir, intrinsics=intrinsics)
    if len(seq) == 0:
        raise CamloopError("empty sequence: no frames to reconstruct", file=str(seq.root))
    return seq


def _read_intrinsics(path: Path) -> Intrinsics:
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


def _output_folder(seq: Sequence, out_dir: Any, options: ReconstructOptions, overwrite: bool) -> Path:
    out = ownership.output_folder(out_dir) if out_dir is not None else seq.root / OUT_NAME
    check_unlocked(out)
    check_output_folder(out, overwrite, input_paths(seq, options))
    return out


def input_paths(seq: Sequence, options: ReconstructOptions) -> list[Path]:
    """The files and folders a reconstruction reads (``--overwrite`` never deletes them)."""
    return [seq.root] + [Path(p) for p in (options.scene, options.intrinsics) if isinstance(p, (str, Path))]


def check_output_folder(out: Path, overwrite: bool, inputs: list[Path],
                        writes: Iterable[str] = ()) -> ownership.Record | None:
    """The record ``--overwrite`` clears (None: the folder is missing or empty); CamloopError when the
    folder may not be written: not empty without ``--overwrite``, or not a camloop reconstruction, or
    an input of the command (:func:`pipeline.jobs.ownership.check_replaceable`)."""
    if ownership.is_vacant(out):
        return None
    if not overwrite:
        raise CamloopError("output folder is not empty; pass --overwrite to replace it", file=str(out))
    return ownership.check_replaceable(out, "reconstruction", inputs, writes)


def _scene_to_evaluate(seq: Sequence, options: ReconstructOptions) -> tuple[Path | None, str | None, int]:
    """(scene file, None, its triangle count), or (None, reason code, 0) when there is nothing to
    evaluate against."""
    if not options.evaluate:
        return None, SKIP_NOT_REQUESTED, 0
    if options.scene is not None:
        scene_path = options.scene
        if not scene_path.is_file():
            raise CamloopError("scene file not found", file=str(scene_path), field="--scene")
    elif seq.scene_file is not None and Path(seq.scene_file).is_file():
        scene_path = Path(seq.scene_file)
    else:
        return None, SKIP_NO_SCENE_FILE if seq.scene_file is None else SKIP_SCENE_FILE_MISSING, 0
    from pipeline.scene import load_scene

    scene = load_scene(scene_path, allow_missing_textures=True)  # fail now, not after writing
    return scene_path, None, sum(len(m.mesh.faces) for m in scene.meshes)


def _frame_points(seq: Sequence, i: int, options: ReconstructOptions) -> np.ndarray:
    """(N, 3) world points of frame ``i``'s valid depth."""
    return backproject_frames(seq.load_depth(i), seq.intrinsics, seq.T_world_cam[i], min_depth=options.min_depth,
                              max_depth=options.max_depth_m).points


def _grid_box(lo: np.ndarray, hi: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(offset (3,) int64, shape (3,) float64) of the occupancy grid of the points in [lo, hi]."""
    offset = np.floor(lo / h)
    return offset.astype(np.int64), np.floor(hi / h) - offset + 1


def scan_frames(seq: Sequence, frames: np.ndarray, options: ReconstructOptions, avail: float,
                progress: bool = False) -> tuple[DepthExtent, np.ndarray]:
    """One pass over the depth frames: the extent of the valid depth (bounds the occupancy grid and a
    dense TSDF) and the (M, 3) int64 TSDF blocks within the truncation band of any valid point (sorted
    by key: the sparse layout's blocks; they size the cloud and the mesh).

    The occupancy grid of the extent so far is checked against ``avail`` after every frame (the extent
    only grows), so a voxel far too small is refused before its blocks are listed. Raises
    CamloopError when no frame used has valid depth.
    """
    h, trunc, B = options.voxel_size, options.truncation_m, DEFAULT_BLOCK_SIZE
    pad = trunc + h
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    n_valid = 0
    keys = np.zeros(0, np.int64)
    pending: list[np.ndarray] = []
    bar = progress_bar(len(frames), "scan", progress, leave=False)
    for n, i in enumerate(frames):
        pts = _frame_points(seq, i, options)
        bar.update()
        if pts.shape[0]:
            n_valid += pts.shape[0]
            lo = np.minimum(lo, pts.min(axis=0))
            hi = np.maximum(hi, pts.max(axis=0))
            if options.method != "points":
                grid = MemoryEstimate(voxel_grid=float(grid_bytes(_grid_box(lo, hi, h)[1], options.free_space)))
                _refuse_if_too_big(grid, avail, h, seq)
            _check_lattice(lo - pad, hi + pad, B * h, h)
            pending.append(pack_keys(blocks_near_points(pts, h, trunc, B)))
        if len(pending) >= _KEY_BATCH or (pending and n == len(frames) - 1):
            keys = np.unique(np.concatenate([keys] + pending))
            pending = []
    bar.close()
    if n_valid == 0:
        rng = f"({options.min_depth:g}, {options.max_depth_m:g}] m"
        raise CamloopError(f"all depth is zero or outside the depth range {rng} in the {len(frames)} frames used; "
                           f"nothing to reconstruct", file=str(seq.root))
    return DepthExtent(lo=lo, hi=hi, valid_points=n_valid), unpack_keys(keys)


def _size_products(seq: Sequence, options: ReconstructOptions, extent: DepthExtent, blocks: np.ndarray,
                   empty_is_free: bool, source_triangles: int) -> tuple[str | None, MemoryEstimate]:
    """(TSDF layout, the memory estimate of every product and of the evaluation).

    ``auto`` takes the sparse blocks whenever they are fewer than the dense box's: integration visits
    every allocated block in view, so fewer blocks is less work as well as less memory (the two
    layouts give the same mesh).
    """
    h, trunc, B = options.voxel_size, options.truncation_m, DEFAULT_BLOCK_SIZE
    pad, side = trunc + h, B * h
    n_dense = float(np.prod(np.floor((extent.hi + pad) / side) - np.floor((extent.lo - pad) / side) + 1))
    n_sparse = float(blocks.shape[0])
    estimate = MemoryEstimate(frame=float(seq.intrinsics.width * seq.intrinsics.height * _PIXEL_BYTES),
                              cloud=float(PointAccumulator.estimate_bytes(int(n_sparse) * B * B)))
    if options.method != "points":
        grid_shape = _grid_box(extent.lo, extent.hi, h)[1]
        estimate = replace(estimate, voxel_grid=float(grid_bytes(grid_shape, options.free_space)))
    layout, mesh_vertices = None, 0.0
    if options.method == "tsdf":
        layout = options.layout
        if layout == "auto":
            layout = "sparse" if n_sparse < n_dense else "dense"
        n_blocks = n_sparse if layout == "sparse" else n_dense
        mesh_vertices = n_sparse * B * B * _MESH_VERTICES_PER_BLOCK_FACE
        estimate = replace(estimate, tsdf=n_blocks * TSDFVolume.estimate_bytes(1, B, True, empty_is_free),
                           mesh=mesh_vertices * _MESH_BYTES_PER_VERTEX + marching_cubes_slab_bytes())
    if source_triangles:
        estimate = replace(estimate, evaluation=float(evaluation_bytes(
            n_sparse * B * B, mesh_vertices, seq.intrinsics, source_triangles, MAX_SOURCE_SAMPLES,
            MAX_ACCURACY_POINTS)))
    return layout, estimate


def _check_lattice(lo: np.ndarray, hi: np.ndarray, side: float, h: float) -> None:
    if np.max(np.abs(np.r_[lo, hi])) / side >= 2 ** 20:
        raise CamloopError(f"voxel size {h:g} m is too small for a scene this far from the origin "
                           f"(lattice indices beyond 2^20 per axis)", field="--voxel")


def _refuse_if_too_big(estimate: MemoryEstimate, avail: int, h: float, seq: Sequence) -> None:
    total = estimate.needed
    if total > avail:
        parts = ", ".join(f"{name} {v / GB:.3g} GB" for name, v in estimate.parts() if v > 0.01 * GB)
        raise CamloopError(f"at voxel size {h:g} m the reconstruction needs about {total / GB:.3g} GB ({parts}), "
                           f"more than the {avail / GB:.3g} GB of memory available; use a larger --voxel or a "
                           f"smaller --max-depth", file=str(seq.root))
