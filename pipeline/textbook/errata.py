"""The book's errata, each decided by numbers (docs/textbook/errata.md).

Every math erratum is one small function returning :class:`Evidence`: the value of one quantity as
the book prints it, as corrected, and as an independent computation (scipy, OpenCV, camloop or the
formula by hand) gives it. The book is wrong when its value is off the reference by more than
``tol_wrong``; the correction is right when it is within ``tol_right``. Gaps (missing content) and
editorial slips have no computation; they are listed with their place.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from scipy.linalg import expm

from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.rotations import Rx, Rz, hat, matrix_from_rotvec, vee
from pipeline.geometry.transforms import sim3_from, transform_from
from pipeline.textbook.common import Echo, Page, SectionResult, resize_shifts

SECTION = "errata"
TITLE = "The book's errata, with the numbers that decide them"
EQUATIONS = ()
FIGURES = ()


@dataclass(frozen=True)
class Evidence:
    """One quantity three ways: as printed, as corrected, and by an independent computation."""

    printed: float
    corrected: float
    reference: float
    what: str


@dataclass(frozen=True)
class Erratum:
    id: str
    where: str
    kind: str  # "math" | "gap" | "edit"
    summary: str
    check: Callable[[], Evidence] | None = None
    tol_wrong: float = 1e-3  # the printed value is off by at least this
    tol_right: float = 1e-12  # the corrected value is within this


def _e1() -> Evidence:
    A, b, x = matrix_from_rotvec([0.1, 0.2, 0.3]), np.array([1.0, 2.0, 3.0]), np.array([0.5, -1.0, 2.0])
    T = transform_from(A, b)
    truth = A @ x + b
    as_printed = (T @ np.append(x, 0.0))[:3]  # x "non-homogeneous": the only 4-vector is (x, 0)
    return Evidence(
        float(np.abs(as_printed - truth).max()),
        float(np.abs((T @ np.append(x, 1.0))[:3] - truth).max()),
        0.0,
        "max |T x - (A x + b)| with x as (x, 0) (printed) and as (x, 1) (corrected)",
    )


def _e2() -> Evidence:
    A, B = np.array([[1, 2], [2, 1], [3, 4]]), np.array([[1, 3, 2, 1], [2, 3, 1, 2]])
    gamma2 = (A @ B)[:, 1]
    return Evidence(
        float(np.abs(3 * A[:, 0] + A[:, 1] - gamma2).max()),
        float(np.abs(3 * A[:, 0] + 3 * A[:, 1] - gamma2).max()),
        0.0,
        "max |combination - (A B)[:, 1]|: 3 a1 + 1 a2 (printed), 3 a1 + 3 a2 (corrected)",
    )


def _e3() -> Evidence:
    P = np.array([[1.0, -1.0], [1.0, 1.0]])
    B = np.diag([1.0, -1.0])
    printed = np.linalg.inv(P) @ np.ones((2, 2)) @ P
    corrected = np.linalg.inv(P) @ np.array([[0.0, 1.0], [1.0, 0.0]]) @ P
    return Evidence(
        float(np.abs(printed - B).max()),
        float(np.abs(corrected - B).max()),
        0.0,
        "max |P^-1 M P - diag(1, -1)| with M = [[1, 1], [1, 1]] (printed), A (corrected)",
    )


def _e4() -> Evidence:
    p, t = np.array([5.0, 6.0, 7.0, 1.0]), np.array([1.0, 2.0, 3.0])
    printed = np.array([[1, 0, 0, 1], [0, 1, 0, 2], [0, 0, 1, 3], [1, 0, 0, 1.0]])
    corrected = transform_from(np.eye(3), t)
    truth = p[:3] + t

    def moved(T: np.ndarray) -> np.ndarray:
        q = T @ p
        return q[:3] / q[3]

    return Evidence(
        float(np.abs(moved(printed) - truth).max()),
        float(np.abs(moved(corrected) - truth).max()),
        0.0,
        "max |T p (dehomogenised) - (p + t)|, p = (5, 6, 7), t = (1, 2, 3)",
    )


def _e5() -> Evidence:
    g, lam = 0.7, 0.0
    det = float(np.linalg.det(lam * np.eye(3) - Rz(g)))
    quad = lam**2 - 2 * lam * np.cos(g) + 1
    return Evidence((1 - lam) * quad, (lam - 1) * quad, det, "det(lambda I - Rz(0.7)) at lambda = 0")


def _e6() -> Evidence:
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    q1 = np.array([np.cos(np.pi / 6), 0.0, 0.0, np.sin(np.pi / 6)])  # 60 deg about z

    def norm_at_half(theta: float) -> float:
        return float(np.linalg.norm((np.sin(0.5 * theta) * q0 + np.sin(0.5 * theta) * q1) / np.sin(theta)))

    return Evidence(
        norm_at_half(np.pi / 3),
        norm_at_half(np.arccos(q0 @ q1)),
        1.0,
        "|q_0.5| of eq. 2.6 with theta = the rotation angle 60 deg (a reading) and arccos(q0 . q1)",
    )


def _e7() -> Evidence:
    R = Rz(np.pi / 2)
    theta = np.arccos((np.trace(R) - 1) / 2)
    wrong = matrix_from_rotvec(theta * np.array([0.0, 0.0, -1.0]))  # -z is also an eigenvector
    right = matrix_from_rotvec(theta * vee(R - R.T) / (2 * np.sin(theta)))
    return Evidence(
        float(np.abs(wrong - R).max()),
        float(np.abs(right - R).max()),
        0.0,
        "max |R_n(theta) - R| with the eigenvector n = -z (unmatched) and vee(R - R^T) / (2 sin theta)",
    )


def _e8() -> Evidence:
    from pipeline.geometry.quaternions import quaternion_from_axis_angle, quaternion_multiply, quaternion_rotate

    v = np.array([1.0, 2.0, 3.0])
    R1, R2 = Rx(0.3), Rz(0.9)
    q = quaternion_multiply(quaternion_from_axis_angle([0, 0, 1], 0.9), quaternion_from_axis_angle([1, 0, 0], 0.3))
    v_prime = quaternion_rotate(q, v)  # the S^3 line, which is right
    return Evidence(
        float(np.abs(R2 @ R1 @ v_prime - v).max()),
        float(np.abs(R2 @ R1 @ v - v_prime).max()),
        0.0,
        "v = R2 R1 v' (printed) and v' = R2 R1 v (corrected) against q2 q1 v q1* q2*: max residual",
    )


def _e9() -> Evidence:
    s, L = 2.0, np.array([1.0, 0.0, 0.0])
    L_new = sim3_from(np.eye(3), np.zeros(3), s)[:3, :3] @ L
    return Evidence(
        s * np.linalg.norm(L) - np.linalg.norm(L),
        s * np.linalg.norm(L) - np.linalg.norm(L_new),
        0.0,
        "eq. 2.9 as s |L| - |L| (printed, primes lost) and s |L| - |L'| (corrected), s = 2",
    )


def _e10() -> Evidence:
    R = Rz(0.5)
    return Evidence(
        float(np.sign(np.linalg.det(-1.0 * R))),
        float(np.sign(np.linalg.det(2.0 * R))),
        1.0,
        "sign of det(s R): s = -1 (allowed as printed) vs s = 2 > 0; a similarity keeps orientation (+1)",
    )


def _e11() -> Evidence:
    cam = Intrinsics.from_focal_mm(640, 480, 4.0, 1.4, 1.5)
    return Evidence(
        0.0,
        4.0e-3 / 1.4e-6 - 4.0e-3 / 1.5e-6,
        cam.fx - cam.fy,
        "fx - fy (px) of a pinhole with 1.4 x 1.5 um pixels: 0 (printed 'pinhole: fx = fy'), alpha f - beta f",
    )


def _e12() -> Evidence:
    shifts = resize_shifts(0.5)
    return Evidence(
        max(np.abs(shifts["book"])),
        max(np.abs(shifts["camloop"])),
        0.0,
        "max |image shift| (px) of 320 x 240 renders with K' = s K (printed) and Intrinsics.resized, s = 1/2",
    )


def _e13() -> Evidence:
    v = np.array([1.0, 0.0])
    return Evidence(
        0.0,
        float(np.linalg.norm(v)),
        float(np.linalg.norm(v)),
        "||(1, 0)||: the printed axiom (||v|| >= 0 iff v = 0) forces v = 0, so 0; the corrected one allows 1",
    )


def _e14() -> Evidence:
    a, b = np.zeros(2), np.array([1.0, 2.0])
    equal = float(abs(a @ b) == np.linalg.norm(a) * np.linalg.norm(b))
    return Evidence(
        0.0,
        1.0,
        equal,
        "1 if Cauchy-Schwarz holds with equality for a = 0: printed (needs a = lambda b, "
        "lambda != 0) says no, corrected (linearly dependent) says yes",
    )


def _e15() -> Evidence:
    identity = np.eye(2)
    return Evidence(
        float(np.sqrt(np.trace(identity @ identity.T))),
        float(np.linalg.svd(identity, compute_uv=False)[0]),
        float(np.linalg.norm(identity, 2)),
        "||I_2||_2: the book's definition (Frobenius), the largest singular value, numpy.linalg.norm(I, 2)",
    )


def _e16() -> Evidence:
    w = np.array([1e-3, 2e-3, -1.5e-3])
    printed = np.array([[1, -w[2], w[1]], [w[2], 1, w[0]], [-w[1], w[0], 1]])
    exact = expm(hat(w))
    return Evidence(
        float(np.abs(exact - printed).max()),
        float(np.abs(exact - (np.eye(3) + hat(w))).max()),
        0.0,
        "max |expm(omega^) - small-angle matrix|, omega = (1e-3, 2e-3, -1.5e-3): printed, I + omega^",
    )


def _e17() -> Evidence:
    X, Y = 6 * np.pi * hat([1.0, 0, 0]), 8 * np.pi * hat([0, 1.0, 0])
    gap = float(np.abs(expm(X) @ expm(Y) - expm(X + Y)).max())
    return Evidence(
        float(np.abs(X @ Y - Y @ X).max()),
        gap,
        0.0,
        "e^X e^Y = e^(X+Y) here: the printed 'only when XY = YX' needs |XY - YX| = 0; the gap itself",
    )


def _e18() -> Evidence:
    th = np.radians(30.0)
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    F = np.diag([1.0, -1.0])
    claimed = np.array([[np.cos(th), np.sin(th)], [-np.sin(th), np.cos(th)]])
    conj_identity = np.linalg.inv(np.eye(2)) @ R @ np.eye(2)
    return Evidence(
        float(np.abs(conj_identity - claimed).max()),
        float(np.abs(np.linalg.inv(F) @ R @ F - claimed).max()),
        0.0,
        "max |step - the answer's R_img|: I^-1 R I (printed step), F^-1 R F (corrected), theta = 30 deg",
    )


ERRATA: tuple[Erratum, ...] = (
    Erratum("E1", "1.3, the remark after Definition 1.2", "math", "homogeneous and non-homogeneous swapped", _e1),
    Erratum("E2", "1.4.1, A by columns, B by columns", "math", "gamma_2 = 3 a1 + 1 a2 should be 3 a1 + 3 a2", _e2),
    Erratum("E3", "1.5, B = P^-1 A P", "math", "middle factor printed [[1, 1], [1, 1]] instead of A", _e3),
    Erratum("E4", "2.1, the translation matrix", "math", "bottom row [1 0 0 1] should be [0 0 0 1]", _e4),
    Erratum(
        "E5", "2.2.4, eigenvalues of R_z", "math", "characteristic polynomial sign: (lambda - 1), not (1 - lambda)", _e5
    ),
    Erratum(
        "E6",
        "2.2.4.1, eq. 2.6",
        "math",
        "theta undefined: it is the 4-sphere angle, cos theta = q0 . q1",
        _e6,
        tol_wrong=0.05,
    ),
    Erratum(
        "E7", "2.2.5.1, axis from the eigenvector", "math", "the eigenvector's sign must be matched with theta", _e7
    ),
    Erratum("E8", "2.2.5.2, SO(3) composition", "math", "v and v' swapped in v = R2 R1 v'", _e8),
    Erratum("E9", "2.3, eq. 2.9", "math", "primes lost: ||L'|| = s ||L||", _e9),
    Erratum("E10", "2.3, eq. 2.10", "math", "s in R should be s > 0", _e10),
    Erratum("E11", "3.1, 'ideal pinhole: fx = fy'", "math", "fx = fy means square pixels, not a pinhole", _e11),
    Erratum(
        "E12", "3.3 #3, resizing", "math", "cx' = s (cx + 0.5) - 0.5, not s cx", _e12, tol_wrong=0.2, tol_right=0.01
    ),
    Erratum("E13", "A.1, the first norm axiom", "math", "'>= 0 iff v = 0' should be '= 0 iff v = 0'", _e13),
    Erratum("E14", "A.1, Theorem A.1", "math", "equality iff linearly dependent (a = 0 included)", _e14),
    Erratum("E15", "A.1.2.1", "math", "||A||_2 is standardly the spectral norm; the Frobenius norm is ||A||_F", _e15),
    Erratum("E16", "B.1.2, the small-angle matrix", "math", "row 2 ends in -omega_x", _e16, tol_right=1e-5),
    Erratum("E17", "B.1.3, last paragraph", "math", "commuting is sufficient, not necessary", _e17, tol_right=1e-11),
    Erratum("E18", "C.1 #2", "math", "R_img = F^-1 R F with F = diag(1, -1), not I^-1 R I", _e18),
    Erratum("G1", "2.2.3 'Gimbal Lock' (misspelt 'Gibmal')", "gap", "heading only; see 2.2.3"),
    Erratum("G2", "3.1, Figures 3.4-3.6", "gap", "the similar-triangle derivation with the minus sign is missing"),
    Erratum("G3", "3.1.2 Distortion", "gap", "heading only; see 3.1.2"),
    Erratum("G4", "3.2 RGB-D cameras", "gap", "heading only; see 3.2"),
    Erratum("G5", "3.2.1 RGB alignment depth", "gap", "heading only; see 3.2.1"),
    Erratum("G6", "3.3 #1", "gap", "refers to '20 iterations' never described; see 3.3.1"),
    Erratum("G7", "3.3, after #3", "gap", "a dangling fragment and an image credit with no figure"),
    Erratum("G8", "Chapter 4 introduction", "gap", "cut off mid-sentence"),
    Erratum("G9", "C.1 #4", "gap", "number only, no answer; see 2.4.4"),
    Erratum("G10", "Appendix D", "gap", "ends in a TODO"),
    Erratum("T1", "1.4.2", "edit", "'e in section 1.2' is e of eq. 1.2, section 1.3"),
    Erratum("T2", "2.2, the 2D derivation", "edit", "x (cos, sin)^T (i, j) should be (i, j) (cos, sin)^T"),
    Erratum(
        "T3", "2.2.4", "edit", "the quaternion is not the form with the fewest numbers (the rotation vector has 3)"
    ),
    Erratum("T4", "2.2.4.1", "edit", "'the unit sphere of B^4' is S^3 in R^4"),
    Erratum("T5", "2.2.4.1, eq. 2.6", "edit", "'Serp' is Slerp"),
    Erratum("T6", "3.1, after eq. 3.6", "edit", "'formula 1.3 and formula 1.2': Definitions 1.2 and 1.3"),
    Erratum("T7", "B.1.1", "edit", "'w and v' as a basis' should be w and v_perp"),
    Erratum("T8", "B.2.1", "edit", "'v = v'_par + v'_perp' should be v'"),
    Erratum("T9", "B.2.1", "edit", "products 'with eq. 2.1' are eq. 2.2"),
    Erratum("T10", "Theorem B.1", "edit", "the result named v' is v'_perp"),
    Erratum("T11", "Appendix C.1 heading", "edit", "'Chapter 1' answers chapter 2's exercises"),
)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    for e in ERRATA:
        page.say(f"{e.id} [{e.kind}] {e.where}: {e.summary}")
        if e.check is None:
            continue
        ev = e.check()
        page.say(f"    {ev.what}: printed {ev.printed:.6g}, corrected {ev.corrected:.6g}, reference {ev.reference:.6g}")
        page.check(
            f"{e.id}: the book's value is off the reference", abs(ev.printed - ev.reference), e.tol_wrong, at_least=True
        )
        page.check(f"{e.id}: the correction agrees with it", abs(ev.corrected - ev.reference), e.tol_right)
    M = cv2.getRotationMatrix2D((319.5, 239.5), 30.0, 1.0)
    th = np.radians(30.0)
    c, s = np.cos(th), np.sin(th)
    answer = np.array([[c, s, (1 - c) * 319.5 - s * 239.5], [-s, c, s * 319.5 + (1 - c) * 239.5]])
    page.check("C.1 #2's final M is right: vs cv2.getRotationMatrix2D", np.abs(answer - M).max(), 1e-12)
    return page.done()
