"""pipeline.render.renderer: depth is exact z, pixels land where camera.project says, masks, textures, lights.

Oracles: analytic ray-plane and ray-sphere geometry, pipeline.geometry.camera.project/unproject (OpenCV
pinhole, independently tested in test_camera), trimesh ray casting (embree) and the mesh's own
texture image sampled at the ray hit's UV.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.geometry import conventions
from pipeline.geometry.camera import Intrinsics, look_at, pixel_grid, project, unproject
from pipeline.geometry.transforms import invert_transform, transform_points
from pipeline.render.renderer import Renderer, depth_resolution
from pipeline.render.rig import SensorModel
from pipeline.scene import Scene, SceneLight, load_scene

pytestmark = pytest.mark.render  # every test here renders (pyrender + OSMesa)

REPO = Path(__file__).resolve().parents[1]
INTR = Intrinsics(160, 120, 150.0, 150.0, 79.5, 59.5)
# A camera pose that is not the identity, so the OpenCV -> OpenGL pose conversion is exercised.
T_WORLD_CAM = look_at([0.3, -1.2, 0.8], [1.0, 2.0, 0.5])


def _quad_world(uv_corners, z, intr=INTR, T_world_cam=T_WORLD_CAM) -> trimesh.Trimesh:
    """Two triangles at camera depth ``z`` whose corners image at ``uv_corners`` (4, 2)."""
    corners_cam = unproject(np.asarray(uv_corners, dtype=np.float64), np.full(4, float(z)), intr)
    return trimesh.Trimesh(transform_points(T_world_cam, corners_cam), [[0, 1, 2], [0, 2, 3]], process=False)


def _rectangle(u0, v0, u1, v1):
    return [[u0, v0], [u1, v0], [u1, v1], [u0, v1]]


def _depth_tolerance(z, T_world_cam, mesh, znear=0.01, zfar=100.0):
    """Four 24-bit depth steps plus the float32 vertex transform: 16 ulp of the coordinates' size.

    The GPU computes ``P V M x`` in float32, so the camera-frame z of a vertex carries a rounding
    error of a few ulp of the world coordinates (camera and mesh distance from the origin).
    """
    scale = np.linalg.norm(T_world_cam[:3, 3]) + np.linalg.norm(mesh.vertices, axis=1).max()
    return 4 * depth_resolution(z, znear, zfar) + 16 * 2.0**-24 * scale


# ----------------------------------------------------------------------------- depth


def test_fronto_parallel_plane_at_2m_renders_to_2m_within_1e_5():
    # znear 0.1: the depth tolerance at 2 m is under 1e-5 m (four 24-bit steps are 9.6e-6 m, and
    # the float32 term is small near the origin); the pixel set is the one whose centres lie
    # inside the projected rectangle (edges at .25: no rasterisation ties).
    mesh = _quad_world(_rectangle(20.25, 15.25, 140.25, 100.25), 2.0)
    assert 4 * depth_resolution(2.0, 0.1, 100.0) < 1e-5
    with Renderer([mesh], INTR, znear=0.1) as renderer:
        depth = renderer.render(T_WORLD_CAM).depth
    expected = np.zeros((120, 160), bool)
    expected[16:101, 21:141] = True
    np.testing.assert_array_equal(depth > 0, expected)
    assert depth.dtype == np.float32
    assert np.abs(depth[expected].astype(np.float64) - 2.0).max() < 1e-5


def test_fronto_parallel_plane_with_default_clipping_is_within_four_depth_steps():
    mesh = _quad_world(_rectangle(-5, -5, 170, 130), 2.0)
    with Renderer([mesh], INTR) as renderer:
        depth = renderer.render(T_WORLD_CAM).depth.astype(np.float64)
    assert (depth > 0).all()
    assert np.abs(depth - 2.0).max() <= _depth_tolerance(2.0, T_WORLD_CAM, mesh)


@settings(max_examples=20, deadline=None, derandomize=True)
@given(z0=st.floats(0.2, 20.0), tilt=st.tuples(st.floats(-0.8, 0.8), st.floats(-0.8, 0.8)))
def test_tilted_plane_depth_matches_ray_plane_intersection(z0, tilt):
    intr = Intrinsics(64, 48, 50.0, 50.0, 31.5, 23.5)
    normal = np.array([tilt[0], tilt[1], 1.0])
    normal /= np.linalg.norm(normal)
    through = np.array([0.0, 0.0, z0])
    # The plane patch just covers the view: its corners are where the corner rays (with margin) hit it.
    corner_rays = unproject(np.array(_rectangle(-8.0, -8.0, 71.0, 55.0)), np.ones(4), intr)
    corners_cam = corner_rays * ((normal @ through) / (corner_rays @ normal))[:, None]
    if not ((corners_cam[:, 2] > 0.05) & (corners_cam[:, 2] < 90.0)).all():
        return  # the patch would be clipped by the near/far planes: not this test's subject
    T = look_at([1.0, 2.0, 3.0], [0.0, 0.0, 0.0])
    mesh = trimesh.Trimesh(transform_points(T, corners_cam), [[0, 1, 2], [0, 2, 3]], process=False)
    with Renderer([mesh], intr) as renderer:
        depth = renderer.render_depth(T).astype(np.float64).reshape(-1)
    rays = unproject(pixel_grid(64, 48), np.ones(64 * 48), intr)
    z_true = (normal @ through) / (rays @ normal)                 # ray-plane intersection depth
    assert (depth > 0).all()
    assert (np.abs(depth - z_true) <= _depth_tolerance(z_true, T, mesh)).all()


def test_icosphere_depth_backprojects_onto_the_sphere_within_the_facet_sagitta():
    radius, centre = 0.5, np.array([0.4, 0.9, 0.6])
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=radius)
    sphere.apply_translation(centre)
    # Vertices lie on the sphere, facets inside it: a facet with circumradius rho is at least
    # sqrt(r^2 - rho^2) from the centre (its plane's distance), so every surface point is in
    # [sqrt(r^2 - rho_max^2), r]. The sagitta r - sqrt(r^2 - rho_max^2) is the facet bulge.
    tri = sphere.triangles - centre
    a, b, c = (np.linalg.norm(tri[:, i] - tri[:, j], axis=1) for i, j in ((1, 2), (2, 0), (0, 1)))
    rho_max = (a * b * c / (4 * sphere.area_faces)).max()
    inner = np.sqrt(radius**2 - rho_max**2)
    T = look_at(centre + [1.6, -1.0, 0.7], centre)
    with Renderer([sphere], INTR) as renderer:
        depth = renderer.render(T).depth.astype(np.float64).reshape(-1)
    hit = depth > 0
    points_world = transform_points(T, unproject(pixel_grid(160, 120)[hit], depth[hit], INTR))
    dist = np.linalg.norm(points_world - centre, axis=1)
    ray_len = np.linalg.norm(unproject(pixel_grid(160, 120)[hit], np.ones(hit.sum()), INTR), axis=1)
    tol = _depth_tolerance(depth[hit], T, sphere) * ray_len
    assert hit.sum() > 2000                                        # the sphere fills a good part
    assert (dist >= inner - tol).all() and (dist <= radius + tol).all()
    assert radius - inner < 0.01 * radius                         # the bound is tight, not vacuous


# ----------------------------------------------------------------------------- pixels


def _edge_errors(depth: np.ndarray, uv_corners: np.ndarray) -> np.ndarray:
    """|projected edge - rendered silhouette boundary| for left, right, top, bottom (pixels).

    A pixel is drawn when its centre is inside the projected square, so the boundary between the
    last empty and the first covered pixel centre lies within half a pixel of the projected edge.
    """
    covered = depth > 0
    cols, rows = np.flatnonzero(covered.any(axis=0)), np.flatnonzero(covered.any(axis=1))
    boundary = np.array([cols[0] - 0.5, cols[-1] + 0.5, rows[0] - 0.5, rows[-1] + 0.5])
    projected = np.array([uv_corners[:, 0].min(), uv_corners[:, 0].max(),
                          uv_corners[:, 1].min(), uv_corners[:, 1].max()])
    return np.abs(projected - boundary)


def _render_square(u0, v0, u1, v1):
    mesh = _quad_world(_rectangle(u0, v0, u1, v1), 1.7)
    # The corners as pipeline.geometry.camera.project sees them (world -> extrinsic -> K).
    uv, _ = project(mesh.vertices, invert_transform(T_WORLD_CAM), INTR)
    with Renderer([mesh], INTR) as renderer:
        return renderer.render(T_WORLD_CAM).depth, uv


def test_projected_square_corners_match_rendered_silhouette_within_half_a_pixel():
    depth, uv = _render_square(40.25, 30.25, 100.25, 80.25)
    assert (_edge_errors(depth, uv) <= 0.5).all()


def test_silhouette_check_fails_if_pyrender_principal_point_lacks_the_half_pixel(monkeypatch):
    # The same render with the corner-origin conversion forgotten (cx, cy passed as they are):
    # everything moves by half a pixel and the edges at .25 land 0.75 px from the silhouette.
    def forgot_half_pixel(intr):
        return {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy}

    monkeypatch.setattr(conventions, "pyrender_camera_params", forgot_half_pixel)
    depth, uv = _render_square(40.25, 30.25, 100.25, 80.25)
    errors = _edge_errors(depth, uv)
    assert errors.max() > 0.5
    np.testing.assert_allclose(errors, 0.75, atol=1e-6)


@settings(max_examples=15, deadline=None, derandomize=True)
@given(u0=st.floats(5.0, 60.0), v0=st.floats(5.0, 45.0), w=st.floats(10.0, 80.0), h=st.floats(10.0, 60.0))
def test_silhouette_matches_projection_for_any_subpixel_placement(u0, v0, w, h):
    depth, uv = _render_square(u0, v0, min(u0 + w, 150.0), min(v0 + h, 110.0))
    assert (_edge_errors(depth, uv) <= 0.5 + 1e-6).all()


# ----------------------------------------------------------------------------- instance masks


def test_instance_mask_labels_each_mesh_and_the_nearest_wins():
    T = np.eye(4)                                   # world = camera frame here: +Z forward
    far = _quad_world(_rectangle(20.25, 20.25, 110.25, 100.25), 3.0, T_world_cam=T)
    near = _quad_world(_rectangle(80.25, 40.25, 140.25, 90.25), 1.5, T_world_cam=T)   # overlaps far
    alone = trimesh.creation.box(extents=(0.2, 0.2, 0.2))
    alone.apply_translation(unproject([[40.0, 108.0]], [2.0], INTR)[0])
    with Renderer([far, near, alone], INTR, segmentation=True) as renderer:
        result = renderer.render(T)
    inst, depth = result.instance, result.depth
    assert inst.dtype == np.uint16 and inst.shape == (120, 160)
    np.testing.assert_array_equal(inst > 0, depth > 0)
    assert inst[60, 50] == 1 and inst[60, 120] == 2 and inst[108, 40] == 3 and inst[5, 5] == 0
    overlap = np.zeros_like(inst, bool)
    overlap[41:91, 81:111] = True
    assert (inst[overlap] == 2).all()
    assert np.allclose(depth[inst == 1], 3.0, atol=1e-3) and np.allclose(depth[inst == 2], 1.5, atol=1e-3)
    assert result.color.shape == (120, 160, 3) and result.color.dtype == np.uint8


def test_render_without_segmentation_has_no_instance_mask_and_is_deterministic():
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.4)
    sphere.visual.vertex_colors = np.column_stack([np.linspace(0, 255, len(sphere.vertices)),
                                                   np.full(len(sphere.vertices), 120),
                                                   np.linspace(255, 0, len(sphere.vertices)),
                                                   np.full(len(sphere.vertices), 255)]).astype(np.uint8)
    T = look_at([1.5, 0.2, 0.4], [0, 0, 0])
    with Renderer([sphere], INTR) as first:
        a = first.render(T)
        b = first.render(T)
    with Renderer([sphere], INTR) as second:
        c = second.render(T)
    assert a.instance is None
    assert np.array_equal(a.color, b.color) and np.array_equal(a.color, c.color)
    assert np.array_equal(a.depth, c.depth)
    # Vertex colours show: red on one end of the gradient, blue on the other.
    drawn = a.color[a.depth > 0].astype(int)
    assert (drawn[:, 0] - drawn[:, 2]).max() > 60 and (drawn[:, 2] - drawn[:, 0]).max() > 60


# ----------------------------------------------------------------------------- real meshes


def _texture_colour_at_hits(mesh: trimesh.Trimesh, points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """RGB of the mesh's texture image at surface points (barycentric UV, nearest texel)."""
    bary = trimesh.triangles.points_to_barycentric(mesh.triangles[faces], points)
    uv = np.einsum("nk,nkj->nj", bary, mesh.visual.uv[mesh.faces[faces]])
    material = mesh.visual.material
    image = getattr(material, "baseColorTexture", None) or getattr(material, "image", None)
    texels = np.asarray(image.convert("RGB"), dtype=np.float64)
    h, w = texels.shape[:2]
    cols = np.clip(((uv[:, 0] % 1.0) * w).astype(int), 0, w - 1)
    rows = np.clip(((1.0 - uv[:, 1] % 1.0) * h).astype(int), 0, h - 1)   # trimesh UV: v up
    return texels[rows, cols]


