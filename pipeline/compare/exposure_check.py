"""``camloop compare`` over motion blur: a blurred frame against the mean of sharp sub-frame renders.

For a sequence whose camera.json has ``exposure`` (:mod:`pipeline.render.exposure`), up to
:data:`MAX_FRAMES` frames spread over the sequence (first and last included) are rendered again,
sharp, at the sub-frame poses the convention defines from the sequence's *own* poses and timestamps
(groundtruth.txt: slerp and centripetal Catmull-Rom through them, the instants
``t + E ((k + 0.5) / S - 0.5)``), and their mean (8-bit values, rounded half to even) is held to
rgb/. Figures: the largest ``|difference|`` in 8-bit levels and the fraction of pixel components
that differ by more than one level (checked: at most 0.001; the renderer is deterministic, so a
correct file differs only where the poses read back from groundtruth.txt move a silhouette).

Named causes: ``exposure_not_applied`` (rgb/ is the sharp frame: the sub-frames were never averaged)
and ``exposure_not_centred`` (the shutter opens at t instead of being centred on it).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.compare.figures import Cause, SequenceCheck

__all__ = ["ExposureResults", "compare_exposure", "MAX_FRAMES", "EXPOSURE_TOLERANCES"]

MAX_FRAMES = 5
EXPOSURE_TOLERANCES = {"off_fraction": 0.001}


@dataclass(frozen=True)
class ExposureFigures:
    """One checked frame: largest |rgb - mean of the sharp sub-frames| (levels) and the fraction off by > 1."""

    frame: int
    max_levels: float
    off_fraction: float


@dataclass
class ExposureResults:
    """The frames checked, the checks, the failed kinds (``exposure``) and the named causes."""

    figures: list[ExposureFigures]
    checks: list[SequenceCheck]
    failed: list[str]
    causes: list[Cause]

    def summary(self) -> dict[str, Any]:
        return {"frames_checked": [f.frame for f in self.figures],
                "max_levels": max((f.max_levels for f in self.figures), default=None),
                "off_fraction_max": max((f.off_fraction for f in self.figures), default=None),
                "failed": list(self.failed), "causes": [c.name for c in self.causes]}


def _frames(n: int) -> list[int]:
    return sorted({int(round(x)) for x in np.linspace(0, n - 1, min(n, MAX_FRAMES))})


def _figures(i: int, file_rgb: np.ndarray, model: np.ndarray) -> ExposureFigures:
    diff = np.abs(file_rgb.astype(np.int16) - model.astype(np.int16))
    return ExposureFigures(frame=i, max_levels=float(diff.max()), off_fraction=float(np.mean(diff > 1)))


def _explains(f: ExposureFigures) -> bool:
    return f.off_fraction <= EXPOSURE_TOLERANCES["off_fraction"]


def _check(name: str, label: str, figs: list[ExposureFigures], attr: str) -> SequenceCheck:
    limit = EXPOSURE_TOLERANCES[attr]
    bad = [f.frame for f in figs if getattr(f, attr) > limit]
    worst = max(figs, key=lambda f: getattr(f, attr))
    value = getattr(worst, attr)
    message = (f"motion blur (rgb/): {label}: worst {value:.4g} <= {limit:g}" if not bad else
               f"motion blur (rgb/): {label}: {value:.4g} violates <= {limit:g} on {len(bad)} of {len(figs)} "
               f"frames checked (worst: frame {worst.frame})")
    return SequenceCheck(name=f"exposure.{name}", depth_kind="exposure", label=f"exposure: {label}", unit="",
                         kind="max", limit=limit, worst=value, worst_frame=worst.frame, failed_frames=tuple(bad),
                         n_failed=len(bad), ok=not bad, message=message)


def compare_exposure(seq: Any, scene_path: Path) -> ExposureResults | None:
    """The motion-blur pass of a sequence (None when its frames are sharp)."""
    from pipeline.render.culling import recorded_culling
    from pipeline.render.exposure import exposure_instants, mean_color, poses_at
    from pipeline.render.renderer import Renderer
    from pipeline.scene import load_scene

    block = (seq.camera or {}).get("exposure")
    if not block:
        return None
    exposure, samples = float(block["exposure_s"]), int(block["samples"])
    scene = load_scene(scene_path)
    # Re-rendered as the job drew: the culling it recorded per mesh.
    culling = recorded_culling((seq.manifest or {}).get("renderer", {}), len(scene.meshes))
    figures, causes = [], []
    with Renderer(scene, seq.intrinsics, culling=culling) as renderer:
        def mean_at(times: np.ndarray) -> np.ndarray:
            poses = poses_at(seq.T_world_cam, seq.timestamps, times)
            return mean_color([renderer.render(T).color for T in poses])

        for i in _frames(len(seq)):
            t = float(seq.timestamps[i])
            file_rgb = seq.load_rgb(i)
            f = _figures(i, file_rgb, mean_at(exposure_instants(t, exposure, samples)))
            figures.append(f)
            if _explains(f) or causes:
                continue
            hypotheses = (
                ("exposure_not_applied", renderer.render(seq.T_world_cam[i]).color,
                 "rgb/ is the sharp frame at t: the sub-frames were never averaged"),
                ("exposure_not_centred", mean_at(exposure_instants(t + exposure / 2, exposure, samples)),
                 "rgb/ is the mean over [t, t + exposure]: the shutter opens at the frame time instead of being "
                 "centred on it"))
            for name, model, text in hypotheses:
                h = _figures(i, file_rgb, model)
                if _explains(h):
                    causes.append(Cause(name=name, frame=i, message=(
                        f"frame {i}: {text} (against that model: max {h.max_levels:g} levels; against the "
                        f"convention: max {f.max_levels:g} levels, {f.off_fraction:.3%} of the values off)")))
                    break
    # One check: a pose read back from groundtruth.txt (its printed precision) may move a silhouette pixel of a
    # sub-frame by a level or two, so the largest difference is a figure, not a check.
    checks = [_check("off_fraction", "values more than 1 level off the mean of sharp sub-frames (fraction)", figures,
                     "off_fraction")]
    failed = ["exposure"] if not all(c.ok for c in checks) else []
    return ExposureResults(figures=figures, checks=checks, failed=failed, causes=causes)
