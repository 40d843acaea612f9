"""Book 1.1, inner and cross product.

<a, b> = a^T b = |a| |b| cos(theta); a x b is perpendicular to both (right-hand rule), its length
|a| |b| sin(theta) is the area of the parallelogram a and b span, and it is a matrix product,
a x b = a^ b, with the hat operator (vector -> skew-symmetric matrix) and its inverse vee.
camloop: ``rotations.hat`` / ``rotations.vee`` (batched); the products are numpy's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.geometry.rotations import hat, vee
from pipeline.textbook.common import Echo, Page, SectionResult, arrow3d, new_figure

SECTION = "1.1"
TITLE = "Inner product and cross product"
EQUATIONS = ()
FIGURES = ("1_1_cross_product.png",)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    a, b = np.array([1.2, 0.2, 0.1]), np.array([0.4, 1.0, 0.2])
    page.say(f"a = {a}, b = {b}")
    cos_theta = a @ b / (np.linalg.norm(a) * np.linalg.norm(b))
    theta = np.arccos(cos_theta)
    page.say(f"<a, b> = a^T b = {a @ b:.6f} = |a| |b| cos(theta), theta = {np.degrees(theta):.4f} deg")

    c = np.cross(a, b)
    by_hand = np.array([a[1] * b[2] - a[2] * b[1], -a[0] * b[2] + a[2] * b[0], a[0] * b[1] - a[1] * b[0]])
    page.matrix("a^ = hat(a)", hat(a))
    page.say(f"a x b = a^ b = {hat(a) @ b}")
    page.check("np.cross(a, b) vs hat(a) @ b", np.abs(c - hat(a) @ b).max(), 1e-15)
    page.check("the book's component formula vs np.cross", np.abs(c - by_hand).max(), 1e-15)
    page.check("vee(hat(a)) == a", np.abs(vee(hat(a)) - a).max(), 0.0)
    # Area of the parallelogram from the Gram determinant, |a|^2 |b|^2 - (a.b)^2 (no cross product).
    area = np.sqrt((a @ a) * (b @ b) - (a @ b) ** 2)
    page.say(
        f"|a x b| = {np.linalg.norm(c):.6f}, |a| |b| sin(theta) = "
        f"{np.linalg.norm(a) * np.linalg.norm(b) * np.sin(theta):.6f}, Gram area = {area:.6f}"
    )
    page.check("|a x b| vs the parallelogram's area (Gram determinant)", abs(np.linalg.norm(c) - area), 1e-15)
    page.check("right-hand rule: det[a, b, a x b] > 0", np.linalg.det(np.stack([a, b, c], axis=1)), 0.0, at_least=True)
    page.check("a x b is perpendicular to a and b", max(abs(c @ a), abs(c @ b)), 1e-15)

    fig = new_figure(6.0, 5.0)
    ax = fig.add_subplot(projection="3d")
    corners = np.array([np.zeros(3), a, a + b, b])
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    ax.add_collection3d(Poly3DCollection([corners], alpha=0.3, facecolor="tab:orange"))
    arrow3d(ax, [0, 0, 0], a, "tab:red", "a")
    arrow3d(ax, [0, 0, 0], b, "tab:green", "b")
    arrow3d(ax, [0, 0, 0], c, "tab:blue", "a x b")
    ax.text(*(0.5 * (a + b)), f"area {area:.3f}", fontsize=9)
    ax.set(xlim=(-0.4, 1.6), ylim=(-0.4, 1.4), zlim=(0, 1.3), xlabel="x", ylabel="y", zlabel="z")
    ax.view_init(elev=22, azim=-60)
    ax.set_title(f"|a x b| = {np.linalg.norm(c):.3f} = area of the parallelogram", fontsize=10)
    page.figure(fig, FIGURES[0])
    return page.done()
