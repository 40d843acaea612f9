"""A bounding-volume hierarchy over a triangle mesh: exact closest points and first ray hits.

The hierarchy
    The triangles sorted along a Morton (Z-order) curve of their centroids and split top down where
    the highest differing bit of the sorted codes changes (Karras 2012: every node is a spatially
    compact run of the curve), leaves of at most ``LEAF`` triangles, each node with the axis-aligned
    box of its triangles. Triangles much longer than the mesh's median edge are first cut into pieces
    (:func:`split_long_triangles`, the pieces cover them exactly), so a room's walls do not give
    every node around them a wall-sized box. Building is one sort and a compiled pass.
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

__all__ = ["TriangleBVH", "morton_codes", "morton_order", "split_long_triangles"]

LEAF = 8  # triangles per leaf (at most): as fast as 4, half the nodes
_QUERY_CHUNK = 256  # queries per parallel task (consecutive in Morton order)
_STACK = 128  # traversal stack depth (the tree is at most ~40 levels deep)


def morton_codes(points: NDArray[np.float64]) -> tuple[NDArray[np.uint64], NDArray[np.int64]]:
    """(N,) uint64 Morton codes (21 bits per axis over the points' bounding cube) of (N, 3) float64
    points, and the (N,) int64 permutation that sorts them."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    if points.shape[0] == 0:
        return np.zeros(0, np.uint64), np.zeros(0, np.int64)
    lo = points.min(axis=0)
    scale = ((1 << 21) - 1) / max(float((points.max(axis=0) - lo).max()), 1e-300)
    codes = np.empty(points.shape[0], np.uint64)
    _codes_of_rows(points, np.zeros((points.shape[0], 0), np.int64), lo, scale, codes)
    return codes, np.argsort(codes)


def morton_order(points: NDArray[np.float64]) -> NDArray[np.int64]:
    """(N,) int64 permutation sorting (N, 3) float64 points along a Morton curve (:func:`morton_codes`)."""
    return morton_codes(points)[1]


def _face_codes(vertices: NDArray[np.float64],
                faces: NDArray[np.int64]) -> tuple[NDArray[np.uint64], NDArray[np.int64]]:
    """Morton codes of the face centroids (over the vertices' bounding cube), sorted, and the order
    that sorts them (the faces' permutation)."""
    lo = vertices.min(axis=0)
    scale = ((1 << 21) - 1) / max(float((vertices.max(axis=0) - lo).max()), 1e-300)
    codes = np.empty(faces.shape[0], np.uint64)
    _codes_of_rows(vertices, faces, lo, scale, codes)
    order = np.argsort(codes)
    return codes[order], order


@numba.njit(cache=True, inline="always")
def _spread_bits(x):
    """Bit b of a 21-bit integer moved to bit 3 b."""
    x &= np.uint64(0x1FFFFF)
    x = (x | (x << np.uint64(32))) & np.uint64(0x1F00000000FFFF)
    x = (x | (x << np.uint64(16))) & np.uint64(0x1F0000FF0000FF)
    x = (x | (x << np.uint64(8))) & np.uint64(0x100F00F00F00F00F)
    x = (x | (x << np.uint64(4))) & np.uint64(0x10C30C30C30C30C3)
    return (x | (x << np.uint64(2))) & np.uint64(0x1249249249249249)


@numba.njit(parallel=True, cache=True, nogil=True)
def _codes_of_rows(points, faces, lo, scale, out):
    """Morton code of each point, or of each face's centroid when ``faces`` has 3 columns."""
    top = float((1 << 21) - 1)
    n = out.shape[0]
    for i in numba.prange(n):
        c = np.empty(3)
        for k in range(3):
            if faces.shape[1] == 3:
                p = (points[faces[i, 0], k] + points[faces[i, 1], k] + points[faces[i, 2], k]) / 3.0
            else:
                p = points[i, k]
            c[k] = min(max((p - lo[k]) * scale, 0.0), top)
        out[i] = (_spread_bits(np.uint64(c[0])) | (_spread_bits(np.uint64(c[1])) << np.uint64(1))
                  | (_spread_bits(np.uint64(c[2])) << np.uint64(2)))


@numba.njit(parallel=True, cache=True, nogil=True)
def _gather_rows(rows, order, out):
    """out[i] = rows[order[i]] (any integer dtypes), without a temporary copy."""
    for i in numba.prange(order.shape[0]):
        for k in range(rows.shape[1]):
            out[i, k] = rows[order[i], k]


@numba.njit(cache=True, nogil=True)
def _any_longer(vertices, faces, max_edge):
    """Whether some face has an edge longer than ``max_edge``."""
    m2 = max_edge * max_edge
    for i in range(faces.shape[0]):
        for j in range(3):
            a, b = faces[i, j], faces[i, (j + 1) % 3]
            d = 0.0
            for k in range(3):
                d += (vertices[a, k] - vertices[b, k]) ** 2
            if d > m2:
                return True
    return False


@numba.njit(parallel=True, cache=True, nogil=True)
def _longest_edges(vertices, faces):
    """(F,) float64 longest edge of each face."""
    out = np.empty(faces.shape[0])
    for i in numba.prange(faces.shape[0]):
        best = 0.0
        for j in range(3):
            a, b = faces[i, j], faces[i, (j + 1) % 3]
            d = 0.0
            for k in range(3):
                d += (vertices[a, k] - vertices[b, k]) ** 2
            best = max(best, d)
        out[i] = math.sqrt(best)
    return out


@numba.njit(cache=True, fastmath=False, inline="always")
def _closest_on_triangle(px, py, pz, vertices, ia, ib, ic):
    """Closest point to p of the triangle of vertex rows ia, ib, ic (Ericson 5.1.5): (d^2, qx, qy, qz)."""
    ax, ay, az = vertices[ia, 0], vertices[ia, 1], vertices[ia, 2]
    bx, by, bz = vertices[ib, 0], vertices[ib, 1], vertices[ib, 2]
    cx, cy, cz = vertices[ic, 0], vertices[ic, 1], vertices[ic, 2]
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:  # vertex region A
        qx, qy, qz = ax, ay, az
    else:
        bpx, bpy, bpz = px - bx, py - by, pz - bz
        d3 = abx * bpx + aby * bpy + abz * bpz
        d4 = acx * bpx + acy * bpy + acz * bpz
        vc = d1 * d4 - d3 * d2
        cpx, cpy, cpz = px - cx, py - cy, pz - cz
        d5 = abx * cpx + aby * cpy + abz * cpz
        d6 = acx * cpx + acy * cpy + acz * cpz
        vb = d5 * d2 - d1 * d6
        va = d3 * d6 - d5 * d4
        if d3 >= 0.0 and d4 <= d3:  # vertex region B
            qx, qy, qz = bx, by, bz
        elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:  # edge AB
            v = d1 / (d1 - d3) if d1 != d3 else 0.0  # (zero-length edge: A is the point)
            qx, qy, qz = ax + v * abx, ay + v * aby, az + v * abz
        elif d6 >= 0.0 and d5 <= d6:  # vertex region C
            qx, qy, qz = cx, cy, cz
        elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:  # edge AC
            w = d2 / (d2 - d6) if d2 != d6 else 0.0
            qx, qy, qz = ax + w * acx, ay + w * acy, az + w * acz
        elif va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:  # edge BC
            den = (d4 - d3) + (d5 - d6)
            w = (d4 - d3) / den if den != 0.0 else 0.0
            qx, qy, qz = bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz)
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
    """Squared distance from p to node n's box."""
    dx = max(lo[n, 0] - px, 0.0, px - hi[n, 0])
    dy = max(lo[n, 1] - py, 0.0, py - hi[n, 1])
    dz = max(lo[n, 2] - pz, 0.0, pz - hi[n, 2])
    return dx * dx + dy * dy + dz * dz


