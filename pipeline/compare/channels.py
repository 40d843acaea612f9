"""The ground-truth channels against the ray cast: normals, optical flow and its validity masks.

The oracle is the ray cast of :class:`~pipeline.compare.raycast.DepthCaster` (embree or trimesh picks
the triangle, float64 gives the point), independent of the renderer's face-ID pass:

normals
    the hit triangle's unit normal in the camera frame, turned toward the camera (``n . d < 0``,
    d the pixel's ray); shading normals interpolate the scene's corner normals
    (:class:`pipeline.render.faces.SceneTriangles`, the renderer's input data) with the barycentric
    coordinates of the hit point and turn to that side. Figure: the angle to the file's normal;
    error budget: the 16-bit encoding (each component within 0.5 / 32767.5, so 3e-5 rad).
flow
    the hit point projected into the other frame through the camera model (pose, intrinsics,
    distortion), minus the pixel centre; known where the point is in front of the other camera and
    inside its lens's one-to-one radius. Figure: the end-point error; budget: float32 storage.
validity
    the point is visible from the other camera: inside the image, and the ray from that camera to
    the point meets nothing nearer than ``z (1 - occlusion_tolerance)`` (camera.json's margin).

Pixels whose centre lies within ``edge_eps_px`` of a triangle edge (a jittered ray meets another
triangle; ``position_px`` for a resampled, distorted render, as for depth) are edge pixels, counted
and left out, as is the depth check's edge band; for the masks,
so are points whose projection lies closer to an occlusion boundary of the other frame than to the
nearest pixel centre: there the depth test of the masks' rule (against the surface seen at the
nearest pixel centre), done with ray-cast data, decides otherwise than exact visibility.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.compare.figures import CheckValue
from pipeline.compare.options import Tolerances
from pipeline.compare.raycast import DepthCaster
from pipeline.formats.channels import FLOW_UNKNOWN
from pipeline.geometry.camera import project_points_cam
from pipeline.geometry.distortion import distortion_fold_radius

__all__ = ["NormalFigures", "FlowFigures", "NormalArrays", "FlowArrays", "normal_oracle", "normal_figures",
           "FlowOracle", "flow_oracle", "flow_figures", "normal_checks", "flow_checks", "NORMAL_BUDGET_RAD",
           "WRONG_NORMAL_DEG", "WRONG_FLOW_PX", "angle_between", "rows_times"]

NORMAL_BUDGET_RAD = 3e-5
"""Largest angle between a unit normal and its 16-bit encoding: sqrt(3) * 0.5 / 32767.5 = 2.6e-5 rad."""
WRONG_NORMAL_DEG = 0.1
"""A normal this far (degrees) beyond the budget is wrong (``wrong_fraction``)."""
WRONG_FLOW_PX = 0.1
"""A flow vector this far (pixels) beyond the budget is wrong (``wrong_fraction``)."""
_FLOW_FLOOR_PX = 1e-6


# --------------------------------------------------------------------------------------------- figures

@dataclass(frozen=True)
class NormalFigures:
    """A normal image against the ray cast's normals (angles in degrees).

    ``pixels`` compared (both see a surface, no edge); ``median_deg``, ``p99_deg``, ``max_deg`` of the
    angle, ``excess_*`` of its excess over the encoding budget; ``edge_pixels`` left out; ``only_file``
    / ``only_raycast`` pixels with a normal in one of them only (not on an edge); ``iou`` of the two
    surface masks (edges left out); ``wrong_fraction`` of the compared pixels more than
    :data:`WRONG_NORMAL_DEG` beyond the budget (a mistake on a few surfaces, that p99 would not see).
    """

    pixels: int
    median_deg: float | None
    p99_deg: float | None
    max_deg: float | None
    excess_median_deg: float | None
    excess_p99_deg: float | None
    edge_pixels: int
    only_file: int
    only_raycast: int
    iou: float
    wrong_fraction: float | None


@dataclass(frozen=True)
class FlowFigures:
    """A flow file and its validity mask against the ray cast (pixels).

    ``pixels`` with a known flow in both (no edge); ``epe_*`` of the end-point error and ``excess_*``
    of its excess over float32 storage; ``edge_pixels`` left out; ``unknown_mismatch`` pixels known in
    one only; ``mask_pixels`` compared for validity (boundary band of the other frame left out:
    ``boundary_pixels``), ``mask_agreement`` the fraction that agree, ``mask_mismatch`` those that do
    not; ``valid_fraction`` of the file's known pixels marked valid; ``wrong_fraction`` of the compared
    pixels more than :data:`WRONG_FLOW_PX` beyond the budget.
    """

    pixels: int
    epe_median_px: float | None
    epe_p99_px: float | None
    epe_max_px: float | None
    excess_median_px: float | None
    excess_p99_px: float | None
    edge_pixels: int
    unknown_mismatch: int
    unknown_mismatch_fraction: float | None
    mask_pixels: int
    boundary_pixels: int
    mask_agreement: float | None
    mask_mismatch: int
    valid_fraction: float | None
    wrong_fraction: float | None


@dataclass(frozen=True)
class NormalArrays:
    """A pictured frame's normals: the file's, the oracle's (H, W, 3) and the angle (H, W) degrees (NaN: none)."""

    file: np.ndarray
    oracle: np.ndarray
    angle_deg: np.ndarray
    edge: np.ndarray


