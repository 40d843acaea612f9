"""Voxels: the voxel lattice, voxel-downsampled point clouds, normals, occupancy (and free space) grids.

The lattice
    Voxel ``(i, j, k)`` of size ``h`` covers ``[i h, (i + 1) h) x ...`` in world metres; its centre is
    ``(i + 0.5) h``. Every grid of this package (point cloud downsampling, occupancy, TSDF) uses this one
    lattice, so a grid is an integer ``offset`` (``origin = offset * h``, the min corner) and a shape.
Downsampling
    The points that fall into one voxel are replaced by their mean (position, colour, viewing
    direction): sums per packed integer key (``np.unique`` + ``np.bincount``, or the compiled hash
    table of :class:`PointAccumulator` frame by frame), so the result is deterministic (sorted by key)
    and independent of point order up to floating-point summation.
Normals
    Principal component analysis of the k nearest neighbours (scipy cKDTree): the eigenvector of the
    smallest eigenvalue of the neighbourhood covariance, flipped to face the cameras that saw the point.
Free space
    Voxels crossed by a camera ray before it reaches its surface (samples every h / 2 along each pixel's
    ray, stopping one voxel short of the measured point), so ``occupied``, ``free`` and "unknown"
    (neither) partition the grid.
"""
from __future__ import annotations

import io
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
import trimesh
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from pipeline import checks
from pipeline.errors import CamloopError
from pipeline.formats.io import atomic_write_bytes
from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.conventions import pixel_rays

__all__ = [
    "check_voxel_size",
    "voxel_indices",
    "pack_keys",
    "unpack_keys",
    "voxel_keys",
    "PointAccumulator",
    "voxel_downsample",
    "estimate_normals",
    "VoxelGrid",
    "grid_bytes",
    "occupancy_from_points",
    "occupied_centres",
    "carve_free_space",
    "voxel_cubes_mesh",
    "save_voxels",
    "load_voxels",
]

_KEY_BITS = 21
_KEY_BIAS = 1 << (_KEY_BITS - 1)  # voxel indices in [-2^20, 2^20) per axis: +-1 km at 1 mm voxels
_KEY_MASK = (1 << _KEY_BITS) - 1


def check_voxel_size(voxel_size: float, name: str = "voxel_size") -> float:
    """A voxel edge in metres: finite and > 0 (ValueError naming ``name`` otherwise)."""
    try:
        h = float(voxel_size)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a number of metres > 0, got {voxel_size!r}") from None
    if not (np.isfinite(h) and h > 0):
        raise ValueError(f"{name}: must be a number of metres > 0, got {voxel_size!r}")
    return h


def voxel_indices(points: ArrayLike, voxel_size: float) -> np.ndarray:
    """Lattice indices ``floor(p / h)`` of points.

    Parameters
    ----------
    points : (N, 3) float
    voxel_size : float

    Returns
    -------
    (N, 3) int64
    """
    return np.floor(np.asarray(points, dtype=np.float64) / voxel_size).astype(np.int64)


def pack_keys(ijk: np.ndarray) -> np.ndarray:
    """Pack (N, 3) int64 lattice indices into one sortable int64 key each (21 bits per axis)."""
    if ijk.size and (ijk.min() < -_KEY_BIAS or ijk.max() >= _KEY_BIAS):
        raise ValueError(f"points: voxel indices must be within +-{_KEY_BIAS} per axis at this voxel size, "
                         f"got [{ijk.min()}, {ijk.max()}]")
    b = ijk + _KEY_BIAS
    return (b[:, 0] << (2 * _KEY_BITS)) | (b[:, 1] << _KEY_BITS) | b[:, 2]


def unpack_keys(keys: np.ndarray) -> np.ndarray:
    """Inverse of :func:`pack_keys`: (N,) int64 -> (N, 3) int64."""
    keys = np.asarray(keys, dtype=np.int64)
    out = np.empty((keys.size, 3), np.int64)
    out[:, 0] = (keys >> (2 * _KEY_BITS)) & _KEY_MASK
    out[:, 1] = (keys >> _KEY_BITS) & _KEY_MASK
    out[:, 2] = keys & _KEY_MASK
    return out - _KEY_BIAS


