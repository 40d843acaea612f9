"""What other tools read from camloop's output, each reader mirrored from its own code.

The readers below follow the code they name, line by line for every key camloop writes:

- nerfstudio 1.1.5 (+30 commits, 50e0e3c7), nerfstudio/data/dataparsers/nerfstudio_dataparser.py
  (``Nerfstudio._generate_dataparser_outputs``, ``_load_3D_points``), nerfstudio/cameras/camera_utils.py
  (``auto_orient_and_center_poses``, ``rotation_matrix_between``, ``get_distortion_params``),
  nerfstudio/data/datasets/depth_dataset.py + data/utils/data_utils.py (``get_depth_image_from_path``);
- instant-ngp abe236ee, src/nerf_loader.cu (``load_nerf``, ``read_lens``, ``read_focal_length``),
  include/neural-graphics-primitives/nerf_loader.h (``nerf_matrix_to_ngp``, NERF_SCALE) and
  common_device.cuh (``image_pos``, the pinhole ray of ``uv_to_ray``);
- NICE-SLAM 7af15cc, src/utils/datasets.py (``Replica``, ``BaseDataset.__getitem__``), src/config.py
  (``load_config``), src/common.py (``get_rays``), configs/Replica/replica.yaml;
- SplaTAM da6bbcd, datasets/gradslam_datasets/replica.py and basedataset.py, configs/data/replica.yaml.
"""
from __future__ import annotations

import glob
import json
import re
from fractions import Fraction
from pathlib import Path

import cv2
import imageio.v3 as iio
import numpy as np
import pytest
import trimesh
import yaml
from PIL import Image
from scipy.spatial.transform import Rotation

from pipeline.cli.main import main
from pipeline.errors import CamloopError
from pipeline.formats import nerfstudio, replica, sequence
from pipeline.formats.io import DEPTH_SCALE, read_png
from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.conventions import GL_FLIP

ROOT = Path(__file__).resolve().parents[1]
NGP_NAME = "instant-ngp"
# Every key camloop's transforms.json holds, and who reads it (the readers mirrored below).
READERS = {
    "camera_model": {"nerfstudio"}, "fl_x": {"nerfstudio", NGP_NAME}, "fl_y": {"nerfstudio", NGP_NAME},
    "cx": {"nerfstudio", NGP_NAME}, "cy": {"nerfstudio", NGP_NAME}, "w": {"nerfstudio", NGP_NAME},
    "h": {"nerfstudio", NGP_NAME}, "k1": {"nerfstudio", NGP_NAME}, "k2": {"nerfstudio", NGP_NAME},
    "k3": {"nerfstudio"}, "p1": {"nerfstudio", NGP_NAME}, "p2": {"nerfstudio", NGP_NAME},
    "orientation_override": {"nerfstudio"}, "ply_file_path": {"nerfstudio"}, "frames": {"nerfstudio", NGP_NAME},
    "integer_depth_scale": {NGP_NAME}, "aabb_scale": {NGP_NAME},
}
FRAME_READERS = {"file_path": {"nerfstudio", NGP_NAME}, "transform_matrix": {"nerfstudio", NGP_NAME},
                 "depth_file_path": {"nerfstudio"}, "depth_path": {NGP_NAME}}


# ============================================================================================ fixtures
def intrinsics(distortion=None) -> Intrinsics:
    return Intrinsics(64, 48, 52.0, 53.0, 31.25, 23.75, distortion=distortion)


