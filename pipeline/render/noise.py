"""Depth-sensor noise models and sensor presets: what a real RGB-D camera does to a clean depth image.

Each model is a small pure function of a depth image (z along the optical axis in metres, 0 = no
surface, CONVENTIONS.md); :func:`apply_noise` runs the enabled ones of a validated ``noise:`` section
(``pipeline.scene.loader``) in this order, each from its own random stream
``numpy.random.default_rng([seed, frame, k])`` (k = the model's place in :data:`NOISE_MODELS`, from 1),
so a frame's noise depends only on (seed, frame index) -- resumed and parallel renders match -- and
switching one model on or off leaves the others' noise unchanged:

``lateral``  edges jitter sideways (Nguyen et al. 2012): pixels within 3 sigma of a depth edge take the
             depth of the pixel at ``round(p + delta)``, ``delta ~ N(0, sigma_L^2 I)`` pixels with
             ``sigma_L = a_px + b_px theta / (pi/2 - theta)``. An edge is a 4-neighbour jump larger
             than ``edge_ratio`` times the nearer depth, or a surface next to a hole.
``axial``    ``z + N(0, sigma_z^2)`` with ``sigma_z = a + b (z - z0)^2 + c / sqrt(z) theta^2 / (pi/2 - theta)^2``
             metres (Nguyen et al. 2012: a = 0.0012, b = 0.0019, z0 = 0.4, c = 0.0001 for the Kinect v1;
             their first two terms hold for 10 < theta < 60 degrees, the third adds the growth at
             grazing angles). With a = z0 = c = 0 it is the stereo RMS law ``sigma_z = b z^2``.
``quantization``  structured light and stereo measure disparity ``d = f B / z`` (pixels) in steps of
             ``subpixel`` pixels; the depth is ``f B / (k subpixel)`` for the integer ``k = round(d /
             subpixel)``, so the steps grow like ``z^2 subpixel / (f B)``; ``k = 0`` (beyond the
             last level) reads 0. ``focal`` defaults to the depth sensor's ``fx``.
``grazing``  dropout: 0 where the angle between the surface normal and the ray exceeds ``max_angle_deg``.
``range``    0 outside ``[min, max]`` metres (tested on the measured, noisy depth).
``dark``     0 where the depth sensor's view of the scene is dark: Rec. 709 luma of the 8-bit colour
             (``(0.2126 R + 0.7152 G + 0.0722 B) / 255``) below ``threshold`` (needs the colour image).

theta is the angle between the surface normal (from depth gradients, :func:`normals_from_depth`) and
the ray back to the camera: 0 facing the camera, pi/2 grazing.

Sources of the presets (:data:`NOISE_PRESETS`, :data:`DEPTH_SENSOR_PRESETS`)
---------------------------------------------------------------------------
``kinect_v1`` (Microsoft Kinect for Xbox 360 / PrimeSense structured light)
    axial and lateral: C. V. Nguyen, S. Izadi, D. Lovell, "Modeling Kinect Sensor Noise for Improved 3D
    Reconstruction and Tracking", 3DIMPVT 2012 (sigma_z and sigma_L above). Quantization: disparity in
    1/8 pixel units, IR projector-camera baseline about 7.5 cm (K. Konolige, P. Mihelich, "Technical
    description of Kinect calibration", wiki.ros.org/kinect_calibration/technical; K. Khoshelham,
    S. O. Elberink, "Accuracy and Resolution of Kinect Depth Data", Sensors 12(2), 2012: the step is
    about 7 cm at 5 m). Range 0.8-4.0 m: the Kinect for Windows SDK's default range. Grazing cut-off
    80 degrees: a modelling choice (Nguyen et al. measure up to about 80 degrees, where sigma_L and
    sigma_z diverge). Depth camera: the TUM RGB-D benchmark's calibration of its Freiburg 1 IR camera
    (fx 591.1, fy 590.1, cx 331.0, cy 234.0, d = -0.0410 0.3286 0.0087 0.0051 -0.5643; TUM file formats
    page, "Intrinsic Camera Calibration of the Kinect"), 2.5 cm beside the colour camera (the IR camera
    sits on the device's left of the RGB camera, ROS openni_launch's camera_depth_frame -> camera_rgb_frame).
``realsense_d435`` (Intel RealSense D435 active stereo)
    axial: Intel's depth RMS law ``RMS = z^2 subpixel_rms / (f B)`` with subpixel_rms = 0.08 px, f = 430 px
    (848x480) and B = 50 mm ("Tuning depth cameras for best performance", Intel RealSense white paper;
    D400 datasheet: baseline 50 mm) -> b = 0.08 / (430 * 0.05) = 0.00372 per metre. Quantization:
    librealsense's disparity has 5 fractional bits (1/32 pixel, src/proc/disparity-transform.cpp).
    Range 0.2-10 m (datasheet: min-Z about 0.2 m at 848x480, ideal range to 3 m, usable beyond).
    Depth camera: 848x480, fx = fy = 430 (HFOV 89.2 x VFOV 58.3 degrees, inside the datasheet's
    87 +- 3 x 58 +- 1), no distortion (the D4 ASIC outputs rectified depth); the RGB camera is about
    15 mm from the left imager (the depth origin), so ``T_color_depth`` translates by +15 mm in x.
    No lateral model (no published figure): enable ``lateral`` yourself.
Presets are nominal figures, not a calibration of your device: override any key in the scene file.
"""
from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from pipeline.geometry.camera import Intrinsics, pixel_grid, unproject

