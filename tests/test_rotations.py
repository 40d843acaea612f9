"""pipeline.geometry.rotations against independent oracles: scipy's Rotation / Slerp, OpenCV's Rodrigues,
scipy.linalg.expm, the Kabsch solution of Rotation.align_vectors, and the textbook slerp formula.

scipy quaternions are scalar last (x, y, z, w); ours are scalar first: converted here only.
"""
from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.linalg import expm
from scipy.spatial.transform import Rotation, Slerp

from pipeline.geometry import rotations as rot

TOL = 1e-9
SEQUENCES = ["xyz", "xzy", "yxz", "yzx", "zxy", "zyx", "xyx", "xzx", "yxy", "yzy", "zxz", "zyz"]
ALL_SEQUENCES = SEQUENCES + [s.upper() for s in SEQUENCES]


def wxyz(q_xyzw):
    return np.asarray(q_xyzw)[..., [3, 0, 1, 2]]


def xyzw(q_wxyz):
    return np.asarray(q_wxyz)[..., [1, 2, 3, 0]]


def quaternion_distance(a, b):
    """Distance between quaternions as rotations (q and -q are one rotation)."""
    return np.minimum(np.abs(a - b).max(axis=-1), np.abs(a + b).max(axis=-1))


def rotation_angle_between(qa, qb):
    """Rotation angle of qa^-1 qb, computed with scipy."""
    return (Rotation.from_quat(xyzw(qa)).inv() * Rotation.from_quat(xyzw(qb))).magnitude()


def wrapped(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


@pytest.fixture(scope="module")
def random_rotations():
    return Rotation.random(5000, rng=np.random.default_rng(20240601))


def rotations_with_angles(angles, seed=0):
    """scipy Rotations of the given angles about random axes."""
    rng = np.random.default_rng(seed)
    axes = rng.normal(size=(len(angles), 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return Rotation.from_rotvec(axes * np.asarray(angles)[:, None]), axes


unit_quaternions = (
    arrays(np.float64, 4, elements=st.floats(-1, 1))
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(lambda q: q / np.linalg.norm(q))
)
vectors = arrays(np.float64, 3, elements=st.floats(-10, 10))
property_settings = settings(max_examples=60, deadline=None)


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


# --- quaternion <-> matrix --------------------------------------------------------------------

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


# --- rotation vectors -------------------------------------------------------------------------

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


def test_quaternion_from_rotvec_matches_scipy_including_angles_above_pi():
    rng = np.random.default_rng(8)
    rotvecs = rng.normal(size=(3000, 3)) * 2.5
    rotvecs[:3] = [[0, 0, 0], [1e-12, 0, 0], [0, 0, 3 * np.pi]]
    q = rot.quaternion_from_rotvec(rotvecs)
    # scipy keeps w = cos(theta / 2) as the exponential map gives it, like us
    np.testing.assert_allclose(q, wxyz(Rotation.from_rotvec(rotvecs).as_quat()), atol=TOL)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)


def test_rotvec_from_quaternion_matches_scipy(random_rotations):
    q = wxyz(random_rotations.as_quat())
    np.testing.assert_allclose(rot.rotvec_from_quaternion(q), random_rotations.as_rotvec(), atol=TOL)
    np.testing.assert_allclose(rot.rotvec_from_quaternion(-q), random_rotations.as_rotvec(), atol=TOL)
    tiny = Rotation.from_rotvec([[1e-13, -2e-13, 3e-13]])
    np.testing.assert_allclose(rot.rotvec_from_quaternion(wxyz(tiny.as_quat())), tiny.as_rotvec(),
                               rtol=1e-12, atol=0)


def test_axis_angle_conversions_match_scipy_rotvec():
    rng = np.random.default_rng(9)
    axis = rng.normal(size=(1000, 3)) * 3.0  # not unit: normalised by the function
    angle = rng.uniform(-np.pi, np.pi, 1000)
    unit_axis = axis / np.linalg.norm(axis, axis=1, keepdims=True)
    q = rot.quaternion_from_axis_angle(axis, angle)
    np.testing.assert_allclose(q, wxyz(Rotation.from_rotvec(unit_axis * angle[:, None]).as_quat()), atol=TOL)
    axis_back, angle_back = rot.axis_angle_from_quaternion(q)
    assert ((angle_back >= 0) & (angle_back <= np.pi)).all()
    np.testing.assert_allclose(axis_back * angle_back[:, None], unit_axis * angle[:, None], atol=TOL)
    axis0, angle0 = rot.axis_angle_from_quaternion([1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(axis0, [1.0, 0.0, 0.0])
    assert angle0 == 0.0


# --- Euler angles -----------------------------------------------------------------------------

@pytest.mark.parametrize("seq", ALL_SEQUENCES)
def test_matrix_from_euler_matches_scipy(seq):
    rng = np.random.default_rng(10)
    angles = rng.uniform(-np.pi, np.pi, (2000, 3))
    np.testing.assert_allclose(rot.matrix_from_euler(angles, seq),
                               Rotation.from_euler(seq, angles).as_matrix(), atol=TOL)
    np.testing.assert_allclose(rot.quaternion_from_euler(angles, seq),
                               wxyz(Rotation.from_euler(seq, angles).as_quat(canonical=True)), atol=TOL)


def test_matrix_from_euler_follows_the_textbook_roll_pitch_yaw_product():
    def Rx(a):
        return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])

    def Ry(a):
        return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])

    def Rz(a):
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])

    a, b, c = 0.3, -1.1, 2.5
    np.testing.assert_allclose(rot.matrix_from_euler([a, b, c], "xyz"), Rz(c) @ Ry(b) @ Rx(a), atol=1e-15)
    np.testing.assert_allclose(rot.matrix_from_euler([a, b, c], "XYZ"), Rx(a) @ Ry(b) @ Rz(c), atol=1e-15)
    np.testing.assert_allclose(rot.matrix_from_euler(np.rad2deg([a, b, c]), "ZYX", degrees=True),
                               Rz(a) @ Ry(b) @ Rx(c), atol=1e-15)