@numba.njit(cache=True)
def _split(codes, first, last):
    """Where the range [first, last] of sorted Morton codes changes its highest differing bit
    (the middle when all codes are equal): the last index of the left half."""
    a = codes[first]
    x = a ^ codes[last]
    if x == 0:
        return (first + last) // 2
    top = np.uint64(1)
    while x >> np.uint64(1) >= top:  # top = the highest bit where the range's codes differ
        top <<= np.uint64(1)
    split, step = first, last - first
    while step > 1:  # binary search for the last code that still has a's bit there
        step = (step + 1) >> 1
        trial = split + step
        if trial < last and (a ^ codes[trial]) < top:
            split = trial
    return split


@numba.njit(cache=True)
def _count_nodes(codes, leaf):
    """How many nodes :func:`_build` makes (the same splits, nothing stored)."""
    stack = np.empty((128, 2), np.int64)
    stack[0, 0], stack[0, 1] = 0, codes.shape[0] - 1
    sp, nodes = 0, 0
    while sp >= 0:
        f, last = stack[sp, 0], stack[sp, 1]
        sp -= 1
        nodes += 1
        if last - f + 1 <= leaf:
            continue
        m = _split(codes, f, last)
        stack[sp + 1, 0], stack[sp + 1, 1] = f, m
        stack[sp + 2, 0], stack[sp + 2, 1] = m + 1, last
        sp += 2
    return nodes


