"""Compare a sequence on disk with the camera model and the scene: figures, checks, verdict, causes.

:func:`compare_sequence` is the library entry point of ``camloop compare SEQ_DIR``. It reads the
sequence (``pipeline.formats.sequence.read_sequence``) and the scene it was rendered from, computes every
figure in memory, and only then writes ``SEQ_DIR/compare/`` (report.json, report.md, pictures), so bad
input (a CamloopError) leaves nothing behind.

Per frame
    1. analytic depth: one ray per pixel centre (:class:`~pipeline.compare.raycast.DepthCaster`);
    2. depth figures on pixels where both see a surface: median, p99, max ``|dz|``; silhouette IoU and
       the pixels where only one sees a surface; edge pixels (centre on an edge) counted apart;
    3. best-fit sub-pixel displacement of the rendered image (names half-pixel and whole-pixel shifts);
    4. projected surface points: ``camera.project``, z-test against the depth PNG, residual of z.
Verdict
    every check of :class:`Tolerances` holds on every frame (and the pooled displacement is small).
Causes
    when it fails, the classic bugs are tested by name: half-pixel principal point, whole-pixel shift,
    OpenGL/OpenCV axis flip, distance along the ray instead of z, a wrong depth scale, distortion not
    applied or applied the wrong way round.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.compare.metrics import (
    ShiftEstimate,
    combine_shift_estimates,
    depth_budget,
    depth_statistics,
    edge_pixels,
    estimate_image_shift,
    points_check,
    silhouette_statistics,
    splat_depth,
)
from pipeline.compare.raycast import BACKENDS, DepthCaster
from pipeline.errors import CamloopError
from pipeline.geometry.camera import Intrinsics, project
from pipeline.geometry.transforms import invert_transform
from pipeline.progress import progress_bar
from pipeline.render.renderer import DEFAULT_ZFAR, DEFAULT_ZNEAR

__all__ = ["CompareReport", "FramePicture", "Tolerances", "compare_sequence", "GL_FLIP"]

GL_FLIP = np.diag([1.0, -1.0, -1.0, 1.0])
"""``T_world_cam_gl = T_world_cam_cv @ GL_FLIP`` (CONVENTIONS.md); the axis-flip hypothesis."""

COMPARE_DIR = "compare"


@dataclass(frozen=True)
class Tolerances:
    """Thresholds of the verdict and the error model of a correct render (README: "camloop compare").

    A correct depth PNG differs from the ray cast by at most the per-pixel *error budget*
    ``0.5 / depth_scale + 2 dz_24(z) + position_px |grad z|`` (PNG rounding, two steps of the 24-bit
    depth buffer of a renderer with planes ``znear_m``, ``zfar_m``, and a resampling allowance); the
    depth checks measure the *excess* ``max(|dz| - budget, 0)``, which is 0 almost everywhere on a
    correct render whatever the depth range.

    Attributes
    ----------
    depth_median_mm : float
        Largest per-frame median excess (mm): a bias over most of the image.
    depth_p99_mm : float
        Largest per-frame 99th percentile of the excess (mm), edge pixels left out.
    iou_min : float
        Smallest per-frame silhouette IoU, edge pixels left out. Correct renders: 1.0.
    shift_px : float
        Largest best-fit displacement component (pixels), per frame and pooled. Correct: < 0.005 px.
    points_p99_mm : float
        Largest per-frame p99 excess of ``|z_projected - z_png(u, v)|`` over visible projected points.
    points_recall_min : float
        Smallest fraction of the projected points the camera model sees (first surface, not on an
        edge) that the depth PNG's z-test also shows as visible.
    visibility_mm : float
        z-test tolerance of the projected points (mm).
    edge_eps_px : float
        Jitter of the edge test: a pixel is an edge pixel when rays at ``+-edge_eps_px`` disagree.
    edge_step_mm : float
        A jittered ray farther than this in z hits another surface (edge test); also the ``|dz|``
        above which a both-see pixel is tested.
    position_px : float
        Sample-position allowance (pixels, >= 0) for resampled images (a distorted sequence made by
        remapping a pinhole render with nearest-neighbour depth: about 0.5 source pixels); widens
        the budget by ``position_px |grad z|`` and the edge test to ``max(edge_eps_px, position_px)``.
    znear_m, zfar_m : float
        The renderer's clipping planes (pipeline.render.renderer defaults), for the depth-buffer term. Left
        at the defaults, manifest.json's ``renderer`` block (when present) supplies them.
    aligned_median_mm, aligned_p99_mm : float
        Noiseless sensor depth (aligned depth/, raw depth_raw/ of a distorted or lower-resolution
        rig): largest per-frame median / p99 excess over the budget plus half a depth pixel of slope.
    noise_median_sigma, noise_p99_sigma : float
        Noisy sensor depth: largest |median| and p99 of ``|r|``, ``r = dz / sigma`` (the noise
        block's model; a Gaussian has p99 |r| = 2.58).
    holes_unexplained_max : float
        Largest fraction of the analytic surface pixels that are holes of the sensor depth no
        disocclusion, edge band or dropout model explains.
    spurious_max : float
        Largest fraction (of the analytic surface pixels) where the sensor depth sees a surface
        and the ray cast does not (edge band left out).
    """

    depth_median_mm: float = 0.05
    depth_p99_mm: float = 0.25
    iou_min: float = 0.999
    shift_px: float = 0.05
    points_p99_mm: float = 0.25
    points_recall_min: float = 0.99
    visibility_mm: float = 10.0
    edge_eps_px: float = 0.01
    edge_step_mm: float = 1.0
    position_px: float = 0.0
    znear_m: float = DEFAULT_ZNEAR
    zfar_m: float = DEFAULT_ZFAR
    aligned_median_mm: float = 0.25
    aligned_p99_mm: float = 2.0
    noise_median_sigma: float = 0.25
    noise_p99_sigma: float = 4.0
    holes_unexplained_max: float = 0.02
    spurious_max: float = 0.01

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            ok_number = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
            if not ok_number or value < 0 or (value == 0 and f.name != "position_px"):
                need = ">= 0" if f.name == "position_px" else "> 0"
                raise CamloopError(f"must be a number {need}, got {value!r}", field=f.name)
            object.__setattr__(self, f.name, float(value))
        for name in ("iou_min", "points_recall_min"):
            if getattr(self, name) > 1:
                raise CamloopError(f"must be in (0, 1], got {getattr(self, name)}", field=name)
        if self.zfar_m <= self.znear_m:
            raise CamloopError(f"must be > znear_m ({self.znear_m:g}), got {self.zfar_m:g}", field="zfar_m")


@dataclass
class FramePicture:
    """The arrays one frame's picture needs (kept for a few frames only)."""

    index: int
    rgb: np.ndarray            # (H, W, 3) uint8
    z_analytic: np.ndarray     # (H, W) float64, metres
    z_rendered: np.ndarray     # (H, W) float64, metres
    edge: np.ndarray           # (H, W) bool
    excluded: np.ndarray       # (H, W) bool (edge or out of the PNG's range)
    points: dict               # points_check output
    budget: np.ndarray         # (H, W) float64, metres: error budget per pixel
    splat: np.ndarray          # (H, W) float64, metres
    splat_points: int
    metrics: dict
    depth_scale: float


@dataclass
class CompareReport:
    """Everything ``camloop compare`` found; ``to_dict()`` is report.json."""

    sequence: str
    scene: str
    agrees: bool
    checks: list[dict]
    causes: list[dict]
    frames: list[dict]
    summary: dict
    tolerances: dict
    settings: dict
    timings_s: dict
    out_dir: Path | None = None
    pictures: list[FramePicture] = field(default_factory=list, repr=False)
    picture_files: dict = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "sequence": self.sequence, "scene": self.scene, "agrees": self.agrees,
            "verdict": "agrees" if self.agrees else "disagrees",
            "checks": self.checks, "causes": self.causes, "summary": self.summary,
            "tolerances": self.tolerances, "settings": self.settings, "timings_s": self.timings_s,
            "pictures": self.picture_files, "frames": self.frames,
        }

    @property
    def reasons(self) -> list[str]:
        """One line per failed check, then one per named cause."""
        return [c["message"] for c in self.checks if not c["ok"]] + [c["message"] for c in self.causes]


