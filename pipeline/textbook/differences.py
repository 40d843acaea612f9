"""Where camloop differs from the book, with numbers (docs/textbook/differences.md).

Each difference silently gives wrong numbers if the book's habit is carried into camloop:
1. the book's "XYZ order" R = Rz Ry Rx is camloop's lowercase "xyz";
2. lerp / nlerp / slerp take the short arc unless ``shortest=False`` (the book's formulas);
3. the image centre is ((W - 1) / 2, (H - 1) / 2), not (W / 2, H / 2);
4. resizing: cx' = s (cx + 0.5) - 0.5;
5. Sim(3) needs s > 0;
6. ``project()`` wants the extrinsic T_cam_world, not the pose.
And smaller ones: scalar-first quaternions (scipy is scalar last), the canonical sign w >= 0, depth
is z (not the ray length), the field of view spans the W pixels edge to edge.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.geometry.camera import Intrinsics, look_at, project, ray_length_from_z
from pipeline.geometry.euler import matrix_from_euler
from pipeline.geometry.image import image_rotation_matrix
from pipeline.geometry.quaternions import canonical_quaternion, lerp, nlerp, quaternion_from_axis_angle, slerp
from pipeline.geometry.rotations import Rx, Ry, Rz, rotvec_from_matrix
from pipeline.geometry.transforms import invert_transform, sim3_from
from pipeline.textbook.common import Echo, Page, SectionResult, resize_shifts

SECTION = "differences"
TITLE = "Where camloop differs from the book"
EQUATIONS = ()
FIGURES = ()


def _angle_deg(q: np.ndarray) -> float:
    return float(np.degrees(2 * np.arctan2(np.linalg.norm(q[1:]), abs(q[0]))))


def _euler(page: Page) -> None:
    a, b, g = np.radians([30.0, 45.0, 60.0])
    book = Rz(g) @ Ry(b) @ Rx(a)
    lower, upper = matrix_from_euler([a, b, g], "xyz"), matrix_from_euler([a, b, g], "XYZ")
    page.say("1. Euler angles (30, 45, 60) deg: the book's Rz Ry Rx ('XYZ order')")
    page.check("camloop 'xyz' == the book's matrix", np.abs(lower - book).max(), 1e-15)
    page.check(
        "scipy from_euler('xyz') == the book's matrix",
        np.abs(Rotation.from_euler("xyz", [a, b, g]).as_matrix() - book).max(),
        1e-15,
    )
    page.check("camloop 'XYZ' differs from it (max |difference|)", np.abs(upper - book).max(), 0.5, at_least=True)
    page.check("camloop 'XYZ' == Rx Ry Rz", np.abs(upper - Rx(a) @ Ry(b) @ Rz(g)).max(), 1e-15)
    page.say(
        f"   max |'XYZ' - book| = {np.abs(upper - book).max():.3f}; the two differ by "
        f"{np.degrees(np.linalg.norm(rotvec_from_matrix(book.T @ upper))):.2f} deg; first rows "
        f"{np.round(book[0], 6)} and {np.round(upper[0], 6)}"
    )


def _interpolation(page: Page) -> None:
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    q1 = quaternion_from_axis_angle([0.0, 0.0, 1.0], np.radians(300.0))
    book = 0.5 * q0 + 0.5 * q1
    page.say(f"2. q0 = identity, q1 = 300 deg about z = {np.round(q1, 6)}, q0 . q1 = {q0 @ q1:.6f}, t = 0.5")
    page.say(
        f"   eq. 2.4: {np.round(book, 6)}; lerp default: {np.round(lerp(q0, q1, 0.5), 6)}; "
        f"lerp(shortest=False): {np.round(lerp(q0, q1, 0.5, shortest=False), 6)}"
    )
    page.check("lerp(shortest=False) == eq. 2.4", np.abs(lerp(q0, q1, 0.5, shortest=False) - book).max(), 1e-15)
    page.check(
        "lerp's default uses -q1 (max |default - eq. 2.4|)", np.abs(lerp(q0, q1, 0.5) - book).max(), 0.5, at_least=True
    )
    page.check(
        "nlerp(shortest=False) == eq. 2.5",
        np.abs(nlerp(q0, q1, 0.5, shortest=False) - book / np.linalg.norm(book)).max(),
        1e-15,
    )
    short, long = slerp(q0, q1, 0.5), slerp(q0, q1, 0.5, shortest=False)
    page.say(
        f"   slerp at t = 0.5 turns {_angle_deg(short):.3f} deg (shortest=True) and {_angle_deg(long):.3f} deg "
        "(shortest=False, the book's formula)"
    )
    page.check("slerp(shortest=True): a 30 deg turn", abs(_angle_deg(short) - 30.0), 1e-12)
    page.check("slerp(shortest=False): a 150 deg turn", abs(_angle_deg(long) - 150.0), 1e-12)


def _centre(page: Page) -> None:
    intr = Intrinsics.from_fov(640, 480, 60.0)
    uv, _ = project(np.array([[0.0, 0.0, 2.0]]), np.eye(4), intr)
    page.say(f"3. from_fov(640, 480, 60): cx, cy = {intr.cx}, {intr.cy}; the optical axis projects to {uv[0]}")
    page.check("the optical axis lands on ((W - 1) / 2, (H - 1) / 2)", np.abs(uv[0] - [319.5, 239.5]).max(), 0.0)
    image = np.arange(64, dtype=np.float32).reshape(8, 8)
    ours = cv2.warpAffine(image, image_rotation_matrix(8, 8, 90.0), (8, 8), flags=cv2.INTER_NEAREST, borderValue=-1)
    linear = cv2.warpAffine(
        image, cv2.getRotationMatrix2D((3.5, 3.5), 90, 1.0), (8, 8), flags=cv2.INTER_LINEAR, borderValue=-1
    )
    theirs = cv2.warpAffine(
        image, cv2.getRotationMatrix2D((4.0, 4.0), 90, 1.0), (8, 8), flags=cv2.INTER_LINEAR, borderValue=-1
    )
    lost = int(np.sum(theirs == -1))
    page.say(
        f"   8x8 turned 90 deg about (3.5, 3.5): == np.rot90; about (4, 4): {lost} pixels lost to the border, "
        f"max error {np.abs(theirs - np.rot90(image)).max():g}"
    )
    page.check("about (3.5, 3.5), nearest: == np.rot90 (exact)", np.abs(ours - np.rot90(image)).max(), 0.0)
    page.check("about (3.5, 3.5), linear: == np.rot90", np.abs(linear - np.rot90(image)).max(), 1e-12)
    page.check("about (W / 2, H / 2): pixels lost to the border", lost, 8, at_least=True)


def _resize(page: Page) -> None:
    shifts = resize_shifts(0.5)
    page.say(
        f"4. 640 x 480 -> 320 x 240: the book's s cx, s cy = ({0.5 * 319.5:g}, {0.5 * 239.5:g}) renders shifted by "
        f"({shifts['book'][0]:.4f}, {shifts['book'][1]:.4f}) px; camloop's s (cx + 0.5) - 0.5 = (159.5, 119.5) by "
        f"({shifts['camloop'][0]:.4f}, {shifts['camloop'][1]:.4f}) px"
    )
    page.check(
        "the book's rule is off by about 0.25 px (max |shift - 0.25|)",
        np.abs(np.array(shifts["book"]) - 0.25).max(),
        0.01,
    )
    page.check("camloop's rule is in place (max |shift|, px)", np.abs(shifts["camloop"]).max(), 0.01)


def _sim3(page: Page) -> None:
    R = Rz(0.5)
    for s in (-2.0, 0.0):
        try:
            sim3_from(R, np.zeros(3), s)
            message, refused = "accepted", 0.0
        except ValueError as err:
            message, refused = f"ValueError: {err}", 1.0
        page.say(f"5. sim3_from(R, t, {s:g}): {message}")
        page.check(f"s = {s:g} refused (1 = yes)", refused, 1.0, at_least=True)
    page.say(f"   with s = -2 the block -2 R has det {np.linalg.det(-2.0 * R):g}: improper, no s > 0 and R give it")


def _pose(page: Page) -> None:
    intr = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
    T_world_cam = look_at([2.0, -1.5, 1.5], [0.3, 0.2, 0.8])
    pts = np.array([[0.3, 0.2, 0.8], [0.65, 0.35, 0.91], [0.0, 0.05, 0.75]])
    T_cam_world = invert_transform(T_world_cam)
    right, z_right = project(pts, T_cam_world, intr)
    slip, z_slip = project(pts, T_world_cam, intr)
    rvec, _ = cv2.Rodrigues(T_cam_world[:3, :3])
    cv, _ = cv2.projectPoints(pts, rvec, T_cam_world[:3, 3], intr.K, None)
    for p, a, za, b, zb in zip(pts, right, z_right, slip, z_slip):
        page.say(
            f"6. {p}: extrinsic -> ({a[0]:.2f}, {a[1]:.2f}) z {za:.3f}; the pose passed by mistake -> "
            f"({b[0]:.2f}, {b[1]:.2f}) z {zb:.3f}"
        )
    page.check("project with T_cam_world vs cv2.projectPoints (px)", np.abs(right - cv.reshape(-1, 2)).max(), 1e-9)
    page.check("the look-at target lands on the principal point (px)", np.abs(right[0] - [319.5, 239.5]).max(), 1e-9)
    page.check("passing the pose instead moves it by (px)", np.linalg.norm(slip[0] - right[0]), 100.0, at_least=True)


def _smaller(page: Page) -> None:
    q = quaternion_from_axis_angle([0.0, 0.0, 1.0], np.pi / 2)
    scipy_q = Rotation.from_rotvec([0.0, 0.0, np.pi / 2]).as_quat()
    page.say(f"quaternion order: camloop (w, x, y, z) = {np.round(q, 4)}, scipy (x, y, z, w) = {np.round(scipy_q, 4)}")
    page.check("scipy's array reordered [3, 0, 1, 2] == camloop's", np.abs(scipy_q[[3, 0, 1, 2]] - q).max(), 1e-15)
    misread = _angle_deg(scipy_q)
    page.say(f"   reading scipy's array as (w, x, y, z) gives a {misread:.1f} deg rotation")
    q_big = quaternion_from_axis_angle([0.0, 0.0, 1.0], np.radians(300.0))
    page.say(
        f"canonical sign: q of 300 deg = {np.round(q_big, 6)} (w < 0); "
        f"canonical {np.round(canonical_quaternion(q_big), 6) + 0.0}"
    )
    intr = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
    length = ray_length_from_z([[0.0, 0.0]], [2.0], intr)[0]
    page.say(
        f"depth is z: at the corner pixel of 640 x 480, f = 525, z = 2 m is a {length:.3f} m ray "
        f"(|(x, y, 1)| = {length / 2:.4f})"
    )
    page.check("ray length by hand", abs(length - 2 * np.sqrt(1 + (319.5 / 525) ** 2 + (239.5 / 525) ** 2)), 1e-14)
    fov = intr.fov_x_deg
    page.say(
        f"field of view: 640 px at f = 525 spans {fov:.3f} deg edge to edge "
        f"(with W - 1: {np.degrees(2 * np.arctan(639 / 1050)):.3f} deg)"
    )
    page.check("fov_x == 2 atan(W / (2 fx))", abs(fov - np.degrees(2 * np.arctan(640 / 1050))), 1e-12)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    for part in (_euler, _interpolation, _centre, _resize, _sim3, _pose, _smaller):
        part(page)
    return page.done()
