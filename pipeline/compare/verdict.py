"""The checks: each figure against its tolerance, per frame and over the sequence.

Strict checks (:data:`CHECKS`) hold a depth image to the ray cast of its own camera; sensor checks
(:data:`SENSOR_CHECKS`) hold a measured depth to the statistics its noise and geometry allow. A figure
that cannot be computed (None) passes; over the sequence a check fails when any frame fails it (the
pooled displacement also counts for ``shift_px``).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from pipeline.compare.figures import (
    CheckedFigures,
    CheckValue,
    FrameMetrics,
    MeasuredDepthStats,
    SequenceCheck,
    StrictFigures,
    figure_text,
)
from pipeline.compare.metrics import ShiftEstimate
from pipeline.compare.options import Tolerances

__all__ = ["CHECKS", "SENSOR_CHECKS", "KIND_LABELS", "CheckSpec", "Verdict", "frame_checks",
           "sensor_frame_checks", "checked", "sequence_checks"]


class CheckSpec(NamedTuple):
    label: str
    unit: str
    kind: str            # "max": figure <= tolerance, "min": figure >= tolerance
    tolerance: str       # the Tolerances attribute
    figure: str = ""     # sensor checks: the MeasuredDepthStats attribute
    noisy: bool | None = None   # sensor checks: only with noise (True), only without (False), both (None)


CHECKS = {
    "depth_median_mm": CheckSpec("median |dz| beyond the error budget (depth PNG vs ray cast)", "mm", "max",
                                 "depth_median_mm"),
    "depth_p99_mm": CheckSpec("p99 |dz| beyond the error budget (depth PNG vs ray cast)", "mm", "max",
                              "depth_p99_mm"),
    "iou": CheckSpec("silhouette IoU", "", "min", "iou_min"),
    "shift_px": CheckSpec("best-fit image displacement", "px", "max", "shift_px"),
    "points_p99_mm": CheckSpec("p99 |z projected - z PNG| beyond the budget, visible points", "mm", "max",
                               "points_p99_mm"),
    "points_recall": CheckSpec("projected points the PNG shows visible", "", "min", "points_recall_min"),
}

SENSOR_CHECKS = {
    "depth_median_mm": CheckSpec("median |dz| beyond the budget + half a depth pixel of slope", "mm", "max",
                                 "aligned_median_mm", "excess_median_mm", False),
    "depth_p99_mm": CheckSpec("p99 |dz| beyond the budget + half a depth pixel of slope", "mm", "max",
                              "aligned_p99_mm", "excess_p99_mm", False),
    "noise_median": CheckSpec("|median dz / sigma| (noise model)", "", "max", "noise_median_sigma", "z_median", True),
    "noise_p99": CheckSpec("p99 |dz / sigma| (noise model)", "", "max", "noise_p99_sigma", "z_p99", True),
    "holes_unexplained": CheckSpec("holes no disocclusion, edge or dropout model explains (fraction of surface "
                                   "pixels)", "", "max", "holes_unexplained_max", "unexplained_fraction"),
    "spurious": CheckSpec("surface where the ray cast sees none (fraction of surface pixels)", "", "max",
                          "spurious_max", "spurious_fraction"),
}

KIND_LABELS = {"gt": "ground-truth depth (depth_gt/)", "aligned": "aligned depth (depth/)",
               "raw": "raw sensor depth (depth_raw/)", "depth": None,
               "normal": "normals (normal/)", "normal_shading": "shading normals (normal_shading/)",
               "flow_forward": "forward flow (flow_forward/)", "flow_backward": "backward flow (flow_backward/)"}
"""Depth kinds (the strict checks run on gt, a sensor sequence, or depth, a plain one) and the
ground-truth channels (pipeline.compare.channel_check), as the check messages name them."""


@dataclass(frozen=True)
class Verdict:
    """Checks over the sequence; ``failed`` check names and, for each, the worst failing frame."""

    checks: tuple[SequenceCheck, ...] = ()
    failed: frozenset[str] = frozenset()
    worst: Mapping[str, int] = field(default_factory=dict)


def frame_checks(figures: StrictFigures, tol: Tolerances) -> dict[str, CheckValue]:
    """Each strict check of one frame; a figure that cannot be computed passes."""
    d, s, p = figures.depth, figures.silhouette, figures.points
    shift = [abs(x) for x in (figures.shift.du_px, figures.shift.dv_px) if x is not None]

    def upper(value: float | None, limit: float) -> CheckValue:
        return CheckValue(value, value is None or value <= limit)

    def lower(value: float | None, limit: float) -> CheckValue:
        return CheckValue(value, value is None or value >= limit)

    return {
        "depth_median_mm": upper(d.excess_median_mm, tol.depth_median_mm),
        "depth_p99_mm": upper(d.excess_p99_mm, tol.depth_p99_mm),
        "iou": lower(s.iou, tol.iou_min),
        "shift_px": upper(max(shift) if shift else None, tol.shift_px),
        "points_p99_mm": upper(p.residual_excess_p99_mm, tol.points_p99_mm),
        "points_recall": lower(p.recall, tol.points_recall_min),
    }


def sensor_frame_checks(stats: MeasuredDepthStats, tol: Tolerances, noisy: bool) -> dict[str, CheckValue]:
    """The checks of one frame's measured depth (:func:`pipeline.compare.sensor.measured_depth_statistics`)."""
    out: dict[str, CheckValue] = {}
    for name, spec in SENSOR_CHECKS.items():
        if spec.noisy is not None and spec.noisy != noisy:
            continue
        value = getattr(stats, spec.figure)
        value = abs(value) if (value is not None and name == "noise_median") else value
        out[name] = CheckValue(value, value is None or value <= getattr(tol, spec.tolerance))
    return out


