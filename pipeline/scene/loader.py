"""The scene file (YAML) -> :class:`Scene`: meshes in the world, lights, camera, trajectory spec.

Everything a user can get wrong is checked here, at load, and raised as one
:class:`pipeline.errors.CamloopError` line naming the file and the key path::

    scene.yaml: camera.fx: must be > 0, got -3
    scene.yaml: meshes[1].path: file not found: /abs/x.obj
    scene.yaml: trajectory.keyframes[0].look_at: equals position [1, 0, 0]
    scene.yaml: camra: unknown key (did you mean 'camera'?)

Unknown keys are errors at every level (a typo never passes silently), and so are duplicate keys.

Keys (``*`` = required)
-----------------------
``meshes`` * : list (>= 1) of
    ``path`` *   a file trimesh loads (.glb .gltf .obj .ply .stl .off ...), relative to the scene
                 file; remote URLs (``http://``, ``s3://``, ``file://`` ...) are refused, and with
                 ``load_scene(..., root=DIR)`` the resolved path (symlinks followed) must lie in DIR.
    ``name``     default: the file stem (made unique with ``_1``, ``_2`` ...).
    ``scale``    float or ``[sx, sy, sz]`` (> 0), applied in the (Z-up) mesh frame. Default 1.
    ``pose``     ``{translation: [x, y, z], rotation_wxyz: [w, x, y, z]}`` = ``T_world_mesh``;
                 the quaternion must be unit to 1e-6. Default identity.
    ``up``       ``y`` or ``z``: the file's up axis (see "Up axis" below).
    ``color``    ``[r, g, b(, a)]`` in [0, 1] (sRGB, like vertex colours): the colour of the
                 parts of the mesh that have no texture image and no vertex colours.
``camera`` * : ``width``, ``height`` (1..16384), ``fx`` (> 0), ``fy`` (default fx), ``cx``, ``cy``
    (default centred, ``(W - 1) / 2``), ``skew`` (default 0), ``distortion`` (OpenCV
    ``[k1, k2, p1, p2[, k3[, k4, k5, k6]]]``, optional; it must not fold the image: the distortion
    map must be monotonic over it, :func:`pipeline.render.lens.check_distortion_folds`)
    -> :class:`pipeline.geometry.camera.Intrinsics`.
``trajectory`` * : the section of docs/ARCHITECTURE.md; ``type`` keyframes (default) | orbit |
    sphere | random_rotation. Common: ``frames`` (1..100000, default 60), ``fps`` (> 0, default
    30), ``t0`` (default 0), ``up`` (non-zero, default [0, 0, 1]). keyframes: ``keyframes`` * (>= 1 of ``{position *, look_at | rotation_wxyz}``),
    ``path`` (linear | catmull_rom), ``alpha`` ([0, 1]), ``constant_speed``. orbit: ``radius`` *
    (> 0), ``center``, ``height``, ``turns``, ``start_angle_deg``, ``look_at``. sphere:
    ``radius_min`` *, ``radius_max`` * (0 < min <= max), ``center``, ``min_elevation_deg``,
    ``max_elevation_deg`` (-90 <= min <= max <= 90), ``radius_distribution`` (volume | uniform).
    random_rotation: ``position``. Kept as a plain dict with the defaults filled in (the same
    defaults as ``pipeline.scene.trajectory.SPEC_DEFAULTS``); trajectory.py turns it into poses.
``lights`` : list of ``{type * (directional | point | spot), color [r, g, b] in [0, 1]
    (default white), intensity (> 0; default 3 for directional, 10 for point/spot), frame
    (world | camera; default world), position, direction | look_at, inner_cone_deg,
    outer_cone_deg (spot; 0 <= inner < outer <= 90, default 0 and 45), range (point/spot, > 0),
    name}``. Directional lights need ``direction`` (or ``position`` + ``look_at``); point lights
    need ``position``; spot lights need ``position`` and ``direction`` or ``look_at``. A light with
    ``frame: camera`` is attached to the camera: its position and direction are in the camera
    frame (OpenCV axes: +X right, +Y down, +Z forward) and it moves with the camera.
    Without ``lights`` the scene gets :func:`default_lights` (a camera headlight and three
    directional lights from different sides), so no frame is black; ``lights: []`` means none.
``ambient`` : ``[r, g, b]`` in [0, 1], default ``[0.3, 0.3, 0.3]``.
``background`` : ``[r, g, b(, a)]`` in [0, 1], default black ``[0, 0, 0, 1]``.
``depth_sensor`` : a depth camera beside the colour camera -> :class:`DepthSensor`. ``preset``
    (kinect_v1 | realsense_d435, :data:`pipeline.render.noise.DEPTH_SENSOR_PRESETS`) fills every key;
    keys given override it (``width``/``height`` alone rescale the preset's intrinsics exactly).
    ``width`` *, ``height`` *, ``fx`` *, ``fy``, ``cx``, ``cy``, ``skew``, ``distortion`` as in
    ``camera``; ``T_color_depth``: the depth camera's pose in the colour camera frame
    (``p_color = T_color_depth p_depth``), ``{translation: [x, y, z], rotation_wxyz: [w, x, y, z]}``
    or a 4x4 matrix that must be rigid; default identity. ``hole_filling``: ``{mode: farthest |
    nearest, size: 3 (odd, 3..15), iterations: 1 (1..10)}``, applied to the aligned depth; default off.
``noise`` : depth noise models (:mod:`pipeline.render.noise`), each optional; ``preset`` (kinect_v1 |
    realsense_d435) turns on its models, a model given as a mapping overrides the preset's keys and
    ``false`` turns a model off. ``seed`` (>= 0; default the job's ``--seed``). Models and keys
    (numbers >= 0): ``lateral {a_px *, b_px, edge_ratio (> 0)}``, ``axial {a *, b *, z0, c}``,
    ``quantization {baseline * (> 0), subpixel * (> 0), focal (> 0; default the depth sensor's fx)}``,
    ``grazing {max_angle_deg * in (0, 90]}``, ``range {min, max (> min)}``, ``dark {threshold * in [0, 1]}``.
    Kept as a plain dict with the preset expanded (:attr:`Scene.noise`).
``description`` : free text.

Up axis
-------
The world is +Z up (docs/CONVENTIONS.md). glTF files (.glb, .gltf) are +Y up by the glTF 2.0
spec, so the loader rotates them +90 degrees about X (``(x, y, z) -> (x, -z, y)``: the file's +Y
becomes +Z) unless the entry says ``up: z``. Other formats have no declared up axis and are taken
as +Z up (``up: z``) unless the entry says ``up: y``. The mesh frame of a :class:`SceneMesh` is
the file's frame after this rotation and the ``scale``: ``p_mesh = diag(scale) R_up p_file``,
and ``p_world = T_world_mesh p_mesh``.

Files a mesh refers to (a .gltf's .bin, an .obj's .mtl and textures) are read through trimesh's
resolver, which (trimesh >= 5) refuses names that leave the mesh file's folder.
"""
from __future__ import annotations