@pytest.mark.parametrize("seq", ALL_SEQUENCES)
def test_euler_from_matrix_matches_scipy_and_round_trips(seq, random_rotations):
    R = random_rotations.as_matrix()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a random rotation may, rarely, lie near the lock
        expected = random_rotations.as_euler(seq)
        angles = rot.euler_from_matrix(R, seq)
    assert np.abs(wrapped(angles - expected)).max() < TOL
    np.testing.assert_allclose(rot.matrix_from_euler(angles, seq), R, atol=1e-12)
    assert (np.abs(angles) <= np.pi).all()
    np.testing.assert_allclose(rot.euler_from_matrix(R[:10], seq, degrees=True), np.rad2deg(angles[:10]))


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
    with pytest.warns(rot.GimbalLockWarning, match="gimbal lock in 200 of 200"):
        angles = rot.euler_from_matrix(R.as_matrix(), seq)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        expected = R.as_euler(seq)
    np.testing.assert_array_equal(angles[:, 2], 0.0)
    assert np.abs(wrapped(angles - expected)).max() < TOL
    # the defined choice still describes the rotation exactly
    np.testing.assert_allclose(rot.matrix_from_euler(angles, seq), R.as_matrix(), atol=1e-12)


def test_euler_from_matrix_away_from_gimbal_lock_does_not_warn():
    R = rot.matrix_from_euler([[0.1, 0.2, 0.3], [1.0, 1.5, -2.0]], "xyz")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rot.euler_from_matrix(R, "xyz")


@pytest.mark.parametrize("bad_seq", ["xy", "xyy", "xYz", "abc", "xyzx", 3])
def test_euler_functions_reject_a_bad_sequence_naming_seq(bad_seq):
    with pytest.raises(ValueError, match=r"^seq: must be 3 axes"):
        rot.matrix_from_euler([0.1, 0.2, 0.3], bad_seq)
    with pytest.raises(ValueError, match=r"^seq: "):
        rot.euler_from_matrix(np.eye(3), bad_seq)


# --- quaternion algebra -----------------------------------------------------------------------

def test_quaternion_multiply_matches_scipy_composition(random_rotations):
    a, b = random_rotations[:2500], random_rotations[2500:]
    product = rot.quaternion_multiply(wxyz(a.as_quat()), wxyz(b.as_quat()))
    assert (quaternion_distance(product, wxyz((a * b).as_quat())) < TOL).all()


def test_quaternion_rotate_matches_scipy_apply_and_the_matrix(random_rotations):
    v = np.random.default_rng(12).normal(size=(5000, 3))
    q = wxyz(random_rotations.as_quat())
    rotated = rot.quaternion_rotate(q, v)
    np.testing.assert_allclose(rotated, random_rotations.apply(v), atol=TOL)
    np.testing.assert_allclose(rotated, (rot.matrix_from_quaternion(q) @ v[..., None])[..., 0], atol=TOL)
    # one rotation, many vectors
    np.testing.assert_allclose(rot.quaternion_rotate(q[0], v), random_rotations[0].apply(v), atol=TOL)


