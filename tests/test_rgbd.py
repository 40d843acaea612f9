"""The RGB-D rig: depth from its own camera, aligned into colour, checked against the colour camera's
own depth and an independent ray-cast oracle; hole filling; the render job's sensor outputs."""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh
from scenes import write_small_room

from pipeline.errors import CamloopError
from pipeline.geometry.camera import Intrinsics, look_at, pixel_grid, project, unproject
from pipeline.geometry.rig import DepthRig
from pipeline.geometry.rotations import matrix_from_rotvec
from pipeline.geometry.transforms import invert_transform, transform_from
from pipeline.render.lens import LensResampler
from pipeline.render.rig import (
    align_depth_to_color,
    alignment_picture,
    fill_holes,
    occlusion_mask,
    save_alignment_picture,
)
from pipeline.scene import load_scene

COLOR = Intrinsics(320, 240, 260, 260, 159.5, 119.5)
T_WORLD_CAM = look_at([2.2, -1.2, 1.4], [0, 0.1, 0.5])
# A depth camera 2.5 cm to the left, slightly turned, with its own K (a Kinect-like rig).
T_COLOR_DEPTH = transform_from(matrix_from_rotvec([0.0, 0.01, 0.005]), [-0.025, 0.002, 0.001])


def rig_meshes() -> list[trimesh.Trimesh]:
    """A floor, a wall, three boxes and a ball: occlusions at several depths, creases, curvature."""
    floor = trimesh.creation.box(extents=[8, 8, 0.02])
    floor.apply_translation([0, 0, -0.01])
    wall = trimesh.creation.box(extents=[0.02, 8, 3])
    wall.apply_translation([-2.5, 0, 1.5])
    parts = [floor, wall]
    for centre, extents in (([0.3, -0.4, 0.3], [0.5, 0.4, 0.6]), ([-0.6, 0.5, 0.45], [0.3, 0.3, 0.9]),
                            ([0.8, 0.6, 0.15], [0.3, 0.3, 0.3])):
        box = trimesh.creation.box(extents=extents)
        box.apply_translation(centre)
        parts.append(box)
    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.3)
    ball.apply_translation([0.2, 0.5, 0.9])
    return parts + [ball]


def render_depths(meshes, color: Intrinsics, depth: Intrinsics, T_color_depth: np.ndarray,
                  depth_lens: LensResampler | None = None) -> tuple[np.ndarray, np.ndarray]:
    from pipeline.render.renderer import Renderer

    with Renderer(meshes, color) as rc, Renderer(meshes, depth_lens.render if depth_lens else depth) as rd:
        z_color = rc.render_depth(T_WORLD_CAM)
        z_depth = rd.render_depth(T_WORLD_CAM @ T_color_depth)
    if depth_lens is not None:
        z_depth = depth_lens.depth(z_depth)
    return z_color.astype(np.float64), z_depth


