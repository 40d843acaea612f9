"""Book 1.5, a linear map in different bases (the table of Figure 1.9).

The reflection about y = x is A = [[0, 1], [1, 0]] in the basis (i, j). In the basis m = (1, 1),
n = (-1, 1), written (m n) = (i j) P, the same map keeps m and flips n: B = diag(1, -1). The two
matrices are similar, B = P^-1 A P. The same change of basis solves exercise 2.4 #2 (image axes)
and is camloop's ``conventions.opengl_from_opencv`` (the camera basis flipped by GL_FLIP).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.geometry.camera import look_at
from pipeline.geometry.conventions import GL_FLIP, opencv_from_opengl, opengl_from_opencv
from pipeline.textbook.common import Echo, Page, SectionResult, new_figure

SECTION = "1.5"
TITLE = "A linear map in different bases"
EQUATIONS = ("Figure 1.9",)
FIGURES = ("1_5_reflection_bases.png",)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    A = np.array([[0.0, 1.0], [1.0, 0.0]])
    P = np.array([[1.0, -1.0], [1.0, 1.0]])
    B = np.linalg.inv(P) @ A @ P
    page.matrix("B = P^-1 A P", B, 6)
    page.check("P^-1 A P == diag(1, -1)", np.abs(B - np.diag([1.0, -1.0])).max(), 1e-15)
    printed = np.linalg.inv(P) @ np.array([[1.0, 1.0], [1.0, 1.0]]) @ P
    page.matrix("with the book's printed middle factor [[1, 1], [1, 1]] (errata E3)", printed, 6)
    X_prime = np.array([0.7, 0.3])  # coordinates in (m, n)
    X = P @ X_prime
    page.say(f"X' = {X_prime} in (m, n) is X = P X' = {X} in (i, j); A X = {A @ X}, P B X' = {P @ B @ X_prime}")
    page.check("A X == P B X' (Figure 1.9's last row)", np.abs(A @ X - P @ B @ X_prime).max(), 1e-15)
    # camloop's own change of basis: OpenCV camera axes -> OpenGL ones, T_gl = T_cv GL_FLIP.
    T = look_at([2.0, -1.0, 1.5], [0.0, 0.0, 0.5])
    page.check(
        "opengl_from_opencv(T) == T @ GL_FLIP (a right multiplication: a new basis)",
        np.abs(opengl_from_opencv(T) - T @ GL_FLIP).max(),
        0.0,
    )
    page.check("opencv_from_opengl undoes it", np.abs(opencv_from_opengl(opengl_from_opencv(T)) - T).max(), 0.0)

    fig = new_figure(8.0, 4.0)
    axes = fig.subplots(1, 2)
    pts = np.array([[0.9, 0.2], [0.5, -0.6], [-0.3, -0.9]])
    for ax, title in zip(axes, ("in (i, j): A = [[0, 1], [1, 0]]", "in (m, n): B = diag(1, -1)")):
        ax.plot([-1.2, 1.2], [-1.2, 1.2], color="0.6", ls="--", lw=1)
        for p, colour in zip(pts, ("tab:red", "tab:green", "tab:purple")):
            q = A @ p
            ax.plot(*p, "o", color=colour)
            ax.plot(*q, "s", mfc="none", color=colour)
            ax.plot(*np.stack([p, q]).T, color=colour, lw=0.8, ls=":")
        ax.set(aspect="equal", xlim=(-1.2, 1.2), ylim=(-1.2, 1.2), title=title)
        ax.grid(alpha=0.3)
    basis_sets = (((1, 0), (0, 1), "i", "j"), ((1, 1), (-1, 1), "m", "n"))
    for ax, (b1, b2, n1, n2) in zip(axes, basis_sets):
        for vec, name in ((b1, n1), (b2, n2)):
            vec = np.array(vec, float) / np.linalg.norm(vec)
            ax.annotate("", xy=vec, xytext=(0, 0), arrowprops={"arrowstyle": "->", "lw": 2})
            ax.text(*(1.1 * vec), name, fontsize=11)
    axes[1].text(-1.1, -1.1, "m kept, n flipped", fontsize=9)
    page.figure(fig, FIGURES[0])
    return page.done()
