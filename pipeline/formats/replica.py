"""A sequence as a Replica-style folder, the layout NICE-SLAM and SplaTAM read (docs/CONVENTIONS.md).

Layout (``camloop export SEQ --format replica --out DIR``)::

    results/frame000000.jpg   colour, JPEG (quality :data:`JPEG_QUALITY`, 4:4:4 chroma)
    results/depth000000.png   uint16 depth, raw = metres * 6553.5 (0 = no measurement)
    traj.txt                  one line per frame: T_world_cam (OpenCV axes) as 16 numbers, row-major
    nice_slam.yaml            NICE-SLAM config: inherits configs/Replica/replica.yaml, own cam + bound
    splatam.yaml              SplaTAM dataset config (its configs/data/replica.yaml layout)
    export.json               what was exported, from where, with which settings (written first)

The depth conversion is exact integer arithmetic on the stored PNG values, nothing resampled: a raw
value ``r`` of a sequence with integer ``depth_scale`` s (camloop: 5000) becomes
``(r * 13107 + s) // (2 s)`` = round-half-up(r * 6553.5 / s); for s = 5000 that is
``(r * 13107 + 5000) // 10000``. The exported depth differs from the stored one by at most
0.5 / 6553.5 m (0.0763 mm), from the true depth by at most that plus the sequence's own
0.5 / s (0.1 mm). Depths beyond 65535 / 6553.5 = 10 m do not fit and become 0.
"""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from pipeline.errors import CamloopError
from pipeline.formats.io import atomic_write_bytes, atomic_write_text, read_png, write_png
from pipeline.formats.sequence import Sequence, read_sequence
from pipeline.geometry.camera import Intrinsics
from pipeline.progress import progress_bar

REPLICA_DEPTH_SCALE = 6553.5
"""Raw units per metre of Replica's depth PNGs (``png_depth_scale`` in NICE-SLAM's and SplaTAM's configs)."""
JPEG_QUALITY = 95
EXPORT_RECORD = "export.json"
FORMAT_NAME = "camloop-replica-export"
FORMAT_VERSION = 1
BOUND_MARGIN = 0.1
"""Metres added on every side of the observed points for NICE-SLAM's ``mapping.bound``."""


def frame_name(i: int) -> str:
    """``results/frame000000.jpg``."""
    return f"results/frame{int(i):06d}.jpg"


def depth_name(i: int) -> str:
    """``results/depth000000.png``."""
    return f"results/depth{int(i):06d}.png"


def replica_depth(raw: ArrayLike, depth_scale: float) -> tuple[NDArray[np.uint16], int]:
    """Stored depth PNG values -> Replica's, exactly: ``(r * 13107 + s) // (2 s)``, s = depth_scale.

    Parameters
    ----------
    raw : (H, W) uint16
        A sequence's depth PNG values (``raw = round(z * depth_scale)``, 0 = no surface).
    depth_scale : float
        The sequence's raw units per metre; a whole number (camloop and TUM: 5000).

    Returns
    -------
    depth : (H, W) uint16
        round-half-up(raw * 6553.5 / depth_scale); 0 stays 0; values over 65535 (beyond 10 m) are 0.
    dropped : int
        How many pixels were beyond 10 m.
    """
    s = float(depth_scale)
    if not s.is_integer() or s <= 0:
        raise ValueError(f"depth_scale: an exact conversion needs a whole number > 0, got {depth_scale}")
    s = int(s)
    r = np.asarray(raw)
    if r.dtype != np.uint16:
        raise ValueError(f"raw: expected uint16 depth PNG values, got {r.dtype}")
    # 6553.5 / s = 13107 / (2 s), and round-half-up(x) = floor(x + 1/2), all in int64 integers.
    out = (r.astype(np.int64) * 13107 + s) // (2 * s)
    too_far = out > 65535
    out[too_far] = 0
    return out.astype(np.uint16), int(np.count_nonzero(too_far))


