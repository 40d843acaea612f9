"""The pinhole camera: intrinsics, project / unproject, the pixel grid, look_at.

Conventions (docs/CONVENTIONS.md)
---------------------------------
Camera axes
    OpenCV: +X right, +Y down, +Z forward along the optical axis. A camera-frame point
    ``P_cam = R P_world + t`` (``T_cam_world = [[R, t], [0, 1]]``, the textbook extrinsic) images at
    ``z (u, v, 1)^T = K d(P_cam / z)`` where ``d`` is the lens distortion acting on normalized
    coordinates ``(x, y) = (X / Z, Y / Z)``.
Pixels
    ``(u, v)`` = (column, row), integer values at pixel centres; pixel (row i, column j) covers
    ``u in [j - 0.5, j + 0.5]``. A centred principal point is ``cx = (W - 1) / 2``.
    ``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` with skew ``s = 0`` unless given.
Depth
    ``z`` is the coordinate along the optical axis (metres), not the distance along the ray.
Distortion
    OpenCV's Brown-Conrady model ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``, in
    :mod:`pipeline.geometry.distortion` (the polynomial, its inverse, NaN past the fold).

The OpenGL / pyrender / nerfstudio boundary and per-pixel rays live in
:mod:`pipeline.geometry.conventions`.

Resizing
    An image resized by ``s`` (per axis) has ``fx' = s fx`` and ``cx' = s (cx + 0.5) - 0.5``:
    the image *corner* scales, not the first pixel centre (:meth:`Intrinsics.resized`).
"""
from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.checks import (
    MAX_IMAGE_SIDE,
    check_4x4,
    check_finite,
    check_intrinsics,
    check_points,
    check_positive_int,
    check_real,
    check_vectors,
    field_error,
    format_value,
)
from pipeline.errors import CamloopError
from pipeline.geometry.distortion import BLOCK, brown_conrady, check_distortion, coefficients8, undistort_normalized

__all__ = [
    "Intrinsics",
    "project_points_cam",
    "project",
    "projection_matrix",
    "unproject",
    "ray_length_from_z",
    "z_from_ray_length",
    "pixel_grid",
    "look_at",
    "look_at_degeneracy",
]


_F64 = NDArray[np.float64]


def _check_side(value: Any, name: str) -> int:
    """An image side: an int (not bool) in [1, MAX_IMAGE_SIDE]; CamloopError naming ``name``."""
    return check_positive_int(value, name, MAX_IMAGE_SIDE)


# ----------------------------------------------------------------------------- intrinsics

