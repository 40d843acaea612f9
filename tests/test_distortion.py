"""pipeline.geometry.distortion against OpenCV: cv2.projectPoints for the Brown-Conrady polynomial,
cv2.undistortPoints for its inverse; central differences for its Jacobian; the analytic fold of a
radial-only lens; hypothesis for the round trip."""
from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from camera_oracles import DISTORTIONS
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.errors import CamloopError
from pipeline.geometry.camera import Intrinsics, pixel_grid, project_points_cam, unproject
from pipeline.geometry.conventions import pixel_rays
from pipeline.geometry.distortion import (
    BLOCK,
    brown_conrady,
    check_distortion,
    coefficients8,
    distort_normalized,
    distortion_fold_radius,
    optimal_new_intrinsics,
    undistort_normalized,
)
from pipeline.reconstruct import backproject_depth, backproject_frames
from pipeline.render.rig import align_depth_to_color

HYP = settings(max_examples=40, deadline=None)


@pytest.mark.parametrize("n_coeffs", [4, 5, 8])
def test_undistort_matches_cv2_undistortPoints_where_opencv_converges(n_coeffs):
    rng = np.random.default_rng(10 + n_coeffs)
    intr = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5, distortion=DISTORTIONS[n_coeffs])
    dist = np.array(intr.distortion)
    uv = np.column_stack([rng.uniform(0, 639, 2000), rng.uniform(0, 479, 2000)])
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 2000, 1e-13)
    xy_cv = cv2.undistortPoints(uv.reshape(-1, 1, 2), intr.K, dist, criteria=criteria).reshape(-1, 2)
    # OpenCV's valid region: its answer re-projects onto the input pixel.
    reproj = cv2.projectPoints(np.column_stack([xy_cv, np.ones(len(xy_cv))]), np.zeros(3), np.zeros(3),
                               intr.K, dist)[0].reshape(-1, 2)
    converged = np.linalg.norm(reproj - uv, axis=1) < 1e-9
    assert converged.mean() > 0.9

    xy_dist = np.column_stack([(uv[:, 0] - intr.cx) / intr.fx, (uv[:, 1] - intr.cy) / intr.fy])
    xy = undistort_normalized(xy_dist, intr.distortion)

    np.testing.assert_allclose(xy[converged], xy_cv[converged], rtol=0, atol=1e-9)


@HYP
@given(k1=st.floats(-0.3, 0.3), k2=st.floats(-0.1, 0.1), p1=st.floats(-0.01, 0.01),
       p2=st.floats(-0.01, 0.01), k3=st.floats(-0.05, 0.05), seed=st.integers(0, 2**32 - 1))
def test_undistort_inverts_distort_to_1e12_inside_the_invertible_region(k1, k2, p1, p2, k3, seed):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-0.6, 0.6, size=(300, 2))
    distortion = (k1, k2, p1, p2, k3)
    xy_back = undistort_normalized(distort_normalized(xy, distortion), distortion)
    np.testing.assert_allclose(xy_back, xy, rtol=0, atol=1e-12)


def test_distort_normalized_matches_cv2_projectPoints_at_unit_intrinsics():
    rng = np.random.default_rng(3)
    xy = rng.uniform(-0.7, 0.7, size=(500, 2))
    for coeffs in DISTORTIONS.values():
        expected = cv2.projectPoints(np.column_stack([xy, np.ones(len(xy))]), np.zeros(3), np.zeros(3),
                                     np.eye(3), np.array(coeffs))[0].reshape(-1, 2)
        np.testing.assert_allclose(distort_normalized(xy, coeffs), expected, rtol=0, atol=1e-14)


