"""SE(3) and Sim(3): build, compose, invert, apply, exp/log (twists), interpolate.

Conventions (docs/CONVENTIONS.md):

- ``T_a_b`` maps points of frame b into frame a: ``p_a = T_a_b p_b``; composing names cancel,
  ``T_a_c = compose(T_a_b, T_b_c)``. ``T_world_cam`` is a camera pose, its inverse the extrinsic.
- 4x4 float64 homogeneous matrices; batches ``(..., 4, 4)`` broadcast like numpy.
  Rigid: ``[[R, t], [0, 1]]``; similarity (Sim(3)): ``[[s R, t], [0, 1]]`` with s > 0.
- Twists are ``ξ = (ρ, φ)``, translation first (Barfoot, *State Estimation for Robotics*):
  ``exp(ξ) = [[exp([φ]x), J(φ) ρ], [0, 1]]`` with J the left Jacobian of SO(3).

Public functions validate their input and raise ``ValueError`` naming the argument (and the index
of the first bad item in a batch) and its value; see ``check_rigid_transform``.
"""
from __future__ import annotations

from functools import reduce

import numpy as np
from numpy.typing import ArrayLike, NDArray

# One wording of errors for every geometry module (pipeline.checks).
from pipeline.checks import as_array as _as_array
from pipeline.checks import first_index as _first_index
from pipeline.checks import format_value as _format_value
from pipeline.checks import label as _label
from pipeline.geometry.quaternions import slerp
from pipeline.geometry.rotations import (
    ORTHONORMALITY_TOLERANCE,
    _rotation_failure,
    check_rotation_matrix,
    matrix_from_quaternion,
    matrix_from_rotvec,
    quaternion_from_matrix,
    rotvec_from_matrix,
    so3_left_jacobian,
    so3_left_jacobian_inverse,
)

__all__ = [
    "check_affine_transform",
    "check_rigid_transform",
    "check_sim3_transform",
    "transform_from",
    "sim3_from",
    "sim3_scale",
    "invert_transform",
    "invert_sim3",
    "compose",
    "transform_points",
    "transform_directions",
    "homogeneous",
    "dehomogenize",
    "se3_exp",
    "se3_log",
    "interpolate_transforms",
]

_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])
_LAST_ROW_TOLERANCE = 1e-12


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------

def check_affine_transform(T: ArrayLike, name: str = "T") -> NDArray[np.float64]:
    """Validate homogeneous affine matrices: shape (..., 4, 4), finite, last row (0, 0, 0, 1).

    Parameters
    ----------
    T : array-like, shape (..., 4, 4)
    name : str
        Argument name used in error messages.

    Returns
    -------
    T : (..., 4, 4) float64
    """
    T = _as_array(T, name, (4, 4))
    bad = np.abs(T[..., 3, :] - _LAST_ROW).max(axis=-1) > _LAST_ROW_TOLERANCE
    if bad.any():
        index = _first_index(bad)
        raise ValueError(
            f"{_label(name, index)}: last row must be [0, 0, 0, 1], "
            f"got {_format_value(T[index])}"
        )
    return T


def check_rigid_transform(T: ArrayLike, name: str = "T", *,
                          tol: float = ORTHONORMALITY_TOLERANCE) -> NDArray[np.float64]:
    """Validate rigid transforms ``[[R, t], [0, 1]]``.

    Parameters
    ----------
    T : array-like, shape (..., 4, 4)
    name : str
        Argument name used in error messages.
    tol : float
        Largest allowed entry of ``|R^T R - I|``.

    Returns
    -------
    T : (..., 4, 4) float64

    Raises
    ------
    ValueError
        Wrong shape, NaN/inf, last row not (0, 0, 0, 1), rotation block not orthonormal or a
        reflection (det < 0); the message names the argument, the index of the first bad
        matrix and its value.
    """
    T = check_affine_transform(T, name)
    failure = _rotation_failure(T[..., :3, :3], tol)
    if failure is not None:
        index, why = failure
        raise ValueError(
            f"{_label(name, index)}: must be a rigid transform (rotation block orthonormal, "
            f"det +1), {why}, got {_format_value(T[index])}"
        )
    return T


