"""Book 2.2.1, the rotation matrices about the coordinate axes (Figure 2.4).

R_x(alpha), R_y(beta), R_z(gamma); note the sign pattern of R_y (its sin sits the other way
round, because z x x = y). camloop: ``rotations.Rx``, ``Ry``, ``Rz`` (3x3, batched; shortcuts of
``matrix_from_axis_angle``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.geometry.rotations import Rx, Ry, Rz, matrix_from_axis_angle
from pipeline.geometry.transforms import transform_from
from pipeline.textbook.common import (
    TOY_VIEW,
    Echo,
    Page,
    SectionResult,
    new_figure,
    posed,
    render_colors,
    show_images,
    small_camera,
    toy_mesh,
)

SECTION = "2.2.1"
TITLE = "Rotation matrices"
EQUATIONS = ("Figure 2.4",)
FIGURES = ("2_2_1_axis_rotations.png",)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    a = np.radians(30.0)
    c, s = np.cos(a), np.sin(a)
    book = {
        "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }
    ours = {"x": Rx(a), "y": Ry(a), "z": Rz(a)}
    for axis in "xyz":
        page.matrix(f"R{axis}(30 deg)", ours[axis], 6)
        page.check(
            f"R{axis} vs scipy from_euler('{axis}')",
            np.abs(ours[axis] - Rotation.from_euler(axis, a).as_matrix()).max(),
            1e-15,
        )
        page.check(f"R{axis} vs the book's Figure 2.4", np.abs(ours[axis] - book[axis]).max(), 1e-15)
    page.check(
        "Ry == matrix_from_axis_angle((0, 1, 0), 30 deg)",
        np.abs(Ry(30.0, degrees=True) - matrix_from_axis_angle([0, 1, 0], 30.0, degrees=True)).max(),
        1e-15,
    )
    page.say("Ry's sin sits at [0, 2] = +sin, [2, 0] = -sin (the cyclic order x -> y -> z -> x: z x x = y)")

    intr = small_camera(240, 180)
    toy = toy_mesh()
    poses = [np.eye(3), ours["x"], ours["y"], ours["z"]]
    images = [render_colors([posed(toy, transform_from(R, np.zeros(3)))], intr, [TOY_VIEW])[0] for R in poses]
    fig = new_figure(9.0, 2.4)
    show_images(fig, images, ["the toy", "Rx(30 deg)", "Ry(30 deg)", "Rz(30 deg)"], cols=4)
    page.figure(fig, FIGURES[0])
    return page.done()
