"""First hit of every pixel ray of a pinhole frame by scan conversion (exact, float64): :class:`FrameScan`.

All rays of a frame leave one centre ``o`` with directions ``d = (x, y, 1)`` in the camera frame, so
the ray-triangle test needs no traversal. With the vertices in the camera frame ``P = R^T (p - o)``,
the ray along ``d`` meets the triangle ``(a, b, c)`` in front of the camera iff the three edge functions

    e_ab(d) = (P_a x P_b) . d,   e_bc(d) = (P_b x P_c) . d,   e_ca(d) = (P_c x P_a) . d

all have the sign of ``vol = det(P_a, P_b, P_c)`` (or are 0: a ray through an edge hits; ``vol = 0``
means the centre lies in the triangle's plane, which no ray then hits). The ray parameter is then
``s = vol / (e_ab + e_bc + e_ca) > 0``. The edge functions are linear in ``(x, y)``, so per row of
pixels (one ``y``) each edge bounds ``x`` from one side: the pixels to test form one span per row
(homogeneous rasterisation, Olano & Greer 1997: no clipping at the camera plane, triangles behind or
across it need no special case). Each pixel of a span is tested exactly (float64 edge functions);
the span only narrows the search. The depth is the float64 ray-plane intersection of
``DepthCaster.plane_depth`` (the same operations in the same order: bit-identical z for the same
triangle), and the nearest hit wins (ties: the lower triangle index, so the result does not depend
on the order or the number of threads).

This needs the pixel table of a pinhole camera (no lens distortion): ``y`` constant along a row and
``x`` affine in the column. :func:`scan_layout` says whether a camera's table qualifies.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from pipeline.compare.threads import thread_pool

__all__ = ["FrameScan", "scan_layout"]

_SPAN_MARGIN_PX = 1e-3        # spans are widened by this before the exact per-pixel test
_FACE_BLOCK = 256             # faces per block; blocks alternate between threads (balanced work)
_FACES_PER_THREAD = 4096      # fewer faces than this per thread: one thread costs less than the hand-off


def scan_layout(dirs_cam: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Per-row geometry of a pixel-ray table when it is a pinhole camera's, else None.

    Parameters
    ----------
    dirs_cam : (H * W, 3) float64
        Rays ``(x, y, 1)``, row-major (``pipeline.geometry.conventions.pixel_rays``).
    width, height : int

    Returns
    -------
    (y_row, x_first, inv_dx) : three (H,) float64, or None
        ``y`` of each row, ``x`` of its first pixel and ``1 / (x step per column)``; None when ``y``
        varies along a row, ``x`` is not affine in the column (lens distortion), or a ray is not finite.
    """
    rays = np.asarray(dirs_cam, dtype=np.float64).reshape(height, width, 3)
    if not np.isfinite(rays).all() or width < 2 or height < 1 or not (rays[..., 2] == 1.0).all():
        return None
    x, y = rays[..., 0], rays[..., 1]
    if not (y == y[:, :1]).all():
        return None
    dx = (x[:, -1] - x[:, 0]) / (width - 1)
    if not (dx > 0).all():
        return None
    affine = x[:, :1] + dx[:, None] * np.arange(width)
    if np.abs(affine - x).max() > 1e-9 * max(1.0, float(np.abs(x).max())):
        return None
    return np.ascontiguousarray(y[:, 0]), np.ascontiguousarray(x[:, 0]), 1.0 / dx


