"""Lens distortion: OpenCV's Brown-Conrady model on normalized image coordinates, and its inverse.

The model (docs/CONVENTIONS.md; OpenCV calib3d ``projectPoints``), coefficients
``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``: with ``r2 = x^2 + y^2``,

    g  = (1 + k1 r2 + k2 r2^2 + k3 r2^3) / (1 + k4 r2 + k5 r2^2 + k6 r2^3)   (rational radial)
    xd = x g + 2 p1 x y + p2 (r2 + 2 x^2)                                    (tangential)
    yd = y g + p1 (r2 + 2 y^2) + 2 p2 x y

acting on normalized coordinates ``(x, y) = (X / Z, Y / Z)``. :func:`brown_conrady` is the one
implementation of the polynomial (and of its Jacobian); projection, :func:`distort_normalized` and
the Newton solver of :func:`undistort_normalized` all evaluate it.

The model is only one-to-one inside some radius. Along a radial line the radial part maps
``r -> r g(r^2)``; it increases from 0 up to the first radius ``r_max`` where its derivative
``d(r g(r^2))/dr`` vanishes (:func:`distortion_fold_radius`), then turns back (barrel) and folds the
image over itself. The *inner branch* is the disk ``r < r_max`` where, in addition, the Jacobian of
the whole map (tangential terms included) has ``det J > 0`` and ``trace J > 0``;
:func:`undistort_normalized` returns NaN for every point whose preimage is not there (a point that
lies outside the inner branch's image, or is reached only from the outer branch). The forward map
(:func:`distort_normalized`, ``camera.project``) stays the polynomial everywhere, as
``cv2.projectPoints``: beyond ``r_max`` it folds, so a point there lands on a pixel whose own ray
is a different one.
"""
from __future__ import annotations

import math
import numbers
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.checks import check_points, field_error, format_value

if TYPE_CHECKING:
    from pipeline.geometry.camera import Intrinsics