def voxel_keys(points: ArrayLike, voxel_size: float) -> np.ndarray:
    """Packed lattice keys of points (see :func:`pack_keys`): (N,) int64."""
    return pack_keys(voxel_indices(points, voxel_size))


class PointAccumulator:
    """Running per-voxel means of points, colours and viewing directions (bounded by the voxel count).

    A compiled open-addressing hash table from packed lattice key to row: :meth:`add` folds a frame's
    points into their voxels' sums in one pass (no sort, no per-batch temporaries), and the properties
    give one row per occupied voxel sorted by key, so memory grows with the surface area seen, not
    with the number of frames, and the result is deterministic for a given order of points.

    Parameters
    ----------
    voxel_size : float
        Voxel edge, metres.
    offset : (3,) int, optional
        Lattice index subtracted before packing keys, so only the extent of the points (not their
        distance from the world origin) must fit the 21 bits per axis of :func:`pack_keys`.
    capacity : int, optional
        Rows to allocate up front (:meth:`estimate_bytes` sizes them); the table doubles when full.
    directions : bool
        Keep the viewing directions (False: :attr:`view_dirs` is all zero, 12 bytes a row less).
    """

    def __init__(self, voxel_size: float, offset: ArrayLike | None = None, capacity: int = 1024,
                 directions: bool = True) -> None:
        self.voxel_size = check_voxel_size(voxel_size)
        self._columns = 6 if directions else 3
        self.offset = np.zeros(3, np.int64) if offset is None else np.asarray(offset, dtype=np.int64).reshape(3)
        self._n = 0
        self._allocate(max(int(capacity), 16))

    @staticmethod
    def estimate_bytes(rows: int) -> int:
        """Bytes of an accumulator of ``rows`` rows: key, count, float64 point sums and float32 colour
        and direction sums (60 B; 48 without directions), two int32 hash slots (8 B); :meth:`take`
        frees them as it goes."""
        return int(rows) * (60 + 8)

    def _allocate(self, rows: int) -> None:
        n = self._n
        old = (self._keys[:n], self._count[:n], self._sum_points[:n], self._sum_other[:n]) if n else None
        self._keys = np.empty(rows, np.int64)
        self._count = np.zeros(rows, np.int32)
        self._sum_points = np.zeros((rows, 3), np.float64)
        # colour sums (exact to 2^24 / 255 points) and direction sums
        self._sum_other = np.zeros((rows, self._columns), np.float32)
        slots = 1 << int(np.ceil(np.log2(2 * rows)))
        self._table = np.full(slots, -1, np.int32)
        if old is not None:
            self._keys[:n], self._count[:n], self._sum_points[:n], self._sum_other[:n] = old
            _rehash(self._keys, n, self._table)

    def __len__(self) -> int:
        return self._n

    def _grow(self) -> None:
        """Double the rows, refused (CamloopError) before allocating when the memory is not there: the
        old and the new arrays are alive together while the rows are copied."""
        rows = 2 * self._keys.size
        need = self.estimate_bytes(rows) + self.estimate_bytes(self._keys.size)
        avail = checks.available_memory_bytes()
        if need > avail:
            raise CamloopError(f"the point cloud needs more voxels than planned ({self._n}); growing to {rows} rows "
                               f"needs about {need / 1e9:.3g} GB, more than the {avail / 1e9:.3g} GB available; "
                               f"use a larger --voxel", field="--voxel")
        self._allocate(rows)

    def add(self, points: ArrayLike, colors: ArrayLike | None = None, view_dirs: ArrayLike | None = None, *,
            camera_centre: ArrayLike | None = None) -> None:
        """Add points (N, 3) world, optional colours (N, 3) uint8 and unit directions towards their
        camera (or ``camera_centre`` (3,): the directions are computed from it)."""
        points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        n = points.shape[0]
        if n == 0:
            return
        ijk = voxel_indices(points, self.voxel_size) - self.offset  # the same floor(p / h) as everywhere
        if ijk.min() < -_KEY_BIAS or ijk.max() >= _KEY_BIAS:
            pack_keys(ijk)  # raises with the range
        rgb = np.zeros((1, 3), np.uint8) if colors is None else np.ascontiguousarray(colors, dtype=np.uint8)
        views = np.zeros((1, 3)) if view_dirs is None else np.ascontiguousarray(view_dirs, dtype=np.float64)
        centre = np.zeros(3) if camera_centre is None else np.asarray(camera_centre, dtype=np.float64).reshape(3)
        mode = 2 if camera_centre is not None else (1 if view_dirs is not None else 0)
        if self._columns == 3:
            mode = 0
        start = 0
        while start < n:
            start, self._n = _accumulate(points, ijk, rgb, colors is not None, views, mode, centre, start, self._keys,
                                         self._count, self._sum_points, self._sum_other, self._table, self._n)
            if start < n:
                self._grow()

    def _sorted(self) -> np.ndarray:
        return np.argsort(self._keys[:self._n], kind="stable")

    @property
    def keys(self) -> np.ndarray:
        """(M,) int64 packed keys of the occupied voxels, sorted."""
        return self._keys[:self._n][self._sorted()]

    def _mean(self, sums: np.ndarray, order: np.ndarray) -> np.ndarray:
        return sums[order] / self._count[order, None]

    @property
    def points(self) -> np.ndarray:
        """(M, 3) float64 mean position per occupied voxel."""
        return self._mean(self._sum_points, self._sorted())

    @property
    def colors(self) -> np.ndarray:
        """(M, 3) uint8 mean colour per occupied voxel."""
        return _mean_colors(self._mean(self._sum_other[:, :3], self._sorted()))

    @property
    def view_dirs(self) -> np.ndarray:
        """(M, 3) float64 mean direction from the points to the cameras that saw them (not normalised)."""
        return self._directions(self._sorted())

    def _directions(self, order: np.ndarray) -> np.ndarray:
        if self._columns == 3:
            return np.zeros((order.size, 3))
        return self._mean(self._sum_other[:, 3:], order).astype(np.float64)

    def take(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(points, colors, view_dirs, ijk) as the properties give them, freeing the accumulator's
        arrays as each is made (peak: the state plus one output); the accumulator is empty after."""
        order = self._sorted()
        self._table = None
        ijk = unpack_keys(self._keys[:self._n][order]) + self.offset
        self._keys = None
        points = self._mean(self._sum_points, order)
        self._sum_points = None
        colors = _mean_colors(self._mean(self._sum_other[:, :3], order))
        views = self._directions(order)
        self._sum_other = self._count = None
        self._n = 0
        self._allocate(16)
        return points, colors, views, ijk

    @property
    def ijk(self) -> np.ndarray:
        """(M, 3) int64 lattice indices of the occupied voxels."""
        return unpack_keys(self.keys) + self.offset


def _mean_colors(mean: np.ndarray) -> np.ndarray:
    """(M, 3) uint8 of mean colours (rounded to nearest)."""
    return np.clip(np.rint(mean), 0, 255).astype(np.uint8)


_HASH = np.uint64(0x9E3779B97F4A7C15)  # Fibonacci hashing


@numba.njit(cache=True, inline="always")
def _slot(key, mask):
    return np.int64((np.uint64(key) * _HASH) >> np.uint64(40)) & mask


@numba.njit(cache=True)
def _rehash(keys, n, table):
    """Insert rows 0..n-1 of ``keys`` into an empty ``table`` (-1 = free slot)."""
    mask = table.size - 1
    for r in range(n):
        s = _slot(keys[r], mask)
        while table[s] >= 0:
            s = (s + 1) & mask
        table[s] = r


@numba.njit(cache=True)
def _accumulate(points, ijk, rgb, has_rgb, views, mode, centre, start, keys, count, sum_points, sum_other, table,
                n):
    """Fold points ``start..`` into the rows; returns (next point, rows) - stops early when full.

    ``mode``: 0 no directions, 1 ``views`` per point, 2 unit direction from the point to ``centre``.
    """
    mask = table.size - 1
    bias = 1 << 20
    for p in range(start, points.shape[0]):
        key = ((ijk[p, 0] + bias) << 42) | ((ijk[p, 1] + bias) << 21) | (ijk[p, 2] + bias)
        s = _slot(key, mask)
        while table[s] >= 0 and keys[table[s]] != key:
            s = (s + 1) & mask
        r = table[s]
        if r < 0:
            if n == keys.size:
                return p, n
            r = n
            keys[r] = key
            table[s] = np.int32(r)
            n += 1
        count[r] += 1
        for c in range(3):
            sum_points[r, c] += points[p, c]
        if has_rgb:
            for c in range(3):
                sum_other[r, c] += rgb[p, c]
        if mode == 1:
            for c in range(3):
                sum_other[r, 3 + c] += views[p, c]
        elif mode == 2:
            dx = centre[0] - points[p, 0]
            dy = centre[1] - points[p, 1]
            dz = centre[2] - points[p, 2]
            norm = max(np.sqrt(dx * dx + dy * dy + dz * dz), 1e-12)
            sum_other[r, 3] += dx / norm
            sum_other[r, 4] += dy / norm
            sum_other[r, 5] += dz / norm
    return points.shape[0], n


def voxel_downsample(points: ArrayLike, voxel_size: float,
                     colors: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Average the points in each voxel (deterministic: output sorted by voxel key).

    Parameters
    ----------
    points : (N, 3) float
    voxel_size : float
        Voxel edge, metres (> 0).
    colors : (N, 3) uint8, optional

    Returns
    -------
    points : (M, 3) float64
        Mean point per occupied voxel.
    colors : (M, 3) uint8 or None
        Mean colour per occupied voxel (rounded).
    """
    acc = PointAccumulator(voxel_size)
    acc.add(points, colors)
    return acc.points, (acc.colors if colors is not None else None)


def estimate_normals(points: ArrayLike, k: int = 16, view_dirs: ArrayLike | None = None) -> np.ndarray:
    """Unit normals by PCA over the k nearest neighbours (scipy cKDTree).

    Parameters
    ----------
    points : (N, 3) float
    k : int
        Neighbourhood size (including the point itself), >= 3.
    view_dirs : (N, 3) float, optional
        Directions from each point towards a camera that saw it; normals are flipped so that
        ``dot(n, view_dir) >= 0`` (facing the camera). Without them the sign is arbitrary.

    Returns
    -------
    normals : (N, 3) float64
        Eigenvector of the smallest eigenvalue of each neighbourhood's covariance.
    """
    points = np.asarray(points, dtype=np.float64)
    if int(k) < 3:
        raise ValueError(f"k: must be >= 3 neighbours, got {k}")
    n = points.shape[0]
    if n < 3:
        return np.zeros((n, 3))
    k = min(int(k), n)
    _, idx = cKDTree(points).query(points, k=k, workers=-1)
    normals = np.empty((n, 3))
    for start in range(0, n, 1 << 18):  # chunks bound the (chunk, k, 3) temporaries
        sl = slice(start, min(n, start + (1 << 18)))
        nb = points[idx[sl]]
        nb -= nb.mean(axis=1, keepdims=True)
        cov = np.einsum("nki,nkj->nij", nb, nb)
        _, vecs = np.linalg.eigh(cov)  # ascending eigenvalues
        normals[sl] = vecs[:, :, 0]
    if view_dirs is not None:
        flip = np.einsum("ij,ij->i", normals, np.asarray(view_dirs, dtype=np.float64)) < 0
        normals[flip] *= -1.0
    return normals


# ----------------------------------------------------------------------------- occupancy grids

@dataclass
class VoxelGrid:
    """A dense occupancy grid on the lattice.

    Attributes
    ----------
    offset : (3,) int64
        Lattice index of voxel (0, 0, 0); ``origin = offset * voxel_size`` is the grid's min corner.
    voxel_size : float
        Edge, metres.
    occupancy : (nx, ny, nz) bool
        Voxels containing at least one back-projected point.
    free : (nx, ny, nz) bool or None
        Voxels some ray crossed before its surface (never occupied), when carved.
    colors : (M, 3) uint8 or None
        Mean colour of the occupied voxels, in ``np.argwhere(occupancy)`` order.
    """

    offset: np.ndarray
    voxel_size: float
    occupancy: np.ndarray
    free: np.ndarray | None = None
    colors: np.ndarray | None = None

    @property
    def origin(self) -> np.ndarray:
        """(3,) float64 world position of the grid's min corner."""
        return self.offset * self.voxel_size

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.occupancy.shape

    def centres(self, mask: np.ndarray | None = None) -> np.ndarray:
        """(M, 3) float64 world centres of the voxels of ``mask`` (default: occupied)."""
        ijk = np.argwhere(self.occupancy if mask is None else mask)
        return (ijk + self.offset + 0.5) * self.voxel_size


def occupied_centres(grid: VoxelGrid, ijk: np.ndarray) -> np.ndarray:
    """:meth:`VoxelGrid.centres` of a grid made by :func:`occupancy_from_points` from the unique,
    key-sorted lattice voxels ``ijk`` (M, 3): the same rows in the same order, without a pass over the
    dense grid (unless some of ``ijk`` fall outside it)."""
    ijk = np.asarray(ijk, dtype=np.int64).reshape(-1, 3)
    if ijk.size and (np.any(ijk.min(axis=0) < grid.offset) or np.any(ijk.max(axis=0) >= grid.offset + grid.shape)):
        return grid.centres()
    return (ijk + 0.5) * grid.voxel_size


def grid_bytes(shape: ArrayLike, free: bool = False) -> int:
    """Bytes of a dense occupancy grid (1 byte per voxel, twice with free space)."""
    return int(np.prod(np.asarray(shape, dtype=np.float64))) * (2 if free else 1)


def occupancy_from_points(ijk: ArrayLike, voxel_size: float, colors: ArrayLike | None = None,
                          offset: ArrayLike | None = None, shape: tuple[int, ...] | None = None) -> VoxelGrid:
    """Occupancy grid of occupied lattice voxels.

    Parameters
    ----------
    ijk : (M, 3) int
        Lattice indices of occupied voxels (e.g. :attr:`PointAccumulator.ijk`, or
        :func:`voxel_indices` of raw points; duplicates are fine).
    voxel_size : float
    colors : (M, 3) uint8, optional
        Colour per row of ``ijk`` (rows must be unique when given).
    offset, shape : optional
        Grid placement; default: the bounding box of ``ijk``.

    Returns
    -------
    VoxelGrid
    """
    h = check_voxel_size(voxel_size)
    ijk = np.asarray(ijk, dtype=np.int64).reshape(-1, 3)
    if offset is None:
        offset = ijk.min(axis=0) if ijk.size else np.zeros(3, np.int64)
    offset = np.asarray(offset, dtype=np.int64)
    local = ijk - offset
    if shape is None:
        shape = tuple(int(s) for s in (local.max(axis=0) + 1)) if ijk.size else (1, 1, 1)
    inside = np.all((local >= 0) & (local < np.asarray(shape)), axis=1)
    occ = np.zeros(shape, bool)
    occ[tuple(local[inside].T)] = True
    grid_colors = None
    if colors is not None:
        colors = np.asarray(colors, dtype=np.uint8)[inside]
        lin = np.ravel_multi_index(tuple(local[inside].T), shape)
        order = np.argsort(lin, kind="stable")  # argwhere order is row-major
        grid_colors = colors[order]
    return VoxelGrid(offset=offset, voxel_size=h, occupancy=occ, colors=grid_colors)


@numba.njit(parallel=True, cache=True, nogil=True)
def _carve(free, occupancy, lo, h, depth, rays, R, t, zmin, zmax, stride):
    """Mark voxels crossed by each pixel ray (from the camera to one voxel short of its surface)."""
    height, width = depth.shape
    nx, ny, nz = free.shape
    half = 0.5 * h
    for row in numba.prange((height + stride - 1) // stride):
        v = row * stride
        for u in range(0, width, stride):
            z = depth[v, u]
            p = v * width + u
            if not (z > zmin and z <= zmax) or rays[p, 0] != rays[p, 0]:
                continue
            # Ray from the camera centre t to the surface point, in world coordinates.
            dx = R[0, 0] * rays[p, 0] + R[0, 1] * rays[p, 1] + R[0, 2]
            dy = R[1, 0] * rays[p, 0] + R[1, 1] * rays[p, 1] + R[1, 2]
            dz = R[2, 0] * rays[p, 0] + R[2, 1] * rays[p, 1] + R[2, 2]
            length = z * np.sqrt(dx * dx + dy * dy + dz * dz)
            inv = 1.0 / np.sqrt(dx * dx + dy * dy + dz * dz)
            dx *= inv
            dy *= inv
            dz *= inv
            # Clip the segment [0, length - h] to the grid box (slab method) so outside samples cost nothing.
            s = 0.0
            s_end = length - h
            for axis in range(3):
                o = (t[0], t[1], t[2])[axis] / h - lo[axis]
                dd = (dx, dy, dz)[axis] / h
                n_axis = (nx, ny, nz)[axis]
                if abs(dd) < 1e-300:
                    if o < 0 or o >= n_axis:
                        s_end = -1.0
                    continue
                a = (0.0 - o) / dd
                b = (n_axis - o) / dd
                if a > b:
                    a, b = b, a
                s = max(s, a)
                s_end = min(s_end, b)
            while s < s_end:
                gx = (t[0] + s * dx) / h - lo[0]
                gy = (t[1] + s * dy) / h - lo[1]
                gz = (t[2] + s * dz) / h - lo[2]
                if gx >= 0 and gy >= 0 and gz >= 0 and gx < nx and gy < ny and gz < nz:
                    ix, iy, iz = int(gx), int(gy), int(gz)
                    if not occupancy[ix, iy, iz]:
                        free[ix, iy, iz] = True
                s += half


def carve_free_space(grid: VoxelGrid, depth: ArrayLike, intrinsics: Intrinsics, T_world_cam: ArrayLike, *,
                     min_depth: float = 0.0, max_depth: float = np.inf, pixel_stride: int = 1) -> None:
    """Mark the free voxels of ``grid`` seen by one depth frame (in place; allocates ``grid.free``).

    Parameters
    ----------
    grid : VoxelGrid
    depth : (H, W) float
        z metres, 0 = no surface (such pixels carve nothing: the ray's end is unknown).
    intrinsics : Intrinsics
    T_world_cam : (4, 4) float
    min_depth, max_depth : float
        Valid depth range (as for back-projection).
    pixel_stride : int
        Carve every ``pixel_stride``-th row and column (1 = every pixel).
    """
    if grid.free is None:
        grid.free = np.zeros(grid.shape, bool)
    depth = np.ascontiguousarray(depth, dtype=np.float32)
    T = np.asarray(T_world_cam, dtype=np.float64)
    _carve(grid.free, grid.occupancy, grid.offset.astype(np.float64), grid.voxel_size, depth,
           pixel_rays(intrinsics), np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]),
           float(min_depth), float(max_depth), int(pixel_stride))