def checked(figures: StrictFigures | MeasuredDepthStats, checks: Mapping[str, CheckValue]) -> CheckedFigures:
    """Figures with their checks; ok when all hold."""
    return CheckedFigures(figures=figures, checks=checks, ok=all(c.ok for c in checks.values()))


def _pooled_max(pooled: ShiftEstimate | None) -> float | None:
    if pooled is None or not np.isfinite(pooled.displacement).any():
        return None
    return np.nanmax(np.abs(pooled.displacement))


def sequence_checks(frames: Sequence[FrameMetrics], pooled: ShiftEstimate | None, tol: Tolerances,
                    spec: Mapping[str, CheckSpec] = CHECKS, key: str | None = None,
                    depth_kind: str = "depth") -> Verdict:
    """Worst value of each check over the frames; the pooled displacement joins ``shift_px``.

    ``key`` selects a frame's checked sensor figures (``"aligned"``, ``"raw"``); ``depth_kind`` (gt /
    aligned / raw / depth) is recorded in each check and, for a sensor sequence, prefixes its message.
    """
    checks, failed, worst = [], set(), {}
    entries: list[tuple[int, FrameMetrics | CheckedFigures]] = [
        (f.frame, f if key is None else getattr(f, key)) for f in frames]
    prefix = KIND_LABELS.get(depth_kind)
    for name, check in spec.items():
        if not any(name in e.checks for _, e in entries):
            continue
        limit = getattr(tol, check.tolerance)
        vals = [(e.checks[name].value, i) for i, e in entries
                if name in e.checks and e.checks[name].value is not None]
        bad: list[int | str] = [i for i, e in entries if name in e.checks and not e.checks[name].ok]
        value, frame = (max if check.kind == "max" else min)(vals, key=lambda t: t[0]) if vals else (None, None)
        if name == "shift_px":
            pooled_max = _pooled_max(pooled)
            if pooled_max is not None and pooled_max > limit and not bad:
                bad = ["pooled"]
        ok = not bad
        if not ok:
            failed.add(name)
            if frame is not None:
                worst[name] = frame
        message = _check_message(check, value, limit, frame, len(bad), len(frames))
        checks.append(SequenceCheck(
            name=name if key is None else f"{key}.{name}", depth_kind=depth_kind, label=check.label,
            unit=check.unit, kind=check.kind, limit=limit, worst=value, worst_frame=frame,
            failed_frames=tuple(b for b in bad if b != "pooled")[:50], n_failed=len(bad), ok=ok,
            message=f"{prefix}: {message}" if prefix else message))
    return Verdict(checks=tuple(checks), failed=frozenset(failed), worst=worst)


def _check_message(check: CheckSpec, value: float | None, limit: float, frame: int | None, n_bad: int,
                   n_frames: int) -> str:
    sign = "<=" if check.kind == "max" else ">="
    shown = figure_text(value, ".4f") if check.unit in ("", "px") else figure_text(value, ".3f", f" {check.unit}")
    if not n_bad:
        return f"{check.label}: worst {shown} {sign} {limit:g} {check.unit}".rstrip()
    return (f"{check.label}: {shown} violates {sign} {limit:g} {check.unit} on {n_bad} of {n_frames} frames"
            f" (worst: frame {frame})").replace("  ", " ")
