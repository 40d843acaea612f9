"""Surface channels from the triangle drawn at each pixel: normals and optical flow, exact in float64.

Input: the face-ID image of a frame (:class:`pipeline.render.faces.FaceView`, the triangle the
rasteriser drew at each pixel centre), the scene's :class:`~pipeline.render.faces.SceneTriangles`, the
pose and the camera. Everything after the rasteriser's choice of triangle is float64 geometry on that
triangle (docs/CONVENTIONS.md "Ground-truth channels"):

- the surface point of pixel ``(u, v)`` is where its ray ``d = (x, y, 1)`` (the undistorted
  normalized coordinates, :func:`pipeline.geometry.conventions.pixel_rays`) meets the triangle's
  plane: ``p_cam = s d``, ``s = offset_cam / (n_cam . d)`` with the plane in the camera frame
  (``n_cam = R^T n``, ``offset_cam = n . a - n . o``); ``s`` is its z;
- the geometric normal is the triangle's unit normal in the camera frame, turned to face the camera
  (the camera is on the positive side of ``n_cam`` exactly when ``offset_cam < 0``); the shading
  normal interpolates the corner normals with the point's barycentric coordinates and is turned to
  the side of that facing normal;
- the flow from frame i to j is ``project_j(T_cam_j_world p_world) - (u, v)`` (lens distortion
  included); the point is *visible* in j when it lands in the image, in front of the camera and
  inside the lens's one-to-one radius, and the depth test against frame j passes: the triangle j
  drew at the nearest pixel centre is the point's own, or there is none, or its plane along the
  point's ray lies no nearer than ``z (1 - tolerance)``.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from pipeline.formats.channels import FLOW_UNKNOWN, NORMAL_SCALE, OCCLUSION_TOLERANCE
from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.conventions import pixel_rays
from pipeline.geometry.distortion import coefficients8, distortion_fold_radius
from pipeline.render.faces import SceneTriangles
from pipeline.render.surface_kernels import (
    as_int32_flat,
    encode_normals_kernel,
    flow_kernel,
    resolve_faces_kernel,
    shading_kernel,
    surface_depth_kernel,
)

__all__ = ["camera_planes", "geometric_normals", "shading_normals", "resolve_faces", "surface_depth", "flow_between",
           "encode_normal_image", "OCCLUSION_TOLERANCE"]

_EDGE_EPS = 1e-9
"""Barycentric slack of :func:`resolve_faces`: a ray through a shared edge belongs to both triangles."""


def camera_planes(triangles: SceneTriangles, T_world_cam: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray]:
    """Every triangle's plane in the camera frame and its side facing the camera.

    Returns
    -------
    n_cam : (F, 3) float64
        Unit ``R^T n`` (the winding's side).
    offset_cam : (F,) float64
        ``n . a - n . o``: the plane is ``n_cam . p_cam = offset_cam``.
    facing : (F,) float64
        +1 where ``n_cam`` faces the camera (``offset_cam < 0``), -1 where it must be flipped.
    """
    R, o = T_world_cam[:3, :3], T_world_cam[:3, 3]
    nx, ny, nz = triangles.normals[:, 0], triangles.normals[:, 1], triangles.normals[:, 2]
    # Elementwise, not BLAS: a (F, 3) x (3, 3) product gains nothing from threads, which the
    # rasteriser needs.
    n_cam = np.empty((len(nx), 3))
    for k in range(3):
        np.multiply(nx, R[0, k], out=n_cam[:, k])
        n_cam[:, k] += ny * R[1, k]
        n_cam[:, k] += nz * R[2, k]
    offset_cam = triangles.offsets - (nx * o[0] + ny * o[1] + nz * o[2])
    return n_cam, offset_cam, np.where(offset_cam > 0, -1.0, 1.0)


def _with_none_row(table: NDArray) -> NDArray:
    """A per-face table with one zero row appended, so that face index -1 gathers zeros."""
    return np.concatenate([table, np.zeros((1,) + table.shape[1:], dtype=table.dtype)])


def geometric_normals(faces: NDArray[np.integer], triangles: SceneTriangles,
                      T_world_cam: NDArray[np.float64]) -> NDArray[np.float32]:
    """(H, W, 3) float32 unit face normals in the camera frame, facing the camera; 0 where ``faces`` is -1."""
    n_cam, _, facing = camera_planes(triangles, T_world_cam)
    table = _with_none_row((n_cam * facing[:, None]).astype(np.float32))
    return table[faces]


def shading_normals(faces: NDArray[np.integer], triangles: SceneTriangles, T_world_cam: NDArray[np.float64],
                    intrinsics: Intrinsics) -> NDArray[np.float32]:
    """(H, W, 3) float32 interpolated corner normals at each pixel's surface point, camera frame.

    The barycentric coordinates of the ray's point on its triangle weight the corner normals (world
    frame); the sum is normalised, rotated into the camera and turned to the side of the facing
    geometric normal. 0 where there is no surface.
    """
    T = np.asarray(T_world_cam, dtype=np.float64)
    n_cam, offset_cam, facing = camera_planes(triangles, T)
    out = np.empty((faces.size, 3), dtype=np.float32)
    shading_kernel(as_int32_flat(faces), pixel_rays(intrinsics), np.ascontiguousarray(T[:3, :3]),
                   np.ascontiguousarray(T[:3, 3]), n_cam, offset_cam, facing, triangles.corners,
                   triangles.corner_normals, out)
    return out.reshape(faces.shape + (3,))


def resolve_faces(wide_faces: NDArray[np.integer], map_x: NDArray[np.floating], map_y: NDArray[np.floating],
                  triangles: SceneTriangles, T_world_cam: NDArray[np.float64],
                  intrinsics: Intrinsics) -> NDArray[np.int32]:
    """(H, W) int32 faces of a distorted camera from the faces of its wider pinhole render.

    Nearest-neighbour resampling would give a pixel near a triangle edge the triangle of the nearest
    render pixel; instead each pixel takes, among the triangles of the 3 x 3 render pixels around its
    source position (``map_x, map_y``, :class:`pipeline.render.lens.LensResampler`) and, where those
    miss it or a nearer surface is beside it, their edge neighbours, the nearest triangle its own ray
    meets inside (the rasteriser's rule at that ray); the nearest render pixel's when none does.
    """
    T = np.asarray(T_world_cam, dtype=np.float64)
    n_cam, offset_cam, _ = camera_planes(triangles, T)
    out = np.empty(intrinsics.width * intrinsics.height, dtype=np.int32)
    resolve_faces_kernel(np.ascontiguousarray(wide_faces, dtype=np.int32),
                         np.ascontiguousarray(map_x, dtype=np.float64).reshape(-1),
                         np.ascontiguousarray(map_y, dtype=np.float64).reshape(-1), pixel_rays(intrinsics),
                         np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]), n_cam, offset_cam,
                         triangles.corners, triangles.neighbours, _EDGE_EPS, out)
    return out.reshape(intrinsics.height, intrinsics.width)


def surface_depth(faces: NDArray[np.integer], triangles: SceneTriangles, T_world_cam: NDArray[np.float64],
                  intrinsics: Intrinsics) -> NDArray[np.float64]:
    """(H, W) float64 z of each pixel's surface point: its ray on the plane of its triangle; 0 where none.

    Exact (float64 on the triangle the rasteriser drew), unlike the 24-bit depth buffer.
    """
    n_cam, offset_cam, _ = camera_planes(triangles, np.asarray(T_world_cam, dtype=np.float64))
    out = np.empty(faces.size)
    surface_depth_kernel(as_int32_flat(faces), pixel_rays(intrinsics), n_cam, offset_cam, out)
    return out.reshape(faces.shape)


def flow_between(faces_src: NDArray[np.integer], T_world_src: NDArray[np.float64], faces_dst: NDArray[np.integer],
                 T_world_dst: NDArray[np.float64], triangles: SceneTriangles, intrinsics: Intrinsics,
                 tolerance: float = OCCLUSION_TOLERANCE,
                 z_src: NDArray[np.float64] | None = None) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """Optical flow from a source frame to a destination frame, and where it is valid (module docstring).

    Parameters
    ----------
    faces_src, faces_dst : (H, W) int
        Each frame's triangle at each pixel centre (-1 = none).
    T_world_src, T_world_dst : (4, 4) float64
        Their poses (OpenCV axes).
    triangles : SceneTriangles
    intrinsics : Intrinsics
        The camera of both frames (distortion applied when projecting).
    tolerance : float
        Relative depth margin of the occlusion test (:data:`OCCLUSION_TOLERANCE`).
    z_src : (H, W) float64, optional
        :func:`surface_depth` of the source, when already computed (a frame serves two pairs).

    Returns
    -------
    flow : (H, W, 2) float32
        ``(du, dv)`` pixels; 1e10 where the source sees no surface, or the point is behind the
        destination camera or beyond its lens's one-to-one radius (no image there).
    valid : (H, W) bool
        The point is visible in the destination frame: in the image, in front, not occluded.
    """
    T_src, T_dst = np.asarray(T_world_src, dtype=np.float64), np.asarray(T_world_dst, dtype=np.float64)
    if z_src is None:
        z_src = surface_depth(faces_src, triangles, T_src, intrinsics)
    n_dst, off_dst, _ = camera_planes(triangles, T_dst)
    k8 = coefficients8(intrinsics.distortion)
    r_max = distortion_fold_radius(intrinsics.distortion)[0] if k8 is not None else math.inf
    h, w = intrinsics.height, intrinsics.width
    flow = np.empty((h * w, 2), dtype=np.float32)
    valid = np.empty(h * w, dtype=np.bool_)
    flow_kernel(np.ascontiguousarray(z_src, dtype=np.float64).reshape(-1), as_int32_flat(faces_src),
                pixel_rays(intrinsics), np.linalg.inv(T_dst) @ T_src, as_int32_flat(faces_dst), n_dst, off_dst,
                np.array([intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy, intrinsics.skew]),
                np.zeros(8) if k8 is None else np.asarray(k8), k8 is not None,
                k8 is not None and any(k8[5:]), r_max * r_max, w, h, float(tolerance), FLOW_UNKNOWN, flow, valid)
    return flow.reshape(h, w, 2), valid.reshape(h, w)


def encode_normal_image(normals: NDArray[np.floating]) -> NDArray[np.uint16]:
    """(H, W, 3) normals -> the normal PNG's uint16 values: :func:`pipeline.formats.channels.encode_normals`'s
    rule in one numba pass (the render loop encodes every frame)."""
    n = np.ascontiguousarray(normals, dtype=np.float32)
    if n.ndim != 3 or n.shape[2] != 3:
        raise ValueError(f"normals: must be (H, W, 3), got shape {n.shape}")
    out = np.empty(n.shape, dtype=np.uint16)
    encode_normals_kernel(n.reshape(-1, 3), NORMAL_SCALE, out.reshape(-1, 3))
    return out
