"""Depth-sensor noise models: what a real RGB-D camera does to a clean depth image.

Each model is a small pure function of a depth image (z along the optical axis in metres, 0 = no
surface, CONVENTIONS.md); :func:`apply_noise` runs the enabled ones of a validated ``noise:`` section
(a :class:`pipeline.scene.specs.NoiseSpec`) in this order, each from its own random stream
``numpy.random.default_rng([seed, frame, k])`` (k = the model's place in
:data:`pipeline.scene.specs.NOISE_MODELS`, from 1), so a frame's noise depends only on (seed, frame
index) -- resumed and parallel renders match -- and switching one model on or off leaves the others'
noise unchanged:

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

The sensor presets that turn these models on (``noise: {preset: kinect_v1}``) and their sources:
:mod:`pipeline.scene.presets`.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from pipeline.checks import check_depth_image, check_intrinsics, check_nonnegative
from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.conventions import pixel_rays
from pipeline.scene.specs import NOISE_MODELS, NoiseSpec

__all__ = [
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

_MODEL_STREAM = {name: k + 1 for k, name in enumerate(NOISE_MODELS)}
_MAX_ANGLE = math.pi / 2 - 1e-3            # theta is clipped below pi/2: the models diverge there
_MAX_LATERAL_PX = 10.0                     # lateral sigma cap (pixels): beyond it an edge is noise
_LUMA = np.array([0.2126, 0.7152, 0.0722]) / 255.0


# ----------------------------------------------------------------------------- argument checks

def _camera_of(depth: np.ndarray, intrinsics: Any) -> Intrinsics:
    """The intrinsics of a depth image: an Intrinsics of the image's size."""
    intr = check_intrinsics(intrinsics)
    if depth.shape != (intr.height, intr.width):
        raise ValueError(f"depth: shape {depth.shape} differs from the intrinsics' ({intr.height}, {intr.width})")
    return intr


def _valid(depth: np.ndarray) -> np.ndarray:
    return np.isfinite(depth) & (depth > 0)


# ----------------------------------------------------------------------------- geometry from depth

def _rays(intr: Intrinsics) -> np.ndarray:
    """(H, W, 3) rays ``(x, y, 1)`` of :func:`pipeline.geometry.conventions.pixel_rays` as an image."""
    return pixel_rays(intr).reshape(intr.height, intr.width, 3)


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
    z = check_depth_image(depth).astype(np.float64)
    intr = _camera_of(z, intrinsics)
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
    z = check_depth_image(depth).astype(np.float64)
    intr = _camera_of(z, intrinsics)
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
    z = check_depth_image(depth).astype(np.float64)
    ratio = check_nonnegative(edge_ratio, "edge_ratio")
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
    """Axial (along z) noise standard deviation in metres.

    ``sigma_z = a + b (z - z0)^2 + c / sqrt(z) theta^2 / (pi/2 - theta)^2``.

    Parameters
    ----------
    z : array of depths (m), > 0
    a, b, z0, c : float, >= 0
        Nguyen et al. 2012 for the Kinect v1: 0.0012, 0.0019, 0.4, 0.0001.
    theta : array like ``z`` or None
        Viewing angle (radians); None or NaN = the angle term is 0.
    """
    a, b, z0, c = (check_nonnegative(v, n) for v, n in ((a, "a"), (b, "b"), (z0, "z0"), (c, "c")))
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
    a_px, b_px = check_nonnegative(a_px, "a_px"), check_nonnegative(b_px, "b_px")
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
    f, B, s = (check_nonnegative(v, name, positive=True)
               for v, name in ((focal, "focal"), (baseline, "baseline"), (subpixel, "subpixel")))
    z_min, z_max = check_nonnegative(z_min, "z_min", positive=True), check_nonnegative(z_max, "z_max", positive=True)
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
    z = check_depth_image(depth).astype(np.float64)
    f, B, s = (check_nonnegative(v, name, positive=True)
               for v, name in ((focal, "focal"), (baseline, "baseline"), (subpixel, "subpixel")))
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
    z = check_depth_image(depth).astype(np.float64)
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
    z = check_depth_image(depth).astype(np.float64)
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
    z = check_depth_image(depth).astype(np.float64)
    limit = math.radians(check_nonnegative(max_angle_deg, "max_angle_deg"))
    with np.errstate(invalid="ignore"):
        out = np.where(np.asarray(theta) > limit, 0.0, z)
    return out


