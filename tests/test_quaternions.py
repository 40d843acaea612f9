"""pipeline.geometry.quaternions against independent oracles: scipy's Rotation / Slerp and the
textbook slerp formula; hypothesis for the algebra."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation, Slerp
from so3_oracles import (
    TOL,
    property_settings,
    quaternion_distance,
    rotation_angle_between,
    scipy_random_rotations,
    unit_quaternions,
    vectors,
    wxyz,
    xyzw,
)

from pipeline.geometry import quaternions as quat
from pipeline.geometry import rotations as rot


@pytest.fixture(scope="module")
def random_rotations():
    return scipy_random_rotations()


# --- rotation vectors and axis-angle --------------------------------------------------------

def test_quaternion_from_rotvec_matches_scipy_including_angles_above_pi():
    rng = np.random.default_rng(8)
    rotvecs = rng.normal(size=(3000, 3)) * 2.5
    rotvecs[:3] = [[0, 0, 0], [1e-12, 0, 0], [0, 0, 3 * np.pi]]
    q = quat.quaternion_from_rotvec(rotvecs)
    # scipy keeps w = cos(theta / 2) as the exponential map gives it, like us
    np.testing.assert_allclose(q, wxyz(Rotation.from_rotvec(rotvecs).as_quat()), atol=TOL)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)


def test_rotvec_from_quaternion_matches_scipy(random_rotations):
    q = wxyz(random_rotations.as_quat())
    np.testing.assert_allclose(quat.rotvec_from_quaternion(q), random_rotations.as_rotvec(), atol=TOL)
    np.testing.assert_allclose(quat.rotvec_from_quaternion(-q), random_rotations.as_rotvec(), atol=TOL)
    tiny = Rotation.from_rotvec([[1e-13, -2e-13, 3e-13]])
    np.testing.assert_allclose(quat.rotvec_from_quaternion(wxyz(tiny.as_quat())), tiny.as_rotvec(),
                               rtol=1e-12, atol=0)


def test_axis_angle_conversions_match_scipy_rotvec():
    rng = np.random.default_rng(9)
    axis = rng.normal(size=(1000, 3)) * 3.0  # not unit: normalised by the function
    angle = rng.uniform(-np.pi, np.pi, 1000)
    unit_axis = axis / np.linalg.norm(axis, axis=1, keepdims=True)
    q = quat.quaternion_from_axis_angle(axis, angle)
    np.testing.assert_allclose(q, wxyz(Rotation.from_rotvec(unit_axis * angle[:, None]).as_quat()), atol=TOL)
    axis_back, angle_back = quat.axis_angle_from_quaternion(q)
    assert ((angle_back >= 0) & (angle_back <= np.pi)).all()
    np.testing.assert_allclose(axis_back * angle_back[:, None], unit_axis * angle[:, None], atol=TOL)
    axis0, angle0 = quat.axis_angle_from_quaternion([1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(axis0, [1.0, 0.0, 0.0])
    assert angle0 == 0.0


# --- quaternion algebra ---------------------------------------------------------------------

def test_quaternion_multiply_matches_scipy_composition(random_rotations):
    a, b = random_rotations[:2500], random_rotations[2500:]
    product = quat.quaternion_multiply(wxyz(a.as_quat()), wxyz(b.as_quat()))
    assert (quaternion_distance(product, wxyz((a * b).as_quat())) < TOL).all()


def test_quaternion_rotate_matches_scipy_apply_and_the_matrix(random_rotations):
    v = np.random.default_rng(12).normal(size=(5000, 3))
    q = wxyz(random_rotations.as_quat())
    rotated = quat.quaternion_rotate(q, v)
    np.testing.assert_allclose(rotated, random_rotations.apply(v), atol=TOL)
    np.testing.assert_allclose(rotated, (rot.matrix_from_quaternion(q) @ v[..., None])[..., 0], atol=TOL)
    # one rotation, many vectors
    np.testing.assert_allclose(quat.quaternion_rotate(q[0], v), random_rotations[0].apply(v), atol=TOL)


def test_quaternion_rotate_of_any_quaternion_is_the_sandwich_and_scales_by_the_squared_norm():
    rng = np.random.default_rng(13)
    q = rng.normal(size=(2000, 4)) * rng.uniform(0.05, 3.0, (2000, 1))
    v = rng.normal(size=(2000, 3))
    out = quat.quaternion_rotate(q, v, unit=False)
    # the Hamilton sandwich q [0, v] q*, multiplied out explicitly
    pure = np.concatenate([np.zeros((2000, 1)), v], axis=1)
    sandwich = quat.quaternion_multiply(quat.quaternion_multiply(q, pure), quat.quaternion_conjugate(q))
    scale = np.sum(q * q, axis=1, keepdims=True) * np.linalg.norm(v, axis=1, keepdims=True)
    assert np.abs(sandwich[:, 0]).max() < 1e-14 * scale.max()
    assert (np.abs(out - sandwich[:, 1:]) <= 1e-15 * (1 + scale) * 4).all()
    # |q|^2 R(q / |q|) v with scipy's rotation (scalar last)
    expected = np.sum(q * q, axis=1, keepdims=True) * Rotation.from_quat(xyzw(q)).apply(v)
    assert (np.abs(out - expected) <= 1e-15 * (1 + scale) * 8).all()
    # a unit quaternion gives the rotation either way; a non-unit one is refused unless unit=False
    unit = quat.normalize_quaternion(q[:5])
    np.testing.assert_allclose(quat.quaternion_rotate(unit, v[:5], unit=False), quat.quaternion_rotate(unit, v[:5]),
                               rtol=1e-15, atol=1e-15)
    with pytest.raises(ValueError, match=r"^q\[0\]: must be a unit quaternion"):
        quat.quaternion_rotate(q[:3] * 0 + [2.0, 0, 0, 0], v[:3])
    with pytest.raises(ValueError, match=r"^q: must not be the zero quaternion"):
        quat.quaternion_rotate([0.0, 0, 0, 0], v[0], unit=False)


def test_left_and_right_product_matrices_match_the_hamilton_product_and_the_books_matrices():
    rng = np.random.default_rng(14)
    q, p = rng.normal(size=(2, 1000, 4))
    L, R = quat.quaternion_left_matrix(q), quat.quaternion_right_matrix(q)
    assert L.shape == R.shape == (1000, 4, 4)
    np.testing.assert_allclose((L @ p[..., None])[..., 0], quat.quaternion_multiply(q, p), rtol=0, atol=1e-15 * 8)
    np.testing.assert_allclose((R @ p[..., None])[..., 0], quat.quaternion_multiply(p, q), rtol=0, atol=1e-15 * 8)
    a, b, c, d = 0.1, 0.2, 0.3, 0.4         # the note below eq. 2.2, q1 = a + bi + cj + dk
    np.testing.assert_array_equal(quat.quaternion_left_matrix([a, b, c, d]),
                                  [[a, -b, -c, -d], [b, a, -d, c], [c, d, a, -b], [d, -c, b, a]])
    np.testing.assert_array_equal(quat.quaternion_right_matrix([a, b, c, d]),
                                  [[a, -b, -c, -d], [b, a, d, -c], [c, -d, a, b], [d, c, -b, a]])
    # q (p r) = (q p) r: left and right multiplications commute
    r = rng.normal(size=(1000, 4))
    np.testing.assert_allclose(L @ quat.quaternion_right_matrix(r), quat.quaternion_right_matrix(r) @ L,
                               rtol=0, atol=1e-14)


@pytest.mark.slow
@property_settings
@given(unit_quaternions, unit_quaternions, unit_quaternions)
def test_quaternion_multiply_is_associative(a, b, c):
    left = quat.quaternion_multiply(quat.quaternion_multiply(a, b), c)
    right = quat.quaternion_multiply(a, quat.quaternion_multiply(b, c))
    np.testing.assert_allclose(left, right, atol=1e-14)


@property_settings
@given(arrays(np.float64, 4, elements=st.floats(-5, 5)).filter(lambda q: np.linalg.norm(q) > 1e-3))
def test_quaternion_inverse_gives_the_identity_for_any_nonzero_quaternion(q):
    identity = [1.0, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(quat.quaternion_multiply(q, quat.quaternion_inverse(q)), identity, atol=1e-13)
    np.testing.assert_allclose(quat.quaternion_multiply(quat.quaternion_inverse(q), q), identity, atol=1e-13)
    unit = quat.normalize_quaternion(q)
    np.testing.assert_allclose(quat.quaternion_inverse(unit), quat.quaternion_conjugate(unit), atol=1e-15)


@property_settings
@given(unit_quaternions, unit_quaternions, vectors)
def test_rotating_by_a_product_is_rotating_twice(a, b, v):
    twice = quat.quaternion_rotate(a, quat.quaternion_rotate(b, v))
    np.testing.assert_allclose(quat.quaternion_rotate(quat.quaternion_multiply(a, b), v), twice, atol=1e-12)


def test_canonical_quaternion_picks_the_sign_like_scipy():
    q = np.array([[-0.5, 0.5, 0.5, 0.5], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -0.6, 0.8], [0, 0, 0, -1.0]])
    canonical = quat.canonical_quaternion(q)
    np.testing.assert_array_equal(canonical, wxyz(Rotation.from_quat(xyzw(q)).as_quat(canonical=True)))


# --- interpolation --------------------------------------------------------------------------

def scipy_slerp(q0, q1, t):
    return wxyz(Slerp([0.0, 1.0], Rotation.from_quat(xyzw(np.stack([q0, q1]))))(t).as_quat())


def test_slerp_matches_scipy_slerp(random_rotations):
    t = np.linspace(0.0, 1.0, 257)
    q = wxyz(random_rotations.as_quat())
    for q0, q1 in zip(q[:100], q[100:200]):
        ours = quat.slerp(q0, q1, t)
        assert quaternion_distance(ours, scipy_slerp(q0, q1, t)).max() < TOL
        np.testing.assert_allclose(np.linalg.norm(ours, axis=1), 1.0, atol=1e-12)


def test_slerp_takes_short_arc_for_negated_end(random_rotations):
    t = np.linspace(0.0, 1.0, 101)
    q = wxyz(random_rotations.as_quat())
    for q0, q1 in zip(q[:50], q[50:100]):
        expected = scipy_slerp(q0, q1, t)  # scipy works on rotations: -q1 is q1
        assert quaternion_distance(quat.slerp(q0, -q1, t), expected).max() < TOL
        assert quaternion_distance(quat.slerp(-q0, q1, t), expected).max() < TOL
        # and the arc swept is the short one: at most pi of rotation
        assert rotation_angle_between(q0, quat.slerp(q0, -q1, 1.0)) <= np.pi + 1e-12


def test_slerp_with_shortest_false_follows_the_textbook_formula_on_the_long_arc():
    rng = np.random.default_rng(14)
    t = np.linspace(0.0, 1.0, 101)
    for _ in range(50):
        q0, q1 = wxyz(Rotation.random(2, rng=rng).as_quat())
        if q0 @ q1 > 0:
            q1 = -q1  # make the as-given arc the long one
        omega = np.arccos(np.clip(q0 @ q1, -1, 1))
        textbook = (np.sin((1 - t) * omega)[:, None] * q0 + np.sin(t * omega)[:, None] * q1) / np.sin(omega)
        np.testing.assert_allclose(quat.slerp(q0, q1, t, shortest=False), textbook, atol=1e-9)
        # it sweeps more than pi of rotation: 2 omega in total
        np.testing.assert_allclose(rotation_angle_between(q0, quat.slerp(q0, q1, 0.5, shortest=False)),
                                   min(omega, 2 * np.pi - omega), atol=1e-9)


def test_slerp_moves_at_constant_angular_velocity(random_rotations):
    t = np.linspace(0.0, 1.0, 1001)
    q = wxyz(random_rotations.as_quat())
    for q0, q1 in zip(q[:20], q[20:40]):
        path = quat.slerp(q0, q1, t)
        steps = rotation_angle_between(path[:-1], path[1:])
        total = rotation_angle_between(q0, q1)
        np.testing.assert_allclose(steps, total / 1000, atol=1e-12)


@pytest.mark.parametrize("shortest", [True, False])
@pytest.mark.parametrize("gap", [0.0, 1e-15, 1e-10, 1e-6])
def test_slerp_is_unit_and_finite_for_nearly_equal_and_nearly_opposite_ends(gap, shortest):
    rng = np.random.default_rng(15)
    t = np.linspace(-0.5, 1.5, 2001)
    q0 = quat.normalize_quaternion(rng.normal(size=4))
    q_near = quat.normalize_quaternion(q0 + gap * rng.normal(size=4))
    with np.errstate(all="raise"):  # no 0/0, no overflow anywhere
        near = quat.slerp(q0, q_near, t, shortest=shortest)
        opposite = quat.slerp(q0, -q_near, t, shortest=shortest)
    for path in (near, opposite):
        assert np.isfinite(path).all()
        np.testing.assert_allclose(np.linalg.norm(path, axis=1), 1.0, atol=1e-12)
    inside = (t >= 0) & (t <= 1)
    assert quaternion_distance(near[inside], scipy_slerp(q0, q_near, t[inside])).max() < TOL
    if shortest:
        assert quaternion_distance(opposite[inside], scipy_slerp(q0, q_near, t[inside])).max() < TOL
    else:  # the long way from q0 to -q0: a full turn of rotation, still ending at -q_near
        np.testing.assert_allclose(quat.slerp(q0, -q_near, 1.0, shortest=False), -q_near, atol=1e-12)


def test_slerp_hits_both_ends():
    q0, q1 = wxyz(Rotation.random(2, rng=np.random.default_rng(16)).as_quat())
    q1 = q1 if q0 @ q1 > 0 else -q1
    np.testing.assert_allclose(quat.slerp(q0, q1, 0.0), q0, atol=1e-15)
    np.testing.assert_allclose(quat.slerp(q0, q1, 1.0), q1, atol=1e-15)


def test_slerp_broadcasts_t_against_batches_of_ends():
    q = wxyz(Rotation.random(6, rng=np.random.default_rng(17)).as_quat())
    assert quat.slerp(q[0], q[1], 0.25).shape == (4,)
    assert quat.slerp(q[0], q[1], np.linspace(0, 1, 7)).shape == (7, 4)
    assert quat.slerp(q[0], q[1], np.zeros((2, 5))).shape == (2, 5, 4)
    pairwise = quat.slerp(q[:3], q[3:], np.array([0.1, 0.5, 0.9]))
    for k, tk in enumerate([0.1, 0.5, 0.9]):
        np.testing.assert_allclose(pairwise[k], quat.slerp(q[k], q[3 + k], tk), atol=1e-15)
    grid = quat.slerp(q[:3], q[3:], np.linspace(0, 1, 4)[:, None])
    assert grid.shape == (4, 3, 4)
    np.testing.assert_allclose(grid[2, 1], quat.slerp(q[1], q[4], 2 / 3), atol=1e-15)


def test_nlerp_is_unit_on_the_slerp_arc_and_agrees_at_ends_and_midpoint(random_rotations):
    q = wxyz(random_rotations.as_quat())
    t = np.array([0.0, 0.5, 1.0])
    for q0, q1 in zip(q[:50], q[50:100]):
        n = quat.nlerp(q0, q1, np.linspace(0, 1, 11))
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-14)
        assert quaternion_distance(quat.nlerp(q0, q1, t), quat.slerp(q0, q1, t)).max() < 1e-12
        lerped = quat.lerp(q0, q1, 0.3)
        q1_near = q1 if q0 @ q1 >= 0 else -q1
        np.testing.assert_allclose(lerped, 0.7 * q0 + 0.3 * q1_near, atol=1e-15)


def test_nlerp_through_zero_is_refused():
    q = np.array([1.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="nlerp passes through the zero quaternion"):
        quat.nlerp(q, -q, 0.5, shortest=False)


# --- validation -----------------------------------------------------------------------------

@pytest.mark.parametrize(
    "call, pattern",
    [
        (lambda: quat.normalize_quaternion([0.0, 0.0, 1e-13, 0.0]), r"^q: must not be the zero quaternion"),
        (lambda: quat.rotvec_from_quaternion([1.0, np.nan, 0.0, 0.0]), r"^q: must be finite, got \[ *1\., +nan"),
        (lambda: quat.slerp([1, 0, 0, 0], [0.0, 2.0, 0.0, 0.0], 0.5), r"^q1: must be a unit quaternion"),
        (lambda: quat.slerp([1, 0, 0, 0], [1, 0, 0, 0], [0.5, np.nan]), r"^t\[1\]: must be finite, got nan"),
        (lambda: quat.quaternion_from_axis_angle([0.0, 0.0, 0.0], 1.0), r"^axis: must be non-zero"),
        (lambda: quat.quaternion_rotate([1, 0, 0, 0], [1.0, 2.0]), r"^v: must have shape \(\.\.\., 3\)"),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument_and_value(call, pattern):
    with pytest.raises(ValueError, match=pattern):
        call()


def test_check_quaternion_names_the_first_bad_item_of_a_batch():
    q = np.tile([1.0, 0.0, 0.0, 0.0], (2, 5, 1))
    q[1, 3] = [0.9, 0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match=r"^q_world_cam\[1, 3\]: must be a unit quaternion.*norm 0\.9\b"):
        quat.check_quaternion(q, "q_world_cam")


def test_unit_check_accepts_small_drift_and_renormalises():
    q = np.array([1.0 + 5e-7, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(quat.check_quaternion(q), q)
    R = rot.matrix_from_quaternion(q)
    np.testing.assert_allclose(R, np.eye(3), atol=1e-15)
    with pytest.raises(ValueError, match="unit quaternion"):
        quat.check_quaternion([1.0 + 2e-6, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(quat.normalize_quaternion([0.0, 3.0, 0.0, 4.0]), [0.0, 0.6, 0.0, 0.8])
