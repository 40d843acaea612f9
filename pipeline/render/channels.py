"""The render job's optional channels: each frame's images, then the flow pass over pairs of frames.

Design (docs/CONVENTIONS.md "Ground-truth channels"). Frames are rendered independently, in any
order, by any worker, and may be resumed; flow needs two frames. So:

1. every frame's render writes, beside its colour and depth, its normals and its triangle-index
   image (the triangle the rasteriser drew at each pixel centre: :class:`pipeline.render.faces.FaceView`)
   into the hidden scratch folder ``.camloop-faces/`` -- an integer image, so nothing is quantised;
2. each pair (i, i + 1) gets the forward flow of i and the backward flow of i + 1 from the two
   triangle images, the two poses and the scene's triangles, exactly
   (:func:`pipeline.render.surface.flow_between`): in one process as soon as both frames are
   written, else (workers, a resumed job) when every frame is on disk (:class:`FlowPass`); pairs
   whose four files exist are skipped, and every file is a function of the pair alone, so any
   order, any number of threads and any interruption give the same bytes;
3. the scratch folder is removed when the job ends.
"""
from __future__ import annotations

import shutil
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pipeline.errors import CamloopError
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
from pipeline.formats.io import atomic_write_bytes, encode_png
from pipeline.formats.sequence import SequenceWriter
from pipeline.geometry.camera import Intrinsics
from pipeline.render.faces import MAX_FACES, SceneTriangles
from pipeline.render.renderer import RenderResult
from pipeline.render.surface import encode_normal_image, flow_between, surface_depth
from pipeline.scene import Scene

__all__ = ["check_channels", "frame_channel_images", "FlowPass", "remove_scratch"]


def check_channels(scene: Scene, channels: Sequence[str], file: str) -> None:
    """Refuse channels the scene cannot have (before anything is written): more triangles than the
    face-ID pass's 24 bits can name."""
    if not channels:
        return
    faces = sum(len(part.faces) for mesh in scene.meshes for part in mesh.parts)
    if faces > MAX_FACES:
        raise CamloopError(f"the ground-truth channels ({', '.join(channels)}) need at most {MAX_FACES} triangles, "
                           f"the scene has {faces}", file=file, field="outputs")


def frame_channel_images(result: RenderResult, channels: Sequence[str]) -> dict[str, NDArray] | None:
    """The images of one rendered frame that ``SequenceWriter.write_frame(channels=...)`` takes; None for none.

    Normals are encoded here (:func:`pipeline.render.surface.encode_normal_image`), the triangle image
    is passed as it is for the flow pass.
    """
    if not channels:
        return None
    images: dict[str, NDArray] = {c: encode_normal_image(getattr(result, c)) for c in channels
                                  if c in NORMAL_CHANNELS}
    if any(c in FLOW_CHANNELS for c in channels):
        images[FACES_KEY] = result.face
    return images


class FlowPass:
    """The flow of a sequence's frame pairs (module docstring, step 2).

    In one process, frames arrive in order: :meth:`write_frame` writes a frame and, while the next one
    renders, computes the pair it completes from the triangle images in memory. :meth:`finish`
    computes every pair still missing from the scratch images on disk (frames from an earlier run,
    frames rendered by workers). Each pair's files are a function of that pair alone, so the split
    between the two never changes a byte.

    Parameters
    ----------
    root : the sequence folder.
    channels : the sequence's channels; without a flow channel every method only writes frames.
    intrinsics : the camera of the images (distortion included).
    poses : (N, 4, 4) float64 ``T_world_cam``.
    scene : the scene (or its triangle table: the index the triangle images use).
    """

    def __init__(self, root: str | Path, channels: Sequence[str], intrinsics: Intrinsics,
                 poses: NDArray[np.float64], scene: Scene | SceneTriangles):
        self.root = Path(root)
        self.channels = tuple(channels)
        self.enabled = any(c in FLOW_CHANNELS for c in self.channels) and len(poses) > 1
        self.intrinsics = intrinsics
        self.poses = np.asarray(poses, dtype=np.float64)
        self._scene = scene
        self._triangles: SceneTriangles | None = scene if isinstance(scene, SceneTriangles) else None
        self._recent: dict[int, NDArray[np.int32]] = {}     # the last frames written, by index
        self._depths: dict[int, tuple[NDArray[np.int32], NDArray[np.float64]]] = {}

    @property
    def triangles(self) -> SceneTriangles:
        if self._triangles is None:
            self._triangles = SceneTriangles.from_scene(self._scene)
        return self._triangles

    def write_frame(self, writer: SequenceWriter, i: int, *args: Any, **kwargs: Any) -> None:
        """``writer.write_frame(i, ...)``, then the pairs frame i completes with a frame in memory."""
        writer.write_frame(i, *args, **kwargs)
        if not self.enabled:
            return
        self._recent[i] = (kwargs.get("channels") or {})[FACES_KEY]
        for first in (i - 1, i):
            if first in self._recent and first + 1 in self._recent:
                self._write_pair(first, self._recent)
        self._recent = {k: v for k, v in self._recent.items() if k >= i - 1}

    def finish(self, threads: int = 1) -> None:
        """Every pair not yet on disk, from the scratch images (``threads`` pairs at once)."""
        if not self.enabled:
            return
        pairs = range(len(self.poses) - 1)
        _ = self.triangles              # built once, before any thread needs it
        if threads <= 1:
            for i in pairs:
                self._write_pair(i)
            return
        with ThreadPoolExecutor(max_workers=threads) as pool:   # the kernels and the encoder release the GIL
            list(pool.map(self._write_pair, pairs))

    def _depth(self, k: int, faces: NDArray[np.int32]) -> NDArray[np.float64]:
        """Frame k's exact surface depth (kept for the other pair frame k belongs to)."""
        cached = self._depths.get(k)
        if cached is None or cached[0] is not faces:
            cached = (faces, surface_depth(faces, self.triangles, self.poses[k], self.intrinsics))
            self._depths = {**{m: v for m, v in self._depths.items() if abs(m - k) <= 1}, k: cached}
        return cached[1]

    def _write_pair(self, i: int, faces: dict[int, NDArray[np.int32]] | None = None) -> None:
        """Flow files of pair (i, i + 1); nothing when they all exist."""
        todo = [(c, k) for c, k in ((FLOW_FORWARD, i), (FLOW_BACKWARD, i + 1)) if c in self.channels
                and not ((self.root / frame_file(c, k)).is_file() and (self.root / valid_file(c, k)).is_file())]
        if not todo:
            return
        faces = faces if faces is not None else {k: read_faces(faces_file(self.root, k)) for k in (i, i + 1)}
        for channel, k in todo:
            j = i + 1 if k == i else i
            flow, valid = flow_between(faces[k], self.poses[k], faces[j], self.poses[j], self.triangles,
                                       self.intrinsics, z_src=self._depth(k, faces[k]))
            # The mask first: the .flo marks the pair done.
            atomic_write_bytes(self.root / valid_file(channel, k), encode_png(encode_valid(valid), unfiltered=True))
            write_flo(self.root / frame_file(channel, k), flow)


def remove_scratch(root: str | Path) -> None:
    """Remove the triangle images of a finished job (``.camloop-faces/``), if any."""
    shutil.rmtree(Path(root) / FACES_DIR, ignore_errors=True)