class Oracle:
    """Independent ground truth by ray casting (trimesh/embree): for every colour pixel, the surface
    its ray hits, whether that surface borders another (edge or crease), whether the depth camera
    sees it."""

    def __init__(self, meshes, color: Intrinsics, depth: Intrinsics, T_color_depth: np.ndarray):
        world = trimesh.util.concatenate(meshes)
        mesh_of_face = np.concatenate([np.full(len(m.faces), k) for k, m in enumerate(meshes)])
        R, C = T_WORLD_CAM[:3, :3], T_WORLD_CAM[:3, 3]
        dirs = unproject(pixel_grid(color.width, color.height), 1.0, color) @ R.T
        tri, ray, loc = world.ray.intersects_id(np.tile(C, (len(dirs), 1)), dirs, multiple_hits=False,
                                                return_locations=True)
        h, w = color.height, color.width
        z = np.zeros(len(dirs))
        z[ray] = (loc - C) @ R[:, 2]
        normal = np.zeros((len(dirs), 3))
        normal[ray] = world.face_normals[tri]
        label = np.full(len(dirs), -1)
        label[ray] = mesh_of_face[tri]
        self.z = z.reshape(h, w)
        normal, label = normal.reshape(h, w, 3), label.reshape(h, w)
        edge = np.zeros((h, w), dtype=bool)
        for a, b in (((slice(None), slice(0, -1)), (slice(None), slice(1, None))),
                     ((slice(0, -1), slice(None)), (slice(1, None), slice(None)))):
            with np.errstate(invalid="ignore"):
                jump = np.abs(self.z[a] - self.z[b]) > 0.02 * np.minimum(self.z[a], self.z[b])
            e = (label[a] != label[b]) | (np.einsum("ijk,ijk->ij", normal[a], normal[b]) < 0.999) | jump
            edge[a] |= e
            edge[b] |= e
        self.edge = edge
        # Seen by the depth camera: nothing nearer on the segment from its centre to the point,
        # and inside its image.
        T_world_depth = T_WORLD_CAM @ T_color_depth
        Cd = T_world_depth[:3, 3]
        seen = np.flatnonzero(z > 0)
        X = C + dirs[seen] * z[seen, None]
        v = X - Cd
        dist = np.linalg.norm(v, axis=1)
        tri2, ray2, loc2 = world.ray.intersects_id(np.tile(Cd, (len(v), 1)), v / dist[:, None],
                                                   multiple_hits=False, return_locations=True)
        first = np.full(len(v), np.inf)
        first[ray2] = np.linalg.norm(loc2 - Cd, axis=1)
        uv_d, _ = project(X, invert_transform(T_world_depth), depth)

        def in_view(margin: float) -> np.ndarray:
            return ((uv_d[:, 0] >= -0.5 - margin) & (uv_d[:, 0] <= depth.width - 0.5 + margin)
                    & (uv_d[:, 1] >= -0.5 - margin) & (uv_d[:, 1] <= depth.height - 0.5 + margin))

        occluded = np.zeros(h * w, dtype=bool)
        occluded[seen] = (first < dist - 0.005) | ~in_view(0.0)
        self.occluded = occluded.reshape(h, w)
        # Within a pixel of the depth image's border: seen or not depends on the last half pixel.
        border = np.zeros(h * w, dtype=bool)
        border[seen] = in_view(1.0) & ~in_view(-1.0)
        self.border = border.reshape(h, w)

    def near_edge(self, px: int) -> np.ndarray:
        return cv2.dilate(self.edge.astype(np.uint8), np.ones((2 * px + 1, 2 * px + 1), np.uint8)) > 0


@pytest.fixture(scope="module")
def meshes():
    return rig_meshes()


@pytest.mark.render
def test_aligned_depth_agrees_with_the_colour_cameras_depth_except_at_edges_and_disocclusions(meshes, tmp_path):
    depth_intr = Intrinsics(320, 240, 262, 262, 161.0, 118.0)
    z_color, z_depth = render_depths(meshes, COLOR, depth_intr, T_COLOR_DEPTH)
    aligned = align_depth_to_color(z_depth, depth_intr, COLOR, T_COLOR_DEPTH).astype(np.float64)
    oracle = Oracle(meshes, COLOR, depth_intr, T_COLOR_DEPTH)

    both = (aligned > 0) & (z_color > 0)
    diff = np.abs(aligned - z_color)
    assert both.sum() > 0.85 * (z_color > 0).sum()
    assert np.mean(diff[both] <= 1e-3) >= 0.99
    bad = both & (diff > 1e-3)
    assert (bad & ~oracle.near_edge(2)).sum() == 0            # disagreement only beside edges and creases
    # Disocclusions stay empty: pixels the depth camera cannot see are 0 unless beside an edge.
    occluded = oracle.occluded & (z_color > 0)
    assert occluded.sum() > 500
    clear = occluded & ~oracle.near_edge(1) & ~oracle.border
    assert np.mean(aligned[clear] == 0) >= 0.99
    # ... and the holes are the disocclusions (a few splat cracks aside).
    holes = (z_color > 0) & (aligned == 0)
    assert (holes & ~occluded).sum() <= 0.1 * holes.sum()
    # The picture of it (grey agree, red disagree, blue holes; dark blue: predicted disocclusions).
    path = save_alignment_picture(tmp_path / "alignment.png", aligned, z_color, 1e-3, occluded)
    picture = cv2.imread(str(path))[:, :, ::-1]
    assert picture.shape == (240, 320, 3)
    np.testing.assert_array_equal(picture, alignment_picture(aligned, z_color, 1e-3, occluded))
    assert occlusion_mask(z_color, COLOR, z_depth, depth_intr, T_COLOR_DEPTH)[clear].mean() > 0.95


