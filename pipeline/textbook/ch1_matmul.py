"""Book 1.4, matrix multiplication (1.4.1 four readings of AB, 1.4.2 left and right multiplication).

AB is a sum of outer products (columns of A times rows of B); its columns are A times B's columns;
its rows are A's rows times B. Multiplying on the left transforms coordinates (x = C y), on the
right it transforms a basis ((i j k) C = (u v w), Definition 1.3). In camloop the same distinction
is pose vs extrinsic: ``compose(T_a_b, T_b_c)`` chains frames, ``transform_points`` moves coordinates.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.textbook.common import Echo, Page, SectionResult, new_figure

SECTION = "1.4"
TITLE = "Matrix multiplication (1.4.1, 1.4.2)"
EQUATIONS = ("Definition 1.3",)
FIGURES = ("1_4_left_right.png",)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    A = np.array([[1, 2], [2, 1], [3, 4]])
    B = np.array([[1, 3, 2, 1], [2, 3, 1, 2]])
    AB = A @ B
    page.matrix("A B (1.4.1's example)", AB, 0)
    outer = sum(np.outer(A[:, k], B[k, :]) for k in range(2))
    columns = np.stack([B[0, j] * A[:, 0] + B[1, j] * A[:, 1] for j in range(4)], axis=1)
    rows = np.stack([A[i, 0] * B[0] + A[i, 1] * B[1] for i in range(3)])
    dots = np.array([[A[i] @ B[:, j] for j in range(4)] for i in range(3)])
    page.say(
        f"columns: gamma_j = b_1j a_1 + b_2j a_2; gamma_2 = 3 a_1 + 3 a_2 = {3 * A[:, 0] + 3 * A[:, 1]} "
        f"(errata E2: the book prints 3 a_1 + 1 a_2 = {3 * A[:, 0] + A[:, 1]})"
    )
    page.check("A columns x B rows (sum of outer products) == A @ B", np.abs(outer - AB).max(), 0.0)
    page.check("A columns, B columns (gamma_j) == A @ B", np.abs(columns - AB).max(), 0.0)
    page.check("A rows, B rows (eta_i) == A @ B", np.abs(rows - AB).max(), 0.0)
    page.check("A rows . B columns (entries) == A @ B", np.abs(dots - AB).max(), 0.0)

    A2 = np.array([[1, 0], [0, 2]])
    B2 = np.array([[1, 0], [2, 2]])
    page.matrix("A B (1.4.2)", A2 @ B2, 0)
    page.matrix("B A", B2 @ A2, 0)
    page.check("A B == [[1, 0], [4, 4]] (the book)", np.abs(A2 @ B2 - [[1, 0], [4, 4]]).max(), 0.0)
    page.check("B A == [[1, 0], [2, 4]] (the book)", np.abs(B2 @ A2 - [[1, 0], [2, 4]]).max(), 0.0)
    page.say(
        "A B: B's columns read as coordinates, each scaled by A (y doubled);"
        " B A: B's columns read as a basis, the second basis vector doubled"
    )

    fig = new_figure(9.0, 3.4)
    axes = fig.subplots(1, 3)
    for ax, M, name in zip(axes, (B2, A2 @ B2, B2 @ A2), ("B", "A B (coordinates scaled)", "B A (basis scaled)")):
        for j, colour in enumerate(("tab:red", "tab:blue")):
            ax.annotate("", xy=M[:, j], xytext=(0, 0), arrowprops={"arrowstyle": "->", "color": colour, "lw": 2})
            ax.text(*(M[:, j] + [0.08, 0.05]), f"col {j + 1} = ({M[0, j]}, {M[1, j]})", color=colour, fontsize=8)
        ax.set(aspect="equal", xlim=(-0.5, 2.5), ylim=(-0.5, 4.6), title=name)
        ax.grid(alpha=0.3)
    page.figure(fig, FIGURES[0])
    return page.done()