__all__ = [
    "DISTORTION_LENGTHS",
    "check_distortion",
    "coefficients8",
    "brown_conrady",
    "distort_normalized",
    "undistort_normalized",
    "distortion_fold_radius",
    "optimal_new_intrinsics",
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


def distortion_fold_radius(distortion: Any) -> tuple[float, float]:
    """Where the radial part of the model stops being one-to-one: ``(r_max, r_d_max)``.

    Along a radial line the model maps the undistorted radius ``r`` to ``r_d = r g(r^2)`` (the
    module docstring's ``g``; tangential terms left out). ``r_max`` is the first ``r > 0`` where
    ``d r_d / dr = g + 2 r^2 g'`` reaches 0 (or where the rational denominator reaches 0, a pole),
    ``r_d_max = r_max g(r_max^2)`` the distorted radius there: the largest one the inner branch
    reaches. For ``k1`` alone, ``1 + 3 k1 r^2 = 0``: ``r_max^2 = -1 / (3 k1)`` (k1 < 0) and
    ``r_d_max = 2 r_max / 3``.

    Parameters
    ----------
    distortion : sequence of 4, 5 or 8 floats or None
        OpenCV order ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])`` (normalized coordinates).

    Returns
    -------
    r_max, r_d_max : float
        Normalized radii; ``(inf, inf)`` when the radial map never turns back (None, pincushion,
        ...), ``r_d_max = inf`` at a pole.
    """
    k8 = coefficients8(distortion)
    if k8 is None:
        return math.inf, math.inf
    s2_max, pole = _fold_r2(k8)
    if not math.isfinite(s2_max):
        return math.inf, math.inf
    r_max = math.sqrt(s2_max)
    if pole:
        return r_max, math.inf
    k1, k2, _, _, k3, k4, k5, k6 = k8
    s = np.float64(s2_max)
    with np.errstate(all="ignore"):
        r_d_max = float(r_max * (1.0 + s * (k1 + s * (k2 + s * k3))) / (1.0 + s * (k4 + s * (k5 + s * k6))))
    # a fold so far out that the polynomial overflows float64 is, for any image, no fold
    return (r_max, r_d_max) if math.isfinite(r_d_max) else (r_max, math.inf)


def _fold_r2(k8: _K8) -> tuple[float, bool]:
    """``(r_max^2, is_pole)``: the smallest ``s = r^2 > 0`` where ``N(s) = (a + 2 s a') b - 2 s a b'``
    (``d(r a / b)/dr`` times ``b^2``, with ``a = 1 + k1 s + k2 s^2 + k3 s^3`` and
    ``b = 1 + k4 s + k5 s^2 + k6 s^3``) or ``b`` vanishes; ``(inf, False)`` if neither does."""
    k1, k2, _, _, k3, k4, k5, k6 = k8
    P = np.polynomial.Polynomial
    a, b, s = P([1.0, k1, k2, k3]), P([1.0, k4, k5, k6]), P([0.0, 1.0])
    n = ((a + 2.0 * s * a.deriv()) * b - 2.0 * s * a * b.deriv()).trim()
    s_fold = _first_positive_root(n)
    s_pole = _first_positive_root(b.trim())
    if s_pole < s_fold:
        return s_pole, True
    return s_fold, False


def _first_positive_root(poly: np.polynomial.Polynomial) -> float:
    """The smallest real root > 0 of a polynomial with ``poly(0) = 1``, polished by Newton; inf if none.

    Leading coefficients below 1e-200 of the others are dropped first: they only add roots beyond
    ``s ~ 1e33`` (their companion matrix would overflow).
    """
    coef = poly.coef
    while coef.size > 1 and abs(coef[-1]) <= 1e-200 * np.abs(coef[:-1]).max():
        coef = coef[:-1]
    poly = np.polynomial.Polynomial(coef)
    if poly.degree() < 1:
        return math.inf
    with np.errstate(all="ignore"):
        roots = poly.roots()
        finite = roots[np.isfinite(roots)]
        real = finite.real[(np.abs(finite.imag) <= 1e-9 * np.maximum(1.0, np.abs(finite)))
                           & (finite.real > 0.0)]
        if real.size == 0:
            return math.inf
        x = float(real.min())
        d = poly.deriv()
        for _ in range(3):                   # companion-matrix roots are good to ~1e-15 relative
            slope = float(d(x))
            step = float(poly(x)) / slope if slope != 0.0 else 0.0
            if not math.isfinite(step):
                break
            x -= step
    return x if x > 0.0 else math.inf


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
        NaN for points with no preimage on the inner branch (the module docstring): Newton did not
        reach a residual below ``1e-10 (1 + |xy|)``, or the preimage has ``r >= r_max``
        (:func:`distortion_fold_radius`; for radial models this alone is exact: NaN if and only if
        the distorted radius is ``>= r_d_max``), or its Jacobian has ``det J <= 0`` or
        ``trace J <= 0`` (``det J > 0`` alone also holds past the fold, where both eigenvalues are
        negative and the preimage lies on the far side of the centre). Iterates are kept on the
        inner branch: the first guess is pulled towards the centre until it is there, and a step
        that would leave it is halved.
    """
    k8 = coefficients8(distortion)
    xy = check_points(xy, "xy", 2)
    if isinstance(iterations, bool) or not isinstance(iterations, numbers.Integral) or iterations < 1:
        raise ValueError(f"iterations: must be a positive integer, got {format_value(iterations)}")
    if k8 is None:
        return xy.copy()
    r2_max = _fold_r2(k8)[0]
    # Radial models map the inner disk r < r_max onto the disk r_d < r_d_max: points outside it have
    # no inner-branch preimage, and Newton would only spend its iterations failing on them.
    radial = k8[2] == 0.0 and k8[3] == 0.0
    rd_max = distortion_fold_radius(k8)[1]
    rd2_max = rd_max * rd_max if radial else math.inf
    out = np.empty_like(xy)
    for start in range(0, xy.shape[0], BLOCK):
        block = xy[start:start + BLOCK]
        tx, ty = np.ascontiguousarray(block[:, 0]), np.ascontiguousarray(block[:, 1])
        past = tx * tx + ty * ty >= rd2_max
        if not past.any():
            out[start:start + BLOCK] = _undistort_block(tx, ty, k8, int(iterations), r2_max)
            continue
        keep = ~past
        out[start:start + BLOCK][past] = np.nan
        if keep.any():
            out[start:start + BLOCK][keep] = _undistort_block(tx[keep], ty[keep], k8, int(iterations), r2_max)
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


def _inner(state: _F64, r2_max: float) -> NDArray[np.bool_]:
    """Iterates on the inner branch: ``x^2 + y^2 < r_max^2``, ``det J > 0`` and ``trace J > 0``
    (False for NaN)."""
    with np.errstate(invalid="ignore"):
        return ((state[_X] * state[_X] + state[_Y] * state[_Y] < r2_max) & (_det(state) > 0.0)
                & (state[_J11] + state[_J22] > 0.0))


def _start_on_inner_branch(tx: _F64, ty: _F64, k8: _K8, r2_max: float) -> _F64:
    """Newton state at the first guess ``(tx, ty)``, pulled onto the model's inner branch.

    Where the first guess is already past the fold (strong distortion near the image corners),
    Newton would settle on an outer-branch preimage and the point would be reported as having
    none. Such guesses are pulled towards the centre, where the Jacobian is the identity, until
    they are on the inner branch (:func:`_inner`).
    """
    state = _newton_state(tx.copy(), ty.copy(), tx, ty, k8)
    for _pull in range(60):
        outer = ~_inner(state, r2_max)
        if not outer.any():
            break
        state[:, outer] = _newton_state(state[_X, outer] * 0.8, state[_Y, outer] * 0.8, tx[outer], ty[outer], k8)
    res = state[_RES]
    res[~np.isfinite(res)] = np.inf
    return state


def _damped_step(state: _F64, go: NDArray[np.bool_], tx: _F64, ty: _F64, k8: _K8,
                 r2_max: float) -> tuple[_F64, NDArray[np.bool_], NDArray[np.intp]]:
    """One Newton step for the points ``go``, halved (up to 40 times) until it lowers the residual
    and stays on the inner branch.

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
    ok = (new[_RES] < res) & _inner(new, r2_max)                 # False for NaN as well
    fail = np.flatnonzero(go & ~ok)
    t = 1.0
    for _halving in range(40):
        if fail.size == 0:
            break
        t *= 0.5
        with np.errstate(all="ignore"):
            xs, ys = x[fail] + t * sx[fail], y[fail] + t * sy[fail]
        trial = _newton_state(xs, ys, tx[fail], ty[fail], k8)
        better = (trial[_RES] < res[fail]) & _inner(trial, r2_max)
        hit = fail[better]
        new[:, hit] = trial[:, better]
        ok[hit] = True
        fail = fail[~better]
    return new, ok, fail


def _undistort_block(tx: _F64, ty: _F64, k8: _K8, iterations: int, r2_max: float) -> _F64:
    """Damped Newton for one block of distorted normalized points ``(tx, ty)`` -> (n, 2), NaN if no preimage."""
    n = tx.shape[0]
    scale = 1.0 + np.hypot(tx, ty)
    tol_done = (4.0 * np.finfo(np.float64).eps * scale) ** 2    # squared residual: converged
    tol_valid = (1e-10 * scale) ** 2                             # squared residual: accepted

    state = _start_on_inner_branch(tx, ty, k8, r2_max)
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
        new, ok, fail = _damped_step(state, go, tx, ty, k8, r2_max)
        stuck[fail] = True
        np.copyto(state, new, where=ok)
    if full is not None:
        full[:, idx] = state
        state = full

    out = np.stack([state[_X], state[_Y]], axis=1)
    out[~(state[_RES] <= tol_valid) | ~_inner(state, r2_max)] = np.nan
    return out


# ----------------------------------------------------------------------------- a new camera for undistortion

def optimal_new_intrinsics(intrinsics: Intrinsics, alpha: float = 0.0, new_size: tuple[int, int] | None = None, *,
                           centre_principal_point: bool = False) -> Intrinsics:
    """A pinhole camera for the undistorted image, as ``cv2.getOptimalNewCameraMatrix`` chooses it.

    The undistorted footprint of the image is found from camloop's converged undistortion of every
    border pixel centre (normalized ``(x, y)``): its *inner* rectangle (``x0`` = the largest x of
    the left column, ``x1`` the smallest of the right one, the same for the rows: every pixel of
    a camera that sees only this rectangle sees the input) and its *outer* one (the bounding box:
    a camera that sees it sees every input pixel).

    - default: ``fx = (W' - 1) / (x1 - x0)``, ``cx = -fx x0`` (the rectangle's edges on the first
      and last pixel centres), the same in y, for the inner (``alpha = 0``) and the outer
      (``alpha = 1``) rectangle, interpolated linearly in between (OpenCV's rule);
    - ``centre_principal_point``: ``cx = (W' - 1) / 2``, ``cy = (H' - 1) / 2`` and the input's
      ``fx, fy`` scaled by ``s = (1 - alpha) s0 + alpha s1``, the smallest scale that keeps every
      side of the new image inside the inner rectangle (``s0``) and the largest that keeps it
      around the outer one (``s1``), as OpenCV (>= 4.8) does.

    OpenCV samples 9 points per side and undistorts them with its fixed-point iteration; the two
    agree to 0.003 px (k1 = +-0.1, f = 525, 640x480; ``tests/test_distortion.py``) and part by
    OpenCV's undistortion error for strong lenses (0.4 px in fx at k1 = -0.28, k2 = 0.07).

    Parameters
    ----------
    intrinsics : Intrinsics
        The distorted camera.
    alpha : float
        In [0, 1]: 0 keeps only valid pixels (no black border, some input cropped), 1 keeps every
        input pixel (black borders).
    new_size : (width, height), optional
        Size of the undistorted image; default the input's (each side >= 2).
    centre_principal_point : bool
        See above.

    Returns
    -------
    Intrinsics
        No distortion, no skew, ``new_size``.

    Raises
    ------
    CamloopError
        ``field="distortion"``: some border pixel has no undistorted ray (the image reaches past the
        fold), or the inner rectangle is empty.
    """
    from pipeline.checks import check_intrinsics, check_positive_int, check_real
    from pipeline.errors import CamloopError
    from pipeline.geometry.camera import MAX_IMAGE_SIDE, Intrinsics, unproject  # camera imports this module

    intr = check_intrinsics(intrinsics)
    alpha = check_real(alpha, "alpha")
    if not 0.0 <= alpha <= 1.0:
        raise field_error("alpha", "must be in [0, 1]", alpha)
    if new_size is None:
        new_size = (intr.width, intr.height)
    if not isinstance(new_size, (tuple, list)) or len(new_size) != 2:
        raise field_error("new_size", "must be (width, height)", new_size)
    width = check_positive_int(new_size[0], "new_size[0]", MAX_IMAGE_SIDE)
    height = check_positive_int(new_size[1], "new_size[1]", MAX_IMAGE_SIDE)
    if width < 2 or height < 2:
        raise field_error("new_size", "must be at least 2 x 2 pixels", tuple(new_size))
    w, h = intr.width, intr.height
    u, v = np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64)
    edges = [np.stack([np.zeros(h), v], 1), np.stack([np.full(h, w - 1.0), v], 1),
             np.stack([u, np.zeros(w)], 1), np.stack([u, np.full(w, h - 1.0)], 1)]
    left, right, top, bottom = (unproject(e, 1.0, intr)[:, :2] for e in edges)
    every = np.concatenate([left, right, top, bottom])
    if not np.isfinite(every).all():
        raise CamloopError("the image reaches past the fold: some border pixels have no undistorted ray, "
                           f"got {format_value(list(intr.distortion or ()))}", field="distortion")
    inner = np.array([left[:, 0].max(), top[:, 1].max(), right[:, 0].min(), bottom[:, 1].min()])
    outer = np.array([every[:, 0].min(), every[:, 1].min(), every[:, 0].max(), every[:, 1].max()])
    if not (inner[0] < inner[2] and inner[1] < inner[3]):
        raise CamloopError("the undistorted image has an empty inner rectangle", field="distortion")
    if not centre_principal_point:
        def fit(rect: _F64) -> _F64:
            fx, fy = (width - 1) / (rect[2] - rect[0]), (height - 1) / (rect[3] - rect[1])
            return np.array([fx, fy, -fx * rect[0], -fy * rect[1]])

        fx, fy, cx, cy = (1.0 - alpha) * fit(inner) + alpha * fit(outer)
        return Intrinsics(width, height, float(fx), float(fy), float(cx), float(cy))
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    if not (inner[0] < 0.0 < inner[2] and inner[1] < 0.0 < inner[3]):
        raise CamloopError("the inner rectangle of the undistorted image does not contain the optical axis, "
                           "so no centred camera fits in it", field="distortion")
    # New image half-extents (pixels) over each side's extent (pixels of the input's focal length).
    sides_in = np.array([cx / (-inner[0] * intr.fx), cy / (-inner[1] * intr.fy),
                         cx / (inner[2] * intr.fx), cy / (inner[3] * intr.fy)])
    with np.errstate(divide="ignore"):
        sides_out = np.array([cx / (-outer[0] * intr.fx), cy / (-outer[1] * intr.fy),
                              cx / (outer[2] * intr.fx), cy / (outer[3] * intr.fy)])
    scale = (1.0 - alpha) * sides_in.max() + alpha * sides_out.min()
    return Intrinsics(width, height, float(scale * intr.fx), float(scale * intr.fy), cx, cy)
