"""Book 2.2.5 summary and 2.2.5.1, converting between the forms of a rotation.

Three forms of one rotation: an orthogonal matrix with det 1 (SO(3)), a unit quaternion (S^3) and
the exponential e^(theta n^) (the rotation vector theta n); Euler angles are a factorisation of the
matrix. From a matrix: the axis is the eigenvector of eigenvalue 1 (R n = n), the angle comes from
the trace, tr R = 1 + 2 cos theta, theta = arccos((tr R - 1) / 2). The eigenvector's sign is not
fixed by R n = n; it must be matched with theta: n = vee(R - R^T) / (2 sin theta) (errata E7).
camloop: ``rotations.rotvec_from_matrix`` (= ``so3_log``, robust at 0 and pi), ``matrix_from_rotvec``,
``matrix_from_quaternion`` / ``quaternion_from_matrix``, ``quaternions.rotvec_from_quaternion`` /
``quaternion_from_rotvec``, ``euler.euler_from_matrix`` / ``matrix_from_euler``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.geometry.euler import euler_from_matrix, matrix_from_euler
from pipeline.geometry.quaternions import quaternion_from_rotvec, rotvec_from_quaternion
from pipeline.geometry.rotations import (
    Rz,
    matrix_from_quaternion,
    matrix_from_rotvec,
    quaternion_from_matrix,
    rotvec_from_matrix,
    vee,
)
from pipeline.textbook.common import Echo, Page, SectionResult, new_figure

SECTION = "2.2.5.1"
TITLE = "Converting between the forms of a rotation (with the 2.2.5 summary)"
EQUATIONS = ()
FIGURES = ("2_2_5_1_round_trips.png",)
N_ROTATIONS = 10_000


def _max_abs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) max |a - b| per item over the trailing axes."""
    d = np.abs(a - b)
    return d.reshape(len(d), -1).max(axis=1)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    Rs = Rotation.random(N_ROTATIONS, random_state=2251).as_matrix()
    page.check(
        "SO(3): max |R R^T - I| of scipy's random rotations",
        np.abs(Rs @ np.swapaxes(Rs, 1, 2) - np.eye(3)).max(),
        1e-14,
    )
    omega = rotvec_from_matrix(Rs)
    theta_trace = np.arccos(np.clip((np.trace(Rs, axis1=1, axis2=2) - 1) / 2, -1, 1))
    page.check(
        "theta = arccos((tr R - 1) / 2) vs |rotvec_from_matrix(R)|",
        np.abs(theta_trace - np.linalg.norm(omega, axis=1)).max(),
        1e-7,
    )
    page.check(
        "rotvec_from_matrix vs scipy as_rotvec", np.abs(omega - Rotation.from_matrix(Rs).as_rotvec()).max(), 1e-12
    )
    q = quaternion_from_matrix(Rs)
    page.check("S^3: max |q q* - 1|", np.abs(np.sum(q * q, axis=1) - 1).max(), 1e-15)

    trips = {
        "R -> q -> R": _max_abs(matrix_from_quaternion(q), Rs),
        "R -> rotvec -> R": _max_abs(matrix_from_rotvec(omega), Rs),
        "q -> rotvec -> q": _max_abs(quaternion_from_rotvec(rotvec_from_quaternion(q)), q),
        "R -> euler 'xyz' -> R": _max_abs(matrix_from_euler(euler_from_matrix(Rs, "xyz"), "xyz"), Rs),
    }
    for name, err in trips.items():
        page.check(f"round trip {name}, worst of {N_ROTATIONS}", err.max(), 1e-12)

    # E7: the eigenvector's sign. R = Rz(90 deg): +z and -z are both eigenvectors of eigenvalue 1.
    R = Rz(np.pi / 2)
    theta = np.arccos((np.trace(R) - 1) / 2)
    wrong = matrix_from_rotvec(theta * np.array([0.0, 0.0, -1.0]))
    page.say(
        f"Rz(90 deg): theta from the trace = {np.degrees(theta):.6f} deg; with n = -z (also R n = n) the "
        f"matrix is off by {np.abs(wrong - R).max():.6f}"
    )
    n = vee(R - R.T) / (2 * np.sin(theta))
    page.say(f"n = vee(R - R^T) / (2 sin theta) = {n}")
    page.check("the matched axis rebuilds R", np.abs(matrix_from_rotvec(theta * n) - R).max(), 1e-15)
    eigvals, eigvecs = np.linalg.eig(R)
    axis = np.real(eigvecs[:, np.argmin(np.abs(eigvals - 1))])
    page.check("the eigenvector of eigenvalue 1 is +-n", min(np.abs(axis - n).max(), np.abs(axis + n).max()), 1e-15)

    fig = new_figure(8.0, 4.0)
    ax = fig.subplots()
    bins = np.linspace(-18, -13, 41)
    for name, err in trips.items():
        ax.hist(np.log10(np.maximum(err, 1e-18)), bins=bins, histtype="step", lw=1.5, label=name)
    ax.set(
        xlabel="log10 max |round trip - start| (0 shown as -18)",
        ylabel="rotations",
        title=f"round trips between the forms, {N_ROTATIONS} random rotations",
    )
    ax.legend(fontsize=8)
    page.figure(fig, FIGURES[0])
    return page.done()