def test_undistort_returns_nan_beyond_the_fold_of_barrel_distortion():
    # r_d = r (1 + k1 r^2) with k1 = -0.3 peaks at r = 1/sqrt(0.9), r_d = 2 / (3 sqrt(0.9)) ~ 0.7027.
    peak = 2.0 / (3.0 * math.sqrt(0.9))
    xy = np.array([[0.5, 0.0], [0.0, 0.69], [peak + 0.02, 0.0], [0.0, 1.5]])
    out = undistort_normalized(xy, (-0.3, 0.0, 0.0, 0.0))
    assert np.isfinite(out[:2]).all() and np.isnan(out[2:]).all()
    r = np.linalg.norm(out[:2], axis=1)
    np.testing.assert_allclose(r * (1 - 0.3 * r**2), [0.5, 0.69], atol=1e-14)
    assert (r < 1 / math.sqrt(0.9)).all()            # the inner, invertible branch


def test_distortion_none_or_all_zero_is_no_distortion():
    intr = Intrinsics(64, 48, 50.0, 50.0, 31.5, 23.5, distortion=(0.0, 0.0, 0.0, 0.0, 0.0))
    assert intr.distortion is None and not intr.has_distortion
    xy = np.array([[0.3, -0.2]])
    np.testing.assert_array_equal(undistort_normalized(xy, None), xy)
    np.testing.assert_array_equal(distort_normalized(xy, [0, 0, 0, 0]), xy)


@pytest.mark.parametrize("n_coeffs", [4, 5, 8])
def test_brown_conrady_jacobian_matches_central_differences(n_coeffs):
    rng = np.random.default_rng(20 + n_coeffs)
    x, y = rng.uniform(-0.7, 0.7, size=(2, 500))
    k8 = coefficients8(DISTORTIONS[n_coeffs])
    _, _, j11, j12, j22 = brown_conrady(x, y, k8, jacobian=True)
    h = 1e-6
    dx = (np.stack(brown_conrady(x + h, y, k8)) - np.stack(brown_conrady(x - h, y, k8))) / (2 * h)
    dy = (np.stack(brown_conrady(x, y + h, k8)) - np.stack(brown_conrady(x, y - h, k8))) / (2 * h)
    np.testing.assert_allclose(j11, dx[0], rtol=0, atol=1e-8)
    np.testing.assert_allclose(j12, dx[1], rtol=0, atol=1e-8)      # d yd / dx
    np.testing.assert_allclose(j12, dy[0], rtol=0, atol=1e-8)      # d xd / dy: the Jacobian is symmetric
    np.testing.assert_allclose(j22, dy[1], rtol=0, atol=1e-8)


def test_distort_and_undistort_are_right_across_block_boundaries():
    rng = np.random.default_rng(7)
    xy = rng.uniform(-0.5, 0.5, size=(2 * BLOCK + 321, 2))
    coeffs = DISTORTIONS[8]
    expected = cv2.projectPoints(np.column_stack([xy, np.ones(len(xy))]), np.zeros(3), np.zeros(3),
                                 np.eye(3), np.array(coeffs))[0].reshape(-1, 2)
    distorted = distort_normalized(xy, coeffs)
    np.testing.assert_allclose(distorted, expected, rtol=0, atol=1e-14)
    np.testing.assert_allclose(undistort_normalized(distorted, coeffs), xy, rtol=0, atol=1e-12)


def test_check_distortion_drops_zero_coefficients_and_names_the_field():
    assert check_distortion([0.1, 0, 0, 0]) == (0.1, 0.0, 0.0, 0.0)
    assert check_distortion(None) is None and check_distortion([]) is None and check_distortion([0] * 5) is None
    assert coefficients8((0.1, 0.2, 0.3, 0.4, 0.5)) == (0.1, 0.2, 0.3, 0.4, 0.5, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match=r"^depth_sensor\.distortion: must have 4, 5 or 8 coefficients .*"
                                         r"not 3, got \[0\.1, 0\.2, 0\.3\]$") as err:
        check_distortion([0.1, 0.2, 0.3], "depth_sensor.distortion")
    assert err.value.field == "depth_sensor.distortion"
    with pytest.raises(ValueError, match=r"^distortion: must be a flat list"):
        check_distortion([[0.1, 0.2], [0.3, 0.4]])
    with pytest.raises(ValueError, match=r"^distortion: must be a list of numbers, got 'abc'"):
        check_distortion("abc")
    with pytest.raises(ValueError, match=r"^iterations: must be a positive integer, got 0"):
        undistort_normalized(np.zeros((1, 2)), DISTORTIONS[4], iterations=0)


