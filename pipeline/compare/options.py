"""The options of ``camloop compare``: :class:`Tolerances` (the verdict's thresholds) inside :class:`CompareOptions`.

Both are frozen and validated on construction (a :class:`~pipeline.errors.CamloopError` naming the
field); the CLI builds them from its arguments and report.json records them as given. Three
tolerances default to None, "from the sequence": the clipping planes (manifest.json's ``renderer``
record, else the renderer's defaults) and the resampling allowance (half a source pixel for a camloop
render with lens distortion); :func:`resolve_tolerances` fills them in.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.checks import available_memory_bytes
from pipeline.compare.raycast import BACKENDS
from pipeline.errors import CamloopError
from pipeline.render.renderer import DEFAULT_ZFAR, DEFAULT_ZNEAR

__all__ = ["Tolerances", "CompareOptions", "resolve_tolerances", "check_memory", "PLANES_FROM_MANIFEST"]

PLANES_FROM_MANIFEST = "manifest.json renderer"
_FROM_SEQUENCE = ("znear_m", "zfar_m", "position_px")
"""Tolerances whose None means "from the sequence"."""
_MAY_BE_ZERO = ("position_px",)
_FRACTIONS = ("iou_min", "points_recall_min", "channel_wrong_max", "flow_unknown_max", "flow_valid_min")
RESAMPLED_POSITION_PX = 0.5
"""Allowance of a camloop render with lens distortion: it resamples a wider pinhole render
(docs/CONVENTIONS.md)."""
POINT_BYTES = 200
"""Memory per surface point (``--points``): its sample, the projection and z-test temporaries of a
frame (measured: about 180 bytes)."""
PICTURE_PIXEL_BYTES = 48
PICTURE_POINT_BYTES = 40
"""Memory a pictured frame keeps until the report is written: its images (four float64, two masks,
the colour image) per pixel, and the projected points' arrays per point."""
MEMORY_SHARE = 0.8
"""The share of the available memory a comparison's estimate may take."""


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
    position_px : float or None
        Sample-position allowance (pixels, >= 0) for resampled images (a distorted sequence made by
        remapping a pinhole render with nearest-neighbour depth: about 0.5 source pixels); widens
        the budget by ``position_px |grad z|`` and the edge test to ``max(edge_eps_px, position_px)``.
        None: 0.5 for a camloop render (manifest.json has a ``renderer`` record) with distortion, else 0.
    znear_m, zfar_m : float or None
        The renderer's clipping planes, for the depth-buffer term. None: manifest.json's ``renderer``
        record, else the renderer's defaults (pipeline.render.renderer).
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
    normal_median_deg, normal_p99_deg : float
        Ground-truth normals (normal/, normal_shading/): largest per-frame median / p99 of the
        angle to the ray cast's normal beyond the 16-bit encoding's 3e-5 rad (degrees; edge pixels
        left out). Correct renders: 0.
    flow_epe_median_px, flow_epe_p99_px : float
        Optical flow: largest per-frame median / p99 end-point error beyond float32 storage (pixels,
        edge pixels left out). Correct renders: 0.
    channel_wrong_max : float
        Largest per-frame fraction of compared pixels whose normal is more than 0.1 deg, or whose flow
        more than 0.1 px, beyond its budget (a mistake confined to a few surfaces).
    flow_unknown_max : float
        Largest fraction of pixels whose flow is known in the file or the ray cast only (edges left out).
    flow_valid_min : float
        Smallest per-frame fraction of validity-mask pixels that agree with ray-cast visibility
        (edge pixels and the other frame's occlusion-boundary band left out).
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
    position_px: float | None = None
    znear_m: float | None = None
    zfar_m: float | None = None
    aligned_median_mm: float = 0.25
    aligned_p99_mm: float = 2.0
    noise_median_sigma: float = 0.25
    noise_p99_sigma: float = 4.0
    holes_unexplained_max: float = 0.02
    spurious_max: float = 0.01
    normal_median_deg: float = 0.01
    normal_p99_deg: float = 0.05
    flow_epe_median_px: float = 0.01
    flow_epe_p99_px: float = 0.05
    channel_wrong_max: float = 0.001
    flow_unknown_max: float = 0.001
    flow_valid_min: float = 0.999

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None and f.name in _FROM_SEQUENCE:
                continue
            ok_number = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
            if not ok_number or value < 0 or (value == 0 and f.name not in _MAY_BE_ZERO):
                need = ">= 0" if f.name in _MAY_BE_ZERO else "> 0"
                raise CamloopError(f"must be a number {need}, got {value!r}", field=f.name)
            object.__setattr__(self, f.name, float(value))
        for name in _FRACTIONS:
            if getattr(self, name) > 1:
                raise CamloopError(f"must be in (0, 1], got {getattr(self, name)}", field=name)
        if self.znear_m is not None and self.zfar_m is not None and self.zfar_m <= self.znear_m:
            raise CamloopError(f"must be > znear_m ({self.znear_m:g}), got {self.zfar_m:g}", field="zfar_m")

    @property
    def resolved(self) -> bool:
        """True when nothing is left "from the sequence" (the frame checks need every value)."""
        return all(getattr(self, name) is not None for name in _FROM_SEQUENCE)


def resolve_tolerances(tolerances: Tolerances, renderer: Mapping[str, Any] | None, distorted: bool,
                       manifest_path: Path) -> tuple[Tolerances, str]:
    """Fill in the tolerances left "from the sequence" (None).

    Parameters
    ----------
    tolerances : Tolerances
    renderer : mapping or None
        manifest.json's ``renderer`` record (``znear``, ``zfar``, ``back_faces``); None when the
        sequence was not rendered by camloop's render job.
    distorted : bool
        The sequence's camera has lens distortion.
    manifest_path : Path
        Named in the error when the record's planes are unusable.

    Returns
    -------
    tolerances : Tolerances
        Every value set.
    planes_from : str
        ``"options"``, ``"manifest.json renderer"`` or ``"defaults"`` (joined by " + " when the two
        planes came from different places).
    """
    renderer = renderer or {}
    changes: dict[str, float] = {}
    sources: list[str] = []
    from_manifest: list[str] = []
    for name, key, default in (("znear_m", "znear", DEFAULT_ZNEAR), ("zfar_m", "zfar", DEFAULT_ZFAR)):
        if getattr(tolerances, name) is not None:
            source = "options"
        elif key in renderer:
            changes[name], source = renderer[key], PLANES_FROM_MANIFEST
            from_manifest.append(name)
        else:
            changes[name], source = default, "defaults"
        if source not in sources:
            sources.append(source)
    if tolerances.position_px is None:
        changes["position_px"] = RESAMPLED_POSITION_PX if renderer and distorted else 0.0
    _check_planes(tolerances, changes, renderer)
    try:
        resolved = dataclasses.replace(tolerances, **changes)
    except CamloopError as err:
        if err.field in from_manifest:
            raise CamloopError(err.message, file=str(manifest_path), field=f"renderer.{err.field[:-2]}") from None
        raise
    return resolved, " + ".join(sources)


def _check_planes(tolerances: Tolerances, changes: dict[str, float], renderer: Mapping[str, Any]) -> None:
    """An error naming the plane given as an option when it is on the wrong side of the other one,
    which came from the sequence (manifest.json) or the defaults."""
    given = {name: getattr(tolerances, name) for name in ("znear_m", "zfar_m")}
    if (given["znear_m"] is None) == (given["zfar_m"] is None):
        return   # both options (Tolerances checked them) or both from the sequence (named below)
    znear, zfar = (given[n] if given[n] is not None else changes[n] for n in ("znear_m", "zfar_m"))
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (znear, zfar)) or zfar > znear:
        return
    if given["znear_m"] is not None:
        source = "manifest.json renderer.zfar" if "zfar" in renderer else "the renderer's default"
        raise CamloopError(f"must be < the far plane {zfar:g} m ({source}), got {znear:g}", field="znear_m")
    source = "manifest.json renderer.znear" if "znear" in renderer else "the renderer's default"
    raise CamloopError(f"must be > the near plane {znear:g} m ({source}), got {zfar:g}", field="zfar_m")


