"""Exercise 2.4 #5: R(v + t) in matrix form, against SE(3)'s R v + t.

R(v + t) = R v + R t = [[R, R t], [0, 1]] (v, 1): translating first, the translation gets rotated.
It is an SE(3) element with t' = R t, the product [[R, 0], [0, 1]] [[I, t], [0, 1]]; SE(3)'s R v + t
is the product in the other order, [[I, t], [0, 1]] [[R, 0], [0, 1]]. (Answer C.1 #5 is right.)
camloop: ``transforms.compose``, ``transform_from``, ``transform_points``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from pipeline.geometry.camera import look_at
from pipeline.geometry.rotations import Rz
from pipeline.geometry.transforms import compose, transform_from, transform_points
from pipeline.textbook.common import (
    Echo,
    Page,
    SectionResult,
    floor_mesh,
    new_figure,
    posed,
    render_colors,
    show_images,
    small_camera,
)

SECTION = "2.4.5"
TITLE = "Exercise 2.4 #5: R(v + t) vs R v + t"
EQUATIONS = ("2.7",)
FIGURES = ("2_4_5_order.png",)
VIEW = look_at([0.5, -3.4, 4.2], [0.4, 0.6, 0.0])


def _cube(rgb: tuple[int, int, int]) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=(0.4, 0.4, 0.4))
    box.apply_translation([0.0, 0.0, 0.2])
    box.visual.face_colors = [*rgb, 255]
    return box


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    R = Rz(np.radians(60.0))
    t = np.array([1.2, 0.0, 0.0])
    rotate, shift = transform_from(R, np.zeros(3)), transform_from(np.eye(3), t)
    translate_first = compose(rotate, shift)  # R (v + t)
    rotate_first = compose(shift, rotate)  # R v + t  (SE(3), eq. 2.7)
    page.matrix("R (v + t) = [[R, R t], [0, 1]]", translate_first, 4)
    page.matrix("R v + t   = [[R, t], [0, 1]]", rotate_first, 4)
    page.check(
        "compose(R, T(t)) == transform_from(R, R t)", np.abs(translate_first - transform_from(R, R @ t)).max(), 1e-15
    )
    v = np.random.default_rng(245).normal(size=(50, 3))
    page.check(
        "50 points: transform_points == R (v + t)",
        np.abs(transform_points(translate_first, v) - (v + t) @ R.T).max(),
        1e-15,
    )
    page.check(
        "50 points: transform_points == R v + t", np.abs(transform_points(rotate_first, v) - (v @ R.T + t)).max(), 1e-15
    )
    page.say(f"the two differ by (R - I) t = {np.round(R @ t - t, 6)}")

    floor = floor_mesh(size=4.0, squares=8, z=0.0)
    start = _cube((235, 235, 235))
    images = render_colors(
        [floor, start, posed(_cube((60, 120, 220)), rotate_first), posed(_cube((220, 110, 40)), translate_first)],
        small_camera(fov_x_deg=45.0),
        [VIEW],
    )
    fig = new_figure(5.5, 4.2)
    show_images(
        fig, images, ["white: start; blue: R v + t; orange: R (v + t)\n(R = 60 deg about z, t = 1.2 m along x)"], cols=1
    )
    page.figure(fig, FIGURES[0])
    return page.done()