@numba.njit(cache=True)
def _build(codes, vertices, faces, leaf):
    """Nodes of the hierarchy over Morton-sorted primitives (Karras 2012 split rule, top down).

    Returns ``(child, first, count, lo, hi)``: node n is a leaf of primitives
    ``first[n] .. first[n] + count[n] - 1`` when ``count[n] > 0``, else has children ``child[n]`` and
    ``child[n] + 1``; ``lo, hi`` (nodes, 3) float32 its box (rounded outwards). Node 0 is the root.
    """
    n = codes.shape[0]
    cap = _count_nodes(codes, leaf)
    child = np.zeros(cap, np.int32)
    first = np.zeros(cap, np.int32)
    count = np.zeros(cap, np.int32)
    stack = np.empty((128, 3), np.int64)  # (node, first, last)
    stack[0, 0], stack[0, 1], stack[0, 2] = 0, 0, n - 1
    sp, used = 0, 1
    while sp >= 0:
        node, f, last = stack[sp, 0], stack[sp, 1], stack[sp, 2]
        sp -= 1
        if last - f + 1 <= leaf:
            first[node], count[node] = f, last - f + 1
            continue
        m = _split(codes, f, last)
        child[node] = used
        stack[sp + 1, 0], stack[sp + 1, 1], stack[sp + 1, 2] = used, f, m
        stack[sp + 2, 0], stack[sp + 2, 1], stack[sp + 2, 2] = used + 1, m + 1, last
        sp += 2
        used += 2
    # float32 boxes rounded outwards: half the memory, and a box only ever prunes (never decides)
    lo = np.empty((used, 3), np.float32)
    hi = np.empty((used, 3), np.float32)
    for node in range(used - 1, -1, -1):  # children always come after their parent
        if count[node] > 0:
            for k in range(3):
                a, b = np.inf, -np.inf
                for t in range(first[node], first[node] + count[node]):
                    for j in range(3):
                        a = min(a, vertices[faces[t, j], k])
                        b = max(b, vertices[faces[t, j], k])
                lo[node, k] = np.float32(a)
                if lo[node, k] > a:
                    lo[node, k] = np.nextafter(lo[node, k], np.float32(-np.inf))
                hi[node, k] = np.float32(b)
                if hi[node, k] < b:
                    hi[node, k] = np.nextafter(hi[node, k], np.float32(np.inf))
        else:
            c = child[node]
            for k in range(3):
                lo[node, k] = min(lo[c, k], lo[c + 1, k])
                hi[node, k] = max(hi[c, k], hi[c + 1, k])
    return child, first, count, lo, hi


