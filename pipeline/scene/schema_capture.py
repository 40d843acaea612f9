"""The scene file's capture keys: a stereo pair, the exposure (motion blur) and a rolling shutter.

``stereo: {baseline: 0.12}`` (metres > 0, along the colour camera's +x) adds a right camera;
``camera.exposure`` (seconds >= 0, default 0), ``camera.exposure_samples`` (integer >= 1, default 8) and
``camera.rolling_shutter: {readout: 0.03, rows_per_band: 4}`` (seconds >= 0 from the first row to the
last; integer >= 1) say how each frame is exposed. Together they become :class:`CaptureSpec`
(``SceneFileSpec.capture`` / ``Scene.capture``); without any of them ``CaptureSpec()``, which changes
nothing. Schema types of :mod:`pipeline.scene.schema`, kept apart to keep that module small; the
rendering is :mod:`pipeline.render.stereo` and :mod:`pipeline.render.exposure` (docs/CONVENTIONS.md
"Stereo, motion blur and rolling shutter").
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from pydantic import BaseModel, Field, Strict

from pipeline.scene.schema_types import Section

__all__ = ["CaptureSpec", "StereoSpec", "RollingShutterSpec", "Stereo", "RollingShutter", "capture_spec",
           "CameraCaptureKeys", "SceneCaptureKeys",
           "DEFAULT_EXPOSURE_SAMPLES", "DEFAULT_ROWS_PER_BAND"]

DEFAULT_EXPOSURE_SAMPLES = 8
DEFAULT_ROWS_PER_BAND = 4
MAX_EXPOSURE_SAMPLES = 256

_PosNum = Annotated[float, Strict(), Field(gt=0)]
_NonNeg = Annotated[float, Strict(), Field(ge=0)]
_PosInt = Annotated[int, Strict(), Field(ge=1)]


class Stereo(Section):
    """``stereo:``: the right camera ``baseline`` metres along the colour camera's +x."""

    baseline: _PosNum


class RollingShutter(Section):
    """``camera.rolling_shutter:``: ``readout`` seconds from the first row to the last, bands of rows."""

    readout: _NonNeg
    rows_per_band: _PosInt = DEFAULT_ROWS_PER_BAND


ExposureSamples = Annotated[int, Strict(), Field(ge=1, le=MAX_EXPOSURE_SAMPLES)]
Exposure = _NonNeg


class CameraCaptureKeys(BaseModel):
    """The ``camera:`` section's capture keys (a base of the schema's camera model)."""

    exposure: Exposure | None = None
    exposure_samples: ExposureSamples | None = None
    rolling_shutter: RollingShutter | None = None


class SceneCaptureKeys(BaseModel):
    """The scene file's top-level capture key (a base of the schema's file model)."""

    stereo: Stereo | None = None


@dataclass(frozen=True)
class StereoSpec:
    """A rectified stereo pair: the right camera at ``T_left_right = [I | (baseline, 0, 0)]``, metres."""

    baseline: float


@dataclass(frozen=True)
class RollingShutterSpec:
    """Row r of an H-row image is exposed at ``t + r readout / (H - 1)``; rendered ``rows_per_band`` rows at a time."""

    readout: float
    rows_per_band: int = DEFAULT_ROWS_PER_BAND


@dataclass(frozen=True)
class CaptureSpec:
    """How each frame is captured beyond one instantaneous pinhole image.

    Attributes
    ----------
    stereo : StereoSpec or None
        A right camera (None: mono).
    exposure : float
        Shutter time in seconds, centred on the frame time (0: a sharp image).
    exposure_samples : int
        Sub-frames averaged over the exposure.
    rolling_shutter : RollingShutterSpec or None
        None: a global shutter.
    """

    stereo: StereoSpec | None = None
    exposure: float = 0.0
    exposure_samples: int = DEFAULT_EXPOSURE_SAMPLES
    rolling_shutter: RollingShutterSpec | None = None

    @property
    def blurred(self) -> bool:
        """True when colour is the mean of sub-frames (an exposure > 0 and more than one sample)."""
        return self.exposure > 0 and self.exposure_samples > 1

    @property
    def rolling(self) -> bool:
        """True when rows are exposed at different instants."""
        return self.rolling_shutter is not None and self.rolling_shutter.readout > 0


def capture_spec(stereo: Stereo | None, camera: CameraCaptureKeys) -> CaptureSpec:
    """The validated keys (None: absent) as a :class:`CaptureSpec`."""
    exposure, exposure_samples, rolling_shutter = camera.exposure, camera.exposure_samples, camera.rolling_shutter
    return CaptureSpec(
        stereo=None if stereo is None else StereoSpec(float(stereo.baseline)),
        exposure=0.0 if exposure is None else float(exposure),
        exposure_samples=DEFAULT_EXPOSURE_SAMPLES if exposure_samples is None else int(exposure_samples),
        rolling_shutter=None if rolling_shutter is None else RollingShutterSpec(float(rolling_shutter.readout),
                                                                                int(rolling_shutter.rows_per_band)))
