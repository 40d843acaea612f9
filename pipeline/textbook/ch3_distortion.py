"""Book 3.1.2, distortion (only a heading in the book, errata G3).

Real lenses bend straight lines. OpenCV's Brown-Conrady model acts on normalized coordinates
(x, y) = (X / Z, Y / Z): x_d = x g(r^2) + 2 p1 x y + p2 (r^2 + 2 x^2), y_d = y g(r^2) + p1 (r^2 + 2 y^2)
+ 2 p2 x y, with g = (1 + k1 r^2 + k2 r^4 + k3 r^6) / (1 + k4 r^2 + k5 r^4 + k6 r^6)
(docs/CONVENTIONS.md). k1 < 0 is barrel distortion, k1 > 0 pincushion. Undistortion inverts the model
numerically (camloop: damped Newton to ~1e-15). A rasteriser cannot draw a distorted camera, so
camloop renders a wider pinhole image and resamples it (``render.lens``).
The fold: r -> r g(r^2) is one-to-one only up to the radius r_max where its derivative vanishes
(k1 only: r_max^2 = -1 / (3 k1)); past it the image folds back, and a distorted radius above
r_d_max = r_max g(r_max^2) has no preimage on the inner branch: camloop returns NaN there.
camloop: ``camera.project`` / ``unproject`` (with distortion), ``distortion.distort_normalized`` /
``undistort_normalized``, ``distortion.distortion_fold_radius``, ``distortion.optimal_new_intrinsics``
(like cv2.getOptimalNewCameraMatrix), ``render.lens.distort_image`` / ``undistort_image``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from pipeline.geometry.camera import Intrinsics, pixel_grid, project_points_cam, unproject
from pipeline.geometry.distortion import distortion_fold_radius, optimal_new_intrinsics, undistort_normalized
from pipeline.render.lens import distort_image, undistort_image
from pipeline.textbook.common import Echo, Page, SectionResult, default_scene, default_view, new_figure, show_images

if TYPE_CHECKING:
    from matplotlib.figure import Figure

SECTION = "3.1.2"
TITLE = "Distortion (and the fold)"
EQUATIONS = ()
FIGURES = ("3_1_2_distortion.png", "3_1_2_fold.png")
W, H = 320, 240


def grid_image(width: int, height: int, step: int = 20) -> np.ndarray:
    """(H, W, 3) uint8: black lines every ``step`` px on white, a smooth test pattern for resampling."""
    image = np.full((height, width, 3), 255, np.uint8)
    image[::step] = 0
    image[:, ::step] = 0
    return cv2.GaussianBlur(image, (3, 3), 0.8)


CONVERGED = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-15)  # OpenCV's undistortion, run to the end


def cameras() -> tuple[Intrinsics, Intrinsics, Intrinsics]:
    """(pinhole, barrel, pincushion) cameras of one K, 320 x 240."""
    pinhole = Intrinsics.from_fov(W, H, 70.0)
    barrel = dataclasses.replace(pinhole, distortion=(-0.25, 0.05, 0.001, -0.0005, 0.0))
    return pinhole, barrel, dataclasses.replace(pinhole, distortion=(0.2, 0.0, 0.0, 0.0, 0.0))


def check_the_model(page: Page, pinhole: Intrinsics, barrel: Intrinsics) -> None:
    """Forward model against cv2.projectPoints, the inverse against cv2.undistortPoints."""
    dist = np.array(barrel.distortion)
    rng = np.random.default_rng(312)
    pts = rng.uniform([-0.6, -0.45, 1.0], [0.6, 0.45, 1.0], size=(400, 3)) * rng.uniform(1, 4, (400, 1))
    uv, _ = project_points_cam(pts, barrel)
    uv_cv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), barrel.K, dist)
    page.check("forward model: project vs cv2.projectPoints (px)", np.abs(uv - uv_cv.reshape(-1, 2)).max(), 1e-9)
    page.check("unproject(project(P)) == P (m)", np.abs(unproject(uv, pts[:, 2], barrel) - pts).max(), 1e-12)
    uv_und = cv2.undistortPoints(uv.reshape(-1, 1, 2), barrel.K, dist, P=barrel.K, criteria=CONVERGED).reshape(-1, 2)
    ours = pts[:, :2] / pts[:, 2:] * [pinhole.fx, pinhole.fy] + [pinhole.cx, pinhole.cy]
    page.check("undistortion vs cv2.undistortPoints (200 iterations) (px)", np.abs(uv_und - ours).max(), 1e-6)


def check_images(page: Page, pinhole: Intrinsics, barrel: Intrinsics, grid: np.ndarray) -> np.ndarray:
    """distort_image / undistort_image / optimal_new_intrinsics against OpenCV; returns the bent grid."""
    dist = np.array(barrel.distortion)
    curved = distort_image(grid, barrel)
    straight, _ = undistort_image(curved, barrel, pinhole)
    inner = np.zeros((H, W), bool)
    inner[40:-40, 50:-50] = True
    err = np.abs(straight.astype(float) - grid.astype(float))[inner].mean()
    page.check("grid distorted then undistorted: mean |difference| in the centre (grey levels)", err, 8.0)
    map_x, map_y = cv2.initUndistortRectifyMap(barrel.K, dist, None, pinhole.K, (W, H), cv2.CV_32FC1)
    theirs = cv2.remap(curved, map_x, map_y, cv2.INTER_LINEAR)
    valid = (theirs > 0).all(axis=2) & (straight > 0).all(axis=2)
    diff = np.abs(theirs.astype(float) - straight.astype(float))[valid].mean()
    page.check("undistort_image vs cv2.initUndistortRectifyMap + remap: mean |difference| (grey levels)", diff, 1.0)
    for alpha in (0.0, 1.0):
        new = optimal_new_intrinsics(barrel, alpha)
        K_cv, _ = cv2.getOptimalNewCameraMatrix(barrel.K, dist, (W, H), alpha, (W, H))
        page.say(
            f"alpha = {alpha:g}: optimal_new_intrinsics fx {new.fx:.3f}, cx {new.cx:.3f}; "
            f"OpenCV fx {K_cv[0, 0]:.3f}, cx {K_cv[0, 2]:.3f}"
        )
        name = f"optimal_new_intrinsics vs cv2.getOptimalNewCameraMatrix, alpha = {alpha:g} (px)"
        page.check(name, np.abs(new.K - K_cv).max(), 1.0)
    u, v = np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64)
    border = np.concatenate(
        [
            np.stack([u, 0 * u], 1),
            np.stack([0 * v, v], 1),
            np.stack([u, 0 * u + H - 1], 1),
            np.stack([0 * v + W - 1, v], 1),
        ]
    ).reshape(-1, 1, 2)
    quick = cv2.undistortPoints(border, barrel.K, dist, P=barrel.K)
    exact = cv2.undistortPoints(border, barrel.K, dist, P=barrel.K, criteria=CONVERGED)
    page.say(
        f"(OpenCV's getOptimalNewCameraMatrix undistorts the border with its default iterations, up to "
        f"{np.abs(quick - exact).max():.2f} px off for this lens: the gap above comes from there)"
    )
    return curved


def check_the_fold(page: Page) -> tuple[float, float, np.ndarray, np.ndarray]:
    """The issue's lens, k1 = -0.6, fx = fy = 200, 640 x 480: NaN exactly past the fold.

    Returns (r_max, r_d_max, distorted radius per pixel, NaN mask), both (480, 640).
    """
    fold = Intrinsics(640, 480, 200.0, 200.0, 319.5, 239.5, distortion=(-0.6, 0.0, 0.0, 0.0))
    r_max, rd_max = distortion_fold_radius(fold.distortion)
    page.say(
        f"k1 = -0.6: r_max = {r_max:.6f} (closed form 1 / sqrt(1.8) = {1 / np.sqrt(1.8):.6f}), r_d_max = {rd_max:.6f}"
    )
    page.check("fold radius vs the closed form r_max^2 = -1 / (3 k1)", abs(r_max - 1 / np.sqrt(1.8)), 1e-9)
    uv = pixel_grid(640, 480)
    r_d = np.hypot((uv[:, 0] - fold.cx) / fold.fx, (uv[:, 1] - fold.cy) / fold.fy)
    beyond = r_d > rd_max
    rays = unproject(uv, np.ones(len(uv)), fold)
    nan = np.isnan(rays).any(axis=1)
    page.say(f"640 x 480: {beyond.sum():,} pixels lie beyond r_d_max; unproject gives NaN for {nan.sum():,}")
    page.check("NaN exactly beyond the fold (pixels that differ)", float(np.sum(nan != beyond)), 0.0)
    re_uv, _ = project_points_cam(rays[~nan], fold)
    page.check("every other pixel's ray re-projects onto it (px)", np.abs(re_uv - uv[~nan]).max(), 1e-9)
    past = undistort_normalized(np.array([[rd_max * 1.01, 0.0]]), fold.distortion)
    page.check("undistort_normalized is NaN past r_d_max (finite entries)", float(np.isfinite(past).sum()), 0.0)
    return r_max, rd_max, r_d.reshape(480, 640), nan.reshape(480, 640)


def fold_figure(r_max: float, rd_max: float, r_d: np.ndarray, nan: np.ndarray) -> Figure:
    fig = new_figure(9.0, 3.6)
    ax1, ax2 = fig.subplots(1, 2)
    r = np.linspace(0, 1.3, 300)
    ax1.plot(r, r * (1 - 0.6 * r * r), label="r_d = r (1 + k1 r^2), k1 = -0.6")
    ax1.axvline(r_max, color="tab:red", ls="--", lw=1)
    ax1.axhline(rd_max, color="tab:red", ls=":", lw=1)
    ax1.plot(r_max, rd_max, "o", color="tab:red")
    ax1.text(r_max + 0.03, rd_max + 0.02, f"r_max {r_max:.3f}, r_d_max {rd_max:.4f}", fontsize=8)
    ax1.set(xlabel="undistorted radius r", ylabel="distorted radius r_d", title="the radial map folds at r_max")
    ax1.legend(fontsize=8, loc="lower left")
    ax1.grid(alpha=0.3)
    ax2.imshow(nan, cmap="gray_r")
    ax2.contour(r_d, levels=[rd_max], colors="tab:red", linewidths=1)
    ax2.set(title=f"unproject NaN (black): {nan.sum():,} of 307,200 px", xticks=[], yticks=[])
    return fig


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    from pipeline.render.renderer import Renderer

    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    pinhole, barrel, cushion = cameras()
    check_the_model(page, pinhole, barrel)
    grid = grid_image(W, H)
    curved = check_images(page, pinhole, barrel, grid)
    fold = check_the_fold(page)

    with Renderer(default_scene(), pinhole) as renderer:
        photo = distort_image(renderer.render(default_view()).color, barrel)
    tight, K0 = undistort_image(photo, barrel, optimal_new_intrinsics(barrel, 0.0))
    loose, K1 = undistort_image(photo, barrel, optimal_new_intrinsics(barrel, 1.0))
    images = [curved, distort_image(grid, cushion), undistort_image(curved, barrel, pinhole)[0], photo, tight, loose]
    titles = [
        "grid, barrel (k1 = -0.25)",
        "grid, pincushion (k1 = +0.2)",
        "barrel grid undistorted",
        "render, barrel (black: beyond the pinhole render)",
        f"undistorted, alpha = 0 (fx {K0.fx:.0f})",
        f"undistorted, alpha = 1 (fx {K1.fx:.0f})",
    ]
    fig = new_figure(9.0, 4.6)
    show_images(fig, images, titles, cols=3)
    page.figure(fig, FIGURES[0])
    page.figure(fold_figure(*fold), FIGURES[1])
    return page.done()