@pytest.mark.parametrize("relpath, size", [("fuze/fuze.obj", 0.35), ("Duck.glb", 3.0)])
def test_real_textured_mesh_renders_texture_colours_and_ray_cast_depth(shared_meshes, tmp_path, relpath, size):
    mesh_path = shared_meshes / relpath
    if not mesh_path.exists():
        pytest.skip(f"{relpath} is not in ../shared/meshes")
    scene_file = tmp_path / "scene.yaml"
    scene_file.write_text(f"meshes: [{{path: {mesh_path}}}]\ncamera: {{width: 160, height: 120, fx: 150}}\n"
                          "trajectory: {keyframes: [{position: [1, 0, 0], look_at: [0, 0, 0]}]}\n")
    scene = load_scene(scene_file)
    mesh_world = scene.world_mesh()
    textured = scene.meshes[0].mesh               # T_world_mesh = I: mesh frame = world
    centre = mesh_world.bounds.mean(axis=0)
    uv = pixel_grid(160, 120)
    with Renderer(scene) as renderer:
        for angle in (0.0, 2.1, 4.2):               # three frames around the object
            eye = centre + size * np.array([np.cos(angle), np.sin(angle), 0.4])
            T = look_at(eye, centre)
            result = renderer.render(T)
            rays_world = unproject(uv, np.ones(len(uv)), scene.camera) @ T[:3, :3].T
            hits, ray_index, faces = mesh_world.ray.intersects_location(
                np.tile(T[:3, 3], (len(uv), 1)), rays_world, multiple_hits=False)
            z_cast = np.zeros(len(uv))
            z_cast[ray_index] = (hits - T[:3, 3]) @ T[:3, 2]
            depth = result.depth.reshape(-1).astype(np.float64)
            # Plausible depth: the same pixels covered and the same z (up to silhouette pixels).
            assert ((depth > 0) == (z_cast > 0)).mean() > 0.995
            both = (depth > 0) & (z_cast > 0)
            assert both.sum() > 500
            assert np.quantile(np.abs(depth[both] - z_cast[both]), 0.99) < 1e-3 * size
            # Texture colours: white lights scale the channels alike, so the rendered chromaticity
            # (r, g, b) / (r + g + b) follows the texture's at the hit points. (1) Overall: the
            # drawn colour is nearer the texture's than the texture's is to neutral grey (what an
            # untextured render would give). (2) Where the texture varies: each pixel is nearer
            # its own texel than a random other texel of the same view.
            texture = _texture_colour_at_hits(textured, hits, faces)
            drawn = result.color.reshape(-1, 3)[ray_index].astype(np.float64)
            chroma_tex = texture / np.maximum(texture.sum(axis=1, keepdims=True), 1.0)
            chroma_drawn = drawn / np.maximum(drawn.sum(axis=1, keepdims=True), 1.0)
            median_tex = np.median(chroma_tex, axis=0)
            assert (np.abs(np.median(chroma_drawn, axis=0) - median_tex).sum()
                    < 0.5 * np.abs(median_tex - 1.0 / 3.0).sum())
            other = np.random.default_rng(0).permutation(len(chroma_tex))
            if np.abs(chroma_tex - chroma_tex[other]).sum(axis=1).mean() > 0.2:   # e.g. fuze, not the duck
                matched = np.abs(chroma_drawn - chroma_tex).sum(axis=1).mean()
                assert matched < 0.5 * np.abs(chroma_drawn - chroma_tex[other]).sum(axis=1).mean()


