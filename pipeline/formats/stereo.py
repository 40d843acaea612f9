"""The stereo pair of a sequence folder: the right camera's folders and the left image's disparity.

Layout (docs/CONVENTIONS.md "Stereo")::

    right/rgb/000000.png      the right camera's colour (8-bit RGB)
    right/depth/000000.png    its exact depth (the rgb depth format and depth_scale)
    right/normal/000000.png   ... and the other channels asked for, in their own formats
    disparity/000000.png      uint16, raw = round(d * 256), d = fx * baseline / z in pixels of the
                              left image, 0 = no surface (KITTI); d above 65535 / 256 px is clipped

The right camera has the colour camera's intrinsics and sits at ``T_left_right = [I | (b, 0, 0)]``
(``T_world_right = T_world_cam @ T_left_right``): a rectified pair, so a surface point seen at
column u of the left image is at column ``u - d`` of the right one, same row. camera.json ``stereo``
records the baseline, ``T_left_right``, the folders and the encoding.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pipeline.errors import CamloopError
from pipeline.formats.channels import FLOW_CHANNELS, frame_file, valid_file
from pipeline.formats.io import DEPTH_SCALE, decode_depth, read_png

__all__ = ["RIGHT_DIR", "DISPARITY_DIR", "DISPARITY_SCALE", "T_left_right", "disparity_from_depth",
           "encode_disparity", "decode_disparity", "stereo_block", "stereo_files", "StereoFiles",
           "disparity_file", "right_file"]

RIGHT_DIR = "right"
DISPARITY_DIR = "disparity"
DISPARITY_SCALE = 256.0
"""KITTI: raw = round(d * 256)."""
_RAW_MAX = 65535


def T_left_right(baseline: float) -> NDArray[np.float64]:
    """(4, 4) pose of the right camera in the left (colour) camera's frame: ``baseline`` metres along +x."""
    T = np.eye(4)
    T[0, 3] = float(baseline)
    return T


def disparity_from_depth(depth: NDArray[np.floating], fx: float, baseline: float) -> NDArray[np.float64]:
    """(H, W) z in metres (0 = no surface) -> (H, W) float64 disparity ``fx * baseline / z`` px (0 where z = 0)."""
    z = np.asarray(depth, dtype=np.float64)
    out = np.zeros_like(z)
    surface = z > 0
    out[surface] = float(fx) * float(baseline) / z[surface]
    return out


def encode_disparity(disparity: NDArray[np.floating]) -> NDArray[np.uint16]:
    """(H, W) disparity px (0 = no surface) -> (H, W) uint16 ``round(d * 256)``, surfaces in [1, 65535].

    A surface never encodes to 0 (the no-surface value): disparities below 1/512 px become 1.
    """
    d = np.asarray(disparity, dtype=np.float64)
    raw = np.clip(np.rint(d * DISPARITY_SCALE), 1, _RAW_MAX).astype(np.uint16)
    raw[~(d > 0)] = 0
    return raw


def decode_disparity(raw: NDArray[np.uint16]) -> NDArray[np.float64]:
    """(H, W) uint16 -> (H, W) float64 disparity px, 0 = no surface."""
    raw = np.asarray(raw)
    if raw.ndim != 2 or raw.dtype != np.uint16:
        raise ValueError(f"raw: must be (H, W) uint16, got shape {raw.shape} {raw.dtype}")
    return raw.astype(np.float64) / DISPARITY_SCALE


def right_file(name: str, i: int) -> str:
    """Relative path of the right camera's ``name`` image (rgb, depth or a channel) of frame ``i``."""
    if name in ("rgb", "depth"):
        return f"{RIGHT_DIR}/{name}/{int(i):06d}.png"
    return f"{RIGHT_DIR}/{frame_file(name, i)}"


def disparity_file(i: int) -> str:
    """Relative path of frame ``i``'s disparity: ``disparity/000000.png``."""
    return f"{DISPARITY_DIR}/{int(i):06d}.png"


