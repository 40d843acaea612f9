"""The scene file's schema: pydantic models (private) that check every key once and fill every default.

The models mirror the file format (:mod:`pipeline.scene` documents it); each produces the frozen
spec of its section (:mod:`pipeline.scene.specs`). Unknown keys are errors at every level, with a
did-you-mean hint. Messages are worded by :mod:`pipeline.scene.schema_errors`.

Public entry points: :func:`validate_scene_file` (a whole file's mapping, used by
:func:`pipeline.scene.load_scene`), :func:`validate_trajectory` and :func:`validate_noise` (one
section, e.g. for :meth:`pipeline.scene.Scene.from_meshes` or tests).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    Field,
    Strict,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from pipeline.checks import MAX_IMAGE_SIDE, check_image_size, format_literal
from pipeline.errors import CamloopError
from pipeline.geometry.camera import Intrinsics, look_at_degeneracy
from pipeline.geometry.rig import DepthRig
from pipeline.geometry.rotations import matrix_from_quaternion
from pipeline.geometry.transforms import check_rigid_transform, transform_from
from pipeline.render.lens import check_distortion_folds
from pipeline.scene.presets import DEPTH_SENSOR_PRESETS, NOISE_PRESETS
from pipeline.scene.schema_capture import CameraCaptureKeys, SceneCaptureKeys, capture_spec
from pipeline.scene.schema_errors import error_from_validation, first_message, key_error
from pipeline.scene.schema_outputs import Outputs
from pipeline.scene.schema_types import (
    RGB,
    RGBA,
    Bool,
    Coord,
    NonNeg,
    Num,
    PosCoord,
    PosNum,
    Section,
    Side,
    Str,
    Unit,
    Vec3,
    Vec4,
    distortion_length,
    unit_quaternion,
)
from pipeline.scene.specs import (
    NOISE_MODELS,
    TRAJECTORY_TYPES,
    AxialNoise,
    DarkDropout,
    DepthSensorSpec,
    GrazingDropout,
    HoleFilling,
    Keyframe,
    KeyframesTrajectory,
    LateralNoise,
    MeshSpec,
    NoiseSpec,
    OrbitTrajectory,
    QuantizationNoise,
    RandomRotationTrajectory,
    RangeDropout,
    SceneFileSpec,
    SceneLight,
    SphereTrajectory,
    TrajectorySpec,
    default_lights,
)

__all__ = [
    "validate_scene_file",
    "validate_trajectory",
    "validate_noise",
    "MAX_FRAMES",
    "DEFAULT_AMBIENT",
    "DEFAULT_BACKGROUND",
]

MAX_FRAMES = 100_000
DEFAULT_AMBIENT = (0.3, 0.3, 0.3)
DEFAULT_BACKGROUND = (0.0, 0.0, 0.0, 1.0)

def _tuple(value: Sequence[float] | None) -> tuple[float, ...] | None:
    return None if value is None else tuple(value)




def _norm(v: Sequence[float]) -> float:
    return math.sqrt(sum(c * c for c in v))


def _sub(a: Sequence[float], b: Sequence[float]) -> list[float]:
    return [x - y for x, y in zip(a, b)]


def _parallel(d: Sequence[float], up: Sequence[float]) -> bool:
    """The viewing direction ``d`` is parallel to ``up`` (camera.look_at's rule)."""
    return bool(look_at_degeneracy(np.zeros(3), d, up)[1])


def _same_point(a: Sequence[float], b: Sequence[float]) -> bool:
    """``a`` equals ``b`` (camera.look_at's rule for a target equal to the eye)."""
    return bool(look_at_degeneracy(b, a, [0.0, 0.0, 1.0])[0])


# ----------------------------------------------------------------------------- meshes, camera


class _Pose(Section):
    translation: Vec3 = [0.0, 0.0, 0.0]
    rotation_wxyz: Vec4 = [1.0, 0.0, 0.0, 0.0]

    @field_validator("rotation_wxyz")
    @classmethod
    def _unit(cls, value: list[float]) -> list[float]:
        return unit_quaternion(value)

    def matrix(self) -> np.ndarray:
        """(4, 4) float64 ``T_a_b`` of the pose (the quaternion normalised exactly)."""
        q = np.asarray(self.rotation_wxyz, dtype=np.float64)
        return transform_from(matrix_from_quaternion(q / np.linalg.norm(q)),
                              np.asarray(self.translation, dtype=np.float64))


class _Mesh(Section):
    path: Str
    name: Str | None = None
    scale: Any = 1.0
    pose: _Pose | None = None
    up: Literal["y", "z"] | None = None
    color: RGBA | None = None

    @field_validator("scale")
    @classmethod
    def _scale(cls, value: Any) -> Any:
        items = value if isinstance(value, list) else [value]
        ok = len(items) in (1, 3) if isinstance(value, list) else True
        ok = ok and all(isinstance(s, (int, float)) and not isinstance(s, bool) for s in items)
        if not ok:
            raise ValueError("must be a number or a list [sx, sy, sz] of 3 numbers")
        if not all(math.isfinite(s) and s > 0 for s in items):
            raise ValueError("must be finite and > 0")
        return value

    @field_validator("up", mode="before")
    @classmethod
    def _lower_up(cls, value: Any) -> Any:
        return value.lower() if isinstance(value, str) else value

    def spec(self) -> MeshSpec:
        scale = np.broadcast_to(np.asarray(self.scale, dtype=np.float64), (3,))
        T_world_mesh = np.eye(4) if self.pose is None else self.pose.matrix()
        T_world_mesh.setflags(write=False)
        return MeshSpec(path=self.path, name=self.name, scale=tuple(float(s) for s in scale),
                        T_world_mesh=T_world_mesh, up=self.up, color=_tuple(self.color))


class _Camera(Section, CameraCaptureKeys):
    width: Side
    height: Side
    fx: PosNum
    fy: PosNum | None = None
    cx: Num | None = None
    cy: Num | None = None
    skew: Num = 0.0
    distortion: list[Num] | None = None

    @field_validator("distortion")
    @classmethod
    def _distortion(cls, value: list[float] | None) -> list[float] | None:
        return distortion_length(value)


def _intrinsics(section: _Camera | _DepthSensor, file: str | None, key: str) -> Intrinsics:
    """The section's camera with fy = fx and a centred principal point by default; the lens must not
    fold the image. Errors name ``key`` and the sub-key."""
    width, height = section.width, section.height
    try:
        check_image_size(width, height, key)
    except CamloopError as err:
        raise CamloopError(err.message, file=file, field=key) from None
    try:
        intr = Intrinsics(width, height, section.fx, section.fx if section.fy is None else section.fy,
                          (width - 1) / 2.0 if section.cx is None else section.cx,
                          (height - 1) / 2.0 if section.cy is None else section.cy,
                          distortion=section.distortion, skew=section.skew)
        check_distortion_folds(intr)
    except CamloopError as err:
        raise CamloopError(err.message, file=file, field=key + (f".{err.field}" if err.field else "")) from None
    except ValueError as err:
        raise CamloopError(str(err), file=file, field=key) from None
    return intr


# ----------------------------------------------------------------------------- trajectory


class _Keyframe(Section):
    position: Vec3
    look_at: Vec3 | None = None
    rotation_wxyz: Vec4 | None = None

    @field_validator("rotation_wxyz")
    @classmethod
    def _unit(cls, value: list[float] | None) -> list[float] | None:
        return value if value is None else unit_quaternion(value)

    @model_validator(mode="after")
    def _one_orientation(self) -> _Keyframe:
        if (self.look_at is None) == (self.rotation_wxyz is None):
            raise key_error((), "give exactly one of look_at or rotation_wxyz")
        if self.look_at is not None and _same_point(self.look_at, self.position):
            raise key_error(("look_at",), f"equals position {format_literal(self.position)}")
        return self

    def spec(self) -> Keyframe:
        return Keyframe(tuple(self.position), _tuple(self.look_at), _tuple(self.rotation_wxyz))


class _Trajectory(Section):
    type: Str = "keyframes"
    frames: Annotated[int, Strict(), Field(ge=1, le=MAX_FRAMES)] = 60
    fps: PosNum = 30.0
    t0: Num = 0.0
    up: Vec3 = [0.0, 0.0, 1.0]

    @field_validator("up")
    @classmethod
    def _nonzero_up(cls, value: list[float]) -> list[float]:
        if _norm(value) == 0.0:
            raise ValueError("must be non-zero")
        return value

    def _common(self) -> dict[str, Any]:
        return {"frames": self.frames, "fps": self.fps, "t0": self.t0, "up": tuple(self.up)}


class _KeyframesTrajectory(_Trajectory):
    keyframes: Annotated[list[_Keyframe], Field(min_length=1)]
    path: Literal["linear", "catmull_rom"] = "catmull_rom"
    alpha: Annotated[float, Strict(), Field(ge=0, le=1)] = 0.5
    constant_speed: Bool = False

    @model_validator(mode="after")
    def _upright(self) -> _KeyframesTrajectory:
        for k, key in enumerate(self.keyframes):
            if key.look_at is not None:
                d = _sub(key.look_at, key.position)
                if _parallel(d, self.up):
                    raise key_error(("keyframes", k, "look_at"), f"direction {format_literal(d)} from position "
                                                                f"is parallel to up {format_literal(self.up)}")
        return self

    def spec(self) -> KeyframesTrajectory:
        return KeyframesTrajectory(**self._common(), keyframes=tuple(k.spec() for k in self.keyframes),
                                   path=self.path, alpha=self.alpha, constant_speed=self.constant_speed)


class _OrbitTrajectory(_Trajectory):
    radius: PosCoord
    center: Vec3 = [0.0, 0.0, 0.0]
    height: Coord = 0.5
    turns: Num = 1.0
    start_angle_deg: Num = 0.0
    look_at: Vec3 | None = None

    def spec(self) -> OrbitTrajectory:
        return OrbitTrajectory(**self._common(), radius=self.radius, center=tuple(self.center), height=self.height,
                               turns=self.turns, start_angle_deg=self.start_angle_deg, look_at=_tuple(self.look_at))


class _SphereTrajectory(_Trajectory):
    radius_min: PosCoord
    radius_max: PosCoord
    center: Vec3 = [0.0, 0.0, 0.0]
    min_elevation_deg: Annotated[float, Strict(), Field(ge=-90, le=90)] = -90.0
    max_elevation_deg: Annotated[float, Strict(), Field(ge=-90, le=90)] = 90.0
    radius_distribution: Literal["volume", "uniform"] = "volume"

    @model_validator(mode="after")
    def _ordered(self) -> _SphereTrajectory:
        if self.radius_min > self.radius_max:
            raise key_error(("radius_min",), f"must be <= radius_max {format_literal(self.radius_max)}, "
                                             f"got {format_literal(self.radius_min)}")
        if self.min_elevation_deg > self.max_elevation_deg:
            raise key_error(("min_elevation_deg",),
                            f"must be <= max_elevation_deg {format_literal(self.max_elevation_deg)}, "
                            f"got {format_literal(self.min_elevation_deg)}")
        if self.min_elevation_deg == self.max_elevation_deg and abs(self.max_elevation_deg) == 90.0:
            raise key_error(("max_elevation_deg",), f"equals min_elevation_deg {format_literal(self.min_elevation_deg)}"
                                                    " at a pole: every view looks along up")
        return self

    def spec(self) -> SphereTrajectory:
        return SphereTrajectory(**self._common(), radius_min=self.radius_min, radius_max=self.radius_max,
                                center=tuple(self.center), min_elevation_deg=self.min_elevation_deg,
                                max_elevation_deg=self.max_elevation_deg,
                                radius_distribution=self.radius_distribution)


class _RandomRotationTrajectory(_Trajectory):
    position: Vec3 = [0.0, 0.0, 0.0]

    def spec(self) -> RandomRotationTrajectory:
        return RandomRotationTrajectory(**self._common(), position=tuple(self.position))


_TRAJECTORY_MODELS: dict[str, type[_Trajectory]] = {
    "keyframes": _KeyframesTrajectory,
    "orbit": _OrbitTrajectory,
    "sphere": _SphereTrajectory,
    "random_rotation": _RandomRotationTrajectory,
}
assert list(_TRAJECTORY_MODELS) == list(TRAJECTORY_TYPES)


def validate_trajectory(section: Any, file: str | None = None) -> TrajectorySpec:
    """A ``trajectory:`` section (a mapping) as its typed spec, every default filled in.

    Raises
    ------
    CamloopError
        ``file: trajectory.<key path>: what, got X``.
    """
    if not isinstance(section, dict):
        raise CamloopError(f"must be a mapping, got {format_literal(section)}", file=file, field="trajectory")
    kind = section.get("type", "keyframes")
    if not isinstance(kind, str) or kind not in _TRAJECTORY_MODELS:
        raise CamloopError(f"must be one of {', '.join(_TRAJECTORY_MODELS)}, got {format_literal(kind)}",
                           file=file, field="trajectory.type")
    try:
        model = _TRAJECTORY_MODELS[kind].model_validate(section)
    except ValidationError as exc:
        raise error_from_validation(exc, file, ("trajectory",)) from None
    return model.spec()


# ----------------------------------------------------------------------------- lights


class _Light(Section):
    type: Literal["directional", "point", "spot"]
    name: Str | None = None
    color: RGB = [1.0, 1.0, 1.0]
    intensity: PosNum | None = None
    frame: Literal["world", "camera"] = "world"
    position: Vec3 | None = None
    direction: Vec3 | None = None
    look_at: Vec3 | None = None
    inner_cone_deg: Annotated[float, Strict(), Field(ge=0, lt=90)] | None = None
    outer_cone_deg: Annotated[float, Strict(), Field(gt=0, le=90)] | None = None
    range: PosNum | None = None

    def cone_deg(self) -> tuple[float, float]:
        """Spot cone half-angles (inner, outer) in degrees, 0 and 45 by default."""
        return (0.0 if self.inner_cone_deg is None else self.inner_cone_deg,
                45.0 if self.outer_cone_deg is None else self.outer_cone_deg)

    def _refuse(self, keys: tuple[str, ...]) -> None:
        for key in keys:
            if getattr(self, key) is not None:
                raise key_error((key,), f"not used by a {self.type} light, got {format_literal(getattr(self, key))}")

    @model_validator(mode="after")
    def _per_type(self) -> _Light:
        kind = self.type
        if self.direction is not None and self.look_at is not None:
            raise key_error(("look_at",), "give direction or look_at, not both")
        if self.direction is not None and _norm(self.direction) == 0.0:
            raise key_error(("direction",), "must be non-zero, got [0, 0, 0]")
        if self.look_at is not None:
            if self.position is None:
                raise key_error(("position",), "required with look_at")
            if _same_point(self.look_at, self.position):
                raise key_error(("look_at",), f"equals position {format_literal(self.position)}")
        if kind == "directional":
            if self.direction is None and self.look_at is None:
                raise key_error(("direction",), "required for a directional light (or position + look_at)")
            self._refuse(("range", "inner_cone_deg", "outer_cone_deg"))
        if kind in ("point", "spot") and self.position is None:
            raise key_error(("position",), f"required for a {kind} light")
        if kind == "point":
            self._refuse(("direction", "look_at", "inner_cone_deg", "outer_cone_deg"))
        if kind == "spot":
            if self.direction is None and self.look_at is None:
                raise key_error(("direction",), "required for a spot light (or look_at)")
            inner, outer = self.cone_deg()
            if not inner < outer:
                raise key_error(("inner_cone_deg",), f"must be < outer_cone_deg {format_literal(outer)}, "
                                                     f"got {format_literal(inner)}")
        return self

    def spec(self) -> SceneLight:
        direction = self.direction if self.look_at is None else _sub(self.look_at, self.position)
        inner, outer = self.cone_deg()
        return SceneLight(
            type=self.type,
            color=self.color,
            intensity=(3.0 if self.type == "directional" else 10.0) if self.intensity is None else self.intensity,
            frame=self.frame,
            position=self.position,
            direction=direction,
            inner_cone=math.radians(inner),
            outer_cone=math.radians(outer),
            range=self.range,
            name=self.name,
        )


# ----------------------------------------------------------------------------- depth sensor


def _preset_error(value: Any, presets: dict) -> PydanticCustomError:
    return key_error(("preset",), f"must be one of {', '.join(presets)}, got {format_literal(value)}")


class _HoleFilling(Section):
    mode: Literal["farthest", "nearest"] = "farthest"
    size: Annotated[int, Strict(), Field(ge=3, le=15)] = 3
    iterations: Annotated[int, Strict(), Field(ge=1, le=10)] = 1

    @field_validator("size")
    @classmethod
    def _odd(cls, value: int) -> int:
        if value % 2 == 0:
            raise ValueError("must be odd (a centred window)")
        return value


class _DepthSensor(Section):
    preset: Str | None = None
    width: Side | None = None
    height: Side | None = None
    fx: PosNum | None = None
    fy: PosNum | None = None
    cx: Num | None = None
    cy: Num | None = None
    skew: Num = 0.0
    distortion: list[Num] | None = None
    T_color_depth: Any = None
    hole_filling: _HoleFilling | None = None

    @model_validator(mode="before")
    @classmethod
    def _expand_preset(cls, data: Any) -> Any:
        if not isinstance(data, dict) or data.get("preset") is None:
            return data
        name = data["preset"]
        if not isinstance(name, str) or name not in DEPTH_SENSOR_PRESETS:
            raise _preset_error(name, DEPTH_SENSOR_PRESETS)
        base = dict(DEPTH_SENSOR_PRESETS[name])
        sized = {"width", "height"} & set(data)
        if sized and not {"fx", "fy", "cx", "cy"} & set(data):
            # Only the resolution changed: the same sensor binned or cropped -> rescale exactly.
            w, h = data.get("width", base["width"]), data.get("height", base["height"])
            if all(isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= MAX_IMAGE_SIDE for v in (w, h)):
                resized = Intrinsics(base["width"], base["height"], base["fx"], base["fy"], base["cx"],
                                     base["cy"]).resized(w, h)
                base.update(fx=resized.fx, fy=resized.fy, cx=resized.cx, cy=resized.cy)
        return {**base, **data}

    @field_validator("distortion")
    @classmethod
    def _distortion(cls, value: list[float] | None) -> list[float] | None:
        return distortion_length(value)

    @model_validator(mode="after")
    def _complete(self) -> _DepthSensor:
        for key in ("width", "height", "fx"):
            if getattr(self, key) is None:
                raise key_error((key,), f"required key missing (or give a preset: {', '.join(DEPTH_SENSOR_PRESETS)})")
        self.T_color_depth = _parse_T_color_depth(self.T_color_depth)
        return self

    def spec(self, camera: Intrinsics, file: str | None) -> tuple[DepthRig, DepthSensorSpec]:
        """The rig (the colour ``camera`` and this depth camera) and the rest of the section."""
        rig = DepthRig(camera, _intrinsics(self, file, "depth_sensor"), np.asarray(self.T_color_depth))
        hole = None if self.hole_filling is None else HoleFilling(**self.hole_filling.model_dump())
        return rig, DepthSensorSpec(preset=self.preset, hole_filling=hole)


def _parse_T_color_depth(value: Any) -> list[list[float]]:
    """``T_color_depth`` as a rigid 4x4 (nested lists); errors name the sub-key."""
    if value is None:
        return np.eye(4).tolist()
    if isinstance(value, dict):
        try:
            pose = _Pose.model_validate(value)
        except ValidationError as exc:
            loc, text = first_message(exc)
            raise key_error(("T_color_depth",) + tuple(loc), text) from None
        return pose.matrix().tolist()
    ok = isinstance(value, list) and len(value) == 4 and all(
        isinstance(row, list) and len(row) == 4 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in row)
        for row in value)
    if not ok:
        raise key_error(("T_color_depth",), "must be {translation: [x, y, z], rotation_wxyz: [w, x, y, z]} "
                                            f"or a 4x4 matrix of finite numbers, got {format_literal(value)}")
    try:
        T = check_rigid_transform(np.asarray(value, dtype=np.float64), "T_color_depth")
    except ValueError as err:
        raise key_error(("T_color_depth",), str(err).removeprefix("T_color_depth: ")) from None
    return T.tolist()


