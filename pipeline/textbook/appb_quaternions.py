"""Book appendix B.2, quaternions and 3D rotation (Theorems B.1, B.2).

Split v = v_par + v_perp as pure quaternions. With q = [cos theta, sin theta n], v'_perp = q v_perp
(Theorem B.1: for v_perp orthogonal to n, the product n v_perp = [0, n x v_perp]). Writing
q = p p with p = [cos(theta/2), sin(theta/2) n] and the two lemmas of Theorem B.2 - for
q = [alpha, beta n], q v_par = v_par q and q v_perp = v_perp q* - gives v' = p v_par p* + p v_perp p* =
p v p*: the half angle acts twice on v_perp and cancels on v_par. Back from a unit q = [a, b]:
theta / 2 = arccos(a), n = b / sin(arccos(a)).
camloop: ``quaternions.quaternion_multiply``, ``quaternion_rotate``, ``axis_angle_from_quaternion``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.geometry.quaternions import (
    axis_angle_from_quaternion,
    quaternion_conjugate,
    quaternion_from_axis_angle,
    quaternion_multiply,
    quaternion_rotate,
)
from pipeline.textbook.common import Echo, Page, SectionResult, new_figure

SECTION = "B.2"
TITLE = "Quaternions and 3D rotation"
EQUATIONS = ("Theorem B.1", "Theorem B.2")
FIGURES = ("B_2_half_angle.png",)


def pure(v: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], v])


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    mul = quaternion_multiply
    rng = np.random.default_rng(22)
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    v = rng.normal(size=3)
    v_par = (n @ v) * n
    v_perp = v - v_par
    theta = 1.1
    q = np.concatenate([[np.cos(theta)], np.sin(theta) * n])
    turned = np.cos(theta) * v_perp + np.sin(theta) * np.cross(n, v_perp)
    page.check(
        "Theorem B.1: q v_perp == [0, cos theta v_perp + sin theta n x v_perp]",
        np.abs(mul(q, pure(v_perp)) - pure(turned)).max(),
        1e-15,
    )
    alpha, beta = rng.normal(size=2)
    g = np.concatenate([[alpha], beta * n])
    page.check("Theorem B.2: q v_par == v_par q", np.abs(mul(g, pure(v_par)) - mul(pure(v_par), g)).max(), 1e-15)
    page.check(
        "Theorem B.2: q v_perp == v_perp q*",
        np.abs(mul(g, pure(v_perp)) - mul(pure(v_perp), quaternion_conjugate(g))).max(),
        1e-15,
    )
    p = quaternion_from_axis_angle(n, theta)
    page.check("q = p p (the half angle twice)", np.abs(mul(p, p) - q).max(), 1e-15)
    page.check(
        "p v p* == v_par + q v_perp", np.abs(quaternion_rotate(p, v) - (v_par + mul(q, pure(v_perp))[1:])).max(), 1e-15
    )
    axis, angle = axis_angle_from_quaternion(p)
    by_hand_angle = 2 * np.arccos(p[0])
    by_hand_axis = p[1:] / np.sin(np.arccos(p[0]))
    page.check(
        "theta / 2 = arccos(a), n = b / sin(arccos a) vs axis_angle_from_quaternion",
        max(abs(by_hand_angle - angle), np.abs(by_hand_axis - axis).max()),
        1e-15,
    )
    page.check(
        "... vs scipy as_rotvec",
        np.abs(by_hand_angle * by_hand_axis - Rotation.from_quat(p[[1, 2, 3, 0]]).as_rotvec()).max(),
        1e-15,
    )

    thetas = np.linspace(0, 2 * np.pi, 73)
    ps = quaternion_from_axis_angle(np.tile(n, (73, 1)), thetas)
    one_side = np.array([mul(pp, pure(v_perp)) for pp in ps])
    sandwich = np.array([mul(mul(pp, pure(v_perp)), quaternion_conjugate(pp)) for pp in ps])

    def angle_of(x: np.ndarray) -> np.ndarray:
        """Angle (deg) of the vector parts from v_perp, about n."""
        return np.degrees(np.unwrap(np.arctan2(x[:, 1:] @ np.cross(n, v_perp), x[:, 1:] @ v_perp)))

    fig = new_figure(6.0, 3.8)
    ax = fig.subplots()
    ax.plot(np.degrees(thetas), angle_of(one_side), label="p v_perp: turned by theta / 2")
    ax.plot(np.degrees(thetas), angle_of(sandwich), label="p v_perp p*: turned by theta")
    par = np.array([mul(mul(pp, pure(v_par)), quaternion_conjugate(pp))[1:] for pp in ps])
    page.check("p v_par p* == v_par for every theta", np.abs(par - v_par).max(), 1e-15)
    ax.plot(np.degrees(thetas), np.zeros_like(thetas), ":", label="p v_par p*: unchanged")
    ax.set(xlabel="theta (deg)", ylabel="angle about n (deg)", title="why q = [cos(theta/2), sin(theta/2) n]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    page.figure(fig, FIGURES[0])
    return page.done()
