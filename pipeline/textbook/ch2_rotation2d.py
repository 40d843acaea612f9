"""Book 2.2, rotation (2D; Theorem 2.1).

A linear map is fixed by where it sends the basis: its columns are the images of i and j (Theorem
2.1), so turning i and j by theta gives R = [[cos, -sin], [sin, cos]]. Left multiplication moves
points, right multiplication moves the basis. det R = +1 keeps handedness; a mirror, det = -1,
flips it (a left hand becomes a right hand). Rotation about a point c: translate c to the origin,
rotate, translate back, T(c) R T(-c).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.textbook.common import Echo, Page, SectionResult, new_figure

SECTION = "2.2"
TITLE = "Rotation (2D)"
EQUATIONS = ("Theorem 2.1",)
FIGURES = ("2_2_rotation_2d.png",)

# A flat "hand": palm and thumb, whose thumb tells left from right.
_HAND = np.array(
    [
        [0, 0],
        [1.0, 0],
        [1.0, 1.4],
        [0.8, 1.4],
        [0.8, 0.9],
        [0.6, 0.9],
        [0.6, 1.6],
        [0.4, 1.6],
        [0.4, 0.9],
        [0.2, 0.9],
        [0.2, 1.4],
        [0.0, 1.4],
        [0.0, 0.6],
        [-0.45, 0.95],
        [-0.55, 0.8],
        [0.0, 0.3],
    ]
)


def rotation_2d(theta: float) -> np.ndarray:
    """(2, 2): the images of i and j turned by theta, as columns (Theorem 2.1)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def _signed_area(polygon: np.ndarray) -> float:
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    theta = np.radians(30.0)
    R = rotation_2d(theta)
    i, j = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    page.matrix("R(30 deg)", R, 6)
    images = np.stack([np.array([np.cos(theta), np.sin(theta)]), np.array([-np.sin(theta), np.cos(theta)])], axis=1)
    page.check("Theorem 2.1: the columns of R are R i and R j", np.abs(np.stack([R @ i, R @ j], 1) - images).max(), 0.0)
    page.check("det R = +1", abs(np.linalg.det(R) - 1.0), 1e-15)
    mirror = np.diag([1.0, -1.0])
    page.say(f"det of the mirror diag(1, -1) = {np.linalg.det(mirror):g}")
    area, area_rot, area_mirror = (_signed_area(h) for h in (_HAND, _HAND @ R.T, _HAND @ mirror.T))
    page.say(f"signed area of the hand: {area:.4f}; rotated {area_rot:.4f}; mirrored {area_mirror:.4f}")
    page.check("a rotation keeps the orientation (signed area)", abs(area_rot - area), 1e-14)
    page.check("a mirror flips it (signed area changes sign)", abs(area_mirror + area), 1e-14)
    c = np.array([2.0, 1.0])
    Tc = np.array([[1, 0, c[0]], [0, 1, c[1]], [0, 0, 1.0]])
    Rh = np.eye(3)
    Rh[:2, :2] = R
    about_c = Tc @ Rh @ np.linalg.inv(Tc)
    page.matrix("T(c) R T(-c), c = (2, 1)", about_c, 6)
    page.check("rotation about c fixes c", np.abs(about_c @ np.append(c, 1.0) - np.append(c, 1.0)).max(), 1e-15)

    fig = new_figure(8.0, 4.0)
    ax1, ax2 = fig.subplots(1, 2)
    for vec, name, colour in ((i, "i", "tab:red"), (j, "j", "tab:green")):
        ax1.annotate("", xy=vec, xytext=(0, 0), arrowprops={"arrowstyle": "->", "color": colour, "lw": 1, "ls": "--"})
        ax1.annotate("", xy=R @ vec, xytext=(0, 0), arrowprops={"arrowstyle": "->", "color": colour, "lw": 2.5})
        ax1.text(*(1.12 * vec), name, color=colour)
        ax1.text(*(1.12 * (R @ vec)), f"R {name}", color=colour)
    arc = np.linspace(0, theta, 20)
    ax1.plot(0.35 * np.cos(arc), 0.35 * np.sin(arc), color="k", lw=1)
    ax1.text(0.4, 0.08, "30 deg")
    ax1.set(aspect="equal", xlim=(-0.8, 1.4), ylim=(-0.3, 1.3), title="R's columns are the turned basis")
    ax1.grid(alpha=0.3)
    for poly, colour, label in (
        (_HAND, "tab:blue", "hand"),
        (_HAND @ R.T + [2.2, 0], "tab:green", "rotated"),
        (_HAND @ mirror.T + [0, -0.4], "tab:red", "mirrored (det -1)"),
    ):
        ax2.fill(*poly.T, alpha=0.4, color=colour, label=label)
    ax2.set(aspect="equal", title="rotation keeps the thumb's side, a mirror flips it")
    ax2.legend(fontsize=8, loc="lower right")
    page.figure(fig, FIGURES[0])
    return page.done()
