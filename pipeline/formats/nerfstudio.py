"""nerfstudio ``transforms.json``: the one place where poses and intrinsics change convention.

nerfstudio (https://docs.nerf.studio/quickstart/data_conventions.html) stores camera-to-world
matrices with **OpenGL camera axes** (+X right, +Y up, looking down -Z) and a principal point
measured from the image **corner**. camloop's poses are OpenCV-axed ``T_world_cam`` with pixel
centres at integers, so (docs/CONVENTIONS.md):

    transform_matrix = T_world_cam_cv @ diag(1, -1, -1, 1)        (the same matrix converts back)
    cx_ns = cx + 0.5,  cy_ns = cy + 0.5

Depth files are the 16-bit PNGs of the sequence; ``depth_unit_scale_factor = 1 / depth_scale``
turns their raw values into metres (nerfstudio's own key).
"""
from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pipeline.errors import CamloopError
from pipeline.formats.io import DEPTH_SCALE
from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.conventions import nerfstudio_intrinsics, opencv_from_opengl, opengl_from_opencv

_DISTORTION_KEYS = ("k1", "k2", "p1", "p2")
# Intrinsics field -> transforms.json key, so errors name the key the user sees.
_NS_KEY = {"width": "w", "height": "h", "fx": "fl_x", "fy": "fl_y", "cx": "cx", "cy": "cy", "distortion": "k1"}


def _plain(values: np.ndarray) -> list:
    """Nested lists of Python floats; ``+ 0.0`` turns -0.0 into 0.0 so the JSON never says "-0.0"."""
    return (np.asarray(values, dtype=np.float64) + 0.0).tolist()


