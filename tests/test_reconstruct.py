"""Back-projection, voxels, TSDF meshes and their evaluation, checked against independent oracles:
OpenCV (projectPoints / undistortPoints), analytic distances to a box, brute-force point-triangle
distances, trimesh (PLY reading, ray casting, mesh volume), and the real CLI (in-process, and once as
a subprocess)."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.cli.main import main
from pipeline.errors import CamloopError
from pipeline.formats.ply import read_ply, write_ply
from pipeline.geometry.camera import Intrinsics, look_at
from pipeline.geometry.conventions import pixel_rays
from pipeline.geometry.distortion import distort_normalized
from pipeline.reconstruct import (
    PointAccumulator,
    ReconstructOptions,
    SurfaceDistance,
    TSDFVolume,
    backproject_depth,
    backproject_frames,
    blocks_near_points,
    carve_free_space,
    estimate_normals,
    occupancy_from_points,
    reconstruction_metrics,
    visible_from_frames,
    voxel_cubes_mesh,
    voxel_downsample,
)
from pipeline.reconstruct.tsdf import _distort_point
from pipeline.reconstruct.voxels import voxel_indices

REPO = Path(__file__).resolve().parents[1]

DISTORTED = Intrinsics(64, 48, 60.0, 58.0, 31.2, 24.1, distortion=(-0.21, 0.05, 0.001, -0.002, 0.01))
BOX_HALF = np.array([0.15, 0.10, 0.08])


def box_distance(points: np.ndarray) -> np.ndarray:
    """Signed distance to the axis-aligned box |x| <= BOX_HALF (analytic, negative inside)."""
    q = np.abs(points) - BOX_HALF
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)


def ring_poses(n: int, radius: float, target=(0.0, 0.0, 0.0)) -> np.ndarray:
    """n cameras around the target, elevation weaving between -25 and 45 degrees."""
    az = 2 * np.pi * np.arange(n) / n
    el = 0.6 * np.sin(3 * az) + 0.2
    eyes = radius * np.c_[np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el)] + target
    return np.stack([look_at(e, np.asarray(target)) for e in eyes])


def rodrigues(T_cam_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return cv2.Rodrigues(T_cam_world[:3, :3])[0], T_cam_world[:3, 3].copy()


# ----------------------------------------------------------------------------- back-projection

def test_backprojection_rays_match_opencv_undistort_points_for_a_distorted_camera():
    rays = pixel_rays(DISTORTED)
    uv = np.stack(np.meshgrid(np.arange(64.0), np.arange(48.0)), axis=-1).reshape(-1, 1, 2)
    xy = cv2.undistortPoints(uv, DISTORTED.K, np.asarray(DISTORTED.distortion),
                             criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)).reshape(-1, 2)
    np.testing.assert_allclose(rays[:, :2], xy, atol=1e-9)
    assert np.all(rays[:, 2] == 1.0)


def test_backprojected_points_reproject_to_their_own_pixels_through_opencv():
    rng = np.random.default_rng(3)
    depth = rng.uniform(0.5, 3.0, (48, 64)).astype(np.float32)
    T_world_cam = look_at(np.array([0.3, -2.0, 1.0]), np.zeros(3))
    bp = backproject_frames(depth, DISTORTED, T_world_cam)
    T_cam_world = np.linalg.inv(T_world_cam)
    rvec, tvec = rodrigues(T_cam_world)
    uv, _ = cv2.projectPoints(bp.points, rvec, tvec, DISTORTED.K, np.asarray(DISTORTED.distortion))
    pixel = np.c_[bp.pixel_index % 64, bp.pixel_index // 64]
    np.testing.assert_allclose(uv.reshape(-1, 2), pixel, atol=1e-6)
    z_cam = bp.points @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    np.testing.assert_allclose(z_cam[:, 2], depth.reshape(-1)[bp.pixel_index], rtol=1e-6)


def test_backprojection_drops_zero_depth_and_depth_outside_the_range():
    depth = np.array([[0.0, 0.2, 0.5], [1.0, 2.5, 4.0]], np.float32)
    intr = Intrinsics(3, 2, 2.0, 2.0, 1.0, 0.5)
    points = backproject_depth(depth, intr, min_depth=0.2, max_depth=2.5)
    np.testing.assert_array_equal(np.sort(points[:, 2]), np.float32([0.5, 1.0, 2.5]))


def test_batched_backprojection_equals_frame_by_frame_with_colours():
    rng = np.random.default_rng(0)
    depths = rng.choice([0.0, 1.0, 1.5, 2.0], size=(3, 48, 64)).astype(np.float32)
    colors = rng.integers(0, 256, (3, 48, 64, 3), dtype=np.uint8)
    poses = ring_poses(3, 2.0)
    batch = backproject_frames(depths, DISTORTED, poses, colors)
    singles = [backproject_frames(depths[i], DISTORTED, poses[i], colors[i]) for i in range(3)]
    np.testing.assert_array_equal(batch.points, np.concatenate([s.points for s in singles]))
    np.testing.assert_array_equal(batch.colors, np.concatenate([s.colors for s in singles]))
    np.testing.assert_array_equal(batch.frame_index, np.repeat(np.arange(3), [len(s) for s in singles]))
    np.testing.assert_array_equal(batch.colors, colors.reshape(3, -1, 3)[batch.frame_index, batch.pixel_index])


# ----------------------------------------------------------------------------- clouds and voxels

@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 400))
def test_voxel_downsample_is_the_per_voxel_mean_whatever_the_point_order(seed, n):
    rng = np.random.default_rng(seed)
    points = rng.normal(0, 0.05, (n, 3))
    colors = rng.integers(0, 256, (n, 3)).astype(np.uint8)
    h = 0.02
    ds, ds_col = voxel_downsample(points, h, colors)
    groups: dict = {}
    for p, c, key in zip(points, colors, map(tuple, voxel_indices(points, h))):
        groups.setdefault(key, []).append((p, c))
    want = {k: np.mean([p for p, _ in v], axis=0) for k, v in groups.items()}
    got = {tuple(k): p for k, p in zip(voxel_indices(ds, h), ds)}
    assert got.keys() == want.keys()
    for k in want:
        np.testing.assert_allclose(got[k], want[k], atol=1e-12)
    perm = rng.permutation(n)
    ds2, col2 = voxel_downsample(points[perm], h, colors[perm])
    np.testing.assert_allclose(ds2, ds, atol=1e-12)
    np.testing.assert_array_equal(col2, ds_col)


def test_accumulating_in_batches_equals_downsampling_all_at_once():
    rng = np.random.default_rng(1)
    points = rng.uniform(-0.2, 0.2, (5000, 3))
    acc = PointAccumulator(0.03)
    for chunk in np.array_split(points, 7):
        acc.add(chunk)
    np.testing.assert_allclose(acc.points, voxel_downsample(points, 0.03)[0], atol=1e-12)


def test_point_accumulator_refuses_to_grow_past_the_memory_available(monkeypatch):
    from pipeline import checks
    from pipeline.errors import CamloopError

    acc = PointAccumulator(0.01, capacity=16)
    monkeypatch.setattr(checks, "available_memory_bytes", lambda: PointAccumulator.estimate_bytes(40))
    acc.add(np.arange(16)[:, None] * np.full(3, 0.01))  # fills the 16 rows
    assert len(acc) == 16
    with pytest.raises(CamloopError, match="more than the"):
        acc.add(np.full((1, 3), 0.5))  # 32 + 16 rows > 40
    assert len(acc) == 16


def test_point_accumulator_grows_and_takes_the_view_directions_from_the_camera_centre():
    rng = np.random.default_rng(3)
    points = rng.uniform(-0.2, 0.2, (4000, 3))
    colors = rng.integers(0, 256, (4000, 3)).astype(np.uint8)
    centre = np.array([0.5, -1.0, 2.0])
    views = (centre - points) / np.linalg.norm(centre - points, axis=1, keepdims=True)
    by_centre, given = PointAccumulator(0.02, capacity=16), PointAccumulator(0.02)
    for chunk in np.array_split(np.arange(4000), 5):
        by_centre.add(points[chunk], colors[chunk], camera_centre=centre)
        given.add(points[chunk], colors[chunk], views[chunk])
    ijk = np.floor(points / 0.02).astype(np.int64)  # the reference: a sort of the lattice indices
    cells, inverse = np.unique(ijk, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    n = np.bincount(inverse)[:, None]
    down = np.stack([np.bincount(inverse, points[:, c]) for c in range(3)], axis=1) / n
    down_colors = np.rint(np.stack([np.bincount(inverse, colors[:, c]) for c in range(3)], axis=1) / n)
    assert len(by_centre) == len(cells) > 16  # grew past its 16 rows
    order = np.lexsort(cells.T[::-1])  # x, then y, then z: the packed keys' order
    np.testing.assert_array_equal(by_centre.ijk, cells[order])
    np.testing.assert_allclose(by_centre.points, down[order], atol=1e-12)
    np.testing.assert_array_equal(by_centre.colors, down_colors[order])
    np.testing.assert_allclose(by_centre.view_dirs, given.view_dirs, atol=1e-12)
    assert np.all(np.diff(by_centre.keys) > 0)


def test_pca_normals_of_a_tilted_plane_point_to_the_camera_side():
    rng = np.random.default_rng(2)
    n_true = np.array([0.3, -0.2, 0.93])
    n_true /= np.linalg.norm(n_true)
    basis = np.linalg.svd(n_true[None])[2][1:]
    points = rng.uniform(-1, 1, (2000, 2)) @ basis + 0.4 * n_true
    camera = 3.0 * n_true  # in front of the plane
    normals = estimate_normals(points, k=12, view_dirs=camera - points)
    np.testing.assert_allclose(normals @ n_true, 1.0, atol=1e-9)


def test_voxel_cubes_enclose_exactly_the_volume_of_the_voxels():
    rng = np.random.default_rng(4)
    h = 0.05
    ijk = np.argwhere(rng.random((6, 5, 4)) < 0.5) + [3, -2, 7]
    grid = occupancy_from_points(ijk, h)
    mesh = voxel_cubes_mesh(grid)
    assert mesh.volume == pytest.approx(len(np.unique(ijk, axis=0)) * h ** 3, rel=1e-9)
    np.testing.assert_allclose(mesh.bounds, [ijk.min(0) * h, (ijk.max(0) + 1) * h], atol=1e-12)


def test_free_space_is_the_voxels_between_the_camera_and_a_wall():
    intr = Intrinsics(32, 24, 30.0, 30.0, 15.5, 11.5)
    depth = np.full((24, 32), 1.0, np.float32)  # a wall at z = 1 m in front of the camera at the origin
    h = 0.05
    points = backproject_depth(depth, intr)
    ijk = voxel_indices(points, h)
    grid = occupancy_from_points(ijk, h, offset=[-12, -10, 0], shape=(24, 20, 24))
    carve_free_space(grid, depth, intr, np.eye(4))
    centres_z = (np.arange(24) + grid.offset[2] + 0.5) * h
    column = (12, 10)  # the voxel column on the optical axis
    free_z = centres_z[grid.free[column]]
    occ_z = centres_z[grid.occupancy[column]]
    np.testing.assert_allclose(occ_z, [1.025])
    assert free_z.min() < 0.05 and 0.9 < free_z.max() < 1.0
    assert not (grid.free & grid.occupancy).any()
    assert not grid.free[:, :, centres_z > 1.0].any()  # nothing behind the wall is known free


def test_blocks_near_points_cover_every_voxel_within_the_truncation():
    rng = np.random.default_rng(5)
    h, trunc, B = 0.01, 0.03, 8
    points = rng.uniform(-0.2, 0.2, (40, 3))
    blocks = {tuple(b) for b in blocks_near_points(points, h, trunc, B)}
    # brute force: every lattice voxel whose centre is within trunc (L-inf) of a point
    for p in points:
        lo = np.floor((p - trunc) / h).astype(int)
        hi = np.floor((p + trunc) / h).astype(int)
        grid = np.stack(np.meshgrid(*[np.arange(a, b + 1) for a, b in zip(lo, hi)], indexing="ij"), -1).reshape(-1, 3)
        near = grid[np.max(np.abs((grid + 0.5) * h - p), axis=1) <= trunc]
        assert {tuple(b) for b in near // B} <= blocks


# ----------------------------------------------------------------------------- PLY

def test_point_cloud_ply_with_colours_and_normals_reads_back_in_trimesh(tmp_path):
    rng = np.random.default_rng(6)
    points = rng.normal(size=(500, 3))
    colors = rng.integers(0, 256, (500, 3)).astype(np.uint8)
    normals = rng.normal(size=(500, 3))
    path = write_ply(tmp_path / "cloud.ply", points, colors, normals)
    cloud = trimesh.load(path)
    assert isinstance(cloud, trimesh.PointCloud)
    np.testing.assert_allclose(cloud.vertices, points, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(cloud.colors)[:, :3], colors)
    data = read_ply(path)
    np.testing.assert_allclose(data.normals, normals, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(data.colors, colors)
    assert b"format binary_little_endian 1.0" in path.read_bytes()[:100]


def test_mesh_ply_round_trips_through_trimesh_both_ways(tmp_path):
    mesh = trimesh.creation.icosphere(subdivisions=2)
    colors = (np.abs(mesh.vertices) * 255).astype(np.uint8)
    ours = write_ply(tmp_path / "ours.ply", mesh.vertices, colors, faces=mesh.faces)
    back = trimesh.load(ours, process=False)
    np.testing.assert_array_equal(back.faces, mesh.faces)
    np.testing.assert_allclose(back.vertices, mesh.vertices, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(back.visual.vertex_colors)[:, :3], colors)
    theirs = tmp_path / "theirs.ply"
    mesh.visual.vertex_colors = np.c_[colors, np.full(len(colors), 255)]
    theirs.write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="binary"))
    data = read_ply(theirs)
    np.testing.assert_array_equal(data.faces, mesh.faces)
    np.testing.assert_array_equal(data.colors, colors)


# ----------------------------------------------------------------------------- TSDF

@pytest.fixture(scope="module")
def box_views():
    """A box rendered (noiseless float depth) from 32 views on a ring around it."""
    from pipeline.render.renderer import Renderer

    intr = Intrinsics(240, 180, 210.0, 210.0, 119.5, 89.5)
    poses = ring_poses(32, 0.8)
    with Renderer([trimesh.creation.box(extents=2 * BOX_HALF)], intr) as renderer:
        frames = [renderer.render(T) for T in poses]
    return intr, poses, frames


def fuse(intr, poses, frames, volume):
    for T, f in zip(poses, frames):
        volume.integrate(f.depth, intr, T, f.color)
    return volume.extract_mesh()


@pytest.mark.render
def test_tsdf_box_from_many_views_is_within_a_tenth_of_a_voxel(box_views):
    intr, poses, frames = box_views
    h = 0.01
    points = backproject_frames(np.stack([f.depth for f in frames]), intr, poses).points
    mesh = fuse(intr, poses, frames, TSDFVolume(h, blocks_near_points(points, h, 4 * h), empty_is_free=True))
    err = np.abs(box_distance(mesh.vertices))
    # Marching cubes bevels a right-angled edge by at most half a voxel; faces are flat and exact.
    assert np.median(err) < 0.1 * h
    assert err.max() < 0.75 * h
    # Outward faces, and the enclosed volume is the box's to within a bevel of the edges.
    assert mesh.volume == pytest.approx(np.prod(2 * BOX_HALF), rel=0.02)
    assert np.all(np.asarray(mesh.visual.vertex_colors)[:, :3] > 0)


@pytest.mark.render
def test_sparse_blocks_and_a_dense_box_give_the_same_mesh(box_views):
    intr, poses, frames = box_views
    h = 0.02
    points = backproject_frames(np.stack([f.depth for f in frames[:8]]), intr, poses[:8]).points
    sparse = fuse(intr, poses[:8], frames[:8], TSDFVolume(h, blocks_near_points(points, h, 4 * h)))
    dense_volume = TSDFVolume.dense(points.min(0) - 0.2, points.max(0) + 0.2, h)
    dense = fuse(intr, poses[:8], frames[:8], dense_volume)
    assert dense_volume.blocks.shape[0] > 1.4 * blocks_near_points(points, h, 4 * h).shape[0]
    assert len(sparse.vertices) == len(dense.vertices)
    a = sparse.vertices[np.lexsort(sparse.vertices.T)]
    b = dense.vertices[np.lexsort(dense.vertices.T)]
    np.testing.assert_allclose(a, b, atol=1e-7)  # float32 marching cubes in slabs at other offsets


def test_tsdf_projects_voxels_through_the_lens_distortion():
    """A tilted plane seen by a distorted camera: depth from OpenCV's undistortPoints rays."""
    intr = Intrinsics(120, 90, 100.0, 100.0, 59.5, 44.5, distortion=(-0.3, 0.1, 0.002, -0.001, 0.0))
    n = np.array([0.25, -0.15, 1.0])
    n /= np.linalg.norm(n)
    offset = 1.2  # plane n . P = offset in the camera frame
    uv = np.stack(np.meshgrid(np.arange(120.0), np.arange(90.0)), -1).reshape(-1, 1, 2)
    xy = cv2.undistortPoints(uv, intr.K, np.asarray(intr.distortion)).reshape(-1, 2)
    depth = (offset / (np.c_[xy, np.ones(len(xy))] @ n)).reshape(90, 120).astype(np.float32)
    h = 0.01
    errors = {}
    for name, camera in (("distorted", intr), ("ignored", Intrinsics(120, 90, 100.0, 100.0, 59.5, 44.5))):
        points = backproject_depth(depth, camera)
        vol = TSDFVolume(h, blocks_near_points(points, h, 4 * h), color=False)
        vol.integrate(depth, camera, np.eye(4))
        errors[name] = np.abs(vol.extract_mesh().vertices @ n - offset)
    assert np.median(errors["distorted"]) < 0.02 * h
    assert np.median(errors["ignored"]) > 10 * np.median(errors["distorted"])