@numba.njit(parallel=True, cache=True, nogil=True)
def _query(points, order, child, first, count, lo, hi, vertices, faces, bound2, out_d2, out_tri, out_q):
    """Closest triangle (sorted index) and point for each query; queries visited in ``order``.

    ``bound2`` (N,): squared distance beyond which a query may stop looking (inf = exhaustive); a
    query with nothing within it gets ``out_tri = -1`` and ``out_d2 = inf``.
    """
    n = order.shape[0]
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
            stack[0] = 0
            while sp >= 0:
                node = stack[sp]
                sp -= 1
                if _box_d2(lo, hi, node, px, py, pz) >= best:
                    continue
                if count[node] > 0:
                    for t in range(first[node], first[node] + count[node]):
                        d2, qx, qy, qz = _closest_on_triangle(px, py, pz, vertices, faces[t, 0], faces[t, 1],
                                                              faces[t, 2])
                        if d2 < best:
                            best, bt, bx, by, bz = d2, t, qx, qy, qz
                else:
                    a = child[node]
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


@numba.njit(cache=True, inline="always")
def _ray_triangle(ox, oy, oz, dx, dy, dz, vertices, ia, ib, ic):
    """Ray parameter of the hit on triangle (ia, ib, ic), two-sided (Moller-Trumbore, float64); inf for
    a miss or a degenerate triangle."""
    ax, ay, az = vertices[ia, 0], vertices[ia, 1], vertices[ia, 2]
    e1x, e1y, e1z = vertices[ib, 0] - ax, vertices[ib, 1] - ay, vertices[ib, 2] - az
    e2x, e2y, e2z = vertices[ic, 0] - ax, vertices[ic, 1] - ay, vertices[ic, 2] - az
    px, py, pz = dy * e2z - dz * e2y, dz * e2x - dx * e2z, dx * e2y - dy * e2x
    det = e1x * px + e1y * py + e1z * pz
    if det == 0.0:
        return np.inf
    inv = 1.0 / det
    tx, ty, tz = ox - ax, oy - ay, oz - az
    u = (tx * px + ty * py + tz * pz) * inv
    if u < 0.0 or u > 1.0:
        return np.inf
    qx, qy, qz = ty * e1z - tz * e1y, tz * e1x - tx * e1z, tx * e1y - ty * e1x
    v = (dx * qx + dy * qy + dz * qz) * inv
    if v < 0.0 or u + v > 1.0:
        return np.inf
    t = (e2x * qx + e2y * qy + e2z * qz) * inv
    return t if t > 0.0 else np.inf


@numba.njit(cache=True, inline="always")
def _box_entry(lo, hi, n, ox, oy, oz, ix, iy, iz, t_max):
    """Ray parameter where the ray enters node n's box (slab test with inverse directions), inf if it
    misses the box before ``t_max``."""
    t0x, t1x = (lo[n, 0] - ox) * ix, (hi[n, 0] - ox) * ix
    t0y, t1y = (lo[n, 1] - oy) * iy, (hi[n, 1] - oy) * iy
    t0z, t1z = (lo[n, 2] - oz) * iz, (hi[n, 2] - oz) * iz
    t_in = max(min(t0x, t1x), min(t0y, t1y), min(t0z, t1z), 0.0)
    t_out = min(max(t0x, t1x), max(t0y, t1y), max(t0z, t1z), t_max)
    return t_in if t_in <= t_out else np.inf


