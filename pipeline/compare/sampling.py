"""Area-weighted surface samples of a mesh, bit for bit those of ``trimesh.sample.sample_surface``.

compare samples the scene twice (the projected points, and ~12 points per pixel for the splat
picture); trimesh's version builds several (count, 2, 3) temporaries and a searchsorted over random
positions, which at millions of points costs seconds. :func:`sample_surface` draws the same random
numbers from the same generator (``numpy.random.default_rng(seed)``: ``count`` face picks, then
``count x 2`` edge lengths) and does the rest in one compiled pass with the same float64 operations.
"""
from __future__ import annotations

import numba
import numpy as np
import trimesh

__all__ = ["sample_surface"]


def sample_surface(mesh: trimesh.Trimesh, count: int, seed: int) -> np.ndarray:
    """(count, 3) float64 points on ``mesh``, uniform by area (seeded).

    Equal to ``trimesh.sample.sample_surface(mesh, count, seed=seed)[0]``: a face is picked with
    probability proportional to its area (``searchsorted`` of ``u * total`` in the cumulative areas),
    a point on it from two uniform edge lengths folded back into the triangle when they sum past 1.
    """
    weight_cum = np.cumsum(mesh.area_faces)
    rng = np.random.default_rng(seed)
    pick = rng.random(count) * weight_cum[-1]
    lengths = rng.random((count, 2))
    return _samples(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64),
                    weight_cum, pick, lengths)


@numba.njit(cache=True, nogil=True)
def _samples(vertices, faces, weight_cum, pick, lengths):
    out = np.empty((pick.shape[0], 3))
    last = weight_cum.shape[0] - 1
    for i in range(pick.shape[0]):
        f = min(np.searchsorted(weight_cum, pick[i]), last)          # side="left", as trimesh
        l0, l1 = lengths[i, 0], lengths[i, 1]
        if l0 + l1 > 1.0:
            l0, l1 = abs(l0 - 1.0), abs(l1 - 1.0)
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        for k in range(3):
            o = vertices[a, k]
            out[i, k] = ((vertices[b, k] - o) * l0 + (vertices[c, k] - o) * l1) + o
    return out
