"""How a frame is captured: a global or rolling shutter, a sharp or blurred exposure; the poses it takes.

:class:`FramePoses` holds the poses one frame is rendered at and :func:`render_frame` renders it
through the one frame renderer; both are cheap to pickle and run in any process.

Rolling shutter (``camera.rolling_shutter: {readout: R, rows_per_band: B}``)
    row r of an H-row image is exposed at ``t + r R / (H - 1)`` (top row at the frame time t). The
    rows are rendered in bands of B rows (the last band may be shorter), each band from the pose at
    its middle row's instant (``t + (first + last) / 2 R / (H - 1)``); every image of the frame
    (colour, depth, depth_gt, normals, the triangle image) takes each band's rows from that band's
    render, so the band bound is half a band: a row's pose is at most ``(B - 1) / 2 R / (H - 1)``
    seconds from its own. ``rows_per_band: 1`` is exact per row. ``row_poses/NNNNNN.txt`` holds the
    pose of every row (one TUM line per row, its own instant). Poses come from the continuous
    trajectory (:func:`pipeline.render.exposure.poses_at`).
Motion blur
    :mod:`pipeline.render.exposure`.

Not combined (refused by :func:`check_capture` before anything is written): a rolling shutter with
motion blur, with optical flow (flow assumes one pose per image), with a depth sensor (its own
image has other rows) or with a stereo pair (compare's proof of the pair assumes one pose per
image); motion blur is combined with everything else.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from pipeline.errors import CamloopError
from pipeline.formats.channels import FLOW_CHANNELS
from pipeline.formats.tum import write_groundtruth
from pipeline.render.exposure import blurred_color, poses_at, subframe_poses
from pipeline.render.renderer import Renderer, RenderResult
from pipeline.scene import Scene
from pipeline.scene.schema_capture import CaptureSpec, RollingShutterSpec

__all__ = ["FramePoses", "CapturePoses", "render_frame", "check_capture", "band_rows", "row_times",
           "write_row_poses", "rolling_block", "row_poses_file", "capture_files", "ROW_POSES_DIR"]

ROW_POSES_DIR = "row_poses"
_ROW_HEADER = ("# row poses of one frame: T_world_cam of each image row (row 0 first) at its own instant",
               "# timestamp tx ty tz qx qy qz qw")
_BANDED = ("color", "depth", "depth_gt", "instance", "face", "normal", "normal_shading")


def band_rows(height: int, rows_per_band: int) -> tuple[tuple[int, int], ...]:
    """The bands ``(first, stop)`` of ``height`` rows, ``rows_per_band`` rows each (the last may be shorter)."""
    return tuple((r, min(r + rows_per_band, height)) for r in range(0, height, rows_per_band))


def row_times(t: float, height: int, readout: float) -> NDArray[np.float64]:
    """(H,) instants of the rows: ``t + r readout / (H - 1)`` (all t for one row)."""
    return float(t) + float(readout) * np.arange(height, dtype=np.float64) / max(height - 1, 1)


def _band_times(t: float, height: int, rolling: RollingShutterSpec) -> NDArray[np.float64]:
    bands = band_rows(height, rolling.rows_per_band)
    mids = np.array([(first + stop - 1) / 2.0 for first, stop in bands])
    return float(t) + rolling.readout * mids / max(height - 1, 1)


@dataclass(frozen=True)
class FramePoses:
    """The poses one frame is rendered at.

    ``T_world_cam`` (4, 4) its own instant; ``sub`` (S, 4, 4) the sub-frames of a blurred exposure or
    None; ``bands`` (K, 4, 4) the poses of the row bands of a rolling shutter or None, with
    ``band_rows`` their ``(first, stop)`` rows.
    """

    T_world_cam: NDArray[np.float64]
    sub: NDArray[np.float64] | None = None
    bands: NDArray[np.float64] | None = None
    band_rows: tuple[tuple[int, int], ...] = ()


@dataclass(frozen=True)
class CapturePoses:
    """The poses of every frame of a sequence (``sub`` (N, S, 4, 4), ``bands`` (N, K, 4, 4) or None)."""

    T_world_cam: NDArray[np.float64]
    sub: NDArray[np.float64] | None = None
    bands: NDArray[np.float64] | None = None
    band_rows: tuple[tuple[int, int], ...] = ()

    @classmethod
    def plan(cls, T_world_cam: NDArray[np.float64], timestamps: NDArray[np.float64], capture: CaptureSpec,
             height: int) -> CapturePoses:
        """Every frame's poses for ``capture`` (images of ``height`` rows)."""
        T = np.asarray(T_world_cam, dtype=np.float64)
        sub = subframe_poses(T, timestamps, capture)
        if not capture.rolling:
            return cls(T, sub)
        rolling = capture.rolling_shutter
        times = np.concatenate([_band_times(t, height, rolling) for t in timestamps])
        bands = poses_at(T, timestamps, times).reshape(len(T), -1, 4, 4)
        return cls(T, sub, bands, band_rows(height, rolling.rows_per_band))

    def frame(self, i: int) -> FramePoses:
        return FramePoses(self.T_world_cam[i], None if self.sub is None else self.sub[i],
                          None if self.bands is None else self.bands[i], self.band_rows)