@pytest.mark.parametrize("n_coeffs", [4, 5, 8])
def test_tsdf_distortion_kernel_equals_the_python_distortion_model(n_coeffs):
    """The numba kernel the TSDF projects voxels with is the same polynomial as camera.distort_normalized."""
    rng = np.random.default_rng(n_coeffs)
    coeffs = rng.uniform(-0.25, 0.25, n_coeffs)
    coeffs[2:4] *= 0.05  # tangential terms are small in real lenses
    xy = rng.uniform(-0.7, 0.7, (400, 2))
    k8 = np.r_[coeffs, np.zeros(8 - n_coeffs)]
    got = np.array([_distort_point(x, y, *k8) for x, y in xy])
    want = distort_normalized(xy, coeffs)
    assert np.abs(want - xy).max() > 0.01  # the distortion is not negligible
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


# ----------------------------------------------------------------------------- evaluation

def test_surface_distance_equals_brute_force_point_triangle_distance():
    """Exact for points within a few sample spacings of the surface (the range tau covers); an upper
    bound farther out."""
    mesh = trimesh.creation.icosphere(subdivisions=2)
    mesh.vertices *= np.random.default_rng(7).uniform(0.8, 1.2, (len(mesh.vertices), 1))
    rng = np.random.default_rng(8)
    near = mesh.sample(150, seed=1) + rng.normal(0, 0.02, (150, 3))
    far = mesh.sample(40, seed=2) + rng.normal(0, 0.3, (40, 3))
    distance = SurfaceDistance(mesh)
    tri = mesh.triangles

    def brute(points):
        return np.array([np.linalg.norm(trimesh.triangles.closest_point(tri, np.repeat(p[None], len(tri), 0)) - p,
                                        axis=1).min() for p in points])

    np.testing.assert_allclose(distance(near), brute(near), atol=1e-12)
    assert np.all(distance(far) >= brute(far) - 1e-12)


