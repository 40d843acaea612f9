"""Motion blur: colour as the mean of sub-frames over the exposure, at poses of the continuous trajectory.

``camera.exposure: E`` (seconds, the shutter centred on the frame time t) and ``exposure_samples: S``
(:class:`pipeline.scene.schema_capture.CaptureSpec`): sub-frame k of S is at the instant
``t + E ((k + 0.5) / S - 0.5)`` (evenly spaced, midpoint rule), its pose from :func:`poses_at`, and the
frame's colour is the mean of the S sharp colour renders' 8-bit values, rounded half to even. Depth,
normals and flow stay those of the frame's own instant (camera.json ``exposure`` says so). E = 0
renders exactly as without the key. docs/CONVENTIONS.md "Stereo, motion blur and rolling shutter".

The continuous trajectory (:func:`poses_at`) runs through every frame pose: rotation by slerp between
consecutive frames, position on the centripetal Catmull-Rom curve through the frame positions (the
spline the keyframe paths use); before the first and after the last frame the end segment is
extended (slerp and a line).
"""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pipeline.geometry.quaternions import slerp
from pipeline.geometry.rotations import matrix_from_quaternion, quaternion_from_matrix
from pipeline.geometry.transforms import transform_from
from pipeline.scene.schema_capture import CaptureSpec
from pipeline.scene.trajectory import catmull_rom

__all__ = ["poses_at", "exposure_instants", "subframe_poses", "mean_color", "exposure_block"]


def _aligned(quats: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, 4) with consecutive dots >= 0 (short arcs)."""
    out = quats.copy()
    for k in range(1, len(out)):
        if np.dot(out[k - 1], out[k]) < 0:
            out[k] = -out[k]
    return out


def poses_at(T_world_cam: NDArray[np.float64], timestamps: NDArray[np.float64],
             times: NDArray[np.float64]) -> NDArray[np.float64]:
    """(M, 4, 4) poses of the continuous trajectory through (N, 4, 4) frame poses at (N,) timestamps, at (M,) times.

    Exact at the frame times (the frame poses themselves); see the module docstring.
    """
    T = np.asarray(T_world_cam, dtype=np.float64)
    ts = np.asarray(timestamps, dtype=np.float64)
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    n = len(T)
    if n == 1:
        return np.repeat(T, len(times), axis=0)
    # Fractional frame index, extended linearly beyond the ends.
    f = np.interp(times, ts, np.arange(n, dtype=np.float64))
    f = np.where(times < ts[0], (times - ts[0]) / (ts[1] - ts[0]), f)
    f = np.where(times > ts[-1], n - 1 + (times - ts[-1]) / (ts[-1] - ts[-2]), f)
    seg = np.clip(np.floor(f).astype(np.intp), 0, n - 2)
    u = f - seg
    quats = _aligned(np.asarray(quaternion_from_matrix(T[:, :3, :3]), dtype=np.float64).reshape(n, 4))
    q = np.asarray(slerp(quats[seg], quats[seg + 1], u), dtype=np.float64).reshape(-1, 4)
    positions = T[:, :3, 3]
    inside = (f >= 0) & (f <= n - 1)
    centres = positions[seg] + u[:, None] * (positions[seg + 1] - positions[seg])
    if inside.any():
        centres[inside] = catmull_rom(positions, f[inside], 0.5)
    out = np.asarray(transform_from(matrix_from_quaternion(q), centres), dtype=np.float64).reshape(-1, 4, 4)
    # At a frame time (to rounding of the timestamps), the frame pose itself.
    nearest = np.rint(f)
    on_frame = inside & (np.abs(f - nearest) < 1e-9)
    out[on_frame] = T[nearest[on_frame].astype(np.intp)]
    return out


def exposure_instants(t: float, exposure: float, samples: int) -> NDArray[np.float64]:
    """(S,) sub-frame instants ``t + E ((k + 0.5) / S - 0.5)``, k = 0 .. S - 1."""
    k = np.arange(int(samples), dtype=np.float64)
    return float(t) + float(exposure) * ((k + 0.5) / samples - 0.5)


def subframe_poses(T_world_cam: NDArray[np.float64], timestamps: NDArray[np.float64],
                   capture: CaptureSpec) -> NDArray[np.float64] | None:
    """(N, S, 4, 4) sub-frame poses of every frame, None when the frames are sharp."""
    if not capture.blurred:
        return None
    ts = np.asarray(timestamps, dtype=np.float64)
    times = np.concatenate([exposure_instants(t, capture.exposure, capture.exposure_samples) for t in ts])
    return poses_at(T_world_cam, ts, times).reshape(len(ts), capture.exposure_samples, 4, 4)


def mean_color(colors: list[NDArray[np.uint8]]) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 mean of S (H, W, 3) uint8 images, rounded half to even."""
    total = np.zeros(colors[0].shape, dtype=np.float64)
    for c in colors:
        total += c
    return np.rint(total / len(colors)).astype(np.uint8)


def blurred_color(renderer, poses: NDArray[np.float64], frame: int) -> NDArray[np.uint8]:
    """The mean colour of sharp renders at (S, 4, 4) ``poses`` (a :class:`pipeline.render.renderer.Renderer`)."""
    return mean_color([renderer.render(T, frame=frame).color for T in poses])


def exposure_block(capture: CaptureSpec) -> dict | None:
    """camera.json ``exposure`` (None for sharp frames): the shutter, the instants, what is blurred."""
    if not capture.blurred:
        return None
    return {"exposure_s": capture.exposure, "samples": capture.exposure_samples, "shutter": "centred",
            "instants": "t + exposure * ((k + 0.5) / samples - 0.5)",
            "color": "mean_of_subframes_uint8_round_half_even",
            "depth": "frame_instant", "channels": "frame_instant", "disparity": "frame_instant",
            "poses": "slerp_rotation_centripetal_catmull_rom_position_through_frame_poses"}
