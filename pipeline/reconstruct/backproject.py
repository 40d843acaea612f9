"""Back-projection: depth (+ colour) images to 3D points in the camera and world frames.

A pixel ``(u, v)`` with depth ``z`` (along the optical axis, CONVENTIONS.md) is the camera-frame point
``P_cam = z (x, y, 1)`` where ``(x, y)`` are its *undistorted* normalized coordinates
(``K^-1 (u, v, 1)`` followed by the inverse of OpenCV's distortion). Those rays depend only on the
intrinsics: :func:`pipeline.geometry.conventions.pixel_rays` is the one cached table of them
(iterative undistortion included), and back-projection is a multiply by z plus the rigid motion
``P_world = R P_cam + t`` of ``T_world_cam``.

Pixels with depth 0 (no surface), below ``min_depth`` or beyond ``max_depth`` are dropped, as are
pixels whose distortion cannot be inverted (NaN rays).

Why numba: the per-frame work is one pass over the pixels that filters, scales, rotates and
compacts. numpy needs a mask, a nonzero, two gathers and a matrix product, each a full pass with a
temporary; a compiled kernel does it in one pass, which is what it takes to match Open3D's
``create_from_depth_image`` (benchmarks/bench_backproject.py measures both).
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike

from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.conventions import pixel_rays

__all__ = ["BackProjection", "backproject_depth", "backproject_frames", "camera_centres"]


@dataclass
class BackProjection:
    """Points back-projected from one or more frames, in frame order then row-major pixel order.

    Attributes
    ----------
    points : (N, 3) float64
        World-frame points (camera-frame when no pose was given).
    colors : (N, 3) uint8 or None
        RGB of each point's pixel, when colour images were given.
    frame_index : (N,) int32
        Index of the frame (within the batch) each point comes from.
    pixel_index : (N,) int32
        Row-major pixel index ``v * width + u`` of each point.
    """

    points: np.ndarray
    colors: np.ndarray | None
    frame_index: np.ndarray
    pixel_index: np.ndarray

    def __len__(self) -> int:
        return self.points.shape[0]


# Serial kernels: a VGA frame is about a millisecond of work, too little to amortise a thread team.
@numba.njit(cache=True, nogil=True)
def _count_rows(depths, rays, zmin, zmax):
    """Valid pixels per (frame, row): depth in (zmin, zmax] and a finite ray."""
    n_frames, height, width = depths.shape
    counts = np.zeros(n_frames * height, np.int64)
    for fr in range(n_frames * height):
        f = fr // height
        row = fr % height
        c = 0
        for col in range(width):
            z = depths[f, row, col]
            if z > zmin and z <= zmax and rays[row * width + col, 0] == rays[row * width + col, 0]:
                c += 1
        counts[fr] = c
    return counts


@numba.njit(cache=True, nogil=True)
def _fill_rows(depths, rays, zmin, zmax, R, t, offsets, colors, use_colors,
               out_points, out_colors, out_frame, out_pixel):
    """Second pass: write the valid pixels' world points at the row offsets from _count_rows."""
    n_frames, height, width = depths.shape
    for fr in range(n_frames * height):
        f = fr // height
        row = fr % height
        k = offsets[fr]
        r00, r01, r02 = R[f, 0, 0], R[f, 0, 1], R[f, 0, 2]
        r10, r11, r12 = R[f, 1, 0], R[f, 1, 1], R[f, 1, 2]
        r20, r21, r22 = R[f, 2, 0], R[f, 2, 1], R[f, 2, 2]
        t0, t1, t2 = t[f, 0], t[f, 1], t[f, 2]
        for col in range(width):
            z = depths[f, row, col]
            p = row * width + col
            x = rays[p, 0]
            if z > zmin and z <= zmax and x == x:
                z = np.float64(z)
                xc = x * z
                yc = rays[p, 1] * z
                out_points[k, 0] = r00 * xc + r01 * yc + r02 * z + t0
                out_points[k, 1] = r10 * xc + r11 * yc + r12 * z + t1
                out_points[k, 2] = r20 * xc + r21 * yc + r22 * z + t2
                if use_colors:
                    out_colors[k, 0] = colors[f, row, col, 0]
                    out_colors[k, 1] = colors[f, row, col, 1]
                    out_colors[k, 2] = colors[f, row, col, 2]
                out_frame[k] = f
                out_pixel[k] = p
                k += 1


def _check_depths(depths, intrinsics: Intrinsics, name: str) -> np.ndarray:
    arr = np.asarray(depths)
    if arr.ndim == 2:
        arr = arr[None]
    h, w = intrinsics.height, intrinsics.width
    if arr.ndim != 3 or arr.shape[1:] != (h, w):
        raise ValueError(f"{name}: must have shape (F, {h}, {w}) or ({h}, {w}) to match the intrinsics, "
                         f"got shape {np.shape(depths)}")
    if not np.issubdtype(arr.dtype, np.floating):
        raise ValueError(f"{name}: must be float metres, got dtype {arr.dtype}")
    return np.ascontiguousarray(arr, dtype=np.float32)


