"""Book appendix B.1, Rodrigues' formula (B.1.1 derivation, B.1.2 understanding, B.1.3 exponential).

v_perp = -n x (n x v), v_par = v + n x (n x v); turning v_perp by theta in the plane (v_perp, w = n x v)
gives v' = [I + (1 - cos theta) N^2 + sin theta N] v (B.1), N = n^. Since n n^T = I + N^2 (B.2),
R = cos theta I + (1 - cos theta) n n^T + sin theta n^ (B.3). The rotation vector omega = theta n is
singular: theta + 2 k pi and (-n, -theta) give the same R. For small theta, R ~ I + theta N = I + omega^
(the book's printed matrix has a sign error in its second row, errata E16). The exponential:
R = lim (I + theta N / k)^k = e^(theta N), and N^(k+2) = -N^k turns the series into (B.1).
e^X e^Y = e^(X+Y) when XY = YX, but not only then (errata E17).
camloop: ``rotations.matrix_from_rotvec`` (= ``so3_exp``), ``hat``, ``so3_left_jacobian``; ``transforms.se3_exp``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.linalg import expm

from pipeline.geometry.rotations import hat, matrix_from_rotvec
from pipeline.textbook.common import Echo, Page, SectionResult, new_figure

SECTION = "B.1"
TITLE = "Rodrigues' formula"
EQUATIONS = ("B.1", "B.2", "B.3")
FIGURES = ("B_1_small_angle.png",)


def printed_small_angle(omega: np.ndarray) -> np.ndarray:
    """(3, 3): the book's printed small-angle matrix (second row ends in +omega_x)."""
    wx, wy, wz = omega
    return np.array([[1.0, -wz, wy], [wz, 1.0, wx], [-wy, wx, 1.0]])


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    rng = np.random.default_rng(21)
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    theta = 1.3
    N = hat(n)
    v = rng.normal(size=3)
    v_perp, v_par = -np.cross(n, np.cross(n, v)), v + np.cross(n, np.cross(n, v))
    page.check(
        "v_par + v_perp == v, v_par parallel to n",
        max(np.abs(v_par + v_perp - v).max(), np.linalg.norm(np.cross(v_par, n))),
        1e-15,
    )
    B1 = np.eye(3) + (1 - np.cos(theta)) * N @ N + np.sin(theta) * N
    B3 = np.cos(theta) * np.eye(3) + (1 - np.cos(theta)) * np.outer(n, n) + np.sin(theta) * N
    page.check("eq. B.2: n n^T == I + N^2", np.abs(np.outer(n, n) - np.eye(3) - N @ N).max(), 1e-15)
    page.check("eq. B.1 == eq. B.3", np.abs(B1 - B3).max(), 1e-15)
    page.check("eq. B.1 vs scipy expm(theta N)", np.abs(B1 - expm(theta * N)).max(), 1e-14)
    page.check("eq. B.1 vs camloop matrix_from_rotvec", np.abs(B1 - matrix_from_rotvec(theta * n)).max(), 1e-15)
    page.check("theta + 2 pi gives the same R", np.abs(matrix_from_rotvec((theta + 2 * np.pi) * n) - B1).max(), 1e-14)
    page.check("(-n, -theta) gives the same R", np.abs(matrix_from_rotvec(-theta * -n) - B1).max(), 1e-15)
    page.check("N^3 == -N (so N^(k+2) = -N^k)", np.abs(N @ N @ N + N).max(), 1e-15)
    for k in (10, 100, 1000):
        err = np.abs(np.linalg.matrix_power(np.eye(3) + theta * N / k, k) - B1).max()
        page.say(f"(I + theta N / {k})^{k}: max |. - R| = {err:.3e}")
    page.check(
        "(I + theta N / k)^k -> R: error x k stays bounded (k = 1000)",
        1000 * np.abs(np.linalg.matrix_power(np.eye(3) + theta * N / 1000, 1000) - B1).max(),
        2.0,
    )

    omega = np.array([1e-3, 2e-3, -1.5e-3])
    exact = expm(hat(omega))
    page.say(
        f"omega = {omega}: |exp - (I + omega^)| = {np.abs(exact - np.eye(3) - hat(omega)).max():.2e}, "
        f"|exp - printed| = {np.abs(exact - printed_small_angle(omega)).max():.2e}"
    )
    scales = np.geomspace(1e-4, 1e-1, 16)
    err_right = [
        np.abs(expm(hat(s * omega / np.linalg.norm(omega))) - np.eye(3) - s * hat(omega / np.linalg.norm(omega))).max()
        for s in scales
    ]
    err_book = [
        np.abs(
            expm(hat(s * omega / np.linalg.norm(omega))) - printed_small_angle(s * omega / np.linalg.norm(omega))
        ).max()
        for s in scales
    ]
    slope_right = np.polyfit(np.log(scales), np.log(err_right), 1)[0]
    slope_book = np.polyfit(np.log(scales), np.log(err_book), 1)[0]
    page.say(
        f"small-angle error vs theta, log-log slope: I + theta N {slope_right:.3f}, the printed matrix {slope_book:.3f}"
    )
    page.check("I + theta N is second order: |slope - 2|", abs(slope_right - 2), 0.05)
    page.check("the printed matrix is first order: |slope - 1|", abs(slope_book - 1), 0.05)

    fig = new_figure(6.0, 4.0)
    ax = fig.subplots()
    ax.loglog(scales, err_right, "o-", label=f"I + theta N (slope {slope_right:.2f})")
    ax.loglog(scales, err_book, "s-", label=f"the book's printed matrix (slope {slope_book:.2f})")
    ax.set(xlabel="theta (rad)", ylabel="max |e^(theta N) - approximation|", title="the small-angle matrix (B.1.2)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    page.figure(fig, FIGURES[0])
    return page.done()
