"""Checks of an RGB-D sensor sequence's measured depth: the aligned depth/ and the raw depth_raw/.

A sensor sequence (pipeline.render.rig) holds three depth images per frame: ``depth_gt/`` (the exact depth
of the colour camera, checked strictly by :mod:`pipeline.compare.check`), ``depth/`` (the depth
sensor's measurement aligned into the colour camera) and ``depth_raw/`` (the depth camera's own
image). The aligned depth cannot be exact everywhere: the depth camera sits elsewhere, so

holes
    are *explained* where the depth camera cannot see the colour pixel's surface point
    (disocclusion: a ray from the depth camera's centre to the analytic 3D point hits something
    nearer, or the point is outside its image), within a band of ``r`` colour pixels around those
    regions and around the colour image's depth discontinuities (``r`` = colour pixels per depth
    pixel, at least 1: a depth pixel on a silhouette covers both sides), and where an enabled
    noise dropout model may remove the measurement (``range`` outside its limits, ``grazing`` beyond
    its angle minus 5 degrees, ``dark`` anywhere, ``lateral`` within its 3-sigma band of an edge).
    With noise on, also the *plain-splat cracks* where the noise leaves no single-face normal
    (:func:`plain_splat_cracks`, :func:`surfel_normals_unreliable`): the alignment's surfel splat
    needs a normal from two consecutive depth differences within 10 degrees of each other; once the
    difference of two neighbours' noise (``sqrt(2) sigma_z``) tilts a step of ``z / f`` metres by
    more than that, the depth pixel falls back to the nearest-pixel splat, which leaves a colour
    pixel empty when no depth pixel's point rounds into it (the colour camera has more pixels on
    the surface: a higher focal length, or the surface seen more obliquely).
    The fraction of the analytic surface pixels left unexplained is a check (splat cracks of a
    lower-resolution depth camera are the usual remainder).
values
    where both see a surface and the depth camera sees the point (the band above left out):
    without noise, the excess of ``|dz|`` over the error budget (as for depth_gt, with half a pixel
    of slope: the alignment's splat); with noise, the normalised residual
    ``r = (z_png - z_ray) / sqrt(sigma_z^2 + budget^2)``: its median must be near 0 and its p99
    within a few sigma. ``sigma_z`` is the noise block's axial model (Nguyen et al.: ``a + b (z -
    z0)^2 + c / sqrt(z) theta^2 / (pi/2 - theta)^2``, theta at the depth camera) and the
    quantisation's uniform step ``z^2 s / (f B)`` (variance step^2 / 12).
spurious pixels
    where the aligned depth sees a surface and the ray cast does not (the band left out).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.compare.figures import MeasuredDepthStats
from pipeline.compare.quantiles import median, percentile
from pipeline.geometry.camera import Intrinsics, project_points_cam
from pipeline.geometry.transforms import invert_transform
from pipeline.render.noise import depth_edges

if TYPE_CHECKING:
    from pipeline.compare.raycast import DepthCaster

__all__ = ["DROPOUT_MODELS", "noise_sigma", "depth_camera_sees", "discontinuities", "dilate",
           "measured_depth_statistics", "dropout_mask", "plain_splat_cracks", "surfel_normals_unreliable"]

DROPOUT_MODELS = ("lateral", "grazing", "range", "dark")
"""Noise models that remove measurements (holes that are not disocclusions)."""

MM = 1000.0
SURFEL_STRAIGHT_DEG = 10.0
"""The alignment's single-face test (pipeline.render.noise.normals_from_depth, strict): two consecutive
depth differences along an axis within this angle."""


def noise_sigma(z: Any, models: Mapping[str, Any] | None, theta: Any = None, focal: float | None = None) -> np.ndarray:
    """Standard deviation (metres) of a measured depth about the true z under camera.json's noise models.

    Parameters
    ----------
    z : array, metres (> 0 where there is a surface)
    models : mapping
        camera.json ``noise.models`` (``axial``: a, b, z0, c; ``quantization``: baseline, subpixel,
        focal); None or empty = 0.
    theta : array like ``z``, optional
        Viewing angle at the depth camera (radians) for the axial model's angle term.
    focal : float, optional
        The depth camera's fx (quantisation focal when the block has none).

    Returns
    -------
    sigma : array like ``z``, float64
    """
    from pipeline.render.noise import axial_sigma

    z = np.asarray(z, dtype=np.float64)
    var = np.zeros_like(z)
    models = models or {}
    ax = models.get("axial")
    if ax:
        var += axial_sigma(z, ax["a"], ax["b"], ax.get("z0", 0.0), ax.get("c", 0.0), theta) ** 2
    q = models.get("quantization")
    if q:
        f = q.get("focal") or focal
        if f:
            step = z ** 2 * q["subpixel"] / (f * q["baseline"])
            var += step ** 2 / 12.0       # rounding to a level: uniform over one step
    return np.sqrt(var)


def discontinuities(z: Any, rel: float = 0.05) -> np.ndarray:
    """(H, W) bool: silhouettes and occlusion edges of a depth image, by the rule the noise models use
    (:func:`pipeline.render.noise.depth_edges`: a 4-neighbour misses where the pixel hits, or the
    depths differ by more than ``rel`` of the nearer one)."""
    return depth_edges(np.asarray(z, dtype=np.float64), rel)


def dilate(mask: np.ndarray, radius: int) -> np.ndarray:
    """Square dilation by ``radius`` pixels (OpenCV)."""
    if radius <= 0 or not mask.any():
        return mask.copy()
    import cv2

    kernel = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
    return cv2.dilate(mask.astype(np.uint8), kernel) > 0


def depth_camera_sees(points_color: np.ndarray, T_world_cam: np.ndarray, T_color_depth: np.ndarray,
                      depth_caster: DepthCaster, tol_rel: float = 1e-3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Whether the depth camera sees each point: ray cast from its centre to the point.

    Parameters
    ----------
    points_color : (N, 3) float64
        Points in the colour camera frame (analytic surface points of colour pixels).
    T_world_cam, T_color_depth : (4, 4) float64
    depth_caster : DepthCaster
        Over the scene with the depth camera's intrinsics.
    tol_rel : float
        The first hit may be nearer than the point by ``1 mm + tol_rel z`` and still be it.

    Returns
    -------
    sees : (N,) bool
        Inside the depth image (``[-0.5, W - 0.5)``), in front of the camera, first surface.
    z_depth : (N,) float64
        z of each point in the depth camera frame.
    face : (N,) int64
        Triangle the depth camera's ray hits first (-1: none).
    """
    T_depth_color = invert_transform(np.asarray(T_color_depth, dtype=np.float64))
    P_d = points_color @ T_depth_color[:3, :3].T + T_depth_color[:3, 3]
    intr: Intrinsics = depth_caster.intrinsics
    z_d = P_d[:, 2]
    front = z_d > 1e-9
    uv, _ = project_points_cam(np.where(front[:, None], P_d, [0.0, 0.0, 1.0]), intr)
    with np.errstate(invalid="ignore"):
        inside = front & np.isfinite(uv).all(axis=1) & (uv[:, 0] >= -0.5) & (uv[:, 0] < intr.width - 0.5) \
            & (uv[:, 1] >= -0.5) & (uv[:, 1] < intr.height - 0.5)
    sees = np.zeros(len(P_d), dtype=bool)
    face = np.full(len(P_d), -1, dtype=np.int64)
    idx = np.flatnonzero(inside)
    if idx.size:
        z_hit, f_hit = depth_caster.cast_dirs(np.asarray(T_world_cam) @ T_color_depth, P_d[idx] / z_d[idx, None])
        sees[idx] = (z_hit > 0) & (z_hit >= z_d[idx] - (1e-3 + tol_rel * z_d[idx]))
        face[idx] = f_hit
    return sees, z_d, face


