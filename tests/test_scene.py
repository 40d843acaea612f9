"""pipeline.scene: the YAML scene file -> Scene and typed specs, with errors that name the file and the key path.

Oracles: scipy's Rotation (mesh poses), trimesh's own export/load (glTF Y-up files), the
trajectory module (the validated spec must be what it consumes), the generator script (the
committed default scene is what it makes).
"""
from __future__ import annotations

import copy
import dataclasses
import importlib.util
import json
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image
from scipy.spatial.transform import Rotation

from pipeline.errors import CamloopError
from pipeline.geometry.camera import Intrinsics
from pipeline.scene import (
    TRAJECTORY_TYPES,
    KeyframesTrajectory,
    NoiseSpec,
    OrbitTrajectory,
    Scene,
    SceneLight,
    SphereTrajectory,
    default_lights,
    load_scene,
    trajectory_from_spec,
    validate_trajectory,
)

REPO = Path(__file__).resolve().parents[1]

BASE = {
    "meshes": [{"path": "box.obj"}, {"path": "tall.glb"}],
    "camera": {"width": 640, "height": 480, "fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5},
    "trajectory": {"frames": 10, "keyframes": [{"position": [1, 0, 0.5], "look_at": [0, 0, 0]},
                                               {"position": [0, 1, 0.5], "look_at": [0, 0, 0]}]},
}


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    """A scene folder with box.obj (1 x 2 x 3 box, +Z up) and tall.glb (a box 3 tall in +Y)."""
    trimesh.creation.box(extents=(1.0, 2.0, 3.0)).export(tmp_path / "box.obj")
    trimesh.creation.box(extents=(1.0, 3.0, 0.5)).export(tmp_path / "tall.glb")
    return tmp_path


def _write(folder: Path, data: dict | str, name: str = "scene.yaml") -> Path:
    path = folder / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data), encoding="utf-8")
    return path


def _with(**changes) -> dict:
    """BASE with dotted-path changes, e.g. _with(**{"camera.fx": -3})."""
    data = copy.deepcopy(BASE)
    for dotted, value in changes.items():
        node, keys = data, dotted.split(".")
        for key in keys[:-1]:
            node = node[int(key)] if isinstance(node, list) else node[key]
        node[int(keys[-1]) if isinstance(node, list) else keys[-1]] = value
    return data


def _error(folder: Path, data: dict | str, root: Path | None = None) -> str:
    path = _write(folder, data)
    with pytest.raises(CamloopError) as info:
        load_scene(path, root=root)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message            # the file comes first
    assert "\n" not in message                                   # one line for the CLI
    return message


# ----------------------------------------------------------------------------- loading


def test_valid_scene_loads_meshes_camera_trajectory_and_default_lights(folder):
    scene = load_scene(_write(folder, BASE))
    assert scene.path == (folder / "scene.yaml").resolve()
    assert [m.name for m in scene.meshes] == ["box", "tall"]
    assert scene.camera == Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
    assert isinstance(scene.trajectory, KeyframesTrajectory) and scene.trajectory.frames == 10
    assert len(scene.lights) == len(default_lights()) and scene.raw == BASE
    np.testing.assert_array_equal(scene.background, [0, 0, 0, 1])
    assert scene.depth_rig is None and scene.depth_sensor is None
    assert scene.noise == NoiseSpec() and not scene.noise.enabled


def test_gltf_is_turned_from_y_up_to_z_up_unless_the_entry_says_up_z(folder):
    # trimesh writes the box as it is (3 along +Y); a glTF file is +Y up, so it loads 3 tall in +Z.
    default = load_scene(_write(folder, BASE)).meshes[1]
    np.testing.assert_allclose(default.mesh.extents, [1.0, 0.5, 3.0], atol=1e-6)
    as_is = load_scene(_write(folder, _with(**{"meshes.1.up": "z"}))).meshes[1]
    np.testing.assert_allclose(as_is.mesh.extents, [1.0, 3.0, 0.5], atol=1e-6)
    # .obj has no declared up axis: +Z up unless told otherwise.
    obj_y = load_scene(_write(folder, _with(**{"meshes.0.up": "y"}))).meshes[0]
    np.testing.assert_allclose(obj_y.mesh.extents, [1.0, 3.0, 2.0], atol=1e-6)


