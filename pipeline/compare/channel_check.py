"""``camloop compare`` over a sequence's ground-truth channels: every frame, the verdict, the summary.

:class:`ChannelCheck` reads camera.json's ``channels`` (:class:`pipeline.formats.channels.ChannelFiles`)
and compares each channel of each frame with the ray cast (:mod:`pipeline.compare.channels`): the
frame's own cast for normals, and for flow the cast of both frames of the pair (kept for the
neighbouring frames only) plus the rays from the other camera to every point. The checks over the
sequence are :func:`pipeline.compare.verdict.sequence_checks` with :data:`NORMAL_CHECKS` and
:data:`FLOW_CHECKS`; a failing channel's classic mistakes are tested by
:mod:`pipeline.compare.channel_causes`.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from pipeline.compare.channels import (
    FlowArrays,
    FlowFigures,
    NormalArrays,
    NormalFigures,
    flow_checks,
    flow_figures,
    flow_oracle,
    normal_checks,
    normal_figures,
    normal_oracle,
)
from pipeline.compare.figures import OMIT_NONE, CheckedFigures, SequenceCheck
from pipeline.compare.options import Tolerances
from pipeline.compare.raycast import DepthCaster
from pipeline.compare.verdict import CheckSpec, sequence_checks
from pipeline.formats.channels import (
    FLOW_CHANNELS,
    NORMAL_SHADING,
    OCCLUSION_TOLERANCE,
    ChannelFiles,
    flow_target,
)
from pipeline.formats.sequence import Sequence as SequenceFolder

__all__ = ["ChannelCheck", "ChannelResults", "ChannelSummary", "NORMAL_CHECKS", "FLOW_CHECKS", "checks_for"]

NORMAL_CHECKS = {
    "median_deg": CheckSpec("median angle to the ray cast's normal beyond the 16-bit encoding", "deg", "max",
                            "normal_median_deg"),
    "p99_deg": CheckSpec("p99 angle to the ray cast's normal beyond the 16-bit encoding", "deg", "max",
                         "normal_p99_deg"),
    "wrong": CheckSpec("pixels more than 0.1 deg beyond the encoding (fraction)", "", "max", "channel_wrong_max"),
    "iou": CheckSpec("IoU of the pixels with a normal and those the ray cast sees", "", "min", "iou_min"),
}
FLOW_CHECKS = {
    "epe_median_px": CheckSpec("median end-point error beyond float32 (flow vs projected ray-cast point)", "px",
                               "max", "flow_epe_median_px"),
    "epe_p99_px": CheckSpec("p99 end-point error beyond float32 (flow vs projected ray-cast point)", "px", "max",
                            "flow_epe_p99_px"),
    "wrong": CheckSpec("pixels more than 0.1 px beyond float32 (fraction)", "", "max", "channel_wrong_max"),
    "unknown": CheckSpec("pixels whose flow is known in one of file and ray cast only (fraction)", "", "max",
                         "flow_unknown_max"),
    "valid": CheckSpec("validity mask pixels that agree with ray-cast visibility (fraction)", "", "min",
                       "flow_valid_min"),
}


def checks_for(channel: str) -> Mapping[str, CheckSpec]:
    return FLOW_CHECKS if channel in FLOW_CHANNELS else NORMAL_CHECKS


@dataclass(frozen=True)
class ChannelSummary:
    """One channel over the sequence: frames checked and ok, medians of the per-frame medians, worst p99.

    Normals: ``median_deg`` (median of the per-frame medians), ``p99_deg`` (largest p99); flow: the same
    of the end-point error (``epe_*``) and the lowest ``mask_agreement``.
    """

    frames: int
    frames_ok: int
    median_deg: float | None = field(default=None, metadata=OMIT_NONE)
    p99_deg: float | None = field(default=None, metadata=OMIT_NONE)
    epe_median_px: float | None = field(default=None, metadata=OMIT_NONE)
    epe_p99_px: float | None = field(default=None, metadata=OMIT_NONE)
    mask_agreement_min: float | None = field(default=None, metadata=OMIT_NONE)


@dataclass
class ChannelResults:
    """What the channel pass found: per channel the checked figures by frame, the checks, the pictures' arrays."""

    frames: dict[str, dict[int, CheckedFigures]]
    checks: list[SequenceCheck]
    failed: list[str]
    summary: dict[str, ChannelSummary]
    arrays: dict[int, dict[str, NormalArrays | FlowArrays]]

    def worst(self, channel: str) -> int | None:
        """The frame of the channel's first failing check (its worst), None when it passes."""
        for check in self.checks:
            if check.depth_kind == channel and not check.ok:
                return check.worst_frame
        return None


