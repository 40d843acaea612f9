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
from pipeline.formats.channels import channels_from_outputs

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
    outputs : tuple of str or None
        The optional ground-truth channels (:data:`pipeline.formats.channels.OUTPUT_NAMES`: normal,
        normal_shading, flow, flow_forward, flow_backward), replacing the scene's ``outputs:``;
        ``()`` for none. None (default): the scene's. Recorded in the manifest only when given, so a
        render without it writes the same manifest as before the option existed.
    workers : int or None
        Render processes (>= 1), one OSMesa context each; None: one per core available (with ``ray``:
        one Ray actor per CPU of the cluster). Locally the job uses at most the cores available
        (:meth:`capped_workers`).
    ray : str or None
        Render on a Ray cluster: its address, ``auto`` (the running cluster) or ``local`` (start one).
    shared_storage : bool
        With ``ray``: the output folder is the same path on every node (a shared file system), so the
        actors write the PNGs there themselves instead of sending their bytes to this machine.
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
    outputs: tuple[str, ...] | None = _when_set(None)
    workers: int | None = _how(1)
    ray: str | None = _how(None)
    shared_storage: bool = _how(False)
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
        if self.workers is not None:
            self._set("workers", _integer("workers", self.workers))
            if self.workers < 1:
                raise CamloopError(f"must be >= 1 or auto, got {self.workers}", field="--workers")
        if self.ray is not None and (not isinstance(self.ray, str) or not self.ray.strip()):
            raise CamloopError(f"must be a Ray address, auto or local, got {self.ray!r}", field="--ray")
        for name in ("video", "cull_back_faces", "allow_missing_textures", "shared_storage", "overwrite", "resume"):
            if not isinstance(getattr(self, name), bool):
                raise CamloopError(f"must be true or false, got {getattr(self, name)!r}", field=_flag(name))
        if self.shared_storage and self.ray is None:
            raise CamloopError("is for Ray workers; give --ray too", field="--shared-storage")
        if self.overwrite and self.resume:
            raise CamloopError("choose one of --overwrite and --resume", field="--resume")
        if self.root is not None:
            self._set("root", Path(self.root))
        if self.outputs is not None:
            self._set("outputs", _outputs(self.outputs))

    def _set(self, name: str, value: Any) -> None:
        object.__setattr__(self, name, value)

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> RenderOptions:
        """The options of a parsed command line (the attributes named like the fields)."""
        return cls(**{f.name: getattr(args, f.name) for f in dataclasses.fields(cls) if hasattr(args, f.name)})

    def capped_workers(self) -> tuple[RenderOptions, str | None]:
        """These options with ``workers`` at most the cores available, and the line that says so (None
        when nothing changed): more render processes than cores only share them, each with its own
        memory. ``auto`` and Ray actors (the cluster's CPUs, not this machine's) are left as they are."""
        cores = available_cores()
        if self.ray is not None or self.workers is None or self.workers <= cores:
            return self, None
        return (self.replace(workers=cores),
                f"--workers {self.workers}: using {cores}, the cores available to this process")

    def replace(self, **changes: Any) -> RenderOptions:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def recorded(self) -> dict[str, Any]:
        """The options that shape the output, as given (JSON-ready): what manifest.json records."""
        out = {}
        for f in dataclasses.fields(self):
            recorded, value = f.metadata.get("recorded", True), getattr(self, f.name)
            if recorded is True or (recorded == "when set" and value != f.default):
                out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    def channels(self, scene_outputs: tuple[str, ...]) -> tuple[str, ...]:
        """The channels to write: ``outputs`` when given, else the scene's (``Scene.outputs``)."""
        return scene_outputs if self.outputs is None else channels_from_outputs(self.outputs)


def _integer(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise CamloopError(f"must be an integer, got {value!r}", field=_flag(name))
    return int(value)


def _outputs(value: Any) -> tuple[str, ...]:
    """A list of output names, checked (unknown or repeated names name --outputs)."""
    if isinstance(value, str) or not isinstance(value, (list, tuple)):
        raise CamloopError(f"must be a list of output names, got {value!r}", field="--outputs")
    try:
        channels_from_outputs(value)
    except ValueError as err:
        raise CamloopError(str(err), field="--outputs") from None
    return tuple(value)
