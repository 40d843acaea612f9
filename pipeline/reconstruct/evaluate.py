"""Evaluation of a reconstruction against the scene the frames were rendered from.

Figures (the usual multi-view stereo ones: DTU, Tanks and Temples; Knapitsch et al. 2017)
    accuracy       distance from each reconstructed point (mesh vertex, or cloud point) to the source
                   surface;
    completeness   distance from each *seen* source surface sample to the reconstruction, where seen
                   means visible in at least one depth frame (it projects into the image, faces the
                   camera, and its z agrees with the frame's depth at that pixel within ``visibility_tol``):
                   what no frame saw cannot be reconstructed and is not held against it;
    chamfer        (mean accuracy + mean completeness) / 2 (DTU's "overall");
    precision / recall / F-score at tau: the fractions of accuracy / completeness distances < tau and
                   their harmonic mean (tau defaults to 2 voxels).
Point-to-surface distance
    :class:`SurfaceDistance`: the exact point-triangle distance (Ericson's "Real-Time Collision
    Detection" 5.1.5) to the closest triangle, found through a bounding-volume hierarchy
    (:mod:`.bvh`); the test suite checks it against trimesh's exact but slow per-triangle loop.
Depth agreement
    The reconstructed mesh re-rendered from the sequence's poses (pipeline.render.renderer) against the frames'
    depth, with the figures of the compare tool (pipeline.compare.metrics): median / p99 |dz| where
    both see a surface, and the IoU of the "sees a surface" masks.
"""
from __future__ import annotations

import io
import math
from collections.abc import Iterable
from dataclasses import dataclass

import numba
import numpy as np
import trimesh
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from pipeline.geometry.camera import Intrinsics, project
from pipeline.geometry.conventions import pixel_rays
from pipeline.geometry.transforms import invert_transform

from .bvh import TriangleBVH
from .metrics import DepthFigures, DepthFrameFigures, DepthSummary, DistanceFigures, SurfaceFigures

__all__ = [
    "SurfaceDistance",
    "evaluation_bytes",
    "mesh_area",
    "nearest_binned_distance",
    "sample_surface",
    "visible_from_frames",
    "distance_figures",
    "reconstruction_metrics",
    "rerender_depth_figures",
    "PointErrors",
    "error_picture",
]

MM = 1000.0
_SPLAT_CHUNK = 1 << 16
_VISIBILITY_CHUNK = 1 << 16


def mesh_area(vertices: ArrayLike, faces: ArrayLike) -> float:
    """Surface area of a triangle mesh (one compiled pass; no trimesh per-face caches)."""
    return float(_mesh_area(np.ascontiguousarray(vertices, dtype=np.float64), np.ascontiguousarray(faces)))


@numba.njit(cache=True, nogil=True)
def _mesh_area(vertices, faces):
    area = 0.0
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        ux, uy, uz = vertices[b, 0] - vertices[a, 0], vertices[b, 1] - vertices[a, 1], vertices[b, 2] - vertices[a, 2]
        vx, vy, vz = vertices[c, 0] - vertices[a, 0], vertices[c, 1] - vertices[a, 1], vertices[c, 2] - vertices[a, 2]
        area += 0.5 * math.sqrt((uy * vz - uz * vy) ** 2 + (uz * vx - ux * vz) ** 2 + (ux * vy - uy * vx) ** 2)
    return area