def _median(values: Sequence[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return float(np.median(vals)) if vals else None


def _worst(values: Sequence[float | None], how: Any = max) -> float | None:
    vals = [v for v in values if v is not None]
    return float(how(vals)) if vals else None


class ChannelCheck:
    """The channel pass of one comparison (module docstring).

    Parameters
    ----------
    seq : the sequence folder (read).
    caster : the colour camera's ray caster over the scene.
    tolerances : resolved.
    scene_path : the scene file (its corner normals, for shading normals).
    """

    def __init__(self, seq: SequenceFolder, caster: DepthCaster, tolerances: Tolerances, scene_path: Path):
        self.seq = seq
        self.caster = caster
        self.tol = tolerances
        self.files = ChannelFiles.from_camera(seq.root, len(seq), seq.camera)
        self.channels = self.files.channels
        self._corners = self._corner_normals = None
        if NORMAL_SHADING in self.channels:
            from pipeline.render.faces import SceneTriangles
            from pipeline.scene import load_scene

            triangles = SceneTriangles.from_scene(load_scene(scene_path))
            self._corners, self._corner_normals = triangles.corners, triangles.corner_normals
        self._cast: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    @property
    def edge_eps_px(self) -> float:
        """Jitter of the edge test: ``edge_eps_px``, widened to ``position_px`` for a resampled (distorted)
        render, as for depth: at a silhouette a lens pixel may take the triangle of a render pixel beside it."""
        return max(self.tol.edge_eps_px, self.tol.position_px or 0.0)

    def occlusion_tolerance(self, channel: str) -> float:
        value = self.files.blocks.get(channel, {}).get("occlusion_tolerance", OCCLUSION_TOLERANCE)
        return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else OCCLUSION_TOLERANCE

    def cast(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Frame i's ray cast ``(z, face)``, kept while the neighbouring frames need it."""
        if i not in self._cast:
            self._cast = {k: v for k, v in self._cast.items() if abs(k - i) <= 1}
            self._cast[i] = self.caster.cast_with_faces(self.seq.T_world_cam[i])
        return self._cast[i]

    def normal_oracle(self, i: int, channel: str) -> np.ndarray:
        z, face = self.cast(i)
        shading = channel == NORMAL_SHADING
        return normal_oracle(self.caster, self.seq.T_world_cam[i], face, z, self._corners if shading else None,
                             self._corner_normals if shading else None)

    def flow_oracle(self, i: int, j: int, channel: str) -> Any:
        z, face = self.cast(i)
        _, face_j = self.cast(j)
        return flow_oracle(self.caster, self.seq.T_world_cam[i], z, face, self.seq.T_world_cam[j], face_j,
                           self.occlusion_tolerance(channel))

    def frame(self, i: int, channel: str, keep_arrays: bool = False
              ) -> tuple[CheckedFigures, NormalArrays | FlowArrays | None] | None:
        """One channel of frame i against the ray cast; None when the frame has no such file (flow ends)."""
        T = self.seq.T_world_cam[i]
        _, face = self.cast(i)
        eps = self.edge_eps_px
        if channel in FLOW_CHANNELS:
            j = flow_target(channel, i, len(self.seq))
            if j is None:
                return None
            file_flow, file_valid = self.files.load_flow(channel, i)
            figures, arrays = flow_figures(self.caster, T, face, self.flow_oracle(i, j, channel), file_flow,
                                           file_valid, eps, keep_arrays)
            checks = flow_checks(figures, self.tol)
        else:
            normals, surface = self.files.load_normals(channel, i)
            figures, arrays = normal_figures(self.caster, T, face, self.normal_oracle(i, channel), normals, surface,
                                             eps, keep_arrays)
            checks = normal_checks(figures, self.tol)
        return CheckedFigures(figures=figures, checks=checks, ok=all(c.ok for c in checks.values())), arrays

    def run(self, pictured: set[int] | frozenset[int] = frozenset(), progress: Any = None) -> ChannelResults:
        """Every channel of every frame, then the checks and the summary over the sequence."""
        frames: dict[str, dict[int, CheckedFigures]] = {c: {} for c in self.channels}
        arrays: dict[int, dict[str, NormalArrays | FlowArrays]] = {}
        for i in range(len(self.seq)):
            for channel in self.channels:
                out = self.frame(i, channel, keep_arrays=i in pictured)
                if out is None:
                    continue
                frames[channel][i] = out[0]
                if out[1] is not None:
                    arrays.setdefault(i, {})[channel] = out[1]
            if progress is not None:
                progress.update(1)
        checks: list[SequenceCheck] = []
        failed: list[str] = []
        for channel, by_frame in frames.items():
            entries = [SimpleNamespace(frame=i, **{channel: c}) for i, c in sorted(by_frame.items())]
            verdict = sequence_checks(entries, None, self.tol, checks_for(channel), key=channel, depth_kind=channel)
            checks += [replace(c, label=f"{channel}/: {c.label}") for c in verdict.checks]
            failed += [channel] if verdict.failed else []
        return ChannelResults(frames=frames, checks=checks, failed=failed,
                              summary={c: _summary(c, f) for c, f in frames.items()}, arrays=arrays)


def _summary(channel: str, by_frame: Mapping[int, CheckedFigures]) -> ChannelSummary:
    figs = [c.figures for c in by_frame.values()]
    ok = sum(c.ok for c in by_frame.values())
    if channel in FLOW_CHANNELS:
        flow: list[FlowFigures] = figs  # type: ignore[assignment]
        return ChannelSummary(frames=len(figs), frames_ok=ok, epe_median_px=_median([f.epe_median_px for f in flow]),
                              epe_p99_px=_worst([f.epe_p99_px for f in flow]),
                              mask_agreement_min=_worst([f.mask_agreement for f in flow], min))
    normals: list[NormalFigures] = figs  # type: ignore[assignment]
    return ChannelSummary(frames=len(figs), frames_ok=ok, median_deg=_median([f.median_deg for f in normals]),
                          p99_deg=_worst([f.p99_deg for f in normals]))
