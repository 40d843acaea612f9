"""Exercise 2.4 #2: the 3x3 matrix M that turns an image about its centre.

Pixel coordinates have u to the right and v *down*: the standard frame with y flipped,
F = diag(1, -1). A counter-clockwise turn on screen is R(theta) in the flipped frame, so in pixel
coordinates it is F^-1 R(theta) F = [[cos, sin], [-sin, cos]] (1.5's change of basis; the book's
answer writes I^-1 R I, a false step, errata E18). About the centre C: M = T(C) R_img T(-C) =
[[c, s, (1 - c) C_x - s C_y], [-s, c, s C_x + (1 - c) C_y], [0, 0, 1]]. camloop puts integer pixel
coordinates at pixel centres, so the centre is C = ((W - 1) / 2, (H - 1) / 2) (differences.md 3),
which makes a 90 deg turn of a square image exact. It is also the picture of a camera rolled by
theta about its optical axis (fx = fy, centred principal point).
camloop: ``geometry.image.image_rotation_matrix(width, height, angle_deg)`` (the top two rows of M; the same
matrix as ``cv2.getRotationMatrix2D``), applied with ``cv2.warpAffine``.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pipeline.geometry.camera import Intrinsics, look_at, project
from pipeline.geometry.image import image_rotation_matrix
from pipeline.geometry.rotations import Rz
from pipeline.geometry.transforms import compose, invert_transform, transform_from
from pipeline.textbook.common import Echo, Page, SectionResult, default_scene, new_figure, show_images

SECTION = "2.4.2"
TITLE = "Exercise 2.4 #2: turning an image about its centre"
EQUATIONS = ()
FIGURES = ("2_4_2_image_rotation.png",)


def M_by_hand(width: int, height: int, theta: float) -> np.ndarray:
    """(3, 3): T(C) F^-1 R(theta) F T(-C) with C = ((W - 1) / 2, (H - 1) / 2)."""
    cx, cy = (width - 1) / 2, (height - 1) / 2
    F = np.diag([1.0, -1.0, 1.0])
    R = np.eye(3)
    R[:2, :2] = [[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]]
    T = np.array([[1.0, 0.0, cx], [0.0, 1.0, cy], [0.0, 0.0, 1.0]])
    return T @ np.linalg.inv(F) @ R @ F @ np.linalg.inv(T)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    W, H, angle = 320, 240, 30.0
    M = image_rotation_matrix(W, H, angle)
    page.matrix("image_rotation_matrix(320, 240, 30)", M, 6)
    page.check("== T(C) F^-1 R F T(-C) by hand", np.abs(M - M_by_hand(W, H, np.radians(angle))[:2]).max(), 1e-12)
    page.check(
        "== cv2.getRotationMatrix2D(((W-1)/2, (H-1)/2), 30, 1)",
        np.abs(M - cv2.getRotationMatrix2D(((W - 1) / 2, (H - 1) / 2), angle, 1.0)).max(),
        1e-12,
    )
    tile = np.arange(64, dtype=np.float32).reshape(8, 8)
    turned = cv2.warpAffine(tile, image_rotation_matrix(8, 8, 90.0), (8, 8), flags=cv2.INTER_NEAREST)
    page.check("8x8 image turned 90 deg == np.rot90 (exact)", np.abs(turned - np.rot90(tile)).max(), 0.0)

    # The picture of a rolled camera: roll by theta about the optical axis, T_world_cam @ Rz(theta).
    scene = default_scene()
    intr = Intrinsics.from_fov(W, H, 60.0)
    T_world_cam = look_at([-1.9, -1.5, 1.5], [0.3, 0.2, 0.8])
    rolled = compose(T_world_cam, transform_from(Rz(np.radians(angle)), np.zeros(3)))
    points = np.asarray(scene.world_mesh().vertices)
    uv, z = project(points, invert_transform(T_world_cam), intr)
    uv_rolled, z_rolled = project(points, invert_transform(rolled), intr)
    front = (z > 0.1) & np.isfinite(uv).all(axis=1)
    uv_M = uv[front] @ M[:, :2].T + M[:, 2]
    page.check(
        "rolled camera's pixels == M applied to the unrolled ones (px)", np.abs(uv_M - uv_rolled[front]).max(), 1e-9
    )

    from pipeline.render.renderer import Renderer

    with Renderer(scene, intr) as renderer:
        frame, frame_rolled = renderer.render(T_world_cam), renderer.render(rolled)
    warped = cv2.warpAffine(frame.color, M, (W, H), flags=cv2.INTER_LINEAR)
    depth_warp = cv2.warpAffine(frame.depth, M, (W, H), flags=cv2.INTER_LINEAR)
    both = (depth_warp > 0) & (frame_rolled.depth > 0)
    dz = np.abs(depth_warp[both] - frame_rolled.depth[both])
    page.say(
        f"rendered: warped depth vs the rolled camera's depth, median |dz| {np.median(dz) * 1000:.3f} mm "
        f"over {both.sum()} pixels (edges and resampling make the rest)"
    )
    page.check("median |warped depth - rolled render depth| (m)", np.median(dz), 1e-3)
    diff = np.abs(warped.astype(np.int16) - frame_rolled.color.astype(np.int16)).max(axis=2)
    diff = np.repeat(255 - np.clip(3 * diff, 0, 255).astype(np.uint8)[..., None], 3, axis=2)  # dark = differs
    fig = new_figure(9.0, 2.6)
    show_images(
        fig,
        [frame.color, warped, frame_rolled.color, diff],
        ["render", "warpAffine(render, M), 30 deg", "camera rolled by 30 deg", "|difference| x 3 (dark)"],
        cols=4,
    )
    page.figure(fig, FIGURES[0])
    return page.done()
