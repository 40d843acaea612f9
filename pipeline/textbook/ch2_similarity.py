"""Book 2.3, other 3D transformations: SE(3), scaling, Sim(3) (eq. 2.7-2.10).

SE(3) = [[R, t], [0, 1]] rotates, then translates (2.7) and keeps lengths. Scaling by s is
diag(s, s, s, 1) (2.8); it multiplies lengths by s, |L'| = s |L| (2.9, primes lost in the book,
errata E9). Scaling first, then SE(3), gives Sim(3) = [[s R, t], [0, 1]] (2.10) with s > 0 (the book
allows any real s, errata E10; camloop refuses s <= 0).
camloop: ``transforms.transform_from``, ``invert_transform``, ``compose``, ``sim3_from``, ``sim3_scale``,
``invert_sim3``, ``check_sim3_transform``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from pipeline.geometry.camera import look_at
from pipeline.geometry.rotations import matrix_from_axis_angle
from pipeline.geometry.transforms import (
    compose,
    invert_sim3,
    invert_transform,
    sim3_from,
    sim3_scale,
    transform_from,
    transform_points,
)
from pipeline.textbook.common import (
    Echo,
    Page,
    SectionResult,
    floor_mesh,
    new_figure,
    posed,
    render_colors,
    show_images,
    small_camera,
)

SECTION = "2.3"
TITLE = "SE(3), scaling and Sim(3)"
EQUATIONS = ("2.7", "2.8", "2.9", "2.10")
FIGURES = ("2_3_se3_sim3.png",)
VIEW = look_at([3.2, -3.0, 2.4], [0.6, 0.3, 0.0])


def cube(colour: tuple[int, int, int], size: float = 0.5) -> trimesh.Trimesh:
    """A cube of edge ``size`` with one corner at the origin (face colours)."""
    box = trimesh.creation.box(extents=(size, size, size))
    box.apply_translation([size / 2] * 3)
    box.visual.face_colors = [*colour, 255]
    return box


def edge_lengths(vertices: np.ndarray) -> np.ndarray:
    """(3,) lengths of the cube's three edges at its first corner (vertices in trimesh's box order)."""
    corner = vertices[0]
    return np.array([np.linalg.norm(vertices[k] - corner) for k in (1, 2, 4)])


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    R = matrix_from_axis_angle([0.0, 0.0, 1.0], np.radians(35.0))
    t = np.array([1.0, 0.4, 0.0])
    s = 1.8
    T = transform_from(R, t)  # eq. 2.7
    S = sim3_from(R, t, s)  # eq. 2.10
    page.matrix("Sim(3) [[s R, t], [0, 1]], s = 1.8", S, 4)
    scale = np.diag([s, s, s, 1.0])  # eq. 2.8
    page.check("eq. 2.10 == T @ diag(s, s, s, 1) (scale first, then SE(3))", np.abs(S - T @ scale).max(), 1e-15)
    box = cube((60, 120, 220))
    verts = np.asarray(box.vertices)
    L = edge_lengths(verts)
    page.check("SE(3) keeps lengths: max |L' - L|", np.abs(edge_lengths(transform_points(T, verts)) - L).max(), 1e-15)
    page.check(
        "eq. 2.9: |L'| = s |L| under Sim(3)", np.abs(edge_lengths(transform_points(S, verts)) - s * L).max(), 1e-15
    )
    page.check("sim3_scale recovers s", abs(sim3_scale(S) - s), 1e-15)
    page.check("invert_transform vs np.linalg.inv", np.abs(invert_transform(T) - np.linalg.inv(T)).max(), 1e-15)
    page.check("invert_sim3 vs np.linalg.inv", np.abs(invert_sim3(S) - np.linalg.inv(S)).max(), 1e-15)
    page.check("compose(S, inverse) == I", np.abs(compose(S, invert_sim3(S)) - np.eye(4)).max(), 1e-15)
    for bad in (0.0, -2.0):
        try:
            sim3_from(R, t, bad)
            page.say(f"sim3_from(R, t, {bad:g}) accepted")
            refused = 0.0
        except ValueError as err:
            page.say(f"sim3_from(R, t, {bad:g}) refused: {err}")
            refused = 1.0
        page.check(f"s = {bad:g} is refused (1 = yes; errata E10)", refused, 1.0, at_least=True)

    floor = floor_mesh(size=4.0, squares=8, z=0.0)
    original = cube((235, 235, 235))
    images = render_colors([floor, original, posed(cube((60, 120, 220)), T)], small_camera(), [VIEW])
    images += render_colors([floor, original, posed(cube((220, 110, 40)), S)], small_camera(), [VIEW])
    fig = new_figure(8.0, 3.2)
    show_images(
        fig, images, ["white cube -> SE(3): same size (blue)", "white cube -> Sim(3), s = 1.8 (orange)"], cols=2
    )
    page.figure(fig, FIGURES[0])
    return page.done()
