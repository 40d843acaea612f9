"""Exercise 2.4 #4: Lerp, Nlerp and Slerp on a 3D model (the "nautilus").

Take a model and two orientations q0 (identity) and q1 (300 deg about z), and apply the 20
interpolants q_t, t = i / 19, to copies of the model placed 1 m from the axis. With the
un-normalised Lerp (eq. 2.4), q_t v q_t* = |q_t|^2 R(q_t / |q_t|) v: each copy is turned *and
scaled* by |q_t|^2 = 1 - 2 t (1 - t)(1 - q0 . q1), smallest at t = 1/2, and the shrinking, turning
copies curl into the spiral of a nautilus shell. Nlerp (2.5) removes the scale but bunches the
copies at the ends; Slerp (2.6) spaces them evenly. The book's answer C.1 #4 is empty (errata G9).
camloop: ``quaternions.lerp(..., shortest=False)`` (the formulas as printed, differences.md 2),
``nlerp``, ``slerp``, ``quaternion_rotate(q, v, unit=False)`` (the sandwich of any quaternion) and a
render of the copies (``Scene.from_meshes`` + ``Renderer``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from pipeline.geometry.camera import Intrinsics, look_at
from pipeline.geometry.quaternions import (
    lerp,
    nlerp,
    quaternion_conjugate,
    quaternion_from_axis_angle,
    quaternion_multiply,
    quaternion_rotate,
    slerp,
)
from pipeline.textbook.common import Echo, Page, SectionResult, new_figure, render_colors, show_images, toy_mesh

SECTION = "2.4.4"
TITLE = "Exercise 2.4 #4: Lerp, Nlerp, Slerp on a model (the nautilus)"
EQUATIONS = ("2.4", "2.5", "2.6")
FIGURES = ("2_4_4_nautilus.png",)
COPIES = 20
TOP_VIEW = look_at([0.3, -0.6, 3.2], [0.0, 0.0, 0.0], up=[0.0, 1.0, 0.0])


def copies(vertices: np.ndarray, quaternions: np.ndarray) -> list[np.ndarray]:
    """Vertices (V, 3) of each copy: the sandwich q [0, v] q* of every (unit or not) q (N, 4)."""
    return [quaternion_rotate(q, vertices, unit=False) for q in quaternions]


def _scale(original: np.ndarray, moved: np.ndarray) -> float:
    """Length ratio of the first edge (vertex 0 -> 1) of a copy to the model's."""
    return float(np.linalg.norm(moved[1] - moved[0]) / np.linalg.norm(original[1] - original[0]))


def _turn(original: np.ndarray, moved: np.ndarray) -> float:
    """Angle (rad) about +z from the model's centroid to the copy's (both off the z axis)."""
    a, b = original.mean(axis=0), moved.mean(axis=0)
    return float(np.arctan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1]))


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    q1 = quaternion_from_axis_angle([0.0, 0.0, 1.0], np.radians(300.0))
    t = np.arange(COPIES) / (COPIES - 1)
    model = toy_mesh()
    model.apply_scale(0.45)
    model.apply_translation([1.0, 0.0, 0.0])
    v = np.asarray(model.vertices)
    interpolants = {
        "Lerp": lerp(q0, q1, t, shortest=False),
        "Nlerp": nlerp(q0, q1, t, shortest=False),
        "Slerp": slerp(q0, q1, t, shortest=False),
    }
    moved = {name: copies(v, qs) for name, qs in interpolants.items()}

    d = q0 @ q1
    predicted = 1 - 2 * t * (1 - t) * (1 - d)
    scales = np.array([_scale(v, m) for m in moved["Lerp"]])
    page.say(
        f"q0 . q1 = {d:.6f}; Lerp copies scaled by |q_t|^2 from 1 down to {scales.min():.6f} at t = 9/19 "
        f"and 10/19 (the minimum (1 + q0 . q1) / 2 = {(1 + d) / 2:.6f} is at t = 1/2)"
    )
    page.check("Lerp copy scale vs |q_t|^2 = 1 - 2 t (1 - t)(1 - q0 . q1)", np.abs(scales - predicted).max(), 1e-14)
    q = interpolants["Lerp"][7]
    explicit = quaternion_multiply(quaternion_multiply(q, np.concatenate([[0.0], v[0]])), quaternion_conjugate(q))[1:]
    page.check(
        "quaternion_rotate(unit=False) vs the explicit Hamilton sandwich",
        np.abs(explicit - moved["Lerp"][7][0]).max(),
        1e-15,
    )
    turns = {name: np.unwrap([_turn(v, m) for m in ms]) for name, ms in moved.items()}
    steps = {name: np.degrees(np.diff(a)) for name, a in turns.items()}
    page.say(
        "turn between successive copies (deg): "
        + "; ".join(f"{name} {s.min():.2f} to {s.max():.2f}" for name, s in steps.items())
    )
    page.check("Slerp: every step turns 300 / 19 deg", np.abs(steps["Slerp"] - 300.0 / 19).max(), 1e-11)
    page.check("Nlerp: steps uneven (max - min, deg)", np.ptp(steps["Nlerp"]), 1.0, at_least=True)
    page.check("Nlerp and Lerp turn alike (same great circle)", np.abs(turns["Nlerp"] - turns["Lerp"]).max(), 1e-12)
    # scipy's Slerp takes the short way (-60 deg); the book's formula turns 300 deg at constant speed.
    theirs = Rotation.from_rotvec(np.radians(300.0) * t[:, None] * [0.0, 0.0, 1.0]).apply(v[0])
    page.check(
        "Slerp copies vs scipy from_rotvec(300 deg t about z)",
        np.abs(theirs - np.array([m[0] for m in moved["Slerp"]])).max(),
        1e-14,
    )

    intr = Intrinsics.from_fov(300, 300, 50.0)
    images = []
    for name in ("Lerp", "Nlerp", "Slerp"):
        meshes = []
        for vertices in moved[name]:
            copy = model.copy()
            copy.vertices = vertices
            meshes.append(copy)
        images.append(render_colors([trimesh.util.concatenate(meshes)], intr, [TOP_VIEW])[0])
    fig = new_figure(9.0, 3.3)
    show_images(
        fig,
        images,
        ["Lerp: turned and scaled by |q_t|^2", "Nlerp: unit, bunched at the ends", "Slerp: unit, evenly spaced"],
        cols=3,
        fontsize=10,
    )
    fig.suptitle(
        "20 copies of a model at q_t, t = 0 ... 1, q0 = identity, q1 = 300 deg about z (top view)", fontsize=10
    )
    page.figure(fig, FIGURES[0])
    return page.done()
