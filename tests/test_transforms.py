"""pipeline.geometry.transforms against independent oracles: numpy's general inverse and matrix products,
scipy.linalg.expm of the twist matrix, scipy's RigidTransform exponential coordinates, scipy's
Rotation.apply and Slerp.
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.linalg import expm
from scipy.spatial.transform import RigidTransform, Rotation, Slerp

from pipeline.geometry import rotations as rot
from pipeline.geometry import transforms as tf

TOL = 1e-9
property_settings = settings(max_examples=60, deadline=None)

unit_quaternions = (
    arrays(np.float64, 4, elements=st.floats(-1, 1))
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(lambda q: q / np.linalg.norm(q))
)
translations = arrays(np.float64, 3, elements=st.floats(-10, 10))
rigid_transforms = st.builds(
    lambda q, t: tf.transform_from(rot.matrix_from_quaternion(q), t), unit_quaternions, translations
)
scales = st.floats(0.05, 20.0)


def random_rigid(n, seed):
    rng = np.random.default_rng(seed)
    R = Rotation.random(n, rng=rng)
    t = rng.uniform(-5, 5, (n, 3))
    return R, t, tf.transform_from(R.as_matrix(), t)


def twist_matrix(xi):
    """The 4x4 se(3) element of a twist (rho, phi): [[hat(phi), rho], [0, 0]]."""
    M = np.zeros((4, 4))
    M[:3, :3] = rot.hat(xi[3:])
    M[:3, 3] = xi[:3]
    return M


# --- build, apply -----------------------------------------------------------------------------

def test_transform_from_lays_out_the_blocks():
    R, t, T = random_rigid(100, seed=1)
    np.testing.assert_array_equal(T[:, :3, :3], R.as_matrix())
    np.testing.assert_array_equal(T[:, :3, 3], t)
    np.testing.assert_array_equal(T[:, 3], np.tile([0.0, 0.0, 0.0, 1.0], (100, 1)))
    assert tf.transform_from(np.eye(3), np.zeros((7, 3))).shape == (7, 4, 4)


def test_transform_points_matches_homogeneous_product_and_scipy_apply():
    R, t, T = random_rigid(1, seed=2)
    points = np.random.default_rng(2).normal(size=(1000, 3))
    moved = tf.transform_points(T[0], points)
    homogeneous = (T[0] @ np.c_[points, np.ones(1000)].T).T[:, :3]
    np.testing.assert_allclose(moved, homogeneous, atol=1e-12)
    np.testing.assert_allclose(moved, R.apply(points)[...] + t[0], atol=1e-12)


def test_transform_points_broadcasts_a_batch_of_transforms():
    _, _, T = random_rigid(4, seed=3)
    points = np.random.default_rng(3).normal(size=(50, 3))
    moved = tf.transform_points(T, points)
    assert moved.shape == (4, 50, 3)
    for k in range(4):
        np.testing.assert_allclose(moved[k], tf.transform_points(T[k], points), atol=1e-14)
    per_batch = tf.transform_points(T, np.stack([points] * 4))
    np.testing.assert_allclose(per_batch, moved, atol=1e-14)


def test_transform_directions_ignore_the_translation_and_match_scipy_and_the_w0_product():
    R, t, T = random_rigid(3, seed=4)
    d = np.random.default_rng(4).normal(size=(3, 200, 3))
    moved = tf.transform_directions(T, d)
    for k in range(3):
        np.testing.assert_allclose(moved[k], R[k].apply(d[k]), rtol=0, atol=1e-14)   # R d, no t
        w0 = (T[k] @ tf.homogeneous(d[k], w=0.0).T).T                                  # T (d, 0)
        np.testing.assert_allclose(moved[k], w0[:, :3], rtol=0, atol=1e-14)
        np.testing.assert_array_equal(w0[:, 3], 0.0)
    # a direction is the difference of two points (Fig. 1.2): transform_points of both, subtracted
    p, q = np.random.default_rng(5).normal(size=(2, 200, 3))
    np.testing.assert_allclose(tf.transform_directions(T[0], q - p),
                               tf.transform_points(T[0], q) - tf.transform_points(T[0], p), rtol=0, atol=1e-13)
    S = tf.sim3_from(R[0].as_matrix(), t[0], 2.5)
    np.testing.assert_allclose(tf.transform_directions(S, d[0]), 2.5 * R[0].apply(d[0]), rtol=0, atol=1e-13)
    with pytest.raises(ValueError, match=r"^directions: must have shape \(\.\.\., N, 3\)"):
        tf.transform_directions(np.eye(4), [1.0, 2.0, 3.0])


def test_homogeneous_and_dehomogenize_round_trip_and_agree_with_transform_points():
    rng = np.random.default_rng(6)
    points = rng.normal(size=(100, 3))
    h = tf.homogeneous(points)
    np.testing.assert_array_equal(h, np.c_[points, np.ones(100)])
    np.testing.assert_array_equal(tf.dehomogenize(h), points)
    scaled = tf.homogeneous(points, w=-4.0)                       # z (u, v, 1) is the same point
    np.testing.assert_array_equal(scaled[:, 3], -4.0)
    np.testing.assert_allclose(tf.dehomogenize(scaled), points, rtol=1e-15, atol=0)
    _, _, T = random_rigid(1, seed=6)
    np.testing.assert_allclose(tf.dehomogenize((T[0] @ h.T).T), tf.transform_points(T[0], points), atol=1e-14)
    pixels = rng.uniform(0, 640, (50, 2))                         # 2-D: (u, v) -> (u, v, 1)
    np.testing.assert_array_equal(tf.dehomogenize(tf.homogeneous(pixels)), pixels)
    assert tf.homogeneous(np.zeros((2, 5, 3))).shape == (2, 5, 4)
    with pytest.raises(ValueError, match=r"^points_h\[1\]: w = 0 is a direction, not a point"):
        tf.dehomogenize([[1.0, 2.0, 1.0], [1.0, 2.0, 0.0]])
    with pytest.raises(ValueError, match=r"^points: must have shape \(\.\.\., N, d\)"):
        tf.homogeneous([1.0, 2.0])
    with pytest.raises(ValueError, match=r"^points\[0\]: must be finite"):
        tf.homogeneous([[np.nan, 1.0]])


def test_transform_points_rejects_a_single_point_without_the_n_axis():
    with pytest.raises(ValueError, match=r"^points: must have shape \(\.\.\., N, 3\)"):
        tf.transform_points(np.eye(4), [1.0, 2.0, 3.0])


# --- compose, invert --------------------------------------------------------------------------

@property_settings
@given(rigid_transforms, rigid_transforms, rigid_transforms)
def test_compose_is_the_matrix_product_and_associative(T_a_b, T_b_c, T_c_d):
    np.testing.assert_allclose(tf.compose(T_a_b, T_b_c), T_a_b @ T_b_c, atol=1e-12)
    np.testing.assert_allclose(tf.compose(T_a_b, T_b_c, T_c_d),
                               tf.compose(tf.compose(T_a_b, T_b_c), T_c_d), atol=1e-12)
    np.testing.assert_allclose(tf.compose(tf.compose(T_a_b, T_b_c), T_c_d),
                               tf.compose(T_a_b, tf.compose(T_b_c, T_c_d)), atol=1e-11)
    # names cancel: p_a = T_a_b (T_b_c p_c)
    p_c = np.array([[0.3, -1.0, 2.0], [5.0, 0.0, -4.0]])
    np.testing.assert_allclose(tf.transform_points(tf.compose(T_a_b, T_b_c), p_c),
                               tf.transform_points(T_a_b, tf.transform_points(T_b_c, p_c)), atol=1e-11)


@property_settings
@given(rigid_transforms)
def test_invert_transform_matches_numpy_inverse_and_composes_to_identity(T):
    T_inv = tf.invert_transform(T)
    np.testing.assert_allclose(T_inv, np.linalg.inv(T), atol=1e-12)
    np.testing.assert_allclose(tf.compose(T, T_inv), np.eye(4), atol=1e-12)
    np.testing.assert_allclose(tf.compose(T_inv, T), np.eye(4), atol=1e-12)
    np.testing.assert_array_equal(T_inv[3], [0.0, 0.0, 0.0, 1.0])


def test_invert_transform_on_a_batch():
    _, _, T = random_rigid(500, seed=4)
    np.testing.assert_allclose(tf.invert_transform(T), np.linalg.inv(T), atol=1e-12)


def test_invert_transform_refuses_a_similarity_transform():
    with pytest.raises(ValueError, match=r"^T: must be a rigid transform"):
        tf.invert_transform(tf.sim3_from(np.eye(3), [1.0, 2.0, 3.0], 2.0))


def test_compose_needs_at_least_one_transform():
    with pytest.raises(ValueError, match=r"^Ts: compose needs at least one"):
        tf.compose()
    with pytest.raises(ValueError, match=r"^Ts\[1\]: last row must be \[0, 0, 0, 1\]"):
        tf.compose(np.eye(4), np.ones((4, 4)))


# --- exp / log --------------------------------------------------------------------------------

@pytest.mark.slow
def test_se3_exp_matches_the_matrix_exponential_and_scipy_rigid_transform():
    rng = np.random.default_rng(5)
    xi = rng.normal(size=(300, 6))
    xi[:, 3:] *= 1.2
    xi[:3, 3:] = [[0.0, 0.0, 0.0], [1e-12, 0.0, 0.0], [0.0, 0.0, np.pi]]
    T = tf.se3_exp(xi)
    np.testing.assert_allclose(T, np.array([expm(twist_matrix(x)) for x in xi]), atol=1e-12)
    # scipy orders exponential coordinates rotation first: (phi, rho)
    np.testing.assert_allclose(T, RigidTransform.from_exp_coords(xi[:, [3, 4, 5, 0, 1, 2]]).as_matrix(),
                               atol=TOL)


def test_se3_log_matches_scipy_rigid_transform():
    _, _, T = random_rigid(2000, seed=6)
    xi = tf.se3_log(T)
    expected = RigidTransform.from_matrix(T).as_exp_coords()[:, [3, 4, 5, 0, 1, 2]]
    np.testing.assert_allclose(xi, expected, atol=TOL)


@property_settings
@given(rigid_transforms)
def test_se3_exp_of_log_is_the_transform(T):
    np.testing.assert_allclose(tf.se3_exp(tf.se3_log(T)), T, atol=1e-11)


@property_settings
@given(arrays(np.float64, 3, elements=st.floats(-10, 10)),
       arrays(np.float64, 3, elements=st.floats(-1, 1)).filter(lambda v: 1e-3 < np.linalg.norm(v) <= 1),
       st.floats(0, np.pi - 1e-6))
def test_se3_log_of_exp_is_the_twist_below_pi(rho, direction, angle):
    xi = np.concatenate([rho, direction / np.linalg.norm(direction) * angle])
    np.testing.assert_allclose(tf.se3_log(tf.se3_exp(xi)), xi, atol=1e-9)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-6, np.pi - 1e-9, np.pi])
def test_se3_log_is_robust_at_zero_and_pi(angle):
    axis = np.array([2.0, -3.0, 6.0]) / 7.0
    xi = np.concatenate([[0.4, -1.5, 2.0], axis * angle])
    T = tf.se3_exp(xi)
    back = tf.se3_log(T)
    assert np.isfinite(back).all()
    np.testing.assert_allclose(tf.se3_exp(back), T, atol=1e-12)
    if angle < np.pi:
        np.testing.assert_allclose(back, xi, atol=TOL)
    else:  # at pi, (rho, phi) and its mirror with -phi are one transform
        mirror = np.concatenate([rot.so3_left_jacobian_inverse(-xi[3:]) @ T[:3, 3], -xi[3:]])
        assert min(np.abs(back - xi).max(), np.abs(back - mirror).max()) < TOL


# --- Sim(3) -----------------------------------------------------------------------------------

@property_settings
@given(unit_quaternions, translations, scales)
def test_sim3_inverse_matches_numpy_and_scale_is_recovered(q, t, s):
    T = tf.sim3_from(rot.matrix_from_quaternion(q), t, s)
    np.testing.assert_allclose(tf.sim3_scale(T), s, rtol=1e-12)
    np.testing.assert_allclose(tf.invert_sim3(T), np.linalg.inv(T), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(tf.compose(T, tf.invert_sim3(T)), np.eye(4), atol=1e-11)
    np.testing.assert_allclose(tf.sim3_scale(tf.invert_sim3(T)), 1.0 / s, rtol=1e-12)


@property_settings
@given(unit_quaternions, translations, scales, unit_quaternions, translations, scales)
def test_sim3_composition_multiplies_scales_and_applies_s_R_p_plus_t(q1, t1, s1, q2, t2, s2):
    A = tf.sim3_from(rot.matrix_from_quaternion(q1), t1, s1)
    B = tf.sim3_from(rot.matrix_from_quaternion(q2), t2, s2)
    np.testing.assert_allclose(tf.sim3_scale(tf.compose(A, B)), s1 * s2, rtol=1e-12)
    points = np.array([[1.0, 2.0, 3.0], [-0.5, 0.0, 4.0]])
    expected = s1 * Rotation.from_quat(q1[[1, 2, 3, 0]]).apply(points) + t1
    np.testing.assert_allclose(tf.transform_points(A, points), expected, atol=1e-9)


def test_sim3_from_rejects_a_non_positive_scale():
    with pytest.raises(ValueError, match=r"^s: must be > 0, got -2\.0"):
        tf.sim3_from(np.eye(3), np.zeros(3), -2.0)


def test_sim3_scale_rejects_a_sheared_matrix():
    T = np.eye(4)
    T[0, 1] = 0.3
    with pytest.raises(ValueError, match=r"^T: must be a similarity transform"):
        tf.sim3_scale(T)


# --- interpolation ----------------------------------------------------------------------------

def test_interpolate_transforms_slerps_rotation_and_lerps_translation():
    R, t, T = random_rigid(2, seed=7)
    s = np.linspace(0.0, 1.0, 51)
    path = tf.interpolate_transforms(T[0], T[1], s)
    assert path.shape == (51, 4, 4)
    np.testing.assert_allclose(path[:, :3, :3], Slerp([0.0, 1.0], R)(s).as_matrix(), atol=TOL)
    np.testing.assert_allclose(path[:, :3, 3], t[0] + s[:, None] * (t[1] - t[0]), atol=1e-12)
    np.testing.assert_array_equal(path[0, :3, 3], t[0])
    np.testing.assert_array_equal(path[-1, :3, 3], t[1])
    np.testing.assert_allclose(path[0], T[0], atol=1e-15)
    np.testing.assert_allclose(path[-1], T[1], atol=1e-15)
    tf.check_rigid_transform(path, tol=1e-12)


def test_interpolate_transforms_rotates_at_constant_angular_velocity():
    _, _, T = random_rigid(2, seed=8)
    path = tf.interpolate_transforms(T[0], T[1], np.linspace(0.0, 1.0, 201))
    R = Rotation.from_matrix(path[:, :3, :3])
    steps = (R[:-1].inv() * R[1:]).magnitude()
    np.testing.assert_allclose(steps, steps.mean(), atol=1e-12)


# --- validation -------------------------------------------------------------------------------

def bad(T_modifier):
    T = np.eye(4)
    T[:3, 3] = [1.0, 2.0, 3.0]
    T_modifier(T)
    return T


@pytest.mark.parametrize(
    "T, pattern",
    [
        (bad(lambda T: T.__setitem__((0, 0), 1.1)), r"must be a rigid transform.*max \|R\^T R - I\|"),
        (bad(lambda T: T.__setitem__((2, 2), -1.0)), r"must be a rigid transform.*det = -1, a reflection"),
        (bad(lambda T: T.__setitem__((3, 0), 0.5)), r"last row must be \[0, 0, 0, 1\], got \[\[ *1\."),
        (bad(lambda T: T.__setitem__((1, 3), np.nan)), r"must be finite, got .*nan"),
        (np.eye(3), r"must have shape \(\.\.\., 4, 4\), got shape \(3, 3\)"),
    ],
)
def test_check_rigid_transform_rejects_non_rigid_input_naming_it(T, pattern):
    with pytest.raises(ValueError, match=r"^T_world_cam: " + pattern):
        tf.check_rigid_transform(T, "T_world_cam")


def test_check_rigid_transform_names_the_bad_pose_of_a_trajectory():
    _, _, T = random_rigid(10, seed=9)
    T[6, :3, :3] *= 1.01
    with pytest.raises(ValueError, match=r"^T_world_cam\[6\]: must be a rigid transform"):
        tf.check_rigid_transform(T, "T_world_cam")
    np.testing.assert_array_equal(tf.check_rigid_transform(T[:6], "T_world_cam"), T[:6])


def test_public_functions_name_their_bad_argument():
    with pytest.raises(ValueError, match=r"^T0: must be a rigid transform"):
        tf.interpolate_transforms(np.diag([2.0, 2.0, 2.0, 1.0]), np.eye(4), 0.5)
    with pytest.raises(ValueError, match=r"^xi: must have shape \(\.\.\., 6\)"):
        tf.se3_exp(np.zeros(3))
    with pytest.raises(ValueError, match=r"^R: must be a rotation matrix"):
        tf.transform_from(np.ones((3, 3)), np.zeros(3))
    with pytest.raises(ValueError, match=r"^t: must be finite"):
        tf.transform_from(np.eye(3), [0.0, np.inf, 0.0])
    with pytest.raises(ValueError, match=r"^points\[2\]: must be finite"):
        tf.transform_points(np.eye(4), [[0, 0, 0], [1, 1, 1], [np.nan, 0, 0]])
