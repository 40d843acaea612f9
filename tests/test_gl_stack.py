"""The GL stack itself: pyrender really renders offscreen on OSMesa (no mocks).

If libosmesa6, PyOpenGL or pyrender are broken, this is the test that says so plainly, before
any camloop module is involved.
"""
import os

import numpy as np
import pytest

pytestmark = pytest.mark.render  # the GL stack: every test here needs pyrender + OSMesa


def test_opengl_platform_is_osmesa():
    assert os.environ["PYOPENGL_PLATFORM"] == "osmesa"


def test_pyrender_renders_a_plane_at_known_depth_on_osmesa():
    import pyrender
    import trimesh

    # A 4 m x 4 m quad at z = -2 in front of an OpenGL camera at the origin (looking down -Z).
    plane = trimesh.Trimesh(
        vertices=[[-2, -2, -2], [2, -2, -2], [2, 2, -2], [-2, 2, -2]],
        faces=[[0, 1, 2], [0, 2, 3]],
    )
    scene = pyrender.Scene(bg_color=[0, 0, 0, 0], ambient_light=[0.3, 0.3, 0.3])
    scene.add(pyrender.Mesh.from_trimesh(plane, smooth=False))
    scene.add(pyrender.IntrinsicsCamera(fx=40.0, fy=40.0, cx=32.0, cy=24.0, znear=0.05, zfar=10.0))
    scene.add(pyrender.DirectionalLight(intensity=3.0))
    renderer = pyrender.OffscreenRenderer(64, 48)
    try:
        color, depth = renderer.render(scene)
    finally:
        renderer.delete()

    assert color.shape == (48, 64, 3) and color.dtype == np.uint8
    assert depth.shape == (48, 64) and depth.dtype == np.float32
    # The quad covers the whole view: every pixel sees it at z = 2 (24-bit depth buffer precision).
    assert np.all(np.abs(depth - 2.0) < 1e-4)
    assert color.max() > 0, "lit plane rendered black: lighting or GL context broken"


# ----------------------------------------------------------------------------- pyrender patches
# Each patch of pipeline/render/pyrender_patches.py works around one behaviour of stock pyrender.
# The tests below first prove stock pyrender still behaves so (if an upgrade changes it, the test
# fails and the patch must be revisited), then that the patch fixes it.

def _plane_scene(pyrender, trimesh, light_direction=None, from_below=True):
    """A 10 m quad in z = 0 (winding normal +Z) seen by a camera 2 m below it looking up (or above,
    looking down), optionally lit by a directional light shining along ``light_direction``."""
    plane = trimesh.Trimesh([[-5, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0]], [[0, 1, 2], [0, 2, 3]])
    scene = pyrender.Scene(bg_color=[0, 0, 0, 0], ambient_light=[0.0, 0.0, 0.0])
    mesh = pyrender.Mesh.from_trimesh(plane, smooth=False)
    for primitive in mesh.primitives:
        primitive.material.doubleSided = True
    scene.add(mesh)
    # OpenGL camera axes: looking down its -Z; a half turn about x makes it look along world +Z.
    T_world_cam = np.diag([1.0, -1.0, -1.0, 1.0]) if from_below else np.eye(4)
    T_world_cam[2, 3] = -2.0 if from_below else 2.0
    scene.add(pyrender.IntrinsicsCamera(fx=40.0, fy=40.0, cx=32.0, cy=24.0, znear=0.05, zfar=10.0), pose=T_world_cam)
    if light_direction is not None:
        scene.add(pyrender.DirectionalLight(intensity=3.0), pose=_light_pose(light_direction))
    return scene


