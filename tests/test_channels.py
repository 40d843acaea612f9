"""The optional ground-truth channels (issue 12): the outputs key and option, the file formats, the render job.

Formats: normal PNGs, Middlebury .flo (round trip through OpenCV's own reader and writer), the
triangle-index scratch images. The job: every channel written through the one frame renderer and the
SequenceWriter, recorded in camera.json and manifest.json; an interrupted run (in the frames or in
the flow pass) resumed, and a two-worker run, end byte-identical to a plain run; no channel asked
for leaves the folder as it was.
"""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from scenes import tree_digest, write_room_scene

from pipeline.cli.main import build_parser, main
from pipeline.errors import CamloopError
from pipeline.formats import channels as ch
from pipeline.render.options import RenderOptions
from pipeline.scene import load_scene

SCENE = {
    "meshes": [{"path": "room.ply"}],
    "camera": {"width": 64, "height": 48, "fx": 52.0, "fy": 52.0, "cx": 31.5, "cy": 23.5},
    "trajectory": {"frames": 4, "fps": 30, "keyframes": [
        {"position": [2.0, 0.0, 0.8], "look_at": [0, 0, 0.3]},
        {"position": [1.2, 1.6, 0.9], "look_at": [0, 0, 0.3]}]},
}


def make_scene(folder: Path, **changes) -> Path:
    return write_room_scene(folder, {**SCENE, **changes})



# --------------------------------------------------------------------------------------------- names

def test_outputs_expand_to_channels_in_one_order():
    assert ch.channels_from_outputs(["flow", "normal"]) == ("normal", "flow_forward", "flow_backward")
    assert ch.channels_from_outputs(["flow_backward", "normal_shading"]) == ("normal_shading", "flow_backward")
    assert ch.channels_from_outputs([]) == ()
    with pytest.raises(ValueError, match="did you mean 'normal'"):
        ch.channels_from_outputs(["nromal"])
    with pytest.raises(ValueError, match="listed twice"):
        ch.channels_from_outputs(["flow", "flow"])


def test_scene_outputs_key_is_validated_naming_the_file_and_key(tmp_path):
    scene = load_scene(make_scene(tmp_path, outputs=["normal", "flow"]))
    assert scene.outputs == ("normal", "flow_forward", "flow_backward")
    assert load_scene(make_scene(tmp_path)).outputs == ()
    for bad, text in ((["depth"], "outputs: unknown output 'depth'"), ("normal", "outputs: must be a list"),
                      ([1], "outputs[0]: must be a string")):
        with pytest.raises(CamloopError, match=text.replace("[", r"\[")) as err:
            load_scene(make_scene(tmp_path, outputs=bad))
        assert "scene.yaml" in str(err.value)


def test_outputs_option_comes_from_the_command_line_and_is_recorded_only_when_given():
    parser = build_parser()
    args = parser.parse_args(["render", "s.yaml", "--out", "o", "--outputs", "normal, flow"])
    options = RenderOptions.from_args(args)
    assert options.outputs == ("normal", "flow")
    assert options.recorded()["outputs"] == ["normal", "flow"]
    assert options.channels(("normal_shading",)) == ("normal", "flow_forward", "flow_backward")
    assert "outputs" not in RenderOptions().recorded()
    assert RenderOptions().channels(("normal_shading",)) == ("normal_shading",)
    none = RenderOptions.from_args(parser.parse_args(["render", "s.yaml", "--out", "o", "--outputs", ""]))
    assert none.outputs == () and none.channels(("normal",)) == ()
    with pytest.raises(CamloopError) as err:
        RenderOptions(outputs=("normals",))
    assert err.value.field == "--outputs" and "did you mean 'normal'" in err.value.message


# --------------------------------------------------------------------------------------------- formats

