"""Closest points on a triangle mesh: a bounding-volume hierarchy over its triangles, exact distances.

The hierarchy
    The triangles sorted along a Morton (Z-order) curve of their centroids, cut into leaves of
    ``LEAF`` consecutive triangles, and a complete binary tree over the leaves in that order (an
    implicit heap: node ``n`` has children ``2n`` and ``2n + 1``, leaf ``j`` is node ``size + j``),
    each node with the axis-aligned box of its triangles. Building it is one sort and a few
    vectorised reductions, O(F log F) with no per-node Python work.
A query
    Depth-first descent, nearer child first, that skips every node whose box lies farther than the
    best distance found so far; the leaves reached get the exact point-triangle distance (Ericson,
    "Real-Time Collision Detection" 5.1.5). Nothing is approximated: the answer is the exact
    minimum over all triangles (up to float64 rounding), whatever the distance. The queries are
    visited in Morton order too, so consecutive queries descend the same branches.
Sign
    ``dot(p - closest, face normal)`` of the closest triangle: positive in front of it (the side its
    winding makes outward), 0 on it.
"""
from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["TriangleBVH", "morton_order"]

LEAF = 4  # triangles per leaf
_QUERY_CHUNK = 256  # queries per parallel task (consecutive in Morton order)
_STACK = 128  # traversal stack depth (the tree is at most ~40 levels deep)


def morton_order(points: NDArray[np.float64]) -> NDArray[np.int64]:
    """(N,) int64 permutation sorting (N, 3) float64 points along a 21-bit-per-axis Morton curve."""
    if points.shape[0] == 0:
        return np.zeros(0, np.int64)
    lo = points.min(axis=0)
    span = max(float((points.max(axis=0) - lo).max()), 1e-300)
    cells = np.clip(((points - lo) * ((1 << 21) - 1) / span), 0, (1 << 21) - 1).astype(np.uint64)
    return np.argsort(_interleave(cells), kind="stable")


def _spread(x: NDArray[np.uint64]) -> NDArray[np.uint64]:
    """Bits b of 21-bit integers moved to bit 3 b (the classic magic-number bit spread)."""
    x = x & np.uint64(0x1FFFFF)
    for shift, mask in ((32, 0x1F00000000FFFF), (16, 0x1F0000FF0000FF), (8, 0x100F00F00F00F00F),
                        (4, 0x10C30C30C30C30C3), (2, 0x1249249249249249)):
        x = (x | (x << np.uint64(shift))) & np.uint64(mask)
    return x


def _interleave(cells: NDArray[np.uint64]) -> NDArray[np.uint64]:
    return _spread(cells[:, 0]) | (_spread(cells[:, 1]) << np.uint64(1)) | (_spread(cells[:, 2]) << np.uint64(2))


