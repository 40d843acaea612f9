"""Exercise 3.3 #2: camera calibration (a programming exercise), closed in a loop.

A checkerboard (9 x 6 inner corners, 3 cm squares, ``assets/checkerboard``) is rendered by camloop
from 15 poses around it with a known camera; OpenCV finds the corners (``cv2.findChessboardCorners`` +
``cv2.cornerSubPix``) and ``cv2.calibrateCamera`` recovers K, the distortion and every pose, which we
compare with the truth. Rendering at three times the size and averaging 3 x 3 blocks (the pixel-centre
rule of exercise 3.3 #3: ``Intrinsics.resized``) removes the aliasing of the board's edges. A second
run photographs the board through a barrel lens (k1 = -0.1, ``lens.distort_image``) and recovers k1.
camloop: ``scene.targets.checkerboard_mesh`` / ``checkerboard_corners``, ``render.renderer.Renderer``,
``render.lens.distort_image``, ``camera.Intrinsics.resized``, ``transforms.invert_transform``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pipeline.geometry.camera import Intrinsics, look_at, project
from pipeline.geometry.rotations import Rz, rotvec_from_matrix
from pipeline.geometry.transforms import compose, invert_transform, transform_from
from pipeline.render.lens import distort_image
from pipeline.scene import Scene
from pipeline.scene.targets import checkerboard_corners, checkerboard_mesh
from pipeline.textbook.common import Echo, Page, SectionResult, new_figure

SECTION = "3.3.2"
TITLE = "Exercise 3.3 #2: camera calibration from camloop renders"
EQUATIONS = ("3.8",)
FIGURES = ("3_3_2_calibration.png",)
INNER = (9, 6)
SQUARE_M = 0.03
VIEWS = 15
SUPERSAMPLE = 3
TRUE_K = Intrinsics(640, 480, 517.3, 516.5, 318.6, 255.3)  # the TUM fr1 colour camera's pinhole part


@dataclass(frozen=True)
class CalibrationResult:
    K: np.ndarray  # (3, 3)
    distortion: np.ndarray  # (5,) k1, k2, p1, p2, k3
    rms_px: float  # OpenCV's RMS reprojection error
    T_cam_board: np.ndarray  # (n, 4, 4), the recovered extrinsics
    corners: list[np.ndarray]  # (N, 2) detected corners per view


def calibration_poses(n: int, seed: int) -> np.ndarray:
    """(n, 4, 4) poses T_world_cam in front of the board (world = board frame: board at z = 0, +Z into it).

    Eyes 0.38-0.5 m in front (z < 0), tilted up to 40 deg off the board's normal, upright (camera +Y
    along the board's +Y, as ``checkerboard_corners`` expects), rolled by up to 20 deg and aimed near
    (not at) the board's centre.
    """
    rng = np.random.default_rng(seed)
    centre = np.array([(INNER[0] - 1) * SQUARE_M / 2, (INNER[1] - 1) * SQUARE_M / 2, 0.0])
    poses = []
    for _ in range(n):
        tilt, azimuth = np.radians(rng.uniform(5, 40)), rng.uniform(0, 2 * np.pi)
        dist = rng.uniform(0.38, 0.5)
        eye = centre + dist * np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), -np.cos(tilt)])
        target = centre + np.append(rng.uniform(-0.02, 0.02, 2), 0.0)
        T = look_at(eye, target, up=[0.0, -1.0, 0.0])
        poses.append(compose(T, transform_from(Rz(np.radians(rng.uniform(-20, 20))), np.zeros(3))))
    return np.stack(poses)


def render_views(poses: np.ndarray, intr: Intrinsics) -> list[np.ndarray]:
    """Grey (H, W) uint8 renders of the board at 3x, averaged 3 x 3 down to ``intr``'s size."""
    from pipeline.render.renderer import Renderer

    big = intr.resized(SUPERSAMPLE * intr.width, SUPERSAMPLE * intr.height)
    scene = Scene.from_meshes([checkerboard_mesh(INNER, SQUARE_M)], big, background=(0.5, 0.5, 0.5, 1.0))
    out = []
    with Renderer(scene, big) as renderer:
        for T in poses:
            grey = cv2.cvtColor(renderer.render(T).color, cv2.COLOR_RGB2GRAY)
            out.append(cv2.resize(grey, (intr.width, intr.height), interpolation=cv2.INTER_AREA))
    return out