def check_memory(options: CompareOptions, frames: int, width: int, height: int,
                 available: int | None = None) -> None:
    """Refuse a comparison whose estimated memory exceeds MEMORY_SHARE of ``available`` (default: the
    memory available now), naming the option that asks for it (``points`` or ``pictures``).

    The estimate: ``points`` x POINT_BYTES, plus for each pictured frame (at most ``frames``) its
    images and its projected points (PICTURE_PIXEL_BYTES, PICTURE_POINT_BYTES).
    """
    pictures = min(options.pictures, frames) if options.write else 0
    per_picture = width * height * PICTURE_PIXEL_BYTES + options.points * PICTURE_POINT_BYTES
    parts = {"points": float(options.points) * POINT_BYTES, "pictures": float(pictures) * per_picture}
    total = sum(parts.values())
    if total < 256e6:
        return   # well below any machine's memory: do not even look
    avail = available_memory_bytes() if available is None else int(available)
    if total <= MEMORY_SHARE * avail:
        return
    name = max(parts, key=parts.get)
    what = (f"{options.points} surface points per frame" if name == "points"
            else f"{pictures} pictured {width}x{height} frames")
    raise CamloopError(f"{what} need about {total / 1e9:.3g} GB, more than the {avail / 1e9:.3g} GB of memory "
                       "available; use fewer", field=name)


