"""Figures comparing an analytic depth image with a rendered one (pure numpy, one frame at a time).

Vocabulary
----------
analytic depth ``z_a``
    Ray-cast z at each pixel centre (:mod:`pipeline.compare.raycast`), float64, 0 = no surface.
rendered depth ``z_r``
    The depth PNG decoded with ``depth_scale`` (float, quantised to ``1 / depth_scale`` m).
edge pixel
    A pixel whose centre lies on a silhouette or occlusion edge, to within ``eps`` pixels: rays at
    ``(u +- eps, v)`` and ``(u, v +- eps)`` do not all agree with the centre ray (one misses, or hits a
    surface more than ``step`` away). A rasteriser snaps vertices to a sub-pixel grid (1/256 px in
    Mesa), so at such pixels "which surface covers the centre" is a coin toss: they are reported
    apart and left out of the thresholds.
displacement ``(du, dv)``
    The best-fit sub-pixel translation of the rendered image relative to the analytic one: image
    content at ``p`` in the analytic image appears at ``p + (du, dv)`` in the rendered one.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.compare.figures import DepthStats, ErrorStats, PointsFigures, ShiftFigures, SilhouetteStats
from pipeline.compare.kernels import depth_pairs, shift_samples, splat_min
from pipeline.compare.quantiles import median, percentile
from pipeline.geometry.camera import Intrinsics, project
from pipeline.geometry.transforms import invert_transform
from pipeline.render.noise import depth_edges

if TYPE_CHECKING:
    from pipeline.compare.raycast import DepthCaster

__all__ = [
    "PointsCheck",
    "ShiftEstimate",
    "depth_budget",
    "depth_gradient_norm",
    "depth_statistics",
    "edge_pixels",
    "estimate_image_shift",
    "combine_shift_estimates",
    "points_check",
    "sample_depth_bilinear",
    "silhouette_statistics",
    "splat_depth",
]

MM = 1000.0


def _check_pair(z_analytic: Any, z_rendered: Any) -> tuple[np.ndarray, np.ndarray]:
    za = np.asarray(z_analytic, dtype=np.float64)
    zr = np.asarray(z_rendered, dtype=np.float64)
    if za.ndim != 2 or za.shape != zr.shape:
        raise ValueError(f"z_analytic, z_rendered: must be (H, W) of one shape, got {za.shape} and {zr.shape}")
    return za, zr


def _stats_mm(values_m: np.ndarray) -> ErrorStats:
    """median / p99 / max of |values| in mm (None when empty) and the count."""
    if values_m.size == 0:
        return ErrorStats(count=0, median_mm=None, p99_mm=None, max_mm=None)
    med, p99, mx = percentile(np.abs(values_m), [50, 99, 100]) * MM
    return ErrorStats(count=int(values_m.size), median_mm=float(med), p99_mm=float(p99), max_mm=float(mx))


# --------------------------------------------------------------------------------------------- edges

def edge_pixels(caster: DepthCaster, T_world_cam: Any, z_analytic: np.ndarray, candidates: np.ndarray,
                eps_px: float = 0.01, step_m: float = 1e-3, face_analytic: np.ndarray | None = None) -> np.ndarray:
    """Which candidate pixels have their centre on an edge (to within ``eps_px``).

    A candidate is an edge pixel when one of the four rays ``(u +- eps, v)``, ``(u, v +- eps)`` misses
    while the centre ray hits (or the reverse), or hits a triangle whose *plane* the centre ray meets
    more than ``step_m`` away from the centre's hit: another surface, not the continuation of the
    same one (so a steep but smooth surface is never an edge, however large ``eps_px``).

    Parameters
    ----------
    caster : DepthCaster
        Casts the jittered rays.
    T_world_cam : (4, 4) float64
    z_analytic : (H, W) float64
        The centre rays' depth (0 = miss).
    candidates : (H, W) bool
        Pixels to test (where the images disagree); testing only these keeps the cost small.
    eps_px : float
        Jitter in pixels (> 0).
    step_m : float
        Depth gap (metres) between the centre's hit and a jittered ray's plane that makes it
        another surface.
    face_analytic : (H, W) int, optional
        Triangle seen at each pixel (-1: none). With it, only candidates with a discontinuity
        towards a 4-neighbour are jittered: for ``eps_px < 1`` an edge within ``eps_px`` of a centre
        separates it from the neighbour across it (features thinner than a pixel aside), so the
        others cannot be edge pixels, and a frame where most pixels disagree stays cheap.

    Returns
    -------
    edge : (H, W) bool
    """
    if not eps_px > 0:
        raise ValueError(f"eps_px: must be > 0, got {eps_px}")
    za = np.asarray(z_analytic, dtype=np.float64)
    cand = np.asarray(candidates, dtype=bool)
    if cand.shape != za.shape:
        raise ValueError(f"candidates: must have shape {za.shape}, got {cand.shape}")
    edge = np.zeros_like(cand)
    rows, cols = np.nonzero(cand)
    if rows.size == 0:
        return edge
    if face_analytic is not None and eps_px < 1.0:
        rows, cols = _next_to_discontinuity(caster, T_world_cam, za, np.asarray(face_analytic), rows, cols, step_m)
        if rows.size == 0:
            return edge

    offsets = np.array([[eps_px, 0.0], [-eps_px, 0.0], [0.0, eps_px], [0.0, -eps_px]])
    uv = np.stack([cols, rows], axis=1).astype(np.float64)
    uv_j = (uv[:, None, :] + offsets[None, :, :]).reshape(-1, 2)
    z_j, face_j = caster.cast_uv(T_world_cam, uv_j)
    z_j, face_j = z_j.reshape(-1, 4), face_j.reshape(-1, 4)
    z_c = za[rows, cols]
    hit_c, hit_j = z_c[:, None] > 0, z_j > 0
    disagree = hit_j != hit_c
    both = np.nonzero(hit_c & hit_j)
    if both[0].size:
        dirs_c = caster.dirs_cam[rows[both[0]] * za.shape[1] + cols[both[0]]]   # the centre rays
        z_on_plane = caster.plane_depth(T_world_cam, face_j[both], dirs_c)
        with np.errstate(invalid="ignore"):
            disagree[both] = ~(np.abs(z_on_plane - z_c[both[0]]) <= step_m)
    edge[rows, cols] = disagree.any(axis=1)
    return edge


def _next_to_discontinuity(caster: DepthCaster, T_world_cam: Any, za: np.ndarray, face: np.ndarray,
                           rows: np.ndarray, cols: np.ndarray, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The (rows, cols) with a 4-neighbour that misses where they hit (or the reverse), or whose
    triangle's plane the pixel's own ray meets more than ``step_m`` from its hit."""
    h, w = za.shape
    keep = np.zeros(rows.size, dtype=bool)
    z_c = za[rows, cols]
    for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        rn, cn = rows + dr, cols + dc
        inside = (rn >= 0) & (rn < h) & (cn >= 0) & (cn < w)
        rn, cn = np.clip(rn, 0, h - 1), np.clip(cn, 0, w - 1)
        z_n = za[rn, cn]
        keep |= inside & ((z_n > 0) != (z_c > 0))
        both = np.flatnonzero(inside & (z_n > 0) & (z_c > 0) & (face[rn, cn] != face[rows, cols]) & ~keep)
        if both.size:
            dirs_c = caster.dirs_cam[rows[both] * w + cols[both]]
            z_plane = caster.plane_depth(T_world_cam, face[rn[both], cn[both]], dirs_c)
            with np.errstate(invalid="ignore"):
                keep[both] |= ~(np.abs(z_plane - z_c[both]) <= step_m)
    return rows[keep], cols[keep]


