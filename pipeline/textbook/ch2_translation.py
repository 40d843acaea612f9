"""Book 2.1, translation.

p' = p + t is not a linear map of R^3 (it moves the origin), but in homogeneous coordinates it is the
4x4 matrix [[I, t], [0, 1]] (the book prints its bottom row as [1 0 0 1], errata E4).
camloop: ``transforms.transform_from(np.eye(3), t)`` and ``transform_points``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.geometry.transforms import transform_from, transform_points
from pipeline.textbook.common import (
    TOY_VIEW,
    Echo,
    Page,
    SectionResult,
    floor_mesh,
    new_figure,
    posed,
    render_colors,
    show_images,
    small_camera,
    toy_mesh,
)

SECTION = "2.1"
TITLE = "Translation"
EQUATIONS = ()
FIGURES = ("2_1_translation.png",)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    t = np.array([0.0, 0.9, 0.3])
    T = transform_from(np.eye(3), t)
    page.matrix("T = [[I, t], [0, 1]]", T, 2)
    p = np.array([[5.0, 6.0, 7.0]])
    page.say(f"T (5, 6, 7, 1) = {T @ np.append(p[0], 1.0)}")
    page.check("transform_points(T, p) == p + t (exact)", np.abs(transform_points(T, p) - (p + t)).max(), 0.0)
    rng = np.random.default_rng(21)
    cloud = rng.normal(size=(1000, 3))
    page.check(
        "1000 random points: transform_points == p + t", np.abs(transform_points(T, cloud) - (cloud + t)).max(), 0.0
    )
    # Linear maps fix the origin; a translation does not: T (0, 0, 0, 1) = (t, 1).
    page.say(f"the origin moves: T (0, 0, 0, 1) = {T @ np.array([0.0, 0.0, 0.0, 1.0])} (so no 3x3 matrix can do it)")

    intr = small_camera(fov_x_deg=50.0)
    floor = floor_mesh()
    toy = toy_mesh()
    before, after = render_colors([floor, toy], intr, [TOY_VIEW]) + render_colors(
        [floor, posed(toy, T)], intr, [TOY_VIEW]
    )
    fig = new_figure(8.0, 3.2)
    show_images(fig, [before, after], ["the toy", f"after T, t = ({t[0]:g}, {t[1]:g}, {t[2]:g}) m"], cols=2)
    page.figure(fig, FIGURES[0])
    return page.done()