def _light_pose(direction):
    """A pyrender light pose shining along ``direction`` (pyrender lights shine down their -Z)."""
    z = -np.asarray(direction, dtype=np.float64) / np.linalg.norm(direction)
    x = np.cross([0.0, 1.0, 0.0] if abs(z[1]) < 0.9 else [1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    return T


def test_stock_program_cache_misses_on_osmesa_and_install_keys_it_without_the_context():
    import OpenGL.contextdata
    import pyrender

    from pipeline.render import pyrender_patches

    renderer = pyrender.OffscreenRenderer(8, 8)
    try:
        # The root cause: on OSMesa the context handle is a new object at every call, never equal.
        assert OpenGL.contextdata.getContext() != OpenGL.contextdata.getContext()
        cache = renderer._renderer._program_cache
        first = cache.get_program("mesh.vert", "mesh.frag", defines={"USE_NORMALS": 1})
        again = cache.get_program("mesh.vert", "mesh.frag", defines={"USE_NORMALS": 1})
        assert first is not again, "stock pyrender caches programs on OSMesa now: patch 1 can go"
        pyrender_patches.install(renderer)
        patched = cache.get_program
        first = cache.get_program("mesh.vert", "mesh.frag", defines={"USE_NORMALS": 1})
        assert cache.get_program("mesh.vert", "mesh.frag", defines={"USE_NORMALS": 1}) is first
        assert cache.get_program("mesh.vert", "mesh.frag") is not first          # other defines
        pyrender_patches.install(renderer)                                        # idempotent
        assert cache.get_program is patched
    finally:
        renderer.delete()


def test_stock_depth_and_segmentation_passes_cull_back_faces_and_culling_disabled_keeps_them():
    import pyrender
    import trimesh

    from pipeline.render import pyrender_patches

    scene = _plane_scene(pyrender, trimesh)
    flags = pyrender.RenderFlags.SKIP_CULL_FACES
    node = next(iter(scene.mesh_nodes))
    renderer = pyrender.OffscreenRenderer(64, 48)
    try:
        # The colour pass honours SKIP_CULL_FACES and doubleSided; the depth-only and the
        # segmentation passes enable GL_CULL_FACE whatever they say.
        _, depth = renderer.render(scene, flags=flags)
        assert (depth > 0).all()
        assert (renderer.render(scene, flags=flags | pyrender.RenderFlags.DEPTH_ONLY) == 0).all(), \
            "stock pyrender's depth-only pass draws back faces now: patch 3 can go"
        seg, _ = renderer.render(scene, flags=flags | pyrender.RenderFlags.SEG, seg_node_map={node: (9, 0, 0)})
        assert (seg[..., 0] == 0).all()
        stock_enable = pyrender.renderer.glEnable
        with pyrender_patches.culling_disabled(pyrender):
            depth_only = renderer.render(scene, flags=flags | pyrender.RenderFlags.DEPTH_ONLY)
            seg, _ = renderer.render(scene, flags=flags | pyrender.RenderFlags.SEG, seg_node_map={node: (9, 0, 0)})
        assert np.array_equal(depth_only, depth)
        assert (seg[..., 0] == 9).all()
        # Scoped: pyrender's own function is back after the block.
        assert pyrender.renderer.glEnable is stock_enable
        assert (renderer.render(scene, flags=flags | pyrender.RenderFlags.DEPTH_ONLY) == 0).all()
    finally:
        renderer.delete()


def test_stock_shader_lights_back_faces_with_the_front_normal_and_the_patched_copy_with_their_own():
    from pathlib import Path

    import pyrender
    import trimesh

    from pipeline.render import pyrender_patches

    stock_frag = (Path(pyrender.__file__).parent / "shaders" / "mesh.frag").read_text()
    assert stock_frag.count(pyrender_patches.FRONT_NORMAL_LINE) == 1, "mesh.frag changed: revisit patch 2"
    assert "gl_FrontFacing" not in stock_frag
    # The underside lit from below must look like the top lit from above (mirror images). The
    # underside's winding normal points away from the light: stock shading leaves it almost black.
    flags = pyrender.RenderFlags.SKIP_CULL_FACES
    stock = pyrender.OffscreenRenderer(64, 48)
    patched = pyrender.OffscreenRenderer(64, 48)
    try:
        pyrender_patches.install(patched)
        shader_dir = Path(patched._renderer._program_cache.shader_dir)
        assert "gl_FrontFacing" in (shader_dir / "mesh.frag").read_text()
        front, _ = stock.render(_plane_scene(pyrender, trimesh, [0.0, 0.0, -1.0], from_below=False), flags=flags)
        dark, _ = stock.render(_plane_scene(pyrender, trimesh, [0.0, 0.0, 1.0]), flags=flags)
        lit, _ = patched.render(_plane_scene(pyrender, trimesh, [0.0, 0.0, 1.0]), flags=flags)
    finally:
        stock.delete()
        patched.delete()
    assert front.min() > 100
    assert dark.max() < 0.1 * front.min(), "stock pyrender lights back faces now: patch 2 can go"
    assert np.abs(lit.astype(int) - front.astype(int)).max() <= 1


def test_stock_nodes_hash_by_address_and_ordered_nodes_iterate_in_insertion_order():
    import pyrender

    from pipeline.render import pyrender_patches

    # Stock: nodes hash by identity and scenes keep them in sets, so the iteration order of a
    # scene's lights (summed in the shader in that order) follows memory addresses.
    assert pyrender.Node.__hash__ is object.__hash__, "pyrender nodes hash differently now: revisit patch 4"
    scene = pyrender.Scene()
    assert isinstance(scene.nodes, set) and isinstance(scene.light_nodes, set)
    ordered = pyrender_patches.ordered_node_class(pyrender)
    nodes = [ordered(k, light=pyrender.PointLight(intensity=1.0 + k)) for k in (0, 1, 2, 3, 4, 5, 6, 7)]
    for node in reversed(nodes[4:]):
        scene.add_node(node)
    for node in nodes[:4]:
        scene.add_node(node)
    assert list(scene.light_nodes) == nodes                  # by order, whatever the addresses
    assert [hash(n) for n in nodes] == list(range(8)) and nodes[0] != ordered(0)


def test_stock_segmentation_writes_the_node_colour_and_the_face_index_shader_writes_triangle_indices():
    from pathlib import Path

    import pyrender
    import trimesh

    from pipeline.render import pyrender_patches

    stock_frag = (Path(pyrender.__file__).parent / "shaders" / "segmentation.frag").read_text()
    assert pyrender_patches.SEGMENTATION_COLOR_UNIFORM in stock_frag, "segmentation.frag changed: revisit patch 5"
    flags = pyrender.RenderFlags.SEG | pyrender.RenderFlags.SKIP_CULL_FACES
    offset = 300 + (2 << 16)                     # the node's first triangle index, as (low, mid, high) bytes
    colour = (offset & 0xFF, (offset >> 8) & 0xFF, offset >> 16)
    stock = pyrender.OffscreenRenderer(64, 48)
    patched = pyrender.OffscreenRenderer(64, 48)
    try:
        scene = _plane_scene(pyrender, trimesh, from_below=False)
        node = next(iter(scene.mesh_nodes))
        seg, _ = stock.render(scene, flags=flags, seg_node_map={node: colour})
        assert (seg == colour).all(), "stock segmentation no longer writes the node colour: revisit patch 5"
        # Patch 6 reads what pyrender's own read-back reads, as RGBA.
        rgba = pyrender_patches.read_color_rgba(stock, scene, flags, {node: colour})
        assert rgba.shape == (48, 64, 4) and np.array_equal(rgba[..., :3], seg) and (rgba[..., 3] == 255).all()
        assert pyrender_patches.use_face_index_shader(patched)
        scene = _plane_scene(pyrender, trimesh, from_below=False)       # a mesh binds to one context
        ids = pyrender_patches.read_color_rgba(patched, scene, flags, {next(iter(scene.mesh_nodes)): colour})
    finally:
        stock.delete()
        patched.delete()
    index = ids[..., 0].astype(int) | (ids[..., 1].astype(int) << 8) | (ids[..., 2].astype(int) << 16)
    # Triangle 0 (offset + 1) is the half y < x of the quad, triangle 1 (offset + 2) the other half.
    v, u = np.mgrid[0:48, 0:64]
    x, y = (u + 0.5 - 32.0) / 20.0, -(v + 0.5 - 24.0) / 20.0     # world x, y seen from 2 m above, f = 40
    clear = np.abs(x - y) > 0.05                                 # away from the shared diagonal
    assert np.array_equal(index[clear], np.where(y < x, offset + 1, offset + 2)[clear])
    assert set(np.unique(index)) == {offset + 1, offset + 2}


def test_the_patch_module_keeps_no_mutable_state():
    from pipeline.render import pyrender_patches

    state = {name: type(value).__name__ for name, value in vars(pyrender_patches).items()
             if not name.startswith("__") and isinstance(value, (dict, list, set, bytearray))}
    assert state == {}