# ----------------------------------------------------------------------------- noise


class _Lateral(Section):
    a_px: NonNeg
    b_px: NonNeg = 0.0
    edge_ratio: PosNum = 0.05


class _Axial(Section):
    a: NonNeg
    b: NonNeg
    z0: NonNeg = 0.0
    c: NonNeg = 0.0


class _Quantization(Section):
    baseline: PosNum
    subpixel: PosNum
    focal: PosNum | None = None


class _Grazing(Section):
    max_angle_deg: Annotated[float, Strict(), Field(gt=0, le=90)]


class _Range(Section):
    min: NonNeg = 0.0
    max: PosNum | None = None

    @model_validator(mode="after")
    def _ordered(self) -> _Range:
        if self.max is not None and not self.max > self.min:
            raise key_error(("max",), f"must be > min {format_literal(self.min)}, got {format_literal(self.max)}")
        return self


class _Dark(Section):
    threshold: Unit


_NOISE_SPECS = {"lateral": LateralNoise, "axial": AxialNoise, "quantization": QuantizationNoise,
                "grazing": GrazingDropout, "range": RangeDropout, "dark": DarkDropout}


class _Noise(Section):
    preset: Str | None = None
    seed: Annotated[int, Strict(), Field(ge=0)] | None = None
    lateral: _Lateral | None = None
    axial: _Axial | None = None
    quantization: _Quantization | None = None
    grazing: _Grazing | None = None
    range: _Range | None = None
    dark: _Dark | None = None

    @model_validator(mode="before")
    @classmethod
    def _expand_preset(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        name = data.get("preset")
        if name is not None and (not isinstance(name, str) or name not in NOISE_PRESETS):
            raise _preset_error(name, NOISE_PRESETS)
        preset = NOISE_PRESETS[name] if name is not None else {}
        out = dict(data)
        for model in NOISE_MODELS:
            given = data.get(model, None) if model in data else preset.get(model)
            if model in data and given is not False and isinstance(given, dict) and preset.get(model):
                given = {**preset[model], **given}          # the user's keys override the preset's
            if given is False:
                given = None                                 # `false` turns a model off
            if given is None:
                out.pop(model, None)
            else:
                out[model] = given
        return out

    def spec(self) -> NoiseSpec:
        models = {name: getattr(self, name) for name in NOISE_MODELS}
        return NoiseSpec(preset=self.preset, seed=self.seed,
                         **{name: None if m is None else _NOISE_SPECS[name](**m.model_dump())
                            for name, m in models.items()})


assert list(_NOISE_SPECS) == list(NOISE_MODELS)
assert set(_Noise.model_fields) == set(NOISE_MODELS) | {"preset", "seed"}


def validate_noise(section: Any, file: str | None = None) -> NoiseSpec:
    """A ``noise:`` section as a :class:`~pipeline.scene.specs.NoiseSpec`, its preset expanded.

    Raises
    ------
    CamloopError
        ``file: noise.<key path>: what, got X`` (e.g. ``noise.axial.b: must be >= 0, got -0.1``).
    """
    try:
        model = _Noise.model_validate(section)
    except ValidationError as exc:
        raise error_from_validation(exc, file, ("noise",)) from None
    return model.spec()


# ----------------------------------------------------------------------------- the whole file


class _SceneFile(Section, SceneCaptureKeys):
    meshes: Annotated[list[_Mesh], Field(min_length=1)]
    camera: _Camera
    trajectory: dict[str, Any]
    lights: list[_Light] | None = None
    background: RGBA = list(DEFAULT_BACKGROUND)
    ambient: RGB = list(DEFAULT_AMBIENT)
    depth_sensor: _DepthSensor | None = None
    noise: _Noise | None = None
    outputs: Outputs | None = None
    description: Str | None = None


def validate_scene_file(data: dict[str, Any], file: str | None = None) -> SceneFileSpec:
    """Check a scene file's top-level mapping (as YAML loads it) into its specs.

    Raises
    ------
    CamloopError
        ``file: <key path>: what, got X`` for the first problem (the file's keys first, then the
        camera's lens, the trajectory, the depth camera).
    """
    try:
        model = _SceneFile.model_validate(data)
    except ValidationError as exc:
        raise error_from_validation(exc, file) from None
    camera = _intrinsics(model.camera, file, "camera")
    trajectory = validate_trajectory(data["trajectory"], file)
    depth_rig, depth_sensor = (None, None) if model.depth_sensor is None else model.depth_sensor.spec(camera, file)
    return SceneFileSpec(
        meshes=tuple(m.spec() for m in model.meshes),
        camera=camera,
        trajectory=trajectory,
        lights=tuple(default_lights() if model.lights is None else (s.spec() for s in model.lights)),
        background=tuple(model.background),
        ambient=tuple(model.ambient),
        depth_rig=depth_rig,
        depth_sensor=depth_sensor,
        noise=NoiseSpec() if model.noise is None else model.noise.spec(),
        outputs=tuple(model.outputs or ()),
        capture=capture_spec(model.stereo, model.camera),
    )
