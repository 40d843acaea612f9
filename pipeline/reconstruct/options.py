"""The options of a reconstruction: one frozen dataclass, validated once on construction.

``camloop reconstruct`` builds it from its argparse namespace (:meth:`ReconstructOptions.from_namespace`,
each option's ``dest`` is the field's name), the job reads it, and metrics.json records it as given
(under ``"options"``). A new option is a field here, an argument in ``pipeline/cli/reconstruct.py`` and
its use; nothing in between changes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from pipeline.errors import CamloopError
from pipeline.geometry.camera import Intrinsics

from .tsdf import DEFAULT_TRUNCATION_VOXELS

__all__ = ["METHODS", "LAYOUTS", "ReconstructOptions"]

METHODS = ("tsdf", "voxels", "points")
"""tsdf: cloud + voxels + TSDF mesh; voxels: cloud + voxels; points: cloud only."""
LAYOUTS = ("auto", "dense", "sparse")
"""TSDF storage: a dense box, sparse blocks near the surface, or whichever has fewer blocks (auto)."""
DEFAULT_TAU_VOXELS = 2.0
"""Default F-score threshold in voxels."""


def _positive(value: Any, flag: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise CamloopError(f"must be a number > 0, got {value!r}", field=flag) from None
    if not (math.isfinite(v) and v > 0):
        raise CamloopError(f"must be a number > 0, got {value}", field=flag)
    return v


def _choice(value: Any, choices: tuple[str, ...], flag: str, wording: str) -> str:
    if value not in choices:
        raise CamloopError(f"must be {wording}, got {value!r}", field=flag)
    return value


def _stride(value: Any) -> int:
    try:
        ok = not isinstance(value, bool) and int(value) == value and int(value) >= 1
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise CamloopError(f"must be an integer >= 1, got {value}", field="--stride")
    return int(value)


def _depth_range(min_depth: Any, max_depth: Any) -> tuple[float, float | None]:
    try:
        lo = float(min_depth)
    except (TypeError, ValueError):
        lo = math.nan
    if not (math.isfinite(lo) and lo >= 0):
        raise CamloopError(f"must be a number >= 0, got {min_depth}", field="--min-depth")
    if max_depth is None:
        return lo, None
    try:
        hi = float(max_depth)
    except (TypeError, ValueError):
        hi = math.nan
    if not hi > lo:
        raise CamloopError(f"must be > --min-depth ({lo}), got {max_depth}", field="--max-depth")
    return lo, hi


@dataclass(frozen=True)
class ReconstructOptions:
    """What to reconstruct from a sequence and how (errors name the CLI option and the value).

    Attributes
    ----------
    voxel_size : float
        Voxel edge in metres (> 0): cloud downsampling, occupancy grid and TSDF.
    method : {"tsdf", "voxels", "points"}
        See :data:`METHODS`.
    truncation : float or None
        TSDF truncation in metres; None = ``DEFAULT_TRUNCATION_VOXELS`` voxels (:attr:`truncation_m`).
    stride : int
        Use every ``stride``-th frame.
    min_depth, max_depth : float, float or None
        Valid depth range ``(min_depth, max_depth]`` metres; max None = no upper limit.
    intrinsics : path, Intrinsics or None
        The camera (or a camera.json-style file) for folders without camera.json (TUM's own).
    scene : path or None
        Scene file to evaluate against; None = the one the sequence's manifest names.
    evaluate : bool
        Compare with the source scene when there is one.
    tau : float or None
        F-score threshold in metres; None = 2 voxels (:attr:`tau_m`).
    normals : bool
        PCA normals in cloud.ply (oriented towards the cameras).
    free_space : bool
        Also carve free space into the voxel grid.
    cubes, obj : bool
        Also write voxel_cubes.ply / mesh.obj.
    layout : {"auto", "dense", "sparse"}
        TSDF storage (auto: the sparse blocks unless the dense box has fewer).
    empty_is_free : bool or None
        Depth 0 = free ray for the TSDF; None = True for camloop-rendered sequences, else False.
    """

    voxel_size: float = 0.004
    method: str = "tsdf"
    truncation: float | None = None
    stride: int = 1
    min_depth: float = 0.0
    max_depth: float | None = None
    intrinsics: Path | Intrinsics | None = None
    scene: Path | None = None
    evaluate: bool = True
    tau: float | None = None
    normals: bool = False
    free_space: bool = False
    cubes: bool = False
    obj: bool = False
    layout: str = "auto"
    empty_is_free: bool | None = None

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        put("voxel_size", _positive(self.voxel_size, "--voxel"))
        _choice(self.method, METHODS, "--method", f"one of {', '.join(METHODS)}")
        if self.truncation is not None:
            put("truncation", _positive(self.truncation, "--truncation"))
        put("stride", _stride(self.stride))
        lo, hi = _depth_range(self.min_depth, self.max_depth)
        put("min_depth", lo)
        put("max_depth", hi)
        if self.tau is not None:
            put("tau", _positive(self.tau, "--tau"))
        _choice(self.layout, LAYOUTS, "--layout", "auto, dense or sparse")
        if self.intrinsics is not None and not isinstance(self.intrinsics, Intrinsics):
            put("intrinsics", Path(self.intrinsics))
        if self.scene is not None:
            put("scene", Path(self.scene))
        for name in ("evaluate", "normals", "free_space", "cubes", "obj"):
            put(name, bool(getattr(self, name)))
        if self.empty_is_free is not None:
            put("empty_is_free", bool(self.empty_is_free))

    @classmethod
    def from_namespace(cls, args: Any) -> ReconstructOptions:
        """The options from an argparse namespace whose ``dest`` names are the field names."""
        return cls(**{f.name: getattr(args, f.name) for f in fields(cls)})

    @property
    def truncation_m(self) -> float:
        """TSDF truncation in metres (the default resolved)."""
        return DEFAULT_TRUNCATION_VOXELS * self.voxel_size if self.truncation is None else self.truncation

    @property
    def tau_m(self) -> float:
        """F-score threshold in metres (the default resolved)."""
        return DEFAULT_TAU_VOXELS * self.voxel_size if self.tau is None else self.tau

    @property
    def max_depth_m(self) -> float:
        """Upper end of the valid depth range in metres (inf when unlimited)."""
        return math.inf if self.max_depth is None else self.max_depth