# --------------------------------------------------------------------------------------------- depth

def depth_gradient_norm(z: Any) -> np.ndarray:
    """|grad z| in metres per pixel (smaller one-sided difference per axis), 0 next to no surface.

    Parameters
    ----------
    z : (H, W) float
        Metres, 0 = no surface.

    Returns
    -------
    (H, W) float64
        ``hypot(min(|z(u+1) - z|, |z - z(u-1)|), min(|z(v+1) - z|, |z - z(v-1)|))``; 0 next to a
        pixel without surface (those pixels are the edge test's business, not the budget's).
    """
    z = np.asarray(z, dtype=np.float64)
    zp = np.pad(z, 1, mode="edge")
    # Per axis the smaller one-sided difference: the slope of the surface, not of a depth jump
    # beside it (central differences would give the jump).
    gu = np.minimum(np.abs(zp[1:-1, 2:] - z), np.abs(z - zp[1:-1, :-2]))
    gv = np.minimum(np.abs(zp[2:, 1:-1] - z), np.abs(z - zp[:-2, 1:-1]))
    near = np.stack([zp[1:-1, 2:], zp[1:-1, :-2], zp[2:, 1:-1], zp[:-2, 1:-1], z])
    g = np.hypot(gu, gv)
    g[(near <= 0).any(axis=0)] = 0.0
    return g