@property_settings
@given(unit_quaternions, unit_quaternions, unit_quaternions)
def test_quaternion_multiply_is_associative(a, b, c):
    left = rot.quaternion_multiply(rot.quaternion_multiply(a, b), c)
    right = rot.quaternion_multiply(a, rot.quaternion_multiply(b, c))
    np.testing.assert_allclose(left, right, atol=1e-14)


@property_settings
@given(arrays(np.float64, 4, elements=st.floats(-5, 5)).filter(lambda q: np.linalg.norm(q) > 1e-3))
def test_quaternion_inverse_gives_the_identity_for_any_nonzero_quaternion(q):
    identity = [1.0, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(rot.quaternion_multiply(q, rot.quaternion_inverse(q)), identity, atol=1e-13)
    np.testing.assert_allclose(rot.quaternion_multiply(rot.quaternion_inverse(q), q), identity, atol=1e-13)
    unit = rot.normalize_quaternion(q)
    np.testing.assert_allclose(rot.quaternion_inverse(unit), rot.quaternion_conjugate(unit), atol=1e-15)


@property_settings
@given(unit_quaternions, unit_quaternions, vectors)
def test_rotating_by_a_product_is_rotating_twice(a, b, v):
    twice = rot.quaternion_rotate(a, rot.quaternion_rotate(b, v))
    np.testing.assert_allclose(rot.quaternion_rotate(rot.quaternion_multiply(a, b), v), twice, atol=1e-12)


def test_canonical_quaternion_picks_the_sign_like_scipy():
    q = np.array([[-0.5, 0.5, 0.5, 0.5], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -0.6, 0.8], [0, 0, 0, -1.0]])
    canonical = rot.canonical_quaternion(q)
    np.testing.assert_array_equal(canonical, wxyz(Rotation.from_quat(xyzw(q)).as_quat(canonical=True)))


# --- round trips (property tests) -------------------------------------------------------------

@property_settings
@given(unit_quaternions)
def test_quaternion_matrix_round_trip_gives_the_canonical_quaternion(q):
    back = rot.quaternion_from_matrix(rot.matrix_from_quaternion(q))
    assert back[0] >= 0
    assert quaternion_distance(back, q) < 1e-12
    if abs(q[0]) > 1e-9:  # at w ~ 0 rounding may pick either sign of the double cover
        np.testing.assert_allclose(back, rot.canonical_quaternion(q), atol=1e-12)


@property_settings
@given(arrays(np.float64, 3, elements=st.floats(-1, 1)).filter(lambda v: 1e-3 < np.linalg.norm(v) < 1),
       st.floats(0, np.pi - 1e-6))
def test_rotvec_matrix_round_trip_below_pi(direction, angle):
    rotvec = direction / np.linalg.norm(direction) * angle
    np.testing.assert_allclose(rot.rotvec_from_matrix(rot.matrix_from_rotvec(rotvec)), rotvec, atol=1e-12)
    np.testing.assert_allclose(rot.rotvec_from_quaternion(rot.quaternion_from_rotvec(rotvec)), rotvec,
                               atol=1e-12)


@property_settings
@given(unit_quaternions, st.sampled_from(ALL_SEQUENCES))
def test_euler_round_trip_reproduces_the_rotation(q, seq):
    R = rot.matrix_from_quaternion(q)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", rot.GimbalLockWarning)
        angles = rot.euler_from_matrix(R, seq)
    np.testing.assert_allclose(rot.matrix_from_euler(angles, seq), R, atol=1e-6)


# --- exp / log, Jacobians, projection ---------------------------------------------------------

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


# --- interpolation ----------------------------------------------------------------------------

def scipy_slerp(q0, q1, t):
    return wxyz(Slerp([0.0, 1.0], Rotation.from_quat(xyzw(np.stack([q0, q1]))))(t).as_quat())


def test_slerp_matches_scipy_slerp(random_rotations):
    t = np.linspace(0.0, 1.0, 257)
    q = wxyz(random_rotations.as_quat())
    for q0, q1 in zip(q[:100], q[100:200]):
        ours = rot.slerp(q0, q1, t)
        assert quaternion_distance(ours, scipy_slerp(q0, q1, t)).max() < TOL
        np.testing.assert_allclose(np.linalg.norm(ours, axis=1), 1.0, atol=1e-12)


def test_slerp_takes_short_arc_for_negated_end(random_rotations):
    t = np.linspace(0.0, 1.0, 101)
    q = wxyz(random_rotations.as_quat())
    for q0, q1 in zip(q[:50], q[50:100]):
        expected = scipy_slerp(q0, q1, t)  # scipy works on rotations: -q1 is q1
        assert quaternion_distance(rot.slerp(q0, -q1, t), expected).max() < TOL
        assert quaternion_distance(rot.slerp(-q0, q1, t), expected).max() < TOL
        # and the arc swept is the short one: at most pi of rotation
        assert rotation_angle_between(q0, rot.slerp(q0, -q1, 1.0)) <= np.pi + 1e-12


