"""What a comparison finds, as small frozen dataclasses (serialised by :func:`pipeline.compare.report.to_json`).

Per frame
    :class:`DepthStats`, :class:`SilhouetteStats`, :class:`ShiftFigures`, :class:`PointsFigures` make up
    :class:`StrictFigures` (a depth image against the ray cast of its own camera);
    :class:`MeasuredDepthStats` are the figures of a sensor's aligned or raw depth; each set is checked
    into a :class:`CheckedFigures` (``name -> CheckValue``); :class:`FrameMetrics` holds one frame.
Over the sequence
    :class:`SequenceCheck` (worst value of a check), :class:`Cause` (a named bug that explains the data),
    :class:`Summary` with per-depth-kind summaries, :class:`Settings` (what was compared, and how).

Field metadata read by the serialiser: ``FLATTEN`` merges a field's keys into its parent (report.json
keeps one flat object per frame), ``OMIT_NONE`` leaves a None field out, ``key`` renames a field.
Lengths are in mm (``*_mm``), displacements in pixels (``*_px``).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "FLATTEN", "OMIT_NONE", "figure_text",
    "CheckValue", "ErrorStats", "DepthStats", "SilhouetteStats", "ShiftFigures", "PointsFigures",
    "StrictFigures", "MeasuredDepthStats", "CheckedFigures", "FrameMetrics",
    "SequenceCheck", "Cause", "MedianMax", "MinMean", "DepthMax", "Totals", "OnlyOneSees", "MaxOf", "MinOf",
    "GtKindSummary", "StrictKindSummary", "MeasuredKindSummary", "Summary",
    "Planes", "SensorSettings", "Settings",
]

FLATTEN = {"flatten": True}
OMIT_NONE = {"omit_none": True}


def figure_text(x: float | None, spec: str = ".5f", unit: str = "") -> str:
    """A figure for people: ``f"{x:{spec}}{unit}"``, "n/a" when it could not be computed (None)."""
    return "n/a" if x is None else f"{x:{spec}}{unit}"


# --------------------------------------------------------------------------------------------- one frame

@dataclass(frozen=True)
class CheckValue:
    """One check of one frame: the figure (None: could not be computed, which passes) and the result."""

    value: float | None
    ok: bool


@dataclass(frozen=True)
class ErrorStats:
    """median / p99 / max of ``|error|`` in mm over ``count`` values (None when there are none)."""

    count: int
    median_mm: float | None
    p99_mm: float | None
    max_mm: float | None


@dataclass(frozen=True)
class DepthStats:
    """``|z_rendered - z_analytic|`` where both see a surface (:func:`~pipeline.compare.metrics.depth_statistics`).

    ``count, median_mm, p99_mm, max_mm`` over the pixels not left out, ``max_all_mm`` over all of them,
    ``ratio_median`` the median of ``z_rendered / z_analytic``; with an error budget the ``excess_*``
    figures of ``max(|dz| - budget, 0)``, ``over_budget`` (pixels beyond it) and ``budget_p99_mm``
    (None without a budget).
    """

    count: int
    median_mm: float | None
    p99_mm: float | None
    max_mm: float | None
    max_all_mm: float | None
    ratio_median: float | None
    excess_median_mm: float | None = None
    excess_p99_mm: float | None = None
    over_budget: int | None = None
    budget_p99_mm: float | None = None


@dataclass(frozen=True)
class SilhouetteStats:
    """Where there is a surface (:func:`~pipeline.compare.metrics.silhouette_statistics`).

    ``iou`` leaves the edge pixels out, ``iou_all`` counts every pixel; ``only_analytic`` /
    ``only_rendered`` pixels see a surface in one image only, ``only_one_on_edge`` of them lie on an edge.
    """

    iou: float
    iou_all: float
    only_analytic: int
    only_rendered: int
    only_one_on_edge: int
    analytic_pixels: int
    rendered_pixels: int


@dataclass(frozen=True)
class ShiftFigures:
    """Best-fit displacement ``(du, dv)`` of the rendered image, its standard errors (None: not observable)."""

    du_px: float | None
    dv_px: float | None
    stderr_u_px: float | None
    stderr_v_px: float | None
    pixels: int


@dataclass(frozen=True)
class PointsFigures:
    """Projected surface points z-tested against the depth PNG (:func:`~pipeline.compare.metrics.points_check`).

    ``in_image`` points project into the image, ``seen_count`` of them the camera model sees,
    ``n_visible / n_occluded / n_in_front`` is what the PNG's z-test says of those; ``recall`` =
    ``n_visible / seen_count``; ``residual`` of ``|z - z_png(u, v)|`` over visible points and the p99 of
    its excess over the budget.
    """

    in_image: int
    seen_count: int
    n_visible: int
    n_occluded: int
    n_in_front: int
    recall: float | None
    residual: ErrorStats
    residual_excess_p99_mm: float | None


@dataclass(frozen=True)
class StrictFigures:
    """A depth image against the ray cast of its own camera (depth_gt/, or depth/ of a plain render)."""

    depth: DepthStats
    silhouette: SilhouetteStats
    shift: ShiftFigures
    points: PointsFigures
    edge_pixels: int
    out_of_range_pixels: int
    back_face_pixels: int


@dataclass(frozen=True)
class MeasuredDepthStats:
    """A sensor's measured depth (aligned or raw) against the ray cast
    (:func:`~pipeline.compare.sensor.measured_depth_statistics`).

    Holes (analytic surface, no measurement) split into ``holes_disoccluded``, ``holes_band``,
    ``holes_dropout``, ``holes_splat`` and ``holes_unexplained``; ``spurious`` pixels measure a surface
    the ray cast does not see; fractions are of ``surface_pixels``. Values over the ``count`` compared
    pixels: noiseless ``excess_*`` over the budget, noisy ``z_median`` / ``z_p99`` of the normalised
    residual and ``sigma_median_mm``.
    """

    surface_pixels: int
    holes: int
    holes_disoccluded: int
    holes_band: int
    holes_dropout: int
    holes_splat: int
    holes_unexplained: int
    unexplained_fraction: float | None
    spurious: int
    spurious_fraction: float | None
    count: int
    median_mm: float | None = None
    p99_mm: float | None = None
    excess_median_mm: float | None = None
    excess_p99_mm: float | None = None
    z_median: float | None = None
    z_p99: float | None = None
    sigma_median_mm: float | None = None


@dataclass(frozen=True)
class CheckedFigures:
    """Figures with their checks (``name -> CheckValue``); ``ok`` when every check holds."""

    figures: StrictFigures | MeasuredDepthStats = field(metadata=FLATTEN)
    checks: Mapping[str, CheckValue]
    ok: bool


@dataclass(frozen=True)
class FrameMetrics:
    """One frame: the strict figures and checks, with a sensor the aligned / raw depth's, and the
    ground-truth channels' (``channels``: channel -> its checked figures,
    :mod:`pipeline.compare.channels`).

    ``ok`` is the frame's verdict over every depth kind and channel; :attr:`strict_ok` that of the
    strict checks.
    """

    frame: int
    timestamp: float
    figures: StrictFigures = field(metadata=FLATTEN)
    checks: Mapping[str, CheckValue]
    ok: bool
    aligned: CheckedFigures | None = field(default=None, metadata=OMIT_NONE)
    raw: CheckedFigures | None = field(default=None, metadata=OMIT_NONE)
    channels: Mapping[str, CheckedFigures] | None = field(default=None, metadata=OMIT_NONE)

    @property
    def strict_ok(self) -> bool:
        return all(c.ok for c in self.checks.values())


# --------------------------------------------------------------------------------------------- sequence

@dataclass(frozen=True)
class SequenceCheck:
    """A check over the sequence: its worst value and frame, the frames failing it, one line of text."""

    name: str
    depth_kind: str
    label: str
    unit: str
    kind: str                      # "max": value <= limit, "min": value >= limit
    limit: float
    worst: float | None
    worst_frame: int | None
    failed_frames: tuple[int, ...]  # the first 50
    n_failed: int
    ok: bool
    message: str


@dataclass(frozen=True)
class Cause:
    """A classic bug that explains the data (``name`` as in README "Named causes")."""

    name: str
    message: str
    frame: int | None = field(default=None, metadata=OMIT_NONE)
    iou: float | None = field(default=None, metadata=OMIT_NONE)
    excess_p99_mm: float | None = field(default=None, metadata=OMIT_NONE)
    ratio: float | None = field(default=None, metadata=OMIT_NONE)
    evidence: str | None = field(default=None, metadata=OMIT_NONE)     # "weak": consistent, not shown
    displacement_px: ShiftFigures | None = field(default=None, metadata=OMIT_NONE)


@dataclass(frozen=True)
class MedianMax:
    median: float | None
    max: float | None


@dataclass(frozen=True)
class MinMean:
    min: float | None
    mean: float | None


@dataclass(frozen=True)
class DepthMax:
    max: float | None
    max_including_edges: float | None


@dataclass(frozen=True)
class Totals:
    total: int
    per_frame_max: int


@dataclass(frozen=True)
class OnlyOneSees:
    total: int
    on_edge: int


@dataclass(frozen=True)
class MaxOf:
    max: float | None


@dataclass(frozen=True)
class MinOf:
    min: float | None


@dataclass(frozen=True)
class GtKindSummary:
    """The strict checks of the colour camera's depth (depth_gt/)."""

    frames_ok: int
    depth_p99_mm_max: float | None
    iou_min: float


