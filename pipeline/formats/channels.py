"""The optional ground-truth channels of a sequence folder: names, file formats, camera.json block, reading.

Colour (``rgb/``) and depth (``depth/``) are always written; a scene's ``outputs:`` list (or
``camloop render --outputs``) adds channels (docs/CONVENTIONS.md "Ground-truth channels")::

    normal/000000.png               uint16 RGB, raw = round((n + 1) * 32767.5), n the unit geometric
                                    (face) normal in the camera frame (OpenCV axes), facing the
                                    camera; (0, 0, 0) = no surface
    normal_shading/000000.png       the same for the interpolated vertex (shading) normals
    flow_forward/000000.flo         Middlebury .flo, (du, dv) in pixels from frame i to i + 1 of the
                                    surface point seen at each pixel centre; 1e10 = unknown
    flow_forward_valid/000000.png   uint8, 255 = that point is visible in frame i + 1
    flow_backward/000000.flo        frame i to i - 1 (and flow_backward_valid/)

The last frame has no forward file and the first no backward one. Output names: ``normal``,
``normal_shading``, ``flow`` (both directions), ``flow_forward``, ``flow_backward``.

While a render job with flow runs, the renderer's triangle-index image of each frame (which triangle
the rasteriser drew at each pixel centre) is kept in the hidden folder :data:`FACES_DIR` (int32
``.npy``, -1 = no surface): the flow pass reads it for both frames of a pair, so flow is computed
exactly from geometry, whatever order the frames were rendered in. It is removed when the job ends.
"""
from __future__ import annotations

import difflib
import io
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pipeline.errors import CamloopError
from pipeline.formats.io import atomic_write_bytes, encode_png, read_png

__all__ = [
    "NORMAL", "NORMAL_SHADING", "FLOW_FORWARD", "FLOW_BACKWARD", "CHANNELS", "OUTPUT_NAMES", "FLOW_CHANNELS",
    "NORMAL_CHANNELS", "FACES_DIR", "FACES_KEY", "FLOW_UNKNOWN", "OCCLUSION_TOLERANCE", "NORMAL_SCALE",
    "channels_from_outputs", "needs_faces", "frame_file", "valid_file", "flow_target", "encode_normals",
    "decode_normals", "encode_flo", "write_flo", "read_flo", "encode_valid", "encode_faces", "write_faces",
    "read_faces", "faces_name", "faces_file", "channels_block", "ChannelFiles", "encode_frame_channels",
    "write_frame_channels", "channel_files", "missing_channel_files", "check_channel_files",
]

NORMAL = "normal"
NORMAL_SHADING = "normal_shading"
FLOW_FORWARD = "flow_forward"
FLOW_BACKWARD = "flow_backward"
CHANNELS = (NORMAL, NORMAL_SHADING, FLOW_FORWARD, FLOW_BACKWARD)
"""Every optional channel, in the order they are listed and written."""
OUTPUT_NAMES = (NORMAL, NORMAL_SHADING, "flow", FLOW_FORWARD, FLOW_BACKWARD)
"""Names an ``outputs:`` list may hold (``flow`` = both directions)."""
_EXPANDS = {"flow": (FLOW_FORWARD, FLOW_BACKWARD)}
FLOW_CHANNELS = (FLOW_FORWARD, FLOW_BACKWARD)
NORMAL_CHANNELS = (NORMAL, NORMAL_SHADING)
FACES_DIR = ".camloop-faces"
"""Hidden scratch folder of the triangle-index images (only while a job with flow runs)."""

OCCLUSION_TOLERANCE = 2e-3
"""Relative depth margin of the flow validity test: an occluder must lie nearer than z (1 - 2e-3).

The plane of the triangle drawn at the nearest pixel centre, extended to the point's ray up to
0.71 px away, can pass slightly in front of the point on a convex, tessellated surface (the
neighbouring facet of a ball): the margin keeps that from counting as occlusion.
"""
FLOW_UNKNOWN = 1e10
"""Middlebury's unknown flow: a component above 1e9 means "no value"."""
_FLO_TAG = 202021.25
NORMAL_SCALE = 32767.5
"""raw = round((n + 1) * NORMAL_SCALE): -1 -> 0, +1 -> 65535."""
_FACE_LIMIT = 1 << 24


