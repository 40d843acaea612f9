"""Named causes: when the strict checks fail, test the classic bugs by name and keep those that explain the data.

The displacement is pooled over all frames (half-pixel principal point, whole-pixel shift). The other
hypotheses are re-cast on one frame (the lowest IoU, else the worst depth excess) and *explain* it when
their analytic depth matches the PNG (IoU >= iou_min - 0.01 and p99 excess <= 2 depth_p99_mm) better
than the camera model does: axis flip (pose @ diag(1, -1, -1, 1)), distance along the ray
(z |(x, y, 1)|), depth scale (a constant ratio), distortion missing or inverted (negated coefficients,
first order).
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
import trimesh

from pipeline.compare.figures import Cause, FrameMetrics, figure_text
from pipeline.compare.frame import FrameContext
from pipeline.compare.metrics import ShiftEstimate, depth_budget, depth_statistics, silhouette_statistics
from pipeline.compare.raycast import DepthCaster
from pipeline.compare.verdict import Verdict
from pipeline.geometry.conventions import GL_FLIP

__all__ = ["find_causes", "classify_displacement", "MODEL_CAUSES", "SHIFT_CAUSES"]

MODEL_CAUSES = ("axis_flip", "ray_distance", "depth_scale", "distortion_missing", "distortion_inverted")
SHIFT_CAUSES = ("half_pixel_offset", "whole_pixel_shift", "image_shift")
_WORST_ORDER = ("iou", "depth_p99_mm", "depth_median_mm", "points_recall", "points_p99_mm", "shift_px")
_FLIP_TEXT = ("a pose given in OpenGL axes where OpenCV axes are expected (or converted twice): "
              "the camera turned by diag(1, -1, -1, 1)")


def classify_displacement(disp: np.ndarray) -> tuple[str, str] | None:
    """Name a (2,) displacement ``(du, dv)``: half-pixel (principal point), whole-pixel (image shifted) or
    another shift; None when neither component is observable."""
    comps = [x for x in disp if np.isfinite(x)]
    if not comps:
        return None
    text = "(" + ", ".join("n/a" if not np.isfinite(x) else f"{x:+.2f}" for x in disp) + ") px"
    other = ("image_shift", f"the rendered image is displaced by {text} (du, dv) relative to the camera model")
    if len(comps) < len(disp):
        return other
    near = [abs(x - round(2 * x) / 2) <= 0.1 for x in comps]
    halves = [abs(round(2 * x) / 2) for x in comps]
    if all(near) and any(h == 0.5 for h in halves) and all(h in (0.0, 0.5) for h in halves):
        return ("half_pixel_offset",
                f"the rendered image is displaced by {text} (du, dv): a half-pixel principal-point offset, "
                "the signature of giving pyrender cx, cy instead of cx + 0.5, cy + 0.5 (corner origin)")
    if all(near) and all(float(h).is_integer() for h in halves) and any(h >= 1 for h in halves):
        return ("whole_pixel_shift",
                f"the rendered image is displaced by {text} (du, dv): the depth images are shifted by whole pixels")
    return other


@dataclass(frozen=True)
class _Hypotheses:
    """One frame on which the hypotheses are tested: its PNG depth and what the camera model made of it."""

    ctx: FrameContext
    index: int
    T_world_cam: np.ndarray
    z_rendered: np.ndarray
    iou_observed: float
    p99_observed: float | None

    def explains(self, z_h: np.ndarray) -> tuple[bool, float, float | None]:
        """Whether the hypothesis' depth (H, W) matches the PNG, and its IoU and p99 excess."""
        tol = self.ctx.tolerances
        budget = depth_budget(z_h, self.ctx.depth_scale, tol.znear_m, tol.zfar_m, tol.position_px)
        iou_h = silhouette_statistics(z_h, self.z_rendered).iou_all
        p99_h = depth_statistics(z_h, self.z_rendered, budget=budget).excess_p99_mm
        if p99_h is None or iou_h < tol.iou_min - 0.01 or p99_h > 2 * tol.depth_p99_mm:
            return False, iou_h, p99_h
        better_p99 = self.p99_observed is not None and p99_h < 0.5 * self.p99_observed
        return iou_h > self.iou_observed + 1e-3 or better_p99, iou_h, p99_h

    def cause(self, name: str, text: str, iou_h: float, p99_h: float | None, ratio: float | None = None) -> Cause:
        message = (f"frame {self.index}: {text} (that model matches the PNG: IoU {iou_h:.4f}, p99 excess "
                   f"{figure_text(p99_h, '.3f', ' mm')}; the camera model: IoU {self.iou_observed:.4f})")
        return Cause(name=name, message=message, frame=self.index, iou=iou_h, excess_p99_mm=p99_h, ratio=ratio)


