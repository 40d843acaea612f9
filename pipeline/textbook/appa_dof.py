"""Book appendix A.2, degrees of freedom.

The degrees of freedom of a set are the number of independent parameters: near a point it is the
dimension of the set, the number of parameters minus the rank of the constraints' Jacobian there.
The book's four examples: the 2D rotation (1), a 2x2 matrix (4, and 3 with a fixed determinant),
n samples about a known mean (n - 1), and a 3x3 matrix B of rank 2 with one fixed bilinear
constraint V'^T B V = 0 (9 - 1 - 1 = 7; the book's count is right, its argument muddled). camloop's
types carry the same counts: a rotation 3 (rotation vector), a unit quaternion 4 - 1, SE(3) 6,
Sim(3) 7, pinhole K 4 (5 with skew), distortion 4, 5 or 8.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.textbook.common import Echo, Page, SectionResult

SECTION = "A.2"
TITLE = "Degrees of freedom"
EQUATIONS = ()
FIGURES = ()


def jacobian(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """(m, n): central differences of f: R^n -> R^m at x."""
    cols = []
    for i in range(len(x)):
        e = np.zeros(len(x))
        e[i] = h
        cols.append((np.atleast_1d(f(x + e)) - np.atleast_1d(f(x - e))) / (2 * h))
    return np.stack(cols, axis=1)


def dof(n_params: int, constraints, x: np.ndarray) -> int:
    """n_params - the numerical rank of the constraints' Jacobian at x (a point of the set)."""
    return n_params - int(np.linalg.matrix_rank(jacobian(constraints, x), tol=1e-6))


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    rng = np.random.default_rng(12)
    # 1: [[c, -s], [s, c]] as a subset of R^4: constraints a = d, b = -c, a^2 + c^2 = 1.
    rot = np.array([np.cos(0.4), -np.sin(0.4), np.sin(0.4), np.cos(0.4)])
    n1 = dof(4, lambda m: np.array([m[0] - m[3], m[1] + m[2], m[0] ** 2 + m[2] ** 2 - 1]), rot)
    # 2: a 2x2 matrix with a fixed determinant.
    m2 = rng.normal(size=4)
    n2 = dof(4, lambda m: np.array([m[0] * m[3] - m[1] * m[2]]), m2)
    # 3: n samples with a known mean.
    x3 = rng.normal(size=10)
    n3 = dof(10, lambda x: np.array([x.mean() - x3.mean()]), x3)
    # 4: B 3x3 of rank 2 (det B = 0) with V'^T B V = 0 for fixed V', V.
    Vp, Vv = rng.normal(size=(2, 3))
    X, Y = rng.normal(size=(2, 3, 2))
    a, b = Vp @ X, Y.T @ Vv  # V'^T B V = a . b for B = X Y^T
    Y[:, 0] += (-a[1] * b[1] / a[0] - b[0]) * Vv / (Vv @ Vv)  # makes a . b = 0; B keeps rank 2
    B = X @ Y.T
    n4 = dof(9, lambda b: np.array([np.linalg.det(b.reshape(3, 3)), Vp @ b.reshape(3, 3) @ Vv]), B.reshape(-1))
    page.say(
        f"dof: 2D rotation {n1}; 2x2 with fixed det {n2}; 10 samples with a known mean {n3}; "
        f"the rank-2 B with V'^T B V = 0: {n4}"
    )
    for got, want, name in (
        (n1, 1, "2D rotation"),
        (n2, 3, "2x2 with fixed determinant"),
        (n3, 9, "10 samples, mean known"),
        (n4, 7, "rank-2 B with V'^T B V = 0"),
    ):
        page.check(f"{name}: dof == {want}", abs(got - want), 0)
    q = np.array([0.5, 0.5, 0.5, 0.5])
    page.check("unit quaternion: 4 - 1 = 3", abs(dof(4, lambda x: np.array([x @ x - 1]), q) - 3), 0)
    page.say("camloop's types: rotation 3, SE(3) 6, Sim(3) 7, K 4 (+ skew), distortion 4 / 5 / 8 coefficients")
    return page.done()
