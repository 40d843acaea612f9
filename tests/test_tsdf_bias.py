"""The TSDF's signed error on exact depth: a sphere and a box whose depth is ray-traced analytically.

No renderer and no mesh in the loop: each pixel's depth is the exact ray intersection (float64, stored
as float32), and the error of a mesh vertex is the exact signed distance to the shape, so a median that
is not zero is the fusion's own bias.

What they isolate, in voxels (signed median on the sphere, 6 views; bilinear / nearest-pixel depth):
empty pixels saying nothing, -0.0033 / +0.0056 - interpolating depth is not the cause; every empty
pixel setting the voxels along its ray to +1 (``empty_is_free``, on for camloop's own renders, as it
was), -0.0207 / -0.0337: the free ray's "+1, far from any surface" is false next to a silhouette, where
a free voxel can lie any distance from the surface, and averaged in as a sample it pulled the surface
inwards. Kept as a lower bound instead (:mod:`pipeline.reconstruct.tsdf`), -0.0037 / +0.0041; with
the marching-cubes vertices moved to the root of a cubic along their edge (:mod:`pipeline.reconstruct.extract`; the
straight line cuts the curved distance profile) -0.0004 / +0.0072; with the incidence weights
(interpolated samples weigh 1/cos of their angle to the surface, up to 2) -0.0004 bilinear.
"""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.geometry.camera import Intrinsics, look_at
from pipeline.geometry.conventions import pixel_rays
from pipeline.reconstruct import TSDFVolume

INTR = Intrinsics(320, 240, 262.5, 262.5, 159.5, 119.5)
VOXEL = 0.008
CENTRE = np.array([0.011, -0.004, 0.006])  # off the lattice, so no symmetry hides a bias
RADIUS = 0.25
HALF = np.array([0.22, 0.16, 0.12])


def _world_rays(T_world_cam: np.ndarray) -> np.ndarray:
    """(H, W, 3) world directions of the pixel rays, z-scaled (camera z component 1)."""
    rays = pixel_rays(INTR).reshape(INTR.height, INTR.width, 3)
    return rays @ T_world_cam[:3, :3].T


def sphere_depth(T_world_cam: np.ndarray) -> np.ndarray:
    """(H, W) float32 z of the first hit on the sphere, 0 where the ray misses."""
    d = _world_rays(T_world_cam)
    oc = T_world_cam[:3, 3] - CENTRE
    a = np.einsum("...i,...i", d, d)
    b = 2 * d @ oc
    disc = b * b - 4 * a * (oc @ oc - RADIUS ** 2)
    z = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
    return np.where(disc > 0, z, 0).astype(np.float32)


def box_depth(T_world_cam: np.ndarray) -> np.ndarray:
    """(H, W) float32 z of the first hit on the box (slab method), 0 where the ray misses."""
    d = _world_rays(T_world_cam)
    o = T_world_cam[:3, 3] - CENTRE
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-HALF - o) / d
        t2 = (HALF - o) / d
    t_near = np.nanmax(np.minimum(t1, t2), axis=-1)
    t_far = np.nanmin(np.maximum(t1, t2), axis=-1)
    return np.where((t_near <= t_far) & (t_near > 0), t_near, 0).astype(np.float32)


def sphere_sdf(points: np.ndarray) -> np.ndarray:
    return np.linalg.norm(points - CENTRE, axis=1) - RADIUS


def box_sdf(points: np.ndarray) -> np.ndarray:
    q = np.abs(points - CENTRE) - HALF
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)


SHAPES = {"sphere": (sphere_depth, sphere_sdf), "box": (box_depth, box_sdf)}


def few_views(n: int = 6, distance: float = 0.75) -> list[np.ndarray]:
    """n cameras around the shape, elevations alternating +-25 degrees, looking at its centre."""
    out = []
    for i in range(n):
        az = 2 * np.pi * (i + 0.3) / n
        el = np.radians(25 if i % 2 else -25)
        eye = CENTRE + distance * np.array([np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el)])
        out.append(look_at(eye, CENTRE, up=(0, 0, 1)))
    return out


def fuse(shape: str, interpolate: bool, empty_is_free: bool) -> TSDFVolume:
    depth_of, _ = SHAPES[shape]
    pad = 0.35
    vol = TSDFVolume.dense(CENTRE - pad, CENTRE + pad, VOXEL, color=False, interpolate_depth=interpolate,
                           empty_is_free=empty_is_free)
    for T in few_views():
        vol.integrate(depth_of(T), INTR, T)
    return vol


@pytest.mark.slow
@pytest.mark.parametrize("shape", ["sphere", "box"])
@pytest.mark.parametrize("interpolate", [True, False], ids=["bilinear", "nearest"])
@pytest.mark.parametrize("empty_is_free", [True, False], ids=["free", "no-free"])
def test_signed_median_error_is_within_a_hundredth_of_a_voxel(shape, interpolate, empty_is_free):
    mesh = fuse(shape, interpolate, empty_is_free).extract_mesh()
    signed = SHAPES[shape][1](mesh.vertices) / VOXEL
    assert len(signed) > 1000
    assert abs(np.median(signed)) <= 0.01, np.percentile(signed, [5, 25, 50, 75, 95])
    if empty_is_free:  # no stray surface (without free rays, fins grow beside the silhouettes)
        assert np.percentile(np.abs(signed), 99) < 0.75


