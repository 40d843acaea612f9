"""Exercise 3.3 #1: "project the 20 iterations done before, generate the images, explain them".

The book never describes "20 iterations" (errata G6). Our reading: the 20 interpolation steps of
exercise 2.4 #4, the only earlier exercise that makes a sequence of transformations of a 3D model;
chapter 3 is what turns them into images. So for t = i / 19 the model is transformed by the Slerp
and by the Lerp quaternion and photographed by a fixed pinhole camera (eq. 3.8), 20 frames each.
Physical meaning. Each image is what the camera records of the model in that pose; equivalently
what a camera moving by the inverse motion records of a still model. The Slerp frames are a turntable
video at constant angular speed. The Lerp frames turn the same way as Nlerp but shrink the model by
|q_t|^2: in the image alone that cannot be told from a camera backing away to distance d / |q_t|^2
and coming back (a pinhole image cannot separate size from distance: K R (s X - c) = s K R (X - c / s));
only the depth tells, z scaled by |q_t|^2. (Rejected readings: 20 applications of the image rotation
of 2.4 #2, which needs no projection; 20 iterations of an undistortion solver, a later topic.)
camloop: ``quaternions.slerp`` / ``lerp``, ``render.renderer.Renderer`` (a moving camera), ``Scene.from_meshes``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.geometry.quaternions import lerp, quaternion_from_axis_angle, slerp
from pipeline.geometry.rotations import matrix_from_quaternion
from pipeline.geometry.transforms import transform_from
from pipeline.scene import Scene, SceneLight
from pipeline.textbook.common import (
    BACKGROUND,
    TOY_VIEW,
    Echo,
    Page,
    SectionResult,
    mosaic,
    new_figure,
    posed,
    small_camera,
    toy_mesh,
)

SECTION = "3.3.1"
TITLE = "Exercise 3.3 #1: images of the 20 interpolation steps"
EQUATIONS = ("3.8",)
FIGURES = ("3_3_1_twenty_frames.png",)
FRAMES = 20
# Only a camera-frame light: then moving the camera instead of the model gives the same picture.
HEADLIGHT = SceneLight(
    "directional", np.ones(3), 3.0, frame="camera", direction=np.array([0.0, 0.0, 1.0]), name="headlight"
)


def equivalent_camera(q: np.ndarray, T_world_cam: np.ndarray) -> tuple[np.ndarray, float]:
    """(pose, s): the camera that sees the still model as ``T_world_cam`` sees it turned and scaled by q.

    The model moved by M = [[s R, 0], [0, 1]] (R = R(q / |q|), s = |q|^2) seen from [[R_c, c], [0, 1]]
    gives camera points s R_c^T R (X - R^T c / s): the still model from the pose
    [[R^T R_c, R^T c / s], [0, 1]], with depths times s.
    """
    s = float(q @ q)
    R = matrix_from_quaternion(q / np.sqrt(s))
    return transform_from(R.T @ T_world_cam[:3, :3], R.T @ T_world_cam[:3, 3] / s), s


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    from pipeline.render.renderer import Renderer

    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    q1 = quaternion_from_axis_angle([0.3, 0.2, 1.0], np.radians(240.0))
    t = np.arange(FRAMES) / (FRAMES - 1)
    sequences = {"Slerp": slerp(q0, q1, t, shortest=False), "Lerp": lerp(q0, q1, t, shortest=False)}
    intr = small_camera(160, 120, fov_x_deg=30.0)
    toy = toy_mesh()
    scene = Scene.from_meshes([toy], intr, lights=[HEADLIGHT], background=BACKGROUND)
    frames: dict[str, list[np.ndarray]] = {}
    depths: dict[str, list[np.ndarray]] = {}
    with Renderer(scene, intr) as renderer:
        for name, qs in sequences.items():
            results = [renderer.render(equivalent_camera(q, TOY_VIEW)[0]) for q in qs]
            frames[name] = [r.color for r in results]
            depths[name] = [r.depth.astype(np.float64) * equivalent_camera(q, TOY_VIEW)[1] for r, q in zip(results, qs)]
    scales = np.array([q @ q for q in sequences["Lerp"]])
    page.say(
        f"Lerp frames: the model is scaled by |q_t|^2, down to {scales.min():.4f}; in the image that is the camera "
        f"backing away to {1 / scales.min():.2f} x its distance"
    )

    # The model moved, the camera still: one renderer per pose (the direct reading of the exercise).
    worst_pixels, worst_depth = 0.0, 0.0
    for name, k in (("Slerp", 6), ("Lerp", 9), ("Lerp", 15)):
        q = sequences[name][k]
        M = np.eye(4)
        M[:3, :3] = float(q @ q) * matrix_from_quaternion(q / np.linalg.norm(q))
        moved = Scene.from_meshes([posed(toy, M)], intr, lights=[HEADLIGHT], background=BACKGROUND)
        with Renderer(moved, intr) as renderer:
            direct = renderer.render(TOY_VIEW)
        seen = (direct.depth > 0) & (depths[name][k] > 0)
        worst_depth = max(worst_depth, float(np.abs(direct.depth[seen] - depths[name][k][seen]).max()))
        same = np.all(np.abs(direct.color.astype(int) - frames[name][k].astype(int)) <= 2, axis=2)
        worst_pixels = max(worst_pixels, 1 - same.mean())
    page.check("model moved vs camera moved: fraction of pixels that differ (3 frames)", worst_pixels, 0.01)
    page.check("... depth of the moved model == s x depth of the moving camera (m)", worst_depth, 1e-3)

    fig = new_figure(9.0, 3.3)
    ax = fig.subplots()
    ax.imshow(mosaic(frames["Slerp"] + frames["Lerp"], cols=10))
    ax.set_xticks([])
    h = intr.height + 2
    ax.set_yticks([h, 3 * h], ["Slerp", "Lerp"])
    fig.suptitle(
        "20 frames each: Slerp (top two rows, a turntable) and Lerp (bottom two: it shrinks, like a camera "
        "backing away)",
        fontsize=9,
    )
    page.figure(fig, FIGURES[0])
    return page.done()