def depth_budget(z_analytic: Any, depth_scale: float, znear: float, zfar: float,
                 position_px: float = 0.0) -> np.ndarray:
    """Error a correct depth PNG may have at each pixel (metres).

    ``budget = 0.5 / depth_scale + 2 dz_24(z) + position_px |grad z|``: the PNG rounding, two steps
    of the renderer's 24-bit depth buffer (``dz_24 = z^2 (f - n) / (n f) 2^-24``,
    :func:`pipeline.render.renderer.depth_resolution`) and, when the image was resampled (a distorted
    sequence made by remapping a pinhole render), the depth change over ``position_px`` pixels.

    Parameters
    ----------
    z_analytic : (H, W) float
        Ray-cast depth, metres, 0 = no surface.
    depth_scale : float
        Of the PNG.
    znear, zfar : float
        The renderer's clipping planes.
    position_px : float
        Allowed sample-position error in pixels (0 for a direct render).

    Returns
    -------
    (H, W) float64
    """
    from pipeline.render.renderer import depth_resolution

    za = np.asarray(z_analytic, dtype=np.float64)
    budget = 0.5 / depth_scale + 2.0 * depth_resolution(za, znear, zfar)
    if position_px > 0:
        budget = budget + position_px * depth_gradient_norm(za)
    return budget


def depth_statistics(z_analytic: Any, z_rendered: Any, exclude: Any | None = None,
                     budget: Any | None = None) -> DepthStats:
    """|z_rendered - z_analytic| where both see a surface.

    Parameters
    ----------
    z_analytic, z_rendered : (H, W) float
        Metres, 0 = no surface.
    exclude : (H, W) bool, optional
        Pixels left out (edge pixels, depths beyond the PNG's range).
    budget : (H, W) float, optional
        Per-pixel error budget in metres (:func:`depth_budget`); adds the ``excess_*`` figures.

    Returns
    -------
    DepthStats
        ``count, median_mm, p99_mm, max_mm`` over both-see pixels not excluded, ``max_all_mm`` over
        every both-see pixel, ``ratio_median``: median of ``z_rendered / z_analytic`` (1 for a
        correct render; ``|d_cam|`` > 1 if the renderer wrote distance along the ray) and, with a
        budget, ``excess_median_mm, excess_p99_mm`` of ``max(|dz| - budget, 0)``, ``over_budget``
        (pixels beyond it) and ``budget_p99_mm`` (None without a budget).
    """
    za, zr = _check_pair(z_analytic, z_rendered)
    excl = np.zeros(za.shape, dtype=bool) if exclude is None else np.asarray(exclude, dtype=bool)
    b_all = np.broadcast_to(np.asarray(0.0 if budget is None else budget, dtype=np.float64), za.shape)
    dz, b, ratio, max_all = depth_pairs(za, zr, excl, b_all)          # one pass over the pixels
    stats = _stats_mm(dz)
    excess_figures: dict[str, Any] = {}
    if budget is not None:
        excess = np.maximum(np.abs(dz) - b, 0.0)
        empty = excess.size == 0
        med, p99 = (None, None) if empty else percentile(excess, [50, 99]) * MM
        excess_figures = {"excess_median_mm": None if empty else float(med),
                          "excess_p99_mm": None if empty else float(p99),
                          "over_budget": int(np.count_nonzero(excess > 0)),
                          "budget_p99_mm": None if empty else float(percentile(b, [99])[0] * MM)}
    return DepthStats(count=stats.count, median_mm=stats.median_mm, p99_mm=stats.p99_mm, max_mm=stats.max_mm,
                      max_all_mm=float(max_all * MM) if max_all >= 0 else None,
                      ratio_median=median(ratio) if ratio.size else None,
                      **excess_figures)


