"""Camera pose samplers: slerped keyframe paths, orbits, random views on a shell, random SO(3).

Every sampler returns camera poses ``T_world_cam`` (camera-to-world, OpenCV camera axes: +X right,
+Y down, +Z forward) as an ``(N, 4, 4)`` float64 array; :func:`trajectory_from_spec` turns the
scene file's ``trajectory:`` section into a :class:`Trajectory` (poses plus timestamps
``t = t0 + i / fps``). World is +Z up, quaternions are Hamilton ``(w, x, y, z)``
(docs/CONVENTIONS.md).

Keyframe paths
    Frame ``i`` of ``N`` sits at the global parameter ``s_i = (K - 1) i / (N - 1)`` over ``K``
    keyframes (keyframe ``k`` at ``s = k``: keyframe times are uniform in keyframe index), or, with
    ``constant_speed``, at the parameter where the position path has covered the fraction
    ``i / (N - 1)`` of its arc length. Between keyframes ``k`` and ``k + 1`` the rotation is the Slerp
    of the two keyframe quaternions at the local parameter ``u = s - k`` (short arc: keyframe signs
    are made consistent first), and the position follows a straight line or a Catmull-Rom spline.
    The first and last frames sit on the first and last keyframes.

Random samplers draw from ``numpy.random.default_rng(seed)``: the same seed gives the same poses.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from numbers import Integral, Real
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pipeline.checks import format_literal
from pipeline.geometry.camera import look_at as _look_at
from pipeline.geometry.camera import look_at_degeneracy
from pipeline.geometry.quaternions import canonical_quaternion, slerp
from pipeline.geometry.rotations import matrix_from_quaternion, quaternion_from_matrix
from pipeline.geometry.transforms import transform_from
from pipeline.scene.specs import (
    KeyframesTrajectory,
    OrbitTrajectory,
    RandomRotationTrajectory,
    SphereTrajectory,
    TrajectorySpec,
)

__all__ = [
    "Trajectory",
    "PATHS",
    "keyframe_trajectory",
    "catmull_rom",
    "orbit",
    "sphere_views",
    "random_rotations",
    "trajectory_from_spec",
]

PATHS = ("linear", "catmull_rom")

# Knot intervals below this are treated as a keyframe repeated in place (Catmull-Rom stays put).
_TINY_KNOT = 1e-12
# Dense samples per keyframe segment for the numerical arc length of `constant_speed`.
_ARC_SAMPLES_PER_SEGMENT = 512


@dataclass
class Trajectory:
    """Camera poses with their timestamps.

    Attributes
    ----------
    T_world_cam : (N, 4, 4) float64
        Camera-to-world poses, OpenCV camera axes (+X right, +Y down, +Z forward).
    timestamps : (N,) float64
        Seconds; frame ``i`` at ``t0 + i / fps``.
    """

    T_world_cam: np.ndarray
    timestamps: np.ndarray

    def __post_init__(self) -> None:
        self.T_world_cam = np.asarray(self.T_world_cam, dtype=np.float64)
        self.timestamps = np.asarray(self.timestamps, dtype=np.float64)
        if self.T_world_cam.ndim != 3 or self.T_world_cam.shape[1:] != (4, 4):
            raise ValueError(f"T_world_cam: expected shape (N, 4, 4), got {self.T_world_cam.shape}")
        if self.timestamps.shape != (self.T_world_cam.shape[0],):
            raise ValueError(
                f"timestamps: expected shape ({self.T_world_cam.shape[0]},), got {self.timestamps.shape}"
            )

    def __len__(self) -> int:
        return int(self.T_world_cam.shape[0])

    @property
    def positions(self) -> np.ndarray:
        """(N, 3) float64 camera centres in world coordinates (a view of ``T_world_cam``)."""
        return self.T_world_cam[:, :3, 3]


# ----------------------------------------------------------------------------- validation helpers


def _check_frames(frames: Any, name: str = "frames") -> int:
    if isinstance(frames, bool) or not isinstance(frames, Integral) or frames < 1:
        raise ValueError(f"{name}: must be an integer >= 1, got {frames!r}")
    return int(frames)


def _check_vector(value: Any, size: int, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {size} numbers, got {value!r}") from None
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected {size} finite numbers, got {value!r}")
    return arr


def _check_real(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    return float(value)


def _check_up(up: Any, name: str = "up") -> np.ndarray:
    up = _check_vector(up, 3, name)
    norm = np.linalg.norm(up)
    if norm == 0.0:
        raise ValueError(f"{name}: must be non-zero, got {format_literal(up)}")
    return up / norm


def _degenerate_views(eyes: np.ndarray, targets: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Masks of views whose target equals the eye, and of views looking along +-up: camera.look_at's
    own rule, so these checks fire first with a message naming the key.

    eyes, targets : (N, 3); up : (3,) unit.  Returns two (N,) bool arrays.
    """
    return look_at_degeneracy(eyes, targets, up)