@pytest.mark.render
def test_only_the_faces_the_frames_saw_count_as_seen(box_views):
    intr, poses, frames = box_views
    front = [0]  # one camera on +x (azimuth 0): it sees the +x face, never the -x one
    rng = np.random.default_rng(9)
    yz = rng.uniform(-0.8, 0.8, (200, 2)) * BOX_HALF[1:]
    plus = np.c_[np.full(200, BOX_HALF[0]), yz]
    minus = np.c_[np.full(200, -BOX_HALF[0]), yz]
    normals = np.r_[np.tile([1.0, 0, 0], (200, 1)), np.tile([-1.0, 0, 0], (200, 1))]
    seen = visible_from_frames(np.r_[plus, minus], normals, poses[front], [frames[0].depth], intr, tol=0.005)
    assert seen[:200].mean() > 0.95 and not seen[200:].any()


def test_fscore_is_the_harmonic_mean_of_precision_and_recall():
    acc = np.array([0.001, 0.002, 0.01, 0.03])  # 2 of 4 below tau
    comp = np.array([0.001, 0.001, 0.001, 0.05, 0.002])  # 4 of 5 below tau
    m = reconstruction_metrics(acc, comp, tau=0.005)
    assert m.precision == 0.5 and m.recall == 0.8
    assert m.fscore == pytest.approx(2 * 0.5 * 0.8 / 1.3)
    assert m.chamfer_mm == pytest.approx((acc.mean() + comp.mean()) / 2 * 1000)


