"""The pinhole camera: intrinsics, OpenCV lens distortion, project / unproject, look_at.

Conventions (docs/CONVENTIONS.md is the contract)
------------------------------------------------------
Camera axes
    OpenCV: +X right, +Y down, +Z forward along the optical axis. A camera-frame point
    ``P_cam = R P_world + t`` (``T_cam_world = [[R, t], [0, 1]]``, the textbook extrinsic) images at
    ``z (u, v, 1)^T = K d(P_cam / z)`` where ``d`` is the lens distortion acting on normalized
    coordinates ``(x, y) = (X / Z, Y / Z)``.
Pixels
    ``(u, v)`` = (column, row), integer values at pixel centres; pixel (row i, column j) covers
    ``u in [j - 0.5, j + 0.5]``. A centred principal point is ``cx = (W - 1) / 2``.
    ``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` with skew ``s = 0`` unless given.
Depth
    ``z`` is the coordinate along the optical axis (metres), not the distance along the ray.
Distortion
    OpenCV's Brown-Conrady model (calib3d ``projectPoints``), coefficients
    ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``: with ``r2 = x^2 + y^2``,

        g  = (1 + k1 r2 + k2 r2^2 + k3 r2^3) / (1 + k4 r2 + k5 r2^2 + k6 r2^3)   (rational radial)
        xd = x g + 2 p1 x y + p2 (r2 + 2 x^2)                                    (tangential)
        yd = y g + p1 (r2 + 2 y^2) + 2 p2 x y

    The model is only one-to-one inside some radius (beyond it the radial term folds back):
    ``undistort_normalized`` returns NaN where Newton's method finds no preimage on the inner,
    orientation-preserving branch.

The OpenGL / pyrender / nerfstudio boundary and per-pixel rays live in
:mod:`pipeline.geometry.conventions`.

Resizing
    An image resized by ``s`` (per axis) has ``fx' = s fx`` and ``cx' = s (cx + 0.5) - 0.5``:
    the image *corner* scales, not the first pixel centre (:meth:`Intrinsics.resized`).
"""
from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.errors import CamloopError

__all__ = [
    "Intrinsics",
    "distort_normalized",
    "undistort_normalized",
    "project_points_cam",
    "project",
    "unproject",
    "pixel_grid",
    "look_at",
    "look_at_degeneracy",
]

MAX_IMAGE_SIDE = 16384
# Points per block in the vectorised kernels: a block's ~10 float64 temporaries (256 kB each)
# stay in L2 cache, where a chain of numpy ops over whole 1e6-point columns streams from DRAM
# (measured 2.4x faster on project; Python overhead per block is negligible).
_BLOCK = 32768
DISTORTION_LENGTHS = (4, 5, 8)
_DISTORTION_NAMES = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")


# ----------------------------------------------------------------------------- validation helpers

def _fmt(value: Any) -> str:
    """The value as an error message shows it (numpy scalars print like Python numbers)."""
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, np.ndarray):
        return np.array2string(value, threshold=12, precision=6)
    return str(value)


def _fail(field_name: str, message: str, value: Any) -> CamloopError:
    return CamloopError(f"{message}, got {_fmt(value)}", field=field_name)


def _check_side(value: Any, name: str) -> int:
    """An image side: an int (not bool) in [1, MAX_IMAGE_SIDE]."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise _fail(name, "must be a positive integer", value)
    if not 1 <= int(value) <= MAX_IMAGE_SIDE:
        raise _fail(name, f"must be an integer in [1, {MAX_IMAGE_SIDE}]", value)
    return int(value)


def _check_real(value: Any, name: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _fail(name, "must be a number", value)
    value_f = float(value)
    if not math.isfinite(value_f):
        raise _fail(name, "must be finite", value)
    if positive and not value_f > 0.0:
        raise _fail(name, "must be > 0", value)
    return value_f


def _check_distortion(distortion: Any, name: str = "distortion") -> tuple[float, ...] | None:
    """OpenCV coefficients as a tuple of 4, 5 or 8 floats; None (or all zero) -> None."""
    if distortion is None:
        return None
    try:
        values = np.asarray(distortion, dtype=np.float64)
    except (TypeError, ValueError):
        raise _fail(name, "must be a list of numbers", distortion) from None
    if values.ndim != 1:
        raise _fail(name, "must be a flat list of 4, 5 or 8 numbers (k1, k2, p1, p2[, k3[, k4, k5, k6]])",
                    distortion)
    if values.size == 0:
        return None
    if values.size not in DISTORTION_LENGTHS:
        raise _fail(name, f"must have 4, 5 or 8 coefficients (k1, k2, p1, p2[, k3[, k4, k5, k6]]), "
                          f"not {values.size}", list(distortion))
    if not np.isfinite(values).all():
        raise _fail(name, "must be finite", list(distortion))
    if not values.any():
        return None
    return tuple(float(v) for v in values)


def _distortion8(distortion: Any, name: str = "distortion") -> tuple[float, ...] | None:
    """Coefficients padded to OpenCV's 8 (k1, k2, p1, p2, k3, k4, k5, k6), or None."""
    coeffs = _check_distortion(distortion, name)
    if coeffs is None:
        return None
    return coeffs + (0.0,) * (8 - len(coeffs))


