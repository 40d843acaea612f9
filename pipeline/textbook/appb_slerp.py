"""Book appendix B.3, the Slerp formula.

In the plane of q0 and q1 (on the unit 4-sphere), q' = (q1 - q0 cos theta) / sin theta is the unit
vector orthogonal to q0 towards q1 (cos theta = q0 . q1). The arc is q_t = q0 cos(t theta) +
q' sin(t theta), which simplifies to eq. 2.6: sin((1 - t) theta) / sin theta q0 + sin(t theta) / sin theta q1.
camloop: ``quaternions.slerp`` evaluates cos(t Omega) q0 + sin(t Omega) m with m = q0 [0, u], this q'
(its docstring), without dividing by a vanishing sin theta.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.geometry.quaternions import slerp
from pipeline.textbook.common import Echo, Page, SectionResult, new_figure

SECTION = "B.3"
TITLE = "Slerp"
EQUATIONS = ("2.6",)
FIGURES = ("B_3_slerp_geometry.png",)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    q0 = Rotation.random(random_state=31).as_quat()[[3, 0, 1, 2]]
    q1 = Rotation.random(random_state=32).as_quat()[[3, 0, 1, 2]]
    if q0 @ q1 < 0:
        q1 = -q1
    theta = np.arccos(q0 @ q1)
    q_prime = (q1 - q0 * np.cos(theta)) / np.sin(theta)
    page.say(f"cos theta = q0 . q1 = {q0 @ q1:.6f}, theta = {np.degrees(theta):.4f} deg")
    page.check("q' is a unit quaternion", abs(np.linalg.norm(q_prime) - 1), 1e-15)
    page.check("q' is orthogonal to q0", abs(q_prime @ q0), 1e-15)
    t = np.linspace(0, 1, 11)[:, None]
    arc = q0 * np.cos(t * theta) + q_prime * np.sin(t * theta)
    eq26 = (np.sin((1 - t) * theta) * q0 + np.sin(t * theta) * q1) / np.sin(theta)
    page.check("q0 cos(t theta) + q' sin(t theta) == eq. 2.6", np.abs(arc - eq26).max(), 1e-15)
    page.check("== camloop slerp", np.abs(arc - slerp(q0, q1, t[:, 0])).max(), 1e-15)

    fig = new_figure(5.0, 5.0)
    ax = fig.subplots()
    phi = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(phi), np.sin(phi), color="tab:green", lw=1)
    coords = np.stack([arc @ q0, arc @ q_prime], axis=1)
    ax.plot(*coords.T, "o-", color="k", ms=4, label="q_t, t = 0, 0.1, ..., 1")
    for vec, name, colour in ((q0, "q0", "tab:blue"), (q1, "q1", "tab:red"), (q_prime, "q'", "tab:purple")):
        xy = np.array([vec @ q0, vec @ q_prime])
        ax.annotate("", xy=xy, xytext=(0, 0), arrowprops={"arrowstyle": "->", "color": colour, "lw": 2})
        ax.text(*(1.08 * xy), name, color=colour)
    ax.plot([q0 @ q1, q0 @ q1], [0, q1 @ q_prime], ":", color="0.5")
    ax.text(q0 @ q1 * 0.5, -0.08, "cos theta", fontsize=8)
    ax.set(aspect="equal", xlim=(-1.2, 1.3), ylim=(-1.2, 1.3), title="the plane of q0 and q1 (B.3)")
    ax.legend(fontsize=8, loc="lower left")
    page.figure(fig, FIGURES[0])
    return page.done()
