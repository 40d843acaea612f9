"""Book 2.2.4.2, the double cover.

q and -q are one rotation: -q = [cos(pi - theta/2), sin(pi - theta/2) (-n)] turns by 2 pi - theta
about -n, and (-q) v (-q)* = q v q*. So two arcs of the 4-sphere join two orientations: the short
one (q0 . q1 > 0) and the long one. camloop's interpolators take the short arc unless told
``shortest=False`` (the book's formulas as printed); ``canonical_quaternion`` picks w >= 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.geometry.quaternions import (
    axis_angle_from_quaternion,
    canonical_quaternion,
    quaternion_from_axis_angle,
    quaternion_rotate,
    slerp,
)
from pipeline.geometry.rotations import matrix_from_quaternion
from pipeline.textbook.common import Echo, Page, SectionResult, new_figure

SECTION = "2.2.4.2"
TITLE = "Double cover"
EQUATIONS = ()
FIGURES = ("2_2_4_2_double_cover.png",)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    n = np.array([0.0, 0.6, 0.8])
    theta = np.radians(70.0)
    q = quaternion_from_axis_angle(n, theta)
    page.say(f"q = {np.round(q, 6)}, -q = {np.round(-q, 6)}")
    page.check(
        "matrix_from_quaternion(-q) == matrix_from_quaternion(q)",
        np.abs(matrix_from_quaternion(-q) - matrix_from_quaternion(q)).max(),
        0.0,
    )
    alt = quaternion_from_axis_angle(-n, 2 * np.pi - theta)
    page.check("-q == rotation by 2 pi - theta about -n", np.abs(alt - (-q)).max(), 1e-15)
    v = np.array([0.3, -1.0, 2.0])
    page.check("(-q) v (-q)* == q v q*", np.abs(quaternion_rotate(-q, v) - quaternion_rotate(q, v)).max(), 0.0)
    page.say(f"canonical_quaternion(-q) = {np.round(canonical_quaternion(-q), 6)} (w >= 0)")

    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    q1 = quaternion_from_axis_angle([0.0, 0.0, 1.0], np.radians(300.0))  # w < 0: q0 . q1 < 0
    t = np.linspace(0.0, 1.0, 41)
    short = slerp(q0, q1, t, shortest=True)
    long = slerp(q0, q1, t, shortest=False)
    axis_s, ang_s = axis_angle_from_quaternion(short)
    axis_l, ang_l = axis_angle_from_quaternion(long)
    # Signed angle about +z: the short way turns -60 deg, the long way +300 deg.
    signed_s = np.degrees(2 * np.arctan2(short[:, 3], short[:, 0]))
    signed_l = np.degrees(np.unwrap(2 * np.arctan2(long[:, 3], long[:, 0])))
    page.say(
        f"q1 = 300 deg about z, q0 . q1 = {q0 @ q1:.6f} < 0: the short arc turns {signed_s[-1]:.2f} deg, "
        f"the long one {signed_l[-1]:.2f} deg"
    )
    page.check("short arc ends on q1's rotation (as -q1)", np.abs(short[-1] + q1).max(), 1e-15)
    page.check("long arc (the book's eq. 2.6) ends on q1", np.abs(long[-1] - q1).max(), 1e-15)
    page.check("short arc, turned at t = 1/2 (deg) vs 30", abs(abs(signed_s[20]) - 30.0), 1e-12)
    page.check("long arc, turned at t = 1/2 (deg) vs 150", abs(signed_l[20] - 150.0), 1e-12)

    fig = new_figure(8.0, 3.6)
    ax1, ax2 = fig.subplots(1, 2)
    ax1.plot(t, signed_s, label="shortest=True: -q1, -60 deg")
    ax1.plot(t, signed_l, label="shortest=False: q1, +300 deg")
    ax1.set(xlabel="t", ylabel="angle about +z (deg)", title="two arcs to one orientation")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    ring = np.linspace(0, 2 * np.pi, 200)
    ax2.plot(np.cos(ring), np.sin(ring), color="tab:green", lw=1)
    for qq, colour, name in ((q0, "tab:blue", "q0"), (q1, "tab:red", "q1"), (-q1, "tab:red", "-q1")):
        ax2.plot(qq[0], qq[3], "o", color=colour, mfc=colour if name != "-q1" else "none", ms=9)
        ax2.text(qq[0] + 0.06, qq[3] + 0.06, name)
    ax2.plot(short[:, 0], short[:, 3], color="tab:orange", lw=3, label="short arc")
    ax2.plot(long[:, 0], long[:, 3], color="tab:purple", lw=1.5, ls="--", label="long arc")
    ax2.set(aspect="equal", xlabel="w", ylabel="z", title="the (w, z) circle of rotations about z")
    ax2.legend(fontsize=8, loc="lower left")
    page.figure(fig, FIGURES[0])
    return page.done()
