"""Book 3.2.1, aligning depth to colour (only a heading in the book, errata G5).

Each depth pixel with z > 0 is back-projected in the depth camera (unproject), moved into the colour
camera (T_color_depth) and projected there (project); where several land on one colour pixel the
nearest wins (a z-buffer). Colour pixels that no depth pixel reaches are holes: surfaces the colour
camera sees but the depth camera, 2.5 cm away, does not (disocclusions at depth edges).
camloop: ``render.rig.align_depth_to_color`` (surfel splatting: exact on planes), ``occlusion_mask``,
``alignment_picture``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.rig import DepthRig
from pipeline.geometry.transforms import transform_from
from pipeline.render.rig import align_depth_to_color, alignment_picture, occlusion_mask
from pipeline.scene.presets import DEPTH_SENSOR_PRESETS
from pipeline.textbook.common import Echo, Page, SectionResult, default_scene, default_view, new_figure, render_depths

SECTION = "3.2.1"
TITLE = "Aligning depth to colour"
EQUATIONS = ()
FIGURES = ("3_2_1_alignment.png",)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    d = DEPTH_SENSOR_PRESETS["kinect_v1"]
    depth_intr = Intrinsics(d["width"], d["height"], d["fx"], d["fy"], d["cx"], d["cy"]).resized(320, 240)
    color_intr = Intrinsics(640, 480, 517.3, 516.5, 318.6, 255.3).resized(320, 240)
    rig = DepthRig(color_intr, depth_intr, transform_from(np.eye(3), d["T_color_depth"]["translation"]))
    scene = default_scene()
    T_world_cam = default_view()
    depth_d = render_depths(scene, depth_intr, [rig.T_world_depth(T_world_cam)])[0]
    direct = render_depths(scene, color_intr, [T_world_cam])[0].astype(np.float64)
    aligned = align_depth_to_color(depth_d, depth_intr, color_intr, rig.T_color_depth).astype(np.float64)
    both = (aligned > 0) & (direct > 0)
    err = np.abs(aligned - direct)[both]
    holes = (direct > 0) & (aligned == 0)
    occluded = occlusion_mask(direct, color_intr, depth_d, depth_intr, rig.T_color_depth)
    page.say(
        f"aligned vs the colour camera's own depth render: {both.sum()} pixels, median |dz| "
        f"{np.median(err) * 1000:.3f} mm, {np.mean(err <= 0.001) * 100:.1f} % within 1 mm"
    )
    page.say(
        f"holes: {holes.sum()} colour pixels get no depth; {np.sum(holes & occluded)} of them are surfaces "
        "the depth camera cannot see (outside its narrower view, or hidden from it)"
    )
    page.check("median |aligned - direct render| (m)", np.median(err), 5e-4)
    page.check("fraction of pixels within 1 mm", np.mean(err <= 0.001), 0.95, at_least=True)
    page.check(
        "holes the depth camera could see (fraction of the holes)",
        np.sum(holes & ~occluded) / max(1, holes.sum()),
        0.01,
    )

    picture = alignment_picture(aligned, direct, tol_m=0.001, occluded=occluded)
    fig = new_figure(9.0, 2.8)
    axes = fig.subplots(1, 3)
    axes[0].imshow(np.where(depth_d > 0, depth_d, np.nan), cmap="viridis")
    axes[0].set_title("depth camera's image", fontsize=9)
    axes[1].imshow(np.where(aligned > 0, aligned, np.nan), cmap="viridis")
    axes[1].set_title("aligned into the colour camera", fontsize=9)
    axes[2].imshow(picture)
    axes[2].set_title("grey agree (1 mm), blue holes,\ndark blue: the depth camera cannot see", fontsize=8)
    for ax in axes:
        ax.set_axis_off()
    page.figure(fig, FIGURES[0])
    return page.done()
