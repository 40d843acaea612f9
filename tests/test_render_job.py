"""The render job end to end, through the real CLI: files, reproducibility, resume after kill -9, bad input."""
from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scenes import tree_digest, write_small_room

from pipeline.cli.main import build_parser, main
from pipeline.errors import CamloopError
from pipeline.render.options import RenderOptions

SCENE_YAML = """\
meshes:
  - path: room.ply
camera: {{width: {w}, height: {h}, fx: {f}, fy: {f}, cx: {cx}, cy: {cy}}}
trajectory:
  frames: {frames}
  fps: 30
  keyframes:
    - {{position: [2.0, 0.0, 0.8], look_at: [0, 0, 0.3]}}
    - {{position: [0.0, 2.0, 1.0], look_at: [0, 0, 0.3]}}
    - {{position: [-2.0, 0.5, 0.6], look_at: [0, 0, 0.3]}}
"""


def make_scene(folder: Path, frames: int = 6, w: int = 96, h: int = 72) -> Path:
    """A floor, a box and a sphere (vertex-coloured PLY) and a 3-keyframe path around them."""
    write_small_room(folder)
    f = 0.8 * w
    scene = folder / "scene.yaml"
    scene.write_text(SCENE_YAML.format(w=w, h=h, f=f, cx=(w - 1) / 2, cy=(h - 1) / 2, frames=frames))
    return scene



def run_cli(*args: str, **kw) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYOPENGL_PLATFORM="osmesa")
    return subprocess.run([sys.executable, "-m", "pipeline", *args], capture_output=True, text=True,
                          env=env, **kw)


@pytest.mark.render
def test_render_writes_the_conventions_folder_layout(tmp_path):
    scene = make_scene(tmp_path)
    out = tmp_path / "seq"
    assert main(["render", str(scene), "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    for name in ("rgb", "depth", "rgb.txt", "depth.txt", "groundtruth.txt", "associations.txt",
                 "camera.json", "transforms.json", "scene.yaml", "manifest.json", "flythrough.mp4"):
        assert name in names, name
    assert not (out / ".camloop-job.json").exists()
    assert sorted(p.name for p in (out / "rgb").iterdir()) == [f"{i:06d}.png" for i in range(6)]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["seed"] == 0
    # What was done and what was asked: the closed room seen from outside has its back faces culled
    # (they are never the first hit; issue 14), the default options as given.
    assert manifest["renderer"] == {"znear": 0.01, "zfar": 100.0, "back_faces": "culled", "culled_faces": ["back"]}
    assert manifest["render_options"] == RenderOptions().recorded()
    # Every file but the manifest is checksummed, and the checksums are right.
    digest = tree_digest(out)
    digest.pop("manifest.json")
    # The hidden ownership record (issue 10) is not checksummed; it lists every file the job wrote.
    record = (out / ".camloop-owned").read_text().splitlines()
    digest.pop(".camloop-owned")
    assert record[0] == "camloop-owned 1 sequence" and set(record[1:]) >= set(digest) | {"manifest.json"}
    files = manifest["files"]
    assert {k: v for k, v in files.items()} == digest


@pytest.mark.render
@pytest.mark.slow
def test_same_scene_and_seed_give_identical_bytes_with_one_or_two_workers(tmp_path):
    scene = make_scene(tmp_path, frames=5)
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["render", str(scene), "--out", str(a), "--no-video"]) == 0
    assert main(["render", str(scene), "--out", str(b), "--no-video", "--workers", "2"]) == 0
    assert tree_digest(a) == tree_digest(b)


@pytest.mark.render
def test_resolution_override_rescales_intrinsics_exactly(tmp_path):
    scene = make_scene(tmp_path, frames=2, w=96, h=72)
    out = tmp_path / "half"
    assert main(["render", str(scene), "--out", str(out), "--width", "48", "--no-video"]) == 0
    cam = json.loads((out / "camera.json").read_text())
    assert (cam["width"], cam["height"]) == (48, 36)
    # cx' = s (cx + 0.5) - 0.5 with s = 1/2 and cx = 47.5: 23.5, the centre of a 48-pixel row.
    assert cam["cx"] == pytest.approx(23.5, abs=1e-12)
    assert cam["fx"] == pytest.approx(0.8 * 96 / 2, abs=1e-12)


