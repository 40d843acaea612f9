"""Lens distortion in images: render a wider pinhole image, resample it into the distorted one; and back.

A rasteriser draws straight lines straight, so a camera with OpenCV distortion coefficients cannot be
rendered directly. CONVENTIONS.md's recipe, in three steps:

1. :func:`render_intrinsics` -- a *pinhole* camera with the same centre, axes and focal lengths whose
   image covers the undistorted footprint of every pixel of the distorted image (the "wider K"; barrel
   distortion needs a larger image, pincushion a smaller one), plus a margin for interpolation. Its
   principal point is the distorted camera's shifted by whole pixels, so with no distortion the maps
   are exact integer shifts.
2. :func:`distortion_maps` -- the inverse rectification map: for every distorted pixel centre
   ``(u, v)``, the position in the pinhole render that sees the same ray,
   ``K_render undistort(K^-1 (u, v))`` (what ``cv2.initInverseRectificationMap(K, dist, I, K_render)``
   computes). We compute it with :func:`pipeline.geometry.distortion.undistort_normalized` (damped Newton,
   converged to ~1e-15) instead of calling OpenCV: OpenCV undistorts with a fixed-point iteration
   whose error is 5e-4 px at k1 = -0.1 but 0.5 px at k1 = -0.28 and 1.2 px for the TUM fr1 depth
   camera's coefficients (measured on 640x480, f = 525) -- too coarse for ground truth. The tests
   keep OpenCV's map as the oracle where it converges.
3. resample: ``cv2.remap`` bilinear for colour; depth is never blended across surfaces (a depth
   between two surfaces is a surface that does not exist). Plain nearest (``cv2.remap``
   INTER_NEAREST, also used for labels) takes the z of a ray up to half a render pixel away, an
   error of ``0.5 |grad z|`` per pixel: 5 mm median at 128x96 on a slanted floor. The default
   ``"planar"`` depth resampling removes it where the surface allows: inverse depth 1/z is affine
   in the pixel coordinates of a pinhole image on any plane (the perspective-correct
   interpolation of rasterisers), so where the render pixels around the sample are one planar
   surface (the second differences of 1/z along the rows and columns below ``1e-3`` of 1/z), z is
   interpolated bilinearly in 1/z -- exact on planes, second order on curved surfaces; everywhere
   else (edges, creases, holes) it is the nearest sample. z itself needs no conversion: the
   distorted camera has the same optical axis.

:func:`undistort_image` goes the other way for users: a distorted image to a pinhole image (forward
distortion of each output pixel's ray, exact, like ``cv2.initUndistortRectifyMap``);
:func:`distort_image` distorts any pinhole image of the camera's K (the inverse map of step 2).

Folds. The Brown-Conrady polynomial is one-to-one only inside some radius; beyond it the image folds
back over itself (two rays, one pixel) and no resampling can be right. :func:`check_distortion_folds`
rejects coefficients whose map is not monotonic over the image (CamloopError, ``field="distortion"``).

Pixels are OpenCV's: integer (u, v) at pixel centres (CONVENTIONS.md), the same as ``cv2.remap``'s
map coordinates.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.checks import MAX_PIXELS, check_intrinsics
from pipeline.errors import CamloopError
from pipeline.geometry.camera import (
    MAX_IMAGE_SIDE,
    Intrinsics,
    pixel_grid,
    project_points_cam,
    unproject,
)
from pipeline.geometry.distortion import distort_normalized

__all__ = [
    "LensResampler",
    "check_distortion_folds",
    "distort_pixels",
    "undistort_pixels",
    "render_intrinsics",
    "distortion_maps",
    "undistortion_maps",
    "remap",
    "remap_depth_planar",
    "undistort_image",
    "distort_image",
    "DEPTH_INTERPOLATION",
    "PLANAR_TOLERANCE",
    "DEFAULT_MARGIN_PX",
]

DEFAULT_MARGIN_PX = 2
"""Pixels of the pinhole render kept beyond the outermost sample (bilinear needs one neighbour)."""
_FOLD_SAMPLES = 64                 # samples per ray from the centre to a border pixel's preimage
_FD_STEP = 1e-6                    # central-difference step of the Jacobian (normalized units)


def _coeffs_text(intr: Intrinsics) -> str:
    return "[" + ", ".join(f"{c:.9g}" for c in intr.distortion) + "]"


def _border_pixels(width: int, height: int) -> np.ndarray:
    """Pixel centres on the image border, (B, 2) float64: every pixel of the four edges once."""
    u = np.arange(width, dtype=np.float64)
    v = np.arange(1, height - 1, dtype=np.float64)
    top = np.stack([u, np.zeros_like(u)], axis=1)
    bottom = np.stack([u, np.full_like(u, height - 1)], axis=1)
    left = np.stack([np.zeros_like(v), v], axis=1)
    right = np.stack([np.full_like(v, width - 1), v], axis=1)
    out = np.concatenate([top, bottom, left, right]) if height > 1 else top
    return out


# ----------------------------------------------------------------------------- folds

def check_distortion_folds(intrinsics: Intrinsics, samples_per_ray: int = _FOLD_SAMPLES) -> None:
    """Raise when the distortion map is not monotonic (one-to-one, orientation-preserving) over the image.

    Two tests, on the normalized plane (``(x, y) = (X / Z, Y / Z)``):

    1. every border pixel centre has an undistorted preimage on the model's inner branch
       (:func:`pipeline.geometry.distortion.undistort_normalized` is not NaN): otherwise the image reaches past
       the radius where the polynomial turns back;
    2. along the segment from the centre to each border pixel's preimage (``samples_per_ray``
       points), the Jacobian determinant of the distortion map stays > 0 (central differences).
       The undistorted footprint is star-shaped about the centre, so these segments sweep it; a
       sign change means two rays land on one pixel (the map folds) even when Newton found a
       preimage on an outer branch.

    Parameters
    ----------
    intrinsics : Intrinsics
        Nothing to check when it has no distortion.
    samples_per_ray : int
        Points per segment (>= 2).

    Raises
    ------
    CamloopError
        ``field="distortion"``, one line: where the map folds and the coefficients.
    """
    intr = check_intrinsics(intrinsics)
    if intr.distortion is None:
        return
    if isinstance(samples_per_ray, bool) or not isinstance(samples_per_ray, int) or samples_per_ray < 2:
        raise ValueError(f"samples_per_ray: must be an integer >= 2, got {samples_per_ray!r}")
    border = _border_pixels(intr.width, intr.height)
    xy_border = unproject(border, 1.0, intr)[:, :2]
    lost = ~np.isfinite(xy_border).all(axis=1)
    if lost.any():
        u, v = border[int(np.argmax(lost))]
        raise CamloopError(
            f"folds the image: pixel ({u:g}, {v:g}) has no undistorted ray (the distortion map turns back "
            f"before the image border, so it is not one-to-one there), got {_coeffs_text(intr)}",
            field="distortion")
    t = np.linspace(0.0, 1.0, samples_per_ray + 1)[1:]
    pts = (t[:, None, None] * xy_border[None, :, :]).reshape(-1, 2)
    h = _FD_STEP
    ex, ey = np.array([h, 0.0]), np.array([0.0, h])
    dx = (distort_normalized(pts + ex, intr.distortion) - distort_normalized(pts - ex, intr.distortion)) / (2 * h)
    dy = (distort_normalized(pts + ey, intr.distortion) - distort_normalized(pts - ey, intr.distortion)) / (2 * h)
    det = dx[:, 0] * dy[:, 1] - dx[:, 1] * dy[:, 0]
    folded = ~(det > 0.0)
    if folded.any():
        k = int(np.argmax(folded))
        ray, step = k % border.shape[0], k // border.shape[0]
        u, v = border[ray]
        r = float(np.hypot(*pts[k]))
        raise CamloopError(
            f"folds the image: the distortion map is not monotonic (its Jacobian changes sign at normalized "
            f"radius {r:.4g}, {t[step]:.0%} of the way to pixel ({u:g}, {v:g})), got {_coeffs_text(intr)}",
            field="distortion")


# ----------------------------------------------------------------------------- point maps

def distort_pixels(uv_pinhole: Any, intrinsics: Intrinsics) -> np.ndarray:
    """Where a pixel of the undistorted (pinhole) image lands in the distorted image.

    Parameters
    ----------
    uv_pinhole : (N, 2) float64
        Pixels of the pinhole camera with the same K (``intrinsics`` without distortion).
    intrinsics : Intrinsics

    Returns
    -------
    uv_distorted : (N, 2) float64
        ``K d(K^-1 uv)`` with ``d`` OpenCV's distortion (cv2.projectPoints' model).
    """
    intr = check_intrinsics(intrinsics)
    pinhole = Intrinsics(intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy, skew=intr.skew)
    rays = unproject(uv_pinhole, 1.0, pinhole)
    return project_points_cam(rays, intr)[0]


def undistort_pixels(uv_distorted: Any, intrinsics: Intrinsics) -> np.ndarray:
    """Inverse of :func:`distort_pixels`: the pinhole-image pixel of each distorted pixel.

    Returns
    -------
    uv_pinhole : (N, 2) float64
        NaN where the distortion has no inverse (past the fold).
    """
    intr = check_intrinsics(intrinsics)
    pinhole = Intrinsics(intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy, skew=intr.skew)
    rays = unproject(uv_distorted, 1.0, intr)
    return project_points_cam(rays, pinhole)[0]


# ----------------------------------------------------------------------------- maps

@functools.lru_cache(maxsize=4)
def _undistorted_rays(intr: Intrinsics) -> np.ndarray:
    """(H * W, 2) undistorted normalized coordinates of every pixel centre, row-major (read-only,
    cached: the render camera and the maps of one camera need them both)."""
    xy = np.ascontiguousarray(unproject(pixel_grid(intr.width, intr.height), 1.0, intr)[:, :2])
    xy.setflags(write=False)
    return xy


def render_intrinsics(intrinsics: Intrinsics, margin_px: int = DEFAULT_MARGIN_PX) -> Intrinsics:
    """The pinhole camera to render so that resampling fills every pixel of the distorted image.

    Same ``fx, fy`` (and centre and axes) as ``intrinsics``, no distortion, no skew;
    ``cx_r = cx + a``, ``cy_r = cy + b`` with whole-pixel offsets ``a, b`` chosen so that the
    undistorted position of every distorted pixel centre lies at least ``margin_px`` inside the
    render. Without distortion the result is the camera padded by ``margin_px`` on each side.

    Raises
    ------
    ValueError
        Skew (pyrender cannot render it).
    CamloopError
        ``field="distortion"``: a footprint the model folds over (NaN preimages), or one needing a
        render larger than 16384 pixels a side / 8192^2 pixels.
    """
    intr = check_intrinsics(intrinsics)
    if intr.skew != 0.0:
        raise ValueError(f"intrinsics.skew: a distorted image is resampled from a pyrender image, "
                         f"which has no skew, got {intr.skew}")
    if isinstance(margin_px, bool) or not isinstance(margin_px, int) or margin_px < 1:
        raise ValueError(f"margin_px: must be an integer >= 1, got {margin_px!r}")
    if intr.distortion is None:
        x_lo, x_hi = -intr.cx / intr.fx, (intr.width - 1 - intr.cx) / intr.fx
        y_lo, y_hi = -intr.cy / intr.fy, (intr.height - 1 - intr.cy) / intr.fy
    else:
        xy = _undistorted_rays(intr)
        if not np.isfinite(xy).all():
            raise CamloopError(f"folds the image: some pixels have no undistorted ray, got {_coeffs_text(intr)}",
                               field="distortion")
        x_lo, y_lo = xy.min(axis=0)
        x_hi, y_hi = xy.max(axis=0)
    # Pixel u_r = fx x + cx + a must satisfy margin <= u_r <= W_r - 1 - margin.
    a = math.ceil(margin_px - intr.fx * x_lo - intr.cx - 1e-9)
    b = math.ceil(margin_px - intr.fy * y_lo - intr.cy - 1e-9)
    width = math.ceil(intr.fx * x_hi + intr.cx + a - 1e-9) + margin_px + 1
    height = math.ceil(intr.fy * y_hi + intr.cy + b - 1e-9) + margin_px + 1
    if width > MAX_IMAGE_SIDE or height > MAX_IMAGE_SIDE or width * height > MAX_PIXELS:
        raise CamloopError(f"the undistorted footprint of the image needs a {width}x{height} pinhole render "
                           f"(at most {MAX_IMAGE_SIDE} a side, {MAX_PIXELS} pixels); the distortion is too strong "
                           f"for this field of view, got {_coeffs_text(intr)}", field="distortion")
    return Intrinsics(width, height, intr.fx, intr.fy, intr.cx + a, intr.cy + b)


def distortion_maps(intrinsics: Intrinsics, render: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Inverse rectification map: for each distorted pixel, where to sample the pinhole render.

    ``(map_x, map_y)[v, u] = K_render undistort(K^-1 (u, v))`` (the map of
    ``cv2.initInverseRectificationMap(K, dist, I, K_render, size)``, computed in float64 with
    camloop's converged undistortion).

    Parameters
    ----------
    intrinsics : Intrinsics
        The distorted camera (the output image).
    render : Intrinsics
        The pinhole render (no distortion, no skew), e.g. :func:`render_intrinsics`.

    Returns
    -------
    map_x, map_y : (H, W) float64
        Pixel coordinates in the render (integers at pixel centres); -1 where the distortion has no
        inverse (remap then writes 0).
    """
    intr = check_intrinsics(intrinsics)
    render = check_intrinsics(render, "render")
    if render.distortion is not None or render.skew != 0.0:
        raise ValueError("render: must be a pinhole camera (no distortion, no skew)")
    xy = _undistorted_rays(intr)
    map_x = (render.fx * xy[:, 0] + render.cx).reshape(intr.height, intr.width)
    map_y = (render.fy * xy[:, 1] + render.cy).reshape(intr.height, intr.width)
    bad = ~(np.isfinite(map_x) & np.isfinite(map_y))
    map_x[bad] = -1.0
    map_y[bad] = -1.0
    return map_x, map_y


