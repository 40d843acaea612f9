"""The face-ID pass and the surface channels it gives, against independent oracles (issue 12).

The face-ID pass covers exactly the pixels the colour pass's depth covers and names the triangle the
ray cast hits; the exact surface depth from it lies within the 24-bit depth buffer's steps of the
rendered depth; normals match trimesh's face normals; through a lens each pixel gets the triangle its
own ray meets; the flow kernel projects like the camera model (distortion included); shading normals
interpolate a sphere's normals; the numba encoder writes the numpy rule's bytes.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from pipeline.compare.raycast import DepthCaster
from pipeline.formats.channels import encode_normals
from pipeline.geometry.camera import Intrinsics, look_at, project_points_cam
from pipeline.render.renderer import Renderer, depth_resolution
from pipeline.render.rig import SensorModel
from pipeline.render.surface import (
    encode_normal_image,
    flow_between,
    geometric_normals,
    shading_normals,
    surface_depth,
)
from pipeline.scene import Scene

INTR = Intrinsics(width=96, height=72, fx=80.0, fy=80.0, cx=47.5, cy=35.5)


def _meshes() -> list[trimesh.Trimesh]:
    floor = trimesh.creation.box(extents=[4, 4, 0.02])
    floor.apply_translation([0, 0, -0.01])
    box = trimesh.creation.box(extents=[0.5, 0.4, 0.6])
    box.apply_translation([0.3, -0.2, 0.3])
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.3)
    ball.apply_translation([-0.4, 0.4, 0.3])
    return [floor, box, ball]


def _poses() -> list[np.ndarray]:
    return [look_at([2.0, -0.5, 1.0], [0, 0, 0.3]), look_at([1.9, 0.1, 1.1], [0, 0, 0.3])]


@pytest.mark.render
def test_face_ids_cover_the_depth_exactly_and_name_the_ray_cast_triangle():
    meshes = _meshes()
    scene = Scene.from_meshes(meshes, INTR)
    caster = DepthCaster(scene.world_mesh(), INTR)
    with Renderer(scene, INTR, outputs=("normal",)) as renderer:
        for T in _poses():
            result = renderer.render(T)
            assert np.array_equal(result.face >= 0, result.depth > 0)
            z_ray, face_ray = caster.cast_with_faces(T)
            assert (result.face == face_ray).mean() > 0.995
            # The exact depth on the rasteriser's triangle is within the depth buffer's steps of the render.
            z = surface_depth(result.face, renderer.triangles, T, INTR)
            hit = result.depth > 0
            assert np.all(np.abs(z[hit] - result.depth[hit]) <= 4 * depth_resolution(z[hit]) + 1e-6)
            same = result.face == face_ray
            assert np.abs(z[same & hit] - z_ray[same & hit]).max() < 1e-9
            # Normals: trimesh's face normals, in the camera frame, facing the camera.
            normals = trimesh.util.concatenate(meshes).face_normals[result.face[hit]] @ T[:3, :3]
            rays = np.stack([*np.meshgrid((np.arange(96) - 47.5) / 80.0, (np.arange(72) - 35.5) / 80.0),
                             np.ones((72, 96))], axis=2)[hit]
            normals *= np.where(np.einsum("ij,ij->i", normals, rays) > 0, -1.0, 1.0)[:, None]
            assert np.abs(result.normal[hit] - normals).max() < 1e-6
            assert np.array_equal(result.normal[~hit], np.zeros(((~hit).sum(), 3), np.float32))


@pytest.mark.render
def test_back_faces_culled_in_the_face_pass_as_in_colour():
    scene = Scene.from_meshes(_meshes(), INTR)
    with Renderer(scene, INTR, culling="back", outputs=("flow",)) as renderer:
        result = renderer.render(look_at([0.3, -0.2, 0.3], [1.0, 0.0, 0.3]))    # inside the box
        assert np.array_equal(result.face >= 0, result.depth > 0)


@pytest.mark.render
def test_through_a_lens_each_pixel_gets_the_triangle_its_own_ray_meets():
    lens = dataclasses.replace(INTR, distortion=(-0.25, 0.06, 0.001, -0.001))
    scene = Scene.from_meshes(_meshes(), lens)
    caster = DepthCaster(scene.world_mesh(), lens)
    T = _poses()[0]
    _, face_ray = caster.cast_with_faces(T)
    with Renderer(scene, lens, sensor=SensorModel(), outputs=("normal",)) as renderer:
        faces = renderer.render(T).face
        wide = renderer._face_view.faces(T)
        nearest = renderer._color_lens.labels((wide + 1).astype(np.float32)).astype(np.int64) - 1
    seen = face_ray >= 0
    resolved, resampled = (faces == face_ray)[seen].mean(), (nearest == face_ray)[seen].mean()
    assert resolved > 0.995 and resolved > resampled + 0.01       # the rest: silhouettes, slivers


def test_the_flow_kernel_projects_like_the_camera_model_with_distortion():
    lens = dataclasses.replace(INTR, distortion=(-0.2, 0.05, 0.001, -0.002, 0.01))
    scene = Scene.from_meshes(_meshes(), lens)
    from pipeline.render.faces import SceneTriangles

    triangles = SceneTriangles.from_scene(scene)
    caster = DepthCaster(scene.world_mesh(), lens)
    T0, T1 = _poses()
    z0, f0 = caster.cast_with_faces(T0)
    _, f1 = caster.cast_with_faces(T1)
    flow, valid = flow_between(f0, T0, f1, T1, triangles, lens)
    hit = f0.reshape(-1) >= 0
    p = z0.reshape(-1)[hit, None] * caster.dirs_cam[hit]
    T_rel = np.linalg.inv(T1) @ T0
    uv, _ = project_points_cam(p @ T_rel[:3, :3].T + T_rel[:3, 3], lens)
    pixels = np.flatnonzero(hit)
    expected = uv - np.stack([pixels % 96, pixels // 96], axis=1)
    assert np.abs(flow.reshape(-1, 2)[hit] - expected).max() < 1e-4          # float32 storage of ~20 px
    assert (flow.reshape(-1, 2)[~hit] == 1e10).all() and not valid.reshape(-1)[~hit].any()
    assert valid.reshape(-1)[hit].mean() > 0.6


def test_shading_normals_interpolate_a_sphere_and_face_the_camera():
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.5)
    scene = Scene.from_meshes([ball], INTR)
    from pipeline.render.faces import SceneTriangles

    triangles = SceneTriangles.from_scene(scene)
    caster = DepthCaster(scene.world_mesh(), INTR)
    T = look_at([1.6, 0.3, 0.4], [0, 0, 0])
    z, face = caster.cast_with_faces(T)
    hit = face >= 0
    points = z[hit][:, None] * caster.dirs_cam[hit.reshape(-1)]
    true = points @ T[:3, :3].T + T[:3, 3]
    true = (true / np.linalg.norm(true, axis=1, keepdims=True)) @ T[:3, :3]      # the sphere's normal, camera frame

    def error(normals):
        return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", normals[hit], true), -1, 1)))

    smooth, flat = error(shading_normals(face, triangles, T, INTR)), error(geometric_normals(face, triangles, T))
    assert np.median(smooth) < 0.25 * np.median(flat) and smooth.max() < 3.0
    # Seen from inside, the same surface's normals turn toward the camera too.
    T_in = look_at([0.0, 0.0, 0.0], [1.0, 0.2, 0.1])
    _, face_in = caster.cast_with_faces(T_in)
    inner = shading_normals(face_in, triangles, T_in, INTR)[face_in >= 0]
    assert (inner[:, 2] < 0).mean() > 0.99


def test_the_numba_encoder_writes_the_numpy_rule_bit_for_bit():
    rng = np.random.default_rng(5)
    n = rng.normal(size=(40, 50, 3)).astype(np.float32)
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    n[0, :5] = 0.0
    n[1, 0] = (0.0, 1.0, -1.0)                                     # 32767.5: the tie rounds to even
    n[1, 1] = (np.float32(2.5 / 32767.5 - 1.0), 0.0, 0.0)
    assert np.array_equal(encode_normal_image(n), encode_normals(n))