def _check_array(values: Any, name: str, width: int) -> np.ndarray:
    """(N, width) finite float64 (a single (width,) row is accepted as N = 1)."""
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a numeric (N, {width}) array, got {_fmt(values)}") from None
    if arr.ndim == 1 and arr.shape[0] == width:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"{name}: must have shape (N, {width}), got shape {arr.shape}")
    _check_finite_array(arr, name)
    return arr


def _check_finite_array(arr: np.ndarray, name: str) -> None:
    # One cheap reduction first: a finite sum proves every entry finite (overflow can only
    # make it non-finite, and then the exact per-entry test below decides).
    if arr.size and not np.isfinite(np.add.reduce(arr, axis=None)):
        bad = ~np.isfinite(arr)
        if bad.any():
            first = tuple(int(i) for i in np.argwhere(bad)[0])
            where = first if arr.ndim > 1 else first[0]
            raise ValueError(f"{name}: must be finite, got {arr[first]} at index {where}")


def _check_transform(T: Any, name: str) -> np.ndarray:
    """(..., 4, 4) finite float64 homogeneous matrices."""
    arr = np.asarray(T, dtype=np.float64)
    if arr.ndim < 2 or arr.shape[-2:] != (4, 4):
        raise ValueError(f"{name}: must have shape (..., 4, 4), got shape {arr.shape}")
    _check_finite_array(arr, name)
    return arr


def _check_vectors(v: Any, name: str) -> np.ndarray:
    arr = np.asarray(v, dtype=np.float64)
    if arr.ndim < 1 or arr.shape[-1] != 3:
        raise ValueError(f"{name}: must have shape (3,) or (..., 3), got shape {arr.shape}")
    _check_finite_array(arr, name)
    return arr


# ----------------------------------------------------------------------------- intrinsics