def channels_from_outputs(outputs: Iterable[str]) -> tuple[str, ...]:
    """The channels an ``outputs`` list asks for, in :data:`CHANNELS` order (``flow`` expanded).

    Raises
    ------
    ValueError
        ``unknown output 'nromal' (did you mean 'normal'?)``, or a name given twice (the caller
        prefixes the key or option).
    """
    seen: list[str] = []
    for name in outputs:
        if not isinstance(name, str) or name not in OUTPUT_NAMES:
            close = difflib.get_close_matches(str(name), OUTPUT_NAMES, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else f" (allowed: {', '.join(OUTPUT_NAMES)})"
            raise ValueError(f"unknown output {name!r}{hint}")
        if name in seen:
            raise ValueError(f"{name!r} is listed twice")
        seen.append(name)
    wanted = {c for name in seen for c in _EXPANDS.get(name, (name,))}
    return tuple(c for c in CHANNELS if c in wanted)


def needs_faces(channels: Iterable[str]) -> bool:
    """True when a channel is computed from the triangle-index pass (every optional channel is)."""
    return any(c in CHANNELS for c in channels)


def frame_file(channel: str, i: int) -> str:
    """Relative path of channel ``channel`` of frame ``i``: ``normal/000000.png``, ``flow_forward/000000.flo``."""
    ext = "flo" if channel in FLOW_CHANNELS else "png"
    return f"{channel}/{int(i):06d}.{ext}"


def valid_file(channel: str, i: int) -> str:
    """Relative path of a flow channel's validity mask: ``flow_forward_valid/000000.png``."""
    return f"{channel}_valid/{int(i):06d}.png"


def flow_target(channel: str, i: int, n: int) -> int | None:
    """The frame a flow channel of frame ``i`` of ``n`` points to (i + 1 or i - 1), None when it has none."""
    j = i + 1 if channel == FLOW_FORWARD else i - 1
    return j if 0 <= j < n else None


# --------------------------------------------------------------------------------------------- normals

def encode_normals(normals: NDArray[np.floating]) -> NDArray[np.uint16]:
    """(H, W, 3) unit normals (0 vectors where there is no surface) -> (H, W, 3) uint16 PNG values.

    ``raw = round((n + 1) * 32767.5)`` per component (round half to even); pixels whose normal is
    the zero vector stay (0, 0, 0), which no unit normal encodes to.
    """
    n = np.asarray(normals, dtype=np.float64)
    if n.ndim != 3 or n.shape[2] != 3:
        raise ValueError(f"normals: must be (H, W, 3), got shape {n.shape}")
    raw = np.rint((np.clip(n, -1.0, 1.0) + 1.0) * NORMAL_SCALE).astype(np.uint16)
    raw[~np.any(n != 0, axis=2)] = 0
    return raw


def decode_normals(raw: NDArray[np.uint16]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """(H, W, 3) uint16 -> ``(normals (H, W, 3) float64, surface (H, W) bool)``; normals 0 where no surface.

    The decoded vectors are not renormalised: each component is within 1.5e-5 of the true one.
    """
    raw = np.asarray(raw)
    if raw.ndim != 3 or raw.shape[2] != 3 or raw.dtype != np.uint16:
        raise ValueError(f"raw: must be (H, W, 3) uint16, got shape {raw.shape} {raw.dtype}")
    surface = np.any(raw != 0, axis=2)
    n = raw.astype(np.float64) / NORMAL_SCALE - 1.0
    n[~surface] = 0.0
    return n, surface


# --------------------------------------------------------------------------------------------- flow

def encode_flo(flow: NDArray[np.floating]) -> bytes:
    """Middlebury .flo bytes of an (H, W, 2) flow: "PIEH", width, height (int32), then float32 (u, v) rows.

    Little-endian, as ``cv2.writeOpticalFlow`` writes and ``cv2.readOpticalFlow`` reads.
    """
    f = np.asarray(flow)
    if f.ndim != 3 or f.shape[2] != 2 or f.shape[0] == 0 or f.shape[1] == 0:
        raise ValueError(f"flow: must be (H, W, 2) with H, W >= 1, got shape {f.shape}")
    out = bytearray(12 + 8 * f.shape[0] * f.shape[1])
    struct.pack_into("<fii", out, 0, _FLO_TAG, f.shape[1], f.shape[0])
    np.frombuffer(out, dtype="<f4", offset=12).reshape(f.shape)[...] = f      # one copy, no temporaries
    return bytes(out)


def write_flo(path: str | Path, flow: NDArray[np.floating]) -> Path:
    """Write an (H, W, 2) flow as a Middlebury .flo file, atomically."""
    return atomic_write_bytes(path, encode_flo(flow))


def read_flo(path: str | Path) -> NDArray[np.float32]:
    """Read a Middlebury .flo file: (H, W, 2) float32 (values above 1e9 are unknown).

    Raises
    ------
    CamloopError
        Missing file, wrong tag or a size that does not match the header (the message names the file).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise CamloopError("missing file", file=str(path)) from None
    if len(data) < 12 or struct.unpack("<f", data[:4])[0] != _FLO_TAG:
        raise CamloopError("not a Middlebury .flo file (no PIEH tag)", file=str(path))
    width, height = struct.unpack("<ii", data[4:12])
    if width < 1 or height < 1 or len(data) != 12 + 8 * width * height:
        raise CamloopError(f"truncated or malformed .flo file ({width}x{height}, {len(data)} bytes)",
                           file=str(path))
    return np.frombuffer(data, dtype="<f4", offset=12).reshape(height, width, 2).astype(np.float32)


def encode_valid(valid: NDArray[np.bool_]) -> NDArray[np.uint8]:
    """(H, W) bool -> (H, W) uint8 mask, 255 = valid."""
    return np.where(np.asarray(valid, dtype=bool), np.uint8(255), np.uint8(0))


# --------------------------------------------------------------------------------------------- faces

def encode_faces(faces: NDArray[np.integer]) -> bytes:
    """Triangle indices (H, W) (-1 = none) as the bytes of a little-endian int32 ``.npy`` file.

    Uncompressed: the file is written once per frame (by the render loop's I/O thread or a worker)
    and read back by the flow pass, and the raw bytes cost no encoding (1.2 MB at VGA, removed with
    the job).
    """
    f = np.asarray(faces)
    if f.ndim != 2 or not np.issubdtype(f.dtype, np.integer) or f.min(initial=0) < -1:
        raise ValueError(f"faces: must be (H, W) integer indices >= -1, got shape {f.shape} {f.dtype}")
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(f, dtype="<i4"), allow_pickle=False)
    return buf.getvalue()


def write_faces(path: str | Path, faces: NDArray[np.integer]) -> Path:
    """Write :func:`encode_faces`'s file, atomically."""
    return atomic_write_bytes(path, encode_faces(faces))


def read_faces(path: str | Path) -> NDArray[np.int32]:
    """The triangle-index image written by :func:`write_faces`: (H, W) int32, -1 = no surface."""
    try:
        faces = np.load(path, allow_pickle=False)
    except (FileNotFoundError, ValueError, OSError) as err:
        raise CamloopError(f"cannot read the triangle-index image ({type(err).__name__})", file=str(path)) from None
    if faces.ndim != 2 or faces.dtype != np.dtype("<i4"):
        raise CamloopError(f"triangle-index image must be (H, W) int32, got {faces.shape} {faces.dtype}",
                           file=str(path))
    return faces


# --------------------------------------------------------------------------------------------- camera.json

_NORMAL_BLOCK = {"file": "png", "dtype": "uint16", "components": ["x", "y", "z"], "offset": 1.0,
                 "scale": NORMAL_SCALE, "no_surface": [0, 0, 0], "frame": "camera_opencv", "facing": "camera",
                 "sample": "pixel_centre"}


def channels_block(channels: Iterable[str]) -> dict[str, Any]:
    """camera.json ``channels``: one entry per channel written, its folder and encoding (tokens and numbers)."""
    out: dict[str, Any] = {}
    for channel in channels:
        if channel in NORMAL_CHANNELS:
            out[channel] = {"dir": channel, **_NORMAL_BLOCK,
                            "normals": "geometric" if channel == NORMAL else "shading_interpolated"}
        elif channel in FLOW_CHANNELS:
            out[channel] = {
                "dir": channel, "file": "flo", "format": "middlebury", "unit": "px", "components": ["du", "dv"],
                "to_frame_offset": 1 if channel == FLOW_FORWARD else -1, "unknown": FLOW_UNKNOWN,
                "unknown_above": 1e9, "sample": "pixel_centre",
                "valid_dir": f"{channel}_valid", "valid_file": "png", "valid_dtype": "uint8", "valid_value": 255,
                "occlusion_test": "nearest_pixel_plane_depth", "occlusion_tolerance": OCCLUSION_TOLERANCE,
            }
        else:
            raise ValueError(f"channels: unknown channel {channel!r}")
    return out


@dataclass(frozen=True)
class ChannelFiles:
    """The optional channels of a sequence on disk (camera.json ``channels``), by frame.

    Attributes
    ----------
    root : Path
        The sequence folder.
    frames : int
    blocks : mapping
        camera.json's ``channels`` (channel -> its entry); empty without.
    """

    root: Path
    frames: int
    blocks: Mapping[str, Mapping[str, Any]]

    @classmethod
    def from_camera(cls, root: str | Path, frames: int, camera: Mapping[str, Any] | None) -> ChannelFiles:
        """Read camera.json's ``channels`` (absent: no optional channel)."""
        block = (camera or {}).get("channels") or {}
        if not isinstance(block, Mapping) or any(k not in CHANNELS for k in block):
            raise CamloopError(f"must map channel names ({', '.join(CHANNELS)}) to entries, got {block!r}",
                               file=str(Path(root) / "camera.json"), field="channels")
        return cls(Path(root), int(frames), dict(block))

    @property
    def channels(self) -> tuple[str, ...]:
        return tuple(c for c in CHANNELS if c in self.blocks)

    def path(self, channel: str, i: int) -> Path:
        return self.root / frame_file(channel, i)

    def valid_path(self, channel: str, i: int) -> Path:
        return self.root / valid_file(channel, i)

    def load_normals(self, channel: str, i: int) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Frame i's normals: ``(n (H, W, 3) float64, surface (H, W) bool)``."""
        raw = read_png(self.path(channel, i))
        if raw.dtype != np.uint16 or raw.ndim != 3 or raw.shape[2] != 3:
            raise CamloopError(f"normal PNG must be 16-bit RGB, got {raw.dtype} shape {raw.shape}",
                               file=str(self.path(channel, i)))
        return decode_normals(raw)

    def load_flow(self, channel: str, i: int) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        """Frame i's flow and validity: ``(flow (H, W, 2) float32, valid (H, W) bool)``."""
        mask = read_png(self.valid_path(channel, i))
        if mask.dtype != np.uint8 or mask.ndim != 2:
            raise CamloopError("validity mask must be 8-bit grey", file=str(self.valid_path(channel, i)))
        return read_flo(self.path(channel, i)), mask == 255


# --------------------------------------------------------------------------------------------- writing

FACES_KEY = "face"
"""The key of a frame's triangle-index image in :func:`write_frame_channels` (written to :data:`FACES_DIR`)."""


def encode_frame_channels(i: int, images: Mapping[str, NDArray], channels: Iterable[str],
                          shape: tuple[int, int]) -> list[tuple[str, bytes]]:
    """Frame ``i``'s channel files, as a sequence with ``channels`` has them: ``[(relative path, bytes)]``
    (the triangle image first, in :data:`FACES_DIR`); nothing written.

    Parameters
    ----------
    i : frame index.
    images : mapping
        ``normal`` / ``normal_shading``: (H, W, 3) float unit normals (0 = no surface), or uint16
        already encoded by :func:`encode_normals`'s rule;
        ``face``: (H, W) int triangle indices (-1 = none), kept in :data:`FACES_DIR` for the flow pass.
    channels : the sequence's channels; each per-frame one must be in ``images``.
    shape : (H, W).
    """
    channels = tuple(channels)
    wanted = {c for c in channels if c in NORMAL_CHANNELS} | ({FACES_KEY} if set(channels) & set(FLOW_CHANNELS)
                                                               else set())
    unknown = sorted(set(images) - wanted - {FACES_KEY})
    missing = sorted(wanted - set(images))
    if unknown or missing:
        raise ValueError(f"images: channels {channels} need {sorted(wanted)}, got {sorted(images)}")
    files = []
    for name in sorted(wanted):
        image = np.asarray(images[name])
        expected = shape + ((3,) if name != FACES_KEY else ())
        if image.shape != expected:
            raise ValueError(f"images[{name!r}]: expected shape {expected}, got {image.shape}")
        if name == FACES_KEY:
            files.append((faces_name(i), encode_faces(image)))
        else:
            raw = image if image.dtype == np.uint16 else encode_normals(image)
            files.append((frame_file(name, i), encode_png(raw, unfiltered=True)))
    return files


def write_frame_channels(root: str | Path, i: int, images: Mapping[str, NDArray], channels: Iterable[str],
                         shape: tuple[int, int]) -> None:
    """Write frame ``i``'s channel files (:func:`encode_frame_channels`) into ``root``, atomically."""
    for rel, data in encode_frame_channels(i, images, channels, shape):
        atomic_write_bytes(Path(root) / rel, data)


def faces_name(i: int) -> str:
    """Relative path of frame ``i``'s scratch triangle-index image: ``.camloop-faces/000000.npy``."""
    return f"{FACES_DIR}/{int(i):06d}.npy"


def faces_file(root: str | Path, i: int) -> Path:
    """The scratch triangle-index image of frame ``i``: ``root/.camloop-faces/000000.npy``."""
    return Path(root) / faces_name(i)


def channel_files(channels: Iterable[str], n: int, *, scratch: bool = False) -> list[str]:
    """Every channel file of an ``n``-frame sequence (relative paths, in order); with ``scratch``, also
    the triangle images the flow pass reads while the job runs."""
    channels = tuple(channels)
    out = []
    for channel in channels:
        for i in range(n):
            if channel in FLOW_CHANNELS:
                if flow_target(channel, i, n) is not None:
                    out += [frame_file(channel, i), valid_file(channel, i)]
            else:
                out.append(frame_file(channel, i))
    if scratch and set(channels) & set(FLOW_CHANNELS):
        out += [faces_name(i) for i in range(n)]
    return out


def missing_channel_files(root: str | Path, channels: Iterable[str], n: int) -> list[str]:
    """The channel files of an ``n``-frame sequence that are not on disk (relative paths, in order)."""
    return [name for name in channel_files(channels, n) if not (Path(root) / name).is_file()]


def check_channel_files(root: str | Path, channels: Iterable[str], n: int) -> None:
    """ValueError unless every channel file of an ``n``-frame sequence is on disk (naming the first missing)."""
    missing = missing_channel_files(root, channels, n)
    if missing:
        raise ValueError(f"channels: {len(missing)} files not written yet (first: {missing[0]})")