@pytest.mark.render
def test_plain_nearest_splat_is_what_the_surfel_correction_improves(meshes):
    depth_intr = Intrinsics(320, 240, 262, 262, 161.0, 118.0)
    z_color, z_depth = render_depths(meshes, COLOR, depth_intr, T_COLOR_DEPTH)
    plain = align_depth_to_color(z_depth, depth_intr, COLOR, T_COLOR_DEPTH, subpixel=False)
    both = (plain > 0) & (z_color > 0)
    # Half a pixel of slope: most slanted pixels miss 1 mm without the correction.
    assert np.mean(np.abs(plain - z_color)[both] <= 1e-3) < 0.8


@pytest.mark.parametrize("distortion", [None, (0.08, -0.05, 0.001, 0.0005)], ids=["pinhole", "distorted"])
def test_identity_rig_reproduces_the_depth_image(distortion):
    rng = np.random.default_rng(0)
    intr = Intrinsics(64, 48, 50, 50, 31.5, 23.5, distortion=distortion)
    # A slanted plane (z grows with u) plus holes.
    u = np.arange(64)[None, :]
    depth = np.broadcast_to(1.0 + 0.02 * u, (48, 64)).copy()
    depth[rng.random((48, 64)) < 0.05] = 0.0
    aligned = align_depth_to_color(depth, intr, intr, np.eye(4))
    np.testing.assert_allclose(aligned, depth, rtol=1e-6, atol=0)


@pytest.mark.parametrize("subpixel", [True, False])
def test_zbuffer_keeps_the_nearest_of_two_points_landing_on_one_pixel(subpixel):
    # Pure 10 cm baseline, f = 100: a point at z shifts by f b / z = 10 / z pixels.
    intr = Intrinsics(40, 20, 100, 100, 19.5, 9.5)
    T = transform_from(np.eye(3), [0.1, 0.0, 0.0])
    depth = np.zeros((20, 40))
    depth[10, 10] = 1.0           # lands on u = 20
    depth[10, 15] = 2.0           # lands on u = 20 too (15 + 5)
    aligned = align_depth_to_color(depth, intr, intr, T, subpixel=subpixel)
    assert aligned[10, 20] == pytest.approx(1.0)
    assert np.count_nonzero(aligned) == 1


@pytest.mark.render
def test_alignment_honours_the_depth_cameras_distortion(meshes):
    depth_intr = Intrinsics(320, 240, 255, 255, 159.5, 119.5, distortion=(-0.2, 0.05, 0.0005, -0.0005, 0.0))
    lens = LensResampler.for_camera(depth_intr)
    z_color, z_depth = render_depths(meshes, COLOR, depth_intr, T_COLOR_DEPTH, lens)
    aligned = align_depth_to_color(z_depth, depth_intr, COLOR, T_COLOR_DEPTH)
    both = (aligned > 0) & (z_color > 0)
    assert np.mean(np.abs(aligned - z_color)[both] <= 1e-3) >= 0.98
    pinhole = Intrinsics(320, 240, 255, 255, 159.5, 119.5)
    wrong = align_depth_to_color(z_depth, pinhole, COLOR, T_COLOR_DEPTH)
    both_w = (wrong > 0) & (z_color > 0)
    assert np.mean(np.abs(wrong - z_color)[both_w] <= 1e-3) < 0.5     # ignoring it is visibly wrong


def test_rig_poses_the_depth_camera():
    scene_intr = Intrinsics(64, 48, 50, 50, 31.5, 23.5)
    rig = DepthRig(scene_intr, Intrinsics(32, 24, 25, 25, 15.5, 11.5), T_COLOR_DEPTH)
    T = look_at([1.0, 2.0, 0.5], [0, 0, 0])
    np.testing.assert_allclose(rig.T_world_depth(T), T @ T_COLOR_DEPTH)
    # The depth camera's centre is where T_color_depth puts it, seen from the colour camera.
    np.testing.assert_allclose(invert_transform(T) @ rig.T_world_depth(T)[:, 3], T_COLOR_DEPTH[:, 3], atol=1e-12)
    with pytest.raises(ValueError, match="rigid"):
        DepthRig(scene_intr, scene_intr, np.diag([1.0, 1.0, 1.1, 1.0]))


# ----------------------------------------------------------------------------- hole filling

def test_fill_holes_takes_the_farthest_or_nearest_neighbour_and_never_changes_measured_pixels():
    depth = np.array([[1.0, 0.0, 3.0],
                      [0.0, 0.0, 0.0],
                      [2.0, 0.0, 0.0]], dtype=np.float32)
    far = fill_holes(depth, "farthest")
    near = fill_holes(depth, "nearest")
    assert far[1, 1] == 3.0 and near[1, 1] == 1.0
    assert far[0, 1] == 3.0 and near[0, 1] == 1.0 and far[2, 2] == 0.0 and near[2, 2] == 0.0
    measured = depth > 0
    np.testing.assert_array_equal(far[measured], depth[measured])
    np.testing.assert_array_equal(fill_holes(depth, "farthest", iterations=2)[2, 2], 3.0)
    with pytest.raises(ValueError, match="size"):
        fill_holes(depth, size=4)


