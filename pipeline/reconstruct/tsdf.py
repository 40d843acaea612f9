"""TSDF fusion (KinectFusion, Newcombe et al. 2011; Curless & Levoy 1996) and surface extraction.

The volume
    A truncated signed distance field on the voxel lattice of :mod:`.voxels` (voxel ``i`` is sampled at
    its centre ``(i + 0.5) h``), stored in blocks of ``B^3`` voxels. A *dense* volume is every block of a
    box; a *sparse* one only the blocks within the truncation band of the observed points (the
    "voxel hashing" layout of Niessner et al. 2013, here a sorted key array), so memory grows with the
    surface area instead of the volume.
Integration (per frame, per voxel, projective)
    The voxel centre ``p`` in the camera frame, ``P = T_cam_world p``, projects (pinhole + OpenCV
    distortion) to pixel ``(u, v)`` with measured depth ``d``. The signed distance along the ray is
    ``sdf = (d - P_z) * ||(x, y, 1)||`` (positive in front of the surface, ``(x, y) = P_xy / P_z``).
    Voxels with ``sdf < -truncation`` (hidden behind the surface) are left alone; the others get
    ``tsdf = min(1, sdf / truncation)`` folded into the running weighted average
    ``F <- (W F + w tsdf) / (W + w)``, ``W <- min(W + w, max_weight)``. Colour is averaged the same way
    (each sample weighing 1),
    with its own weight, only inside the band ``|sdf| < truncation`` (so an occluder's colour does not
    bleed onto the surface behind it). The depth ``d`` is interpolated bilinearly, in inverse depth
    (1/z is affine in (u, v) over a plane, so planes come out exact), between the four nearest pixels
    when all four are valid and within half a truncation of one another (a smooth surface); otherwise
    the nearest pixel's depth is used (edges, holes).
Incidence weights
    An interpolated sample weighs ``w = min(1 / cos a, 2)``, ``a`` the angle between its ray and the
    surface normal of its 2x2 patch (exact on planes from the inverse-depth gradient); a nearest-pixel
    one weighs 1. Why: a depth error e along z moves a view's zero crossing by ``e cos a`` along the
    normal, and the projective distance of a view is stretched by ``1 / cos a``, so each view's share of
    the fused crossing is ``w / cos a``; for depth errors independent of the angle (the 1/5000 m steps
    of the PNGs, which on a face seen head-on are the same for a whole patch and never average out)
    the least-variance choice is ``w = 1 / cos a``. Capped at 2: heavier grazing samples also weigh
    up the ones seen from behind beside a silhouette (fins; tests/test_tsdf_bias.py). On the bunny
    benchmarks (benchmarks/bench_reconstruct_bias.py) it cuts the unsigned median by 20-25 %; planes
    stay exact (every view's zero crossing is on the plane, whatever its weight).
Free rays
    With ``empty_is_free`` a pixel of depth 0 (a renderer's "nothing hit") is a free ray; without it
    (a real sensor's "no reading") it says nothing. Without that evidence, voxels just outside a
    silhouette are only ever seen from behind the object and grow thin fins there. A free ray proves
    its voxels empty but not how far they are from a surface: next to a silhouette one may lie a
    fraction of a voxel from it. So it is not averaged in as a sample (as "+1" it pulled the surfaces
    in by ~0.02-0.04 voxel on close-range scans, tests/test_tsdf_bias.py); it gives a lower bound on
    the voxel's distance: ``r Z / (f sqrt(1 + x^2 + y^2))``, ``r`` the pixels from the voxel's
    projection to the nearest non-empty pixel less half a pixel (an exact distance transform of the
    frame, bilinear; the silhouette lies 0-1 pixel beyond that pixel, 0.5 on average, so the bound is
    overstated for half the silhouettes: on the orbit benchmark that pulls the surface in by ~0.014
    voxel, while 0.6-1 pixel, which would not, leaves fins of 0.8-1 voxel beside a box's edges in
    tests/test_reconstruct.py), i.e. the distance to the nearest ray that
    may hold a surface, and nothing at all where ``r <= 0``. The volume keeps the largest bound over
    frames (uint8, steps of 1/254 of the truncation, rounded down) and extraction uses
    ``max(tsdf, bound)``: where the depth samples already agree with the bound nothing changes, where
    they do not (a fin of "behind the surface" samples outside a silhouette) the bound wins, and a
    voxel only free rays saw is positive.
Extraction
    :mod:`.extract`: marching cubes slab by slab over the observed cells, trilinear vertex colours.

Why numba: each frame touches every voxel of the volume (16.8 M at 256^3, 134 M at 512^3) with a
projection, a depth lookup and a read-modify-write. Vectorised numpy needs a dozen full-slab
temporaries per step and is more than an order of magnitude slower even without colour and with the
nearest pixel; the compiled loop, parallel over blocks, does it in one pass without temporaries and
skips whole blocks that see no surface or lie hidden behind it, which makes it faster than Open3D's
``UniformTSDFVolume`` on the same frames (benchmarks/bench_tsdf.py measures all three).
"""
from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

