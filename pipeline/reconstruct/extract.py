"""Surface extraction from a :class:`~.tsdf.TSDFVolume`: marching cubes slab by slab, vertex colours.

scikit-image's marching cubes (Lewiner) at level 0 runs on one slab of blocks at a time (bounded
memory: ``SLAB_VOXELS``), with a mask of the cells whose eight corners were all observed (weight > 0
or a free-space bound, :meth:`~.tsdf.TSDFVolume._field`) so unobserved space makes no surface; the
vertices two slabs share on their common plane are welded. Vertex colours are the trilinear
interpolation of the colour field over the coloured voxels (a compiled loop over the vertices).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numba
import numpy as np
import trimesh
from skimage.measure import marching_cubes

if TYPE_CHECKING:
    from .tsdf import TSDFVolume

__all__ = ["SLAB_VOXELS", "extract_mesh", "marching_cubes_slab_bytes"]

SLAB_VOXELS = 1 << 22  # marching-cubes slab budget (voxels)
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
    B = volume.block_size
    if volume.blocks.shape[0] == 0:
        return _empty_mesh()
    b_lo = volume.blocks.min(axis=0)
    b_hi = volume.blocks.max(axis=0)
    cross = (b_hi[1] - b_lo[1] + 1) * (b_hi[2] - b_lo[2] + 1) * B * B
    step = max(1, int(SLAB_VOXELS // max(1, cross * B)))
    verts_all, faces_all = [], []
    n_verts = 0
    boundaries = []
    for x0 in range(int(b_lo[0]), int(b_hi[0]) + 1, step):
        x1 = x0 + step  # slab blocks x0 .. x1 - 1, plus the first voxel layer of block x1
        slab = _slab(volume, x0, x1, min_weight)
        if slab is None:
            continue
        vol, cells, origin = slab
        try:
            # tsdf > 0 in front (outside); skimage's "descent" winding then makes the faces point outward.
            v, f, _, _ = marching_cubes(vol, 0.0, mask=cells, gradient_direction="descent")
        except (RuntimeError, ValueError):  # no crossing inside the observed cells
            continue
        del vol, cells
        v = v.astype(np.float64) + origin
        verts_all.append(v)
        faces_all.append(f.astype(np.int64) + n_verts)
        n_verts += v.shape[0]
        boundaries.append(x1 * B)
    if not verts_all:
        return _empty_mesh()
    verts = np.concatenate(verts_all)
    del verts_all
    faces = np.concatenate(faces_all)
    del faces_all
    verts, faces = _merge_slab_seams(verts, faces, np.asarray(boundaries, np.float64))
    colors = None
    if volume.has_color and volume.color_weight.any():
        colors = np.empty((verts.shape[0], 3), np.uint8)
        _trilinear_colors(verts, volume.keys, B, volume.color, volume.color_weight, colors)
    verts += 0.5
    verts *= volume.voxel_size
    return trimesh.Trimesh(verts, faces, vertex_colors=colors, process=False)


def _slab(volume: TSDFVolume, x0: int, x1: int,
          min_weight: float) -> tuple[np.ndarray, np.ndarray, tuple[int, int, int]] | None:
    """(field (X, Y, Z) float32, observed-cell mask, lattice origin) of the blocks x0 .. x1 (the first
    voxel layer of x1 only), or None when no cell there is observed."""
    B = volume.block_size
    bx = volume.blocks[:, 0]
    in_slab = np.flatnonzero((bx >= x0) & (bx <= x1))
    if in_slab.size == 0:
        return None
    sub = volume.blocks[in_slab]
    y0, z0 = sub[:, 1].min(), sub[:, 2].min()
    shape = ((x1 - x0) * B + 1, (sub[:, 1].max() - y0 + 1) * B, (sub[:, 2].max() - z0 + 1) * B)
    vol = np.ones(shape, np.float32)
    seen = np.zeros(shape, bool)
    ar = np.arange(B)
    for ids, layers in ((in_slab[sub[:, 0] < x1], slice(None)), (in_slab[sub[:, 0] == x1], slice(0, 1))):
        if ids.size == 0:
            continue
        blk = volume.blocks[ids]
        X = ((blk[:, 0] - x0) * B)[:, None] + ar[None, layers]
        Y = ((blk[:, 1] - y0) * B)[:, None] + ar[None]
        Z = ((blk[:, 2] - z0) * B)[:, None] + ar[None]
        index = (X[:, :, None, None], Y[:, None, :, None], Z[:, None, None, :])
        free = volume.free[ids][:, layers] if volume.empty_is_free else None
        vol[index], seen[index] = volume._field(volume.tsdf[ids][:, layers], volume.weight[ids][:, layers], free,
                                                min_weight)
    cells = _cell_mask(seen)
    if not cells.any():
        return None
    return vol, cells, (x0 * B, int(y0) * B, int(z0) * B)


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


def _cell_mask(seen: np.ndarray) -> np.ndarray:
    """Cells (indexed by their max corner, as skimage's mask is) whose 8 corners are all observed."""
    cells = seen.copy()
    for axis in range(3):
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[axis] = slice(None, -1)
        hi[axis] = slice(1, None)
        shifted = np.zeros_like(cells)
        shifted[tuple(hi)] = cells[tuple(lo)] & cells[tuple(hi)]
        cells = shifted
    return cells


def _merge_slab_seams(verts: np.ndarray, faces: np.ndarray, planes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weld the vertices two slabs both produced on their shared x plane (bit-identical positions)."""
    if planes.size == 0 or faces.size == 0:
        return verts, _drop_degenerate(faces)
    on_seam = np.flatnonzero(np.isin(verts[:, 0], planes))
    remap = np.arange(verts.shape[0])
    if on_seam.size:
        _, first, inverse = np.unique(verts[on_seam], axis=0, return_index=True, return_inverse=True)
        remap[on_seam] = on_seam[first][inverse.ravel()]
    faces = _drop_degenerate(remap[faces])
    used = np.zeros(verts.shape[0], bool)
    used[faces.ravel()] = True
    new_index = np.cumsum(used) - 1
    return verts[used], new_index[faces]


def _drop_degenerate(faces: np.ndarray) -> np.ndarray:
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    return faces[keep]

