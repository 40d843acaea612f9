"""pipeline.scene.trajectory: keyframe paths (Slerp + line / Catmull-Rom), orbits, random views, random SO(3).

Oracles: scipy.spatial.transform (Rotation, Slerp), scipy.stats KS tests against the analytic
distributions, the Barry-Goldman pyramid (a different formulation of Catmull-Rom), and geometry
computed here from first principles.
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy import stats
from scipy.spatial.transform import Rotation, Slerp

from pipeline.errors import CamloopError
from pipeline.scene import validate_trajectory
from pipeline.scene.trajectory import (
    Trajectory,
    catmull_rom,
    keyframe_trajectory,
    orbit,
    random_rotations,
    sphere_views,
    trajectory_from_spec,
)

UP = np.array([0.0, 0.0, 1.0])


def scipy_rotation(q_wxyz: np.ndarray) -> Rotation:
    """Our (w, x, y, z) -> scipy's scalar-last convention."""
    return Rotation.from_quat(np.asarray(q_wxyz)[..., [1, 2, 3, 0]])


def relative_angles(R: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations -> (N-1,) angles of R_{i+1} R_i^T (radians, in [0, pi])."""
    rel = Rotation.from_matrix(R[1:] @ np.swapaxes(R[:-1], -1, -2))
    return rel.magnitude()


def random_keyframes(seed: int, k: int, spread: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    positions = rng.uniform(-spread, spread, (k, 3))
    quats = Rotation.random(k, random_state=seed).as_quat()[:, [3, 0, 1, 2]]
    return positions, quats


quaternions = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).map(np.array).filter(
    lambda q: np.linalg.norm(q) > 0.1
)


# ----------------------------------------------------------------------------- keyframes


@pytest.mark.parametrize("path", ["linear", "catmull_rom"])
@pytest.mark.parametrize("constant_speed", [False, True])
@pytest.mark.parametrize("frames", [2, 7, 50])
def test_first_and_last_frames_sit_on_first_and_last_keyframes(path, constant_speed, frames):
    positions, quats = random_keyframes(3, 4)
    T = keyframe_trajectory(positions, quats, frames, path=path, constant_speed=constant_speed)
    assert T.shape == (frames, 4, 4)
    assert np.array_equal(T[0, :3, 3], positions[0])  # bitwise
    assert np.array_equal(T[-1, :3, 3], positions[-1])
    np.testing.assert_allclose(T[0, :3, :3], scipy_rotation(quats[0]).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(T[-1, :3, :3], scipy_rotation(quats[-1]).as_matrix(), atol=1e-12)
    np.testing.assert_array_equal(T[:, 3], np.tile([0.0, 0.0, 0.0, 1.0], (frames, 1)))


def test_single_frame_is_first_keyframe_and_single_keyframe_is_still_camera():
    positions, quats = random_keyframes(4, 3)
    T = keyframe_trajectory(positions, quats, 1, path="catmull_rom")
    assert np.array_equal(T[0, :3, 3], positions[0])
    still = keyframe_trajectory(positions[:1], quats[:1], 5)
    assert np.array_equal(still[:, :3, 3], np.repeat(positions[:1], 5, axis=0))
    R0 = np.broadcast_to(scipy_rotation(quats[0]).as_matrix(), (5, 3, 3))
    np.testing.assert_allclose(still[:, :3, :3], R0, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(q0=quaternions, q1=quaternions, frames=st.integers(2, 40), flip=st.booleans())
def test_rotations_between_two_keyframes_match_scipy_slerp(q0, q1, frames, flip):
    # Not 180 degrees apart: there both arcs are equally short and the choice is arbitrary.
    assume(abs(np.dot(q0, q1)) / (np.linalg.norm(q0) * np.linalg.norm(q1)) > 1e-3)
    positions = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]])
    T = keyframe_trajectory(positions, np.stack([q0, -q1 if flip else q1]), frames, path="linear")
    oracle = Slerp([0.0, 1.0], scipy_rotation(np.stack([q0, q1])))
    expected = oracle(np.linspace(0.0, 1.0, frames)).as_matrix()
    np.testing.assert_allclose(T[:, :3, :3], expected, atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rotations_of_many_keyframes_match_scipy_slerp_at_local_parameter(seed):
    positions, quats = random_keyframes(seed, 5)
    frames = 33
    T = keyframe_trajectory(positions, quats, frames, path="catmull_rom")
    oracle = Slerp(np.arange(5.0), scipy_rotation(quats))
    expected = oracle(np.linspace(0.0, 4.0, frames)).as_matrix()
    np.testing.assert_allclose(T[:, :3, :3], expected, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    negate=st.lists(st.booleans(), min_size=4, max_size=4),
    frames=st.integers(5, 60),
)
def test_no_frame_to_frame_flips_even_with_keyframes_given_as_negated_quaternions(seed, negate, frames):
    positions, quats = random_keyframes(seed, 4)
    signs = np.where(negate, -1.0, 1.0)[:, None]
    T = keyframe_trajectory(positions, quats * signs, frames, path="linear")
    T_plain = keyframe_trajectory(positions, quats, frames, path="linear")
    np.testing.assert_allclose(T, T_plain, atol=1e-12)  # -q is the same rotation, the same path
    segment_angles = relative_angles(scipy_rotation(quats).as_matrix())  # short-arc angle per segment
    ds = 3.0 / (frames - 1)  # parameter step between frames
    bound = np.max(segment_angles) * ds
    assert np.all(relative_angles(T[:, :3, :3]) <= bound + 1e-9)


def test_constant_speed_gives_equal_step_lengths():
    positions = np.array([[0.0, 0, 0], [0.1, 0, 0], [3.0, 1.0, 0.5], [3.2, 1.1, 0.4], [5.0, -2.0, 1.0]])
    quats = np.tile([1.0, 0, 0, 0], (5, 1))
    def step_lengths(T):
        return np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1)

    for path in ("linear", "catmull_rom"):
        steps = step_lengths(keyframe_trajectory(positions, quats, 120, path, constant_speed=True))
        assert np.std(steps) / np.mean(steps) < 0.01, path
        # Uneven keyframe spacing: without re-timing the steps are far from equal.
        uneven = step_lengths(keyframe_trajectory(positions, quats, 120, path))
        assert np.std(uneven) / np.mean(uneven) > 0.3, path


def test_constant_speed_path_stays_on_the_same_curve():
    positions, quats = random_keyframes(5, 4)
    T = keyframe_trajectory(positions, quats, 80, "linear", constant_speed=True)
    # Every frame lies on one of the keyframe segments (distance to the polyline is ~0).
    p = T[:, :3, 3][:, None]
    a, b = positions[:-1][None], positions[1:][None]
    u = np.clip(np.einsum("nkj,nkj->nk", p - a, b - a) / np.einsum("nkj,nkj->nk", b - a, b - a), 0, 1)
    dist = np.linalg.norm(p - (a + u[..., None] * (b - a)), axis=-1).min(axis=1)
    assert np.max(dist) < 1e-12


def test_constant_speed_rejects_a_turn_in_place():
    positions = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0]])
    quats = np.array([[1.0, 0, 0, 0], [1.0, 0, 0, 0], [0.0, 0, 0, 1.0]])
    with pytest.raises(ValueError, match=r"constant_speed: keyframes 1 and 2 share position \[1, 0, 0\]"):
        keyframe_trajectory(positions, quats, 10, constant_speed=True)
    assert keyframe_trajectory(positions, quats, 10).shape == (10, 4, 4)


# ----------------------------------------------------------------------------- Catmull-Rom


def barry_goldman(points: np.ndarray, alpha: float, s: np.ndarray) -> np.ndarray:
    """Oracle: Catmull-Rom by the Barry-Goldman pyramid of linear interpolations (Yuksel et al.)."""
    ext = np.concatenate([2 * points[:1] - points[1:2], points, 2 * points[-1:] - points[-2:-1]])
    knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ext, axis=0), axis=1) ** alpha)])
    out = []
    for si in s:
        k = min(int(np.floor(si)), len(points) - 2)
        j = k + 1  # ext index of points[k]
        t0, t1, t2, t3 = knots[j - 1 : j + 3]
        P0, P1, P2, P3 = ext[j - 1 : j + 3]
        t = t1 + (si - k) * (t2 - t1)
        A1 = (t1 - t) / (t1 - t0) * P0 + (t - t0) / (t1 - t0) * P1
        A2 = (t2 - t) / (t2 - t1) * P1 + (t - t1) / (t2 - t1) * P2
        A3 = (t3 - t) / (t3 - t2) * P2 + (t - t2) / (t3 - t2) * P3
        B1 = (t2 - t) / (t2 - t0) * A1 + (t - t0) / (t2 - t0) * A2
        B2 = (t3 - t) / (t3 - t1) * A2 + (t - t1) / (t3 - t1) * A3
        out.append((t2 - t) / (t2 - t1) * B1 + (t - t1) / (t2 - t1) * B2)
    return np.array(out)


@pytest.mark.parametrize("alpha", [0.0, 0.5, 1.0])
def test_catmull_rom_matches_barry_goldman_pyramid(alpha):
    points, _ = random_keyframes(11, 6)
    s = np.linspace(0.0, 5.0, 101)
    np.testing.assert_allclose(catmull_rom(points, s, alpha), barry_goldman(points, alpha, s), atol=1e-10)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), k=st.integers(2, 7), alpha=st.sampled_from([0.0, 0.5, 1.0]))
def test_catmull_rom_passes_through_every_keyframe(seed, k, alpha):
    points, _ = random_keyframes(seed, k)
    assert np.array_equal(catmull_rom(points, np.arange(float(k)), alpha), points)


@pytest.mark.parametrize("alpha", [0.0, 0.5])
def test_catmull_rom_is_c1_across_keyframes(alpha):
    points, _ = random_keyframes(7, 6)
    # Knot time t of each keyframe; C1 means equal one-sided derivatives dp/dt at every keyframe.
    dt = np.linalg.norm(np.diff(points, axis=0), axis=1) ** alpha
    h = 1e-6
    for k in range(1, 5):
        p = catmull_rom(points, np.array([k - h, k, k + h]), alpha)
        left = (p[1] - p[0]) / (h * dt[k - 1])
        right = (p[2] - p[1]) / (h * dt[k])
        np.testing.assert_allclose(left, right, rtol=1e-4, atol=1e-4 * np.linalg.norm(left))
    # The test can fail: a polyline has a corner at every keyframe.
    lin = keyframe_trajectory(points, np.tile([1.0, 0, 0, 0], (6, 1)), 501, "linear")[:, :3, 3]
    kinks = np.linalg.norm(np.diff(lin, n=2, axis=0), axis=1)
    assert np.max(kinks) > 10 * np.median(kinks) + 1e-6


def test_uniform_catmull_rom_frames_move_c1_in_frame_index():
    points, quats = random_keyframes(8, 5)
    frames = 4 * 100 + 1
    p = keyframe_trajectory(points, quats, frames, "catmull_rom", alpha=0.0)[:, :3, 3]
    v = np.diff(p, axis=0)  # per-frame velocity
    jumps = np.linalg.norm(np.diff(v, axis=0), axis=1)
    # Second differences are O(step^2) everywhere, with no spike at the keyframes (frames 100, 200, 300).
    assert np.max(jumps) < 5 * np.median(jumps) + 1e-9


def test_constant_speed_catmull_rom_frames_move_with_continuous_velocity():
    points, quats = random_keyframes(9, 5)
    p = keyframe_trajectory(points, quats, 400, "catmull_rom", constant_speed=True)[:, :3, 3]
    v = np.diff(p, axis=0)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    cos = np.einsum("ij,ij->i", v[1:], v[:-1])
    assert np.min(cos) > 0.99  # no corner anywhere


# ----------------------------------------------------------------------------- orbit


def test_orbit_with_two_turns_accumulates_720_degrees_looking_at_center():
    center, radius, height = np.array([0.3, -0.2, 0.1]), 2.0, 0.5
    T = orbit(center, radius, height, turns=2.0, frames=97, start_angle_deg=30.0)
    assert np.degrees(relative_angles(T[:, :3, :3]).sum()) == pytest.approx(720.0, abs=1e-9)
    eyes = T[:, :3, 3]
    np.testing.assert_allclose(np.linalg.norm(eyes[:, :2] - center[:2], axis=1), radius, atol=1e-12)
    np.testing.assert_allclose(eyes[:, 2], center[2] + height, atol=1e-12)
    to_center = (center - eyes) / np.linalg.norm(center - eyes, axis=1, keepdims=True)
    np.testing.assert_allclose(T[:, :3, 2], to_center, atol=1e-12)  # optical axis +Z at the center
    np.testing.assert_allclose(T[:, :3, 0] @ UP, 0.0, atol=1e-12)  # upright
    assert np.all(T[:, :3, 1] @ UP < 0)  # image +Y (down) points down
    # Yaw increases counter-clockwise seen from above, starting at the start angle.
    azimuth = np.unwrap(np.arctan2(eyes[:, 1] - center[1], eyes[:, 0] - center[0]))
    np.testing.assert_allclose(azimuth, np.radians(30.0) + np.linspace(0, 4 * np.pi, 97), atol=1e-12)


def test_orbit_without_endpoint_loops_seamlessly():
    T = orbit(np.zeros(3), 1.0, 0.3, 1.0, 12, endpoint=False)
    angles = relative_angles(np.concatenate([T, T[:1]])[:, :3, :3])
    np.testing.assert_allclose(angles, 2 * np.pi / 12, atol=1e-12)


def test_orbit_rejects_degenerate_input():
    with pytest.raises(ValueError, match="radius: must be > 0"):
        orbit(np.zeros(3), 0.0, 1.0, 1.0, 10)
    with pytest.raises(ValueError, match="look_at"):
        orbit(np.zeros(3), 1.0, 1.0, 1.0, 5, start_angle_deg=0.0, look_at=[1.0, 0.0, 0.0])


# ----------------------------------------------------------------------------- sphere views


def test_sphere_views_are_seeded_deterministic_and_differ_between_seeds():
    a = sphere_views(np.zeros(3), 1.5, 2.5, 50, np.random.default_rng(7))
    b = sphere_views(np.zeros(3), 1.5, 2.5, 50, np.random.default_rng(7))
    c = sphere_views(np.zeros(3), 1.5, 2.5, 50, np.random.default_rng(8))
    assert np.array_equal(a, b)
    assert not np.allclose(a[:, :3, 3], c[:, :3, 3])
    assert np.array_equal(sphere_views(np.zeros(3), 1.5, 2.5, 50, 7), a)  # an int seed is the same


def test_sphere_views_are_uniform_on_the_sphere_and_in_shell_volume():
    center, n = np.array([1.0, 2.0, -0.5]), 4000
    T = sphere_views(center, 1.5, 2.5, n, np.random.default_rng(12345))
    offsets = T[:, :3, 3] - center
    r = np.linalg.norm(offsets, axis=1)
    d = offsets / r[:, None]
    assert np.all(np.abs(d.mean(axis=0)) < 0.05)  # std of each mean is 1/sqrt(3n) ~ 0.009
    assert stats.kstest(d[:, 2], stats.uniform(-1, 2).cdf).pvalue > 0.01  # Archimedes: z uniform
    assert stats.kstest(np.arctan2(d[:, 1], d[:, 0]), stats.uniform(-np.pi, 2 * np.pi).cdf).pvalue > 0.01
    assert stats.kstest(r**3, stats.uniform(1.5**3, 2.5**3 - 1.5**3).cdf).pvalue > 0.01  # uniform in volume
    assert r.min() >= 1.5 - 1e-12 and r.max() <= 2.5 + 1e-12


def test_sphere_views_radius_uniform_in_r_when_asked():
    T = sphere_views(np.zeros(3), 1.0, 3.0, 3000, np.random.default_rng(5), radius_distribution="uniform")
    r = np.linalg.norm(T[:, :3, 3], axis=1)
    assert stats.kstest(r, stats.uniform(1.0, 2.0).cdf).pvalue > 0.01


def test_sphere_views_respect_elevation_band_uniformly():
    lo, hi = -10.0, 60.0
    T = sphere_views(
        np.zeros(3), 2.0, 2.0, 3000, np.random.default_rng(99), min_elevation_deg=lo, max_elevation_deg=hi
    )
    z = T[:, 2, 3] / 2.0
    assert z.min() >= np.sin(np.radians(lo)) - 1e-12 and z.max() <= np.sin(np.radians(hi)) + 1e-12
    a, b = np.sin(np.radians(lo)), np.sin(np.radians(hi))
    assert stats.kstest(z, stats.uniform(a, b - a).cdf).pvalue > 0.01


def test_sphere_views_are_upright_and_look_at_center():
    center = np.array([0.0, 0.5, 1.0])
    T = sphere_views(center, 1.0, 2.0, 500, np.random.default_rng(3))
    np.testing.assert_allclose(T[:, :3, 0] @ UP, 0.0, atol=1e-12)  # camera x axis horizontal
    assert np.all(T[:, :3, 1] @ UP <= 0)  # image down is not world up
    to_center = center - T[:, :3, 3]
    to_center /= np.linalg.norm(to_center, axis=1, keepdims=True)
    np.testing.assert_allclose(T[:, :3, 2], to_center, atol=1e-12)
    R = T[:, :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


# ----------------------------------------------------------------------------- random rotations


def test_random_rotations_are_uniform_on_so3():
    q = random_rotations(20000, np.random.default_rng(2024))
    assert q.shape == (20000, 4)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert np.all(q[:, 0] >= 0)  # canonical
    R = scipy_rotation(q).as_matrix()
    assert np.max(np.abs(R.mean(axis=0))) < 0.03  # Haar: E[R] = 0; entry std ~ 1/sqrt(3n) ~ 0.004
    angles = scipy_rotation(q).magnitude()
    assert stats.kstest(angles, lambda th: (th - np.sin(th)) / np.pi).pvalue > 0.01
    # Axes uniform on the sphere too.
    axes = scipy_rotation(q).as_rotvec() / angles[:, None]
    assert stats.kstest(axes[:, 2], stats.uniform(-1, 2).cdf).pvalue > 0.01


def test_random_rotations_are_seeded():
    assert np.array_equal(random_rotations(10, np.random.default_rng(1)), random_rotations(10, 1))
    assert not np.allclose(random_rotations(10, 1), random_rotations(10, 2))


# ----------------------------------------------------------------------------- from the scene spec


def poses_of(section: dict, **overrides) -> Trajectory:
    """A ``trajectory:`` section through the scene schema (defaults filled in) and then the samplers."""
    return trajectory_from_spec(validate_trajectory(section), **overrides)


KEYFRAME_SPEC = {
    "keyframes": [
        {"position": [1.5, 0, 0.5], "look_at": [0, 0, 0]},
        {"position": [0, 1.5, 0.5], "look_at": [0, 0, 0]},
        {"position": [-1.5, 0, 1.0], "rotation_wxyz": [0.5, 0.5, -0.5, -0.5]},
    ]
}


def test_spec_keyframes_use_documented_defaults_and_timestamps():
    traj = poses_of(KEYFRAME_SPEC)
    assert isinstance(traj, Trajectory) and len(traj) == 60
    np.testing.assert_allclose(traj.timestamps, np.arange(60) / 30.0, rtol=0, atol=0)
    T = traj.T_world_cam
    assert np.array_equal(T[0, :3, 3], [1.5, 0, 0.5])
    assert np.array_equal(T[-1, :3, 3], [-1.5, 0, 1.0])
    # First keyframe looks at the origin, upright; last has the given rotation.
    eye = np.array([1.5, 0, 0.5])
    np.testing.assert_allclose(T[0, :3, 2], -eye / np.linalg.norm(eye), atol=1e-12)
    assert abs(T[0, :3, 0] @ UP) < 1e-12
    R_last = scipy_rotation(np.array([0.5, 0.5, -0.5, -0.5])).as_matrix()
    np.testing.assert_allclose(T[-1, :3, :3], R_last, atol=1e-12)
    # Default path is Catmull-Rom: the middle keyframe's neighbours are off the straight chords.
    assert not np.allclose(T[15, :3, 3], (T[0, :3, 3] + T[30, :3, 3]) / 2)


def test_spec_overrides_frames_fps_and_t0():
    spec = dict(KEYFRAME_SPEC, frames=10, fps=10.0, t0=2.0, path="linear")
    traj = poses_of(spec, frames=5, fps=4.0)
    assert len(traj) == 5
    np.testing.assert_allclose(traj.timestamps, 2.0 + np.arange(5) / 4.0)
    assert len(poses_of(spec)) == 10
    np.testing.assert_allclose(poses_of(spec).timestamps, 2.0 + np.arange(10) / 10.0)


def test_spec_orbit_sphere_and_random_rotation():
    # The scene file requires an orbit's radius and a sphere's radii (no defaults for them).
    orb = poses_of({"type": "orbit", "radius": 2.0, "turns": 2.0}, frames=41).T_world_cam
    assert np.degrees(relative_angles(orb[:, :3, :3]).sum()) == pytest.approx(720.0, abs=1e-9)
    np.testing.assert_allclose(np.linalg.norm(orb[:, :2, 3], axis=1), 2.0, atol=1e-12)  # the radius
    np.testing.assert_allclose(orb[:, 2, 3], 0.5, atol=1e-12)  # default height
    shell = {"type": "sphere", "radius_min": 1.5, "radius_max": 2.5}
    sph = poses_of(shell, frames=30, seed=4).T_world_cam
    assert np.array_equal(sph, poses_of(shell, frames=30, seed=4).T_world_cam)
    assert not np.allclose(sph, poses_of(shell, frames=30, seed=5).T_world_cam)
    r = np.linalg.norm(sph[:, :3, 3], axis=1)
    assert r.min() >= 1.5 - 1e-12 and r.max() <= 2.5 + 1e-12
    spec = {"type": "random_rotation", "position": [1, 2, 3]}
    rnd = poses_of(spec, frames=8, seed=1).T_world_cam
    assert np.array_equal(rnd[:, :3, 3], np.tile([1.0, 2.0, 3.0], (8, 1)))
    expected = scipy_rotation(random_rotations(8, np.random.default_rng(1))).as_matrix()
    np.testing.assert_allclose(rnd[:, :3, :3], expected, atol=1e-12)


def test_spec_errors_name_the_key():
    # The section is checked once, where it enters (the schema); its errors name the key.
    bad = {"keyframes": [{"position": [0, 0, 0], "look_at": [1, 0, 0]},
                         {"position": [0, 0, 1], "look_at": [0, 0, 1]}]}
    message = r"^trajectory\.keyframes\[1\]\.look_at: equals position \[0, 0, 1\]$"
    with pytest.raises(CamloopError, match=message):
        validate_trajectory(bad)
    up = {"keyframes": [{"position": [0, 0, 2], "look_at": [0, 0, 0]}]}
    with pytest.raises(CamloopError, match=r"^trajectory\.keyframes\[0\]\.look_at: .*parallel to up"):
        validate_trajectory(up)
    with pytest.raises(ValueError, match=r"frames: must be an integer >= 1, got 0"):
        poses_of(KEYFRAME_SPEC, frames=0)
    with pytest.raises(CamloopError, match=r"^trajectory\.frames: .*got 0"):
        validate_trajectory(dict(KEYFRAME_SPEC, frames=0))
    with pytest.raises(CamloopError, match=r"^trajectory\.type: "):
        validate_trajectory({"type": "spiral"})
    with pytest.raises(CamloopError, match=r"^trajectory\.radius: must be > 0"):
        validate_trajectory({"type": "orbit", "radius": 0.0})
    with pytest.raises(CamloopError, match=r"^trajectory\.fps: must be > 0"):
        validate_trajectory(dict(KEYFRAME_SPEC, fps=0.0))
    with pytest.raises(ValueError, match=r"^fps: must be > 0, got 0"):
        poses_of(KEYFRAME_SPEC, fps=0)


def test_poses_the_section_cannot_give_name_the_key_of_the_section():
    # A camera of the orbit lands on the target only for some frame counts: known after --frames.
    ring = validate_trajectory({"type": "orbit", "radius": 1.0, "height": 0.0, "look_at": [1, 0, 0], "frames": 4})
    with pytest.raises(ValueError, match=r"^trajectory\.look_at: \[1, 0, 0\] equals camera position \[1, 0, 0\]"):
        trajectory_from_spec(ring)
    turn = {"constant_speed": True, "keyframes": [{"position": [0, 0, 0], "look_at": [1, 0, 0]},
                                                  {"position": [0, 0, 0], "look_at": [0, 1, 0]},
                                                  {"position": [1, 0, 0], "look_at": [2, 1, 0]}]}
    with pytest.raises(ValueError, match=r"^trajectory\.constant_speed: keyframes 0 and 1 share position"):
        poses_of(turn)


def test_trajectory_from_spec_takes_only_validated_specs():
    with pytest.raises(ValueError, match=r"^spec: must be a trajectory spec .*got dict"):
        trajectory_from_spec(dict(KEYFRAME_SPEC))
