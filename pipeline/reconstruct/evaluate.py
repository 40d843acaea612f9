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
    :class:`SurfaceDistance`: a scipy cKDTree over dense area-uniform surface samples (plus every
    face centroid and every vertex) finds candidate triangles; the exact
    point-triangle distance to the candidates' faces (Ericson's "Real-Time Collision Detection"
    5.1.5, a compiled loop) is the answer.
    It never underestimates, and it is exact whenever the closest triangle is among the candidates
    (the test suite checks it against trimesh's exact but slow ``proximity.closest_point``).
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
from pipeline.geometry.transforms import invert_transform

from .metrics import DepthFigures, DepthFrameFigures, DepthSummary, DistanceFigures, SurfaceFigures

__all__ = [
    "SurfaceDistance",
    "sample_surface",
    "visible_from_frames",
    "distance_figures",
    "reconstruction_metrics",
    "rerender_depth_figures",
    "PointErrors",
    "error_picture",
]

MM = 1000.0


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


@numba.njit(cache=True, fastmath=False, inline="always")
def _point_triangle_d2(px, py, pz, tri):
    """Squared distance from p to triangle tri (3, 3): Ericson, Real-Time Collision Detection, 5.1.5."""
    ax, ay, az = tri[0, 0], tri[0, 1], tri[0, 2]
    abx, aby, abz = tri[1, 0] - ax, tri[1, 1] - ay, tri[1, 2] - az
    acx, acy, acz = tri[2, 0] - ax, tri[2, 1] - ay, tri[2, 2] - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:  # vertex region A
        return apx * apx + apy * apy + apz * apz
    bpx, bpy, bpz = px - tri[1, 0], py - tri[1, 1], pz - tri[1, 2]
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:  # vertex region B
        return bpx * bpx + bpy * bpy + bpz * bpz
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:  # edge AB
        v = d1 / (d1 - d3) if d1 != d3 else 0.0  # (zero-length edge: A is the point)
        qx, qy, qz = ax + v * abx, ay + v * aby, az + v * abz
        return (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2
    cpx, cpy, cpz = px - tri[2, 0], py - tri[2, 1], pz - tri[2, 2]
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:  # vertex region C
        return cpx * cpx + cpy * cpy + cpz * cpz
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:  # edge AC
        w = d2 / (d2 - d6) if d2 != d6 else 0.0
        qx, qy, qz = ax + w * acx, ay + w * acy, az + w * acz
        return (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:  # edge BC
        den = (d4 - d3) + (d5 - d6)
        w = (d4 - d3) / den if den != 0.0 else 0.0
        qx = tri[1, 0] + w * (tri[2, 0] - tri[1, 0])
        qy = tri[1, 1] + w * (tri[2, 1] - tri[1, 1])
        qz = tri[1, 2] + w * (tri[2, 2] - tri[1, 2])
        return (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2
    denom = va + vb + vc
    if denom == 0.0:  # degenerate (zero-area) triangle: its vertex A is as good as any
        return apx * apx + apy * apy + apz * apz
    v = vb / denom
    w = vc / denom
    qx, qy, qz = ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w
    return (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2


@numba.njit(parallel=True, cache=True, nogil=True)
def _min_distance_to_candidates(points, candidates, triangles):
    """min over each row's candidate faces of the point-triangle distance: (N,) float64."""
    n, k = candidates.shape
    out = np.empty(n)
    for i in numba.prange(n):
        best = np.inf
        for j in range(k):
            d2 = _point_triangle_d2(points[i, 0], points[i, 1], points[i, 2], triangles[candidates[i, j]])
            if d2 < best:
                best = d2
        out[i] = math.sqrt(best)
    return out


class SurfaceDistance:
    """Unsigned distance from points to a triangle mesh (KD-tree candidates + exact triangle distance).

    Parameters
    ----------
    mesh : trimesh.Trimesh
    spacing : float
        Target distance between surface samples (metres); samples = area / spacing^2, capped.
    k : int
        Candidate samples per query (their faces are tested exactly).
    max_samples : int
        Cap on the number of random samples.
    seed : int
    """

    def __init__(self, mesh: trimesh.Trimesh, spacing: float, k: int = 16, max_samples: int = 2_000_000,
                 seed: int = 0):
        if not spacing > 0:
            raise ValueError(f"spacing: must be > 0, got {spacing}")
        self.triangles = np.ascontiguousarray(mesh.triangles, dtype=np.float64)
        if self.triangles.shape[0] == 0:
            raise ValueError("mesh: has no triangles")
        n = int(min(max_samples, max(1000, float(mesh.area) / spacing ** 2)))
        pts, faces = sample_surface(mesh, n, seed)
        vf = np.asarray(mesh.faces, dtype=np.int64)
        # Every face's centroid, and every vertex once tagged with one face that uses it.
        vert_face = np.full(len(mesh.vertices), -1, np.int64)
        vert_face[vf.ravel()] = np.repeat(np.arange(vf.shape[0]), 3)
        used = vert_face >= 0
        self.samples = np.concatenate([pts, self.triangles.mean(axis=1), np.asarray(mesh.vertices)[used]])
        self.sample_face = np.concatenate([faces, np.arange(vf.shape[0]), vert_face[used]])
        self.tree = cKDTree(self.samples)
        self.k = int(min(k, self.samples.shape[0]))

    def __call__(self, points: ArrayLike, chunk: int = 1 << 17) -> np.ndarray:
        """Distances (N,) float64 from ``points`` (N, 3) to the surface."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.empty(points.shape[0])
        for start in range(0, points.shape[0], chunk):
            q = points[start:start + chunk]
            _, idx = self.tree.query(q, k=self.k, workers=-1)
            idx = idx.reshape(q.shape[0], self.k)
            cand = np.ascontiguousarray(self.sample_face[idx], dtype=np.int64)
            out[start:start + chunk] = _min_distance_to_candidates(np.ascontiguousarray(q), cand, self.triangles)
        return out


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
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    seen = np.zeros(points.shape[0], bool)
    W, H = intrinsics.width, intrinsics.height
    for T, depth in zip(np.asarray(T_world_cam, dtype=np.float64), depth_frames):
        todo = np.flatnonzero(~seen)
        if todo.size == 0:
            break
        p = points[todo]
        uv, z = project(p, invert_transform(T), intrinsics)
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


def rerender_depth_figures(mesh: trimesh.Trimesh, intrinsics: Intrinsics, T_world_cam: ArrayLike,
                           depth_frames: Iterable[np.ndarray], frame_ids: Iterable[int]) -> DepthFigures:
    """Re-render ``mesh`` from the given poses and compare its depth with the frames' depth.

    Uses :class:`pipeline.render.Renderer` and the compare tool's figures
    (:func:`pipeline.compare.metrics.depth_statistics`, :func:`~pipeline.compare.metrics.silhouette_statistics`)
    with the original frame as the reference.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        World metres.
    intrinsics : Intrinsics
        Pinhole (the renderer draws no distortion or skew).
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
    from pipeline.render.renderer import Renderer

    per_frame = []
    with Renderer([mesh], intrinsics) as renderer:
        for i, T, depth in zip(frame_ids, np.asarray(T_world_cam), depth_frames):
            z_mesh = renderer.render_depth(T)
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
    uv, z = project(np.asarray(points, dtype=np.float64), invert_transform(T_world_cam), intrinsics)
    ok = np.isfinite(uv).all(axis=1) & (z > 0)
    iu = np.floor(uv[ok, 0] + 0.5).astype(np.int64)
    iv = np.floor(uv[ok, 1] + 0.5).astype(np.int64)
    z, values = z[ok], np.asarray(values, dtype=np.float64)[ok]
    radius = 1
    if spacing is not None and z.size:
        radius = int(np.clip(np.ceil(0.5 * intrinsics.fx * spacing / np.median(z)), 1, 8))
    offsets = np.arange(-radius, radius + 1)
    du, dv = np.meshgrid(offsets, offsets)
    iu = (iu[:, None] + du.ravel()).ravel()
    iv = (iv[:, None] + dv.ravel()).ravel()
    z = np.repeat(z, du.size)
    values = np.repeat(values, du.size)
    inside = (iu >= 0) & (iv >= 0) & (iu < W) & (iv < H)
    pix = iv[inside] * W + iu[inside]
    z, values = z[inside], values[inside]
    order = np.lexsort((z, pix))  # nearest first within each pixel
    pix, values = pix[order], values[order]
    first = np.flatnonzero(np.r_[True, pix[1:] != pix[:-1]])
    image = np.full(H * W, np.nan)
    image[pix[first]] = values[first]
    return image.reshape(H, W)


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
