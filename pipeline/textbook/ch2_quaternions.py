"""Book 2.2.4, quaternions (eq. 2.1, 2.2, Definition 2.1, Theorem 2.3).

Diagonalising a rotation matrix needs complex eigenvalues (1, e^(+-i gamma) for R_z). Quaternions
q = w + xi + yj + zk (2.1), with i^2 = j^2 = k^2 = ijk = -1, store a rotation in four numbers. The
product, in components, as a 4x4 matrix (left and right multiplication differ) and in scalar-vector
form [s, v][t, u] = [st - v.u, su + tv + v x u] (2.2, the Grassmann product); the conjugate
q* = [s, -v], the inverse q^-1 = q* / |q|^2, and the rotation v' = q v q* = q v q^-1 with
q = [cos(theta/2), sin(theta/2) n] (Theorem 2.3).
camloop: ``quaternions.quaternion_multiply``, ``quaternion_left_matrix`` / ``quaternion_right_matrix``,
``quaternion_conjugate``, ``quaternion_inverse``, ``quaternion_rotate``, ``quaternion_from_axis_angle``;
``rotations.matrix_from_quaternion``. Quaternions are (w, x, y, z), scalar first (docs/CONVENTIONS.md).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.geometry.quaternions import (
    quaternion_conjugate,
    quaternion_from_axis_angle,
    quaternion_inverse,
    quaternion_left_matrix,
    quaternion_multiply,
    quaternion_right_matrix,
    quaternion_rotate,
)
from pipeline.geometry.rotations import Rz, matrix_from_quaternion, matrix_from_rotvec
from pipeline.geometry.transforms import transform_from
from pipeline.textbook.common import (
    TOY_VIEW,
    Echo,
    Page,
    SectionResult,
    new_figure,
    posed,
    render_colors,
    small_camera,
    toy_mesh,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

SECTION = "2.2.4"
TITLE = "Quaternions"
EQUATIONS = ("2.1", "2.2", "Definition 2.1", "Theorem 2.3")
FIGURES = ("2_2_4_quaternion_order.png",)


def _scipy(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(q[..., [1, 2, 3, 0]])  # scipy is scalar last


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    gamma = 0.7
    eig = np.linalg.eigvals(Rz(gamma))
    expected = np.array([1.0, np.exp(1j * gamma), np.exp(-1j * gamma)])
    page.say(f"eigenvalues of Rz(0.7): {np.round(np.sort_complex(eig), 6)}")
    page.check(
        "eigenvalues of Rz(gamma) are 1, e^(+-i gamma)",
        np.abs(np.sort_complex(eig) - np.sort_complex(expected)).max(),
        1e-15,
    )

    one, i, j, k = np.eye(4)
    mul = quaternion_multiply
    rules = {
        "i^2": (mul(i, i), -one),
        "j^2": (mul(j, j), -one),
        "k^2": (mul(k, k), -one),
        "ijk": (mul(mul(i, j), k), -one),
        "ij": (mul(i, j), k),
        "ji": (mul(j, i), -k),
        "jk": (mul(j, k), i),
        "ki": (mul(k, i), j),
    }
    page.check(
        "the Hamilton rules i^2 = j^2 = k^2 = ijk = -1, ij = k = -ji, jk = i, ki = j",
        max(np.abs(got - want).max() for got, want in rules.values()),
        0.0,
    )

    rng = np.random.default_rng(224)
    q1, q2 = rng.normal(size=4), rng.normal(size=4)
    page.matrix("L(q1): q1 q2 = L(q1) q2", quaternion_left_matrix(q1), 4)
    page.matrix("R(q1): q2 q1 = R(q1) q2", quaternion_right_matrix(q1), 4)
    page.check("q1 q2 == L(q1) q2", np.abs(quaternion_left_matrix(q1) @ q2 - mul(q1, q2)).max(), 1e-15)
    page.check("q2 q1 == R(q1) q2", np.abs(quaternion_right_matrix(q1) @ q2 - mul(q2, q1)).max(), 1e-15)
    s, v, t, u = q1[0], q1[1:], q2[0], q2[1:]
    grassmann = np.concatenate([[s * t - v @ u], s * u + t * v + np.cross(v, u)])  # eq. 2.2
    page.check("eq. 2.2 (Grassmann) by hand vs quaternion_multiply", np.abs(grassmann - mul(q1, q2)).max(), 1e-15)
    page.say(f"q1 q2 - q2 q1 = {np.round(mul(q1, q2) - mul(q2, q1), 6)} (= [0, 2 v x u]: not commutative)")
    u1, u2 = q1 / np.linalg.norm(q1), q2 / np.linalg.norm(q2)
    theirs = (_scipy(u1) * _scipy(u2)).as_quat(canonical=False)[[3, 0, 1, 2]]
    page.check("unit q1 q2 vs scipy Rotation product", np.abs(mul(u1, u2) - theirs).max(), 1e-15)
    page.check("q q^-1 = 1 with q^-1 = q* / |q|^2", np.abs(mul(q1, quaternion_inverse(q1)) - one).max(), 1e-15)
    page.check("q* q = |q|^2", np.abs(mul(quaternion_conjugate(q1), q1) - (q1 @ q1) * one).max(), 1e-14)

    n = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    theta = 2.0
    q = quaternion_from_axis_angle(n, theta)
    vec = rng.normal(size=3)
    sandwich = mul(mul(q, np.concatenate([[0.0], vec])), quaternion_conjugate(q))
    page.check("Theorem 2.3: q v q* has real part 0", abs(sandwich[0]), 1e-15)
    page.check(
        "Theorem 2.3: q v q* vs matrix_from_rotvec(theta n) v",
        np.abs(sandwich[1:] - matrix_from_rotvec(theta * n) @ vec).max(),
        1e-15,
    )
    page.check(
        "quaternion_rotate(q, v) vs the explicit sandwich",
        np.abs(quaternion_rotate(q, vec) - sandwich[1:]).max(),
        1e-15,
    )
    big = 3.0 * q
    inv_sandwich = mul(mul(big, np.concatenate([[0.0], vec])), quaternion_inverse(big))[1:]
    page.check(
        "non-unit q: q v q^-1 is still the rotation", np.abs(inv_sandwich - quaternion_rotate(q, vec)).max(), 1e-14
    )
    page.check(
        "non-unit q: q v q* = |q|^2 R v (quaternion_rotate(unit=False))",
        np.abs(quaternion_rotate(big, vec, unit=False) - 9.0 * quaternion_rotate(q, vec)).max(),
        1e-13,
    )

    page.figure(order_figure(), FIGURES[0])
    return page.done()


def order_figure() -> Figure:
    """The toy turned by qa qb and by qb qa (90 deg about z, 90 deg about x), with L(qa) and both products."""
    mul = quaternion_multiply
    qa = quaternion_from_axis_angle([0, 0, 1], np.pi / 2)  # 90 deg about z
    qb = quaternion_from_axis_angle([1, 0, 0], np.pi / 2)  # 90 deg about x
    toy = toy_mesh()
    intr = small_camera(240, 180)
    images = [
        render_colors([posed(toy, transform_from(matrix_from_quaternion(qq), np.zeros(3)))], intr, [TOY_VIEW])[0]
        for qq in (np.array([1.0, 0, 0, 0]), mul(qa, qb), mul(qb, qa))
    ]
    fig = new_figure(9.0, 2.8)
    axes = fig.subplots(1, 4, width_ratios=(1, 1, 1, 1.1))
    titles = ("the toy", "qa qb: x first, then z", "qb qa: z first, then x")
    for ax, image, title in zip(axes, images, titles):
        ax.imshow(image)
        ax.set_title(title, fontsize=9)
        ax.set_axis_off()
    axes[3].set_axis_off()
    text = (
        "qa: 90 deg about z\nqb: 90 deg about x\nL(qa) =\n"
        + np.array2string(quaternion_left_matrix(qa), precision=2, suppress_small=True)
        + "\nqa qb = "
        + np.array2string(mul(qa, qb), precision=2, suppress_small=True)
        + "\nqb qa = "
        + np.array2string(mul(qb, qa), precision=2, suppress_small=True)
    )
    axes[3].text(-0.05, 0.5, text, fontsize=7.5, family="monospace", va="center")
    return fig
