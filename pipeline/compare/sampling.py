"""Area-weighted surface samples of a mesh, bit for bit those of ``trimesh.sample.sample_surface``.

compare samples the scene twice (the projected points, and ~12 points per pixel for the splat
picture); trimesh's version builds several (count, 2, 3) temporaries and a searchsorted over random
positions, which at millions of points costs seconds. :func:`sample_surface` draws the same random
numbers from the same generator (``numpy.random.default_rng(seed)``: ``count`` face picks, then
``count x 2`` edge lengths) and does the rest in one compiled pass with the same float64 operations
(split over the threads).
"""
from __future__ import annotations

import numba
import numpy as np
import trimesh

from pipeline.compare.threads import thread_count, thread_pool

__all__ = ["sample_surface"]

_CHUNK = 1 << 18              # points per chunk of edge lengths


def sample_surface(mesh: trimesh.Trimesh, count: int, seed: int) -> np.ndarray:
    """(count, 3) float64 points on ``mesh``, uniform by area (seeded).

    Equal to ``trimesh.sample.sample_surface(mesh, count, seed=seed)[0]``: a face is picked with
    probability proportional to its area (``searchsorted`` of ``u * total`` in the cumulative areas),
    a point on it from two uniform edge lengths folded back into the triangle when they sum past 1.
    """
    weight_cum = np.cumsum(mesh.area_faces)
    rng = np.random.default_rng(seed)
    pick = rng.random(count)
    pick *= weight_cum[-1]
    # Where each of len(faces) equal slices of [0, total) starts in weight_cum: a pick's face is then
    # searched among the few faces of its slice (and its neighbours), not among all of them.
    n_buckets = len(weight_cum)
    bucket_start = np.searchsorted(weight_cum, np.arange(n_buckets + 1) * (weight_cum[-1] / n_buckets))
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    out = np.empty((count, 3))
    # The edge lengths follow the picks in the generator's stream: drawn a chunk at a time (the same
    # numbers, one double per draw), which keeps a (count, 2) array out of memory.
    for start in range(0, count, _CHUNK):
        stop = min(count, start + _CHUNK)
        lengths = rng.random((stop - start, 2))
        edges = np.linspace(start, stop, thread_count(stop - start, _CHUNK // 2) + 1).astype(int)

        def run(a: int, b: int, lengths: np.ndarray = lengths, start: int = start) -> None:
            _samples(vertices, faces, weight_cum, bucket_start, pick[a:b], lengths[a - start:b - start], out[a:b])

        for _ in thread_pool().map(run, edges[:-1], edges[1:]):
            pass
    return out


@numba.njit(cache=True, nogil=True)
def _face_of(weight_cum, bucket_start, x):
    """``numpy.searchsorted(weight_cum, x)`` (side "left", at most len - 1), searched in x's slice."""
    n = weight_cum.shape[0]
    b = int(x / weight_cum[n - 1] * n)
    lo = bucket_start[max(min(b, n) - 1, 0)]
    hi = min(bucket_start[min(b + 2, n)], n - 1)
    if not ((lo == 0 or weight_cum[lo - 1] < x) and weight_cum[hi] >= x):
        lo, hi = 0, n - 1                          # the slice was misjudged by rounding: search all
    while lo < hi:                                 # first index with weight_cum[i] >= x
        mid = (lo + hi) // 2
        if weight_cum[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@numba.njit(cache=True, nogil=True)
def _samples(vertices, faces, weight_cum, bucket_start, pick, lengths, out):
    for i in range(pick.shape[0]):
        f = _face_of(weight_cum, bucket_start, pick[i])
        l0, l1 = lengths[i, 0], lengths[i, 1]
        if l0 + l1 > 1.0:
            l0, l1 = abs(l0 - 1.0), abs(l1 - 1.0)
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        for k in range(3):
            o = vertices[a, k]
            out[i, k] = ((vertices[b, k] - o) * l0 + (vertices[c, k] - o) * l1) + o
