"""Lens distortion: OpenCV's Brown-Conrady model on normalized image coordinates, and its inverse.

The model (docs/CONVENTIONS.md; OpenCV calib3d ``projectPoints``), coefficients
``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``: with ``r2 = x^2 + y^2``,

    g  = (1 + k1 r2 + k2 r2^2 + k3 r2^3) / (1 + k4 r2 + k5 r2^2 + k6 r2^3)   (rational radial)
    xd = x g + 2 p1 x y + p2 (r2 + 2 x^2)                                    (tangential)
    yd = y g + p1 (r2 + 2 y^2) + 2 p2 x y

acting on normalized coordinates ``(x, y) = (X / Z, Y / Z)``. :func:`brown_conrady` is the one
implementation of the polynomial (and of its Jacobian); projection, :func:`distort_normalized` and
the Newton solver of :func:`undistort_normalized` all evaluate it.

The model is only one-to-one inside some radius (beyond it the radial term folds back):
:func:`undistort_normalized` returns NaN where Newton's method finds no preimage on the inner,
orientation-preserving branch.
"""
from __future__ import annotations

import numbers
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.checks import check_points, field_error, format_value

__all__ = [
    "DISTORTION_LENGTHS",
    "check_distortion",
    "coefficients8",
    "brown_conrady",
    "distort_normalized",
    "undistort_normalized",
]

DISTORTION_LENGTHS = (4, 5, 8)
"""How many coefficients OpenCV accepts: (k1, k2, p1, p2), + k3, + k4, k5, k6."""
BLOCK = 32768
"""Points per block of the vectorised kernels (here and in camera.project): a block's float64
temporaries (256 kB each) stay in cache, where whole 1e6-point columns stream from memory."""

_F64 = NDArray[np.float64]
_K8 = tuple[float, ...]  # the 8 OpenCV coefficients (k1, k2, p1, p2, k3, k4, k5, k6)


def check_distortion(distortion: Any, name: str = "distortion") -> tuple[float, ...] | None:
    """OpenCV coefficients as a tuple of 4, 5 or 8 floats; None, empty or all zero -> None.

    Raises CamloopError (a ValueError) with ``field=name``, e.g.
    ``distortion: must have 4, 5 or 8 coefficients (...), not 3, got [0.1, 0.2, 0.3]``.
    """
    if distortion is None:
        return None
    try:
        values = np.asarray(distortion, dtype=np.float64)
    except (TypeError, ValueError):
        raise field_error(name, "must be a list of numbers", distortion) from None
    if values.ndim != 1:
        raise field_error(name, "must be a flat list of 4, 5 or 8 numbers (k1, k2, p1, p2[, k3[, k4, k5, k6]])",
                          distortion)
    if values.size == 0:
        return None
    if values.size not in DISTORTION_LENGTHS:
        raise field_error(name, f"must have 4, 5 or 8 coefficients (k1, k2, p1, p2[, k3[, k4, k5, k6]]), "
                                f"not {values.size}", list(distortion))
    if not np.isfinite(values).all():
        raise field_error(name, "must be finite", list(distortion))
    if not values.any():
        return None
    return tuple(float(v) for v in values)


def coefficients8(distortion: Any) -> _K8 | None:
    """Checked coefficients padded to OpenCV's 8 ``(k1, k2, p1, p2, k3, k4, k5, k6)``, or None."""
    coeffs = check_distortion(distortion)
    if coeffs is None:
        return None
    return coeffs + (0.0,) * (8 - len(coeffs))


