"""numba kernels of :mod:`pipeline.render.surface`: one pass over the pixels per channel, float64 throughout.

Why numba: each channel is a chain of gathers and small products per pixel (the triangle's plane,
the ray's point, a transform, the lens, a second gather in the other frame); numpy would write a
(H W, 3) temporary at every step and the chain would cost several times the rasteriser's own pass.
The kernels take their arrays one by one (no objects cross into nopython code) and run serially
(``nogil``): the render job's parallelism is its worker processes. ``fastmath`` stays off, so the
arithmetic is IEEE and the same in every process. The lens is OpenCV's Brown-Conrady model written
as :func:`pipeline.geometry.distortion.brown_conrady` writes it (the tests hold the two together).
"""
from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["surface_depth_kernel", "flow_kernel", "shading_kernel", "resolve_faces_kernel", "encode_normals_kernel",
           "as_int32_flat"]


@numba.njit(cache=True, inline="always")
def _plane_depth(n_cam, offset_cam, f, dx, dy):
    """z where the ray (dx, dy, 1) meets the plane of triangle f (inf when parallel)."""
    den = n_cam[f, 0] * dx + n_cam[f, 1] * dy + n_cam[f, 2]
    if den == 0.0:
        return math.inf
    return offset_cam[f] / den


@numba.njit(cache=True, inline="always")
def _barycentric(corners, f, px, py, pz):
    """(beta, gamma) of the world point p on triangle f (alpha = 1 - beta - gamma)."""
    ax, ay, az = corners[f, 0, 0], corners[f, 0, 1], corners[f, 0, 2]
    v0x, v0y, v0z = corners[f, 1, 0] - ax, corners[f, 1, 1] - ay, corners[f, 1, 2] - az
    v1x, v1y, v1z = corners[f, 2, 0] - ax, corners[f, 2, 1] - ay, corners[f, 2, 2] - az
    v2x, v2y, v2z = px - ax, py - ay, pz - az
    d00 = v0x * v0x + v0y * v0y + v0z * v0z
    d01 = v0x * v1x + v0y * v1y + v0z * v1z
    d11 = v1x * v1x + v1y * v1y + v1z * v1z
    d20 = v2x * v0x + v2y * v0y + v2z * v0z
    d21 = v2x * v1x + v2y * v1y + v2z * v1z
    den = d00 * d11 - d01 * d01
    if den == 0.0:
        return math.nan, math.nan
    return (d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den


@numba.njit(cache=True, nogil=True)
def surface_depth_kernel(faces, rays, n_cam, off_cam, out):
    """z of every pixel's surface point: its ray (unit z) on the plane of its triangle; 0 where none.

    faces (H W,) int32; rays (H W, 3); n_cam (F, 3), off_cam (F,); out (H W,) float64.
    """
    for p in range(faces.shape[0]):
        out[p] = 0.0
        f = faces[p]
        if f < 0:
            continue
        s = _plane_depth(n_cam, off_cam, f, rays[p, 0], rays[p, 1])
        if s > 0.0 and s < math.inf:                  # False for NaN (a ray past the lens's fold)
            out[p] = s


@numba.njit(cache=True, nogil=True)
def flow_kernel(z_src, faces_src, rays, T_rel, faces_dst, n_dst, off_dst, cam, k8, distorted, rational, r_max2,
                width, height, tolerance, unknown, flow, valid):
    """Flow and validity of every source pixel (pipeline.render.surface.flow_between).

    z_src (H W,) the source's surface depth (surface_depth_kernel, 0 = none); faces_* (H W,) int32;
    rays (H W, 3); T_rel (4, 4) = T_dst^-1 T_src; n_dst (F, 3), off_dst (F,) the destination's planes;
    cam (fx, fy, cx, cy, skew); k8 the 8 OpenCV coefficients; r_max2 the squared one-to-one radius;
    out: flow (H W, 2) float32, valid (H W,) bool.
    """
    fx, fy, cx, cy, skew = cam[0], cam[1], cam[2], cam[3], cam[4]
    k1, k2, p1, p2, k3, k4, k5, k6 = k8[0], k8[1], k8[2], k8[3], k8[4], k8[5], k8[6], k8[7]
    r00, r01, r02, t0 = T_rel[0, 0], T_rel[0, 1], T_rel[0, 2], T_rel[0, 3]
    r10, r11, r12, t1 = T_rel[1, 0], T_rel[1, 1], T_rel[1, 2], T_rel[1, 3]
    r20, r21, r22, t2 = T_rel[2, 0], T_rel[2, 1], T_rel[2, 2], T_rel[2, 3]
    u_max, v_max = width - 0.5, height - 0.5
    for row in range(height):
        for col in range(width):
            p = row * width + col
            flow[p, 0] = unknown
            flow[p, 1] = unknown
            valid[p] = False
            s = z_src[p]
            if s == 0.0:
                continue
            X, Y = s * rays[p, 0], s * rays[p, 1]
            qz = r20 * X + r21 * Y + r22 * s + t2
            if not qz > 0.0:
                continue
            inv = 1.0 / qz
            x = (r00 * X + r01 * Y + r02 * s + t0) * inv
            y = (r10 * X + r11 * Y + r12 * s + t1) * inv
            xd, yd = x, y
            if distorted:
                r2 = x * x + y * y
                if not r2 < r_max2:
                    continue
                g = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
                if rational:
                    g = g / (1.0 + r2 * (k4 + r2 * (k5 + r2 * k6)))
                xy = x * y
                xd = x * g + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x)
                yd = y * g + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * xy
            u = fx * xd + skew * yd + cx
            v = fy * yd + cy
            flow[p, 0] = u - col
            flow[p, 1] = v - row
            if not (-0.5 <= u < u_max and -0.5 <= v < v_max):
                continue
            other = faces_dst[int(v + 0.5) * width + int(u + 0.5)]     # u, v >= -0.5: int() is floor here
            if other < 0 or other == faces_src[p]:
                valid[p] = True
                continue
            z_occ = _plane_depth(n_dst, off_dst, other, x, y)
            valid[p] = not (0.0 < z_occ < qz * (1.0 - tolerance))


