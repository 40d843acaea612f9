"""scipy oracles, conversions and hypothesis strategies shared by the SO(3) tests (test_rotations,
test_quaternions, test_euler; import as ``from so3_oracles import ...``).

scipy quaternions are scalar last (x, y, z, w); ours are scalar first: converted here only.
"""
from __future__ import annotations

import numpy as np
from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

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


def scipy_random_rotations():
    """5000 uniformly random scipy Rotations, the same in every test file (seeded)."""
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
