"""The options of a render job (`camloop render`, `camloop demo`): one frozen, validated dataclass.

A new option is a field here, an argument in :func:`pipeline.cli.render.add_render_options` and its
use; :func:`pipeline.render.job.render_sequence` and the job file pass the object through untouched.
Options that shape the output files are recorded in manifest.json as they were given
(:meth:`RenderOptions.recorded`); those that only say how to run (workers, overwrite, resume, root)
are not, so a resumed or parallel run writes the same bytes as a plain one.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
from dataclasses import dataclass, field
from numbers import Integral, Real
from pathlib import Path
from typing import Any

from pipeline.checks import MAX_IMAGE_SIDE, available_cores
from pipeline.errors import CamloopError

__all__ = ["RenderOptions", "MAX_FRAMES", "MAX_SIDE"]

MAX_FRAMES = 100_000
MAX_SIDE = MAX_IMAGE_SIDE


def _how(default: Any) -> Any:
    """A field that says how to run the job, not what it writes (left out of the manifest)."""
    return field(default=default, metadata={"recorded": False})


def _when_set(default: Any) -> Any:
    """A field that shapes the output only when it differs from its default (then it is recorded), so
    the manifest of a run without it stays what it was before the option existed."""
    return field(default=default, metadata={"recorded": "when set"})


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


@dataclass(frozen=True)
class RenderOptions:
    """Validated options of a render job; errors are :class:`CamloopError` naming the CLI option.

    Attributes
    ----------
    frames : int or None
        Frame count in [1, 100000] (overrides ``trajectory.frames``).
    fps : float or None
        Frame rate > 0 for timestamps and the video (default: the scene's, else 30).
    width, height : int or None
        Image size in [1, 16384]; intrinsics are rescaled exactly (one given: aspect kept).
    seed : int
        Seeds (>= 0) the random pose samplers and, unless the scene sets its own, the noise.
    video : bool
        Write the flythrough video.
    cull_back_faces : bool
        Cull back faces like stock OpenGL in every camera (faster; exact for closed meshes seen from
        outside) instead of drawing two-sided surfaces as ``camloop compare`` ray-casts them (but for
        the side of a closed mesh no camera sees first, :mod:`pipeline.render.culling`).
    allow_missing_textures : bool
        Render the parts whose texture is missing or does not decode with their material colour
        instead of refusing the scene (recorded: it changes the frames).
    workers : int
        Render processes (>= 1), one OSMesa context each; the job uses at most the cores available
        (:meth:`capped_workers`).
    overwrite, resume : bool
        Replace an existing sequence folder / finish an interrupted job in it (not both).
    root : Path or None
        Confine mesh paths to this folder (for untrusted scene files).
    """

    frames: int | None = None
    fps: float | None = None
    width: int | None = None
    height: int | None = None
    seed: int = 0
    video: bool = True
    cull_back_faces: bool = False
    allow_missing_textures: bool = _when_set(False)
    workers: int = _how(1)
    overwrite: bool = _how(False)
    resume: bool = _how(False)
    root: Path | None = _how(None)

    def __post_init__(self) -> None:
        for name, low, high in (("frames", 1, MAX_FRAMES), ("width", 1, MAX_SIDE), ("height", 1, MAX_SIDE)):
            value = getattr(self, name)
            if value is not None:
                self._set(name, _integer(name, value))
                if not low <= getattr(self, name) <= high:
                    raise CamloopError(f"must be between {low} and {high}, got {value}", field=_flag(name))
        if self.fps is not None:
            if isinstance(self.fps, bool) or not isinstance(self.fps, Real) or not (
                    math.isfinite(self.fps) and self.fps > 0):
                raise CamloopError(f"must be > 0, got {self.fps}", field="--fps")
            self._set("fps", float(self.fps))
        self._set("seed", _integer("seed", self.seed))
        if self.seed < 0:
            raise CamloopError(f"must be >= 0, got {self.seed}", field="--seed")
        self._set("workers", _integer("workers", self.workers))
        if self.workers < 1:
            raise CamloopError(f"must be >= 1, got {self.workers}", field="--workers")
        for name in ("video", "cull_back_faces", "allow_missing_textures", "overwrite", "resume"):
            if not isinstance(getattr(self, name), bool):
                raise CamloopError(f"must be true or false, got {getattr(self, name)!r}", field=_flag(name))
        if self.overwrite and self.resume:
            raise CamloopError("choose one of --overwrite and --resume", field="--resume")
        if self.root is not None:
            self._set("root", Path(self.root))

    def _set(self, name: str, value: Any) -> None:
        object.__setattr__(self, name, value)

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> RenderOptions:
        """The options of a parsed command line (the attributes named like the fields)."""
        return cls(**{f.name: getattr(args, f.name) for f in dataclasses.fields(cls) if hasattr(args, f.name)})

    def capped_workers(self) -> tuple[RenderOptions, str | None]:
        """These options with ``workers`` at most the cores available, and the line that says so (None
        when nothing changed): more render processes than cores only share them, each with its own
        memory."""
        cores = available_cores()
        if self.workers <= cores:
            return self, None
        return (self.replace(workers=cores),
                f"--workers {self.workers}: using {cores}, the cores available to this process")

    def replace(self, **changes: Any) -> RenderOptions:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def recorded(self) -> dict[str, Any]:
        """The options that shape the output, as given (JSON-ready): what manifest.json records."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.metadata.get("recorded", True) is True
                or (f.metadata.get("recorded") == "when set" and getattr(self, f.name) != f.default)}


def _integer(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise CamloopError(f"must be an integer, got {value!r}", field=_flag(name))
    return int(value)