import difflib
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import trimesh
import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    Strict,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from pipeline.errors import CamloopError
from pipeline.geometry.camera import Intrinsics, look_at_degeneracy
from pipeline.geometry.rig import DepthRig
from pipeline.geometry.rotations import matrix_from_quaternion
from pipeline.geometry.transforms import check_rigid_transform, transform_from
from pipeline.render.lens import check_distortion_folds
from pipeline.render.noise import DEPTH_SENSOR_PRESETS, NOISE_MODELS, NOISE_PRESETS

__all__ = [
    "Scene",
    "SceneMesh",
    "SceneLight",
    "DepthSensor",
    "load_scene",
    "validate_trajectory",
    "validate_noise",
    "default_lights",
    "GLTF_SUFFIXES",
    "MAX_FRAMES",
    "TRAJECTORY_DEFAULTS",
    "R_ZUP_FROM_YUP",
]

MAX_FRAMES = 100_000
GLTF_SUFFIXES = (".glb", ".gltf")
# +90 degrees about X: a +Y-up file's +Y axis becomes the world's +Z (and +Z becomes -Y).
R_ZUP_FROM_YUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
DEFAULT_AMBIENT = (0.3, 0.3, 0.3)
DEFAULT_BACKGROUND = (0.0, 0.0, 0.0, 1.0)
_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.\-]*://")

# ----------------------------------------------------------------------------- value formatting


def _fmt(value: Any) -> str:
    """A value as the scene file would write it: ``-3``, ``[1, 0, 0]``, ``'abc'``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return str(int(v)) if v.is_integer() and abs(v) < 1e15 else f"{v:.9g}"
    if isinstance(value, np.ndarray):
        return _fmt(value.tolist())
    if isinstance(value, (list, tuple)):
        text = "[" + ", ".join(_fmt(v) for v in value) + "]"
    elif isinstance(value, dict):
        text = "{" + ", ".join(f"{k}: {_fmt(v)}" for k, v in value.items()) + "}"
    elif value is None:
        return "null"
    else:
        text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _loc_path(loc: Sequence[Any]) -> str:
    """('meshes', 1, 'path') -> 'meshes[1].path'."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _message(err: dict) -> tuple[tuple, str]:
    """One pydantic error -> (key path, 'what, got X')."""
    kind, ctx, loc = err["type"], err.get("ctx") or {}, tuple(err["loc"])
    value = err.get("input")
    if kind == "scene_key":  # raised by our own validators: a message about a sub-key
        return loc + tuple(ctx["path"]), ctx["message"]
    if kind == "unknown_key":
        return loc + (ctx["key"],), "unknown key" + ctx["hint"]
    if kind == "missing":
        return loc, "required key missing"
    if kind == "extra_forbidden":
        return loc, "unknown key"
    simple = {
        "finite_number": "must be a finite number",
        "float_type": "must be a number",
        "float_parsing": "must be a number",
        "int_type": "must be an integer",
        "int_parsing": "must be an integer",
        "int_from_float": "must be an integer",
        "bool_type": "must be true or false",
        "bool_parsing": "must be true or false",
        "string_type": "must be a string",
        "list_type": "must be a list",
        "tuple_type": "must be a list",
        "dict_type": "must be a mapping",
        "model_type": "must be a mapping",
        "model_attributes_type": "must be a mapping",
    }
    if kind in simple:
        text = simple[kind]
    elif kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        op, key = {"greater_than": (">", "gt"), "greater_than_equal": (">=", "ge"),
                   "less_than": ("<", "lt"), "less_than_equal": ("<=", "le")}[kind]
        text = f"must be {op} {_fmt(ctx[key])}"
    elif kind in ("too_short", "too_long"):
        lo, hi = ctx.get("min_length"), ctx.get("max_length")
        n = lo if kind == "too_short" else hi
        text = f"must have {'at least' if kind == 'too_short' else 'at most'} {n} item{'s' if n != 1 else ''}"
    elif kind == "literal_error":
        text = f"must be one of {ctx.get('expected', '')}"
    elif kind in ("value_error", "assertion_error"):
        text = str(ctx.get("error", err["msg"]))
    else:
        text = err["msg"]
    return loc, f"{text}, got {_fmt(value)}"