@numba.njit(cache=True, nogil=True)
def shading_kernel(faces, rays, R, origin, n_cam, off_cam, facing, corners, corner_normals, out):
    """Interpolated shading normals (camera frame, toward the facing face normal) of every pixel.

    faces (H W,) int32; rays (H W, 3); R (3, 3), origin (3,) of T_world_cam; n_cam (F, 3),
    off_cam (F,), facing (F,) +-1; corners, corner_normals (F, 3, 3) world; out (H W, 3) float32 (0 = none).
    """
    for p in range(faces.shape[0]):
        out[p, 0] = 0.0
        out[p, 1] = 0.0
        out[p, 2] = 0.0
        f = faces[p]
        dx, dy = rays[p, 0], rays[p, 1]
        if f < 0 or not (math.isfinite(dx) and math.isfinite(dy)):
            continue
        s = _plane_depth(n_cam, off_cam, f, dx, dy)
        if not (s > 0.0 and math.isfinite(s)):
            continue
        px = origin[0] + s * (R[0, 0] * dx + R[0, 1] * dy + R[0, 2])
        py = origin[1] + s * (R[1, 0] * dx + R[1, 1] * dy + R[1, 2])
        pz = origin[2] + s * (R[2, 0] * dx + R[2, 1] * dy + R[2, 2])
        beta, gamma = _barycentric(corners, f, px, py, pz)
        if not (math.isfinite(beta) and math.isfinite(gamma)):
            continue
        alpha = 1.0 - beta - gamma
        wx = alpha * corner_normals[f, 0, 0] + beta * corner_normals[f, 1, 0] + gamma * corner_normals[f, 2, 0]
        wy = alpha * corner_normals[f, 0, 1] + beta * corner_normals[f, 1, 1] + gamma * corner_normals[f, 2, 1]
        wz = alpha * corner_normals[f, 0, 2] + beta * corner_normals[f, 1, 2] + gamma * corner_normals[f, 2, 2]
        nx = R[0, 0] * wx + R[1, 0] * wy + R[2, 0] * wz          # R^T w
        ny = R[0, 1] * wx + R[1, 1] * wy + R[2, 1] * wz
        nz = R[0, 2] * wx + R[1, 2] * wy + R[2, 2] * wz
        norm = math.sqrt(nx * nx + ny * ny + nz * nz)
        if not norm > 0.0:
            continue
        side = facing[f] * (nx * n_cam[f, 0] + ny * n_cam[f, 1] + nz * n_cam[f, 2])
        scale = (-1.0 if side < 0.0 else 1.0) / norm
        out[p, 0] = nx * scale
        out[p, 1] = ny * scale
        out[p, 2] = nz * scale


