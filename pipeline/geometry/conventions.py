"""Where camloop meets other conventions: OpenGL/pyrender/nerfstudio axes and pixel origins, per-pixel rays.

Each conversion exists here, once (docs/CONVENTIONS.md states the rules):

Poses
    OpenGL camera axes are +X right, +Y up, looking down -Z, so
    ``T_world_cam_gl = T_world_cam_cv @ GL_FLIP`` with ``GL_FLIP = diag(1, -1, -1, 1)``; the same
    matrix converts back (:func:`opengl_from_opencv` / :func:`opencv_from_opengl`).
Principal point
    pyrender's ``IntrinsicsCamera`` (like OpenGL, nerfstudio and COLMAP) measures pixel
    coordinates from the image corner, so pixel centres sit at half-integers: it takes
    ``cx + 0.5, cy + 0.5`` (its projection matrix has ``P[0][2] = 1 - 2 cx / W`` and
    ``P[1][2] = 2 cy / H - 1``). See :func:`pyrender_camera_params` and
    :func:`nerfstudio_intrinsics`. Forgetting the half pixel shifts every depth by half a pixel.
Pixel rays
    :func:`pixel_rays` is the one cached table of per-pixel rays ``(x, y, 1)`` (distortion undone):
    a pixel with depth z sees the camera-frame point ``z * rays[v * W + u]``.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.checks import check_4x4, check_intrinsics
from pipeline.geometry.camera import Intrinsics, pixel_grid, unproject

__all__ = [
    "GL_FLIP",
    "opengl_from_opencv",
    "opencv_from_opengl",
    "pyrender_camera_params",
    "nerfstudio_intrinsics",
    "pixel_rays",
]

GL_FLIP = np.diag([1.0, -1.0, -1.0, 1.0])
"""``T_world_cam_gl = T_world_cam_cv @ GL_FLIP``: the camera's y and z axes flip (an involution)."""
GL_FLIP.setflags(write=False)
_GL_FLIP_COLUMNS = np.diag(GL_FLIP).copy()   # the same flip as a column scale: exact sign flips


@lru_cache(maxsize=16)
def _pixel_rays_cached(intrinsics: Intrinsics) -> NDArray[np.float64]:
    rays = unproject(pixel_grid(intrinsics.width, intrinsics.height), 1.0, intrinsics)
    rays.setflags(write=False)
    return rays


def pixel_rays(intrinsics: Intrinsics) -> NDArray[np.float64]:
    """Rays ``(x, y, 1)`` through every pixel centre of a camera, distortion undone; cached per camera.

    Parameters
    ----------
    intrinsics : Intrinsics
        Pinhole + optional OpenCV distortion.

    Returns
    -------
    rays : (H * W, 3) float64, read-only
        Row-major (``rays[v * W + u]``; ``.reshape(H, W, 3)`` for an image), so that
        ``points_cam = depth.reshape(-1, 1) * rays``. Where the distortion has no inverse (past the
        fold, :func:`pipeline.geometry.distortion.undistort_normalized`) x and y are NaN (z stays 1).
    """
    return _pixel_rays_cached(check_intrinsics(intrinsics))


def opengl_from_opencv(T_world_cam: ArrayLike) -> NDArray[np.float64]:
    """Camera pose in OpenGL/pyrender/nerfstudio axes (+Y up, looking down -Z) from OpenCV axes.

    ``T_world_cam_gl = T_world_cam_cv @ diag(1, -1, -1, 1)``: the camera's y and z axes flip;
    the position is unchanged. The map is an involution (the same matrix converts back).

    Parameters
    ----------
    T_world_cam : (4, 4) or (N, 4, 4) float64

    Returns
    -------
    T_world_cam_gl : same shape
    """
    T = check_4x4(T_world_cam, "T_world_cam")
    return T * _GL_FLIP_COLUMNS                          # scales columns: exact sign flips


def opencv_from_opengl(T_world_cam_gl: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`opengl_from_opencv` (the same column flip ``@ diag(1, -1, -1, 1)``)."""
    T = check_4x4(T_world_cam_gl, "T_world_cam_gl")
    return T * _GL_FLIP_COLUMNS


def pyrender_camera_params(intrinsics: Intrinsics) -> dict[str, float]:
    """Keyword arguments for ``pyrender.IntrinsicsCamera`` (corner-origin principal point).

    Returns ``dict(fx=fx, fy=fy, cx=cx + 0.5, cy=cy + 0.5)``. pyrender renders the pinhole part
    only: distortion is applied afterwards by resampling (CONVENTIONS.md); skew cannot be
    represented and raises ValueError.
    """
    intr = check_intrinsics(intrinsics)
    if intr.skew != 0.0:
        raise ValueError(f"intrinsics.skew: pyrender's IntrinsicsCamera has no skew, got {intr.skew}")
    return {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx + 0.5, "cy": intr.cy + 0.5}


def nerfstudio_intrinsics(intrinsics: Intrinsics) -> dict[str, Any]:
    """The intrinsics keys of a nerfstudio ``transforms.json`` (corner-origin principal point).

    Returns ``camera_model`` ("OPENCV" with distortion, else "PINHOLE"), ``fl_x, fl_y, cx + 0.5,
    cy + 0.5, w, h`` and, with distortion, ``k1, k2, p1, p2`` (+ ``k3`` for 5 or 8 coefficients).
    nerfstudio's radial polynomial has no rational denominator (its ``k4`` is an r^8 term, not
    OpenCV's), so non-zero k4..k6 raise ValueError, as does skew.
    """
    intr = check_intrinsics(intrinsics)
    if intr.skew != 0.0:
        raise ValueError(f"intrinsics.skew: nerfstudio has no skew, got {intr.skew}")
    out: dict[str, Any] = {
        "camera_model": "OPENCV" if intr.distortion else "PINHOLE",
        "fl_x": intr.fx,
        "fl_y": intr.fy,
        "cx": intr.cx + 0.5,
        "cy": intr.cy + 0.5,
        "w": intr.width,
        "h": intr.height,
    }
    if intr.distortion:
        d = intr.distortion
        if len(d) == 8 and any(d[5:]):
            raise ValueError(f"intrinsics.distortion: nerfstudio's OPENCV model has no rational terms "
                             f"k4, k5, k6, got {list(d)}")
        out.update({"k1": d[0], "k2": d[1], "p1": d[2], "p2": d[3]})
        if len(d) >= 5:
            out["k3"] = d[4]
    return out