def _error_from_validation(exc: ValidationError, file: str | None, prefix: tuple = ()) -> CamloopError:
    errors = exc.errors(include_url=False)
    loc, text = _message(errors[0])
    if len(errors) > 1:
        text += f" (and {len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})"
    return CamloopError(text, file=file, field=_loc_path(prefix + loc) or None)


def _key_error(path: Sequence[Any], message: str) -> PydanticCustomError:
    """A validator's error about the sub-key ``path`` of the model being validated."""
    return PydanticCustomError("scene_key", "{message}", {"path": tuple(path), "message": message})


# ----------------------------------------------------------------------------- schema

Num = Annotated[float, Strict()]
PosNum = Annotated[float, Strict(), Field(gt=0)]
Int = Annotated[int, Strict()]
Bool = Annotated[bool, Strict()]
Str = Annotated[str, Strict()]
Unit = Annotated[float, Strict(), Field(ge=0, le=1)]


def _length(*sizes: int, what: str = "numbers") -> AfterValidator:
    def check(value: list) -> list:
        if len(value) not in sizes:
            raise ValueError(f"must be a list of {' or '.join(map(str, sizes))} {what}")
        return value
    return AfterValidator(check)


Vec3 = Annotated[list[Num], _length(3)]
Vec4 = Annotated[list[Num], _length(4)]
RGB = Annotated[list[Unit], _length(3, what="numbers in [0, 1]")]
RGBA = Annotated[list[Unit], _length(3, 4, what="numbers in [0, 1]")]