@numba.njit(cache=True, fastmath=False, inline="always")
def _closest_on_triangle(px, py, pz, tri):
    """Closest point of triangle tri (3, 3) to p (Ericson 5.1.5): (squared distance, qx, qy, qz)."""
    ax, ay, az = tri[0, 0], tri[0, 1], tri[0, 2]
    abx, aby, abz = tri[1, 0] - ax, tri[1, 1] - ay, tri[1, 2] - az
    acx, acy, acz = tri[2, 0] - ax, tri[2, 1] - ay, tri[2, 2] - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:  # vertex region A
        qx, qy, qz = ax, ay, az
    else:
        bpx, bpy, bpz = px - tri[1, 0], py - tri[1, 1], pz - tri[1, 2]
        d3 = abx * bpx + aby * bpy + abz * bpz
        d4 = acx * bpx + acy * bpy + acz * bpz
        vc = d1 * d4 - d3 * d2
        cpx, cpy, cpz = px - tri[2, 0], py - tri[2, 1], pz - tri[2, 2]
        d5 = abx * cpx + aby * cpy + abz * cpz
        d6 = acx * cpx + acy * cpy + acz * cpz
        vb = d5 * d2 - d1 * d6
        va = d3 * d6 - d5 * d4
        if d3 >= 0.0 and d4 <= d3:  # vertex region B
            qx, qy, qz = tri[1, 0], tri[1, 1], tri[1, 2]
        elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:  # edge AB
            v = d1 / (d1 - d3) if d1 != d3 else 0.0  # (zero-length edge: A is the point)
            qx, qy, qz = ax + v * abx, ay + v * aby, az + v * abz
        elif d6 >= 0.0 and d5 <= d6:  # vertex region C
            qx, qy, qz = tri[2, 0], tri[2, 1], tri[2, 2]
        elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:  # edge AC
            w = d2 / (d2 - d6) if d2 != d6 else 0.0
            qx, qy, qz = ax + w * acx, ay + w * acy, az + w * acz
        elif va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:  # edge BC
            den = (d4 - d3) + (d5 - d6)
            w = (d4 - d3) / den if den != 0.0 else 0.0
            qx = tri[1, 0] + w * (tri[2, 0] - tri[1, 0])
            qy = tri[1, 1] + w * (tri[2, 1] - tri[1, 1])
            qz = tri[1, 2] + w * (tri[2, 2] - tri[1, 2])
        else:
            denom = va + vb + vc
            if denom == 0.0:  # degenerate (zero-area) triangle: its vertex A is as good as any
                qx, qy, qz = ax, ay, az
            else:
                v = vb / denom
                w = vc / denom
                qx, qy, qz = ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w
    return (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2, qx, qy, qz


@numba.njit(cache=True, inline="always")
def _box_d2(lo, hi, n, px, py, pz):
    """Squared distance from p to node n's box (inf for an empty box)."""
    if lo[n, 0] > hi[n, 0]:
        return np.inf
    dx = max(lo[n, 0] - px, 0.0, px - hi[n, 0])
    dy = max(lo[n, 1] - py, 0.0, py - hi[n, 1])
    dz = max(lo[n, 2] - pz, 0.0, pz - hi[n, 2])
    return dx * dx + dy * dy + dz * dz


@numba.njit(parallel=True, cache=True, nogil=True)
def _query(points, order, lo, hi, tris, size, bound2, out_d2, out_tri, out_q):
    """Closest triangle (sorted index) and point for each query; queries visited in ``order``.

    ``bound2`` (N,): squared distance beyond which a query may stop looking (inf = exhaustive); a
    query with nothing within it gets ``out_tri = -1`` and ``out_d2 = inf``.
    """
    n = order.shape[0]
    n_tris = tris.shape[0]
    n_chunks = (n + _QUERY_CHUNK - 1) // _QUERY_CHUNK
    for c in numba.prange(n_chunks):
        stack = np.empty(_STACK, np.int64)
        for s in range(c * _QUERY_CHUNK, min(n, (c + 1) * _QUERY_CHUNK)):
            i = order[s]
            px, py, pz = points[i, 0], points[i, 1], points[i, 2]
            best = bound2[i]
            bt = -1
            bx, by, bz = 0.0, 0.0, 0.0
            sp = 0
            stack[0] = 1
            while sp >= 0:
                node = stack[sp]
                sp -= 1
                if _box_d2(lo, hi, node, px, py, pz) >= best:
                    continue
                if node >= size:
                    first = (node - size) * LEAF
                    for t in range(first, min(first + LEAF, n_tris)):
                        d2, qx, qy, qz = _closest_on_triangle(px, py, pz, tris[t])
                        if d2 < best:
                            best, bt, bx, by, bz = d2, t, qx, qy, qz
                else:
                    a = 2 * node
                    da = _box_d2(lo, hi, a, px, py, pz)
                    db = _box_d2(lo, hi, a + 1, px, py, pz)
                    near, far, dn, df = (a, a + 1, da, db) if da <= db else (a + 1, a, db, da)
                    if df < best:
                        sp += 1
                        stack[sp] = far
                    if dn < best:
                        sp += 1
                        stack[sp] = near
            out_d2[i] = best if bt >= 0 else np.inf
            out_tri[i] = bt
            out_q[i, 0], out_q[i, 1], out_q[i, 2] = bx, by, bz


class TriangleBVH:
    """Exact closest points on a triangle mesh through a bounding-volume hierarchy.

    Parameters
    ----------
    triangles : (F, 3, 3) float
        World metres; F >= 1.
    """

    def __init__(self, triangles: ArrayLike) -> None:
        tri = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
        if tri.shape[0] == 0:
            raise ValueError("triangles: need at least one")
        order = morton_order(tri.mean(axis=1))
        self.face_of = order  # sorted index -> input face index
        self.triangles = np.ascontiguousarray(tri[order])
        n_leaves = -(-tri.shape[0] // LEAF)
        self.size = size = 1 << max(0, math.ceil(math.log2(n_leaves)))
        self.lo = np.full((2 * size, 3), np.inf)
        self.hi = np.full((2 * size, 3), -np.inf)
        starts = np.arange(0, tri.shape[0], LEAF)
        self.lo[size:size + n_leaves] = np.minimum.reduceat(self.triangles.min(axis=1), starts)
        self.hi[size:size + n_leaves] = np.maximum.reduceat(self.triangles.max(axis=1), starts)
        level = size
        while level > 1:  # parents of nodes [level, 2 level) are [level / 2, level)
            half = level // 2
            self.lo[half:level] = np.minimum(self.lo[level:2 * level:2], self.lo[level + 1:2 * level:2])
            self.hi[half:level] = np.maximum(self.hi[level:2 * level:2], self.hi[level + 1:2 * level:2])
            level = half
        normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        self.normals = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)

    @property
    def nbytes(self) -> int:
        return self.triangles.nbytes + self.lo.nbytes + self.hi.nbytes + self.face_of.nbytes + self.normals.nbytes

    @staticmethod
    def estimate_bytes(n_triangles: int) -> int:
        """Bytes a hierarchy over ``n_triangles`` takes (sorted triangles, boxes, normals, order)."""
        n_leaves = -(-int(n_triangles) // LEAF)
        size = 1 << max(0, math.ceil(math.log2(max(n_leaves, 1))))
        return int(n_triangles) * (72 + 24 + 8 + 8) + 2 * size * 48

    def query(self, points: ArrayLike,
              max_distance: float = np.inf) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
        """Closest surface point of each query.

        Parameters
        ----------
        points : (N, 3) float
        max_distance : float
            Queries with nothing within this distance get distance inf and face -1 (a bound speeds
            up queries far from the surface); inf = always the closest triangle.

        Returns
        -------
        distance : (N,) float64
        face : (N,) int64
            Index of the closest triangle in the input order.
        closest : (N, 3) float64
        """
        points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        n = points.shape[0]
        d2 = np.empty(n)
        tri = np.empty(n, np.int64)
        q = np.empty((n, 3))
        if n:
            bound2 = np.full(n, float(max_distance) ** 2 if np.isfinite(max_distance) else np.inf)
            _query(points, morton_order(points), self.lo, self.hi, self.triangles, self.size, bound2, d2, tri, q)
        face = np.where(tri >= 0, self.face_of[np.maximum(tri, 0)], -1)
        return np.sqrt(d2), face, q

    def signed_distance(self, points: ArrayLike) -> NDArray[np.float64]:
        """(N,) float64 distance to the closest triangle, negative behind it (see the module docstring)."""
        points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        dist, face, q = self.query(points)
        side = np.einsum("ij,ij->i", points - q, self.normals[face])
        return np.where(side < 0, -dist, dist)
