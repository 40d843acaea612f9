"""The figures of a reconstruction as small frozen dataclasses, and their one serialisation (metrics.json).

:func:`to_json` is the only place that turns them into JSON values: dataclasses become objects with
their field names as keys, numpy scalars and arrays become numbers and lists, NaN and infinity become
null, paths become strings. Two field markers shape the keys:

``optional()``
    The key is left out while the value is None (a timing of a step that did not run, a skip reason).
``product("name_skipped")``
    The figures of a product that may not exist: left out when the product does not exist, null
    (with ``name_skipped`` giving the reason code) when it exists but could not be measured.

Reasons are short codes (``SKIP_*``), never sentences.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.formats.io import atomic_write_text

__all__ = [
    "GB",
    "DistanceFigures",
    "SurfaceFigures",
    "MeshFigures",
    "DepthFrameFigures",
    "DepthSummary",
    "DepthFigures",
    "SourceFigures",
    "Evaluation",
    "Settings",
    "Sizes",
    "MemoryEstimate",
    "Timings",
    "ReconstructionMetrics",
    "to_json",
    "write_metrics",
]

GB = 1e9

SKIP_NOT_REQUESTED = "not_requested"
SKIP_NO_SCENE_FILE = "no_scene_file"
SKIP_SCENE_FILE_MISSING = "scene_file_missing"
SKIP_NO_SURFACE = "no_surface"
SKIP_NOT_PINHOLE = "camera_not_pinhole"
DISTANCE_METHOD = "bvh_exact_point_triangle"
"""Point-to-surface distance: the exact point-triangle distance to the closest triangle, found through
a bounding-volume hierarchy (:class:`pipeline.reconstruct.evaluate.SurfaceDistance`)."""


def optional() -> Any:
    """A field whose key metrics.json leaves out while it is None."""
    return field(default=None, metadata={"omit_none": True})


def product(skip_field: str) -> Any:
    """Figures of a product: key left out when None and ``skip_field`` is None too."""
    return field(default=None, metadata={"omit_none": True, "unless": skip_field})


# ----------------------------------------------------------------------------- surface figures

@dataclass(frozen=True)
class DistanceFigures:
    """Summary of a distance sample: millimetres, and the fraction below tau (all None when empty)."""

    count: int
    mean_mm: float | None
    median_mm: float | None
    p90_mm: float | None
    p99_mm: float | None
    max_mm: float | None
    fraction_below_tau: float | None


@dataclass(frozen=True)
class SurfaceFigures:
    """Accuracy, completeness, Chamfer ((mean acc + mean comp) / 2) and precision / recall / F-score."""

    tau_mm: float
    accuracy: DistanceFigures
    completeness: DistanceFigures
    chamfer_mm: float | None
    precision: float | None
    recall: float | None
    fscore: float | None


@dataclass(frozen=True)
class MeshFigures(SurfaceFigures):
    """:class:`SurfaceFigures` of a mesh, plus the fraction of seen source vertices within tau of it."""

    seen_source_vertices_within_tau: float | None = None

    @classmethod
    def of(cls, figures: SurfaceFigures, seen_source_vertices_within_tau: float | None) -> MeshFigures:
        values = {f.name: getattr(figures, f.name) for f in fields(SurfaceFigures)}
        return cls(**values, seen_source_vertices_within_tau=seen_source_vertices_within_tau)


@dataclass(frozen=True)
class DepthFrameFigures:
    """One frame's re-rendered mesh depth against its own depth (compare's figures)."""

    frame: int
    median_mm: float | None
    p99_mm: float | None
    iou: float | None
    both_pixels: int


@dataclass(frozen=True)
class DepthSummary:
    """Median over frames of the per-frame median and p99, mean and worst IoU."""

    frames: int
    median_mm: float | None
    p99_mm: float | None
    iou_mean: float | None
    iou_min: float | None


@dataclass(frozen=True)
class DepthFigures:
    summary: DepthSummary
    frames: tuple[DepthFrameFigures, ...]


@dataclass(frozen=True)
class SourceFigures:
    """The source surface the reconstruction is measured against, and how much of it the frames saw."""

    triangles: int
    area_m2: float
    samples: int
    samples_seen: int
    vertices: int
    vertices_seen: int
    visibility_frames: int
    visibility_tolerance_m: float


@dataclass(frozen=True)
class Evaluation:
    """Every product measured against the source scene (``mesh`` with method tsdf only)."""

    scene_file: str
    source: SourceFigures
    distance_method: str = DISTANCE_METHOD
    mesh: MeshFigures | None = product("mesh_skipped")
    mesh_skipped: str | None = optional()
    mesh_depth: DepthFigures | None = product("mesh_depth_skipped")
    mesh_depth_skipped: str | None = optional()
    cloud: SurfaceFigures | None = optional()
    voxels: SurfaceFigures | None = optional()

    def best(self) -> SurfaceFigures | None:
        """The headline figures: the mesh's, else the cloud's."""
        return self.mesh or self.cloud


# ----------------------------------------------------------------------------- the job's figures

@dataclass(frozen=True)
class Settings:
    """The values the job ran with, defaults resolved (metres)."""

    method: str
    voxel_size_m: float
    truncation_m: float
    stride: int
    frames_used: int
    min_depth_m: float
    max_depth_m: float | None
    empty_is_free: bool
    free_space: bool
    tsdf_layout: str | None
    tau_m: float


@dataclass(frozen=True)
class Sizes:
    """Element counts of the products (None for a product the method does not make)."""

    valid_depth_points: int
    cloud_points: int
    occupied_voxels: int | None = None
    free_voxels: int | None = None
    voxel_grid_shape: tuple[int, ...] | None = None
    tsdf_voxels: int | None = None
    tsdf_gb: float | None = None
    mesh_vertices: int | None = None
    mesh_faces: int | None = None


def _gigabytes() -> Any:
    return field(default=0.0, metadata={"divide_by": GB})


@dataclass(frozen=True)
class MemoryEstimate:
    """Bytes each planned part needs, and the memory available (written to metrics.json in GB).

    ``frame``, ``voxel_grid`` and ``cloud`` live through the whole job; the TSDF until its mesh is
    extracted, the evaluation's structures (source samples, distance hierarchies, rays) after that.
    """

    voxel_grid: float = _gigabytes()
    tsdf: float = _gigabytes()
    cloud: float = _gigabytes()
    frame: float = _gigabytes()
    mesh: float = _gigabytes()
    evaluation: float = _gigabytes()
    available: float | None = field(default=None, metadata={"divide_by": GB, "omit_none": True})

    @property
    def needed(self) -> float:
        """Bytes at the job's peak: the parts that live throughout, plus the larger of the two phases
        (TSDF + mesh while extracting, mesh + evaluation after)."""
        return self.voxel_grid + self.cloud + self.frame + self.mesh + max(self.tsdf, self.evaluation)

    def parts(self) -> list[tuple[str, float]]:
        """(name, bytes) of each planned part, in field order (``voxel grid``, ``tsdf``, ...)."""
        return [(f.name.replace("_", " "), getattr(self, f.name)) for f in fields(self) if f.name != "available"]


@dataclass(frozen=True)
class Timings:
    """Seconds per step (steps that did not run are left out)."""

    fusion_s: float
    tsdf_integration_s: float
    normals_s: float | None = optional()
    free_space_s: float | None = optional()
    marching_cubes_s: float | None = optional()
    evaluation_s: float | None = optional()


@dataclass(frozen=True)
class ReconstructionMetrics:
    """The content of metrics.json."""

    sequence: str
    options: Any
    settings: Settings
    sizes: Sizes
    memory_estimate_gb: MemoryEstimate
    files: dict[str, str]
    evaluation: Evaluation | None
    timings_s: Timings
    peak_memory_gb: float | None = optional()
    evaluation_skipped: str | None = optional()


# ----------------------------------------------------------------------------- serialisation

def _skip(obj: Any, f: Any, value: Any) -> bool:
    if value is not None or not f.metadata.get("omit_none"):
        return False
    unless = f.metadata.get("unless")
    return unless is None or getattr(obj, unless) is None


def to_json(value: Any) -> Any:
    """``value`` as plain JSON values (see the module docstring for the rules)."""
    if is_dataclass(value) and not isinstance(value, type):
        out = {}
        for f in fields(value):
            item = getattr(value, f.name)
            if _skip(value, f, item):
                continue
            if item is not None and "divide_by" in f.metadata:
                item = item / f.metadata["divide_by"]
            out[f.name] = to_json(item)
        return out
    if isinstance(value, dict):
        return {str(k): to_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [to_json(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, Path):
        return str(value)
    return value


def write_metrics(path: Path, metrics: ReconstructionMetrics) -> None:
    """metrics.json: sorted keys, two-space indent, atomically written."""
    atomic_write_text(path, json.dumps(to_json(metrics), indent=2, sort_keys=True) + "\n")
