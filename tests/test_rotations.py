"""pipeline.geometry.rotations against independent oracles: scipy's Rotation, OpenCV's Rodrigues,
scipy.linalg.expm and the Kabsch solution of Rotation.align_vectors."""
from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.linalg import expm
from scipy.spatial.transform import Rotation
from so3_oracles import (
    TOL,
    property_settings,
    quaternion_distance,
    rotations_with_angles,
    scipy_random_rotations,
    unit_quaternions,
    wxyz,
)

from pipeline.geometry import quaternions as quat
from pipeline.geometry import rotations as rot


@pytest.fixture(scope="module")
def random_rotations():
    return scipy_random_rotations()


# --- hat / vee ------------------------------------------------------------------------------

def test_hat_is_the_cross_product_matrix_and_vee_inverts_it():
    rng = np.random.default_rng(1)
    v, w = rng.normal(size=(2, 1000, 3))
    S = rot.hat(v)
    assert S.shape == (1000, 3, 3)
    np.testing.assert_allclose((S @ w[..., None])[..., 0], np.cross(v, w), atol=1e-13)
    np.testing.assert_array_equal(np.swapaxes(S, -1, -2), -S)
    np.testing.assert_array_equal(rot.vee(S), v)


def test_vee_rejects_a_matrix_that_is_not_skew_symmetric():
    with pytest.raises(ValueError, match=r"^S: must be skew-symmetric"):
        rot.vee(np.eye(3))


# --- quaternion <-> matrix ------------------------------------------------------------------

def test_matrix_from_quaternion_matches_scipy(random_rotations):
    q = wxyz(random_rotations.as_quat())
    np.testing.assert_allclose(rot.matrix_from_quaternion(q), random_rotations.as_matrix(), atol=TOL)
    np.testing.assert_allclose(rot.matrix_from_quaternion(-q), random_rotations.as_matrix(), atol=TOL)
    np.testing.assert_allclose(rot.matrix_from_quaternion([1, 0, 0, 0]), np.eye(3), atol=0)