# ----------------------------------------------------------------------------- options and metrics.json

@pytest.mark.parametrize("changes, message", [
    ({"voxel_size": 0.0}, "--voxel: must be a number > 0, got 0.0"),
    ({"voxel_size": "abc"}, "--voxel: must be a number > 0, got 'abc'"),
    ({"method": "mesh"}, "--method: must be one of tsdf, voxels, points, got 'mesh'"),
    ({"truncation": -0.01}, "--truncation: must be a number > 0, got -0.01"),
    ({"stride": 0}, "--stride: must be an integer >= 1, got 0"),
    ({"stride": 1.5}, "--stride: must be an integer >= 1, got 1.5"),
    ({"min_depth": -0.1}, "--min-depth: must be a number >= 0, got -0.1"),
    ({"min_depth": 1.0, "max_depth": 0.5}, "--max-depth: must be > --min-depth (1.0), got 0.5"),
    ({"tau": float("nan")}, "--tau: must be a number > 0, got nan"),
    ({"layout": "octree"}, "--layout: must be auto, dense or sparse, got 'octree'"),
])
def test_options_refuse_bad_values_on_construction_naming_the_option(changes, message):
    with pytest.raises(CamloopError) as err:
        ReconstructOptions(**changes)
    assert str(err.value) == message