def calibrate(images: list[np.ndarray], inner: tuple[int, int], square_m: float) -> CalibrationResult:
    """OpenCV's calibration from grey views of the board (every view must show all corners)."""
    object_points = checkerboard_corners(inner, square_m).astype(np.float32)
    found = []
    for image in images:
        ok, corners = cv2.findChessboardCorners(image, inner)
        if not ok:
            raise RuntimeError("cv2.findChessboardCorners missed the board in a view")
        corners = cv2.cornerSubPix(
            image, corners, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-6)
        )
        found.append(corners.reshape(-1, 2).astype(np.float64))
    h, w = images[0].shape
    # k3 fixed at 0: with k1, k2 free it only trades off against them over a board this size.
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(
        [object_points] * len(images),
        [c.astype(np.float32) for c in found],
        (w, h),
        None,
        None,
        flags=cv2.CALIB_FIX_K3,
    )
    T = np.stack([transform_from(cv2.Rodrigues(r)[0], t.ravel()) for r, t in zip(rvecs, tvecs)])
    return CalibrationResult(K, dist.ravel(), float(rms), T, found)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    poses = calibration_poses(VIEWS, seed=332)
    images = render_views(poses, TRUE_K)
    result = calibrate(images, INNER, SQUARE_M)
    K = result.K
    page.say(f"{VIEWS} views, {INNER[0] * INNER[1]} corners each; RMS reprojection error {result.rms_px:.4f} px")
    page.say(f"true      fx {TRUE_K.fx:.2f} fy {TRUE_K.fy:.2f} cx {TRUE_K.cx:.2f} cy {TRUE_K.cy:.2f}")
    page.say(
        f"recovered fx {K[0, 0]:.2f} fy {K[1, 1]:.2f} cx {K[0, 2]:.2f} cy {K[1, 2]:.2f}, k1 {result.distortion[0]:.4f}"
    )
    page.check(
        "recovered fx, fy within 0.5 % of the truth (relative)",
        max(abs(K[0, 0] / TRUE_K.fx - 1), abs(K[1, 1] / TRUE_K.fy - 1)),
        0.005,
    )
    page.check("recovered cx, cy (px)", max(abs(K[0, 2] - TRUE_K.cx), abs(K[1, 2] - TRUE_K.cy)), 2.0)
    page.check("RMS reprojection error (px)", result.rms_px, 0.2)
    truth = np.stack([invert_transform(T) for T in poses])
    angle = max(
        np.degrees(np.linalg.norm(rotvec_from_matrix(a[:3, :3].T @ b[:3, :3])))
        for a, b in zip(result.T_cam_board, truth)
    )
    shift = np.abs(result.T_cam_board[:, :3, 3] - truth[:, :3, 3]).max()
    page.say(f"recovered poses vs invert_transform(T_world_cam): worst {angle:.3f} deg, {shift * 1000:.2f} mm")
    page.check("recovered extrinsics: worst rotation error (deg)", angle, 0.2)
    page.check("recovered extrinsics: worst translation error (m)", shift, 0.002)
    projected = [project(checkerboard_corners(INNER, SQUARE_M), T, TRUE_K)[0] for T in truth]
    corner_err = max(np.abs(c - p).max() for c, p in zip(result.corners, projected))
    page.check("detected corners vs the corners projected with the true camera (px)", corner_err, 0.35)

    barrel = dataclasses.replace(TRUE_K, distortion=(-0.1, 0.0, 0.0, 0.0, 0.0))
    bent = [distort_image(image, barrel) for image in images]
    lens = calibrate(bent, INNER, SQUARE_M)
    page.say(
        f"through a barrel lens k1 = -0.1: recovered k1 {lens.distortion[0]:.4f}, fx {lens.K[0, 0]:.2f}, "
        f"RMS {lens.rms_px:.4f} px"
    )
    page.check("recovered k1 vs -0.1", abs(lens.distortion[0] + 0.1), 0.01)

    fig = new_figure(9.0, 5.4)
    gs = fig.add_gridspec(2, 3)
    for k in range(3):
        ax = fig.add_subplot(gs[0, k])
        ax.imshow(bent[k] if k == 2 else images[k], cmap="gray")
        corners = lens.corners[k] if k == 2 else result.corners[k]
        ax.plot(corners[:, 0], corners[:, 1], "+", color="tab:red", ms=5)
        ax.set_title("through k1 = -0.1" if k == 2 else f"view {k + 1}", fontsize=9)
        ax.set_axis_off()
    ax = fig.add_subplot(gs[1, :2])
    residuals = np.concatenate([c - p for c, p in zip(result.corners, projected)])
    ax.plot(residuals[:, 0], residuals[:, 1], ".", ms=2)
    ax.set(aspect="equal", xlabel="du (px)", ylabel="dv (px)", title="detected - true corner positions, all views")
    ax.grid(alpha=0.3)
    ax = fig.add_subplot(gs[1, 2])
    ax.set_axis_off()
    rows = [
        ("", "true", "found"),
        ("fx", f"{TRUE_K.fx:.2f}", f"{K[0, 0]:.2f}"),
        ("fy", f"{TRUE_K.fy:.2f}", f"{K[1, 1]:.2f}"),
        ("cx", f"{TRUE_K.cx:.2f}", f"{K[0, 2]:.2f}"),
        ("cy", f"{TRUE_K.cy:.2f}", f"{K[1, 2]:.2f}"),
        ("k1 (lens)", "-0.1", f"{lens.distortion[0]:.4f}"),
    ]
    ax.table(cellText=rows, loc="center").scale(1.0, 1.4)
    page.figure(fig, FIGURES[0])
    return page.done()