def brown_conrady(x: _F64, y: _F64, k8: _K8, jacobian: bool = False) -> tuple[_F64, ...]:
    """The Brown-Conrady map of normalized ``x, y`` (same-shape float64) -> ``(xd, yd)``; unchecked.

    With ``jacobian``: ``(xd, yd, j11, j12, j22)``, the symmetric Jacobian ``d(xd, yd) / d(x, y)``
    (``j21 = j12``). ``k8`` comes from :func:`coefficients8`. Horner evaluation; the rational
    denominator and the tangential terms are skipped when their coefficients are zero.
    """
    k1, k2, p1, p2, k3, k4, k5, k6 = k8
    r2 = x * x + y * y
    a = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    rational = bool(k4 or k5 or k6)
    if rational:
        b = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
        g = a / b
    else:
        g = a
    xy = x * y
    if p1 or p2:
        xd = x * g + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x)
        yd = y * g + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * xy
    else:
        xd, yd = x * g, y * g
    if not jacobian:
        return xd, yd
    da = k1 + r2 * (2.0 * k2 + r2 * (3.0 * k3))           # d a / d r2
    if rational:
        db = k4 + r2 * (2.0 * k5 + r2 * (3.0 * k6))
        dg = (da * b - a * db) / (b * b)                  # quotient rule
    else:
        dg = da
    # d r2 / dx = 2x: the radial part contributes g + 2 x^2 g' (diagonal) and 2 x y g'.
    j11 = g + 2.0 * x * x * dg + 2.0 * p1 * y + 6.0 * p2 * x
    j12 = 2.0 * xy * dg + 2.0 * p1 * x + 2.0 * p2 * y
    j22 = g + 2.0 * y * y * dg + 6.0 * p1 * y + 2.0 * p2 * x
    return xd, yd, j11, j12, j22


def distort_normalized(xy: ArrayLike, distortion: Any) -> _F64:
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
    k8 = coefficients8(distortion)
    xy = check_points(xy, "xy", 2)
    if k8 is None:
        return xy.copy()
    out = np.empty_like(xy)
    for start in range(0, xy.shape[0], BLOCK):
        block = xy[start:start + BLOCK]
        xd, yd = brown_conrady(np.ascontiguousarray(block[:, 0]), np.ascontiguousarray(block[:, 1]), k8)
        out[start:start + BLOCK, 0] = xd
        out[start:start + BLOCK, 1] = yd
    return out