@pytest.mark.render
def test_hole_filling_closes_the_splat_cracks_of_a_low_resolution_depth_camera(meshes):
    from numpy.lib.stride_tricks import sliding_window_view

    depth_intr = Intrinsics(160, 120, 130, 130, 79.5, 59.5)             # half the colour resolution
    z_color, z_depth = render_depths(meshes, COLOR, depth_intr, T_COLOR_DEPTH)
    aligned = align_depth_to_color(z_depth, depth_intr, COLOR, T_COLOR_DEPTH)
    oracle = Oracle(meshes, COLOR, depth_intr, T_COLOR_DEPTH)
    cracks = (z_color > 0) & (aligned == 0) & ~oracle.occluded
    windows = sliding_window_view(np.pad(aligned, 1), (3, 3))
    for mode, pick in (("farthest", np.nanmax), ("nearest", np.nanmin)):
        filled = fill_holes(aligned, mode, 3)
        cracks_after = (z_color > 0) & (filled == 0) & ~oracle.occluded
        assert cracks.sum() > 300 and cracks_after.sum() < 0.05 * cracks.sum()
        # Each filled pixel holds the farthest (nearest) measured depth of its 3x3 window.
        new = (aligned == 0) & (filled > 0)
        neighbours = windows[new].reshape(-1, 9)
        expected = pick(np.where(neighbours > 0, neighbours, np.nan), axis=1)
        np.testing.assert_array_equal(filled[new], expected)


# ----------------------------------------------------------------------------- scene file and CLI

BASE_YAML = """\
meshes: [{path: room.ply}]
camera: {width: 96, height: 72, fx: 76.8}
trajectory:
  frames: 3
  keyframes:
    - {position: [2.0, 0.0, 0.8], look_at: [0, 0, 0.3]}
    - {position: [0.0, 2.0, 1.0], look_at: [0, 0, 0.3]}
"""


def small_room(folder: Path) -> None:
    write_small_room(folder)


def run_cli(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYOPENGL_PLATFORM="osmesa")
    return subprocess.run([sys.executable, "-m", "pipeline", *args], capture_output=True, text=True, env=env)