def test_slerp_with_shortest_false_follows_the_textbook_formula_on_the_long_arc():
    rng = np.random.default_rng(14)
    t = np.linspace(0.0, 1.0, 101)
    for _ in range(50):
        q0, q1 = wxyz(Rotation.random(2, rng=rng).as_quat())
        if q0 @ q1 > 0:
            q1 = -q1  # make the as-given arc the long one
        omega = np.arccos(np.clip(q0 @ q1, -1, 1))
        textbook = (np.sin((1 - t) * omega)[:, None] * q0 + np.sin(t * omega)[:, None] * q1) / np.sin(omega)
        np.testing.assert_allclose(rot.slerp(q0, q1, t, shortest=False), textbook, atol=1e-9)
        # it sweeps more than pi of rotation: 2 omega in total
        np.testing.assert_allclose(rotation_angle_between(q0, rot.slerp(q0, q1, 0.5, shortest=False)),
                                   min(omega, 2 * np.pi - omega), atol=1e-9)


def test_slerp_moves_at_constant_angular_velocity(random_rotations):
    t = np.linspace(0.0, 1.0, 1001)
    q = wxyz(random_rotations.as_quat())
    for q0, q1 in zip(q[:20], q[20:40]):
        path = rot.slerp(q0, q1, t)
        steps = rotation_angle_between(path[:-1], path[1:])
        total = rotation_angle_between(q0, q1)
        np.testing.assert_allclose(steps, total / 1000, atol=1e-12)


@pytest.mark.parametrize("shortest", [True, False])
@pytest.mark.parametrize("gap", [0.0, 1e-15, 1e-10, 1e-6])
def test_slerp_is_unit_and_finite_for_nearly_equal_and_nearly_opposite_ends(gap, shortest):
    rng = np.random.default_rng(15)
    t = np.linspace(-0.5, 1.5, 2001)
    q0 = rot.normalize_quaternion(rng.normal(size=4))
    q_near = rot.normalize_quaternion(q0 + gap * rng.normal(size=4))
    with np.errstate(all="raise"):  # no 0/0, no overflow anywhere
        near = rot.slerp(q0, q_near, t, shortest=shortest)
        opposite = rot.slerp(q0, -q_near, t, shortest=shortest)
    for path in (near, opposite):
        assert np.isfinite(path).all()
        np.testing.assert_allclose(np.linalg.norm(path, axis=1), 1.0, atol=1e-12)
    inside = (t >= 0) & (t <= 1)
    assert quaternion_distance(near[inside], scipy_slerp(q0, q_near, t[inside])).max() < TOL
    if shortest:
        assert quaternion_distance(opposite[inside], scipy_slerp(q0, q_near, t[inside])).max() < TOL
    else:  # the long way from q0 to -q0: a full turn of rotation, still ending at -q_near
        np.testing.assert_allclose(rot.slerp(q0, -q_near, 1.0, shortest=False), -q_near, atol=1e-12)


def test_slerp_hits_both_ends():
    q0, q1 = wxyz(Rotation.random(2, rng=np.random.default_rng(16)).as_quat())
    q1 = q1 if q0 @ q1 > 0 else -q1
    np.testing.assert_allclose(rot.slerp(q0, q1, 0.0), q0, atol=1e-15)
    np.testing.assert_allclose(rot.slerp(q0, q1, 1.0), q1, atol=1e-15)


def test_slerp_broadcasts_t_against_batches_of_ends():
    q = wxyz(Rotation.random(6, rng=np.random.default_rng(17)).as_quat())
    assert rot.slerp(q[0], q[1], 0.25).shape == (4,)
    assert rot.slerp(q[0], q[1], np.linspace(0, 1, 7)).shape == (7, 4)
    assert rot.slerp(q[0], q[1], np.zeros((2, 5))).shape == (2, 5, 4)
    pairwise = rot.slerp(q[:3], q[3:], np.array([0.1, 0.5, 0.9]))
    for k, tk in enumerate([0.1, 0.5, 0.9]):
        np.testing.assert_allclose(pairwise[k], rot.slerp(q[k], q[3 + k], tk), atol=1e-15)
    grid = rot.slerp(q[:3], q[3:], np.linspace(0, 1, 4)[:, None])
    assert grid.shape == (4, 3, 4)
    np.testing.assert_allclose(grid[2, 1], rot.slerp(q[1], q[4], 2 / 3), atol=1e-15)


