"""The render job's optional channels: each frame's images, then the flow pass over pairs of frames.

Design (docs/CONVENTIONS.md "Ground-truth channels"). Frames are rendered independently, in any
order, by any worker, and may be resumed; flow needs two frames. So:

1. every frame's render writes, beside its colour and depth, its normals and its triangle-index
   image (the triangle the rasteriser drew at each pixel centre: :class:`pipeline.render.faces.FaceView`)
   into the hidden scratch folder ``.camloop-faces/`` -- an integer image, so nothing is quantised;
2. when every frame is on disk, the flow pass takes each pair (i, i + 1): forward flow of i and
   backward flow of i + 1 come from the two triangle images, the two poses and the scene's
   triangles, exactly (:func:`pipeline.render.surface.flow_between`); pairs whose four files exist
   are skipped (a resumed pass), and every file is a function of the pair alone, so any order, any
   number of threads and any interruption give the same bytes;
3. the scratch folder is removed when the job ends.
"""
from __future__ import annotations

import shutil
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from pipeline.formats.channels import (
    FACES_DIR,
    FACES_KEY,
    FLOW_BACKWARD,
    FLOW_CHANNELS,
    FLOW_FORWARD,
    NORMAL_CHANNELS,
    encode_valid,
    faces_file,
    frame_file,
    read_faces,
    valid_file,
    write_flo,
)
from pipeline.formats.io import write_png
from pipeline.geometry.camera import Intrinsics
from pipeline.render.faces import SceneTriangles
from pipeline.render.renderer import RenderResult
from pipeline.render.surface import flow_between
from pipeline.scene import Scene

__all__ = ["frame_channel_images", "write_flow", "remove_scratch"]


def frame_channel_images(result: RenderResult, channels: Sequence[str]) -> dict[str, NDArray] | None:
    """The images of one rendered frame that ``SequenceWriter.write_frame(channels=...)`` takes; None for none."""
    if not channels:
        return None
    images: dict[str, NDArray] = {c: getattr(result, c) for c in channels if c in NORMAL_CHANNELS}
    if any(c in FLOW_CHANNELS for c in channels):
        images[FACES_KEY] = result.face
    return images


def _pair_files(root: Path, channels: Sequence[str], i: int) -> list[tuple[str, int]]:
    """The (channel, frame) flow outputs of pair (i, i + 1) that the sequence has."""
    out = []
    if FLOW_FORWARD in channels:
        out.append((FLOW_FORWARD, i))
    if FLOW_BACKWARD in channels:
        out.append((FLOW_BACKWARD, i + 1))
    return out


def _write_pair(root: Path, channels: Sequence[str], i: int, poses: NDArray[np.float64],
                triangles: SceneTriangles, intrinsics: Intrinsics) -> None:
    """Flow files of pair (i, i + 1) (module docstring, step 2); nothing when they all exist."""
    todo = [(c, k) for c, k in _pair_files(root, channels, i)
            if not ((root / frame_file(c, k)).is_file() and (root / valid_file(c, k)).is_file())]
    if not todo:
        return
    faces = {k: read_faces(faces_file(root, k)) for k in (i, i + 1)}
    for channel, k in todo:
        j = i + 1 if k == i else i
        flow, valid = flow_between(faces[k], poses[k], faces[j], poses[j], triangles, intrinsics)
        write_png(root / valid_file(channel, k), encode_valid(valid))   # mask first: the .flo marks done
        write_flo(root / frame_file(channel, k), flow)


def write_flow(root: str | Path, channels: Sequence[str], intrinsics: Intrinsics, poses: NDArray[np.float64],
               scene: Scene | SceneTriangles, threads: int = 1) -> None:
    """The flow pass (module docstring, step 2) over a sequence folder whose frames are all on disk.

    Parameters
    ----------
    root : the sequence folder (its ``.camloop-faces/`` holds every frame's triangle image).
    channels : the sequence's channels; nothing to do without a flow channel.
    intrinsics : the camera of the images (distortion included).
    poses : (N, 4, 4) float64 ``T_world_cam``.
    scene : the scene (or its triangle table: the index the triangle images use).
    threads : pairs computed at once (the kernels and the PNG encoder release the GIL).
    """
    root = Path(root)
    if not any(c in FLOW_CHANNELS for c in channels) or len(poses) < 2:
        return
    triangles = scene if isinstance(scene, SceneTriangles) else SceneTriangles.from_scene(scene)

    def one(i: int) -> None:
        _write_pair(root, channels, i, poses, triangles, intrinsics)

    if threads <= 1:
        for i in range(len(poses) - 1):
            one(i)
        return
    with ThreadPoolExecutor(max_workers=threads) as pool:
        list(pool.map(one, range(len(poses) - 1)))


def remove_scratch(root: str | Path) -> None:
    """Remove the triangle images of a finished job (``.camloop-faces/``), if any."""
    shutil.rmtree(Path(root) / FACES_DIR, ignore_errors=True)
