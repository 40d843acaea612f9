"""Book appendix A.3, the inverse of a block-triangular matrix.

[[A, C], [0, B]]^-1 = [[A^-1, -A^-1 C B^-1], [0, B^-1]] and [[A, 0], [C, B]]^-1 = [[A^-1, 0],
[-B^-1 C A^-1, B^-1]], found by row reduction of (M | E). With A = R, B = 1 and C = t this is the
inverse of a rigid transform, [[R^T, -R^T t], [0, 1]] (eq. 3.6).
camloop: ``transforms.invert_transform`` (that formula), ``invert_sim3``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.geometry.transforms import invert_sim3, invert_transform, sim3_from, transform_from
from pipeline.textbook.common import Echo, Page, SectionResult, new_figure

SECTION = "A.3"
TITLE = "Inverse of a block matrix"
EQUATIONS = ()
FIGURES = ("A_3_block_inverse.png",)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    rng = np.random.default_rng(13)
    A, B, C = rng.normal(size=(3, 3)), rng.normal(size=(2, 2)), rng.normal(size=(3, 2))
    Ai, Bi = np.linalg.inv(A), np.linalg.inv(B)
    upper = np.block([[A, C], [np.zeros((2, 3)), B]])
    upper_inv = np.block([[Ai, -Ai @ C @ Bi], [np.zeros((2, 3)), Bi]])
    lower = np.block([[A, np.zeros((3, 2))], [C.T, B]])
    lower_inv = np.block([[Ai, np.zeros((3, 2))], [-Bi @ C.T @ Ai, Bi]])
    page.check("[[A, C], [0, B]]^-1 by blocks vs np.linalg.inv", np.abs(upper_inv - np.linalg.inv(upper)).max(), 1e-12)
    page.check("[[A, 0], [C, B]]^-1 by blocks vs np.linalg.inv", np.abs(lower_inv - np.linalg.inv(lower)).max(), 1e-12)
    R = Rotation.random(random_state=14).as_matrix()
    t = rng.normal(size=3)
    T = transform_from(R, t)
    page.check(
        "invert_transform == [[R^T, -R^T t], [0, 1]]",
        np.abs(invert_transform(T) - transform_from(R.T, -R.T @ t)).max(),
        1e-15,
    )
    page.check("invert_transform vs np.linalg.inv", np.abs(invert_transform(T) - np.linalg.inv(T)).max(), 1e-14)
    S = sim3_from(R, t, 2.5)
    page.check("invert_sim3 vs np.linalg.inv", np.abs(invert_sim3(S) - np.linalg.inv(S)).max(), 1e-14)

    fig = new_figure(8.0, 3.0)
    axes = fig.subplots(1, 3)
    for ax, M, name in zip(
        axes, (upper, upper_inv, upper @ upper_inv), ("M = [[A, C], [0, B]]", "M^-1 by blocks", "M M^-1")
    ):
        ax.imshow(M, cmap="coolwarm", vmin=-3, vmax=3)
        ax.axhline(2.5, color="k", lw=1)
        ax.axvline(2.5, color="k", lw=1)
        ax.set(title=name, xticks=[], yticks=[])
    page.figure(fig, FIGURES[0])
    return page.done()