@pytest.mark.slow
def test_a_depth_sensor_pose_that_is_not_rigid_exits_2_with_one_line(tmp_path):
    small_room(tmp_path)
    scene = tmp_path / "scene.yaml"
    scene.write_text(BASE_YAML + "depth_sensor: {width: 64, height: 48, fx: 50, T_color_depth: "
                                 "[[1.1, 0, 0, 0.025], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}\n")
    result = run_cli("render", str(scene), "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "depth_sensor.T_color_depth: must be a rigid transform" in lines[0], lines
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("section, where", [
    ("{width: 64, height: 48, fx: 50, T_color_depth: {translation: [0.02, 0, 0], rotation_wxyz: [1, 0, 0, 0.3]}}",
     "depth_sensor.T_color_depth.rotation_wxyz: must be a unit quaternion"),
    ("{width: 64, height: 48, fx: 50, T_color_depth: {translaton: [0.02, 0, 0]}}",
     "depth_sensor.T_color_depth.translaton: unknown key (did you mean 'translation'?)"),
    ("{width: 64, fx: 50}", "depth_sensor.height: required key missing"),
    ("{preset: kinect}", "depth_sensor.preset: must be one of kinect_v1, realsense_d435"),
    ("{width: 64, height: 48, fx: 50, hole_filling: {mode: left}}", "depth_sensor.hole_filling.mode"),
    ("{width: 64, height: 48, fx: 20, distortion: [-0.9, 0, 0, 0]}", "depth_sensor.distortion: folds the image"),
])
def test_bad_depth_sensor_sections_name_the_key(tmp_path, section, where):
    small_room(tmp_path)
    scene = tmp_path / "scene.yaml"
    scene.write_text(BASE_YAML + f"depth_sensor: {section}\n")
    with pytest.raises(CamloopError, match="scene.yaml: " + where.replace("(", r"\(").replace(")", r"\)")
                       .replace("?", r"\?").replace("[", r"\[")):
        load_scene(scene)


def test_depth_sensor_presets_fill_the_section_and_rescale_exactly(tmp_path):
    small_room(tmp_path)
    scene = tmp_path / "scene.yaml"
    scene.write_text(BASE_YAML + "depth_sensor: {preset: kinect_v1, width: 320, height: 240}\n")
    loaded = load_scene(scene)
    rig, sensor = loaded.depth_rig, loaded.depth_sensor
    full = Intrinsics(640, 480, 591.1, 590.1, 331.0, 234.0)
    assert (rig.depth.fx, rig.depth.cx) == (full.resized(320, 240).fx, full.resized(320, 240).cx)
    np.testing.assert_allclose(rig.T_color_depth[:3, 3], [-0.025, 0, 0])
    assert sensor.preset == "kinect_v1"


def digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


SENSOR_YAML = BASE_YAML + """\
depth_sensor:
  width: 80
  height: 60
  fx: 66
  distortion: [0.05, -0.02, 0.0, 0.0]
  T_color_depth: {translation: [-0.025, 0.0, 0.0]}
"""


@pytest.mark.render
@pytest.mark.slow
def test_render_job_writes_raw_aligned_and_ground_truth_depth_and_resumes_to_the_same_bytes(tmp_path):
    from pipeline.formats.io import read_depth_png
    from pipeline.formats.sequence import read_sequence
    from pipeline.render.job import JOB_FILE, plan_render, render_sequence

    small_room(tmp_path)
    scene = tmp_path / "scene.yaml"
    scene.write_text(SENSOR_YAML + "noise: {preset: kinect_v1, seed: 7}\n")
    a = render_sequence(scene, tmp_path / "a", video=False)
    names = {p.name for p in a.iterdir()}
    assert {"rgb", "depth", "depth_gt", "depth_raw", "camera.json", "manifest.json"} <= names
    assert read_depth_png(a / "depth_raw" / "000000.png").shape == (60, 80)
    assert read_depth_png(a / "depth_gt" / "000000.png").shape == (72, 96)
    camera = json.loads((a / "camera.json").read_text())
    assert camera["depth_gt_dir"] == "depth_gt"
    assert camera["depth_sensor"]["width"] == 80 and camera["depth_sensor"]["depth_raw_dir"] == "depth_raw"
    assert camera["depth_sensor"]["T_color_depth"][0][3] == -0.025
    assert camera["noise"]["seed"] == 7 and camera["noise"]["preset"] == "kinect_v1"
    assert camera["noise"]["models"]["axial"] == {"a": 0.0012, "b": 0.0019, "z0": 0.4, "c": 0.0001}
    seq = read_sequence(a)
    assert seq.depth_rig.depth.width == 80 and seq.depth_rig.T_color_depth[0, 3] == -0.025
    assert len(seq.depth_gt_paths) == len(seq.depth_raw_paths) == 3
    manifest = json.loads((a / "manifest.json").read_text())
    assert "depth_raw/000002.png" in manifest["files"] and "depth_gt/000002.png" in manifest["files"]

    # Resume: frame 2 and the metadata missing, the job file present -> the same bytes.
    b = render_sequence(scene, tmp_path / "b", video=False)
    plan, _ = plan_render(scene, tmp_path / "elsewhere", video=False)
    for rel in ("rgb/000002.png", "depth/000002.png", "depth_raw/000002.png", "manifest.json", "camera.json"):
        (b / rel).unlink()
    (b / JOB_FILE).write_text(json.dumps(plan.job, indent=2, sort_keys=True) + "\n")
    render_sequence(scene, b, video=False, resume=True)
    assert digest(b) == digest(a)
    # Two worker processes: the same bytes again (noise depends on (seed, frame) only).
    c = render_sequence(scene, tmp_path / "c", video=False, workers=2)
    assert digest(c) == digest(a)


@pytest.mark.render
def test_without_noise_the_aligned_depth_matches_the_ground_truth_depth(tmp_path):
    from pipeline.formats.sequence import read_sequence
    from pipeline.render.job import render_sequence

    small_room(tmp_path)
    scene = tmp_path / "scene.yaml"
    scene.write_text(SENSOR_YAML.replace("width: 96, height: 72, fx: 76.8", "width: 192, height: 144, fx: 153.6")
                     .replace("width: 80\n  height: 60\n  fx: 66", "width: 192\n  height: 144\n  fx: 150"))
    seq = read_sequence(render_sequence(scene, tmp_path / "seq", video=False))
    for i in range(len(seq)):
        aligned, truth = seq.load_depth(i), seq.load_depth_gt(i)
        both = (aligned > 0) & (truth > 0)
        assert both.sum() > 0.8 * (truth > 0).sum()
        assert np.mean(np.abs(aligned - truth)[both] <= 1e-3) >= 0.97        # PNG steps of 0.2 mm


def test_kinect_room_example_scene_loads_with_its_presets():
    path = Path(__file__).resolve().parents[1] / "assets" / "kinect_room.yaml"
    if not path.is_file():
        pytest.skip("assets/kinect_room.yaml is not present")
    scene = load_scene(path)
    assert scene.depth_sensor.preset == "kinect_v1" and scene.noise.preset == "kinect_v1"
    assert scene.camera.has_distortion


def _panel_behind_the_room(folder: Path) -> None:
    """An open quad at x = -1.2 whose winding normal points -x: every camera of the path sees its back."""
    panel = trimesh.Trimesh([[-1.2, -1.5, 0.0], [-1.2, -1.5, 1.5], [-1.2, 1.5, 1.5], [-1.2, 1.5, 0.0]],
                            [[0, 1, 2], [0, 2, 3]], process=False)
    assert panel.face_normals[0][0] < -0.99
    panel.export(folder / "panel.ply")


@pytest.mark.slow
def test_cull_back_faces_culls_every_camera_of_a_sensor_scene_is_recorded_and_compare_agrees(tmp_path):
    from pipeline.cli.main import main
    from pipeline.compare.check import compare_sequence
    from pipeline.formats.sequence import read_sequence

    small_room(tmp_path)
    _panel_behind_the_room(tmp_path)
    scene = tmp_path / "scene.yaml"
    scene.write_text(SENSOR_YAML.replace("meshes: [{path: room.ply}]", "meshes: [{path: room.ply}, {path: panel.ply}]"))
    assert main(["render", str(scene), "--out", str(tmp_path / "two_sided"), "--no-video"]) == 0
    assert main(["render", str(scene), "--out", str(tmp_path / "culled"), "--no-video", "--cull-back-faces"]) == 0
    drawn, culled = read_sequence(tmp_path / "two_sided"), read_sequence(tmp_path / "culled")

    # Culled in every camera: where the two-sided render sees the panel, the culled one sees past it
    # (the floor behind, or nothing), in the colour camera's exact depth, the depth camera's own
    # image and the aligned depth alike.
    for load in ("load_depth_gt", "load_depth_raw", "load_depth"):
        for i in range(len(drawn)):
            z_drawn, z_culled = getattr(drawn, load)(i), getattr(culled, load)(i)
            panel = np.abs(z_culled - z_drawn) > 0.01
            assert panel.mean() > 0.05, (load, i)                       # the panel is in view
            farther = (z_culled[panel] > z_drawn[panel]) | (z_culled[panel] == 0)
            # (a few pixels on the panel's outline resample their neighbours differently)
            assert farther.mean() >= (1.0 if load == "load_depth_gt" else 0.98), (load, i)
            assert (z_culled[~panel] == z_drawn[~panel]).mean() > 0.99, (load, i)
    # Recorded as done, and compare (which leaves out back-face pixels of culled renders) agrees.
    assert culled.manifest["renderer"]["back_faces"] == "culled"
    assert culled.manifest["render_options"]["cull_back_faces"] is True
    # By default only what no camera sees first is culled: the closed room's back faces, not the panel's.
    assert drawn.manifest["renderer"]["back_faces"] == "per_mesh"
    assert drawn.manifest["renderer"]["culled_faces"] == ["back", "none"]
    for seq in (drawn, culled):
        report = compare_sequence(seq.root, pictures=0, write=False)
        assert report.agrees, report.reasons
        assert {c.depth_kind for c in report.checks} == {"gt", "aligned", "raw"}
    assert report.settings.back_faces == "culled"
    # The record matters: the same frames recorded as two-sided are caught missing the panel.
    misrecorded = tmp_path / "misrecorded"
    shutil.copytree(culled.root, misrecorded)
    manifest = json.loads((misrecorded / "manifest.json").read_text())
    manifest["renderer"].update(back_faces="drawn", culled_faces=["none", "none"])
    (misrecorded / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    report = compare_sequence(misrecorded, pictures=0, write=False)
    assert not report.agrees and set(report.summary.failed_kinds) == {"gt", "aligned", "raw"}