def transforms_dict(
    intrinsics: Intrinsics,
    T_world_cam: np.ndarray,
    rgb_files: Sequence[str],
    depth_files: Sequence[str] | None = None,
    depth_scale: float = DEPTH_SCALE,
) -> dict:
    """The content of a nerfstudio ``transforms.json`` for one camera.

    Parameters
    ----------
    intrinsics : Intrinsics
        camloop intrinsics (pixel centres at integers; OpenCV distortion or None).
    T_world_cam : (N, 4, 4) float
        Camera-to-world poses, OpenCV camera axes.
    rgb_files : sequence of N str
        Colour image paths relative to the folder of ``transforms.json`` (``file_path``).
    depth_files : sequence of N str or None
        Depth PNG paths (``depth_file_path``); None leaves the key out.
    depth_scale : float
        Raw depth units per metre; written as ``depth_unit_scale_factor = 1 / depth_scale``.

    Returns
    -------
    dict
        ``camera_model, fl_x, fl_y, cx, cy (corner origin: + 0.5), w, h, k1, k2, p1, p2`` (plus
        any further coefficients conventions.nerfstudio_intrinsics adds), ``frames`` (``file_path``,
        ``transform_matrix`` OpenGL camera-to-world as 4x4 nested lists, ``depth_file_path``)
        and ``depth_unit_scale_factor``.
    """
    T = np.asarray(T_world_cam, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ValueError(f"T_world_cam: expected shape (N, 4, 4), got {T.shape}")
    if len(rgb_files) != T.shape[0]:
        raise ValueError(f"rgb_files: expected {T.shape[0]} names (one per pose), got {len(rgb_files)}")
    if depth_files is not None and len(depth_files) != T.shape[0]:
        raise ValueError(f"depth_files: expected {T.shape[0]} names (one per pose), got {len(depth_files)}")
    depth_scale = float(depth_scale)
    if not np.isfinite(depth_scale) or depth_scale <= 0:
        raise ValueError(f"depth_scale: must be a finite number > 0, got {depth_scale}")

    # Python scalars only (numpy scalars are not JSON serialisable).
    out = {key: (v.item() if isinstance(v, np.generic) else v) for key, v in nerfstudio_intrinsics(intrinsics).items()}
    for key in _DISTORTION_KEYS:  # CONVENTIONS.md lists k1, k2, p1, p2 always (0 = none)
        out.setdefault(key, 0.0)
    T_gl = opengl_from_opencv(T)
    frames = []
    for k in range(T.shape[0]):
        frame = {"file_path": str(rgb_files[k]), "transform_matrix": _plain(T_gl[k])}
        if depth_files is not None:
            frame["depth_file_path"] = str(depth_files[k])
        frames.append(frame)
    out["frames"] = frames
    out["depth_unit_scale_factor"] = 1.0 / depth_scale
    return out


def read_transforms(path: str | os.PathLike) -> tuple[Intrinsics, np.ndarray, list[tuple[str, str | None]]]:
    """Read a nerfstudio ``transforms.json`` back into camloop conventions.

    Parameters
    ----------
    path : str or PathLike
        The ``transforms.json`` file (single-camera form: intrinsics at the top level).

    Returns
    -------
    intrinsics : Intrinsics
        ``cx = cx_ns - 0.5, cy = cy_ns - 0.5``; distortion from k1, k2, p1, p2 (k3 when present),
        None when all are zero or absent.
    T_world_cam : (N, 4, 4) float64
        Camera-to-world, OpenCV camera axes (``transform_matrix @ diag(1, -1, -1, 1)``).
    files : list of N (file_path, depth_file_path or None)
        As written, relative to the folder of ``transforms.json``.

    Raises
    ------
    CamloopError
        Missing file, invalid JSON, or a missing / malformed key (message names the key).
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CamloopError("missing file", file=str(path)) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise CamloopError(f"not valid JSON ({err})", file=str(path)) from None
    if not isinstance(data, dict):
        raise CamloopError("expected a JSON object", file=str(path))

    def number(key: str, default: float | None = None) -> float:
        if key not in data:
            if default is not None:
                return default
            raise CamloopError("missing key", file=str(path), field=key)
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            raise CamloopError(f"must be a number, got {value!r}", file=str(path), field=key)
        return float(value)

    def integer(key: str) -> int:
        value = number(key)
        if value != int(value):
            raise CamloopError(f"must be an integer, got {data[key]!r}", file=str(path), field=key)
        return int(value)

    coeffs = [number(k, 0.0) for k in _DISTORTION_KEYS]
    if "k3" in data:
        coeffs.append(number("k3"))
    distortion = tuple(coeffs) if any(c != 0.0 for c in coeffs) else None
    try:
        intrinsics = Intrinsics(
            width=integer("w"),
            height=integer("h"),
            fx=number("fl_x"),
            fy=number("fl_y"),
            cx=number("cx") - 0.5,
            cy=number("cy") - 0.5,
            distortion=distortion,
        )
    except CamloopError as err:
        raise CamloopError(err.message, file=str(path), field=_NS_KEY.get(err.field, err.field)) from None

    frames = data.get("frames")
    if not isinstance(frames, list) or not frames:
        raise CamloopError("must be a non-empty list", file=str(path), field="frames")
    T_gl = np.zeros((len(frames), 4, 4))
    files: list[tuple[str, str | None]] = []
    for k, frame in enumerate(frames):
        field = f"frames[{k}]"
        if not isinstance(frame, dict) or "file_path" not in frame or "transform_matrix" not in frame:
            raise CamloopError("needs file_path and transform_matrix", file=str(path), field=field)
        try:
            matrix = np.asarray(frame["transform_matrix"], dtype=np.float64)
        except (TypeError, ValueError):
            matrix = np.zeros(0)
        if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
            raise CamloopError("must be 4x4 finite numbers", file=str(path), field=f"{field}.transform_matrix")
        T_gl[k] = matrix
        depth = frame.get("depth_file_path")
        files.append((str(frame["file_path"]), None if depth is None else str(depth)))
    # diag(1, -1, -1, 1) is its own inverse: OpenGL -> OpenCV is the same right multiplication.
    return intrinsics, opencv_from_opengl(T_gl), files
