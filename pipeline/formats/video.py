"""Fly-through video of a sequence: colour beside colour-mapped depth, mp4 (H.264) or GIF.

Each video frame is ``[colour | depth in a fixed colormap | colour bar]``. The depth colours use one
scale for the whole video (``max_depth``: given, or else a robust percentile of the first frame;
:func:`robust_max_depth` computes one over many frames), so a colour means the same distance in
every frame; 0 (no surface) is black.

Reproducible bytes: the mp4 is encoded by libx264 through imageio's FFMPEG plugin (imageio-ffmpeg)
with a fixed thread count (x264's output depends on it, and its default depends on the machine's
CPU count), ``+bitexact`` (no library version strings) and no metadata (no ``creation_time``):
the same frames give the same file. It is written to a hidden temporary file and renamed.
"""
from __future__ import annotations

import errno
import functools
import io as _io
import os
import shutil
from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np

from pipeline.formats.io import atomic_write_bytes, temp_path_for

DEFAULT_COLORMAP = "turbo"
ENCODER_THREADS = 2
"""libx264 thread count, fixed: x264 output is deterministic for a given thread count only."""

# +bitexact: no encoder version strings; -map_metadata -1: no metadata (so no creation_time).
_FFMPEG_PARAMS = ["-threads", str(ENCODER_THREADS), "-fflags", "+bitexact", "-flags:v", "+bitexact",
                  "-map_metadata", "-1"]


@functools.lru_cache(maxsize=8)
def colormap_lut(name: str = DEFAULT_COLORMAP) -> np.ndarray:
    """(256, 3) uint8 RGB lookup table of a matplotlib colormap (e.g. "turbo", "inferno")."""
    import matplotlib

    try:
        cmap = matplotlib.colormaps[name]
    except KeyError:
        raise ValueError(f"colormap: unknown matplotlib colormap, got {name!r}") from None
    lut = np.rint(cmap(np.linspace(0.0, 1.0, 256))[:, :3] * 255.0).astype(np.uint8)
    lut.setflags(write=False)
    return lut


def robust_max_depth(depths: Iterable[np.ndarray], percentile: float = 99.0) -> float:
    """A colour scale for a whole sequence: the ``percentile`` of valid (finite, > 0) depths.

    Parameters
    ----------
    depths : iterable of (H, W) float
        Depth frames in metres (a subsample of the sequence is enough).
    percentile : float
        In (0, 100].

    Returns
    -------
    float
        Metres; 1.0 when no frame has a valid depth.
    """
    if not 0.0 < percentile <= 100.0:
        raise ValueError(f"percentile: must be in (0, 100], got {percentile}")
    valid = [d[np.isfinite(d) & (d > 0)] for d in (np.asarray(d, dtype=np.float64) for d in depths)]
    values = np.concatenate(valid) if valid else np.zeros(0)
    return float(np.percentile(values, percentile)) if values.size else 1.0


def colorize_depth(depth: np.ndarray, max_depth: float, colormap: str = DEFAULT_COLORMAP) -> np.ndarray:
    """Depth (H, W) metres -> (H, W, 3) uint8 RGB: ``lut[round(255 z / max_depth)]``, 0 / invalid black.

    Depths beyond ``max_depth`` saturate at the top colour.
    """
    depth = np.asarray(depth, dtype=np.float64)
    if depth.ndim != 2:
        raise ValueError(f"depth: expected (H, W), got shape {depth.shape}")
    max_depth = _check_max_depth(max_depth)
    valid = np.isfinite(depth) & (depth > 0)
    index = np.rint(np.clip(np.where(valid, depth, 0.0) / max_depth, 0.0, 1.0) * 255.0).astype(np.intp)
    rgb = colormap_lut(colormap)[index]
    rgb[~valid] = 0
    return rgb