__all__ = [
    "NOISE_MODELS",
    "NOISE_PRESETS",
    "DEPTH_SENSOR_PRESETS",
    "pixel_rays",
    "normals_from_depth",
    "viewing_angles",
    "depth_edges",
    "axial_sigma",
    "lateral_sigma_px",
    "disparity_levels",
    "add_axial_noise",
    "add_lateral_noise",
    "quantize_disparity",
    "drop_grazing",
    "drop_out_of_range",
    "drop_dark",
    "apply_noise",
    "noise_rng",
]

NOISE_MODELS = ("lateral", "axial", "quantization", "grazing", "range", "dark")
"""The noise models, in the order :func:`apply_noise` runs them (k = index + 1 names the stream)."""

NOISE_PRESETS: dict[str, dict[str, dict[str, float] | None]] = {
    "kinect_v1": {
        "lateral": {"a_px": 0.8, "b_px": 0.035, "edge_ratio": 0.05},
        "axial": {"a": 0.0012, "b": 0.0019, "z0": 0.4, "c": 0.0001},
        "quantization": {"baseline": 0.075, "subpixel": 0.125},
        "grazing": {"max_angle_deg": 80.0},
        "range": {"min": 0.8, "max": 4.0},
        "dark": None,
    },
    "realsense_d435": {
        "lateral": None,
        "axial": {"a": 0.0, "b": 0.08 / (430.0 * 0.05), "z0": 0.0, "c": 0.0},
        "quantization": {"baseline": 0.05, "subpixel": 1.0 / 32.0},
        "grazing": {"max_angle_deg": 80.0},
        "range": {"min": 0.2, "max": 10.0},
        "dark": None,
    },
}
"""Noise parameters per sensor (sources: the module docstring); None = that model off."""

DEPTH_SENSOR_PRESETS: dict[str, dict[str, Any]] = {
    "kinect_v1": {
        "width": 640, "height": 480, "fx": 591.1, "fy": 590.1, "cx": 331.0, "cy": 234.0,
        "distortion": [-0.0410, 0.3286, 0.0087, 0.0051, -0.5643],
        "T_color_depth": {"translation": [-0.025, 0.0, 0.0], "rotation_wxyz": [1.0, 0.0, 0.0, 0.0]},
    },
    "realsense_d435": {
        "width": 848, "height": 480, "fx": 430.0, "fy": 430.0, "cx": 423.5, "cy": 239.5,
        "T_color_depth": {"translation": [0.015, 0.0, 0.0], "rotation_wxyz": [1.0, 0.0, 0.0, 0.0]},
    },
}
"""Depth camera intrinsics and pose in the colour frame per sensor (sources: the module docstring)."""

