"""Book 4.2, voxels.

Voxels are pixels in 3D: a regular grid of cubes of edge h, each occupied or not (or holding a value).
Regular and easy to index - voxel (i, j, k) = floor(p / h) - but memory grows as (1 / h)^3: halving the
voxel multiplies a dense grid by 8.
camloop: ``reconstruct.voxels.voxel_indices``, ``occupancy_from_points``, ``grid_bytes``,
``voxel_cubes_mesh`` (a mesh of the occupied cubes, rendered here), ``carve_free_space``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.geometry.camera import look_at
from pipeline.reconstruct.backproject import backproject_frames
from pipeline.reconstruct.voxels import grid_bytes, occupancy_from_points, voxel_cubes_mesh, voxel_indices
from pipeline.textbook.common import (
    TABLE_BOX,
    Echo,
    Page,
    SectionResult,
    default_scene,
    in_box,
    new_figure,
    render_colors,
    render_frames,
    small_camera,
    table_views,
)

SECTION = "4.2"
TITLE = "Voxels"
EQUATIONS = ()
FIGURES = ("4_2_voxels.png",)
SIZES_M = (0.08, 0.04, 0.02)
VIEW = look_at([0.3 - 1.3, 0.25 - 2.2, 1.9], [0.3, 0.25, 0.6])


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    scene = default_scene()
    intr = small_camera(320, 240, fov_x_deg=60.0)
    poses = table_views(4)
    depths, colors = render_frames(scene, intr, poses)
    cloud = backproject_frames(depths, intr, poses, colors)
    keep = in_box(cloud.points, TABLE_BOX)
    points = cloud.points[keep]
    grids = {}
    for h in SIZES_M:
        ijk = voxel_indices(points, h)
        by_hand = np.unique(np.floor(points / h).astype(np.int64), axis=0)
        grid = occupancy_from_points(ijk, h)
        grids[h] = grid
        page.say(
            f"h = {h * 100:g} cm: {grid.occupancy.sum()} occupied voxels in a {grid.shape} grid, "
            f"{grid_bytes(grid.shape)} bytes dense"
        )
        page.check(
            f"h = {h * 100:g} cm: occupied voxels == unique floor(p / h) by hand",
            abs(int(grid.occupancy.sum()) - len(by_hand)),
            0,
        )
        page.check(
            f"h = {h * 100:g} cm: grid_bytes == the dense array's nbytes",
            abs(grid_bytes(grid.shape) - grid.occupancy.nbytes),
            0,
        )
    extent = TABLE_BOX[1] - TABLE_BOX[0]
    hs = np.geomspace(0.005, 0.1, 12)
    mem = np.array([grid_bytes(np.ceil(extent / h).astype(int)) for h in hs])
    slope = np.polyfit(np.log(hs), np.log(mem), 1)[0]
    page.say(f"memory of a dense grid over the {extent.round(2).tolist()} m box vs h: log-log slope {slope:.3f}")
    page.check("memory ~ h^-3: |slope + 3|", abs(slope + 3), 0.1)

    images = []
    for h in SIZES_M:
        cubes = voxel_cubes_mesh(grids[h])
        cubes.visual.face_colors = [90, 150, 220, 255]
        images.append(render_colors([cubes], intr, [VIEW])[0])
    fig = new_figure(9.0, 4.6)
    gs = fig.add_gridspec(2, 3, height_ratios=(1.0, 0.9))
    for k, (h, image) in enumerate(zip(SIZES_M, images)):
        ax = fig.add_subplot(gs[0, k])
        ax.imshow(image)
        ax.set_title(f"h = {h * 100:g} cm: {grids[h].occupancy.sum()} voxels", fontsize=9)
        ax.set_axis_off()
    ax = fig.add_subplot(gs[1, :])
    ax.loglog(hs * 100, mem, "o-", label=f"dense grid over the table's box (slope {slope:.2f})")
    ax.loglog(hs * 100, mem[0] * (hs / hs[0]) ** -3, ":", color="k", label="h^-3")
    ax.set(xlabel="voxel edge h (cm)", ylabel="bytes")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    page.figure(fig, FIGURES[0])
    return page.done()
