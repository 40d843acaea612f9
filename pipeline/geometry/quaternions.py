"""Unit quaternions: Hamilton algebra, rotation vectors and axis-angle, lerp / nlerp / slerp.

Conventions (docs/CONVENTIONS.md):

- Hamilton quaternions, **scalar first** ``q = (w, x, y, z) = (cos(θ/2), sin(θ/2) n)``, rotating
  actively: ``v_a = q_a_b v_b q_a_b*``. scipy and TUM files are scalar last: convert at the
  boundary, e.g. ``q[..., [1, 2, 3, 0]]``.
- The exponential maps (``quaternion_from_rotvec``, ``quaternion_from_axis_angle``) return
  ``cos(θ/2)`` as it is, so ``w < 0`` for ``θ > π``; conversions that *read* a rotation
  (``pipeline.geometry.rotations.quaternion_from_matrix``,
  ``pipeline.geometry.euler.quaternion_from_euler``) return the canonical sign ``w >= 0``.
- Rotation vectors (axis-angle, the so(3) coordinates) are ``φ = θ n``, θ in radians.

Every function takes one item or a batch over leading dimensions, with numpy broadcasting
between its arguments.

Validation: public functions raise ``ValueError`` naming the argument (and the index of the
first bad item in a batch) and its value, for a wrong shape, NaN/inf, a zero quaternion
(norm < 1e-12), and, where a rotation is required, a quaternion whose norm is off 1 by more than
``UNIT_TOLERANCE`` (1e-6; such input is renormalised, anything worse is a bug upstream: call
``normalize_quaternion`` on purpose).
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.checks import as_array as _as_array
from pipeline.checks import first_index as _first_index
from pipeline.checks import format_value as _format_value
from pipeline.checks import label as _label

__all__ = [
    "UNIT_TOLERANCE",
    "ZERO_NORM",
    "check_quaternion",
    "normalize_quaternion",
    "canonical_quaternion",
    "quaternion_multiply",
    "quaternion_conjugate",
    "quaternion_inverse",
    "quaternion_rotate",
    "quaternion_left_matrix",
    "quaternion_right_matrix",
    "quaternion_from_rotvec",
    "rotvec_from_quaternion",
    "quaternion_from_axis_angle",
    "axis_angle_from_quaternion",
    "lerp",
    "nlerp",
    "slerp",
]

UNIT_TOLERANCE = 1e-6
"""A quaternion that must be unit may have ``abs(|q| - 1) <= UNIT_TOLERANCE``."""
ZERO_NORM = 1e-12
"""Quaternions (and axes) shorter than this have no direction: rejected."""


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------

def check_quaternion(q: ArrayLike, name: str = "q", *, unit: bool = True) -> NDArray[np.float64]:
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

def _unit_quaternion(q: ArrayLike, name: str) -> NDArray[np.float64]:
    """Validated unit quaternion, renormalised to full precision."""
    q = check_quaternion(q, name, unit=True)
    return q / np.sqrt(np.sum(q * q, axis=-1, keepdims=True))


def normalize_quaternion(q: ArrayLike) -> NDArray[np.float64]:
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


def canonical_quaternion(q: ArrayLike) -> NDArray[np.float64]:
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


def _canonical(q: NDArray[np.float64]) -> NDArray[np.float64]:
    # The first non-zero component (in w, x, y, z order) is made positive.
    first_nonzero = np.argmax(q != 0, axis=-1)[..., None]
    flip = np.take_along_axis(q, first_nonzero, axis=-1) < 0
    return np.where(flip, -q, q)


# --------------------------------------------------------------------------------------------
# Quaternion algebra
# --------------------------------------------------------------------------------------------

def _qmul(p: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.float64]:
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


def _conj(q: NDArray[np.float64]) -> NDArray[np.float64]:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quaternion_multiply(q1: ArrayLike, q2: ArrayLike) -> NDArray[np.float64]:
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


def quaternion_conjugate(q: ArrayLike) -> NDArray[np.float64]:
    """Conjugate ``q* = (w, -x, -y, -z)``; for a unit quaternion, the inverse rotation.

    Parameters
    ----------
    q : array-like, shape (..., 4)

    Returns
    -------
    q_conj : (..., 4) float64
    """
    return _conj(_as_array(q, "q", (4,)))


def quaternion_inverse(q: ArrayLike) -> NDArray[np.float64]:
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


def quaternion_rotate(q: ArrayLike, v: ArrayLike, *, unit: bool = True) -> NDArray[np.float64]:
    """Rotate vectors: the vector part of ``q [0, v] q*`` (the textbook's Theorem 2.3).

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Quaternions (w, x, y, z): unit (to 1e-6, renormalised) by default; with ``unit=False`` any
        non-zero quaternion, used as given.
    v : array-like, shape (..., 3)
        Vectors, broadcast against ``q``'s batch.
    unit : bool
        False: the sandwich ``q [0, v] q*`` of a quaternion of any norm, which is
        ``|q|^2 R(q / |q|) v`` (rotated and scaled by ``|q|^2``), e.g. for the un-normalised
        ``Lerp`` of exercise 2.4 #4 (eq. 2.4). Note ``q*``, not ``q^-1``: ``q [0, v] q^-1``
        would be the rotation alone.

    Returns
    -------
    v_rotated : (..., 3) float64
        ``|q|^2 v + 2 w (u x v) + 2 u x (u x v)`` with ``u`` the vector part (the expanded
        sandwich; ``|q|^2 = 1`` for ``unit=True``).
    """
    if unit:
        q = _unit_quaternion(q, "q")
    else:
        q = check_quaternion(q, "q", unit=False)
    v = _as_array(v, "v", (3,))
    w, u = q[..., :1], q[..., 1:]
    uv = np.cross(u, v)
    twice = 2.0 * (w * uv + np.cross(u, uv))
    if unit:
        return v + twice
    return np.sum(q * q, axis=-1, keepdims=True) * v + twice


def quaternion_left_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """The matrix ``L(q)`` of left multiplication: ``q p = L(q) p`` (the textbook's note to eq. 2.2).

    ``L(q) = [[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]]``.

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Quaternions (w, x, y, z), any norm.

    Returns
    -------
    L : (..., 4, 4) float64
        ``L(q) @ p`` equals ``quaternion_multiply(q, p)`` for p as a column (w, x, y, z).
    """
    q = _as_array(q, "q", (4,))
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([np.stack([w, -x, -y, -z], -1), np.stack([x, w, -z, y], -1),
                     np.stack([y, z, w, -x], -1), np.stack([z, -y, x, w], -1)], -2)


def quaternion_right_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """The matrix ``R(q)`` of right multiplication: ``p q = R(q) p`` (the textbook's note to eq. 2.2).

    ``R(q) = [[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]]``: the vector part's
    cross-product block is transposed relative to :func:`quaternion_left_matrix` (``v x u`` changes
    sign with the order), so ``L(q) R(q') = R(q') L(q)`` (left and right products commute).

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Quaternions (w, x, y, z), any norm.

    Returns
    -------
    R : (..., 4, 4) float64
        ``R(q) @ p`` equals ``quaternion_multiply(p, q)``.
    """
    q = _as_array(q, "q", (4,))
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([np.stack([w, -x, -y, -z], -1), np.stack([x, w, z, -y], -1),
                     np.stack([y, -z, w, x], -1), np.stack([z, y, -x, w], -1)], -2)


# --------------------------------------------------------------------------------------------
# Rotation vectors and axis-angle
# --------------------------------------------------------------------------------------------

def _sinc(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """sin(x) / x, exact at 0 (unnormalised, unlike np.sinc)."""
    x = np.asarray(x, dtype=np.float64)
    out = np.ones_like(x)
    np.divide(np.sin(x), x, out=out, where=x != 0)
    return out


def quaternion_from_rotvec(rotvec: ArrayLike) -> NDArray[np.float64]:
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


def rotvec_from_quaternion(q: ArrayLike) -> NDArray[np.float64]:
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


def _rotvec_from_unit_quaternion(q: NDArray[np.float64]) -> NDArray[np.float64]:
    q = _canonical(q)
    w, v = q[..., 0], q[..., 1:]
    n = np.sqrt(np.sum(v * v, axis=-1))
    theta = 2.0 * np.arctan2(n, w)
    small = n < 1e-3 * w  # w > 0.99 there, so x = n / w is well defined
    x2 = np.where(small, (n / np.where(small, w, 1.0)) ** 2, 0.0)
    scale_small = 2.0 * (1.0 - x2 / 3.0 + x2 * x2 / 5.0) / np.where(small, w, 1.0)
    scale = np.where(small, scale_small, theta / np.where(small, 1.0, n))
    return scale[..., None] * v

def quaternion_from_axis_angle(axis: ArrayLike, angle: ArrayLike) -> NDArray[np.float64]:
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


def axis_angle_from_quaternion(q: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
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
# Interpolation
# --------------------------------------------------------------------------------------------

def lerp(q0: ArrayLike, q1: ArrayLike, t: ArrayLike, shortest: bool = True) -> NDArray[np.float64]:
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


def nlerp(q0: ArrayLike, q1: ArrayLike, t: ArrayLike, shortest: bool = True) -> NDArray[np.float64]:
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


def slerp(q0: ArrayLike, q1: ArrayLike, t: ArrayLike, shortest: bool = True) -> NDArray[np.float64]:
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
    # temporaries and no BLAS call (a matrix product here would start threads for little work).
    out = np.empty(angle.shape + (4,))
    for k in range(4):
        np.add(cos * q0[..., k], sin * m[..., k], out=out[..., k])
    return out