class _Section(BaseModel):
    """A mapping of the scene file: unknown keys are errors (with a did-you-mean hint)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _reject_unknown_keys(cls, data: Any) -> Any:
        if isinstance(data, dict):
            allowed = list(cls.model_fields)
            for key in data:
                if key not in allowed:
                    close = difflib.get_close_matches(str(key), allowed, n=1)
                    hint = f" (did you mean {close[0]!r}?)" if close else f" (allowed: {', '.join(allowed)})"
                    raise PydanticCustomError("unknown_key", "unknown key", {"key": str(key), "hint": hint})
        return data


def _check_unit_quaternion(q: list[float]) -> list[float]:
    norm = math.sqrt(sum(c * c for c in q))
    if abs(norm - 1.0) > 1e-6:
        raise ValueError(f"must be a unit quaternion [w, x, y, z] (| |q| - 1 | <= 1e-6), norm {norm:.9g}")
    return q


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


class _Pose(_Section):
    translation: Vec3 = [0.0, 0.0, 0.0]
    rotation_wxyz: Vec4 = [1.0, 0.0, 0.0, 0.0]

    @field_validator("rotation_wxyz")
    @classmethod
    def _unit(cls, value: list[float]) -> list[float]:
        return _check_unit_quaternion(value)


class _Mesh(_Section):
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


class _Camera(_Section):
    width: Annotated[int, Strict(), Field(ge=1, le=16384)]
    height: Annotated[int, Strict(), Field(ge=1, le=16384)]
    fx: PosNum
    fy: PosNum | None = None
    cx: Num | None = None
    cy: Num | None = None
    skew: Num = 0.0
    distortion: list[Num] | None = None

    @field_validator("distortion")
    @classmethod
    def _distortion(cls, value: list[float] | None) -> list[float] | None:
        if value is not None and len(value) not in (0, 4, 5, 8):
            raise ValueError("must have 4, 5 or 8 coefficients [k1, k2, p1, p2[, k3[, k4, k5, k6]]]")
        return value


class _Keyframe(_Section):
    position: Vec3
    look_at: Vec3 | None = None
    rotation_wxyz: Vec4 | None = None

    @field_validator("rotation_wxyz")
    @classmethod
    def _unit(cls, value: list[float] | None) -> list[float] | None:
        return value if value is None else _check_unit_quaternion(value)

    @model_validator(mode="after")
    def _one_orientation(self) -> _Keyframe:
        if (self.look_at is None) == (self.rotation_wxyz is None):
            raise _key_error((), "give exactly one of look_at or rotation_wxyz")
        if self.look_at is not None and _same_point(self.look_at, self.position):
            raise _key_error(("look_at",), f"equals position {_fmt(self.position)}")
        return self


class _Trajectory(_Section):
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
                    raise _key_error(("keyframes", k, "look_at"),
                                     f"direction {_fmt(d)} from position is parallel to up {_fmt(self.up)}")
        return self


class _OrbitTrajectory(_Trajectory):
    radius: PosNum
    center: Vec3 = [0.0, 0.0, 0.0]
    height: Num = 0.5
    turns: Num = 1.0
    start_angle_deg: Num = 0.0
    look_at: Vec3 | None = None


class _SphereTrajectory(_Trajectory):
    radius_min: PosNum
    radius_max: PosNum
    center: Vec3 = [0.0, 0.0, 0.0]
    min_elevation_deg: Annotated[float, Strict(), Field(ge=-90, le=90)] = -90.0
    max_elevation_deg: Annotated[float, Strict(), Field(ge=-90, le=90)] = 90.0
    radius_distribution: Literal["volume", "uniform"] = "volume"

    @model_validator(mode="after")
    def _ordered(self) -> _SphereTrajectory:
        if self.radius_min > self.radius_max:
            raise _key_error(("radius_min",), f"must be <= radius_max {_fmt(self.radius_max)}, "
                                              f"got {_fmt(self.radius_min)}")
        if self.min_elevation_deg > self.max_elevation_deg:
            raise _key_error(("min_elevation_deg",),
                             f"must be <= max_elevation_deg {_fmt(self.max_elevation_deg)}, "
                             f"got {_fmt(self.min_elevation_deg)}")
        return self


class _RandomRotationTrajectory(_Trajectory):
    position: Vec3 = [0.0, 0.0, 0.0]


_TRAJECTORY_MODELS: dict[str, type[_Trajectory]] = {
    "keyframes": _KeyframesTrajectory,
    "orbit": _OrbitTrajectory,
    "sphere": _SphereTrajectory,
    "random_rotation": _RandomRotationTrajectory,
}

TRAJECTORY_DEFAULTS: dict[str, Any] = {
    name: model.model_fields[name].default
    for model in _TRAJECTORY_MODELS.values()
    for name in model.model_fields
    if not model.model_fields[name].is_required() and model.model_fields[name].default is not None
}
"""Defaults the loader fills into ``Scene.trajectory`` (the same as trajectory.SPEC_DEFAULTS)."""


class _Light(_Section):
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

    @model_validator(mode="after")
    def _per_type(self) -> _Light:
        kind = self.type
        if self.direction is not None and self.look_at is not None:
            raise _key_error(("look_at",), "give direction or look_at, not both")
        if self.direction is not None and _norm(self.direction) == 0.0:
            raise _key_error(("direction",), "must be non-zero, got [0, 0, 0]")
        if self.look_at is not None:
            if self.position is None:
                raise _key_error(("position",), "required with look_at")
            if _same_point(self.look_at, self.position):
                raise _key_error(("look_at",), f"equals position {_fmt(self.position)}")
        if kind == "directional":
            if self.direction is None and self.look_at is None:
                raise _key_error(("direction",), "required for a directional light (or position + look_at)")
            for key in ("range", "inner_cone_deg", "outer_cone_deg"):
                if getattr(self, key) is not None:
                    raise _key_error((key,), f"not used by a directional light, got {_fmt(getattr(self, key))}")
        if kind in ("point", "spot") and self.position is None:
            raise _key_error(("position",), f"required for a {kind} light")
        if kind == "point":
            for key in ("direction", "look_at", "inner_cone_deg", "outer_cone_deg"):
                if getattr(self, key) is not None:
                    raise _key_error((key,), f"not used by a point light, got {_fmt(getattr(self, key))}")
        if kind == "spot":
            if self.direction is None and self.look_at is None:
                raise _key_error(("direction",), "required for a spot light (or look_at)")
            inner = 0.0 if self.inner_cone_deg is None else self.inner_cone_deg
            outer = 45.0 if self.outer_cone_deg is None else self.outer_cone_deg
            if not inner < outer:
                raise _key_error(("inner_cone_deg",), f"must be < outer_cone_deg {_fmt(outer)}, got {_fmt(inner)}")
        return self


NonNeg = Annotated[float, Strict(), Field(ge=0)]


def _preset_error(value: Any, presets: dict) -> PydanticCustomError:
    return _key_error(("preset",), f"must be one of {', '.join(presets)}, got {_fmt(value)}")


class _HoleFilling(_Section):
    mode: Literal["farthest", "nearest"] = "farthest"
    size: Annotated[int, Strict(), Field(ge=3, le=15)] = 3
    iterations: Annotated[int, Strict(), Field(ge=1, le=10)] = 1

    @field_validator("size")
    @classmethod
    def _odd(cls, value: int) -> int:
        if value % 2 == 0:
            raise ValueError("must be odd (a centred window)")
        return value


class _DepthSensor(_Section):
    preset: Str | None = None
    width: Annotated[int, Strict(), Field(ge=1, le=16384)] | None = None
    height: Annotated[int, Strict(), Field(ge=1, le=16384)] | None = None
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
            if all(isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 16384 for v in (w, h)):
                resized = Intrinsics(base["width"], base["height"], base["fx"], base["fy"], base["cx"],
                                     base["cy"]).resized(w, h)
                base.update(fx=resized.fx, fy=resized.fy, cx=resized.cx, cy=resized.cy)
        return {**base, **data}

    @field_validator("distortion")
    @classmethod
    def _distortion(cls, value: list[float] | None) -> list[float] | None:
        return _Camera._distortion(value)

    @model_validator(mode="after")
    def _complete(self) -> _DepthSensor:
        for key in ("width", "height", "fx"):
            if getattr(self, key) is None:
                raise _key_error((key,), f"required key missing (or give a preset: {', '.join(DEPTH_SENSOR_PRESETS)})")
        self.T_color_depth = _parse_T_color_depth(self.T_color_depth)
        return self


def _parse_T_color_depth(value: Any) -> list[list[float]]:
    """``T_color_depth`` as a rigid 4x4 (nested lists); errors name the sub-key."""
    if value is None:
        return np.eye(4).tolist()
    if isinstance(value, dict):
        try:
            pose = _Pose.model_validate(value)
        except ValidationError as exc:
            loc, text = _message(exc.errors(include_url=False)[0])
            raise _key_error(("T_color_depth",) + tuple(loc), text) from None
        q = np.asarray(pose.rotation_wxyz, dtype=np.float64)
        return transform_from(matrix_from_quaternion(q / np.linalg.norm(q)),
                              np.asarray(pose.translation, dtype=np.float64)).tolist()
    ok = isinstance(value, list) and len(value) == 4 and all(
        isinstance(row, list) and len(row) == 4 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in row)
        for row in value)
    if not ok:
        raise _key_error(("T_color_depth",), "must be {translation: [x, y, z], rotation_wxyz: [w, x, y, z]} "
                                             f"or a 4x4 matrix of finite numbers, got {_fmt(value)}")
    try:
        T = check_rigid_transform(np.asarray(value, dtype=np.float64), "T_color_depth")
    except ValueError as err:
        raise _key_error(("T_color_depth",), str(err).removeprefix("T_color_depth: ")) from None
    return T.tolist()


class _Lateral(_Section):
    a_px: NonNeg
    b_px: NonNeg = 0.0
    edge_ratio: PosNum = 0.05


class _Axial(_Section):
    a: NonNeg
    b: NonNeg
    z0: NonNeg = 0.0
    c: NonNeg = 0.0


class _Quantization(_Section):
    baseline: PosNum
    subpixel: PosNum
    focal: PosNum | None = None


class _Grazing(_Section):
    max_angle_deg: Annotated[float, Strict(), Field(gt=0, le=90)]


class _Range(_Section):
    min: NonNeg = 0.0
    max: PosNum | None = None

    @model_validator(mode="after")
    def _ordered(self) -> _Range:
        if self.max is not None and not self.max > self.min:
            raise _key_error(("max",), f"must be > min {_fmt(self.min)}, got {_fmt(self.max)}")
        return self


class _Dark(_Section):
    threshold: Unit


class _Noise(_Section):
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


assert set(_Noise.model_fields) == set(NOISE_MODELS) | {"preset", "seed"}


class _SceneFile(_Section):
    meshes: Annotated[list[_Mesh], Field(min_length=1)]
    camera: _Camera
    trajectory: dict[str, Any]
    lights: list[_Light] | None = None
    background: RGBA = list(DEFAULT_BACKGROUND)
    ambient: RGB = list(DEFAULT_AMBIENT)
    depth_sensor: _DepthSensor | None = None
    noise: _Noise | None = None
    description: Str | None = None


# ----------------------------------------------------------------------------- data classes


def _as_transform(T: Any, name: str) -> np.ndarray:
    arr = np.array(T, dtype=np.float64)
    if arr.shape != (4, 4) or not np.isfinite(arr).all() or not np.array_equal(arr[3], [0, 0, 0, 1]):
        raise ValueError(f"{name}: must be a finite (4, 4) homogeneous matrix, got {_fmt(arr)}")
    return arr


@dataclass(eq=False)
class SceneMesh:
    """One mesh of the scene.

    Attributes
    ----------
    name : str
    mesh : trimesh.Trimesh
        Geometry in the mesh frame (the file's frame after the up-axis rotation and the scale),
        with its visuals (texture + UV, vertex colours or material).
    T_world_mesh : (4, 4) float64
        Pose of the mesh frame in the world (``p_world = T_world_mesh p_mesh``).
    parts : tuple of trimesh.Trimesh
        The file's geometries, one per material, in the mesh frame (what the renderer draws, so
        each keeps its own texture); ``(mesh,)`` when the file has one.
    """

    name: str
    mesh: trimesh.Trimesh
    T_world_mesh: np.ndarray = field(default_factory=lambda: np.eye(4))
    parts: tuple = ()

    def __post_init__(self) -> None:
        if not isinstance(self.mesh, trimesh.Trimesh):
            raise ValueError(f"mesh: must be a trimesh.Trimesh, got {type(self.mesh).__name__}")
        self.T_world_mesh = _as_transform(self.T_world_mesh, "T_world_mesh")
        self.parts = tuple(self.parts) if self.parts else (self.mesh,)

    def world_mesh(self) -> trimesh.Trimesh:
        """A copy of :attr:`mesh` transformed into the world, visuals kept."""
        out = self.mesh.copy()
        out.apply_transform(self.T_world_mesh)
        return out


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
                raise ValueError(f"direction: must be non-zero, got {_fmt(d)}")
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


@dataclass(frozen=True, eq=False)
class DepthSensor:
    """The depth camera of an RGB-D rig (the scene file's ``depth_sensor``).

    Attributes
    ----------
    intrinsics : Intrinsics
        The depth camera's own image size, K and distortion.
    T_color_depth : (4, 4) float64
        Rigid pose of the depth camera in the colour camera frame: ``p_color = T_color_depth p_depth``;
        the depth camera's world pose is ``T_world_cam @ T_color_depth``.
    preset : str or None
        The preset the section started from (:data:`pipeline.render.noise.DEPTH_SENSOR_PRESETS`).
    hole_filling : dict or None
        ``{mode, size, iterations}`` for :func:`pipeline.render.rig.fill_holes` on the aligned depth; None = off.
    """

    intrinsics: Intrinsics
    T_color_depth: np.ndarray = field(default_factory=lambda: np.eye(4))
    preset: str | None = None
    hole_filling: dict | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.intrinsics, Intrinsics):
            raise ValueError(f"intrinsics: must be a pipeline.geometry.camera.Intrinsics, got {type(self.intrinsics).__name__}")
        T = check_rigid_transform(np.array(self.T_color_depth, dtype=np.float64), "T_color_depth")
        if T.shape != (4, 4):
            raise ValueError(f"T_color_depth: must have shape (4, 4), got shape {T.shape}")
        T.setflags(write=False)
        object.__setattr__(self, "T_color_depth", T)


@dataclass(eq=False, kw_only=True)
class Scene:
    """A loaded scene (see the module docstring for the file format).

    Attributes
    ----------
    path : pathlib.Path or None
        Absolute path of the scene file (None for :meth:`from_meshes`).
    meshes : list of SceneMesh
    camera : pipeline.geometry.camera.Intrinsics
    trajectory : dict or None
        The validated ``trajectory:`` section with defaults filled in (plain dict).
    lights : list of SceneLight
    background : (4,) float64 RGBA in [0, 1]
    ambient : (3,) float64 RGB in [0, 1]
    raw : dict
        The YAML as loaded (before defaults).
    depth_sensor : DepthSensor or None
        The depth camera, when the file declares one (else depth comes from the colour camera).
    noise : dict or None
        The validated ``noise:`` section with its preset expanded: ``preset``, ``seed`` and one
        entry per name of :data:`pipeline.render.noise.NOISE_MODELS` (a dict of parameters, or None
        when off); None when the file has no ``noise``.
    """

    meshes: list[SceneMesh]
    camera: Intrinsics
    trajectory: dict | None = None
    lights: list[SceneLight] = field(default_factory=default_lights)
    background: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_BACKGROUND))
    ambient: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_AMBIENT))
    path: Path | None = None
    raw: dict = field(default_factory=dict)
    depth_sensor: DepthSensor | None = None
    noise: dict | None = None

    def __post_init__(self) -> None:
        if self.depth_sensor is not None and not isinstance(self.depth_sensor, DepthSensor):
            raise ValueError(f"depth_sensor: must be a DepthSensor, got {type(self.depth_sensor).__name__}")
        if not isinstance(self.camera, Intrinsics):
            raise ValueError(f"camera: must be a pipeline.geometry.camera.Intrinsics, got {type(self.camera).__name__}")
        self.meshes = list(self.meshes)
        if not all(isinstance(m, SceneMesh) for m in self.meshes):
            raise ValueError("meshes: must be SceneMesh objects (use Scene.from_meshes for trimeshes)")
        self.lights = list(self.lights)
        self.background = _colour(self.background, "background", (3, 4), pad_alpha=True)
        self.ambient = _colour(self.ambient, "ambient", (3,))

    @classmethod
    def from_meshes(cls, meshes: Sequence[trimesh.Trimesh | SceneMesh], camera: Intrinsics, *,
                    names: Sequence[str] | None = None, trajectory: dict | None = None,
                    lights: Sequence[SceneLight] | None = None, background: Any = DEFAULT_BACKGROUND,
                    ambient: Any = DEFAULT_AMBIENT) -> Scene:
        """A scene from meshes already in the world (tests, re-rendering a reconstruction).

        Parameters
        ----------
        meshes : sequence of trimesh.Trimesh (world coordinates, ``T_world_mesh = I``) or SceneMesh
        camera : Intrinsics
        names : names of the meshes (default ``mesh0``, ``mesh1``, ...)
        trajectory : dict, optional
            A ``trajectory:`` section, validated like the file's (:func:`validate_trajectory`).
        lights : default :func:`default_lights`
        """
        items = []
        for i, m in enumerate(meshes):
            if isinstance(m, SceneMesh):
                items.append(m)
            else:
                items.append(SceneMesh(names[i] if names else f"mesh{i}", m, np.eye(4)))
        spec = None if trajectory is None else validate_trajectory(trajectory)
        return cls(meshes=items, camera=camera, trajectory=spec,
                   lights=default_lights() if lights is None else list(lights),
                   background=background, ambient=ambient)

    @property
    def depth_rig(self) -> DepthRig | None:
        """The colour camera and the depth camera as one :class:`~pipeline.geometry.rig.DepthRig`
        (None when depth comes from the colour camera)."""
        if self.depth_sensor is None:
            return None
        return DepthRig(self.camera, self.depth_sensor.intrinsics, self.depth_sensor.T_color_depth)

    def world_meshes(self) -> list[trimesh.Trimesh]:
        """Each mesh transformed into the world (copies, visuals kept), in scene order."""
        return [m.world_mesh() for m in self.meshes]

    def world_mesh(self) -> trimesh.Trimesh:
        """All triangles in the world as one mesh (geometry only, for ray casting).

        ``metadata["face_instance"]`` (F,) uint16 gives each face's mesh index + 1, the label
        the renderer's instance mask uses.
        """
        vertices, faces, labels, offset = [], [], [], 0
        for i, m in enumerate(self.meshes):
            R, t = m.T_world_mesh[:3, :3], m.T_world_mesh[:3, 3]
            vertices.append(np.asarray(m.mesh.vertices, dtype=np.float64) @ R.T + t)
            faces.append(np.asarray(m.mesh.faces, dtype=np.int64) + offset)
            labels.append(np.full(len(m.mesh.faces), i + 1, dtype=np.uint16))
            offset += len(m.mesh.vertices)
        out = trimesh.Trimesh(np.concatenate(vertices), np.concatenate(faces), process=False)
        out.metadata["face_instance"] = np.concatenate(labels)
        return out


def _colour(value: Any, name: str, sizes: tuple[int, ...], pad_alpha: bool = False) -> np.ndarray:
    arr = np.array(value, dtype=np.float64).reshape(-1)
    if arr.size not in sizes or not np.isfinite(arr).all() or arr.min() < 0 or arr.max() > 1:
        raise ValueError(f"{name}: must be {' or '.join(map(str, sizes))} numbers in [0, 1], got {_fmt(arr)}")
    if pad_alpha and arr.size == 3:
        arr = np.append(arr, 1.0)
    return arr


# ----------------------------------------------------------------------------- loading


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, but a key written twice in one mapping is an error, not last-wins."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                is_dup = key in seen
            except TypeError:
                continue  # an unhashable key: PyYAML reports it itself
            if is_dup:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def _read_yaml(path: Path, file: str) -> dict:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CamloopError(f"scene file not found: {path.resolve()}", file=file) from None
    except IsADirectoryError:
        raise CamloopError(f"is a directory, not a scene file: {path.resolve()}", file=file) from None
    except UnicodeDecodeError:
        raise CamloopError("not a UTF-8 text (YAML) file", file=file) from None
    except OSError as err:
        raise CamloopError(f"cannot read: {err.strerror}", file=file) from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err)
        raise CamloopError(f"YAML syntax error{where}: {' '.join(str(problem).split())}", file=file) from None
    if data is None:
        raise CamloopError("empty scene file (expected a mapping with meshes, camera, trajectory)", file=file)
    if not isinstance(data, dict):
        raise CamloopError(f"top level must be a mapping of keys (meshes, camera, trajectory, ...), "
                           f"got {_fmt(data)}", file=file)
    return data


def validate_trajectory(spec: Any, file: str | None = None) -> dict:
    """Validate a ``trajectory:`` section and return it as a plain dict with defaults filled in.

    Raises
    ------
    CamloopError
        ``file: trajectory.<key path>: what, got X``.
    """
    if not isinstance(spec, dict):
        raise CamloopError(f"must be a mapping, got {_fmt(spec)}", file=file, field="trajectory")
    kind = spec.get("type", "keyframes")
    if not isinstance(kind, str) or kind not in _TRAJECTORY_MODELS:
        raise CamloopError(f"must be one of {', '.join(_TRAJECTORY_MODELS)}, got {_fmt(kind)}",
                           file=file, field="trajectory.type")
    try:
        model = _TRAJECTORY_MODELS[kind].model_validate(spec)
    except ValidationError as exc:
        raise _error_from_validation(exc, file, ("trajectory",)) from None
    out = model.model_dump()
    if out.get("look_at") is None:
        out.pop("look_at", None)
    if "keyframes" in out:
        out["keyframes"] = [{k: v for k, v in key.items() if v is not None} for key in out["keyframes"]]
    return out


def validate_noise(spec: Any, file: str | None = None) -> dict:
    """Validate a ``noise:`` section; return it as a plain dict with the preset expanded.

    Returns
    -------
    dict
        ``preset``, ``seed`` (None: the job's seed) and, for each name of
        :data:`pipeline.render.noise.NOISE_MODELS`, its parameters with defaults filled in, or None (off).

    Raises
    ------
    CamloopError
        ``file: noise.<key path>: what, got X`` (e.g. ``noise.axial.b: must be >= 0, got -0.1``).
    """
    try:
        model = _Noise.model_validate(spec)
    except ValidationError as exc:
        raise _error_from_validation(exc, file, ("noise",)) from None
    return model.model_dump()


def _depth_sensor_from_spec(spec: _DepthSensor, file: str) -> DepthSensor:
    width, height = spec.width, spec.height
    try:
        intr = Intrinsics(width, height, spec.fx, spec.fx if spec.fy is None else spec.fy,
                          (width - 1) / 2.0 if spec.cx is None else spec.cx,
                          (height - 1) / 2.0 if spec.cy is None else spec.cy,
                          distortion=spec.distortion, skew=spec.skew)
        check_distortion_folds(intr)
    except CamloopError as err:
        raise CamloopError(err.message, file=file,
                           field="depth_sensor" + (f".{err.field}" if err.field else "")) from None
    hole = None if spec.hole_filling is None else spec.hole_filling.model_dump()
    return DepthSensor(intrinsics=intr, T_color_depth=np.asarray(spec.T_color_depth), preset=spec.preset,
                       hole_filling=hole)


def _resolve_mesh_path(entry: _Mesh, index: int, scene_dir: Path, root: Path | None, file: str) -> Path:
    where = f"meshes[{index}].path"
    raw = entry.path
    if _URL.match(raw):
        raise CamloopError(f"remote URLs are not supported (give a local file), got {raw!r}", file=file, field=where)
    if not raw.strip():
        raise CamloopError("must be a file path, got ''", file=file, field=where)
    candidate = Path(raw)
    if not candidate.is_absolute():
        candidate = scene_dir / candidate
    resolved = candidate.resolve()
    if root is not None and not resolved.is_relative_to(root):
        raise CamloopError(f"outside the allowed root {root}: {resolved}", file=file, field=where)
    if not resolved.exists():
        raise CamloopError(f"file not found: {resolved}", file=file, field=where)
    if not resolved.is_file():
        raise CamloopError(f"not a file: {resolved}", file=file, field=where)
    suffix = resolved.suffix.lower().lstrip(".")
    if suffix not in trimesh.available_formats():
        raise CamloopError(f"not a mesh format trimesh loads ('.{suffix}'; e.g. glb, gltf, obj, ply, stl, off): "
                           f"{resolved}", file=file, field=where)
    return resolved


def _load_parts(path: Path, file: str, where: str) -> list[trimesh.Trimesh]:
    """The triangle geometries of a mesh file, each with its scene-graph transform applied."""
    try:
        loaded = trimesh.load(str(path), force="scene")
    except Exception as err:
        detail = " ".join(str(err).split())[:200]
        raise CamloopError(f"cannot load {path} as a mesh ({type(err).__name__}: {detail})",
                           file=file, field=where) from None
    parts = []
    for node in loaded.graph.nodes_geometry:
        T_file_geom, geom_name = loaded.graph[node]
        geom = loaded.geometry.get(geom_name)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        part = geom.copy()
        part.apply_transform(T_file_geom)
        parts.append(part)
    if not parts:
        raise CamloopError(f"no triangles in {path} (not a mesh file, or empty geometry)", file=file, field=where)
    vertices = np.concatenate([p.vertices for p in parts])
    if not np.isfinite(vertices).all():
        raise CamloopError(f"non-finite vertex coordinates in {path}", file=file, field=where)
    return parts


def _has_own_colour(part: trimesh.Trimesh) -> bool:
    visual = part.visual
    if visual.kind == "vertex" or visual.kind == "face":
        return True
    if visual.kind == "texture" and visual.uv is not None:
        mat = getattr(visual, "material", None)
        # PBRMaterial (glTF) keeps the image as baseColorTexture, SimpleMaterial (.mtl) as image.
        return getattr(mat, "baseColorTexture", None) is not None or getattr(mat, "image", None) is not None
    return False


def _concatenate(parts: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """One mesh of all parts; trimesh packs their textures into one atlas (the renderer draws the
    parts themselves). Visuals that cannot be merged are dropped from the merged copy only."""
    try:
        return trimesh.util.concatenate(parts)
    except Exception:
        return trimesh.util.concatenate([trimesh.Trimesh(p.vertices, p.faces, process=False) for p in parts])


def _build_mesh(entry: _Mesh, index: int, path: Path, names: set[str], file: str) -> SceneMesh:
    where = f"meshes[{index}]"
    parts = _load_parts(path, file, where + ".path")
    up = entry.up or ("y" if path.suffix.lower() in GLTF_SUFFIXES else "z")
    scale = np.broadcast_to(np.asarray(entry.scale, dtype=np.float64), (3,))
    M = np.eye(4)
    M[:3, :3] = np.diag(scale) @ (R_ZUP_FROM_YUP if up == "y" else np.eye(3))
    if not np.array_equal(M, np.eye(4)):
        for part in parts:
            part.apply_transform(M)
    if entry.color is not None:
        rgba = np.round(np.append(entry.color, 1.0)[:4] * 255).astype(np.uint8)
        for part in parts:
            if not _has_own_colour(part):
                part.visual = trimesh.visual.ColorVisuals(part, vertex_colors=np.tile(rgba, (len(part.vertices), 1)))
    mesh = parts[0] if len(parts) == 1 else _concatenate(parts)
    if entry.pose is None:
        T_world_mesh = np.eye(4)
    else:
        q = np.asarray(entry.pose.rotation_wxyz, dtype=np.float64)
        T_world_mesh = transform_from(matrix_from_quaternion(q / np.linalg.norm(q)),
                                      np.asarray(entry.pose.translation, dtype=np.float64))
    if entry.name is not None:
        if entry.name in names:
            raise CamloopError(f"duplicate mesh name {entry.name!r}", file=file, field=where + ".name")
        name = entry.name
    else:
        name, k = path.stem, 1
        while name in names:
            name, k = f"{path.stem}_{k}", k + 1
    names.add(name)
    return SceneMesh(name, mesh, T_world_mesh, tuple(parts))


def _light_from_spec(spec: _Light) -> SceneLight:
    direction = spec.direction
    if spec.look_at is not None:
        direction = _sub(spec.look_at, spec.position)
    default_intensity = 3.0 if spec.type == "directional" else 10.0
    return SceneLight(
        type=spec.type,
        color=spec.color,
        intensity=default_intensity if spec.intensity is None else spec.intensity,
        frame=spec.frame,
        position=spec.position,
        direction=direction,
        inner_cone=math.radians(spec.inner_cone_deg or 0.0),
        outer_cone=math.radians(45.0 if spec.outer_cone_deg is None else spec.outer_cone_deg),
        range=spec.range,
        name=spec.name,
    )


def load_scene(path: str | Path, root: str | Path | None = None) -> Scene:
    """Load and validate a scene file (format: the module docstring).

    Parameters
    ----------
    path : str or Path
        The YAML scene file; mesh paths inside are relative to its folder.
    root : str or Path, optional
        Confine mesh files to this directory (symlinks resolved before the check).

    Returns
    -------
    Scene

    Raises
    ------
    CamloopError
        ``<path as given>: <key path>: what, got X`` (one line) for anything wrong in the file,
        a mesh that is missing, outside ``root``, remote, or not a mesh.
    """
    path = Path(path)
    file = str(path)
    raw = _read_yaml(path, file)
    try:
        spec = _SceneFile.model_validate(raw)
    except ValidationError as exc:
        raise _error_from_validation(exc, file) from None
    try:
        camera = Intrinsics(
            spec.camera.width, spec.camera.height, spec.camera.fx,
            spec.camera.fx if spec.camera.fy is None else spec.camera.fy,
            (spec.camera.width - 1) / 2.0 if spec.camera.cx is None else spec.camera.cx,
            (spec.camera.height - 1) / 2.0 if spec.camera.cy is None else spec.camera.cy,
            distortion=spec.camera.distortion, skew=spec.camera.skew)
        check_distortion_folds(camera)
    except CamloopError as err:
        raise CamloopError(err.message, file=file, field="camera" + (f".{err.field}" if err.field else "")) from None
    except ValueError as err:
        raise CamloopError(str(err), file=file, field="camera") from None
    trajectory = validate_trajectory(raw["trajectory"], file)
    depth_sensor = None if spec.depth_sensor is None else _depth_sensor_from_spec(spec.depth_sensor, file)
    noise = None if spec.noise is None else spec.noise.model_dump()

    scene_dir = path.resolve().parent
    root_dir = None if root is None else Path(root).resolve()
    if root_dir is not None and not root_dir.is_dir():
        raise CamloopError(f"root is not a directory: {root_dir}", file=file)
    resolved = [_resolve_mesh_path(m, i, scene_dir, root_dir, file) for i, m in enumerate(spec.meshes)]
    names: set[str] = set()
    meshes = [_build_mesh(m, i, p, names, file) for i, (m, p) in enumerate(zip(spec.meshes, resolved))]
    lights = default_lights() if spec.lights is None else [_light_from_spec(s) for s in spec.lights]
    return Scene(path=path.resolve(), meshes=meshes, camera=camera, trajectory=trajectory, lights=lights,
                 background=spec.background, ambient=spec.ambient, raw=raw,
                 depth_sensor=depth_sensor, noise=noise)
