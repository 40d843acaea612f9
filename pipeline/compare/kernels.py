"""Compiled single passes behind the per-frame figures of :mod:`pipeline.compare.metrics`.

Each kernel does what a chain of whole-image numpy expressions did, in one pass over the pixels and
with the same float64 operations in the same order (so the figures do not change): the pixels both
images see, the samples of the displacement fit, the z-buffered splat.
"""
from __future__ import annotations

import numba
import numpy as np

__all__ = ["depth_pairs", "frame_masks", "shift_samples", "splat_min", "splat_min_into"]


@numba.njit(cache=True, nogil=True, inline="always")
def _inv(z):
    return 1.0 / z if z > 0 else np.nan


@numba.njit(cache=True, nogil=True)
def shift_samples(za, zr, exclude, stride, smooth_rel):
    """The pixels of :func:`pipeline.compare.metrics.estimate_image_shift`'s fit.

    Parameters
    ----------
    za, zr : (H, W) float64
        Analytic and rendered depth, 0 = no surface.
    exclude : (H, W) bool
        Pixels not to use (all False for none).
    stride : int
        Centres ``(1 + stride i, 1 + stride j)``.
    smooth_rel : float

    Returns
    -------
    gx, gy, r : (M,) float64
        Central differences of ``w = 1 / z_a`` along u and v, and ``1 / z_r - w``, at the M used
        centres (row-major): smooth ``w`` about them (first and second differences), ``z_r > 0``,
        not excluded, and ``|r| <= 2 (|gx| + |gy|) + 1e-3 w``.
    """
    h, w = za.shape
    n_max = ((h - 2 + stride - 1) // stride) * ((w - 2 + stride - 1) // stride)
    gx_out, gy_out, r_out = np.empty(n_max), np.empty(n_max), np.empty(n_max)
    m = 0
    for i in range(1, h - 1, stride):
        for j in range(1, w - 1, stride):
            c = _inv(za[i, j])
            left, right = _inv(za[i, j - 1]), _inv(za[i, j + 1])
            up, down = _inv(za[i - 1, j]), _inv(za[i + 1, j])
            gx = 0.5 * (right - left)
            gy = 0.5 * (down - up)
            tol = smooth_rel * c
            smooth = (abs(right - c) <= tol) and (abs(c - left) <= tol) and (abs(down - c) <= tol) \
                and (abs(c - up) <= tol)
            smooth = smooth and abs(right - 2 * c + left) <= 0.5 * abs(gx) + 1e-3 * tol
            smooth = smooth and abs(down - 2 * c + up) <= 0.5 * abs(gy) + 1e-3 * tol
            r = _inv(zr[i, j]) - c
            if smooth and np.isfinite(r) and not exclude[i, j] and abs(r) <= 2.0 * (abs(gx) + abs(gy)) + 1e-3 * c:
                gx_out[m], gy_out[m], r_out[m] = gx, gy, r
                m += 1
    return gx_out[:m].copy(), gy_out[:m].copy(), r_out[:m].copy()


@numba.njit(cache=True, nogil=True)
def splat_min_into(img, u, v, z, width, height):
    """Lower ``img`` (height * width,) float64 to the z of the points whose rounded ``(u, v)`` is each
    pixel (points with non-finite or non-positive z, or outside the image, are skipped).

    ``u, v`` are rounded half to even, as ``numpy.rint``."""
    for k in range(z.shape[0]):
        zk = z[k]
        if not (np.isfinite(zk) and zk > 0):
            continue
        j, i = np.rint(u[k]), np.rint(v[k])
        if j >= 0 and j < width and i >= 0 and i < height:
            q = int(i) * width + int(j)
            if zk < img[q]:
                img[q] = zk


def splat_min(u, v, z, width, height):
    """(height * width,) float64: the smallest z of the points whose rounded ``(u, v)`` is each pixel,
    0 where none is (:func:`splat_min_into` on an empty image)."""
    img = np.full(height * width, np.inf)
    splat_min_into(img, u, v, z, width, height)
    img[img == np.inf] = 0.0
    return img


@numba.njit(cache=True, nogil=True)
def depth_pairs(za, zr, exclude, budget):
    """The pixels of :func:`pipeline.compare.metrics.depth_statistics`, row-major.

    Parameters
    ----------
    za, zr : (H, W) float64
        Analytic and rendered depth, 0 = no surface.
    exclude : (H, W) bool
    budget : (H, W) float64

    Returns
    -------
    dz, b, ratio : (K,) float64
        ``zr - za``, the budget and ``zr / za`` where both see a surface and the pixel is not excluded.
    max_all : float
        Largest ``|zr - za|`` where both see a surface (excluded or not); -1 when there is none.
    """
    h, w = za.shape
    n = 0
    for i in range(h):
        for j in range(w):
            n += np.int64(za[i, j] > 0) * np.int64(zr[i, j] > 0) * np.int64(not exclude[i, j])
    dz, b, ratio = np.empty(n), np.empty(n), np.empty(n)
    k = 0
    max_all = -1.0
    for i in range(h):
        for j in range(w):
            a, r = za[i, j], zr[i, j]
            if a > 0 and r > 0:
                max_all = max(max_all, abs(r - a))
                if not exclude[i, j]:
                    dz[k], b[k], ratio[k] = r - a, budget[i, j], r / a
                    k += 1
    return dz, b, ratio, max_all


@numba.njit(cache=True, nogil=True)
def frame_masks(za, zr, budget, back, z_max, step):
    """The pixels :func:`pipeline.compare.frame.compare_frame` leaves out and those it tests for edges.

    Parameters
    ----------
    za, zr : (H, W) float64
        Analytic and rendered depth, 0 = no surface.
    budget : (H, W) float64
    back : (H, W) bool
        Pixels whose analytic hit is a back face that is not compared.
    z_max : float
        Depths at or beyond this are out of the PNG's range.
    step : float
        Depth gap (metres) that may be another surface.

    Returns
    -------
    out_of_range, candidates : (H, W) bool
        ``za >= z_max or zr >= z_max or back``; and, elsewhere, the pixels where one image sees a
        surface and the other does not, or both do and ``|zr - za| > max(step, budget)``.
    """
    h, w = za.shape
    out_of_range = np.empty((h, w), dtype=np.bool_)
    candidates = np.empty((h, w), dtype=np.bool_)
    for i in range(h):
        for j in range(w):
            a, r = za[i, j], zr[i, j]
            out = a >= z_max or r >= z_max or back[i, j]
            out_of_range[i, j] = out
            hit_a, hit_r = a > 0, r > 0
            d = abs(r - a)                         # > step and > budget: > numpy.maximum(step, budget), NaN too
            candidates[i, j] = not out and (hit_a != hit_r or (hit_a and hit_r and d > step and d > budget[i, j]))
    return out_of_range, candidates