def test_default_scene_every_frame_sees_geometry_with_texture():
    from pipeline.scene.trajectory import trajectory_from_spec

    scene = load_scene(REPO / "assets" / "default" / "scene.yaml")
    poses = trajectory_from_spec(scene.trajectory).T_world_cam
    room = next(m for m in scene.meshes if m.name == "room").world_mesh()
    inside = (poses[:, :3, 3] > room.bounds[0] + 0.3) & (poses[:, :3, 3] < room.bounds[1] - 0.3)
    assert inside.all()                       # the camera stays inside the closed room
    intr = scene.camera.resized(80, 60)
    seen = set()
    with Renderer(scene, intr, segmentation=True) as renderer:
        for T in poses:
            result = renderer.render(T)
            assert (result.depth > 0).all()                       # a closed room: no empty pixel
            assert result.color.astype(np.float64).std() > 20      # texture, not a flat colour
            seen.update(np.unique(result.instance).tolist())
    assert 0 not in seen and len(seen) >= 6


# ----------------------------------------------------------------------------- lights


def test_camera_light_moves_with_the_camera_and_world_light_stays():
    plane = trimesh.Trimesh([[-5, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0]], [[0, 1, 2], [0, 2, 3]])
    above = look_at([0.3, 0.2, 2.0], [0.0, 0.0, 0.0])
    below = look_at([0.3, 0.2, -2.0], [0.0, 0.0, 0.0])

    def brightness(light, T):
        scene = Scene.from_meshes([plane], INTR, lights=[light], ambient=(0, 0, 0))
        with Renderer(scene) as renderer:
            result = renderer.render(T)
        assert (result.depth > 0).all()                # the plane is seen from both sides
        return result.color.astype(np.float64).mean()

    headlight = SceneLight("directional", (1, 1, 1), 3.0, frame="camera", direction=(0, 0, 1))
    sun = SceneLight("directional", (1, 1, 1), 3.0, direction=(0, 0, -1))     # shines down on +Z side
    assert brightness(headlight, above) > 60 and brightness(headlight, below) > 60
    # The sun lights the +Z side only (pyrender's specular term leaks a little light to the back).
    assert brightness(sun, above) > 60 and brightness(sun, below) < 0.1 * brightness(sun, above)


