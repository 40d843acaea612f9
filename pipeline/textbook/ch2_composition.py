"""Book 2.2.5.2, composing rotations.

First R1 = e^(theta1 n1^), then R2: v' = R2 R1 v (the book prints v and v' swapped, errata E8), and
with quaternions [0, v'] = q2 q1 [0, v] q1* q2*. Rotations about one axis commute; about different
axes they do not. Composition is multiplication because products of rotations are rotations and
sums are not (closure); det -1 is excluded for the same reason.
camloop: ``transforms.compose`` (4x4), matrix products, ``quaternions.quaternion_multiply``
("q1 q2 rotates by q2 first").
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.geometry.quaternions import quaternion_from_axis_angle, quaternion_multiply, quaternion_rotate
from pipeline.geometry.rotations import Rx, Rz, matrix_from_axis_angle
from pipeline.geometry.transforms import compose, transform_from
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

SECTION = "2.2.5.2"
TITLE = "Composing rotations"
EQUATIONS = ()
FIGURES = ("2_2_5_2_composition.png",)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    v = np.array([1.0, 2.0, 3.0])
    R1, R2 = Rx(0.3), Rz(0.9)
    q1 = quaternion_from_axis_angle([1, 0, 0], 0.3)
    q2 = quaternion_from_axis_angle([0, 0, 1], 0.9)
    v_prime = R2 @ R1 @ v
    page.say(f"v = {v}, R1 = 0.3 rad about x, R2 = 0.9 rad about z: v' = R2 R1 v = {np.round(v_prime, 6)}")
    page.check(
        "S^3: q2 q1 v q1* q2* == R2 R1 v",
        np.abs(quaternion_rotate(quaternion_multiply(q2, q1), v) - v_prime).max(),
        1e-15,
    )
    page.check(
        "compose(T2, T1) == T2 @ T1",
        np.abs(compose(transform_from(R2, np.zeros(3)), transform_from(R1, np.zeros(3)))[:3, :3] - R2 @ R1).max(),
        0.0,
    )
    page.check("different axes: R1 R2 != R2 R1 (max difference)", np.abs(R1 @ R2 - R2 @ R1).max(), 0.1, at_least=True)
    n = np.array([1.0, 1.0, 0.5])
    Ra, Rb = matrix_from_axis_angle(n, 0.4), matrix_from_axis_angle(n, 1.1)
    page.check(
        "same axis: R(a) R(b) == R(b) R(a) == R(a + b)",
        max(np.abs(Ra @ Rb - Rb @ Ra).max(), np.abs(Ra @ Rb - matrix_from_axis_angle(n, 1.5)).max()),
        1e-15,
    )
    c, s = np.cos(0.5), np.sin(0.5)
    A = np.array([[c, -s], [s, c]])
    total = A + A
    page.say(
        f"closure: R(0.5) + R(0.5) has det {np.linalg.det(total):.4f} and columns of length "
        f"{np.linalg.norm(total[:, 0]):.4f}: not a rotation; R(0.5) R(0.5) has det {np.linalg.det(A @ A):.4f}"
    )
    page.check(
        "R(0.5) R(0.5) == R(1.0) (2D)",
        np.abs(A @ A - np.array([[np.cos(1), -np.sin(1)], [np.sin(1), np.cos(1)]])).max(),
        1e-15,
    )
    M = np.diag([1.0, 1.0, -1.0])
    page.say(f"det -1 is not closed: det(M M) = {np.linalg.det(M @ M):g} for the mirror M (det {np.linalg.det(M):g})")

    toy = toy_mesh()
    intr = small_camera(240, 180)
    Ra90, Rb90 = Rz(np.pi / 2), Rx(np.pi / 2)
    images = [
        render_colors([posed(toy, transform_from(R, np.zeros(3)))], intr, [TOY_VIEW])[0]
        for R in (np.eye(3), Rb90 @ Ra90, Ra90 @ Rb90)
    ]
    fig = new_figure(8.0, 2.5)
    show_images(fig, images, ["the toy", "R_x R_z: z first, then x", "R_z R_x: x first, then z"], cols=3)
    page.figure(fig, FIGURES[0])
    return page.done()