# Unit cube corners and, per face direction, the quad (counter-clockwise seen from outside).
_FACES = (
    ((-1, 0, 0), ((0, 0, 0), (0, 0, 1), (0, 1, 1), (0, 1, 0))),
    ((1, 0, 0), ((1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 0, 1))),
    ((0, -1, 0), ((0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1))),
    ((0, 1, 0), ((0, 1, 0), (0, 1, 1), (1, 1, 1), (1, 1, 0))),
    ((0, 0, -1), ((0, 0, 0), (0, 1, 0), (1, 1, 0), (1, 0, 0))),
    ((0, 0, 1), ((0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1))),
)


def voxel_cubes_mesh(grid: VoxelGrid, mask: np.ndarray | None = None) -> trimesh.Trimesh:
    """A mesh of the voxels' cubes: only faces between a voxel of ``mask`` and one outside it.

    Parameters
    ----------
    grid : VoxelGrid
    mask : (nx, ny, nz) bool, optional
        Default: ``grid.occupancy``.

    Returns
    -------
    trimesh.Trimesh
        World coordinates; outward faces; vertex colours from ``grid.colors`` when present
        (each quad has its own 4 vertices, so colours stay per voxel).
    """
    occ = grid.occupancy if mask is None else np.asarray(mask, bool)
    padded = np.pad(occ, 1)
    color_lookup = None
    if grid.colors is not None and mask is None:
        color_lookup = np.zeros(occ.shape + (3,), np.uint8)
        color_lookup[occ] = grid.colors
    verts, faces, vcols = [], [], []
    n = 0
    for direction, quad in _FACES:
        d = np.asarray(direction)
        neighbour = padded[1 + d[0]:padded.shape[0] - 1 + d[0], 1 + d[1]:padded.shape[1] - 1 + d[1],
                           1 + d[2]:padded.shape[2] - 1 + d[2]]
        ijk = np.argwhere(occ & ~neighbour)
        if ijk.size == 0:
            continue
        corners = ijk[:, None, :] + np.asarray(quad)[None]  # (Q, 4, 3)
        verts.append(corners.reshape(-1, 3))
        base = n + 4 * np.arange(ijk.shape[0])[:, None]
        faces.append(np.concatenate([base + [0, 1, 2], base + [0, 2, 3]]))
        if color_lookup is not None:
            vcols.append(np.repeat(color_lookup[tuple(ijk.T)], 4, axis=0))
        n += 4 * ijk.shape[0]
    if not verts:
        return trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64), process=False)
    vertices = (np.concatenate(verts) + grid.offset) * grid.voxel_size
    mesh = trimesh.Trimesh(vertices, np.concatenate(faces), process=False)
    if vcols:
        mesh.visual.vertex_colors = np.concatenate(vcols)
    return mesh