def silhouette_statistics(z_analytic: Any, z_rendered: Any, edge: Any | None = None) -> SilhouetteStats:
    """Agreement of the two images on *where* there is a surface.

    Parameters
    ----------
    z_analytic, z_rendered : (H, W) float
        Metres, 0 = no surface.
    edge : (H, W) bool, optional
        Edge pixels (see :func:`edge_pixels`): counted apart and left out of ``iou``.

    Returns
    -------
    SilhouetteStats
        ``iou_all`` (every pixel) and ``iou`` (edge pixels left out): intersection over union of
        the two hit masks, 1.0 when both are empty; ``only_analytic``, ``only_rendered`` (pixels
        where only one sees a surface) and, of those, ``only_one_on_edge``; ``analytic_pixels``,
        ``rendered_pixels``.
    """
    za, zr = _check_pair(z_analytic, z_rendered)
    ha, hr = za > 0, zr > 0
    e = np.zeros_like(ha) if edge is None else np.asarray(edge, dtype=bool)

    def iou(mask: np.ndarray) -> float:
        union = np.count_nonzero((ha | hr) & mask)
        return 1.0 if union == 0 else np.count_nonzero(ha & hr & mask) / union

    only = ha != hr
    return SilhouetteStats(
        iou=float(iou(~e)),
        iou_all=float(iou(np.ones_like(ha))),
        only_analytic=int(np.count_nonzero(ha & ~hr)),
        only_rendered=int(np.count_nonzero(hr & ~ha)),
        only_one_on_edge=int(np.count_nonzero(only & e)),
        analytic_pixels=int(np.count_nonzero(ha)),
        rendered_pixels=int(np.count_nonzero(hr)),
    )


# --------------------------------------------------------------------------------------------- shift

@dataclass(frozen=True)
class ShiftEstimate:
    """Best-fit translation of the rendered depth image relative to the analytic one.

    Attributes
    ----------
    displacement : (2,) float64
        ``(du, dv)`` in pixels: analytic content at ``p`` shows at ``p + (du, dv)`` when rendered.
        NaN for a component the image cannot determine (no depth gradient along it).
    stderr : (2,) float64
        Standard error of each component (pixels), from the residual variance.
    pixels : int
        Pixels used in the final fit.
    normal : (2, 2) float64
        ``J^T J`` of the fit (J: inverse-depth gradients), for pooling frames.
    rhs : (2,) float64
        ``J^T r`` (r: rendered minus analytic inverse depth).
    sse : float
        Sum of squared residuals of the fit.
    """

    displacement: np.ndarray
    stderr: np.ndarray
    pixels: int
    normal: np.ndarray
    rhs: np.ndarray
    sse: float

    def figures(self) -> ShiftFigures:
        """The reported figures (None for a component that is not observable)."""
        def num(x: float) -> float | None:
            return float(x) if np.isfinite(x) else None

        return ShiftFigures(du_px=num(self.displacement[0]), dv_px=num(self.displacement[1]),
                            stderr_u_px=num(self.stderr[0]), stderr_v_px=num(self.stderr[1]), pixels=self.pixels)


