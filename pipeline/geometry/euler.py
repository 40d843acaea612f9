"""Euler angles: all 12 axis sequences, each extrinsic or intrinsic, to and from rotations.

Conventions (docs/CONVENTIONS.md): sequences are named as scipy names them: lowercase ``"xyz"``
is extrinsic (fixed axes, ``R = Rz(γ) Ry(β) Rx(α)``, the textbook's roll-pitch-yaw), uppercase
``"XYZ"`` intrinsic (``R = Rx(α) Ry(β) Rz(γ)``). Quaternions are scalar first ``(w, x, y, z)``
(:mod:`pipeline.geometry.quaternions`) and come out canonical (``w >= 0``). At gimbal lock the
third angle is set to 0 and a ``GimbalLockWarning`` is issued (see ``euler_from_quaternion``).

Every function takes one item or a batch over leading dimensions; bad input raises ``ValueError``
naming the argument (``seq``, ``angles``, ``q``, ``R``).
"""
from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.checks import as_array as _as_array
from pipeline.geometry.quaternions import _canonical, _qmul, _unit_quaternion
from pipeline.geometry.rotations import (
    ORTHONORMALITY_TOLERANCE,
    _matrix_from_unit_quaternion,
    _quaternion_from_rotation_matrix,
    check_rotation_matrix,
)

__all__ = [
    "GimbalLockWarning",
    "GIMBAL_LOCK_TOLERANCE",
    "quaternion_from_euler",
    "euler_from_quaternion",
    "matrix_from_euler",
    "euler_from_matrix",
]

GIMBAL_LOCK_TOLERANCE = 1e-7
"""Euler angles are declared gimbal-locked within this many radians of the singularity (scipy's)."""


class GimbalLockWarning(UserWarning):
    """Euler angles were asked of a rotation at (or within 1e-7 rad of) gimbal lock.

    The first and third axes then coincide and only their combined angle is defined; see
    ``euler_from_quaternion`` for the choice made (third angle 0, as scipy does).
    """


_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


def _parse_seq(seq: object) -> tuple[bool, tuple[int, int, int]]:
    """(extrinsic, axis indices) of a scipy-style sequence name, else ValueError naming seq."""
    ok = (
        isinstance(seq, str)
        and len(seq) == 3
        and (set(seq) <= set("xyz") or set(seq) <= set("XYZ"))
        and seq[0] != seq[1]
        and seq[1] != seq[2]
    )
    if not ok:
        raise ValueError(
            "seq: must be 3 axes, all of 'xyz' (extrinsic) or all of 'XYZ' (intrinsic), "
            f"no two consecutive equal (e.g. 'xyz', 'ZYX', 'zxz'), got {seq!r}"
        )
    return seq.islower(), tuple(_AXIS_INDEX[c] for c in seq.lower())


def quaternion_from_euler(angles: ArrayLike, seq: str, *, degrees: bool = False) -> NDArray[np.float64]:
    """Unit quaternion of Euler angles, canonical (w >= 0).

    Parameters
    ----------
    angles : array-like, shape (..., 3)
        Angles (α, β, γ) about the axes of ``seq``, in that order.
    seq : str
        scipy's names: lowercase extrinsic (``"xyz"``: rotate about fixed x by α, then fixed y by β,
        then fixed z by γ, ``q = qz(γ) qy(β) qx(α)``), uppercase intrinsic (``"XYZ"``: about x,
        then the moved y, then the moved z, ``q = qx(α) qy(β) qz(γ)``); 12 sequences each way.
    degrees : bool
        Angles are in degrees instead of radians.

    Returns
    -------
    q : (..., 4) float64
    """
    extrinsic, axes = _parse_seq(seq)
    angles = _as_array(angles, "angles", (3,))
    if degrees:
        angles = np.deg2rad(angles)
    half = 0.5 * angles
    elementary = []
    for k, axis in enumerate(axes):
        e = np.zeros(angles.shape[:-1] + (4,))
        e[..., 0] = np.cos(half[..., k])
        e[..., 1 + axis] = np.sin(half[..., k])
        elementary.append(e)
    first, second, third = elementary
    q = _qmul(_qmul(third, second), first) if extrinsic else _qmul(_qmul(first, second), third)
    return _canonical(q)


def matrix_from_euler(angles: ArrayLike, seq: str, *, degrees: bool = False) -> NDArray[np.float64]:
    """Rotation matrix of Euler angles (see ``quaternion_from_euler`` for ``seq``).

    Parameters
    ----------
    angles : array-like, shape (..., 3)
    seq : str
        e.g. ``"xyz"`` (extrinsic: ``R = Rz(γ) Ry(β) Rx(α)``) or ``"ZYX"`` (intrinsic:
        ``R = Rz(α) Ry(β) Rx(γ)``).
    degrees : bool

    Returns
    -------
    R : (..., 3, 3) float64
    """
    return _matrix_from_unit_quaternion(quaternion_from_euler(angles, seq, degrees=degrees))