def check_sim3_transform(T: ArrayLike, name: str = "T", *,
                         tol: float = ORTHONORMALITY_TOLERANCE) -> NDArray[np.float64]:
    """Validate similarity transforms ``[[s R, t], [0, 1]]`` with s > 0.

    Parameters
    ----------
    T : array-like, shape (..., 4, 4)
    name : str
    tol : float
        Orthonormality tolerance of ``A / s`` (A the 3x3 block, ``s = cbrt(det A)``).

    Returns
    -------
    T : (..., 4, 4) float64
    """
    T = check_affine_transform(T, name)
    A = T[..., :3, :3]
    det = np.linalg.det(A)
    bad = det <= 0
    if bad.any():
        index = _first_index(bad)
        raise ValueError(
            f"{_label(name, index)}: must be a similarity transform [[s R, t], [0, 1]] with "
            f"s > 0, det(T[:3, :3]) = {float(det[index]):.9g}, got {_format_value(T[index])}"
        )
    failure = _rotation_failure(A / np.cbrt(det)[..., None, None], tol)
    if failure is not None:
        index, why = failure
        raise ValueError(
            f"{_label(name, index)}: must be a similarity transform [[s R, t], [0, 1]] "
            f"(T[:3, :3] / s orthonormal), {why}, got {_format_value(T[index])}"
        )
    return T