def test_nlerp_is_unit_on_the_slerp_arc_and_agrees_at_ends_and_midpoint(random_rotations):
    q = wxyz(random_rotations.as_quat())
    t = np.array([0.0, 0.5, 1.0])
    for q0, q1 in zip(q[:50], q[50:100]):
        n = rot.nlerp(q0, q1, np.linspace(0, 1, 11))
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-14)
        assert quaternion_distance(rot.nlerp(q0, q1, t), rot.slerp(q0, q1, t)).max() < 1e-12
        lerped = rot.lerp(q0, q1, 0.3)
        q1_near = q1 if q0 @ q1 >= 0 else -q1
        np.testing.assert_allclose(lerped, 0.7 * q0 + 0.3 * q1_near, atol=1e-15)


def test_nlerp_through_zero_is_refused():
    q = np.array([1.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="nlerp passes through the zero quaternion"):
        rot.nlerp(q, -q, 0.5, shortest=False)


# --- validation -------------------------------------------------------------------------------

@pytest.mark.parametrize(
    "call, pattern",
    [
        (lambda: rot.matrix_from_quaternion([1.0, 2.0, 0.0, 0.0]),
         r"^q: must be a unit quaternion.*got \[1\., 2\., 0\., 0\.\] with norm 2\.23606798"),
        (lambda: rot.matrix_from_quaternion([0.0, 0.0, 0.0, 0.0]), r"^q: must not be the zero quaternion"),
        (lambda: rot.normalize_quaternion([0.0, 0.0, 1e-13, 0.0]), r"^q: must not be the zero quaternion"),
        (lambda: rot.rotvec_from_quaternion([1.0, np.nan, 0.0, 0.0]), r"^q: must be finite, got \[ *1\., +nan"),
        (lambda: rot.matrix_from_quaternion([1.0, 0.0, 0.0]), r"^q: must have shape \(\.\.\., 4\), got shape \(3,\)"),
        (lambda: rot.quaternion_from_matrix(2 * np.eye(3)), r"^R: must be a rotation matrix.*max \|R\^T R - I\| = 3"),
        (lambda: rot.rotvec_from_matrix(np.diag([1.0, 1.0, -1.0])), r"^R: must be a rotation matrix.*det = -1, a reflection"),
        (lambda: rot.euler_from_matrix(np.full((3, 3), np.inf), "xyz"), r"^R: must be finite"),
        (lambda: rot.matrix_from_rotvec(["a", "b", "c"]), r"^rotvec: must be an array of numbers"),
        (lambda: rot.slerp([1, 0, 0, 0], [0.0, 2.0, 0.0, 0.0], 0.5), r"^q1: must be a unit quaternion"),
        (lambda: rot.slerp([1, 0, 0, 0], [1, 0, 0, 0], [0.5, np.nan]), r"^t\[1\]: must be finite, got nan"),
        (lambda: rot.quaternion_from_axis_angle([0.0, 0.0, 0.0], 1.0), r"^axis: must be non-zero"),
        (lambda: rot.quaternion_rotate([1, 0, 0, 0], [1.0, 2.0]), r"^v: must have shape \(\.\.\., 3\)"),
        (lambda: rot.matrix_from_euler([0.1, np.inf, 0.0], "xyz"), r"^angles: must be finite"),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument_and_value(call, pattern):
    with pytest.raises(ValueError, match=pattern):
        call()


def test_validation_names_the_first_bad_item_of_a_batch():
    q = np.tile([1.0, 0.0, 0.0, 0.0], (2, 5, 1))
    q[1, 3] = [0.9, 0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match=r"^q_world_cam\[1, 3\]: must be a unit quaternion.*norm 0\.9\b"):
        rot.check_quaternion(q, "q_world_cam")
    R = np.tile(np.eye(3), (4, 1, 1))
    R[2] = np.diag([1.0, -1.0, -1.0]) @ np.diag([1.0, 1.0, -1.0])
    with pytest.raises(ValueError, match=r"^R_world_cam\[2\]: must be a rotation matrix"):
        rot.check_rotation_matrix(R, "R_world_cam")


def test_unit_check_accepts_small_drift_and_renormalises():
    q = np.array([1.0 + 5e-7, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(rot.check_quaternion(q), q)
    R = rot.matrix_from_quaternion(q)
    np.testing.assert_allclose(R, np.eye(3), atol=1e-15)
    with pytest.raises(ValueError, match="unit quaternion"):
        rot.check_quaternion([1.0 + 2e-6, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(rot.normalize_quaternion([0.0, 3.0, 0.0, 4.0]), [0.0, 0.6, 0.0, 0.8])