@settings(max_examples=20, deadline=None, derandomize=True)
@given(q=st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1),
       t=st.lists(st.floats(-5, 5), min_size=3, max_size=3), s=st.floats(0.1, 4.0))
def test_pose_and_scale_place_the_mesh_as_scipy_rotation_says(tmp_path_factory, q, t, s):
    folder = tmp_path_factory.mktemp("pose")
    trimesh.creation.box(extents=(1.0, 2.0, 3.0)).export(folder / "box.obj")
    q = (np.asarray(q) / np.linalg.norm(q)).tolist()
    data = {**BASE, "meshes": [{"path": "box.obj", "scale": s, "pose": {"translation": t, "rotation_wxyz": q}}]}
    scene = load_scene(_write(folder, data))
    file_vertices = trimesh.load(folder / "box.obj", force="mesh").vertices
    expected = Rotation.from_quat([q[1], q[2], q[3], q[0]]).apply(s * file_vertices) + t   # scipy: xyzw
    got = scene.world_meshes()[0].vertices
    np.testing.assert_allclose(np.sort(got, axis=0), np.sort(expected, axis=0), atol=1e-9)
    np.testing.assert_allclose(scene.world_mesh().vertices, got, atol=1e-12)


def test_per_axis_scale_applies_in_the_z_up_mesh_frame(folder):
    mesh = load_scene(_write(folder, _with(**{"meshes.1.scale": [2.0, 1.0, 0.5]}))).meshes[1].mesh
    np.testing.assert_allclose(mesh.extents, [2.0, 0.5, 1.5], atol=1e-6)   # z = 3 (after Y->Z) * 0.5


def test_textures_and_vertex_colours_are_kept(folder):
    from PIL import Image

    quad = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]], process=False)
    quad.visual = trimesh.visual.TextureVisuals(
        uv=[[0, 0], [1, 0], [1, 1], [0, 1]],
        material=trimesh.visual.material.PBRMaterial(baseColorTexture=Image.new("RGB", (4, 4), (200, 30, 10))))
    quad.export(folder / "textured.glb")
    coloured = trimesh.creation.icosphere(subdivisions=1)
    coloured.visual.vertex_colors = np.tile([10, 200, 30, 255], (len(coloured.vertices), 1))
    coloured.export(folder / "coloured.ply")
    data = {**BASE, "meshes": [{"path": "textured.glb"}, {"path": "coloured.ply"},
                               {"path": "box.obj", "color": [0.1, 0.2, 0.9]}]}
    scene = load_scene(_write(folder, data))
    textured, vertex, plain = (m.mesh for m in scene.meshes)
    assert textured.visual.kind == "texture"
    assert np.asarray(textured.visual.material.baseColorTexture)[0, 0].tolist() == [200, 30, 10]
    assert vertex.visual.kind == "vertex" and (vertex.visual.vertex_colors[:, 1] == 200).all()
    assert plain.visual.kind == "vertex"
    np.testing.assert_array_equal(plain.visual.vertex_colors[0], [26, 51, 230, 255])
    world = scene.world_meshes()
    assert world[0].visual.kind == "texture" and world[1].visual.kind == "vertex"


def test_shared_textured_duck_keeps_its_texture_and_stands_up(shared_meshes, tmp_path):
    duck = shared_meshes / "Duck.glb"
    if not duck.exists():
        pytest.skip("Duck.glb is not in ../shared/meshes")
    scene = load_scene(_write(tmp_path, {**BASE, "meshes": [{"path": str(duck)}]}))
    mesh = scene.meshes[0].mesh
    assert mesh.visual.kind == "texture" and mesh.visual.material.baseColorTexture is not None
    # The duck's height (the file's +Y extent) is now along +Z.
    file_extents = trimesh.load(duck, force="mesh").extents
    np.testing.assert_allclose(mesh.extents, file_extents[[0, 2, 1]], rtol=1e-6)