def test_undistort_never_returns_a_preimage_on_the_far_side_of_the_centre():
    # With k1 = -0.3 the radial factor 1 - 0.3 r^2 is negative past r = 1.826: there the map is
    # orientation-preserving again and sends p to the opposite side. Distorted points past the fold
    # (r_d > 0.7027) must come out NaN, not as that turned-around preimage.
    coeffs = (-0.3, 0.0, 0.0, 0.0)
    rng = np.random.default_rng(9)
    angle = rng.uniform(0, 2 * np.pi, 4000)
    radius = rng.uniform(0.71, 2.0, 4000)
    xy = np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
    assert np.isnan(undistort_normalized(xy, coeffs)).all()
    # the turned-around preimage exists: it distorts onto the point
    far = np.array([[-2.2309000645, 0.0]])
    np.testing.assert_allclose(distort_normalized(far, coeffs), [[1.1, 0.0]], atol=1e-9)
    assert np.isnan(undistort_normalized([[1.1, 0.0], [0.8, 0.8]], coeffs)).all()


# ----------------------------------------------------------------------------- the fold (issue 13)

def radial_fold_oracle(k8, r_hi=4.0, n=400001):
    """(r_max, r_d_max) by dense sampling: the first r where d r_d / dr <= 0 (finite differences of
    r_d(r) = r g(r^2)), r_d there; (inf, inf) if r_d increases over [0, r_hi]."""
    r = np.linspace(0.0, r_hi, n)
    radial = k8[:2] + (0.0, 0.0) + k8[4:]
    rd, _ = brown_conrady(r, np.zeros_like(r), radial)
    turn = np.flatnonzero(np.diff(rd) <= 0)
    if turn.size == 0:
        return math.inf, math.inf
    return float(r[turn[0]]), float(rd[turn[0]])


@pytest.mark.parametrize("coeffs", [(-0.6, 0.0, 0.0, 0.0), (-0.3, 0.0, 0.0, 0.0), (-1.0, 0.4, 0.0, 0.0),
                                    (-0.2, -0.05, 0.0, 0.0, 0.01), (-0.0410, 0.3286, 0.0087, 0.0051, -0.5643),
                                    (0.1, -0.3, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0), (0.12, 0.0, 0.0, 0.0)])
def test_fold_radius_matches_the_first_turn_of_the_radial_map(coeffs):
    r_max, rd_max = distortion_fold_radius(coeffs)
    r_ref, rd_ref = radial_fold_oracle(coefficients8(coeffs))
    if math.isinf(r_ref):
        assert math.isinf(r_max) and math.isinf(rd_max)
        return
    assert abs(r_max - r_ref) < 2e-5 and abs(rd_max - rd_ref) < 1e-9
    # the radial derivative g + 2 r^2 g' vanishes there: the Jacobian of brown_conrady along x
    _, _, j11, _, _ = brown_conrady(np.array([r_max]), np.array([0.0]), coefficients8(coeffs[:2] + (0.0, 0.0)
                                                                                      + tuple(coeffs[4:])),
                                    jacobian=True)
    assert abs(j11[0]) < 1e-12


def test_fold_radius_of_k1_alone_is_the_closed_form():
    for k1 in (-0.6, -0.3, -0.05):
        r_max, rd_max = distortion_fold_radius((k1, 0.0, 0.0, 0.0))
        assert r_max == pytest.approx(math.sqrt(-1.0 / (3.0 * k1)), rel=1e-15)
        assert rd_max == pytest.approx(2.0 * r_max / 3.0, rel=1e-15)
    assert distortion_fold_radius(None) == (math.inf, math.inf)
    assert distortion_fold_radius((0.2, 0.05, 0.0, 0.0)) == (math.inf, math.inf)     # pincushion never turns
    # a rational pole: 1 / (1 - r^2) runs to infinity at r = 1 before it turns
    assert distortion_fold_radius((0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0)) == (pytest.approx(1.0), math.inf)