def smooth_frames(n: int, intr: Intrinsics, seed: int):
    """Colour gradients (JPEG-friendly) and depths from 0.3 to 12 m with holes, a 1 m tie and > 10 m pixels."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:intr.height, 0:intr.width]
    colors, depths = [], []
    for i in range(n):
        rgb = np.stack([u * 255 / intr.width, v * 255 / intr.height, np.full(u.shape, 40.0 * i)], axis=-1)
        colors.append(np.clip(rgb, 0, 255).astype(np.uint8))
        z = rng.uniform(0.3, 6.0, u.shape)
        z[:2, :4] = 0.0          # no surface
        z[2, :3] = 1.0           # raw 5000: Replica's 6553.5 is a tie, rounded up
        z[3, :3] = 11.0          # beyond Replica's 10 m
        depths.append(z)
    return colors, depths


def write_sequence(root: Path, n: int = 4, seed: int = 0, intr: Intrinsics | None = None, cloud=None):
    intr = intr or intrinsics()
    writer = sequence.SequenceWriter(root, intr)
    colors, depths = smooth_frames(n, intr, seed)
    for i in range(n):
        writer.write_frame(i, colors[i], depths[i])
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    T[:, :3, 3] = np.random.default_rng(seed).uniform(-2, 2, (n, 3))
    writer.finish(np.arange(n) / 30.0, T, scene_text="meshes: []\n", seed=seed, point_cloud=cloud)
    return sequence.read_sequence(root)


def back_project(seq, i: int) -> np.ndarray:
    """camloop's truth: the stored depth of frame i back-projected into the world, (H, W, 3)."""
    intr = seq.intrinsics
    v, u = np.mgrid[0:intr.height, 0:intr.width]
    z = read_png(seq.depth_paths[i]) / seq.depth_scale     # float64, not the float32 of load_depth
    p_cam = np.stack([(u - intr.cx) / intr.fx * z, (v - intr.cy) / intr.fy * z, z], axis=-1)
    T = seq.T_world_cam[i]
    return p_cam @ T[:3, :3].T + T[:3, 3]


def textured_quad(seed: int = 0) -> trimesh.Trimesh:
    """A 2 x 1 m quad in z = 0 whose texture is red on its left half (x < 0) and blue on the right."""
    image = np.zeros((8, 16, 3), dtype=np.uint8)
    image[:, :8] = (255, 0, 0)
    image[:, 8:] = (0, 0, 255)
    vertices = np.array([[-1, -0.5, 0], [1, -0.5, 0], [1, 0.5, 0], [-1, 0.5, 0]], dtype=np.float64)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float64)
    visual = trimesh.visual.TextureVisuals(uv=uv, material=trimesh.visual.material.PBRMaterial(
        baseColorTexture=Image.fromarray(image)))
    return trimesh.Trimesh(vertices, [[0, 1, 2], [0, 2, 3]], visual=visual, process=False)


# ======================================================================== nerfstudio, mirrored
def _rotation_matrix_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    v = np.cross(a, b)
    if np.sum(np.abs(v)) < 1e-6:
        v = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 1e-6 else [0, 1.0, 0])
    v = v / np.linalg.norm(v)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    theta = np.arccos(np.clip(np.dot(a, b), -1, 1))
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * (K @ K)


def _auto_orient_and_center_poses(poses: np.ndarray, method: str, center_method: str):
    translation = poses[:, :3, 3].mean(axis=0) if center_method == "poses" else np.zeros(3)
    if method == "up":
        up = poses[:, :3, 1].mean(axis=0)
        rotation = _rotation_matrix_between(up / np.linalg.norm(up), np.array([0.0, 0, 1]))
        transform = np.concatenate([rotation, rotation @ -translation[:, None]], axis=1)
    elif method == "none":
        transform = np.eye(4)[:3]
        transform[:, 3] = -translation
    else:
        raise NotImplementedError(method)   # pca / vertical: not reached by camloop's files
    return transform @ poses, transform


