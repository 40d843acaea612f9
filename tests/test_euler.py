"""pipeline.geometry.euler against scipy's Rotation.from_euler / as_euler (all 24 sequences, gimbal
lock included) and the textbook elementary-rotation products."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from so3_oracles import ALL_SEQUENCES, TOL, property_settings, scipy_random_rotations, unit_quaternions, wrapped, wxyz

from pipeline.geometry import euler
from pipeline.geometry import rotations as rot


@pytest.fixture(scope="module")
def random_rotations():
    return scipy_random_rotations()


# --- Euler angles ---------------------------------------------------------------------------

@pytest.mark.parametrize("seq", ALL_SEQUENCES)
def test_matrix_from_euler_matches_scipy(seq):
    rng = np.random.default_rng(10)
    angles = rng.uniform(-np.pi, np.pi, (2000, 3))
    np.testing.assert_allclose(euler.matrix_from_euler(angles, seq),
                               Rotation.from_euler(seq, angles).as_matrix(), atol=TOL)
    np.testing.assert_allclose(euler.quaternion_from_euler(angles, seq),
                               wxyz(Rotation.from_euler(seq, angles).as_quat(canonical=True)), atol=TOL)


def test_matrix_from_euler_follows_the_textbook_roll_pitch_yaw_product():
    def Rx(a):
        return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])

    def Ry(a):
        return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])

    def Rz(a):
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])

    a, b, c = 0.3, -1.1, 2.5
    np.testing.assert_allclose(euler.matrix_from_euler([a, b, c], "xyz"), Rz(c) @ Ry(b) @ Rx(a), atol=1e-15)
    np.testing.assert_allclose(euler.matrix_from_euler([a, b, c], "XYZ"), Rx(a) @ Ry(b) @ Rz(c), atol=1e-15)
    np.testing.assert_allclose(euler.matrix_from_euler(np.rad2deg([a, b, c]), "ZYX", degrees=True),
                               Rz(a) @ Ry(b) @ Rx(c), atol=1e-15)


@pytest.mark.parametrize("seq", ALL_SEQUENCES)
def test_euler_from_matrix_matches_scipy_and_round_trips(seq, random_rotations):
    R = random_rotations.as_matrix()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a random rotation may, rarely, lie near the lock
        expected = random_rotations.as_euler(seq)
        angles = euler.euler_from_matrix(R, seq)
    assert np.abs(wrapped(angles - expected)).max() < TOL
    np.testing.assert_allclose(euler.matrix_from_euler(angles, seq), R, atol=1e-12)
    assert (np.abs(angles) <= np.pi).all()
    np.testing.assert_allclose(euler.euler_from_matrix(R[:10], seq, degrees=True), np.rad2deg(angles[:10]))


def gimbal_locked_angles(seq, n, rng):
    """Angles whose middle one is at the singularity: 0 / pi (proper Euler), +-pi/2 (Tait-Bryan)."""
    angles = rng.uniform(-np.pi, np.pi, (n, 3))
    proper = seq[0].lower() == seq[2].lower()
    singular = [0.0, np.pi] if proper else [np.pi / 2, -np.pi / 2]
    angles[:, 1] = rng.choice(singular, n)
    return angles


@pytest.mark.parametrize("seq", ALL_SEQUENCES)
def test_euler_from_matrix_at_gimbal_lock_warns_and_sets_the_third_angle_to_zero(seq):
    rng = np.random.default_rng(11)
    R = Rotation.from_euler(seq, gimbal_locked_angles(seq, 200, rng))
    with pytest.warns(euler.GimbalLockWarning, match="gimbal lock in 200 of 200"):
        angles = euler.euler_from_matrix(R.as_matrix(), seq)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        expected = R.as_euler(seq)
    np.testing.assert_array_equal(angles[:, 2], 0.0)
    assert np.abs(wrapped(angles - expected)).max() < TOL
    # the defined choice still describes the rotation exactly
    np.testing.assert_allclose(euler.matrix_from_euler(angles, seq), R.as_matrix(), atol=1e-12)


def test_euler_from_matrix_away_from_gimbal_lock_does_not_warn():
    R = euler.matrix_from_euler([[0.1, 0.2, 0.3], [1.0, 1.5, -2.0]], "xyz")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        euler.euler_from_matrix(R, "xyz")


@pytest.mark.parametrize("bad_seq", ["xy", "xyy", "xYz", "abc", "xyzx", 3])
def test_euler_functions_reject_a_bad_sequence_naming_seq(bad_seq):
    with pytest.raises(ValueError, match=r"^seq: must be 3 axes"):
        euler.matrix_from_euler([0.1, 0.2, 0.3], bad_seq)
    with pytest.raises(ValueError, match=r"^seq: "):
        euler.euler_from_matrix(np.eye(3), bad_seq)


@property_settings
@given(unit_quaternions, st.sampled_from(ALL_SEQUENCES))
def test_euler_round_trip_reproduces_the_rotation(q, seq):
    R = rot.matrix_from_quaternion(q)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", euler.GimbalLockWarning)
        angles = euler.euler_from_matrix(R, seq)
    np.testing.assert_allclose(euler.matrix_from_euler(angles, seq), R, atol=1e-6)


# --- validation -----------------------------------------------------------------------------

@pytest.mark.parametrize(
    "call, pattern",
    [
        (lambda: euler.euler_from_matrix(np.full((3, 3), np.inf), "xyz"), r"^R: must be finite"),
        (lambda: euler.matrix_from_euler([0.1, np.inf, 0.0], "xyz"), r"^angles: must be finite"),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument_and_value(call, pattern):
    with pytest.raises(ValueError, match=pattern):
        call()
