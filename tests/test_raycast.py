"""DepthCaster: the scan-converted whole frame and the per-ray back ends against independent oracles.

The oracle of "which triangle does the ray hit first" is trimesh's pure-numpy Moller-Trumbore
(``trimesh.ray.ray_triangle``, float64); the oracle of the depth is a 3x3 barycentric solve per ray.
"""
from __future__ import annotations

import numba
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from trimesh.ray.ray_triangle import RayMeshIntersector

from pipeline.compare.raycast import DepthCaster, available_backends
from pipeline.compare.scan import scan_layout
from pipeline.geometry.camera import Intrinsics, look_at
from pipeline.geometry.conventions import pixel_rays

SMALL = Intrinsics(64, 48, 52.0, 52.0, 31.5, 23.5)
BACKENDS = available_backends()


def _oracle(mesh: trimesh.Trimesh, T: np.ndarray, dirs_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,) z and (N,) face of the first hit by trimesh's float64 intersector; z from a barycentric solve."""
    R, o = T[:3, :3], T[:3, 3]
    oracle = RayMeshIntersector(trimesh.Trimesh(mesh.vertices, mesh.faces, process=False))
    face = oracle.intersects_first(np.broadcast_to(o, dirs_cam.shape), dirs_cam @ R.T)
    z = np.zeros(len(dirs_cam))
    hit = np.flatnonzero(face >= 0)
    a, b, c = np.moveaxis((mesh.vertices[mesh.faces[face[hit]]] - o) @ R, 1, 0)   # camera frame, (M, 3) each
    # a + l1 (b - a) + l2 (c - a) = s d: the hit's depth is s (d has unit z).
    system = np.stack([b - a, c - a, -dirs_cam[hit]], axis=2)                     # (M, 3, 3), columns
    z[hit] = np.linalg.solve(system, -a[..., None])[:, 2, 0]
    return z, face


def _room_scene(rng: np.random.Generator) -> trimesh.Trimesh:
    """A closed box room with random boxes and spheres inside and a few big triangles, some of which
    reach behind the camera (across its plane)."""
    parts = [trimesh.creation.box((6, 5, 3))]
    for _ in range(4):
        box = trimesh.creation.box(rng.uniform(0.2, 1.0, 3))
        box.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
        box.apply_translation(rng.uniform([-2.5, -2, -1.2], [2.5, 2, 1.2]))
        parts.append(box)
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=rng.uniform(0.2, 0.6))
    parts.append(sphere.apply_translation(rng.uniform([-2, -1.5, -1], [2, 1.5, 1])))
    big = rng.uniform([-2.8, -2.3, -1.4], [2.8, 2.3, 1.4], size=(3, 3, 3))
    parts.append(trimesh.Trimesh(big.reshape(-1, 3), np.arange(9).reshape(3, 3), process=False))
    return trimesh.util.concatenate(parts)


@pytest.mark.slow
@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_scanned_frame_is_the_first_hit_of_every_pixel_ray(seed):
    rng = np.random.default_rng(seed)
    mesh = _room_scene(rng)
    eye = rng.uniform([-2, -1.5, -0.8], [2, 1.5, 0.8])
    T = look_at(eye, eye + rng.normal(size=3), up=rng.normal(size=3))
    z, face = DepthCaster(mesh, SMALL).cast_with_faces(T)
    z_ref, face_ref = _oracle(mesh, T, pixel_rays(SMALL))
    z, face = z.ravel(), face.ravel()
    assert (face >= 0).all()                       # inside a closed room every ray hits
    # A ray through a shared edge may name either triangle; anywhere else the triangle is the oracle's.
    assert (face != face_ref).mean() < 0.01
    assert np.allclose(z, z_ref, rtol=0, atol=1e-9)


@pytest.mark.slow
@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_scanned_frame_of_a_triangle_soup_in_open_space_is_the_first_hit_or_a_miss(seed):
    # Random triangles around the camera (some behind it, some across its plane, slivers), no walls.
    rng = np.random.default_rng(seed)
    n = 60
    centres = rng.normal(size=(n, 1, 3)) * 2.0
    tris = centres + rng.normal(size=(n, 3, 3)) * rng.choice([0.05, 0.5, 3.0], size=(n, 1, 1))
    mesh = trimesh.Trimesh(tris.reshape(-1, 3), np.arange(3 * n).reshape(n, 3), process=False)
    T = look_at([0.0, 0.0, 0.0], rng.normal(size=3), up=rng.normal(size=3))
    z, face = DepthCaster(mesh, SMALL).cast_with_faces(T)
    z_ref, face_ref = _oracle(mesh, T, pixel_rays(SMALL))
    z, face = z.ravel(), face.ravel()
    assert ((face >= 0) != (face_ref >= 0)).mean() < 0.005          # rays grazing an edge may differ
    both = (face >= 0) & (face_ref >= 0)
    same = both & (face == face_ref)
    assert same.sum() >= 0.99 * both.sum()
    assert np.allclose(z[same], z_ref[same], rtol=0, atol=1e-9)


