"""``camloop compare`` over a rolling shutter: every row against the ray cast at that row's pose.

For a sequence whose camera.json has ``rolling_shutter`` (:mod:`pipeline.render.capture`), each row r
of each frame is cast on its own: the W rays of row r from the pose the convention gives it.

row poses
    ``row_poses/NNNNNN.txt`` against the convention (row r at ``t + r readout / (H - 1)`` on the
    continuous trajectory through groundtruth.txt): largest time, position and rotation difference.
rendered rows
    the depth of each row against the ray cast from the pose of its band (the instant of the band's
    middle row): the strict error budget (:func:`pipeline.compare.metrics.depth_budget`), checked like
    the depth of a global-shutter frame (median and p99 excess, silhouette IoU); with
    ``rows_per_band: 1`` that pose is the row's own. With normals, their angle to the ray-cast face
    normal turned into that row's camera frame.
own rows
    the same depth against the cast from each row's *own* pose, with the band bound stated: a row's
    pose is at most ``(rows_per_band - 1) / 2 readout / (H - 1)`` seconds from its band's; figures
    only (median, p99 ``|dz|``, the largest camera motion within the bound).

Pixels next to a depth discontinuity of the ray cast (a 4-neighbour more than ``edge_step_mm`` and 2 %
of z away, or a surface beside none) are edge pixels, left out.

Named causes: ``rolling_shutter_not_applied`` (every row at the frame time), ``rolling_shutter_reversed``
(rows read out bottom to top), ``rolling_shutter_band_first_row`` (a band at its first row's instant).
"""
from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from pipeline.compare.figures import Cause, CheckValue, SequenceCheck
from pipeline.compare.verdict import CheckSpec, sequence_checks

__all__ = ["RollingResults", "compare_rolling", "RowFigures", "row_cast", "ROLLING_CHECKS"]

ROLLING_CHECKS = {
    "depth_median_mm": CheckSpec("median |dz| beyond the budget, each row vs the ray cast at its band's pose", "mm",
                                 "max", "depth_median_mm"),
    "depth_p99_mm": CheckSpec("p99 |dz| beyond the budget, each row vs the ray cast at its band's pose", "mm", "max",
                              "depth_p99_mm"),
    "iou": CheckSpec("silhouette IoU, each row vs the ray cast at its band's pose", "", "min", "iou_min"),
    "row_poses_mm": CheckSpec("row_poses/ position vs the convention", "mm", "max", "row_pose_mm"),
    "row_poses_deg": CheckSpec("row_poses/ rotation vs the convention", "deg", "max", "row_pose_deg"),
    "row_times_s": CheckSpec("row_poses/ row instants vs t + r readout / (H - 1)", "s", "max", "row_time_s"),
    "normal_p99_deg": CheckSpec("p99 normal angle beyond the 16-bit encoding, each row in its band's camera frame",
                                "deg", "max", "normal_p99_deg"),
}
# The convention's poses are rebuilt from groundtruth.txt, whose timestamps have 6 decimals: at a few
# m/s the half-microsecond rounding moves a pose by a few micrometres.
_ROW_POSE_MM = 0.1
_ROW_POSE_DEG = 0.01
_NORMAL_BUDGET_RAD = 3e-5


@dataclass(frozen=True)
class RowFigures:
    """One frame row by row (mm, deg): against the band poses (checked) and each row's own pose (stated)."""

    frame: int
    pixels: int
    edge_pixels: int
    excess_median_mm: float | None
    excess_p99_mm: float | None
    iou: float
    own_median_mm: float | None
    own_p99_mm: float | None
    row_pose_mm: float
    row_pose_deg: float
    row_time_s: float
    normal_p99_deg: float | None = None