@numba.njit(parallel=True, cache=True, nogil=True)
def _cast(origin, dirs, child, first, count, lo, hi, vertices, faces, out_t, out_piece):
    """First hit along each ray ``origin + t dirs[i]`` (t > 0): parameter and piece, inf / -1 for none."""
    n = dirs.shape[0]
    ox, oy, oz = origin[0], origin[1], origin[2]
    n_chunks = (n + _QUERY_CHUNK - 1) // _QUERY_CHUNK
    for c in numba.prange(n_chunks):
        stack = np.empty(_STACK, np.int64)
        for i in range(c * _QUERY_CHUNK, min(n, (c + 1) * _QUERY_CHUNK)):
            dx, dy, dz = dirs[i, 0], dirs[i, 1], dirs[i, 2]
            # 1 / 0 = inf is what the slab test wants for a ray parallel to an axis
            ix = 1.0 / dx if dx != 0.0 else np.inf
            iy = 1.0 / dy if dy != 0.0 else np.inf
            iz = 1.0 / dz if dz != 0.0 else np.inf
            best = np.inf
            bp = -1
            sp = 0
            stack[0] = 0
            while sp >= 0:
                node = stack[sp]
                sp -= 1
                if _box_entry(lo, hi, node, ox, oy, oz, ix, iy, iz, best) >= best:
                    continue
                if count[node] > 0:
                    for t in range(first[node], first[node] + count[node]):
                        th = _ray_triangle(ox, oy, oz, dx, dy, dz, vertices, faces[t, 0], faces[t, 1], faces[t, 2])
                        if th < best:
                            best, bp = th, t
                else:
                    a = child[node]
                    ta = _box_entry(lo, hi, a, ox, oy, oz, ix, iy, iz, best)
                    tb = _box_entry(lo, hi, a + 1, ox, oy, oz, ix, iy, iz, best)
                    near, far, tn, tf = (a, a + 1, ta, tb) if ta <= tb else (a + 1, a, tb, ta)
                    if tf < best:
                        sp += 1
                        stack[sp] = far
                    if tn < best:
                        sp += 1
                        stack[sp] = near
            out_t[i] = best
            out_piece[i] = bp


def split_long_triangles(vertices: NDArray[np.float64], faces: NDArray[np.int64],
                         max_edge: float) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
    """Halve every triangle at the midpoint of its longest edge until no edge exceeds ``max_edge``.

    The pieces cover their triangle exactly (same winding), so distances to them are distances to
    it; they only make tighter boxes where a mesh mixes large and small triangles (a room's walls).

    Returns ``(vertices (V', 3), faces (F', 3), parent (F',) int64)`` (``parent`` indexes ``faces``).
    """
    parent = np.arange(faces.shape[0])
    while True:
        if not _any_longer(vertices, faces, max_edge):
            return vertices, faces, parent
        split = np.flatnonzero(_longest_edges(vertices, faces) > max_edge)
        tri = vertices[faces[split]]
        edge = np.stack([np.linalg.norm(tri[:, (k + 1) % 3] - tri[:, k], axis=1) for k in range(3)], axis=1)
        k = edge.argmax(axis=1)
        rolled = np.stack([faces[split, (k + j) % 3] for j in range(3)], axis=1)  # longest edge first
        rows = np.arange(split.size)
        m = vertices.shape[0] + rows
        vertices = np.concatenate([vertices, 0.5 * (tri[rows, k] + tri[rows, (k + 1) % 3])])
        keep = np.ones(len(faces), bool)
        keep[split] = False
        halves = (np.c_[rolled[:, 0], m, rolled[:, 2]], np.c_[m, rolled[:, 1], rolled[:, 2]])
        faces = np.concatenate([faces[keep], *halves])
        parent = np.concatenate([parent[keep], parent[split], parent[split]])


