"""pipeline.geometry.conventions: the OpenGL flip, the pyrender / nerfstudio adapters (against
pyrender's own projection matrix) and the per-pixel ray table (against unproject and OpenCV)."""
from __future__ import annotations

import cv2
import numpy as np
import pytest
from camera_oracles import DISTORTIONS, points_in_view, random_pose, transform
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.geometry.camera import Intrinsics, pixel_grid, project, unproject
from pipeline.geometry.conventions import (
    GL_FLIP,
    nerfstudio_intrinsics,
    opencv_from_opengl,
    opengl_from_opencv,
    pixel_rays,
    pyrender_camera_params,
)
from pipeline.geometry.distortion import undistort_normalized

HYP = settings(max_examples=40, deadline=None)


@HYP
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 5))
def test_opengl_conversion_is_an_involution_and_equals_right_multiplication(seed, n):
    rng = np.random.default_rng(seed)
    T = np.stack([random_pose(rng) for _ in range(n)])
    gl = opengl_from_opencv(T)
    np.testing.assert_array_equal(opencv_from_opengl(gl), T)
    np.testing.assert_allclose(gl, T @ np.diag([1.0, -1.0, -1.0, 1.0]), atol=1e-15)
    np.testing.assert_array_equal(opengl_from_opencv(T[0]), gl[0])


@pytest.mark.render
def test_pyrender_projection_matrix_with_our_params_maps_points_to_our_pixels():
    pyrender = pytest.importorskip("pyrender")
    rng = np.random.default_rng(5)
    intr = Intrinsics(640, 480, 525.0, 500.0, 300.25, 250.75)
    T_world_cam = random_pose(rng)
    points_world = transform(T_world_cam, points_in_view(rng, 100, half_extent=0.5))

    camera = pyrender.IntrinsicsCamera(**pyrender_camera_params(intr), znear=0.05, zfar=100.0)
    P = camera.get_projection_matrix(intr.width, intr.height)
    T_cam_world_gl = np.linalg.inv(opengl_from_opencv(T_world_cam))
    clip = np.column_stack([points_world, np.ones(len(points_world))]) @ (P @ T_cam_world_gl).T
    ndc = clip[:, :3] / clip[:, 3:4]
    # OpenGL window coordinates: origin at the bottom-left corner; our pixel centres are at +0.5.
    u = (ndc[:, 0] + 1) / 2 * intr.width - 0.5
    v = (1 - ndc[:, 1]) / 2 * intr.height - 0.5

    uv, _ = project(points_world, np.linalg.inv(T_world_cam), intr)
    np.testing.assert_allclose(np.column_stack([u, v]), uv, rtol=0, atol=1e-8)


def test_nerfstudio_intrinsics_use_corner_origin_and_opencv_keys():
    d = nerfstudio_intrinsics(Intrinsics(640, 480, 525.0, 520.0, 319.5, 239.5, distortion=DISTORTIONS[5]))
    assert d == {"camera_model": "OPENCV", "fl_x": 525.0, "fl_y": 520.0, "cx": 320.0, "cy": 240.0,
                 "w": 640, "h": 480, "k1": 0.12, "k2": -0.21, "p1": -0.0015, "p2": 0.0021, "k3": 0.05}
    plain = nerfstudio_intrinsics(Intrinsics(64, 48, 50.0, 50.0, 31.5, 23.5))
    assert plain["camera_model"] == "PINHOLE" and "k1" not in plain
    with pytest.raises(ValueError, match="k4"):
        nerfstudio_intrinsics(Intrinsics(64, 48, 50.0, 50.0, 31.5, 23.5, distortion=DISTORTIONS[8]))


def test_gl_flip_is_a_read_only_involution_that_turns_the_camera_to_look_down_minus_z():
    np.testing.assert_array_equal(GL_FLIP @ GL_FLIP, np.eye(4))
    with pytest.raises(ValueError):
        GL_FLIP[0, 0] = 2.0
    rng = np.random.default_rng(8)
    T_world_cam = random_pose(rng)
    T_world_cam_gl = opengl_from_opencv(T_world_cam)
    np.testing.assert_array_equal(T_world_cam_gl, T_world_cam @ GL_FLIP)
    np.testing.assert_array_equal(opencv_from_opengl(T_world_cam_gl), T_world_cam)
    # A point in front of the camera, right of and below its centre (OpenCV: +x, +y, +z) is right,
    # below and in front in OpenGL axes: +x, -y, -z.
    p_cam = np.array([0.3, 0.2, 2.0])
    p_world = transform(T_world_cam, p_cam[None])[0]
    p_gl = transform(np.linalg.inv(T_world_cam_gl), p_world[None])[0]
    np.testing.assert_allclose(p_gl, [0.3, -0.2, -2.0], atol=1e-12)
    with pytest.raises(ValueError, match=r"^T_world_cam: must have shape \(\.\.\., 4, 4\)"):
        opengl_from_opencv(np.eye(3))


