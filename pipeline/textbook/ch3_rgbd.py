"""Book 3.2, RGB-D cameras (only a heading in the book, errata G4).

An RGB-D camera is a colour camera and a depth camera rigidly mounted together; T_color_depth maps
depth-camera points into the colour camera (p_color = T_color_depth p_depth, docs/CONVENTIONS.md).
Depth is z along the depth camera's optical axis, per pixel. A structured-light or stereo sensor
measures disparity d = f b / z (focal length f in pixels, baseline b) in steps of a fraction of a
pixel, so depth comes in levels z_k = f b / (k s) that spread as z^2; its noise grows with z^2 too
(Nguyen et al. 2012: sigma_z = a + b (z - z0)^2 for the Kinect v1), and it drops pixels out of range
and at grazing angles.
camloop: ``geometry.rig.DepthRig``, ``scene.presets`` (``kinect_v1``), ``render.noise``
(``quantize_disparity``, ``disparity_levels``, ``axial_sigma``, ``add_axial_noise``,
``drop_out_of_range``); ``render.rig.SensorRenderer`` renders whole sensor sequences.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from pipeline.geometry.camera import Intrinsics, look_at
from pipeline.geometry.rig import DepthRig
from pipeline.geometry.transforms import transform_from
from pipeline.render.noise import add_axial_noise, axial_sigma, disparity_levels, drop_out_of_range, quantize_disparity
from pipeline.scene import Scene
from pipeline.scene.presets import DEPTH_SENSOR_PRESETS, NOISE_PRESETS
from pipeline.textbook.common import (
    Echo,
    Page,
    SectionResult,
    arrow3d,
    default_scene,
    default_view,
    new_figure,
    render_depths,
)

SECTION = "3.2"
TITLE = "RGB-D cameras"
EQUATIONS = ()
FIGURES = ("3_2_rgbd.png",)


def kinect_rig(width: int = 320, height: int = 240) -> DepthRig:
    """The kinect_v1 preset's rig at ``width x height``, both cameras pinhole (no lens distortion)."""
    d = DEPTH_SENSOR_PRESETS["kinect_v1"]
    depth = Intrinsics(d["width"], d["height"], d["fx"], d["fy"], d["cx"], d["cy"]).resized(width, height)
    color = Intrinsics(640, 480, 517.3, 516.5, 318.6, 255.3).resized(width, height)  # TUM fr1 RGB, pinhole part
    return DepthRig(color, depth, transform_from(np.eye(3), d["T_color_depth"]["translation"]))