def euler_from_quaternion(q: ArrayLike, seq: str, *, degrees: bool = False) -> NDArray[np.float64]:
    """Euler angles of unit quaternions, for any of the 24 sequences (scipy's names).

    The quaternion method of Bernardes & Viollet (2022), as scipy uses it: permute q's components
    for the sequence, then the middle angle is ``2 atan2(hypot(c, d), hypot(a, b))`` and the
    outer ones are the half sum and difference ``atan2(b, a) ± atan2(d, c)`` (no arcsin, no
    arccos, so no precision loss near the poles).

    Gimbal lock: when the middle angle is within ``GIMBAL_LOCK_TOLERANCE`` (1e-7 rad) of its
    singular value (0 or π for proper Euler sequences such as ``"zxz"``, ±π/2 for Tait-Bryan
    ones such as ``"xyz"``), the first and third axes coincide and only a combination of those
    two angles is defined. Then **the third angle is set to 0** and the first angle carries the
    combined rotation (scipy's choice, so results agree with scipy's), and one
    ``GimbalLockWarning`` is issued for the call. The middle angle is returned as computed.

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Unit quaternions (w, x, y, z).
    seq : str
        See ``quaternion_from_euler``.
    degrees : bool
        Return degrees instead of radians.

    Returns
    -------
    angles : (..., 3) float64
        First and third in [-π, π]; the middle in [0, π] (proper Euler) or [-π/2, π/2]
        (Tait-Bryan).
    """
    extrinsic, axes = _parse_seq(seq)
    q = _unit_quaternion(q, "q")
    # The algorithm is written for extrinsic sequences; an intrinsic one is the reversed
    # extrinsic sequence with its angles reversed.
    i, j, k = axes if extrinsic else axes[::-1]
    proper = i == k
    if proper:
        k = 3 - i - j
    sign = (i - j) * (j - k) * (k - i) // 2  # +1 for an even permutation of (x, y, z), -1 odd
    w, qi, qj, qk = q[..., 0], q[..., 1 + i], q[..., 1 + j], q[..., 1 + k] * sign
    if proper:
        a, b, c, d = w, qi, qj, qk
    else:  # Tait-Bryan: rotate the quaternion by π/2 about axis j to reach a proper sequence
        a, b, c, d = w - qj, qi + qk, qj + w, qk - qi
    middle = 2.0 * np.arctan2(np.hypot(c, d), np.hypot(a, b))
    half_sum = np.arctan2(b, a)
    half_diff = np.arctan2(d, c)

    at_zero = np.abs(middle) <= GIMBAL_LOCK_TOLERANCE
    at_pi = np.abs(middle - np.pi) <= GIMBAL_LOCK_TOLERANCE
    locked = at_zero | at_pi
    combined = np.where(at_zero, 2.0 * half_sum, (-2.0 if extrinsic else 2.0) * half_diff)
    # "first"/"last" of the extrinsic (possibly reversed) sequence; the user's third angle is
    # the extrinsic last for an extrinsic seq and the extrinsic first for an intrinsic one.
    first = np.where(locked, combined if extrinsic else 0.0, half_sum - half_diff)
    last = np.where(locked, 0.0 if extrinsic else combined, half_sum + half_diff)
    if not proper:
        last = last * sign
        middle = middle - 0.5 * np.pi
    ordered = (first, middle, last) if extrinsic else (last, middle, first)
    angles = np.stack(ordered, axis=-1)
    angles = np.where(angles > np.pi, angles - 2 * np.pi, angles)
    angles = np.where(angles < -np.pi, angles + 2 * np.pi, angles)

    if locked.any():
        warnings.warn(
            f"gimbal lock in {int(np.count_nonzero(locked))} of {locked.size} rotation(s) "
            f"(seq {seq!r}): middle angle within {GIMBAL_LOCK_TOLERANCE:g} rad of its singular "
            "value; the third angle is set to 0 and the first carries the combined rotation",
            GimbalLockWarning,
            stacklevel=3,
        )
    return np.rad2deg(angles) if degrees else angles


def euler_from_matrix(R: ArrayLike, seq: str, *, degrees: bool = False,
                      tol: float = ORTHONORMALITY_TOLERANCE) -> NDArray[np.float64]:
    """Euler angles of rotation matrices (see ``euler_from_quaternion``: method, gimbal lock).

    Parameters
    ----------
    R : array-like, shape (..., 3, 3)
        Rotation matrices.
    seq : str
        scipy's sequence names (``"xyz"`` extrinsic, ``"XYZ"`` intrinsic, ...).
    degrees : bool
    tol : float
        Orthonormality tolerance, see ``check_rotation_matrix``.

    Returns
    -------
    angles : (..., 3) float64

    Warns
    -----
    GimbalLockWarning
        At gimbal lock; the third angle is then 0.
    """
    _parse_seq(seq)
    R = check_rotation_matrix(R, "R", tol=tol)
    return euler_from_quaternion(_quaternion_from_rotation_matrix(R), seq, degrees=degrees)