_MODEL_STREAM = {name: k + 1 for k, name in enumerate(NOISE_MODELS)}
_MAX_ANGLE = math.pi / 2 - 1e-3            # theta is clipped below pi/2: the models diverge there
_MAX_LATERAL_PX = 10.0                     # lateral sigma cap (pixels): beyond it an edge is noise
_LUMA = np.array([0.2126, 0.7152, 0.0722]) / 255.0


# ----------------------------------------------------------------------------- validation helpers

def _check_depth(depth: Any, name: str = "depth") -> np.ndarray:
    arr = np.asarray(depth)
    if arr.ndim != 2 or not np.issubdtype(arr.dtype, np.floating) or arr.size == 0:
        raise ValueError(f"{name}: must be an (H, W) float array of z in metres, got shape {arr.shape} "
                         f"dtype {arr.dtype}")
    return arr


def _check_intrinsics(intrinsics: Any, depth: np.ndarray) -> Intrinsics:
    if not isinstance(intrinsics, Intrinsics):
        raise ValueError(f"intrinsics: must be an Intrinsics, got {type(intrinsics).__name__}")
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise ValueError(f"depth: shape {depth.shape} differs from the intrinsics' "
                         f"({intrinsics.height}, {intrinsics.width})")
    return intrinsics


def _nonneg(value: Any, name: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name}: must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < 0 or (positive and v == 0):
        raise ValueError(f"{name}: must be {'> 0' if positive else '>= 0'}, got {value!r}")
    return v


def _valid(depth: np.ndarray) -> np.ndarray:
    return np.isfinite(depth) & (depth > 0)


# ----------------------------------------------------------------------------- geometry from depth

@functools.lru_cache(maxsize=8)
def pixel_rays(intrinsics: Intrinsics) -> np.ndarray:
    """(H, W, 3) float64 rays ``(x, y, 1)`` through the pixel centres, distortion undone (read-only,
    cached per camera): a pixel with depth z sees the camera-frame point ``z * rays[v, u]``."""
    intr = intrinsics
    rays = unproject(pixel_grid(intr.width, intr.height), 1.0, intr).reshape(intr.height, intr.width, 3)
    rays.setflags(write=False)
    return rays


def _rays(intr: Intrinsics) -> np.ndarray:
    if not isinstance(intr, Intrinsics):
        raise ValueError(f"intrinsics: must be an Intrinsics, got {type(intr).__name__}")
    return pixel_rays(intr)


_STRAIGHT_COS = math.cos(math.radians(10.0))     # consecutive differences within 10 degrees: one face


def _unit_cos(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.einsum("...k,...k->...", a, b) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))


