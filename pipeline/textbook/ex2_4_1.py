"""Exercise 2.4 #1: an n x n rotation matrix is orthogonal.

Proof. A rotation keeps lengths, |R x| = |x| for every x. By polarisation,
x . y = (|x + y|^2 - |x - y|^2) / 4, so it keeps inner products too: (R x) . (R y) = x . y. The
columns of R are the images R e_i of the standard basis (Theorem 2.1), so
(R^T R)_ij = (R e_i) . (R e_j) = e_i . e_j = delta_ij, i.e. R^T R = I. (A rotation is moreover
det R = +1: it is connected to I through rotations, and det is continuous with values +-1.)
camloop: ``rotations.check_rotation_matrix`` (n = 3) refuses anything not orthonormal with det +1.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.geometry.rotations import check_rotation_matrix
from pipeline.textbook.common import Echo, Page, SectionResult, new_figure

SECTION = "2.4.1"
TITLE = "Exercise 2.4 #1: rotation matrices are orthogonal"
EQUATIONS = ()
FIGURES = ("2_4_1_orthogonality.png",)
SIZES = (2, 3, 4, 5, 6)


def random_rotation(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, n): the Q of a QR decomposition of a Gaussian matrix, signs fixed, det made +1."""
    Q, R = np.linalg.qr(rng.normal(size=(n, n)))
    Q = Q * np.sign(np.diag(R))
    if np.linalg.det(Q) < 0:
        Q[:, 0] = -Q[:, 0]
    return Q


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    page.say(
        "proof: |R x| = |x| for all x, so (R x).(R y) = x.y (polarisation); R's columns are R e_i, "
        "so (R^T R)_ij = e_i . e_j: R^T R = I"
    )
    rng = np.random.default_rng(241)
    worst = {}
    for n in SIZES:
        Rs = np.stack([random_rotation(n, rng) for _ in range(200)])
        worst[n] = np.abs(np.swapaxes(Rs, 1, 2) @ Rs - np.eye(n)).max()
        x, y = rng.normal(size=(2, 200, n))
        Rx_, Ry_ = np.einsum("kij,kj->ki", Rs, x), np.einsum("kij,kj->ki", Rs, y)
        kept = np.abs(np.sum(Rx_ * Ry_, axis=1) - np.sum(x * y, axis=1)).max()
        page.check(f"n = {n}: 200 rotations keep inner products", kept, 1e-13)
        page.check(f"n = {n}: max |R^T R - I|", worst[n], 1e-14)
        page.check(f"n = {n}: det R = 1", np.abs(np.linalg.det(Rs) - 1).max(), 1e-13)
    Rs3 = Rotation.random(1000, random_state=2411).as_matrix()
    check_rotation_matrix(Rs3, "Rs3")
    page.check(
        "1000 scipy rotations pass check_rotation_matrix: max |R^T R - I|",
        np.abs(np.swapaxes(Rs3, 1, 2) @ Rs3 - np.eye(3)).max(),
        1e-14,
    )
    shear = np.array([[1.0, 0.3, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    try:
        check_rotation_matrix(shear, "shear")
        refused = 0.0
    except ValueError as err:
        page.say(f"a shear is refused: {err}")
        refused = 1.0
    page.check("check_rotation_matrix refuses a length-changing matrix (1 = yes)", refused, 1.0, at_least=True)

    fig = new_figure(6.0, 3.5)
    ax = fig.subplots()
    ax.bar([str(n) for n in SIZES], [max(worst[n], 1e-17) for n in SIZES], color="tab:blue")
    ax.set(
        yscale="log",
        ylim=(1e-17, 1e-13),
        xlabel="n",
        ylabel="max |R^T R - I| (200 rotations)",
        title="rotations of R^n are orthogonal to rounding",
    )
    page.figure(fig, FIGURES[0])
    return page.done()
