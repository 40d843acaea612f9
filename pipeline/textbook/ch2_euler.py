"""Book 2.2.3, Euler angles, and gimbal lock (the book's subsection is only a heading, errata G1).

Euler angles split a rotation into three turns about coordinate axes. Order matters. The book's
R = R_z(gamma) R_y(beta) R_x(alpha) turns about the *fixed* axes x, then y, then z: camloop's (and
scipy's) lowercase ``"xyz"``; uppercase ``"XYZ"`` is the moving-axes product R_x R_y R_z, another
rotation (docs/textbook/differences.md 1).

Gimbal lock: at beta = +-90 deg the first and third axes line up and one degree of freedom is lost;
for ``"xyz"`` the rotation then depends on gamma - alpha only. The map angles -> rotation has
angular-velocity Jacobian J = [R_z R_y e_x, R_z e_y, e_z], whose smallest singular value is
sqrt(1 - |sin beta|): it reaches 0 at the lock, so a small turn there needs huge angle changes. This
is why camloop interpolates quaternions, never Euler angles.
camloop: ``euler.matrix_from_euler``, ``euler_from_matrix`` (warns ``GimbalLockWarning`` and sets the
third angle to 0, scipy's choice), ``quaternion_from_euler``.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.geometry.euler import GimbalLockWarning, euler_from_matrix, matrix_from_euler
from pipeline.geometry.rotations import Rx, Ry, Rz, rotvec_from_matrix
from pipeline.geometry.transforms import transform_from
from pipeline.textbook.common import (
    TOY_VIEW,
    Echo,
    Page,
    SectionResult,
    mosaic,
    new_figure,
    posed,
    render_colors,
    show_images,
    small_camera,
    toy_mesh,
)

SECTION = "2.2.3"
TITLE = "Euler angles and gimbal lock"
EQUATIONS = ()
FIGURES = ("2_2_3_euler_order.png", "2_2_3_gimbal_lock.png")

GRID_DEG = (0.0, 20.0, 40.0, 60.0, 80.0)


def smallest_singular_value(beta: float, h: float = 1e-6) -> float:
    """Smallest singular value of d(rotation)/d(alpha, beta, gamma) at (0.3, beta, 0.5) rad, "xyz".

    By central differences of camloop's ``matrix_from_euler``: column i is
    vee(R^T dR/d angle_i) (the body angular velocity per unit angle rate).
    """
    angles = np.array([0.3, beta, 0.5])
    R0 = matrix_from_euler(angles, "xyz")
    J = np.empty((3, 3))
    for i in range(3):
        step = np.zeros(3)
        step[i] = h
        J[:, i] = (
            rotvec_from_matrix(R0.T @ matrix_from_euler(angles + step, "xyz"))
            - rotvec_from_matrix(R0.T @ matrix_from_euler(angles - step, "xyz"))
        ) / (2 * h)
    return float(np.linalg.svd(J, compute_uv=False)[-1])


def _renders(rotations: list[np.ndarray], width: int, height: int) -> list[np.ndarray]:
    intr = small_camera(width, height)
    toy = toy_mesh()
    return [render_colors([posed(toy, transform_from(R, np.zeros(3)))], intr, [TOY_VIEW])[0] for R in rotations]


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    a, b, g = np.radians([30.0, 45.0, 60.0])
    book = Rz(g) @ Ry(b) @ Rx(a)
    lower = matrix_from_euler([a, b, g], "xyz")
    upper = matrix_from_euler([a, b, g], "XYZ")
    page.matrix("the book's Rz(60) Ry(45) Rx(30)", book, 6)
    page.check("matrix_from_euler(..., 'xyz') == Rz Ry Rx", np.abs(lower - book).max(), 1e-15)
    page.check(
        "'xyz' vs scipy from_euler('xyz')",
        np.abs(lower - Rotation.from_euler("xyz", [a, b, g]).as_matrix()).max(),
        1e-15,
    )
    page.check("'XYZ' == Rx Ry Rz", np.abs(upper - Rx(a) @ Ry(b) @ Rz(g)).max(), 1e-15)
    page.check("'XYZ' is another rotation: max |'XYZ' - book|", np.abs(upper - book).max(), 0.5, at_least=True)
    angle = np.degrees(np.linalg.norm(rotvec_from_matrix(book.T @ upper)))
    page.say(f"'xyz' and 'XYZ' of (30, 45, 60) deg differ by a {angle:.2f} deg rotation")

    page.say("gimbal lock at beta = 90 deg:")
    R1 = matrix_from_euler([10.0, 90.0, 30.0], "xyz", degrees=True)
    R2 = matrix_from_euler([30.0, 90.0, 50.0], "xyz", degrees=True)
    page.check("(10, 90, 30) and (30, 90, 50) deg are one rotation (gamma - alpha = 20)", np.abs(R1 - R2).max(), 1e-15)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        back = euler_from_matrix(R1, "xyz", degrees=True)
    warned = any(issubclass(w.category, GimbalLockWarning) for w in caught)
    page.say(f"euler_from_matrix gives {np.round(back, 6)} deg, GimbalLockWarning: {warned}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scipy_back = Rotation.from_matrix(R1).as_euler("xyz", degrees=True)
    page.check("euler_from_matrix at the lock vs scipy as_euler", np.abs(back - scipy_back).max(), 1e-9)
    page.check("GimbalLockWarning issued (1 = yes)", float(warned), 1.0, at_least=True)
    betas = np.radians([0.0, 45.0, 80.0, 89.0, 90.0])
    sigma = np.array([smallest_singular_value(beta) for beta in betas])
    closed = np.sqrt(1.0 - np.abs(np.sin(betas)))
    page.say(
        "smallest singular value of d rotation / d angles: "
        + ", ".join(f"{s:.4g} at {np.degrees(bb):g} deg" for s, bb in zip(sigma, betas))
    )
    page.check("singular value by differences vs sqrt(1 - |sin beta|)", np.abs(sigma - closed).max(), 1e-6)

    images = _renders([book, upper], 240, 180)
    fig = new_figure(6.0, 2.6)
    show_images(fig, images, ["'xyz' = Rz Ry Rx (the book)", "'XYZ' = Rx Ry Rz"], cols=2)
    page.figure(fig, FIGURES[0])

    grid = [matrix_from_euler([al, 90.0, ga], "xyz", degrees=True) for al in GRID_DEG for ga in GRID_DEG]
    cells = _renders(grid, 160, 120)
    fig = new_figure(9.0, 4.6)
    left, right = fig.subfigures(1, 2, width_ratios=(1.4, 1.0))
    ax = left.subplots()
    ax.imshow(mosaic(cells, cols=len(GRID_DEG)))
    step_x, step_y = 160 + 2, 120 + 2
    ax.set_xticks([step_x * (k + 0.5) for k in range(len(GRID_DEG))], [f"g {g:g}" for g in GRID_DEG], fontsize=8)
    ax.set_yticks([step_y * (k + 0.5) for k in range(len(GRID_DEG))], [f"a {a:g}" for a in GRID_DEG], fontsize=8)
    ax.set_title("beta = 90 deg: each diagonal (same g - a) repeats one image", fontsize=9)
    ax = right.subplots()
    bs = np.linspace(0, 90, 181)
    ax.plot(bs, np.sqrt(1 - np.abs(np.sin(np.radians(bs)))), label="sqrt(1 - |sin beta|)")
    ax.plot(np.degrees(betas), sigma, "o", label="by differences")
    ax.set(xlabel="beta (deg)", ylabel="smallest singular value", title="the lost degree of freedom")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    page.figure(fig, FIGURES[1])
    return page.done()