def nerfstudio_parse(path: Path, *, depth_unit_scale_factor: float = 1e-3, orientation_method: str = "up",
                     load_3D_points: bool = False) -> dict:
    """NerfstudioDataParserConfig's defaults (center_method "poses", auto_scale_poses, scale_factor 1)."""
    meta = json.loads(path.read_text())
    data_dir = path.parent
    distort_fixed = any(k in meta for k in ["k1", "k2", "k3", "p1", "p2", "distortion_params"])
    assert all(k in meta for k in ("fl_x", "fl_y", "cx", "cy", "h", "w")) and distort_fixed
    fnames = [data_dir / f["file_path"] for f in meta["frames"]]
    frames = [meta["frames"][k] for k in np.argsort([str(f) for f in fnames])]   # sorted by file name
    poses = np.array([np.array(f["transform_matrix"]) for f in frames])
    depth_files = [data_dir / f["depth_file_path"] for f in frames if "depth_file_path" in f]
    assert len(depth_files) in (0, len(frames))
    method = meta["orientation_override"] if "orientation_override" in meta else orientation_method
    poses, transform = _auto_orient_and_center_poses(poses.astype(np.float32), method, "poses")
    scale = 1.0 / float(np.max(np.abs(poses[:, :3, 3])))
    poses[:, :3, 3] *= scale
    out = {
        "poses": poses, "transform": transform, "scale": scale, "files": [str(f) for f in fnames],
        "fx": float(meta["fl_x"]), "fy": float(meta["fl_y"]), "cx": float(meta["cx"]), "cy": float(meta["cy"]),
        "width": int(meta["w"]), "height": int(meta["h"]), "perspective": meta["camera_model"] in ("PINHOLE", "OPENCV"),
        # get_distortion_params(k1, k2, k3, k4, p1, p2)
        "distortion": [float(meta.get(k, 0.0)) for k in ("k1", "k2", "k3", "k4", "p1", "p2")],
        # DepthDataset.get_metadata: depth_unit_scale_factor (the command line's) * dataparser_scale
        "depths": [cv2.imread(str(f), cv2.IMREAD_ANYDEPTH).astype(np.float32) * depth_unit_scale_factor * scale
                   for f in depth_files],
    }
    if load_3D_points and "ply_file_path" in meta:
        cloud = trimesh.load(data_dir / meta["ply_file_path"])    # stands in for open3d.io.read_point_cloud
        points = np.concatenate([cloud.vertices, np.ones((len(cloud.vertices), 1))], axis=1) @ transform.T
        out["points3D_xyz"] = points * scale
        out["points3D_rgb"] = (np.asarray(cloud.colors)[:, :3] / 255.0 * 255).astype(np.uint8)
    return out


def test_every_key_of_transforms_json_is_read_by_a_tool(tmp_path):
    seq = write_sequence(tmp_path / "seq", cloud=(np.zeros((3, 3)), np.zeros((3, 3), np.uint8)))
    data = json.loads((seq.root / "transforms.json").read_text())
    assert set(data) <= set(READERS), set(data) - set(READERS)
    for frame in data["frames"]:
        assert set(frame) == set(FRAME_READERS)
    assert "depth_unit_scale_factor" not in data   # nerfstudio takes it from its command line only
    assert data["orientation_override"] == "none" and data["ply_file_path"] == "scene_points.ply"
    assert data["integer_depth_scale"] == 1.0 / DEPTH_SCALE


def test_nerfstudio_reads_metres_only_with_the_readme_flag(tmp_path):
    seq = write_sequence(tmp_path / "seq")
    path = seq.root / "transforms.json"
    readme = (ROOT / "README.md").read_text()
    assert "--depth-unit-scale-factor 0.0002" in readme
    for factor, ratio in ((0.0002, 1.0), (1e-3, 5.0)):   # 1e-3: nerfstudio's default, 5x too far
        parsed = nerfstudio_parse(path, depth_unit_scale_factor=factor)
        for i in range(len(seq)):
            metres = parsed["depths"][i] / parsed["scale"]
            np.testing.assert_allclose(metres, ratio * seq.load_depth(i), rtol=2e-6, atol=1e-7)


def test_nerfstudio_poses_and_intrinsics_are_camloops_truth(tmp_path):
    intr = intrinsics(distortion=(-0.1, 0.02, 0.001, -0.002, 0.005))
    seq = write_sequence(tmp_path / "seq", intr=intr)
    parsed = nerfstudio_parse(seq.root / "transforms.json")
    assert parsed["files"] == [str(p) for p in seq.rgb_paths]      # its sort keeps camloop's order
    np.testing.assert_array_equal(parsed["transform"][:, :3], np.eye(3))   # "none": no rotation
    # Undo the centring and scaling: the OpenGL pose of the truth, to float32.
    T_gl = parsed["poses"].astype(np.float64)
    T_gl[:, :3, 3] = T_gl[:, :3, 3] / parsed["scale"] - parsed["transform"][:, 3]
    T_cv = np.concatenate([T_gl, np.tile([[[0, 0, 0, 1.0]]], (len(seq), 1, 1))], axis=1) @ GL_FLIP
    np.testing.assert_allclose(T_cv, seq.T_world_cam, atol=2e-6)
    assert parsed["perspective"]
    assert (parsed["fx"], parsed["fy"], parsed["cx"] - 0.5, parsed["cy"] - 0.5) == (intr.fx, intr.fy, intr.cx, intr.cy)
    assert (parsed["width"], parsed["height"]) == (intr.width, intr.height)
    assert parsed["distortion"] == [-0.1, 0.02, 0.005, 0.0, 0.001, -0.002]   # k1 k2 k3 k4 p1 p2


