"""A rectified stereo pair: the right camera's images and the left image's disparity, frame by frame.

The scene's ``stereo: {baseline: b}`` (:class:`pipeline.scene.schema_capture.StereoSpec`) puts a right
camera with the colour camera's intrinsics at ``T_world_right = T_world_cam @ T_left_right``,
``T_left_right = [I | (b, 0, 0)]`` (:mod:`pipeline.formats.stereo`, docs/CONVENTIONS.md "Stereo").
The frame renderer draws it with the same pyrender scene and GL context as the left camera (only the
camera node moves), exposed like it (:func:`pipeline.render.capture.render_frame`), so colour,
lighting, blur, rolling shutter and channels are those of the left camera's model.

:func:`stereo_images` is part of the per-frame render: it returns the right camera's images and the
disparity as named arrays, which :class:`StereoSequenceWriter` writes before the left frame's own
files (the left rgb PNG, written last, still marks the frame done for resume). The right camera's
flow is computed from its triangle images when every frame is on disk (:func:`finish_right_flow`).
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pipeline.errors import CamloopError
from pipeline.formats.channels import FLOW_CHANNELS, encode_frame_channels
from pipeline.formats.io import encode_depth_png, encode_png
from pipeline.formats.sequence import SequenceWriter
from pipeline.formats.stereo import (
    RIGHT_DIR,
    T_left_right,
    disparity_file,
    disparity_from_depth,
    encode_disparity,
    right_file,
    stereo_block,
    stereo_files,
)
from pipeline.geometry.camera import Intrinsics
from pipeline.render.renderer import RenderResult
from pipeline.scene import Scene
from pipeline.scene.schema_capture import StereoSpec

__all__ = ["check_stereo", "right_poses", "stereo_images", "StereoSequenceWriter", "finish_right_flow",
           "RIGHT_RGB", "RIGHT_DEPTH", "DISPARITY"]

RIGHT_RGB = "right/rgb"
RIGHT_DEPTH = "right/depth"
DISPARITY = "disparity"
_CHANNEL_PREFIX = "right/"


def check_stereo(scene: Scene, intrinsics: Intrinsics, file: str) -> None:
    """Refuse a stereo pair the disparity convention cannot describe (before anything is written)."""
    if scene.capture.stereo is None:
        return
    if intrinsics.distortion is not None:
        raise CamloopError("a rectified stereo pair needs a camera without distortion", file=file, field="stereo")


def right_poses(T_world_cam: NDArray[np.float64], stereo: StereoSpec) -> NDArray[np.float64]:
    """(N, 4, 4) ``T_world_right = T_world_cam @ T_left_right`` of (N, 4, 4) left poses."""
    return np.asarray(T_world_cam, dtype=np.float64) @ T_left_right(stereo.baseline)


def _exact_depth(result: RenderResult) -> NDArray[np.float32]:
    """The camera's exact depth: ``depth_gt`` of a sensor render, else ``depth``."""
    return result.depth_gt if result.depth_gt is not None else result.depth


def stereo_images(render: Callable[[NDArray[np.float64]], RenderResult], fx: float, left: RenderResult,
                  stereo: StereoSpec, channel_images: Any = None) -> dict[str, NDArray]:
    """The right camera's images and the left image's disparity of one frame, by name.

    Parameters
    ----------
    render : callable ``offset (4, 4) -> RenderResult``: the frame rendered as its capture renders it
        (:func:`pipeline.render.capture.render_frame`) with every pose moved by ``offset``; called once,
        with ``T_left_right``, so the right camera is exposed like the left one (blur, rolling shutter).
    fx : the focal length of the disparity, px.
    left : the left camera's render of this frame.
    stereo : the pair.
    channel_images : callable ``RenderResult -> dict | None``: the channel images of a render
        (:func:`pipeline.render.channels.frame_channel_images` with the sequence's channels).

    Returns
    -------
    dict
        ``right/rgb`` (H, W, 3) uint8, ``right/depth`` (H, W) float32 metres (exact), ``disparity``
        (H, W) uint16 (:func:`pipeline.formats.stereo.encode_disparity`), and ``right/<channel>`` for
        each channel image of the right camera.
    """
    right = render(T_left_right(stereo.baseline))
    out: dict[str, NDArray] = {
        RIGHT_RGB: right.color,
        RIGHT_DEPTH: _exact_depth(right),
        DISPARITY: encode_disparity(disparity_from_depth(_exact_depth(left), fx, stereo.baseline)),
    }
    extra = channel_images(right) if channel_images is not None else None
    for name, image in (extra or {}).items():
        out[_CHANNEL_PREFIX + name] = image
    return out


