"""Book 1.2, vectors and coordinates (Definition 1.1, homogeneous coordinates).

The same tuple can be a point or a vector. Appending w tells them apart: w = 0 is a direction,
w != 0 the point x / w. A rigid motion moves points but only turns directions; scaling a
homogeneous pixel z (u, v, 1) = (zu, zv, z) leaves the pixel where it was (used again in eq. 3.4).
camloop: ``transforms.homogeneous`` / ``dehomogenize``, ``transform_points`` (w = 1) and
``transform_directions`` (w = 0).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.geometry.rotations import matrix_from_rotvec
from pipeline.geometry.transforms import (
    dehomogenize,
    homogeneous,
    transform_directions,
    transform_from,
    transform_points,
)
from pipeline.textbook.common import Echo, Page, SectionResult, new_figure

SECTION = "1.2"
TITLE = "Vectors and coordinates"
EQUATIONS = ("Definition 1.1",)
FIGURES = ("1_2_points_vs_directions.png",)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    x = np.array([2.0, -2.0])
    page.say(f"the tuple {x}: as a point (2, -2, 1), as a vector (2, -2, 0)")
    # A rigid motion of the plane, embedded in 3D (rotation about z by 40 deg, then a shift).
    T = transform_from(matrix_from_rotvec([0.0, 0.0, np.radians(40.0)]), [1.0, 2.5, 0.0])
    p3 = np.array([[2.0, -2.0, 0.0]])
    moved_point = transform_points(T, p3)[0]
    moved_dir = transform_directions(T, p3)[0]
    by_hand_point = (T @ np.array([2.0, -2.0, 0.0, 1.0]))[:3]
    by_hand_dir = (T @ np.array([2.0, -2.0, 0.0, 0.0]))[:3]
    page.say(f"T (x, 1) = {np.round(moved_point, 6)}  (the point moves: rotated and shifted)")
    page.say(f"T (x, 0) = {np.round(moved_dir, 6)}  (the direction only turns)")
    page.check("transform_points == T @ (x, 1)", np.abs(moved_point - by_hand_point).max(), 1e-15)
    page.check("transform_directions == T @ (x, 0)", np.abs(moved_dir - by_hand_dir).max(), 1e-15)
    page.check("a direction keeps its length", abs(np.linalg.norm(moved_dir) - np.linalg.norm(p3)), 1e-15)

    xh = homogeneous(p3)
    page.say(
        f"homogeneous(x) = {xh[0]}; dehomogenize(k x_h) for k = 3, -0.5: "
        f"{dehomogenize(3.0 * xh)[0]}, {dehomogenize(-0.5 * xh)[0]}"
    )
    err = max(np.abs(dehomogenize(k * xh) - p3).max() for k in (3.0, -0.5, 1e-3, 250.0))
    page.check("dehomogenize(k x_h) == x for k != 0 (Definition 1.1)", err, 1e-15)
    uv = np.array([[412.0, 87.0]])
    z = 2.7
    page.say(f"z (u, v, 1) with z = {z}: {z * homogeneous(uv)[0]} -> pixel {dehomogenize(z * homogeneous(uv))[0]}")

    fig = new_figure(6.0, 4.5)
    ax = fig.add_subplot()
    o = np.zeros(2)
    ax.annotate("", xy=x, xytext=o, arrowprops={"arrowstyle": "->", "color": "tab:blue", "lw": 2})
    ax.plot(*x, "o", color="tab:red", ms=8)
    ax.annotate("", xy=moved_dir[:2], xytext=o, arrowprops={"arrowstyle": "->", "color": "tab:cyan", "lw": 2})
    ax.plot(*moved_point[:2], "o", color="tab:orange", ms=8)
    ax.annotate(
        "",
        xy=moved_point[:2],
        xytext=x,
        arrowprops={"arrowstyle": "->", "color": "0.6", "ls": "--", "connectionstyle": "arc3,rad=0.3"},
    )
    ax.text(*(x + [0.1, -0.3]), "point (2, -2, 1)", color="tab:red")
    ax.text(*(moved_point[:2] + [0.1, 0.1]), "T (2, -2, 1)", color="tab:orange")
    ax.text(0.2, -1.4, "direction (2, -2, 0)", color="tab:blue")
    ax.text(*(moved_dir[:2] * 0.55 + [0.15, 0.0]), "T (2, -2, 0)", color="tab:cyan")
    ax.set(aspect="equal", xlim=(-0.5, 5.0), ylim=(-2.8, 2.6), title="one rigid motion: points move, directions turn")
    ax.grid(alpha=0.3)
    page.figure(fig, FIGURES[0])
    return page.done()