@dataclass
class RollingResults:
    """The rows of every frame, the checks, the failed kinds (``rolling``), the named causes, the band bound."""

    figures: list[RowFigures]
    checks: list[SequenceCheck]
    failed: list[str]
    causes: list[Cause]
    band_bound_s: float
    band_motion_mm: float
    band_motion_deg: float
    frame_ok: dict[int, bool]

    def summary(self) -> dict[str, Any]:
        own = [f.own_p99_mm for f in self.figures if f.own_p99_mm is not None]
        return {"frames": len(self.figures), "band_bound_s": self.band_bound_s,
                "band_motion_mm_max": self.band_motion_mm, "band_motion_deg_max": self.band_motion_deg,
                "own_pose_p99_mm_max": max(own) if own else None, "failed": list(self.failed),
                "causes": [c.name for c in self.causes]}


def row_cast(caster: Any, row_poses: np.ndarray, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """``(z (H, W), face (H, W))``: row r's W pixel rays cast from ``row_poses[r]`` (H, 4, 4)."""
    z = np.zeros((height, width))
    face = np.full((height, width), -1, dtype=np.int64)
    dirs = caster.dirs_cam
    for r in range(height):
        z[r], face[r] = caster.cast_dirs(row_poses[r], dirs[r * width:(r + 1) * width])
    return z, face


def _edges(z: np.ndarray, step_m: float) -> np.ndarray:
    """(H, W) pixels next to a depth discontinuity of ``z`` (module docstring)."""
    edge = np.zeros(z.shape, dtype=bool)
    for axis in (0, 1):
        a, b = np.moveaxis(z, axis, 0)[:-1], np.moveaxis(z, axis, 0)[1:]
        jump = ((a > 0) != (b > 0)) | (np.abs(a - b) > np.maximum(step_m, 0.02 * np.maximum(a, b)))
        e = np.moveaxis(edge, axis, 0)
        e[:-1] |= jump
        e[1:] |= jump
    return edge


def _angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    cos = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def _pct(values: np.ndarray, q: float) -> float | None:
    return float(np.percentile(values, q)) if values.size else None


class _Frames:
    """The convention's poses of a rolling-shutter sequence (from its groundtruth.txt and camera.json)."""

    def __init__(self, seq: Any, block: dict):
        self.seq, self.readout, self.rows_per_band = seq, float(block["readout_s"]), int(block["rows_per_band"])
        self.height, self.width = seq.intrinsics.height, seq.intrinsics.width

    def row_instants(self, i: int, reverse: bool = False, band: str | None = "middle") -> np.ndarray:
        """(H,) the instant each row of frame i was rendered at (band: "middle", "first"; None: its own)."""
        from pipeline.render.capture import band_rows

        rows = np.arange(self.height, dtype=np.float64)
        if band is not None:
            for first, stop in band_rows(self.height, self.rows_per_band):
                rows[first:stop] = first if band == "first" else (first + stop - 1) / 2.0
        if reverse:
            rows = self.height - 1 - rows
        return float(self.seq.timestamps[i]) + self.readout * rows / max(self.height - 1, 1)

    def poses(self, instants: np.ndarray) -> np.ndarray:
        from pipeline.render.exposure import poses_at

        return poses_at(self.seq.T_world_cam, self.seq.timestamps, instants)


def _frame(ctx: Any, frames: _Frames, i: int, render_poses: np.ndarray, normals: Any = None) -> RowFigures:
    """Frame i's figures with its rows rendered at (H, 4, 4) ``render_poses``."""
    from pipeline.compare.metrics import depth_budget
    from pipeline.formats.tum import read_groundtruth
    from pipeline.render.capture import row_poses_file

    seq, tol, h, w = frames.seq, ctx.tolerances, frames.height, frames.width
    z_file = seq.load_depth(i).astype(np.float64)
    z_band, face_band = row_cast(ctx.caster, render_poses, h, w)
    own_poses = frames.poses(frames.row_instants(i, band=None))
    z_own, _ = row_cast(ctx.caster, own_poses, h, w)
    edge = _edges(z_band, tol.edge_step_mm / 1000.0)
    both = (z_band > 0) & (z_file > 0) & ~edge
    budget = depth_budget(z_band, seq.depth_scale, tol.znear_m, tol.zfar_m, tol.position_px or 0.0)
    excess = np.maximum(np.abs(z_file - z_band) - budget, 0.0)[both] * 1000.0
    union = np.count_nonzero(((z_band > 0) | (z_file > 0)) & ~edge)
    own = (z_own > 0) & (z_file > 0) & ~_edges(z_own, tol.edge_step_mm / 1000.0)
    d_own = np.abs(z_file - z_own)[own] * 1000.0
    t_file, T_file = read_groundtruth(seq.root / row_poses_file(i))
    if len(T_file) != h:
        T_file = np.broadcast_to(np.full((4, 4), np.inf), own_poses.shape)
    row_mm = float(np.abs(T_file[:, :3, 3] - own_poses[:, :3, 3]).max() * 1000.0)
    row_deg = max(_angle_deg(a[:3, :3], b[:3, :3]) for a, b in zip(T_file, own_poses))
    row_s = float(np.abs(t_file - frames.row_instants(i, band=None)).max()) if len(t_file) == h else float("inf")
    normal_p99 = None
    if normals is not None:
        normal_p99 = _normal_p99(ctx.caster, normals[0], normals[1], render_poses, face_band, edge)
    return RowFigures(frame=i, pixels=int(both.sum()), edge_pixels=int(edge.sum()),
                      excess_median_mm=_pct(excess, 50), excess_p99_mm=_pct(excess, 99),
                      iou=float(np.count_nonzero(((z_band > 0) & (z_file > 0)) & ~edge) / union) if union else 1.0,
                      own_median_mm=_pct(d_own, 50), own_p99_mm=_pct(d_own, 99), row_pose_mm=row_mm,
                      row_pose_deg=row_deg, row_time_s=row_s, normal_p99_deg=normal_p99)


def _normal_p99(caster: Any, n_file: np.ndarray, surface: np.ndarray, poses: np.ndarray, face: np.ndarray,
                edge: np.ndarray) -> float | None:
    """p99 angle (deg) beyond the encoding between the file's normals and the cast's, row by row."""
    h, w = face.shape
    keep = (face >= 0) & surface & ~edge
    n_true = np.zeros((h, w, 3))
    for r in range(h):
        hit = face[r] >= 0
        n_cam = caster.face_normals[face[r, hit]] @ poses[r, :3, :3]     # (R^T n) as rows
        d = caster.dirs_cam[r * w:(r + 1) * w][hit]
        flip = np.einsum("ij,ij->i", n_cam, d) > 0
        n_cam[flip] *= -1.0
        n_true[r, hit] = n_cam
    a, b = n_file[keep], n_true[keep]
    angle = np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))
    return _pct(np.degrees(np.maximum(angle - _NORMAL_BUDGET_RAD, 0.0)), 99)


