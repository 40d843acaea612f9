"""Book appendix A.1, norms (A.1.1 vector norms, eq. A.1; A.1.2 matrix norms; Corollary A.1).

A norm is >= 0 and 0 only at 0 (the book prints ">= 0 iff v = 0", errata E13), scales with |alpha|
and satisfies the triangle inequality. The L_p norm (sum |v_i|^p)^(1/p), p >= 1 (A.1); L_inf is
max |v_i|. Cauchy-Schwarz, |a^T b| <= |a| |b|, with equality iff a and b are linearly dependent (the
book's "a = lambda b, lambda != 0" misses a = 0, errata E14). For matrices the book's ||A||_1 and
||A||_2 are the entrywise norms, Frobenius for the second (standard usage reserves them for the
induced norms, errata E15); ||U A V||_F = ||A||_F for orthogonal U, V (Corollary A.1).
camloop uses them as numpy's ``np.linalg.norm``: Frobenius distances between rotations, L_inf pixel errors.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.textbook.common import Echo, Page, SectionResult, new_figure

SECTION = "A.1"
TITLE = "Norms"
EQUATIONS = ("A.1", "Theorem A.1", "Corollary A.1")
FIGURES = ("A_1_norm_balls.png",)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    rng = np.random.default_rng(11)
    v = rng.normal(size=6)
    for p in (1, 2, 4):
        by_hand = np.sum(np.abs(v) ** p) ** (1 / p)  # eq. A.1
        page.check(f"eq. A.1, p = {p}, vs np.linalg.norm(v, {p})", abs(by_hand - np.linalg.norm(v, p)), 1e-14)
    page.check("L_inf = max |v_i| vs np.linalg.norm(v, inf)", abs(np.abs(v).max() - np.linalg.norm(v, np.inf)), 0.0)
    a, b = rng.normal(size=(2, 1000, 5))
    ratio = np.abs(np.sum(a * b, axis=1)) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    page.check("Cauchy-Schwarz: max |a.b| / (|a| |b|) over 1000 pairs is <= 1", ratio.max(), 1.0)
    page.check(
        "equality for a = 0 (linearly dependent, no lambda != 0): |a.b| - |a||b|",
        abs(abs(np.zeros(5) @ b[0]) - 0.0),
        0.0,
    )
    A = rng.normal(size=(3, 4))
    U = Rotation.random(random_state=12).as_matrix()
    V, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    page.check("Corollary A.1: | ||U A V||_F - ||A||_F |", abs(np.linalg.norm(U @ A @ V) - np.linalg.norm(A)), 1e-14)
    page.check("||A||_F == sqrt(tr(A A^T))", abs(np.linalg.norm(A) - np.sqrt(np.trace(A @ A.T))), 1e-14)
    M = np.array([[1.0, 2.0], [3.0, 4.0]])
    page.say(
        f"[[1, 2], [3, 4]]: Frobenius {np.linalg.norm(M):.6f}, spectral (induced 2) {np.linalg.norm(M, 2):.6f}, "
        f"entrywise 1 {np.abs(M).sum():g}, induced 1 {np.linalg.norm(M, 1):g}"
    )

    fig = new_figure(5.0, 5.0)
    ax = fig.subplots()
    phi = np.linspace(0, 2 * np.pi, 400)
    for p, colour in ((1, "tab:red"), (2, "tab:blue"), (4, "tab:green"), (np.inf, "k")):
        d = np.stack([np.cos(phi), np.sin(phi)], axis=1)
        ball = d / np.linalg.norm(d, ord=p, axis=1, keepdims=True)
        ax.plot(*ball.T, color=colour, label=f"||v||_{'inf' if p == np.inf else p} = 1")
    ax.set(aspect="equal", title="unit balls of the L_p norms (eq. A.1)")
    ax.legend(fontsize=8, loc="center")
    ax.grid(alpha=0.3)
    page.figure(fig, FIGURES[0])
    return page.done()
