"""The evaluation's exact geometry: BVH closest points and rays, the binned nearest-point search."""
from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from pipeline.compare.raycast import DepthCaster
from pipeline.geometry.camera import Intrinsics, look_at
from pipeline.reconstruct.bvh import TriangleBVH, split_long_triangles
from pipeline.reconstruct.evaluate import mesh_area, nearest_binned_distance
from pipeline.reconstruct.voxels import pack_keys, voxel_downsample, voxel_indices


def _brute_closest(triangles: np.ndarray, points: np.ndarray) -> np.ndarray:
    return np.array([np.linalg.norm(trimesh.triangles.closest_point(triangles, np.repeat(p[None], len(triangles), 0))
                                    - p, axis=1).min() for p in points])


def _room_like_mesh() -> trimesh.Trimesh:
    """A big box (walls of two triangles each, seen from inside) around a finely tessellated sphere."""
    walls = trimesh.creation.box(extents=(6.0, 4.0, 2.5))
    walls.invert()
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.4)
    ball.apply_translation((0.5, -0.3, -0.2))
    return trimesh.util.concatenate([walls, ball])


def test_bvh_closest_points_are_the_exact_minimum_over_all_triangles_near_and_far():
    mesh = _room_like_mesh()
    bvh = TriangleBVH(mesh.vertices, mesh.faces)
    rng = np.random.default_rng(3)
    points = np.r_[mesh.sample(200, seed=4) + rng.normal(0, 0.01, (200, 3)), rng.uniform(-4, 4, (60, 3))]
    dist, face, closest = bvh.query(points)
    np.testing.assert_allclose(dist, _brute_closest(mesh.triangles, points), rtol=0, atol=1e-12)
    # the face returned holds the closest point, and the point is that far
    np.testing.assert_allclose(np.linalg.norm(points - closest, axis=1), dist, atol=1e-12)
    on_face = trimesh.triangles.points_to_barycentric(mesh.triangles[face], closest)
    assert np.all(on_face > -1e-9)


def test_splitting_long_triangles_covers_each_triangle_exactly():
    mesh = _room_like_mesh()
    v, f, parent = split_long_triangles(np.asarray(mesh.vertices), np.asarray(mesh.faces), 0.5)
    assert len(f) > len(mesh.faces) and np.linalg.norm(v[f[:, 1]] - v[f[:, 0]], axis=1).max() <= 0.5
    np.testing.assert_allclose(np.bincount(parent, weights=trimesh.triangles.area(v[f])), mesh.area_faces, rtol=1e-12)
    np.testing.assert_allclose(mesh_area(v, f), mesh.area, rtol=1e-12)


def test_signed_distance_is_negative_behind_the_winding():
    ball = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    bvh = TriangleBVH(ball.vertices, ball.faces)
    directions = ball.sample(100, seed=1)
    signed = bvh.signed_distance(np.r_[0.9 * directions, 1.1 * directions])
    assert np.all(signed[:100] < 0) and np.all(signed[100:] > 0)


def test_bvh_rays_hit_what_the_compare_tool_s_caster_hits_at_the_same_depth():
    mesh = _room_like_mesh()
    intr = Intrinsics(80, 60, 70.0, 70.0, 39.5, 29.5)
    T = look_at(np.array([-2.0, 1.0, 0.3]), np.array([0.5, -0.3, -0.2]))
    want = DepthCaster(mesh, intr).cast(T).ravel()
    from pipeline.geometry.conventions import pixel_rays

    t, face = TriangleBVH(mesh.vertices, mesh.faces).cast(T[:3, 3], pixel_rays(intr) @ T[:3, :3].T)
    assert np.all(face >= 0) and np.all(want > 0)
    np.testing.assert_allclose(t, want, rtol=0, atol=1e-9)  # the ray parameter is z for (x, y, 1) rays


def test_binned_nearest_point_equals_a_kd_tree_query():
    rng = np.random.default_rng(5)
    h = 0.01
    pts = rng.normal(size=(50000, 3))
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    mean, _ = voxel_downsample(pts, h)
    ijk = voxel_indices(mean, h)
    order = np.argsort(pack_keys(ijk))
    queries = rng.normal(size=(20000, 3))
    queries *= rng.uniform(0.9, 1.1, (20000, 1)) / np.linalg.norm(queries, axis=1, keepdims=True)
    got = nearest_binned_distance(queries, ijk[order], mean[order], h)
    np.testing.assert_array_equal(got, cKDTree(mean).query(queries)[0])