def test_normal_encoding_round_trips_within_half_a_step_and_keeps_no_surface_apart():
    rng = np.random.default_rng(3)
    n = rng.normal(size=(5, 7, 3))
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    n[0, 0] = 0.0
    n[1, 1] = (-1.0, 0.0, 0.0)
    raw = ch.encode_normals(n)
    assert raw.dtype == np.uint16 and tuple(raw[0, 0]) == (0, 0, 0)
    assert tuple(raw[1, 1]) == (0, 32768, 32768)                 # round(32767.5) is even: 32768
    back, surface = ch.decode_normals(raw)
    assert surface.sum() == 34 and not surface[0, 0]
    assert np.abs(back - n)[surface].max() <= 0.5 / ch.NORMAL_SCALE + 1e-12


def test_flo_files_round_trip_through_opencv_both_ways(tmp_path):
    rng = np.random.default_rng(0)
    flow = rng.normal(scale=20.0, size=(6, 9, 2)).astype(np.float32)
    flow[2, 3] = ch.FLOW_UNKNOWN
    ours = ch.write_flo(tmp_path / "ours.flo", flow)
    read = cv2.readOpticalFlow(str(ours))
    assert read.shape == (6, 9, 2) and np.array_equal(read, flow)
    assert cv2.writeOpticalFlow(str(tmp_path / "cv.flo"), flow)
    assert (tmp_path / "cv.flo").read_bytes() == ours.read_bytes()     # the same bytes as OpenCV's writer
    assert np.array_equal(ch.read_flo(tmp_path / "cv.flo"), flow)
    (tmp_path / "short.flo").write_bytes(ours.read_bytes()[:-4])
    with pytest.raises(CamloopError, match="truncated"):
        ch.read_flo(tmp_path / "short.flo")


def test_triangle_index_images_round_trip(tmp_path):
    faces = np.array([[-1, 0, 255], [256, 65535, (1 << 24) - 2]], dtype=np.int64)
    ch.write_faces(tmp_path / "f.npy", faces)
    back = ch.read_faces(tmp_path / "f.npy")
    assert back.dtype == np.int32 and np.array_equal(back, faces)
    with pytest.raises(ValueError):
        ch.write_faces(tmp_path / "g.npy", np.array([[-2]]))
    (tmp_path / "bad.npy").write_bytes(b"not numpy")
    with pytest.raises(CamloopError, match="triangle-index"):
        ch.read_faces(tmp_path / "bad.npy")


# --------------------------------------------------------------------------------------------- the job

@pytest.mark.render
def test_render_writes_every_channel_and_records_it(tmp_path):
    scene = make_scene(tmp_path, outputs=["normal", "normal_shading", "flow"])
    out = tmp_path / "seq"
    assert main(["render", str(scene), "--out", str(out), "--no-video"]) == 0
    n = 4
    for folder, count in (("normal", n), ("normal_shading", n), ("flow_forward", n - 1), ("flow_backward", n - 1),
                          ("flow_forward_valid", n - 1), ("flow_backward_valid", n - 1)):
        assert len(list((out / folder).iterdir())) == count, folder
    assert not (out / "flow_forward" / "000003.flo").exists() and not (out / "flow_backward" / "000000.flo").exists()
    assert not (out / ch.FACES_DIR).exists() and not (out / ".camloop-job.json").exists()
    camera = json.loads((out / "camera.json").read_text())
    assert camera["channels"] == ch.channels_block(("normal", "normal_shading", "flow_forward", "flow_backward"))
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["channels"] == ["normal", "normal_shading", "flow_forward", "flow_backward"]
    assert "outputs" not in manifest["render_options"]          # asked for by the scene, not the option
    assert "normal/000000.png" in manifest["files"] and "flow_backward_valid/000003.png" in manifest["files"]
    # Normals and flow exist exactly where depth sees a surface.
    files = ch.ChannelFiles.from_camera(out, n, camera)
    depth = cv2.imread(str(out / "depth" / "000001.png"), cv2.IMREAD_UNCHANGED)
    normals, surface = files.load_normals("normal", 1)
    assert np.array_equal(surface, depth > 0)
    assert np.allclose(np.linalg.norm(normals[surface], axis=1), 1.0, atol=1e-4)
    flow, valid = files.load_flow("flow_forward", 1)
    assert np.array_equal(flow[..., 0] < 1e9, depth > 0) and not valid[depth == 0].any()
    assert valid[depth > 0].mean() > 0.8


