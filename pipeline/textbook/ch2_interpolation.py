"""Book 2.2.4.1, interpolation: Lerp, Nlerp, Slerp (eq. 2.3-2.6).

Positions interpolate linearly, v_t = (1 - t) v0 + t v1 (2.3). Applied to unit quaternions, Lerp
(2.4) leaves the unit sphere (|q_t| = 1 only at t = 0, 1); Nlerp (2.5) divides by the norm and lands
on the right great circle, but at uneven speed; Slerp (2.6) moves along the arc at constant angular
speed. Nlerp and Slerp agree at t = 1/2. In eq. 2.6, theta is the angle between q0 and q1 on the
4-sphere, cos theta = q0 . q1: half the rotation angle between the two orientations (errata E6).
camloop: ``quaternions.lerp`` / ``nlerp`` / ``slerp`` (``shortest=True`` by default, the book's
formulas with ``shortest=False``: differences.md 2), ``transforms.interpolate_transforms`` (poses).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from pipeline.geometry.quaternions import lerp, nlerp, quaternion_from_axis_angle, slerp
from pipeline.textbook.common import Echo, Page, SectionResult, new_figure

SECTION = "2.2.4.1"
TITLE = "Interpolation: Lerp, Nlerp, Slerp"
EQUATIONS = ("2.3", "2.4", "2.5", "2.6")
FIGURES = ("2_2_4_1_interpolation.png",)


def eq_2_6(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(N, 4): the book's Slerp, sin((1 - t) theta) / sin theta q0 + sin(t theta) / sin theta q1."""
    theta = np.arccos(np.clip(q0 @ q1, -1.0, 1.0))
    t = np.asarray(t, dtype=np.float64)[:, None]
    return (np.sin((1 - t) * theta) * q0 + np.sin(t * theta) * q1) / np.sin(theta)


def rotation_angle(q: np.ndarray) -> np.ndarray:
    """(N,) rotation angle in degrees of unit quaternions q (N, 4) (relative to the identity)."""
    return np.degrees(2.0 * np.arctan2(np.linalg.norm(q[:, 1:], axis=1), np.abs(q[:, 0])))


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    v0, v1 = np.array([0.0, 0.0, 1.0]), np.array([2.0, 1.0, 1.5])
    ts = np.array([0.25, 0.5, 0.75])
    page.say(
        "eq. 2.3, camera positions at t = 1/4, 1/2, 3/4: "
        f"{np.round((1 - ts[:, None]) * v0 + ts[:, None] * v1, 4).tolist()}"
    )
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    q1 = quaternion_from_axis_angle([0.0, 0.0, 1.0], np.radians(150.0))  # a wide turn shows the differences
    t = np.linspace(0.0, 1.0, 21)
    q_lerp = lerp(q0, q1, t, shortest=False)
    q_nlerp = nlerp(q0, q1, t, shortest=False)
    q_slerp = slerp(q0, q1, t, shortest=False)
    norms = np.linalg.norm(q_lerp, axis=1)
    page.say(f"q0 = identity, q1 = 150 deg about z; q0 . q1 = {q0 @ q1:.6f} = cos(75 deg): theta of eq. 2.6 is 75 deg")
    page.say(f"|Lerp| along t: min {norms.min():.6f} at t = {t[norms.argmin()]:g}, 1 only at t = 0 and 1")
    page.check(
        "eq. 2.4 by hand vs lerp(shortest=False)", np.abs((1 - t[:, None]) * q0 + t[:, None] * q1 - q_lerp).max(), 1e-15
    )
    page.check("|Lerp(t)| = 1 only at the ends: |1 - |q_0.5||", abs(1 - norms[10]), 0.1, at_least=True)
    page.check("eq. 2.5 by hand vs nlerp(shortest=False)", np.abs(q_lerp / norms[:, None] - q_nlerp).max(), 1e-15)
    page.check("eq. 2.6 by hand vs slerp", np.abs(eq_2_6(q0, q1, t) - q_slerp).max(), 1e-15)
    spline = Slerp([0.0, 1.0], Rotation.from_quat(np.stack([q0, q1])[:, [1, 2, 3, 0]]))
    theirs = spline(t).as_quat()[:, [3, 0, 1, 2]]
    theirs *= np.sign(np.sum(theirs * q_slerp, axis=1))[:, None]  # same sign (double cover)
    page.check("slerp vs scipy Slerp", np.abs(theirs - q_slerp).max(), 1e-15)
    page.check("Nlerp == Slerp at t = 1/2", np.abs(q_nlerp[10] - q_slerp[10]).max(), 1e-15)
    angle_slerp, angle_nlerp = rotation_angle(q_slerp), rotation_angle(q_nlerp)
    page.check("Slerp: angle grows linearly, max |angle - 150 t| (deg)", np.abs(angle_slerp - 150.0 * t).max(), 1e-12)
    page.say(f"Nlerp's angle at t = 1/4: {angle_nlerp[5]:.3f} deg (Slerp {angle_slerp[5]:.3f}): uneven speed")
    page.check("Nlerp is uneven: max |angle - 150 t| (deg)", np.abs(angle_nlerp - 150.0 * t).max(), 1.0, at_least=True)

    fig = new_figure(9.0, 4.2)
    ax1, ax2 = fig.subplots(1, 2)
    # q0 and q1 span a plane of R^4: draw it with the basis (q0, the unit part of q1 orthogonal to q0).
    e2 = q1 - (q1 @ q0) * q0
    e2 /= np.linalg.norm(e2)

    def plane(q: np.ndarray) -> np.ndarray:
        return np.stack([q @ q0, q @ e2], axis=-1)

    arc = np.linspace(-0.2, 1.2, 200)
    circle = np.stack([np.cos(arc * np.pi), np.sin(arc * np.pi)], 1)
    ax1.plot(*circle.T, color="tab:green", lw=1, alpha=0.5)
    ax1.plot(*plane(np.stack([q0, q1])).T, color="0.6", ls="--", lw=1)
    marks = [5, 10, 15]
    ax1.plot(*plane(q_lerp[marks]).T, "o", mfc="none", color="k", label="Lerp (on the chord)")
    ax1.plot(*plane(q_nlerp[marks]).T, "s", mfc="none", ms=9, color="tab:orange", label="Nlerp (on the arc)")
    ax1.plot(*plane(q_slerp[marks]).T, "o", color="k", ms=4, label="Slerp (on the arc, even)")
    ax1.plot(*plane(q0), "o", color="tab:blue", ms=9)
    ax1.plot(*plane(q1), "o", color="tab:red", ms=9)
    ax1.text(*(plane(q0) + [0.04, -0.1]), "q0")
    ax1.text(*(plane(q1) + [0.04, 0.04]), "q1")
    ax1.set(aspect="equal", xlim=(-0.5, 1.2), ylim=(-0.3, 1.15), title="t = 1/4, 1/2, 3/4 in the plane of q0, q1")
    ax1.legend(fontsize=8, loc="lower left")
    ax2.plot(t, angle_slerp, "o-", ms=3, label="Slerp")
    ax2.plot(t, angle_nlerp, "s-", ms=3, label="Nlerp")
    ax2.set(xlabel="t", ylabel="rotation angle (deg)", title="angle turned vs t (q1 = 150 deg about z)")
    ax2.legend(fontsize=8, loc="upper left")
    twin = ax2.twinx()
    twin.plot(t, norms, ":", color="k")
    twin.set_ylabel("|Lerp(t)| (dotted)")
    ax2.grid(alpha=0.3)
    page.figure(fig, FIGURES[0])
    return page.done()