@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics with optional OpenCV lens distortion (pixel centres at integers).

    Parameters
    ----------
    width, height : int
        Image size in pixels, each in [1, 16384].
    fx, fy : float
        Focal lengths in pixels, > 0.
    cx, cy : float
        Principal point in pixels, with integer values at pixel centres (centred: (W - 1) / 2).
    distortion : sequence of 4, 5 or 8 floats or None
        OpenCV order ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``; stored as a tuple of floats,
        or None when absent or all zero.
    skew : float
        ``K[0, 1]``; 0 unless given.

    Raises
    ------
    CamloopError (a ValueError)
        Naming the field and the value, e.g. ``fx: must be > 0, got -3``; ``err.field`` is the
        field name, so a caller can prefix its own key path (``camera.fx``).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] | None = None
    skew: float = field(default=0.0)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "width", _check_side(self.width, "width"))
        set_(self, "height", _check_side(self.height, "height"))
        set_(self, "fx", check_real(self.fx, "fx", positive=True))
        set_(self, "fy", check_real(self.fy, "fy", positive=True))
        set_(self, "cx", check_real(self.cx, "cx"))
        set_(self, "cy", check_real(self.cy, "cy"))
        set_(self, "skew", check_real(self.skew, "skew"))
        set_(self, "distortion", check_distortion(self.distortion))

    # -- derived quantities
    @property
    def K(self) -> _F64:
        """(3, 3) float64 camera matrix ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` (a fresh copy)."""
        return np.array([[self.fx, self.skew, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def has_distortion(self) -> bool:
        return self.distortion is not None

    @property
    def fov_x_deg(self) -> float:
        """Horizontal field of view (degrees) across the full image, corner to corner of pixels."""
        return math.degrees(2.0 * math.atan(self.width / (2.0 * self.fx)))

    @property
    def fov_y_deg(self) -> float:
        """Vertical field of view (degrees) across the full image."""
        return math.degrees(2.0 * math.atan(self.height / (2.0 * self.fy)))

    # -- constructors
    @classmethod
    def from_fov(cls, width: int, height: int, fov_x_deg: float, fov_y_deg: float | None = None,
                 distortion: Sequence[float] | None = None) -> Intrinsics:
        """Intrinsics of a centred camera with the given field of view (degrees).

        ``fx = W / (2 tan(fov_x / 2))`` (the fov spans the W pixels, edge to edge); square
        pixels (``fy = fx``) when ``fov_y_deg`` is omitted; ``cx = (W - 1) / 2``, ``cy = (H - 1) / 2``.
        """
        width = _check_side(width, "width")
        height = _check_side(height, "height")
        fx = _focal_from_fov(width, fov_x_deg, "fov_x_deg")
        fy = fx if fov_y_deg is None else _focal_from_fov(height, fov_y_deg, "fov_y_deg")
        return cls(width, height, fx, fy, (width - 1) / 2.0, (height - 1) / 2.0, distortion=distortion)

    @classmethod
    def from_K(cls, K: ArrayLike, width: int, height: int,
               distortion: Sequence[float] | None = None) -> Intrinsics:
        """Intrinsics from a (3, 3) camera matrix ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]``."""
        K = np.asarray(K, dtype=np.float64)
        if K.shape != (3, 3) or not np.isfinite(K).all() or K[1, 0] != 0 or K[2, 0] != 0 \
                or K[2, 1] != 0 or K[2, 2] != 1:
            raise ValueError(f"K: must be a finite (3, 3) [[fx, s, cx], [0, fy, cy], [0, 0, 1]], "
                             f"got {format_value(K)}")
        return cls(width, height, K[0, 0], K[1, 1], K[0, 2], K[1, 2], distortion=distortion,
                   skew=K[0, 1])

    @classmethod
    def from_focal_mm(cls, width: int, height: int, focal_mm: float, pixel_pitch_um: float,
                      pixel_pitch_y_um: float | None = None,
                      distortion: Sequence[float] | None = None) -> Intrinsics:
        """Intrinsics of a centred camera from its lens and sensor: the textbook's eq. 3.3.

        ``fx = α f`` with ``f`` the focal length (metres) and ``α = 1 / pitch`` the pixels per
        metre, i.e. ``fx = 1000 focal_mm / pixel_pitch_um`` (e.g. 4 mm over 2 µm pixels: 2000 px);
        ``fy`` the same with ``pixel_pitch_y_um`` (default: square pixels); ``cx = (W - 1) / 2``,
        ``cy = (H - 1) / 2`` (docs/CONVENTIONS.md).
        """
        focal = check_real(focal_mm, "focal_mm", positive=True)
        pitch_x = check_real(pixel_pitch_um, "pixel_pitch_um", positive=True)
        pitch_y = pitch_x if pixel_pitch_y_um is None else check_real(pixel_pitch_y_um, "pixel_pitch_y_um",
                                                                      positive=True)
        width = _check_side(width, "width")
        height = _check_side(height, "height")
        return cls(width, height, 1000.0 * focal / pitch_x, 1000.0 * focal / pitch_y,
                   (width - 1) / 2.0, (height - 1) / 2.0, distortion=distortion)

    def cropped(self, x0: int, y0: int, width: int, height: int) -> Intrinsics:
        """Intrinsics of the image window ``image[y0:y0 + height, x0:x0 + width]``.

        A crop moves the pixel origin: ``cx' = cx - x0``, ``cy' = cy - y0`` (eq. 3.3's ``u = fx x / z
        + cx`` with ``u' = u - x0``); ``fx, fy``, skew and distortion (which acts on normalized
        coordinates) are unchanged.

        Raises
        ------
        CamloopError
            Naming the argument (``err.field``): not an integer, negative, or a window that leaves
            the ``width x height`` image.
        """
        window = {}
        for name, value, limit, side in (("x0", x0, self.width, "width"), ("y0", y0, self.height, "height")):
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
                raise field_error(name, "must be an integer >= 0", value)
            window[name] = int(value)
            if window[name] >= limit:
                raise field_error(name, f"must be inside the image (< its {side} {limit})", value)
        w = check_positive_int(width, "width", self.width - window["x0"])
        h = check_positive_int(height, "height", self.height - window["y0"])
        return Intrinsics(w, h, self.fx, self.fy, self.cx - window["x0"], self.cy - window["y0"],
                          distortion=self.distortion, skew=self.skew)

    def resized(self, width: int, height: int) -> Intrinsics:
        """Intrinsics of the same camera for the image resized to ``width x height``.

        Exact per axis (scale ``sx = width / self.width``): ``fx' = sx fx``, ``skew' = sx skew``,
        ``cx' = sx (cx + 0.5) - 0.5`` (the image corner, at -0.5, is what scales). Distortion acts
        on normalized coordinates and is unchanged.
        """
        width = _check_side(width, "width")
        height = _check_side(height, "height")
        sx = width / self.width
        sy = height / self.height
        return Intrinsics(width, height, sx * self.fx, sy * self.fy,
                          sx * (self.cx + 0.5) - 0.5, sy * (self.cy + 0.5) - 0.5,
                          distortion=self.distortion, skew=sx * self.skew)

    # -- camera.json
    def to_dict(self) -> dict[str, Any]:
        """The camera.json fields: width, height, fx, fy, cx, cy, skew, distortion (list, [] if
        none), model ("OPENCV" with distortion, else "PINHOLE")."""
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "skew": self.skew,
            "distortion": list(self.distortion) if self.distortion else [],
            "model": "OPENCV" if self.distortion else "PINHOLE",
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Intrinsics:
        """Inverse of :meth:`to_dict`. Extra keys (depth_scale, conventions, ...) are ignored;
        skew, distortion and model are optional. Raises CamloopError naming the key."""
        if not isinstance(d, Mapping):
            raise CamloopError(f"must be a mapping, got {format_value(d)}")
        for key in ("width", "height", "fx", "fy", "cx", "cy"):
            if key not in d:
                raise CamloopError("missing (need width, height, fx, fy, cx, cy)", field=key)
        model = d.get("model", None)
        if model is not None and model not in ("OPENCV", "PINHOLE"):
            raise field_error("model", 'must be "OPENCV" or "PINHOLE"', model)
        intr = cls(d["width"], d["height"], d["fx"], d["fy"], d["cx"], d["cy"],
                   distortion=d.get("distortion", None), skew=d.get("skew", 0.0))
        if model == "PINHOLE" and intr.distortion is not None:
            raise field_error("model", 'is "PINHOLE" but distortion is not zero', list(intr.distortion))
        return intr


def _focal_from_fov(side: int, fov_deg: Any, name: str) -> float:
    """Focal length (pixels) for a field of view spanning ``side`` pixels edge to edge."""
    fov = check_real(fov_deg, name)
    if not 0.0 < fov < 180.0:
        raise field_error(name, "must be in (0, 180) degrees", fov_deg)
    return side / (2.0 * math.tan(math.radians(fov) / 2.0))


# ----------------------------------------------------------------------------- projection

def _project_block(x: _F64, y: _F64, z: _F64, intr: Intrinsics, k8: tuple[float, ...] | None,
                   uv: _F64) -> None:
    """Pixels of one block of camera-frame columns x, y, z (contiguous (n,); x and y are used as
    scratch) written into ``uv`` (n, 2); NaN where z <= 0."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_z = np.divide(1.0, z)
        x *= inv_z
        y *= inv_z
    if k8 is not None:
        with np.errstate(over="ignore", invalid="ignore"):
            x, y = brown_conrady(x, y, k8)
    # u = fx xd + s yd + cx, v = fy yd + cy (x becomes u, y becomes v, then one interleaving copy).
    x *= intr.fx
    if intr.skew:
        np.multiply(y, intr.skew, out=inv_z)
        x += inv_z
    x += intr.cx
    y *= intr.fy
    y += intr.cy
    behind = z <= 0.0
    if behind.any():
        x[behind] = np.nan
        y[behind] = np.nan
    uv[:, 0] = x
    uv[:, 1] = y


def project_points_cam(points_cam: ArrayLike, intrinsics: Intrinsics) -> tuple[_F64, _F64]:
    """Project camera-frame points (OpenCV axes) to pixels.

    Parameters
    ----------
    points_cam : (N, 3) float64
        Points in the camera frame, +Z forward.
    intrinsics : Intrinsics

    Returns
    -------
    uv : (N, 2) float64
        Pixel coordinates (u = column, v = row, integers at pixel centres), distorted with
        OpenCV's model when ``intrinsics.distortion`` is set. Points with ``z <= 0`` (on or
        behind the camera plane) get NaN: they have no image. The polynomial is applied
        everywhere, as by ``cv2.projectPoints``: a point beyond the fold radius
        (:func:`pipeline.geometry.distortion.distortion_fold_radius`) lands on a pixel whose
        own ray (:func:`unproject`) is another one, or NaN.
    z : (N,) float64
        Depth along the optical axis.
    """
    intr = check_intrinsics(intrinsics)
    pts = check_points(points_cam, "points_cam", 3)
    return _project_blocks(pts, None, intr)


def project(points_world: ArrayLike, T_cam_world: ArrayLike, intrinsics: Intrinsics) -> tuple[_F64, _F64]:
    """Project world points through the extrinsic ``T_cam_world`` and the intrinsics.

    ``z (u, v, 1)^T = K d((R P + t) / z)`` with ``T_cam_world = [[R, t], [0, 1]]`` and ``d``
    OpenCV's distortion (cv2.projectPoints' formula, with rvec = Rodrigues(R), tvec = t).

    Parameters
    ----------
    points_world : (N, 3) float64
    T_cam_world : (4, 4) float64
        World-to-camera transform (the inverse of the camera pose ``T_world_cam``); the bottom
        row must be ``[0, 0, 0, 1]``.
    intrinsics : Intrinsics

    Returns
    -------
    uv : (N, 2) float64
        Pixels; NaN where ``z <= 0``.
    z : (N,) float64
        Camera-frame depth along the optical axis.
    """
    intr = check_intrinsics(intrinsics)
    pts = check_points(points_world, "points_world", 3)
    return _project_blocks(pts, _check_extrinsic(T_cam_world), intr)


def _check_extrinsic(T_cam_world: ArrayLike) -> _F64:
    """A (4, 4) T_cam_world with bottom row [0, 0, 0, 1], else ValueError naming it."""
    T = check_4x4(T_cam_world, "T_cam_world")
    if T.shape != (4, 4):
        raise ValueError(f"T_cam_world: must have shape (4, 4), got shape {T.shape}")
    if not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"T_cam_world: bottom row must be [0, 0, 0, 1], got {format_value(T[3])}")
    return T


def projection_matrix(intrinsics: Intrinsics, T_cam_world: ArrayLike) -> _F64:
    """The 3x4 camera matrix ``P = K [R | t]`` of the textbook's eq. 3.8: ``z (u, v, 1)^T = P (X, 1)^T``.

    Parameters
    ----------
    intrinsics : Intrinsics
        Without distortion: a lens's distortion is not linear, so no 3x4 matrix can hold it.
    T_cam_world : (4, 4) float64
        The extrinsic (world to camera; the inverse of the pose ``T_world_cam``,
        docs/CONVENTIONS.md).

    Returns
    -------
    P : (3, 4) float64
        ``K @ T_cam_world[:3]``; the same pixels as :func:`project` (and ``cv2.projectPoints``).

    Raises
    ------
    ValueError
        Intrinsics with distortion, or a T_cam_world that is not (4, 4) with bottom row [0, 0, 0, 1].
    """
    intr = check_intrinsics(intrinsics)
    if intr.distortion is not None:
        raise ValueError(f"intrinsics.distortion: a 3x4 projection matrix has no lens distortion, got "
                         f"{format_value(list(intr.distortion))} (use project, or undistort the image first)")
    return intr.K @ _check_extrinsic(T_cam_world)[:3]


def _project_blocks(points: _F64, T_cam_world: _F64 | None, intr: Intrinsics) -> tuple[_F64, _F64]:
    """Blockwise (cache-sized) projection of (N, 3) points; T_cam_world None = camera frame."""
    n = points.shape[0]
    uv = np.empty((n, 2))
    z = np.empty(n)
    k8 = coefficients8(intr.distortion)
    for start in range(0, n, BLOCK):
        stop = min(n, start + BLOCK)
        if T_cam_world is None:
            cols = np.array(points[start:stop].T)        # (3, n) copy: contiguous x, y, z rows
        else:
            # R @ P^T writes (3, n) with contiguous x, y, z rows (one BLAS call; P^T is a view).
            cols = T_cam_world[:3, :3] @ points[start:stop].T
            cols += T_cam_world[:3, 3:4]
        z[start:stop] = cols[2]
        _project_block(cols[0], cols[1], cols[2], intr, k8, uv[start:stop])
    return uv, z


def unproject(uv: ArrayLike, z: ArrayLike, intrinsics: Intrinsics) -> _F64:
    """Back-project pixels with depth to camera-frame points (inverse of :func:`project_points_cam`).

    Parameters
    ----------
    uv : (N, 2) float64
        Pixel coordinates (integers at pixel centres), distorted if the intrinsics have distortion
        (undone with :func:`pipeline.geometry.distortion.undistort_normalized`).
    z : (N,) float64 or scalar
        Depth along the optical axis (not ray length). Used as given: mask ``z > 0`` (0 = no
        surface) before or after.
    intrinsics : Intrinsics

    Returns
    -------
    points_cam : (N, 3) float64
        ``z (x, y, 1)`` with ``(x, y)`` the undistorted normalized coordinates; NaN rows where
        the distortion cannot be inverted.
    """
    intr = check_intrinsics(intrinsics)
    uv = check_points(uv, "uv", 2)
    z_arr = np.asarray(z, dtype=np.float64)
    if z_arr.ndim == 0:
        z_arr = np.full(uv.shape[0], float(z_arr))
    if z_arr.shape != (uv.shape[0],):
        raise ValueError(f"z: must have shape ({uv.shape[0]},) to match uv, got shape {z_arr.shape}")
    check_finite(z_arr, "z")
    y = (uv[:, 1] - intr.cy) / intr.fy
    x = uv[:, 0] - intr.cx
    if intr.skew:
        x -= intr.skew * y
    x /= intr.fx
    if intr.distortion is not None:
        xy = undistort_normalized(np.stack([x, y], axis=1), intr.distortion)
        x, y = xy[:, 0], xy[:, 1]
    points_cam = np.empty((uv.shape[0], 3))
    np.multiply(x, z_arr, out=points_cam[:, 0])
    np.multiply(y, z_arr, out=points_cam[:, 1])
    points_cam[:, 2] = z_arr
    return points_cam


def _ray_norms(uv: ArrayLike, values: ArrayLike, intrinsics: Intrinsics, name: str) -> tuple[_F64, _F64]:
    """``(|(x, y, 1)|, values)`` per pixel: the undistorted ray's length per unit z, NaN past the fold."""
    rays = unproject(uv, 1.0, check_intrinsics(intrinsics))
    vals = np.asarray(values, dtype=np.float64)
    if vals.ndim == 0:
        vals = np.full(rays.shape[0], float(vals))
    if vals.shape != (rays.shape[0],):
        raise ValueError(f"{name}: must have shape ({rays.shape[0]},) to match uv, got shape {vals.shape}")
    check_finite(vals, name)
    return np.sqrt(rays[:, 0] * rays[:, 0] + rays[:, 1] * rays[:, 1] + 1.0), vals


def ray_length_from_z(uv: ArrayLike, z: ArrayLike, intrinsics: Intrinsics) -> _F64:
    """Distance from the camera centre along each pixel's ray to the point at depth ``z``.

    ``length = z |(x, y, 1)| = z sqrt(1 + x^2 + y^2)`` with ``(x, y)`` the undistorted normalized
    coordinates of the pixel (the textbook's ``P = z K^-1 (u, v, 1)``, eq. 3.4; depth is z along
    the optical axis, docs/CONVENTIONS.md). What a LiDAR or a ray caster measures.

    Parameters
    ----------
    uv : (N, 2) float64
        Pixels (integers at pixel centres; distorted if the intrinsics have distortion).
    z : (N,) float64 or scalar
        Depth along the optical axis.
    intrinsics : Intrinsics

    Returns
    -------
    length : (N,) float64
        NaN where the distortion has no inverse (past the fold).
    """
    norm, z_arr = _ray_norms(uv, z, intrinsics, "z")
    return z_arr * norm


def z_from_ray_length(uv: ArrayLike, ray_length: ArrayLike, intrinsics: Intrinsics) -> _F64:
    """Inverse of :func:`ray_length_from_z`: ``z = length / sqrt(1 + x^2 + y^2)``.

    Returns
    -------
    z : (N,) float64
        NaN where the distortion has no inverse (past the fold).
    """
    norm, length = _ray_norms(uv, ray_length, intrinsics, "ray_length")
    return length / norm


def pixel_grid(width: int, height: int) -> _F64:
    """Pixel centres of a ``width x height`` image, row-major like ``depth.reshape(-1)``.

    Returns
    -------
    uv : (height * width, 2) float64
        Integer values: ``uv[i * width + j] = (j, i)`` (u = column, v = row).
    """
    width = _check_side(width, "width")
    height = _check_side(height, "height")
    uv = np.empty((height, width, 2))
    uv[:, :, 0] = np.arange(width, dtype=np.float64)[None, :]
    uv[:, :, 1] = np.arange(height, dtype=np.float64)[:, None]
    return uv.reshape(-1, 2)

# ----------------------------------------------------------------------------- poses

LOOK_AT_SAME_POINT = 1e-12
"""Relative distance (to max(1, |eye|, |target|)) below which a look-at target equals the eye."""
LOOK_AT_PARALLEL_SIN = 1e-9
"""|sin| of the angle between viewing direction and up below which a look-at has no defined roll."""


def look_at_degeneracy(eye: ArrayLike, target: ArrayLike,
                       up: ArrayLike) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Where :func:`look_at` is undefined: masks ``(same, parallel)`` over the broadcast batch.

    ``same``: the target equals the eye (relative to ``max(1, |eye|, |target|)``, ``LOOK_AT_SAME_POINT``);
    ``parallel``: the viewing direction is parallel to ``up`` (``|z x up/|up|| < LOOK_AT_PARALLEL_SIN``,
    not where ``same``). The one rule for every caller (look_at, the scene loader, the trajectory
    samplers), so a check before ``look_at`` fires exactly when ``look_at`` would.

    Parameters
    ----------
    eye, target, up : (..., 3) float64, broadcast together (unchecked: finite numbers expected)

    Returns
    -------
    same, parallel : (...) bool
    """
    eye, target, up = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (eye, target, up)))
    forward = target - eye
    dist = np.linalg.norm(forward, axis=-1)
    scale = np.maximum(1.0, np.maximum(np.linalg.norm(eye, axis=-1), np.linalg.norm(target, axis=-1)))
    same = dist <= LOOK_AT_SAME_POINT * scale
    with np.errstate(invalid="ignore", divide="ignore"):
        sin = np.linalg.norm(np.cross(forward / dist[..., None], up / np.linalg.norm(up, axis=-1)[..., None]),
                             axis=-1)
    parallel = ~same & (sin < LOOK_AT_PARALLEL_SIN)
    return same, parallel


def look_at(eye: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)) -> _F64:
    """Camera pose looking from ``eye`` at ``target`` (OpenCV axes), upright with respect to ``up``.

    Columns of R: z = (target - eye) / |target - eye| (forward), x = z x up / |z x up| (right,
    horizontal), y = z x x (down in the image: minus ``up`` projected on the image plane).

    Parameters
    ----------
    eye, target : (3,) or (..., 3) float64
        Camera centre and the point it looks at (broadcast together for a batch).
    up : (3,) or (..., 3) float64
        World up direction (+Z by convention).

    Returns
    -------
    T_world_cam : (4, 4) or (..., 4, 4) float64

    Raises
    ------
    ValueError
        ``target`` equal to ``eye``, ``up`` zero, or the viewing direction parallel to ``up``
        (``|z x up| < 1e-9 |up|``).
    """
    eye = check_vectors(eye, "eye")
    target = check_vectors(target, "target")
    up = check_vectors(up, "up")
    eye, target, up = np.broadcast_arrays(eye, target, up)
    forward = target - eye
    dist = np.linalg.norm(forward, axis=-1)
    same_mask, parallel_mask = look_at_degeneracy(eye, target, up)
    same = same_mask.reshape(-1)
    if same.any():
        i = int(np.argmax(same))
        raise ValueError(f"target: must differ from eye, got target={format_value(target.reshape(-1, 3)[i])} "
                         f"and eye={format_value(eye.reshape(-1, 3)[i])}")
    up_norm = np.linalg.norm(up, axis=-1)
    zero_up = (up_norm == 0.0).reshape(-1)
    if zero_up.any():
        raise ValueError(f"up: must be non-zero, got {format_value(up.reshape(-1, 3)[int(np.argmax(zero_up))])}")
    z_axis = forward / dist[..., None]
    x_axis = np.cross(z_axis, up / up_norm[..., None])
    x_norm = np.linalg.norm(x_axis, axis=-1)
    parallel = parallel_mask.reshape(-1)
    if parallel.any():
        i = int(np.argmax(parallel.reshape(-1)))
        raise ValueError(f"up: parallel to the viewing direction target - eye, got up="
                         f"{format_value(up.reshape(-1, 3)[i])} and direction {format_value(z_axis.reshape(-1, 3)[i])}")
    x_axis /= x_norm[..., None]
    y_axis = np.cross(z_axis, x_axis)
    T = np.zeros(eye.shape[:-1] + (4, 4))
    T[..., :3, 0] = x_axis
    T[..., :3, 1] = y_axis
    T[..., :3, 2] = z_axis
    T[..., :3, 3] = eye
    T[..., 3, 3] = 1.0
    return T