def _blocks(T: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    return T[..., :3, :3], T[..., :3, 3]


def _assemble(A: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    shape = np.broadcast_shapes(A.shape[:-2], t.shape[:-1])
    T = np.zeros(shape + (4, 4))
    T[..., :3, :3] = A
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


# --------------------------------------------------------------------------------------------
# Build, invert, compose, apply
# --------------------------------------------------------------------------------------------

def transform_from(R: ArrayLike, t: ArrayLike) -> NDArray[np.float64]:
    """Rigid transform ``[[R, t], [0, 1]]``.

    Parameters
    ----------
    R : array-like, shape (..., 3, 3)
        Rotation matrices (validated, see ``pipeline.geometry.rotations.check_rotation_matrix``).
    t : array-like, shape (..., 3)
        Translations; batch shapes broadcast.

    Returns
    -------
    T : (..., 4, 4) float64
    """
    R = check_rotation_matrix(R, "R")
    t = _as_array(t, "t", (3,))
    return _assemble(R, t)


def sim3_from(R: ArrayLike, t: ArrayLike, s: ArrayLike) -> NDArray[np.float64]:
    """Similarity transform ``[[s R, t], [0, 1]]``: ``p_a = s R p_b + t``.

    Parameters
    ----------
    R : array-like, shape (..., 3, 3)
        Rotation matrices.
    t : array-like, shape (..., 3)
        Translations.
    s : array-like, shape (...)
        Scales, > 0. Batch shapes broadcast.

    Returns
    -------
    T : (..., 4, 4) float64
    """
    R = check_rotation_matrix(R, "R")
    t = _as_array(t, "t", (3,))
    s = _as_array(s, "s", ())
    bad = s <= 0
    if bad.any():
        index = _first_index(bad)
        raise ValueError(f"{_label('s', index)}: must be > 0, got {_format_value(s[index])}")
    return _assemble(s[..., None, None] * R, t)


def sim3_scale(T: ArrayLike) -> NDArray[np.float64]:
    """Scale s of similarity transforms ``[[s R, t], [0, 1]]`` (``cbrt(det(s R))``).

    Parameters
    ----------
    T : array-like, shape (..., 4, 4)

    Returns
    -------
    s : (...) float64
    """
    T = check_sim3_transform(T, "T")
    return np.cbrt(np.linalg.det(T[..., :3, :3]))


def invert_transform(T: ArrayLike) -> NDArray[np.float64]:
    """Inverse of rigid transforms by blocks: ``[[R^T, -R^T t], [0, 1]]`` (``T_b_a`` from ``T_a_b``).

    Exact to rounding, unlike a general ``np.linalg.inv``.

    Parameters
    ----------
    T : array-like, shape (..., 4, 4)
        Rigid transforms (validated, see ``check_rigid_transform``).

    Returns
    -------
    T_inv : (..., 4, 4) float64
    """
    T = check_rigid_transform(T, "T")
    R, t = _blocks(T)
    Rt = np.swapaxes(R, -1, -2)
    return _assemble(Rt, -(Rt @ t[..., None])[..., 0])


def invert_sim3(T: ArrayLike) -> NDArray[np.float64]:
    """Inverse of similarity transforms: ``[[R^T / s, -R^T t / s], [0, 1]]``.

    Parameters
    ----------
    T : array-like, shape (..., 4, 4)
        ``[[s R, t], [0, 1]]`` with s > 0.

    Returns
    -------
    T_inv : (..., 4, 4) float64
    """
    T = check_sim3_transform(T, "T")
    A, t = _blocks(T)
    s2 = np.cbrt(np.linalg.det(A)) ** 2
    A_inv = np.swapaxes(A, -1, -2) / s2[..., None, None]  # (s R)^T / s^2 = R^T / s
    return _assemble(A_inv, -(A_inv @ t[..., None])[..., 0])


def compose(*Ts: ArrayLike) -> NDArray[np.float64]:
    """Matrix product left to right: ``compose(T_a_b, T_b_c, T_c_d) = T_a_d``.

    Works for rigid, similarity and affine transforms alike; batches broadcast.

    Parameters
    ----------
    *Ts : array-like, each shape (..., 4, 4)
        At least one; each validated with ``check_affine_transform``.

    Returns
    -------
    T : (..., 4, 4) float64
    """
    if not Ts:
        raise ValueError("Ts: compose needs at least one transform, got none")
    mats = [check_affine_transform(T, f"Ts[{i}]") for i, T in enumerate(Ts)]
    return reduce(np.matmul, mats)


def transform_points(T: ArrayLike, points: ArrayLike) -> NDArray[np.float64]:
    """Apply transforms to points: ``p_a = A p_b + t`` (rigid, similarity or affine T).

    Parameters
    ----------
    T : array-like, shape (..., 4, 4)
        e.g. ``T_world_cam``.
    points : array-like, shape (..., N, 3)
        e.g. ``points_cam``; finite. ``T``'s batch broadcasts against ``points.shape[:-2]``, so
        one T and (N, 3) points give (N, 3), (B, 4, 4) and (N, 3) give (B, N, 3).

    Returns
    -------
    points_a : (..., N, 3) float64
    """
    T = check_affine_transform(T, "T")
    points = _as_array(points, "points", (3,))
    if points.ndim < 2:
        raise ValueError(f"points: must have shape (..., N, 3), got shape {points.shape}")
    A, t = _blocks(T)
    return points @ np.swapaxes(A, -1, -2) + t[..., None, :]


def transform_directions(T: ArrayLike, directions: ArrayLike) -> NDArray[np.float64]:
    """Apply transforms to directions (free vectors, homogeneous w = 0): ``d_a = A d_b``, no translation.

    The textbook's Definition 1.1: a point is ``(x, 1)``, a vector ``(x, 0)``, so ``T (d, 0) = (A d, 0)``
    (docs/CONVENTIONS.md). For a rigid T this is ``R d`` (ray directions, normals of rigid motions);
    a similarity scales them by s.

    Parameters
    ----------
    T : array-like, shape (..., 4, 4)
        Rigid, similarity or affine transforms, e.g. ``T_world_cam``.
    directions : array-like, shape (..., N, 3)
        Broadcast like :func:`transform_points`.

    Returns
    -------
    directions_a : (..., N, 3) float64
    """
    T = check_affine_transform(T, "T")
    directions = _as_array(directions, "directions", (3,))
    if directions.ndim < 2:
        raise ValueError(f"directions: must have shape (..., N, 3), got shape {directions.shape}")
    A, _ = _blocks(T)
    return directions @ np.swapaxes(A, -1, -2)


def homogeneous(points: ArrayLike, w: float = 1.0) -> NDArray[np.float64]:
    """Homogeneous coordinates: ``(x_1, ..., x_d) -> (w x_1, ..., w x_d, w)`` (the textbook's Definition 1.1).

    Parameters
    ----------
    points : array-like, shape (..., N, d)
        Finite points (or vectors).
    w : float
        1 (default) for points; 0 for directions (then the first d coordinates are the vector
        itself, not multiplied by 0); any other non-zero w scales the whole row (the same point).

    Returns
    -------
    points_h : (..., N, d + 1) float64
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim < 2 or points.shape[-1] < 1:
        raise ValueError(f"points: must have shape (..., N, d), got shape {points.shape}")
    points = _as_array(points, "points", points.shape[-1:])
    w = float(w)
    if not np.isfinite(w):
        raise ValueError(f"w: must be finite, got {w}")
    head = points if w in (0.0, 1.0) else points * w
    return np.concatenate([head, np.full(points.shape[:-1] + (1,), w)], axis=-1)


def dehomogenize(points_h: ArrayLike) -> NDArray[np.float64]:
    """Inhomogeneous points: ``(x_1, ..., x_d, w) -> (x_1 / w, ..., x_d / w)`` (Definition 1.1).

    Parameters
    ----------
    points_h : array-like, shape (..., N, d + 1)
        Homogeneous points, w != 0 (a row with w = 0 is a direction: it has no point).

    Returns
    -------
    points : (..., N, d) float64

    Raises
    ------
    ValueError
        A row with w = 0, naming its index.
    """
    points_h = np.asarray(points_h, dtype=np.float64)
    if points_h.ndim < 2 or points_h.shape[-1] < 2:
        raise ValueError(f"points_h: must have shape (..., N, d + 1) with d >= 1, got shape {points_h.shape}")
    points_h = _as_array(points_h, "points_h", points_h.shape[-1:])
    w = points_h[..., -1:]
    at_infinity = w[..., 0] == 0.0
    if at_infinity.any():
        index = _first_index(at_infinity)
        raise ValueError(f"{_label('points_h', index)}: w = 0 is a direction, not a point, "
                         f"got {_format_value(points_h[index])}")
    return points_h[..., :-1] / w


# --------------------------------------------------------------------------------------------
# Exponential and logarithm maps
# --------------------------------------------------------------------------------------------

def se3_exp(xi: ArrayLike) -> NDArray[np.float64]:
    """Exponential map se(3) -> SE(3) of twists ``ξ = (ρ, φ)`` (translation first).

    ``exp(ξ^) = [[exp([φ]x), J(φ) ρ], [0, 1]]``, R by Rodrigues and J the left Jacobian of SO(3)
    (``pipeline.geometry.rotations.so3_left_jacobian``), both robust at small angles.

    Parameters
    ----------
    xi : array-like, shape (..., 6)
        Twists ``(ρx, ρy, ρz, φx, φy, φz)``.

    Returns
    -------
    T : (..., 4, 4) float64
    """
    xi = _as_array(xi, "xi", (6,))
    rho, phi = xi[..., :3], xi[..., 3:]
    t = (so3_left_jacobian(phi) @ rho[..., None])[..., 0]
    return _assemble(matrix_from_rotvec(phi), t)


def se3_log(T: ArrayLike) -> NDArray[np.float64]:
    """Logarithm map SE(3) -> se(3): twists ``ξ = (ρ, φ)`` with ``φ = log(R)`` and ``ρ = J(φ)^-1 t``.

    The rotation angle is in [0, π] (``rotvec_from_matrix``: robust at 0 and π); at exactly π
    the sign of φ is arbitrary and ρ follows it, so ``se3_exp(se3_log(T)) == T`` either way.

    Parameters
    ----------
    T : array-like, shape (..., 4, 4)
        Rigid transforms.

    Returns
    -------
    xi : (..., 6) float64
    """
    T = check_rigid_transform(T, "T")
    R, t = _blocks(T)
    phi = rotvec_from_matrix(R)
    rho = (so3_left_jacobian_inverse(phi) @ t[..., None])[..., 0]
    return np.concatenate([rho, phi], axis=-1)


# --------------------------------------------------------------------------------------------
# Interpolation
# --------------------------------------------------------------------------------------------

def interpolate_transforms(T0: ArrayLike, T1: ArrayLike, t: ArrayLike) -> NDArray[np.float64]:
    """Interpolate rigid transforms: slerp of the rotations (short arc), lerp of the translations.

    ``R(t) = slerp(q0, q1, t)``, ``p(t) = (1 - t) p0 + t p1`` (exact at both ends). This is the
    usual pose interpolation of camera paths (the position moves on the straight segment, unlike
    ``se3_exp(t se3_log(T0^-1 T1))``, which screws).

    Parameters
    ----------
    T0, T1 : array-like, shape (..., 4, 4)
        Rigid transforms at t = 0 and t = 1.
    t : array-like, shape (...)
        Interpolation parameters; the result's batch shape is the broadcast of ``t.shape`` with
        the transforms' batch shapes, so single (4, 4) ends and ``t`` of shape (M,) give
        (M, 4, 4).

    Returns
    -------
    T : (..., 4, 4) float64
    """
    T0 = check_rigid_transform(T0, "T0")
    T1 = check_rigid_transform(T1, "T1")
    t = _as_array(t, "t", ())
    q0 = quaternion_from_matrix(T0[..., :3, :3])
    q1 = quaternion_from_matrix(T1[..., :3, :3])
    R = matrix_from_quaternion(slerp(q0, q1, t))
    tt = t[..., None]
    position = (1.0 - tt) * T0[..., :3, 3] + tt * T1[..., :3, 3]
    return _assemble(R, position)