# --------------------------------------------------------------------------------------------- one frame

def compare_frame(caster: DepthCaster, T_world_cam: np.ndarray, z_rendered: np.ndarray,
                  points_world: np.ndarray, tol: Tolerances, depth_scale: float,
                  keep_arrays: bool = False, splat_points: np.ndarray | None = None,
                  analytic: tuple[np.ndarray, np.ndarray] | None = None, ignore_back_faces: bool = False,
                  ) -> tuple[dict, ShiftEstimate, dict | None]:
    """All figures of one frame.

    Parameters
    ----------
    caster : DepthCaster
    T_world_cam : (4, 4) float64
        The frame's pose from groundtruth.txt.
    z_rendered : (H, W) float
        The depth PNG in metres.
    points_world : (P, 3) float64
        Surface samples of the scene.
    tol : Tolerances
    depth_scale : float
        Of the PNG; depths at or beyond its range (65535 / depth_scale) are left out.
    keep_arrays : bool
        Also return the arrays a picture needs.
    splat_points : (Q, 3) float64, optional
        Points for the z-buffered splat picture (denser than ``points_world``, so that the nearest
        surface covers each pixel); default ``points_world``.
    analytic : ((H, W) float64, (H, W) int64), optional
        ``caster.cast_with_faces(T_world_cam)`` when already cast.
    ignore_back_faces : bool
        Leave out pixels whose analytic hit is a triangle's back face (a render with back faces
        culled may legitimately show something else there); counted in ``back_face_pixels``.

    Returns
    -------
    metrics : dict
        ``depth``, ``silhouette``, ``shift``, ``points``, ``edge_pixels``, ``out_of_range_pixels``.
    shift : ShiftEstimate
    arrays : dict or None
    """
    z_a, face_a = analytic if analytic is not None else caster.cast_with_faces(T_world_cam)
    z_r = np.asarray(z_rendered, dtype=np.float64)
    z_max = (65535 - 0.5) / depth_scale
    out_of_range = (z_a >= z_max) | (z_r >= z_max)
    back = np.zeros(z_a.shape, dtype=bool)
    if ignore_back_faces:
        back = back_facing(caster, T_world_cam, face_a)
        out_of_range |= back
    hit_a, hit_r = z_a > 0, z_r > 0
    step = tol.edge_step_mm / 1000.0
    budget = depth_budget(z_a, depth_scale, tol.znear_m, tol.zfar_m, tol.position_px)
    with np.errstate(invalid="ignore"):
        candidates = ((hit_a != hit_r) | (hit_a & hit_r & (np.abs(z_r - z_a) > np.maximum(step, budget))))
    candidates &= ~out_of_range
    edge = edge_pixels(caster, T_world_cam, z_a, candidates, eps_px=max(tol.edge_eps_px, tol.position_px),
                       step_m=step, face_analytic=face_a)
    excluded = edge | out_of_range
    depth = depth_statistics(z_a, z_r, excluded, budget=budget)
    sil = silhouette_statistics(z_a, z_r, excluded)
    sil["only_one_on_edge"] = int(np.count_nonzero((hit_a != hit_r) & edge))
    shift = estimate_image_shift(z_a, z_r, excluded)
    # Surface points on a back face are not expected in a culled render either.
    pts = points_check(points_world, T_world_cam, caster.intrinsics, z_r, np.where(back, 0.0, z_a),
                       visibility_m=tol.visibility_mm / 1000.0, budget=budget, edge_px=tol.position_px)
    metrics = {
        "depth": depth, "silhouette": sil, "shift": shift.to_dict(),
        "points": {k: v for k, v in pts.items() if not isinstance(v, np.ndarray)},
        "edge_pixels": int(edge.sum()), "out_of_range_pixels": int((out_of_range & ~back).sum()),
        "back_face_pixels": int(back.sum()),
    }
    arrays = None
    if keep_arrays:
        h, w = z_a.shape
        if splat_points is None:
            uv_s, z_s = pts["uv"], pts["z"]
        else:
            uv_s, z_s = project(splat_points, invert_transform(np.asarray(T_world_cam, dtype=np.float64)),
                                caster.intrinsics)
        arrays = {"z_analytic": z_a, "z_rendered": z_r, "edge": edge, "excluded": excluded, "points": pts,
                  "budget": budget, "splat": splat_depth(uv_s, z_s, w, h), "splat_points": int(len(z_s))}
    return metrics, shift, arrays


