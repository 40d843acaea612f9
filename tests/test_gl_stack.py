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