def _one_sided(P: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel, a tangent along ``axis``: the forward or the backward difference of the points P.

    A row (or column) of pixels sees a plane in a straight 3D line, so a side whose two consecutive
    differences are parallel (within 10 degrees) lies on one face; that side is taken, the one with
    the smaller depth change when both are straight or neither is. Returns the tangents and whether
    a straight side existed (False beside a crease or an edge on both sides, or a 1-pixel feature).
    """
    if axis == 0:                                   # work along columns of the transposed image
        tangent, straight = _one_sided(P.transpose(1, 0, 2), 1)
        return tangent.transpose(1, 0, 2), straight.T
    Pp = np.pad(P, ((0, 0), (2, 2), (0, 0)), constant_values=np.nan)
    n = P.shape[1]

    def at(k: int) -> np.ndarray:
        return Pp[:, 2 + k:n + 2 + k]

    fwd, fwd2 = at(1) - at(0), at(2) - at(1)
    bwd, bwd2 = at(0) - at(-1), at(-1) - at(-2)
    with np.errstate(invalid="ignore"):
        straight_f = _unit_cos(fwd, fwd2) >= _STRAIGHT_COS
        straight_b = _unit_cos(bwd, bwd2) >= _STRAIGHT_COS
    dz_f = np.nan_to_num(np.abs(fwd[..., 2]), nan=np.inf)
    dz_b = np.nan_to_num(np.abs(bwd[..., 2]), nan=np.inf)
    use_fwd = np.where(straight_f != straight_b, straight_f, dz_f <= dz_b) & np.isfinite(dz_f)
    use_fwd |= ~np.isfinite(dz_b)
    return np.where(use_fwd[..., None], fwd, bwd), straight_f | straight_b


def normals_from_depth(depth: Any, intrinsics: Intrinsics, strict: bool = False) -> np.ndarray:
    """Unit surface normals in the camera frame from depth gradients (facing the camera).

    Points ``P = z (x, y, 1)`` (``unproject``); the tangents along u and v are one-sided
    differences, each from the side of the pixel that lies on one face (two consecutive
    differences parallel: a row of pixels sees a plane in a straight line), so a pixel beside a
    crease or on a silhouette gets its own face's normal; ``n = du x dv``, oriented so that
    ``n . P < 0``.

    Parameters
    ----------
    depth : (H, W) float
        z in metres, 0 = no surface.
    intrinsics : Intrinsics
        Of the depth image (distortion honoured).
    strict : bool
        NaN also where an axis has no straight side (on a crease, a 1-2 pixel wide feature): only
        normals of a single face are returned.

    Returns
    -------
    normals_cam : (H, W, 3) float64
        NaN where the pixel or both its neighbours along an axis have no depth.
    """
    z = _check_depth(depth).astype(np.float64)
    intr = _check_intrinsics(intrinsics, z)
    z = np.where(_valid(z), z, np.nan)
    P = _rays(intr) * z[..., None]
    du, straight_u = _one_sided(P, axis=1)
    dv, straight_v = _one_sided(P, axis=0)
    n = np.cross(du, dv)
    with np.errstate(invalid="ignore", divide="ignore"):
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        flip = np.einsum("ijk,ijk->ij", n, P) > 0
    n[flip] *= -1.0
    if strict:
        n[~(straight_u & straight_v)] = np.nan
    return n


def viewing_angles(depth: Any, intrinsics: Intrinsics, normals: np.ndarray | None = None) -> np.ndarray:
    """Angle theta (radians, [0, pi/2]) between the surface normal and the ray back to the camera.

    Returns
    -------
    theta : (H, W) float64
        0 facing the camera, pi/2 grazing; NaN where the normal is unknown.
    """
    z = _check_depth(depth).astype(np.float64)
    intr = _check_intrinsics(intrinsics, z)
    n = normals_from_depth(z, intr) if normals is None else np.asarray(normals, dtype=np.float64)
    rays = _rays(intr)
    rays = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    cos = np.abs(np.einsum("ijk,ijk->ij", n, rays))
    return np.arccos(np.clip(cos, 0.0, 1.0))


def depth_edges(depth: Any, edge_ratio: float = 0.05) -> np.ndarray:
    """Pixels on a depth edge: a 4-neighbour differs by more than ``edge_ratio`` times the nearer
    depth, or one of the two has no surface (both pixels of the pair are marked).

    Returns
    -------
    edges : (H, W) bool
    """
    z = _check_depth(depth).astype(np.float64)
    ratio = _nonneg(edge_ratio, "edge_ratio")
    valid = _valid(z)
    edges = np.zeros(z.shape, dtype=bool)
    for axis in (0, 1):
        a = np.take(z, np.arange(z.shape[axis] - 1), axis=axis)
        b = np.take(z, np.arange(1, z.shape[axis]), axis=axis)
        va = np.take(valid, np.arange(z.shape[axis] - 1), axis=axis)
        vb = np.take(valid, np.arange(1, z.shape[axis]), axis=axis)
        with np.errstate(invalid="ignore"):
            jump = (va != vb) | (va & vb & (np.abs(a - b) > ratio * np.minimum(a, b)))
        lo = [slice(None)] * 2
        hi = [slice(None)] * 2
        lo[axis] = slice(0, -1)
        hi[axis] = slice(1, None)
        edges[tuple(lo)] |= jump
        edges[tuple(hi)] |= jump
    return edges                # hole pixels beside a surface too: the jittered edge can move into them


# ----------------------------------------------------------------------------- the models

def axial_sigma(z: Any, a: float, b: float, z0: float = 0.0, c: float = 0.0, theta: Any = None) -> np.ndarray:
    """Axial (along z) noise standard deviation in metres: ``a + b (z - z0)^2 + c / sqrt(z) theta^2 / (pi/2 - theta)^2``.

    Parameters
    ----------
    z : array of depths (m), > 0
    a, b, z0, c : float, >= 0
        Nguyen et al. 2012 for the Kinect v1: 0.0012, 0.0019, 0.4, 0.0001.
    theta : array like ``z`` or None
        Viewing angle (radians); None or NaN = the angle term is 0.
    """
    a, b, z0, c = (_nonneg(v, n) for v, n in ((a, "a"), (b, "b"), (z0, "z0"), (c, "c")))
    z = np.asarray(z, dtype=np.float64)
    sigma = a + b * (z - z0) ** 2
    if c and theta is not None:
        th = np.clip(np.nan_to_num(np.asarray(theta, dtype=np.float64), nan=0.0), 0.0, _MAX_ANGLE)
        with np.errstate(divide="ignore", invalid="ignore"):
            sigma = sigma + np.where(z > 0, c / np.sqrt(np.where(z > 0, z, 1.0)), 0.0) * th ** 2 / (np.pi / 2 - th) ** 2
    return sigma


def lateral_sigma_px(theta: Any, a_px: float, b_px: float = 0.0) -> np.ndarray:
    """Lateral (edge) noise standard deviation in pixels: ``a_px + b_px theta / (pi/2 - theta)``.

    Nguyen et al. 2012 for the Kinect v1: a_px = 0.8, b_px = 0.035. NaN theta counts as 0; the
    result is capped at 10 pixels (theta near pi/2).
    """
    a_px, b_px = _nonneg(a_px, "a_px"), _nonneg(b_px, "b_px")
    th = np.clip(np.nan_to_num(np.asarray(theta, dtype=np.float64), nan=0.0), 0.0, _MAX_ANGLE)
    return np.minimum(a_px + b_px * th / (np.pi / 2 - th), _MAX_LATERAL_PX)


def disparity_levels(focal: float, baseline: float, subpixel: float, z_min: float, z_max: float) -> np.ndarray:
    """Every depth a disparity-quantising sensor can report in ``[z_min, z_max]``, ascending.

    ``z_k = focal baseline / (k subpixel)`` for integers ``k >= 1``. Consecutive levels differ by
    about ``z^2 subpixel / (focal baseline)``.

    Parameters
    ----------
    focal : float, pixels (> 0)
    baseline : float, metres (> 0)
    subpixel : float, pixels (> 0): the disparity step
    z_min, z_max : float, metres (0 < z_min <= z_max)
    """
    f, B, s = _nonneg(focal, "focal", True), _nonneg(baseline, "baseline", True), _nonneg(subpixel, "subpixel", True)
    z_min, z_max = _nonneg(z_min, "z_min", True), _nonneg(z_max, "z_max", True)
    if z_min > z_max:
        raise ValueError(f"z_min: must be <= z_max ({z_max}), got {z_min}")
    c = f * B / s
    k_lo = max(1, math.ceil(c / z_max - 1e-9))
    k_hi = math.floor(c / z_min + 1e-9)
    if k_hi < k_lo:
        return np.zeros(0)
    return (c / np.arange(k_hi, k_lo - 1, -1, dtype=np.float64))


def quantize_disparity(depth: Any, focal: float, baseline: float, subpixel: float) -> np.ndarray:
    """Snap depths to the sensor's disparity levels: ``z' = f B / (k s)``, ``k = round(f B / (z s))``.

    Returns
    -------
    depth : (H, W) float64
        0 where there was no surface or the disparity rounds to 0 (beyond the farthest level).
    """
    z = _check_depth(depth).astype(np.float64)
    f, B, s = _nonneg(focal, "focal", True), _nonneg(baseline, "baseline", True), _nonneg(subpixel, "subpixel", True)
    c = f * B / s
    valid = _valid(z)
    out = np.zeros_like(z)
    k = np.rint(c / z[valid])
    out[valid] = np.where(k >= 1, c / np.maximum(k, 1.0), 0.0)
    return out


def add_axial_noise(depth: Any, rng: np.random.Generator, a: float, b: float, z0: float = 0.0, c: float = 0.0,
                    theta: Any = None) -> np.ndarray:
    """``z + sigma_z(z, theta) N(0, 1)`` on pixels with a surface (one normal draw per pixel of the
    image, so a pixel's noise does not depend on which others have depth). Results <= 0 read 0."""
    z = _check_depth(depth).astype(np.float64)
    noise = rng.standard_normal(z.shape)
    valid = _valid(z)
    out = np.zeros_like(z)
    sigma = axial_sigma(z[valid], a, b, z0, c, None if theta is None else np.asarray(theta)[valid])
    out[valid] = z[valid] + sigma * noise[valid]
    out[out < 0] = 0.0
    return out


def add_lateral_noise(depth: Any, rng: np.random.Generator, a_px: float, b_px: float = 0.0,
                      edge_ratio: float = 0.05, theta: Any = None) -> np.ndarray:
    """Jitter depth edges sideways: near an edge, pixel p reads the depth at ``round(p + delta)``.

    ``delta ~ N(0, sigma_L(theta_p)^2 I)`` pixels (:func:`lateral_sigma_px`), drawn for every pixel
    (two normals each, row-major) and used within ``ceil(3 sigma_max)`` pixels of a
    :func:`depth_edges` pixel; elsewhere the depth is unchanged.
    """
    z = _check_depth(depth).astype(np.float64)
    h, w = z.shape
    delta = rng.standard_normal((h, w, 2))
    theta_arr = np.zeros(z.shape) if theta is None else np.asarray(theta, dtype=np.float64)
    sigma = lateral_sigma_px(theta_arr, a_px, b_px)
    edges = depth_edges(z, edge_ratio)
    out = z.copy()
    if not edges.any() or not sigma.max() > 0:
        return out
    radius = int(math.ceil(3.0 * float(sigma[edges].max())))
    if radius < 1:
        return out
    import cv2

    band = cv2.dilate(edges.astype(np.uint8), np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)) > 0
    rows, cols = np.nonzero(band)
    s = sigma[rows, cols]
    src_c = np.clip(np.rint(cols + s * delta[rows, cols, 0]), 0, w - 1).astype(np.int64)
    src_r = np.clip(np.rint(rows + s * delta[rows, cols, 1]), 0, h - 1).astype(np.int64)
    out[rows, cols] = z[src_r, src_c]
    return out


def drop_grazing(depth: Any, theta: Any, max_angle_deg: float) -> np.ndarray:
    """0 where the viewing angle exceeds ``max_angle_deg`` (NaN angles are kept)."""
    z = _check_depth(depth).astype(np.float64)
    limit = math.radians(_nonneg(max_angle_deg, "max_angle_deg"))
    with np.errstate(invalid="ignore"):
        out = np.where(np.asarray(theta) > limit, 0.0, z)
    return out


def drop_out_of_range(depth: Any, min_m: float = 0.0, max_m: float = math.inf) -> np.ndarray:
    """0 where z < ``min_m`` or z > ``max_m`` (metres)."""
    z = _check_depth(depth).astype(np.float64)
    lo = _nonneg(min_m, "min")
    hi = float(max_m)
    if not hi > lo:
        raise ValueError(f"max: must be > min ({lo}), got {max_m!r}")
    return np.where((z < lo) | (z > hi), 0.0, z)


def drop_dark(depth: Any, color: Any, threshold: float) -> np.ndarray:
    """0 where the Rec. 709 luma of the (H, W, 3) uint8 colour, in [0, 1], is below ``threshold``."""
    z = _check_depth(depth).astype(np.float64)
    rgb = np.asarray(color)
    if rgb.shape != z.shape + (3,) or rgb.dtype != np.uint8:
        raise ValueError(f"color: must be {z.shape + (3,)} uint8 like depth, got shape {rgb.shape} dtype {rgb.dtype}")
    luma = rgb.astype(np.float64) @ _LUMA
    return np.where(luma < _nonneg(threshold, "threshold"), 0.0, z)


# ----------------------------------------------------------------------------- the chain

def noise_rng(seed: int, frame: int, model: str) -> np.random.Generator:
    """The random stream of one model on one frame: ``default_rng([seed, frame, k])``."""
    if model not in _MODEL_STREAM:
        raise ValueError(f"model: must be one of {', '.join(NOISE_MODELS)}, got {model!r}")
    for name, value in (("seed", seed), ("frame", frame)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueError(f"{name}: must be an integer >= 0, got {value!r}")
    return np.random.default_rng([int(seed), int(frame), _MODEL_STREAM[model]])


def apply_noise(depth: Any, spec: Mapping[str, Any], intrinsics: Intrinsics, *, seed: int, frame: int,
                color: Any = None) -> np.ndarray:
    """Run the enabled models of a validated ``noise:`` section on one clean depth image.

    Parameters
    ----------
    depth : (H, W) float
        Clean z in metres from the depth sensor (0 = no surface).
    spec : mapping
        ``Scene.noise`` (``pipeline.scene.loader`` validates it and expands presets): for each name of
        :data:`NOISE_MODELS`, a dict of parameters or None (off). Other keys (preset, seed) are
        ignored here.
    intrinsics : Intrinsics
        The depth image's camera (normals, viewing angles, the quantization focal).
    seed, frame : int
        Select the random streams (:func:`noise_rng`).
    color : (H, W, 3) uint8, optional
        The depth sensor's view in colour; required by ``dark``.

    Returns
    -------
    depth_noisy : (H, W) float32
        0 where a dropout model removed the measurement.
    """
    z = _check_depth(depth).astype(np.float64)
    intr = _check_intrinsics(intrinsics, z)
    if not isinstance(spec, Mapping):
        raise ValueError(f"spec: must be a mapping of noise models, got {type(spec).__name__}")
    unknown = sorted(set(spec) - set(NOISE_MODELS) - {"preset", "seed"})
    if unknown:
        raise ValueError(f"spec: unknown noise models {unknown} (known: {', '.join(NOISE_MODELS)})")
    on = {name: spec.get(name) for name in NOISE_MODELS if spec.get(name)}
    theta = None
    if {"lateral", "axial", "grazing"} & set(on):
        theta = viewing_angles(z, intr)          # from the clean geometry: what the sensor faces
    out = z
    if "lateral" in on:
        p = on["lateral"]
        out = add_lateral_noise(out, noise_rng(seed, frame, "lateral"), p["a_px"], p.get("b_px", 0.0),
                                p.get("edge_ratio", 0.05), theta)
    if "axial" in on:
        p = on["axial"]
        out = add_axial_noise(out, noise_rng(seed, frame, "axial"), p["a"], p["b"], p.get("z0", 0.0),
                              p.get("c", 0.0), theta)
    if "quantization" in on:
        p = on["quantization"]
        out = quantize_disparity(out, p.get("focal") or intr.fx, p["baseline"], p["subpixel"])
    if "grazing" in on:
        out = drop_grazing(out, theta, on["grazing"]["max_angle_deg"])
    if "range" in on:
        p = on["range"]
        out = drop_out_of_range(out, p.get("min", 0.0) or 0.0, math.inf if p.get("max") is None else p["max"])
    if "dark" in on:
        if color is None:
            raise ValueError("color: the dark model needs the depth sensor's colour image")
        out = drop_dark(out, color, on["dark"]["threshold"])
    return out.astype(np.float32)