def sample_surface(mesh: trimesh.Trimesh, count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Area-uniform random points on a mesh (deterministic for a seed).

    Returns
    -------
    points : (count, 3) float64
    face_index : (count,) int64
        The triangle each point lies on.
    """
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    if tri.shape[0] == 0 or count <= 0:
        return np.zeros((0, 3)), np.zeros(0, np.int64)
    rng = np.random.default_rng(seed)
    area = np.asarray(mesh.area_faces, dtype=np.float64)
    cdf = np.cumsum(area)
    face = np.minimum(np.searchsorted(cdf, rng.random(count) * cdf[-1], side="right"), tri.shape[0] - 1)
    r1, r2 = rng.random(count), rng.random(count)
    flip = r1 + r2 > 1  # fold the unit square onto the triangle (uniform barycentric coordinates)
    r1[flip], r2[flip] = 1 - r1[flip], 1 - r2[flip]
    t = tri[face]
    points = t[:, 0] + r1[:, None] * (t[:, 1] - t[:, 0]) + r2[:, None] * (t[:, 2] - t[:, 0])
    return points, face.astype(np.int64)


# Working bytes per element of the evaluation's parts (counted generously: arrays and their temporaries).
_SAMPLE_BYTES = 200  # a source sample: position, normal, face, visibility, its completeness distance
_QUERY_BYTES = 96  # a distance query: point, Morton code and order, distance, face, closest point
_SOURCE_TRIANGLE_BYTES = 400  # the source mesh, its trimesh caches and its (split) hierarchy
_RAY_BYTES = 160  # a pixel of a re-rendered frame: directions, hits, depth and figures
_BINNED_POINT_BYTES = 64  # a point product's point: voxel centre, lattice index, its column index entry


def evaluation_bytes(n_points: float, n_mesh_vertices: float, intrinsics: Intrinsics, n_source_triangles: float,
                     n_samples: float, n_queries: float) -> float:
    """Bytes the evaluation holds at its peak, besides the products themselves.

    Parameters
    ----------
    n_points : float
        Cloud points (= occupied voxels): the voxel centres and the lattice keys of the nearest-point search.
    n_mesh_vertices : float
        Of the TSDF mesh (0 without one; ~2 faces per vertex): its distance hierarchy.
    intrinsics : Intrinsics
        The frames' camera (one re-rendered frame at a time).
    n_source_triangles, n_samples, n_queries : float
        The source mesh, its surface samples, and the reconstructed points measured per product.
    """
    mesh = TriangleBVH.estimate_bytes(n_mesh_vertices, 2 * n_mesh_vertices) if n_mesh_vertices else 0
    return (n_points * _BINNED_POINT_BYTES + mesh + n_source_triangles * _SOURCE_TRIANGLE_BYTES
            + n_samples * _SAMPLE_BYTES + n_queries * _QUERY_BYTES + intrinsics.width * intrinsics.height * _RAY_BYTES)


@numba.njit(cache=True, inline="always")
def _find_row(starts, kz, ny, a, b, c):
    """Row of lattice voxel (a, b, c) (grid-relative) among the points, -1 when absent: the rows of
    column (a, b) are ``starts[a ny + b] ..`` (sorted by k), binary-searched for c."""
    col = a * ny + b
    lo, hi = starts[col], starts[col + 1]
    while lo < hi:
        mid = (lo + hi) >> 1
        if kz[mid] < c:
            lo = mid + 1
        else:
            hi = mid
    return lo if lo < starts[col + 1] and kz[lo] == c else -1


@numba.njit(parallel=True, cache=True, nogil=True)
def _nearest_binned(queries, starts, kz, shape, points, h, offset, max_shell, out):
    """Distance from each query to the nearest point, points binned one per voxel (columns (i, j) of
    the grid ``shape`` relative to ``offset``, see :func:`_find_row`), searching shells of voxels
    outwards: after shell r every point not yet seen lies at least r h away, so the search stops once
    the best is within that. Queries with nothing within ``max_shell`` shells get inf."""
    nx, ny, nz = shape[0], shape[1], shape[2]
    for i in numba.prange(queries.shape[0]):
        qx, qy, qz = queries[i, 0], queries[i, 1], queries[i, 2]
        cx = int(math.floor(qx / h)) - offset[0]
        cy = int(math.floor(qy / h)) - offset[1]
        cz = int(math.floor(qz / h)) - offset[2]
        best = np.inf
        for r in range(max_shell + 1):
            for dx in range(-r, r + 1):
                a = cx + dx
                if a < 0 or a >= nx:
                    continue
                for dy in range(-r, r + 1):
                    b = cy + dy
                    if b < 0 or b >= ny:
                        continue
                    edge = dx == -r or dx == r or dy == -r or dy == r
                    step = 1 if edge else 2 * r  # inside the shell's faces only z = +-r is on it
                    for dz in range(-r, r + 1, max(step, 1)):
                        c = cz + dz
                        if c < 0 or c >= nz:
                            continue
                        row = _find_row(starts, kz, ny, a, b, c)
                        if row >= 0:
                            d2 = (points[row, 0] - qx) ** 2 + (points[row, 1] - qy) ** 2 + (points[row, 2] - qz) ** 2
                            best = min(best, d2)
            if best <= (r * h) ** 2:
                break
        out[i] = math.sqrt(best) if best <= (max_shell * h) ** 2 else np.inf


def nearest_binned_distance(queries: ArrayLike, ijk: ArrayLike, points: ArrayLike, voxel_size: float,
                            max_shell: int = 4) -> np.ndarray:
    """Exact distance from each query to the nearest of ``points``, one point per lattice voxel.

    Parameters
    ----------
    queries : (N, 3) float
    ijk : (M, 3) int
        Lattice voxel of each point (docs/CONVENTIONS.md lattice), unique, in lexicographic (i, j, k)
        order (the :func:`~.voxels.pack_keys` order :class:`~.voxels.PointAccumulator` keeps).
    points : (M, 3) float
        Each inside its voxel (a voxel's mean point or its centre).
    voxel_size : float
    max_shell : int
        Voxel shells searched around each query; queries with nothing that close go to a KD-tree.

    Returns
    -------
    (N,) float64
    """
    queries = np.ascontiguousarray(queries, dtype=np.float64).reshape(-1, 3)
    ijk = np.asarray(ijk, dtype=np.int64).reshape(-1, 3)
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.full(queries.shape[0], np.inf)
    if points.shape[0] == 0 or queries.shape[0] == 0:
        return out
    offset = ijk.min(axis=0)
    local = ijk - offset
    shape = local.max(axis=0) + 1
    column = local[:, 0] * shape[1] + local[:, 1]
    if shape[0] * shape[1] <= 8 * len(ijk) + (1 << 20) and np.all(np.diff(column) >= 0):
        starts = np.zeros(shape[0] * shape[1] + 1, np.int64)
        np.cumsum(np.bincount(column, minlength=shape[0] * shape[1]), out=starts[1:])
        _nearest_binned(queries, starts, local[:, 2].astype(np.int32), shape, points, float(voxel_size), offset,
                        int(max_shell), out)
    far = np.flatnonzero(~np.isfinite(out))
    if far.size:  # far from every point (or a grid too sparse for the column index): a KD-tree
        out[far] = cKDTree(points).query(queries[far], workers=-1)[0]
    return out


class SurfaceDistance:
    """Exact distance from points to a triangle mesh (:class:`~.bvh.TriangleBVH`).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        At least one triangle.
    """

    def __init__(self, mesh: trimesh.Trimesh) -> None:
        if len(mesh.faces) == 0:
            raise ValueError("mesh: has no triangles")
        self.bvh = TriangleBVH(mesh.vertices, mesh.faces)

    def __call__(self, points: ArrayLike) -> np.ndarray:
        """Distances (N,) float64 from ``points`` (N, 3) to the surface."""
        return self.bvh.query(points)[0]

    def signed(self, points: ArrayLike) -> np.ndarray:
        """(N,) float64 distances, negative behind the closest triangle (against its winding)."""
        return self.bvh.signed_distance(points)


def visible_from_frames(points: ArrayLike, normals: ArrayLike | None, T_world_cam: ArrayLike,
                        depth_frames: Iterable[ArrayLike], intrinsics: Intrinsics, tol: float, *,
                        min_depth: float = 0.0, max_depth: float = np.inf) -> np.ndarray:
    """Which surface points some depth frame saw (z-test against the frame's depth).

    Parameters
    ----------
    points : (N, 3) float
        World points on the source surface.
    normals : (N, 3) float or None
        Their surface normals; when given, a point must also face the camera
        (``dot(n, camera_centre - p) > 0``).
    T_world_cam : (F, 4, 4) float
    depth_frames : iterable of (H, W) float
        The frames' depth (z metres, 0 = none), in the order of ``T_world_cam``.
    intrinsics : Intrinsics
    tol : float
        |z_point - depth| below which the pixel is taken to show the point (metres).
    min_depth, max_depth : float
        Valid depth range.

    Returns
    -------
    seen : (N,) bool
    """
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    seen = np.zeros(points.shape[0], bool)
    W, H = intrinsics.width, intrinsics.height
    pinhole = intrinsics.distortion is None
    if pinhole:
        cam = np.array([intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy, intrinsics.skew])
        face = np.zeros((1, 3)) if normals is None else np.ascontiguousarray(normals, dtype=np.float64)
    for T, depth in zip(np.asarray(T_world_cam, dtype=np.float64), depth_frames):
        if pinhole:
            T_cam_world = invert_transform(T)
            _see_pinhole(points, face, normals is not None, T_cam_world[:3, :3].copy(), T_cam_world[:3, 3].copy(),
                         T[:3, 3].copy(), cam, np.ascontiguousarray(depth, dtype=np.float64), float(min_depth),
                         float(max_depth), float(tol), seen)
            continue
        todo_all = np.flatnonzero(~seen)
        if todo_all.size == 0:
            break
        T_cam_world = invert_transform(T)
        for start in range(0, todo_all.size, _VISIBILITY_CHUNK):  # bounded temporaries
            todo = todo_all[start:start + _VISIBILITY_CHUNK]
            p = points[todo]
            uv, z = project(p, T_cam_world, intrinsics)
            iu = np.floor(uv[:, 0] + 0.5)
            iv = np.floor(uv[:, 1] + 0.5)
            ok = np.isfinite(iu) & np.isfinite(iv) & (z > 0) & (iu >= 0) & (iv >= 0) & (iu < W) & (iv < H)
            sel = np.flatnonzero(ok)
            d = np.asarray(depth)[iv[sel].astype(np.int64), iu[sel].astype(np.int64)]
            hit = (d > min_depth) & (d <= max_depth) & (np.abs(d - z[sel]) < tol)
            if normals is not None:
                n = np.asarray(normals, dtype=np.float64)[todo[sel]]
                hit &= np.einsum("ij,ij->i", n, T[:3, 3] - p[sel]) > 0
            seen[todo[sel[hit]]] = True
    return seen


@numba.njit(parallel=True, cache=True, nogil=True)
def _see_pinhole(points, normals, use_normals, R, t, centre, cam, depth, min_depth, max_depth, tol, seen):
    """:func:`visible_from_frames` for one pinhole frame: marks ``seen`` (the same tests, compiled)."""
    H, W = depth.shape
    fx, fy, cx, cy, skew = cam[0], cam[1], cam[2], cam[3], cam[4]
    for i in numba.prange(points.shape[0]):
        if seen[i]:
            continue
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        z = R[2, 0] * px + R[2, 1] * py + R[2, 2] * pz + t[2]
        if not z > 0.0:
            continue
        x = (R[0, 0] * px + R[0, 1] * py + R[0, 2] * pz + t[0]) / z
        y = (R[1, 0] * px + R[1, 1] * py + R[1, 2] * pz + t[1]) / z
        iu = math.floor(fx * x + skew * y + cx + 0.5)
        iv = math.floor(fy * y + cy + 0.5)
        if not (0 <= iu < W and 0 <= iv < H):
            continue
        d = depth[int(iv), int(iu)]
        if not (d > min_depth and d <= max_depth and abs(d - z) < tol):
            continue
        if use_normals and not (normals[i, 0] * (centre[0] - px) + normals[i, 1] * (centre[1] - py)
                                + normals[i, 2] * (centre[2] - pz)) > 0.0:
            continue
        seen[i] = True


def distance_figures(distances: ArrayLike, tau: float) -> DistanceFigures:
    """mean / median / p90 / p99 / max (mm) and the fraction below ``tau`` of a distance sample.

    Parameters
    ----------
    distances : (N,) float
        Metres.
    tau : float
        Threshold, metres.
    """
    d = np.asarray(distances, dtype=np.float64)
    if d.size == 0:
        return DistanceFigures(count=0, mean_mm=None, median_mm=None, p90_mm=None, p99_mm=None, max_mm=None,
                               fraction_below_tau=None)
    return DistanceFigures(count=int(d.size), mean_mm=float(d.mean() * MM), median_mm=float(np.median(d) * MM),
                           p90_mm=float(np.percentile(d, 90) * MM), p99_mm=float(np.percentile(d, 99) * MM),
                           max_mm=float(d.max() * MM), fraction_below_tau=float(np.mean(d < tau)))


def reconstruction_metrics(accuracy: ArrayLike, completeness: ArrayLike, tau: float) -> SurfaceFigures:
    """Accuracy, completeness, Chamfer and F-score figures from the two distance samples (metres).

    Parameters
    ----------
    accuracy : (N,) float
        Distances from the reconstruction's points to the source surface.
    completeness : (M,) float
        Distances from the seen source samples to the reconstruction.
    tau : float
        F-score threshold, metres.

    Returns
    -------
    SurfaceFigures
        ``tau_mm``, ``accuracy`` and ``completeness`` (:func:`distance_figures`), ``chamfer_mm``
        ((mean accuracy + mean completeness) / 2), ``precision``, ``recall``, ``fscore``.
    """
    acc = distance_figures(accuracy, tau)
    comp = distance_figures(completeness, tau)
    p, r = acc.fraction_below_tau, comp.fraction_below_tau
    chamfer = None if acc.mean_mm is None or comp.mean_mm is None else (acc.mean_mm + comp.mean_mm) / 2
    fscore = None if p is None or r is None else (0.0 if p + r == 0 else 2 * p * r / (p + r))
    return SurfaceFigures(tau_mm=float(tau * MM), accuracy=acc, completeness=comp, chamfer_mm=chamfer,
                          precision=p, recall=r, fscore=fscore)


def _median_or_none(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def rerender_depth_figures(surface: TriangleBVH, intrinsics: Intrinsics, T_world_cam: ArrayLike,
                           depth_frames: Iterable[np.ndarray], frame_ids: Iterable[int]) -> DepthFigures:
    """Re-render a mesh from the given poses and compare its depth with the frames' depth.

    The mesh's depth is ray cast through every pixel centre (its hierarchy's
    :meth:`~.bvh.TriangleBVH.cast`, float64: what a rasteriser samples, without drawing millions of
    triangles in software) and compared with the compare tool's figures
    (:func:`pipeline.compare.metrics.depth_statistics`, :func:`~pipeline.compare.metrics.silhouette_statistics`)
    with the original frame as the reference.

    Parameters
    ----------
    surface : TriangleBVH
        The mesh's hierarchy (world metres).
    intrinsics : Intrinsics
    T_world_cam : (F, 4, 4) float
    depth_frames : iterable of (H, W) float
        The frames' depth, in the order of ``T_world_cam``.
    frame_ids : iterable of int
        Their indices in the sequence (recorded per frame).

    Returns
    -------
    DepthFigures
        ``frames`` (per frame: index, median_mm, p99_mm, iou, both_pixels) and ``summary`` (median over
        frames of the per-frame median and p99, mean IoU, worst IoU).
    """
    from pipeline.compare.metrics import depth_statistics, silhouette_statistics

    rays = pixel_rays(intrinsics)  # (x, y, 1): the ray parameter is the depth along the optical axis
    valid = np.isfinite(rays).all(axis=1)
    rays = np.where(valid[:, None], rays, 0.0)
    per_frame = []
    for i, T, depth in zip(frame_ids, np.asarray(T_world_cam, dtype=np.float64), depth_frames):
        t, _ = surface.cast(T[:3, 3], rays @ T[:3, :3].T)
        z_mesh = np.where(valid & np.isfinite(t), t, 0.0).reshape(intrinsics.height, intrinsics.width)
        ds = depth_statistics(depth, z_mesh)
        ss = silhouette_statistics(depth, z_mesh)
        per_frame.append(DepthFrameFigures(frame=int(i), median_mm=ds.median_mm, p99_mm=ds.p99_mm,
                                           iou=ss.iou_all, both_pixels=ds.count))
    ious = [f.iou for f in per_frame]
    summary = DepthSummary(frames=len(per_frame),
                           median_mm=_median_or_none([f.median_mm for f in per_frame if f.median_mm is not None]),
                           p99_mm=_median_or_none([f.p99_mm for f in per_frame if f.p99_mm is not None]),
                           iou_mean=float(np.mean(ious)) if ious else None,
                           iou_min=float(np.min(ious)) if ious else None)
    return DepthFigures(summary=summary, frames=tuple(per_frame))


# ----------------------------------------------------------------------------- picture

def _splat(points, values, T_world_cam, intrinsics: Intrinsics, spacing: float | None = None):
    """z-buffered splat of points -> (H, W) values, NaN where empty.

    Each point covers a square of (2 r + 1)^2 pixels, r from the points' ``spacing`` (metres) at their
    median depth (so a sparse sampling still closes up), 1 pixel when not given.
    """
    H, W = intrinsics.height, intrinsics.width
    points = np.asarray(points, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    T_cam_world = invert_transform(T_world_cam)
    radius = 1
    if spacing is not None and len(points):
        z_all = points @ T_cam_world[2, :3] + T_cam_world[2, 3]
        z_front = z_all[z_all > 0]
        if z_front.size:
            radius = int(np.clip(np.ceil(0.5 * intrinsics.fx * spacing / np.median(z_front)), 1, 8))
        del z_all, z_front
    image = np.full((H, W), np.nan)
    zbuf = np.full((H, W), np.inf)
    for start in range(0, len(points), _SPLAT_CHUNK):  # projected a chunk at a time: bounded temporaries
        uv, z = project(points[start:start + _SPLAT_CHUNK], T_cam_world, intrinsics)
        ok = np.isfinite(uv).all(axis=1) & (z > 0)
        iu = np.floor(uv[ok, 0] + 0.5).astype(np.int64)
        iv = np.floor(uv[ok, 1] + 0.5).astype(np.int64)
        _zbuffer_squares(iu, iv, z[ok], values[start:start + _SPLAT_CHUNK][ok], radius, zbuf, image)
    return image


@numba.njit(cache=True, nogil=True)
def _zbuffer_squares(iu, iv, z, values, radius, zbuf, image):
    """Each point's value into the (2 radius + 1)^2 pixels around (iu, iv) where it is the nearest so far
    (the first point wins a tie)."""
    H, W = image.shape
    for n in range(iu.shape[0]):
        for dv in range(-radius, radius + 1):
            v = iv[n] + dv
            if v < 0 or v >= H:
                continue
            for du in range(-radius, radius + 1):
                u = iu[n] + du
                if 0 <= u < W and z[n] < zbuf[v, u]:
                    zbuf[v, u] = z[n]
                    image[v, u] = values[n]


@dataclass(frozen=True)
class PointErrors:
    """Points to draw coloured by an error.

    Attributes
    ----------
    points : (N, 3) float64
        World points.
    error : (N,) float64
        Metres; NaN for points no frame saw (drawn grey).
    spacing : float or None
        Typical distance between neighbouring points (metres), to size the splats.
    """

    points: np.ndarray
    error: np.ndarray
    spacing: float | None = None


def error_picture(source: PointErrors, recon: PointErrors, T_world_cam: ArrayLike, intrinsics: Intrinsics,
                  tau: float, title: str = "") -> bytes:
    """PNG bytes: the source (coloured by distance to the reconstruction; grey = never seen) beside the
    reconstruction (coloured by distance to the source), seen from ``T_world_cam``, one colour scale
    0 .. tau in mm.

    Parameters
    ----------
    source : PointErrors
        Source surface samples and their distance to the reconstruction.
    recon : PointErrors
        Reconstructed points (mesh vertices or cloud points) and their distance to the source surface.
    T_world_cam : (4, 4) float
        The viewpoint.
    intrinsics : Intrinsics
        The picture's camera (the sequence's, or a smaller one).
    tau : float
        F-score threshold, metres.
    title : str
    """
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    vmax = tau * MM
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad=(1.0, 1.0, 1.0))
    src_all = _splat(source.points, np.where(np.isfinite(source.error), source.error * MM, -1.0), T_world_cam,
                     intrinsics, source.spacing)
    rec = _splat(recon.points, np.asarray(recon.error) * MM, T_world_cam, intrinsics, recon.spacing)
    unseen = src_all < 0
    src = np.where(unseen, np.nan, src_all)
    fig = Figure(figsize=(11, 4.6), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    for ax, img, name in ((axes[0], src, "source: distance to reconstruction"),
                          (axes[1], rec, "reconstruction: distance to source")):
        im = ax.imshow(np.ma.masked_invalid(img), cmap=cmap, vmin=0.0, vmax=vmax, interpolation="nearest")
        ax.set_title(name, fontsize=10)
        ax.set_axis_off()
    grey = np.zeros(unseen.shape + (4,))
    grey[unseen] = (0.6, 0.6, 0.6, 1.0)
    axes[0].imshow(grey, interpolation="nearest")
    fig.colorbar(im, ax=list(axes), shrink=0.8, label=f"mm (tau = {tau * MM:.3g} mm; grey: no frame saw it)")
    if title:
        fig.suptitle(title, fontsize=10)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()