class TriangleBVH:
    """Exact closest points on a triangle mesh through a bounding-volume hierarchy.

    Parameters
    ----------
    vertices : (V, 3) float
        World metres.
    faces : (F, 3) int
        F >= 1.
    max_edge : float, optional
        Triangles are split (for the boxes only) until no edge is longer; default 16 median edges.
    """

    def __init__(self, vertices: ArrayLike, faces: ArrayLike, max_edge: float | None = None) -> None:
        vertices = np.ascontiguousarray(vertices, dtype=np.float64).reshape(-1, 3)
        faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        if faces.shape[0] == 0:
            raise ValueError("faces: need at least one")
        if max_edge is None:
            sample = faces[:: max(1, faces.shape[0] // 100_000)]
            max_edge = 16 * float(np.median(_longest_edges(vertices, sample)))
        parent = None
        if max_edge > 0:
            vertices, faces, parent = split_long_triangles(vertices, faces, max_edge)
        self.vertices = vertices
        codes, order = _face_codes(vertices, faces)
        self.faces = np.empty(faces.shape, np.int32)  # int32 halves the copy; F < 2^31
        _gather_rows(faces, order, self.faces)
        self.face_of = (order if parent is None else parent[order]).astype(np.int32)  # sorted -> input face
        del order
        self.child, self.first, self.count, self.lo, self.hi = _build(codes, self.vertices, self.faces, LEAF)

    @property
    def nbytes(self) -> int:
        nodes = self.child.nbytes + self.first.nbytes + self.count.nbytes + self.lo.nbytes + self.hi.nbytes
        return self.vertices.nbytes + self.faces.nbytes + nodes + self.face_of.nbytes

    @staticmethod
    def estimate_bytes(n_vertices: int, n_triangles: int) -> int:
        """Peak bytes of building a hierarchy over a mesh of small triangles (none split)."""
        f = int(n_triangles)
        # sorted int32 faces and order, Morton codes (twice while sorting) and the int64 sort order,
        # and the nodes (int32 links, float32 boxes; about one per triangle at most)
        return 24 * int(n_vertices) + f * (12 + 4 + 16 + 8) + f * 36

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
        dist, piece, q = self._closest(points, max_distance)
        return dist, np.where(piece >= 0, self.face_of[np.maximum(piece, 0)], -1), q

    def _closest(self, points: ArrayLike, max_distance: float = np.inf):
        """:meth:`query` with the index of the closest piece (a row of ``self.faces``) instead of the face."""
        points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        n = points.shape[0]
        d2 = np.empty(n)
        piece = np.empty(n, np.int64)
        q = np.empty((n, 3))
        if n:
            bound2 = np.full(n, float(max_distance) ** 2 if np.isfinite(max_distance) else np.inf)
            _query(points, morton_order(points), self.child, self.first, self.count, self.lo, self.hi,
                   self.vertices, self.faces, bound2, d2, piece, q)
        return np.sqrt(d2), piece, q

    def signed_distance(self, points: ArrayLike) -> NDArray[np.float64]:
        """(N,) float64 distance to the closest triangle, negative behind it (see the module docstring)."""
        points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        dist, piece, q = self._closest(points)
        tri = self.vertices[self.faces[piece]]  # a piece lies in its face's plane, with its winding
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        side = np.einsum("ij,ij->i", points - q, normal)
        return np.where(side < 0, -dist, dist)

    def cast(self, origin: ArrayLike, dirs: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """First hit of rays from one origin (two-sided triangles, float64 Moller-Trumbore).

        Parameters
        ----------
        origin : (3,) float
        dirs : (N, 3) float
            Directions (any length; the hit is at ``origin + t dirs``).

        Returns
        -------
        t : (N,) float64
            Ray parameter of the first hit (t > 0), inf where the ray hits nothing.
        face : (N,) int64
            Triangle hit (input order), -1 for a miss.
        """
        origin = np.asarray(origin, dtype=np.float64).reshape(3)
        dirs = np.ascontiguousarray(dirs, dtype=np.float64).reshape(-1, 3)
        t = np.empty(dirs.shape[0])
        piece = np.empty(dirs.shape[0], np.int64)
        if dirs.shape[0]:
            _cast(origin, dirs, self.child, self.first, self.count, self.lo, self.hi, self.vertices, self.faces,
                  t, piece)
        return t, np.where(piece >= 0, self.face_of[np.maximum(piece, 0)], -1)