def _solve_shift(normal: np.ndarray, rhs: np.ndarray, sse: float, n: int, max_stderr: float) -> ShiftEstimate:
    """s = (J^T J)^-1 J^T r; displacement = -s. Components with stderr > max_stderr become NaN."""
    nan2 = np.full(2, np.nan)
    trace = float(np.trace(normal))
    # det / trace^2 ~ smallest / largest eigenvalue: near 0, one direction has no gradient at all.
    if n < 3 or not np.isfinite(normal).all() or trace <= 0 or np.linalg.det(normal) <= 1e-10 * trace ** 2:
        # A component is still observable if its own diagonal carries information (1-D fit).
        disp, err = nan2.copy(), nan2.copy()
        for k in range(2):
            if normal[k, k] > 0 and n >= 3:
                s_k = rhs[k] / normal[k, k]
                sigma2 = max(sse, 0.0) / max(n - 1, 1)
                err_k = np.sqrt(sigma2 / normal[k, k])
                if err_k <= max_stderr:
                    disp[k], err[k] = -s_k, err_k
        return ShiftEstimate(disp, err, n, normal, rhs, sse)
    s = np.linalg.solve(normal, rhs)
    sigma2 = max(sse, 0.0) / max(n - 2, 1)
    err = np.sqrt(np.clip(np.diag(np.linalg.inv(normal)), 0.0, None) * sigma2)
    disp = np.where(err <= max_stderr, -s, np.nan)
    return ShiftEstimate(disp, err, n, normal, rhs, sse)


def estimate_image_shift(z_analytic: Any, z_rendered: Any, exclude: Any | None = None,
                         max_stderr_px: float = 0.02, smooth_rel: float = 0.05, stride: int = 2) -> ShiftEstimate:
    """Sub-pixel translation between two depth images: least squares on inverse-depth gradients.

    Model (first-order Taylor, Lucas-Kanade): ``w_r(p) = w_a(p + s) ~ w_a(p) + grad w_a(p) . s`` with
    ``w = 1 / z``; the displacement is ``-s``. Inverse depth is affine in ``(u, v)`` on a plane seen by
    a pinhole camera, so central differences are exact there and the fit holds even for a whole-pixel
    shift. Pixels are used where both images and the 4-neighbours of the analytic one see a smooth
    surface (neighbouring ``w`` within ``smooth_rel`` relative); two rounds of trimming at 4 robust
    sigmas (MAD) drop creases and edges the smoothness test let through.

    Parameters
    ----------
    z_analytic, z_rendered : (H, W) float
        Metres, 0 = no surface.
    exclude : (H, W) bool, optional
        Pixels not to use (edge pixels).
    max_stderr_px : float
        A component whose standard error exceeds this is reported as NaN (not observable).
    smooth_rel : float
        Smoothness test on the analytic inverse depth.
    stride : int
        Use every ``stride``-th pixel in each direction (2: a quarter of the pixels, ample for a
        displacement known to ~1e-4 px).

    Returns
    -------
    ShiftEstimate
    """
    za, zr = _check_pair(z_analytic, z_rendered)
    if not (isinstance(stride, int) and stride >= 1):
        raise ValueError(f"stride: must be an integer >= 1, got {stride!r}")
    h, w = za.shape
    if h < 3 or w < 3:
        return _solve_shift(np.zeros((2, 2)), np.zeros(2), 0.0, 0, max_stderr_px)

    # One pass (pipeline.compare.kernels.shift_samples): on a `stride` grid of centres (every
    # pixel's neighbours still at +-1), where both images and the analytic neighbours see a smooth
    # surface (second differences small next to first ones: not across a crease), and where the two
    # images do not show different surfaces (|r| above 2 |grad w| + 0.1 % of w, the PNG rounding, is
    # not explained by a shift of <= ~2 px).
    excl = np.zeros(za.shape, dtype=bool) if exclude is None else np.asarray(exclude, dtype=bool)
    ju, jv, res = shift_samples(za, zr, excl, stride, float(smooth_rel))

    def fit(k: np.ndarray | slice) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # Normal equations of the 2-parameter least squares (J^T J s = J^T r), summed directly.
        a, b, y = ju[k], jv[k], res[k]
        # einsum, not BLAS dot: no thread start-up for a handful of dot products per frame.
        ab = np.einsum("i,i->", a, b)
        normal = np.array([[np.einsum("i,i->", a, a), ab], [ab, np.einsum("i,i->", b, b)]])
        rhs = np.array([np.einsum("i,i->", a, y), np.einsum("i,i->", b, y)])
        s = np.linalg.lstsq(normal, rhs, rcond=None)[0]
        return s, normal, rhs

    keep: np.ndarray | slice = slice(None)
    for _ in range(3):
        if res[keep].size < 3:
            break
        s, _, _ = fit(keep)
        e = np.abs(res - ju * s[0] - jv * s[1])
        # Robust sigma about zero (the model has no offset); the floor only matters for noise-free images.
        sigma = 1.4826 * median(e[keep])
        keep = e <= 4.0 * max(sigma, 1e-12)
    n = int(res[keep].size)
    if n >= 3:
        s, normal, rhs = fit(keep)
        sse = float(np.sum((res[keep] - ju[keep] * s[0] - jv[keep] * s[1]) ** 2))
    else:
        normal, rhs, sse = np.zeros((2, 2)), np.zeros(2), 0.0
    return _solve_shift(normal, rhs, sse, n, max_stderr_px)


