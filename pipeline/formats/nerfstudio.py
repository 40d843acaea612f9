"""``transforms.json`` for nerfstudio and instant-ngp, and the scene point cloud for splatfacto.

nerfstudio (https://docs.nerf.studio/quickstart/data_conventions.html) stores camera-to-world
matrices with **OpenGL camera axes** (+X right, +Y up, looking down -Z) and a principal point
measured from the image **corner**; instant-ngp reads the same matrices and intrinsics. camloop's
poses are OpenCV-axed ``T_world_cam`` with pixel centres at integers, so (docs/CONVENTIONS.md):

    transform_matrix = T_world_cam_cv @ diag(1, -1, -1, 1)        (the same matrix converts back)
    cx_ns = cx + 0.5,  cy_ns = cy + 0.5

The file carries only keys a reader uses; CONVENTIONS.md "transforms.json (nerfstudio, instant-ngp)"
names the reader of each. Depth: nerfstudio takes its scale from the command line
only (``--depth-unit-scale-factor``, default 1e-3, which would read camloop's 1/5000 m units 5x too
far); instant-ngp reads ``integer_depth_scale`` (metres per raw unit) and a per-frame ``depth_path``.
``orientation_override: "none"`` stops nerfstudio from re-orienting the +Z-up world by the mean
camera up vector. ``ply_file_path`` names a coloured point cloud sampled from the scene's meshes
(:func:`sample_surface_points`), which splatfacto starts from instead of random points.
"""
from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from pipeline.errors import CamloopError
from pipeline.formats.io import DEPTH_SCALE, linear_to_srgb, srgb_to_linear
from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.conventions import nerfstudio_intrinsics, opencv_from_opengl, opengl_from_opencv

_DISTORTION_KEYS = ("k1", "k2", "p1", "p2")
# Intrinsics field -> transforms.json key, so errors name the key the user sees.
_NS_KEY = {"width": "w", "height": "h", "fx": "fl_x", "fy": "fl_y", "cx": "cx", "cy": "cy", "distortion": "k1"}
POINT_CLOUD_FILE = "scene_points.ply"
POINT_CLOUD_POINTS = 50_000
"""Points of the splatfacto cloud (splatfacto's own random start uses as many)."""
NGP_SCALE = 0.33
"""instant-ngp's default ``scale`` (NERF_SCALE): world positions are multiplied by it, then offset by 0.5."""
_UNTEXTURED_SRGB = (218, 218, 218)
"""The renderer's light grey for meshes without colour (0.7 linear), sRGB-encoded."""


def _plain(values: np.ndarray) -> list:
    """Nested lists of Python floats; ``+ 0.0`` turns -0.0 into 0.0 so the JSON never says "-0.0"."""
    return (np.asarray(values, dtype=np.float64) + 0.0).tolist()


