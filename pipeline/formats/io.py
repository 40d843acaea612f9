"""Bytes on disk: atomic writes, deterministic PNG, 16-bit depth PNG, checksums.

Every file the pipeline writes goes through :func:`atomic_write_bytes`: the data lands in a hidden
temporary file in the target's folder (``.name.tmp-<pid>``), is fsync'ed, and is renamed over the
target with :func:`os.replace` (atomic on POSIX within one file system). So a target that exists is
complete: an interrupted run leaves at worst a hidden temp file, never a truncated frame, and
"the file exists" can mean "this frame is done" when a render resumes.

Depth PNGs follow docs/CONVENTIONS.md "Depth": ``raw = round(z * depth_scale)`` as uint16,
clipped to 65535, 0 = no surface, depth_scale 5000 (TUM RGB-D: 1 m = 5000, at most 13.107 m).
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import struct
import zlib
from pathlib import Path

import cv2
import numpy as np

from pipeline.errors import CamloopError

DEPTH_SCALE = 5000.0
"""TUM RGB-D depth factor: raw uint16 = metres * 5000."""

PNG_COMPRESSION = 1
"""zlib level passed to OpenCV's PNG encoder; fixed so the same pixels give the same bytes.
Level 1 encodes a VGA frame about a third faster than level 3 for 5-20 % larger files: frame
writing sits on the render loop's critical path (benchmarks/bench_render.py)."""

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_COLOR_TYPES = {0: "grey", 2: "RGB", 3: "palette", 4: "grey+alpha", 6: "RGBA"}
_PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}


# --------------------------------------------------------------------------------------------
# Atomic writes
# --------------------------------------------------------------------------------------------
def temp_path_for(path: str | os.PathLike) -> Path:
    """Hidden temporary name beside ``path``: ``dir/.name.tmp-<pid>`` (same file system)."""
    path = Path(path)
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


_TEMP_NAME = re.compile(r"\.(?P<target>.+)\.tmp-\d+(?:\.\w+)?")