def test_quaternion_from_matrix_matches_scipy_and_is_canonical(random_rotations):
    q = rot.quaternion_from_matrix(random_rotations.as_matrix())
    np.testing.assert_allclose(q, wxyz(random_rotations.as_quat(canonical=True)), atol=TOL)
    assert (q[:, 0] >= 0).all()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    np.testing.assert_array_equal(rot.quaternion_from_matrix(np.eye(3)), [1.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("theta", [np.pi, np.pi - 1e-9, np.pi - 1e-6, 1e-12, 0.0])
def test_quaternion_from_matrix_near_pi_and_zero_matches_scipy(theta):
    R, _ = rotations_with_angles(np.full(200, theta), seed=2)
    q = rot.quaternion_from_matrix(R.as_matrix())
    assert (quaternion_distance(q, wxyz(R.as_quat())) < TOL).all()
    assert (q[:, 0] >= 0).all()


# --- rotation vectors -----------------------------------------------------------------------

def test_matrix_from_rotvec_matches_scipy_and_opencv():
    rng = np.random.default_rng(3)
    angles = np.concatenate([rng.uniform(0, 3 * np.pi, 2000), [0.0, 1e-12, 1e-8, np.pi, 2 * np.pi]])
    R_scipy, axes = rotations_with_angles(angles, seed=3)
    rotvecs = axes * angles[:, None]
    R = rot.matrix_from_rotvec(rotvecs)
    np.testing.assert_allclose(R, R_scipy.as_matrix(), atol=TOL)
    R_cv = np.array([cv2.Rodrigues(r)[0] for r in rotvecs[::4]])
    np.testing.assert_allclose(R[::4], R_cv, atol=TOL)
    np.testing.assert_array_equal(rot.so3_exp(rotvecs), R)


def test_matrix_from_rotvec_is_the_matrix_exponential_of_hat():
    rng = np.random.default_rng(4)
    rotvecs = rng.normal(size=(50, 3)) * 1.5
    expected = np.array([expm(rot.hat(r)) for r in rotvecs])
    np.testing.assert_allclose(rot.matrix_from_rotvec(rotvecs), expected, atol=1e-12)


def test_rotvec_from_matrix_matches_scipy_and_opencv(random_rotations):
    rotvec = rot.rotvec_from_matrix(random_rotations.as_matrix())
    np.testing.assert_allclose(rotvec, random_rotations.as_rotvec(), atol=TOL)
    # OpenCV's own Rodrigues loses digits right at 0 and pi: compare where it is exact.
    angle = np.linalg.norm(rotvec, axis=1)
    sample = np.flatnonzero((angle > 1e-3) & (angle < np.pi - 1e-3))[:500]
    rotvec_cv = np.array([cv2.Rodrigues(random_rotations[i].as_matrix())[0][:, 0] for i in sample])
    np.testing.assert_allclose(rotvec[sample], rotvec_cv, atol=TOL)
    np.testing.assert_array_equal(rot.so3_log(random_rotations.as_matrix()), rotvec)


@pytest.mark.parametrize("theta", [0.0, 1e-15, 1e-12, 1e-8, 1e-4])
def test_rotvec_from_matrix_keeps_relative_precision_at_tiny_angles(theta):
    R, axes = rotations_with_angles(np.full(100, theta), seed=5)
    rotvec = rot.rotvec_from_matrix(R.as_matrix())
    # relative, not just absolute, agreement: the trace formula would return 0 here
    np.testing.assert_allclose(rotvec, axes * theta, rtol=0, atol=TOL * max(theta, 1e-300))
    np.testing.assert_allclose(rotvec, R.as_rotvec(), rtol=0, atol=TOL * max(theta, 1e-300))


def test_rotvec_from_matrix_just_below_pi_matches_scipy():
    R, axes = rotations_with_angles(np.full(500, np.pi - 1e-9), seed=6)
    rotvec = rot.rotvec_from_matrix(R.as_matrix())
    np.testing.assert_allclose(rotvec, R.as_rotvec(), atol=TOL)
    np.testing.assert_allclose(rotvec, axes * (np.pi - 1e-9), atol=TOL)


def test_rotvec_from_matrix_at_exactly_pi_is_the_same_rotation_as_scipy():
    R, axes = rotations_with_angles(np.full(500, np.pi), seed=7)
    rotvec = rot.rotvec_from_matrix(R.as_matrix())
    # at pi, +n and -n are one rotation: compare up to the sign, and as matrices
    sign_free = np.minimum(np.abs(rotvec - R.as_rotvec()).max(1), np.abs(rotvec + R.as_rotvec()).max(1))
    assert sign_free.max() < TOL
    np.testing.assert_allclose(np.linalg.norm(rotvec, axis=1), np.pi, atol=TOL)
    np.testing.assert_allclose(rot.matrix_from_rotvec(rotvec), R.as_matrix(), atol=TOL)


# --- round trips (property tests) -----------------------------------------------------------

@property_settings
@given(unit_quaternions)
def test_quaternion_matrix_round_trip_gives_the_canonical_quaternion(q):
    back = rot.quaternion_from_matrix(rot.matrix_from_quaternion(q))
    assert back[0] >= 0
    assert quaternion_distance(back, q) < 1e-12
    if abs(q[0]) > 1e-9:  # at w ~ 0 rounding may pick either sign of the double cover
        np.testing.assert_allclose(back, quat.canonical_quaternion(q), atol=1e-12)


@property_settings
@given(arrays(np.float64, 3, elements=st.floats(-1, 1)).filter(lambda v: 1e-3 < np.linalg.norm(v) < 1),
       st.floats(0, np.pi - 1e-6))
def test_rotvec_matrix_round_trip_below_pi(direction, angle):
    rotvec = direction / np.linalg.norm(direction) * angle
    np.testing.assert_allclose(rot.rotvec_from_matrix(rot.matrix_from_rotvec(rotvec)), rotvec, atol=1e-12)
    np.testing.assert_allclose(quat.rotvec_from_quaternion(quat.quaternion_from_rotvec(rotvec)), rotvec,
                               atol=1e-12)


# --- exp / log, Jacobians, projection -------------------------------------------------------

@property_settings
@given(unit_quaternions)
def test_so3_exp_of_log_is_the_identity_map(q):
    R = rot.matrix_from_quaternion(q)
    np.testing.assert_allclose(rot.so3_exp(rot.so3_log(R)), R, atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-3, 0.5, 2.0, np.pi - 1e-9, np.pi])
def test_left_jacobian_is_the_integral_of_the_exponential_and_inverts(angle):
    rotvec = np.array([0.48, -0.6, 0.64]) * angle
    # J = integral_0^1 exp(s [phi]x) ds: the top-right block of expm([[A, I], [0, 0]])
    block = np.zeros((6, 6))
    block[:3, :3], block[:3, 3:] = rot.hat(rotvec), np.eye(3)
    expected = expm(block)[:3, 3:]
    J = rot.so3_left_jacobian(rotvec)
    np.testing.assert_allclose(J, expected, atol=1e-12)
    np.testing.assert_allclose(rot.so3_left_jacobian_inverse(rotvec) @ J, np.eye(3), atol=1e-12)


def test_left_jacobian_inverse_rejects_angles_of_two_pi():
    with pytest.raises(ValueError, match=r"^rotvec: angle must be < 2π"):
        rot.so3_left_jacobian_inverse([2 * np.pi, 0.0, 0.0])


def test_project_to_so3_is_the_nearest_rotation_even_for_reflections():
    rng = np.random.default_rng(13)
    R = Rotation.random(300, rng=rng).as_matrix()
    noisy = R + rng.normal(scale=0.05, size=R.shape)
    noisy[:100] = noisy[:100] @ np.diag([1.0, 1.0, -1.0])  # det < 0: plain U V^T would reflect
    projected = rot.project_to_so3(noisy)
    rot.check_rotation_matrix(projected, tol=1e-12)
    for M, P in zip(noisy, projected):
        # Kabsch: the rotation minimising sum |M e_i - R e_i|^2 = |M - R|_F^2
        nearest, _ = Rotation.align_vectors(M.T, np.eye(3))
        np.testing.assert_allclose(P, nearest.as_matrix(), atol=1e-9)
    np.testing.assert_allclose(rot.project_to_so3(R), R, atol=1e-14)


def test_project_to_so3_rejects_a_rank_one_matrix():
    with pytest.raises(ValueError, match=r"^M: must have rank >= 2"):
        rot.project_to_so3(np.outer([1.0, 2.0, 3.0], [0.0, 1.0, 0.0]))


# --- validation -----------------------------------------------------------------------------

@pytest.mark.parametrize(
    "call, pattern",
    [
        (lambda: rot.matrix_from_quaternion([1.0, 2.0, 0.0, 0.0]),
         r"^q: must be a unit quaternion.*got \[1\., 2\., 0\., 0\.\] with norm 2\.23606798"),
        (lambda: rot.matrix_from_quaternion([0.0, 0.0, 0.0, 0.0]), r"^q: must not be the zero quaternion"),
        (lambda: rot.matrix_from_quaternion([1.0, 0.0, 0.0]), r"^q: must have shape \(\.\.\., 4\), got shape \(3,\)"),
        (lambda: rot.quaternion_from_matrix(2 * np.eye(3)), r"^R: must be a rotation matrix.*max \|R\^T R - I\| = 3"),
        (lambda: rot.rotvec_from_matrix(np.diag([1.0, 1.0, -1.0])),
         r"^R: must be a rotation matrix.*det = -1, a reflection"),
        (lambda: rot.matrix_from_rotvec(["a", "b", "c"]), r"^rotvec: must be an array of numbers"),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument_and_value(call, pattern):
    with pytest.raises(ValueError, match=pattern):
        call()


def test_check_rotation_matrix_names_the_first_bad_item_of_a_batch():
    R = np.tile(np.eye(3), (4, 1, 1))
    R[2] = np.diag([1.0, -1.0, -1.0]) @ np.diag([1.0, 1.0, -1.0])
    with pytest.raises(ValueError, match=r"^R_world_cam\[2\]: must be a rotation matrix"):
        rot.check_rotation_matrix(R, "R_world_cam")


# --- axis-angle and Rx / Ry / Rz (the textbook's Theorem 2.2 and Fig. 2.4) -----------------

def test_Rx_Ry_Rz_match_scipy_single_axis_rotations_and_the_books_matrices():
    rng = np.random.default_rng(21)
    angles = rng.uniform(-2 * np.pi, 2 * np.pi, 200)
    for axis, R in (("x", rot.Rx), ("y", rot.Ry), ("z", rot.Rz)):
        expected = Rotation.from_euler(axis, angles[:, None]).as_matrix()
        np.testing.assert_allclose(R(angles), expected, rtol=0, atol=1e-15)
        np.testing.assert_allclose(R(np.degrees(angles), degrees=True), expected, rtol=0, atol=1e-15)
    c, s = np.cos(0.3), np.sin(0.3)        # Fig. 2.4 by hand
    np.testing.assert_array_equal(rot.Rx(0.3), [[1, 0, 0], [0, c, -s], [0, s, c]])
    np.testing.assert_array_equal(rot.Ry(0.3), [[c, 0, s], [0, 1, 0], [-s, 0, c]])
    np.testing.assert_array_equal(rot.Rz(0.3), [[c, -s, 0], [s, c, 0], [0, 0, 1]])
    assert rot.Rz(np.zeros((2, 5))).shape == (2, 5, 3, 3)


def test_the_books_roll_pitch_yaw_product_is_lowercase_xyz():
    from pipeline.geometry.euler import matrix_from_euler

    a, b, g = 0.3, -0.7, 1.9
    np.testing.assert_allclose(rot.Rz(g) @ rot.Ry(b) @ rot.Rx(a), matrix_from_euler((a, b, g), "xyz"),
                               rtol=0, atol=1e-15)


def test_matrix_from_axis_angle_matches_scipy_from_rotvec_for_any_axis_length():
    rng = np.random.default_rng(22)
    axis = rng.normal(size=(500, 3)) * rng.uniform(0.01, 10, (500, 1))
    angle = rng.uniform(-4 * np.pi, 4 * np.pi, 500)
    n = axis / np.linalg.norm(axis, axis=1, keepdims=True)
    expected = Rotation.from_rotvec(n * angle[:, None]).as_matrix()
    np.testing.assert_allclose(rot.matrix_from_axis_angle(axis, angle), expected, rtol=0, atol=1e-14)
    np.testing.assert_allclose(rot.matrix_from_axis_angle(axis, np.degrees(angle), degrees=True), expected,
                               rtol=0, atol=1e-14)
    np.testing.assert_allclose(rot.matrix_from_axis_angle([0, 0, 2.0], 0.4), rot.Rz(0.4), rtol=0, atol=1e-16)
    with pytest.raises(ValueError, match=r"^axis\[1\]: must be non-zero"):
        rot.matrix_from_axis_angle([[1, 0, 0], [0, 0, 0]], 0.1)
