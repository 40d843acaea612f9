"""SO(3): rotation matrices, quaternions, rotation vectors, Euler angles, exp/log, interpolation.

Conventions (docs/CONVENTIONS.md):

- Rotations are active: ``v_a = R_a_b @ v_b``. Matrices are ``(..., 3, 3)`` float64.
- Quaternions are Hamilton, **scalar first** ``q = (w, x, y, z) = (cos(θ/2), sin(θ/2) n)``.
  scipy and TUM files are scalar last: convert at the boundary, e.g. ``q[..., [1, 2, 3, 0]]``.
  Conversions that *read* a rotation (``quaternion_from_matrix``, ``quaternion_from_euler``)
  return the canonical sign ``w >= 0``; the exponential maps (``quaternion_from_rotvec``,
  ``quaternion_from_axis_angle``) return ``cos(θ/2)`` as it is, so ``w < 0`` for ``θ > π``.
- Rotation vectors (axis-angle, the so(3) coordinates) are ``φ = θ n``, θ in radians.
- Euler sequences are named as scipy names them: lowercase ``"xyz"`` is extrinsic (fixed axes,
  ``R = Rz(γ) Ry(β) Rx(α)``, the textbook's roll-pitch-yaw), uppercase ``"XYZ"`` intrinsic
  (``R = Rx(α) Ry(β) Rz(γ)``); all 12 sequences, each either way.

Every function takes one item or a batch over leading dimensions, with numpy broadcasting
between its arguments.

Validation: public functions raise ``ValueError`` naming the argument (and the index of the
first bad item in a batch) and its value, for a wrong shape, NaN/inf, a zero quaternion
(norm < 1e-12), and, where a rotation is required, a quaternion whose norm is off 1 by more than
``UNIT_TOLERANCE`` (1e-6; such input is renormalised, anything worse is a bug upstream: call
``normalize_quaternion`` on purpose) or a matrix that is not orthonormal to
``ORTHONORMALITY_TOLERANCE`` with det +1 (``project_to_so3`` mends a hand-built one).
"""
from __future__ import annotations

import warnings

import numpy as np

from pipeline.checks import as_array as _as_array
from pipeline.checks import first_index as _first_index
from pipeline.checks import format_value as _format_value
from pipeline.checks import label as _label

__all__ = [
    "GimbalLockWarning",
    "UNIT_TOLERANCE",
    "ZERO_NORM",
    "ORTHONORMALITY_TOLERANCE",
    "GIMBAL_LOCK_TOLERANCE",
    "check_quaternion",
    "check_rotation_matrix",
    "normalize_quaternion",
    "canonical_quaternion",
    "hat",
    "vee",
    "quaternion_multiply",
    "quaternion_conjugate",
    "quaternion_inverse",
    "quaternion_rotate",
    "matrix_from_quaternion",
    "quaternion_from_matrix",
    "quaternion_from_rotvec",
    "rotvec_from_quaternion",
    "matrix_from_rotvec",
    "rotvec_from_matrix",
    "quaternion_from_axis_angle",
    "axis_angle_from_quaternion",
    "quaternion_from_euler",
    "euler_from_quaternion",
    "matrix_from_euler",
    "euler_from_matrix",
    "so3_exp",
    "so3_log",
    "so3_left_jacobian",
    "so3_left_jacobian_inverse",
    "project_to_so3",
    "lerp",
    "nlerp",
    "slerp",
]

UNIT_TOLERANCE = 1e-6
"""A quaternion that must be unit may have ``abs(|q| - 1) <= UNIT_TOLERANCE``."""
ZERO_NORM = 1e-12
"""Quaternions (and axes) shorter than this have no direction: rejected."""
ORTHONORMALITY_TOLERANCE = 1e-6
"""A rotation matrix may have ``max |R^T R - I| <= ORTHONORMALITY_TOLERANCE`` (default ``tol``)."""
GIMBAL_LOCK_TOLERANCE = 1e-7
"""Euler angles are declared gimbal-locked within this many radians of the singularity (scipy's)."""


class GimbalLockWarning(UserWarning):
    """Euler angles were asked of a rotation at (or within 1e-7 rad of) gimbal lock.

    The first and third axes then coincide and only their combined angle is defined; see
    ``euler_from_quaternion`` for the choice made (third angle 0, as scipy does).
    """


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------

