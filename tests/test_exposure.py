"""Motion blur (issue 12 item 4): the exposure keys, the continuous trajectory, the blurred render and compare's proof.

Real renders (pyrender on OSMesa, the render job). Mistakes are injected the way a buggy renderer
would make them: the sub-frames never averaged, the shutter opening at the frame time.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import scenes
from scenes import as_if_camloop_wrote_it, write_room_scene

from pipeline.errors import CamloopError
from pipeline.render.exposure import exposure_instants, mean_color, poses_at
from pipeline.scene import load_scene, trajectory_from_spec

CAMERA = {"width": 80, "height": 60, "fx": 64.0, "fy": 64.0, "cx": 39.5, "cy": 29.5}
SCENE = {
    "meshes": [{"path": "room.ply"}],
    "camera": {**CAMERA, "exposure": 0.03, "exposure_samples": 4},
    "trajectory": {"frames": 3, "fps": 10, "path": "catmull_rom", "keyframes": [
        {"position": [2.2, -0.6, 0.9], "look_at": [-0.5, 0, 0.4]},
        {"position": [2.0, 0.3, 1.0], "look_at": [-0.5, 0, 0.4]},
        {"position": [1.5, 1.0, 1.1], "look_at": [-0.5, 0.2, 0.4]}]},
}


def make_scene(folder: Path, **changes) -> Path:
    return write_room_scene(folder, {**SCENE, **changes})


def tree_digest(folder: Path) -> dict[str, str]:
    return scenes.tree_digest(folder, skip_name="scene.yaml")


# --------------------------------------------------------------------------------------------- fast

@pytest.mark.parametrize("camera, needle", [
    ({"exposure": -0.01}, "camera.exposure: must be >= 0, got -0.01"),
    ({"exposure_samples": 0}, "camera.exposure_samples: must be >= 1, got 0"),
    ({"exposure_samples": 2.5}, "camera.exposure_samples: must be an integer"),
    ({"exposure_samples": 1000}, "camera.exposure_samples: must be <= 256"),
    ({"rolling_shutter": {"readout": -1}}, "camera.rolling_shutter.readout: must be >= 0"),
    ({"rolling_shutter": {"readout": 0.03, "rows_per_band": 0}}, "camera.rolling_shutter.rows_per_band: must be >= 1"),
])
def test_capture_keys_are_validated_with_one_line_errors(tmp_path, camera, needle):
    with pytest.raises(CamloopError) as err:
        load_scene(make_scene(tmp_path, camera={**CAMERA, **camera}))
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_exposure_keys_reach_the_scene_with_their_defaults(tmp_path):
    capture = load_scene(make_scene(tmp_path, camera={**CAMERA, "exposure": 0.01})).capture
    assert capture.exposure == 0.01 and capture.exposure_samples == 8 and capture.blurred
    assert not load_scene(make_scene(tmp_path, camera=CAMERA)).capture.blurred


def test_continuous_trajectory_runs_through_the_frame_poses_and_between_them(tmp_path):
    scene = load_scene(make_scene(tmp_path))
    traj = trajectory_from_spec(scene.trajectory, frames=5)
    at_frames = poses_at(traj.T_world_cam, traj.timestamps, traj.timestamps)
    assert np.array_equal(at_frames, traj.T_world_cam)
    # Half-way between frames: a rotation half-way along the slerp, a position on the curve nearby.
    mid = poses_at(traj.T_world_cam, traj.timestamps, traj.timestamps[:-1] + 0.05)
    for k in range(4):
        R0, R1, Rm = traj.T_world_cam[k, :3, :3], traj.T_world_cam[k + 1, :3, :3], mid[k, :3, :3]
        a0 = np.arccos(np.clip((np.trace(R0.T @ Rm) - 1) / 2, -1, 1))
        a1 = np.arccos(np.clip((np.trace(Rm.T @ R1) - 1) / 2, -1, 1))
        assert abs(a0 - a1) < 1e-9 and np.allclose(Rm.T @ Rm, np.eye(3), atol=1e-12)
        gap = np.linalg.norm(traj.T_world_cam[k + 1, :3, 3] - traj.T_world_cam[k, :3, 3])
        d0 = np.linalg.norm(mid[k, :3, 3] - traj.T_world_cam[k, :3, 3])
        assert 0.3 * gap < d0 < 0.7 * gap
    # Beyond the ends the end segments go on: no pose is frozen.
    before = poses_at(traj.T_world_cam, traj.timestamps, traj.timestamps[:1] - 0.05)[0]
    assert not np.allclose(before, traj.T_world_cam[0])


def test_exposure_instants_are_centred_and_the_mean_rounds_half_to_even():
    assert np.allclose(exposure_instants(1.0, 0.04, 4), [0.985, 0.995, 1.005, 1.015])
    a, b = np.full((1, 1, 3), 1, np.uint8), np.full((1, 1, 3), 2, np.uint8)
    assert mean_color([a, b])[0, 0, 0] == 2 and mean_color([a, a, b, b, b])[0, 0, 0] == 2


# --------------------------------------------------------------------------------------------- render

@pytest.fixture(scope="module")
def blurred(tmp_path_factory) -> Path:
    from pipeline.render.job import render_sequence

    folder = tmp_path_factory.mktemp("blur")
    return render_sequence(make_scene(folder, outputs=["normal"]), folder / "seq", video=False)


def _copy(seq: Path, tmp_path: Path) -> Path:
    out = tmp_path / "seq"
    shutil.copytree(seq, out, ignore=shutil.ignore_patterns("compare"))
    return out


@pytest.mark.render
def test_exposure_zero_renders_byte_identical_to_a_sharp_scene(tmp_path):
    from pipeline.render.job import render_sequence

    zero = render_sequence(make_scene(tmp_path / "zero", camera={**CAMERA, "exposure": 0.0}), tmp_path / "a",
                           video=False)
    sharp = render_sequence(make_scene(tmp_path / "sharp", camera=CAMERA), tmp_path / "b", video=False)
    # Every file but the manifest (it names the scene file and the sha256 of its copy) is byte-identical.
    digest = {k: v for k, v in tree_digest(zero).items() if k != "manifest.json"}
    assert digest == {k: v for k, v in tree_digest(sharp).items() if k != "manifest.json"}
    assert "rgb/000002.png" in digest and "exposure" not in json.loads((zero / "camera.json").read_text())


@pytest.mark.render
def test_blurred_colour_is_the_mean_of_sharp_sub_frames_and_depth_stays_sharp(blurred, tmp_path):
    from pipeline.formats.sequence import read_sequence
    from pipeline.render.job import render_sequence
    from pipeline.render.renderer import Renderer

    block = json.loads((blurred / "camera.json").read_text())["exposure"]
    assert block["exposure_s"] == 0.03 and block["samples"] == 4 and block["depth"] == "frame_instant"
    seq = read_sequence(blurred)
    sharp = read_sequence(render_sequence(make_scene(tmp_path, camera=CAMERA, outputs=["normal"]), tmp_path / "s",
                                          video=False))
    scene = load_scene(blurred.parent / "scene.yaml")
    traj = trajectory_from_spec(scene.trajectory)
    # Drawn as the job drew, with the culling it recorded per mesh.
    with Renderer(scene, scene.camera, culling=seq.manifest["renderer"]["culled_faces"]) as renderer:
        for i in range(3):
            poses = poses_at(traj.T_world_cam, traj.timestamps, exposure_instants(traj.timestamps[i], 0.03, 4))
            expected = mean_color([renderer.render(T).color for T in poses])
            assert np.array_equal(seq.load_rgb(i), expected)
            assert not np.array_equal(seq.load_rgb(i), sharp.load_rgb(i))
            assert np.array_equal(seq.load_depth(i), sharp.load_depth(i))
            assert (blurred / f"normal/{i:06d}.png").read_bytes() == (sharp.root / f"normal/{i:06d}.png").read_bytes()


@pytest.mark.render
def test_compare_proves_motion_blur_and_names_a_missing_average(blurred, tmp_path):
    from pipeline.compare import compare_sequence
    from pipeline.render.job import render_sequence

    report = compare_sequence(_copy(blurred, tmp_path / "good"), pictures=0, write=False)
    mine = [c for c in report.checks if c.depth_kind == "exposure"]
    assert mine and all(c.ok for c in mine) and report.exposure.summary()["frames_checked"] == [0, 1, 2]
    assert report.agrees, report.reasons

    # The sub-frames never averaged: rgb/ holds the sharp frames.
    bad = _copy(blurred, tmp_path / "bad")
    sharp = render_sequence(make_scene(tmp_path / "sharp", camera=CAMERA), tmp_path / "sharp_seq", video=False)
    for i in range(3):
        shutil.copy(sharp / f"rgb/{i:06d}.png", bad / f"rgb/{i:06d}.png")
    as_if_camloop_wrote_it(bad)
    report = compare_sequence(bad, pictures=0, write=False)
    assert "exposure" in report.exposure.failed and not report.agrees
    assert [c.name for c in report.causes if c.name.startswith("exposure")] == ["exposure_not_applied"]


@pytest.mark.render
def test_compare_names_a_shutter_that_opens_at_the_frame_time(tmp_path, monkeypatch):
    from pipeline.compare import compare_sequence
    from pipeline.render import exposure
    from pipeline.render.job import render_sequence

    stock = exposure.exposure_instants
    monkeypatch.setattr(exposure, "exposure_instants", lambda t, e, s: stock(t + e / 2, e, s))
    seq = render_sequence(make_scene(tmp_path), tmp_path / "seq", video=False)
    monkeypatch.setattr(exposure, "exposure_instants", stock)
    report = compare_sequence(seq, pictures=0, write=False)
    assert [c.name for c in report.causes if c.name.startswith("exposure")] == ["exposure_not_centred"]


@pytest.mark.render
def test_blurred_stereo_pair_blurs_the_right_camera_too_and_resumes(tmp_path, monkeypatch):
    from pipeline.formats.io import read_png
    from pipeline.render.job import render_sequence
    from pipeline.render.stereo import StereoSequenceWriter

    scene = make_scene(tmp_path, stereo={"baseline": 0.1})
    reference = render_sequence(scene, tmp_path / "ref", video=False)
    sharp = render_sequence(make_scene(tmp_path / "sharp", camera=CAMERA, stereo={"baseline": 0.1}),
                            tmp_path / "sharp_seq", video=False)
    assert not np.array_equal(read_png(reference / "right/rgb/000001.png"), read_png(sharp / "right/rgb/000001.png"))
    for name in ("disparity/000001.png", "depth/000001.png", "right/depth/000001.png"):   # the frame's instant
        assert (reference / name).read_bytes() == (sharp / name).read_bytes(), name

    stock = StereoSequenceWriter.write_frame
    calls = []

    def write_one(self, i, *args, **kwargs):
        if calls:
            raise KeyboardInterrupt
        calls.append(i)
        return stock(self, i, *args, **kwargs)

    monkeypatch.setattr(StereoSequenceWriter, "write_frame", write_one)
    with pytest.raises(KeyboardInterrupt):
        render_sequence(scene, tmp_path / "resumed", video=False)
    monkeypatch.setattr(StereoSequenceWriter, "write_frame", stock)
    render_sequence(scene, tmp_path / "resumed", video=False, resume=True)
    assert tree_digest(tmp_path / "resumed") == tree_digest(reference)