ISSUE_LENS = Intrinsics(640, 480, 200.0, 200.0, 319.5, 239.5, distortion=(-0.6, 0.0, 0.0, 0.0))
"""Issue 13's lens: 1 + k1 r^2 < 0 past r = 1.29, so the outer branch maps points through the centre."""


def _issue_lens_pixels():
    uv = pixel_grid(ISSUE_LENS.width, ISSUE_LENS.height)
    r_d = np.hypot((uv[:, 0] - ISSUE_LENS.cx) / ISSUE_LENS.fx, (uv[:, 1] - ISSUE_LENS.cy) / ISSUE_LENS.fy)
    beyond = r_d > distortion_fold_radius(ISSUE_LENS.distortion)[1]
    return uv, beyond


@pytest.mark.slow
def test_fold_regression_every_pixel_past_the_models_maximum_radius_gets_nan_every_other_one_its_ray():
    uv, beyond = _issue_lens_pixels()
    assert distortion_fold_radius(ISSUE_LENS.distortion)[1] == pytest.approx(2 / 3 / math.sqrt(1.8), rel=1e-15)
    assert beyond.sum() == 276184
    for rays in (unproject(uv, 1.0, ISSUE_LENS), np.asarray(pixel_rays(ISSUE_LENS))):
        lost = np.isnan(rays[:, :2]).any(axis=1)
        np.testing.assert_array_equal(lost, beyond)
        np.testing.assert_array_equal(rays[:, 2], 1.0)
        uv_back, _ = project_points_cam(rays[~beyond], ISSUE_LENS)
        assert np.abs(uv_back - uv[~beyond]).max() < 1e-9
        r = np.hypot(rays[~beyond, 0], rays[~beyond, 1])
        assert r.max() < distortion_fold_radius(ISSUE_LENS.distortion)[0]   # all on the inner branch
    # Newton's own branch test decides the same pixels: with a negligible tangential term (no
    # radial shortcut) the preimages it finds past the fold (det J > 0 there as well, both
    # eigenvalues negative: the outer branch, through the centre) are refused by r < r_max, trace J > 0.
    sample = np.arange(0, uv.shape[0], 7)
    xy = (uv[sample] - [ISSUE_LENS.cx, ISSUE_LENS.cy]) / ISSUE_LENS.fx
    newton = undistort_normalized(xy, (-0.6, 0.0, 1e-18, 0.0))
    np.testing.assert_array_equal(np.isnan(newton).any(axis=1), beyond[sample])
    np.testing.assert_allclose(distort_normalized(newton[~beyond[sample]], ISSUE_LENS.distortion),
                               xy[~beyond[sample]], rtol=0, atol=1e-12)


@pytest.mark.slow
def test_fold_regression_back_projection_and_alignment_give_nothing_past_the_fold():
    uv, beyond = _issue_lens_pixels()
    depth = np.full((480, 640), 2.0, dtype=np.float32)
    bp = backproject_frames(depth, ISSUE_LENS)
    np.testing.assert_array_equal(np.sort(bp.pixel_index), np.flatnonzero(~beyond))
    assert np.isfinite(bp.points).all()
    np.testing.assert_array_equal(backproject_depth(depth, ISSUE_LENS), bp.points)
    aligned = align_depth_to_color(depth, ISSUE_LENS, ISSUE_LENS, np.eye(4)).reshape(-1)
    assert (aligned[beyond] == 0).all()
    inside = ~beyond & (np.hypot(uv[:, 0] - 319.5, uv[:, 1] - 239.5) < 95)
    np.testing.assert_allclose(aligned[inside], 2.0, rtol=1e-6)