def test_nerfstudios_default_orientation_tilts_the_default_scene_and_the_override_stops_it():
    from pipeline.geometry.conventions import opengl_from_opencv
    from pipeline.scene import load_scene, trajectory_from_spec

    scene = load_scene(ROOT / "assets" / "default" / "scene.yaml")
    T = trajectory_from_spec(scene.trajectory, frames=None, seed=0, fps=None).T_world_cam
    poses = opengl_from_opencv(T).astype(np.float32)
    _, transform = _auto_orient_and_center_poses(poses, "up", "poses")
    tilt = np.degrees(np.arccos(np.clip(transform[2, 2], -1, 1)))
    assert 9.0 < tilt < 9.3            # the 9.1 degrees
    _, transform = _auto_orient_and_center_poses(poses, "none", "poses")
    np.testing.assert_array_equal(transform[:, :3], np.eye(3))


def test_splatfacto_points_land_where_the_cameras_see_them(tmp_path):
    points = np.random.default_rng(3).uniform(-3, 3, (500, 3))
    colors = np.random.default_rng(4).integers(0, 256, (500, 3), dtype=np.uint8)
    seq = write_sequence(tmp_path / "seq", cloud=(points, colors))
    parsed = nerfstudio_parse(seq.root / "transforms.json", load_3D_points=True)
    np.testing.assert_array_equal(parsed["points3D_rgb"], colors)
    # The same transform and scale as the poses: camera-frame coordinates agree with camloop's.
    for i in range(len(seq)):
        pose = parsed["poses"][i].astype(np.float64)
        p_cam_ns = (parsed["points3D_xyz"] - pose[:, 3]) @ pose[:, :3] / parsed["scale"]
        T = seq.T_world_cam[i]
        p_cam = (points - T[:3, 3]) @ T[:3, :3]
        np.testing.assert_allclose(p_cam_ns * [1, -1, -1], p_cam, atol=5e-5)   # nerfstudio poses are float32


# ======================================================================== instant-ngp, mirrored
NERF_SCALE = 0.33


def ngp_parse(path: Path) -> dict:
    """load_nerf for one transforms.json: lens, focal length, depth and the nerf -> ngp matrices."""
    j = json.loads(path.read_text())
    scale, offset = j.get("scale", NERF_SCALE), np.array(j.get("offset", [0.5, 0.5, 0.5]), dtype=np.float64)
    depth_scale = j.get("integer_depth_scale", -1.0)
    params, mode = [0.0] * 4, "perspective"
    for name, idx in (("k1", 0), ("k2", 1), ("k3", 2), ("k4", 3), ("p1", 2), ("p2", 3)):   # read_lens
        if name in j:
            params[idx] = j[name]
            mode = "opencv" if params[idx] != 0 else mode
    frames = []
    for frame in sorted(j["frames"], key=lambda f: f["file_path"]):
        m = np.array(frame["transform_matrix"], dtype=np.float64)[:3, :4].copy()
        m[:, 1] *= -1
        m[:, 2] *= -1
        m[:, 3] = m[:, 3] * scale + offset
        m = m[[1, 2, 0]]                        # cycle axes xyz <- yzx
        depth = None
        if depth_scale > 0 and "depth_path" in frame:
            raw = cv2.imread(str(path.parent / frame["depth_path"]), cv2.IMREAD_UNCHANGED)
            depth = raw.astype(np.float64) * depth_scale * scale    # set_training_image(..., depth_scale * scale)
        frames.append((m, depth))
    return {"params": params, "mode": mode, "pp": (j["cx"] / j["w"], j["cy"] / j["h"]),
            "focal": (j["fl_x"], j["fl_y"]), "res": (j["w"], j["h"]), "aabb_scale": j.get("aabb_scale", 1),
            "scale": scale, "offset": offset, "frames": frames}