def _checks(fig: RowFigures, tol: Any) -> dict[str, CheckValue]:
    def upper(value: float | None, limit: float) -> CheckValue:
        return CheckValue(value, value is None or value <= limit)

    out = {"depth_median_mm": upper(fig.excess_median_mm, tol.depth_median_mm),
           "depth_p99_mm": upper(fig.excess_p99_mm, tol.depth_p99_mm),
           "iou": CheckValue(fig.iou, fig.iou >= tol.iou_min),
           "row_poses_mm": upper(fig.row_pose_mm, tol.row_pose_mm),
           "row_poses_deg": upper(fig.row_pose_deg, tol.row_pose_deg),
           "row_times_s": upper(fig.row_time_s, tol.row_time_s)}
    if fig.normal_p99_deg is not None:
        out["normal_p99_deg"] = upper(fig.normal_p99_deg, tol.normal_p99_deg)
    return out


def compare_rolling(seq: Any, ctx: Any) -> RollingResults | None:
    """The rolling-shutter pass of a sequence (None for a global shutter)."""
    block = (seq.camera or {}).get("rolling_shutter")
    if not block:
        return None
    frames = _Frames(seq, block)
    t = ctx.tolerances
    tol = SimpleNamespace(depth_median_mm=t.depth_median_mm, depth_p99_mm=t.depth_p99_mm, iou_min=t.iou_min,
                          row_pose_mm=_ROW_POSE_MM, row_pose_deg=_ROW_POSE_DEG, row_time_s=1e-6,
                          normal_p99_deg=t.normal_p99_deg)
    channels = (seq.camera or {}).get("channels") or {}
    figures, entries = [], []
    for i in range(len(seq)):
        normals = _load_normals(seq, len(seq), i) if "normal" in channels else None
        fig = _frame(ctx, frames, i, frames.poses(frames.row_instants(i)), normals)
        checks = _checks(fig, tol)
        figures.append(fig)
        entries.append(SimpleNamespace(frame=i, checks=checks, ok=all(c.ok for c in checks.values())))
    verdict = sequence_checks(entries, None, tol, ROLLING_CHECKS, depth_kind="rolling")
    checks = [SequenceCheck(**{**c.__dict__, "name": f"rolling.{c.name}", "label": f"rolling: {c.label}",
                               "message": f"rolling shutter (rows): {c.message}"}) for c in verdict.checks]
    failed = ["rolling"] if verdict.failed else []
    bad = [e.frame for e in entries if not e.ok]
    causes = _causes(ctx, frames, bad[0], tol) if bad else []
    bound = (frames.rows_per_band - 1) / 2.0 * frames.readout / max(frames.height - 1, 1)
    motion_mm, motion_deg = _band_motion(frames, bound)
    return RollingResults(figures=figures, checks=checks, failed=failed, causes=causes, band_bound_s=bound,
                          band_motion_mm=motion_mm, band_motion_deg=motion_deg,
                          frame_ok={e.frame: e.ok for e in entries})


