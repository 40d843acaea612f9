"""Book 4.1, point clouds.

A point cloud is a set of points p_i in R^3 (with colours, normals). From a depth image: each pixel
with depth z gives p_cam = z K^-1 (u, v, 1) (eq. 3.4 read backwards), and the pose moves it into
the world, p_world = T_world_cam p_cam. Clouds of several frames fuse by simple union (the poses
put them in one frame). The book's chapter 4 introduction is cut off mid-sentence (errata G8).
camloop: ``reconstruct.backproject.backproject_frames`` (with colours), ``backproject_depth``,
``reconstruct.voxels.voxel_downsample``, ``reconstruct.evaluate.SurfaceDistance``, ``formats.ply``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.geometry.camera import project
from pipeline.geometry.transforms import invert_transform
from pipeline.reconstruct.backproject import backproject_frames
from pipeline.reconstruct.evaluate import SurfaceDistance
from pipeline.reconstruct.voxels import voxel_downsample
from pipeline.textbook.common import (
    TABLE_BOX,
    Echo,
    Page,
    SectionResult,
    default_scene,
    in_box,
    new_figure,
    render_frames,
    small_camera,
    table_views,
)

SECTION = "4.1"
TITLE = "Point clouds"
EQUATIONS = ("3.4",)
FIGURES = ("4_1_point_cloud.png",)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    scene = default_scene()
    intr = small_camera(320, 240, fov_x_deg=60.0)
    poses = table_views(4)
    depths, colors = render_frames(scene, intr, poses)
    cloud = backproject_frames(depths, intr, poses, colors)
    page.say(f"4 frames of {intr.width} x {intr.height}: {len(cloud.points)} points")
    # Each point goes back to its own pixel.
    worst = 0.0
    for f in range(len(poses)):
        mine = cloud.frame_index == f
        uv, _ = project(cloud.points[mine], invert_transform(poses[f]), intr)
        pix = cloud.pixel_index[mine]
        worst = max(worst, float(np.abs(uv - np.stack([pix % intr.width, pix // intr.width], axis=1)).max()))
    page.check("back-projected points re-project onto their pixels (px)", worst, 1e-9)
    by_hand = depths[0].reshape(-1)[cloud.pixel_index[cloud.frame_index == 0]]
    page.check(
        "their camera-frame z is the depth (eq. 3.4 backwards) (m)",
        np.abs((cloud.points[cloud.frame_index == 0] - poses[0][:3, 3]) @ poses[0][:3, 2] - by_hand).max(),
        1e-9,
    )
    keep = in_box(cloud.points, TABLE_BOX)
    points, point_colors = cloud.points[keep], cloud.colors[keep]
    distance = SurfaceDistance(scene.world_mesh())
    sample = points[:: max(1, len(points) // 20000)]
    d = distance(sample)
    page.say(
        f"{keep.sum()} points on and around the table; distance to the scene's mesh: median "
        f"{np.median(d) * 1000:.3f} mm, p99 {np.percentile(d, 99) * 1000:.3f} mm ({len(sample)} points)"
    )
    page.check("points lie on the scene's surfaces: median distance (m)", np.median(d), 5e-4)
    thin_points, _ = voxel_downsample(points, 0.01)
    page.say(f"voxel_downsample at 1 cm: {len(thin_points)} points")

    fig = new_figure(9.0, 4.2)
    show = np.random.default_rng(41).choice(len(points), size=min(15000, len(points)), replace=False)
    for k, (elev, azim) in enumerate(((25, -100), (60, -40))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        ax.scatter(*points[show].T, c=point_colors[show] / 255.0, s=0.5, depthshade=False)
        ax.set_box_aspect(np.ptp(points, axis=0))
        ax.view_init(elev=elev, azim=azim)
        ax.set_axis_off()
    fig.suptitle(f"fused cloud of 4 depth frames ({keep.sum()} points near the table), two views", fontsize=10)
    page.figure(fig, FIGURES[0])
    return page.done()