def test_instant_ngp_back_projects_every_pixel_onto_camloops_points(tmp_path):
    seq = write_sequence(tmp_path / "seq")
    ngp = ngp_parse(seq.root / "transforms.json")
    assert ngp["mode"] == "perspective"
    (w, h), (fx, fy), (ppx, ppy) = ngp["res"], ngp["focal"], ngp["pp"]
    v, u = np.mgrid[0:h, 0:w]
    # image_pos: pixel (u, v) covers uv in [u, u + 1) / w, so its centre is uv = (u + 0.5) / w.
    dirs = np.stack([((u + 0.5) / w - ppx) * w / fx, ((v + 0.5) / h - ppy) * h / fy, np.ones(u.shape)], axis=-1)
    for i, (m, depth) in enumerate(ngp["frames"]):
        # target_depth = |d| * depth with d's camera z = 1: the PNG holds z, as camloop's does.
        p_ngp = m[:, 3] + (dirs @ m[:, :3].T) * depth[..., None]
        p_nerf = ((p_ngp - ngp["offset"]) / ngp["scale"])[..., [2, 0, 1]]
        # 5e-8 (at 12 m): groundtruth.txt, the truth here, keeps 9 decimals; transforms.json every bit.
        np.testing.assert_allclose(p_nerf, back_project(seq, i), rtol=0, atol=5e-8)


def test_instant_ngp_reads_k1_k2_p1_p2_and_drops_k3(tmp_path):
    intr = intrinsics(distortion=(-0.1, 0.02, 0.001, -0.002, 0.05))
    seq = write_sequence(tmp_path / "seq", intr=intr)
    data = json.loads((seq.root / "transforms.json").read_text())
    ngp = ngp_parse(seq.root / "transforms.json")
    assert ngp["mode"] == "opencv" and ngp["params"] == [-0.1, 0.02, 0.001, -0.002]
    # k3 shares p1's slot, which p1 (always written) overwrites; without p1 it would be read as p1.
    del data["p1"]
    (seq.root / "t2.json").write_text(json.dumps(data))
    assert ngp_parse(seq.root / "t2.json")["params"][2] == 0.05


def test_instant_ngp_aabb_holds_the_scene_points_and_the_cameras(tmp_path):
    points = np.array([[4.0, -1, 0.5], [-2.0, 3.5, 2.0]])
    seq = write_sequence(tmp_path / "seq", cloud=(points, np.zeros((2, 3), np.uint8)))
    ngp = ngp_parse(seq.root / "transforms.json")
    assert ngp["aabb_scale"] == 4          # 4 m * 0.33 = 1.32 > 1 / 2, <= 4 / 2
    inside = np.concatenate([points, seq.T_world_cam[:, :3, 3]]) * ngp["scale"]
    assert np.all(np.abs(inside) <= ngp["aabb_scale"] / 2)
    assert nerfstudio.ngp_aabb_scale([[0.1, 0.2, -0.3]]) == 1
    assert nerfstudio.ngp_aabb_scale([[1000.0, 0, 0]]) == 128


# ============================================================================ the scene point cloud
def test_surface_points_are_seeded_on_the_surfaces_and_take_the_texture(tmp_path):
    quad = textured_quad()
    T = np.eye(4)
    T[:3, 3] = [0.5, 0.0, 2.0]
    points, colors = nerfstudio.sample_surface_points([(quad, T)], count=4000, seed=5)
    again = nerfstudio.sample_surface_points([(quad, T)], count=4000, seed=5)
    other = nerfstudio.sample_surface_points([(quad, T)], count=4000, seed=6)
    assert np.array_equal(points, again[0]) and np.array_equal(colors, again[1])
    assert not np.array_equal(points, other[0])
    assert np.all(np.abs(points[:, 2] - 2.0) <= 1e-12)
    assert np.all(np.abs(points[:, 0] - 0.5) <= 1) and np.all(np.abs(points[:, 1]) <= 0.5)
    left, right = points[:, 0] < 0.5 - 0.2, points[:, 0] > 0.5 + 0.2   # away from the texel seam
    assert np.all(colors[left] == (255, 0, 0)) and np.all(colors[right] == (0, 0, 255))
    assert 0.45 < left.mean() / (left.mean() + right.mean()) < 0.55    # uniform over the area


def test_surface_points_take_vertex_and_material_colours_and_none_without_area():
    box = trimesh.creation.box(extents=[1, 1, 1])
    box.visual.vertex_colors = [200, 60, 40, 255]
    plain = trimesh.creation.box(extents=[1, 1, 1])
    plain.apply_translation([5, 0, 0])
    points, colors = nerfstudio.sample_surface_points([(box, np.eye(4)), (plain, np.eye(4))], count=2000, seed=0)
    on_box = points[:, 0] < 2.5
    assert np.all(np.abs(colors[on_box].astype(int) - [200, 60, 40]) <= 1)
    assert np.all(colors[~on_box] == (218, 218, 218))     # the renderer's light grey
    flat = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]], process=False)
    assert nerfstudio.sample_surface_points([(flat, np.eye(4))]) is None
    with pytest.raises(ValueError, match="count"):
        nerfstudio.sample_surface_points([(box, np.eye(4))], count=0)