@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics with optional OpenCV lens distortion (pixel centres at integers).

    Parameters
    ----------
    width, height : int
        Image size in pixels, each in [1, 16384].
    fx, fy : float
        Focal lengths in pixels, > 0.
    cx, cy : float
        Principal point in pixels, with integer values at pixel centres (centred: (W - 1) / 2).
    distortion : sequence of 4, 5 or 8 floats or None
        OpenCV order ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``; stored as a tuple of floats,
        or None when absent or all zero.
    skew : float
        ``K[0, 1]``; 0 unless given.

    Raises
    ------
    CamloopError (a ValueError)
        Naming the field and the value, e.g. ``fx: must be > 0, got -3``; ``err.field`` is the
        field name, so a caller can prefix its own key path (``camera.fx``).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] | None = None
    skew: float = field(default=0.0)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "width", _check_side(self.width, "width"))
        set_(self, "height", _check_side(self.height, "height"))
        set_(self, "fx", _check_real(self.fx, "fx", positive=True))
        set_(self, "fy", _check_real(self.fy, "fy", positive=True))
        set_(self, "cx", _check_real(self.cx, "cx"))
        set_(self, "cy", _check_real(self.cy, "cy"))
        set_(self, "skew", _check_real(self.skew, "skew"))
        set_(self, "distortion", _check_distortion(self.distortion))

    # -- derived quantities
    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 camera matrix ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` (a fresh copy)."""
        return np.array([[self.fx, self.skew, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def has_distortion(self) -> bool:
        return self.distortion is not None

    @property
    def fov_x_deg(self) -> float:
        """Horizontal field of view (degrees) across the full image, corner to corner of pixels."""
        return math.degrees(2.0 * math.atan(self.width / (2.0 * self.fx)))

    @property
    def fov_y_deg(self) -> float:
        """Vertical field of view (degrees) across the full image."""
        return math.degrees(2.0 * math.atan(self.height / (2.0 * self.fy)))

    # -- constructors
    @classmethod
    def from_fov(cls, width: int, height: int, fov_x_deg: float, fov_y_deg: float | None = None,
                 distortion: Sequence[float] | None = None) -> Intrinsics:
        """Intrinsics of a centred camera with the given field of view (degrees).

        ``fx = W / (2 tan(fov_x / 2))`` (the fov spans the W pixels, edge to edge); square
        pixels (``fy = fx``) when ``fov_y_deg`` is omitted; ``cx = (W - 1) / 2``, ``cy = (H - 1) / 2``.
        """
        width = _check_side(width, "width")
        height = _check_side(height, "height")
        fx = width / (2.0 * math.tan(math.radians(_check_fov(fov_x_deg, "fov_x_deg")) / 2.0))
        if fov_y_deg is None:
            fy = fx
        else:
            fy = height / (2.0 * math.tan(math.radians(_check_fov(fov_y_deg, "fov_y_deg")) / 2.0))
        return cls(width, height, fx, fy, (width - 1) / 2.0, (height - 1) / 2.0, distortion=distortion)

    @classmethod
    def from_K(cls, K: Any, width: int, height: int,
               distortion: Sequence[float] | None = None) -> Intrinsics:
        """Intrinsics from a (3, 3) camera matrix ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]``."""
        K = np.asarray(K, dtype=np.float64)
        if K.shape != (3, 3) or not np.isfinite(K).all() or K[1, 0] != 0 or K[2, 0] != 0 \
                or K[2, 1] != 0 or K[2, 2] != 1:
            raise ValueError(f"K: must be a finite (3, 3) [[fx, s, cx], [0, fy, cy], [0, 0, 1]], "
                             f"got {_fmt(K)}")
        return cls(width, height, K[0, 0], K[1, 1], K[0, 2], K[1, 2], distortion=distortion,
                   skew=K[0, 1])

    def resized(self, width: int, height: int) -> Intrinsics:
        """Intrinsics of the same camera for the image resized to ``width x height``.

        Exact per axis (scale ``sx = width / self.width``): ``fx' = sx fx``, ``skew' = sx skew``,
        ``cx' = sx (cx + 0.5) - 0.5`` (the image corner, at -0.5, is what scales). Distortion acts
        on normalized coordinates and is unchanged.
        """
        width = _check_side(width, "width")
        height = _check_side(height, "height")
        sx = width / self.width
        sy = height / self.height
        return Intrinsics(width, height, sx * self.fx, sy * self.fy,
                          sx * (self.cx + 0.5) - 0.5, sy * (self.cy + 0.5) - 0.5,
                          distortion=self.distortion, skew=sx * self.skew)

    # -- camera.json
    def to_dict(self) -> dict[str, Any]:
        """The camera.json fields: width, height, fx, fy, cx, cy, skew, distortion (list, [] if
        none), model ("OPENCV" with distortion, else "PINHOLE")."""
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "skew": self.skew,
            "distortion": list(self.distortion) if self.distortion else [],
            "model": "OPENCV" if self.distortion else "PINHOLE",
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Intrinsics:
        """Inverse of :meth:`to_dict`. Extra keys (depth_scale, conventions, ...) are ignored;
        skew, distortion and model are optional. Raises CamloopError naming the key."""
        if not isinstance(d, Mapping):
            raise CamloopError(f"must be a mapping, got {_fmt(d)}")
        for key in ("width", "height", "fx", "fy", "cx", "cy"):
            if key not in d:
                raise CamloopError("missing (need width, height, fx, fy, cx, cy)", field=key)
        model = d.get("model", None)
        if model is not None and model not in ("OPENCV", "PINHOLE"):
            raise _fail("model", 'must be "OPENCV" or "PINHOLE"', model)
        intr = cls(d["width"], d["height"], d["fx"], d["fy"], d["cx"], d["cy"],
                   distortion=d.get("distortion", None), skew=d.get("skew", 0.0))
        if model == "PINHOLE" and intr.distortion is not None:
            raise _fail("model", 'is "PINHOLE" but distortion is not zero', list(intr.distortion))
        return intr


def _check_fov(value: Any, name: str) -> float:
    value_f = _check_real(value, name)
    if not 0.0 < value_f < 180.0:
        raise _fail(name, "must be in (0, 180) degrees", value)
    return value_f


def _check_intrinsics(intr: Any, name: str = "intrinsics") -> Intrinsics:
    if not isinstance(intr, Intrinsics):
        raise ValueError(f"{name}: must be an Intrinsics, got {type(intr).__name__}")
    return intr


# ----------------------------------------------------------------------------- distortion

def _distort_columns_inplace(x: np.ndarray, y: np.ndarray, k8: tuple[float, ...]) -> None:
    """Overwrite normalized x, y (contiguous float64 (N,)) with OpenCV's distorted xd, yd.

    Horner evaluation of the rational radial term and the tangential term, with three
    reused scratch buffers (no per-operation temporaries).
    """
    k1, k2, p1, p2, k3, k4, k5, k6 = k8
    r2 = np.multiply(x, x)
    tmp = np.multiply(y, y)
    r2 += tmp
    radial = np.multiply(r2, k3)           # g = 1 + r2 (k1 + r2 (k2 + r2 k3))
    radial += k2
    radial *= r2
    radial += k1
    radial *= r2
    radial += 1.0
    if k4 or k5 or k6:                      # rational model: g /= 1 + r2 (k4 + r2 (k5 + r2 k6))
        np.multiply(r2, k6, out=tmp)
        tmp += k5
        tmp *= r2
        tmp += k4
        tmp *= r2
        tmp += 1.0
        radial /= tmp
    if p1 or p2:
        # dy0 = p1 (r2 + 2 y^2), dx0 = p2 (r2 + 2 x^2), then both get the 2xy term.
        np.multiply(y, y, out=tmp)
        tmp *= 2.0
        tmp += r2
        tmp *= p1
        dx = np.multiply(x, x)
        dx *= 2.0
        dx += r2
        dx *= p2
        xy2 = r2                            # r2 no longer needed: reuse it for 2 x y
        np.multiply(x, y, out=xy2)
        xy2 *= 2.0
        x *= radial
        x += dx
        y *= radial
        y += tmp
        np.multiply(xy2, p1, out=dx)
        x += dx
        np.multiply(xy2, p2, out=tmp)
        y += tmp
    else:
        x *= radial
        y *= radial


def _distort_with_jacobian(x: np.ndarray, y: np.ndarray, k8: tuple[float, ...]):
    """Distorted (xd, yd) and the symmetric Jacobian (j11, j12 = j21, j22) of the OpenCV model."""
    k1, k2, p1, p2, k3, k4, k5, k6 = k8
    r2 = x * x + y * y
    a = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    da = k1 + r2 * (2.0 * k2 + r2 * (3.0 * k3))           # d a / d r2
    if k4 or k5 or k6:
        b = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
        db = k4 + r2 * (2.0 * k5 + r2 * (3.0 * k6))
        g = a / b
        dg = (da * b - a * db) / (b * b)                  # quotient rule
    else:
        g, dg = a, da
    xy = x * y
    xd = x * g + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x)
    yd = y * g + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * xy
    # d r2 / dx = 2x: the radial part contributes g + 2 x^2 g' (diagonal) and 2 x y g'.
    j11 = g + 2.0 * x * x * dg + 2.0 * p1 * y + 6.0 * p2 * x
    j12 = 2.0 * xy * dg + 2.0 * p1 * x + 2.0 * p2 * y
    j22 = g + 2.0 * y * y * dg + 6.0 * p1 * y + 2.0 * p2 * x
    return xd, yd, j11, j12, j22


def distort_normalized(xy: Any, distortion: Any) -> np.ndarray:
    """Apply OpenCV's lens distortion to normalized image coordinates.

    Parameters
    ----------
    xy : (N, 2) float64
        Undistorted normalized coordinates ``(X / Z, Y / Z)``.
    distortion : sequence of 4, 5 or 8 floats or None
        ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])`` (OpenCV order); None = no distortion.

    Returns
    -------
    xy_distorted : (N, 2) float64
        ``(xd, yd)`` of the module docstring's formula (cv2.projectPoints' model).
    """
    k8 = _distortion8(distortion)
    xy = _check_array(xy, "xy", 2)
    if k8 is None:
        return xy.copy()
    cols = np.array(xy.T)                                   # (2, N): contiguous x and y rows
    for start in range(0, cols.shape[1], _BLOCK):
        block = cols[:, start:start + _BLOCK]
        _distort_columns_inplace(block[0], block[1], k8)
    return cols.T.copy()


def undistort_normalized(xy: Any, distortion: Any, iterations: int = 30) -> np.ndarray:
    """Invert OpenCV's lens distortion on normalized coordinates (damped Newton, vectorised).

    Solves ``distort(p) = xy`` per point by Newton's method with the analytic 2x2 Jacobian and
    step halving (a step is kept only if it lowers the residual), starting from ``p = xy``, which
    keeps the iterate on the inner branch of the model. Converged points agree to ~1e-15 in
    normalized coordinates (where the model is invertible); OpenCV's ``undistortPoints`` uses a
    fixed-point iteration that needs far more steps for strong distortion.

    Parameters
    ----------
    xy : (N, 2) float64
        Distorted normalized coordinates ``((u - cx - s yd) / fx, (v - cy) / fy)``.
    distortion : sequence of 4, 5 or 8 floats or None
        OpenCV order; None returns a copy of ``xy``.
    iterations : int
        Maximum Newton iterations (typically 3-6 are used).

    Returns
    -------
    xy_undistorted : (N, 2) float64
        NaN for points with no preimage on the invertible branch: Newton did not reach a
        residual below ``1e-10 (1 + |xy|)`` or the Jacobian there is not positive (the model
        has folded over).
    """
    k8 = _distortion8(distortion)
    xy = _check_array(xy, "xy", 2)
    if isinstance(iterations, bool) or not isinstance(iterations, numbers.Integral) or iterations < 1:
        raise ValueError(f"iterations: must be a positive integer, got {_fmt(iterations)}")
    if k8 is None:
        return xy.copy()
    out = np.empty_like(xy)
    for start in range(0, xy.shape[0], _BLOCK):
        block = xy[start:start + _BLOCK]
        out[start:start + _BLOCK] = _undistort_block(np.ascontiguousarray(block[:, 0]),
                                                     np.ascontiguousarray(block[:, 1]), k8, int(iterations))
    return out


def _undistort_block(xd_t: np.ndarray, yd_t: np.ndarray, k8: tuple[float, ...],
                     iterations: int) -> np.ndarray:
    """Damped Newton for one block of distorted normalized points -> (n, 2), NaN if no preimage."""
    n = xd_t.shape[0]
    scale = 1.0 + np.hypot(xd_t, yd_t)
    tol_done = (4.0 * np.finfo(np.float64).eps * scale) ** 2       # squared residual: converged
    tol_valid = (1e-10 * scale) ** 2                                # squared residual: accepted

    # Working set: full arrays at first; compacted once fewer than half the points still iterate.
    idx = None                                                      # None: the working set is all
    tx, ty, tol_w = xd_t, yd_t, tol_done
    x, y = xd_t.copy(), yd_t.copy()
    with np.errstate(all="ignore"):
        fx_, fy_, j11, j12, j22 = _distort_with_jacobian(x, y, k8)
        rx, ry = fx_ - tx, fy_ - ty
        res = rx * rx + ry * ry
    # Start on the inner (monotonic) branch: where the map already folds at the first guess
    # (strong distortion near the image corners), Newton would settle on an outer-branch preimage
    # (det J < 0) and the point would be reported as having none. Pull such guesses towards the
    # centre, where the Jacobian is the identity, until it is positive.
    for _pull in range(60):
        outer = ~(j11 * j22 - j12 * j12 > 0.0)
        if not outer.any():
            break
        x[outer] *= 0.8
        y[outer] *= 0.8
        with np.errstate(all="ignore"):
            f_o = _distort_with_jacobian(x[outer], y[outer], k8)
        for buf, val in zip((fx_, fy_, j11, j12, j22), f_o):
            buf[outer] = val
    with np.errstate(all="ignore"):
        rx, ry = fx_ - tx, fy_ - ty
        res = rx * rx + ry * ry
    res[~np.isfinite(res)] = np.inf
    stuck = np.zeros(n, dtype=bool)
    full = [np.empty(n) for _ in range(6)]                          # x, y, res, j11, j12, j22

    for _ in range(iterations):
        go = (res > tol_w) & ~stuck
        n_go = int(np.count_nonzero(go))
        if n_go == 0:
            break
        if n_go < go.size // 2:                                     # retire finished points
            where = slice(None) if idx is None else idx
            for buf, val in zip(full, (x, y, res, j11, j12, j22)):
                buf[where] = val
            idx = np.flatnonzero(go) if idx is None else idx[go]
            x, y, rx, ry, res, j11, j12, j22, tx, ty, tol_w = (
                a[go] for a in (x, y, rx, ry, res, j11, j12, j22, tx, ty, tol_w))
            stuck = stuck[go]
            go = np.ones(n_go, dtype=bool)
        with np.errstate(all="ignore"):
            det = j11 * j22 - j12 * j12
            sx = (j12 * ry - j22 * rx) / det                        # Newton step -J^-1 r (J symmetric)
            sy = (j12 * rx - j11 * ry) / det
            if n_go < go.size:
                sx[~go] = 0.0
                sy[~go] = 0.0
            xn, yn = x + sx, y + sy
            fxn, fyn, b11, b12, b22 = _distort_with_jacobian(xn, yn, k8)
            rxn, ryn = fxn - tx, fyn - ty
            rn = rxn * rxn + ryn * ryn
        ok = rn < res                                               # False for NaN as well
        fail = np.flatnonzero(go & ~ok)
        t = 1.0
        for _halving in range(40):                                  # damping: halve failed steps
            if fail.size == 0:
                break
            t *= 0.5
            with np.errstate(all="ignore"):
                xs, ys = x[fail] + t * sx[fail], y[fail] + t * sy[fail]
                fxs, fys, c11, c12, c22 = _distort_with_jacobian(xs, ys, k8)
                rxs, rys = fxs - tx[fail], fys - ty[fail]
                rs = rxs * rxs + rys * rys
            better = rs < res[fail]
            hit = fail[better]
            for buf, val in zip((xn, yn, rxn, ryn, b11, b12, b22, rn), (xs, ys, rxs, rys, c11, c12, c22, rs)):
                buf[hit] = val[better]
            ok[hit] = True
            fail = fail[~better]
        stuck[fail] = True                                          # no descent: at rounding level or stuck
        for buf, val in zip((x, y, rx, ry, j11, j12, j22, res), (xn, yn, rxn, ryn, b11, b12, b22, rn)):
            np.copyto(buf, val, where=ok)

    if idx is None:
        x_all, y_all, res_all, j11_all, j12_all, j22_all = x, y, res, j11, j12, j22
    else:
        for buf, val in zip(full, (x, y, res, j11, j12, j22)):
            buf[idx] = val
        x_all, y_all, res_all, j11_all, j12_all, j22_all = full
    det_all = j11_all * j22_all - j12_all * j12_all
    out = np.stack([x_all, y_all], axis=1)
    out[~(res_all <= tol_valid) | ~(det_all > 0.0)] = np.nan
    return out

# ----------------------------------------------------------------------------- projection

def _project_block(x: np.ndarray, y: np.ndarray, z: np.ndarray, intr: Intrinsics,
                   k8: tuple[float, ...] | None, uv: np.ndarray) -> None:
    """Pixels of one block of camera-frame columns x, y, z (contiguous (n,); x and y are
    overwritten) written into ``uv`` (n, 2); NaN where z <= 0."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_z = np.divide(1.0, z)
        x *= inv_z
        y *= inv_z
    if k8 is not None:
        with np.errstate(over="ignore", invalid="ignore"):
            _distort_columns_inplace(x, y, k8)
    # u = fx xd + s yd + cx, v = fy yd + cy (x becomes u, y becomes v, then one interleaving copy).
    x *= intr.fx
    if intr.skew:
        np.multiply(y, intr.skew, out=inv_z)
        x += inv_z
    x += intr.cx
    y *= intr.fy
    y += intr.cy
    behind = z <= 0.0
    if behind.any():
        x[behind] = np.nan
        y[behind] = np.nan
    uv[:, 0] = x
    uv[:, 1] = y


def project_points_cam(points_cam: Any, intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Project camera-frame points (OpenCV axes) to pixels.

    Parameters
    ----------
    points_cam : (N, 3) float64
        Points in the camera frame, +Z forward.
    intrinsics : Intrinsics

    Returns
    -------
    uv : (N, 2) float64
        Pixel coordinates (u = column, v = row, integers at pixel centres), distorted with
        OpenCV's model when ``intrinsics.distortion`` is set. Points with ``z <= 0`` (on or
        behind the camera plane) get NaN: they have no image.
    z : (N,) float64
        Depth along the optical axis.
    """
    intr = _check_intrinsics(intrinsics)
    pts = _check_array(points_cam, "points_cam", 3)
    return _project_blocks(pts, None, intr)


def project(points_world: Any, T_cam_world: Any, intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Project world points through the extrinsic ``T_cam_world`` and the intrinsics.

    ``z (u, v, 1)^T = K d((R P + t) / z)`` with ``T_cam_world = [[R, t], [0, 1]]`` and ``d``
    OpenCV's distortion (cv2.projectPoints' formula, with rvec = Rodrigues(R), tvec = t).

    Parameters
    ----------
    points_world : (N, 3) float64
    T_cam_world : (4, 4) float64
        World-to-camera transform (the inverse of the camera pose ``T_world_cam``); the bottom
        row must be ``[0, 0, 0, 1]``.
    intrinsics : Intrinsics

    Returns
    -------
    uv : (N, 2) float64
        Pixels; NaN where ``z <= 0``.
    z : (N,) float64
        Camera-frame depth along the optical axis.
    """
    intr = _check_intrinsics(intrinsics)
    pts = _check_array(points_world, "points_world", 3)
    T = _check_transform(T_cam_world, "T_cam_world")
    if T.shape != (4, 4):
        raise ValueError(f"T_cam_world: must have shape (4, 4), got shape {T.shape}")
    if not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"T_cam_world: bottom row must be [0, 0, 0, 1], got {_fmt(T[3])}")
    return _project_blocks(pts, T, intr)


def _project_blocks(points: np.ndarray, T_cam_world: np.ndarray | None,
                    intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Blockwise (cache-sized) projection of (N, 3) points; T_cam_world None = camera frame."""
    n = points.shape[0]
    uv = np.empty((n, 2))
    z = np.empty(n)
    k8 = _distortion8(intr.distortion)
    for start in range(0, n, _BLOCK):
        stop = min(n, start + _BLOCK)
        if T_cam_world is None:
            cols = np.array(points[start:stop].T)        # (3, n) copy: contiguous x, y, z rows
        else:
            # R @ P^T writes (3, n) with contiguous x, y, z rows (one BLAS call; P^T is a view).
            cols = T_cam_world[:3, :3] @ points[start:stop].T
            cols += T_cam_world[:3, 3:4]
        z[start:stop] = cols[2]
        _project_block(cols[0], cols[1], cols[2], intr, k8, uv[start:stop])
    return uv, z


def unproject(uv: Any, z: Any, intrinsics: Intrinsics) -> np.ndarray:
    """Back-project pixels with depth to camera-frame points (inverse of :func:`project_points_cam`).

    Parameters
    ----------
    uv : (N, 2) float64
        Pixel coordinates (integers at pixel centres), distorted if the intrinsics have distortion
        (undone with :func:`undistort_normalized`).
    z : (N,) float64 or scalar
        Depth along the optical axis (not ray length). Used as given: mask ``z > 0`` (0 = no
        surface) before or after.
    intrinsics : Intrinsics

    Returns
    -------
    points_cam : (N, 3) float64
        ``z (x, y, 1)`` with ``(x, y)`` the undistorted normalized coordinates; NaN rows where
        the distortion cannot be inverted.
    """
    intr = _check_intrinsics(intrinsics)
    uv = _check_array(uv, "uv", 2)
    z_arr = np.asarray(z, dtype=np.float64)
    if z_arr.ndim == 0:
        z_arr = np.full(uv.shape[0], float(z_arr))
    if z_arr.shape != (uv.shape[0],):
        raise ValueError(f"z: must have shape ({uv.shape[0]},) to match uv, got shape {z_arr.shape}")
    _check_finite_array(z_arr, "z")
    y = (uv[:, 1] - intr.cy) / intr.fy
    x = uv[:, 0] - intr.cx
    if intr.skew:
        x -= intr.skew * y
    x /= intr.fx
    if intr.distortion is not None:
        xy = undistort_normalized(np.stack([x, y], axis=1), intr.distortion)
        x, y = xy[:, 0], xy[:, 1]
    points_cam = np.empty((uv.shape[0], 3))
    np.multiply(x, z_arr, out=points_cam[:, 0])
    np.multiply(y, z_arr, out=points_cam[:, 1])
    points_cam[:, 2] = z_arr
    return points_cam


def pixel_grid(width: int, height: int) -> np.ndarray:
    """Pixel centres of a ``width x height`` image, row-major like ``depth.reshape(-1)``.

    Returns
    -------
    uv : (height * width, 2) float64
        Integer values: ``uv[i * width + j] = (j, i)`` (u = column, v = row).
    """
    width = _check_side(width, "width")
    height = _check_side(height, "height")
    uv = np.empty((height, width, 2))
    uv[:, :, 0] = np.arange(width, dtype=np.float64)[None, :]
    uv[:, :, 1] = np.arange(height, dtype=np.float64)[:, None]
    return uv.reshape(-1, 2)


# ----------------------------------------------------------------------------- poses

LOOK_AT_SAME_POINT = 1e-12
"""Relative distance (to max(1, |eye|, |target|)) below which a look-at target equals the eye."""
LOOK_AT_PARALLEL_SIN = 1e-9
"""|sin| of the angle between viewing direction and up below which a look-at has no defined roll."""


def look_at_degeneracy(eye: Any, target: Any, up: Any) -> tuple[np.ndarray, np.ndarray]:
    """Where :func:`look_at` is undefined: masks ``(same, parallel)`` over the broadcast batch.

    ``same``: the target equals the eye (relative to ``max(1, |eye|, |target|)``, ``LOOK_AT_SAME_POINT``);
    ``parallel``: the viewing direction is parallel to ``up`` (``|z x up/|up|| < LOOK_AT_PARALLEL_SIN``,
    not where ``same``). The one rule for every caller (look_at, the scene loader, the trajectory
    samplers), so a check before ``look_at`` fires exactly when ``look_at`` would.

    Parameters
    ----------
    eye, target, up : (..., 3) float64, broadcast together (unchecked: finite numbers expected)

    Returns
    -------
    same, parallel : (...) bool
    """
    eye, target, up = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (eye, target, up)))
    forward = target - eye
    dist = np.linalg.norm(forward, axis=-1)
    scale = np.maximum(1.0, np.maximum(np.linalg.norm(eye, axis=-1), np.linalg.norm(target, axis=-1)))
    same = dist <= LOOK_AT_SAME_POINT * scale
    with np.errstate(invalid="ignore", divide="ignore"):
        sin = np.linalg.norm(np.cross(forward / dist[..., None], up / np.linalg.norm(up, axis=-1)[..., None]),
                             axis=-1)
    parallel = ~same & (sin < LOOK_AT_PARALLEL_SIN)
    return same, parallel


def look_at(eye: Any, target: Any, up: Any = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera pose looking from ``eye`` at ``target`` (OpenCV axes), upright with respect to ``up``.

    Columns of R: z = (target - eye) / |target - eye| (forward), x = z x up / |z x up| (right,
    horizontal), y = z x x (down in the image: minus ``up`` projected on the image plane).

    Parameters
    ----------
    eye, target : (3,) or (..., 3) float64
        Camera centre and the point it looks at (broadcast together for a batch).
    up : (3,) or (..., 3) float64
        World up direction (+Z by convention).

    Returns
    -------
    T_world_cam : (4, 4) or (..., 4, 4) float64

    Raises
    ------
    ValueError
        ``target`` equal to ``eye``, ``up`` zero, or the viewing direction parallel to ``up``
        (``|z x up| < 1e-9 |up|``).
    """
    eye = _check_vectors(eye, "eye")
    target = _check_vectors(target, "target")
    up = _check_vectors(up, "up")
    eye, target, up = np.broadcast_arrays(eye, target, up)
    forward = target - eye
    dist = np.linalg.norm(forward, axis=-1)
    same_mask, parallel_mask = look_at_degeneracy(eye, target, up)
    same = same_mask.reshape(-1)
    if same.any():
        i = int(np.argmax(same))
        raise ValueError(f"target: must differ from eye, got target={_fmt(target.reshape(-1, 3)[i])} "
                         f"and eye={_fmt(eye.reshape(-1, 3)[i])}")
    up_norm = np.linalg.norm(up, axis=-1)
    zero_up = (up_norm == 0.0).reshape(-1)
    if zero_up.any():
        raise ValueError(f"up: must be non-zero, got {_fmt(up.reshape(-1, 3)[int(np.argmax(zero_up))])}")
    z_axis = forward / dist[..., None]
    x_axis = np.cross(z_axis, up / up_norm[..., None])
    x_norm = np.linalg.norm(x_axis, axis=-1)
    parallel = parallel_mask.reshape(-1)
    if parallel.any():
        i = int(np.argmax(parallel.reshape(-1)))
        raise ValueError(f"up: parallel to the viewing direction target - eye, got up="
                         f"{_fmt(up.reshape(-1, 3)[i])} and direction {_fmt(z_axis.reshape(-1, 3)[i])}")
    x_axis /= x_norm[..., None]
    y_axis = np.cross(z_axis, x_axis)
    T = np.zeros(eye.shape[:-1] + (4, 4))
    T[..., :3, 0] = x_axis
    T[..., :3, 1] = y_axis
    T[..., :3, 2] = z_axis
    T[..., :3, 3] = eye
    T[..., 3, 3] = 1.0
    return T
