"""Book 1.3, change of coordinates (eq. 1.1, 1.2, Definition 1.2).

A point is an origin plus a combination of basis vectors: p = o + x_p x + y_p y + z_p z (1.1) in one
frame, p = e + u_p u + v_p v + w_p w (1.2) in another. Stacking the new basis and origin as columns,
[u v w e; 0 0 0 1] maps the new coordinates to the old ones (Definition 1.2). That matrix is what
camloop calls ``T_a_b`` (p_a = T_a_b p_b, docs/CONVENTIONS.md): here ``T_world_frame``.
camloop: ``transforms.transform_from(R, t)`` with R = [u v w], t = e; ``transform_points``;
``invert_transform`` for the way back.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.geometry.rotations import matrix_from_rotvec
from pipeline.geometry.transforms import invert_transform, transform_from, transform_points
from pipeline.textbook.common import Echo, Page, SectionResult, arrow3d, new_figure

SECTION = "1.3"
TITLE = "Change of coordinates"
EQUATIONS = ("1.1", "1.2", "Definition 1.2")
FIGURES = ("1_3_change_of_frame.png",)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    R = matrix_from_rotvec([0.0, 0.0, np.radians(35.0)]) @ matrix_from_rotvec([np.radians(20.0), 0.0, 0.0])
    u, v, w = R[:, 0], R[:, 1], R[:, 2]
    e = np.array([1.5, 0.8, 0.4])
    p_uvw = np.array([0.8, 0.6, 0.5])
    p_by_hand = e + p_uvw[0] * u + p_uvw[1] * v + p_uvw[2] * w  # eq. 1.2
    T_world_frame = transform_from(R, e)  # Definition 1.2
    p_xyz = transform_points(T_world_frame, p_uvw[None])[0]
    page.matrix("T_world_frame = [u v w e; 0 0 0 1]", T_world_frame)
    page.say(f"p in (u, v, w, e): {p_uvw};  in (x, y, z, o): {np.round(p_xyz, 6)}")
    page.check("eq. 1.2 by hand vs transform_points(T_world_frame, p)", np.abs(p_by_hand - p_xyz).max(), 1e-15)
    translation = np.eye(4)
    translation[:3, 3] = e
    basis = np.eye(4)
    basis[:3, :3] = R
    page.check(
        "translation @ basis matrix == transform_from(R, e)", np.abs(translation @ basis - T_world_frame).max(), 0.0
    )
    back = transform_points(invert_transform(T_world_frame), p_xyz[None])[0]
    page.check(
        "the way back: invert_transform vs np.linalg.solve", np.abs(back - np.linalg.solve(R, p_xyz - e)).max(), 1e-15
    )
    page.say("using homogeneous coordinates, A x + b (x in R^3) becomes T (x, 1) (errata E1: the book swaps the words)")

    fig = new_figure(6.5, 5.5)
    ax = fig.add_subplot(projection="3d")
    for axis, colour, name in zip(np.eye(3), ("tab:red", "tab:green", "tab:blue"), "xyz"):
        arrow3d(ax, [0, 0, 0], axis, colour, name)
    for axis, colour, name in zip((u, v, w), ("tab:red", "tab:green", "tab:blue"), "uvw"):
        arrow3d(ax, e, 0.8 * axis, colour, name, lw=1.5)
    ax.scatter(*p_xyz, color="k", s=30)
    ax.plot(*np.stack([e, p_xyz]).T, color="0.5", ls="--")
    ax.plot(*np.stack([np.zeros(3), p_xyz]).T, color="0.5", ls=":")
    ax.text2D(
        0.02,
        0.9,
        f"p_xyz = ({p_xyz[0]:.3f}, {p_xyz[1]:.3f}, {p_xyz[2]:.3f})\n"
        f"p_uvw = ({p_uvw[0]:.1f}, {p_uvw[1]:.1f}, {p_uvw[2]:.1f})",
        transform=ax.transAxes,
        fontsize=9,
    )
    ax.text(*(p_xyz + [0.0, 0.0, 0.08]), "p")
    ax.text(0, 0, -0.15, "o")
    ax.text(*(e - [0, 0, 0.15]), "e")
    ax.set(xlim=(0, 2.4), ylim=(0, 2.4), zlim=(0, 1.6), xlabel="x", ylabel="y", zlabel="z")
    ax.view_init(elev=25, azim=-70)
    ax.set_title("one point, two frames: p_xyz = T_world_frame p_uvw", fontsize=10)
    page.figure(fig, FIGURES[0])
    return page.done()