def _look_at_many(eyes: np.ndarray, targets: np.ndarray, up: np.ndarray) -> np.ndarray:
    """``camera.look_at`` for (N, 3) eyes and targets -> (N, 4, 4) T_world_cam."""
    return np.asarray(_look_at(eyes, targets, up), dtype=np.float64).reshape(-1, 4, 4)


def _horizontal_basis(up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit e1, e2 with (e1, e2, up) right-handed; for up = +Z they are +X and +Y (azimuth 0 on +X)."""
    seed = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = seed - np.dot(seed, up) * up
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(up, e1)


# ----------------------------------------------------------------------------- keyframe paths


def _knot_intervals(points: np.ndarray, alpha: float) -> np.ndarray:
    """Catmull-Rom knot intervals |p_{j+1} - p_j|^alpha, floored so repeated points stay put."""
    d = np.linalg.norm(np.diff(points, axis=0), axis=-1)
    return np.maximum(d**alpha if alpha > 0 else np.ones_like(d), _TINY_KNOT)


def catmull_rom(positions: np.ndarray, s: np.ndarray, alpha: float = 0.5) -> np.ndarray:
    """Catmull-Rom spline through ``positions`` evaluated at global parameters ``s``.

    Knots follow ``t_{j+1} - t_j = |p_{j+1} - p_j|^alpha`` (alpha 0 uniform, 0.5 centripetal — no
    cusps or self-intersections within a segment —, 1 chordal). Segment ``k`` (``s`` in ``[k, k+1]``,
    local ``u = s - k`` mapped linearly to knot time) is the cubic Hermite curve with the
    non-uniform Catmull-Rom tangents (equal to the Barry-Goldman pyramid's derivative)::

        m_j = (p_j - p_{j-1}) / dt_{j-1} - (p_{j+1} - p_{j-1}) / (dt_{j-1} + dt_j) + (p_{j+1} - p_j) / dt_j

    End tangents use phantom points reflected through the ends (``p_{-1} = 2 p_0 - p_1``), which
    makes the end tangent the chord direction. The curve passes through every keyframe and is C1
    in knot time; in ``s`` it is C1 for alpha = 0 and G1 (continuous direction, the speed may change
    at a keyframe) otherwise.

    Parameters
    ----------
    positions : (K, 3) float64, K >= 1
        Keyframe positions.
    s : (M,) float64
        Global parameters in ``[0, K - 1]`` (clipped).
    alpha : float
        Knot exponent in ``[0, 1]``.

    Returns
    -------
    (M, 3) float64
        Points on the curve; ``s = k`` returns ``positions[k]`` exactly.
    """
    positions = np.asarray(positions, dtype=np.float64)
    s = np.asarray(s, dtype=np.float64).reshape(-1)
    k_count = positions.shape[0]
    if k_count == 1:
        return np.repeat(positions, s.shape[0], axis=0)
    ext = np.concatenate(
        [2 * positions[:1] - positions[1:2], positions, 2 * positions[-1:] - positions[-2:-1]]
    )
    dt = _knot_intervals(ext, alpha)  # (K + 1,): dt[j] between ext[j] and ext[j + 1]
    p_prev, p, p_next = ext[:-2], ext[1:-1], ext[2:]
    dt_in, dt_out = dt[:-1, None], dt[1:, None]
    tangents = (p - p_prev) / dt_in - (p_next - p_prev) / (dt_in + dt_out) + (p_next - p) / dt_out  # (K, 3)
    seg, u = _segments(s, k_count)
    delta = dt[1:-1][seg, None]  # knot interval of each point's segment
    u = u[:, None]
    u2, u3 = u * u, u * u * u
    h00, h10, h01, h11 = 2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u, -2 * u3 + 3 * u2, u3 - u2
    return (
        h00 * positions[seg]
        + h10 * delta * tangents[seg]
        + h01 * positions[seg + 1]
        + h11 * delta * tangents[seg + 1]
    )


def _linear(positions: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Piecewise-linear path; (1 - u) p_k + u p_{k+1} is exact at both ends of a segment."""
    if positions.shape[0] == 1:
        return np.repeat(positions, s.shape[0], axis=0)
    seg, u = _segments(s, positions.shape[0])
    u = u[:, None]
    return (1.0 - u) * positions[seg] + u * positions[seg + 1]


def _segments(s: np.ndarray, k_count: int) -> tuple[np.ndarray, np.ndarray]:
    """Segment index k in [0, K-2] and local parameter u in [0, 1] of each global parameter s."""
    s = np.clip(s, 0.0, k_count - 1)
    seg = np.minimum(np.floor(s).astype(np.intp), k_count - 2)
    return seg, s - seg


def _aligned_quaternions(quats: np.ndarray) -> np.ndarray:
    """Flip signs so consecutive keyframe quaternions have dot >= 0 (Slerp then takes the short arc)."""
    dots = np.einsum("ij,ij->i", quats[:-1], quats[1:])
    flips = np.cumprod(np.where(dots < 0.0, -1.0, 1.0))
    return np.concatenate([quats[:1], quats[1:] * flips[:, None]])


def _frame_parameters(
    frames: int, k_count: int, curve: Callable[[np.ndarray], np.ndarray], constant_speed: bool
) -> np.ndarray:
    """Global parameter s (frames,) of every frame: uniform in keyframe index, or by arc length."""
    if frames == 1 or k_count == 1:
        return np.zeros(frames)
    s = np.linspace(0.0, k_count - 1, frames)
    if not constant_speed:
        return s
    # Re-parameterise by arc length numerically: dense chord lengths, then invert with np.interp.
    s_dense = np.linspace(0.0, k_count - 1, (k_count - 1) * _ARC_SAMPLES_PER_SEGMENT + 1)
    steps = np.linalg.norm(np.diff(curve(s_dense), axis=0), axis=-1)
    arc = np.concatenate([[0.0], np.cumsum(steps)])
    if arc[-1] == 0.0:  # the camera never moves: nothing to re-time
        return s
    s = np.interp(arc[-1] * np.linspace(0.0, 1.0, frames), arc, s_dense)
    s[0], s[-1] = 0.0, k_count - 1.0
    return s


def _still_turning_segment(positions: np.ndarray, quats: np.ndarray) -> int | None:
    """First segment whose ends share a position but not a rotation (constant speed cannot time it)."""
    if positions.shape[0] < 2:
        return None
    lengths = np.linalg.norm(np.diff(positions, axis=0), axis=-1)
    scale = max(float(np.max(np.abs(positions))), 1.0)
    dots = np.abs(np.einsum("ij,ij->i", quats[:-1], quats[1:]))
    bad = np.flatnonzero((lengths <= 1e-12 * scale) & (dots < 1.0 - 1e-12))
    # Only matters when the path moves at all (a fully still path is timed uniformly).
    if bad.size == 0 or np.all(lengths <= 1e-12 * scale):
        return None
    return int(bad[0])


def _check_unit_quaternions(rotations: Any, name: str) -> np.ndarray:
    quats = np.asarray(rotations, dtype=np.float64)
    if quats.ndim != 2 or quats.shape[1] != 4 or not np.all(np.isfinite(quats)):
        raise ValueError(f"{name}: expected (K, 4) finite wxyz quaternions, got shape {quats.shape}")
    norms = np.linalg.norm(quats, axis=-1)
    if np.any(norms < 1e-12):
        k = int(np.argmax(norms < 1e-12))
        raise ValueError(f"{name}[{k}]: quaternion has zero norm, got {format_literal(quats[k])}")
    return quats / norms[:, None]


def keyframe_trajectory(
    positions: np.ndarray,
    rotations: np.ndarray,
    frames: int,
    path: str = "linear",
    constant_speed: bool = False,
    alpha: float = 0.5,
) -> np.ndarray:
    """Camera poses through keyframes: Slerp for rotation, a line or Catmull-Rom for position.

    Frame ``i`` sits at the global parameter ``s_i = (K - 1) i / (N - 1)`` (keyframe times uniform in
    keyframe index) or, with ``constant_speed``, where the position path has covered the fraction
    ``i / (N - 1)`` of its arc length (equal distances between consecutive frames; the arc length is
    integrated numerically on 512 chords per segment and inverted with ``np.interp``). In segment
    ``k`` the rotation is ``slerp(q_k, q_{k+1}, s - k)``, after flipping keyframe signs so that
    consecutive quaternions have a non-negative dot product (short arc, no flips even if a keyframe
    is given as ``-q``). With ``constant_speed`` the rotation stays tied to the position: it turns
    faster where the keyframes are close together.

    Parameters
    ----------
    positions : (K, 3) float64
        Keyframe camera centres in world coordinates, K >= 1 (K = 1: a still camera).
    rotations : (K, 4) float64
        Keyframe orientations ``R_world_cam`` as Hamilton quaternions (w, x, y, z); normalised here.
    frames : int
        Number of frames N >= 1. N = 1 gives the first keyframe.
    path : {"linear", "catmull_rom"}
        Position interpolation between keyframes (see :func:`catmull_rom`).
    constant_speed : bool
        Re-time the frames by arc length of the position path.
    alpha : float
        Catmull-Rom knot exponent in [0, 1]: 0.5 centripetal (default), 0 uniform, 1 chordal.

    Returns
    -------
    (N, 4, 4) float64
        ``T_world_cam`` per frame. Frame 0 and frame N-1 have exactly the first and last keyframe
        positions; their rotations equal ``matrix_from_quaternion`` of those keyframes.

    Raises
    ------
    ValueError
        On bad shapes, a zero quaternion, N < 1, an unknown path, alpha outside [0, 1], or, with
        ``constant_speed``, a segment that turns the camera without moving it (arc length cannot
        give it any frames).
    """
    positions = np.asarray(positions, dtype=np.float64)
    shape_ok = positions.ndim == 2 and positions.shape[1:] == (3,) and len(positions) >= 1
    if not shape_ok or not np.isfinite(positions).all():
        raise ValueError(f"positions: expected (K, 3) finite floats with K >= 1, got shape {positions.shape}")
    quats = _check_unit_quaternions(rotations, "rotations")
    if quats.shape[0] != positions.shape[0]:
        raise ValueError(
            f"rotations: expected {positions.shape[0]} quaternions (one per position), got {quats.shape[0]}"
        )
    frames = _check_frames(frames)
    if path not in PATHS:
        raise ValueError(f"path: must be one of {', '.join(PATHS)}, got {path!r}")
    alpha = _check_real(alpha, "alpha")
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"alpha: must be in [0, 1], got {alpha!r}")
    if constant_speed and (k := _still_turning_segment(positions, quats)) is not None:
        raise ValueError(
            f"constant_speed: keyframes {k} and {k + 1} share position {format_literal(positions[k])} but differ in "
            "rotation; arc length gives that turn no frames (use constant_speed=False)"
        )

    k_count = positions.shape[0]
    if path == "linear":
        curve = lambda s: _linear(positions, s)  # noqa: E731
    else:
        curve = lambda s: catmull_rom(positions, s, alpha)  # noqa: E731
    s = _frame_parameters(frames, k_count, curve, constant_speed)
    centres = curve(s)
    centres[0] = positions[0]
    if frames > 1:
        centres[-1] = positions[-1]
    return transform_from(matrix_from_quaternion(_slerp_keyframes(quats, s)), centres)


def _slerp_keyframes(quats: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions: Slerp of keyframes k and k+1 at u = s - k, one batched call for all frames."""
    if quats.shape[0] == 1:
        return np.repeat(quats, s.shape[0], axis=0)
    aligned = _aligned_quaternions(quats)
    seg, u = _segments(s, quats.shape[0])
    out = np.asarray(slerp(aligned[seg], aligned[seg + 1], u), dtype=np.float64).reshape(-1, 4)
    # Frames sitting on a keyframe take its quaternion as given.
    on_start, on_end = u == 0.0, u == 1.0
    out[on_start] = aligned[seg[on_start]]
    out[on_end] = aligned[seg[on_end] + 1]
    return out


# ----------------------------------------------------------------------------- orbit


def orbit(spec: OrbitTrajectory, frames: int | None = None, *, up: ArrayLike | None = None,
          endpoint: bool = True) -> np.ndarray:
    """Cameras on the circle of an orbit section, each looking at ``spec.look_at`` (default the centre).

    Frame ``i`` is at azimuth ``theta_i = start + 2 pi turns i / (N - 1)`` (``i / N`` when
    ``endpoint`` is False, for a seamless loop), position
    ``center + radius (cos theta e1 + sin theta e2) + height up`` with ``(e1, e2, up)`` right-handed
    (for up = +Z: e1 = +X, e2 = +Y, angles counter-clockwise seen from above). Angles are computed
    directly, so ``turns = 2`` sweeps 720 degrees and negative turns go clockwise.

    Parameters
    ----------
    spec : OrbitTrajectory
        The validated section (:func:`pipeline.scene.validate_trajectory`, ``type: orbit``):
        ``center`` (the circle's axis is the line through it along up), ``radius`` (> 0, from the
        axis), ``height`` (along up, metres, may be negative), ``turns`` (revolutions, any real),
        ``start_angle_deg`` (azimuth of frame 0), ``look_at`` (target of every camera; None: the
        centre), ``frames``, ``up``.
    frames : int or None
        N >= 1; None: ``spec.frames``.
    up : (3,) float64 or None
        World up (normalised here), also the look_at up vector; None: ``spec.up``.
    endpoint : bool
        Whether the last frame sits at the full angle (True, like ``np.linspace``).

    Returns
    -------
    (N, 4, 4) float64
        ``T_world_cam`` per frame (upright: camera x axis perpendicular to ``up``).

    Raises
    ------
    ValueError
        N < 1, or a camera whose target coincides with it or lies straight along up (known only
        for a frame count).
    """
    center = np.asarray(spec.center, dtype=np.float64)
    frames = spec.frames if frames is None else _check_frames(frames)
    start = math.radians(float(spec.start_angle_deg))
    target = center if spec.look_at is None else np.asarray(spec.look_at, dtype=np.float64)
    up = _check_up(spec.up if up is None else up)
    e1, e2 = _horizontal_basis(up)
    steps = (frames - 1) if endpoint else frames
    theta = start + 2.0 * math.pi * float(spec.turns) * np.arange(frames) / max(steps, 1)
    circle = np.cos(theta)[:, None] * e1 + np.sin(theta)[:, None] * e2
    eyes = center + float(spec.radius) * circle + float(spec.height) * up
    targets = np.broadcast_to(target, eyes.shape)
    coincident, parallel = _degenerate_views(eyes, targets, up)
    if np.any(coincident | parallel):
        i = int(np.argmax(coincident | parallel))
        what = "equals camera position" if coincident[i] else "lies straight along up from camera position"
        raise ValueError(f"look_at: {format_literal(target)} {what} {format_literal(eyes[i])} (frame {i})")
    return _look_at_many(eyes, targets, up)


# ----------------------------------------------------------------------------- random samplers


def _generator(rng: np.random.Generator | int | None) -> np.random.Generator:
    """A Generator passes through; an int seeds ``numpy.random.default_rng``."""
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def sphere_views(spec: SphereTrajectory, rng: np.random.Generator | int | None, frames: int | None = None, *,
                 up: ArrayLike | None = None) -> np.ndarray:
    """Random upright cameras on the spherical shell of a sphere section, each looking at its centre.

    Directions are uniform on the sphere's band between the two elevations (Archimedes' hat-box
    theorem): ``z = sin(elevation)`` uniform in ``[sin(min_el), sin(max_el)]`` along ``up``,
    azimuth uniform in ``[0, 2 pi)``. Radii are, with ``radius_distribution: volume``, uniform in
    *volume* over the shell (``r^3`` uniform in ``[r_min^3, r_max^3]``, so camera centres are uniform
    in the solid shell sector); ``uniform`` makes ``r`` itself uniform in ``[r_min, r_max]``.
    Cameras look at the centre with roll fixed by ``up`` (camera x axis horizontal, image upright).

    Parameters
    ----------
    spec : SphereTrajectory
        The validated section (:func:`pipeline.scene.validate_trajectory`, ``type: sphere``):
        ``center`` (point of interest), ``radius_min``, ``radius_max`` (0 < min <= max),
        ``min_elevation_deg``, ``max_elevation_deg`` (band above the horizontal plane through the
        centre, -90 <= min <= max <= 90), ``radius_distribution`` ("volume" | "uniform"), ``frames``,
        ``up``.
    rng : numpy.random.Generator, int or None
        Source of randomness; an int is a seed for ``numpy.random.default_rng``. One draw of
        ``rng.random((n, 3))`` (z, azimuth, radius) per call.
    frames : int or None
        Number of views n >= 1; None: ``spec.frames``.
    up : (3,) float64 or None
        World up (normalised here); None: ``spec.up``.

    Returns
    -------
    (n, 4, 4) float64
        ``T_world_cam`` per view.
    """
    center = np.asarray(spec.center, dtype=np.float64)
    r_min, r_max = float(spec.radius_min), float(spec.radius_max)
    n = spec.frames if frames is None else _check_frames(frames)
    up = _check_up(spec.up if up is None else up)
    draws = _generator(rng).random((n, 3))
    z_lo = math.sin(math.radians(float(spec.min_elevation_deg)))
    z_hi = math.sin(math.radians(float(spec.max_elevation_deg)))
    z = z_lo + (z_hi - z_lo) * draws[:, 0]
    phi = 2.0 * math.pi * draws[:, 1]
    if spec.radius_distribution == "volume":
        r = np.cbrt(r_min**3 + (r_max**3 - r_min**3) * draws[:, 2])
    else:
        r = r_min + (r_max - r_min) * draws[:, 2]
    e1, e2 = _horizontal_basis(up)
    rho = np.sqrt(np.clip(1.0 - z * z, 0.0, None))[:, None]
    directions = rho * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2) + z[:, None] * up
    eyes = center + r[:, None] * directions
    return _look_at_many(eyes, np.broadcast_to(center, eyes.shape), up)


def random_rotations(n: int, rng: np.random.Generator | int | None) -> np.ndarray:
    """Uniformly random rotations (Haar measure on SO(3)) as canonical unit quaternions.

    Shoemake's method ("Uniform random rotations", Graphics Gems III): with ``u1, u2, u3`` uniform
    in [0, 1), ``q = (sqrt(1-u1) sin 2pi u2, sqrt(1-u1) cos 2pi u2, sqrt(u1) sin 2pi u3,
    sqrt(u1) cos 2pi u3)`` is uniform on the unit 3-sphere, hence its rotation is uniform on SO(3).

    Parameters
    ----------
    n : int
        Number of rotations >= 1.
    rng : numpy.random.Generator, int or None
        Source of randomness (an int seeds ``numpy.random.default_rng``); one ``rng.random((n, 3))``.

    Returns
    -------
    (n, 4) float64
        Hamilton quaternions (w, x, y, z), unit, canonical w >= 0.
    """
    n = _check_frames(n, "n")
    u1, u2, u3 = _generator(rng).random((n, 3)).T
    a, b = np.sqrt(1.0 - u1), np.sqrt(u1)
    w, x = b * np.cos(2 * np.pi * u3), a * np.sin(2 * np.pi * u2)
    y, z = a * np.cos(2 * np.pi * u2), b * np.sin(2 * np.pi * u3)
    return np.asarray(canonical_quaternion(np.stack([w, x, y, z], axis=-1)), dtype=np.float64)


# ----------------------------------------------------------------------------- scene file spec


def _keyframe_poses(spec: KeyframesTrajectory, frames: int, up: np.ndarray) -> np.ndarray:
    """(frames, 4, 4) T_world_cam through the keyframes; a ``look_at`` keyframe takes the upright
    rotation of :func:`pipeline.geometry.camera.look_at`."""
    positions = np.array([key.position for key in spec.keyframes], dtype=np.float64)
    quats = np.empty((len(positions), 4))
    aimed = [k for k, key in enumerate(spec.keyframes) if key.look_at is not None]
    for k, key in enumerate(spec.keyframes):
        if key.look_at is None:
            q = np.asarray(key.rotation_wxyz, dtype=np.float64)
            quats[k] = q / np.linalg.norm(q)
    if aimed:
        targets = np.array([spec.keyframes[k].look_at for k in aimed], dtype=np.float64)
        R = _look_at_many(positions[aimed], targets, up)[:, :3, :3]
        quats[aimed] = quaternion_from_matrix(R)
    return keyframe_trajectory(positions, quats, frames, spec.path, spec.constant_speed, spec.alpha)


def trajectory_from_spec(
    spec: TrajectorySpec, frames: int | None = None, seed: int = 0, fps: float | None = None
) -> Trajectory:
    """Turn the scene file's ``trajectory:`` section into poses and timestamps.

    Parameters
    ----------
    spec : KeyframesTrajectory, OrbitTrajectory, SphereTrajectory or RandomRotationTrajectory
        The validated section (``Scene.trajectory``, :func:`pipeline.scene.validate_trajectory`),
        every default filled in; used as it is.
    frames : int or None
        Overrides ``spec.frames`` (CLI ``--frames``).
    seed : int
        Seed of ``numpy.random.default_rng`` for the random samplers (sphere, random_rotation).
    fps : float or None
        Overrides ``spec.fps`` (CLI ``--fps``).

    Returns
    -------
    Trajectory
        ``T_world_cam`` (N, 4, 4) and timestamps ``t0 + i / fps``.

    Raises
    ------
    ValueError
        A bad override, or poses the section's values cannot give (they may depend on the frame
        count), naming the key, e.g. ``trajectory.look_at: [1, 0, 0] equals camera position
        [1, 0, 0] (frame 0)`` (the render job prefixes the file name and raises it as a CamloopError).
    """
    if not isinstance(spec, (KeyframesTrajectory, OrbitTrajectory, SphereTrajectory, RandomRotationTrajectory)):
        raise ValueError(f"spec: must be a trajectory spec (pipeline.scene.validate_trajectory), "
                         f"got {type(spec).__name__}")
    n = spec.frames if frames is None else _check_frames(frames)
    rate = spec.fps
    if fps is not None:
        rate = _check_real(fps, "fps")
        if rate <= 0.0:
            raise ValueError(f"fps: must be > 0, got {fps!r}")
    up = np.asarray(spec.up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    try:
        T = _poses(spec, n, seed, up)
    except ValueError as err:
        # The samplers name their arguments like the section's keys: prefix the section.
        raise ValueError(f"trajectory.{err}") from None
    with np.errstate(over="ignore"):   # a rate too small for finite timestamps: the render job names it
        timestamps = spec.t0 + np.arange(n) / rate
    return Trajectory(T_world_cam=T, timestamps=timestamps)


def _poses(spec: TrajectorySpec, n: int, seed: int, up: np.ndarray) -> np.ndarray:
    """(n, 4, 4) T_world_cam of a validated section (``up`` unit)."""
    if isinstance(spec, KeyframesTrajectory):
        return _keyframe_poses(spec, n, up)
    if isinstance(spec, OrbitTrajectory):
        return orbit(spec, n, up=up)
    if isinstance(spec, SphereTrajectory):
        return sphere_views(spec, np.random.default_rng(seed), n, up=up)
    R = matrix_from_quaternion(random_rotations(n, np.random.default_rng(seed)))
    return transform_from(R, np.broadcast_to(np.asarray(spec.position, dtype=np.float64), (n, 3)))