# ====================================================================== Replica: NICE-SLAM, SplaTAM
def nice_slam_load_config(path: str, default_path: str | None = None) -> dict:
    """src/config.py load_config (inherit_from relative to the working folder, NICE-SLAM's root)."""
    special = yaml.full_load(Path(path).read_text())
    inherit = special.get("inherit_from")
    if inherit is not None:
        cfg = nice_slam_load_config(inherit, default_path)
    elif default_path is not None:
        cfg = yaml.full_load(Path(default_path).read_text())
    else:
        cfg = {}

    def update(d1, d2):
        for k, v in d2.items():
            if k not in d1:
                d1[k] = {}
            if isinstance(v, dict):
                update(d1[k], v)
            else:
                d1[k] = v
    update(cfg, special)
    return cfg


def nice_slam_replica(cfg: dict) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """datasets.Replica + BaseDataset.__getitem__: (colour (H, W, 3) in [0, 1], depth metres, c2w OpenGL)."""
    folder = cfg["data"]["input_folder"]
    color_paths = sorted(glob.glob(f"{folder}/results/frame*.jpg"))
    depth_paths = sorted(glob.glob(f"{folder}/results/depth*.png"))
    lines = Path(f"{folder}/traj.txt").read_text().splitlines(keepends=True)
    out = []
    for i in range(len(color_paths)):
        c2w = np.array(list(map(float, lines[i].split()))).reshape(4, 4)
        c2w[:3, 1] *= -1
        c2w[:3, 2] *= -1
        color = cv2.cvtColor(cv2.imread(color_paths[i]), cv2.COLOR_BGR2RGB) / 255.0
        depth = cv2.imread(depth_paths[i], cv2.IMREAD_UNCHANGED).astype(np.float32) / cfg["cam"]["png_depth_scale"]
        out.append((color, depth * cfg["scale"], c2w))
    return out


def nice_slam_points(cfg: dict, depth: np.ndarray, c2w: np.ndarray) -> np.ndarray:
    """src/common.py get_rays: ((i - cx) / fx, -(j - cy) / fy, -1) rotated by c2w; the point at depth."""
    cam = cfg["cam"]
    j, i = np.mgrid[0:cam["H"], 0:cam["W"]].astype(np.float64)
    dirs = np.stack([(i - cam["cx"]) / cam["fx"], -(j - cam["cy"]) / cam["fy"], -np.ones(i.shape)], axis=-1)
    return c2w[:3, 3] + (dirs @ c2w[:3, :3].T) * depth[..., None].astype(np.float64)


def natsort_key(path: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path)]


def splatam_replica(config_path: Path, folder: Path) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """ReplicaDataset + GradSLAMDataset (relative_pose: the first pose is the identity)."""
    params = yaml.full_load(config_path.read_text())["camera_params"]
    colors = sorted(glob.glob(f"{folder}/results/frame*.jpg"), key=natsort_key)
    depths = sorted(glob.glob(f"{folder}/results/depth*.png"), key=natsort_key)
    lines = (folder / "traj.txt").read_text().splitlines()
    poses = [np.array(list(map(float, line.split()))).reshape(4, 4) for line in lines[:len(colors)]]
    first_inv = np.linalg.inv(poses[0])
    scale = params["png_depth_scale"]
    return [(np.asarray(iio.imread(c), dtype=float), np.asarray(iio.imread(d), dtype=np.int64) / scale,
             first_inv @ pose) for c, d, pose in zip(colors, depths, poses)]


def fake_nice_slam_root(tmp_path: Path) -> Path:
    """NICE-SLAM's configs/Replica/replica.yaml cam block and configs/nice_slam.yaml's scale."""
    root = tmp_path / "nice-slam"
    (root / "configs" / "Replica").mkdir(parents=True)
    (root / "configs" / "Replica" / "replica.yaml").write_text(
        "dataset: 'replica'\ncam:\n  H: 680\n  W: 1200\n  fx: 600.0\n  fy: 600.0\n  cx: 599.5\n  cy: 339.5\n"
        "  png_depth_scale: 6553.5\n  crop_edge: 0\n")
    (root / "configs" / "nice_slam.yaml").write_text("scale: 1\n")
    return root