def test_multi_part_file_keeps_parts_and_scene_graph_transforms(tmp_path):
    scene_graph = trimesh.Scene()
    scene_graph.add_geometry(trimesh.creation.box(extents=(1, 1, 1)), node_name="a", geom_name="a")
    scene_graph.add_geometry(trimesh.creation.box(extents=(1, 1, 1)), node_name="b", geom_name="b",
                             transform=trimesh.transformations.translation_matrix([5.0, 0.0, 0.0]))
    scene_graph.export(tmp_path / "two.glb")
    loaded = load_scene(_write(tmp_path, {**BASE, "meshes": [{"path": "two.glb"}]})).meshes[0]
    assert len(loaded.parts) == 2 and len(loaded.mesh.faces) == 24
    np.testing.assert_allclose(loaded.mesh.bounds, [[-0.5, -0.5, -0.5], [5.5, 0.5, 0.5]], atol=1e-6)


def test_lights_section_is_parsed_into_scene_lights(folder):
    lights = [{"type": "spot", "position": [0, 0, 3], "look_at": [0, 0, 0], "outer_cone_deg": 30, "range": 8},
              {"type": "point", "position": [1, 1, 2], "color": [1, 0.5, 0.2], "intensity": 4},
              {"type": "directional", "direction": [0, 0, -2], "frame": "camera", "name": "head"}]
    scene = load_scene(_write(folder, {**BASE, "lights": lights, "ambient": [0.1, 0.1, 0.1],
                                       "background": [0.2, 0.3, 0.4]}))
    spot, point, head = scene.lights
    np.testing.assert_allclose(spot.direction, [0, 0, -1])
    assert spot.outer_cone == pytest.approx(np.pi / 6) and spot.inner_cone == 0 and spot.range == 8
    assert point.intensity == 4 and point.direction is None
    np.testing.assert_allclose(point.color, [1, 0.5, 0.2])
    assert head.frame == "camera" and head.name == "head"
    np.testing.assert_allclose(head.direction, [0, 0, -1])
    np.testing.assert_allclose(scene.background, [0.2, 0.3, 0.4, 1.0])
    assert load_scene(_write(folder, {**BASE, "lights": []})).lights == []


def test_depth_sensor_and_noise_sections_are_validated(folder):
    data = {**BASE, "depth_sensor": {"width": 64, "height": 48, "fx": 50}, "noise": {"preset": "kinect_v1"}}
    scene = load_scene(_write(folder, data))
    assert scene.depth_rig.depth.width == 64 and scene.depth_rig.color == scene.camera
    assert scene.depth_sensor.preset is None and scene.noise.preset == "kinect_v1" and scene.noise.enabled
    with pytest.raises(CamloopError, match="depth_sensor.anything: unknown key"):
        load_scene(_write(folder, {**BASE, "depth_sensor": {"width": 64, "height": 48, "fx": 50, "anything": 1}}))


def test_camera_defaults_fill_fy_and_a_centred_principal_point(folder):
    scene = load_scene(_write(folder, _with(camera={"width": 160, "height": 120, "fx": 100,
                                                    "distortion": [0.1, -0.02, 0.001, 0.0]})))
    assert (scene.camera.fy, scene.camera.cx, scene.camera.cy) == (100.0, 79.5, 59.5)
    assert scene.camera.distortion == (0.1, -0.02, 0.001, 0.0)


# ----------------------------------------------------------------------------- trajectory section


TRAJECTORIES = [
    {"type": "keyframes", "frames": 5, "keyframes": [{"position": [1, 0, 0], "rotation_wxyz": [1, 0, 0, 0]}]},
    {"type": "orbit", "frames": 7, "radius": 2.0, "center": [0, 0, 0.5], "turns": 0.5},
    {"type": "sphere", "frames": 6, "radius_min": 1.0, "radius_max": 2.0, "min_elevation_deg": 10},
    {"type": "random_rotation", "frames": 4, "position": [0, 0, 1]},
]


def _plain(value):
    """A spec as the plain YAML values it came from: dataclasses -> dicts, tuples -> lists."""
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if getattr(value, f.name) is not None}
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


@pytest.mark.parametrize("spec", TRAJECTORIES, ids=lambda s: s["type"])
def test_validated_trajectory_is_what_trajectory_from_spec_consumes(spec):
    out = validate_trajectory(spec)
    assert type(out) is TRAJECTORY_TYPES[spec["type"]] and dataclasses.is_dataclass(out)
    plain = _plain(out)
    assert all(plain[key] == value for key, value in spec.items() if key != "type")   # given values kept as given
    trajectory = trajectory_from_spec(out, seed=1)
    assert trajectory.T_world_cam.shape == (spec["frames"], 4, 4)
    with pytest.raises(dataclasses.FrozenInstanceError):
        out.frames = 3                                              # immutable once validated