@pytest.mark.slow
def test_bilinear_depth_is_at_least_as_accurate_as_the_nearest_pixel_on_curved_and_flat_faces():
    for shape in SHAPES:
        err = {interp: np.median(np.abs(SHAPES[shape][1](fuse(shape, interp, True).extract_mesh().vertices)))
               for interp in (True, False)}
        assert err[True] <= err[False], (shape, err)


def test_a_free_ray_never_claims_more_distance_from_the_surface_than_there_is():
    """One view of the sphere: every voxel its empty pixels update gets a tsdf no larger than the
    voxel's true distance to the sphere (plus the half-pixel the silhouette is known to)."""
    T = few_views()[0]
    depth = sphere_depth(T)
    pad = 0.35
    free = TSDFVolume.dense(CENTRE - pad, CENTRE + pad, VOXEL, color=False, empty_is_free=True)
    free.integrate(depth, INTR, T)
    silent = TSDFVolume.dense(CENTRE - pad, CENTRE + pad, VOXEL, color=False, empty_is_free=False)
    silent.integrate(depth, INTR, T)
    by_free_ray = (free.free > 0) & (silent.weight == 0)
    assert by_free_ray.sum() > 1000
    blocks = free.blocks[:, None, None, None, :] * free.block_size
    ar = np.arange(free.block_size)
    local = np.stack(np.meshgrid(ar, ar, ar, indexing="ij"), axis=-1)
    centres = ((blocks + local) + 0.5) * VOXEL
    ijk = (blocks + local)[by_free_ray]
    true = sphere_sdf(centres[by_free_ray])
    claimed = free.values_at(ijk)[0] * free.truncation
    z = (centres[by_free_ray] - T[:3, 3]) @ T[:3, 2]
    half_pixel = 0.5 * z / INTR.fx
    near = true < free.truncation
    assert near.sum() > 100  # free voxels within the truncation band of the surface exist ...
    assert np.all(claimed[near] <= true[near] + half_pixel[near] + 1e-6)  # ... and are not called far
    far = claimed[true > free.truncation + half_pixel]
    assert np.all(far > 0) and np.median(far) == free.truncation  # the far ones are free, most fully


def _volume_of_field(sdf, lo, hi, h):
    """A colourless TSDFVolume whose voxels hold ``sdf`` (metres -> truncated tsdf) with weight 1."""
    vol = TSDFVolume.dense(lo, hi, h, color=False)
    B = vol.block_size
    ar = np.arange(B)
    local = np.stack(np.meshgrid(ar, ar, ar, indexing="ij"), axis=-1)
    centres = ((vol.blocks[:, None, None, None, :] * B + local) + 0.5) * h
    d = sdf(centres.reshape(-1, 3)).reshape(centres.shape[:-1])
    band = d > -vol.truncation
    vol.tsdf[:] = np.where(band, np.clip(d / vol.truncation, -1, 1), 0).astype(np.float32)
    vol.weight[:] = band
    return vol


def test_marching_cubes_vertices_sit_on_a_curved_surface_and_planes_stay_exact():
    """The exact distance field of a sphere of 12 voxels: a straight line between the two voxels of an
    edge puts its root ~h^2 / (8 R) inside (about 0.01 voxel here); the cubic along the edge does not.
    On a tilted plane the field is linear and the vertices are exact either way."""
    h, radius = 0.01, 0.12
    centre = np.array([0.003, -0.002, 0.001])
    vol = _volume_of_field(lambda p: np.linalg.norm(p - centre, axis=1) - radius, centre - 0.2, centre + 0.2, h)
    err = (np.linalg.norm(vol.extract_mesh().vertices - centre, axis=1) - radius) / h
    assert abs(np.median(err)) < 0.002 and np.percentile(np.abs(err), 99) < 0.02
    normal = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    vol = _volume_of_field(lambda p: p @ normal - 0.013, np.full(3, -0.15), np.full(3, 0.15), h)
    v = vol.extract_mesh().vertices
    inner = np.all(np.abs(v) < 0.12, axis=1)
    assert inner.sum() > 500
    np.testing.assert_allclose(v[inner] @ normal, 0.013, atol=1e-5 * h)


def test_incidence_weights_lower_the_error_of_quantised_depth_on_curved_faces_not_flat_ones():
    """Depth in the PNGs' 1/5000 m steps: on a face seen head-on a whole patch shares one rounding
    error, which 1/cos weights (grazing views count more, pipeline.reconstruct.tsdf) average down on
    the sphere (0.0172 -> 0.0154 voxel); the box's faces stay as they were, unbiased."""
    def fused(shape, weighted):
        depth_of, sdf = SHAPES[shape]
        vol = TSDFVolume.dense(CENTRE - 0.35, CENTRE + 0.35, VOXEL, color=False, empty_is_free=True)
        vol.incidence_weights = weighted
        for T in few_views():
            vol.integrate((np.round(depth_of(T) * 5000) / 5000).astype(np.float32), INTR, T)
        return sdf(vol.extract_mesh().vertices) / VOXEL

    for shape, gain in (("sphere", 0.95), ("box", 1.01)):
        weighted, plain = fused(shape, True), fused(shape, False)
        assert np.median(np.abs(weighted)) < gain * np.median(np.abs(plain)), shape
        assert abs(np.median(weighted)) <= 0.01
