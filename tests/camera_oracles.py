"""Cameras, poses and OpenCV oracles shared by the camera tests (test_camera, test_distortion,
test_conventions; import as ``from camera_oracles import ...``)."""
from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

DISTORTIONS = {
    4: (-0.28, 0.07, 0.0012, -0.0009),
    5: (0.12, -0.21, -0.0015, 0.0021, 0.05),
    8: (0.31, -0.12, 0.0011, -0.0017, 0.02, 0.15, -0.05, 0.012),
}
"""OpenCV coefficient sets of each length (k1, k2, p1, p2[, k3[, k4, k5, k6]])."""


def random_pose(rng: np.random.Generator) -> np.ndarray:
    """A random T_world_cam (scipy's uniform rotation, a translation of a few metres)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.uniform(-3, 3, size=3)
    return T


def points_in_view(rng: np.random.Generator, n: int, half_extent: float = 0.6) -> np.ndarray:
    """Camera-frame points whose normalized coordinates lie in [-half_extent, half_extent]^2."""
    xy = rng.uniform(-half_extent, half_extent, size=(n, 2))
    z = rng.uniform(0.2, 20.0, size=n)
    return np.column_stack([xy * z[:, None], z])


def transform(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ T[:3, :3].T + T[:3, 3]


def cv2_project(points_world, T_cam_world, intr):
    """cv2.projectPoints of world points through T_cam_world and the intrinsics (with distortion)."""
    rvec, _ = cv2.Rodrigues(T_cam_world[:3, :3])
    dist = np.array(intr.distortion if intr.distortion else [], dtype=np.float64)
    uv, _ = cv2.projectPoints(points_world, rvec, T_cam_world[:3, 3].copy(), intr.K, dist)
    return uv.reshape(-1, 2)