import cv2
import numba
import numpy as np
import trimesh
from numpy.typing import ArrayLike

from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.conventions import pixel_rays

from .voxels import check_voxel_size, pack_keys, unpack_keys

__all__ = ["TSDFVolume", "blocks_near_points", "tsdf_bytes_per_voxel", "DEFAULT_TRUNCATION_VOXELS"]

DEFAULT_TRUNCATION_VOXELS = 4.0
"""Default truncation distance in voxels (KinectFusion-style fusions use 3-5)."""

DEFAULT_BLOCK_SIZE = 8
# Stand-in for infinity inside the kernels: fastmath lets LLVM assume no infinities ever occur.
_FAR = 1e30
# Weights are uint16 fixed point, _WEIGHT_UNIT per head-on sample: up to 65535 / 8 = 8191 such samples,
# beyond that a voxel keeps a moving average.
_WEIGHT_UNIT = 8
_MAX_WEIGHT = 65535.0 / _WEIGHT_UNIT
# Incidence weight 1 / cos(angle between the ray and the surface normal), capped (see the module
# docstring); where the normal is unknown (nearest-pixel depth) a sample weighs 1.
_MAX_INCIDENCE_WEIGHT = 2.0
# A silhouette lies between its last non-empty pixel centre and the next one, half a pixel out on
# average: the bound counts from there (a full pixel would be strict, but leaves fins along edges).
_FREE_MARGIN_PX = 0.5
_FREE_STEPS = 254  # free-space bound codes: 0 = no free ray, 1 + floor(bound * 254) for a bound in [0, 1]


def tsdf_bytes_per_voxel(color: bool, free: bool = False) -> int:
    """Bytes per allocated voxel: tsdf float32 + weight uint16, RGB uint8 + colour weight uint16 with
    colour, and the uint8 free-space bound with ``free`` (empty pixels are free rays)."""
    return 6 + (5 if color else 0) + (1 if free else 0)


@lru_cache(maxsize=8)
def _normalized_bounds(intrinsics: Intrinsics) -> np.ndarray:
    """(xlo, xhi, ylo, yhi) of the undistorted normalized coordinates the image covers (+ half a pixel).

    Voxels projecting outside are skipped before distortion is applied, which also keeps them off the
    far branch where the radial polynomial folds back into the image.
    """
    rays = pixel_rays(intrinsics)
    margin_x = 0.5 / intrinsics.fx
    margin_y = 0.5 / intrinsics.fy
    return np.array([np.nanmin(rays[:, 0]) - margin_x, np.nanmax(rays[:, 0]) + margin_x,
                     np.nanmin(rays[:, 1]) - margin_y, np.nanmax(rays[:, 1]) + margin_y])


_TILE = 8  # pixels per side of the depth tiles used for block culling