def check_quaternion(q, name: str = "q", *, unit: bool = True) -> np.ndarray:
    """Validate quaternions.

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Quaternions (w, x, y, z).
    name : str
        Argument name used in error messages.
    unit : bool
        Also require ``abs(|q| - 1) <= UNIT_TOLERANCE`` (1e-6).

    Returns
    -------
    q : (..., 4) float64
        The input as a float64 array (not renormalised).

    Raises
    ------
    ValueError
        Wrong shape, NaN/inf, norm < 1e-12, or (``unit``) not unit; the message names the
        argument, the index of the first bad item and its value.
    """
    q = _as_array(q, name, (4,))
    norm = np.sqrt(np.sum(q * q, axis=-1))
    zero = norm < ZERO_NORM
    if zero.any():
        index = _first_index(zero)
        raise ValueError(
            f"{_label(name, index)}: must not be the zero quaternion (norm < {ZERO_NORM:g}), "
            f"got {_format_value(q[index])}"
        )
    if unit:
        off = np.abs(norm - 1.0) > UNIT_TOLERANCE
        if off.any():
            index = _first_index(off)
            raise ValueError(
                f"{_label(name, index)}: must be a unit quaternion "
                f"(abs(|q| - 1) <= {UNIT_TOLERANCE:g}; see normalize_quaternion), "
                f"got {_format_value(q[index])} with norm {float(norm[index]):.9g}"
            )
    return q


def check_rotation_matrix(R, name: str = "R", *, tol: float = ORTHONORMALITY_TOLERANCE) -> np.ndarray:
    """Validate rotation matrices: orthonormal to ``tol`` and det = +1.

    Parameters
    ----------
    R : array-like, shape (..., 3, 3)
    name : str
        Argument name used in error messages.
    tol : float
        Largest allowed entry of ``|R^T R - I|``.

    Returns
    -------
    R : (..., 3, 3) float64

    Raises
    ------
    ValueError
        Wrong shape, NaN/inf, not orthonormal, or a reflection (det < 0); the message names the
        argument, the index of the first bad matrix and its value.
    """
    R = _as_array(R, name, (3, 3))
    failure = _rotation_failure(R, tol)
    if failure is not None:
        index, why = failure
        raise ValueError(
            f"{_label(name, index)}: must be a rotation matrix (orthonormal, det +1; "
            f"project_to_so3 mends a noisy one), {why}, got {_format_value(R[index])}"
        )
    return R


def _rotation_failure(R: np.ndarray, tol: float) -> tuple[tuple[int, ...], str] | None:
    """(index of the first non-rotation in R, why) or None; R finite, shape (..., 3, 3)."""
    gram_error = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1))
    det = np.linalg.det(R)
    bad = (gram_error > tol) | (det <= 0)
    if not bad.any():
        return None
    index = _first_index(bad)
    if gram_error[index] > tol:
        return index, f"max |R^T R - I| = {float(gram_error[index]):.3g} > {tol:g}"
    return index, f"det = {float(det[index]):.9g}, a reflection"


def _unit_quaternion(q, name: str) -> np.ndarray:
    """Validated unit quaternion, renormalised to full precision."""
    q = check_quaternion(q, name, unit=True)
    return q / np.sqrt(np.sum(q * q, axis=-1, keepdims=True))


def normalize_quaternion(q) -> np.ndarray:
    """Scale quaternions to unit norm.

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Non-zero quaternions (w, x, y, z); norm >= 1e-12.

    Returns
    -------
    q_unit : (..., 4) float64
    """
    q = check_quaternion(q, "q", unit=False)
    return q / np.sqrt(np.sum(q * q, axis=-1, keepdims=True))


def canonical_quaternion(q) -> np.ndarray:
    """Pick the sign of the double cover: ``w > 0``, ties broken by x, then y, then z.

    ``q`` and ``-q`` are the same rotation; the canonical one is what files store
    (CONVENTIONS.md) and matches scipy's ``as_quat(canonical=True)``.

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Quaternions (w, x, y, z), any norm.

    Returns
    -------
    q_canonical : (..., 4) float64
    """
    q = _as_array(q, "q", (4,))
    return _canonical(q)


def _canonical(q: np.ndarray) -> np.ndarray:
    # The first non-zero component (in w, x, y, z order) is made positive.
    first_nonzero = np.argmax(q != 0, axis=-1)[..., None]
    flip = np.take_along_axis(q, first_nonzero, axis=-1) < 0
    return np.where(flip, -q, q)