def test_trajectory_defaults_are_filled_in_from_the_one_table():
    orbit = validate_trajectory({"type": "orbit", "radius": 2.0})
    assert orbit == OrbitTrajectory(frames=60, fps=30.0, t0=0.0, up=(0.0, 0.0, 1.0), radius=2.0,
                                    center=(0.0, 0.0, 0.0), height=0.5, turns=1.0, start_angle_deg=0.0,
                                    look_at=None)
    sphere = validate_trajectory({"type": "sphere", "radius_min": 1.5, "radius_max": 2.5})
    assert (sphere.min_elevation_deg, sphere.max_elevation_deg, sphere.radius_distribution) == (-90.0, 90.0, "volume")
    assert isinstance(sphere, SphereTrajectory)
    keys = validate_trajectory({"keyframes": [{"position": [1, 0, 0], "look_at": [0, 0, 0]}]})
    assert (keys.path, keys.alpha, keys.constant_speed, keys.keyframes[0].rotation_wxyz) == ("catmull_rom", 0.5,
                                                                                              False, None)
    # The defaults are what the samplers then use: timestamps at 30 fps from t0 = 0, orbit height 0.5.
    T = trajectory_from_spec(orbit)
    np.testing.assert_allclose(T.timestamps, np.arange(60) / 30.0, rtol=0, atol=0)
    np.testing.assert_allclose(T.T_world_cam[:, 2, 3], 0.5, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(T.T_world_cam[:, :2, 3], axis=1), 2.0, atol=1e-12)


# ----------------------------------------------------------------------------- errors


def test_values_in_messages_are_written_as_in_the_file_and_cut_at_80_characters():
    from pipeline.checks import format_literal

    assert [format_literal(v) for v in (-3, 2.0, 0.125, True, None, "525", [1, 0, 0.5], {"a": [1.5]})] == [
        "-3", "2", "0.125", "true", "null", "'525'", "[1, 0, 0.5]", "{a: [1.5]}"]
    assert format_literal(np.array([[1.0, 0.0], [0.0, 1.0]])) == "[[1, 0], [0, 1]]"
    huge = np.arange(10**6, dtype=np.float64)                 # formatted item by item: only what is printed
    text = format_literal(huge)
    assert len(text) == 80 and text.endswith("...") and text.startswith("[0, 1, 2, 3, ")
    assert format_literal(huge.tolist()) == text == format_literal(list(range(10**6)))