def test_scene_without_lights_and_ambient_is_black_and_default_rig_is_not():
    box = trimesh.creation.box(extents=(1, 1, 1))
    T = look_at([2.0, -1.5, 1.2], [0, 0, 0])
    with Renderer(Scene.from_meshes([box], INTR, lights=[], ambient=(0, 0, 0))) as renderer:
        dark = renderer.render(T)
    with Renderer([box], INTR) as renderer:                         # default_lights()
        lit = renderer.render(T)
    covered = lit.depth > 0
    assert dark.color[covered].max() == 0
    assert lit.color[covered].min() > 30                             # every visible face is lit


# ----------------------------------------------------------------------------- interface


def test_importing_render_does_not_import_opengl():
    code = "import sys, pipeline.render.renderer; sys.exit(int('pyrender' in sys.modules or 'OpenGL' in sys.modules))"
    assert subprocess.run([sys.executable, "-c", code], cwd=REPO).returncode == 0


def test_renderer_rejects_bad_arguments_and_use_after_close():
    box = trimesh.creation.box()
    with pytest.raises(ValueError, match="znear"):
        Renderer([box], INTR, znear=0.0)
    with pytest.raises(ValueError, match="zfar"):
        Renderer([box], INTR, znear=1.0, zfar=0.5)
    with pytest.raises(ValueError, match="skew"):
        Renderer([box], Intrinsics(16, 12, 10.0, 10.0, 7.5, 5.5, skew=1.0))
    with pytest.raises(ValueError, match="intrinsics"):
        Renderer([box])
    renderer = Renderer([box], INTR)
    with pytest.raises(ValueError, match="T_world_cam"):
        renderer.render(np.eye(3))
    renderer.close()
    renderer.close()                                                 # idempotent
    with pytest.raises(RuntimeError, match="close"):
        renderer.render(np.eye(4))