class FrameScan:
    """The triangles of a mesh, ready to be scan-converted for any pose of one pinhole camera.

    Parameters
    ----------
    vertices : (V, 3) float64
        World coordinates.
    faces : (F, 3) int
    normals : (F, 3) float64
        Unnormalised plane normals ``(b - a) x (c - a)`` (``DepthCaster.face_normals``).
    offsets : (F,) float64
        ``n . a`` per triangle.
    dirs_cam : (H * W, 3) float64
        The camera's pixel rays; :func:`scan_layout` must accept them.
    width, height : int
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, offsets: np.ndarray,
                 dirs_cam: np.ndarray, width: int, height: int):
        layout = scan_layout(dirs_cam, width, height)
        if layout is None:
            raise ValueError("dirs_cam: not a pinhole camera's pixel table (see scan_layout)")
        self._y_row, self._x_first, self._inv_dx = layout
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        # Triangles in a space-filling-curve order, their vertices numbered in the order they first
        # appear: consecutive triangles read neighbouring vertices and land near each other on the
        # image, so the vertex table and the depth buffer stay in cache. The buffers keep the mesh's own
        # face indices (ties go to the lower one), so the order changes nothing but the speed.
        self._order = _spatial_order(vertices[faces].mean(axis=1))
        used, first = np.unique(faces[self._order].ravel(), return_index=True)
        by_first_use = used[np.argsort(first, kind="stable")]
        renumber = np.empty(len(vertices), dtype=np.int64)
        renumber[by_first_use] = np.arange(len(used))
        self._vertices = np.ascontiguousarray(vertices[by_first_use])
        self._faces = np.ascontiguousarray(renumber[faces[self._order]])
        self._normals = np.ascontiguousarray(np.asarray(normals, dtype=np.float64)[self._order])
        self._offsets = np.ascontiguousarray(np.asarray(offsets, dtype=np.float64)[self._order])
        self._spare: list[tuple[np.ndarray, np.ndarray]] = []      # (z, face) buffers of the other threads
        x = np.asarray(dirs_cam, dtype=np.float64)[:, 0].reshape(height, width)
        self._x_rows = np.ascontiguousarray(x[:1] if (x == x[:1]).all() else x)
        self.width, self.height = int(width), int(height)

    def _take_spare(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        try:                                       # list.pop is atomic: casts on other threads may race
            return self._spare.pop()
        except IndexError:
            return np.empty(n), np.empty(n, dtype=np.int64)

    def cast(self, R: np.ndarray, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Depth and triangle of every pixel for the pose ``(R, origin)`` (camera-to-world).

        Returns
        -------
        z : (H * W,) float64
            0 where no triangle is hit.
        face : (H * W,) int64
            -1 where no triangle is hit.
        """
        R = np.ascontiguousarray(R, dtype=np.float64)
        origin = np.ascontiguousarray(origin, dtype=np.float64)
        n_cam, offset_cam = _plane_coefficients(self._normals, self._offsets, R, origin)
        p_cam = _vertices_cam(self._vertices, R, origin)
        parts = max(1, min(numba.get_num_threads(), len(self._faces) // _FACES_PER_THREAD))
        n = self.height * self.width
        # Part 0 scans into the arrays returned; the others into spare buffers kept between calls
        # (fresh multi-megabyte arrays cost a page fault per 4 kB on every frame).
        z, face = np.empty(n), np.empty(n, dtype=np.int64)
        spares = [self._take_spare(n) for _ in range(parts - 1)]
        buffers = [(z, face)] + spares

        def part(k: int) -> None:
            _scan_part(self._faces, self._order, p_cam, n_cam, offset_cam, self._x_rows, self._y_row,
                       self._x_first, self._inv_dx, k, parts, buffers[k][0], buffers[k][1])

        if parts == 1:
            part(0)
        else:            # threads that wait without spinning: the kernel releases the GIL
            for _ in thread_pool().map(part, range(parts)):
                pass
        for z_k, face_k in spares:
            _merge_into(z, face, z_k, face_k)
            self._spare.append((z_k, face_k))
        _misses_to_zero(z)
        return z, face


def _spatial_order(centroids: np.ndarray) -> np.ndarray:
    """(F,) int64 order of (F, 3) points along a Morton (Z-order) curve over their bounding box."""
    lo, hi = centroids.min(axis=0), centroids.max(axis=0)
    cells = np.clip(((centroids - lo) / np.maximum(hi - lo, 1e-300) * 1023).astype(np.int64), 0, 1023)
    code = np.zeros(len(centroids), dtype=np.int64)
    for bit in range(10):
        for axis in range(3):
            code |= ((cells[:, axis] >> bit) & 1) << (3 * bit + axis)
    return np.argsort(code, kind="stable")


@numba.njit(cache=True, nogil=True)
def _plane_coefficients(normals, offsets, R, origin):
    """Per triangle the camera-frame plane ``(n_cam, offset_cam)`` exactly as ``DepthCaster.plane_depth``
    computes it: ``n_cam[k] = nx R[0, k] + ny R[1, k] + nz R[2, k]``, ``offset_cam = n . a - n . o``."""
    n = normals.shape[0]
    n_cam = np.empty((n, 3))
    offset_cam = np.empty(n)
    for f in range(n):
        nx, ny, nz = normals[f, 0], normals[f, 1], normals[f, 2]
        for k in range(3):
            n_cam[f, k] = nx * R[0, k] + ny * R[1, k] + nz * R[2, k]
        offset_cam[f] = offsets[f] - (nx * origin[0] + ny * origin[1] + nz * origin[2])
    return n_cam, offset_cam


@numba.njit(cache=True, nogil=True)
def _vertices_cam(vertices, R, origin):
    """(V, 3) ``R^T (p - o)``."""
    out = np.empty_like(vertices)
    for i in range(vertices.shape[0]):
        px, py, pz = vertices[i, 0] - origin[0], vertices[i, 1] - origin[1], vertices[i, 2] - origin[2]
        for k in range(3):
            out[i, k] = R[0, k] * px + R[1, k] * py + R[2, k] * pz
    return out


@numba.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _box(ax, ay, az, bx, by, bz, cx, cy, cz, y0, inv_dy, h, x_lo, x_hi, x0, inv_dx, w):
    """Rows ``[lo, hi]`` and columns ``[cl, cr]`` that may meet the triangle: those of the projected
    bounding box when all three vertices are in front of the camera (none when it misses
    ``x_lo <= x <= x_hi``), every row and column when it crosses the camera plane. Row ``v`` has
    ``y = y0 + v / inv_dy`` (a pinhole camera); column ``u`` has ``x = x0 + u / inv_dx`` in every row,
    or ``inv_dx = 0`` when the columns differ between rows (skew): then every column."""
    if not (az > 0 and bz > 0 and cz > 0):
        return 0, h - 1, 0, w - 1
    wa, wb, wc = 1.0 / az, 1.0 / bz, 1.0 / cz      # the margins cover the rounding of w x for x / z
    xa, xb, xc = ax * wa, bx * wb, cx * wc
    if max(xa, xb, xc) < x_lo or min(xa, xb, xc) > x_hi:
        return 0, -1, 0, -1
    cl, cr = 0.0, w - 1.0
    if inv_dx > 0:                                 # a sliver between two columns holds no pixel centre
        cl = max(np.ceil((min(xa, xb, xc) - x0) * inv_dx - _SPAN_MARGIN_PX), 0.0)
        cr = min(np.floor((max(xa, xb, xc) - x0) * inv_dx + _SPAN_MARGIN_PX), w - 1.0)
        if not cl <= cr:
            return 0, -1, 0, -1
    ya, yb, yc = ay * wa, by * wb, cy * wc
    lo = np.ceil((min(ya, yb, yc) - y0) * inv_dy - _SPAN_MARGIN_PX)
    hi = np.floor((max(ya, yb, yc) - y0) * inv_dy + _SPAN_MARGIN_PX)
    lo, hi = max(lo, 0.0), min(hi, h - 1.0)
    if not (lo <= hi):                             # also NaN; both finite after this test
        return 0, -1, 0, -1
    return int(lo), int(hi), int(cl), int(cr)


@numba.njit(cache=True, nogil=True, inline="always")
def _scan_pixels(v, ul, ur, a0, a1, a2, r0, r1, r2, nx, ny_y, nz, off, fid, x_rows, x_stride, width, zb, fb):
    """Pixels ``ul..ur`` of row ``v``: the exact edge test (``a_i x + r_i >= 0``), then the depth
    (DepthCaster.plane_depth's operations: ``(nx x + ny y) + nz z`` with ``z = 1``) into the buffer."""
    xrow = v * x_stride
    base = v * width
    for u in range(ul, ur + 1):
        x = x_rows[xrow, u]
        if a0 * x + r0 < 0 or a1 * x + r1 < 0 or a2 * x + r2 < 0:
            continue
        z = off / (nx * x + ny_y + nz * 1.0)
        q = base + u
        if z > 0 and z < math.inf and (z < zb[q] or (z == zb[q] and fid < fb[q])):
            zb[q] = z
            fb[q] = fid


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _scan_part(faces, face_ids, p, n_cam, offset_cam, x_rows, y_row, x_first, inv_dx, part, parts, zb, fb):
    """Blocks ``part, part + parts, ...`` of the triangles into one buffer, ``zb`` (N,) float64 and
    ``fb`` (N,) int64 (filled here with inf and -1 first): the nearest hit per pixel, ties to the
    lower face id.

    ``faces[k]`` is the triangle with id ``face_ids[k]``, its plane ``n_cam[k], offset_cam[k]``
    (:func:`_plane_coefficients`); ``p`` (V, 3) the vertices in the camera frame; ``x_rows`` is (H, W)
    or, when every row has the same ``x``, (1, W)."""
    h, width = y_row.shape[0], x_rows.shape[1]
    x_stride = 1 if x_rows.shape[0] > 1 else 0
    margin = _SPAN_MARGIN_PX / inv_dx.min()
    x_lo = (x_first - margin).min()
    x_hi = (x_first + (width - 1) / inv_dx + margin).max()
    y0 = y_row[0]
    inv_dy = (h - 1) / (y_row[h - 1] - y0) if h > 1 else 0.0
    col_k = inv_dx[0] if x_stride == 0 else 0.0   # one column grid for every row: boxes have columns
    zb[:] = math.inf
    fb[:] = -1
    n_faces = faces.shape[0]
    n_blocks = (n_faces + _FACE_BLOCK - 1) // _FACE_BLOCK
    for block in range(part, n_blocks, parts):
        for f in range(block * _FACE_BLOCK, min(n_faces, (block + 1) * _FACE_BLOCK)):
            ia, ib, ic = faces[f, 0], faces[f, 1], faces[f, 2]
            ax, ay, az = p[ia, 0], p[ia, 1], p[ia, 2]
            bx, by, bz = p[ib, 0], p[ib, 1], p[ib, 2]
            cx, cy, cz = p[ic, 0], p[ic, 1], p[ic, 2]
            if az <= 0 and bz <= 0 and cz <= 0:
                continue                       # wholly behind the camera
            lo, hi, cl, cr = _box(ax, ay, az, bx, by, bz, cx, cy, cz, y0, inv_dy, h, x_lo, x_hi, x_first[0], col_k,
                                  width)
            if lo > hi:
                continue
            # Edge functions (P_a x P_b) . d etc., signed so that inside is >= 0.
            a0, b0, c0 = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
            a1, b1, c1 = by * cz - bz * cy, bz * cx - bx * cz, bx * cy - by * cx
            a2, b2, c2 = cy * az - cz * ay, cz * ax - cx * az, cx * ay - cy * ax
            vol = a0 * cx + b0 * cy + c0 * cz
            if not (vol != 0.0 and math.isfinite(vol)):
                continue                       # degenerate, or the centre lies in its plane
            if vol < 0:
                a0, b0, c0, a1, b1, c1, a2, b2, c2 = -a0, -b0, -c0, -a1, -b1, -c1, -a2, -b2, -c2
            nx, ny, nz, off = n_cam[f, 0], n_cam[f, 1], n_cam[f, 2], offset_cam[f]
            fid = face_ids[f]
            # Per row, edge i bounds x from the left where a_i > 0 and from the right where a_i < 0,
            # at x = -r_i / a_i; an edge with a_i = 0 excludes the row where r_i < 0.
            i0, i1, i2 = 1.0 / a0, 1.0 / a1, 1.0 / a2
            flat = a0 == 0 or a1 == 0 or a2 == 0
            for v in range(lo, hi + 1):
                y = y_row[v]
                r0, r1, r2 = b0 * y + c0, b1 * y + c1, b2 * y + c2
                if flat and ((a0 == 0 and r0 < 0) or (a1 == 0 and r1 < 0) or (a2 == 0 and r2 < 0)):
                    continue
                t0, t1, t2 = -r0 * i0, -r1 * i1, -r2 * i2
                xl = max(t0 if a0 > 0 else -math.inf, t1 if a1 > 0 else -math.inf, t2 if a2 > 0 else -math.inf)
                xr = min(t0 if a0 < 0 else math.inf, t1 if a1 < 0 else math.inf, t2 if a2 < 0 else math.inf)
                if not xl <= xr:
                    continue
                x0, k = x_first[v], inv_dx[v]
                ul = max(cl, np.ceil((xl - x0) * k - _SPAN_MARGIN_PX))
                ur = min(cr, np.floor((xr - x0) * k + _SPAN_MARGIN_PX))
                if ul <= ur:                       # both finite after this test
                    _scan_pixels(v, int(ul), int(ur), a0, a1, a2, r0, r1, r2, nx, ny * y, nz, off, fid, x_rows,
                                 x_stride, width, zb, fb)


@numba.njit(cache=True, nogil=True)
def _merge_into(z, face, z_other, face_other):
    """The nearer hit of two buffers into the first (ties: the lower face id)."""
    for p in range(z.shape[0]):
        zo, fo = z_other[p], face_other[p]
        if zo < z[p] or (zo == z[p] and fo >= 0 and fo < face[p]):
            z[p] = zo
            face[p] = fo


@numba.njit(cache=True, nogil=True)
def _misses_to_zero(z):
    """Depth 0 where nothing was hit (the buffer's inf); the face there is already -1."""
    for p in range(z.shape[0]):
        if z[p] == math.inf:
            z[p] = 0.0
