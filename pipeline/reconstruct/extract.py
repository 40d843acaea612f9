"""Surface extraction from a :class:`~.tsdf.TSDFVolume`: marching cubes slab by slab, vertex colours.

scikit-image's marching cubes (Lewiner) at level 0 runs on one slab of blocks at a time (bounded
memory: ``SLAB_VOXELS``), with a mask of the cells whose eight corners were all observed (weight > 0
or a free-space bound, :meth:`~.tsdf.TSDFVolume._field`) so unobserved space makes no surface; the
vertices two slabs share on their common plane are welded. Each vertex is then moved from the root of
the straight line between its edge's two voxels to the root of a cubic through the four voxels along
the edge where the field is smooth there (:func:`_refine_vertices`: a straight line puts the vertices
of a curved surface inside it; planes are unchanged). Vertex colours are the trilinear
interpolation of the colour field over the coloured voxels (a compiled loop over the vertices).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba
import numpy as np
import trimesh
from skimage.measure import marching_cubes

if TYPE_CHECKING:
    from .tsdf import TSDFVolume

__all__ = ["SLAB_VOXELS", "MeshPieces", "extract_mesh", "extract_pieces", "marching_cubes_slab_bytes"]

SLAB_VOXELS = 1 << 19  # marching-cubes slab budget (voxels)
_SMOOTH_SECOND_DIFFERENCE = 0.1  # of the tsdf per voxel^2: a surface curving over >~12 voxels (at 4-voxel truncation)
_SLAB_BYTES_PER_VOXEL = 24  # tsdf + observed masks of a slab, and scikit-image's working copies


def marching_cubes_slab_bytes() -> int:
    """Bytes of the temporaries :func:`extract_mesh` holds at once (one slab)."""
    return SLAB_VOXELS * _SLAB_BYTES_PER_VOXEL


def extract_mesh(volume: TSDFVolume, min_weight: float = 0.0) -> trimesh.Trimesh:
    """The zero level set of ``volume`` as a triangle mesh (see the module docstring).

    Returns
    -------
    trimesh.Trimesh
        World metres, faces oriented outward (towards free space), vertex colours when the volume
        has colour. Empty when nothing was observed or no surface crosses the band.
    """
    return extract_pieces(volume, min_weight).assemble()


@dataclass
class MeshPieces:
    """The slabs' marching-cubes output before it is joined: everything :meth:`assemble` needs, so the
    volume can be released first (the pieces are a fraction of its size).

    Attributes
    ----------
    pieces : list of (vertices (V, 3) float32, faces (F, 3) int32, lattice origin (3,), colours or None)
        Per slab, vertices in lattice coordinates relative to the origin.
    boundaries : list of float
        The x planes (lattice coordinates) where consecutive slabs meet.
    voxel_size : float
    """

    pieces: list
    boundaries: list
    voxel_size: float

    def assemble(self) -> trimesh.Trimesh:
        """The joined mesh (see :func:`extract_mesh`); the pieces are consumed."""
        if not self.pieces:
            return _empty_mesh()
        verts, faces, colors = _assemble(self.pieces)
        verts, faces, colors = _merge_slab_seams(verts, faces, colors, np.asarray(self.boundaries, np.float64))
        verts += 0.5
        verts *= self.voxel_size
        return trimesh.Trimesh(verts, faces, vertex_colors=colors, process=False)


def extract_pieces(volume: TSDFVolume, min_weight: float = 0.0) -> MeshPieces:
    """Marching cubes over every slab of ``volume`` (cells need all eight corners with weight >
    ``min_weight`` or a free-space bound), not yet joined: :meth:`MeshPieces.assemble`."""
    B = volume.block_size
    out = MeshPieces(pieces=[], boundaries=[], voxel_size=volume.voxel_size)
    if volume.blocks.shape[0] == 0:
        return out
    b_lo = volume.blocks.min(axis=0)
    b_hi = volume.blocks.max(axis=0)
    cross = (b_hi[1] - b_lo[1] + 1) * (b_hi[2] - b_lo[2] + 1) * B * B
    step = max(1, int(SLAB_VOXELS // max(1, cross * B)))
    colored = volume.has_color and bool(volume.color_weight.any())
    for x0 in range(int(b_lo[0]), int(b_hi[0]) + 1, step):
        x1 = x0 + step  # slab blocks x0 .. x1 - 1, plus the first voxel layer of block x1
        slab = _slab(volume, x0, x1, min_weight)
        if slab is None:
            continue
        vol, seen, origin = slab
        try:
            # tsdf > 0 in front (outside); skimage's "descent" winding then makes the faces point outward.
            v, f, _, _ = marching_cubes(vol[1:-1], 0.0, mask=_cell_mask(seen[1:-1]), gradient_direction="descent")
        except (RuntimeError, ValueError):  # no crossing inside the observed cells
            continue
        _refine_vertices(v, vol, seen)
        del vol, seen
        colors = _vertex_colors(volume, v.astype(np.float64) + origin) if colored else None
        out.pieces.append((v, f, origin, colors))
        out.boundaries.append(x1 * B)
    return out


def _vertex_colors(volume: TSDFVolume, g: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 trilinear colours at lattice coordinates ``g`` (N, 3)."""
    out = np.empty((g.shape[0], 3), np.uint8)
    _trilinear_colors(g, volume.keys, volume.block_size, volume.color, volume.color_weight, out)
    return out