# --------------------------------------------------------------------------------------------
# Skew-symmetric matrices
# --------------------------------------------------------------------------------------------

def hat(v) -> np.ndarray:
    """Skew-symmetric (cross-product) matrix: ``hat(v) @ w == cross(v, w)``.

    Parameters
    ----------
    v : array-like, shape (..., 3)

    Returns
    -------
    S : (..., 3, 3) float64
        ``[[0, -z, y], [z, 0, -x], [-y, x, 0]]``.
    """
    v = _as_array(v, "v", (3,))
    return _hat(v)


def _hat(v: np.ndarray) -> np.ndarray:
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    zero = np.zeros_like(x)
    return np.stack(
        [np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2
    )


def vee(S, *, tol: float = 1e-9) -> np.ndarray:
    """The vector of a skew-symmetric matrix (inverse of ``hat``).

    Parameters
    ----------
    S : array-like, shape (..., 3, 3)
        Skew-symmetric: ``|S + S^T| <= tol * max(1, |S|)`` entrywise.
    tol : float
        Relative tolerance on the symmetric part.

    Returns
    -------
    v : (..., 3) float64
        ``(S[2, 1], S[0, 2], S[1, 0])`` taken from the antisymmetric part ``(S - S^T) / 2``.
    """
    S = _as_array(S, "S", (3, 3))
    scale = np.maximum(1.0, np.abs(S).max(axis=(-2, -1)))
    asym = np.abs(S + np.swapaxes(S, -1, -2)).max(axis=(-2, -1))
    bad = asym > tol * scale
    if bad.any():
        index = _first_index(bad)
        raise ValueError(
            f"{_label('S', index)}: must be skew-symmetric (S = -S^T), "
            f"max |S + S^T| = {float(asym[index]):.3g}, got {_format_value(S[index])}"
        )
    A = 0.5 * (S - np.swapaxes(S, -1, -2))
    return np.stack([A[..., 2, 1], A[..., 0, 2], A[..., 1, 0]], axis=-1)


# --------------------------------------------------------------------------------------------
# Quaternion algebra
# --------------------------------------------------------------------------------------------

def _qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    # Hamilton product [s1, v1][s2, v2] = [s1 s2 - v1.v2, s1 v2 + s2 v1 + v1 x v2].
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def _conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quaternion_multiply(q1, q2) -> np.ndarray:
    """Hamilton product ``q1 q2`` (rotate by ``q2`` first, then ``q1``).

    Parameters
    ----------
    q1, q2 : array-like, shape (..., 4)
        Quaternions (w, x, y, z), broadcast against each other; any norm.

    Returns
    -------
    q : (..., 4) float64
        ``[s1 s2 - v1.v2, s1 v2 + s2 v1 + v1 x v2]``.
    """
    return _qmul(_as_array(q1, "q1", (4,)), _as_array(q2, "q2", (4,)))


def quaternion_conjugate(q) -> np.ndarray:
    """Conjugate ``q* = (w, -x, -y, -z)``; for a unit quaternion, the inverse rotation.

    Parameters
    ----------
    q : array-like, shape (..., 4)

    Returns
    -------
    q_conj : (..., 4) float64
    """
    return _conj(_as_array(q, "q", (4,)))


def quaternion_inverse(q) -> np.ndarray:
    """Multiplicative inverse ``q* / |q|^2`` (equal to ``q*`` for unit ``q``).

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Non-zero quaternions (norm >= 1e-12).

    Returns
    -------
    q_inv : (..., 4) float64
    """
    q = check_quaternion(q, "q", unit=False)
    return _conj(q) / np.sum(q * q, axis=-1, keepdims=True)


def quaternion_rotate(q, v) -> np.ndarray:
    """Rotate vectors: the vector part of ``q [0, v] q*``.

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Unit quaternions (w, x, y, z).
    v : array-like, shape (..., 3)
        Vectors, broadcast against ``q``'s batch.

    Returns
    -------
    v_rotated : (..., 3) float64
        ``v + 2 w (u x v) + 2 u x (u x v)`` with ``u`` the vector part (the expanded sandwich).
    """
    q = _unit_quaternion(q, "q")
    v = _as_array(v, "v", (3,))
    w, u = q[..., :1], q[..., 1:]
    uv = np.cross(u, v)
    return v + 2.0 * (w * uv + np.cross(u, uv))


# --------------------------------------------------------------------------------------------
# Conversions
# --------------------------------------------------------------------------------------------

def matrix_from_quaternion(q) -> np.ndarray:
    """Rotation matrix of unit quaternions.

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Unit quaternions (w, x, y, z); ``q`` and ``-q`` give the same matrix.

    Returns
    -------
    R : (..., 3, 3) float64
    """
    return _matrix_from_unit_quaternion(_unit_quaternion(q, "q"))


def _matrix_from_unit_quaternion(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return np.stack(
        [
            np.stack([1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)], -1),
            np.stack([2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)], -1),
            np.stack([2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)], -1),
        ],
        -2,
    )