@dataclass(frozen=True)
class FlowArrays:
    """A pictured frame's flow: the file's and the oracle's (H, W, 2), EPE (H, W) and the mask classes (H, W) int8.

    Mask classes: 0 no point, 1 both valid, 2 both invalid, 3 file valid only, 4 oracle valid only,
    5 left out (edge or boundary band).
    """

    file: np.ndarray
    oracle: np.ndarray
    epe_px: np.ndarray
    mask_classes: np.ndarray


def rows_times(v: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``v @ M`` for (N, 3) rows and a (3, 3) matrix, elementwise: BLAS threads gain nothing on a
    (N, 3) x (3, 3) product and fight the renderer's and the other processes' threads for the cores."""
    v = np.asarray(v, dtype=np.float64)
    out = np.empty(v.shape[:-1] + (3,))
    for k in range(3):
        np.multiply(v[..., 0], M[0, k], out=out[..., k])
        out[..., k] += v[..., 1] * M[1, k]
        out[..., k] += v[..., 2] * M[2, k]
    return out


def _stats(values: np.ndarray) -> tuple[float | None, float | None, float | None]:
    if values.size == 0:
        return None, None, None
    return float(np.median(values)), float(np.percentile(values, 99)), float(values.max())


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) radians between rows of (N, 3) vectors (atan2 of |a x b| and a . b: exact for tiny angles)."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))


def _face_edges(caster: DepthCaster, T_world_cam: Any, face: np.ndarray, pixels: np.ndarray,
                eps_px: float) -> np.ndarray:
    """(K,) bool: the flat ``pixels`` whose four rays at +-eps_px meet another triangle (or none)."""
    if pixels.size == 0:
        return np.zeros(0, dtype=bool)
    w = face.shape[1]
    uv = np.stack([pixels % w, pixels // w], axis=1).astype(np.float64)
    offsets = np.array([[eps_px, 0.0], [-eps_px, 0.0], [0.0, eps_px], [0.0, -eps_px]])
    _, faces_j = caster.cast_uv(T_world_cam, (uv[:, None, :] + offsets[None]).reshape(-1, 2))
    return (faces_j.reshape(-1, 4) != face.reshape(-1)[pixels][:, None]).any(axis=1)


# --------------------------------------------------------------------------------------------- normals

def normal_oracle(caster: DepthCaster, T_world_cam: Any, face: np.ndarray, z: np.ndarray,
                  corners: np.ndarray | None = None, corner_normals: np.ndarray | None = None) -> np.ndarray:
    """(H, W, 3) float64 ray-cast normals in the camera frame, facing the camera; 0 where nothing is hit.

    Geometric without ``corners``; with ``corners`` and ``corner_normals`` ((F, 3, 3) world, the
    scene's triangle table) the interpolated shading normal at the hit point.
    """
    T = np.asarray(T_world_cam, dtype=np.float64)
    R = T[:3, :3]
    f = face.reshape(-1)
    hit = np.flatnonzero(f >= 0)
    d = caster.dirs_cam[hit]
    n_geo = rows_times(caster.face_normals[f[hit]], R)
    n_geo /= np.linalg.norm(n_geo, axis=1, keepdims=True)
    n_geo *= np.where(np.einsum("ij,ij->i", n_geo, d) > 0, -1.0, 1.0)[:, None]
    n = n_geo
    if corners is not None:
        p = T[:3, 3] + rows_times(z.reshape(-1)[hit, None] * d, R.T)
        a, b, c = (corners[f[hit], k] for k in range(3))
        v0, v1, v2 = b - a, c - a, p - a
        d00, d01, d11 = (np.einsum("ij,ij->i", x, y) for x, y in ((v0, v0), (v0, v1), (v1, v1)))
        d20, d21 = np.einsum("ij,ij->i", v2, v0), np.einsum("ij,ij->i", v2, v1)
        den = d00 * d11 - d01 * d01
        beta, gamma = (d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den
        cn = corner_normals[f[hit]]
        n = rows_times((1 - beta - gamma)[:, None] * cn[:, 0] + beta[:, None] * cn[:, 1] + gamma[:, None] * cn[:, 2], R)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        n *= np.where(np.einsum("ij,ij->i", n, n_geo) < 0, -1.0, 1.0)[:, None]
    out = np.zeros((f.size, 3))
    out[hit] = n
    return out.reshape(face.shape + (3,))


def normal_figures(caster: DepthCaster, T_world_cam: Any, face: np.ndarray, oracle: np.ndarray,
                   file_normals: np.ndarray, file_surface: np.ndarray, eps_px: float,
                   keep_arrays: bool = False) -> tuple[NormalFigures, NormalArrays | None]:
    """A frame's normal image (decoded, (H, W, 3), and its surface mask) against ``oracle``."""
    shape = face.shape
    hit_o, hit_f = (face >= 0).reshape(-1), file_surface.reshape(-1)
    nf, no = file_normals.reshape(-1, 3), oracle.reshape(-1, 3)
    both = np.flatnonzero(hit_o & hit_f)
    angle = np.full(face.size, np.nan)
    unit = nf[both] / np.linalg.norm(nf[both], axis=1, keepdims=True)
    angle[both] = angle_between(unit, no[both])
    suspect = np.flatnonzero((hit_o != hit_f) | (angle > NORMAL_BUDGET_RAD))
    edge = np.zeros(face.size, dtype=bool)
    edge[suspect] = _face_edges(caster, T_world_cam, face, suspect, eps_px)
    keep = angle[both][~edge[both]]
    deg = np.degrees(keep)
    excess = np.degrees(np.maximum(keep - NORMAL_BUDGET_RAD, 0.0))
    med, p99, mx = _stats(deg)
    emed, ep99, _ = _stats(excess)
    only_f = int(np.count_nonzero(hit_f & ~hit_o & ~edge))
    only_o = int(np.count_nonzero(hit_o & ~hit_f & ~edge))
    union = np.count_nonzero((hit_o | hit_f) & ~edge)
    figures = NormalFigures(pixels=int(keep.size), median_deg=med, p99_deg=p99, max_deg=mx, excess_median_deg=emed,
                            excess_p99_deg=ep99, edge_pixels=int(edge.sum()), only_file=only_f, only_raycast=only_o,
                            iou=1.0 if union == 0 else 1.0 - (only_f + only_o) / union,
                            wrong_fraction=float(np.mean(excess > WRONG_NORMAL_DEG)) if excess.size else None)
    arrays = None
    if keep_arrays:
        arrays = NormalArrays(file=file_normals, oracle=oracle, angle_deg=np.degrees(angle).reshape(shape),
                              edge=edge.reshape(shape))
    return figures, arrays


def normal_checks(figures: NormalFigures, tol: Tolerances) -> dict[str, CheckValue]:
    """The checks of one frame's normals (a figure that cannot be computed passes)."""
    def upper(value: float | None, limit: float) -> CheckValue:
        return CheckValue(value, value is None or value <= limit)

    return {"median_deg": upper(figures.excess_median_deg, tol.normal_median_deg),
            "p99_deg": upper(figures.excess_p99_deg, tol.normal_p99_deg),
            "wrong": upper(figures.wrong_fraction, tol.channel_wrong_max),
            "iou": CheckValue(figures.iou, figures.iou >= tol.iou_min)}


# --------------------------------------------------------------------------------------------- flow

@dataclass(frozen=True)
class FlowOracle:
    """The ray cast's flow from a frame to another (flat arrays over the source's H W pixels).

    ``flow`` (H W, 2), NaN where not ``known``; ``visible`` the point seen from the other camera;
    ``boundary`` the depth test on the other frame's pixel grid (the surface the ray cast sees at the
    nearest pixel centre) decides otherwise than the exact one: an occlusion boundary of the other
    frame lies between the projection and that centre. ``nearest`` (H W,) the flat index of that
    centre in the other frame (-1 outside the image); ``T_dst``, ``face_dst`` the other frame's pose
    and ray-cast triangles.
    """

    flow: np.ndarray
    known: np.ndarray
    visible: np.ndarray
    boundary: np.ndarray
    nearest: np.ndarray
    T_dst: np.ndarray
    face_dst: np.ndarray


def flow_oracle(caster: DepthCaster, T_src: Any, z_src: np.ndarray, face_src: np.ndarray, T_dst: Any,
                face_dst: np.ndarray, occlusion_tolerance: float) -> FlowOracle:
    """The exact flow, visibility and boundary band of every source pixel (module docstring)."""
    intr = caster.intrinsics
    h, w = face_src.shape
    T_src, T_dst = np.asarray(T_src, dtype=np.float64), np.asarray(T_dst, dtype=np.float64)
    hit = np.flatnonzero(face_src.reshape(-1) >= 0)
    p = z_src.reshape(-1)[hit, None] * caster.dirs_cam[hit]
    T_rel = np.linalg.inv(T_dst) @ T_src
    q = rows_times(p, T_rel[:3, :3].T) + T_rel[:3, 3]
    front = q[:, 2] > 0
    if intr.distortion is not None:
        r_max = distortion_fold_radius(intr.distortion)[0]
        with np.errstate(invalid="ignore", divide="ignore"):
            front &= (q[:, 0] ** 2 + q[:, 1] ** 2) / q[:, 2] ** 2 < r_max * r_max
    idx, qk = hit[front], q[front]
    uv, zq = project_points_cam(qk, intr)
    flow = np.full((h * w, 2), np.nan)
    flow[idx, 0], flow[idx, 1] = uv[:, 0] - idx % w, uv[:, 1] - idx // w
    known = np.zeros(h * w, dtype=bool)
    known[idx] = True
    inside = (uv[:, 0] >= -0.5) & (uv[:, 0] < w - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] < h - 0.5)
    visible = np.zeros(h * w, dtype=bool)
    boundary = np.zeros(h * w, dtype=bool)
    nearest_all = np.full(h * w, -1, dtype=np.int64)
    sel = np.flatnonzero(inside)
    if sel.size:
        rays = qk[sel] / zq[sel, None]
        z_hit, f_hit = caster.cast_dirs(T_dst, rays)
        z_pt = zq[sel]
        seen = (f_hit < 0) | (z_hit >= z_pt * (1.0 - occlusion_tolerance))
        visible[idx[sel]] = seen
        # The depth test on the pixel grid (the nearest pixel centre's surface, ray-cast) against the
        # exact one: where they differ the point is in the boundary band.
        nearest = np.floor(uv[sel, 1] + 0.5).astype(np.int64) * w + np.floor(uv[sel, 0] + 0.5).astype(np.int64)
        f_near = face_dst.reshape(-1)[nearest]
        f_own = face_src.reshape(-1)[idx[sel]]
        z_near = np.full(sel.size, np.inf)
        has = np.flatnonzero((f_near >= 0) & (f_near != f_own))
        if has.size:
            z_near[has] = caster.plane_depth(T_dst, f_near[has], rays[has])
        with np.errstate(invalid="ignore"):
            grid_seen = ~((z_near > 0) & (z_near < z_pt * (1.0 - occlusion_tolerance)))
        band = grid_seen != seen
        nearest_all[idx[sel]] = nearest
        boundary[idx[sel]] = band
    return FlowOracle(flow=flow, known=known, visible=visible, boundary=boundary, nearest=nearest_all, T_dst=T_dst,
                      face_dst=face_dst)


def flow_figures(caster: DepthCaster, T_src: Any, face_src: np.ndarray, oracle: FlowOracle, file_flow: np.ndarray,
                 file_valid: np.ndarray, eps_px: float, keep_arrays: bool = False
                 ) -> tuple[FlowFigures, FlowArrays | None]:
    """A frame's flow file (H, W, 2) and mask (H, W) against the oracle."""
    shape = face_src.shape
    ff = file_flow.reshape(-1, 2).astype(np.float64)
    known_f = np.all(np.abs(ff) < 1e9, axis=1) & np.isfinite(ff).all(axis=1)
    valid_f = file_valid.reshape(-1)
    both = np.flatnonzero(known_f & oracle.known)
    epe = np.full(ff.shape[0], np.nan)
    epe[both] = np.linalg.norm(ff[both] - oracle.flow[both], axis=1)
    budget = _FLOW_FLOOR_PX + 2.0**-23 * np.abs(oracle.flow).max(axis=1, initial=0.0)
    mask_bad = valid_f != oracle.visible
    suspect = np.flatnonzero((known_f != oracle.known) | (epe > budget) | (mask_bad & oracle.known))
    edge = np.zeros(ff.shape[0], dtype=bool)
    edge[suspect] = _face_edges(caster, T_src, face_src, suspect, eps_px)
    # A mask pixel whose nearest centre in the other frame is an edge pixel there (the rasteriser and
    # the ray cast may see different triangles at that very centre) joins the boundary band.
    boundary = oracle.boundary.copy()
    doubt = np.flatnonzero(mask_bad & oracle.known & ~edge & ~boundary & (oracle.nearest >= 0))
    boundary[doubt] = _face_edges(caster, oracle.T_dst, oracle.face_dst, oracle.nearest[doubt], eps_px)
    keep = both[~edge[both]]
    med, p99, mx = _stats(epe[keep])
    excess = np.maximum(epe[keep] - budget[keep], 0.0)
    emed, ep99, _ = _stats(excess)
    mismatch = int(np.count_nonzero((known_f != oracle.known) & ~edge))
    considered = int(np.count_nonzero((known_f | oracle.known) & ~edge))
    compared = oracle.known & ~edge & ~boundary
    n_mask = int(compared.sum())
    n_bad = int(np.count_nonzero(mask_bad & compared))
    figures = FlowFigures(
        pixels=int(keep.size), epe_median_px=med, epe_p99_px=p99, epe_max_px=mx, excess_median_px=emed,
        excess_p99_px=ep99, edge_pixels=int(edge.sum()), unknown_mismatch=mismatch,
        unknown_mismatch_fraction=mismatch / considered if considered else None, mask_pixels=n_mask,
        boundary_pixels=int(np.count_nonzero(boundary & oracle.known & ~edge)),
        mask_agreement=1.0 - n_bad / n_mask if n_mask else None, mask_mismatch=n_bad,
        valid_fraction=float(valid_f[known_f].mean()) if known_f.any() else None,
        wrong_fraction=float(np.mean(excess > WRONG_FLOW_PX)) if excess.size else None)
    arrays = None
    if keep_arrays:
        classes = np.zeros(ff.shape[0], dtype=np.int8)
        o = oracle.known
        classes[o & valid_f & oracle.visible] = 1
        classes[o & ~valid_f & ~oracle.visible] = 2
        classes[o & valid_f & ~oracle.visible] = 3
        classes[o & ~valid_f & oracle.visible] = 4
        classes[o & (edge | boundary)] = 5
        oracle_flow = np.where(oracle.known[:, None], oracle.flow, FLOW_UNKNOWN)
        arrays = FlowArrays(file=file_flow, oracle=oracle_flow.reshape(shape + (2,)), epe_px=epe.reshape(shape),
                            mask_classes=classes.reshape(shape))
    return figures, arrays


def flow_checks(figures: FlowFigures, tol: Tolerances) -> dict[str, CheckValue]:
    """The checks of one frame's flow file and mask (a figure that cannot be computed passes)."""
    def upper(value: float | None, limit: float) -> CheckValue:
        return CheckValue(value, value is None or value <= limit)

    agreement = figures.mask_agreement
    return {"epe_median_px": upper(figures.excess_median_px, tol.flow_epe_median_px),
            "epe_p99_px": upper(figures.excess_p99_px, tol.flow_epe_p99_px),
            "wrong": upper(figures.wrong_fraction, tol.channel_wrong_max),
            "unknown": upper(figures.unknown_mismatch_fraction, tol.flow_unknown_max),
            "valid": CheckValue(agreement, agreement is None or agreement >= tol.flow_valid_min)}
