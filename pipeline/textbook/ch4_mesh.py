"""Book 4.3, meshes.

A mesh is vertices and triangles that share them: the surface itself, what a renderer draws and what
surface reconstruction produces. Here: four depth frames of the table fused into a truncated signed
distance field (TSDF, Curless and Levoy 1996; KinectFusion) on 1 cm voxels, the zero level set
extracted by marching cubes, and the mesh rendered by camloop beside the scene it came from.
camloop: ``reconstruct.tsdf.TSDFVolume`` (``dense``, ``integrate``, ``extract_mesh``),
``reconstruct.evaluate.SurfaceDistance``; ``camloop reconstruct`` does this for a whole sequence.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.geometry.camera import look_at
from pipeline.reconstruct.backproject import backproject_frames
from pipeline.reconstruct.evaluate import SurfaceDistance
from pipeline.reconstruct.tsdf import TSDFVolume
from pipeline.textbook.common import (
    BACKGROUND,
    TABLE_BOX,
    Echo,
    Page,
    SectionResult,
    default_scene,
    in_box,
    new_figure,
    render_colors,
    render_frames,
    show_images,
    small_camera,
    table_views,
)

SECTION = "4.3"
TITLE = "Meshes"
EQUATIONS = ()
FIGURES = ("4_3_mesh.png",)
VOXEL_M = 0.01
VIEW = look_at([0.3 - 1.2, 0.25 - 2.0, 1.7], [0.3, 0.25, 0.7])


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    scene = default_scene()
    intr = small_camera(320, 240, fov_x_deg=60.0)
    poses = table_views(4)
    depths, colors = render_frames(scene, intr, poses)
    volume = TSDFVolume.dense(TABLE_BOX[0], TABLE_BOX[1], VOXEL_M)
    for depth, color, T in zip(depths, colors, poses):
        volume.integrate(depth, intr, T, color)
    mesh = volume.extract_mesh(min_weight=1.0)
    page.say(
        f"TSDF: {volume.n_voxels} voxels of {VOXEL_M * 100:g} cm, {volume.nbytes / 1e6:.1f} MB; "
        f"mesh {len(mesh.vertices)} vertices, {len(mesh.faces)} triangles"
    )
    accuracy = SurfaceDistance(scene.world_mesh())(np.asarray(mesh.vertices))
    observed = backproject_frames(depths, intr, poses).points
    observed = observed[in_box(observed, TABLE_BOX)][::10]
    completeness = SurfaceDistance(mesh)(observed)
    page.say(
        f"accuracy (mesh vertices -> scene): median {np.median(accuracy) * 1000:.2f} mm, "
        f"p90 {np.percentile(accuracy, 90) * 1000:.2f} mm"
    )
    page.say(
        f"completeness (observed points -> mesh): median {np.median(completeness) * 1000:.2f} mm, "
        f"p90 {np.percentile(completeness, 90) * 1000:.2f} mm"
    )
    page.check(
        "accuracy: median distance of the mesh to the scene (m), under a fifth of a voxel",
        np.median(accuracy),
        VOXEL_M / 5,
    )
    page.check(
        "completeness: median distance of the observed points to the mesh (m)", np.median(completeness), VOXEL_M / 5
    )

    from pipeline.render.renderer import Renderer
    from pipeline.scene import Scene

    objects = Scene.from_meshes(
        [m for m in scene.meshes if m.name in ("table", "ball", "can", "vase")], intr, background=BACKGROUND
    )
    with Renderer(objects, intr) as renderer:
        truth = renderer.render(VIEW).color
    recon = render_colors([mesh], intr, [VIEW])[0]
    fig = new_figure(8.0, 3.2)
    show_images(
        fig,
        [truth, recon],
        ["the scene's meshes (table, ball, can, vase)", f"TSDF mesh from 4 depth frames, {VOXEL_M * 100:g} cm voxels"],
        cols=2,
    )
    page.figure(fig, FIGURES[0])
    return page.done()