def _load_normals(seq: Any, n: int, i: int) -> tuple[np.ndarray, np.ndarray]:
    from pipeline.formats.channels import ChannelFiles

    return ChannelFiles.from_camera(seq.root, n, seq.camera).load_normals("normal", i)


def _band_motion(frames: _Frames, bound: float) -> tuple[float, float]:
    """The largest camera motion (mm, deg) over ``bound`` seconds at any frame time."""
    if bound <= 0:
        return 0.0, 0.0
    t = np.asarray(frames.seq.timestamps, dtype=np.float64)
    a, b = frames.poses(t), frames.poses(t + bound)
    mm = float(np.linalg.norm(a[:, :3, 3] - b[:, :3, 3], axis=1).max() * 1000.0)
    return mm, max(_angle_deg(x[:3, :3], y[:3, :3]) for x, y in zip(a, b))


def _causes(ctx: Any, frames: _Frames, i: int, tol: Any) -> list[Cause]:
    """The named mistakes that explain frame i's rows (module docstring)."""
    t = float(frames.seq.timestamps[i])
    hypotheses = (
        ("rolling_shutter_not_applied", np.full(frames.height, t), "every row is rendered at the frame time t "
         "(a global shutter): the rolling shutter was not applied"),
        ("rolling_shutter_reversed", frames.row_instants(i, reverse=True), "the rows are read out bottom to top "
         "(row r at t + (H - 1 - r) readout / (H - 1))"),
        ("rolling_shutter_band_first_row", frames.row_instants(i, band="first"), "each band is rendered at its "
         "first row's instant, not its middle row's"),
    )
    for name, instants, text in hypotheses:
        fig = _frame(ctx, frames, i, frames.poses(instants))
        if (fig.excess_median_mm is not None and fig.excess_median_mm <= tol.depth_median_mm
                and fig.excess_p99_mm is not None and fig.excess_p99_mm <= tol.depth_p99_mm and fig.iou >= tol.iou_min):
            return [Cause(name=name, frame=i, message=(
                f"frame {i}: {text} (against that model: excess p99 {fig.excess_p99_mm:.3f} mm)"))]
    return []