def quaternion_from_matrix(R, *, tol: float = ORTHONORMALITY_TOLERANCE) -> np.ndarray:
    """Unit quaternion of rotation matrices, canonical (w >= 0).

    Shepperd's method with Markley's normalisation: of the four formulas (one per component
    of q), use the one whose pivot ``max(tr R, R00, R11, R22)`` is largest, so no branch divides
    by a small number (the ``w = sqrt(1 + tr R) / 2`` formula alone fails near θ = π).

    Parameters
    ----------
    R : array-like, shape (..., 3, 3)
        Rotation matrices (orthonormal to ``tol``, det +1).
    tol : float
        Orthonormality tolerance, see ``check_rotation_matrix``.

    Returns
    -------
    q : (..., 4) float64
        (w, x, y, z), unit, w >= 0.
    """
    R = check_rotation_matrix(R, "R", tol=tol)
    return _quaternion_from_rotation_matrix(R)


def _quaternion_from_rotation_matrix(R: np.ndarray) -> np.ndarray:
    r = {(i, j): R[..., i, j] for i in range(3) for j in range(3)}
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    candidates = np.stack(  # (..., 4 formulas, 4 components (w, x, y, z)), each 4 |q_k| q
        [
            np.stack([r[2, 1] - r[1, 2], 1 + 2 * r[0, 0] - trace, r[1, 0] + r[0, 1], r[2, 0] + r[0, 2]], -1),
            np.stack([r[0, 2] - r[2, 0], r[1, 0] + r[0, 1], 1 + 2 * r[1, 1] - trace, r[2, 1] + r[1, 2]], -1),
            np.stack([r[1, 0] - r[0, 1], r[2, 0] + r[0, 2], r[2, 1] + r[1, 2], 1 + 2 * r[2, 2] - trace], -1),
            np.stack([1 + trace, r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]], -1),
        ],
        -2,
    )
    pivot = np.argmax(np.stack([r[0, 0], r[1, 1], r[2, 2], trace], -1), axis=-1)
    q = np.take_along_axis(candidates, pivot[..., None, None], axis=-2)[..., 0, :]
    q = q / np.sqrt(np.sum(q * q, axis=-1, keepdims=True))
    return _canonical(q)


def _sinc(x: np.ndarray) -> np.ndarray:
    """sin(x) / x, exact at 0 (unnormalised, unlike np.sinc)."""
    x = np.asarray(x, dtype=np.float64)
    out = np.ones_like(x)
    np.divide(np.sin(x), x, out=out, where=x != 0)
    return out


def quaternion_from_rotvec(rotvec) -> np.ndarray:
    """Unit quaternion of rotation vectors: the exponential map ``q = exp([0, φ / 2])``.

    Parameters
    ----------
    rotvec : array-like, shape (..., 3)
        Rotation vectors ``φ = θ n`` (radians).

    Returns
    -------
    q : (..., 4) float64
        ``(cos(θ/2), sin(θ/2) n)``, written ``(cos(θ/2), sinc(θ/2) φ / 2)`` so that θ → 0 is exact.
        Not canonicalised: ``w < 0`` when θ > π.
    """
    rotvec = _as_array(rotvec, "rotvec", (3,))
    half = 0.5 * np.sqrt(np.sum(rotvec * rotvec, axis=-1))
    return np.concatenate([np.cos(half)[..., None], (0.5 * _sinc(half))[..., None] * rotvec], axis=-1)


