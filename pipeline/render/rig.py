"""The RGB-D sensor: a depth camera beside the colour camera, depth-to-colour alignment, hole filling.

A real RGB-D camera measures depth with its own camera (its own intrinsics, resolution, distortion)
a few centimetres from the colour camera, adds noise and holes, and its driver "aligns depth to
colour": every depth pixel is moved to where the colour camera sees the same surface point. This
module does the same with rendered images, so the result can be compared with the exact depth of
the colour camera (kept as ground truth).

Frames (CONVENTIONS.md): ``T_color_depth`` maps depth-camera points into the colour camera frame
(``p_color = T_color_depth p_depth``); with the colour camera at ``T_world_cam`` (the trajectory),
the depth camera is at ``T_world_depth = T_world_cam @ T_color_depth``. Depth is z along each
camera's own optical axis in metres, 0 = no surface.

Alignment (:func:`align_depth_to_color`), the textbook's "RGB alignment of depth":

1. back-project every depth pixel with the depth intrinsics, ``P_d = z unproject(u, v)``
   (distortion undone);
2. ``P_c = T_color_depth P_d``;
3. project with the colour intrinsics (distortion applied) and splat (below);
4. z-buffer: where several depth pixels reach one colour pixel, the nearest surface wins
   (``np.minimum.at``; among the candidates within 2 % of the nearest z -- one surface -- the best
   ranked);
5. colour pixels that no depth pixel reaches stay 0: disocclusions (surfaces the colour camera
   sees and the depth camera does not) are not smeared over.

The splat. ``subpixel=False``: each point goes to its nearest colour pixel with its own z. That is
off by the slope over up to half a pixel (2 mm at 2 m on a surface at 45 degrees for f = 525, so
only ~60 % of the pixels agree within 1 mm). ``subpixel=True`` (default), surfel splatting: each
depth pixel is a small planar patch with the normal of its own face
(:func:`pipeline.render.noise.normals_from_depth` with ``strict=True``); it is offered to the 4
colour pixels around its projection, and a colour pixel takes it when the pixel's ray
``r = (x, y, 1)`` meets the patch's plane, at ``z = (n . P_c) / (n . r)``, inside that depth pixel
(re-projected, within half a pixel + 0.05 of its centre); the rank is that distance, so each colour
pixel gets the depth pixel that actually covers its ray. Exact on planes, and it closes most of the
cracks a 1-pixel splat leaves. Depth pixels without a single-face normal (on a crease, a 1-2 pixel
feature) or that no neighbour takes (grazing beyond 80 degrees) fall back to the plain
nearest-pixel splat, ranked last.

Holes remain where the depth camera has clearly fewer pixels than the colour camera on a surface
(lower resolution, or a surface seen more obliquely): that is what :func:`fill_holes`, a separate,
named and optional step, is for. Around silhouettes a surface's edge can move by up to half a
pixel either way (the depth pixel on the silhouette covers both sides).

:class:`SensorRenderer` puts it together for the render job: colour (and the ground-truth depth)
from the colour camera, depth from the depth camera, lens distortion by resampling
(:mod:`pipeline.render.lens`), noise (:mod:`pipeline.render.noise`), alignment, hole filling.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.geometry.camera import Intrinsics, project_points_cam
from pipeline.geometry.conventions import pixel_rays
from pipeline.geometry.rig import DepthRig
from pipeline.geometry.transforms import check_rigid_transform, invert_transform
from pipeline.render.lens import LensResampler
from pipeline.render.noise import apply_noise, normals_from_depth
from pipeline.scene import DepthSensorSpec, Scene

__all__ = [
    "SensorFrame",
    "SensorRenderer",
    "align_depth_to_color",
    "fill_holes",
    "occlusion_mask",
    "alignment_picture",
    "save_alignment_picture",
    "HOLE_FILLING_MODES",
]

HOLE_FILLING_MODES = ("farthest", "nearest")
_SURFEL_MAX_ANGLE = math.radians(80.0)     # beyond it the surfel's plane is too oblique to trust
_FOOTPRINT_SLACK = 0.05                    # a surfel covers its depth pixel, +-0.5 px, and this slack
_SURFACE_TOL = 0.02                        # samples within 2 % of the nearest z belong to its surface


def _check_intrinsics(intr: Any, name: str) -> Intrinsics:
    if not isinstance(intr, Intrinsics):
        raise ValueError(f"{name}: must be an Intrinsics, got {type(intr).__name__}")
    return intr


def _check_depth(depth: Any, intr: Intrinsics, name: str) -> np.ndarray:
    arr = np.asarray(depth)
    if arr.shape != (intr.height, intr.width) or not np.issubdtype(arr.dtype, np.floating):
        raise ValueError(f"{name}: must be a ({intr.height}, {intr.width}) float array of z in metres, "
                         f"got shape {arr.shape} dtype {arr.dtype}")
    return arr


# ----------------------------------------------------------------------------- alignment

def _pixel_uv(flat_index: np.ndarray, width: int) -> np.ndarray:
    return np.stack([flat_index % width, flat_index // width], axis=1).astype(np.float64)


def align_depth_to_color(depth: Any, depth_intrinsics: Intrinsics, color_intrinsics: Intrinsics,
                         T_color_depth: Any, *, subpixel: bool = True) -> np.ndarray:
    """Register a depth image into the colour camera (the module docstring's steps 1-5).

    Parameters
    ----------
    depth : (H_d, W_d) float
        z in metres along the depth camera's axis, 0 = no surface.
    depth_intrinsics, color_intrinsics : Intrinsics
        Distortion of either camera is honoured (undone on back-projection, applied on projection).
    T_color_depth : (4, 4) float64
        Rigid; ``p_color = T_color_depth p_depth``.
    subpixel : bool
        Surfel splatting (exact on planes, the module docstring); False = each depth pixel's point
        to its nearest colour pixel with its own z.

    Returns
    -------
    depth_color : (H_c, W_c) float32
        z along the colour camera's axis at each colour pixel; 0 where no depth pixel reaches it
        (disocclusions, splat holes, no surface).
    """
    d_intr = _check_intrinsics(depth_intrinsics, "depth_intrinsics")
    c_intr = _check_intrinsics(color_intrinsics, "color_intrinsics")
    z = _check_depth(depth, d_intr, "depth").astype(np.float64)
    T = check_rigid_transform(T_color_depth, "T_color_depth")
    if T.shape != (4, 4):
        raise ValueError(f"T_color_depth: must have shape (4, 4), got shape {T.shape}")
    R, t = T[:3, :3], T[:3, 3]
    wc, hc = c_intr.width, c_intr.height

    # 1-3: back-project, move into the colour frame, project.
    z_flat = z.reshape(-1)
    valid = np.flatnonzero(np.isfinite(z_flat) & (z_flat > 0))
    P_c = (pixel_rays(d_intr)[valid] * z_flat[valid, None]) @ R.T + t
    finite = np.isfinite(P_c).all(axis=1)
    uv, z_c = project_points_cam(np.where(finite[:, None], P_c, 0.0), c_intr)
    ok = finite & (z_c > 0) & np.isfinite(uv).all(axis=1)
    valid, P_c, uv, z_c = valid[ok], P_c[ok], uv[ok], z_c[ok]

    cand_lin, cand_z, cand_rank = [], [], []

    def add_nearest(rows: np.ndarray, rank_offset: float) -> None:
        """Candidates at each point's nearest colour pixel with the point's own z."""
        col, row = np.rint(uv[rows, 0]), np.rint(uv[rows, 1])
        inside = (col >= 0) & (col < wc) & (row >= 0) & (row < hc)
        rows, col, row = rows[inside], col[inside], row[inside]
        cand_lin.append((row * wc + col).astype(np.int64))
        cand_z.append(z_c[rows])
        cand_rank.append(rank_offset + np.hypot(uv[rows, 0] - col, uv[rows, 1] - row))

    if not subpixel:
        add_nearest(np.arange(valid.size), 0.0)
    else:
        # Surfels: a depth pixel's plane (normal from one face), offered to the 4 colour pixels
        # around its projection; a colour pixel takes it when its ray meets the plane inside that
        # depth pixel (Chebyshev offset <= 0.5 px + slack); rank = the offset.
        n_c = normals_from_depth(z, d_intr, strict=True).reshape(-1, 3)[valid] @ R.T
        has_normal = np.flatnonzero(np.isfinite(n_c).all(axis=1))
        src = _pixel_uv(valid[has_normal], d_intr.width)
        base = np.floor(uv[has_normal])
        passed = np.zeros(has_normal.size, dtype=bool)
        rays_c = pixel_rays(c_intr)
        n_dot_p = np.einsum("ij,ij->i", n_c[has_normal], P_c[has_normal])
        for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)):
            col, row = base[:, 0] + dx, base[:, 1] + dy
            inside = (col >= 0) & (col < wc) & (row >= 0) & (row < hc)
            lin = np.where(inside, row * wc + col, 0).astype(np.int64)
            ray = rays_c[lin]
            with np.errstate(invalid="ignore", divide="ignore"):
                n_dot_r = np.einsum("ij,ij->i", n_c[has_normal], ray)
                z_plane = n_dot_p / n_dot_r
                facing = np.abs(n_dot_r) >= math.cos(_SURFEL_MAX_ANGLE) * np.linalg.norm(ray, axis=1)
            good = inside & facing & np.isfinite(z_plane) & (z_plane > 0)
            # back into the depth frame (rows not taken are zeroed: past a lens fold their ray is NaN)
            X_d = (np.where(good[:, None], ray * z_plane[:, None], 0.0) - t) @ R
            uv_back, _ = project_points_cam(X_d, d_intr)
            with np.errstate(invalid="ignore"):
                offset = np.abs(uv_back - src).max(axis=1)
                good &= offset <= 0.5 + _FOOTPRINT_SLACK
            passed |= good
            cand_lin.append(lin[good])
            cand_z.append(z_plane[good])
            cand_rank.append(offset[good])
        # Points without a single-face normal, or whose plane no neighbour's ray meets in its pixel
        # (grazing): the plain splat, ranked after every surfel.
        fallback = np.ones(valid.size, dtype=bool)
        fallback[has_normal[passed]] = False
        add_nearest(np.flatnonzero(fallback), 1.0)

    lin = np.concatenate(cand_lin) if cand_lin else np.zeros(0, np.int64)
    zs = np.concatenate(cand_z) if cand_z else np.zeros(0)
    rank = np.concatenate(cand_rank) if cand_rank else np.zeros(0)
    out = np.zeros(wc * hc)
    if lin.size:
        # 4. z-buffer: the nearest surface wins; among that surface's candidates (within
        # _SURFACE_TOL of the nearest) the best ranked, ties to the nearer (three np.minimum.at).
        zmin = np.full(out.size, np.inf)
        np.minimum.at(zmin, lin, zs)
        near = zs <= zmin[lin] * (1.0 + _SURFACE_TOL)
        best = np.full(out.size, np.inf)
        np.minimum.at(best, lin[near], rank[near])
        win = near & (rank == best[lin])
        zbuf = np.full(out.size, np.inf)
        np.minimum.at(zbuf, lin[win], zs[win])
        hit = np.isfinite(zbuf)
        out[hit] = zbuf[hit]
    # 5. pixels no candidate reached stay 0.
    return out.reshape(hc, wc).astype(np.float32)


def fill_holes(depth: Any, mode: str = "farthest", size: int = 3, iterations: int = 1) -> np.ndarray:
    """Fill empty pixels (0) from their ``size x size`` neighbourhood; a separate, optional step.

    Like librealsense's hole-filling filter ("farest_from_around" / "nearest_from_around"), over a
    window: ``farthest`` takes the largest valid depth of the window -- the background, which is
    what a disocclusion beside a foreground edge really shows -- and ``nearest`` the smallest.
    Pixels with depth are never changed; a pixel with no valid neighbour stays 0. ``iterations``
    repeats the step (each grows the filled region by ``size // 2`` pixels).

    Parameters
    ----------
    depth : (H, W) float, 0 = empty
    mode : {"farthest", "nearest"}
    size : odd int in [3, 15]
    iterations : int in [1, 10]

    Returns
    -------
    depth_filled : (H, W) float32
    """
    import cv2

    z = np.asarray(depth)
    if z.ndim != 2 or not np.issubdtype(z.dtype, np.floating):
        raise ValueError(f"depth: must be an (H, W) float array, got shape {z.shape} dtype {z.dtype}")
    if mode not in HOLE_FILLING_MODES:
        raise ValueError(f"mode: must be one of {', '.join(HOLE_FILLING_MODES)}, got {mode!r}")
    if isinstance(size, bool) or not isinstance(size, int) or size < 3 or size > 15 or size % 2 == 0:
        raise ValueError(f"size: must be an odd integer in [3, 15], got {size!r}")
    if isinstance(iterations, bool) or not isinstance(iterations, int) or not 1 <= iterations <= 10:
        raise ValueError(f"iterations: must be an integer in [1, 10], got {iterations!r}")
    out = np.where(np.isfinite(z) & (z > 0), z, 0).astype(np.float32)
    kernel = np.ones((size, size), np.uint8)
    for _ in range(iterations):
        hole = out <= 0
        if not hole.any():
            break
        if mode == "farthest":
            candidate = cv2.dilate(out, kernel)                   # max over the window; 0s lose
        else:
            # cv2.erode pads with +FLT_MAX: anything that large is "no neighbour".
            candidate = cv2.erode(np.where(hole, np.finfo(np.float32).max, out).astype(np.float32), kernel)
            candidate[candidate >= np.finfo(np.float32).max] = 0.0
        out = np.where(hole & (candidate > 0), candidate, out).astype(np.float32)
    return out


def occlusion_mask(depth_color: Any, color_intrinsics: Intrinsics, depth_sensor_depth: Any,
                   depth_intrinsics: Intrinsics, T_color_depth: Any, tol_m: float = 0.01) -> np.ndarray:
    """Colour pixels whose surface the depth camera cannot see (the disocclusions of alignment).

    Each colour pixel's surface point (from the colour camera's depth) is moved into the depth
    camera and projected; it is occluded when the depth camera sees something nearer than
    ``z - tol_m`` at that pixel, or falls outside its image or behind it.

    Returns
    -------
    occluded : (H_c, W_c) bool
        False where the colour camera sees no surface.
    """
    c_intr = _check_intrinsics(color_intrinsics, "color_intrinsics")
    d_intr = _check_intrinsics(depth_intrinsics, "depth_intrinsics")
    zc = _check_depth(depth_color, c_intr, "depth_color").astype(np.float64).reshape(-1)
    zd = _check_depth(depth_sensor_depth, d_intr, "depth_sensor_depth").astype(np.float64)
    T_depth_color = invert_transform(check_rigid_transform(T_color_depth, "T_color_depth"))
    seen = np.flatnonzero(zc > 0)
    P_d = (pixel_rays(c_intr)[seen] * zc[seen, None]) @ T_depth_color[:3, :3].T + T_depth_color[:3, 3]
    uv, z_d = project_points_cam(P_d, d_intr)
    col, row = np.rint(uv[:, 0]), np.rint(uv[:, 1])
    inside = np.isfinite(uv).all(axis=1) & (col >= 0) & (col < d_intr.width) & (row >= 0) & (row < d_intr.height)
    hit = np.zeros(seen.size)
    hit[inside] = zd[row[inside].astype(np.int64), col[inside].astype(np.int64)]
    occluded = ~inside | (hit <= 0) | (hit < z_d - tol_m)
    out = np.zeros(zc.size, dtype=bool)
    out[seen] = occluded
    return out.reshape(c_intr.height, c_intr.width)


# ----------------------------------------------------------------------------- picture

_AGREE, _DISAGREE, _ONLY_REF, _ONLY_ALIGNED = (150, 150, 150), (230, 30, 30), (40, 90, 230), (240, 200, 20)


def alignment_picture(aligned: Any, reference: Any, tol_m: float = 0.001, occluded: Any = None) -> np.ndarray:
    """A picture of where aligned depth and a reference (e.g. the colour camera's own depth) agree.

    Colours: grey -- both see a surface and agree within ``tol_m``; red -- both see and disagree;
    blue -- only the reference sees a surface (a hole: disocclusion or splat hole); yellow -- only
    the aligned depth; black -- neither. With ``occluded`` (:func:`occlusion_mask`), blue pixels the
    depth camera could not see are drawn darker (explained disocclusions) than the others.

    Returns
    -------
    picture : (H, W, 3) uint8 RGB
    """
    a = np.asarray(aligned, dtype=np.float64)
    r = np.asarray(reference, dtype=np.float64)
    if a.shape != r.shape or a.ndim != 2:
        raise ValueError(f"aligned, reference: must be (H, W) of one shape, got {a.shape} and {r.shape}")
    va, vr = a > 0, r > 0
    both = va & vr
    pic = np.zeros(a.shape + (3,), dtype=np.uint8)
    agree = both & (np.abs(a - r) <= tol_m)
    pic[agree] = _AGREE
    pic[both & ~agree] = _DISAGREE
    pic[vr & ~va] = _ONLY_REF
    if occluded is not None:
        pic[vr & ~va & np.asarray(occluded, dtype=bool)] = (20, 45, 115)
    pic[va & ~vr] = _ONLY_ALIGNED
    return pic


def save_alignment_picture(path: str | Path, aligned: Any, reference: Any, tol_m: float = 0.001,
                           occluded: Any = None) -> Path:
    """Write :func:`alignment_picture` as a PNG (returns the path)."""
    import cv2

    pic = alignment_picture(aligned, reference, tol_m, occluded)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(pic, cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover - OpenCV fails only on unsupported input
        raise ValueError("picture: OpenCV could not encode the PNG")
    path = Path(path)
    path.write_bytes(buf.tobytes())
    return path


# ----------------------------------------------------------------------------- the sensor

@dataclass
class SensorFrame:
    """One frame of the RGB-D sensor.

    Attributes
    ----------
    color : (H, W, 3) uint8
        The colour camera's image (distorted when its intrinsics have distortion).
    depth : (H, W) float32
        Registered to ``color`` (what a sequence's depth/ holds): the depth sensor's measurement
        aligned to colour when the rig has a depth sensor, else the colour camera's depth, noisy
        when noise is on.
    depth_gt : (H, W) float32
        The exact depth of the colour camera (ground truth, registered to ``color``).
    depth_raw : (H_d, W_d) float32 or None
        The depth sensor's own image (its intrinsics and pose, noisy); None without a depth sensor.
    """

    color: np.ndarray
    depth: np.ndarray
    depth_gt: np.ndarray
    depth_raw: np.ndarray | None = None


class SensorRenderer:
    """Render RGB-D frames as the scene's sensor sees them (distortion, depth camera, noise, alignment).

    Parameters
    ----------
    scene : Scene
        Its ``depth_rig`` and ``depth_sensor`` (or None: depth from the colour camera) and ``noise``.
    color_intrinsics : Intrinsics, optional
        The colour camera (default ``scene.camera``).
    seed : int
        Noise seed when the scene's ``noise.seed`` is not set.

    Each camera with distortion is rendered through a :class:`pipeline.render.lens.LensResampler`; one
    :class:`pipeline.render.Renderer` (one GL context) per camera.
    """

    def __init__(self, scene: Scene, color_intrinsics: Intrinsics | None = None, *, seed: int = 0):
        from pipeline.render.renderer import Renderer

        if not isinstance(scene, Scene):
            raise ValueError(f"scene: must be a Scene, got {type(scene).__name__}")
        self.scene = scene
        self.color_intrinsics = scene.camera if color_intrinsics is None else _check_intrinsics(color_intrinsics, "color_intrinsics")
        self.rig = scene.depth_rig.with_color(self.color_intrinsics) if scene.depth_rig else DepthRig(
            self.color_intrinsics, self.color_intrinsics, np.eye(4))
        self.sensor: DepthSensorSpec | None = scene.depth_sensor
        self.noise = scene.noise if scene.noise.enabled else None
        seed_ = self.noise.seed if self.noise else None
        self.seed = int(seed if seed_ is None else seed_)
        self._color_lens = _lens_for(self.color_intrinsics)
        self._renderers = []
        self._color_r = Renderer(scene, self._color_lens.render if self._color_lens else self.color_intrinsics)
        self._renderers.append(self._color_r)
        self._depth_lens = None
        self._depth_r = None
        self._depth_needs_color = bool(self.noise and self.noise.dark)
        if self.sensor is not None:
            self._depth_lens = _lens_for(self.rig.depth)
            self._depth_r = Renderer(scene, self._depth_lens.render if self._depth_lens else self.rig.depth)
            self._renderers.append(self._depth_r)

    @property
    def writes_extra_depth(self) -> bool:
        """True when frames carry depth that differs from depth/ (a depth sensor or noise)."""
        return self.sensor is not None or self.noise is not None

    def render(self, T_world_cam: Any, frame: int) -> SensorFrame:
        """Frame ``frame`` (selects the noise streams) with the colour camera at ``T_world_cam``."""
        T = check_rigid_transform(T_world_cam, "T_world_cam")
        result = self._color_r.render(T)
        color, depth_gt = result.color, result.depth
        if self._color_lens is not None:
            color, depth_gt = self._color_lens.color(color), self._color_lens.depth(depth_gt)
        if self.sensor is None:
            clean, sensor_color, intr = depth_gt, color, self.color_intrinsics
        else:
            T_world_depth = T @ self.rig.T_color_depth
            if self._depth_needs_color:
                d = self._depth_r.render(T_world_depth)
                clean, sensor_color = d.depth, d.color
            else:
                clean, sensor_color = self._depth_r.render_depth(T_world_depth), None
            if self._depth_lens is not None:
                clean = self._depth_lens.depth(clean)
                sensor_color = None if sensor_color is None else self._depth_lens.color(sensor_color)
            intr = self.rig.depth
        raw = clean if self.noise is None else apply_noise(clean, self.noise, intr, seed=self.seed, frame=frame,
                                                            color=sensor_color)
        raw = np.asarray(raw, dtype=np.float32)
        if self.sensor is None:
            return SensorFrame(color=color, depth=raw, depth_gt=np.asarray(depth_gt, dtype=np.float32))
        aligned = align_depth_to_color(raw, self.rig.depth, self.rig.color, self.rig.T_color_depth)
        if (hf := self.sensor.hole_filling) is not None:
            aligned = fill_holes(aligned, hf.mode, hf.size, hf.iterations)
        return SensorFrame(color=color, depth=aligned, depth_gt=np.asarray(depth_gt, dtype=np.float32),
                           depth_raw=raw)

    def close(self) -> None:
        """Release the GL contexts (idempotent)."""
        for r in self._renderers:
            r.close()

    def __enter__(self) -> SensorRenderer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _lens_for(intr: Intrinsics) -> LensResampler | None:
    return LensResampler.for_camera(intr) if intr.distortion is not None else None