@numba.njit(cache=True, inline="always")
def _contains(corners, n_cam, off_cam, R, origin, f, dx, dy, edge_eps):
    """(z, True) when the ray (dx, dy, 1) meets triangle f inside (barycentrics >= -edge_eps), else (z, False);
    z the ray's depth on f's plane (inf when parallel or behind)."""
    s = _plane_depth(n_cam, off_cam, f, dx, dy)
    if not (s > 0.0 and s < math.inf):
        return math.inf, False
    px = origin[0] + s * (R[0, 0] * dx + R[0, 1] * dy + R[0, 2])
    py = origin[1] + s * (R[1, 0] * dx + R[1, 1] * dy + R[1, 2])
    pz = origin[2] + s * (R[2, 0] * dx + R[2, 1] * dy + R[2, 2])
    beta, gamma = _barycentric(corners, f, px, py, pz)
    return s, beta >= -edge_eps and gamma >= -edge_eps and beta + gamma <= 1.0 + edge_eps


@numba.njit(cache=True, nogil=True)
def resolve_faces_kernel(wide, map_x, map_y, rays, R, origin, n_cam, off_cam, corners, neighbours, edge_eps,
                         out):
    """The triangle each distorted pixel's own ray meets, from the faces of a wider pinhole render.

    wide (H_r, W_r) int32 faces of the render; map_x, map_y (H W,) its source positions; rays
    (H W, 3) the distorted camera's rays; neighbours (F, 3) edge-adjacent triangles. Candidates: the
    distinct faces of the 3 x 3 render pixels around the nearest one; the nearest candidate whose
    triangle contains the ray's point wins. When none does, or a candidate's plane lies nearer along
    the ray than the winner (a surface of triangles smaller than a render pixel), the neighbours of
    those candidates are tried too. Nothing found: the nearest render pixel's face (as
    nearest-neighbour resampling). out (H W,) int32.
    """
    hr, wr = wide.shape
    cand = np.empty(9, dtype=np.int64)
    cand_s = np.empty(9)
    for p in range(map_x.shape[0]):
        mx, my = map_x[p], map_y[p]
        out[p] = -1
        dx, dy = rays[p, 0], rays[p, 1]
        if not (-0.5 <= mx < wr - 0.5 and -0.5 <= my < hr - 0.5) or not (math.isfinite(dx) and math.isfinite(dy)):
            continue
        xn, yn = int(math.floor(mx + 0.5)), int(math.floor(my + 0.5))
        out[p] = wide[yn, xn]
        n = 0
        for k in range(9):
            f = wide[min(max(yn - 1 + k // 3, 0), hr - 1), min(max(xn - 1 + k % 3, 0), wr - 1)]
            seen = f < 0
            for m in range(n):
                seen = seen or cand[m] == f
            if not seen:
                cand[n] = f
                n += 1
        best, best_s = -1, math.inf
        for m in range(n):
            s, inside = _contains(corners, n_cam, off_cam, R, origin, cand[m], dx, dy, edge_eps)
            cand_s[m] = s
            if inside and s < best_s:
                best, best_s = cand[m], s
        for m in range(n):
            if best >= 0 and not cand_s[m] < best_s * (1.0 - 1e-3):
                continue
            for j in range(3):
                g = neighbours[cand[m], j]
                if g < 0:
                    continue
                s, inside = _contains(corners, n_cam, off_cam, R, origin, g, dx, dy, edge_eps)
                if inside and s < best_s:
                    best, best_s = g, s
        if best >= 0:
            out[p] = best


def as_int32_flat(faces: np.ndarray) -> np.ndarray:
    """Contiguous (H W,) int32 view/copy of a face image."""
    return np.ascontiguousarray(faces, dtype=np.int32).reshape(-1)


@numba.njit(cache=True, inline="always")
def _round_half_even(v):
    """rint for v >= 0 (numpy's rule), without a libm call."""
    r = math.floor(v)
    d = v - r
    if d > 0.5 or (d == 0.5 and r % 2.0 == 1.0):
        r += 1.0
    return r


@numba.njit(cache=True, nogil=True)
def encode_normals_kernel(normals, scale, out):
    """``raw = rint((n + 1) * scale)`` per component of (H W, 3) float normals (clipped to [-1, 1]),
    (0, 0, 0) where the normal is the zero vector; out (H W, 3) uint16. The rule of
    :func:`pipeline.formats.channels.encode_normals`, in one pass."""
    for p in range(normals.shape[0]):
        x, y, z = float(normals[p, 0]), float(normals[p, 1]), float(normals[p, 2])
        if x == 0.0 and y == 0.0 and z == 0.0:
            out[p, 0] = 0
            out[p, 1] = 0
            out[p, 2] = 0
            continue
        out[p, 0] = np.uint16(_round_half_even((min(max(x, -1.0), 1.0) + 1.0) * scale))
        out[p, 1] = np.uint16(_round_half_even((min(max(y, -1.0), 1.0) + 1.0) * scale))
        out[p, 2] = np.uint16(_round_half_even((min(max(z, -1.0), 1.0) + 1.0) * scale))