def rotvec_from_quaternion(q) -> np.ndarray:
    """Rotation vectors of unit quaternions, angle in [0, π].

    θ = 2 atan2(|v|, w) is accurate at every angle (arccos(w) is not near 0, arcsin(|v|) is not
    near π). ``φ = θ v / |v|`` is written ``2 (atan(x) / x) v / w`` with ``x = |v| / w``, whose
    Taylor series ``1 - x²/3 + x⁴/5`` takes over for x < 1e-3.

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Unit quaternions (w, x, y, z); ``q`` and ``-q`` give the same rotation vector.

    Returns
    -------
    rotvec : (..., 3) float64
        ``θ n`` with θ in [0, π]. At θ = π exactly both ``±π n`` are the rotation; the one
        returned follows the canonical quaternion's sign.
    """
    return _rotvec_from_unit_quaternion(_unit_quaternion(q, "q"))


def _rotvec_from_unit_quaternion(q: np.ndarray) -> np.ndarray:
    q = _canonical(q)
    w, v = q[..., 0], q[..., 1:]
    n = np.sqrt(np.sum(v * v, axis=-1))
    theta = 2.0 * np.arctan2(n, w)
    small = n < 1e-3 * w  # w > 0.99 there, so x = n / w is well defined
    x2 = np.where(small, (n / np.where(small, w, 1.0)) ** 2, 0.0)
    scale_small = 2.0 * (1.0 - x2 / 3.0 + x2 * x2 / 5.0) / np.where(small, w, 1.0)
    scale = np.where(small, scale_small, theta / np.where(small, 1.0, n))
    return scale[..., None] * v


def matrix_from_rotvec(rotvec) -> np.ndarray:
    """Rotation matrix of rotation vectors (Rodrigues' formula; the exponential map of SO(3)).

    ``R = cos θ I + (sin θ / θ) [φ]x + ((1 - cos θ) / θ²) φ φ^T``, with the coefficients written
    as ``sinc θ`` and ``sinc²(θ/2) / 2`` so that θ → 0 needs no special case.

    Parameters
    ----------
    rotvec : array-like, shape (..., 3)
        Rotation vectors ``φ = θ n`` (radians).

    Returns
    -------
    R : (..., 3, 3) float64
    """
    rotvec = _as_array(rotvec, "rotvec", (3,))
    theta = np.sqrt(np.sum(rotvec * rotvec, axis=-1))
    a = _sinc(theta)
    b = 0.5 * _sinc(0.5 * theta) ** 2
    outer = rotvec[..., :, None] * rotvec[..., None, :]
    return (
        np.cos(theta)[..., None, None] * np.eye(3)
        + a[..., None, None] * _hat(rotvec)
        + b[..., None, None] * outer
    )


def rotvec_from_matrix(R, *, tol: float = ORTHONORMALITY_TOLERANCE) -> np.ndarray:
    """Rotation vectors of rotation matrices (the logarithm map of SO(3)), robust at 0 and π.

    The trace formula θ = arccos((tr R - 1) / 2) loses half the digits near θ = 0 and θ = π;
    this goes through the quaternion instead (Shepperd/Markley pivoting, then
    θ = 2 atan2(|v|, w)), accurate to a few ulp at every angle.

    Parameters
    ----------
    R : array-like, shape (..., 3, 3)
        Rotation matrices (orthonormal to ``tol``, det +1).
    tol : float
        Orthonormality tolerance, see ``check_rotation_matrix``.

    Returns
    -------
    rotvec : (..., 3) float64
        ``θ n`` with θ in [0, π]; at θ = π the sign of ``n`` is arbitrary (both are R).
    """
    R = check_rotation_matrix(R, "R", tol=tol)
    return _rotvec_from_unit_quaternion(_quaternion_from_rotation_matrix(R))


def quaternion_from_axis_angle(axis, angle) -> np.ndarray:
    """Unit quaternion ``(cos(θ/2), sin(θ/2) n)`` of a rotation by ``angle`` about ``axis``.

    Parameters
    ----------
    axis : array-like, shape (..., 3)
        Rotation axes, normalised here (norm >= 1e-12).
    angle : array-like, shape (...)
        Angles in radians (right-hand rule), broadcast against ``axis``'s batch.

    Returns
    -------
    q : (..., 4) float64
        Not canonicalised: ``w < 0`` when ``|angle| > π``.
    """
    axis = _as_array(axis, "axis", (3,))
    angle = _as_array(angle, "angle", ())
    norm = np.sqrt(np.sum(axis * axis, axis=-1, keepdims=True))
    short = norm[..., 0] < ZERO_NORM
    if short.any():
        index = _first_index(short)
        raise ValueError(
            f"{_label('axis', index)}: must be non-zero (norm >= {ZERO_NORM:g}), "
            f"got {_format_value(axis[index])}"
        )
    half = 0.5 * angle[..., None]
    vector = np.sin(half) * (axis / norm)
    scalar = np.broadcast_to(np.cos(half), vector.shape[:-1] + (1,))
    return np.concatenate([scalar, vector], axis=-1)


