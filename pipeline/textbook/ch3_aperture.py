"""Book 3.1.1, the effect of aperture size (no formula in the book).

A large hole lets many rays from different scene points reach one image point: the image blurs. A
small one is sharp but dark. A lens gathers the light of a large aperture while keeping the pinhole
geometry for one plane, the plane in focus; points off that plane blur into a disc.
camloop's renderer is an ideal pinhole (everything sharp). An aperture of radius A is simulated by
averaging pinhole renders from camera centres spread over a disc of radius A in the lens plane; the
camera moved by d keeps the focus plane z = z_f on the same pixels when its principal point moves by
fx d / z_f (similar triangles, eq. 3.1 again). Choosing d so that this shift is a whole number of
pixels, each view is a crop of one wider render (``Intrinsics.cropped``). A point at depth z then
spreads over a disc of radius fx A |1/z - 1/z_f| pixels: thin-lens depth of field by accumulation.
camloop: ``camera.Intrinsics`` (``cropped``), ``project``, ``render.renderer.Renderer``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.geometry.camera import Intrinsics, project
from pipeline.geometry.transforms import compose, invert_transform, transform_from
from pipeline.textbook.common import Echo, Page, SectionResult, default_scene, default_view, new_figure, show_images

SECTION = "3.1.1"
TITLE = "The effect of aperture size"
EQUATIONS = ()
FIGURES = ("3_1_1_aperture.png",)
FOCUS_M = 2.55  # about the distance of the ball in the default view
MARGIN = 24  # px of the wider render on each side


def lens_shifts(radius_px: int, step_px: int) -> np.ndarray:
    """(n, 2) int principal-point shifts: the lattice of step_px inside a disc of radius_px."""
    k = radius_px // step_px
    grid = np.array([(i, j) for i in range(-k, k + 1) for j in range(-k, k + 1) if i * i + j * j <= k * k])
    return grid * step_px


def sample_camera(
    wide: Intrinsics, intr: Intrinsics, T_world_cam: np.ndarray, shift_px: np.ndarray
) -> tuple[Intrinsics, np.ndarray]:
    """(the view's intrinsics, its pose): the camera moved by d = shift z_f / f in its own x, y.

    Its principal point is the centre's plus ``shift_px``: the crop of the wide render at
    (MARGIN - shift) has exactly that (``cropped`` subtracts the window's corner).
    """
    d = shift_px * FOCUS_M / np.array([intr.fx, intr.fy])
    moved = compose(T_world_cam, transform_from(np.eye(3), [d[0], d[1], 0.0]))
    x0, y0 = MARGIN - int(shift_px[0]), MARGIN - int(shift_px[1])
    return wide.cropped(x0, y0, intr.width, intr.height), moved


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    from pipeline.render.renderer import Renderer

    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    scene = default_scene()
    intr = scene.camera.resized(320, 240)
    wide = Intrinsics(
        intr.width + 2 * MARGIN, intr.height + 2 * MARGIN, intr.fx, intr.fy, intr.cx + MARGIN, intr.cy + MARGIN
    )
    T_world_cam = default_view()
    to_world = T_world_cam[:3, :3].T
    on_plane = np.array([[0.2, -0.1, FOCUS_M], [-0.3, 0.2, FOCUS_M]]) @ to_world + T_world_cam[:3, 3]
    near, far = 1.6, 4.5
    off_plane = np.array([[0.0, 0.0, near], [0.0, 0.0, far]]) @ to_world + T_world_cam[:3, 3]
    apertures = {"A1": (8, 4), "A2": (16, 8)}  # (radius, lattice step) in px of shift
    images = []
    with Renderer(scene, wide) as renderer:
        images.append(renderer.render(T_world_cam).color[MARGIN:-MARGIN, MARGIN:-MARGIN])
        for radius_px, step_px in apertures.values():
            A = radius_px * FOCUS_M / intr.fx
            shifts = lens_shifts(radius_px, step_px)
            acc = np.zeros((intr.height, intr.width, 3))
            focus_uv, blur_uv = [], []
            for shift in shifts:
                view, moved = sample_camera(wide, intr, T_world_cam, shift)
                T_cam_world = invert_transform(moved)
                focus_uv.append(project(on_plane, T_cam_world, view)[0])
                blur_uv.append(project(off_plane, T_cam_world, view)[0])
                x0, y0 = MARGIN - shift
                acc += renderer.render(moved).color[y0 : y0 + intr.height, x0 : x0 + intr.width]
            images.append((acc / len(shifts)).astype(np.uint8))
            focus_uv, blur_uv = np.array(focus_uv), np.array(blur_uv)
            page.say(f"aperture radius A = {A * 100:.2f} cm ({len(shifts)} pinhole views), focus z_f = {FOCUS_M} m")
            page.check(
                f"A = {A * 100:.2f} cm: the focus plane lands on the same pixels in every view (px)",
                np.abs(focus_uv - focus_uv[0]).max(),
                1e-9,
            )
            centre = int(np.flatnonzero((shifts == 0).all(axis=1))[0])
            for k, z in enumerate((near, far)):
                blur = np.linalg.norm(blur_uv[:, k] - blur_uv[centre, k], axis=1).max()
                predicted = intr.fx * A * abs(1 / z - 1 / FOCUS_M)
                page.say(
                    f"  a point at z = {z} m spreads over a disc of radius {blur:.4f} px "
                    f"(fx A |1/z - 1/z_f| = {predicted:.4f})"
                )
                page.check(
                    f"A = {A * 100:.2f} cm, z = {z} m: blur radius vs fx A |1/z - 1/z_f| (px)",
                    abs(blur - predicted),
                    1e-9,
                )
    sizes = [f"A = {r * FOCUS_M / intr.fx * 100:.1f} cm" for r, _ in apertures.values()]
    fig = new_figure(9.0, 2.6)
    show_images(
        fig, images, ["pinhole", f"{sizes[0]}, focus {FOCUS_M} m (the ball)", f"{sizes[1]}, focus {FOCUS_M} m"], cols=3
    )
    page.figure(fig, FIGURES[0])
    return page.done()
