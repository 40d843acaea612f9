"""One frame's strict comparison: a depth image against the ray cast of its own camera.

:func:`compare_frame` computes every figure of :class:`~pipeline.compare.figures.StrictFigures`: the
error budget per pixel, the edge pixels (left out), ``|dz|`` statistics, the silhouettes, the best-fit
displacement and the projected surface points; and, for a picture, the arrays behind them.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from pipeline.compare.figures import FrameMetrics, StrictFigures
from pipeline.compare.kernels import frame_masks, splat_min_into
from pipeline.compare.metrics import (
    PointsCheck,
    ShiftEstimate,
    depth_budget,
    depth_statistics,
    edge_pixels,
    estimate_image_shift,
    points_check,
    silhouette_statistics,
    splat_depth,
)
from pipeline.compare.options import Tolerances
from pipeline.compare.raycast import DepthCaster
from pipeline.geometry.camera import project
from pipeline.geometry.transforms import invert_transform

_SPLAT_BLOCK = 1 << 16       # splat points projected at a time (a multiple of project's own block)

__all__ = ["FrameContext", "FrameArrays", "FrameResult", "FramePicture", "compare_frame", "back_facing",
           "png_depth_limit"]


def png_depth_limit(depth_scale: float) -> float:
    """Depths at or beyond this (metres) are out of a 16-bit PNG's range (``65535 / depth_scale``, rounded)."""
    return (65535 - 0.5) / depth_scale


@dataclass(frozen=True)
class FrameContext:
    """What every frame of one camera is compared with.

    Attributes
    ----------
    caster : DepthCaster
        The camera's ray caster over the scene.
    points_world : (P, 3) float64
        Surface samples of the scene, projected each frame.
    tolerances : Tolerances
        Resolved (no value left "from the sequence").
    depth_scale : float
        Of the PNGs.
    ignore_back_faces : bool
        Leave out pixels whose analytic hit is a triangle's back face (a render with back faces
        culled may legitimately show something else there); counted in ``back_face_pixels``.
        With ``culled_sides``: the side of each triangle that was culled.
    splat_points : (Q, 3) float64 or None
        Denser samples for the z-buffered splat picture (the nearest surface covers each pixel);
        None: ``points_world``.
    culled_sides : (F,) int8 or None
        Per triangle of the caster's mesh, the side the render culled: 1 the back, -1 the front
        (a camera inside a closed mesh), 0 none (:func:`pipeline.render.culling.culled_sides`);
        None: every back face (with ``ignore_back_faces``).
    """

    caster: DepthCaster
    points_world: np.ndarray
    tolerances: Tolerances
    depth_scale: float
    ignore_back_faces: bool = False
    splat_points: np.ndarray | None = None
    culled_sides: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not self.tolerances.resolved:
            raise ValueError("tolerances: planes and position_px must be resolved (resolve_tolerances)")


@dataclass(frozen=True)
class FrameArrays:
    """The arrays one frame's picture needs (kept for a few frames only); images are (H, W)."""

    z_analytic: np.ndarray     # float64, metres
    z_rendered: np.ndarray     # float64, metres
    edge: np.ndarray           # bool
    excluded: np.ndarray       # bool (edge or out of the PNG's range)
    points: PointsCheck
    budget: np.ndarray         # float64, metres: error budget per pixel
    splat: np.ndarray          # float64, metres
    splat_points: int


@dataclass(frozen=True)
class FrameResult:
    figures: StrictFigures
    shift: ShiftEstimate
    arrays: FrameArrays | None


@dataclass(frozen=True)
class FramePicture:
    """A pictured frame: its colour image (H, W, 3) uint8, figures and arrays, and its picture (PNG
    bytes) once drawn (None: not yet)."""

    index: int
    rgb: np.ndarray
    metrics: FrameMetrics
    depth_scale: float
    arrays: FrameArrays
    png: bytes | None = None