def colorbar_strip(height: int, max_depth: float, colormap: str = DEFAULT_COLORMAP) -> np.ndarray | None:
    """(height, w, 3) uint8 legend: vertical colour bar, 0 m at the bottom, ``max_depth`` at the top.

    None when the image is too small for legible labels (height < 48).
    """
    if height < 48:
        return None
    max_depth = _check_max_depth(max_depth)
    font, scale, thickness = cv2.FONT_HERSHEY_SIMPLEX, max(0.3, height / 800.0), 1
    labels = [f"{max_depth:.2f} m", f"{max_depth / 2:.2f} m", "0 m"]
    sizes = [cv2.getTextSize(text, font, scale, thickness) for text in labels]
    text_w = max(w for (w, _), _ in sizes)
    text_h = max(h + base for (_, h), base in sizes)
    margin = text_h
    bar_w = max(6, height // 40)
    width = 4 + bar_w + 4 + text_w + 4
    strip = np.zeros((height, width, 3), dtype=np.uint8)
    top, bottom = margin, height - margin
    levels = np.rint(np.linspace(255.0, 0.0, bottom - top)).astype(np.intp)  # top row = max_depth
    strip[top:bottom, 4 : 4 + bar_w] = colormap_lut(colormap)[levels][:, None, :]
    for text, ((_, h), _), y in zip(labels, sizes, (top, (top + bottom) // 2, bottom - 1)):
        cv2.putText(strip, text, (4 + bar_w + 4, y + h // 2), font, scale, (255, 255, 255), thickness, cv2.LINE_AA)
    return strip


def flythrough_frame(
    color: np.ndarray,
    depth: np.ndarray,
    max_depth: float,
    colormap: str = DEFAULT_COLORMAP,
    legend: np.ndarray | None = None,
) -> np.ndarray:
    """One video frame ``[colour | colour-mapped depth | legend]``, padded with black to even sides.

    Parameters
    ----------
    color : (H, W, 3) uint8
    depth : (H, W) float, metres
    max_depth : float
        Depth at the top colour (metres).
    legend : (H, w, 3) uint8 or None
        From :func:`colorbar_strip`.

    Returns
    -------
    (H', W', 3) uint8 with H', W' even (H.264 yuv420p needs even sides).
    """
    color = np.asarray(color)
    if color.ndim != 3 or color.shape[2] != 3 or color.dtype != np.uint8:
        raise ValueError(f"color: expected (H, W, 3) uint8, got {color.shape} {color.dtype}")
    if np.shape(depth) != color.shape[:2]:
        raise ValueError(f"depth: expected shape {color.shape[:2]} (as color), got {np.shape(depth)}")
    panels = [color, colorize_depth(depth, max_depth, colormap)]
    if legend is not None:
        panels.append(legend)
    frame = np.concatenate(panels, axis=1)
    h, w = frame.shape[:2]
    return np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)))


def write_flythrough(
    path: str | os.PathLike,
    frames: Iterable[tuple[np.ndarray, np.ndarray]],
    fps: float,
    max_depth: float | None = None,
    colormap: str = DEFAULT_COLORMAP,
    quality: float = 7.0,
    legend: bool = True,
) -> Path:
    """Write a fly-through video (.mp4 H.264 yuv420p, or .gif), atomically and reproducibly.

    Parameters
    ----------
    path : str or PathLike
        Ends with ``.gif`` for a GIF; anything else is an mp4 container.
    frames : iterable of (color (H, W, 3) uint8, depth (H, W) float metres)
        Consumed once, one frame at a time (mp4); a GIF holds all frames in memory.
    fps : float
        Frames per second, > 0.
    max_depth : float or None
        Metres at the top of the colormap, fixed for the whole video. None: the 99th percentile of
        the first frame's valid depth (pass :func:`robust_max_depth` over the sequence for better).
    colormap : str
        A matplotlib colormap name.
    quality : float
        imageio's 0..10 quality (10 best; mapped to x264's CRF).
    legend : bool
        Append a colour bar with the depth scale in metres.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    fps = float(fps)
    if not np.isfinite(fps) or fps <= 0:
        raise ValueError(f"fps: must be a finite number > 0, got {fps}")
    if not 0 <= quality <= 10:
        raise ValueError(f"quality: must be in [0, 10], got {quality}")
    colormap_lut(colormap)  # fail early on an unknown name
    video_frames = _video_frames(iter(frames), max_depth, colormap, legend)
    if path.suffix.lower() == ".gif":
        return _write_gif(path, video_frames, fps)
    return _write_mp4(path, video_frames, fps, quality)


def _video_frames(frames, max_depth, colormap, legend):
    """Yield composed video frames; fixes the depth scale and the legend on the first frame."""
    first = next(frames, None)
    if first is None:
        raise ValueError("frames: no frames to write")
    color, depth = first
    if max_depth is None:
        max_depth = robust_max_depth([depth])
    max_depth = _check_max_depth(max_depth)
    strip = colorbar_strip(np.shape(color)[0], max_depth, colormap) if legend else None
    shape = np.shape(color)
    yield flythrough_frame(color, depth, max_depth, colormap, strip)
    for k, (color, depth) in enumerate(frames, start=1):
        if np.shape(color) != shape:
            raise ValueError(f"frames[{k}]: color shape {np.shape(color)} differs from the first frame's {shape}")
        yield flythrough_frame(color, depth, max_depth, colormap, strip)


def _write_mp4(path: Path, video_frames, fps: float, quality: float) -> Path:
    import imageio.v2 as imageio

    path.parent.mkdir(parents=True, exist_ok=True)
    # Keep the real suffix last: ffmpeg picks the container from the file name.
    tmp = temp_path_for(path).with_name(temp_path_for(path).name + (path.suffix or ".mp4"))
    fmt = ["-f", "mp4"] if path.suffix.lower() != ".mp4" else []
    try:
        writer = imageio.get_writer(
            tmp,
            format="FFMPEG",
            fps=fps,
            codec="libx264",
            pixelformat="yuv420p",
            quality=quality,
            macro_block_size=2,  # frames are padded to even sides: never let ffmpeg rescale
            ffmpeg_params=_FFMPEG_PARAMS + fmt,
            ffmpeg_log_level="quiet",  # a failure is reported once, as camloop's one line (below)
        )
        try:
            for frame in video_frames:
                writer.append_data(frame)
        finally:
            writer.close()
        _check_mp4_complete(tmp, path)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        if err.errno is None:  # imageio-ffmpeg's "broken pipe": ffmpeg stopped while frames were sent
            raise _encoder_failure(path) from err
        raise
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _check_mp4_complete(tmp: Path, path: Path) -> None:
    """imageio-ffmpeg ignores ffmpeg's exit status (a full disk at the end of a video left a truncated
    file), so check the file's top-level boxes: they must tile it exactly and include mdat and moov."""
    size, pos, kinds = tmp.stat().st_size, 0, set()
    with open(tmp, "rb") as f:
        while pos < size:
            f.seek(pos)
            head = f.read(16)
            if len(head) < 8:
                break
            box = int.from_bytes(head[:4], "big")
            if box == 1 and len(head) == 16:
                box = int.from_bytes(head[8:16], "big")
            elif box == 0:
                box = size - pos
            if box < 8:
                break
            kinds.add(head[4:8])
            pos += box
    if pos != size or not {b"moov", b"mdat"} <= kinds:
        raise _encoder_failure(path)


def _encoder_failure(path: Path) -> Exception:
    """The error of an mp4 ffmpeg did not finish: a full disk (OSError ENOSPC, said as camloop's one
    line) when the folder has no space left, else an internal error."""
    if shutil.disk_usage(path.parent).free < 1 << 20:
        return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
    return RuntimeError(f"{path}: ffmpeg did not finish the video (the file is incomplete)")


def _write_gif(path: Path, video_frames, fps: float) -> Path:
    import imageio.v3 as iio

    buffer = _io.BytesIO()
    # Pillow's GIF writer: duration per frame in milliseconds, loop forever.
    iio.imwrite(buffer, list(video_frames), extension=".gif", duration=1000.0 / fps, loop=0)
    return atomic_write_bytes(path, buffer.getvalue())


def _check_max_depth(max_depth: float) -> float:
    max_depth = float(max_depth)
    if not np.isfinite(max_depth) or max_depth <= 0:
        raise ValueError(f"max_depth: must be a finite number > 0, got {max_depth}")
    return max_depth
