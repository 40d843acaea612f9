"""The aligned (depth/) and raw (depth_raw/) checks of an RGB-D sensor sequence, frame by frame.

The figures and their models are :mod:`pipeline.compare.sensor`'s; :class:`SensorCheck` holds what every
frame needs (the rig, the depth camera's caster, the noise models) and turns a frame's images into
checked figures.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import trimesh

from pipeline.compare.figures import CheckedFigures, SensorSettings
from pipeline.compare.frame import FrameContext, back_facing, compare_frame
from pipeline.compare.metrics import ShiftEstimate, depth_budget, depth_gradient_norm
from pipeline.compare.options import RESAMPLED_POSITION_PX
from pipeline.compare.raycast import DepthCaster
from pipeline.compare.sensor import (
    depth_camera_sees,
    dilate,
    discontinuities,
    dropout_mask,
    lateral_band_radius,
    measured_depth_statistics,
    noise_sigma,
    plain_splat_cracks,
    surfel_normals_unreliable,
)
from pipeline.compare.verdict import checked, frame_checks, sensor_frame_checks
from pipeline.formats.sequence import Sequence

__all__ = ["SensorCheck", "angle_to_normal"]


def angle_to_normal(normals: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """(N,) float64 angle (radians, in [0, pi/2]) between (N, 3) lines and (N, 3) normals, any lengths."""
    cos = np.abs(np.einsum("ij,ij->i", normals, directions)) / (np.linalg.norm(normals, axis=1)
                                                                 * np.linalg.norm(directions, axis=1))
    return np.arccos(np.clip(cos, 0.0, 1.0))


class SensorCheck:
    """What the aligned and raw checks of a sensor sequence need (casters, rig, noise models).

    Parameters
    ----------
    seq : Sequence
        A sensor sequence (``depth_gt/`` present): a depth rig, noise, or both.
    mesh : trimesh.Trimesh
        The scene.
    ctx : FrameContext
        The colour camera's (its caster, surface samples, resolved tolerances, depth scale).
    """

    def __init__(self, seq: Sequence, mesh: trimesh.Trimesh, ctx: FrameContext):
        camera = seq.camera or {}
        self.ctx = ctx
        self.noise = camera.get("noise") if camera else None
        self.models = (self.noise or {}).get("models") or None
        self.noisy = bool(self.models)
        rig = seq.depth_rig
        self.has_sensor = rig is not None
        # Noise only: the colour camera is the depth camera.
        self.T_color_depth = rig.T_color_depth if rig is not None else np.eye(4)
        depth_intr = rig.depth if rig is not None else seq.intrinsics
        self.depth_caster = DepthCaster(mesh, rig.depth, ctx.caster.backend) if rig is not None else None
        self.has_raw = rig is not None and bool(seq.depth_raw_paths)
        self.hole_filling = bool((camera.get("depth_sensor") or {}).get("hole_filling"))
        # Culling reaches the depth camera too: its back-face pixels are left out like the colour camera's.
        self.culled = ctx.ignore_back_faces
        # Colour pixels per depth pixel: the width of a depth pixel's footprint in the colour image.
        self.radius = max(1, int(math.ceil(seq.intrinsics.fx / depth_intr.fx - 1e-9)))
        self.depth_fx = depth_intr.fx
        tol = ctx.tolerances
        self.raw_tol = replace(tol, position_px=max(
            tol.position_px, RESAMPLED_POSITION_PX if depth_intr.distortion is not None else 0.0))
        self.raw_ctx = (FrameContext(self.depth_caster, ctx.points_world, self.raw_tol, ctx.depth_scale,
                                     ignore_back_faces=self.culled, culled_sides=ctx.culled_sides)
                        if self.depth_caster is not None else None)

    def settings(self) -> SensorSettings:
        return SensorSettings(depth_sensor=self.has_sensor, raw_checked=self.has_raw, noise=self.noisy,
                              noise_models=tuple(sorted(self.models or {})), hole_filling=self.hole_filling,
                              band_px=self.radius, raw_position_px=self.raw_tol.position_px)

    # ------------------------------------------------------------------------------------------ aligned
    def aligned(self, T_world_cam: Any, analytic: tuple[np.ndarray, np.ndarray],
                z_aligned: np.ndarray) -> CheckedFigures:
        """Figures of depth/ (the sensor depth aligned to colour) against the colour camera's ray cast.

        ``analytic`` is the colour camera's ``cast_with_faces(T_world_cam)``: (H, W) z and faces.
        """
        T = np.asarray(T_world_cam, dtype=np.float64)
        z_a, face_a = analytic
        sees, z_depth, theta = self._seen_by_depth_camera(T, z_a, face_a)
        disc = discontinuities(z_a)
        band = dilate((z_a > 0) & ~sees, self.radius) | dilate(disc, self.radius)
        if self.culled:
            band |= back_facing(self.ctx.caster, T, face_a, self.ctx.culled_sides)
        sigma = noise_sigma(z_depth, self.models, theta, self.depth_fx) if self.noisy else None
        dropout_ok, lateral = dropout_mask(self.models, z_depth, theta, disc, sigma)
        if lateral:
            band |= dilate(disc, self.radius + lateral)
        cracks = None
        if self.noisy and self.depth_caster is not None:
            cracks = self._splat_cracks(T) & surfel_normals_unreliable(z_depth, sigma, self.depth_fx)
        tol = self.ctx.tolerances
        budget = depth_budget(z_a, self.ctx.depth_scale, tol.znear_m, tol.zfar_m, tol.position_px)
        slope = 0.5 * self.radius * depth_gradient_norm(z_a)
        stats = measured_depth_statistics(z_aligned, z_a, budget + slope, sees=sees, band=band,
                                          dropout_ok=dropout_ok, sigma=sigma, cracks=cracks)
        return checked(stats, sensor_frame_checks(stats, tol, self.noisy))

    def _seen_by_depth_camera(self, T_world_cam: np.ndarray, z_a: np.ndarray,
                              face_a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per colour pixel (H, W): the depth camera sees its analytic point (bool), the point's z at the
        depth camera, and the viewing angle there (radians, NaN without a surface)."""
        caster = self.ctx.caster
        flat = z_a.reshape(-1)
        hit = np.flatnonzero(flat > 0)
        points_color = caster.dirs_cam[hit] * flat[hit, None]
        sees = np.zeros(flat.size, dtype=bool)
        z_depth = np.zeros(flat.size)
        theta = np.full(flat.size, np.nan)
        if self.depth_caster is not None:
            s, zd, _ = depth_camera_sees(points_color, T_world_cam, self.T_color_depth, self.depth_caster)
            sees[hit], z_depth[hit] = s, zd
        else:
            sees[hit], z_depth[hit] = True, flat[hit]
        if hit.size:
            # Viewing angle at the depth camera (noise models): triangle normal vs the ray to the point.
            points_world = points_color @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
            rays = points_world - (T_world_cam @ self.T_color_depth)[:3, 3]
            theta[hit] = angle_to_normal(caster.face_normals[face_a.reshape(-1)[hit]], rays)
        shape = z_a.shape
        return sees.reshape(shape), z_depth.reshape(shape), theta.reshape(shape)

    def _splat_cracks(self, T_world_cam: np.ndarray) -> np.ndarray:
        """(H, W) bool: colour pixels the nearest-pixel splat of the depth image may leave empty.

        Noisy depth loses the surfels' single-face normals: those pixels are splatted to their
        nearest colour pixel, whose cracks are explained (noise interval from the same models).
        """
        dc = self.depth_caster
        z_d, _ = dc.cast_with_faces(T_world_cam @ self.T_color_depth)
        return plain_splat_cracks(z_d, dc.dirs_cam, self.ctx.caster.intrinsics, self.T_color_depth,
                                  noise_sigma(z_d, self.models, None, self.depth_fx))

    # ------------------------------------------------------------------------------------------ raw
    def raw(self, T_world_cam: Any, z_raw: np.ndarray) -> tuple[CheckedFigures, ShiftEstimate | None]:
        """Figures of depth_raw/ against the depth camera's own ray cast: strict when noiseless (then
        with the displacement estimate, for pooling), statistical with noise (None)."""
        tol = self.raw_tol
        T_wd = np.asarray(T_world_cam, dtype=np.float64) @ self.T_color_depth
        dc = self.depth_caster
        z_a, face = dc.cast_with_faces(T_wd)
        if not self.noisy:
            result = compare_frame(self.raw_ctx, T_wd, z_raw, analytic=(z_a, face))
            return checked(result.figures, frame_checks(result.figures, tol)), result.shift
        flat = z_a.reshape(-1)
        theta = np.full(flat.size, np.nan)
        hit = np.flatnonzero(flat > 0)
        if hit.size:
            d_world = dc.dirs_cam[hit] @ T_wd[:3, :3].T
            theta[hit] = angle_to_normal(dc.face_normals[face.reshape(-1)[hit]], d_world)
        theta = theta.reshape(z_a.shape)
        disc = discontinuities(z_a)
        band = dilate(disc, 1)
        if self.culled:
            band |= back_facing(dc, T_wd, face, self.ctx.culled_sides)
        sigma = noise_sigma(z_a, self.models, theta, dc.intrinsics.fx)
        dropout_ok, lateral = dropout_mask(self.models, z_a, theta, disc, sigma)
        if lateral:
            # The raw image is the one the lateral model jittered: its band is known exactly.
            lateral = max(lateral, lateral_band_radius(z_a, dc.intrinsics, self.models["lateral"]))
            band |= dilate(disc, 1 + lateral)
        budget = depth_budget(z_a, self.ctx.depth_scale, tol.znear_m, tol.zfar_m, tol.position_px)
        stats = measured_depth_statistics(z_raw, z_a, budget, sees=z_a > 0, band=band, dropout_ok=dropout_ok,
                                          sigma=sigma)
        return checked(stats, sensor_frame_checks(stats, tol, True)), None