def _assemble(pieces: list) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The slabs' pieces as one (V, 3) float64 lattice-coordinate vertex array, (F, 3) int64 faces and
    (V, 3) uint8 colours (None without colour), each piece released once copied."""
    n_v = sum(p[0].shape[0] for p in pieces)
    n_f = sum(p[1].shape[0] for p in pieces)
    verts = np.empty((n_v, 3))
    faces = np.empty((n_f, 3), np.int64)
    colors = np.empty((n_v, 3), np.uint8) if pieces[0][3] is not None else None
    at_v = at_f = 0
    while pieces:
        v, f, origin, c = pieces.pop(0)
        verts[at_v:at_v + len(v)] = v
        verts[at_v:at_v + len(v)] += origin
        faces[at_f:at_f + len(f)] = f
        faces[at_f:at_f + len(f)] += at_v
        if colors is not None:
            colors[at_v:at_v + len(v)] = c
        at_v += len(v)
        at_f += len(f)
    return verts, faces, colors


def _slab(volume: TSDFVolume, x0: int, x1: int,
          min_weight: float) -> tuple[np.ndarray, np.ndarray, tuple[int, int, int]] | None:
    """(field (X + 2, Y, Z) float32, observed mask of the same shape, lattice origin) of the blocks
    x0 .. x1 - 1 and the first voxel layer of block x1 (the X layers marching cubes sees), with one
    more layer on each side in x for :func:`_refine_vertices`; None when no cell there is observed."""
    B = volume.block_size
    bx = volume.blocks[:, 0]
    in_slab = np.flatnonzero((bx >= x0 - 1) & (bx <= x1))
    if in_slab.size == 0:
        return None
    sub = volume.blocks[in_slab]
    y0, z0 = sub[:, 1].min(), sub[:, 2].min()
    shape = ((x1 - x0) * B + 3, (sub[:, 1].max() - y0 + 1) * B, (sub[:, 2].max() - z0 + 1) * B)
    vol = np.ones(shape, np.float32)
    seen = np.zeros(shape, bool)
    ar = np.arange(B)
    # (blocks, their voxel layers in x): the last layer of x0 - 1, all of x0 .. x1 - 1, two of x1
    for ids, layers in ((in_slab[sub[:, 0] == x0 - 1], slice(B - 1, B)),
                        (in_slab[(sub[:, 0] >= x0) & (sub[:, 0] < x1)], slice(None)),
                        (in_slab[sub[:, 0] == x1], slice(0, 2))):
        if ids.size == 0:
            continue
        blk = volume.blocks[ids]
        X = ((blk[:, 0] - x0) * B + 1)[:, None] + ar[None, layers]
        Y = ((blk[:, 1] - y0) * B)[:, None] + ar[None]
        Z = ((blk[:, 2] - z0) * B)[:, None] + ar[None]
        index = (X[:, :, None, None], Y[:, None, :, None], Z[:, None, None, :])
        free = volume.free[ids][:, layers] if volume.empty_is_free else None
        vol[index], seen[index] = volume._field(volume.tsdf[ids][:, layers], volume.weight[ids][:, layers], free,
                                                min_weight)
    if not _cell_mask(seen[1:-1]).any():
        return None
    return vol, seen, (x0 * B, int(y0) * B, int(z0) * B)


@numba.njit(parallel=True, cache=True, nogil=True)
def _refine_vertices(verts, vol, seen):
    """Move each marching-cubes vertex to the root of a cubic (or quadratic) through the field along its
    edge instead of the straight line between the edge's two voxels, in place.

    ``verts`` (N, 3) float32 in the coordinates of ``vol[1:-1]``. A straight line cuts the chord of a
    curved surface's distance profile, which puts every vertex of a convex surface inside it (by about
    h^2 / (8 R) for curvature radius R); the voxels either side of the edge (observed, not truncated)
    bend the line, and where they are linear (a plane) the root does not move.
    """
    X, Y, Z = vol.shape
    for n in numba.prange(verts.shape[0]):
        axis = -1
        for k in range(3):
            if verts[n, k] != math.floor(verts[n, k]):
                axis = k
        if axis < 0:
            continue
        c = [int(math.floor(verts[n, 0])) + 1, int(math.floor(verts[n, 1])), int(math.floor(verts[n, 2]))]
        t0 = verts[n, axis] - math.floor(verts[n, axis])
        f = np.empty(4)
        ok = np.zeros(4, np.bool_)
        for j in range(4):
            c_j = c[axis] + j - 1
            inside = c_j >= 0 and c_j < (X, Y, Z)[axis]
            if inside:
                i0 = c_j if axis == 0 else c[0]
                i1 = c_j if axis == 1 else c[1]
                i2 = c_j if axis == 2 else c[2]
                f[j] = vol[i0, i1, i2]
                ok[j] = seen[i0, i1, i2] and abs(f[j]) < 1.0
        if not (ok[1] and ok[2]) or f[1] * f[2] > 0.0 or not (ok[0] or ok[3]):
            continue
        # only where the field is smooth at the voxel scale: an edge or a corner (a kink in the
        # profile) is better cut straight than bent through the other face's samples
        d2 = max(abs(f[0] - 2.0 * f[1] + f[2]) if ok[0] else 0.0, abs(f[1] - 2.0 * f[2] + f[3]) if ok[3] else 0.0)
        if d2 > _SMOOTH_SECOND_DIFFERENCE:
            continue
        t = t0
        for _ in range(8):  # Newton on the interpolating polynomial, from the straight line's root
            if ok[0] and ok[3]:  # cubic through s = -1, 0, 1, 2
                a0 = f[1]
                a1 = -f[0] / 3.0 - f[1] / 2.0 + f[2] - f[3] / 6.0
                a2 = f[0] / 2.0 - f[1] + f[2] / 2.0
                a3 = -f[0] / 6.0 + f[1] / 2.0 - f[2] / 2.0 + f[3] / 6.0
            elif ok[0]:  # quadratic through s = -1, 0, 1
                a0, a1, a2, a3 = f[1], (f[2] - f[0]) / 2.0, (f[0] - 2.0 * f[1] + f[2]) / 2.0, 0.0
            else:  # quadratic through s = 0, 1, 2
                a0, a1, a2, a3 = f[1], (-3.0 * f[1] + 4.0 * f[2] - f[3]) / 2.0, (f[1] - 2.0 * f[2] + f[3]) / 2.0, 0.0
            p = a0 + t * (a1 + t * (a2 + t * a3))
            dp = a1 + t * (2.0 * a2 + 3.0 * t * a3)
            if dp == 0.0:
                break
            t -= p / dp
        if 0.0 <= t <= 1.0 and abs(t - t0) < 0.5:
            verts[n, axis] = np.float32(math.floor(verts[n, axis]) + t)


@numba.njit(parallel=True, cache=True, nogil=True)
def _trilinear_colors(g, keys, B, color, color_weight, out):
    """Trilinear colour at lattice-index coordinates ``g`` (N, 3) (voxel i's centre at i), over the
    voxels that have colour (weight > 0); blocks found by binary search in the sorted block ``keys``
    (:func:`~.voxels.pack_keys` of the block coordinates)."""
    bias = 1 << 20
    for n in numba.prange(g.shape[0]):
        acc0, acc1, acc2, wsum = 0.0, 0.0, 0.0, 0.0
        bx, by, bz = math.floor(g[n, 0]), math.floor(g[n, 1]), math.floor(g[n, 2])
        fx, fy, fz = g[n, 0] - bx, g[n, 1] - by, g[n, 2] - bz
        for corner in range(8):
            ox, oy, oz = corner >> 2, (corner >> 1) & 1, corner & 1
            cx, cy, cz = int(bx) + ox, int(by) + oy, int(bz) + oz
            w = (fx if ox else 1.0 - fx) * (fy if oy else 1.0 - fy) * (fz if oz else 1.0 - fz)
            kx, ky, kz = cx // B, cy // B, cz // B
            key = ((kx + bias) << 42) | ((ky + bias) << 21) | (kz + bias)
            lo, hi = 0, keys.shape[0]
            while lo < hi:
                mid = (lo + hi) >> 1
                if keys[mid] < key:
                    lo = mid + 1
                else:
                    hi = mid
            if lo == keys.shape[0] or keys[lo] != key:
                continue
            i, j, k = cx - kx * B, cy - ky * B, cz - kz * B
            if color_weight[lo, i, j, k] > 0:
                acc0 += w * color[lo, i, j, k, 0]
                acc1 += w * color[lo, i, j, k, 1]
                acc2 += w * color[lo, i, j, k, 2]
                wsum += w
        inv = 1.0 / max(wsum, 1e-12)
        out[n, 0] = np.uint8(min(max(round(acc0 * inv), 0.0), 255.0))
        out[n, 1] = np.uint8(min(max(round(acc1 * inv), 0.0), 255.0))
        out[n, 2] = np.uint8(min(max(round(acc2 * inv), 0.0), 255.0))


def _empty_mesh() -> trimesh.Trimesh:
    return trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64), process=False)


@numba.njit(cache=True, nogil=True)
def _cell_mask(seen):
    """Cells (indexed by their max corner, as skimage's mask is) whose 8 corners are all observed."""
    X, Y, Z = seen.shape
    cells = np.zeros(seen.shape, np.bool_)
    for i in range(1, X):
        for j in range(1, Y):
            for k in range(1, Z):
                cells[i, j, k] = (seen[i, j, k] and seen[i - 1, j, k] and seen[i, j - 1, k] and seen[i, j, k - 1]
                                  and seen[i - 1, j - 1, k] and seen[i - 1, j, k - 1] and seen[i, j - 1, k - 1]
                                  and seen[i - 1, j - 1, k - 1])
    return cells


def _merge_slab_seams(verts: np.ndarray, faces: np.ndarray, colors: np.ndarray | None,
                      planes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Weld the vertices two slabs both produced on their shared x plane (bit-identical positions),
    drop the faces that collapse and the vertices no face uses (``faces`` is reused)."""
    if planes.size and faces.size:
        on_seam = _rows_on_planes(verts, np.sort(planes))
        if on_seam.size:
            remap = np.arange(verts.shape[0])
            _, first, inverse = np.unique(verts[on_seam], axis=0, return_index=True, return_inverse=True)
            remap[on_seam] = on_seam[first][inverse.ravel()]
            np.take(remap, faces, out=faces, mode="clip")  # "clip": unbuffered, in place (indices are valid)
            del remap
    faces = _drop_degenerate(faces)
    used = np.zeros(verts.shape[0], bool)
    used[faces.ravel()] = True
    if used.all():
        return verts, faces, colors
    new_index = np.cumsum(used) - 1
    np.take(new_index, faces, out=faces, mode="clip")
    n = _compact_rows(verts, used)
    if colors is not None:
        _compact_rows(colors, used)
        colors = colors[:n]
    return verts[:n], faces, colors


@numba.njit(cache=True, nogil=True)
def _rows_on_planes(verts, planes):
    """(K,) int64 rows whose x is one of the sorted ``planes``."""
    hit = np.zeros(verts.shape[0], np.bool_)
    for i in range(verts.shape[0]):
        k = np.searchsorted(planes, verts[i, 0])
        hit[i] = k < planes.shape[0] and planes[k] == verts[i, 0]
    return np.flatnonzero(hit)


@numba.njit(cache=True, nogil=True)
def _compact_rows(rows, keep):
    """Move the rows of ``keep`` to the front of ``rows``, in order, in place; returns how many."""
    n = 0
    for i in range(rows.shape[0]):
        if keep[i]:
            if n != i:
                rows[n] = rows[i]
            n += 1
    return n


def _drop_degenerate(faces: np.ndarray) -> np.ndarray:
    """The faces with three distinct vertices (compacted in place: a view of ``faces``)."""
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    return faces if keep.all() else faces[:_compact_rows(faces, keep)]

