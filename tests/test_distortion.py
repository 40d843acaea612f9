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

from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.distortion import (
    BLOCK,
    brown_conrady,
    check_distortion,
    coefficients8,
    distort_normalized,
    undistort_normalized,
)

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