def test_triangle_across_the_camera_plane_is_scanned_where_it_is_in_front():
    # A floor triangle that reaches far behind the camera: z = h / y where the ray meets it, inside.
    h = 0.7
    floor = trimesh.Trimesh([[-50.0, h, -3.0], [50.0, h, -3.0], [0.0, h, 40.0]], [[0, 1, 2]], process=False)
    z = DepthCaster(floor, SMALL).cast(np.eye(4)).ravel()
    rays = pixel_rays(SMALL)
    y = rays[:, 1]
    z_plane = np.where(y > 0, h / np.where(y > 0, y, 1.0), 0.0)
    inside = z_plane * rays[:, 0]                  # the hit's x, tested against the triangle's sides
    inside = (y > 0) & (z_plane <= 40.0) & (np.abs(inside) <= 50.0 * (40.0 - z_plane) / 43.0)
    assert inside.sum() > 500 and (~inside).sum() > 500
    assert np.array_equal(z > 0, inside)
    assert np.allclose(z[inside], z_plane[inside], rtol=1e-12)


def test_degenerate_and_edge_on_triangles_are_never_hit():
    # Row v = 24 of this camera has y = 0: its rays lie in the plane y = 0 of the second triangle.
    intr = Intrinsics(64, 48, 52.0, 52.0, 31.5, 24.0)
    mesh = trimesh.Trimesh([[0, 0, 2.0], [1, 0.5, 2.0], [2, 1.0, 2.0],         # collinear: zero area
                            [-9, 0, 1.0], [9, 0, 1.0], [0, 0, 9.0]],            # the plane y = 0
                           [[0, 1, 2], [3, 4, 5]], process=False)
    assert (pixel_rays(intr).reshape(48, 64, 3)[24, :, 1] == 0).all()
    z, face = DepthCaster(mesh, intr).cast_with_faces(np.eye(4))
    assert (z == 0).all() and (face == -1).all()


def test_coincident_triangles_resolve_to_the_lower_index_whatever_the_thread_count():
    quad = trimesh.Trimesh([[-9, -9, 2.0], [9, -9, 2.0], [9, 9, 2.0], [-9, 9, 2.0]], [[0, 1, 2], [0, 2, 3]])
    faces = np.vstack([quad.faces[:, ::-1], quad.faces] * 3000)              # > one thread's share
    mesh = trimesh.Trimesh(quad.vertices, faces, process=False)
    caster = DepthCaster(mesh, SMALL)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        z1, f1 = caster.cast_with_faces(np.eye(4))
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        z2, f2 = caster.cast_with_faces(np.eye(4))
    finally:
        numba.set_num_threads(before)
    assert np.array_equal(z1, z2) and np.array_equal(f1, f2)
    assert set(np.unique(f1)) <= {0, 1}
    assert np.allclose(z1, 2.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_scanned_frame_and_cast_rays_agree_to_the_bit_on_the_same_triangle(backend):
    rng = np.random.default_rng(7)
    mesh = _room_scene(rng)
    T = look_at([-1.5, -1.0, 0.5], [1.0, 1.0, -0.3])
    caster = DepthCaster(mesh, SMALL, backend)
    z, face = caster.cast_with_faces(T)
    z_r, face_r = caster.cast_dirs(T, caster.dirs_cam)
    same = face.ravel() == face_r
    assert same.mean() > 0.99
    assert np.array_equal(z.ravel()[same], z_r[same])


@pytest.mark.slow
def test_skewed_pinhole_is_scanned_and_distortion_is_not():
    skewed = Intrinsics(64, 48, 52.0, 50.0, 31.5, 23.5, skew=3.0)
    distorted = Intrinsics(64, 48, 52.0, 52.0, 31.5, 23.5, distortion=(-0.2, 0.05, 0.0, 0.0))
    assert scan_layout(pixel_rays(skewed), 64, 48) is not None
    assert scan_layout(pixel_rays(SMALL), 64, 48) is not None
    assert scan_layout(pixel_rays(distorted), 64, 48) is None
    mesh = _room_scene(np.random.default_rng(11))
    T = look_at([0.5, -1.0, 0.2], [-1.0, 1.5, 0.0])
    z, _ = DepthCaster(mesh, skewed).cast_with_faces(T)
    z_ref, _ = _oracle(mesh, T, pixel_rays(skewed))
    assert np.allclose(z.ravel(), z_ref, rtol=0, atol=1e-9)


@pytest.mark.skipif("embree" not in BACKENDS, reason="embreex not installed")
def test_embree_rays_split_over_threads_give_the_one_thread_result():
    mesh = _room_scene(np.random.default_rng(5))
    caster = DepthCaster(mesh, Intrinsics(320, 240, 260.0, 260.0, 159.5, 119.5, distortion=(-0.1, 0.0, 0.0, 0.0)),
                         "embree")
    T = look_at([0.3, 0.2, 0.1], [1.0, -1.0, 0.3])
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        z1, f1 = caster.cast_with_faces(T)
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        z2, f2 = caster.cast_with_faces(T)
    finally:
        numba.set_num_threads(before)
    assert np.array_equal(z1, z2) and np.array_equal(f1, f2)
    assert (f1 >= 0).mean() > 0.99
