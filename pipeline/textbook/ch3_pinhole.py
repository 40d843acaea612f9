"""Book 3.1, the pinhole camera model (eq. 3.1-3.8).

Similar triangles on the (virtual) image plane: z / f = x / x' = y / y' (3.1). Pixels scale and shift
the metric image coordinates, u = alpha x' + c_x (3.2), so u = f_x x / z + c_x with f_x = alpha f in
pixels (3.3); in matrix form z (u, v, 1)^T = K P (3.4). The extrinsic [R | t] maps world points to the
camera, P = R P_w + t (3.5); its inverse, the camera's pose, has the camera axes and centre as
columns (3.6). Together z P_uv = K (R P_w + t) (3.7) = K [R | t] P_w (3.8), a 3x4 matrix.
camloop names both transforms by their frames: ``T_cam_world`` is the book's [R | t],
``T_world_cam`` the pose (docs/CONVENTIONS.md, differences.md 6).
camloop: ``camera.Intrinsics`` (``.K``, ``from_fov``, ``from_focal_mm``), ``project``, ``unproject``,
``look_at`` (returns the pose), ``projection_matrix``, ``ray_length_from_z`` / ``z_from_ray_length``;
``transforms.invert_transform``.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from pipeline.geometry.camera import (
    Intrinsics,
    look_at,
    project,
    projection_matrix,
    ray_length_from_z,
    z_from_ray_length,
)
from pipeline.geometry.transforms import invert_transform
from pipeline.textbook.common import Echo, Page, SectionResult, arrow3d, default_scene, default_view, new_figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from pipeline.render.renderer import RenderResult
    from pipeline.scene import Scene

SECTION = "3.1"
TITLE = "The pinhole camera model"
EQUATIONS = ("3.1", "3.2", "3.3", "3.4", "3.5", "3.6", "3.7", "3.8")
FIGURES = ("3_1_projection.png", "3_1_extrinsics.png")


def _frustum(T_world_cam: np.ndarray, intr: Intrinsics, depth: float) -> np.ndarray:
    """(5, 3) world points: the camera centre and the four image corners at ``depth``."""
    corners = np.array(
        [[-0.5, -0.5], [intr.width - 0.5, -0.5], [intr.width - 0.5, intr.height - 0.5], [-0.5, intr.height - 0.5]]
    )
    x = (corners[:, 0] - intr.cx) / intr.fx
    y = (corners[:, 1] - intr.cy) / intr.fy
    pts_cam = np.stack([x * depth, y * depth, np.full(4, depth)], axis=1)
    pts = pts_cam @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
    return np.vstack([T_world_cam[:3, 3], pts])


def check_a_physical_camera(page: Page) -> None:
    """Eq. 3.1-3.3 from a lens and a sensor: f = 4 mm, pixels 1.4 um (alpha = 1 / 1.4 um)."""
    phone = Intrinsics.from_focal_mm(4000, 3000, 4.0, 1.4)
    alpha = 1.0 / 1.4e-6
    page.say(
        f"f = 4 mm, pixel pitch 1.4 um: f_x = alpha f = {alpha * 4e-3:.4f} px; "
        f"Intrinsics.from_focal_mm gives fx = {phone.fx:.4f}, cx = {phone.cx}"
    )
    page.check("eq. 3.3: from_focal_mm's fx == alpha f", abs(phone.fx - alpha * 4e-3), 1e-9)
    x, y, z = 0.12, -0.05, 2.0
    xp, yp = 4e-3 * x / z, 4e-3 * y / z  # eq. 3.1
    u_by_hand = alpha * xp + phone.cx  # eq. 3.2
    uv_phone, _ = project(np.array([[x, y, z]]), np.eye(4), phone)
    page.check(
        "eq. 3.1 + 3.2 by hand vs project (px)",
        abs(u_by_hand - uv_phone[0, 0]) + abs(alpha * yp + phone.cy - uv_phone[0, 1]),
        1e-9,
    )


def check_the_renderer(
    page: Page, frame: RenderResult, scene: Scene, T_world_cam: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The rendered depth at the projections of the ball's camera-facing vertices vs their projected z.

    Returns their pixels (N, 2) and z (N,).
    """
    ball = next(m for m in scene.meshes if m.name == "ball").world_mesh()
    vertices = np.asarray(ball.vertices)
    # Vertices whose surface faces the camera (no silhouette, no far side): their pixel shows them.
    to_camera = T_world_cam[:3, 3] - vertices
    to_camera /= np.linalg.norm(to_camera, axis=1, keepdims=True)
    facing = np.sum(np.asarray(ball.vertex_normals) * to_camera, axis=1) > 0.5
    ball_uv, ball_z = project(vertices[facing], invert_transform(T_world_cam), scene.camera)
    # The rendered depth read at each projected (sub-pixel) position, bilinearly.
    at = cv2.remap(frame.depth, ball_uv[:, :1].astype(np.float32), ball_uv[:, 1:].astype(np.float32), cv2.INTER_LINEAR)
    dz = np.abs(at[:, 0] - ball_z)
    page.say(
        f"{facing.sum()} ball vertices facing the camera: rendered depth at their projection - projected z: "
        f"median {np.median(dz) * 1000:.3f} mm, max {dz.max() * 1000:.3f} mm"
    )
    page.check("facing ball vertices: max |rendered depth - projected z| (m)", dz.max(), 0.001)
    return ball_uv, ball_z