RAY_CAMERAS = {
    "pinhole": Intrinsics(64, 48, 50.0, 51.0, 31.5, 23.5),
    "skew": Intrinsics(40, 30, 35.0, 36.0, 19.5, 14.5, skew=1.25, distortion=DISTORTIONS[4]),
    "rational": Intrinsics(64, 48, 40.0, 41.0, 31.5, 23.5, distortion=DISTORTIONS[8]),
    "kinect_rgb": Intrinsics(640, 480, 517.3, 516.5, 318.6, 255.3,
                             distortion=(0.2624, -0.9531, -0.0054, 0.0026, 1.1633)),
}


@pytest.mark.parametrize("name", RAY_CAMERAS)
def test_pixel_rays_equal_unproject_of_the_pixel_grid_at_unit_depth(name):
    intr = RAY_CAMERAS[name]
    rays = pixel_rays(intr)
    assert rays.shape == (intr.height * intr.width, 3) and rays.dtype == np.float64
    np.testing.assert_array_equal(rays, unproject(pixel_grid(intr.width, intr.height), 1.0, intr))
    np.testing.assert_array_equal(rays[:, 2], 1.0)


@pytest.mark.parametrize("name", ["pinhole", "rational", "kinect_rgb"])   # cv2.projectPoints ignores skew
def test_pixel_rays_project_back_onto_their_pixels_with_opencv(name):
    intr = RAY_CAMERAS[name]
    rays = pixel_rays(intr)
    dist = np.array(intr.distortion if intr.distortion else [], dtype=np.float64)
    uv, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), intr.K, dist)
    np.testing.assert_allclose(uv.reshape(-1, 2), pixel_grid(intr.width, intr.height), rtol=0, atol=1e-8)


def test_pixel_rays_are_read_only_and_cached_per_camera():
    intr = RAY_CAMERAS["rational"]
    rays = pixel_rays(intr)
    assert not rays.flags.writeable
    with pytest.raises(ValueError):
        rays[0, 0] = 0.0
    # Equal intrinsics (another object, same values) share the one table; another camera has its own.
    assert pixel_rays(Intrinsics(64, 48, 40.0, 41.0, 31.5, 23.5, distortion=DISTORTIONS[8])) is rays
    other = pixel_rays(Intrinsics(64, 48, 40.0, 41.0, 31.5, 23.5))
    assert other is not rays and not np.array_equal(other, rays)


def test_pixel_rays_are_nan_exactly_where_the_distortion_has_no_inverse():
    # r_d = r (1 + k1 r^2) with k1 = -0.3 has its largest distorted radius 2 / (3 sqrt(0.9)) ~ 0.7027
    # at r = 1 / sqrt(0.9); pixels further out (in normalized units) have no undistorted ray.
    intr = Intrinsics(160, 120, 80.0, 80.0, 79.5, 59.5, distortion=(-0.3, 0.0, 0.0, 0.0))
    rays = pixel_rays(intr)
    uv = pixel_grid(intr.width, intr.height)
    r_distorted = np.hypot((uv[:, 0] - intr.cx) / intr.fx, (uv[:, 1] - intr.cy) / intr.fy)
    peak = 2.0 / (3.0 * np.sqrt(0.9))
    nan_rows = np.isnan(rays).any(axis=1)
    np.testing.assert_array_equal(np.isnan(rays[:, 0]), np.isnan(rays[:, 1]))  # x and y together
    np.testing.assert_array_equal(rays[:, 2], 1.0)
    assert nan_rows[r_distorted > peak + 1e-6].all()
    assert not nan_rows[r_distorted < peak - 1e-3].any()
    assert 0 < nan_rows.sum() < len(nan_rows)                            # the corners fold, the centre does not
    xy = np.column_stack([(uv[:, 0] - intr.cx) / intr.fx, (uv[:, 1] - intr.cy) / intr.fy])
    np.testing.assert_array_equal(nan_rows, np.isnan(undistort_normalized(xy, intr.distortion)).any(axis=1))


def test_pixel_rays_reject_what_is_not_an_intrinsics():
    with pytest.raises(ValueError, match=r"^intrinsics: must be an Intrinsics, got dict"):
        pixel_rays({"width": 64})