@pytest.mark.render
@pytest.mark.slow
def test_killed_run_resumes_to_the_same_bytes_as_an_uninterrupted_run(tmp_path):
    frames = 150
    scene = make_scene(tmp_path, frames=frames, w=320, h=240)
    reference = tmp_path / "reference"
    assert run_cli("render", str(scene), "--out", str(reference)).returncode == 0

    killed = tmp_path / "killed"
    env = dict(os.environ, PYOPENGL_PLATFORM="osmesa")
    proc = subprocess.Popen([sys.executable, "-m", "pipeline", "render", str(scene), "--out", str(killed)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if (killed / "depth").is_dir() and len(list((killed / "depth").glob("*.png"))) >= 10:
            break
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the job finished before it could be killed"
    done = len(list((killed / "depth").glob("*.png")))
    assert 10 <= done < frames
    assert not (killed / "manifest.json").exists()

    # Without --resume the half-done folder is refused, and left as it was.
    refused = run_cli("render", str(scene), "--out", str(killed))
    assert refused.returncode == 2 and "--resume" in refused.stderr

    resumed = run_cli("render", str(scene), "--out", str(killed), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    # Temporary files of the killed write (if any) are not part of the result.
    leftovers = [p for p in killed.rglob(".*tmp*")]
    for p in leftovers:
        p.unlink()
    assert tree_digest(killed) == tree_digest(reference)


@pytest.mark.slow
def test_resume_refuses_a_job_started_with_other_settings(tmp_path):
    scene = make_scene(tmp_path, frames=4)
    out = tmp_path / "seq"
    out.mkdir()
    (out / ".camloop-job.json").write_text(json.dumps({"seed": 99}))
    r = run_cli("render", str(scene), "--out", str(out), "--resume")
    assert r.returncode == 2
    assert "different settings" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize(
    "edit, expected",
    [
        (lambda s: s.replace("fx: 76.8", "fx: -3"), "camera.fx"),
        (lambda s: s.replace("frames: 4", "frames: 0"), "trajectory.frames"),
        (lambda s: s.replace("room.ply", "missing.ply"), "meshes[0].path"),
        (lambda s: s.replace("look_at: [0, 0, 0.3]}\n    - {position: [0.0",
                             "look_at: [2.0, 0.0, 0.8]}\n    - {position: [0.0", 1), "keyframes[0]"),
        (lambda s: s.replace("width: 96", "width: 0"), "camera.width"),
        (lambda s: s.replace("width: 96", "width: 100000"), "camera.width"),
        (lambda s: s.replace("meshes:", "meshes: [", 1), "scene.yaml"),
    ],
    ids=["negative-fx", "zero-frames", "missing-mesh", "look-at-equals-position", "zero-width",
         "absurd-width", "yaml-syntax"],
)
@pytest.mark.slow
def test_bad_scene_exits_2_with_one_line_and_creates_nothing(tmp_path, edit, expected):
    scene = make_scene(tmp_path, frames=4)
    scene.write_text(edit(scene.read_text()))
    out = tmp_path / "never"
    r = run_cli("render", str(scene), "--out", str(out))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert expected in lines[0] and "scene.yaml" in lines[0]
    assert not out.exists()


@pytest.mark.slow
def test_a_file_that_is_not_a_mesh_is_a_clear_error(tmp_path):
    scene = make_scene(tmp_path, frames=2)
    (tmp_path / "room.ply").write_text("this is not a mesh\n")
    r = run_cli("render", str(scene), "--out", str(tmp_path / "never"))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "meshes[0].path" in r.stderr
    assert not (tmp_path / "never").exists()


@pytest.mark.slow
def test_non_empty_folder_is_refused_without_overwrite_and_kept(tmp_path):
    scene = make_scene(tmp_path, frames=2)
    out = tmp_path / "busy"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    r = run_cli("render", str(scene), "--out", str(out))
    assert r.returncode == 2
    r = run_cli("render", str(scene), "--out", str(out), "--overwrite")
    assert r.returncode == 2 and "not a camloop sequence" in r.stderr
    assert (out / "notes.txt").read_text() == "mine"


@pytest.mark.render
def test_rendered_depth_png_matches_the_known_floor_distance(tmp_path):
    """A camera looking straight down at the floor from 1.5 m sees z = 1.5 everywhere the floor is."""
    scene = make_scene(tmp_path, frames=1)
    scene.write_text(scene.read_text().split("trajectory:")[0] + (
        "trajectory:\n  frames: 1\n  keyframes:\n"
        "    - {position: [1.0, 1.0, 1.5], rotation_wxyz: [0, 1, 0, 0]}\n"))
    out = tmp_path / "down"
    assert main(["render", str(scene), "--out", str(out), "--no-video"]) == 0
    import cv2

    raw = cv2.imread(str(out / "depth" / "000000.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16
    # rotation_wxyz (0, 1, 0, 0) is 180 deg about x: camera +Z points down the world -Z axis.
    # The floor's top face is at z = 0, so depth is 1.5 m = 7500 in TUM units everywhere.
    assert np.all(raw == 7500)


@pytest.mark.parametrize(
    "fields, option",
    [({"frames": 0}, "--frames"), ({"frames": 2.5}, "--frames"), ({"fps": -1.0}, "--fps"),
     ({"fps": float("nan")}, "--fps"), ({"width": 0}, "--width"), ({"height": 20000}, "--height"),
     ({"workers": 0}, "--workers"), ({"seed": "1"}, "--seed"), ({"video": "no"}, "--video"),
     ({"overwrite": True, "resume": True}, "--resume")],
)
def test_render_options_are_validated_on_construction_naming_the_option(fields, option):
    with pytest.raises(CamloopError) as err:
        RenderOptions(**fields)
    assert err.value.field == option


def test_render_options_are_frozen_and_replace_validates_again():
    options = RenderOptions(frames=3, fps=15)
    assert options.fps == 15.0 and isinstance(options.fps, float)
    with pytest.raises(AttributeError):
        options.frames = 4
    assert options.replace(frames=4).frames == 4
    with pytest.raises(CamloopError, match="--workers"):
        options.replace(workers=-1)


def test_render_options_come_from_the_command_line_and_only_output_options_are_recorded():
    parser = build_parser()
    args = parser.parse_args(["render", "s.yaml", "--out", "o", "--frames", "4", "--workers", "2",
                              "--cull-back-faces", "--no-video", "--root", "meshes"])
    options = RenderOptions.from_args(args)
    assert options == RenderOptions(frames=4, workers=2, cull_back_faces=True, video=False, root=Path("meshes"))
    # Options that only say how to run do not change the output files, so the manifest leaves them out.
    assert options.recorded() == {"frames": 4, "fps": None, "width": None, "height": None, "seed": 0,
                                  "video": False, "cull_back_faces": True}
    # Every field is a command-line option of render and demo, with the dataclass's default.
    for command in (["render", "s.yaml", "--out", "o"], ["demo"]):
        args = parser.parse_args(command)
        assert {f.name for f in dataclasses.fields(RenderOptions)} <= set(vars(args))
        assert RenderOptions.from_args(args) == RenderOptions()