def axis_angle_from_quaternion(q) -> tuple[np.ndarray, np.ndarray]:
    """Axis and angle of unit quaternions.

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Unit quaternions (w, x, y, z).

    Returns
    -------
    axis : (..., 3) float64
        Unit axes; ``(1, 0, 0)`` for the identity, whose axis is undefined.
    angle : (...) float64
        Angles in [0, π], ``2 atan2(|v|, w)`` of the canonical quaternion.
    """
    q = _canonical(_unit_quaternion(q, "q"))
    v = q[..., 1:]
    n = np.sqrt(np.sum(v * v, axis=-1, keepdims=True))
    angle = 2.0 * np.arctan2(n[..., 0], q[..., 0])
    axis = np.where(n > 0, v / np.where(n > 0, n, 1.0), np.array([1.0, 0.0, 0.0]))
    return axis, angle


# --------------------------------------------------------------------------------------------
# Euler angles
# --------------------------------------------------------------------------------------------

_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


def _parse_seq(seq) -> tuple[bool, tuple[int, int, int]]:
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


def quaternion_from_euler(angles, seq: str, *, degrees: bool = False) -> np.ndarray:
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


def matrix_from_euler(angles, seq: str, *, degrees: bool = False) -> np.ndarray:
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


def euler_from_quaternion(q, seq: str, *, degrees: bool = False) -> np.ndarray:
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


def euler_from_matrix(R, seq: str, *, degrees: bool = False,
                      tol: float = ORTHONORMALITY_TOLERANCE) -> np.ndarray:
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


# --------------------------------------------------------------------------------------------
# Exponential and logarithm maps, Jacobians, projection
# --------------------------------------------------------------------------------------------

def so3_exp(rotvec) -> np.ndarray:
    """Exponential map so(3) -> SO(3): ``exp([φ]x)`` by Rodrigues' formula.

    Same as ``matrix_from_rotvec``.

    Parameters
    ----------
    rotvec : array-like, shape (..., 3)

    Returns
    -------
    R : (..., 3, 3) float64
    """
    return matrix_from_rotvec(rotvec)


def so3_log(R, *, tol: float = ORTHONORMALITY_TOLERANCE) -> np.ndarray:
    """Logarithm map SO(3) -> so(3) as rotation vectors, angle in [0, π].

    Same as ``rotvec_from_matrix`` (robust at θ = 0 and θ = π).

    Parameters
    ----------
    R : array-like, shape (..., 3, 3)
    tol : float

    Returns
    -------
    rotvec : (..., 3) float64
    """
    return rotvec_from_matrix(R, tol=tol)


def so3_left_jacobian(rotvec) -> np.ndarray:
    """Left Jacobian of SO(3), ``J(φ) = sum_n [φ]x^n / (n + 1)!``.

    ``J = I + ((1 - cos θ) / θ²) [φ]x + ((θ - sin θ) / θ³) [φ]x²``; it maps the translational
    part of a twist to the translation of its SE(3) exponential (``t = J ρ``).

    Parameters
    ----------
    rotvec : array-like, shape (..., 3)

    Returns
    -------
    J : (..., 3, 3) float64
    """
    rotvec = _as_array(rotvec, "rotvec", (3,))
    theta = np.sqrt(np.sum(rotvec * rotvec, axis=-1))
    b = 0.5 * _sinc(0.5 * theta) ** 2  # (1 - cos θ) / θ², no cancellation
    small = theta < 1e-2
    t2 = theta * theta
    safe = np.where(small, 1.0, theta)
    c = np.where(  # (θ - sin θ) / θ³ cancels for small θ: Taylor series there
        small,
        1 / 6 - t2 / 120 + t2 * t2 / 5040 - t2 ** 3 / 362880,
        (safe - np.sin(safe)) / safe ** 3,
    )
    K = _hat(rotvec)
    return np.eye(3) + b[..., None, None] * K + c[..., None, None] * (K @ K)