@dataclass(frozen=True)
class StrictKindSummary:
    """The strict checks of a noiseless raw depth (depth_raw/)."""

    frames_ok: int
    depth_p99_mm_max: float | None
    excess_p99_mm_max: float | None
    iou_min: float


@dataclass(frozen=True)
class MeasuredKindSummary:
    """The statistical checks of a measured depth (aligned depth/, noisy depth_raw/)."""

    frames_ok: int
    p99_mm_max: float | None
    median_mm_max: float | None
    excess_p99_mm_max: float | None
    z_median_max_abs: float | None
    z_p99_max: float | None
    sigma_median_mm: float | None
    holes: int
    holes_disoccluded: int
    holes_band: int
    holes_dropout: int
    holes_splat: int
    holes_unexplained: int
    unexplained_fraction_max: float | None
    spurious_fraction_max: float | None


@dataclass(frozen=True)
class Summary:
    """The strict figures over the sequence; ``kinds`` per depth kind (gt / aligned / raw) with a sensor;
    ``channels`` per ground-truth channel (:class:`pipeline.compare.channel_check.ChannelSummary`)."""

    frames: int
    frames_ok: int
    depth_median_mm: MedianMax
    depth_p99_mm: MedianMax
    depth_max_mm: DepthMax
    iou: MinMean
    iou_all_pixels: MinMean
    edge_pixels: Totals
    only_one_sees: OnlyOneSees
    displacement_px: ShiftFigures
    points_p99_mm: MaxOf
    points_recall: MinOf
    surface_points: int
    backend: str
    depth_kind: str
    failed_kinds: tuple[str, ...]
    kinds: Mapping[str, GtKindSummary | StrictKindSummary | MeasuredKindSummary] | None = field(
        default=None, metadata=OMIT_NONE)
    channels: Mapping[str, Any] | None = field(default=None, metadata=OMIT_NONE)


@dataclass(frozen=True)
class Planes:
    """The renderer's clipping planes the error budget used, and where they came from."""

    znear_m: float
    zfar_m: float
    from_: str = field(metadata={"key": "from"})


@dataclass(frozen=True)
class SensorSettings:
    depth_sensor: bool
    raw_checked: bool
    noise: bool
    noise_models: tuple[str, ...]
    hole_filling: bool
    band_px: int
    raw_position_px: float


@dataclass(frozen=True)
class Settings:
    """What was compared and how (the resolved options; the options as given are ``CompareReport.options``).

    ``notes`` are tokens (``back_faces_culled``) that report.md spells out; ``depth_sampling`` names how
    projected points read the PNG (``inverse_depth_bilinear``: 1/z over the 4 pixel centres around (u, v));
    ``channels`` the ground-truth channels compared.
    """

    backend: str
    points: int
    pictures: tuple[int, ...]
    seed: int
    width: int
    height: int
    distortion: tuple[float, ...]
    depth_scale: float
    triangles: int
    planes: Planes
    back_faces: str
    notes: tuple[str, ...]
    strict_depth: str
    sensor: SensorSettings | None
    depth_sampling: str = "inverse_depth_bilinear"
    channels: tuple[str, ...] = ()