def undistort_normalized(xy: ArrayLike, distortion: Any, iterations: int = 30) -> _F64:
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
        residual below ``1e-10 (1 + |xy|)``, or the Jacobian there is not positive (the model
        has folded over), or the preimage lies on the far side of the centre (``p . xy < 0``:
        past the fold, where the radial factor ``g`` turns negative and the map is again
        orientation-preserving).
    """
    k8 = coefficients8(distortion)
    xy = check_points(xy, "xy", 2)
    if isinstance(iterations, bool) or not isinstance(iterations, numbers.Integral) or iterations < 1:
        raise ValueError(f"iterations: must be a positive integer, got {format_value(iterations)}")
    if k8 is None:
        return xy.copy()
    out = np.empty_like(xy)
    for start in range(0, xy.shape[0], BLOCK):
        block = xy[start:start + BLOCK]
        out[start:start + BLOCK] = _undistort_block(np.ascontiguousarray(block[:, 0]),
                                                    np.ascontiguousarray(block[:, 1]), k8, int(iterations))
    return out


# ----------------------------------------------------------------------------- Newton's method

# Rows of the Newton state: the iterate, its residual distort(x, y) - target, the Jacobian there
# and the squared residual.
_X, _Y, _RX, _RY, _J11, _J12, _J22, _RES = range(8)


def _newton_state(x: _F64, y: _F64, tx: _F64, ty: _F64, k8: _K8) -> _F64:
    """(8, n) rows x, y, rx, ry, j11, j12, j22, rx^2 + ry^2 at the iterate ``(x, y)``."""
    with np.errstate(all="ignore"):
        xd, yd, j11, j12, j22 = brown_conrady(x, y, k8, jacobian=True)
        rx, ry = xd - tx, yd - ty
        return np.stack([x, y, rx, ry, j11, j12, j22, rx * rx + ry * ry])


def _det(state: _F64) -> _F64:
    return state[_J11] * state[_J22] - state[_J12] * state[_J12]


def _start_on_inner_branch(tx: _F64, ty: _F64, k8: _K8) -> _F64:
    """Newton state at the first guess ``(tx, ty)``, pulled onto the model's inner branch.

    Where the map already folds at the first guess (strong distortion near the image corners),
    Newton would settle on an outer-branch preimage (det J < 0) and the point would be reported as
    having none. Such guesses are pulled towards the centre, where the Jacobian is the identity,
    until it is positive.
    """
    state = _newton_state(tx.copy(), ty.copy(), tx, ty, k8)
    for _pull in range(60):
        outer = ~(_det(state) > 0.0)
        if not outer.any():
            break
        state[:, outer] = _newton_state(state[_X, outer] * 0.8, state[_Y, outer] * 0.8, tx[outer], ty[outer], k8)
    res = state[_RES]
    res[~np.isfinite(res)] = np.inf
    return state


def _damped_step(state: _F64, go: NDArray[np.bool_], tx: _F64, ty: _F64,
                 k8: _K8) -> tuple[_F64, NDArray[np.bool_], NDArray[np.intp]]:
    """One Newton step for the points ``go``, halved (up to 40 times) until it lowers the residual.

    Returns the candidate state, the mask of points whose step was accepted, and the indices of
    points for which no step size descended (at rounding level, or stuck).
    """
    x, y, rx, ry, j11, j12, j22, res = state
    with np.errstate(all="ignore"):
        det = _det(state)
        sx = (j12 * ry - j22 * rx) / det                         # Newton step -J^-1 r (J symmetric)
        sy = (j12 * rx - j11 * ry) / det
        if not go.all():
            sx[~go] = 0.0
            sy[~go] = 0.0
        new = _newton_state(x + sx, y + sy, tx, ty, k8)
    ok = new[_RES] < res                                         # False for NaN as well
    fail = np.flatnonzero(go & ~ok)
    t = 1.0
    for _halving in range(40):
        if fail.size == 0:
            break
        t *= 0.5
        with np.errstate(all="ignore"):
            xs, ys = x[fail] + t * sx[fail], y[fail] + t * sy[fail]
        trial = _newton_state(xs, ys, tx[fail], ty[fail], k8)
        better = trial[_RES] < res[fail]
        hit = fail[better]
        new[:, hit] = trial[:, better]
        ok[hit] = True
        fail = fail[~better]
    return new, ok, fail


def _undistort_block(tx: _F64, ty: _F64, k8: _K8, iterations: int) -> _F64:
    """Damped Newton for one block of distorted normalized points ``(tx, ty)`` -> (n, 2), NaN if no preimage."""
    n = tx.shape[0]
    scale = 1.0 + np.hypot(tx, ty)
    tol_done = (4.0 * np.finfo(np.float64).eps * scale) ** 2    # squared residual: converged
    tol_valid = (1e-10 * scale) ** 2                             # squared residual: accepted

    tx_all, ty_all = tx, ty
    state = _start_on_inner_branch(tx, ty, k8)
    stuck = np.zeros(n, dtype=bool)
    # The working set: every point at first, compacted once fewer than half of them still iterate
    # (``full`` then holds every point's state, ``idx`` the working points' positions in it).
    full: _F64 | None = None
    idx = np.arange(n)
    for _ in range(iterations):
        go = (state[_RES] > tol_done) & ~stuck
        n_go = int(np.count_nonzero(go))
        if n_go == 0:
            break
        if n_go < go.size // 2:                                  # retire finished points
            if full is None:
                full = state.copy()
            else:
                full[:, idx] = state
            idx, state, tx, ty, tol_done, stuck = idx[go], state[:, go], tx[go], ty[go], tol_done[go], stuck[go]
            go = np.ones(n_go, dtype=bool)
        new, ok, fail = _damped_step(state, go, tx, ty, k8)
        stuck[fail] = True
        np.copyto(state, new, where=ok)
    if full is not None:
        full[:, idx] = state
        state = full

    out = np.stack([state[_X], state[_Y]], axis=1)
    turned_around = state[_X] * tx_all + state[_Y] * ty_all < 0.0
    out[~(state[_RES] <= tol_valid) | ~(_det(state) > 0.0) | turned_around] = np.nan
    return out
