"""The job's evaluation step: each product of a reconstruction measured against the source scene.

The source mesh is sampled (about one sample per half-voxel square, capped), the samples and vertices
some frame saw are found (:func:`~.evaluate.visible_from_frames`), and each product gets accuracy /
completeness / F-score figures (:func:`~.evaluate.reconstruction_metrics`); the mesh is also
re-rendered from up to 12 poses, and the best product is drawn in error.png.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import trimesh

from .evaluate import (
    PointErrors,
    SurfaceDistance,
    error_picture,
    mesh_area,
    nearest_binned_distance,
    reconstruction_metrics,
    rerender_depth_figures,
    sample_surface,
    visible_from_frames,
)
from .metrics import (
    SKIP_NO_SURFACE,
    SKIP_NOT_PINHOLE,
    DepthFigures,
    Evaluation,
    MeshFigures,
    SourceFigures,
    SurfaceFigures,
)

if TYPE_CHECKING:
    from .job import Cloud
    from .plan import ReconstructPlan

__all__ = ["evaluate_products", "MAX_SOURCE_SAMPLES", "MAX_ACCURACY_POINTS"]

_MAX_VISIBILITY_FRAMES = 100
_MAX_RERENDER_FRAMES = 12
_MIN_SOURCE_SAMPLES = 20_000
MAX_SOURCE_SAMPLES = 500_000
MAX_ACCURACY_POINTS = 250_000  # reconstructed points measured per product (a fixed random subset beyond)
_PICTURE_MAX_WIDTH = 800


@dataclass(frozen=True)
class Source:
    """The source surface and the part of it the frames saw.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        World metres.
    samples : (S, 3) float64
        Area-uniform samples of the surface.
    seen : (S,) bool
        Samples some frame saw.
    seen_vertices : (V,) bool
        Vertices some frame saw.
    distance : SurfaceDistance
        Distance to the source surface.
    figures : SourceFigures
    """

    mesh: trimesh.Trimesh
    samples: np.ndarray
    seen: np.ndarray
    seen_vertices: np.ndarray
    distance: SurfaceDistance
    figures: SourceFigures


@dataclass(frozen=True)
class ErrorView:
    """What error.png draws: reconstructed points with their error, and the error of each source sample.

    Attributes
    ----------
    points : (M, 3) float64
    error : (M,) float64
        Distance to the source, metres.
    source_error : (S,) float64
        Distance of each source sample to the reconstruction; NaN where no frame saw it.
    """

    points: np.ndarray
    error: np.ndarray
    source_error: np.ndarray


def evaluate_products(plan: ReconstructPlan, mesh: trimesh.Trimesh | None, cloud: Cloud,
                      voxel_centres: Callable[[], np.ndarray] | None) -> tuple[Evaluation, bytes | None]:
    """Accuracy / completeness / F-score of each product, re-rendered depth, and the error picture.

    Parameters
    ----------
    plan : ReconstructPlan
        With a ``scene_path``.
    mesh : trimesh.Trimesh or None
        The TSDF mesh (method tsdf).
    cloud : Cloud
        The fused cloud (one point per occupied voxel, sorted by lattice key).
    voxel_centres : callable or None
        Makes the occupied voxels' centres (N, 3) float64 (:func:`~.voxels.occupied_centres`; method tsdf
        or voxels), one per cloud point, in the cloud's order: only when their turn comes.

    Returns
    -------
    (Evaluation, PNG bytes of error.png or None when no product has points)
    """
    from pipeline.scene import load_scene

    source = _source(plan, load_scene(plan.scene_path, allow_missing_textures=True).world_mesh())
    figures: dict[str, object] = {}
    view = None
    if mesh is not None and len(mesh.faces):
        to_mesh = SurfaceDistance(mesh)
        figures["mesh"], view = _mesh_figures(plan, mesh, to_mesh, source)
        figures.update(_mesh_depth(plan, to_mesh))
        del to_mesh
    elif mesh is not None:
        figures.update(mesh=None, mesh_skipped=SKIP_NO_SURFACE)
    for name, make in (("cloud", lambda: cloud.points), ("voxels", voxel_centres)):
        pts = make() if make is not None else None
        if pts is None or len(pts) == 0:
            continue
        # a voxel centre lies in its own voxel: the cloud's rows (no second (M, 3) index array)
        figures[name], points_view = _point_figures(plan, pts, cloud.ijk, source)
        del pts
        view = view or points_view
    evaluation = Evaluation(scene_file=str(plan.scene_path), source=source.figures, **figures)
    picture = _picture(plan, mesh, source, view, evaluation.best()) if view is not None else None
    return evaluation, picture


def _frames_spread(frames: np.ndarray, count: int) -> np.ndarray:
    """At most ``count`` of ``frames``, evenly spread, first and last included."""
    return frames[np.unique(np.linspace(0, len(frames) - 1, min(len(frames), count)).astype(int))]


def _source(plan: ReconstructPlan, mesh: trimesh.Trimesh) -> Source:
    """Sample the source surface and find what the frames saw of it."""
    seq, h, opts = plan.seq, plan.voxel_size, plan.options
    spacing = h / 2
    n_samples = int(min(MAX_SOURCE_SAMPLES, max(_MIN_SOURCE_SAMPLES, mesh.area / spacing ** 2)))
    samples, sample_faces = sample_surface(mesh, n_samples, seed=0)
    vis_frames = _frames_spread(plan.frames, _MAX_VISIBILITY_FRAMES)
    vis_tol = h
    # samples and vertices in one pass over the frames (each depth frame read once)
    points = np.concatenate([samples, mesh.vertices])
    normals = np.concatenate([np.asarray(mesh.face_normals)[sample_faces], mesh.vertex_normals])
    seen_all = visible_from_frames(points, normals, seq.T_world_cam[vis_frames],
                                   (seq.load_depth(i) for i in vis_frames), seq.intrinsics, vis_tol,
                                   min_depth=opts.min_depth, max_depth=opts.max_depth_m)
    seen, seen_vertices = seen_all[:n_samples], seen_all[n_samples:]
    figures = SourceFigures(triangles=int(len(mesh.faces)), area_m2=float(mesh.area), samples=n_samples,
                            samples_seen=int(seen.sum()), vertices=int(len(mesh.vertices)),
                            vertices_seen=int(seen_vertices.sum()), visibility_frames=int(len(vis_frames)),
                            visibility_tolerance_m=vis_tol)
    return Source(mesh=mesh, samples=samples, seen=seen, seen_vertices=seen_vertices,
                  distance=SurfaceDistance(mesh), figures=figures)


def _subsample(points: np.ndarray, n: int) -> np.ndarray:
    """At most ``n`` rows, a fixed (seeded) random subset, in their original order."""
    if len(points) <= n:
        return np.asarray(points)
    keep = np.sort(np.random.default_rng(0).choice(len(points), n, replace=False))
    return np.asarray(points)[keep]


def _source_error(source: Source, completeness: np.ndarray) -> np.ndarray:
    """(S,) float64: the completeness distances at the seen samples, NaN elsewhere."""
    error = np.full(source.samples.shape[0], np.nan)
    error[source.seen] = completeness
    return error


def _mesh_figures(plan: ReconstructPlan, mesh: trimesh.Trimesh, to_mesh: SurfaceDistance,
                  source: Source) -> tuple[MeshFigures, ErrorView]:
    tau = plan.options.tau_m
    acc_points = _subsample(mesh.vertices, MAX_ACCURACY_POINTS)
    acc = source.distance(acc_points)
    comp = to_mesh(source.samples[source.seen])
    vert_dist = to_mesh(source.mesh.vertices[source.seen_vertices])
    within = float(np.mean(vert_dist < tau)) if vert_dist.size else None
    figures = MeshFigures.of(reconstruction_metrics(acc, comp, tau), within)
    return figures, ErrorView(points=acc_points, error=acc, source_error=_source_error(source, comp))


def _mesh_depth(plan: ReconstructPlan, to_mesh: SurfaceDistance) -> dict[str, DepthFigures | str | None]:
    """``mesh_depth`` figures, or None with ``mesh_depth_skipped`` for a camera the renderer cannot draw."""
    seq, intr = plan.seq, plan.seq.intrinsics
    if intr.distortion is not None or intr.skew != 0:
        return {"mesh_depth": None, "mesh_depth_skipped": SKIP_NOT_PINHOLE}
    ids = _frames_spread(plan.frames, _MAX_RERENDER_FRAMES)
    return {"mesh_depth": rerender_depth_figures(to_mesh.bvh, intr, seq.T_world_cam[ids],
                                                 (seq.load_depth(i) for i in ids), ids)}


def _point_figures(plan: ReconstructPlan, points: np.ndarray, ijk: np.ndarray,
                   source: Source) -> tuple[SurfaceFigures, ErrorView]:
    """Figures of a point product (cloud or voxel centres, one per voxel ``ijk``); completeness by
    nearest point."""
    acc_points = _subsample(points, MAX_ACCURACY_POINTS)
    acc = source.distance(acc_points)
    comp = nearest_binned_distance(source.samples[source.seen], ijk, points, plan.voxel_size)
    figures = reconstruction_metrics(acc, comp, plan.options.tau_m)
    return figures, ErrorView(points=acc_points, error=acc, source_error=_source_error(source, comp))


def _picture(plan: ReconstructPlan, mesh: trimesh.Trimesh | None, source: Source, view: ErrorView,
             best: SurfaceFigures | None) -> bytes:
    """error.png from the middle frame (at most 800 pixels wide)."""
    seq, intr, tau = plan.seq, plan.seq.intrinsics, plan.options.tau_m
    view_index = int(plan.frames[len(plan.frames) // 2])
    pic_intr = intr
    if intr.width > _PICTURE_MAX_WIDTH:
        pic_intr = intr.resized(_PICTURE_MAX_WIDTH, max(1, round(intr.height * _PICTURE_MAX_WIDTH / intr.width)))
    title = seq.root.name
    if best is not None:
        title = (f"{seq.root.name}: frame {view_index}; median accuracy {best.accuracy.median_mm:.3g} mm, "
                 f"F-score {best.fscore:.3f} at tau = {tau * 1000:.3g} mm")
    area = mesh_area(mesh.vertices, mesh.faces) if mesh is not None and len(mesh.faces) else source.mesh.area
    source_errors = PointErrors(source.samples, view.source_error,
                                spacing=float(np.sqrt(source.mesh.area / len(source.samples))))
    recon_errors = PointErrors(view.points, view.error, spacing=float(np.sqrt(area / len(view.points))))
    return error_picture(source_errors, recon_errors, seq.T_world_cam[view_index], pic_intr, tau, title=title)