def surfel_normals_unreliable(z_depth: Any, sigma: Any, focal: float) -> np.ndarray:
    """Pixels where depth noise defeats the alignment's single-face normal test.

    Neighbouring depth pixels are ``z / f`` metres apart sideways; the difference of their noisy
    depths has standard deviation ``sqrt(2) sigma_z``, so it tilts the step by ``atan(sqrt(2)
    sigma_z f / z)``. Beyond :data:`SURFEL_STRAIGHT_DEG` two consecutive steps are typically no
    longer "straight" and the depth pixel gets no surfel (nearest-pixel splat instead).

    Parameters
    ----------
    z_depth : (H, W) float
        True z at the depth camera (metres, 0 = no surface).
    sigma : (H, W) float
        Noise standard deviation (metres, :func:`noise_sigma`).
    focal : float
        The depth camera's fx (pixels).

    Returns
    -------
    unreliable : (H, W) bool
    """
    z = np.asarray(z_depth, dtype=np.float64)
    s = np.asarray(sigma, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        tilt = math.sqrt(2.0) * s * float(focal) / z
    return (z > 0) & (tilt > math.tan(math.radians(SURFEL_STRAIGHT_DEG)))


def plain_splat_cracks(z_depth_image: Any, dirs_depth: np.ndarray, color_intrinsics: Intrinsics,
                       T_color_depth: np.ndarray, sigma: Any = None, k_sigma: float = 3.0) -> np.ndarray:
    """Colour pixels the nearest-pixel splat of the depth camera's image may leave empty.

    Each depth pixel's analytic point ``z d`` goes to the colour pixel nearest its projection
    (``p_color = T_color_depth p_depth``). A pixel is *surely covered* when some point, moved along its
    depth ray anywhere within ``z +- k_sigma sigma`` (the noise), still rounds to it; every other colour
    pixel is a possible crack. The projection of that segment is a segment, so its two ends decide.

    Parameters
    ----------
    z_depth_image : (H_d, W_d) float
        Analytic z of the depth camera's pixels (metres, 0 = no surface).
    dirs_depth : (H_d * W_d, 3) float64
        The depth pixels' ray directions with unit z (``DepthCaster.dirs_cam``).
    color_intrinsics : Intrinsics
    T_color_depth : (4, 4) float64
    sigma : (H_d, W_d) float, optional
        Noise standard deviation at each depth pixel (metres); None = exact points.
    k_sigma : float
        Half-width of the noise interval in sigmas.

    Returns
    -------
    cracks : (H_c, W_c) bool
    """
    z = np.asarray(z_depth_image, dtype=np.float64).reshape(-1)
    valid = np.flatnonzero(np.isfinite(z) & (z > 0))
    half = np.zeros(valid.size) if sigma is None else k_sigma * np.asarray(sigma, dtype=np.float64).reshape(-1)[valid]
    T = np.asarray(T_color_depth, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    w, h = color_intrinsics.width, color_intrinsics.height
    ends = []
    for sign in (-1.0, 1.0):
        zz = np.maximum(z[valid] + sign * half, 1e-3 * z[valid])
        uv, zc = project_points_cam((dirs_depth[valid] * zz[:, None]) @ R.T + t, color_intrinsics)
        with np.errstate(invalid="ignore"):
            ends.append(np.where((zc > 0)[:, None], np.rint(uv), np.nan))
    with np.errstate(invalid="ignore"):
        col, row = ends[0][:, 0], ends[0][:, 1]
        sure = (ends[0] == ends[1]).all(axis=1) & (col >= 0) & (col < w) & (row >= 0) & (row < h)
    covered = np.zeros(w * h, dtype=bool)
    covered[(row[sure] * w + col[sure]).astype(np.int64)] = True
    return ~covered.reshape(h, w)


def measured_depth_statistics(z_measured: Any, z_analytic: Any, budget: np.ndarray, *, sees: np.ndarray,
                              band: np.ndarray, dropout_ok: np.ndarray, sigma: np.ndarray | None,
                              cracks: np.ndarray | None = None) -> MeasuredDepthStats:
    """Figures of a measured (aligned or raw) depth image against the ray cast.

    Parameters
    ----------
    z_measured, z_analytic : (H, W) float
        Metres, 0 = no surface.
    budget : (H, W) float64
        Error budget of a correct image (metres, :func:`pipeline.compare.metrics.depth_budget`, plus the
        alignment's half-pixel slope allowance for an aligned image).
    sees : (H, W) bool
        Pixels whose analytic surface point the measuring camera sees.
    band : (H, W) bool
        Pixels next to an edge or a disocclusion: left out of every figure.
    dropout_ok : (H, W) bool
        Holes an enabled dropout model explains.
    sigma : (H, W) float64 or None
        Noise standard deviation (metres); None = noiseless: the excess over the budget is used.
    cracks : (H, W) bool, optional
        Holes the alignment's plain splat explains (noisy depth without surfels), counted after the
        dropout models.

    Returns
    -------
    MeasuredDepthStats
        ``surface_pixels`` (analytic), ``holes``, ``holes_disoccluded``, ``holes_dropout``,
        ``holes_band``, ``holes_splat`` (cracks), ``holes_unexplained`` and ``unexplained_fraction``; ``spurious`` /
        ``spurious_fraction`` (measured sees, analytic does not, band left out); ``count`` of
        compared pixels; ``median_mm, p99_mm`` of ``|dz|``; noiseless: ``excess_median_mm,
        excess_p99_mm``; noisy: ``z_median`` (median normalised residual), ``z_p99`` (p99 of
        ``|r|``), ``sigma_median_mm``.
    """
    zm = np.asarray(z_measured, dtype=np.float64)
    za = np.asarray(z_analytic, dtype=np.float64)
    hit_a, hit_m = za > 0, zm > 0
    holes = hit_a & ~hit_m
    disoccluded = holes & ~sees
    in_band = holes & sees & band
    by_dropout = holes & sees & ~band & dropout_ok
    rest = holes & sees & ~band & ~dropout_ok
    by_crack = rest & cracks if cracks is not None else np.zeros_like(rest)
    unexplained = rest & ~by_crack
    spurious = hit_m & ~hit_a & ~band
    n_a = int(hit_a.sum())
    use = hit_a & hit_m & sees & ~band
    dz = zm[use] - za[use]
    values: dict[str, float] = {}
    if dz.size:
        values["median_mm"], values["p99_mm"] = (float(x) for x in percentile(np.abs(dz), [50, 99]) * MM)
        if sigma is None:
            excess = np.maximum(np.abs(dz) - budget[use], 0.0)
            values["excess_median_mm"], values["excess_p99_mm"] = (
                float(x) for x in percentile(excess, [50, 99]) * MM)
        else:
            r = dz / np.sqrt(sigma[use] ** 2 + budget[use] ** 2)
            values["z_median"] = median(r)
            values["z_p99"] = float(percentile(np.abs(r), [99])[0])
            values["sigma_median_mm"] = float(median(sigma[use]) * MM)
    return MeasuredDepthStats(
        surface_pixels=n_a, holes=int(holes.sum()), holes_disoccluded=int(disoccluded.sum()),
        holes_band=int(in_band.sum()), holes_dropout=int(by_dropout.sum()), holes_splat=int(by_crack.sum()),
        holes_unexplained=int(unexplained.sum()),
        unexplained_fraction=float(unexplained.sum() / n_a) if n_a else None,
        spurious=int(spurious.sum()), spurious_fraction=float(spurious.sum() / n_a) if n_a else None,
        count=int(dz.size), **values)


def lateral_band_radius(z_clean: np.ndarray, intrinsics: Intrinsics, lateral: Mapping[str, Any]) -> int:
    """Pixels of the band in which the lateral model jittered a depth camera image.

    The same rule as :func:`pipeline.render.noise.add_lateral_noise` inside ``apply_noise``:
    ``ceil(3 max sigma_L(theta))`` over the :func:`~pipeline.render.noise.depth_edges` pixels of the
    clean image, with the viewing angles of :func:`~pipeline.render.noise.viewing_angles`. One grazing
    edge pixel widens the whole band (sigma_L grows like theta / (pi/2 - theta)).

    Parameters
    ----------
    z_clean : (H, W) float64
        Noise-free z of the depth camera image (the ray cast), 0 = none.
    intrinsics : Intrinsics
        The depth camera.
    lateral : camera.json ``noise.models.lateral`` (a_px, b_px, edge_ratio).
    """
    from pipeline.render.noise import depth_edges, lateral_sigma_px, viewing_angles

    edges = depth_edges(z_clean, lateral.get("edge_ratio", 0.05))
    if not edges.any():
        return 0
    sigma = lateral_sigma_px(viewing_angles(z_clean, intrinsics), lateral["a_px"], lateral.get("b_px", 0.0))
    peak = float(np.nanmax(np.where(edges, sigma, np.nan)))
    return int(math.ceil(3.0 * peak)) if np.isfinite(peak) else 0


def dropout_mask(models: Mapping[str, Any] | None, z_depth: np.ndarray, theta: np.ndarray | None,
                 edges: np.ndarray, sigma: np.ndarray | None) -> tuple[np.ndarray, int]:
    """Pixels where an enabled dropout model may have removed the measurement, and the lateral band.

    Parameters
    ----------
    models : camera.json ``noise.models`` (None: no noise)
    z_depth : (H, W) float64
        True z at the depth camera of each pixel's surface point (0: none).
    theta : (H, W) float64 or None
        Viewing angle at the depth camera (radians).
    edges : (H, W) bool
        Depth discontinuities of the image being checked.
    sigma : (H, W) float64 or None
        Noise sigma (for the range limits' margin).

    Returns
    -------
    ok : (H, W) bool
    lateral_radius : int
        Pixels of the lateral model's band (0 when off).
    """
    ok = np.zeros(z_depth.shape, dtype=bool)
    models = models or {}
    radius = 0
    if models.get("dark"):
        ok[:] = True
    rng = models.get("range")
    if rng:
        margin = 3.0 * (sigma if sigma is not None else 0.0) + 1e-3
        lo = rng.get("min") or 0.0
        hi = math.inf if rng.get("max") is None else rng["max"]
        ok |= (z_depth < lo + margin) | (z_depth > hi - margin)
    graz = models.get("grazing")
    if graz and theta is not None:
        with np.errstate(invalid="ignore"):
            ok |= theta > math.radians(graz["max_angle_deg"] - 5.0)
    lat = models.get("lateral")
    if lat:
        radius = int(math.ceil(3.0 * (lat["a_px"] + 0.5))) + 1
        ok |= dilate(edges, radius)
    return ok, radius
