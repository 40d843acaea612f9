"""The render job's record: everything the frames depend on, so ``--resume`` continues only the same job.

The record (the content of the job file, ``.camloop-job.json``) holds the options that change the
output's bytes (:meth:`pipeline.render.options.RenderOptions.recorded`), the frame count and image
size they resolve to, and the sha256 of every input file (``Scene.source_files``: the scene file, each
mesh file and each file a mesh referred to, textures included). A resume whose record differs is
refused with one line naming what changed: the file, or the options by their CLI names.
"""
from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from pipeline.geometry.camera import Intrinsics
from pipeline.render.options import RenderOptions
from pipeline.scene import Scene, Trajectory

__all__ = ["job_record", "file_fingerprints", "job_difference"]

_CHUNK = 1 << 20


def file_fingerprints(paths: Iterable[Path]) -> dict[str, str | None]:
    """``{absolute path: sha256 hex}`` of each file; None for one that does not exist (a texture the
    job was allowed to go without: it appearing later changes the frames too)."""
    out: dict[str, str | None] = {}
    for path in paths:
        digest = hashlib.sha256()
        try:
            with open(path, "rb") as f:
                for block in iter(lambda: f.read(_CHUNK), b""):
                    digest.update(block)
        except FileNotFoundError:
            out[Path(path).as_posix()] = None
            continue
        out[Path(path).as_posix()] = digest.hexdigest()
    return out


def job_record(scene: Scene, options: RenderOptions, trajectory: Trajectory, intrinsics: Intrinsics) -> dict[str, Any]:
    """The job file's content (JSON-ready): recorded options, frames, image size, input fingerprints."""
    return {
        **options.recorded(),
        "inputs": file_fingerprints(scene.source_files),
        "frames": len(trajectory),
        "width": intrinsics.width,
        "height": intrinsics.height,
    }


def job_difference(previous: Any, current: dict[str, Any]) -> str | None:
    """None when a job file's record ``previous`` is ``current``; else what differs, in one line:
    ``the input /abs/table.glb changed since the job started`` or ``it was started with different settings
    (--frames, --seed)``."""
    if previous == current:
        return None
    if not isinstance(previous, dict):
        return "its job file is not a camloop job record"
    keys = sorted(k for k in set(previous) | set(current) if k != "inputs" and previous.get(k) != current.get(k))
    before, now = previous.get("inputs"), current["inputs"]
    if keys or not isinstance(before, dict):
        flags = [f"--{k.replace('_', '-')}" if k in RenderOptions.__dataclass_fields__ else k for k in keys]
        flags += [] if isinstance(before, dict) else ["inputs"]
        return f"it was started with different settings ({', '.join(flags)})"
    changed = [p for p in now if p in before and before[p] != now[p]]
    added = [p for p in now if p not in before]
    dropped = [p for p in before if p not in now]
    total = len(changed) + len(added) + len(dropped)
    more = f" (and {total - 1} more)" if total > 1 else ""
    if changed:
        path = changed[0]
        state = " (missing now)" if now[path] is None else " (it was missing then)" if before[path] is None else ""
        return f"the input {path} changed since the job started{state}{more}"
    if added:
        return f"the input {added[0]} is read now but was not when the job started{more}"
    return f"the input {dropped[0]} was read when the job started but is not now{more}"
