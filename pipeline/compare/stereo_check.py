"""``camloop compare`` over a stereo pair: the right camera against its own ray cast, the disparity against f b / z.

right camera
    ``right/depth/`` of every frame is held to the ray cast from ``T_world_right = T_world_cam @
    T_left_right`` by the strict checks of the left depth (:data:`pipeline.compare.verdict.CHECKS`,
    same error budget, edge test and projected points): a right camera at the wrong side, the wrong
    baseline or another rotation fails them like a wrong pose.
disparity
    ``disparity/`` against ``d = fx b / z``, z the left camera's ray cast. Error budget per pixel:
    ``0.5 / 256`` (the PNG rounding) plus ``(fx b / z^2) 2 dz_24(z)`` (the renderer's depth, two steps
    of its 24-bit buffer, :func:`pipeline.render.renderer.depth_resolution`, carried into d); the
    checks measure the excess over it, 0 on a correct render. Pixels whose centre lies within
    ``edge_eps_px`` of a triangle edge are left out, as are disparities the encoding clips (above
    65535 / 256 px). Figures: ``excess_median_px``, ``excess_p99_px``, the IoU of the surface masks.
named cause
    ``disparity_scale``: the file is the truth times a constant s != 1 (the median ratio), within the
    tolerances: ``s = 1/256`` is raw = d (KITTI's x 256 left out), ``s = 256`` the x 256 applied twice,
    another s a focal length or baseline in other units.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from types import SimpleNamespace
from typing import Any

import numpy as np

from pipeline.compare.figures import Cause, CheckValue, SequenceCheck, figure_text
from pipeline.compare.frame import FrameContext, compare_frame
from pipeline.compare.verdict import CHECKS, CheckSpec, frame_checks, sequence_checks
from pipeline.formats.stereo import DISPARITY_SCALE, StereoFiles

__all__ = ["StereoCheck", "StereoResults", "DisparityFigures", "DisparityArrays", "DISPARITY_CHECKS",
           "STEREO_TOLERANCES", "disparity_oracle", "disparity_budget", "disparity_figures"]

_RAW_MAX_PX = 65535 / DISPARITY_SCALE
STEREO_TOLERANCES = SimpleNamespace(disparity_median_px=0.005, disparity_p99_px=0.02, iou_min=0.999,
                                    channel_wrong_max=0.001)
"""The disparity checks' limits: excess over the budget (px), surface IoU, fraction wrong by > 0.05 px."""
_WRONG_PX = 0.05
DISPARITY_CHECKS = {
    "median_px": CheckSpec("median |d - fx b / z| beyond the budget (disparity vs left ray cast)", "px", "max",
                           "disparity_median_px"),
    "p99_px": CheckSpec("p99 |d - fx b / z| beyond the budget (disparity vs left ray cast)", "px", "max",
                        "disparity_p99_px"),
    "wrong": CheckSpec("pixels more than 0.05 px beyond the budget (fraction)", "", "max", "channel_wrong_max"),
    "iou": CheckSpec("IoU of the pixels with a disparity and those the ray cast sees", "", "min", "iou_min"),
}


@dataclass(frozen=True)
class DisparityFigures:
    """One frame's disparity against ``fx b / z`` of the ray cast (pixels).

    ``pixels`` compared (both see a surface, no edge, not clipped); ``median_px``, ``p99_px``, ``max_px``
    of ``|d - d_true|``; ``excess_*`` beyond the budget; ``edge_pixels`` left out; ``iou`` of the two
    surface masks; ``ratio_median`` of ``d / d_true``; ``wrong_fraction`` more than 0.05 px beyond the budget.
    """

    pixels: int
    median_px: float | None
    p99_px: float | None
    max_px: float | None
    excess_median_px: float | None
    excess_p99_px: float | None
    edge_pixels: int
    iou: float
    ratio_median: float | None
    wrong_fraction: float | None


@dataclass(frozen=True)
class DisparityArrays:
    """A pictured frame: the file's and the true disparity (H, W) px (0 = none), the excess (NaN: not compared)."""

    file: np.ndarray
    oracle: np.ndarray
    excess_px: np.ndarray


def disparity_oracle(z: np.ndarray, fx: float, baseline: float) -> np.ndarray:
    """(H, W) ray-cast z (0 = miss) -> (H, W) float64 ``fx b / z`` px (0 = miss)."""
    z = np.asarray(z, dtype=np.float64)
    out = np.zeros_like(z)
    out[z > 0] = fx * baseline / z[z > 0]
    return out


