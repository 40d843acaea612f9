"""The figures over the sequence: :class:`~pipeline.compare.figures.Summary` and the per-depth-kind summaries."""
from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

import numpy as np

from pipeline.compare.figures import (
    DepthMax,
    FrameMetrics,
    GtKindSummary,
    MaxOf,
    MeasuredDepthStats,
    MeasuredKindSummary,
    MedianMax,
    MinMean,
    MinOf,
    OnlyOneSees,
    StrictFigures,
    StrictKindSummary,
    Summary,
    Totals,
)
from pipeline.compare.metrics import ShiftEstimate

__all__ = ["summarize", "kind_summaries"]


def _values(values: Iterable[float | None]) -> np.ndarray:
    """(K,) float64 of the figures that could be computed (None left out)."""
    return np.array([v for v in values if v is not None], dtype=np.float64)


def _agg(a: np.ndarray, how: Callable[[np.ndarray], float]) -> float | None:
    return float(how(a)) if a.size else None


def summarize(frames: Sequence[FrameMetrics], pooled: ShiftEstimate, backend: str, n_points: int,
              depth_kind: str, failed_kinds: Sequence[str]) -> Summary:
    """The strict figures over the frames (medians, worst values, totals) and the pooled displacement."""
    figs = [f.figures for f in frames]
    med, p99 = _values(f.depth.median_mm for f in figs), _values(f.depth.p99_mm for f in figs)
    iou, iou_all = _values(f.silhouette.iou for f in figs), _values(f.silhouette.iou_all for f in figs)
    return Summary(
        frames=len(frames),
        frames_ok=sum(f.ok for f in frames),
        depth_median_mm=MedianMax(median=_agg(med, np.median), max=_agg(med, np.max)),
        depth_p99_mm=MedianMax(median=_agg(p99, np.median), max=_agg(p99, np.max)),
        depth_max_mm=DepthMax(max=_agg(_values(f.depth.max_mm for f in figs), np.max),
                              max_including_edges=_agg(_values(f.depth.max_all_mm for f in figs), np.max)),
        iou=MinMean(min=_agg(iou, np.min), mean=_agg(iou, np.mean)),
        iou_all_pixels=MinMean(min=_agg(iou_all, np.min), mean=_agg(iou_all, np.mean)),
        edge_pixels=Totals(total=int(sum(f.edge_pixels for f in figs)),
                           per_frame_max=int(max(f.edge_pixels for f in figs))),
        only_one_sees=OnlyOneSees(
            total=int(sum(f.silhouette.only_analytic + f.silhouette.only_rendered for f in figs)),
            on_edge=int(sum(f.silhouette.only_one_on_edge for f in figs))),
        displacement_px=pooled.figures(),
        points_p99_mm=MaxOf(max=_agg(_values(f.points.residual.p99_mm for f in figs), np.max)),
        points_recall=MinOf(min=_agg(_values(f.points.recall for f in figs), np.min)),
        surface_points=n_points,
        backend=backend,
        depth_kind=depth_kind,
        failed_kinds=tuple(failed_kinds),
    )


def _worst(values: Iterable[float | None], how: Callable = max) -> float | None:
    vals = [v for v in values if v is not None]
    return float(how(vals)) if vals else None


def _strict_worst(figs: Sequence[StrictFigures]) -> tuple[float | None, float]:
    """Largest p99 |dz| (None if none) and smallest IoU over strict figures."""
    return (max((f.depth.p99_mm for f in figs if f.depth.p99_mm is not None), default=None),
            min(f.silhouette.iou for f in figs))


def _measured_summary(frames_ok: int, stats: Sequence[MeasuredDepthStats]) -> MeasuredKindSummary:
    return MeasuredKindSummary(
        frames_ok=frames_ok,
        p99_mm_max=_worst(s.p99_mm for s in stats), median_mm_max=_worst(s.median_mm for s in stats),
        excess_p99_mm_max=_worst(s.excess_p99_mm for s in stats),
        z_median_max_abs=_worst((s.z_median for s in stats), lambda v: max(map(abs, v))),
        z_p99_max=_worst(s.z_p99 for s in stats), sigma_median_mm=_worst(s.sigma_median_mm for s in stats),
        holes=int(sum(s.holes for s in stats)),
        holes_disoccluded=int(sum(s.holes_disoccluded for s in stats)),
        holes_band=int(sum(s.holes_band for s in stats)),
        holes_dropout=int(sum(s.holes_dropout for s in stats)),
        holes_splat=int(sum(s.holes_splat for s in stats)),
        holes_unexplained=int(sum(s.holes_unexplained for s in stats)),
        unexplained_fraction_max=_worst(s.unexplained_fraction for s in stats),
        spurious_fraction_max=_worst(s.spurious_fraction for s in stats))


def kind_summaries(frames: Sequence[FrameMetrics]) -> dict[str, GtKindSummary | StrictKindSummary
                                                               | MeasuredKindSummary]:
    """Per depth kind of a sensor sequence (gt / aligned / raw): frames ok and the worst figures."""
    p99_max, iou_min = _strict_worst([f.figures for f in frames])
    out: dict[str, GtKindSummary | StrictKindSummary | MeasuredKindSummary] = {
        "gt": GtKindSummary(frames_ok=sum(f.strict_ok for f in frames), depth_p99_mm_max=p99_max, iou_min=iou_min)}
    for key in ("aligned", "raw"):
        checked = [getattr(f, key) for f in frames if getattr(f, key) is not None]
        if not checked:
            continue
        frames_ok = sum(c.ok for c in checked)
        if isinstance(checked[0].figures, MeasuredDepthStats):
            out[key] = _measured_summary(frames_ok, [c.figures for c in checked])
        else:
            figs = [c.figures for c in checked]
            p99_max, iou_min = _strict_worst(figs)
            out[key] = StrictKindSummary(
                frames_ok=frames_ok, depth_p99_mm_max=p99_max,
                excess_p99_mm_max=max((f.depth.excess_p99_mm for f in figs if f.depth.excess_p99_mm is not None),
                                      default=None),
                iou_min=iou_min)
    return out
