"""The RGB-D sequence folder of docs/CONVENTIONS.md: writer (resumable) and reader.

Layout (one folder)::

    rgb/000000.png        8-bit RGB
    depth/000000.png      16-bit, raw = round(z * depth_scale), depth_scale 5000, registered to rgb
    rgb.txt, depth.txt    TUM file lists ("# timestamp filename" header, then "t rgb/000000.png")
    groundtruth.txt       TUM "t tx ty tz qx qy qz qw", T_world_cam of the colour camera
    associations.txt      "t rgb/000000.png t depth/000000.png"
    camera.json           intrinsics, distortion, width, height, depth_scale, conventions
    transforms.json       nerfstudio / instant-ngp (OpenGL axes, corner-origin principal point)
    scene_points.ply      coloured points sampled from the scene's meshes (splatfacto's start; render job)
    scene.yaml            copy of the scene file
    manifest.json         seed, scene_file, package versions, sha256 of every other file (written last)

With a depth sensor or depth noise (pipeline.render.rig), also (same PNG format and depth_scale)::

    depth_gt/000000.png   the exact depth of the colour camera (ground truth, registered to rgb)
    depth_raw/000000.png  the depth sensor's own image (its intrinsics and pose), noisy; only with a
                          depth sensor -- depth/ then holds it aligned to colour
and camera.json says so: ``depth_gt_dir``, ``depth_sensor`` (intrinsics, K, T_color_depth,
``depth_raw_dir``) and ``noise`` (seed and the parameters of every model on).

Optional ground-truth channels (normals, optical flow: :mod:`pipeline.formats.channels`) have their
own folders, camera.json ``channels`` (each one's folder and encoding) and manifest.json ``channels``.

Resume works per frame: each PNG is written atomically, the extra depth images first and rgb last,
so ``frame_done(i)`` (rgb and depth exist) means frame i is complete. The metadata is written only
by :meth:`SequenceWriter.finish`, manifest.json last, so a folder with a manifest is a finished
sequence. Every JSON file is ``json.dumps(indent=2, sort_keys=True) + "\\n"`` and nothing records
wall-clock time: the same frames and poses give byte-identical folders.

:func:`read_sequence` also reads TUM RGB-D folders as TUM publishes them (no camera.json, no
associations.txt, ground truth at a higher rate than the frames) when given the intrinsics.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import CamloopError
from pipeline.formats.channels import channels_block, channels_from_outputs, check_channel_files, encode_frame_channels
from pipeline.formats.integrity import check_against_manifest, check_frame_file
from pipeline.formats.io import (
    DEPTH_SCALE,
    atomic_write_bytes,
    atomic_write_text,
    encode_depth_png,
    encode_png,
    read_depth_png,
    read_json_object,
    read_png,
    sha256_file,
)
from pipeline.formats.nerfstudio import POINT_CLOUD_FILE, ngp_aabb_scale, transforms_dict
from pipeline.formats.ply import write_ply
from pipeline.formats.tum import (
    MAX_DIFFERENCE,
    check_poses,
    check_timestamps,
    nearest_timestamps,
    read_associations,
    read_groundtruth,
    write_associations,
    write_depth_list,
    write_groundtruth,
    write_rgb_list,
)
from pipeline.formats.versions import package_versions
from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.rig import DepthRig

RGB_DIR = "rgb"
DEPTH_DIR = "depth"
DEPTH_GT_DIR = "depth_gt"
DEPTH_RAW_DIR = "depth_raw"
MANIFEST = "manifest.json"
FORMAT_NAME = "camloop-rgbd-sequence"
FORMAT_VERSION = 1
_MANIFEST_KEYS = frozenset(
    {"format", "format_version", "frames", "depth_scale", "seed", "scene_file", "versions", "files"}
)
TOOL_DIRS = frozenset({"compare", "reconstruction"})
"""Sub-folders that tools add to a finished sequence; not part of its manifest checksums."""

CONVENTIONS = {
    "camera_axes": "opencv: +x right, +y down, +z forward (optical axis)",
    "world": "right-handed, +z up, metres",
    "pixel_centers": "integer: pixel (row i, column j) is centred at (u, v) = (j, i); centred cx = (width - 1) / 2",
    "depth": "z along the optical axis in metres (not ray distance); PNG raw = round(z * depth_scale), 0 = no surface",
    "pose": "T_world_cam: camera-to-world of the colour camera, p_world = T_world_cam p_cam",
    "quaternion_order": "groundtruth.txt: qx qy qz qw (scalar last, TUM), unit, w >= 0; camloop API: (w, x, y, z)",
    "transforms_json": "nerfstudio: OpenGL camera axes (T_world_cam @ diag(1, -1, -1, 1)), cx/cy + 0.5 (corner origin)",
}


def rgb_name(i: int) -> str:
    """Relative path of colour frame ``i``: ``rgb/000000.png``."""
    return f"{RGB_DIR}/{_check_index(i):06d}.png"


def depth_name(i: int) -> str:
    """Relative path of depth frame ``i``: ``depth/000000.png``."""
    return f"{DEPTH_DIR}/{_check_index(i):06d}.png"


def _check_index(i: Any) -> int:
    if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or i < 0:
        raise ValueError(f"i: frame index must be an integer >= 0, got {i!r}")
    return int(i)


def dumps_json(data: Any) -> str:
    """The project's deterministic JSON text: ``json.dumps(indent=2, sort_keys=True) + "\\n"``."""
    return json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n"


