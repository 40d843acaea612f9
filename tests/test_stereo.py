"""The stereo pair (issue 12 item 3): the scene key, the right camera and the disparity, and compare's proof.

Real renders (pyrender on OSMesa, the render job); the oracle is compare's ray cast. Mistakes are
injected the way a buggy writer would make them: the disparity written without KITTI's x 256, the
right camera placed on the wrong side.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from scenes import as_if_camloop_wrote_it, tree_digest, write_room_scene

from pipeline.cli.main import main
from pipeline.errors import CamloopError
from pipeline.formats import stereo as st
from pipeline.formats.io import read_png, write_png
from pipeline.scene import load_scene

SCENE = {
    "meshes": [{"path": "room.ply"}],
    "camera": {"width": 80, "height": 60, "fx": 64.0, "fy": 64.0, "cx": 39.5, "cy": 29.5},
    "trajectory": {"frames": 3, "fps": 30, "keyframes": [
        {"position": [2.2, -0.4, 0.9], "look_at": [-0.5, 0, 0.4]},
        {"position": [2.0, 0.5, 1.0], "look_at": [-0.5, 0, 0.4]}]},
    "stereo": {"baseline": 0.12},
}


def make_scene(folder: Path, **changes) -> Path:
    return write_room_scene(folder, {**SCENE, **changes})



# --------------------------------------------------------------------------------------------- fast

@pytest.mark.parametrize("stereo, needle", [
    ({"baseline": -0.1}, "stereo.baseline: must be > 0, got -0.1"),
    ({"baseline": "12cm"}, "stereo.baseline: must be a number"),
    ({"basline": 0.1}, "stereo.basline: unknown key (did you mean 'baseline'?)"),
    ({}, "stereo.baseline: required key missing"),
])
def test_stereo_key_is_validated_with_one_line_errors(tmp_path, stereo, needle):
    with pytest.raises(CamloopError) as err:
        load_scene(make_scene(tmp_path, stereo=stereo))
    assert needle in str(err.value) and "scene.yaml" in str(err.value) and "\n" not in str(err.value)


def test_stereo_key_reaches_the_scene_and_a_bad_one_exits_2(tmp_path, capsys):
    assert load_scene(make_scene(tmp_path)).capture.stereo.baseline == 0.12
    assert load_scene(make_scene(tmp_path, stereo=None)).capture.stereo is None
    bad = make_scene(tmp_path / "bad", stereo={"baseline": 0})
    assert main(["render", str(bad), "--out", str(tmp_path / "out"), "--no-video"]) == 2
    assert "stereo.baseline: must be > 0" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_disparity_encoding_is_kitti_and_keeps_no_surface_apart():
    z = np.array([[0.0, 1.0, 2.0, 1e6, 0.01]])
    d = st.disparity_from_depth(z, 500.0, 0.1)
    assert d[0, 0] == 0 and d[0, 1] == pytest.approx(50.0) and d[0, 2] == pytest.approx(25.0)
    raw = st.encode_disparity(d)
    assert raw.dtype == np.uint16 and raw[0, 1] == 12800 and raw[0, 2] == 6400
    assert raw[0, 0] == 0 and raw[0, 3] == 1            # far surfaces stay "a surface"
    assert raw[0, 4] == 65535                             # 5000 px: clipped
    back = st.decode_disparity(raw)
    assert np.abs(back[0, 1:3] - d[0, 1:3]).max() <= 0.5 / 256


def test_stereo_files_list_every_file_the_pair_adds():
    files = st.stereo_files(3, ("normal", "flow_forward"))
    assert "right/rgb/000002.png" in files and "disparity/000000.png" in files and "right/normal/000001.png" in files
    assert "right/flow_forward/000001.flo" in files and "right/flow_forward_valid/000001.png" in files
    assert "right/flow_forward/000002.flo" not in files   # the last frame has no forward flow


# --------------------------------------------------------------------------------------------- render

@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    from pipeline.render.job import render_sequence

    folder = tmp_path_factory.mktemp("stereo")
    return render_sequence(make_scene(folder, outputs=["normal", "flow"]), folder / "seq", video=False)


def _copy(good: Path, tmp_path: Path) -> Path:
    out = tmp_path / "seq"
    shutil.copytree(good, out, ignore=shutil.ignore_patterns("compare"))
    return out


@pytest.mark.render
def test_render_writes_the_right_camera_and_the_disparity_and_records_them(good):
    from pipeline.compare.raycast import DepthCaster
    from pipeline.formats.sequence import read_sequence

    seq = read_sequence(good)
    camera = json.loads((good / "camera.json").read_text())
    block = camera["stereo"]
    assert block["baseline_m"] == 0.12 and block["T_left_right"][0][3] == 0.12 and block["disparity_scale"] == 256
    assert block["right_channels"] == ["normal", "flow_forward", "flow_backward"]
    manifest = json.loads((good / "manifest.json").read_text())
    assert manifest["stereo_baseline_m"] == 0.12
    from pipeline.render.capture import capture_files

    listed = capture_files(3, block["right_channels"], load_scene(good.parent / "scene.yaml").capture)
    assert listed == set(st.stereo_files(3, block["right_channels"]))
    assert {f for f in manifest["files"] if f.startswith(("right/", "disparity/"))} == listed
    assert not (good / "right" / ".camloop-faces").exists()
    files = st.StereoFiles.from_camera(good, camera)
    mesh = load_scene(good.parent / "scene.yaml").world_mesh()
    caster = DepthCaster(mesh, seq.intrinsics)
    for i in range(3):
        # The right depth is the ray cast from T_world_cam @ T_left_right (PNG rounding + depth buffer).
        z_right = caster.cast(seq.T_world_cam[i] @ st.T_left_right(0.12))
        right = files.load_right_depth(i)
        both = (z_right > 0) & (right > 0)
        assert np.median(np.abs(right[both] - z_right[both])) < 2e-4
        # Disparity of the left image: fx b / z of the left ray cast.
        z_left = caster.cast(seq.T_world_cam[i])
        d = files.load_disparity(i)
        both = (z_left > 0) & (d > 0)
        assert np.median(np.abs(d[both] - 64.0 * 0.12 / z_left[both])) < 2e-3
        assert ((d > 0) == (seq.load_depth(i) > 0)).mean() == 1.0
    # The right image is the left one shifted: a point at column u appears at u - d, same row.
    assert not np.array_equal(files.load_right_rgb(0), seq.load_rgb(0))


@pytest.mark.render
def test_compare_proves_the_stereo_pair_and_writes_its_picture(good, tmp_path):
    from pipeline.compare import compare_sequence

    seq = _copy(good, tmp_path)
    report = compare_sequence(seq, pictures=1)
    stereo = [c for c in report.checks if c.depth_kind in ("right", "disparity")]
    assert {c.name for c in stereo} >= {"right.depth_median_mm", "right.iou", "disparity.median_px",
                                        "disparity.p99_px", "disparity.iou"}
    assert all(c.ok for c in stereo), [c.message for c in stereo if not c.ok]
    summary = report.stereo.summary()
    assert summary["disparity_frames_ok"] == 3 and summary["right_frames_ok"] == 3
    assert summary["disparity_median_px"] < 2e-3
    data = json.loads((seq / "compare" / "report.json").read_text())
    assert data["stereo"]["failed"] == [] and data["pictures"]["stereo"] == {"0": "stereo_000000.png"}
    assert (seq / "compare" / "stereo_000000.png").stat().st_size > 10_000
    assert "## Stereo pair" in (seq / "compare" / "report.md").read_text()


@pytest.mark.render
def test_compare_names_a_disparity_written_without_the_kitti_scale(good, tmp_path):
    from pipeline.compare import compare_sequence

    seq = _copy(good, tmp_path)
    for i in range(3):
        d = st.decode_disparity(read_png(seq / st.disparity_file(i)))
        write_png(seq / st.disparity_file(i), np.where(d > 0, np.maximum(np.rint(d), 1), 0).astype(np.uint16))
    as_if_camloop_wrote_it(seq)
    report = compare_sequence(seq, pictures=0, write=False)
    assert not report.agrees and "disparity" in report.stereo.failed and "right" not in report.stereo.failed
    cause = next(c for c in report.causes if c.name == "disparity_scale")
    assert abs(cause.ratio * 256 - 1) < 0.01 and "x 256 left out" in cause.message


@pytest.mark.render
def test_compare_fails_a_right_camera_on_the_wrong_side(tmp_path, monkeypatch):
    from pipeline.compare import compare_sequence
    from pipeline.render import stereo as render_stereo
    from pipeline.render.job import render_sequence

    # The classic mistake: T_right_left used as T_left_right (the right camera at -b).
    monkeypatch.setattr(render_stereo, "T_left_right", lambda b: st.T_left_right(-b))
    seq = render_sequence(make_scene(tmp_path, trajectory={**SCENE["trajectory"], "frames": 2}), tmp_path / "seq",
                          video=False)
    monkeypatch.undo()
    report = compare_sequence(seq, pictures=0, write=False)
    assert "right" in report.stereo.failed and "disparity" not in report.stereo.failed
    assert any(c.name.startswith("right.") and not c.ok for c in report.checks)


@pytest.mark.render
def test_stereo_with_a_distorted_camera_is_refused_before_anything_is_written(tmp_path):
    from pipeline.render.job import render_sequence

    scene = make_scene(tmp_path, camera={**SCENE["camera"], "distortion": [0.05, 0, 0, 0, 0]})
    with pytest.raises(CamloopError, match="stereo: a rectified stereo pair needs a camera without distortion"):
        render_sequence(scene, tmp_path / "seq", video=False)
    assert not (tmp_path / "seq").exists()


@pytest.mark.render
@pytest.mark.slow
def test_interrupted_two_worker_and_overwritten_stereo_runs_give_the_same_bytes(good, tmp_path, monkeypatch):
    from pipeline.render.job import render_sequence
    from pipeline.render.stereo import StereoSequenceWriter

    scene = good.parent / "scene.yaml"
    reference = tree_digest(good)
    reference = {k: v for k, v in reference.items() if not k.startswith("compare/")}
    two = render_sequence(scene, tmp_path / "two", video=False, workers=2)
    assert tree_digest(two) == reference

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
    assert (tmp_path / "resumed" / "right" / "rgb" / "000000.png").is_file()
    render_sequence(scene, tmp_path / "resumed", video=False, resume=True)
    assert tree_digest(tmp_path / "resumed") == reference

    # --overwrite with a mono scene: nothing of the pair is left behind.
    mono = make_scene(tmp_path / "mono", stereo=None, outputs=["normal", "flow"])
    render_sequence(mono, tmp_path / "resumed", video=False, overwrite=True)
    assert not (tmp_path / "resumed" / "right").exists() and not (tmp_path / "resumed" / "disparity").exists()


@pytest.mark.render
@pytest.mark.slow
def test_a_sensor_scene_gets_an_exact_right_depth_and_compare_agrees(tmp_path):
    from pipeline.compare import compare_sequence
    from pipeline.render.job import render_sequence

    # A depth sensor with noise: depth/ is the noisy aligned measurement, the pair stays exact.
    scene = make_scene(tmp_path, depth_sensor={"preset": "kinect_v1"}, noise={"preset": "kinect_v1"},
                       camera={**SCENE["camera"], "exposure": 0.02, "exposure_samples": 3})
    seq = render_sequence(scene, tmp_path / "seq", video=False, frames=2)
    camera = json.loads((seq / "camera.json").read_text())
    assert "depth_sensor" in camera and "noise" in camera and "stereo" in camera and "exposure" in camera
    report = compare_sequence(seq, pictures=0, write=False)
    mine = [c for c in report.checks if c.depth_kind in ("right", "disparity", "exposure")]
    assert len(mine) >= 11 and all(c.ok for c in mine), [c.message for c in mine if not c.ok]
