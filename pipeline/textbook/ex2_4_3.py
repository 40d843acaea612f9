"""Exercise 2.4 #3: q v q* = [0, cos theta v + (1 - cos theta)(n . v) n + sin theta (n x v)].

With q = [c, s n], c = cos(theta/2), s = sin(theta/2), and v = [0, v], eq. 2.2 twice:
q v = [-s n.v, c v + s n x v]; (q v) q* = [0, c^2 v + 2 c s (n x v) + s^2 ((n.v) n - n x (n x v))]
(the real part cancels: -c s n.v + c s n.v + s^2 n.(n x v) = 0). With the triple product
a x (b x c) = (a.c) b - (a.b) c, n x (n x v) = (n.v) n - v, so the vector part is
(c^2 - s^2) v + 2 s^2 (n.v) n + 2 c s (n x v) = cos theta v + (1 - cos theta)(n.v) n + sin theta n x v.
camloop: ``quaternions.quaternion_rotate`` (the expanded sandwich), ``quaternion_multiply``,
``rotations.matrix_from_rotvec``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.geometry.quaternions import (
    quaternion_conjugate,
    quaternion_from_axis_angle,
    quaternion_multiply,
    quaternion_rotate,
)
from pipeline.geometry.rotations import matrix_from_rotvec
from pipeline.textbook.common import Echo, Page, SectionResult, new_figure

SECTION = "2.4.3"
TITLE = "Exercise 2.4 #3: q v q* in closed form"
EQUATIONS = ("2.2",)
FIGURES = ("2_4_3_sandwich.png",)
N = 10_000


def closed_form(n: np.ndarray, theta: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N, 3): cos theta v + (1 - cos theta)(n . v) n + sin theta (n x v) (the exercise's right side)."""
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    return c * v + (1 - c) * np.sum(n * v, axis=1, keepdims=True) * n + s * np.cross(n, v)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    page.say("q v = [-s n.v, c v + s n x v];  q v q* = [0, (c^2 - s^2) v + 2 s^2 (n.v) n + 2 c s n x v]")
    rng = np.random.default_rng(243)
    n = rng.normal(size=(N, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    theta = rng.uniform(-np.pi, np.pi, N)
    v = rng.normal(size=(N, 3))
    q = quaternion_from_axis_angle(n, theta)
    v_pure = np.concatenate([np.zeros((N, 1)), v], axis=1)
    sandwich = quaternion_multiply(quaternion_multiply(q, v_pure), quaternion_conjugate(q))
    right = closed_form(n, theta, v)
    page.check(f"real part of q v q*, worst of {N}", np.abs(sandwich[:, 0]).max(), 1e-14)
    page.check("vector part of q v q* vs the closed form", np.abs(sandwich[:, 1:] - right).max(), 1e-14)
    page.check("quaternion_rotate(q, v) vs the closed form", np.abs(quaternion_rotate(q, v) - right).max(), 1e-14)
    page.check(
        "matrix_from_rotvec(theta n) v vs the closed form",
        np.abs(np.einsum("kij,kj->ki", matrix_from_rotvec(theta[:, None] * n), v) - right).max(),
        1e-14,
    )
    triple = np.cross(n, np.cross(n, v)) - (np.sum(n * v, axis=1, keepdims=True) * n - v)
    page.check("a x (b x c) = (a.c) b - (a.b) c with a = b = n", np.abs(triple).max(), 1e-14)

    n1 = np.array([[0.3, 0.4, 0.866]]) / np.linalg.norm([0.3, 0.4, 0.866])
    v1 = np.array([[1.0, 0.2, 0.3]])
    thetas = np.linspace(0, 2 * np.pi, 73)
    curve = closed_form(np.repeat(n1, 73, 0), thetas, np.repeat(v1, 73, 0))
    dots = quaternion_rotate(quaternion_from_axis_angle(n1, thetas[::6]), v1)
    fig = new_figure(6.5, 3.5)
    ax = fig.subplots()
    for k, colour in enumerate(("tab:red", "tab:green", "tab:blue")):
        ax.plot(np.degrees(thetas), curve[:, k], color=colour, label=f"closed form, {'xyz'[k]}")
        ax.plot(np.degrees(thetas[::6]), dots[:, k], "o", mfc="none", color=colour)
    ax.set(xlabel="theta (deg)", ylabel="component of v'", title="closed form (lines) vs q v q* (circles)")
    ax.legend(fontsize=8, ncols=3)
    ax.grid(alpha=0.3)
    page.figure(fig, FIGURES[0])
    return page.done()