def transforms_dict(
    intrinsics: Intrinsics,
    T_world_cam: ArrayLike,
    rgb_files: Sequence[str],
    depth_files: Sequence[str] | None = None,
    depth_scale: float = DEPTH_SCALE,
    ply_file: str | None = None,
    aabb_scale: int | None = None,
) -> dict:
    """The content of ``transforms.json`` for one camera, read by nerfstudio and instant-ngp.

    Parameters
    ----------
    intrinsics : Intrinsics
        camloop intrinsics (pixel centres at integers; OpenCV distortion or None).
    T_world_cam : (N, 4, 4) float
        Camera-to-world poses, OpenCV camera axes.
    rgb_files : sequence of N str
        Colour image paths relative to the folder of ``transforms.json`` (``file_path``).
    depth_files : sequence of N str or None
        Depth PNG paths (``depth_file_path`` for nerfstudio, ``depth_path`` for instant-ngp, with
        ``integer_depth_scale``); None leaves the depth keys out.
    depth_scale : float
        Raw depth units per metre; written as instant-ngp's ``integer_depth_scale = 1 / depth_scale``
        (nerfstudio takes it on its command line only: ``--depth-unit-scale-factor``).
    ply_file : str or None
        The scene point cloud beside transforms.json (``ply_file_path``, nerfstudio).
    aabb_scale : int or None
        instant-ngp's ``aabb_scale`` (:func:`ngp_aabb_scale`); None leaves it out.

    Returns
    -------
    dict
        ``camera_model, fl_x, fl_y, cx, cy (corner origin: + 0.5), w, h, k1, k2, p1, p2`` (plus
        any further coefficients conventions.nerfstudio_intrinsics adds), ``orientation_override``
        ("none"), ``frames`` (``file_path``, ``transform_matrix`` OpenGL camera-to-world as 4x4
        nested lists, ``depth_file_path``, ``depth_path``), ``integer_depth_scale``,
        ``ply_file_path`` and ``aabb_scale`` when given.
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
    # nerfstudio's default ("up") would rotate the mean camera up vector onto +Z: the world is already +Z up.
    out["orientation_override"] = "none"
    T_gl = opengl_from_opencv(T)
    frames = []
    for k in range(T.shape[0]):
        frame = {"file_path": str(rgb_files[k]), "transform_matrix": _plain(T_gl[k])}
        if depth_files is not None:
            frame["depth_file_path"] = str(depth_files[k])   # nerfstudio
            frame["depth_path"] = str(depth_files[k])        # instant-ngp
        frames.append(frame)
    out["frames"] = frames
    if depth_files is not None:
        out["integer_depth_scale"] = 1.0 / depth_scale
    if ply_file is not None:
        out["ply_file_path"] = str(ply_file)
    if aabb_scale is not None:
        out["aabb_scale"] = int(aabb_scale)
    return out


def ngp_aabb_scale(points_world: ArrayLike) -> int:
    """instant-ngp's ``aabb_scale`` that holds ``points_world``: the smallest power of two (1 ... 128).

    instant-ngp maps a world point to ``p * 0.33 + 0.5`` (:data:`NGP_SCALE`, no ``scale``/``offset``
    keys) and models the cube of side ``aabb_scale`` centred at 0.5, so the world cube
    ``|x|, |y|, |z| <= aabb_scale / (2 * 0.33)`` metres around camloop's origin.

    Parameters
    ----------
    points_world : (N, 3) float
        Scene points and camera positions, world frame (metres).

    Returns
    -------
    int
        1, 2, 4, ... 128 (128 when even that is too small: instant-ngp's maximum).
    """
    points = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    half = float(np.max(np.abs(points))) if points.size else 0.0
    scale = 1
    while scale < 128 and scale / (2.0 * NGP_SCALE) < half:
        scale *= 2
    return scale


def sample_surface_points(
    parts: Sequence[tuple[trimesh.Trimesh, ArrayLike]],
    count: int = POINT_CLOUD_POINTS,
    seed: int = 0,
) -> tuple[NDArray[np.float64], NDArray[np.uint8]] | None:
    """A coloured point cloud of the scene's surfaces: ``count`` points, uniform over the world area.

    Deterministic: ``numpy.random.default_rng(seed)`` picks each point's face (area-weighted over all
    parts) and its barycentric coordinates (uniform on the triangle). Colours as the renderer takes
    them, sRGB bytes: the texel nearest the point's UV (trimesh's ``uv_to_color``, times a glTF
    ``baseColorFactor`` in linear light), vertex colours interpolated in linear light, face colours,
    a material's colour (linear, encoded), else the renderer's light grey. Unlit: albedo, not shading.

    Parameters
    ----------
    parts : sequence of (trimesh.Trimesh, (4, 4) T_world_mesh)
        Every drawn part of every scene mesh (mesh frame) and the pose of its mesh.
    count : int
        Number of points, > 0.
    seed : int

    Returns
    -------
    points : (count, 3) float64
        World frame, metres.
    colors : (count, 3) uint8
        sRGB.
    None when the parts have no area.
    """
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count <= 0:
        raise ValueError(f"count: must be an integer > 0, got {count!r}")
    triangles, areas = [], []
    for part, T in parts:
        T = np.asarray(T, dtype=np.float64)
        tri = (np.asarray(part.vertices, dtype=np.float64) @ T[:3, :3].T + T[:3, 3])[np.asarray(part.faces)]
        triangles.append(tri)
        areas.append(0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1))
    cumulative = np.cumsum(np.concatenate(areas)) if areas else np.zeros(0)
    if not cumulative.size or cumulative[-1] <= 0:
        return None
    rng = np.random.default_rng(seed)
    face = np.minimum(np.searchsorted(cumulative, rng.random(count) * cumulative[-1], side="right"),
                      cumulative.size - 1)
    r1, r2 = np.sqrt(rng.random(count)), rng.random(count)
    bary = np.stack([1.0 - r1, r1 * (1.0 - r2), r1 * r2], axis=1)
    points = np.empty((count, 3))
    colors = np.empty((count, 3), dtype=np.uint8)
    start = 0
    for (part, _), tri in zip(parts, triangles):
        mine = np.flatnonzero((face >= start) & (face < start + len(tri)))
        local = face[mine] - start
        points[mine] = np.einsum("nk,nkd->nd", bary[mine], tri[local])
        colors[mine] = _surface_colours(part, local, bary[mine])
        start += len(tri)
    return points, colors


def _linear_to_srgb_bytes(c: NDArray) -> NDArray[np.uint8]:
    return np.round(linear_to_srgb(np.clip(c, 0.0, 1.0)) * 255.0).astype(np.uint8)


def _surface_colours(part: trimesh.Trimesh, faces: NDArray, bary: NDArray) -> NDArray[np.uint8]:
    """sRGB colour at barycentric ``bary`` (K, 3) of the part's ``faces`` (K,): (K, 3) uint8."""
    visual = part.visual
    material = getattr(visual, "material", None)
    corners = np.asarray(part.faces)[faces]
    if visual.kind == "texture" and visual.uv is not None:
        image = getattr(material, "baseColorTexture", None)
        image = image if image is not None else getattr(material, "image", None)
        if image is not None:
            uv = np.einsum("nk,nkd->nd", bary, np.asarray(visual.uv, dtype=np.float64)[corners])
            texel = trimesh.visual.color.uv_to_color(uv, image)[:, :3]
            factor = getattr(material, "baseColorFactor", None)
            if factor is None or np.all(np.asarray(factor)[:3] == 255):
                return texel
            return _linear_to_srgb_bytes(srgb_to_linear(texel / 255.0) * np.asarray(factor)[:3] / 255.0)
    if visual.kind == "vertex":
        linear = srgb_to_linear(np.asarray(visual.vertex_colors, dtype=np.float64)[:, :3] / 255.0)
        return _linear_to_srgb_bytes(np.einsum("nk,nkd->nd", bary, linear[corners]))
    if visual.kind == "face":
        return np.asarray(visual.face_colors)[faces, :3].astype(np.uint8)
    rgba = getattr(material, "main_color", None) if visual.defined else None
    if rgba is None:
        return np.tile(np.array(_UNTEXTURED_SRGB, dtype=np.uint8), (len(faces), 1))
    return np.tile(_linear_to_srgb_bytes(np.asarray(rgba, dtype=np.float64)[:3] / 255.0), (len(faces), 1))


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