@pytest.mark.slow
def test_replica_depth_is_the_exact_integer_mapping():
    raw = np.arange(65536, dtype=np.uint16).reshape(256, 256)
    out, dropped = replica.replica_depth(raw, 5000.0)
    expected = [int(Fraction(r) * Fraction(13107, 2) / 5000 + Fraction(1, 2)) for r in range(65536)]
    expected = np.array([e if e <= 65535 else 0 for e in expected], dtype=np.uint16).reshape(256, 256)
    np.testing.assert_array_equal(out, expected)
    assert dropped == 65535 - 50000 and out.flat[50000] == 65535 and out.flat[50001] == 0
    assert out.flat[5000] == 6554           # 1 m: 6553.5 rounds half up
    ok = raw.ravel()[1:50001].astype(np.float64)
    error = np.abs(out.ravel()[1:50001] / 6553.5 - ok / 5000)
    assert error.max() <= 0.5 / 6553.5 + 1e-12 and error.max() > 0.49 / 6553.5
    with pytest.raises(ValueError, match="whole number"):
        replica.replica_depth(raw, 5000.5)


def test_nice_slam_and_splatam_read_the_export_as_the_sequence(tmp_path, monkeypatch):
    seq = write_sequence(tmp_path / "seq", n=5)
    record = replica.export_replica(seq.root, tmp_path / "rep")
    assert record["depth_dropped_pixels"] == 5 * 3 and record["frames"] == 5
    monkeypatch.chdir(fake_nice_slam_root(tmp_path))   # NICE-SLAM runs from its checkout
    cfg = nice_slam_load_config(str(tmp_path / "rep" / "nice_slam.yaml"), "configs/nice_slam.yaml")
    intr = seq.intrinsics
    assert (cfg["cam"]["H"], cfg["cam"]["W"], cfg["cam"]["fx"], cfg["cam"]["fy"], cfg["cam"]["cx"], cfg["cam"]["cy"]) \
        == (intr.height, intr.width, intr.fx, intr.fy, intr.cx, intr.cy)
    frames = nice_slam_replica(cfg)
    assert len(frames) == len(seq)
    bound = np.array(cfg["mapping"]["bound"])
    for i, (color, depth, c2w) in enumerate(frames):
        np.testing.assert_array_equal(c2w @ GL_FLIP, seq.T_world_cam[i])   # traj.txt is float64-exact
        truth = seq.load_depth(i)
        far = truth > 10.0
        assert np.all(depth[far] == 0)
        assert np.max(np.abs(depth[~far] - truth[~far])) <= 0.5 / 6553.5 + 1e-6
        points = nice_slam_points(cfg, depth, c2w)[(depth > 0)]
        truth_points = back_project(seq, i)[(depth > 0)]
        assert np.max(np.linalg.norm(points - truth_points, axis=1)) <= 0.5 / 6553.5 * 2.0 + 1e-5
        assert np.all((points >= bound[:, 0]) & (points <= bound[:, 1]))
        assert np.abs(color * 255 - seq.load_rgb(i)).mean() < 1.5        # JPEG quality 95, 4:4:4
    for i, (color, depth, pose) in enumerate(splatam_replica(tmp_path / "rep" / "splatam.yaml", tmp_path / "rep")):
        np.testing.assert_allclose(pose, np.linalg.inv(seq.T_world_cam[0]) @ seq.T_world_cam[i], atol=1e-12)
        np.testing.assert_array_equal(depth.astype(np.float32), frames[i][1])
        assert color.shape == (intr.height, intr.width, 3)
    splat_cam = yaml.full_load((tmp_path / "rep" / "splatam.yaml").read_text())["camera_params"]
    assert (splat_cam["fx"], splat_cam["cx"], splat_cam["png_depth_scale"]) == (intr.fx, intr.cx, 6553.5)