def traj_text(T_world_cam: ArrayLike) -> str:
    """traj.txt: one line per pose, the 16 entries of T_world_cam row-major, ``%.18e`` (float64 exact).

    Parameters
    ----------
    T_world_cam : (N, 4, 4) float
        Camera-to-world, OpenCV camera axes (NICE-SLAM flips columns 1 and 2 itself on reading).
    """
    T = np.asarray(T_world_cam, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ValueError(f"T_world_cam: expected shape (N, 4, 4), got {T.shape}")
    rows = (T.reshape(-1, 16) + 0.0)   # + 0.0: no "-0.000e+00"
    return "".join(" ".join(f"{v:.18e}" for v in row) + "\n" for row in rows)


def encode_jpeg(rgb: NDArray[np.uint8], quality: int = JPEG_QUALITY) -> bytes:
    """(H, W, 3) uint8 RGB -> JPEG bytes (OpenCV's libjpeg, baseline, 4:4:4, no metadata)."""
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality), cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
              cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444]
    ok, data = cv2.imencode(".jpg", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR), params)
    if not ok:
        raise CamloopError("OpenCV could not encode a JPEG")
    return data.tobytes()


def observed_bound(seq: Sequence, margin: float = BOUND_MARGIN) -> NDArray[np.float64]:
    """The world box of every observed surface point and camera centre, ``margin`` on each side.

    Returns
    -------
    (3, 2) float64
        ``[[x_min, x_max], [y_min, y_max], [z_min, z_max]]`` metres, rounded outward to 1 cm
        (NICE-SLAM's ``mapping.bound``).
    """
    intr = seq.intrinsics
    v, u = np.mgrid[0:intr.height, 0:intr.width]
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones(u.shape)], axis=-1)
    lo, hi = seq.T_world_cam[:, :3, 3].min(axis=0), seq.T_world_cam[:, :3, 3].max(axis=0)
    for i in range(len(seq)):
        z = seq.load_depth(i).astype(np.float64)
        points_cam = rays[z > 0] * z[z > 0][:, None]
        if points_cam.size:
            T = seq.T_world_cam[i]
            points_world = points_cam @ T[:3, :3].T + T[:3, 3]
            lo, hi = np.minimum(lo, points_world.min(axis=0)), np.maximum(hi, points_world.max(axis=0))
    return np.stack([np.floor((lo - margin) * 100) / 100, np.ceil((hi + margin) * 100) / 100], axis=1)


def _cam_block(intr: Intrinsics) -> dict[str, Any]:
    return {"H": intr.height, "W": intr.width, "fx": float(intr.fx), "fy": float(intr.fy),
            "cx": float(intr.cx), "cy": float(intr.cy), "png_depth_scale": REPLICA_DEPTH_SCALE, "crop_edge": 0}


def nice_slam_config(intr: Intrinsics, bound: NDArray, input_folder: str, name: str) -> dict[str, Any]:
    """NICE-SLAM's config (its src/config.py load_config): Replica's defaults, this camera and box.

    NICE-SLAM's pixel (i, j) ray is ``((i - cx) / fx, -(j - cy) / fy, -1)`` with integer i, j, so
    camloop's cx, cy go in unchanged (pixel centres at integers, like Replica's cx = 599.5 for W = 1200).
    """
    box = (np.asarray(bound, dtype=np.float64) + 0.0).tolist()
    return {
        "inherit_from": "configs/Replica/replica.yaml",
        "dataset": "replica",
        "cam": _cam_block(intr),
        "mapping": {"bound": box, "marching_cubes_bound": [list(row) for row in box]},   # copies: no YAML alias
        "data": {"input_folder": input_folder, "output": f"output/camloop/{name}"},
    }


def splatam_config(intr: Intrinsics) -> dict[str, Any]:
    """SplaTAM's dataset config (the layout of its configs/data/replica.yaml)."""
    cam = _cam_block(intr)
    return {"dataset_name": "replica", "camera_params": {
        "image_height": cam["H"], "image_width": cam["W"], "fx": cam["fx"], "fy": cam["fy"], "cx": cam["cx"],
        "cy": cam["cy"], "png_depth_scale": REPLICA_DEPTH_SCALE, "crop_edge": 0}}


