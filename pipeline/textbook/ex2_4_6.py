"""Exercise 2.4 #6: s(R v + t) in matrix form, against Sim(3)'s R(s v) + t.

s(R v + t) = [[s R, s t], [0, 1]] = diag(s, s, s, 1) [[R, t], [0, 1]]: scaling last also scales the
translation. Sim(3) (eq. 2.10) scales first, R(s v) + t = [[s R, t], [0, 1]], and leaves t alone.
Both are Sim(3) elements; they differ by (s - 1) t. (Answer C.1 #6 is right.)
camloop: ``transforms.sim3_from(R, t, s)``, ``compose``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from pipeline.geometry.camera import look_at
from pipeline.geometry.rotations import Rz
from pipeline.geometry.transforms import compose, sim3_from, transform_from, transform_points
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

SECTION = "2.4.6"
TITLE = "Exercise 2.4 #6: s(R v + t) vs R(s v) + t"
EQUATIONS = ("2.10",)
FIGURES = ("2_4_6_scale_order.png",)
VIEW = look_at([1.4, -4.4, 4.8], [1.5, 0.5, 0.0])


def _cube(rgb: tuple[int, int, int]) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=(0.4, 0.4, 0.4))
    box.apply_translation([0.0, 0.0, 0.2])
    box.visual.face_colors = [*rgb, 255]
    return box


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    R = Rz(np.radians(30.0))
    t = np.array([1.4, 0.0, 0.0])
    s = 1.7
    scale_last = compose(np.diag([s, s, s, 1.0]), transform_from(R, t))  # s (R v + t)
    scale_first = sim3_from(R, t, s)  # R (s v) + t, eq. 2.10
    page.matrix("s (R v + t) = [[s R, s t], [0, 1]]", scale_last, 4)
    page.matrix("R (s v) + t = [[s R, t], [0, 1]]", scale_first, 4)
    page.check("diag(s, s, s, 1) T == sim3_from(R, s t, s)", np.abs(scale_last - sim3_from(R, s * t, s)).max(), 1e-15)
    v = np.random.default_rng(246).normal(size=(50, 3))
    page.check(
        "50 points: s (R v + t) by hand", np.abs(transform_points(scale_last, v) - s * (v @ R.T + t)).max(), 1e-14
    )
    page.check(
        "50 points: R (s v) + t by hand", np.abs(transform_points(scale_first, v) - ((s * v) @ R.T + t)).max(), 1e-14
    )
    page.say(f"they differ by (s - 1) t = {np.round((s - 1) * t, 6)}")

    floor = posed(floor_mesh(size=5.0, squares=10, z=0.0), transform_from(np.eye(3), [1.5, 0.5, 0.0]))
    images = render_colors(
        [
            floor,
            _cube((235, 235, 235)),
            posed(_cube((60, 120, 220)), scale_first),
            posed(_cube((220, 110, 40)), scale_last),
        ],
        small_camera(fov_x_deg=45.0),
        [VIEW],
    )
    fig = new_figure(5.5, 4.2)
    show_images(
        fig,
        images,
        [
            "white: start; blue: R (s v) + t (Sim(3)); orange: s (R v + t)\n"
            "(s = 1.7, R = 30 deg about z, t = 1.4 m along x)"
        ],
        cols=1,
    )
    page.figure(fig, FIGURES[0])
    return page.done()