def test_instance_ids_above_255_survive_the_colour_encoding():
    # 300 squares on a 20 x 15 grid of 8-pixel cells: ids 1..300 need both bytes of the encoding.
    intr = Intrinsics(160, 120, 150.0, 150.0, 79.5, 59.5)
    T = np.eye(4)
    squares, centres = [], []
    for k in range(300):
        row, col = divmod(k, 20)
        u0, v0 = 8.0 * col + 1.25, 8.0 * row + 1.25
        squares.append(_quad_world(_rectangle(u0, v0, u0 + 5.5, v0 + 5.5), 2.0, intr=intr, T_world_cam=T))
        centres.append((8 * row + 4, 8 * col + 4))
    with Renderer(squares, intr, segmentation=True) as renderer:
        inst = renderer.render(T).instance
    rows, cols = np.array(centres).T
    np.testing.assert_array_equal(inst[rows, cols], np.arange(1, 301))


_DIGEST_SCRIPT = """
import hashlib
import numpy as np, trimesh
from pipeline.geometry.camera import Intrinsics, look_at
from pipeline.render.renderer import Renderer
from pipeline.scene.loader import Scene, SceneLight
rng = np.random.default_rng(7)
meshes = [trimesh.creation.icosphere(subdivisions=3, radius=0.5), trimesh.creation.box(extents=(3, 3, 0.1))]
meshes[1].apply_translation([0, 0, -0.6])
lights = [SceneLight("directional", rng.uniform(0.5, 1, 3), rng.uniform(0.3, 2), direction=rng.normal(size=3))
          for _ in range(6)] + [SceneLight("point", (1, 1, 1), 5.0, position=(1.0, -1.0, 2.0))]
scene = Scene.from_meshes(meshes, Intrinsics(160, 120, 150.0, 150.0, 79.5, 59.5), lights=lights)
digest = hashlib.sha256()
with Renderer(scene) as renderer:
    for angle in np.linspace(0, 6, 12):
        frame = renderer.render(look_at([2 * np.cos(angle), 2 * np.sin(angle), 1.0], [0, 0, 0]))
        digest.update(frame.color.tobytes())
        digest.update(frame.depth.tobytes())
print(digest.hexdigest())
"""