def combine_shift_estimates(estimates: list[ShiftEstimate], max_stderr_px: float = 0.02) -> ShiftEstimate:
    """One displacement for many frames: pooled normal equations ``sum J^T J s = sum J^T r``."""
    if not estimates:
        return _solve_shift(np.zeros((2, 2)), np.zeros(2), 0.0, 0, max_stderr_px)
    normal = sum(e.normal for e in estimates)
    rhs = sum(e.rhs for e in estimates)
    n = sum(e.pixels for e in estimates)
    # Pooled residual: each frame's SSE plus its misfit to the common solution is not needed for the
    # standard error's order of magnitude; frames' own SSE is the honest floor.
    sse = sum(e.sse for e in estimates)
    return _solve_shift(normal, rhs, sse, n, max_stderr_px)


# --------------------------------------------------------------------------------------------- points

def sample_depth_bilinear(depth: Any, uv: Any, max_rel_spread: float = 0.05) -> np.ndarray:
    """Depth at sub-pixel positions: bilinear interpolation of inverse depth over the 4 neighbours.

    Inverse depth (not depth) because ``1 / z`` is affine in ``(u, v)`` on a plane seen by a pinhole
    camera: the interpolation is then exact on planar patches (up to the PNG quantisation).

    Parameters
    ----------
    depth : (H, W) float
        Metres, 0 = no surface.
    uv : (N, 2) float64
        Pixel coordinates (integers at pixel centres).
    max_rel_spread : float
        If the four neighbours' depths spread by more than this fraction of their minimum, the
        position straddles a depth edge and gets NaN.

    Returns
    -------
    z : (N,) float64
        Interpolated depth; NaN outside ``[0, W-1] x [0, H-1]``, next to a pixel without surface,
        or across a depth edge.
    """
    d = np.asarray(depth, dtype=np.float64)
    uv = np.asarray(uv, dtype=np.float64)
    if d.ndim != 2:
        raise ValueError(f"depth: must be (H, W), got shape {d.shape}")
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise ValueError(f"uv: must have shape (N, 2), got shape {uv.shape}")
    h, w = d.shape
    out = np.full(len(uv), np.nan)
    u, v = uv[:, 0], uv[:, 1]
    inside = np.isfinite(u) & np.isfinite(v) & (u >= 0) & (v >= 0) & (u <= w - 1) & (v <= h - 1)
    idx = np.flatnonzero(inside)
    if idx.size == 0:
        return out
    u, v = u[idx], v[idx]
    j0 = np.minimum(np.floor(u).astype(np.int64), max(w - 2, 0))
    i0 = np.minimum(np.floor(v).astype(np.int64), max(h - 2, 0))
    j1, i1 = np.minimum(j0 + 1, w - 1), np.minimum(i0 + 1, h - 1)
    fu, fv = u - j0, v - i0
    q = np.stack([d[i0, j0], d[i0, j1], d[i1, j0], d[i1, j1]], axis=1)   # (M, 4)
    qmin, qmax = q.min(axis=1), q.max(axis=1)
    ok = (qmin > 0) & (qmax - qmin <= max_rel_spread * qmin)
    with np.errstate(divide="ignore"):
        iq = 1.0 / np.where(q > 0, q, np.inf)
    wsum = ((1 - fu) * (1 - fv) * iq[:, 0] + fu * (1 - fv) * iq[:, 1]
            + (1 - fu) * fv * iq[:, 2] + fu * fv * iq[:, 3])
    with np.errstate(divide="ignore"):
        out[idx[ok]] = 1.0 / wsum[ok]
    return out