@pytest.mark.parametrize("changes, key_path, text", [
    ({"camera.fx": -3}, "camera.fx", "must be > 0, got -3"),
    ({"camera.width": 0}, "camera.width", "must be >= 1, got 0"),
    ({"camera.height": 100000}, "camera.height", "must be <= 16384, got 100000"),
    ({"camera.fx": "525"}, "camera.fx", "must be a number, got '525'"),
    ({"camera.distortion": [0.1, 0.2, 0.3]}, "camera.distortion", "4, 5 or 8 coefficients"),
    ({"trajectory.frames": 0}, "trajectory.frames", "must be >= 1, got 0"),
    ({"trajectory.frames": 100001}, "trajectory.frames", "must be <= 100000"),
    ({"trajectory.fps": 0}, "trajectory.fps", "must be > 0, got 0"),
    ({"trajectory.fps": float("inf")}, "trajectory.fps", "finite"),
    ({"trajectory.type": "spiral"}, "trajectory.type", "must be one of keyframes, orbit, sphere, random_rotation"),
    ({"trajectory.keyframes.0.look_at": [1, 0, 0.5]}, "trajectory.keyframes[0].look_at",
     "equals position [1, 0, 0.5]"),
    ({"trajectory.keyframes.1.look_at": [0, 1, 3]}, "trajectory.keyframes[1].look_at", "parallel to up"),
    ({"trajectory.keyframes.0.rotation_wxyz": [1, 0, 0, 0]}, "trajectory.keyframes[0]",
     "exactly one of look_at or rotation_wxyz"),
    ({"trajectory.keyframes.0.position": [1, 0]}, "trajectory.keyframes[0].position", "list of 3 numbers"),
    ({"trajectory.keyframes": []}, "trajectory.keyframes", "at least 1"),
    ({"trajectory": {"type": "orbit", "radius": 0}}, "trajectory.radius", "must be > 0, got 0"),
    ({"trajectory": {"type": "orbit"}}, "trajectory.radius", "required key missing"),
    ({"trajectory": {"type": "sphere", "radius_min": 3, "radius_max": 2}}, "trajectory.radius_min",
     "must be <= radius_max 2, got 3"),
    ({"trajectory": {"type": "sphere", "radius_min": 1, "radius_max": 2, "min_elevation_deg": 90,
                     "max_elevation_deg": 90}}, "trajectory.max_elevation_deg", "at a pole: every view looks along up"),
    ({"meshes.0.scale": -1}, "meshes[0].scale", "> 0"),
    ({"meshes.0.pose": {"rotation_wxyz": [1, 0, 0, 0.1]}}, "meshes[0].pose.rotation_wxyz", "unit quaternion"),
    ({"meshes.0.up": "x"}, "meshes[0].up", "must be one of 'y' or 'z'"),
    ({"meshes": []}, "meshes", "at least 1 item"),
    ({"meshes.0.name": "thing", "meshes.1.name": "thing"}, "meshes[1].name", "duplicate mesh name 'thing'"),
    ({"background": [0, 0, 2]}, "background[2]", "must be <= 1, got 2"),
    ({"lights": [{"type": "area"}]}, "lights[0].type", "'directional', 'point' or 'spot'"),
    ({"lights": [{"type": "point"}]}, "lights[0].position", "required for a point light"),
    ({"lights": [{"type": "spot", "position": [0, 0, 1], "direction": [0, 0, -1], "inner_cone_deg": 50,
                  "outer_cone_deg": 40}]}, "lights[0].inner_cone_deg", "must be < outer_cone_deg 40"),
])
def test_bad_values_name_the_key_path_and_the_value(folder, changes, key_path, text):
    message = _error(folder, _with(**changes))
    assert f": {key_path}: " in message and text in message, message


@pytest.mark.parametrize("changes, key_path, hint", [
    ({"camra": {}}, "camra", "did you mean 'camera'"),
    ({"camera.fxx": 1}, "camera.fxx", "did you mean 'fx'"),
    ({"meshes.0.pth": "x"}, "meshes[0].pth", "did you mean 'path'"),
    ({"trajectory.frame": 3}, "trajectory.frame", "did you mean 'frames'"),
    ({"trajectory.keyframes.0.lookat": [0, 0, 0]}, "trajectory.keyframes[0].lookat", "did you mean 'look_at'"),
    ({"trajectory.radius": 2}, "trajectory.radius", "unknown key"),          # an orbit key on keyframes
    ({"lights": [{"type": "point", "position": [0, 0, 1], "colour": [1, 1, 1]}]}, "lights[0].colour",
     "did you mean 'color'"),
])
def test_unknown_keys_are_rejected_with_their_path(folder, changes, key_path, hint):
    message = _error(folder, _with(**changes))
    assert f": {key_path}: unknown key" in message and hint in message, message


def test_missing_mesh_file_names_the_key_and_the_absolute_path(folder):
    message = _error(folder, _with(**{"meshes.1.path": "nowhere/x.obj"}))
    assert message.endswith(f": meshes[1].path: file not found: {(folder / 'nowhere' / 'x.obj').resolve()}")


@pytest.mark.parametrize("content, name", [("this is not a mesh\nhello\n", "fake.obj"),
                                           ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "points.obj"),
                                           ("", "empty.stl"), ("glTF\x02garbage", "junk.glb"),
                                           ("ply\nnot really\n", "text.ply")])
def test_file_that_is_not_a_mesh_names_the_key(folder, content, name):
    (folder / name).write_text(content)
    message = _error(folder, _with(**{"meshes.0.path": name}))
    assert ": meshes[0].path: " in message and name in message, message


def test_unsupported_extension_names_the_key(folder):
    (folder / "notes.txt").write_text("hello")
    assert ": meshes[0].path: not a mesh format" in _error(folder, _with(**{"meshes.0.path": "notes.txt"}))