def test_colour_is_identical_across_processes():
    # Node order inside pyrender follows memory addresses unless pinned (see _add_node): two
    # processes then summed the lights in different orders and differed by one grey level.
    env = dict(os.environ, PYOPENGL_PLATFORM="osmesa")
    runs = [subprocess.Popen([sys.executable, "-c", _DIGEST_SCRIPT], cwd=REPO, env=env, stdout=subprocess.PIPE,
                             text=True) for _ in range(2)]
    digests = [run.communicate(timeout=120)[0] for run in runs]
    assert all(run.returncode == 0 for run in runs)
    assert len(digests[0]) == 65 and digests[0] == digests[1]


def test_vertex_colours_show_as_authored_srgb():
    # Ambient light 1 and no lights: pyrender outputs base colour x vertex colour through its
    # display gamma 1/2.2. Vertex colours are sRGB bytes, so the pixel must be
    # 255 (srgb_to_linear(c / 255)) ** (1 / 2.2) (IEC 61966-2-1 decoding), within 5 levels of c.
    authored = np.array([200, 60, 40])
    plane = _quad_world(_rectangle(-5, -5, 170, 130), 2.0)
    plane.visual.vertex_colors = np.tile(np.append(authored, 255), (4, 1)).astype(np.uint8)
    with Renderer(Scene.from_meshes([plane], INTR, lights=[], ambient=(1, 1, 1))) as renderer:
        drawn = renderer.render(T_WORLD_CAM).color.reshape(-1, 3).astype(np.float64)
    c = authored / 255.0
    linear = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    expected = 255.0 * linear ** (1 / 2.2)
    assert np.abs(drawn - expected).max() <= 1.0
    assert np.abs(drawn - authored).max() <= 5.0