def claim_out_dir(out: Path, overwrite: bool) -> None:
    """Make ``out`` an empty folder for an export, or refuse (CamloopError) before touching anything.

    A non-empty folder is only ever deleted when ``overwrite`` is given and it holds the record of a
    camloop export (:data:`EXPORT_RECORD` naming :data:`FORMAT_NAME`).
    """
    if out.exists() and not out.is_dir():
        raise CamloopError("exists and is not a folder", file=str(out))
    if out.is_dir() and any(out.iterdir()):
        if not overwrite:
            raise CamloopError("is not empty; use --overwrite to replace a previous camloop export", file=str(out))
        try:
            record = json.loads((out / EXPORT_RECORD).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            record = None
        if not isinstance(record, dict) or record.get("format") != FORMAT_NAME:
            raise CamloopError("is not empty and is not a camloop export; refusing to overwrite it", file=str(out))
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)


def _dumps(data: dict) -> str:
    return json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n"


def _check_camera(intr: Intrinsics, seq_dir: Path) -> None:
    if intr.distortion is not None:
        # Both loaders undistort colour only (cv2.undistort) and leave depth as it is.
        raise CamloopError("has lens distortion; Replica-style loaders undistort colour but not depth, "
                           "so the export would misregister them (render a pinhole camera)", file=str(seq_dir))
    if intr.skew != 0.0:
        raise CamloopError("has a skewed camera; Replica-style loaders have no skew", file=str(seq_dir))


def export_replica(seq_dir: str | os.PathLike, out_dir: str | os.PathLike, *, overwrite: bool = False,
                   jpeg_quality: int = JPEG_QUALITY, progress: bool = False) -> dict[str, Any]:
    """Write a sequence as a Replica-style folder (module docstring). Returns the export record.

    Parameters
    ----------
    seq_dir : the sequence folder (read with :func:`pipeline.formats.sequence.read_sequence`).
    out_dir : the export folder; refused when non-empty unless ``overwrite`` and a camloop export.
    jpeg_quality : 1 ... 100.
    progress : show a progress bar on a terminal.

    Raises
    ------
    CamloopError
        Not a sequence, a distorted or skewed camera, a depth scale that is not a whole number, a
        folder that cannot be used; nothing is written then.
    """
    if isinstance(jpeg_quality, bool) or not isinstance(jpeg_quality, int) or not 1 <= jpeg_quality <= 100:
        raise CamloopError(f"must be an integer from 1 to 100, got {jpeg_quality!r}", field="--jpeg-quality")
    seq = read_sequence(seq_dir)
    _check_camera(seq.intrinsics, seq.root)
    if not float(seq.depth_scale).is_integer():
        raise CamloopError(f"depth_scale {seq.depth_scale} is not a whole number; the exact conversion needs one",
                           file=str(seq.root / "camera.json"))
    out = Path(out_dir)
    claim_out_dir(out, overwrite)
    record: dict[str, Any] = {
        "format": FORMAT_NAME, "format_version": FORMAT_VERSION, "source": str(seq.root),
        "frames": len(seq), "png_depth_scale": REPLICA_DEPTH_SCALE, "source_depth_scale": seq.depth_scale,
        "jpeg_quality": jpeg_quality, "depth_dropped_pixels": None,
    }
    atomic_write_text(out / EXPORT_RECORD, _dumps(record))   # first: the folder is a camloop export
    dropped = 0
    bar = progress_bar(len(seq), "export", progress)
    for i in range(len(seq)):
        depth, n = replica_depth(read_png(seq.depth_paths[i]), seq.depth_scale)
        dropped += n
        write_png(out / depth_name(i), depth)
        atomic_write_bytes(out / frame_name(i), encode_jpeg(seq.load_rgb(i), jpeg_quality))
        bar.update(1)
    bar.close()
    atomic_write_text(out / "traj.txt", traj_text(seq.T_world_cam))
    config = nice_slam_config(seq.intrinsics, observed_bound(seq), str(out.resolve()), out.resolve().name)
    atomic_write_text(out / "nice_slam.yaml", yaml.safe_dump(config, sort_keys=False, default_flow_style=None))
    atomic_write_text(out / "splatam.yaml",
                      yaml.safe_dump(splatam_config(seq.intrinsics), sort_keys=False, default_flow_style=None))
    record["depth_dropped_pixels"] = dropped
    atomic_write_text(out / EXPORT_RECORD, _dumps(record))
    return record