def test_options_are_frozen_and_resolve_their_defaults_in_voxels():
    import dataclasses

    options = ReconstructOptions(voxel_size=0.01)
    assert options.truncation_m == pytest.approx(0.04) and options.tau_m == pytest.approx(0.02)
    assert options.max_depth_m == np.inf
    assert ReconstructOptions(voxel_size=0.01, truncation=0.05, tau=0.03, max_depth=2).truncation_m == 0.05
    with pytest.raises(dataclasses.FrozenInstanceError):
        options.voxel_size = 0.02


def test_every_reconstruct_option_of_the_cli_reaches_its_dataclass_field():
    import dataclasses

    from pipeline.cli.main import build_parser

    parse = build_parser().parse_args
    assert ReconstructOptions.from_namespace(parse(["reconstruct", "SEQ"])) == ReconstructOptions()
    args = parse(["reconstruct", "SEQ", "--voxel", "0.01", "--method", "voxels", "--truncation", "0.05",
                  "--stride", "2", "--min-depth", "0.1", "--max-depth", "3", "--intrinsics", "cam.json",
                  "--scene", "s.yaml", "--no-eval", "--tau", "0.03", "--normals", "--free-space", "--cubes",
                  "--obj", "--layout", "sparse", "--no-empty-is-free"])
    options = ReconstructOptions.from_namespace(args)
    assert options == ReconstructOptions(voxel_size=0.01, method="voxels", truncation=0.05, stride=2,
                                         min_depth=0.1, max_depth=3.0, intrinsics=Path("cam.json"),
                                         scene=Path("s.yaml"), evaluate=False, tau=0.03, normals=True,
                                         free_space=True, cubes=True, obj=True, layout="sparse",
                                         empty_is_free=False)
    default = ReconstructOptions()
    assert all(getattr(options, f.name) != getattr(default, f.name) for f in dataclasses.fields(options))


