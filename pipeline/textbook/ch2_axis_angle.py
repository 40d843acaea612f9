"""Book 2.2.2, axis-angle (Theorem 2.2, Rodrigues).

A rotation by theta about a unit axis n through the origin: split v into v_par = (n . v) n along
the axis and v_perp = v - v_par; v_perp turns in its plane towards w = n x v, v_par stays. In
matrix form v' = [I + (1 - cos theta) N^2 + sin theta N] v with N = n^ (Theorem 2.2). Three numbers
suffice: the rotation vector omega = theta n, theta = |omega|, n = omega / |omega|. An axis not
through the origin: move a point x2 of it to the origin, rotate, move back, T(x2) R T(-x2).
camloop: ``rotations.matrix_from_rotvec`` (= ``so3_exp``), ``rotvec_from_matrix``,
``quaternions.quaternion_from_axis_angle``; ``transforms.compose`` for the off-origin axis.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.geometry.rotations import hat, matrix_from_rotvec, rotvec_from_matrix
from pipeline.geometry.transforms import compose, transform_from, transform_points
from pipeline.textbook.common import Echo, Page, SectionResult, arrow3d, new_figure

SECTION = "2.2.2"
TITLE = "Axis-angle"
EQUATIONS = ("Theorem 2.2",)
FIGURES = ("2_2_2_rodrigues.png",)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    n = np.array([0.2, 0.3, 1.0])
    n /= np.linalg.norm(n)
    theta = np.radians(110.0)
    N = hat(n)
    R_book = np.eye(3) + (1 - np.cos(theta)) * N @ N + np.sin(theta) * N  # Theorem 2.2
    R = matrix_from_rotvec(theta * n)
    page.matrix("I + (1 - cos theta) N^2 + sin theta N", R_book, 6)
    page.check(
        "Theorem 2.2 vs scipy Rotation.from_rotvec",
        np.abs(R_book - Rotation.from_rotvec(theta * n).as_matrix()).max(),
        1e-15,
    )
    page.check("Theorem 2.2 vs camloop matrix_from_rotvec", np.abs(R_book - R).max(), 1e-15)
    omega = rotvec_from_matrix(R)
    page.say(
        f"omega = theta n = {np.round(theta * n, 6)}; rotvec_from_matrix gives {np.round(omega, 6)}, "
        f"theta = |omega| = {np.degrees(np.linalg.norm(omega)):.6f} deg"
    )
    page.check("rotvec_from_matrix recovers theta n", np.abs(omega - theta * n).max(), 1e-14)

    rng = np.random.default_rng(222)
    rotvecs = rng.normal(size=(1000, 3))
    rotvecs *= (rng.uniform(0, np.pi, 1000) / np.linalg.norm(rotvecs, axis=1))[:, None]
    err = np.abs(matrix_from_rotvec(rotvecs) - Rotation.from_rotvec(rotvecs).as_matrix()).max()
    page.check("1000 random rotation vectors: matrix_from_rotvec vs scipy", err, 1e-15)

    x2 = np.array([0.5, -0.4, 0.2])
    T_axis = compose(transform_from(np.eye(3), x2), transform_from(R, np.zeros(3)), transform_from(np.eye(3), -x2))
    on_axis = x2 + np.linspace(-2, 2, 9)[:, None] * n
    page.check(
        "off-origin axis: T(x2) R T(-x2) fixes every point of the axis",
        np.abs(transform_points(T_axis, on_axis) - on_axis).max(),
        1e-15,
    )

    v = np.array([0.9, -0.2, 0.5])
    v_par = (n @ v) * n
    v_perp = v - v_par
    w = np.cross(n, v)
    fig = new_figure(6.5, 5.5)
    ax = fig.add_subplot(projection="3d")
    arrow3d(ax, [0, 0, 0], 1.3 * n, "k", "n")
    arrow3d(ax, [0, 0, 0], v, "tab:blue", "v")
    arrow3d(ax, [0, 0, 0], R @ v, "tab:red", "v'")
    arrow3d(ax, v_par, v_perp, "tab:cyan", "v_perp", lw=1.5)
    arrow3d(ax, v_par, w, "tab:green", "w = n x v", lw=1.5)
    ax.plot(*np.stack([np.zeros(3), v_par]).T, color="tab:purple", lw=3, label="v_par")
    phis = np.linspace(0, 2 * np.pi, 100)
    circle = v_par + np.cos(phis)[:, None] * v_perp + np.sin(phis)[:, None] * w
    ax.plot(*circle.T, color="0.5", ls=":", label="v'(theta), all theta")
    sweep = np.linspace(0, theta, 40)
    arc = v_par + np.cos(sweep)[:, None] * v_perp + np.sin(sweep)[:, None] * w
    ax.plot(*arc.T, color="tab:red", lw=1.5, label="theta = 110 deg")
    ax.set(xlim=(-1, 1), ylim=(-1, 1), zlim=(0, 1.4), xlabel="x", ylabel="y", zlabel="z")
    ax.view_init(elev=25, azim=-55)
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title("Rodrigues: v_par stays, v_perp turns towards w", fontsize=10)
    page.figure(fig, FIGURES[0])
    return page.done()