def so3_left_jacobian_inverse(rotvec) -> np.ndarray:
    """Inverse of the left Jacobian of SO(3), for ``|φ| < 2π``.

    ``J^-1 = I - [φ]x / 2 + ((1 - (θ/2) cot(θ/2)) / θ²) [φ]x²``; the cot form stays finite at
    θ = π (where ``(1 + cos θ) / (2 θ sin θ)`` is 0/0), and a Taylor series
    ``1/12 + θ²/720 + θ⁴/30240`` replaces the cancelling difference for small θ.

    Parameters
    ----------
    rotvec : array-like, shape (..., 3)
        Rotation vectors with angle < 2π (J is singular at 2π).

    Returns
    -------
    J_inv : (..., 3, 3) float64
    """
    rotvec = _as_array(rotvec, "rotvec", (3,))
    theta = np.sqrt(np.sum(rotvec * rotvec, axis=-1))
    bad = theta >= 2 * np.pi - 1e-6
    if bad.any():
        index = _first_index(bad)
        raise ValueError(
            f"{_label('rotvec', index)}: angle must be < 2π (the left Jacobian is singular "
            f"there), got {_format_value(rotvec[index])} with angle {float(theta[index]):.9g}"
        )
    small = theta < 1e-2
    t2 = theta * theta
    half = 0.5 * np.where(small, 1.0, theta)
    c = np.where(
        small,
        1 / 12 + t2 / 720 + t2 * t2 / 30240,
        (1.0 - half * np.cos(half) / np.sin(half)) / (4.0 * half * half),
    )
    K = _hat(rotvec)
    return np.eye(3) - 0.5 * K + c[..., None, None] * (K @ K)


def project_to_so3(M) -> np.ndarray:
    """Nearest rotation matrix (Frobenius norm) to ``M``, for matrices built by hand.

    ``M = U S V^T`` (SVD) gives ``R = U diag(1, 1, det(U V^T)) V^T``: the orthogonal Procrustes
    solution with the determinant fixed to +1 (Kabsch), so a reflection is never returned.

    Parameters
    ----------
    M : array-like, shape (..., 3, 3)
        Rank >= 2 (else the nearest rotation is not unique).

    Returns
    -------
    R : (..., 3, 3) float64
    """
    M = _as_array(M, "M", (3, 3))
    U, S, Vt = np.linalg.svd(M)
    degenerate = S[..., 1] <= 1e-12 * np.maximum(S[..., 0], np.finfo(float).tiny)
    if degenerate.any():
        index = _first_index(degenerate)
        raise ValueError(
            f"{_label('M', index)}: must have rank >= 2 for a unique nearest rotation, "
            f"got {_format_value(M[index])} with singular values {_format_value(S[index])}"
        )
    d = np.sign(np.linalg.det(U) * np.linalg.det(Vt))
    U = np.concatenate([U[..., :2], U[..., 2:] * d[..., None, None]], axis=-1)
    return U @ Vt


# --------------------------------------------------------------------------------------------
# Interpolation
# --------------------------------------------------------------------------------------------

def lerp(q0, q1, t, shortest: bool = True) -> np.ndarray:
    """Linear interpolation ``(1 - t) q0 + t q1`` of quaternions (not unit; see ``nlerp``).

    Parameters
    ----------
    q0, q1 : array-like, shape (..., 4)
        Unit quaternions (w, x, y, z) at t = 0 and t = 1.
    t : array-like, shape (...)
        Interpolation parameters (values outside [0, 1] extrapolate); the result's batch shape
        is the broadcast of ``t.shape`` with the quaternions' batch shapes, so ``(4,)`` ends and
        ``t`` of shape ``(M,)`` give ``(M, 4)``.
    shortest : bool
        Replace ``q1`` by ``-q1`` where ``q0 . q1 < 0`` (same rotation, shorter arc).

    Returns
    -------
    q : (..., 4) float64
    """
    q0 = _unit_quaternion(q0, "q0")
    q1 = _unit_quaternion(q1, "q1")
    t = _as_array(t, "t", ())[..., None]
    if shortest:  # the double cover: -q1 is q1's rotation, on q0's side of the 4-sphere
        q1 = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -q1, q1)
    return (1.0 - t) * q0 + t * q1