def _check_depth_range(min_depth: float, max_depth: float) -> tuple[float, float]:
    min_depth = float(min_depth)
    max_depth = float(max_depth)
    if not (np.isfinite(min_depth) and min_depth >= 0):
        raise ValueError(f"min_depth: must be a finite number >= 0, got {min_depth}")
    if not (max_depth > min_depth):
        raise ValueError(f"max_depth: must be > min_depth ({min_depth}), got {max_depth}")
    return min_depth, max_depth


def backproject_frames(depths: ArrayLike, intrinsics: Intrinsics, T_world_cam: ArrayLike | None = None,
                       colors: ArrayLike | None = None, *,
                       min_depth: float = 0.0, max_depth: float = np.inf) -> BackProjection:
    """Back-project a batch of depth frames (one compiled pass over all pixels of all frames).

    Parameters
    ----------
    depths : (F, H, W) or (H, W) float
        z along the optical axis, metres; 0 = no surface.
    intrinsics : Intrinsics
        Shared by all frames; distortion is honoured through the per-pixel rays
        (:func:`pipeline.geometry.conventions.pixel_rays`).
    T_world_cam : (F, 4, 4) or (4, 4) float, optional
        Camera-to-world pose of each frame; identity (camera-frame points) when omitted.
    colors : (F, H, W, 3) or (H, W, 3) uint8, optional
        Registered colour images; the point colours are gathered from them.
    min_depth, max_depth : float
        Keep pixels with ``min_depth < z <= max_depth`` (metres).

    Returns
    -------
    BackProjection
        points (N, 3) float64, colors (N, 3) uint8 or None, frame_index (N,), pixel_index (N,).
    """
    if not isinstance(intrinsics, Intrinsics):
        raise ValueError(f"intrinsics: must be an Intrinsics, got {type(intrinsics).__name__}")
    depth_arr = _check_depths(depths, intrinsics, "depths")
    n_frames = depth_arr.shape[0]
    zmin, zmax = _check_depth_range(min_depth, max_depth)
    # Compare in the depth's own precision: a float32 0.2 m pixel is not "beyond 0.2".
    zmin, zmax = float(np.float32(zmin)), float(np.float32(zmax))
    if T_world_cam is None:
        T = np.broadcast_to(np.eye(4), (n_frames, 4, 4))
    else:
        T = np.asarray(T_world_cam, dtype=np.float64)
        if T.ndim == 2:
            T = T[None]
        if T.shape != (n_frames, 4, 4) or not np.isfinite(T).all():
            raise ValueError(f"T_world_cam: must be finite with shape ({n_frames}, 4, 4), got shape {T.shape}")
    R = np.ascontiguousarray(T[:, :3, :3])
    t = np.ascontiguousarray(T[:, :3, 3])
    use_colors = colors is not None
    if use_colors:
        col = np.asarray(colors)
        if col.ndim == 3:
            col = col[None]
        if col.shape != depth_arr.shape + (3,) or col.dtype != np.uint8:
            raise ValueError(f"colors: must be uint8 with shape {depth_arr.shape + (3,)}, "
                             f"got {np.shape(colors)} {col.dtype}")
        col = np.ascontiguousarray(col)
    else:
        col = np.zeros((1, 1, 1, 3), np.uint8)
    rays = pixel_rays(intrinsics)
    counts = _count_rows(depth_arr, rays, zmin, zmax)
    offsets = np.zeros_like(counts)
    np.cumsum(counts[:-1], out=offsets[1:])
    n = int(counts.sum())
    points = np.empty((n, 3))
    out_colors = np.empty((n if use_colors else 0, 3), np.uint8)
    frame_index = np.empty(n, np.int32)
    pixel_index = np.empty(n, np.int32)
    _fill_rows(depth_arr, rays, zmin, zmax, R, t, offsets, col, use_colors,
               points, out_colors, frame_index, pixel_index)
    return BackProjection(points, out_colors if use_colors else None, frame_index, pixel_index)


def backproject_depth(depth: ArrayLike, intrinsics: Intrinsics, T_world_cam: ArrayLike | None = None, *,
                      min_depth: float = 0.0,
                      max_depth: float = np.inf) -> np.ndarray:
    """Back-project one depth image to points (world frame when a pose is given).

    Parameters
    ----------
    depth : (H, W) float
        z in metres, 0 = no surface.
    intrinsics : Intrinsics
    T_world_cam : (4, 4) float, optional
        Camera pose; omitted -> camera-frame points ``z (x, y, 1)``.
    min_depth, max_depth : float
        Keep ``min_depth < z <= max_depth``.

    Returns
    -------
    points : (N, 3) float64
        Row-major pixel order (see :func:`backproject_frames` for colours and pixel indices).
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"depth: must be (H, W), got shape {depth.shape}")
    return backproject_frames(depth, intrinsics, T_world_cam, min_depth=min_depth, max_depth=max_depth).points


def camera_centres(T_world_cam: ArrayLike) -> np.ndarray:
    """Camera centres in the world: the translation column of each ``T_world_cam``.

    Parameters
    ----------
    T_world_cam : (N, 4, 4) or (4, 4) float

    Returns
    -------
    (N, 3) float64
    """
    T = np.asarray(T_world_cam, dtype=np.float64)
    return T.reshape(-1, 4, 4)[:, :3, 3].copy()