def _check_count(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise CamloopError(f"must be an integer >= 0, got {value!r}", field=name)
    return int(value)


@dataclass(frozen=True)
class CompareOptions:
    """Everything ``camloop compare`` can be told (:func:`pipeline.compare.compare_sequence`).

    Attributes
    ----------
    scene : Path or None
        Scene file to compare against; None: ``scene_file`` of the sequence's manifest.json.
    out_dir : Path or None
        Where the report goes; None: ``SEQ_DIR/compare``.
    pictures : int
        Frames that get a picture (spread evenly; the worst frame is added when it fails); >= 0.
    points : int
        Surface samples projected per frame (area-weighted, seeded); >= 0.
    backend : {"auto", "embree", "trimesh"}
        Ray-casting back end.
    seed : int
        Seed of the surface sampling; >= 0.
    write : bool
        Write report.json, report.md and the pictures (False: compute only, no pictures).
    progress : bool
        tqdm progress bar on stderr (only when it is a terminal).
    tolerances : Tolerances
        The verdict's thresholds.
    """

    scene: Path | None = None
    out_dir: Path | None = None
    pictures: int = 3
    points: int = 20000
    backend: str = "auto"
    seed: int = 0
    write: bool = True
    progress: bool = False
    tolerances: Tolerances = field(default_factory=Tolerances)

    def __post_init__(self) -> None:
        for name in ("scene", "out_dir"):
            value = getattr(self, name)
            if value is not None:
                if not isinstance(value, (str, Path)):
                    raise CamloopError(f"must be a path, got {value!r}", field=name)
                if not str(value).strip():   # Path("") is the current folder
                    raise CamloopError('must name a file or folder, got ""', field=name)
                object.__setattr__(self, name, Path(value))
        for name in ("pictures", "points", "seed"):
            object.__setattr__(self, name, _check_count(getattr(self, name), name))
        if self.backend not in BACKENDS:
            raise CamloopError(f"must be one of {', '.join(BACKENDS)}, got {self.backend!r}", field="backend")
        for name in ("write", "progress"):
            if not isinstance(getattr(self, name), bool):
                raise CamloopError(f"must be True or False, got {getattr(self, name)!r}", field=name)
        if not isinstance(self.tolerances, Tolerances):
            raise CamloopError(f"must be a Tolerances, got {type(self.tolerances).__name__}", field="tolerances")