def save_voxels(path: str | os.PathLike, grid: VoxelGrid) -> Path:
    """Write ``grid`` as a compressed .npz, atomically.

    Keys: ``origin`` (3,) float64 metres (min corner), ``offset`` (3,) int64 lattice index,
    ``voxel_size`` () float64, ``occupancy`` (nx, ny, nz) bool, and when present ``free``
    (nx, ny, nz) bool and ``colors`` (M, 3) uint8 (``np.argwhere(occupancy)`` order).
    """
    arrays = {"origin": grid.origin, "offset": grid.offset, "voxel_size": np.float64(grid.voxel_size),
              "occupancy": grid.occupancy}
    if grid.free is not None:
        arrays["free"] = grid.free
    if grid.colors is not None:
        arrays["colors"] = grid.colors
    buf = io.BytesIO()
    # np.savez_compressed's layout (a zip of .npy files) at zlib level 1: a dense grid is mostly runs
    # of zeros, which the fastest level packs nearly as well, several times faster than the default 6
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for name, value in arrays.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)
    return atomic_write_bytes(path, buf.getvalue())


def load_voxels(path: str | os.PathLike) -> VoxelGrid:
    """Read a grid written by :func:`save_voxels`."""
    with np.load(path) as data:
        return VoxelGrid(offset=data["offset"].astype(np.int64), voxel_size=float(data["voxel_size"]),
                         occupancy=data["occupancy"].astype(bool),
                         free=data["free"].astype(bool) if "free" in data else None,
                         colors=data["colors"] if "colors" in data else None)