def test_back_faces_are_drawn_unless_culling_is_asked_for():
    """Two-sided by default (as ray casting sees surfaces); culling="back" hides a plane's back."""
    plane = trimesh.Trimesh([[-5, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0]], [[0, 1, 2], [0, 2, 3]])  # normal +Z
    below = look_at([0.3, 0.2, -2.0], [0.0, 0.0, 0.0])
    scene = Scene.from_meshes([plane], INTR)
    with Renderer(scene) as two_sided, Renderer(scene, culling="back") as culled:
        seen = two_sided.render(below)
        hidden = culled.render(below)
        # The depth-only pass (which pyrender always culls) follows the renderer's choice too.
        assert (two_sided.render_depth(below) > 0).all()
        assert (culled.render_depth(below) == 0).all()
    assert (seen.depth > 0).all() and seen.color.mean() > 60
    assert (hidden.depth == 0).all()


# ----------------------------------------------------------------------------- the sensor stages

def test_the_plain_case_is_the_sensor_renderer_with_every_stage_off():
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.4)
    box = trimesh.creation.box(extents=(3, 3, 0.1))
    box.apply_translation([0, 0, -0.6])
    T = look_at([1.5, -1.0, 1.0], [0, 0, 0])
    with Renderer([sphere, box], INTR, segmentation=True) as plain, \
            Renderer([sphere, box], INTR, segmentation=True, sensor=SensorModel()) as sensor:
        a, b = plain.render(T), sensor.render(T, frame=5)
    for name in ("color", "depth", "instance"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert b.depth_gt is None and b.depth_raw is None          # nothing measured: depth is exact


def test_segmentation_goes_through_the_lens_to_where_the_distorted_camera_projects():
    # Two fronto-parallel squares; with barrel distortion each centre must carry its id and depth at
    # the pixel where pipeline.geometry.camera.project (OpenCV's model) puts it.
    distorted = Intrinsics(160, 120, 150.0, 150.0, 79.5, 59.5, distortion=(-0.25, 0.08, 0.001, -0.0005))
    T = np.eye(4)
    squares = [_quad_world(_rectangle(5.25, 5.25, 45.25, 45.25), 2.0, T_world_cam=T),
               _quad_world(_rectangle(100.25, 60.25, 150.25, 110.25), 3.0, T_world_cam=T)]
    with Renderer(squares, distorted, segmentation=True, sensor=SensorModel()) as renderer:
        frame = renderer.render(T)
    assert frame.instance.shape == (120, 160) and frame.color.shape == (120, 160, 3)
    for label, square in enumerate(squares, start=1):
        centre = square.vertices.mean(axis=0)
        uv, z = project(centre[None], np.eye(4), distorted)
        u, v = np.rint(uv[0]).astype(int)
        assert frame.instance[v, u] == label
        assert abs(frame.depth[v, u] - z[0]) < 1e-3
    assert frame.instance[0, 0] == 0


def test_back_face_culling_reaches_the_depth_camera_of_a_sensor():
    from pipeline.geometry.rig import DepthRig
    from pipeline.geometry.transforms import transform_from

    plane = trimesh.Trimesh([[-5, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0]], [[0, 1, 2], [0, 2, 3]])  # normal +Z
    below = look_at([0.3, 0.2, -2.0], [0.0, 0.0, 0.0])
    depth_camera = Intrinsics(80, 60, 70.0, 70.0, 39.5, 29.5, distortion=(0.05, -0.02, 0.0, 0.0))
    rig = DepthRig(INTR, depth_camera, transform_from(np.eye(3), [-0.025, 0.0, 0.0]))
    frames = {}
    for cull in (False, True):
        with Renderer([plane], INTR, culling="back" if cull else None, sensor=SensorModel(rig=rig)) as renderer:
            frames[cull] = renderer.render(below)
    seen, hidden = frames[False], frames[True]
    assert (seen.depth_gt > 0).all() and (seen.depth_raw > 0).all() and (seen.depth > 0).mean() > 0.8
    assert hidden.depth_raw.shape == (60, 80)
    assert (hidden.depth_gt == 0).all() and (hidden.depth_raw == 0).all() and (hidden.depth == 0).all()