def compare_frame(ctx: FrameContext, T_world_cam: Any, z_rendered: Any, *,
                  analytic: tuple[np.ndarray, np.ndarray] | None = None, keep_arrays: bool = False) -> FrameResult:
    """All strict figures of one frame.

    Parameters
    ----------
    ctx : FrameContext
    T_world_cam : (4, 4) float64
        The frame's pose (groundtruth.txt).
    z_rendered : (H, W) float
        The depth PNG in metres.
    analytic : ((H, W) float64, (H, W) int64), optional
        ``ctx.caster.cast_with_faces(T_world_cam)`` when already cast.
    keep_arrays : bool
        Also return the arrays a picture needs.

    Returns
    -------
    FrameResult
        Figures, the displacement estimate (for pooling) and the arrays (None unless ``keep_arrays``).
    """
    caster, tol = ctx.caster, ctx.tolerances
    z_a, face_a = analytic if analytic is not None else caster.cast_with_faces(T_world_cam)
    z_r = np.asarray(z_rendered, dtype=np.float64)
    back = np.zeros(z_a.shape, dtype=bool)
    if ctx.ignore_back_faces:
        back = back_facing(caster, T_world_cam, face_a, ctx.culled_sides)
    hit_a, hit_r = z_a > 0, z_r > 0
    step = tol.edge_step_mm / 1000.0
    budget = depth_budget(z_a, ctx.depth_scale, tol.znear_m, tol.zfar_m, tol.position_px)
    # Out of the PNG's range (or a back face left out), and the pixels to test for edges: where
    # one image sees a surface and the other does not, or the depths differ by more than a step.
    out_of_range, candidates = frame_masks(z_a, z_r, np.broadcast_to(budget, z_a.shape), back,
                                           png_depth_limit(ctx.depth_scale), step)
    edge = edge_pixels(caster, T_world_cam, z_a, candidates, eps_px=max(tol.edge_eps_px, tol.position_px),
                       step_m=step, face_analytic=face_a)
    excluded = edge | out_of_range
    sil = silhouette_statistics(z_a, z_r, excluded)
    sil = replace(sil, only_one_on_edge=int(np.count_nonzero((hit_a != hit_r) & edge)))
    shift = estimate_image_shift(z_a, z_r, excluded)
    # Surface points on a back face are not expected in a culled render either.
    pts = points_check(ctx.points_world, T_world_cam, caster.intrinsics, z_r, np.where(back, 0.0, z_a),
                       visibility_m=tol.visibility_mm / 1000.0, budget=budget, edge_px=tol.position_px)
    figures = StrictFigures(
        depth=depth_statistics(z_a, z_r, excluded, budget=budget), silhouette=sil, shift=shift.figures(),
        points=pts.figures, edge_pixels=int(edge.sum()), out_of_range_pixels=int((out_of_range & ~back).sum()),
        back_face_pixels=int(back.sum()))
    arrays = None
    if keep_arrays:
        h, w = z_a.shape
        splat, splat_count = _splat(ctx, T_world_cam, pts, w, h)
        arrays = FrameArrays(z_analytic=z_a, z_rendered=z_r, edge=edge, excluded=excluded, points=pts,
                             budget=budget, splat=splat, splat_points=splat_count)
    return FrameResult(figures=figures, shift=shift, arrays=arrays)


def _splat(ctx: FrameContext, T_world_cam: Any, pts: PointsCheck, width: int, height: int) -> tuple[np.ndarray, int]:
    """The splat picture's (H, W) depth and its number of points: the projected points, or
    ``ctx.splat_points`` projected a block at a time (millions of points: no (Q, 2) temporaries)."""
    if ctx.splat_points is None:
        return splat_depth(pts.uv, pts.z, width, height), int(len(pts.z))
    T_cam_world = invert_transform(np.asarray(T_world_cam, dtype=np.float64))
    img = np.full(height * width, np.inf)
    for start in range(0, len(ctx.splat_points), _SPLAT_BLOCK):
        uv, z = project(ctx.splat_points[start:start + _SPLAT_BLOCK], T_cam_world, ctx.caster.intrinsics)
        splat_min_into(img, np.ascontiguousarray(uv[:, 0]), np.ascontiguousarray(uv[:, 1]), z, width, height)
    img[img == np.inf] = 0.0
    return img.reshape(height, width), int(len(ctx.splat_points))


def back_facing(caster: DepthCaster, T_world_cam: Any, face: np.ndarray, sides: np.ndarray | None = None) -> np.ndarray:
    """(H, W) bool: pixels whose ray hits its triangle from behind (``n . d > 0``, n the winding's normal);
    with ``sides`` (F,) int8, from the side culled (``sides[f] * (n . d) > 0``: back for 1, front for -1,
    never for 0)."""
    f = np.asarray(face).reshape(-1)
    out = np.zeros(f.size, dtype=bool)
    hit = np.flatnonzero(f >= 0)
    if hit.size:
        d_world = caster.dirs_cam[hit] @ np.asarray(T_world_cam, dtype=np.float64)[:3, :3].T
        facing = np.einsum("ij,ij->i", caster.face_normals[f[hit]], d_world)
        out[hit] = (facing if sides is None else sides[f[hit]] * facing) > 0
    return out.reshape(np.shape(face))