def test_export_refuses_folders_it_does_not_own_and_replaces_its_own(tmp_path, capsys):
    seq = write_sequence(tmp_path / "seq", n=2)
    other = tmp_path / "other"
    other.mkdir()
    (other / "keep.txt").write_text("mine")
    for flags in ([], ["--overwrite"]):
        assert main(["export", str(seq.root), "--format", "replica", "--out", str(other), *flags]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and str(other) in err
    assert [p.name for p in other.iterdir()] == ["keep.txt"]
    out = tmp_path / "rep"
    assert main(["export", str(seq.root), "--format", "replica", "--out", str(out)]) == 0
    first = {p.name: p.read_bytes() for p in (out / "results").iterdir()}
    (out / "stale.txt").write_text("x")
    assert main(["export", str(seq.root), "--format", "replica", "--out", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main(["export", str(seq.root), "--format", "replica", "--out", str(out), "--overwrite"]) == 0
    assert not (out / "stale.txt").exists()
    assert {p.name: p.read_bytes() for p in (out / "results").iterdir()} == first   # deterministic
    (tmp_path / "file").write_text("")
    with pytest.raises(CamloopError, match="not a folder"):
        replica.export_replica(seq.root, tmp_path / "file")


def test_export_refuses_a_distorted_camera_and_writes_nothing(tmp_path):
    seq = write_sequence(tmp_path / "seq", n=2, intr=intrinsics(distortion=(-0.1, 0.02, 0.0, 0.0)))
    with pytest.raises(CamloopError, match="distortion"):
        replica.export_replica(seq.root, tmp_path / "rep")
    assert not (tmp_path / "rep").exists()
    with pytest.raises(CamloopError, match="jpeg-quality"):
        replica.export_replica(seq.root, tmp_path / "rep", jpeg_quality=0)


def test_traj_text_round_trips_float64_exactly():
    T = np.tile(np.eye(4), (3, 1, 1))
    T[:, :3, :3] = Rotation.random(3, random_state=1).as_matrix()
    T[:, :3, 3] = [[0.1, -0.0, 1e-17], [1 / 3, 2.0, -7.25], [0, 0, 0]]
    text = replica.traj_text(T)
    assert "-0.000" not in text and len(text.splitlines()) == 3
    np.testing.assert_array_equal(np.loadtxt(text.splitlines()).reshape(3, 4, 4), T + 0.0)


# =========================================================================== rendered, end to end
@pytest.mark.render
def test_a_render_writes_the_point_cloud_and_exports_to_replica(tmp_path):
    from scenes import write_small_room

    from pipeline.render.job import render_sequence

    write_small_room(tmp_path)
    scene = tmp_path / "scene.yaml"
    scene.write_text(
        "meshes:\n  - {path: room.ply}\ncamera: {width: 96, height: 72, fx: 80.0, fy: 80.0, cx: 47.5, cy: 35.5}\n"
        "trajectory:\n  frames: 3\n  keyframes:\n    - {position: [2.0, 0.0, 0.8], look_at: [0, 0, 0.3]}\n"
        "    - {position: [0.0, 2.0, 1.0], look_at: [0, 0, 0.3]}\n")
    out = render_sequence(scene, tmp_path / "seq", video=False)
    data = json.loads((out / "transforms.json").read_text())
    cloud = trimesh.load(out / data["ply_file_path"])
    assert len(cloud.vertices) == nerfstudio.POINT_CLOUD_POINTS
    manifest = json.loads((out / "manifest.json").read_text())
    assert "scene_points.ply" in manifest["files"]
    # On the surfaces, in the parts' own colours (grey floor, red box, blue ball).
    room = trimesh.load(tmp_path / "room.ply")
    _, distance, _ = trimesh.proximity.closest_point(room, cloud.vertices[:2000])
    assert distance.max() < 1e-5
    palette = np.array([[180, 180, 170], [200, 60, 40], [40, 90, 200]])
    nearest = np.abs(np.asarray(cloud.colors)[:, None, :3].astype(int) - palette[None]).max(axis=2).min(axis=1)
    assert nearest.max() <= 1
    assert 1 <= data["aabb_scale"] <= 4
    record = replica.export_replica(out, tmp_path / "rep")
    assert record["depth_dropped_pixels"] == 0
    seq = sequence.read_sequence(out)
    for i in range(len(seq)):
        depth = read_png(tmp_path / "rep" / replica.depth_name(i)) / 6553.5
        assert np.max(np.abs(depth - seq.load_depth(i))) <= 0.5 / 6553.5 + 1e-6