def drop_out_of_range(depth: Any, min_m: float = 0.0, max_m: float = math.inf) -> np.ndarray:
    """0 where z < ``min_m`` or z > ``max_m`` (metres)."""
    z = check_depth_image(depth).astype(np.float64)
    lo = check_nonnegative(min_m, "min")
    hi = float(max_m)
    if not hi > lo:
        raise ValueError(f"max: must be > min ({lo}), got {max_m!r}")
    return np.where((z < lo) | (z > hi), 0.0, z)


def drop_dark(depth: Any, color: Any, threshold: float) -> np.ndarray:
    """0 where the Rec. 709 luma of the (H, W, 3) uint8 colour, in [0, 1], is below ``threshold``."""
    z = check_depth_image(depth).astype(np.float64)
    rgb = np.asarray(color)
    if rgb.shape != z.shape + (3,) or rgb.dtype != np.uint8:
        raise ValueError(f"color: must be {z.shape + (3,)} uint8 like depth, got shape {rgb.shape} dtype {rgb.dtype}")
    luma = rgb.astype(np.float64) @ _LUMA
    return np.where(luma < check_nonnegative(threshold, "threshold"), 0.0, z)


# ----------------------------------------------------------------------------- the chain

def noise_rng(seed: int, frame: int, model: str) -> np.random.Generator:
    """The random stream of one model on one frame: ``default_rng([seed, frame, k])``."""
    if model not in _MODEL_STREAM:
        raise ValueError(f"model: must be one of {', '.join(NOISE_MODELS)}, got {model!r}")
    for name, value in (("seed", seed), ("frame", frame)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueError(f"{name}: must be an integer >= 0, got {value!r}")
    return np.random.default_rng([int(seed), int(frame), _MODEL_STREAM[model]])


def apply_noise(depth: Any, spec: NoiseSpec, intrinsics: Intrinsics, *, seed: int, frame: int,
                color: Any = None) -> np.ndarray:
    """Run the enabled models of a validated ``noise:`` section on one clean depth image.

    Parameters
    ----------
    depth : (H, W) float
        Clean z in metres from the depth sensor (0 = no surface).
    spec : NoiseSpec
        ``Scene.noise`` (:func:`pipeline.scene.validate_noise` expands its preset): each model's
        parameters, or None (off). ``spec.seed`` and ``spec.preset`` are not used here.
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
    z = check_depth_image(depth).astype(np.float64)
    intr = _camera_of(z, intrinsics)
    if not isinstance(spec, NoiseSpec):
        raise ValueError(f"spec: must be a NoiseSpec (pipeline.scene.validate_noise), got {type(spec).__name__}")
    theta = None
    if spec.lateral or spec.axial or spec.grazing:
        theta = viewing_angles(z, intr)          # from the clean geometry: what the sensor faces
    out = z
    if (p := spec.lateral) is not None:
        out = add_lateral_noise(out, noise_rng(seed, frame, "lateral"), p.a_px, p.b_px, p.edge_ratio, theta)
    if (p := spec.axial) is not None:
        out = add_axial_noise(out, noise_rng(seed, frame, "axial"), p.a, p.b, p.z0, p.c, theta)
    if (p := spec.quantization) is not None:
        out = quantize_disparity(out, p.focal or intr.fx, p.baseline, p.subpixel)
    if spec.grazing is not None:
        out = drop_grazing(out, theta, spec.grazing.max_angle_deg)
    if (p := spec.range) is not None:
        out = drop_out_of_range(out, p.min, math.inf if p.max is None else p.max)
    if spec.dark is not None:
        if color is None:
            raise ValueError("color: the dark model needs the depth sensor's colour image")
        out = drop_dark(out, color, spec.dark.threshold)
    return out.astype(np.float32)