def sensor_depth(clean: np.ndarray, rig: DepthRig, rng: np.random.Generator) -> np.ndarray:
    """The kinect_v1 noise chain on a clean depth image: disparity steps, axial noise, range."""
    noise = NOISE_PRESETS["kinect_v1"]
    q, ax, rg = noise["quantization"], noise["axial"], noise["range"]
    z = quantize_disparity(clean, rig.depth.fx, q["baseline"], q["subpixel"])
    z = add_axial_noise(z, rng, ax["a"], ax["b"], ax["z0"], ax["c"])
    return drop_out_of_range(z, rg["min"], rg["max"])


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    rig = kinect_rig()
    page.matrix("T_color_depth (kinect_v1 preset)", rig.T_color_depth, 3)
    noise = NOISE_PRESETS["kinect_v1"]
    q, ax = noise["quantization"], noise["axial"]
    f = rig.depth.fx
    levels = disparity_levels(f, q["baseline"], q["subpixel"], 1.9, 2.1)
    k = np.rint(f * q["baseline"] / (levels * q["subpixel"]))
    page.say(
        f"depth levels near 2 m (f = {f:.2f} px, b = {q['baseline']} m, s = {q['subpixel']} px): "
        f"{np.round(levels[:4], 4).tolist()} ..., step {np.diff(levels).mean() * 1000:.1f} mm "
        f"(z^2 s / (f b) = {4 * q['subpixel'] / (f * q['baseline']) * 1000:.1f} mm)"
    )
    page.check(
        "levels == f b / (k s) by hand (m)", np.abs(levels - f * q["baseline"] / (k * q["subpixel"])).max(), 1e-12
    )
    page.check(
        "quantize_disparity snaps 2.0 m onto a level (m)",
        np.abs(levels - quantize_disparity(np.full((1, 1), 2.0), f, q["baseline"], q["subpixel"])[0, 0]).min(),
        1e-12,
    )

    # A flat wall 2 m in front of the depth camera: the noise's sample std against sigma_z(2 m).
    wall = trimesh.creation.box(extents=(8.0, 6.0, 0.1))
    wall.apply_translation([0.0, 0.0, -0.05])
    T_wall_cam = look_at([0.0, 0.0, 2.0], [0.0, 0.0, 0.0], up=[0.0, 1.0, 0.0])
    wall_scene = Scene.from_meshes([wall], rig.depth)
    clean = render_depths(wall_scene, rig.depth, [T_wall_cam])[0].astype(np.float64)
    noisy = add_axial_noise(clean, np.random.default_rng(32), ax["a"], ax["b"], ax["z0"], ax["c"])
    residual = (noisy - clean)[clean > 0]
    sigma = float(axial_sigma(2.0, ax["a"], ax["b"], ax["z0"], ax["c"]))
    page.say(
        f"flat wall at 2 m: sample std {residual.std() * 1000:.3f} mm over {residual.size} px, "
        f"sigma_z(2 m) = {sigma * 1000:.3f} mm"
    )
    page.check(
        "sample std vs axial_sigma (relative; 5 standard errors)",
        abs(residual.std() / sigma - 1),
        5 / np.sqrt(2 * residual.size),
    )

    scene = default_scene()
    T_world_cam = default_view()
    from pipeline.render.renderer import Renderer

    with Renderer(scene, rig.color) as renderer:
        frame = renderer.render(T_world_cam)
    rgb, color = frame.color, frame.depth
    clean_d = render_depths(scene, rig.depth, [rig.T_world_depth(T_world_cam)])[0].astype(np.float64)
    sensor = sensor_depth(clean_d, rig, np.random.default_rng(320))
    dropped = np.mean((clean_d > 0) & (sensor == 0))
    page.say(
        f"default room: the sensor drops {dropped * 100:.1f} % of the depth pixels "
        "(beyond its 0.8-4 m range: the far walls)"
    )
    page.check(
        "colour and depth cameras see the same room (fraction with depth, both > 0.9)",
        min(np.mean(color > 0), np.mean(clean_d > 0)),
        0.9,
        at_least=True,
    )

    fig = new_figure(9.0, 5.0)
    axes = fig.subplots(2, 2)
    axes[0, 0].imshow(rgb)
    axes[0, 0].set_title("colour camera", fontsize=9)
    im = axes[0, 1].imshow(np.where(clean_d > 0, clean_d, np.nan), cmap="viridis", vmin=0.8, vmax=4.5)
    axes[0, 1].set_title("depth camera, exact z (m)", fontsize=9)
    fig.colorbar(im, ax=axes[0, 1], shrink=0.8)
    im = axes[1, 0].imshow(np.where(sensor > 0, sensor - clean_d, np.nan) * 1000, cmap="coolwarm", vmin=-40, vmax=40)
    axes[1, 0].set_title("sensor - exact (mm): steps and noise", fontsize=9)
    fig.colorbar(im, ax=axes[1, 0], shrink=0.8)
    for ax in axes.ravel()[:3]:
        ax.set_axis_off()
    axes[1, 1].remove()
    ax3 = fig.add_subplot(2, 2, 4, projection="3d")
    for T, colour, name in ((np.eye(4), "tab:orange", "colour"), (rig.T_color_depth, "tab:purple", "depth")):
        for col, axis_colour in zip(range(3), ("tab:red", "tab:green", "tab:blue")):
            arrow3d(ax3, T[:3, 3], 0.02 * T[:3, col], axis_colour, lw=1.5)
        ax3.text(*(T[:3, 3] + [0, -0.01, 0.0]), name, color=colour, fontsize=8)
    ax3.set(xlim=(-0.035, 0.01), ylim=(-0.02, 0.02), zlim=(0, 0.03), title="the rig (colour frame, m)")
    ax3.tick_params(labelsize=6)
    page.figure(fig, FIGURES[0])
    return page.done()