@pytest.mark.parametrize("url", ["http://example.com/x.obj", "https://example.com/x.glb",
                                 "s3://bucket/x.ply", "file:///etc/passwd.obj"])
def test_remote_urls_are_refused(folder, url):
    message = _error(folder, _with(**{"meshes.0.path": url}))
    assert ": meshes[0].path: remote URLs are not supported" in message and url in message


def test_root_confines_mesh_paths_including_through_symlinks(folder, tmp_path_factory):
    outside = tmp_path_factory.mktemp("outside")
    trimesh.creation.box().export(outside / "secret.obj")
    root = folder
    assert load_scene(_write(folder, BASE), root=root).meshes            # inside: fine
    message = _error(folder, _with(**{"meshes.0.path": str(outside / "secret.obj")}), root=root)
    assert ": meshes[0].path: outside the allowed root" in message
    message = _error(folder, _with(**{"meshes.0.path": "../" + outside.name + "/secret.obj"}), root=root)
    assert ": meshes[0].path: outside the allowed root" in message
    os.symlink(outside / "secret.obj", folder / "link.obj")
    message = _error(folder, _with(**{"meshes.1.path": "link.obj"}), root=root)
    assert ": meshes[1].path: outside the allowed root" in message
    assert load_scene(_write(folder, _with(**{"meshes.1.path": "link.obj"}))).meshes   # no root: allowed


@pytest.mark.parametrize("text, expected", [
    ("meshes:\n  - path: box.obj\ncamera: {width: 640\n", "YAML syntax error at line"),
    ("meshes: [{path: box.obj}]\ncamera: {fx: 1, fx: 2}\n", "YAML syntax error at line 2: duplicate key 'fx'"),
    ("meshes:\n\t- path: box.obj\n", "YAML syntax error at line 2"),
    ("- a\n- b\n", "top level must be a mapping"),
    ("", "empty scene file"),
])
def test_yaml_syntax_and_shape_errors_give_the_line(folder, text, expected):
    assert expected in _error(folder, text)


def test_missing_scene_file_is_a_camloop_error(tmp_path):
    with pytest.raises(CamloopError, match="scene file not found"):
        load_scene(tmp_path / "nope.yaml")


# ----------------------------------------------------------------------------- Scene API


def test_from_meshes_and_world_mesh_label_faces_by_mesh():
    a, b = trimesh.creation.box(), trimesh.creation.icosphere(subdivisions=1)
    b.apply_translation([3.0, 0.0, 0.0])
    scene = Scene.from_meshes([a, b], Intrinsics(64, 48, 50.0, 50.0, 31.5, 23.5), names=["a", "b"],
                              trajectory={"type": "orbit", "radius": 2.0, "frames": 3})
    assert [m.name for m in scene.meshes] == ["a", "b"] and isinstance(scene.trajectory, OrbitTrajectory)
    assert Scene.from_meshes([a], scene.camera, trajectory=scene.trajectory).trajectory is scene.trajectory
    merged = scene.world_mesh()
    assert len(merged.faces) == len(a.faces) + len(b.faces)
    labels = merged.metadata["face_instance"]
    assert (labels[: len(a.faces)] == 1).all() and (labels[len(a.faces):] == 2).all()
    np.testing.assert_allclose(merged.bounds, [[-0.5, -1.0, -1.0], [4.0, 1.0, 1.0]], atol=1e-9)
    with pytest.raises(CamloopError, match="trajectory.frames"):
        Scene.from_meshes([a], scene.camera, trajectory={"type": "orbit", "radius": 1.0, "frames": 0})
    with pytest.raises(CamloopError, match="^trajectory: must be a mapping, got"):
        Scene.from_meshes([a], scene.camera, trajectory=[1, 2])


def test_scene_light_validates_its_fields():
    with pytest.raises(ValueError, match="direction"):
        SceneLight("spot", (1, 1, 1), 1.0, position=(0, 0, 1))
    with pytest.raises(ValueError, match="intensity"):
        SceneLight("point", (1, 1, 1), 0.0, position=(0, 0, 1))
    with pytest.raises(ValueError, match="frame"):
        SceneLight("directional", (1, 1, 1), 1.0, direction=(0, 0, 1), frame="robot")


