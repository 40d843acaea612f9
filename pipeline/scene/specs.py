"""The scene file's sections as typed, immutable objects: what the schema produces, what the rest consumes.

:mod:`pipeline.scene.schema` validates a scene file (or a single section) and fills every default
into these frozen dataclasses, so their fields carry no defaults of their own: the schema is the one
defaults table (the scene file format, :mod:`pipeline.scene`). Code downstream (the trajectory
samplers, the sensor renderer, the noise models, the render job) reads them without re-checking.
Vectors are tuples of floats; ``None`` marks an optional key that was not given.

The depth camera's geometry is a :class:`pipeline.geometry.rig.DepthRig` (the one rig type,
``Scene.depth_rig``); :class:`DepthSensorSpec` carries the rest of the ``depth_sensor:`` section.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Literal

import numpy as np

from pipeline.checks import format_literal
from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.rig import DepthRig
from pipeline.scene.schema_capture import CaptureSpec

__all__ = [
    "Keyframe",
    "KeyframesTrajectory",
    "OrbitTrajectory",
    "SphereTrajectory",
    "RandomRotationTrajectory",
    "TrajectorySpec",
    "TRAJECTORY_TYPES",
    "MeshSpec",
    "SceneLight",
    "default_lights",
    "HoleFilling",
    "DepthSensorSpec",
    "LateralNoise",
    "AxialNoise",
    "QuantizationNoise",
    "GrazingDropout",
    "RangeDropout",
    "DarkDropout",
    "NoiseSpec",
    "NOISE_MODELS",
    "SceneFileSpec",
]

Vec3 = tuple[float, float, float]

# ----------------------------------------------------------------------------- trajectory


@dataclass(frozen=True)
class Keyframe:
    """A keyframe: a camera centre and exactly one orientation (a target or a quaternion).

    Attributes
    ----------
    position : (3,) camera centre in the world
    look_at : (3,) or None
        Target the camera looks at (upright with respect to the trajectory's ``up``).
    rotation_wxyz : (4,) or None
        ``R_world_cam`` as a unit Hamilton quaternion (w, x, y, z).
    """

    position: Vec3
    look_at: Vec3 | None
    rotation_wxyz: tuple[float, float, float, float] | None


@dataclass(frozen=True, kw_only=True)
class _TrajectoryCommon:
    """Keys every trajectory type has: ``frames`` N, ``fps``, ``t0`` (frame i at ``t0 + i / fps``), ``up``."""

    frames: int
    fps: float
    t0: float
    up: Vec3


@dataclass(frozen=True, kw_only=True)
class KeyframesTrajectory(_TrajectoryCommon):
    """``type: keyframes``: Slerp between keyframes, positions on a line or a Catmull-Rom spline
    (:func:`pipeline.scene.trajectory.keyframe_trajectory`)."""

    keyframes: tuple[Keyframe, ...]
    path: Literal["linear", "catmull_rom"]
    alpha: float
    constant_speed: bool


@dataclass(frozen=True, kw_only=True)
class OrbitTrajectory(_TrajectoryCommon):
    """``type: orbit``: a circle around ``center`` (:func:`pipeline.scene.trajectory.orbit`);
    ``look_at`` None looks at the centre."""

    radius: float
    center: Vec3
    height: float
    turns: float
    start_angle_deg: float
    look_at: Vec3 | None


@dataclass(frozen=True, kw_only=True)
class SphereTrajectory(_TrajectoryCommon):
    """``type: sphere``: random upright views on a shell (:func:`pipeline.scene.trajectory.sphere_views`)."""

    radius_min: float
    radius_max: float
    center: Vec3
    min_elevation_deg: float
    max_elevation_deg: float
    radius_distribution: Literal["volume", "uniform"]


@dataclass(frozen=True, kw_only=True)
class RandomRotationTrajectory(_TrajectoryCommon):
    """``type: random_rotation``: uniformly random orientations at one ``position``."""

    position: Vec3


TrajectorySpec = KeyframesTrajectory | OrbitTrajectory | SphereTrajectory | RandomRotationTrajectory

TRAJECTORY_TYPES: dict[str, type[_TrajectoryCommon]] = {
    "keyframes": KeyframesTrajectory,
    "orbit": OrbitTrajectory,
    "sphere": SphereTrajectory,
    "random_rotation": RandomRotationTrajectory,
}
"""The ``trajectory.type`` names and their spec classes (``keyframes`` when the key is missing)."""

# ----------------------------------------------------------------------------- meshes and lights


@dataclass(frozen=True, eq=False)
class MeshSpec:
    """One ``meshes:`` entry before its file is read (:func:`pipeline.scene.load_scene` reads it).

    Attributes
    ----------
    path : str
        As written in the file (relative to the scene file's folder, or absolute).
    name : str or None
        None: the file stem, made unique by the loader.
    scale : (3,) float, > 0
        Per-axis scale in the Z-up mesh frame.
    T_world_mesh : (4, 4) float64, read-only
    up : {"y", "z"} or None
        The file's up axis; None: by its format (glTF +Y, others +Z).
    color : (3,) or (4,) in [0, 1], or None
        Colour of the parts without a texture or vertex colours.
    """

    path: str
    name: str | None
    scale: Vec3
    T_world_mesh: np.ndarray
    up: Literal["y", "z"] | None
    color: tuple[float, ...] | None


@dataclass(frozen=True, eq=False)
class SceneLight:
    """A light. Conventions: lights shine along ``direction`` (unit), from ``position``.

    Attributes
    ----------
    type : {"directional", "point", "spot"}
    color : (3,) float64 in [0, 1]
    intensity : float
        pyrender's units: lux-like for directional lights, candela for point and spot lights.
    frame : {"world", "camera"}
        ``camera``: position and direction are in the camera frame (OpenCV axes) and the light
        moves with the camera.
    position : (3,) float64 or None
        None for a directional light given by direction only.
    direction : (3,) float64 unit or None (point lights)
    inner_cone, outer_cone : float
        Spot cone half-angles in radians (0 and pi/4 by default).
    range : float or None
        Distance beyond which point/spot lights have no effect (None: infinite).
    name : str or None
    """

    type: str
    color: np.ndarray
    intensity: float
    frame: str = "world"
    position: np.ndarray | None = None
    direction: np.ndarray | None = None
    inner_cone: float = 0.0
    outer_cone: float = math.pi / 4
    range: float | None = None
    name: str | None = None

    def __post_init__(self) -> None:
        if self.type not in ("directional", "point", "spot"):
            raise ValueError(f"type: must be 'directional', 'point' or 'spot', got {self.type!r}")
        if self.frame not in ("world", "camera"):
            raise ValueError(f"frame: must be 'world' or 'camera', got {self.frame!r}")
        set_ = object.__setattr__
        set_(self, "color", np.array(self.color, dtype=np.float64).reshape(3))
        if self.position is not None:
            set_(self, "position", np.array(self.position, dtype=np.float64).reshape(3))
        if self.direction is not None:
            d = np.array(self.direction, dtype=np.float64).reshape(3)
            n = float(np.linalg.norm(d))
            if not n > 0:
                raise ValueError(f"direction: must be non-zero, got {format_literal(d)}")
            set_(self, "direction", d / n)
        if self.type in ("directional", "spot") and self.direction is None:
            raise ValueError(f"direction: required for a {self.type} light")
        if self.type in ("point", "spot") and self.position is None:
            raise ValueError(f"position: required for a {self.type} light")
        if not (np.isfinite(self.intensity) and self.intensity > 0):
            raise ValueError(f"intensity: must be > 0, got {self.intensity}")


def default_lights() -> list[SceneLight]:
    """The rig used when the scene file has no ``lights``: no surface the camera sees is black.

    A directional headlight along the optical axis (camera frame, so it moves with the camera:
    every surface facing the camera is lit) plus three world directional lights from above and
    from different sides (shape cues that do not change from frame to frame).
    """
    return [
        SceneLight("directional", (1.0, 1.0, 1.0), 1.5, frame="camera", direction=(0.0, 0.0, 1.0),
                   name="headlight"),
        SceneLight("directional", (1.0, 0.97, 0.92), 2.0, direction=(-0.4, -0.3, -1.0), name="key"),
        SceneLight("directional", (0.9, 0.95, 1.0), 1.0, direction=(0.7, 0.2, -0.5), name="fill"),
        SceneLight("directional", (1.0, 1.0, 1.0), 0.6, direction=(0.1, 0.9, -0.3), name="back"),
    ]


# ----------------------------------------------------------------------------- depth sensor


@dataclass(frozen=True)
class HoleFilling:
    """``depth_sensor.hole_filling``: arguments of :func:`pipeline.render.rig.fill_holes`."""

    mode: Literal["farthest", "nearest"]
    size: int
    iterations: int


@dataclass(frozen=True)
class DepthSensorSpec:
    """The ``depth_sensor:`` section beside its geometry (``Scene.depth_rig``).

    Attributes
    ----------
    preset : str or None
        The preset the section started from (:data:`pipeline.scene.presets.DEPTH_SENSOR_PRESETS`).
    hole_filling : HoleFilling or None
        Applied to the aligned depth; None = off.
    """

    preset: str | None = None
    hole_filling: HoleFilling | None = None


# ----------------------------------------------------------------------------- noise


@dataclass(frozen=True)
class LateralNoise:
    """Edge jitter (:func:`pipeline.render.noise.add_lateral_noise`): pixels, ratio > 0."""

    a_px: float
    b_px: float
    edge_ratio: float


@dataclass(frozen=True)
class AxialNoise:
    """``sigma_z = a + b (z - z0)^2 + c / sqrt(z) theta^2 / (pi/2 - theta)^2`` metres
    (:func:`pipeline.render.noise.axial_sigma`)."""

    a: float
    b: float
    z0: float
    c: float


@dataclass(frozen=True)
class QuantizationNoise:
    """Disparity steps (:func:`pipeline.render.noise.quantize_disparity`); ``focal`` None = the depth
    camera's fx."""

    baseline: float
    subpixel: float
    focal: float | None


@dataclass(frozen=True)
class GrazingDropout:
    """0 beyond ``max_angle_deg`` between the surface normal and the ray."""

    max_angle_deg: float


@dataclass(frozen=True)
class RangeDropout:
    """0 outside ``[min, max]`` metres; ``max`` None = no upper limit."""

    min: float
    max: float | None


@dataclass(frozen=True)
class DarkDropout:
    """0 where the Rec. 709 luma of the depth camera's colour view is below ``threshold`` (in [0, 1])."""

    threshold: float


NoiseModel = LateralNoise | AxialNoise | QuantizationNoise | GrazingDropout | RangeDropout | DarkDropout


@dataclass(frozen=True)
class NoiseSpec:
    """The ``noise:`` section with its preset expanded: one entry per model, None = that model off.

    ``NoiseSpec()`` is "no noise" (the scene file has no ``noise:`` or turns every model off).

    Attributes
    ----------
    preset : str or None
        The preset the section started from (:data:`pipeline.scene.presets.NOISE_PRESETS`).
    seed : int or None
        None: the render job's ``--seed``.
    lateral, axial, quantization, grazing, range, dark
        The models' parameters, in the order :func:`pipeline.render.noise.apply_noise` runs them
        (:data:`NOISE_MODELS`).
    """

    preset: str | None = None
    seed: int | None = None
    lateral: LateralNoise | None = None
    axial: AxialNoise | None = None
    quantization: QuantizationNoise | None = None
    grazing: GrazingDropout | None = None
    range: RangeDropout | None = None
    dark: DarkDropout | None = None

    @property
    def enabled(self) -> bool:
        """True when at least one model is on."""
        return any(getattr(self, name) is not None for name in NOISE_MODELS)

    def models(self) -> dict[str, Any]:
        """The models that are on, name -> parameters, in :data:`NOISE_MODELS` order."""
        return {name: getattr(self, name) for name in NOISE_MODELS if getattr(self, name) is not None}


NOISE_MODELS: tuple[str, ...] = tuple(f.name for f in fields(NoiseSpec) if f.name not in ("preset", "seed"))
"""The noise models, in the order :func:`pipeline.render.noise.apply_noise` runs them (k = index + 1
names each one's random stream): lateral, axial, quantization, grazing, range, dark."""


# ----------------------------------------------------------------------------- the whole file


@dataclass(frozen=True, eq=False)
class SceneFileSpec:
    """A validated scene file before its mesh files are read.

    ``depth_rig`` and ``depth_sensor`` are both None without a ``depth_sensor:`` section;
    ``lights`` are :func:`~pipeline.scene.specs.default_lights` without a ``lights:`` section;
    ``outputs`` are the optional channels asked for (:mod:`pipeline.scene.schema_outputs`), ``()`` for none;
    ``capture`` the stereo, exposure and rolling-shutter keys (:mod:`pipeline.scene.schema_capture`).
    """

    meshes: tuple[MeshSpec, ...]
    camera: Intrinsics
    trajectory: TrajectorySpec
    lights: tuple[SceneLight, ...]
    background: tuple[float, ...]
    ambient: tuple[float, ...]
    depth_rig: DepthRig | None
    depth_sensor: DepthSensorSpec | None
    noise: NoiseSpec
    outputs: tuple[str, ...]
    capture: CaptureSpec = CaptureSpec()