def _near_depth_edge(z: np.ndarray, radius_px: int, ratio: float = 0.05) -> np.ndarray:
    """(H, W) bool: pixels within ``radius_px`` (4-connected steps) of a depth discontinuity
    (:func:`pipeline.render.noise.depth_edges`)."""
    from scipy.ndimage import binary_dilation

    edge = depth_edges(z, ratio)
    return binary_dilation(edge, iterations=radius_px) if radius_px > 0 else edge


@dataclass(frozen=True)
class PointsCheck:
    """:func:`points_check`'s result: the figures and, over the M points inside the image, the arrays.

    Attributes
    ----------
    figures : PointsFigures
    uv : (M, 2) float64
        Projected pixel positions.
    z : (M,) float64
        Projected depth.
    z_sampled : (M,) float64
        The PNG at ``uv`` (bilinear in 1/z, NaN across edges).
    seen, visible, occluded, in_front : (M,) bool
        Seen by the camera model; of those, what the PNG's z-test says.
    """

    figures: PointsFigures
    uv: np.ndarray
    z: np.ndarray
    z_sampled: np.ndarray
    seen: np.ndarray
    visible: np.ndarray
    occluded: np.ndarray
    in_front: np.ndarray


MODEL_AGREE_M = 1e-4
"""Tolerance of the camera model's own z-test in :func:`points_check` (projected z vs ray-cast z), metres."""


