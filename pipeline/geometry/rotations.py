"""SO(3) as rotation matrices: checks, hat / vee, quaternion and rotation-vector conversions,
exp / log, the left Jacobian, the nearest rotation.

Conventions (docs/CONVENTIONS.md):

- Rotations are active: ``v_a = R_a_b @ v_b``. Matrices are ``(..., 3, 3)`` float64.
- Quaternions are Hamilton, scalar first ``(w, x, y, z)`` (:mod:`pipeline.geometry.quaternions`);
  ``quaternion_from_matrix`` returns the canonical sign ``w >= 0``.
- Rotation vectors (axis-angle, the so(3) coordinates) are ``φ = θ n``, θ in radians.
- Euler angles: :mod:`pipeline.geometry.euler`.

Every function takes one item or a batch over leading dimensions, with numpy broadcasting
between its arguments.

Validation: public functions raise ``ValueError`` naming the argument (and the index of the
first bad item in a batch) and its value, for a wrong shape, NaN/inf, or a matrix that is not
orthonormal to ``ORTHONORMALITY_TOLERANCE`` with det +1 (``project_to_so3`` mends a hand-built
one).
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.checks import as_array as _as_array
from pipeline.checks import first_index as _first_index
from pipeline.checks import format_value as _format_value
from pipeline.checks import label as _label
from pipeline.geometry.quaternions import ZERO_NORM, _canonical, _rotvec_from_unit_quaternion, _sinc, _unit_quaternion

__all__ = [
    "ORTHONORMALITY_TOLERANCE",
    "check_rotation_matrix",
    "hat",
    "vee",
    "matrix_from_quaternion",
    "quaternion_from_matrix",
    "matrix_from_rotvec",
    "rotvec_from_matrix",
    "so3_exp",
    "so3_log",
    "so3_left_jacobian",
    "so3_left_jacobian_inverse",
    "project_to_so3",
    "matrix_from_axis_angle",
    "Rx",
    "Ry",
    "Rz",
]

ORTHONORMALITY_TOLERANCE = 1e-6
"""A rotation matrix may have ``max |R^T R - I| <= ORTHONORMALITY_TOLERANCE`` (default ``tol``)."""


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------

def check_rotation_matrix(R: ArrayLike, name: str = "R", *,
                          tol: float = ORTHONORMALITY_TOLERANCE) -> NDArray[np.float64]:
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


def _rotation_failure(R: NDArray[np.float64], tol: float) -> tuple[tuple[int, ...], str] | None:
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


# --------------------------------------------------------------------------------------------
# Skew-symmetric matrices
# --------------------------------------------------------------------------------------------

def hat(v: ArrayLike) -> NDArray[np.float64]:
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


def _hat(v: NDArray[np.float64]) -> NDArray[np.float64]:
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    zero = np.zeros_like(x)
    return np.stack(
        [np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2
    )


def vee(S: ArrayLike, *, tol: float = 1e-9) -> NDArray[np.float64]:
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
# Quaternions and rotation vectors
# --------------------------------------------------------------------------------------------

def matrix_from_quaternion(q: ArrayLike) -> NDArray[np.float64]:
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


def _matrix_from_unit_quaternion(q: NDArray[np.float64]) -> NDArray[np.float64]:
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


def quaternion_from_matrix(R: ArrayLike, *, tol: float = ORTHONORMALITY_TOLERANCE) -> NDArray[np.float64]:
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


def _quaternion_from_rotation_matrix(R: NDArray[np.float64]) -> NDArray[np.float64]:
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

def matrix_from_rotvec(rotvec: ArrayLike) -> NDArray[np.float64]:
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


def rotvec_from_matrix(R: ArrayLike, *, tol: float = ORTHONORMALITY_TOLERANCE) -> NDArray[np.float64]:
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


# --------------------------------------------------------------------------------------------
# Exponential and logarithm maps, Jacobians, projection
# --------------------------------------------------------------------------------------------

def so3_exp(rotvec: ArrayLike) -> NDArray[np.float64]:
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


def so3_log(R: ArrayLike, *, tol: float = ORTHONORMALITY_TOLERANCE) -> NDArray[np.float64]:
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


def so3_left_jacobian(rotvec: ArrayLike) -> NDArray[np.float64]:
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


def so3_left_jacobian_inverse(rotvec: ArrayLike) -> NDArray[np.float64]:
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


def project_to_so3(M: ArrayLike) -> NDArray[np.float64]:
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
# Axis-angle and the rotations about the coordinate axes (the textbook's 2.2.1 and 2.2.2)
# --------------------------------------------------------------------------------------------

def _angles(angle: ArrayLike, degrees: bool) -> NDArray[np.float64]:
    angle = _as_array(angle, "angle", ())
    return np.deg2rad(angle) if degrees else angle


def matrix_from_axis_angle(axis: ArrayLike, angle: ArrayLike, *, degrees: bool = False) -> NDArray[np.float64]:
    """Rotation by ``angle`` about ``axis`` (right-hand rule): Rodrigues' formula, the textbook's Theorem 2.2.

    ``R = I + sin θ N + (1 - cos θ) N^2`` with ``N = hat(n)``, ``n = axis / |axis|``
    (docs/CONVENTIONS.md: active rotations, ``v' = R v``).

    Parameters
    ----------
    axis : array-like, shape (..., 3)
        Rotation axes, normalised here (norm >= 1e-12).
    angle : array-like, shape (...)
        Angles, radians (degrees with ``degrees=True``), broadcast against ``axis``'s batch.

    Returns
    -------
    R : (..., 3, 3) float64
    """
    axis = _as_array(axis, "axis", (3,))
    theta = _angles(angle, degrees)
    norm = np.sqrt(np.sum(axis * axis, axis=-1, keepdims=True))
    short = norm[..., 0] < ZERO_NORM
    if short.any():
        index = _first_index(short)
        raise ValueError(f"{_label('axis', index)}: must be non-zero (norm >= {ZERO_NORM:g}), "
                         f"got {_format_value(axis[index])}")
    N = _hat(axis / norm)
    s = np.sin(theta)[..., None, None]
    c = (1.0 - np.cos(theta))[..., None, None]
    return np.eye(3) + s * N + c * (N @ N)


def _axis_rotation(angle: ArrayLike, degrees: bool, i: int, j: int) -> NDArray[np.float64]:
    """Rotation in the (i, j) coordinate plane: ``R[i, i] = R[j, j] = cos``, ``R[j, i] = sin = -R[i, j]``."""
    theta = _angles(angle, degrees)
    c, s = np.cos(theta), np.sin(theta)
    R = np.zeros(theta.shape + (3, 3))
    R[..., 3 - i - j, 3 - i - j] = 1.0
    R[..., i, i] = c
    R[..., j, j] = c
    R[..., j, i] = s
    R[..., i, j] = -s
    return R


def Rx(angle: ArrayLike, *, degrees: bool = False) -> NDArray[np.float64]:
    """Rotation about +X by ``angle``: ``[[1, 0, 0], [0, c, -s], [0, s, c]]`` (the textbook's Fig. 2.4).

    Parameters
    ----------
    angle : array-like, shape (...)
        Radians (degrees with ``degrees=True``).

    Returns
    -------
    R : (..., 3, 3) float64
        The top-left 3x3 block of the book's 4x4 ``R_x(α)``; ``transform_from(R, 0)`` gives the 4x4.
    """
    return _axis_rotation(angle, degrees, 1, 2)


def Ry(angle: ArrayLike, *, degrees: bool = False) -> NDArray[np.float64]:
    """Rotation about +Y by ``angle``: ``[[c, 0, s], [0, 1, 0], [-s, 0, c]]`` (Fig. 2.4); (..., 3, 3) float64."""
    return _axis_rotation(angle, degrees, 2, 0)


def Rz(angle: ArrayLike, *, degrees: bool = False) -> NDArray[np.float64]:
    """Rotation about +Z by ``angle``: ``[[c, -s, 0], [s, c, 0], [0, 0, 1]]`` (Fig. 2.4); (..., 3, 3) float64.

    The book's roll-pitch-yaw ``R = Rz(γ) Ry(β) Rx(α)`` is ``matrix_from_euler((α, β, γ), "xyz")``
    (lowercase: extrinsic axes; docs/CONVENTIONS.md).
    """
    return _axis_rotation(angle, degrees, 0, 1)