def undistortion_maps(intrinsics: Intrinsics, new_intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Rectification map: for each pixel of a pinhole image, where to sample the distorted image.

    ``(map_x, map_y)[v, u] = K d(K_new^-1 (u, v))`` -- forward distortion, exact (the map of
    ``cv2.initUndistortRectifyMap(K, dist, I, K_new, size)``).

    Parameters
    ----------
    intrinsics : Intrinsics
        The distorted camera (the input image).
    new_intrinsics : Intrinsics
        The pinhole camera of the output (no distortion).

    Returns
    -------
    map_x, map_y : (H_new, W_new) float64
        Pixel coordinates in the distorted image; -1 for rays behind the camera.
    """
    intr = check_intrinsics(intrinsics)
    new = check_intrinsics(new_intrinsics, "new_intrinsics")
    if new.distortion is not None:
        raise ValueError("new_intrinsics: must be a pinhole camera (no distortion)")
    rays = unproject(pixel_grid(new.width, new.height), 1.0, new)
    uv = project_points_cam(rays, intr)[0]
    uv[~np.isfinite(uv).all(axis=1)] = -1.0
    return uv[:, 0].reshape(new.height, new.width), uv[:, 1].reshape(new.height, new.width)


_INTERPOLATION = ("linear", "nearest")
DEPTH_INTERPOLATION = ("planar", "nearest")
"""Depth resampling modes of :meth:`LensResampler.depth` (the module docstring, step 3)."""
PLANAR_TOLERANCE = 0.5
"""Largest change of slope of 1/z between neighbouring pixel pairs, relative to the slope, for the
surface around a sample to count as smooth (a jump between surfaces changes it by about 1)."""
_PLANAR_FLOOR = 1e-4               # ... plus this fraction of 1/z (the 24-bit depth buffer's noise)


def remap_depth_planar(depth: Any, map_x: np.ndarray, map_y: np.ndarray,
                       tolerance: float = PLANAR_TOLERANCE) -> np.ndarray:
    """Resample a depth image: bilinear in 1/z where the surface is planar around the sample, else nearest.

    Parameters
    ----------
    depth : (H_s, W_s) float
        z in metres, 0 = no surface.
    map_x, map_y : (H, W) float
        Source positions (integers at pixel centres).
    tolerance : float
        Planarity test: the sample's 2x2 cell must have depth, and the second differences of
        ``w = 1/z`` along its rows (columns x0 - 1 .. x0 + 2) and columns (rows y0 - 1 .. y0 + 2)
        must be below ``tolerance * w``; a triple reaching a pixel without depth is not tested
        (the surface's own border), but each row and column of the cell needs one tested triple.

    Returns
    -------
    (H, W) float32
        0 where the nearest sample has no surface or falls outside the source.
    """
    src = np.asarray(depth, dtype=np.float64)
    if src.ndim != 2 or src.shape[0] < 1 or src.shape[1] < 1:
        raise ValueError(f"depth: must be (H, W), got shape {src.shape}")
    mx = np.asarray(map_x, dtype=np.float64)
    my = np.asarray(map_y, dtype=np.float64)
    h, w = src.shape
    nearest = remap(src, mx, my, "nearest")
    with np.errstate(divide="ignore"):
        inv = np.where(np.isfinite(src) & (src > 0), 1.0 / src, 0.0)
    x0 = np.floor(mx).astype(np.int64)
    y0 = np.floor(my).astype(np.int64)
    inside = (x0 >= 1) & (x0 + 2 < w) & (y0 >= 1) & (y0 + 2 < h)
    xi, yi = np.where(inside, x0, 1), np.where(inside, y0, 1)

    def at(dy: int, dx: int) -> np.ndarray:
        return inv[yi + dy, xi + dx]

    c00, c01, c10, c11 = at(0, 0), at(0, 1), at(1, 0), at(1, 1)
    ok = inside & (c00 > 0) & (c01 > 0) & (c10 > 0) & (c11 > 0)
    floor = _PLANAR_FLOOR * np.minimum(np.minimum(c00, c01), np.minimum(c10, c11))
    # Two triples per row (y0, y0 + 1) and per column (x0, x0 + 1) of the cell. A triple with a hole
    # cannot be tested (the cell's border with nothing); each line needs at least one tested
    # triple, and every tested triple must be flat.
    lines = (((at(0, -1), c00, c01), (c00, c01, at(0, 2))), ((at(1, -1), c10, c11), (c10, c11, at(1, 2))),
             ((at(-1, 0), c00, c10), (c00, c10, at(2, 0))), ((at(-1, 1), c01, c11), (c01, c11, at(2, 1))))
    for line in lines:
        tested = np.zeros(ok.shape, dtype=bool)
        for a, b, c in line:
            available = (a > 0) & (c > 0)
            slope = np.maximum(np.abs(a - b), np.abs(b - c))
            ok &= ~available | (np.abs(a - 2.0 * b + c) <= tolerance * slope + floor)
            tested |= available
        ok &= tested
    fx, fy = mx - x0, my - y0
    w_lin = (c00 * (1 - fx) + c01 * fx) * (1 - fy) + (c10 * (1 - fx) + c11 * fx) * fy
    w_edge = _one_sided_extrapolation(inv, mx, my, tolerance)
    with np.errstate(divide="ignore"):
        out = np.where(ok, 1.0 / np.where(ok, w_lin, 1.0), np.where(w_edge > 0, 1.0 / w_edge, nearest))
    return out.astype(np.float32)


def _one_sided_extrapolation(inv: np.ndarray, mx: np.ndarray, my: np.ndarray, tolerance: float) -> np.ndarray:
    """1/z at (mx, my) from the nearest pixel c and the slope of 1/z on its own side of an edge.

    Along each axis, the slope is the difference to the neighbour towards the sample if that side
    is straight (c, c +- 1, c +- 2 on one plane: flat second difference), else to the other side
    if that one is, else 0. Exact on c's plane; 0 where c has no surface (the caller keeps nearest).
    """
    h, w = inv.shape
    cx = np.clip(np.rint(mx), 0, w - 1).astype(np.int64)
    cy = np.clip(np.rint(my), 0, h - 1).astype(np.int64)
    wc = inv[cy, cx]
    floor = _PLANAR_FLOOR * wc
    total = wc.copy()
    for offset, axis in ((mx - cx, 1), (my - cy, 0)):
        m2, m1, p1, p2 = (_neighbour(inv, cy, cx, axis, k) for k in (-2, -1, 1, 2))
        fwd, bwd = p1 - wc, wc - m1
        straight_f = (p1 > 0) & (p2 > 0) & (
            np.abs(p2 - 2 * p1 + wc) <= tolerance * np.maximum(np.abs(fwd), np.abs(p2 - p1)) + floor)
        straight_b = (m1 > 0) & (m2 > 0) & (
            np.abs(wc - 2 * m1 + m2) <= tolerance * np.maximum(np.abs(bwd), np.abs(m1 - m2)) + floor)
        toward_f = offset >= 0
        slope = np.where(toward_f, np.where(straight_f, fwd, np.where(straight_b, bwd, 0.0)),
                         np.where(straight_b, bwd, np.where(straight_f, fwd, 0.0)))
        total += slope * offset
    return np.where((wc > 0) & (total > 0), total, 0.0)


def _neighbour(inv: np.ndarray, row: np.ndarray, col: np.ndarray, axis: int, k: int) -> np.ndarray:
    """``inv`` at (row, col) moved ``k`` pixels along ``axis`` (1: columns, 0: rows); 0 outside the image."""
    idx = (col if axis == 1 else row) + k
    size = inv.shape[axis]
    inside = (idx >= 0) & (idx < size)
    idx = np.clip(idx, 0, size - 1)
    return np.where(inside, inv[row, idx] if axis == 1 else inv[idx, col], 0.0)


def remap(image: Any, map_x: np.ndarray, map_y: np.ndarray, interpolation: str = "linear") -> np.ndarray:
    """``cv2.remap`` with camloop's conventions: samples outside the source are 0.

    Parameters
    ----------
    image : (H_s, W_s) or (H_s, W_s, C) array (uint8, uint16, float32, float64)
    map_x, map_y : (H, W) float
        Source pixel coordinates (integers at pixel centres, OpenCV's convention).
    interpolation : {"linear", "nearest"}
        Bilinear (OpenCV samples at 1/32 pixel) or nearest (the value of one source pixel: depth,
        labels).

    Returns
    -------
    (H, W) or (H, W, C) array of the image's dtype.
    """
    import cv2

    if interpolation not in _INTERPOLATION:
        raise ValueError(f"interpolation: must be 'linear' or 'nearest', got {interpolation!r}")
    src = np.asarray(image)
    if src.ndim not in (2, 3) or src.shape[0] == 0 or src.shape[1] == 0:
        raise ValueError(f"image: must be (H, W) or (H, W, C), got shape {src.shape}")
    if src.dtype == np.float64 and interpolation == "nearest":
        # cv2.remap handles float64 only through bilinear paths in some builds: index directly.
        ix = np.rint(np.asarray(map_x, dtype=np.float64)).astype(np.int64)
        iy = np.rint(np.asarray(map_y, dtype=np.float64)).astype(np.int64)
        inside = (ix >= 0) & (ix < src.shape[1]) & (iy >= 0) & (iy < src.shape[0])
        out = np.zeros(ix.shape + src.shape[2:], dtype=src.dtype)
        out[inside] = src[iy[inside], ix[inside]]
        return out
    mode = cv2.INTER_LINEAR if interpolation == "linear" else cv2.INTER_NEAREST
    out = cv2.remap(np.ascontiguousarray(src), np.asarray(map_x, dtype=np.float32),
                    np.asarray(map_y, dtype=np.float32), mode, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    if src.ndim == 3 and out.ndim == 2:          # OpenCV drops a single channel axis
        out = out[:, :, None]
    return out


# ----------------------------------------------------------------------------- the resampler

@dataclass(frozen=True, eq=False)
class LensResampler:
    """Turns pinhole renders into the images of a distorted camera (maps computed once).

    Attributes
    ----------
    intrinsics : Intrinsics
        The distorted camera (output images are its ``height x width``).
    render : Intrinsics
        The pinhole camera to render (:func:`render_intrinsics`).
    map_x, map_y : (H, W) float64
        :func:`distortion_maps`.

    Examples
    --------
    >>> lens = LensResampler.for_camera(intr)                              # doctest: +SKIP
    >>> with Renderer(scene, lens.render) as r:                            # doctest: +SKIP
    ...     frame = r.render(T_world_cam)
    ...     color, depth = lens.color(frame.color), lens.depth(frame.depth)
    """

    intrinsics: Intrinsics
    render: Intrinsics
    map_x: np.ndarray
    map_y: np.ndarray

    @classmethod
    def for_camera(cls, intrinsics: Intrinsics, margin_px: int = DEFAULT_MARGIN_PX) -> LensResampler:
        """Render camera and maps for ``intrinsics`` (checked for folds first)."""
        intr = check_intrinsics(intrinsics)
        check_distortion_folds(intr)
        render = render_intrinsics(intr, margin_px)
        map_x, map_y = distortion_maps(intr, render)
        return cls(intr, render, map_x, map_y)

    def _check(self, image: Any, name: str) -> np.ndarray:
        arr = np.asarray(image)
        if arr.shape[:2] != (self.render.height, self.render.width):
            raise ValueError(f"{name}: must be the render's {self.render.height}x{self.render.width} "
                             f"(rows x columns), got shape {arr.shape}")
        return arr

    def color(self, image: Any) -> np.ndarray:
        """(H_r, W_r, C) render -> (H, W, C) distorted image, bilinear (same dtype)."""
        return remap(self._check(image, "image"), self.map_x, self.map_y, "linear")

    def depth(self, depth: Any, interpolation: str = "planar") -> np.ndarray:
        """(H_r, W_r) z in metres -> (H, W) float32, never blended across surfaces (0 = no surface).

        ``"planar"`` (default): bilinear in 1/z where the render is one plane around the sample,
        nearest elsewhere (:func:`remap_depth_planar`); ``"nearest"``: the nearest render pixel.
        """
        if interpolation not in DEPTH_INTERPOLATION:
            raise ValueError(f"interpolation: must be one of {', '.join(DEPTH_INTERPOLATION)}, got {interpolation!r}")
        src = self._check(depth, "depth")
        if interpolation == "nearest":
            return remap(np.asarray(src, dtype=np.float32), self.map_x, self.map_y, "nearest")
        return remap_depth_planar(src, self.map_x, self.map_y)

    def labels(self, labels: Any) -> np.ndarray:
        """Instance masks and other labels: nearest."""
        return remap(self._check(labels, "labels"), self.map_x, self.map_y, "nearest")


def undistort_image(image: Any, intrinsics: Intrinsics, new_intrinsics: Intrinsics | None = None,
                    interpolation: str = "linear") -> tuple[np.ndarray, Intrinsics]:
    """Undistort an image of a distorted camera into a pinhole image (for users of a sequence).

    Parameters
    ----------
    image : (H, W) or (H, W, C) array
        An image of the camera ``intrinsics`` (e.g. a distorted sequence's rgb or depth).
    intrinsics : Intrinsics
        The distorted camera.
    new_intrinsics : Intrinsics, optional
        The pinhole output camera; default the same K and size without distortion.
    interpolation : {"linear", "nearest"}
        Use "nearest" for depth (z is unchanged by undistortion: same optical axis).

    Returns
    -------
    image_pinhole : (H_new, W_new[, C]) array
        0 where the output ray falls outside the input image.
    new_intrinsics : Intrinsics
    """
    intr = check_intrinsics(intrinsics)
    if new_intrinsics is None:
        new_intrinsics = Intrinsics(intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy, skew=intr.skew)
    arr = np.asarray(image)
    if arr.shape[:2] != (intr.height, intr.width):
        raise ValueError(f"image: must be {intr.height}x{intr.width} (rows x columns) like intrinsics, "
                         f"got shape {arr.shape}")
    map_x, map_y = undistortion_maps(intr, new_intrinsics)
    return remap(arr, map_x, map_y, interpolation), new_intrinsics


def distort_image(image: Any, intrinsics: Intrinsics, interpolation: str = "linear") -> np.ndarray:
    """What the distorted camera sees, from an image of its pinhole twin (same K and size, no distortion).

    Each output pixel ``(u, v)`` samples the input at ``K undistort(K^-1 (u, v))`` (the inverse
    rectification map of step 2, what ``cv2.initInverseRectificationMap(K, dist, I, K)`` computes,
    in float64 with camloop's converged undistortion); the inverse of :func:`undistort_image`.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array (uint8, uint16, float32, float64)
        An image of the pinhole camera with ``intrinsics``' K and size.
    intrinsics : Intrinsics
        The distorted camera.
    interpolation : {"linear", "nearest"}
        "nearest" for depth or labels.

    Returns
    -------
    image_distorted : (H, W[, C]) array of the image's dtype
        0 where the distorted pixel's ray falls outside the input image or past the lens fold.
    """
    intr = check_intrinsics(intrinsics)
    arr = np.asarray(image)
    if arr.shape[:2] != (intr.height, intr.width):
        raise ValueError(f"image: must be {intr.height}x{intr.width} (rows x columns) like intrinsics, "
                         f"got shape {arr.shape}")
    uv = undistort_pixels(pixel_grid(intr.width, intr.height), intr)
    uv[~np.isfinite(uv).all(axis=1)] = -1.0
    return remap(arr, uv[:, 0].reshape(intr.height, intr.width), uv[:, 1].reshape(intr.height, intr.width),
                 interpolation)