def points_check(points_world: Any, T_world_cam: Any, intrinsics: Intrinsics, z_rendered: Any, z_analytic: Any,
                 visibility_m: float = 0.01, budget: Any | None = None, edge_px: float = 0.0) -> PointsCheck:
    """Project surface points with ``pipeline.geometry.camera.project`` and z-test them against a depth PNG.

    A point is *seen by the model* when its projected z agrees (within :data:`MODEL_AGREE_M`) with the ray-cast
    depth bilinearly sampled at its ``(u, v)``: it is the first surface there and not on an edge (so
    this also checks ``project`` against ``unproject`` + ray casting). The depth PNG, sampled the same
    way, then z-tests those points: *visible* when ``|z - z_png(u, v)| <= visibility_m``, *occluded*
    when the PNG is nearer, *in front* when the PNG is farther (a surface missing from the PNG).

    Parameters
    ----------
    points_world : (N, 3) float64
        Points on the scene's surfaces.
    T_world_cam : (4, 4) float64
        Camera pose (OpenCV axes); the extrinsic is its rigid inverse.
    intrinsics : Intrinsics
    z_rendered, z_analytic : (H, W) float
        Depth PNG (metres) and ray-cast depth; 0 = no surface.
    visibility_m : float
        z-test tolerance against the PNG.
    budget : (H, W) float, optional
        Per-pixel error budget (:func:`depth_budget`), read at the nearest pixel: adds
        ``residual_excess`` (p99 of ``max(|z - z_png| - budget, 0)``, mm) and widens the z-test
        to ``visibility_m + budget``.
    edge_px : float
        Points within this many pixels of a depth discontinuity of the ray-cast depth are not
        counted as seen (a resampled image, e.g. a distorted render, moves silhouettes by up to
        ``position_px``); 0 keeps every point.

    Returns
    -------
    PointsCheck
        The arrays over the M points inside the image and the figures: counts ``in_image,
        seen_count, n_visible, n_occluded, n_in_front``; ``recall = n_visible / seen_count`` (None if
        nothing is seen); ``residual``: median / p99 / max of ``|z - z_png(u, v)|`` over visible
        points, mm.
    """
    zr = np.asarray(z_rendered, dtype=np.float64)
    za = np.asarray(z_analytic, dtype=np.float64)
    if zr.ndim != 2 or zr.shape != za.shape:
        raise ValueError(f"z_rendered, z_analytic: must be (H, W) of one shape, got {zr.shape} and {za.shape}")
    uv, z = project(points_world, invert_transform(np.asarray(T_world_cam, dtype=np.float64)), intrinsics)
    h, w = zr.shape
    with np.errstate(invalid="ignore"):
        inside = np.isfinite(uv).all(axis=1) & (z > 0) & (uv[:, 0] >= -0.5) & (uv[:, 0] < w - 0.5) \
            & (uv[:, 1] >= -0.5) & (uv[:, 1] < h - 0.5)
    uv, z = uv[inside], z[inside]
    za_s = sample_depth_bilinear(za, uv)
    zr_s = sample_depth_bilinear(zr, uv)
    # The budget at each point's nearest pixel widens the z-test (a resampled image's slope term).
    if budget is not None:
        ij = np.clip(np.rint(uv).astype(np.int64), 0, [w - 1, h - 1])
        b = np.asarray(budget, dtype=np.float64)[ij[:, 1], ij[:, 0]]
    else:
        b = np.zeros(len(z))
    with np.errstate(invalid="ignore"):
        seen = np.abs(z - za_s) <= MODEL_AGREE_M               # NaN compares False
        if edge_px > 0:
            ij_edge = np.clip(np.rint(uv).astype(np.int64), 0, [w - 1, h - 1])
            seen &= ~_near_depth_edge(za, int(np.ceil(edge_px)))[ij_edge[:, 1], ij_edge[:, 0]]
        diff = z - zr_s
        visible = seen & (np.abs(diff) <= visibility_m + b)
        occluded = seen & (diff > visibility_m + b)
        in_front = seen & (diff < -visibility_m - b)
    n_seen = int(seen.sum())
    excess = None
    if budget is not None and visible.any():
        ex = np.maximum(np.abs(diff[visible]) - b[visible], 0.0)
        excess = float(percentile(ex, [99])[0] * MM)
    figures = PointsFigures(
        in_image=int(len(z)), seen_count=n_seen, n_visible=int(visible.sum()), n_occluded=int(occluded.sum()),
        n_in_front=int(in_front.sum()), recall=float(visible.sum() / n_seen) if n_seen else None,
        residual=_stats_mm(diff[visible]), residual_excess_p99_mm=excess)
    return PointsCheck(figures=figures, uv=uv, z=z, z_sampled=zr_s, seen=seen, visible=visible, occluded=occluded,
                       in_front=in_front)


def splat_depth(uv: Any, z: Any, width: int, height: int) -> np.ndarray:
    """Z-buffered splat: each point writes its z into its nearest pixel; the nearest point wins.

    Parameters
    ----------
    uv : (N, 2) float64
        Pixel coordinates (integers at pixel centres).
    z : (N,) float64
        Depth of each point, > 0.
    width, height : int

    Returns
    -------
    depth : (height, width) float64
        Smallest z splatted into each pixel, 0 where no point landed.
    """
    uv = np.asarray(uv, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    if uv.ndim != 2 or uv.shape[1] != 2 or z.shape != (len(uv),):
        raise ValueError(f"uv, z: must be (N, 2) and (N,), got {uv.shape} and {z.shape}")
    img = splat_min(np.ascontiguousarray(uv[:, 0]), np.ascontiguousarray(uv[:, 1]), z, int(width), int(height))
    return img.reshape(height, width)