def disparity_budget(z: np.ndarray, fx: float, baseline: float, znear: float, zfar: float) -> np.ndarray:
    """(H, W) px a correct disparity may differ by: PNG rounding plus two depth-buffer steps carried into d."""
    from pipeline.render.renderer import depth_resolution

    z = np.asarray(z, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        carried = np.where(z > 0, fx * baseline / (z * z) * 2.0 * depth_resolution(z, znear, zfar), 0.0)
    return 0.5 / DISPARITY_SCALE + carried


def _stats(values: np.ndarray) -> tuple[float | None, float | None, float | None]:
    if values.size == 0:
        return None, None, None
    med, p99, mx = np.percentile(values, [50, 99, 100])
    return float(med), float(p99), float(mx)


def disparity_figures(caster: Any, T_world_cam: np.ndarray, face: np.ndarray, oracle: np.ndarray,
                      budget: np.ndarray, file_d: np.ndarray, eps_px: float, keep_arrays: bool = False
                      ) -> tuple[DisparityFigures, DisparityArrays | None]:
    """The figures of one disparity image ``file_d`` (H, W) px against ``oracle`` (H, W) px (module docstring)."""
    from pipeline.compare.channels import _face_edges

    hit_o, hit_f = oracle > 0, file_d > 0
    err = np.abs(file_d - oracle)
    excess = np.maximum(err - budget, 0.0)
    suspect = np.flatnonzero(((hit_o != hit_f) | (excess > 0)).reshape(-1))
    edge = np.zeros(face.size, dtype=bool)
    edge[suspect] = _face_edges(caster, T_world_cam, face, suspect, eps_px)
    edge = edge.reshape(face.shape)
    keep = hit_o & hit_f & ~edge & (oracle < _RAW_MAX_PX) & (file_d < _RAW_MAX_PX)
    med, p99, mx = _stats(err[keep])
    emed, ep99, _ = _stats(excess[keep])
    union = np.count_nonzero((hit_o | hit_f) & ~edge)
    iou = float(np.count_nonzero(hit_o & hit_f & ~edge) / union) if union else 1.0
    n = int(keep.sum())
    figures = DisparityFigures(
        pixels=n, median_px=med, p99_px=p99, max_px=mx, excess_median_px=emed, excess_p99_px=ep99,
        edge_pixels=int(edge.sum()), iou=iou,
        ratio_median=float(np.median(file_d[keep] / oracle[keep])) if n else None,
        wrong_fraction=float(np.count_nonzero(excess[keep] > _WRONG_PX) / n) if n else None)
    arrays = None
    if keep_arrays:
        arrays = DisparityArrays(file=file_d, oracle=oracle, excess_px=np.where(keep, excess, np.nan))
    return figures, arrays


def disparity_checks(figures: DisparityFigures, tol: Any = STEREO_TOLERANCES) -> dict[str, CheckValue]:
    """Each disparity check of one frame; a figure that cannot be computed passes."""
    def upper(value: float | None, limit: float) -> CheckValue:
        return CheckValue(value, value is None or value <= limit)

    return {"median_px": upper(figures.excess_median_px, tol.disparity_median_px),
            "p99_px": upper(figures.excess_p99_px, tol.disparity_p99_px),
            "wrong": upper(figures.wrong_fraction, tol.channel_wrong_max),
            "iou": CheckValue(figures.iou, figures.iou >= tol.iou_min)}


@dataclass
class StereoResults:
    """The stereo pass: per frame the right camera's and the disparity's checked figures, the checks over
    the sequence, the failed kinds (``right``, ``disparity``), the named causes, the pictured frames' arrays."""

    right: dict[int, Any]
    disparity: dict[int, Any]
    checks: list[SequenceCheck]
    failed: list[str]
    causes: list[Cause]
    arrays: dict[int, DisparityArrays]
    baseline_m: float

    def summary(self) -> dict[str, Any]:
        """report.json ``stereo``: frames ok per kind, the median disparity excess, the worst p99."""
        figs = [c.figures for c in self.disparity.values()]
        med = [f.median_px for f in figs if f.median_px is not None]
        p99 = [f.p99_px for f in figs if f.p99_px is not None]
        return {"baseline_m": self.baseline_m, "frames": len(self.disparity),
                "right_frames_ok": sum(c.ok for c in self.right.values()),
                "disparity_frames_ok": sum(c.ok for c in self.disparity.values()),
                "disparity_median_px": float(np.median(med)) if med else None,
                "disparity_p99_px_max": float(max(p99)) if p99 else None,
                "right_depth_median_mm_max": max((c.figures.depth.median_mm or 0.0 for c in self.right.values()),
                                                 default=None),
                "failed": list(self.failed), "causes": [c.name for c in self.causes]}


class StereoCheck:
    """The stereo pass of one comparison (module docstring).

    Parameters
    ----------
    files : the sequence's stereo pair (camera.json ``stereo``).
    T_world_cam : (N, 4, 4) the left camera's poses.
    ctx : the strict comparison's context (the left camera's caster, points, tolerances); the right
        camera has the same intrinsics, so the same caster serves it.
    """

    def __init__(self, files: StereoFiles, T_world_cam: np.ndarray, ctx: FrameContext):
        self.files = files
        self.T_world_cam = np.asarray(T_world_cam, dtype=np.float64)
        self.ctx = ctx
        tol = ctx.tolerances
        self.eps_px = max(tol.edge_eps_px, tol.position_px or 0.0)

    def right_pose(self, i: int) -> np.ndarray:
        return self.T_world_cam[i] @ self.files.T_left_right

    def disparity_truth(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Frame i's ``(oracle d, budget, face)``, from the left camera's ray cast."""
        tol = self.ctx.tolerances
        z, face = self.ctx.caster.cast_with_faces(self.T_world_cam[i])
        fx, b = self.files.fx, self.files.baseline
        return disparity_oracle(z, fx, b), disparity_budget(z, fx, b, tol.znear_m, tol.zfar_m), face

    def frame(self, i: int, keep_arrays: bool = False) -> tuple[Any, Any, DisparityArrays | None]:
        """Frame i's right-camera and disparity figures, checked."""
        T_right = self.right_pose(i)
        right = compare_frame(self.ctx, T_right, self.files.load_right_depth(i))
        r_checks = frame_checks(right.figures, self.ctx.tolerances)
        right_entry = SimpleNamespace(figures=right.figures, checks=r_checks, ok=all(c.ok for c in r_checks.values()))
        oracle, budget, face = self.disparity_truth(i)
        figs, arrays = disparity_figures(self.ctx.caster, self.T_world_cam[i], face, oracle, budget,
                                         self.files.load_disparity(i), self.eps_px, keep_arrays)
        d_checks = disparity_checks(figs)
        d_entry = SimpleNamespace(figures=figs, checks=d_checks, ok=all(c.ok for c in d_checks.values()))
        return right_entry, d_entry, arrays

    def run(self, n: int, pictured: frozenset[int] = frozenset()) -> StereoResults:
        """Every frame, the checks over the sequence and the named causes."""
        right, disparity, arrays = {}, {}, {}
        for i in range(n):
            right[i], disparity[i], a = self.frame(i, keep_arrays=i in pictured)
            if a is not None:
                arrays[i] = a
        checks, failed = [], []
        for kind, entries, spec, tol, label in (
                ("right", right, CHECKS, self.ctx.tolerances, "right camera (right/depth/)"),
                ("disparity", disparity, DISPARITY_CHECKS, STEREO_TOLERANCES, "disparity (disparity/)")):
            rows = [SimpleNamespace(frame=i, checks=e.checks) for i, e in sorted(entries.items())]
            verdict = sequence_checks(rows, None, tol, spec, depth_kind=kind)
            checks += [replace(c, name=f"{kind}.{c.name}", label=f"{kind}: {c.label}", message=f"{label}: {c.message}")
                       for c in verdict.checks]
            failed += [kind] if verdict.failed else []
        causes = self.causes(disparity) if "disparity" in failed else []
        return StereoResults(right=right, disparity=disparity, checks=checks, failed=failed, causes=causes,
                             arrays=arrays, baseline_m=self.files.baseline)

    def causes(self, disparity: dict[int, Any]) -> list[Cause]:
        """``disparity_scale`` when the worst failing frame is the truth times a constant (module docstring)."""
        bad = [i for i, e in sorted(disparity.items()) if not e.ok]
        if not bad:
            return []
        i = bad[0]
        observed = disparity[i].figures
        s = observed.ratio_median
        if s is None or not np.isfinite(s) or s <= 0 or abs(s - 1.0) < 1e-3:
            return []
        oracle, budget, face = self.disparity_truth(i)
        file_d = self.files.load_disparity(i)
        both = (oracle > 0) & (file_d > 0)
        fitted = float(np.sum(file_d[both] * oracle[both]) / np.sum(oracle[both] ** 2)) if both.any() else s
        candidates = ((1.0 / DISPARITY_SCALE, "raw = d was written, not round(d * 256) (KITTI's x 256 left out)"),
                      (DISPARITY_SCALE, "the x 256 of the encoding was applied twice"),
                      (fitted, "a focal length, baseline or depth in other units"))
        for scale, why in candidates:
            # The scaled truth as the file would hold it: rounded to 1/256 px, so the budget scales with it.
            figs, _ = disparity_figures(self.ctx.caster, self.T_world_cam[i], face, oracle * scale,
                                        budget * max(scale, 1.0), file_d, self.eps_px)
            if (figs.excess_median_px is not None and figs.excess_median_px <= STEREO_TOLERANCES.disparity_median_px
                    and figs.excess_p99_px is not None and figs.excess_p99_px <= STEREO_TOLERANCES.disparity_p99_px):
                return [Cause(name="disparity_scale", frame=i, ratio=scale, message=(
                    f"frame {i}: disparity/ is fx b / z times {scale:.6g}: {why} (against that model: excess "
                    f"median {figure_text(figs.excess_median_px, '.2e')} px, p99 "
                    f"{figure_text(figs.excess_p99_px, '.2e')} px; against the truth: median |dd| "
                    f"{figure_text(observed.median_px, '.3f')} px)"))]
        return []


def compare_stereo(seq: Any, ctx: FrameContext, pictured: frozenset[int] = frozenset()) -> StereoResults | None:
    """The stereo pass of a sequence (None for a mono one)."""
    files = StereoFiles.from_camera(seq.root, seq.camera)
    if files is None:
        return None
    return StereoCheck(files, seq.T_world_cam, ctx).run(len(seq), pictured)