# ----------------------------------------------------------------------------- default asset


@pytest.mark.slow
def test_default_scene_is_what_the_generator_makes_and_is_deterministic(tmp_path):
    spec = importlib.util.spec_from_file_location("make_default_scene", REPO / "assets" / "make_default_scene.py")
    generator = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(generator)
    generator.main(tmp_path, verbose=False)
    committed = REPO / "assets" / "default"
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(p.name for p in committed.iterdir())
    for name in names:
        assert (tmp_path / name).read_bytes() == (committed / name).read_bytes(), name
    assert sum(p.stat().st_size for p in committed.iterdir()) < 5 * 2**20


def test_default_scene_loads_with_textured_z_up_room_and_agreed_camera():
    scene = load_scene(REPO / "assets" / "default" / "scene.yaml")
    assert scene.camera == Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
    assert scene.trajectory.frames == 60 and scene.trajectory.fps == 30.0
    assert 4 <= len(scene.trajectory.keyframes) <= 6
    room = scene.meshes[0]
    np.testing.assert_allclose(room.world_mesh().bounds, [[-2.5, -2.0, 0.0], [2.5, 2.0, 2.6]], atol=1e-6)
    assert all(part.visual.kind == "texture" for part in room.parts)
    faces = sum(len(m.mesh.faces) for m in scene.meshes)
    assert 3000 <= faces <= 70000


_FULL = {**copy.deepcopy(BASE),
         "lights": [{"type": "spot", "position": [0, 0, 1], "direction": [0, 0, -1], "outer_cone_deg": 30}],
         "ambient": [0.2, 0.2, 0.2]}
_FULL["meshes"][0]["pose"] = {"translation": [0, 0, 0], "rotation_wxyz": [1, 0, 0, 0]}


def _leaf_paths(node, path=()):
    yield path
    children = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, child in children:
        yield from _leaf_paths(child, path + (key,))


@settings(max_examples=80, deadline=None, derandomize=True)
@pytest.mark.slow
@given(path=st.sampled_from(list(_leaf_paths(_FULL))[1:]),
       value=st.sampled_from([None, "x", "", [], {}, True, float("nan"), float("inf"), -1, 0, 1e300, [1, 2],
                              [[1]], {"a": 1}, 3.5, [0, 0, 0], [1, 0, 0, 0]]))
def test_any_corrupted_value_loads_or_raises_one_camloop_error(tmp_path_factory, path, value):
    folder = tmp_path_factory.mktemp("fuzz")
    trimesh.creation.box(extents=(1.0, 2.0, 3.0)).export(folder / "box.obj")
    trimesh.creation.box(extents=(1.0, 3.0, 0.5)).export(folder / "tall.glb")
    data = copy.deepcopy(_FULL)
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    try:
        load_scene(_write(folder, data))
    except CamloopError as err:
        assert str(err).startswith(str(folder / "scene.yaml")) and "\n" not in str(err)


# ----------------------------------------------------------------------------- input files and limits


def _textured_box() -> trimesh.Trimesh:
    box = trimesh.creation.box()
    uv = np.random.default_rng(0).random((len(box.vertices), 2))
    image = Image.fromarray((np.random.default_rng(1).random((8, 8, 3)) * 255).astype(np.uint8))
    box.visual = trimesh.visual.TextureVisuals(uv=uv, image=image)
    return box


def test_source_files_list_the_scene_every_mesh_and_every_file_a_mesh_refers_to(folder):
    for name, data in _textured_box().export(file_type="gltf").items():   # .gltf + its .bin buffers
        (folder / name).write_bytes(data)
    scene = load_scene(_write(folder, {**BASE, "meshes": [{"path": "model.gltf"}, {"path": "box.obj"}]}))
    names = [p.name for p in scene.source_files]
    assert names[:2] == ["scene.yaml", "model.gltf"] and names[-1] == "box.obj"
    assert sorted(names[2:-1]) == sorted(n for n in os.listdir(folder) if n.endswith(".bin"))
    assert all(p.is_absolute() for p in scene.source_files)
    assert Scene.from_meshes([trimesh.creation.box()], scene.camera).source_files == ()