# ----------------------------------------------------------------------------- optimal new intrinsics

@pytest.mark.parametrize("k1", [-0.1, 0.1])
@pytest.mark.parametrize("alpha", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("new_size", [(640, 480), (800, 600)])
@pytest.mark.parametrize("centre", [False, True])
def test_optimal_new_intrinsics_agrees_with_opencv(k1, alpha, new_size, centre):
    intr = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5, distortion=(k1, 0.0, 0.0, 0.0))
    K, _ = cv2.getOptimalNewCameraMatrix(intr.K, np.array(intr.distortion), (640, 480), alpha, new_size,
                                         centerPrincipalPoint=centre)
    new = optimal_new_intrinsics(intr, alpha, new_size, centre_principal_point=centre)
    assert (new.width, new.height) == new_size and new.distortion is None and new.skew == 0.0
    # measured: at most 0.0023 px (OpenCV's 9 samples per side, undistorted by its fixed-point iteration)
    np.testing.assert_allclose([new.fx, new.fy, new.cx, new.cy], [K[0, 0], K[1, 1], K[0, 2], K[1, 2]],
                               rtol=0, atol=0.004)


def _border(w, h):
    u, v = np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64)
    return np.concatenate([np.stack([u, np.zeros(w)], 1), np.stack([u, np.full(w, h - 1.0)], 1),
                           np.stack([np.zeros(h), v], 1), np.stack([np.full(h, w - 1.0), v], 1)])


@pytest.mark.parametrize("coeffs", [(-0.28, 0.07, 0.0, 0.0), (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)])
def test_optimal_new_intrinsics_keeps_only_valid_pixels_at_alpha_0_and_every_pixel_at_alpha_1(coeffs):
    intr = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5, distortion=coeffs)
    inner = optimal_new_intrinsics(intr, 0.0)
    # every border pixel of the new camera sees the input (its ray projects inside [0, W - 1] x [0, H - 1],
    # up to the 5e-5 px the input's edge bulges between its pixel centres)
    uv = project_points_cam(unproject(_border(640, 480), 1.0, inner), intr)[0]
    assert (uv >= -1e-3).all() and (uv[:, 0] <= 639 + 1e-3).all() and (uv[:, 1] <= 479 + 1e-3).all()
    sides = [uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()]
    if len(coeffs) == 4:                                  # barrel: the edge midpoints limit it, all four touch
        np.testing.assert_allclose(sides, [0, 0, 639, 479], rtol=0, atol=1e-3)
    outer = optimal_new_intrinsics(intr, 1.0, (800, 600))
    # every input border pixel lands inside the new image, touching its four sides
    uv = project_points_cam(unproject(_border(640, 480), 1.0, intr), outer)[0]
    assert (uv >= -1e-9).all() and (uv[:, 0] <= 799 + 1e-9).all() and (uv[:, 1] <= 599 + 1e-9).all()
    np.testing.assert_allclose([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()], [0, 0, 799, 599],
                               rtol=0, atol=1e-9)


def test_optimal_new_intrinsics_without_distortion_is_the_camera_and_rejects_bad_arguments():
    intr = Intrinsics(640, 480, 525.0, 520.0, 310.0, 250.0)
    for alpha in (0.0, 1.0):
        new = optimal_new_intrinsics(intr, alpha)
        np.testing.assert_allclose([new.fx, new.fy, new.cx, new.cy], [525, 520, 310, 250], rtol=1e-13)
    with pytest.raises(CamloopError, match=r"^alpha: must be in \[0, 1\], got 2"):
        optimal_new_intrinsics(intr, 2)
    with pytest.raises(CamloopError, match=r"^new_size: must be at least 2 x 2"):
        optimal_new_intrinsics(intr, 0.0, (1, 480))
    with pytest.raises(CamloopError, match=r"^distortion: the image reaches past the fold"):
        optimal_new_intrinsics(ISSUE_LENS)