class StereoSequenceWriter(SequenceWriter):
    """A :class:`SequenceWriter` whose frames also carry the right camera's images and the disparity.

    ``write_frame(..., stereo=images)`` takes :func:`stereo_images`' dict; camera.json gets ``stereo``,
    manifest.json ``stereo_baseline_m``. Other parameters: :class:`SequenceWriter`.
    """

    def __init__(self, out_dir: str | Path, intrinsics: Intrinsics, stereo: StereoSpec, **kwargs: Any):
        channels = tuple(kwargs.get("channels", ()))
        extra = dict(kwargs.pop("camera_extra", None) or {})
        extra["stereo"] = stereo_block(stereo.baseline, intrinsics.fx, channels)
        super().__init__(out_dir, intrinsics, camera_extra=extra, **kwargs)
        self.stereo = stereo

    def write_frame(self, i: int, color: NDArray, depth: NDArray, depth_gt: NDArray | None = None,
                    depth_raw: NDArray | None = None, channels: Mapping[str, NDArray] | None = None,
                    stereo: Mapping[str, NDArray] | None = None) -> None:
        """Frame i: the stereo images first (``stereo`` is required), then the left frame's files, each
        atomically (:meth:`encode_frame` then :meth:`write_encoded`)."""
        self.write_encoded(self.encode_frame(i, color, depth, depth_gt, depth_raw, channels=channels, stereo=stereo))

    def encode_frame(self, i: int, color: NDArray, depth: NDArray, depth_gt: NDArray | None = None,
                     depth_raw: NDArray | None = None, *, channels: Mapping[str, NDArray] | None = None,
                     stereo: Mapping[str, NDArray] | None = None) -> list[tuple[str, bytes]]:
        """The files of frame ``i`` (``[(relative path, bytes)]``): the right camera's channels, the
        disparity, the right depth and colour, then :meth:`SequenceWriter.encode_frame`'s (left colour
        last, so it still marks the frame done); nothing written. ``stereo`` is :func:`stereo_images`' dict."""
        if stereo is None:
            raise ValueError("stereo: the sequence has a stereo pair; pass the frame's stereo_images")
        h, w = self.intrinsics.height, self.intrinsics.width
        for key, shape in ((RIGHT_RGB, (h, w, 3)), (RIGHT_DEPTH, (h, w)), (DISPARITY, (h, w))):
            if key not in stereo or np.shape(stereo[key]) != shape:
                raise ValueError(f"stereo[{key!r}]: expected shape {shape}, got "
                                 f"{np.shape(stereo[key]) if key in stereo else 'nothing'}")
        right_channels = {k[len(_CHANNEL_PREFIX):]: v for k, v in stereo.items()
                          if k.startswith(_CHANNEL_PREFIX) and k not in (RIGHT_RGB, RIGHT_DEPTH)}
        files = []
        if self.channels or right_channels:
            files += [(f"{RIGHT_DIR}/{rel}", data)
                      for rel, data in encode_frame_channels(i, right_channels, self.channels, (h, w))]
        files += [(disparity_file(i), encode_png(np.asarray(stereo[DISPARITY], dtype=np.uint16))),
                  (right_file("depth", i), encode_png(encode_depth_png(stereo[RIGHT_DEPTH], self.depth_scale))),
                  (right_file("rgb", i), encode_png(np.asarray(stereo[RIGHT_RGB], dtype=np.uint8)))]
        return files + super().encode_frame(i, color, depth, depth_gt, depth_raw, channels=channels)

    def finish(self, timestamps: NDArray, T_world_cam: NDArray, **kwargs: Any) -> Path:
        """:meth:`SequenceWriter.finish` once every stereo file is on disk."""
        n = len(np.asarray(T_world_cam))
        missing = [f for f in stereo_files(n, self.channels) if not (self.root / f).is_file()]
        if missing:
            raise ValueError(f"stereo: {len(missing)} files not written yet (first: {missing[0]})")
        extra = dict(kwargs.pop("extra", None) or {}, stereo_baseline_m=self.stereo.baseline)
        return super().finish(timestamps, T_world_cam, extra=extra, **kwargs)


def finish_right_flow(root: str | Path, channels: Sequence[str], intrinsics: Intrinsics,
                      T_world_cam: NDArray[np.float64], stereo: StereoSpec, scene: Scene, threads: int = 1) -> None:
    """The right camera's flow files (from its triangle images in ``right/.camloop-faces/``), then its
    scratch folder removed; nothing without a flow channel."""
    from pipeline.render.channels import FlowPass, remove_scratch

    if any(c in FLOW_CHANNELS for c in channels):
        FlowPass(Path(root) / RIGHT_DIR, channels, intrinsics, right_poses(T_world_cam, stereo), scene).finish(threads)
    remove_scratch(Path(root) / RIGHT_DIR)
