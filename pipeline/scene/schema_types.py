"""The value types of the scene file's schema (:mod:`pipeline.scene.schema`): strict numbers, bounded
coordinates, image sides, vectors and colours, and the validators of single keys they share."""
from __future__ import annotations

import difflib
import math
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, Strict, model_validator

from pipeline.checks import MAX_IMAGE_SIDE
from pipeline.scene.schema_errors import unknown_key_error

__all__ = [
    "Section",
    "MAX_COORDINATE",
    "Num",
    "Coord",
    "PosNum",
    "PosCoord",
    "NonNeg",
    "Int",
    "Side",
    "Bool",
    "Str",
    "Unit",
    "Vec3",
    "Vec4",
    "RGB",
    "RGBA",
    "unit_quaternion",
    "distortion_length",
]

MAX_COORDINATE = 1e15
"""Largest magnitude of a position, offset or length (metres): beyond it the camera geometry's squares
and differences overflow or lose every digit, and a message about the result would blame the wrong key."""


def _bounded(value: float) -> float:
    if not -MAX_COORDINATE <= value <= MAX_COORDINATE:
        raise ValueError(f"must be within +-{MAX_COORDINATE:g} (larger values overflow the camera geometry)")
    return value


Num = Annotated[float, Strict()]
Coord = Annotated[float, Strict(), AfterValidator(_bounded)]
PosNum = Annotated[float, Strict(), Field(gt=0)]
PosCoord = Annotated[float, Strict(), Field(gt=0), AfterValidator(_bounded)]
NonNeg = Annotated[float, Strict(), Field(ge=0)]
Int = Annotated[int, Strict()]
Side = Annotated[int, Strict(), Field(ge=1, le=MAX_IMAGE_SIDE)]
Bool = Annotated[bool, Strict()]
Str = Annotated[str, Strict()]
Unit = Annotated[float, Strict(), Field(ge=0, le=1)]


def _length(*sizes: int, what: str = "numbers") -> AfterValidator:
    def check(value: list) -> list:
        if len(value) not in sizes:
            raise ValueError(f"must be a list of {' or '.join(map(str, sizes))} {what}")
        return value
    return AfterValidator(check)


Vec3 = Annotated[list[Coord], _length(3)]
Vec4 = Annotated[list[Num], _length(4)]
RGB = Annotated[list[Unit], _length(3, what="numbers in [0, 1]")]
RGBA = Annotated[list[Unit], _length(3, 4, what="numbers in [0, 1]")]


def unit_quaternion(q: list[float]) -> list[float]:
    """``q`` if it is a unit quaternion to 1e-6 (a validator of ``rotation_wxyz`` keys)."""
    norm = math.sqrt(sum(c * c for c in q))
    if abs(norm - 1.0) > 1e-6:
        raise ValueError(f"must be a unit quaternion [w, x, y, z] (| |q| - 1 | <= 1e-6), norm {norm:.9g}")
    return q


def distortion_length(value: list[float] | None) -> list[float] | None:
    """``value`` if it has an OpenCV coefficient count (a validator of ``distortion`` keys)."""
    if value is not None and len(value) not in (0, 4, 5, 8):
        raise ValueError("must have 4, 5 or 8 coefficients [k1, k2, p1, p2[, k3[, k4, k5, k6]]]")
    return value


class Section(BaseModel):
    """A mapping of a camloop YAML file (scene, dataset): unknown keys are errors with a did-you-mean hint."""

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
                    raise unknown_key_error(str(key), hint)
        return data