def temp_target(name: str) -> str | None:
    """The file name a temporary name of :func:`temp_path_for` stands for (``.000012.png.tmp-4711`` ->
    ``000012.png``; a video's ``.flythrough.mp4.tmp-4711.mp4`` -> ``flythrough.mp4``), else None.

    An interrupted write (kill -9) leaves such a file; whoever owns the target may remove it.
    """
    match = _TEMP_NAME.fullmatch(name)
    return match["target"] if match else None


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, fsync, os.replace).

    Parameters
    ----------
    path : str or PathLike
        Target file. Its parent folder is created if missing.
    data : bytes
        The complete file content.

    Returns
    -------
    Path
        ``path``. Readers see either the old file or the new one, never a partial file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path_for(path)
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        # Interrupted or failed: remove our temp file; the target is untouched.
        tmp.unlink(missing_ok=True)
        if isinstance(err, OSError) and (err.filename is None or Path(err.filename) == tmp):
            err.filename = str(path)  # a failed write() names no file; name the one being written
        raise
    _fsync_dir(path.parent)
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically (see :func:`atomic_write_bytes`); newlines as given."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def _fsync_dir(folder: Path) -> None:
    # Make the rename itself durable (POSIX); not available everywhere, so best effort.
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def sha256_file(path: str | os.PathLike, chunk_size: int = 1 << 20) -> str:
    """SHA-256 of a file's bytes as 64 lowercase hex digits (read in chunks)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(chunk_size), b""):
            h.update(chunk)
    return h.hexdigest()


# --------------------------------------------------------------------------------------------
# PNG
# --------------------------------------------------------------------------------------------
def encode_png(array: np.ndarray, unfiltered: bool = False) -> bytes:
    """PNG bytes of an image; deterministic (fixed zlib level, no metadata chunks).

    Parameters
    ----------
    array : (H, W, 3) uint8 or uint16 RGB, (H, W, 4) uint8 RGBA, (H, W) uint8 grey or (H, W) uint16 grey.
    unfiltered : bool
        No PNG row filters (libpng's adaptive filter choice is most of the encoding time): 2.5x faster
        and about as small for piecewise-constant images (normals, masks). Colour and depth keep the
        default, so their bytes stay as they are.

    Returns
    -------
    bytes
        The PNG file. Channel order in the file is RGB(A), as PNG defines it.
    """
    array = np.asarray(array)
    if array.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"array: PNG needs uint8 or uint16, got dtype {array.dtype}")
    if array.ndim == 3 and array.shape[2] in (3, 4):
        if array.dtype != np.uint8 and array.shape[2] == 4:
            raise ValueError(f"array: RGBA PNG must be uint8, got dtype {array.dtype}")
        # OpenCV encodes BGR(A) buffers; PNG stores RGB(A).
        code = cv2.COLOR_RGB2BGR if array.shape[2] == 3 else cv2.COLOR_RGBA2BGRA
        array = cv2.cvtColor(np.ascontiguousarray(array), code)
    elif array.ndim != 2:
        raise ValueError(f"array: expected (H, W), (H, W, 3) or (H, W, 4), got shape {array.shape}")
    if array.shape[0] == 0 or array.shape[1] == 0:
        raise ValueError(f"array: empty image, shape {array.shape}")
    params = [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION]
    if unfiltered:
        params += [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE]
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(array), params)
    if not ok:  # pragma: no cover - OpenCV reports failure only for unsupported input
        raise ValueError(f"array: OpenCV could not encode a PNG of shape {array.shape}")
    return buf.tobytes()


def write_png(path: str | os.PathLike, array: np.ndarray) -> Path:
    """Write an image as PNG, atomically and deterministically (same pixels -> same bytes).

    Parameters
    ----------
    path : str or PathLike
        Target ``.png`` file.
    array : (H, W, 3) uint8 or uint16 RGB, (H, W, 4) uint8 RGBA, (H, W) uint8 or (H, W) uint16.

    Returns
    -------
    Path
        ``path``.
    """
    return atomic_write_bytes(path, encode_png(array))


def read_png_info(path: str | os.PathLike) -> tuple[int, int, int, int]:
    """Read only a PNG's IHDR chunk: ``(width, height, bit_depth, channels)``.

    Cheap (33 bytes), so a reader can check every frame of a sequence before loading any.

    Raises
    ------
    CamloopError
        The file is missing or is not a PNG (message names the file).
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            head = f.read(33)
    except FileNotFoundError:
        raise CamloopError("missing file", file=str(path)) from None
    return _png_header(head, path)


def _png_header(data: bytes | memoryview, path: Path) -> tuple[int, int, int, int]:
    # Signature (8) + chunk length (4) + b"IHDR" (4) + width, height (2 x 4) + bit depth, colour type.
    if len(data) < 26 or bytes(data[:8]) != _PNG_SIGNATURE or bytes(data[12:16]) != b"IHDR":
        raise CamloopError("not a PNG file", file=str(path))
    width, height, bit_depth, color_type = struct.unpack(">IIBB", bytes(data[16:26]))
    if color_type not in _PNG_CHANNELS:
        raise CamloopError(f"PNG with unknown colour type {color_type}", file=str(path))
    return width, height, bit_depth, _PNG_CHANNELS[color_type]


def read_file_bytes(path: str | os.PathLike) -> bytes:
    """A file's bytes; CamloopError "missing file" naming it when it does not exist."""
    try:
        with open(path, "rb") as f:
            return f.read()
    except FileNotFoundError:
        raise CamloopError("missing file", file=str(path)) from None


def png_problem(data: bytes) -> str | None:
    """Why ``data`` is not a complete, intact PNG file, or None when it is.

    Walks the chunks without inflating: the signature, IHDR first, every chunk inside the file with a
    matching CRC-32, at least one IDAT whose zlib header is valid, IEND at the end. That catches a
    truncated file and any changed byte at about a tenth of a full decode's cost (bytes after IEND are
    ignored, as decoders do).
    """
    view = memoryview(data)
    if len(view) < 8 or bytes(view[:8]) != _PNG_SIGNATURE:
        return "no PNG signature"
    pos, n, chunks, idat = 8, len(view), 0, None
    while True:
        if pos + 12 > n:
            return f"truncated after {n} bytes (no IEND chunk)"
        length, kind = struct.unpack(">I4s", view[pos:pos + 8])
        end = pos + 12 + length
        if end > n:
            return f"truncated: the {kind.decode('latin-1')!r} chunk at byte {pos} ends past the file's {n} bytes"
        crc = struct.unpack(">I", view[end - 4:end])[0]
        if zlib.crc32(view[pos + 4:end - 4]) != crc:
            return f"CRC mismatch in the {kind.decode('latin-1')!r} chunk at byte {pos} (changed bytes)"
        if chunks == 0 and kind != b"IHDR":
            return "the first chunk is not IHDR"
        if kind == b"IDAT" and idat is None:
            idat = view[pos + 8:end - 4]
        chunks += 1
        pos = end
        if kind == b"IEND":
            break
    if idat is None:
        return "no image data (no IDAT chunk)"
    if len(idat) < 2 or idat[0] & 0x0F != 8 or (idat[0] * 256 + idat[1]) % 31:
        return "the image data is not a zlib stream"
    return None


def check_png_bytes(data: bytes, path: str | os.PathLike) -> tuple[int, int, int, int]:
    """``(width, height, bit_depth, channels)`` of PNG file bytes after :func:`png_problem`'s check.

    Raises
    ------
    CamloopError
        Not a PNG, or a corrupt or truncated one (the message names the file and what is wrong).
    """
    path = Path(path)
    info = _png_header(data, path)
    problem = png_problem(data)
    if problem is not None:
        raise CamloopError(f"corrupt PNG: {problem}", file=str(path))
    return info


def read_json_object(path: str | os.PathLike, hint: str = "") -> dict:
    """A JSON file that must hold an object; CamloopError naming the file when it is missing, not
    UTF-8 JSON, or not an object (``hint``, e.g. "; use --overwrite to start again", is appended)."""
    path = Path(path)
    try:
        data = json.loads(read_file_bytes(path).decode("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise CamloopError(f"not valid JSON ({err}){hint}", file=str(path)) from None
    except RecursionError:
        raise CamloopError(f"not valid JSON (nested too deeply){hint}", file=str(path)) from None
    if not isinstance(data, dict):
        raise CamloopError(f"expected a JSON object, got {type(data).__name__}{hint}", file=str(path))
    return data


def read_png(path: str | os.PathLike) -> np.ndarray:
    """Read a PNG as stored: (H, W) grey, (H, W, 3) RGB or (H, W, 4) RGBA; uint8 or uint16.

    Raises
    ------
    CamloopError
        The file is missing or cannot be decoded (message names the file).
    """
    path = Path(path)
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except FileNotFoundError:
        raise CamloopError("missing file", file=str(path)) from None
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if image is None:
        raise CamloopError("cannot decode image (not a PNG, or truncated)", file=str(path))
    if image.ndim == 3 and image.shape[2] == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    elif image.ndim == 3 and image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2RGBA)
    return image


# --------------------------------------------------------------------------------------------
# Depth PNG (16-bit, depth_scale)
# --------------------------------------------------------------------------------------------
def _check_depth_scale(depth_scale: float) -> float:
    depth_scale = float(depth_scale)
    if not np.isfinite(depth_scale) or depth_scale <= 0:
        raise ValueError(f"depth_scale: must be a finite number > 0, got {depth_scale}")
    return depth_scale


def encode_depth_png(depth: np.ndarray, depth_scale: float = DEPTH_SCALE) -> np.ndarray:
    """Quantise z-depth in metres to the raw uint16 of a depth PNG.

    ``raw = round(z * depth_scale)`` (round half to even), clipped to 65535; 0 stays 0 (no surface).
    Invalid depths (NaN, +-inf, negative) become 0: a PNG can only say "no measurement".

    Parameters
    ----------
    depth : (H, W) float
        z along the optical axis, metres; 0 = no surface.
    depth_scale : float
        Raw units per metre (TUM: 5000).

    Returns
    -------
    (H, W) uint16
        Error at most 0.5 / depth_scale metres for 0 <= z <= 65535 / depth_scale.
    """
    depth_scale = _check_depth_scale(depth_scale)
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"depth: expected (H, W), got shape {depth.shape}")
    if not np.issubdtype(depth.dtype, np.floating) and not np.issubdtype(depth.dtype, np.integer):
        raise ValueError(f"depth: expected a float array of metres, got dtype {depth.dtype}")
    scaled = depth.astype(np.float64) * depth_scale
    valid = np.isfinite(scaled) & (scaled > 0)
    raw = np.rint(np.minimum(np.where(valid, scaled, 0.0), 65535.0))
    return raw.astype(np.uint16)


def decode_depth(raw: np.ndarray, depth_scale: float = DEPTH_SCALE) -> np.ndarray:
    """Raw uint16 depth PNG values to float32 metres: ``z = raw / depth_scale`` (0 stays 0).

    Parameters
    ----------
    raw : (H, W) uint16
    depth_scale : float
        Raw units per metre (TUM: 5000).

    Returns
    -------
    (H, W) float32
        z in metres.
    """
    depth_scale = _check_depth_scale(depth_scale)
    raw = np.asarray(raw)
    if raw.dtype != np.uint16:
        raise ValueError(f"raw: expected uint16 depth PNG values, got dtype {raw.dtype}")
    return (raw.astype(np.float64) / depth_scale).astype(np.float32)


def write_depth_png(path: str | os.PathLike, depth: np.ndarray, depth_scale: float = DEPTH_SCALE) -> Path:
    """Write z-depth in metres as a 16-bit PNG (:func:`encode_depth_png`), atomically."""
    return write_png(path, encode_depth_png(depth, depth_scale))


def read_depth_png(path: str | os.PathLike, depth_scale: float = DEPTH_SCALE) -> np.ndarray:
    """Read a 16-bit single-channel depth PNG as float32 metres (``raw / depth_scale``).

    Parameters
    ----------
    path : str or PathLike
    depth_scale : float
        Raw units per metre (TUM: 5000).

    Returns
    -------
    (H, W) float32
        z in metres, 0 = no surface.

    Raises
    ------
    CamloopError
        Missing file, not a PNG, or not 16-bit single channel (e.g. an 8-bit or RGB image);
        the message names the file.
    """
    depth_scale = _check_depth_scale(depth_scale)
    raw = read_png(path)
    if raw.dtype != np.uint16 or raw.ndim != 2:
        bits = 8 * raw.dtype.itemsize
        channels = 1 if raw.ndim == 2 else raw.shape[2]
        raise CamloopError(
            f"depth PNG must be 16-bit single channel, got {bits}-bit with {channels} channel(s)", file=str(path)
        )
    return decode_depth(raw, depth_scale)


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] -> linear light (IEC 61966-2-1), the inverse of the display curve."""
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """Linear values in [0, 1] -> sRGB encoding (IEC 61966-2-1)."""
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)