def back_facing(caster: DepthCaster, T_world_cam: np.ndarray, face: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels whose ray hits its triangle from behind (``n . d > 0``, n the winding's normal)."""
    f = np.asarray(face).reshape(-1)
    out = np.zeros(f.size, dtype=bool)
    hit = np.flatnonzero(f >= 0)
    if hit.size:
        d_world = caster._dirs_cam[hit] @ np.asarray(T_world_cam, dtype=np.float64)[:3, :3].T
        out[hit] = np.einsum("ij,ij->i", caster._normals[f[hit]], d_world) > 0
    return out.reshape(np.shape(face))


def frame_checks(metrics: dict, tol: Tolerances) -> dict[str, tuple[float | None, bool]]:
    """Each check of one frame: ``name -> (value, ok)``; a figure that cannot be computed passes."""
    d, s, p = metrics["depth"], metrics["silhouette"], metrics["points"]
    shift = [abs(x) for x in (metrics["shift"]["du_px"], metrics["shift"]["dv_px"]) if x is not None]
    out: dict[str, tuple[float | None, bool]] = {}

    def upper(name: str, value: float | None, limit: float) -> None:
        out[name] = (value, value is None or value <= limit)

    def lower(name: str, value: float | None, limit: float) -> None:
        out[name] = (value, value is None or value >= limit)

    upper("depth_median_mm", d["excess_median_mm"], tol.depth_median_mm)
    upper("depth_p99_mm", d["excess_p99_mm"], tol.depth_p99_mm)
    lower("iou", s["iou"], tol.iou_min)
    upper("shift_px", max(shift) if shift else None, tol.shift_px)
    upper("points_p99_mm", p["residual_excess_p99_mm"], tol.points_p99_mm)
    lower("points_recall", p["recall"], tol.points_recall_min)
    return out


CHECKS = {
    # name: (label, unit, "max"/"min", tolerance attribute)
    "depth_median_mm": ("median |dz| beyond the error budget (depth PNG vs ray cast)", "mm", "max",
                        "depth_median_mm"),
    "depth_p99_mm": ("p99 |dz| beyond the error budget (depth PNG vs ray cast)", "mm", "max", "depth_p99_mm"),
    "iou": ("silhouette IoU", "", "min", "iou_min"),
    "shift_px": ("best-fit image displacement", "px", "max", "shift_px"),
    "points_p99_mm": ("p99 |z projected - z PNG| beyond the budget, visible points", "mm", "max",
                      "points_p99_mm"),
    "points_recall": ("projected points the PNG shows visible", "", "min", "points_recall_min"),
}


SENSOR_CHECKS = {
    # name: (label, unit, "max"/"min", tolerance attribute, figure, noisy?) -- None: both
    "depth_median_mm": ("median |dz| beyond the budget + half a depth pixel of slope", "mm", "max",
                        "aligned_median_mm", "excess_median_mm", False),
    "depth_p99_mm": ("p99 |dz| beyond the budget + half a depth pixel of slope", "mm", "max",
                     "aligned_p99_mm", "excess_p99_mm", False),
    "noise_median": ("|median dz / sigma| (noise model)", "", "max", "noise_median_sigma", "z_median", True),
    "noise_p99": ("p99 |dz / sigma| (noise model)", "", "max", "noise_p99_sigma", "z_p99", True),
    "holes_unexplained": ("holes no disocclusion, edge or dropout model explains (fraction of surface "
                          "pixels)", "", "max", "holes_unexplained_max", "unexplained_fraction", None),
    "spurious": ("surface where the ray cast sees none (fraction of surface pixels)", "", "max", "spurious_max",
                 "spurious_fraction", None),
}

KIND_LABELS = {"gt": "ground-truth depth (depth_gt/)", "aligned": "aligned depth (depth/)",
               "raw": "raw sensor depth (depth_raw/)", "depth": None}


def sensor_frame_checks(stats: dict, tol: Tolerances, noisy: bool) -> dict[str, tuple[float | None, bool]]:
    """The checks of one frame's sensor figures (:func:`pipeline.compare.sensor.measured_depth_statistics`)."""
    out: dict[str, tuple[float | None, bool]] = {}
    for name, (_, _, _, attr, figure, when) in SENSOR_CHECKS.items():
        if when is not None and when != noisy:
            continue
        value = stats[figure]
        value = abs(value) if (value is not None and name == "noise_median") else value
        out[name] = (value, value is None or value <= getattr(tol, attr))
    return out


class SensorCheck:
    """What the aligned and raw checks of a sensor sequence need (casters, rig, noise models)."""

    def __init__(self, seq, mesh, backend: str, tol: Tolerances):
        self.noise = (seq.camera or {}).get("noise") if seq.camera else None
        self.models = (self.noise or {}).get("models") or None
        self.noisy = bool(self.models)
        self.has_sensor = seq.depth_sensor is not None
        self.T_color_depth = seq.T_color_depth if self.has_sensor else np.eye(4)
        self.depth_caster = DepthCaster(mesh, seq.depth_sensor, backend) if self.has_sensor else None
        self.has_raw = self.has_sensor and bool(seq.depth_raw_paths)
        self.hole_filling = bool(((seq.camera or {}).get("depth_sensor") or {}).get("hole_filling"))
        # Culling reaches the depth camera too: its back-face pixels are left out like the colour camera's.
        self.culled = ((seq.manifest or {}).get("renderer") or {}).get("back_faces") == "culled"
        d_intr = seq.depth_sensor or seq.intrinsics
        # Colour pixels per depth pixel: the width of a depth pixel's footprint in the colour image.
        self.radius = max(1, int(math.ceil(seq.intrinsics.fx / d_intr.fx - 1e-9)))
        self.depth_fx = d_intr.fx
        self.raw_tol = replace_tolerances(tol, position_px=max(tol.position_px,
                                                                0.5 if d_intr.distortion is not None else 0.0))

    def aligned(self, caster: DepthCaster, T_world_cam: np.ndarray, z_a: np.ndarray, face_a: np.ndarray,
                z_aligned: np.ndarray, tol: Tolerances, depth_scale: float) -> dict:
        """Figures of depth/ (the sensor depth aligned to colour) against the colour camera's ray cast."""
        from pipeline.compare.metrics import depth_gradient_norm
        from pipeline.compare.sensor import (
            depth_camera_sees,
            dilate,
            discontinuities,
            dropout_mask,
            measured_depth_statistics,
            noise_sigma,
            plain_splat_cracks,
            surfel_normals_unreliable,
        )

        T = np.asarray(T_world_cam, dtype=np.float64)
        flat = z_a.reshape(-1)
        hit = np.flatnonzero(flat > 0)
        P_c = caster._dirs_cam[hit] * flat[hit, None]
        sees = np.zeros(flat.size, dtype=bool)
        z_depth = np.zeros(flat.size)
        theta = np.full(flat.size, np.nan)
        if self.depth_caster is not None:
            s, zd, _ = depth_camera_sees(P_c, T, self.T_color_depth, self.depth_caster)
            sees[hit], z_depth[hit] = s, zd
        else:                       # noise only: the colour camera is the depth camera
            sees[hit], z_depth[hit] = True, flat[hit]
        if hit.size:
            # Viewing angle at the depth camera (noise models): triangle normal vs the ray to the point.
            P_w = P_c @ T[:3, :3].T + T[:3, 3]
            v = P_w - (T @ self.T_color_depth)[:3, 3]
            n = caster._normals[face_a.reshape(-1)[hit]]
            cos = np.abs(np.einsum("ij,ij->i", n, v)) / (np.linalg.norm(n, axis=1) * np.linalg.norm(v, axis=1))
            theta[hit] = np.arccos(np.clip(cos, 0.0, 1.0))
        shape = z_a.shape
        sees, z_depth, theta = sees.reshape(shape), z_depth.reshape(shape), theta.reshape(shape)
        disc = discontinuities(z_a)
        band = dilate((z_a > 0) & ~sees, self.radius) | dilate(disc, self.radius)
        if self.culled:
            band |= back_facing(caster, T, face_a)
        sigma = noise_sigma(z_depth, self.models, theta, self.depth_fx) if self.noisy else None
        dropout_ok, lateral = dropout_mask(self.models, z_depth, theta, disc, sigma)
        if lateral:
            band |= dilate(disc, self.radius + lateral)
        cracks = None
        if self.noisy and self.depth_caster is not None:
            # Noisy depth loses the surfels' single-face normals: those pixels are splatted to their
            # nearest colour pixel, whose cracks are explained (noise interval from the same models).
            dc = self.depth_caster
            z_d, _ = dc.cast_with_faces(T @ self.T_color_depth)
            cracks = plain_splat_cracks(z_d, dc._dirs_cam, caster.intrinsics, self.T_color_depth,
                                        noise_sigma(z_d, self.models, None, self.depth_fx))
            cracks &= surfel_normals_unreliable(z_depth, sigma, self.depth_fx)
        budget = depth_budget(z_a, depth_scale, tol.znear_m, tol.zfar_m, tol.position_px)
        slope = 0.5 * self.radius * depth_gradient_norm(z_a)
        stats = measured_depth_statistics(z_aligned, z_a, budget, sees=sees, band=band, dropout_ok=dropout_ok,
                                          sigma=sigma, position_slope=slope, cracks=cracks)
        stats["checks"] = {k: {"value": v, "ok": ok}
                           for k, (v, ok) in sensor_frame_checks(stats, tol, self.noisy).items()}
        stats["ok"] = all(c["ok"] for c in stats["checks"].values())
        return stats

    def raw(self, T_world_cam: np.ndarray, z_raw: np.ndarray, points_world: np.ndarray, depth_scale: float) -> dict:
        """Figures of depth_raw/ against the depth camera's own ray cast (strict when noiseless)."""
        from pipeline.compare.sensor import (
            dilate,
            discontinuities,
            dropout_mask,
            lateral_band_radius,
            measured_depth_statistics,
            noise_sigma,
        )

        tol = self.raw_tol
        T_wd = np.asarray(T_world_cam, dtype=np.float64) @ self.T_color_depth
        dc = self.depth_caster
        z_a, face = dc.cast_with_faces(T_wd)
        if not self.noisy:
            metrics, shift, _ = compare_frame(dc, T_wd, z_raw, points_world, tol, depth_scale, analytic=(z_a, face),
                                              ignore_back_faces=self.culled)
            checks = frame_checks(metrics, tol)
            metrics["checks"] = {k: {"value": v, "ok": ok} for k, (v, ok) in checks.items()}
            metrics["ok"] = all(ok for _, ok in checks.values())
            metrics["_shift"] = shift
            return metrics
        flat = z_a.reshape(-1)
        theta = np.full(flat.size, np.nan)
        hit = np.flatnonzero(flat > 0)
        if hit.size:
            d_world = dc._dirs_cam[hit] @ T_wd[:3, :3].T
            n = dc._normals[face.reshape(-1)[hit]]
            cos = np.abs(np.einsum("ij,ij->i", n, d_world)) / (np.linalg.norm(n, axis=1)
                                                               * np.linalg.norm(d_world, axis=1))
            theta[hit] = np.arccos(np.clip(cos, 0.0, 1.0))
        theta = theta.reshape(z_a.shape)
        disc = discontinuities(z_a)
        band = dilate(disc, 1)
        if self.culled:
            band |= back_facing(dc, T_wd, face)
        sigma = noise_sigma(z_a, self.models, theta, dc.intrinsics.fx)
        dropout_ok, lateral = dropout_mask(self.models, z_a, theta, disc, sigma)
        if lateral:
            # The raw image is the one the lateral model jittered: its band is known exactly.
            lateral = max(lateral, lateral_band_radius(z_a, dc.intrinsics, self.models["lateral"]))
            band |= dilate(disc, 1 + lateral)
        budget = depth_budget(z_a, depth_scale, tol.znear_m, tol.zfar_m, tol.position_px)
        stats = measured_depth_statistics(z_raw, z_a, budget, sees=z_a > 0, band=band, dropout_ok=dropout_ok,
                                          sigma=sigma)
        stats["checks"] = {k: {"value": v, "ok": ok} for k, (v, ok) in sensor_frame_checks(stats, tol, True).items()}
        stats["ok"] = all(c["ok"] for c in stats["checks"].values())
        return stats


def replace_tolerances(tol: Tolerances, **changes) -> Tolerances:
    from dataclasses import replace

    return replace(tol, **changes)


# --------------------------------------------------------------------------------------------- causes

def _classify_displacement(disp: np.ndarray) -> tuple[str, str] | None:
    """Name a displacement: half-pixel (principal point) or whole-pixel (image shifted)."""
    comps = [x for x in disp if np.isfinite(x)]
    if not comps:
        return None
    if len(comps) < len(disp):
        text = "(" + ", ".join("n/a" if not np.isfinite(x) else f"{x:+.2f}" for x in disp) + ") px"
        return ("image_shift", f"the rendered image is displaced by {text} (du, dv) relative to the camera model")
    text = "(" + ", ".join("n/a" if not np.isfinite(x) else f"{x:+.2f}" for x in disp) + ") px"
    near = [abs(x - round(2 * x) / 2) <= 0.1 for x in comps]
    halves = [abs(round(2 * x) / 2) for x in comps]
    if all(near) and any(h == 0.5 for h in halves) and all(h in (0.0, 0.5) for h in halves):
        return ("half_pixel_offset",
                f"the rendered image is displaced by {text} (du, dv): a half-pixel principal-point offset, "
                "the signature of giving pyrender cx, cy instead of cx + 0.5, cy + 0.5 (corner origin)")
    if all(near) and all(float(h).is_integer() for h in halves) and any(h >= 1 for h in halves):
        return ("whole_pixel_shift",
                f"the rendered image is displaced by {text} (du, dv): the depth images are shifted by whole pixels")
    return ("image_shift", f"the rendered image is displaced by {text} (du, dv) relative to the camera model")


def find_causes(frames: list[dict], pooled: ShiftEstimate, failed: set[str], worst: dict,
                caster: DepthCaster, seq, tol: Tolerances, mesh, load=None) -> list[dict]:
    """Test the classic bugs by name; return those that explain the data.

    The displacement is pooled over all frames. The other hypotheses are re-cast on one frame (the
    lowest IoU, else the worst depth excess) and *explain* it when their analytic depth matches the
    PNG (IoU >= iou_min - 0.01 and p99 excess <= 2 depth_p99_mm) better than the camera model does:
    axis flip (pose @ diag(1, -1, -1, 1)), distance along the ray (z |(x, y, 1)|), depth scale
    (a constant ratio), distortion missing or inverted (negated coefficients, first order).
    """
    causes: list[dict] = []
    if not failed:
        return causes
    if failed & {"shift_px", "depth_p99_mm", "depth_median_mm", "points_p99_mm"}:
        named = _classify_displacement(pooled.displacement)
        big = np.nanmax(np.abs(pooled.displacement)) if np.isfinite(pooled.displacement).any() else 0.0
        if named and big > tol.shift_px:
            causes.append({"name": named[0], "message": named[1], "displacement_px": pooled.to_dict()})

    order = ("iou", "depth_p99_mm", "depth_median_mm", "points_recall", "points_p99_mm", "shift_px")
    i = next((worst[k] for k in order if k in worst), 0)
    T = seq.T_world_cam[i]
    z_r = (load or seq.load_depth)(i).astype(np.float64)
    iou_obs = frames[i]["silhouette"]["iou_all"]
    p99_obs = frames[i]["depth"]["excess_p99_mm"]

    def explains(z_h: np.ndarray) -> tuple[bool, float, float | None]:
        budget = depth_budget(z_h, seq.depth_scale, tol.znear_m, tol.zfar_m, tol.position_px)
        iou_h = silhouette_statistics(z_h, z_r)["iou_all"]
        p99_h = depth_statistics(z_h, z_r, budget=budget)["excess_p99_mm"]
        if p99_h is None or iou_h < tol.iou_min - 0.01 or p99_h > 2 * tol.depth_p99_mm:
            return False, iou_h, p99_h
        return iou_h > iou_obs + 1e-3 or (p99_obs is not None and p99_h < 0.5 * p99_obs), iou_h, p99_h

    def add(name: str, text: str, iou_h: float, p99_h: float | None, **extra) -> None:
        p99_text = "n/a" if p99_h is None else f"{p99_h:.3f} mm"
        causes.append({"name": name, "frame": i, "iou": iou_h, "excess_p99_mm": p99_h, **extra,
                       "message": f"frame {i}: {text} (that model matches the PNG: IoU {iou_h:.4f}, "
                                  f"p99 excess {p99_text}; the camera model: IoU {iou_obs:.4f})"})

    flip_text = ("a pose given in OpenGL axes where OpenCV axes are expected (or converted twice): "
                 "the camera turned by diag(1, -1, -1, 1)")
    if failed & {"iou", "depth_p99_mm", "depth_median_mm", "points_recall"}:
        z_flip = caster.cast(T @ GL_FLIP)
        ok, iou_h, p99_h = explains(z_flip)
        if ok:
            add("axis_flip", f"the depth is what {flip_text} sees", iou_h, p99_h)
        elif not (z_r > 0).any() and not (z_flip > 0).any():
            seen = frames[i]["silhouette"]["analytic_pixels"]
            causes.append({"name": "axis_flip", "frame": i, "evidence": "weak",
                           "message": f"frame {i}: the depth PNG is empty where the camera model sees {seen} px; "
                                      f"consistent with {flip_text}, which would see nothing either"})
    ratio = frames[i]["depth"]["ratio_median"]
    if ratio is not None and abs(ratio - 1) > 1e-4:
        z_a = caster.cast(T)
        norms = np.linalg.norm(caster._dirs_cam, axis=1).reshape(z_r.shape)   # |(x, y, 1)|
        ok, iou_h, p99_h = explains(z_a * norms)
        if ok:
            add("ray_distance", "the PNG holds the distance along the ray, not z along the optical axis",
                iou_h, p99_h)
        else:
            ok, iou_h, p99_h = explains(z_a * ratio)
            if ok:
                add("depth_scale", f"PNG depth = {ratio:.5f} x true z: a wrong depth_scale or unit",
                    iou_h, p99_h, ratio=ratio)
    intr: Intrinsics = caster.intrinsics
    if intr.distortion is not None and failed & {"iou", "depth_p99_mm", "depth_median_mm", "shift_px"}:
        for name, coeffs, text in (("distortion_missing", None, "the image was not distorted (pinhole)"),
                                   ("distortion_inverted", tuple(-c for c in intr.distortion),
                                    "the distortion was applied the wrong way round (undistorted)")):
            hyp = Intrinsics(intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy, distortion=coeffs,
                             skew=intr.skew)
            ok, iou_h, p99_h = explains(DepthCaster(mesh, hyp, caster.backend).cast(T))
            if ok:
                add(name, text, iou_h, p99_h)
                break
    # A hypothesis that explains the frame outranks the displacement it causes as a side effect.
    if any(c["name"] in _MODEL_CAUSES and c.get("evidence") != "weak" for c in causes):
        causes = [c for c in causes if c["name"] not in ("half_pixel_offset", "whole_pixel_shift", "image_shift")]
    return causes


_MODEL_CAUSES = ("axis_flip", "ray_distance", "depth_scale", "distortion_missing", "distortion_inverted")


# --------------------------------------------------------------------------------------------- sequence

def _load_scene_mesh(seq, scene_path: str | Path | None):
    from pipeline.scene.loader import load_scene

    if scene_path is None:
        if seq.scene_file is None:
            raise CamloopError("records no scene_file; pass --scene PATH", file=str(seq.root / "manifest.json"))
        scene_path = seq.scene_file
        if not Path(scene_path).is_file():
            raise CamloopError(f"scene_file {scene_path} does not exist; pass --scene PATH",
                               file=str(seq.root / "manifest.json"))
    scene_path = Path(scene_path)
    if not scene_path.is_file():
        raise CamloopError("no such scene file", file=str(scene_path))
    scene = load_scene(scene_path)
    mesh = scene.world_mesh()
    if mesh is None or len(mesh.faces) == 0:
        raise CamloopError("the scene has no triangles to compare against", file=str(scene_path))
    return scene_path, mesh


def _picture_indices(n: int, pictures: int) -> list[int]:
    """``pictures`` frames spread evenly over ``n`` (first and last included)."""
    if pictures <= 0 or n == 0:
        return []
    if pictures >= n:
        return list(range(n))
    return sorted({int(round(x)) for x in np.linspace(0, n - 1, pictures)})


def compare_sequence(seq_dir: str | Path, *, scene: str | Path | None = None,
                     tolerances: Tolerances | None = None, pictures: int = 3, points: int = 20000,
                     backend: str = "auto", out_dir: str | Path | None = None, write: bool = True,
                     progress: bool = False, seed: int = 0) -> CompareReport:
    """Check a sequence folder against the analytic camera model and the scene's meshes.

    Parameters
    ----------
    seq_dir : str or Path
        A sequence folder (CONVENTIONS.md layout).
    scene : str or Path, optional
        Scene file to compare against; default: ``scene_file`` of the sequence's manifest.json.
    tolerances : Tolerances, optional
        Verdict thresholds (defaults: :class:`Tolerances`).
    pictures : int
        Frames that get a picture (spread evenly; the worst frame is added when it fails); >= 0.
    points : int
        Surface samples projected per frame (area-weighted, seeded); >= 0.
    backend : {"auto", "embree", "trimesh"}
        Ray-casting back end.
    out_dir : str or Path, optional
        Where the report goes; default ``SEQ_DIR/compare``.
    write : bool
        Write report.json, report.md and the pictures (False: compute only, no pictures).
    progress : bool
        tqdm progress bar on stderr (only when it is a terminal).
    seed : int
        Seed of the surface sampling.

    Returns
    -------
    CompareReport
        ``agrees`` is the verdict; ``checks`` / ``causes`` say why.

    Raises
    ------
    CamloopError
        Bad input (not a sequence, missing or wrong-type frame, no scene, bad option); nothing is
        written then.
    """
    from pipeline.formats.sequence import read_sequence

    t_start = time.perf_counter()
    tol = tolerances if tolerances is not None else Tolerances()
    for name, value in (("--pictures", pictures), ("--points", points)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise CamloopError(f"must be an integer >= 0, got {value!r}", field=name)
    if backend not in BACKENDS:
        raise CamloopError(f"must be one of {', '.join(BACKENDS)}, got {backend!r}", field="--backend")
    seq = read_sequence(seq_dir)
    if len(seq) == 0:
        raise CamloopError("has no frames", file=str(seq.root))
    scene_path, mesh = _load_scene_mesh(seq, scene)
    # The renderer's own record (manifest.json) of its planes, unless the user set them.
    renderer = (seq.manifest or {}).get("renderer")
    renderer = renderer if isinstance(renderer, dict) else {}
    planes_from = "defaults"
    if tol.znear_m == DEFAULT_ZNEAR and tol.zfar_m == DEFAULT_ZFAR and "znear" in renderer and "zfar" in renderer:
        try:
            tol = replace_tolerances(tol, znear_m=renderer["znear"], zfar_m=renderer["zfar"])
        except CamloopError as err:
            raise CamloopError(err.message, file=str(seq.root / "manifest.json"),
                               field=f"renderer.{err.field[:-2]}") from None
        planes_from = "manifest.json renderer"
    elif tol.znear_m != DEFAULT_ZNEAR or tol.zfar_m != DEFAULT_ZFAR:
        planes_from = "options"
    culled = renderer.get("back_faces") == "culled"
    if renderer and seq.intrinsics.distortion is not None and tol.position_px == 0:
        # camloop draws a distorted camera by resampling a wider pinhole render (CONVENTIONS.md):
        # allow half a source pixel of resampling, as --position-px 0.5 would.
        tol = replace_tolerances(tol, position_px=0.5)
    has_gt = bool(seq.depth_gt_paths)
    load_strict = seq.load_depth_gt if has_gt else seq.load_depth
    strict_kind = "gt" if has_gt else "depth"
    try:
        caster = DepthCaster(mesh, seq.intrinsics, backend=backend)
        sensor = SensorCheck(seq, mesh, backend, tol) if has_gt else None
    except ValueError as err:
        raise CamloopError(str(err), field="--backend") from None
    out = Path(out_dir) if out_dir is not None else seq.root / COMPARE_DIR
    if out.exists() and not out.is_dir():
        raise CamloopError("exists and is not a folder", file=str(out))
    t_setup = time.perf_counter()

    import trimesh

    points_world = (trimesh.sample.sample_surface(mesh, int(points), seed=seed)[0]
                    if points > 0 else np.zeros((0, 3)))
    make_pictures = write and pictures > 0
    picture_set = set(_picture_indices(len(seq), pictures)) if make_pictures else set()
    # The splat picture needs several points per pixel to show the nearest surface everywhere.
    intr = seq.intrinsics
    dense = (trimesh.sample.sample_surface(mesh, int(min(4_000_000, 12 * intr.width * intr.height)),
                                           seed=seed + 1)[0] if make_pictures else None)
    frames: list[dict] = []
    shifts: list[ShiftEstimate] = []
    kept: dict[int, dict] = {}
    bar = progress_bar(len(seq), "compare", progress)
    raw_shifts: list[ShiftEstimate] = []
    for i in range(len(seq)):
        z_r = load_strict(i)
        analytic = caster.cast_with_faces(seq.T_world_cam[i])
        metrics, shift, arrays = compare_frame(caster, seq.T_world_cam[i], z_r, points_world, tol,
                                               seq.depth_scale, keep_arrays=i in picture_set, splat_points=dense,
                                               analytic=analytic, ignore_back_faces=culled)
        checks = frame_checks(metrics, tol)
        metrics = {"frame": i, "timestamp": float(seq.timestamps[i]), **metrics,
                   "checks": {k: {"value": v, "ok": ok} for k, (v, ok) in checks.items()},
                   "ok": all(ok for _, ok in checks.values())}
        if sensor is not None:
            metrics["aligned"] = sensor.aligned(caster, seq.T_world_cam[i], *analytic, seq.load_depth(i), tol,
                                                seq.depth_scale)
            metrics["ok"] = metrics["ok"] and metrics["aligned"]["ok"]
            if sensor.has_raw:
                metrics["raw"] = sensor.raw(seq.T_world_cam[i], seq.load_depth_raw(i), points_world, seq.depth_scale)
                if "_shift" in metrics["raw"]:
                    raw_shifts.append(metrics["raw"].pop("_shift"))
                metrics["ok"] = metrics["ok"] and metrics["raw"]["ok"]
        frames.append(metrics)
        shifts.append(shift)
        if arrays is not None:
            kept[i] = arrays
        bar.update(1)
    bar.close()
    t_frames = time.perf_counter()

    pooled = combine_shift_estimates(shifts)
    checks, failed, worst = _sequence_checks(frames, pooled, tol, depth_kind=strict_kind)
    kinds_failed = [strict_kind] if failed else []
    if sensor is not None:
        more, failed_a, _ = _sequence_checks(frames, None, tol, SENSOR_CHECKS, key="aligned", depth_kind="aligned")
        checks += more
        kinds_failed += ["aligned"] if failed_a else []
        if sensor.has_raw:
            spec = SENSOR_CHECKS if sensor.noisy else CHECKS
            pooled_raw = combine_shift_estimates(raw_shifts) if raw_shifts else None
            more, failed_r, _ = _sequence_checks(frames, pooled_raw, sensor.raw_tol, spec, key="raw", depth_kind="raw")
            checks += more
            kinds_failed += ["raw"] if failed_r else []
    agrees = not kinds_failed
    causes = find_causes(frames, pooled, failed, worst, caster, seq, tol, mesh, load=load_strict)

    # The worst failing frame always gets a picture.
    if not agrees and make_pictures:
        w = worst.get("iou", next(iter(worst.values()), None)) if worst else None
        if w is not None and w not in kept:
            _, _, arrays = compare_frame(caster, seq.T_world_cam[w], load_strict(w), points_world, tol,
                                         seq.depth_scale, keep_arrays=True, splat_points=dense,
                                         ignore_back_faces=culled)
            kept[w] = arrays
    pics = [FramePicture(index=i, rgb=seq.load_rgb(i), metrics=frames[i], depth_scale=seq.depth_scale, **kept[i])
            for i in sorted(kept)]
    t_end = time.perf_counter()

    summary = _summary(frames, pooled, caster, len(points_world))
    summary["depth_kind"] = strict_kind
    summary["failed_kinds"] = kinds_failed
    if sensor is not None:
        summary["kinds"] = _kind_summary(frames, sensor)
    notes = []
    if culled:
        notes.append("rendered with back faces culled: pixels whose analytic hit is a back face may legitimately "
                     "show another surface or none; they are left out (back_face_pixels)")
    report = CompareReport(
        sequence=str(seq.root), scene=str(scene_path), agrees=agrees, checks=checks, causes=causes,
        frames=frames, summary=summary, tolerances=asdict(tol),
        settings={"backend": caster.backend, "points": int(points), "pictures": sorted(kept), "seed": seed,
                  "width": seq.intrinsics.width, "height": seq.intrinsics.height,
                  "distortion": list(seq.intrinsics.distortion) if seq.intrinsics.distortion else [],
                  "depth_scale": seq.depth_scale, "triangles": caster.n_triangles,
                  "planes": {"znear_m": tol.znear_m, "zfar_m": tol.zfar_m, "from": planes_from},
                  "back_faces": renderer.get("back_faces", "drawn"), "notes": notes,
                  "strict_depth": "depth_gt/" if has_gt else "depth/",
                  "sensor": None if sensor is None else {
                      "depth_sensor": sensor.has_sensor, "raw_checked": sensor.has_raw, "noise": sensor.noisy,
                      "noise_models": sorted(sensor.models or {}), "hole_filling": sensor.hole_filling,
                      "band_px": sensor.radius, "raw_position_px": sensor.raw_tol.position_px},
                  "depth_sampling": "projected points: bilinear interpolation of inverse depth (1/z) "
                                    "over the 4 pixel centres around (u, v)"},
        timings_s={"setup": t_setup - t_start, "frames": t_frames - t_setup,
                   "per_frame": (t_frames - t_setup) / len(seq), "causes_and_pictures_data": t_end - t_frames},
        out_dir=out if write else None, pictures=pics)
    report.timings_s["total_before_writing"] = time.perf_counter() - t_start
    if write:
        from pipeline.compare.report import write_report

        write_report(report, out)
    report.timings_s["total"] = time.perf_counter() - t_start
    return report


def _sequence_checks(frames: list[dict], pooled: ShiftEstimate | None, tol: Tolerances, spec: dict = CHECKS,
                     key: str | None = None, depth_kind: str = "depth"):
    """Worst value of each check over the frames; the pooled displacement joins ``shift_px``.

    ``key`` selects a frame's sub-dict (``"aligned"``, ``"raw"``); ``depth_kind`` (gt / aligned / raw /
    depth) is recorded in each check and, for a sensor sequence, prefixes its message.
    """
    checks, failed, worst = [], set(), {}
    entries = [(f["frame"], f if key is None else f[key]) for f in frames]
    prefix = KIND_LABELS.get(depth_kind)
    for name, (label, unit, kind, attr, *_) in spec.items():
        if not any(name in e["checks"] for _, e in entries):
            continue
        limit = getattr(tol, attr)
        vals = [(e["checks"][name]["value"], i) for i, e in entries
                if name in e["checks"] and e["checks"][name]["value"] is not None]
        bad = [i for i, e in entries if name in e["checks"] and not e["checks"][name]["ok"]]
        if vals:
            value, frame = (max if kind == "max" else min)(vals, key=lambda t: t[0])
        else:
            value, frame = None, None
        if name == "shift_px" and pooled is not None:
            pooled_max = np.nanmax(np.abs(pooled.displacement)) if np.isfinite(pooled.displacement).any() else None
            if pooled_max is not None and pooled_max > limit and not bad:
                bad = ["pooled"]
        ok = not bad
        sign = "<=" if kind == "max" else ">="
        shown = "n/a" if value is None else (f"{value:.4f}" if unit in ("", "px") else f"{value:.3f} {unit}")
        if ok:
            message = f"{label}: worst {shown} {sign} {limit:g} {unit}".rstrip()
        else:
            message = (f"{label}: {shown} violates {sign} {limit:g} {unit} on {len(bad)} of {len(frames)} frames"
                       f" (worst: frame {frame})").replace("  ", " ")
            failed.add(name)
            if frame is not None:
                worst[name] = frame
        if prefix:
            message = f"{prefix}: {message}"
        checks.append({"name": name if key is None else f"{key}.{name}", "depth_kind": depth_kind, "label": label, "unit": unit, "kind": kind, "limit": limit, "worst": value,
                       "worst_frame": frame, "failed_frames": [b for b in bad if b != "pooled"][:50],
                       "n_failed": len(bad), "ok": ok, "message": message})
    return checks, failed, worst


def _kind_summary(frames: list[dict], sensor: SensorCheck) -> dict:
    """Per depth kind (gt / aligned / raw): frames ok and the worst figures."""
    def worst(key: str, figure: str, how=max):
        vals = [f[key][figure] for f in frames if key in f and f[key].get(figure) is not None]
        return float(how(vals)) if vals else None

    out = {"gt": {"frames_ok": sum(all(c["ok"] for c in f["checks"].values()) for f in frames),
                  "depth_p99_mm_max": max((f["depth"]["p99_mm"] for f in frames if f["depth"]["p99_mm"] is not None),
                                          default=None),
                  "iou_min": min(f["silhouette"]["iou"] for f in frames)}}
    for key in ("aligned", "raw"):
        if not any(key in f for f in frames):
            continue
        fig = {"frames_ok": sum(f[key]["ok"] for f in frames)}
        if "holes" in frames[0][key]:
            fig.update({
                "p99_mm_max": worst(key, "p99_mm"), "median_mm_max": worst(key, "median_mm"),
                "excess_p99_mm_max": worst(key, "excess_p99_mm"), "z_median_max_abs": worst(key, "z_median",
                                                                                         lambda v: max(map(abs, v))),
                "z_p99_max": worst(key, "z_p99"), "sigma_median_mm": worst(key, "sigma_median_mm"),
                "holes": int(sum(f[key]["holes"] for f in frames)),
                "holes_disoccluded": int(sum(f[key]["holes_disoccluded"] for f in frames)),
                "holes_band": int(sum(f[key]["holes_band"] for f in frames)),
                "holes_dropout": int(sum(f[key]["holes_dropout"] for f in frames)),
                "holes_splat": int(sum(f[key].get("holes_splat", 0) for f in frames)),
                "holes_unexplained": int(sum(f[key]["holes_unexplained"] for f in frames)),
                "unexplained_fraction_max": worst(key, "unexplained_fraction"),
                "spurious_fraction_max": worst(key, "spurious_fraction")})
        else:
            fig.update({"depth_p99_mm_max": max((f[key]["depth"]["p99_mm"] for f in frames
                                                 if f[key]["depth"]["p99_mm"] is not None), default=None),
                "excess_p99_mm_max": max((f[key]["depth"]["excess_p99_mm"] for f in frames
                                          if f[key]["depth"]["excess_p99_mm"] is not None), default=None),
                "iou_min": min(f[key]["silhouette"]["iou"] for f in frames)})
        out[key] = fig
    return out


def _summary(frames: list[dict], pooled: ShiftEstimate, caster: DepthCaster, n_points: int) -> dict:
    def col(path: tuple[str, str]) -> np.ndarray:
        vals = [f[path[0]][path[1]] for f in frames]
        return np.array([v for v in vals if v is not None], dtype=np.float64)

    def agg(a: np.ndarray, how) -> float | None:
        return float(how(a)) if a.size else None

    med, p99, mx = col(("depth", "median_mm")), col(("depth", "p99_mm")), col(("depth", "max_mm"))
    iou, iou_all = col(("silhouette", "iou")), col(("silhouette", "iou_all"))
    return {
        "frames": len(frames),
        "frames_ok": sum(f["ok"] for f in frames),
        "depth_median_mm": {"median": agg(med, np.median), "max": agg(med, np.max)},
        "depth_p99_mm": {"median": agg(p99, np.median), "max": agg(p99, np.max)},
        "depth_max_mm": {"max": agg(mx, np.max),
                         "max_including_edges": agg(col(("depth", "max_all_mm")), np.max)},
        "iou": {"min": agg(iou, np.min), "mean": agg(iou, np.mean)},
        "iou_all_pixels": {"min": agg(iou_all, np.min), "mean": agg(iou_all, np.mean)},
        "edge_pixels": {"total": int(sum(f["edge_pixels"] for f in frames)),
                        "per_frame_max": int(max(f["edge_pixels"] for f in frames))},
        "only_one_sees": {"total": int(sum(f["silhouette"]["only_analytic"] + f["silhouette"]["only_rendered"]
                                           for f in frames)),
                          "on_edge": int(sum(f["silhouette"]["only_one_on_edge"] for f in frames))},
        "displacement_px": pooled.to_dict(),
        "points_p99_mm": {"max": agg(np.array([f["points"]["residual"]["p99_mm"] for f in frames
                                               if f["points"]["residual"]["p99_mm"] is not None]), np.max)},
        "points_recall": {"min": agg(np.array([f["points"]["recall"] for f in frames
                                               if f["points"]["recall"] is not None]), np.min)},
        "surface_points": n_points,
        "backend": caster.backend,
    }