def nlerp(q0, q1, t, shortest: bool = True) -> np.ndarray:
    """Normalised linear interpolation: ``lerp`` scaled to unit norm.

    Cheaper than ``slerp`` and on the same great arc, but not at constant angular velocity
    (exact at t = 0, 1/2 and 1 for symmetric ends).

    Parameters
    ----------
    q0, q1, t, shortest
        As in ``lerp``.

    Returns
    -------
    q : (..., 4) float64
        Unit quaternions.

    Raises
    ------
    ValueError
        If the interpolant passes through 0 (only with ``shortest=False`` and ``q1 = -q0``).
    """
    q = lerp(q0, q1, t, shortest)
    norm = np.sqrt(np.sum(q * q, axis=-1, keepdims=True))
    if (norm < ZERO_NORM).any():
        raise ValueError("q1: is -q0, so nlerp passes through the zero quaternion; use slerp "
                         f"or shortest=True, got q0={_format_value(q0)}, q1={_format_value(q1)}")
    return q / norm


def slerp(q0, q1, t, shortest: bool = True) -> np.ndarray:
    """Spherical linear interpolation: constant angular velocity from ``q0`` (t=0) to ``q1`` (t=1).

    Evaluated as ``q0 exp(t log(q0* q1))``: with the relative rotation
    ``q0* q1 = (cos Ω, sin Ω u)``, ``Ω = atan2(|v|, w)`` and ``m = q0 [0, u]`` (a unit
    quaternion orthogonal to q0),

        slerp(t) = cos(t Ω) q0 + sin(t Ω) m,

    which equals the textbook ``(sin((1 - t) Ω) q0 + sin(t Ω) q1) / sin Ω`` but never divides by
    a vanishing ``sin Ω``: results are unit to ~1e-16 for nearly equal ends, and for ends that are
    nearly opposite on the 4-sphere (reached only with ``shortest=False``; the great circle is
    then set by rounding, or by the fixed axis x when exactly opposite). ``Ω`` comes from atan2,
    not arccos, so small angles keep their digits. The path is not canonicalised (w may change
    sign along it), so that it stays continuous.

    Parameters
    ----------
    q0, q1 : array-like, shape (..., 4)
        Unit quaternions (w, x, y, z); renormalised after the 1e-6 unit check.
    t : array-like, shape (...)
        Interpolation parameters (outside [0, 1] extrapolates along the same great circle).
        The result's batch shape is the broadcast of ``t.shape`` with the quaternions' batch
        shapes: single ``(4,)`` ends and ``t`` of shape ``(M,)`` give ``(M, 4)``.
    shortest : bool
        Take the short arc (``q1 -> -q1`` where ``q0 . q1 < 0``; the rotation angle travelled is
        then at most π). ``False`` follows the 4-sphere arc to ``q1`` as given.

    Returns
    -------
    q : (..., 4) float64
        Unit quaternions.

    See Also
    --------
    nlerp : cheaper, not constant velocity.
    pipeline.geometry.transforms.interpolate_transforms : slerp for rotations + lerp for translations.
    """
    q0 = _unit_quaternion(q0, "q0")
    q1 = _unit_quaternion(q1, "q1")
    t = _as_array(t, "t", ())
    r = _qmul(_conj(q0), q1)  # relative rotation, unit
    if shortest:
        r = np.where(r[..., :1] < 0, -r, r)
    n = np.sqrt(np.sum(r[..., 1:] * r[..., 1:], axis=-1))
    omega = np.arctan2(n, r[..., 0])  # half the rotation angle, in [0, π]
    axis = np.where(n[..., None] > 0, r[..., 1:] / np.where(n > 0, n, 1.0)[..., None], [1.0, 0.0, 0.0])
    m = _qmul(q0, np.concatenate([np.zeros_like(n)[..., None], axis], axis=-1))
    angle = t * omega
    cos, sin = np.cos(angle), np.sin(angle)
    # Component by component into one output: four passes over the samples, no (M, 4)
    # temporaries and no BLAS call (whose threads stall on a busy 2-core machine).
    out = np.empty(angle.shape + (4,))
    for k in range(4):
        np.add(cos * q0[..., k], sin * m[..., k], out=out[..., k])
    return out