def test_a_corrupt_image_in_a_gltf_buffer_file_is_named(folder):
    files = _textured_box().export(file_type="gltf")
    header = json.loads(files["model.gltf"])
    view = header["bufferViews"][header["images"][0]["bufferView"]]
    name = header["buffers"][view["buffer"]]["uri"]
    for key, data in files.items():
        if key == name:   # the PNG's bytes zeroed inside its buffer file
            data = bytearray(data)
            start = view.get("byteOffset", 0)
            data[start:start + view["byteLength"]] = bytes(view["byteLength"])
        (folder / key).write_bytes(bytes(data))
    message = _error(folder, {**BASE, "meshes": [{"path": "model.gltf"}]})
    assert f"meshes[0].path: {folder / 'model.gltf'}: embedded texture image 0: cannot be decoded" in message
    material = load_scene(folder / "scene.yaml", allow_missing_textures=True).meshes[0].mesh.visual.material
    assert material.baseColorTexture is None


def test_a_missing_mtl_or_texture_is_named_and_may_be_allowed(folder):
    _textured_box().export(folder / "tex.obj")
    (folder / "material.mtl").unlink()
    message = _error(folder, {**BASE, "meshes": [{"path": "tex.obj"}]})
    assert message.endswith(f"meshes[0].path: file {folder / 'material.mtl'}: file not found (tex.obj refers to "
                            "it); render with --allow-missing-textures to go on without it")
    scene = load_scene(folder / "scene.yaml", allow_missing_textures=True)
    assert folder / "material.mtl" in scene.source_files   # recorded, so its appearing changes the job


@pytest.mark.parametrize("text, expected", [
    ("c0: &c0 [1, 2]\n" + "\n".join(f"c{i}: &c{i} [*c{i - 1}]" for i in range(1, 40)) + "\n",
     "YAML nested deeper than 32 levels through an alias at line"),
    ("a: &a [1, *a]\n", "YAML alias inside the node it refers to at line 1 (a structure without end)"),
    ("a: " + "9" * 101 + "\n", "an integer of more than 100 digits at line 1"),
    ("a:\n" + "".join("  " * i + "- \n" for i in range(1, 40)), "YAML nested deeper than 32 levels at line 33"),
])
def test_yaml_limits_are_checked_while_composing_one_line_each(folder, text, expected):
    message = _error(folder, text)
    assert expected in message


def test_aliases_under_the_limits_load_as_plain_yaml_does(folder):
    text = "meshes: &m [{path: box.obj}]\nextra: [*m, *m]\n"
    from pipeline.scene.yaml_io import read_yaml_mapping

    path = _write(folder, text)
    assert read_yaml_mapping(path, "x") == yaml.safe_load(text)


@pytest.mark.parametrize("changes, key_path", [
    ({"trajectory": {"type": "orbit", "radius": 1e300}}, "trajectory.radius"),
    ({"meshes.1.pose": {"translation": [0, 0, -1e200]}}, "meshes[1].pose.translation[2]"),
    ({"trajectory.keyframes.0.look_at": [0, 1e16, 0]}, "trajectory.keyframes[0].look_at[1]"),
])
def test_positions_and_lengths_beyond_the_coordinate_bound_name_their_key(folder, changes, key_path):
    message = _error(folder, _with(**changes))
    assert f"{key_path}: must be within +-1e+15 (larger values overflow the camera geometry), got" in message


def test_a_scale_that_overflows_the_vertices_names_the_scale(folder):
    message = _error(folder, _with(**{"meshes.0.scale": 1.5e308}))   # the 3 m side: 2.25e308 = inf
    assert (f"meshes[0].scale: makes the vertices of {folder / 'box.obj'} overflow (not finite), "
            "got [1.5e+308, 1.5e+308, 1.5e+308]") in message


def test_both_cameras_share_the_pixel_cap(folder):
    message = _error(folder, _with(camera={"width": 9000, "height": 9000, "fx": 100}))
    assert message.endswith("camera: 9000x9000 is 81000000 pixels, more than the 67108864 (8192x8192) an image "
                            "may have")
    message = _error(folder, {**BASE, "depth_sensor": {"width": 16384, "height": 8192, "fx": 100}})
    assert "depth_sensor: 16384x8192 is 134217728 pixels" in message