def _banded(renderer: Renderer, poses: NDArray[np.float64], rows: Sequence[tuple[int, int]],
            frame: int) -> RenderResult:
    """One image whose row bands come from the renders at (K, 4, 4) ``poses``."""
    out: RenderResult | None = None
    for T, (first, stop) in zip(poses, rows):
        band = renderer.render(T, frame=frame)
        if out is None:
            out = dataclasses.replace(band, **{k: np.array(getattr(band, k)) for k in _BANDED
                                               if getattr(band, k) is not None})
            continue
        for key in _BANDED:
            image = getattr(band, key)
            if image is not None:
                getattr(out, key)[first:stop] = image[first:stop]
    return out


def render_frame(renderer: Renderer, poses: FramePoses, frame: int,
                 offset: NDArray[np.float64] | None = None) -> RenderResult:
    """Frame ``frame`` as its capture renders it; ``offset`` (4, 4) moves every pose to another camera of the
    rig (``T @ offset``: the right camera of a stereo pair)."""
    offset = np.eye(4) if offset is None else np.asarray(offset, dtype=np.float64)
    if poses.bands is not None:
        return _banded(renderer, poses.bands @ offset, poses.band_rows, frame)
    T = poses.T_world_cam @ offset
    if poses.sub is None:
        return renderer.render(T, frame=frame)
    color = blurred_color(renderer, poses.sub @ offset, frame)
    if renderer.sensor is None and renderer.triangles is None and not renderer.segmentation:
        # Only the depth is needed at the frame's own instant: the depth-only pass, not a shaded one.
        return RenderResult(color=color, depth=renderer.render_depth(T))
    return dataclasses.replace(renderer.render(T, frame=frame), color=color)


def check_capture(scene: Scene, channels: Sequence[str], file: str) -> None:
    """Refuse the combinations the module docstring lists (CamloopError naming the key)."""
    capture = scene.capture
    if not capture.rolling:
        return
    field = "camera.rolling_shutter"
    if capture.blurred:
        raise CamloopError("a rolling shutter with motion blur (camera.exposure) is not supported", file=file,
                           field=field)
    if any(c in FLOW_CHANNELS for c in channels):
        raise CamloopError("a rolling shutter with optical flow is not supported (flow needs one pose per image)",
                           file=file, field=field)
    if scene.depth_rig is not None:
        raise CamloopError("a rolling shutter with a depth_sensor is not supported", file=file, field=field)
    if capture.stereo is not None:
        raise CamloopError("a rolling shutter with a stereo pair is not supported", file=file, field=field)


def row_poses_file(i: int) -> str:
    """Relative path of frame ``i``'s row poses: ``row_poses/000000.txt``."""
    return f"{ROW_POSES_DIR}/{int(i):06d}.txt"


def write_row_poses(root: str | Path, T_world_cam: NDArray[np.float64], timestamps: NDArray[np.float64],
                    capture: CaptureSpec, height: int) -> list[str]:
    """``row_poses/NNNNNN.txt`` of every frame of a rolling-shutter sequence (none otherwise); the files written."""
    if not capture.rolling:
        return []
    written = []
    readout = capture.rolling_shutter.readout
    for i, t in enumerate(np.asarray(timestamps, dtype=np.float64)):
        times = row_times(t, height, readout)
        write_groundtruth(Path(root) / row_poses_file(i), times, poses_at(T_world_cam, timestamps, times),
                          header=_ROW_HEADER)
        written.append(row_poses_file(i))
    return written


def capture_files(n: int, channels: Sequence[str], capture: CaptureSpec, *, scratch: bool = False) -> set[str]:
    """Every file the capture keys add to an ``n``-frame sequence with ``channels`` (relative paths): the
    stereo pair's and the row poses; with ``scratch``, also the right camera's triangle images the flow
    pass reads while the job runs (``right/.camloop-faces/``); for the job's ownership record."""
    from pipeline.formats.channels import FACES_DIR, channel_files
    from pipeline.formats.stereo import RIGHT_DIR, stereo_files

    files = set(stereo_files(n, channels)) if capture.stereo is not None else set()
    if scratch and capture.stereo is not None:
        files |= {f"{RIGHT_DIR}/{rel}" for rel in channel_files(channels, n, scratch=True)
                  if rel.startswith(f"{FACES_DIR}/")}
    return files | ({row_poses_file(i) for i in range(n)} if capture.rolling else set())


def rolling_block(capture: CaptureSpec, height: int) -> dict | None:
    """camera.json ``rolling_shutter`` (None for a global shutter): readout, bands, the bound, the row poses."""
    if not capture.rolling:
        return None
    rs = capture.rolling_shutter
    return {"readout_s": rs.readout, "rows_per_band": rs.rows_per_band, "row_time": "t + row * readout / (height - 1)",
            "band_instant": "middle_row", "band_bound_s": (rs.rows_per_band - 1) / 2 * rs.readout / max(height - 1, 1),
            "row_poses_dir": ROW_POSES_DIR, "row_poses_format": "tum", "images": "banded"}
