"""pipeline.geometry.camera against independent oracles: OpenCV (projectPoints, resize) and plain
K @ P algebra; hypothesis for the round trips."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from camera_oracles import DISTORTIONS, cv2_project, points_in_view, random_pose, transform
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.errors import CamloopError
from pipeline.geometry.camera import (
    Intrinsics,
    look_at,
    pixel_grid,
    project,
    project_points_cam,
    projection_matrix,
    ray_length_from_z,
    unproject,
    z_from_ray_length,
)
from pipeline.geometry.distortion import BLOCK, distort_normalized  # the kernels work in blocks of BLOCK points

HYP = settings(max_examples=40, deadline=None)


# ----------------------------------------------------------------------------- projection vs OpenCV

@pytest.mark.slow
@pytest.mark.parametrize("n_coeffs", [4, 5, 8])
def test_project_matches_cv2_projectPoints_to_1e9_pixels(n_coeffs):
    rng = np.random.default_rng(n_coeffs)
    intr = Intrinsics(640, 480, 525.0, 531.0, 319.5, 239.5, distortion=DISTORTIONS[n_coeffs])
    T_world_cam = random_pose(rng)
    T_cam_world = np.linalg.inv(T_world_cam)
    points_cam = points_in_view(rng, 2 * BLOCK + 1234)          # several blocks, a partial last one
    points_world = transform(T_world_cam, points_cam)

    uv, z = project(points_world, T_cam_world, intr)

    np.testing.assert_allclose(uv, cv2_project(points_world, T_cam_world, intr), rtol=0, atol=1e-9)
    np.testing.assert_allclose(z, points_cam[:, 2], rtol=1e-12, atol=1e-12)


def test_project_without_distortion_equals_homogeneous_K_product_including_skew():
    rng = np.random.default_rng(1)
    intr = Intrinsics(800, 600, 700.0, 650.0, 401.2, 298.7, skew=3.5)
    points_cam = points_in_view(rng, 1000)
    homogeneous = points_cam @ intr.K.T
    expected = homogeneous[:, :2] / homogeneous[:, 2:3]

    uv, z = project_points_cam(points_cam, intr)

    np.testing.assert_allclose(uv, expected, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(z, points_cam[:, 2])


def test_project_points_cam_equals_project_with_identity_extrinsic():
    rng = np.random.default_rng(2)
    intr = Intrinsics(640, 480, 500.0, 500.0, 319.5, 239.5, distortion=DISTORTIONS[5])
    points = points_in_view(rng, 100)
    uv_a, z_a = project_points_cam(points, intr)
    uv_b, z_b = project(points, np.eye(4), intr)
    np.testing.assert_array_equal(uv_a, uv_b)
    np.testing.assert_array_equal(z_a, z_b)


def test_project_gives_nan_pixels_for_points_on_or_behind_the_camera_plane():
    intr = Intrinsics(640, 480, 500.0, 500.0, 319.5, 239.5, distortion=DISTORTIONS[4])
    points_cam = np.array([[0.1, 0.2, 1.0], [0.1, 0.2, 0.0], [0.1, 0.2, -1.0], [0.0, 0.0, 2.0]])
    uv, z = project_points_cam(points_cam, intr)
    assert np.isnan(uv[1:3]).all()
    assert np.isfinite(uv[[0, 3]]).all()
    np.testing.assert_array_equal(z, points_cam[:, 2])
    np.testing.assert_allclose(uv[3], [intr.cx, intr.cy], atol=1e-12)


# ----------------------------------------------------------------------------- unproject of project

def test_undistort_and_behind_camera_nan_are_right_in_every_block():
    rng = np.random.default_rng(6)
    intr = Intrinsics(640, 480, 500.0, 500.0, 319.5, 239.5, distortion=DISTORTIONS[8])
    points_cam = points_in_view(rng, 2 * BLOCK + 77, half_extent=0.5)
    behind = rng.random(len(points_cam)) < 0.01
    points_cam[behind, 2] *= -1.0
    uv, z = project_points_cam(points_cam, intr)
    assert (np.isnan(uv).any(axis=1) == behind).all()
    back = unproject(uv[~behind], z[~behind], intr)
    np.testing.assert_allclose(back, points_cam[~behind], rtol=0, atol=1e-9 * points_cam[:, 2].max())


# ----------------------------------------------------------------------------- unproject

intrinsics_strategy = st.builds(
    lambda w, h, fx, aspect, ox, oy, skew, dist: Intrinsics(
        w, h, fx, fx * aspect, (w - 1) / 2 + ox, (h - 1) / 2 + oy, distortion=dist, skew=skew),
    st.integers(1, 4000), st.integers(1, 4000), st.floats(50.0, 5000.0), st.floats(0.8, 1.25),
    st.floats(-20.0, 20.0), st.floats(-20.0, 20.0), st.sampled_from([0.0, 0.0, 1.5]),
    st.one_of(st.none(),
              st.tuples(st.floats(-0.3, 0.3), st.floats(-0.1, 0.1), st.floats(-0.01, 0.01),
                        st.floats(-0.01, 0.01)),
              st.tuples(st.floats(-0.3, 0.3), st.floats(-0.1, 0.1), st.floats(-0.01, 0.01),
                        st.floats(-0.01, 0.01), st.floats(-0.05, 0.05), st.floats(-0.05, 0.05),
                        st.floats(-0.02, 0.02), st.floats(-0.01, 0.01))))


@HYP
@given(intr=intrinsics_strategy, seed=st.integers(0, 2**32 - 1))
def test_unproject_of_project_is_identity(intr, seed):
    rng = np.random.default_rng(seed)
    T_world_cam = random_pose(rng)
    points_cam = points_in_view(rng, 200, half_extent=0.5)
    points_world = transform(T_world_cam, points_cam)

    uv, z = project(points_world, np.linalg.inv(T_world_cam), intr)
    back_cam = unproject(uv, z, intr)

    np.testing.assert_allclose(back_cam, points_cam, rtol=0, atol=1e-9 * points_cam[:, 2:3].max())
    np.testing.assert_allclose(transform(T_world_cam, back_cam), points_world, rtol=0, atol=1e-8)


def test_unproject_pixel_grid_projects_back_to_the_same_pixels():
    intr = Intrinsics(64, 48, 40.0, 41.0, 31.5, 23.5, distortion=DISTORTIONS[5])
    uv = pixel_grid(intr.width, intr.height)
    depth = np.linspace(0.5, 4.0, uv.shape[0])
    points_cam = unproject(uv, depth, intr)
    uv_back, z = project_points_cam(points_cam, intr)
    np.testing.assert_allclose(uv_back, uv, rtol=0, atol=1e-9)
    np.testing.assert_allclose(z, depth, rtol=0, atol=1e-15)


def test_unproject_takes_z_along_the_optical_axis_not_ray_length():
    intr = Intrinsics(640, 480, 500.0, 500.0, 319.5, 239.5)
    points = unproject(np.array([[619.5, 239.5]]), np.array([2.0]), intr)
    np.testing.assert_allclose(points, [[2.0 * 300.0 / 500.0, 0.0, 2.0]], atol=1e-15)


def test_pixel_grid_is_row_major_like_depth_reshape():
    width, height = 5, 3
    uv = pixel_grid(width, height)
    rows, cols = np.indices((height, width))
    assert uv.shape == (height * width, 2)
    np.testing.assert_array_equal(uv[:, 0], cols.reshape(-1))
    np.testing.assert_array_equal(uv[:, 1], rows.reshape(-1))
    depth = np.arange(height * width, dtype=float).reshape(height, width)
    i, j = 2, 4
    assert depth.reshape(-1)[i * width + j] == depth[i, j] and tuple(uv[i * width + j]) == (j, i)


# ----------------------------------------------------------------------------- intrinsics

def test_K_has_the_textbook_layout():
    intr = Intrinsics(640, 480, 525.0, 520.0, 319.5, 239.5, skew=0.25)
    np.testing.assert_array_equal(intr.K, [[525.0, 0.25, 319.5], [0.0, 520.0, 239.5], [0.0, 0.0, 1.0]])
    assert Intrinsics(640, 480, 525.0, 520.0, 319.5, 239.5).K[0, 1] == 0.0


def test_from_fov_centres_the_principal_point_and_spans_the_fov_edge_to_edge():
    intr = Intrinsics.from_fov(640, 480, 90.0)
    assert (intr.cx, intr.cy) == (319.5, 239.5)
    assert intr.fx == pytest.approx(320.0) and intr.fy == intr.fx
    # The image's left and right edges (u = -0.5 and W - 0.5) are at +-45 degrees.
    edges = unproject(np.array([[-0.5, intr.cy], [639.5, intr.cy]]), np.ones(2), intr)
    np.testing.assert_allclose(np.degrees(np.arctan2(edges[:, 0], edges[:, 2])), [-45.0, 45.0], atol=1e-12)
    both = Intrinsics.from_fov(320, 200, 70.0, 50.0)
    assert both.fov_x_deg == pytest.approx(70.0) and both.fov_y_deg == pytest.approx(50.0)


def test_resized_matches_opencv_area_downsampling_of_a_blob_centroid():
    # cv2.resize(INTER_AREA) by 1/2 averages 2x2 blocks, which preserves intensity centroids: a
    # blob centred on (cx, cy) must land on the resized (cx', cy'), an independent check of
    # cx' = s (cx + 0.5) - 0.5.
    intr = Intrinsics(64, 48, 60.0, 60.0, 20.3, 30.7)
    u, v = np.meshgrid(np.arange(64.0), np.arange(48.0))
    image = np.exp(-((u - intr.cx) ** 2 + (v - intr.cy) ** 2) / (2 * 2.5**2))   # > 6 sigma from edges
    np.testing.assert_allclose([np.sum(image * u) / image.sum(), np.sum(image * v) / image.sum()],
                               [intr.cx, intr.cy], atol=1e-8)
    small = cv2.resize(image, (32, 24), interpolation=cv2.INTER_AREA)
    us, vs = np.meshgrid(np.arange(32.0), np.arange(24.0))
    half = intr.resized(32, 24)
    np.testing.assert_allclose([np.sum(small * us) / small.sum(), np.sum(small * vs) / small.sum()],
                               [half.cx, half.cy], atol=1e-8)
    assert (half.fx, half.fy) == (30.0, 30.0)


@HYP
@given(intr=intrinsics_strategy, w=st.integers(1, 4000), h=st.integers(1, 4000))
def test_resized_then_resized_back_is_identity(intr, w, h):
    back = intr.resized(w, h).resized(intr.width, intr.height)
    assert (back.width, back.height, back.distortion) == (intr.width, intr.height, intr.distortion)
    np.testing.assert_allclose(back.K, intr.K, rtol=1e-12, atol=1e-9)


@HYP
@given(intr=intrinsics_strategy)
def test_to_dict_from_dict_round_trips_through_json(intr):
    d = json.loads(json.dumps(intr.to_dict()))
    assert Intrinsics.from_dict(d) == intr
    assert d["model"] == ("OPENCV" if intr.distortion else "PINHOLE")
    assert d["distortion"] == (list(intr.distortion) if intr.distortion else [])


def test_from_dict_ignores_extra_camera_json_keys_and_defaults_skew():
    d = {"width": 640, "height": 480, "fx": 525, "fy": 525, "cx": 319.5, "cy": 239.5,
         "depth_scale": 5000, "conventions": {"camera": "opencv"}}
    intr = Intrinsics.from_dict(d)
    assert intr.skew == 0.0 and intr.distortion is None and isinstance(intr.fx, float)


# ----------------------------------------------------------------------------- look_at

@pytest.mark.parametrize("eye,target", [((3.0, 1.0, 2.0), (0.0, 0.0, 0.5)),
                                         ((-1.0, -4.0, 0.2), (0.3, 0.1, 0.9)),
                                         ((0.0, 0.0, 5.0), (0.1, 0.0, 0.0))])
def test_look_at_points_z_at_target_keeps_x_horizontal_and_images_target_at_principal_point(eye, target):
    eye, target = np.array(eye), np.array(target)
    T_world_cam = look_at(eye, target)
    R = T_world_cam[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    direction = (target - eye) / np.linalg.norm(target - eye)
    np.testing.assert_allclose(R[:, 2], direction, atol=1e-12)
    assert abs(R[:, 0] @ [0, 0, 1]) < 1e-12                       # x axis horizontal
    assert R[:, 1] @ [0, 0, 1] < 0                                 # image +y is down
    np.testing.assert_array_equal(T_world_cam[:3, 3], eye)

    intr = Intrinsics(640, 480, 500.0, 500.0, 319.5, 239.5)
    uv, z = project(np.array([target, target + [0, 0, 0.1]]), np.linalg.inv(T_world_cam), intr)
    np.testing.assert_allclose(uv[0], [319.5, 239.5], atol=1e-9)
    assert z[0] == pytest.approx(np.linalg.norm(target - eye))
    assert uv[1, 1] < 239.5                                       # a point above appears higher


def test_look_at_batched_equals_one_at_a_time():
    rng = np.random.default_rng(4)
    eyes = rng.normal(size=(6, 3)) * 3
    targets = rng.normal(size=(6, 3))
    batch = look_at(eyes, targets)
    assert batch.shape == (6, 4, 4)
    for i in range(6):
        np.testing.assert_array_equal(batch[i], look_at(eyes[i], targets[i]))


# ----------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("kwargs,message", [
    ({"fx": -3}, "fx: must be > 0, got -3"),
    ({"fy": 0.0}, "fy: must be > 0, got 0.0"),
    ({"fx": float("nan")}, "fx: must be finite, got nan"),
    ({"cx": float("inf")}, "cx: must be finite, got inf"),
    ({"width": 0}, "width: must be an integer in [1, 16384], got 0"),
    ({"height": 20000}, "height: must be an integer in [1, 16384], got 20000"),
    ({"width": 640.5}, "width: must be a positive integer, got 640.5"),
    ({"distortion": (0.1, 0.2, 0.3)}, "distortion: must have 4, 5 or 8 coefficients"),
    ({"distortion": (0.1, 0.2, 0.0, float("nan"))}, "distortion: must be finite"),
])
def test_bad_intrinsics_raise_value_error_naming_the_field_and_value(kwargs, message):
    args = {"width": 640, "height": 480, "fx": 500.0, "fy": 500.0, "cx": 319.5, "cy": 239.5} | kwargs
    with pytest.raises(ValueError) as err:
        Intrinsics(**args)
    assert str(err.value).startswith(message)


def test_bad_arrays_and_poses_raise_value_error_naming_the_argument():
    intr = Intrinsics(64, 48, 50.0, 50.0, 31.5, 23.5)
    points = np.ones((4, 3))
    points[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"points_world: must be finite, got nan at index \(2, 1\)"):
        project(points, np.eye(4), intr)
    points[2, 1] = np.inf
    with pytest.raises(ValueError, match="points_cam: must be finite, got inf"):
        project_points_cam(points, intr)
    with pytest.raises(ValueError, match="points_world: must have shape"):
        project(np.ones((4, 2)), np.eye(4), intr)
    with pytest.raises(ValueError, match="T_cam_world: bottom row"):
        project(np.ones((4, 3)), np.ones((4, 4)), intr)
    with pytest.raises(ValueError, match="uv: must be finite"):
        unproject(np.array([[np.nan, 1.0]]), np.array([1.0]), intr)
    with pytest.raises(ValueError, match="z: must have shape"):
        unproject(np.ones((3, 2)), np.ones(2), intr)
    with pytest.raises(ValueError, match="distortion: must have 4, 5 or 8"):
        distort_normalized(np.ones((2, 2)), (0.1, 0.0, 0.0))


def test_look_at_rejects_up_parallel_to_view_direction_and_eye_equal_target():
    with pytest.raises(ValueError, match=r"up: parallel to the viewing direction.*up=\[0\., 0\., 1\.\]"):
        look_at((0.0, 0.0, 3.0), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="up: parallel"):
        look_at((1.0, 2.0, 0.0), (1.0, 2.0, 1e-3), up=(0, 0, -2))
    with pytest.raises(ValueError, match="target: must differ from eye"):
        look_at((1.0, 2.0, 3.0), (1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="eye: must be finite"):
        look_at((np.nan, 0.0, 0.0), (1.0, 0.0, 0.0))


def test_resized_and_from_dict_reject_bad_values_by_name():
    intr = Intrinsics(64, 48, 50.0, 50.0, 31.5, 23.5)
    with pytest.raises(ValueError, match="width: must be an integer in"):
        intr.resized(0, 48)
    with pytest.raises(ValueError, match="height: must be a positive integer, got -2.0"):
        intr.resized(64, -2.0)
    with pytest.raises(ValueError, match="fx: missing"):
        Intrinsics.from_dict({"width": 64, "height": 48, "fy": 1, "cx": 0, "cy": 0})
    with pytest.raises(ValueError, match='model: is "PINHOLE" but distortion'):
        Intrinsics.from_dict(intr.to_dict() | {"distortion": [0.1, 0, 0, 0]})
    with pytest.raises(ValueError, match="fov_x_deg: must be in"):
        Intrinsics.from_fov(64, 48, 180.0)


# ----------------------------------------------------------------------------- helpers of the textbook (issue 13)

def test_projection_matrix_gives_cv2_projectPoints_pixels_and_decomposes_into_K_R_and_the_centre():
    rng = np.random.default_rng(30)
    intr = Intrinsics(640, 480, 525.0, 531.0, 318.2, 241.7)
    T_world_cam = random_pose(rng)
    T_cam_world = np.linalg.inv(T_world_cam)
    points_world = transform(T_world_cam, points_in_view(rng, 1000))
    P = projection_matrix(intr, T_cam_world)
    assert P.shape == (3, 4)
    h = np.c_[points_world, np.ones(1000)] @ P.T                     # eq. 3.8: z (u, v, 1) = K [R | t] X
    np.testing.assert_allclose(h[:, :2] / h[:, 2:], cv2_project(points_world, T_cam_world, intr), rtol=0, atol=1e-9)
    np.testing.assert_allclose(h[:, 2], project(points_world, T_cam_world, intr)[1], rtol=1e-12)
    K, R, C = cv2.decomposeProjectionMatrix(P)[:3]
    np.testing.assert_allclose(K / K[2, 2], intr.K, rtol=0, atol=1e-9)
    np.testing.assert_allclose(R, T_cam_world[:3, :3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(C[:3, 0] / C[3, 0], T_world_cam[:3, 3], rtol=0, atol=1e-9)   # the camera centre
    with pytest.raises(ValueError, match=r"^intrinsics\.distortion: a 3x4 projection matrix has no lens"):
        projection_matrix(Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5, distortion=DISTORTIONS[4]), T_cam_world)
    with pytest.raises(ValueError, match="T_cam_world: bottom row"):
        projection_matrix(intr, np.ones((4, 4)))


def test_from_focal_mm_is_the_focal_length_over_the_pixel_pitch():
    intr = Intrinsics.from_focal_mm(4000, 3000, 4.0, 1.5)           # 4 mm lens, 1.5 um pixels
    assert intr.fx == intr.fy == pytest.approx(4.0e-3 / 1.5e-6, rel=1e-15)   # alpha f of eq. 3.3
    assert (intr.cx, intr.cy) == (1999.5, 1499.5)
    rect = Intrinsics.from_focal_mm(640, 480, 3.6, 6.0, pixel_pitch_y_um=7.5, distortion=DISTORTIONS[4])
    assert (rect.fx, rect.fy) == (pytest.approx(600.0), pytest.approx(480.0))
    assert rect.distortion == DISTORTIONS[4]
    # the horizontal field of view of the sensor width W * pitch behind a lens of focal length f
    assert intr.fov_x_deg == pytest.approx(2 * np.degrees(np.arctan(4000 * 1.5e-3 / 2 / 4.0)), rel=1e-12)
    with pytest.raises(CamloopError, match="pixel_pitch_um: must be > 0"):
        Intrinsics.from_focal_mm(640, 480, 4.0, 0.0)


def test_cropped_moves_the_principal_point_and_keeps_everything_else():
    intr = Intrinsics(640, 480, 525.0, 520.0, 319.5, 239.5, distortion=DISTORTIONS[5], skew=0.5)
    crop = intr.cropped(100, 50, 320, 240)
    assert (crop.width, crop.height, crop.cx, crop.cy) == (320, 240, 219.5, 189.5)
    assert (crop.fx, crop.fy, crop.skew, crop.distortion) == (525.0, 520.0, 0.5, DISTORTIONS[5])
    # a point projects to the crop's pixel u - x0, v - y0 (distortion included)
    rng = np.random.default_rng(31)
    points = points_in_view(rng, 500)
    np.testing.assert_allclose(project_points_cam(points, crop)[0], project_points_cam(points, intr)[0] - [100, 50],
                               rtol=0, atol=1e-12)
    assert intr.cropped(0, 0, 640, 480) == intr
    for args, message in (((-1, 0, 10, 10), "x0: must be an integer >= 0, got -1"),
                          ((0, 2.0, 10, 10), "y0: must be an integer >= 0, got 2.0"),
                          ((640, 0, 1, 1), "x0: must be inside the image (< its width 640), got 640"),
                          ((600, 0, 41, 10), "width: must be an integer in [1, 40], got 41"),
                          ((0, 400, 10, 81), "height: must be an integer in [1, 80], got 81")):
        with pytest.raises(CamloopError) as err:
            intr.cropped(*args)
        assert str(err.value) == message


@pytest.mark.render
def test_a_render_of_the_cropped_camera_is_the_crop_of_the_render(tmp_path):
    import trimesh
    from scenes import write_small_room

    from pipeline.render.renderer import Renderer, depth_resolution

    mesh = trimesh.load(write_small_room(tmp_path))
    intr = Intrinsics(160, 120, 140.0, 140.0, 79.5, 59.5)
    T_world_cam = look_at((1.8, -1.6, 1.3), (0.0, 0.0, 0.3))
    with Renderer([mesh], intr) as renderer:
        full = renderer.render(T_world_cam)
    with Renderer([mesh], intr.cropped(37, 21, 64, 48)) as renderer:
        crop = renderer.render(T_world_cam)
    np.testing.assert_array_equal(crop.color, full.color[21:69, 37:101])        # exact
    window = full.depth[21:69, 37:101].astype(np.float64)
    assert 0.3 < (window > 0).mean() < 1.0           # floor, box, ball and some background
    np.testing.assert_array_equal(crop.depth > 0, window > 0)
    # a different projection matrix rasterises depth with its own rounding: within the renderer's
    # documented 4 depth-buffer steps (measured: 2.6)
    seen = window > 0
    steps = np.abs(crop.depth[seen] - window[seen]) / depth_resolution(window[seen])
    assert steps.max() < 4.0


def test_ray_length_and_z_convert_into_each_other_through_the_undistorted_ray():
    intr = Intrinsics(640, 480, 500.0, 400.0, 319.5, 239.5)
    # the corner pixel (0, 0) by hand: x = -319.5 / 500, y = -239.5 / 400
    x, y = -319.5 / 500.0, -239.5 / 400.0
    np.testing.assert_allclose(ray_length_from_z([[0.0, 0.0]], 2.0, intr), [2.0 * np.sqrt(1 + x * x + y * y)],
                               rtol=1e-15)
    assert ray_length_from_z([[319.5, 239.5]], 3.0, intr)[0] == 3.0       # on the optical axis
    # round trip, and the length is the norm of the back-projected point, with distortion
    lens = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5, distortion=DISTORTIONS[8])
    rng = np.random.default_rng(32)
    uv = rng.uniform([0, 0], [639, 479], (1000, 2))
    z = rng.uniform(0.3, 8.0, 1000)
    length = ray_length_from_z(uv, z, lens)
    np.testing.assert_allclose(length, np.linalg.norm(unproject(uv, z, lens), axis=1), rtol=1e-15)
    np.testing.assert_allclose(z_from_ray_length(uv, length, lens), z, rtol=2e-16 * 4)
    # past the fold: no ray, no length
    issue = Intrinsics(640, 480, 200.0, 200.0, 319.5, 239.5, distortion=(-0.6, 0.0, 0.0, 0.0))
    out = ray_length_from_z([[319.5, 239.5], [0.0, 0.0]], 1.0, issue)
    assert out[0] == 1.0 and np.isnan(out[1])
    assert np.isnan(z_from_ray_length([[0.0, 0.0]], 1.0, issue)).all()
    with pytest.raises(ValueError, match=r"^ray_length: must have shape \(2,\) to match uv"):
        z_from_ray_length(np.zeros((2, 2)), np.ones(3), intr)