def stereo_files(n: int, channels: Iterable[str]) -> list[str]:
    """Every file the stereo pair adds to an ``n``-frame sequence with ``channels`` (relative, sorted)."""
    channels = tuple(channels)
    out = []
    for i in range(n):
        out += [right_file("rgb", i), right_file("depth", i), disparity_file(i)]
        for c in channels:
            if c in FLOW_CHANNELS:
                j = i + 1 if c.endswith("forward") else i - 1
                if 0 <= j < n:
                    out += [right_file(c, i), f"{RIGHT_DIR}/{valid_file(c, i)}"]
            else:
                out.append(right_file(c, i))
    return sorted(out)


def stereo_block(baseline: float, fx: float, channels: Iterable[str]) -> dict[str, Any]:
    """camera.json ``stereo``: baseline, T_left_right, the right camera's folders, the disparity encoding."""
    return {
        "baseline_m": float(baseline),
        "T_left_right": T_left_right(baseline).tolist(),
        "right_intrinsics": "camera",
        "rectified": True,
        "right_dir": RIGHT_DIR,
        "right_rgb_dir": f"{RIGHT_DIR}/rgb",
        "right_depth_dir": f"{RIGHT_DIR}/depth",
        "right_depth": "exact",
        "right_channels": list(channels),
        "disparity_dir": DISPARITY_DIR,
        "disparity_file": "png",
        "disparity_dtype": "uint16",
        "disparity_scale": DISPARITY_SCALE,
        "disparity_of": "left",
        "disparity_focal_px": float(fx),
        "disparity_no_surface": 0,
        "disparity_max_px": _RAW_MAX / DISPARITY_SCALE,
    }


@dataclass(frozen=True)
class StereoFiles:
    """The stereo pair of a sequence on disk (camera.json ``stereo``).

    Attributes
    ----------
    root : Path
    baseline : float
        Metres.
    fx : float
        The focal length of the disparity, px.
    depth_scale : float
    block : mapping
        camera.json ``stereo``.
    """

    root: Path
    baseline: float
    fx: float
    depth_scale: float
    block: Mapping[str, Any]

    @classmethod
    def from_camera(cls, root: str | Path, camera: Mapping[str, Any] | None) -> StereoFiles | None:
        """camera.json's ``stereo`` block; None for a mono sequence."""
        block = (camera or {}).get("stereo")
        if block is None:
            return None
        where = str(Path(root) / "camera.json")
        if not isinstance(block, Mapping):
            raise CamloopError(f"must be a mapping, got {block!r}", file=where, field="stereo")
        baseline, fx = block.get("baseline_m"), block.get("disparity_focal_px", (camera or {}).get("fx"))
        for name, value in (("baseline_m", baseline), ("disparity_focal_px", fx)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise CamloopError(f"must be a number > 0, got {value!r}", file=where, field=f"stereo.{name}")
        scale = (camera or {}).get("depth_scale", DEPTH_SCALE)
        return cls(Path(root), float(baseline), float(fx), float(scale), dict(block))

    @property
    def T_left_right(self) -> NDArray[np.float64]:
        return T_left_right(self.baseline)

    def load_right_rgb(self, i: int) -> NDArray[np.uint8]:
        return read_png(self.root / right_file("rgb", i))

    def load_right_depth(self, i: int) -> NDArray[np.float32]:
        """The right camera's depth: (H, W) float32 metres, 0 = no surface."""
        raw = read_png(self.root / right_file("depth", i))
        if raw.dtype != np.uint16 or raw.ndim != 2:
            raise CamloopError(f"depth PNG must be 16-bit grey, got {raw.dtype} shape {raw.shape}",
                               file=str(self.root / right_file("depth", i)))
        return decode_depth(raw, self.depth_scale)

    def load_disparity(self, i: int) -> NDArray[np.float64]:
        """Frame i's disparity: (H, W) float64 px, 0 = no surface."""
        path = self.root / disparity_file(i)
        raw = read_png(path)
        if raw.dtype != np.uint16 or raw.ndim != 2:
            raise CamloopError(f"disparity PNG must be 16-bit grey, got {raw.dtype} shape {raw.shape}", file=str(path))
        return decode_disparity(raw)