def _depth_tiles(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per 8x8 tile of a :func:`_lookup_images` z image: max valid depth (0 if none), any empty pixel."""
    H, W = z.shape
    th, tw = -(-H // _TILE), -(-W // _TILE)
    padded = np.full((th * _TILE, tw * _TILE), -1.0, np.float32)
    padded[:H, :W] = z
    tiles = padded.reshape(th, _TILE, tw, _TILE)
    return np.maximum(tiles.max(axis=(1, 3)), 0.0), (tiles == 0.0).any(axis=(1, 3))


def _lookup_images(depth: np.ndarray, min_depth: float, max_depth: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame lookup images: z and 1/z where z is valid, 0 where z == 0 (no surface), -1 elsewhere."""
    valid = (depth > min_depth) & (depth <= max_depth)
    code = np.where(depth == 0, np.float32(0), np.float32(-1))
    z = np.where(valid, depth, code)
    inv = code.copy()
    np.divide(np.float32(1), depth, out=inv, where=valid)
    return z, inv


def _free_distance(depth: np.ndarray) -> np.ndarray:
    """(H, W) float32: pixels from each pixel centre to the nearest non-empty pixel's (0 on those).

    Exact Euclidean distance transform (OpenCV's precise mask); every pixel that is not 0 (a surface,
    or a reading outside the depth range) counts as possibly near a surface.
    """
    empty = (depth == 0).astype(np.uint8)
    if not empty.any():
        return np.zeros(depth.shape, np.float32)
    if empty.all():
        return np.full(depth.shape, np.float32(1e9))
    return cv2.distanceTransform(empty, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


@numba.njit(cache=True, fastmath=True, inline="always")
def _distort_point(x, y, k1, k2, p1, p2, k3, k4, k5, k6):
    """OpenCV's distortion (Brown-Conrady: rational radial + tangential) of one normalized point.

    The kernel twin of :func:`pipeline.geometry.distortion.distort_normalized` (the tests hold them
    together); zero coefficients pad the 4- and 5-coefficient models. Returns ``(xd, yd)``.
    """
    r2 = x * x + y * y
    g = (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1.0 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    xd = x * g + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * g + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return xd, yd


@numba.njit(cache=True, fastmath=True, inline="always")
def _hidden_by_tiles(X, Y, Z, radius, cam, tile_max, tile_empty, trunc, empty_is_free):
    """True when every pixel a block can project to has no surface, or one more than ``trunc`` in front.

    The block is the sphere of ``radius`` around ``(X, Y, Z)`` (camera frame, ``Z > radius``, pinhole
    ``cam = (fx, fy, cx, cy, skew)``); its pixels are a conservative box (+1 pixel for the bilinear
    neighbours), read through the per-tile depth maxima of :func:`_depth_tiles`.
    """
    fx, fy, cx, cy, skew = cam[0], cam[1], cam[2], cam[3], cam[4]
    zn, zf = Z - radius, Z + radius
    bx0 = (X - radius) / (zn if X - radius < 0.0 else zf)
    bx1 = (X + radius) / (zn if X + radius > 0.0 else zf)
    by0 = (Y - radius) / (zn if Y - radius < 0.0 else zf)
    by1 = (Y + radius) / (zn if Y + radius > 0.0 else zf)
    u0 = fx * bx0 + min(skew * by0, skew * by1) + cx - 1.5
    u1 = fx * bx1 + max(skew * by0, skew * by1) + cx + 1.5
    v0 = fy * by0 + cy - 1.5
    v1 = fy * by1 + cy + 1.5
    tu0 = max(0, int(math.floor(u0)) // _TILE)
    tu1 = min(tile_max.shape[1] - 1, int(math.floor(u1)) // _TILE)
    tv0 = max(0, int(math.floor(v0)) // _TILE)
    tv1 = min(tile_max.shape[0] - 1, int(math.floor(v1)) // _TILE)
    dmax = 0.0
    empty = False
    for a in range(tv0, tv1 + 1):
        for b in range(tu0, tu1 + 1):
            dmax = max(dmax, tile_max[a, b])
            empty = empty or tile_empty[a, b]
    # nothing there, or all of it hidden behind the surface
    return not (empty and empty_is_free) and (dmax <= 0.0 or zn > dmax + trunc)


@numba.njit(cache=True, fastmath=True, inline="always")
def _smooth_inverse_depth(inv_depth, u, v, interp_gap):
    """Bilinear inverse depth at pixel position (u, v) where its 2x2 patch is smooth, else 0.

    Smooth: all four pixels valid (``inv_depth > 0``) and their depths within ``interp_gap``.
    """
    height, width = inv_depth.shape
    u0 = int(math.floor(u))
    v0 = int(math.floor(v))
    if u0 < 0 or v0 < 0 or u0 + 1 >= width or v0 + 1 >= height:
        return 0.0
    q00 = inv_depth[v0, u0]
    q01 = inv_depth[v0, u0 + 1]
    q10 = inv_depth[v0 + 1, u0]
    q11 = inv_depth[v0 + 1, u0 + 1]
    qlo = min(min(q00, q01), min(q10, q11))
    qhi = max(max(q00, q01), max(q10, q11))
    # depth spread 1/qlo - 1/qhi < gap, without dividing
    if not (qlo > 0.0 and qhi - qlo < interp_gap * qlo * qhi):
        return 0.0
    fu = u - u0
    fv = v - v0
    return (q00 * (1.0 - fu) + q01 * fu) * (1.0 - fv) + (q10 * (1.0 - fu) + q11 * fu) * fv


@numba.njit(cache=True, fastmath=True, inline="always")
def _incidence_cos(inv_depth, u, v, x, y, fx, fy, q):
    """|cos| of the angle between the ray (x, y, 1) and the surface normal of a smooth 2x2 patch.

    Over a plane n . P = c, 1/z = n . (x, y, 1) / c is affine in (x, y): its gradient (q_x, q_y) and
    value q give n ~ (q_x, q_y, q - x q_x - y q_y), and n . (x, y, 1) = q (exact on planes).
    """
    u0 = int(math.floor(u))
    v0 = int(math.floor(v))
    q00 = inv_depth[v0, u0]
    q01 = inv_depth[v0, u0 + 1]
    q10 = inv_depth[v0 + 1, u0]
    q11 = inv_depth[v0 + 1, u0 + 1]
    qx = 0.5 * (q01 - q00 + q11 - q10) * fx
    qy = 0.5 * (q10 - q00 + q11 - q01) * fy
    nz = q - x * qx - y * qy
    return q / math.sqrt((qx * qx + qy * qy + nz * nz) * (1.0 + x * x + y * y))


@numba.njit(cache=True, fastmath=True, inline="always")
def _bilinear_clamped(image, u, v):
    """Bilinear value of ``image`` at pixel position (u, v), clamped to the image."""
    height, width = image.shape
    u = min(max(u, 0.0), width - 1.0)
    v = min(max(v, 0.0), height - 1.0)
    u0 = min(int(u), width - 2) if width > 1 else 0
    v0 = min(int(v), height - 2) if height > 1 else 0
    u1 = min(u0 + 1, width - 1)
    v1 = min(v0 + 1, height - 1)
    fu = u - u0
    fv = v - v0
    top = image[v0, u0] * (1.0 - fu) + image[v0, u1] * fu
    bottom = image[v1, u0] * (1.0 - fu) + image[v1, u1] * fu
    return top * (1.0 - fv) + bottom * fv


@numba.njit(parallel=True, cache=True, fastmath=True, nogil=True)
def _integrate(tsdf, weight, color, color_weight, free, blocks, h, R, t, cam, dist, has_dist, bounds,
               depth, inv_depth, tile_max, tile_empty, rgb, use_rgb, trunc, zfar, max_weight, interp_gap,
               empty_is_free, free_px, free_scale, free_margin, max_incidence_weight, max_color_weight):
    """One frame into every block (parallel over blocks); R, t are T_cam_world's rotation/translation.

    ``depth, inv_depth`` are :func:`_lookup_images` of the frame; inverse depth is what gets interpolated
    (over a plane 1/z is affine in (u, v), so bilinear interpolation of 1/z is exact there).
    ``tile_max, tile_empty`` (:func:`_depth_tiles`) let a whole block be skipped when every pixel it can
    project to has no surface, or a surface more than the truncation in front of it (pinhole only).
    """
    n_blocks = blocks.shape[0]
    B = tsdf.shape[1]
    height, width = inv_depth.shape
    fx, fy, cx, cy, skew = cam[0], cam[1], cam[2], cam[3], cam[4]
    k1, k2, p1, p2, k3, k4, k5, k6 = dist[0], dist[1], dist[2], dist[3], dist[4], dist[5], dist[6], dist[7]
    xlo, xhi, ylo, yhi = bounds[0], bounds[1], bounds[2], bounds[3]
    radius = 0.5 * math.sqrt(3.0) * B * h
    inv_trunc = 1.0 / trunc
    # Interpolated depth lies within the 2x2 spread (< interp_gap) of the nearest pixel's depth, so
    # beyond this margin the nearest pixel already decides "free" (tsdf = 1) or "hidden" (skip).
    band = trunc + interp_gap
    # Frustum side planes through the camera centre: x = xhi z etc., as unit normals for the sphere test.
    nxh = 1.0 / math.sqrt(1.0 + xhi * xhi)
    nxl = 1.0 / math.sqrt(1.0 + xlo * xlo)
    nyh = 1.0 / math.sqrt(1.0 + yhi * yhi)
    nyl = 1.0 / math.sqrt(1.0 + ylo * ylo)
    sx, sy, sz = h * R[0, 2], h * R[1, 2], h * R[2, 2]  # one voxel step along world z, camera frame
    for m in numba.prange(n_blocks):
        # Block culling: its bounding sphere behind the camera, beyond the farthest depth, or outside.
        bxw = (blocks[m, 0] * B + 0.5 * B) * h
        byw = (blocks[m, 1] * B + 0.5 * B) * h
        bzw = (blocks[m, 2] * B + 0.5 * B) * h
        X = R[0, 0] * bxw + R[0, 1] * byw + R[0, 2] * bzw + t[0]
        Y = R[1, 0] * bxw + R[1, 1] * byw + R[1, 2] * bzw + t[1]
        Z = R[2, 0] * bxw + R[2, 1] * byw + R[2, 2] * bzw + t[2]
        if Z + radius <= 0.0 or (Z - radius > zfar + trunc and not empty_is_free):
            continue
        if (X - xhi * Z) * nxh > radius or (xlo * Z - X) * nxl > radius:
            continue
        if (Y - yhi * Z) * nyh > radius or (ylo * Z - Y) * nyl > radius:
            continue
        if not has_dist and Z - radius > 1e-6 and _hidden_by_tiles(X, Y, Z, radius, cam, tile_max, tile_empty,
                                                                   trunc, empty_is_free):
            continue
        for i in range(B):
            wx = (blocks[m, 0] * B + i + 0.5) * h
            for j in range(B):
                wy = (blocks[m, 1] * B + j + 0.5) * h
                wz0 = (blocks[m, 2] * B + 0.5) * h
                X0 = R[0, 0] * wx + R[0, 1] * wy + R[0, 2] * wz0 + t[0]
                Y0 = R[1, 0] * wx + R[1, 1] * wy + R[1, 2] * wz0 + t[1]
                Z0 = R[2, 0] * wx + R[2, 1] * wy + R[2, 2] * wz0 + t[2]
                for k in range(B):
                    Zc = Z0 + k * sz
                    if Zc <= 1e-9:
                        continue
                    inv_z = 1.0 / Zc
                    x = (X0 + k * sx) * inv_z
                    y = (Y0 + k * sy) * inv_z
                    if x < xlo or x > xhi or y < ylo or y > yhi:
                        continue
                    xd = x
                    yd = y
                    if has_dist:
                        xd, yd = _distort_point(x, y, k1, k2, p1, p2, k3, k4, k5, k6)
                    u = fx * xd + skew * yd + cx
                    v = fy * yd + cy
                    if u < -0.5 or v < -0.5:
                        continue
                    iu = int(u + 0.5)  # truncation = floor here (non-negative)
                    iv = int(v + 0.5)
                    if iu >= width or iv >= height:
                        continue
                    d = depth[iv, iu]
                    if d == 0.0 and empty_is_free:
                        # A free ray: the voxel is at least as far from any surface as from the rays of
                        # the nearest non-empty pixel. Kept as a bound (max over frames), never averaged
                        # in as a sample: an average with "+1" would pull surfaces in at silhouettes.
                        r = _bilinear_clamped(free_px, u, v) - free_margin
                        if r > 0.0:  # nearer, the surface may reach the voxel: no bound at all
                            # r pixels at depth Zc, perpendicular to this ray (cos of its angle to the axis)
                            bound = min(1.0, r * Zc * free_scale / math.sqrt(1.0 + x * x + y * y))
                            code = np.uint8(1 + int(bound * _FREE_STEPS))
                            if code > free[m, i, j, k]:
                                free[m, i, j, k] = code
                        continue
                    if not d > 0.0:
                        continue
                    dz = d - Zc
                    ws = float(_WEIGHT_UNIT)
                    if dz < -band:
                        continue  # hidden behind the surface, even after interpolation
                    if dz > band:
                        value = 1.0
                        sdf = _FAR
                    else:
                        if interp_gap > 0.0:
                            qb = _smooth_inverse_depth(inv_depth, u, v, interp_gap)
                            if qb > 0.0:
                                dz = 1.0 / qb - Zc
                                if max_incidence_weight > 1.0:
                                    cos = _incidence_cos(inv_depth, u, v, x, y, fx, fy, qb)
                                    ws = _WEIGHT_UNIT * min(1.0 / max(cos, 1e-6), max_incidence_weight)
                        # KinectFusion's signed distance along the ray, not along z.
                        sdf = dz * math.sqrt(1.0 + x * x + y * y)
                        if sdf < -trunc:
                            continue
                        value = sdf * inv_trunc if sdf < trunc else 1.0
                    wq = float(int(ws + 0.5))  # whole weight units: integer sums, exact in uint16
                    w = np.float32(weight[m, i, j, k])
                    tsdf[m, i, j, k] = (tsdf[m, i, j, k] * w + value * wq) / (w + wq)
                    weight[m, i, j, k] = np.uint16(min(w + wq, max_weight))
                    if use_rgb and sdf < trunc:
                        cw = np.float32(color_weight[m, i, j, k])
                        for c in range(3):
                            mean = (np.float32(color[m, i, j, k, c]) * cw + rgb[iv, iu, c]) / (cw + 1.0)
                            color[m, i, j, k, c] = np.uint8(min(mean + 0.5, 255.0))  # rounded
                        color_weight[m, i, j, k] = np.uint16(min(cw + 1.0, max_color_weight))


def blocks_near_points(points: ArrayLike, voxel_size: float, truncation: float,
                       block_size: int = DEFAULT_BLOCK_SIZE) -> np.ndarray:
    """Block coordinates of every block with a voxel centre within ``truncation`` of a point.

    Parameters
    ----------
    points : (N, 3) float
        World points (e.g. the back-projected depth of a frame).
    voxel_size, truncation : float
        Metres; ``truncation`` is an L-infinity radius (the band the TSDF can be non-trivial in).
    block_size : int

    Returns
    -------
    (M, 3) int64
        Unique block coordinates (block ``b`` holds voxels ``b * B ... b * B + B - 1``), sorted by key.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if points.shape[0] == 0:
        return np.zeros((0, 3), np.int64)
    side = voxel_size * block_size
    reach = truncation + voxel_size  # a voxel *centre* within truncation: its cube within this
    scaled = points / side
    cell = np.floor(scaled).astype(np.int64)
    raw = pack_keys(cell)
    order = np.argsort(raw)
    sorted_keys = raw[order]
    starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    home = unpack_keys(sorted_keys[starts])
    if reach >= side:  # wide band (tiny blocks or huge truncation): dilate every block by enough layers
        n = int(math.ceil(reach / side))
        offsets = np.stack(np.meshgrid(*[np.arange(-n, n + 1)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
        return unpack_keys(np.unique(pack_keys((home[:, None, :] + offsets[None]).reshape(-1, 3))))
    # reach < side: a point needs the neighbour below (above) along an axis only when it lies within
    # reach of that face of its block; per block, the extreme points decide.
    frac = (scaled - cell)[order]
    lo = np.minimum.reduceat(frac, starts, axis=0)
    hi = np.maximum.reduceat(frac, starts, axis=0)
    r = reach / side
    need = {-1: lo < r, 0: np.ones(home.shape, bool), 1: hi > 1.0 - r}
    out = []
    for o in np.ndindex(3, 3, 3):
        off = np.asarray(o) - 1
        mask = need[off[0]][:, 0] & need[off[1]][:, 1] & need[off[2]][:, 2]
        out.append(pack_keys(home[mask] + off))
    return unpack_keys(np.unique(np.concatenate(out)))


class TSDFVolume:
    """A block-sparse (or dense) TSDF volume with colour.

    Parameters
    ----------
    voxel_size : float
        Voxel edge, metres.
    blocks : (M, 3) int
        Block coordinates to allocate (see :meth:`dense` and :func:`blocks_near_points`).
    truncation : float, optional
        Metres; default ``DEFAULT_TRUNCATION_VOXELS * voxel_size``.
    color : bool
        Keep a colour field.
    max_weight : float
        Cap of the per-voxel weight in head-on samples (KinectFusion's W_max; inf = plain average, up
        to 8191 head-on samples).
    block_size : int
        Voxels per block edge.
    interpolate_depth : bool
        Bilinear depth lookup on smooth patches (see the module docstring); False = nearest pixel.
    empty_is_free : bool
        Pixels with depth exactly 0 mean "no surface along this ray" (a renderer's background) and
        update the voxels they see as free space (tsdf = +1). Off by default: a real sensor's 0 means
        "no measurement", which says nothing about the ray.

    Attributes
    ----------
    incidence_weights : bool
        Weigh each interpolated sample by 1 / cos of the angle between its ray and the surface (see
        the module docstring); set False before integrating for every sample to weigh 1.
    """

    def __init__(self, voxel_size: float, blocks: ArrayLike, truncation: float | None = None, *, color: bool = True,
                 max_weight: float = np.inf, block_size: int = DEFAULT_BLOCK_SIZE,
                 interpolate_depth: bool = True, empty_is_free: bool = False) -> None:
        self.voxel_size = check_voxel_size(voxel_size)
        if truncation is None:
            truncation = DEFAULT_TRUNCATION_VOXELS * self.voxel_size
        truncation = float(truncation)
        if not (np.isfinite(truncation) and truncation > 0):
            raise ValueError(f"truncation: must be a number of metres > 0, got {truncation}")
        if not max_weight >= 1:
            raise ValueError(f"max_weight: must be >= 1, got {max_weight}")
        if int(block_size) < 2:
            raise ValueError(f"block_size: must be >= 2, got {block_size}")
        self.truncation = truncation
        self.max_weight = min(float(max_weight), _MAX_WEIGHT)  # the uint16 weights' range
        self.block_size = B = int(block_size)
        self.interpolate_depth = bool(interpolate_depth)
        self.empty_is_free = bool(empty_is_free)
        self.incidence_weights = True
        blocks = np.asarray(blocks, dtype=np.int64).reshape(-1, 3)
        keys = pack_keys(blocks)
        order = np.argsort(keys, kind="stable")
        self.keys = keys[order]
        if np.any(np.diff(self.keys) == 0):
            raise ValueError("blocks: must be unique")
        self.blocks = np.ascontiguousarray(blocks[order])
        m = self.blocks.shape[0]
        # np.zeros is lazily committed by the OS, so untouched blocks cost no RAM until integrated.
        # Fixed-point weights (1/_WEIGHT_UNIT, up to _MAX_WEIGHT) and a rounded 8-bit colour mean: half the bytes of
        # float32 fields, so the volume grows with the surface at 12 bytes per voxel.
        self.tsdf = np.zeros((m, B, B, B), np.float32)
        self.weight = np.zeros((m, B, B, B), np.uint16)
        self.has_color = bool(color)
        shape = (m, B, B, B) if self.has_color else (1, 1, 1, 1)
        self.color = np.zeros(shape + (3,), np.uint8)
        self.color_weight = np.zeros(shape, np.uint16)
        # Free-space bounds (codes of _FREE_STEPS), only where empty pixels mean free rays.
        self.free = np.zeros((m, B, B, B) if self.empty_is_free else (1, 1, 1, 1), np.uint8)
        self.frames_integrated = 0

    # -- construction helpers
    @classmethod
    def dense(cls, lo: ArrayLike, hi: ArrayLike, voxel_size: float, **kwargs: Any) -> TSDFVolume:
        """Every block of the box ``[lo, hi]`` (world metres, (3,) each)."""
        h = check_voxel_size(voxel_size)
        B = int(kwargs.get("block_size", DEFAULT_BLOCK_SIZE))
        b_lo = np.floor(np.asarray(lo, dtype=np.float64) / (h * B)).astype(np.int64)
        b_hi = np.floor(np.asarray(hi, dtype=np.float64) / (h * B)).astype(np.int64)
        if np.any(b_hi < b_lo):
            raise ValueError(f"hi: must be >= lo per axis, got lo {lo}, hi {hi}")
        axes = [np.arange(a, b + 1) for a, b in zip(b_lo, b_hi)]
        blocks = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        return cls(h, blocks, **kwargs)

    @staticmethod
    def estimate_bytes(n_blocks: int, block_size: int = DEFAULT_BLOCK_SIZE, color: bool = True,
                       free: bool = False) -> int:
        """Bytes the volume arrays of ``n_blocks`` blocks take (to check before allocating)."""
        return int(n_blocks) * block_size ** 3 * tsdf_bytes_per_voxel(color, free)

    @property
    def n_voxels(self) -> int:
        return self.blocks.shape[0] * self.block_size ** 3

    @property
    def nbytes(self) -> int:
        n = self.tsdf.nbytes + self.weight.nbytes + (self.free.nbytes if self.empty_is_free else 0)
        return n + (self.color.nbytes + self.color_weight.nbytes if self.has_color else 0)

    # -- integration
    def integrate(self, depth: ArrayLike, intrinsics: Intrinsics, T_world_cam: ArrayLike,
                  color: ArrayLike | None = None, *, min_depth: float = 0.0, max_depth: float = np.inf) -> None:
        """Fuse one RGB-D frame.

        Parameters
        ----------
        depth : (H, W) float
            z metres along the optical axis, 0 = no surface.
        intrinsics : Intrinsics
            Pinhole + OpenCV distortion (applied when projecting voxels).
        T_world_cam : (4, 4) float
            Camera pose (camera-to-world, OpenCV axes).
        color : (H, W, 3) uint8, optional
            Registered RGB; ignored when the volume has no colour field.
        min_depth, max_depth : float
            Depths outside ``(min_depth, max_depth]`` count as missing.
        """
        if not isinstance(intrinsics, Intrinsics):
            raise ValueError(f"intrinsics: must be an Intrinsics, got {type(intrinsics).__name__}")
        depth = np.ascontiguousarray(depth, dtype=np.float32)
        if depth.shape != (intrinsics.height, intrinsics.width):
            raise ValueError(f"depth: must have shape ({intrinsics.height}, {intrinsics.width}), got {depth.shape}")
        T = np.asarray(T_world_cam, dtype=np.float64)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise ValueError(f"T_world_cam: must be a finite (4, 4) matrix, got shape {T.shape}")
        # T_cam_world of a rigid pose: [R^T, -R^T t].
        R = np.ascontiguousarray(T[:3, :3].T)
        t = -R @ T[:3, 3]
        use_rgb = self.has_color and color is not None
        if use_rgb:
            rgb = np.ascontiguousarray(color, dtype=np.uint8)
            if rgb.shape != depth.shape + (3,):
                raise ValueError(f"color: must have shape {depth.shape + (3,)}, got {rgb.shape}")
        else:
            rgb = np.zeros((1, 1, 3), np.uint8)
        z, inv = _lookup_images(depth, float(min_depth), float(max_depth))
        tile_max, tile_empty = _depth_tiles(z)
        zfar = float(z.max())
        if (zfar <= 0 and not self.empty_is_free) or self.blocks.shape[0] == 0:
            return
        cam = np.array([intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy, intrinsics.skew])
        dist = np.zeros(8)
        if intrinsics.distortion is not None:
            dist[:len(intrinsics.distortion)] = intrinsics.distortion
        gap = 0.5 * self.truncation if self.interpolate_depth else 0.0
        bounds = _normalized_bounds(intrinsics)
        free_px = _free_distance(depth) if self.empty_is_free else np.zeros((1, 1), np.float32)
        free_scale = 1.0 / (max(intrinsics.fx, intrinsics.fy) * self.truncation)
        _integrate(self.tsdf, self.weight, self.color, self.color_weight, self.free, self.blocks, self.voxel_size, R, t,
                   cam, dist, intrinsics.distortion is not None, bounds, z, inv, tile_max, tile_empty, rgb,
                   use_rgb, self.truncation, zfar, self.max_weight * _WEIGHT_UNIT, gap, self.empty_is_free, free_px,
                   free_scale, _FREE_MARGIN_PX, _MAX_INCIDENCE_WEIGHT if self.incidence_weights else 1.0,
                   min(self.max_weight, 65535.0))
        self.frames_integrated += 1

    # -- lookups
    def _block_ids(self, block_coords: np.ndarray) -> np.ndarray:
        """Row of each block coordinate in the storage, -1 when not allocated."""
        keys = pack_keys(block_coords)
        pos = np.searchsorted(self.keys, keys)
        pos = np.minimum(pos, max(self.keys.size - 1, 0))
        found = self.keys.size > 0
        ok = (self.keys[pos] == keys) if found else np.zeros(keys.shape, bool)
        return np.where(ok, pos, -1)

    def values_at(self, ijk: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(tsdf, weight) at lattice voxels ``ijk`` (M, 3): the field marching cubes sees (the fused tsdf
        raised to its free-space bound) and the weight of the depth samples (1 per head-on sample);
        unallocated voxels give (1, 0)."""
        ijk = np.asarray(ijk, dtype=np.int64).reshape(-1, 3)
        B = self.block_size
        ids = self._block_ids(ijk // B)
        local = ijk % B
        ok = ids >= 0
        tsdf = np.ones(ijk.shape[0], np.float32)
        weight = np.zeros(ijk.shape[0], np.float32)
        sel = (ids[ok], local[ok, 0], local[ok, 1], local[ok, 2])
        tsdf[ok], _ = self._field(self.tsdf[sel], self.weight[sel], self.free[sel] if self.empty_is_free else None, 0.0)
        weight[ok] = self.weight[sel] / np.float32(_WEIGHT_UNIT)
        return tsdf, weight

    @staticmethod
    def _field(tsdf: np.ndarray, weight: np.ndarray, free: np.ndarray | None,
               min_weight: float) -> tuple[np.ndarray, np.ndarray]:
        """(field, observed): the fused tsdf raised to its free-space bound, and where either exists.

        ``tsdf`` any shape float32, ``weight`` the same shape uint16 (``_WEIGHT_UNIT`` per head-on
        sample), ``free`` uint8 codes or None; ``min_weight`` in head-on samples.
        """
        hit = weight > min_weight * _WEIGHT_UNIT
        field = np.where(hit, tsdf, np.float32(1))
        if free is None:
            return field, hit
        bounded = free > 0
        bound = (free.astype(np.float32) - 1) / np.float32(_FREE_STEPS)
        # Where only free rays passed the voxel lies outside every surface: > 0 even at a bound of 0.
        only_free = np.maximum(bound, np.float32(1 / _FREE_STEPS))
        field = np.where(bounded, np.where(hit, np.maximum(field, bound), only_free), field)
        return field, hit | bounded

    # -- extraction
    def extract_mesh(self, min_weight: float = 0.0) -> trimesh.Trimesh:
        """The zero level set as a triangle mesh (scikit-image marching cubes, slab by slab).

        Parameters
        ----------
        min_weight : float
            Cells need all eight corners with weight > ``min_weight`` (0: observed at least once).

        Returns
        -------
        trimesh.Trimesh
            World metres, faces oriented outward (towards free space), vertex colours when the
            volume has colour. Empty when nothing was observed or no surface crosses the band.
        """
        from .extract import extract_mesh

        return extract_mesh(self, min_weight)