def find_causes(frames: Sequence[FrameMetrics], pooled: ShiftEstimate, verdict: Verdict, ctx: FrameContext,
                poses: np.ndarray, load: Callable[[int], np.ndarray], mesh: trimesh.Trimesh) -> list[Cause]:
    """Test the classic bugs by name; return those that explain the data (module docstring).

    Parameters
    ----------
    frames : sequence of FrameMetrics
    pooled : ShiftEstimate
        The displacement pooled over the frames.
    verdict : Verdict
        The strict checks over the sequence (which failed, the worst frame of each).
    ctx : FrameContext
        The camera's caster and resolved tolerances.
    poses : (N, 4, 4) float64
        T_world_cam of each frame.
    load : callable
        Frame index -> the strictly checked depth PNG (H, W), metres.
    mesh : trimesh.Trimesh
        The scene (hypotheses with other intrinsics cast against it).
    """
    failed = verdict.failed
    if not failed:
        return []
    causes = _displacement_causes(pooled, failed, ctx.tolerances.shift_px)
    i = next((verdict.worst[k] for k in _WORST_ORDER if k in verdict.worst), 0)
    test = _Hypotheses(ctx=ctx, index=i, T_world_cam=poses[i], z_rendered=load(i).astype(np.float64),
                       iou_observed=frames[i].figures.silhouette.iou_all,
                       p99_observed=frames[i].figures.depth.excess_p99_mm)
    if failed & {"iou", "depth_p99_mm", "depth_median_mm", "points_recall"}:
        causes += _axis_flip(test, frames[i])
    causes += _depth_unit(test, frames[i].figures.depth.ratio_median)
    if ctx.caster.intrinsics.distortion is not None and failed & {"iou", "depth_p99_mm", "depth_median_mm",
                                                                    "shift_px"}:
        causes += _distortion(test, mesh)
    # A hypothesis that explains the frame outranks the displacement it causes as a side effect.
    if any(c.name in MODEL_CAUSES and c.evidence != "weak" for c in causes):
        causes = [c for c in causes if c.name not in SHIFT_CAUSES]
    return causes


def _displacement_causes(pooled: ShiftEstimate, failed: frozenset[str], shift_px: float) -> list[Cause]:
    if not failed & {"shift_px", "depth_p99_mm", "depth_median_mm", "points_p99_mm"}:
        return []
    named = classify_displacement(pooled.displacement)
    big = np.nanmax(np.abs(pooled.displacement)) if np.isfinite(pooled.displacement).any() else 0.0
    if named and big > shift_px:
        return [Cause(name=named[0], message=named[1], displacement_px=pooled.figures())]
    return []


def _axis_flip(test: _Hypotheses, frame: FrameMetrics) -> list[Cause]:
    z_flip = test.ctx.caster.cast(test.T_world_cam @ GL_FLIP)
    ok, iou_h, p99_h = test.explains(z_flip)
    if ok:
        return [test.cause("axis_flip", f"the depth is what {_FLIP_TEXT} sees", iou_h, p99_h)]
    if not (test.z_rendered > 0).any() and not (z_flip > 0).any():
        seen = frame.figures.silhouette.analytic_pixels
        return [Cause(name="axis_flip", frame=test.index, evidence="weak",
                      message=f"frame {test.index}: the depth PNG is empty where the camera model sees {seen} px; "
                              f"consistent with {_FLIP_TEXT}, which would see nothing either")]
    return []


def _depth_unit(test: _Hypotheses, ratio: float | None) -> list[Cause]:
    """Distance along the ray written instead of z, or z times a constant (a wrong depth_scale or unit)."""
    if ratio is None or abs(ratio - 1) <= 1e-4:
        return []
    caster = test.ctx.caster
    z_a = caster.cast(test.T_world_cam)
    norms = np.linalg.norm(caster.dirs_cam, axis=1).reshape(test.z_rendered.shape)   # |(x, y, 1)|
    ok, iou_h, p99_h = test.explains(z_a * norms)
    if ok:
        return [test.cause("ray_distance", "the PNG holds the distance along the ray, not z along the optical axis",
                           iou_h, p99_h)]
    ok, iou_h, p99_h = test.explains(z_a * ratio)
    if ok:
        return [test.cause("depth_scale", f"PNG depth = {ratio:.5f} x true z: a wrong depth_scale or unit",
                           iou_h, p99_h, ratio=ratio)]
    return []


def _distortion(test: _Hypotheses, mesh: trimesh.Trimesh) -> list[Cause]:
    """The image not distorted (pinhole), or distorted the wrong way round (negated coefficients)."""
    intr = test.ctx.caster.intrinsics
    for name, coeffs, text in (("distortion_missing", None, "the image was not distorted (pinhole)"),
                               ("distortion_inverted", tuple(-c for c in intr.distortion),
                                "the distortion was applied the wrong way round (undistorted)")):
        hyp = replace(intr, distortion=coeffs)
        ok, iou_h, p99_h = test.explains(DepthCaster(mesh, hyp, test.ctx.caster.backend).cast(test.T_world_cam))
        if ok:
            return [test.cause(name, text, iou_h, p99_h)]
    return []
