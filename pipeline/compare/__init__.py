"""Projected vs rendered pixels: prove the camera model and the rasteriser agree on a sequence on disk.

``camloop compare SEQ_DIR`` = :func:`compare_sequence`. The package reads like the check:

    options       CompareOptions and Tolerances (the verdict's thresholds)
    raycast       analytic depth: one ray per pixel centre through the camera model (embree or trimesh)
    metrics       per-frame figures: |dz|, silhouette IoU, edge pixels, best-fit displacement,
                  projected surface points z-tested against the depth PNG, z-buffered splat
    sensor        the figures of an RGB-D sensor's measured depth (holes explained, noise models)
    frame         one frame's strict figures; sensor_check: its aligned and raw depth
    verdict       each figure against its tolerance, per frame and over the sequence
    causes        the named causes (half pixel, axis flip, ray distance, ...)
    summary       the figures over the sequence
    figures       the result types (frozen dataclasses)
    channels      the ground-truth channels against the ray cast: normals, flow, validity masks
    channel_check the channels over a sequence (checks, summary); channel_causes: their named causes
    channel_pictures  the channels' pictures (normals as RGB, flow in the Middlebury colour coding)
    stereo_check  a stereo pair: the right camera and the disparity (stereo_pictures: its picture)
    exposure_check  motion blur against the mean of sharp sub-frame renders
    rolling_check a rolling shutter row by row against ray casts at each row's pose
    check         compare_sequence: the steps above over a sequence folder
    pictures      matplotlib figures (per frame and over the sequence)
    report        CompareReport, its one serialiser (report.json), report.md and the PNGs in SEQ_DIR/compare/

Conventions are docs/CONVENTIONS.md's: OpenCV camera axes, integer pixel centres, depth = z along the
optical axis in metres (PNG raw = round(z * depth_scale)).
"""
from __future__ import annotations

from pipeline.compare.check import compare_sequence
from pipeline.compare.frame import FrameContext, FramePicture, compare_frame
from pipeline.compare.metrics import (
    ShiftEstimate,
    combine_shift_estimates,
    depth_statistics,
    edge_pixels,
    estimate_image_shift,
    points_check,
    sample_depth_bilinear,
    silhouette_statistics,
    splat_depth,
)
from pipeline.compare.options import CompareOptions, Tolerances
from pipeline.compare.raycast import BACKENDS, DepthCaster, available_backends
from pipeline.compare.report import CompareReport

__all__ = [
    "BACKENDS",
    "CompareOptions",
    "CompareReport",
    "DepthCaster",
    "FrameContext",
    "FramePicture",
    "ShiftEstimate",
    "Tolerances",
    "available_backends",
    "combine_shift_estimates",
    "compare_frame",
    "compare_sequence",
    "depth_statistics",
    "edge_pixels",
    "estimate_image_shift",
    "points_check",
    "sample_depth_bilinear",
    "silhouette_statistics",
    "splat_depth",
]