def test_reconstruct_help_states_each_default_once_and_never_a_placeholder(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["reconstruct", "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    entries: list[str] = []
    for line in text.split("options:", 1)[1].splitlines():
        if re.match(r"^  -", line):
            entries.append(line)
        elif entries:
            entries[-1] += " " + line
    entries = [" ".join(e.split()) for e in entries]
    assert len(entries) == 20
    for entry in entries:
        assert entry.count("(default:") <= 1, entry
        assert not re.search(r"\(default: (None|True|False)\)", entry), entry
    wanted = {"--voxel M": "(default: 0.004)", "--truncation M": "(default: 4 voxels)",
              "--tau M": "(default: 2 voxels)", "--out DIR": "(default: SEQ_DIR/reconstruction)",
              "--max-depth M": "(default: no limit)", "--layout": "(default: auto)"}
    for option, default in wanted.items():
        assert any(e.startswith(option) and default in e for e in entries), option
    no_eval = next(e for e in entries if e.startswith("--no-eval"))
    assert "default" not in no_eval


def test_metrics_json_leaves_out_what_the_method_does_not_make():
    from pipeline.reconstruct.metrics import DistanceFigures, Evaluation, SourceFigures, SurfaceFigures, to_json

    source = SourceFigures(triangles=12, area_m2=0.2, samples=100, samples_seen=80, vertices=8, vertices_seen=8,
                           visibility_frames=3, visibility_tolerance_m=0.01)
    empty = DistanceFigures(count=0, mean_mm=None, median_mm=None, p90_mm=None, p99_mm=None, max_mm=None,
                            fraction_below_tau=None)
    cloud = SurfaceFigures(tau_mm=20.0, accuracy=empty, completeness=empty, chamfer_mm=None, precision=None,
                           recall=None, fscore=float("nan"))
    no_mesh = to_json(Evaluation(scene_file="s.yaml", source=source, cloud=cloud))
    assert set(no_mesh) == {"scene_file", "source", "distance_method", "cloud"}
    assert no_mesh["cloud"]["fscore"] is None and no_mesh["cloud"]["accuracy"]["count"] == 0
    unmeasured = to_json(Evaluation(scene_file="s.yaml", source=source, mesh=None, mesh_skipped="no_surface"))
    assert unmeasured["mesh"] is None and unmeasured["mesh_skipped"] == "no_surface"


# ----------------------------------------------------------------------------- the CLI, end to end

SCENE = """\
meshes:
  - path: {mesh}
    scale: {scale}
    pose: {{translation: {t}, rotation_wxyz: {q}}}
camera: {{width: 160, height: 120, fx: 150, fy: 150, cx: 79.5, cy: 59.5}}
trajectory: {{type: orbit, frames: {frames}, center: [0, 0, 0], radius: {radius}, height: {height}, turns: 1.0}}
"""


Y_UP_TO_Z_UP = (0.7071067811865476, 0.7071067811865476, 0.0, 0.0)  # +90 degrees about x, wxyz


def render(tmp: Path, mesh: Path, scale=1.0, t=(0, 0, 0), q=(1.0, 0.0, 0.0, 0.0), frames=12, radius=0.8,
           height=0.3) -> Path:
    from pipeline.render.job import render_sequence

    scene = tmp / "scene.yaml"
    scene.write_text(SCENE.format(mesh=mesh, scale=scale, t=list(t), q=list(q), frames=frames, radius=radius,
                                  height=height))
    return render_sequence(scene, tmp / "seq", video=False)


@pytest.fixture(scope="module")
def box_sequence(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("box")
    box = trimesh.creation.box(extents=2 * BOX_HALF)
    box.visual.vertex_colors = [200, 120, 40, 255]
    box.export(tmp / "box.ply")
    return render(tmp, tmp / "box.ply")


def assert_no_prose(metrics: dict) -> None:
    """Every string in metrics.json is a path, a file name or a code: no sentences."""
    def strings(value, key=""):
        if isinstance(value, dict):
            for k, v in value.items():
                yield from strings(v, k)
        elif isinstance(value, list):
            for v in value:
                yield from strings(v, key)
        elif isinstance(value, str):
            yield key, value

    paths = {"sequence", "scene_file", "scene", "intrinsics"}
    for key, value in strings(metrics):
        assert key in paths or re.fullmatch(r"[a-z0-9_.]+", value), (key, value)


@pytest.mark.render
def test_cli_writes_cloud_voxels_mesh_metrics_and_picture(box_sequence, capsys):
    assert main(["reconstruct", str(box_sequence), "--voxel", "0.01", "--normals", "--obj"]) == 0
    out = box_sequence / "reconstruction"
    assert {"cloud.ply", "voxels.npz", "voxel_centres.ply", "mesh.ply", "mesh.obj", "metrics.json",
            "error.png"} <= {p.name for p in out.iterdir()}
    mesh = trimesh.load(out / "mesh.ply", process=False)
    # 12 coarse views of 16-bit PNG depth: a fifth of a voxel (the in-memory test above asks a tenth).
    assert np.median(np.abs(box_distance(mesh.vertices))) < 0.2 * 0.01
    cloud = read_ply(out / "cloud.ply")
    assert cloud.normals is not None and cloud.colors is not None
    with np.load(out / "voxels.npz") as v:
        assert float(v["voxel_size"]) == 0.01 and v["occupancy"].sum() == len(cloud.points)
        np.testing.assert_allclose(v["origin"], v["offset"] * 0.01)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["options"]["voxel_size"] == 0.01 and metrics["options"]["normals"] is True
    assert metrics["options"]["obj"] is True and metrics["options"]["truncation"] is None
    assert_no_prose(metrics)
    ev = metrics["evaluation"]["mesh"]
    assert ev["fscore"] > 0.98 and ev["tau_mm"] == pytest.approx(20.0)
    depth = metrics["evaluation"]["mesh_depth"]["summary"]
    # Re-rendered: a silhouette band of about a pixel differs (edges bevelled by up to half a voxel).
    assert depth["iou_mean"] > 0.93 and depth["median_mm"] < 1.0
    assert "wrote" in capsys.readouterr().err


@pytest.mark.render
def test_real_mesh_reconstructs_with_99_percent_of_vertices_within_two_voxels(tmp_path, shared_meshes):
    from pipeline.reconstruct.job import reconstruct_sequence

    seq = render(tmp_path, shared_meshes / "stanford-bunny.obj", t=(0.017, 0.0, -0.11), q=Y_UP_TO_Z_UP, frames=16,
                 radius=0.35, height=0.15)
    h = 0.002
    result = reconstruct_sequence(seq, ReconstructOptions(voxel_size=h, evaluate=False))
    mesh = trimesh.load(result.out_dir / "mesh.ply", process=False)
    source = trimesh.load(shared_meshes / "stanford-bunny.obj", force="mesh")
    R = trimesh.transformations.quaternion_matrix(Y_UP_TO_Z_UP)  # trimesh: wxyz too
    R[:3, 3] = (0.017, 0.0, -0.11)
    source.apply_transform(R)
    # Accuracy: reconstructed vertices near the source surface.
    acc = SurfaceDistance(source)(mesh.vertices)
    assert np.mean(acc < 2 * h) > 0.99
    # Completeness over the source vertices some camera saw (trimesh/embree ray casting decides).
    from pipeline.formats.sequence import read_sequence

    poses = read_sequence(seq).T_world_cam
    seen = np.zeros(len(source.vertices), bool)
    for T in poses:
        dirs = source.vertices - T[:3, 3]
        dist = np.linalg.norm(dirs, axis=1)
        locs, ray_idx, _ = source.ray.intersects_location(np.repeat(T[:3, 3][None], len(dirs), 0),
                                                          dirs / dist[:, None], multiple_hits=False)
        first = np.full(len(dirs), np.inf)
        first[ray_idx] = np.linalg.norm(locs - T[:3, 3], axis=1)
        seen |= first > dist - 1e-4
    comp = SurfaceDistance(mesh)(source.vertices[seen])
    assert seen.mean() > 0.5 and np.mean(comp < 2 * h) > 0.99


@pytest.mark.parametrize("args, message", [
    (["--voxel", "0"], "--voxel: must be a number > 0"),
    (["--voxel", "-0.01"], "--voxel: must be a number > 0"),
    (["--voxel", "1e-6"], "GB of memory available"),
])
@pytest.mark.render
def test_bad_voxel_sizes_exit_2_with_one_line_and_write_nothing(box_sequence, tmp_path, capsys, args, message):
    out = tmp_path / "recon"
    assert main(["reconstruct", str(box_sequence), "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not out.exists()


def test_all_zero_depth_and_an_empty_sequence_exit_2(tmp_path, capsys):
    from pipeline.formats.sequence import SequenceWriter

    intr = Intrinsics(16, 12, 14.0, 14.0, 7.5, 5.5)
    writer = SequenceWriter(tmp_path / "zeros", intr)
    for i in range(3):
        writer.write_frame(i, np.zeros((12, 16, 3), np.uint8), np.zeros((12, 16), np.float32))
    writer.finish(np.arange(3) / 30, ring_poses(3, 1.0))
    assert main(["reconstruct", str(tmp_path / "zeros")]) == 2
    err = capsys.readouterr().err.strip()
    assert "all depth is zero" in err and "\n" not in err
    assert not (tmp_path / "zeros" / "reconstruction").exists()

    empty = tmp_path / "empty"
    empty.mkdir()
    for name in ("groundtruth.txt", "rgb.txt", "depth.txt", "associations.txt"):
        (empty / name).write_text("# empty\n")
    (empty / "camera.json").write_text(json.dumps(intr.to_dict()))
    assert main(["reconstruct", str(empty)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("camloop: ") and "\n" not in err
    assert not (empty / "reconstruction").exists()


@pytest.mark.render
def test_skipping_blocks_by_depth_tiles_changes_no_voxel(box_views, monkeypatch):
    """The per-tile culling is an optimisation only: with it disabled every voxel is bit-identical."""
    import pipeline.reconstruct.tsdf as tsdf_module

    intr, poses, frames = box_views
    h = 0.02
    results = []
    real = tsdf_module._depth_tiles
    for disable in (False, True):
        if disable:

            def never_cull(z):
                tile_max, tile_empty = real(z)
                return np.full_like(tile_max, 1e9), np.ones_like(tile_empty)

            monkeypatch.setattr(tsdf_module, "_depth_tiles", never_cull)
        for empty_is_free in (False, True):
            vol = TSDFVolume.dense(-2 * BOX_HALF, 2 * BOX_HALF, h, empty_is_free=empty_is_free)
            for T, f in zip(poses[::4], frames[::4]):
                vol.integrate(f.depth, intr, T, f.color)
            results.append((vol.tsdf, vol.weight, vol.color, vol.free))
    for culled, full in zip(results[:2], results[2:]):
        for a, b in zip(culled, full):
            np.testing.assert_array_equal(a, b)


@pytest.mark.render
def test_products_and_timings_follow_the_method(box_sequence, tmp_path, capsys):
    voxels = tmp_path / "voxels"
    assert main(["reconstruct", str(box_sequence), "--voxel", "0.02", "--method", "voxels", "--out", str(voxels)]) == 0
    metrics = json.loads((voxels / "metrics.json").read_text())
    assert {"cloud", "voxels"} <= set(metrics["evaluation"]) and "mesh" not in metrics["evaluation"]
    assert "mesh_depth" not in metrics["evaluation"] and "marching_cubes_s" not in metrics["timings_s"]
    assert metrics["sizes"]["mesh_vertices"] is None and metrics["sizes"]["occupied_voxels"] > 0
    assert metrics["settings"]["tsdf_layout"] is None and not (voxels / "mesh.ply").exists()
    assert_no_prose(metrics)

    points = tmp_path / "points"
    assert main(["reconstruct", str(box_sequence), "--voxel", "0.02", "--method", "points", "--no-eval",
                 "--out", str(points)]) == 0
    metrics = json.loads((points / "metrics.json").read_text())
    assert metrics["evaluation"] is None and metrics["evaluation_skipped"] == "not_requested"
    assert set(metrics["timings_s"]) == {"fusion_s", "tsdf_integration_s"}
    assert metrics["sizes"]["occupied_voxels"] is None and metrics["files"] == {"cloud": "cloud.ply"}
    assert metrics["options"]["method"] == "points" and metrics["options"]["evaluate"] is False
    capsys.readouterr()


@pytest.mark.render
def test_the_installed_command_line_runs_end_to_end_as_a_subprocess(box_sequence, tmp_path):
    """One real process: argument parsing, the job, the exit codes and the one-line messages."""
    env = dict(os.environ, PYOPENGL_PLATFORM="osmesa",
               PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))
    out = tmp_path / "e2e"
    command = [sys.executable, "-m", "pipeline", "reconstruct", str(box_sequence), "--voxel", "0.02", "--no-eval",
               "--layout", "sparse", "--out", str(out)]
    done = subprocess.run(command, capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip().splitlines()[-1] == f"camloop: wrote {out}"
    assert {"cloud.ply", "voxels.npz", "mesh.ply", "metrics.json"} <= {p.name for p in out.iterdir()}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["settings"]["tsdf_layout"] == "sparse" and metrics["sizes"]["mesh_faces"] > 0
    again = subprocess.run(command, capture_output=True, text=True, env=env)
    assert again.returncode == 2
    assert again.stderr.strip() == f"camloop: {out}: output folder is not empty; pass --overwrite to replace it"