def frusta_figure(intr: Intrinsics) -> Figure:
    """Camera frusta around the table with each pose's columns x1, y1, z1, e1 (eq. 3.6)."""
    fig = new_figure(7.0, 5.5)
    ax = fig.add_subplot(projection="3d")
    target = np.array([0.3, 0.2, 0.8])
    ax.scatter(*target, color="k", s=20)
    for k, phi in enumerate(np.radians([200.0, 235.0, 270.0, 305.0])):
        eye = target + [2.6 * np.cos(phi), 2.6 * np.sin(phi), 0.7]
        T = look_at(eye, target)
        f = _frustum(T, intr, 0.5)
        for i in range(1, 5):
            ax.plot(*np.stack([f[0], f[i]]).T, color="0.4", lw=0.8)
        ax.plot(*np.vstack([f[1:], f[1]]).T, color="0.4", lw=0.8)
        for col, colour, name in zip(range(3), ("tab:red", "tab:green", "tab:blue"), ("x1", "y1", "z1")):
            arrow3d(ax, T[:3, 3], 0.45 * T[:3, col], colour, name if k == 0 else None, lw=1.5)
        ax.text(*(T[:3, 3] + [0, 0, 0.12]), "e1" if k == 0 else "", fontsize=9)
    ax.set(xlabel="x", ylabel="y", zlabel="z", title="poses T^-1 = [x1 y1 z1 e1] (eq. 3.6): camera axes and centre")
    ax.set_box_aspect((1, 1, 0.5))
    ax.view_init(elev=35, azim=-100)
    return fig


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    from pipeline.render.renderer import Renderer

    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    check_a_physical_camera(page)
    scene = default_scene()
    intr = scene.camera
    T_world_cam = default_view()
    T_cam_world = invert_transform(T_world_cam)
    page.matrix("K", intr.K, 2)
    P = projection_matrix(intr, T_cam_world)
    page.matrix("K [R | t] (eq. 3.8)", P, 4)
    rng = np.random.default_rng(31)
    points = rng.uniform([-1.0, -1.0, 0.0], [1.5, 1.5, 1.5], size=(500, 3))
    uv, depth = project(points, T_cam_world, intr)
    homog = np.hstack([points, np.ones((500, 1))]) @ P.T
    page.check("eq. 3.8: K [R | t] (P_w, 1) / z == project (px)", np.abs(homog[:, :2] / homog[:, 2:] - uv).max(), 1e-9)
    page.check("the third row of K [R | t] (P_w, 1) is the depth z", np.abs(homog[:, 2] - depth).max(), 1e-12)
    rvec, _ = cv2.Rodrigues(T_cam_world[:3, :3])
    uv_cv, _ = cv2.projectPoints(points, rvec, T_cam_world[:3, 3], intr.K, None)
    page.check("project vs cv2.projectPoints (px)", np.abs(uv_cv.reshape(-1, 2) - uv).max(), 1e-9)
    K_cv, R_cv, c_cv = cv2.decomposeProjectionMatrix(P)[:3]
    page.check("cv2.decomposeProjectionMatrix gives back K", np.abs(K_cv / K_cv[2, 2] - intr.K).max(), 1e-9)
    page.check("... and R", np.abs(R_cv - T_cam_world[:3, :3]).max(), 1e-9)
    page.check(
        "... and the camera centre (the pose's last column, eq. 3.6)",
        np.abs(c_cv[:3, 0] / c_cv[3, 0] - T_world_cam[:3, 3]).max(),
        1e-9,
    )
    page.check(
        "eq. 3.6: invert_transform([R | t]) == [[R^T, -R^T t], [0, 1]]",
        np.abs(T_world_cam[:3, 3] + T_cam_world[:3, :3].T @ T_cam_world[:3, 3]).max(),
        1e-14,
    )
    page.say(
        f"pose columns (eq. 3.6): x1 = {np.round(T_world_cam[:3, 0], 4)}, y1 = {np.round(T_world_cam[:3, 1], 4)}, "
        f"z1 = {np.round(T_world_cam[:3, 2], 4)}, e1 = {np.round(T_world_cam[:3, 3], 4)}"
    )
    corner = np.array([[0.0, 0.0]])
    length = ray_length_from_z(corner, np.array([2.0]), intr)
    page.say(f"depth is z, not the ray length: the corner pixel's ray at z = 2 m is {length[0]:.4f} m long")
    page.check(
        "z_from_ray_length(ray_length_from_z(z)) == z", abs(z_from_ray_length(corner, length, intr)[0] - 2.0), 1e-14
    )
    by_hand = 2.0 * np.sqrt(((0 - intr.cx) / intr.fx) ** 2 + ((0 - intr.cy) / intr.fy) ** 2 + 1)
    page.check("ray length by hand, z |(x, y, 1)|", abs(length[0] - by_hand), 1e-14)

    with Renderer(scene, intr) as renderer:
        frame = renderer.render(T_world_cam)
    ball_uv, _ = check_the_renderer(page, frame, scene, T_world_cam)

    fig = new_figure(8.0, 6.0)
    ax = fig.subplots()
    ax.imshow(frame.color)
    ax.plot(
        ball_uv[:, 0], ball_uv[:, 1], ".", ms=1.5, color="yellow", label="ball vertices facing the camera, project()"
    )
    ax.plot(uv[:, 0], uv[:, 1], "+", ms=4, color="cyan", alpha=0.6, label="random points, K [R | t]")
    ax.set(xlim=(-0.5, intr.width - 0.5), ylim=(intr.height - 0.5, -0.5), title="camloop render with projected points")
    ax.legend(fontsize=8, loc="lower right")
    page.figure(fig, FIGURES[0])

    page.figure(frusta_figure(intr), FIGURES[1])
    return page.done()