@pytest.mark.render
def test_no_channel_asked_for_writes_what_it_wrote_before(tmp_path):
    scene = make_scene(tmp_path)
    plain, none = tmp_path / "plain", tmp_path / "none"
    assert main(["render", str(scene), "--out", str(plain), "--no-video"]) == 0
    assert "channels" not in json.loads((plain / "camera.json").read_text())
    assert "channels" not in json.loads((plain / "manifest.json").read_text())
    # --outputs '' over a scene that asks for channels: none, and the option is on record.
    (tmp_path / "asking").mkdir()
    asking = make_scene(tmp_path / "asking", outputs=["flow"])
    assert main(["render", str(asking), "--out", str(none), "--no-video", "--outputs", ""]) == 0
    assert not (none / "flow_forward").exists()
    assert json.loads((none / "manifest.json").read_text())["render_options"]["outputs"] == []


@pytest.mark.render
@pytest.mark.slow
def test_interrupted_and_two_worker_runs_give_the_same_bytes(tmp_path, monkeypatch):
    from pipeline.formats.sequence import SequenceWriter
    from pipeline.render import channels as render_channels
    from pipeline.render.job import render_sequence

    scene = make_scene(tmp_path, outputs=["normal", "flow"])
    reference = render_sequence(scene, tmp_path / "reference", video=False)
    two = render_sequence(scene, tmp_path / "two", video=False, workers=2)
    assert tree_digest(two) == tree_digest(reference)

    # Killed after two frames: the frames on disk keep their triangle images for the flow pass.
    stock_write = SequenceWriter.write_frame
    calls = []

    def write_two(self, i, *args, **kwargs):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(i)
        return stock_write(self, i, *args, **kwargs)

    monkeypatch.setattr(SequenceWriter, "write_frame", write_two)
    with pytest.raises(KeyboardInterrupt):
        render_sequence(scene, tmp_path / "resumed", video=False)
    monkeypatch.setattr(SequenceWriter, "write_frame", stock_write)
    assert len(list((tmp_path / "resumed" / ch.FACES_DIR).iterdir())) == 2

    # Killed again while writing flow, after its first file.
    stock_flo = render_channels.write_flo
    written = []

    def flo_once(path, flow):
        if written:
            raise KeyboardInterrupt
        written.append(path)
        return stock_flo(path, flow)

    monkeypatch.setattr(render_channels, "write_flo", flo_once)
    with pytest.raises(KeyboardInterrupt):
        render_sequence(scene, tmp_path / "resumed", video=False, resume=True)
    monkeypatch.setattr(render_channels, "write_flo", stock_flo)
    assert len(written) == 1 and not (tmp_path / "resumed" / "manifest.json").exists()

    render_sequence(scene, tmp_path / "resumed", video=False, resume=True)
    assert tree_digest(tmp_path / "resumed") == tree_digest(reference)


def test_a_scene_the_face_pass_cannot_name_is_refused_before_anything_is_written(tmp_path, monkeypatch):
    from pipeline.render import channels as render_channels
    from pipeline.render.job import render_sequence

    scene = make_scene(tmp_path, outputs=["normal"])
    monkeypatch.setattr(render_channels, "MAX_FACES", 100)      # the small room has more triangles
    with pytest.raises(CamloopError) as err:
        render_sequence(scene, tmp_path / "seq", video=False)
    assert err.value.field == "outputs" and "at most 100 triangles" in err.value.message
    assert not (tmp_path / "seq").exists()