def checksum_files(root: str | os.PathLike) -> dict[str, str]:
    """sha256 of every file of a sequence folder, keyed by "/"-separated relative path.

    Left out: manifest.json itself, hidden files (temporary files, job files: names starting
    with "."), and the sub-folders tools add later (:data:`TOOL_DIRS`).
    """
    root = Path(root)
    out: dict[str, str] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        rel_dir = Path(dirpath).relative_to(root)
        dirnames[:] = sorted(
            d for d in dirnames if not d.startswith(".") and not (rel_dir == Path(".") and d in TOOL_DIRS)
        )
        for name in sorted(filenames):
            rel = (rel_dir / name).as_posix()
            if name.startswith(".") or rel == MANIFEST:
                continue
            out[rel] = sha256_file(Path(dirpath) / name)
    return dict(sorted(out.items()))


def camera_dict(intrinsics: Intrinsics, depth_scale: float = DEPTH_SCALE,
                extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The content of camera.json: intrinsics fields, K, depth_scale and the conventions block.

    ``extra`` adds top-level keys (the depth sensor and noise blocks of pipeline.render.rig); it must not
    shadow the standard ones.
    """
    data = intrinsics.to_dict()
    data["K"] = (intrinsics.K + 0.0).tolist()
    data["depth_scale"] = float(depth_scale)
    data["depth_format"] = "png uint16, raw = round(z * depth_scale), clipped to 65535, 0 = no surface"
    data["conventions"] = dict(CONVENTIONS)
    if extra:
        clash = sorted(set(extra) & set(data))
        if clash:
            raise ValueError(f"extra: keys {clash} are standard camera.json keys")
        data.update(extra)
    return data


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------
class SequenceWriter:
    """Writes a sequence folder frame by frame (resumable), then its metadata.

    Parameters
    ----------
    out_dir : str or PathLike
        The sequence folder (created on the first write).
    intrinsics : Intrinsics
        Camera of every frame; frames must be ``(height, width)``.
    depth_scale : float
        Raw depth-PNG units per metre (TUM: 5000).
    depth_rig : DepthRig or None
        The colour camera (``intrinsics``) and the depth camera: frames may then carry
        ``depth_raw`` of the depth camera's size.
    camera_extra : dict or None
        More camera.json keys (:func:`camera_dict`'s ``extra``).
    channels : sequence of str
        Optional channels (:data:`pipeline.formats.channels.CHANNELS`): frames then carry their
        images, camera.json and manifest.json list them.
    """

    def __init__(self, out_dir: str | os.PathLike, intrinsics: Intrinsics, depth_scale: float = DEPTH_SCALE,
                 depth_rig: DepthRig | None = None, camera_extra: dict[str, Any] | None = None,
                 channels: tuple[str, ...] = ()):
        if not isinstance(intrinsics, Intrinsics):
            raise ValueError(f"intrinsics: must be an Intrinsics, got {type(intrinsics).__name__}")
        if depth_rig is not None and not isinstance(depth_rig, DepthRig):
            raise ValueError(f"depth_rig: must be a DepthRig or None, got {type(depth_rig).__name__}")
        if depth_rig is not None and depth_rig.color != intrinsics:
            raise ValueError("depth_rig.color: must be the sequence's camera (intrinsics)")
        depth_scale = float(depth_scale)
        if not np.isfinite(depth_scale) or depth_scale <= 0:
            raise ValueError(f"depth_scale: must be a finite number > 0, got {depth_scale}")
        self.root = Path(out_dir)
        self.intrinsics = intrinsics
        self.depth_scale = depth_scale
        self.depth_rig = depth_rig
        self.channels = channels_from_outputs(channels)
        self.camera_extra = dict(camera_extra) if camera_extra else None
        if self.channels:
            self.camera_extra = {**(self.camera_extra or {}), "channels": channels_block(self.channels)}
        if self.camera_extra:
            camera_dict(intrinsics, depth_scale, self.camera_extra)   # clashing keys fail now

    # -- frames
    def rgb_path(self, i: int) -> Path:
        """``root/rgb/000000.png`` for frame ``i``."""
        return self.root / rgb_name(i)

    def depth_path(self, i: int) -> Path:
        """``root/depth/000000.png`` for frame ``i``."""
        return self.root / depth_name(i)

    def depth_gt_path(self, i: int) -> Path:
        """``root/depth_gt/000000.png`` for frame ``i`` (ground-truth depth of the colour camera)."""
        return self.root / DEPTH_GT_DIR / f"{_check_index(i):06d}.png"

    def depth_raw_path(self, i: int) -> Path:
        """``root/depth_raw/000000.png`` for frame ``i`` (the depth sensor's own image)."""
        return self.root / DEPTH_RAW_DIR / f"{_check_index(i):06d}.png"

    def write_frame(self, i: int, color: np.ndarray, depth: np.ndarray, depth_gt: np.ndarray | None = None,
                    depth_raw: np.ndarray | None = None, channels: dict[str, np.ndarray] | None = None) -> None:
        """Write frame ``i``: its channel files, colour PNG and 16-bit depth PNG(s), each atomically,
        colour last (:meth:`encode_frame` then :meth:`write_encoded`)."""
        self.write_encoded(self.encode_frame(i, color, depth, depth_gt, depth_raw, channels=channels))

    def write_encoded(self, files: list[tuple[str, bytes]]) -> None:
        """Write a frame's files from :meth:`encode_frame` (made here or elsewhere) atomically, in order."""
        for rel, data in files:
            atomic_write_bytes(self.root / rel, data)

    def encode_frame(self, i: int, color: np.ndarray, depth: np.ndarray, depth_gt: np.ndarray | None = None,
                     depth_raw: np.ndarray | None = None, *,
                     channels: dict[str, np.ndarray] | None = None) -> list[tuple[str, bytes]]:
        """The files of frame ``i`` as ``[(relative path, bytes), ...]``, colour last; nothing written.

        Parameters
        ----------
        i : int
            Frame index >= 0.
        color : (H, W, 3) uint8
            RGB.
        depth : (H, W) float
            z in metres, 0 = no surface (quantised by :func:`~pipeline.formats.io.encode_depth_png`).
        depth_gt : (H, W) float, optional
            Ground-truth depth of the colour camera -> depth_gt/.
        depth_raw : (H_d, W_d) float, optional
            The depth camera's image (``depth_rig.depth``'s size) -> depth_raw/.
        channels : dict, optional
            The frame's channel images (:func:`pipeline.formats.channels.encode_frame_channels`); required
            when the writer has ``channels``.
        """
        h, w = self.intrinsics.height, self.intrinsics.width
        color = np.asarray(color)
        depth = np.asarray(depth)
        if color.shape != (h, w, 3) or color.dtype != np.uint8:
            raise ValueError(f"color: expected ({h}, {w}, 3) uint8, got {color.shape} {color.dtype}")
        if depth.shape != (h, w) or not np.issubdtype(depth.dtype, np.floating):
            raise ValueError(f"depth: expected ({h}, {w}) float metres, got {depth.shape} {depth.dtype}")
        extras = []
        if depth_gt is not None:
            depth_gt = np.asarray(depth_gt)
            if depth_gt.shape != (h, w) or not np.issubdtype(depth_gt.dtype, np.floating):
                raise ValueError(f"depth_gt: expected ({h}, {w}) float metres, got {depth_gt.shape} {depth_gt.dtype}")
            extras.append((f"{DEPTH_GT_DIR}/{_check_index(i):06d}.png", depth_gt))
        if depth_raw is not None:
            if self.depth_rig is None:
                raise ValueError("depth_raw: the writer has no depth_rig")
            hd, wd = self.depth_rig.depth.height, self.depth_rig.depth.width
            depth_raw = np.asarray(depth_raw)
            if depth_raw.shape != (hd, wd) or not np.issubdtype(depth_raw.dtype, np.floating):
                raise ValueError(f"depth_raw: expected ({hd}, {wd}) float metres, got {depth_raw.shape} "
                                 f"{depth_raw.dtype}")
            extras.append((f"{DEPTH_RAW_DIR}/{_check_index(i):06d}.png", depth_raw))
        # Extras first, rgb last: an existing rgb PNG means the whole frame is on disk (resume).
        files = []
        if self.channels or channels:
            files += encode_frame_channels(i, channels or {}, self.channels, (h, w))
        files += [(rel, encode_png(encode_depth_png(image, self.depth_scale))) for rel, image in extras]
        files.append((depth_name(i), encode_png(encode_depth_png(depth, self.depth_scale))))
        files.append((rgb_name(i), encode_png(color)))
        return files

    def frame_done(self, i: int) -> bool:
        """True when both PNGs of frame ``i`` exist (atomic writes: existing means complete)."""
        return self.rgb_path(i).is_file() and self.depth_path(i).is_file()

    def read_rgb(self, i: int) -> np.ndarray:
        """Colour frame ``i`` as written: (H, W, 3) uint8 RGB."""
        return _load_rgb(self.rgb_path(i), self.intrinsics)

    def read_depth(self, i: int) -> np.ndarray:
        """Depth frame ``i`` as written (quantised): (H, W) float32 metres."""
        return _load_depth(self.depth_path(i), self.intrinsics, self.depth_scale)

    # -- metadata
    def finish(
        self,
        timestamps: np.ndarray,
        T_world_cam: np.ndarray,
        scene_file: str | os.PathLike | None = None,
        scene_text: str | None = None,
        seed: int | None = 0,
        extra: dict[str, Any] | None = None,
        point_cloud: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> Path:
        """Write the metadata of a sequence whose N frames are all on disk; manifest.json last.

        Parameters
        ----------
        timestamps : (N,) float
            Seconds, one per frame.
        T_world_cam : (N, 4, 4) float
            Camera-to-world pose of each frame (OpenCV axes).
        scene_file : str or PathLike or None
            Source scene; recorded in manifest.json as an absolute path.
        scene_text : str or None
            Copied to scene.yaml (read from ``scene_file`` when None and the file exists).
        seed : int or None
            Recorded in manifest.json.
        extra : dict or None
            More top-level manifest keys (must not shadow the standard ones).
        point_cloud : ((M, 3) float, (M, 3) uint8) or None
            World points and sRGB colours of the scene -> scene_points.ply, named by transforms.json
            (``ply_file_path``) with instant-ngp's ``aabb_scale`` holding them and the cameras.

        Returns
        -------
        Path
            The manifest.json written.
        """
        T = check_poses(T_world_cam, "T_world_cam")
        n = T.shape[0]
        t = check_timestamps(timestamps, n)
        if n == 0:
            raise ValueError("T_world_cam: a sequence needs at least one frame, got 0")
        missing = [i for i in range(n) if not self.frame_done(i)]
        if missing:
            raise ValueError(
                f"frames: {len(missing)} of {n} not written yet "
                f"(first: {rgb_name(missing[0])} / {depth_name(missing[0])})"
            )
        check_channel_files(self.root, self.channels, n)
        extra = dict(extra or {}, **({"channels": list(self.channels)} if self.channels else {}))
        clash = sorted(set(extra) & _MANIFEST_KEYS)
        if clash:
            raise ValueError(f"extra: keys {clash} are standard manifest keys")
        dumps_json(extra)  # not JSON serialisable: fail before anything is written
        manifest_path = self.root / MANIFEST
        # A stale manifest would claim a finished sequence while the metadata is being rewritten.
        manifest_path.unlink(missing_ok=True)

        rgb_files = [rgb_name(i) for i in range(n)]
        depth_files = [depth_name(i) for i in range(n)]
        write_rgb_list(self.root / "rgb.txt", t, rgb_files)
        write_depth_list(self.root / "depth.txt", t, depth_files)
        write_groundtruth(self.root / "groundtruth.txt", t, T)
        write_associations(self.root / "associations.txt", t, rgb_files, t, depth_files)
        atomic_write_text(self.root / "camera.json",
                          dumps_json(camera_dict(self.intrinsics, self.depth_scale, self.camera_extra)))
        ply_file = aabb_scale = None
        if point_cloud is not None:
            ply_file = write_ply(self.root / POINT_CLOUD_FILE, point_cloud[0], point_cloud[1]).name
            aabb_scale = ngp_aabb_scale(np.concatenate([point_cloud[0], T[:, :3, 3]]))
        transforms = transforms_dict(self.intrinsics, T, rgb_files, depth_files, self.depth_scale,
                                     ply_file=ply_file, aabb_scale=aabb_scale)
        atomic_write_text(self.root / "transforms.json", dumps_json(transforms))
        if scene_text is None and scene_file is not None and Path(scene_file).is_file():
            scene_text = Path(scene_file).read_text(encoding="utf-8")
        if scene_text is not None:
            atomic_write_text(self.root / "scene.yaml", scene_text)

        manifest: dict[str, Any] = {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "frames": n,
            "depth_scale": self.depth_scale,
            "seed": None if seed is None else int(seed),
            "scene_file": None if scene_file is None else str(Path(scene_file).resolve()),
            "versions": package_versions(),
            **extra,
        }
        manifest["files"] = checksum_files(self.root)
        return atomic_write_text(manifest_path, dumps_json(manifest))


# --------------------------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------------------------
@dataclass
class Sequence:
    """An RGB-D sequence on disk (camloop's or TUM's), frames loaded on demand.

    Attributes
    ----------
    root : Path
        Absolute sequence folder.
    intrinsics : Intrinsics
    depth_scale : float
        Raw depth-PNG units per metre.
    timestamps : (N,) float64
        Seconds, of the depth frames.
    T_world_cam : (N, 4, 4) float64
        Camera-to-world pose of each frame (OpenCV axes).
    rgb_paths, depth_paths : list of N Path
        Absolute frame files.
    scene_file : Path or None
        The source scene recorded in manifest.json, if any.
    manifest : dict or None
        manifest.json, if present.
    camera : dict or None
        camera.json, if present.
    depth_gt_paths : list of N Path
        Ground-truth depth of the colour camera (camera.json ``depth_gt_dir``); empty without.
    depth_raw_paths : list of N Path
        The depth sensor's own images (``depth_sensor.depth_raw_dir``); empty without.
    depth_rig : DepthRig or None
        camera.json ``depth_sensor``: the colour camera (``intrinsics``), the depth sensor's camera
        and ``T_color_depth``; the depth camera's world pose is ``depth_rig.T_world_depth(T_world_cam)``.
    """

    root: Path
    intrinsics: Intrinsics
    depth_scale: float
    timestamps: np.ndarray
    T_world_cam: np.ndarray
    rgb_paths: list[Path]
    depth_paths: list[Path]
    scene_file: Path | None = None
    manifest: dict | None = None
    camera: dict | None = None
    depth_gt_paths: list[Path] = field(default_factory=list)
    depth_raw_paths: list[Path] = field(default_factory=list)
    depth_rig: DepthRig | None = None

    def __len__(self) -> int:
        return len(self.depth_paths)

    def _index(self, i: int) -> int:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            raise ValueError(f"i: frame index must be an integer, got {i!r}")
        if not 0 <= i < len(self):
            raise IndexError(f"i: frame index out of range for {len(self)} frames, got {i}")
        return int(i)

    def load_depth(self, i: int) -> np.ndarray:
        """Depth of frame ``i``: (H, W) float32, z in metres, 0 = no surface."""
        return _load_depth(self.depth_paths[self._index(i)], self.intrinsics, self.depth_scale)

    def load_rgb(self, i: int) -> np.ndarray:
        """Colour of frame ``i``: (H, W, 3) uint8 RGB."""
        return _load_rgb(self.rgb_paths[self._index(i)], self.intrinsics)

    def load_depth_gt(self, i: int) -> np.ndarray:
        """Ground-truth depth of frame ``i`` (colour camera): (H, W) float32 metres."""
        if not self.depth_gt_paths:
            raise CamloopError("has no ground-truth depth (camera.json has no depth_gt_dir)", file=str(self.root))
        return _load_depth(self.depth_gt_paths[self._index(i)], self.intrinsics, self.depth_scale)

    def load_depth_raw(self, i: int) -> np.ndarray:
        """The depth sensor's image of frame ``i``: (H_d, W_d) float32 metres."""
        if not self.depth_raw_paths or self.depth_rig is None:
            raise CamloopError("has no depth-sensor images (camera.json has no depth_sensor)", file=str(self.root))
        return _load_depth(self.depth_raw_paths[self._index(i)], self.depth_rig.depth, self.depth_scale)


def read_sequence(
    seq_dir: str | os.PathLike,
    intrinsics: Intrinsics | None = None,
    depth_scale: float | None = None,
    max_difference: float = MAX_DIFFERENCE,
) -> Sequence:
    """Open a sequence folder (camloop's layout, or a TUM RGB-D folder) and check it.

    Parameters
    ----------
    seq_dir : str or PathLike
    intrinsics : Intrinsics or None
        Overrides camera.json; required when the folder has none (TUM's own folders).
    depth_scale : float or None
        Overrides camera.json's ``depth_scale``; default 5000 (TUM) when there is no camera.json.
    max_difference : float
        Seconds; frame pairs (rgb.txt / depth.txt, when there is no associations.txt) and
        ground-truth poses further apart than this are not associated (TUM's associate.py).

    Returns
    -------
    Sequence
        Frames in order. A camloop sequence (manifest.json of format camloop-rgbd-sequence) has
        exactly one pose per frame at the frame's timestamp; in another folder (TUM's) each depth
        frame gets the ground-truth pose nearest in time, and frames with no pose within
        ``max_difference`` are dropped, as TUM's evaluation tools do.

    Raises
    ------
    CamloopError
        One line naming the file and the value: not a sequence folder (which required file is
        missing), no intrinsics, a missing frame file, a corrupt or truncated PNG (every frame is
        checked, :func:`~pipeline.formats.io.png_problem`), a depth PNG that is not 16-bit single
        channel, an image whose size differs from the intrinsics, a non-unit quaternion, timestamps
        that do not increase strictly; for a camloop sequence also a missing or extra pose, a file
        whose sha256 differs from the manifest, a file it does not list, a wrong frame count.
    """
    given = Path(seq_dir)
    if not given.is_dir():
        raise CamloopError("not a sequence folder (no such folder)", file=str(given))
    root = given.resolve()
    gt_path = root / "groundtruth.txt"
    if not gt_path.is_file():
        raise CamloopError("not a sequence folder: missing groundtruth.txt", file=str(root))
    assoc = read_associations(root, max_difference=max_difference)
    camera, intrinsics, depth_scale, size_source = _load_camera(root, intrinsics, depth_scale)

    manifest = read_json_object(root / MANIFEST) if (root / MANIFEST).is_file() else None
    strict = _is_camloop_manifest(manifest, root / MANIFEST)

    gt_t, gt_T = read_groundtruth(gt_path)
    depth_t = np.asarray(assoc.depth_timestamps, dtype=np.float64)
    if strict:
        keep, T = np.arange(depth_t.size), _pose_per_frame(gt_path, gt_t, gt_T, depth_t, assoc.depth_files)
    elif gt_t.shape == depth_t.shape and np.all(np.abs(gt_t - depth_t) <= 1e-6):
        keep = np.arange(depth_t.size)  # camloop's own layout: one pose per frame, same times
        T = gt_T
    else:
        nearest, diff = nearest_timestamps(depth_t, gt_t)
        keep = np.flatnonzero(diff < max_difference)
        if keep.size == 0:
            raise CamloopError(f"no pose within {max_difference} s of any depth frame", file=str(gt_path))
        T = gt_T[nearest[keep]]

    rgb_paths = [root / assoc.rgb_files[k] for k in keep]
    depth_paths = [root / assoc.depth_files[k] for k in keep]
    listed_in = "associations.txt" if (root / "associations.txt").is_file() else "rgb.txt / depth.txt"
    size = (intrinsics.width, intrinsics.height)
    digests: dict[Path, str | None] = {}
    for kind, paths in (("rgb", rgb_paths), ("depth", depth_paths)):
        for path in paths:
            digests[path] = check_frame_file(path, kind, size, size_source, listed_in, strict)

    scene_file = manifest.get("scene_file") if manifest else None
    extra = _sensor_fields(camera, root / "camera.json", root, depth_paths, intrinsics)
    for path in extra.get("depth_gt_paths", []):
        digests[path] = check_frame_file(path, "depth", size, "camera.json", "camera.json depth_gt_dir", strict)
    if "depth_raw_paths" in extra:
        raw = extra["depth_rig"].depth
        for path in extra["depth_raw_paths"]:
            digests[path] = check_frame_file(path, "depth", (raw.width, raw.height), "camera.json depth_sensor",
                                         "camera.json depth_sensor", strict)
    if strict:
        text_files = [gt_path] + [root / n for n in ("associations.txt", "camera.json") if (root / n).is_file()]
        check_against_manifest(root, manifest, len(depth_paths), text_files, digests)
    return Sequence(
        root=root,
        intrinsics=intrinsics,
        depth_scale=depth_scale,
        timestamps=depth_t[keep],
        T_world_cam=T,
        rgb_paths=rgb_paths,
        depth_paths=depth_paths,
        scene_file=Path(scene_file) if isinstance(scene_file, str) else None,
        manifest=manifest,
        camera=camera,
        **extra,
    )


def _is_camloop_manifest(manifest: dict | None, path: Path) -> bool:
    """True for a camloop sequence's manifest (its files are then read strictly against it); another
    program's manifest.json (a web app's) is not ours to judge."""
    if manifest is None or manifest.get("format") != FORMAT_NAME:
        return False
    if manifest.get("format_version") != FORMAT_VERSION:
        version = str(manifest.get("format_version"))[:80]
        raise CamloopError(f"this camloop reads version {FORMAT_VERSION}, got {version!r}", file=str(path),
                           field="format_version")
    return True


def _pose_per_frame(gt_path: Path, gt_t: np.ndarray, gt_T: np.ndarray, frame_t: np.ndarray,
                    frame_files: list[str]) -> np.ndarray:
    """camloop's layout: exactly one pose per frame, at the frame's timestamp (the same 6 decimals).
    Returns (N, 4, 4) T_world_cam; a missing or extra pose is refused, never skipped."""
    nearest, diff = nearest_timestamps(frame_t, gt_t)
    missing = np.flatnonzero(diff > 1e-6)
    if missing.size:
        k = int(missing[0])
        raise CamloopError(f"no pose for {missing.size} of {frame_t.size} frames (the first: {frame_files[k]} at "
                           f"t = {frame_t[k]:.6f}); a camloop sequence has one pose per frame", file=str(gt_path))
    if gt_t.size != frame_t.size:
        raise CamloopError(f"has {gt_t.size} poses for {frame_t.size} frames; a camloop sequence has one pose "
                           "per frame", file=str(gt_path))
    return gt_T[nearest]


def _load_camera(root: Path, intrinsics: Intrinsics | None,
                 depth_scale: float | None) -> tuple[dict | None, Intrinsics, float, str]:
    """camera.json (None without), the intrinsics and depth_scale (the given ones win) and where the
    image size comes from (for error messages)."""
    camera_path = root / "camera.json"
    camera = read_json_object(camera_path) if camera_path.is_file() else None
    size_source = "camera.json"
    if intrinsics is not None:
        if not isinstance(intrinsics, Intrinsics):
            raise ValueError(f"intrinsics: must be an Intrinsics, got {type(intrinsics).__name__}")
        size_source = "the given intrinsics"
    elif camera is not None:
        try:
            intrinsics = Intrinsics.from_dict(camera)
        except CamloopError as err:
            raise CamloopError(err.message, file=str(camera_path), field=err.field) from None
    else:
        raise CamloopError("missing; pass the camera intrinsics for a folder without it", file=str(camera_path))
    if depth_scale is not None:
        depth_scale = float(depth_scale)
        if not np.isfinite(depth_scale) or depth_scale <= 0:
            raise ValueError(f"depth_scale: must be a finite number > 0, got {depth_scale}")
    elif camera is not None and "depth_scale" in camera:
        value = camera["depth_scale"]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < float("inf"):
            raise CamloopError(f"must be a number > 0, got {value!r}", file=str(camera_path), field="depth_scale")
        depth_scale = float(value)
    else:
        depth_scale = DEPTH_SCALE  # TUM's factor: their folders say it only in the documentation
    return camera, intrinsics, depth_scale, size_source


def _sensor_fields(camera: dict | None, camera_path: Path, root: Path, depth_paths: list[Path],
                   color: Intrinsics) -> dict[str, Any]:
    """The depth-sensor entries of camera.json (pipeline.render.rig) as Sequence fields; ``color`` is the
    sequence's camera (the rig's colour camera)."""
    out: dict[str, Any] = {}
    if not camera:
        return out
    names = [p.name for p in depth_paths]
    for key, field_name in (("depth_gt_dir", "depth_gt_paths"),):
        if key in camera:
            folder = camera[key]
            if not isinstance(folder, str) or not folder or "/" in folder or folder.startswith("."):
                raise CamloopError(f"must be a folder name inside the sequence, got {folder!r}",
                                   file=str(camera_path), field=key)
            out[field_name] = [root / folder / n for n in names]
    sensor = camera.get("depth_sensor")
    if sensor is not None:
        if not isinstance(sensor, dict):
            raise CamloopError(f"must be an object, got {sensor!r}", file=str(camera_path), field="depth_sensor")
        try:
            depth = Intrinsics.from_dict(sensor)
        except CamloopError as err:
            raise CamloopError(err.message, file=str(camera_path), field=f"depth_sensor.{err.field}") from None
        T = np.asarray(sensor.get("T_color_depth", np.eye(4)), dtype=np.float64)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise CamloopError("must be a 4x4 matrix", file=str(camera_path), field="depth_sensor.T_color_depth")
        try:
            out["depth_rig"] = DepthRig(color, depth, T)
        except ValueError as err:
            raise CamloopError(str(err).removeprefix("T_color_depth: "), file=str(camera_path),
                               field="depth_sensor.T_color_depth") from None
        folder = sensor.get("depth_raw_dir", DEPTH_RAW_DIR)
        if not isinstance(folder, str) or not folder or "/" in folder or folder.startswith("."):
            raise CamloopError(f"must be a folder name inside the sequence, got {folder!r}",
                               file=str(camera_path), field="depth_sensor.depth_raw_dir")
        out["depth_raw_paths"] = [root / folder / n for n in names]
    return out


def _check_shape(image: np.ndarray, path: Path, intrinsics: Intrinsics) -> None:
    if image.shape[:2] != (intrinsics.height, intrinsics.width):
        raise CamloopError(
            f"image is {image.shape[1]}x{image.shape[0]} but the camera is {intrinsics.width}x{intrinsics.height}",
            file=str(path),
        )


def _load_depth(path: Path, intrinsics: Intrinsics, depth_scale: float) -> np.ndarray:
    depth = read_depth_png(path, depth_scale)
    _check_shape(depth, path, intrinsics)
    return depth


def _load_rgb(path: Path, intrinsics: Intrinsics) -> np.ndarray:
    image = read_png(path)
    if image.dtype != np.uint8:
        raise CamloopError(f"colour PNG must be 8-bit, got {8 * image.dtype.itemsize}-bit", file=str(path))
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    elif image.shape[2] == 4:
        image = np.ascontiguousarray(image[:, :, :3])
    elif image.shape[2] != 3:
        raise CamloopError(f"colour PNG must be grey, RGB or RGBA, got {image.shape[2]} channels", file=str(path))
    _check_shape(image, path, intrinsics)
    return image
