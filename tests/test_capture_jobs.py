"""The stereo pair, motion blur and rolling shutter (issue 12 items 3-5) through the job layer (issue 10)
and the executors (issue 11).

A blurred stereo scene with flow gives byte-identical folders with one worker, two worker processes and
Ray actors (``--ray local``: the actors render both cameras and their sub-frames and send every file
back, or write it with ``--shared-storage``; the driver computes both cameras' flow); a rolling-shutter
frame's row bands travel to a worker the same way; the folder's record lists every file of ``right/``,
``disparity/`` and the right camera's scratch images, so ``--overwrite`` removes them and nothing else.
Real renders, tiny images, few frames.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from scenes import write_small_room
from test_scale import env, ray_processes, tree_digest, wait_gone

from pipeline.cli.main import main
from pipeline.formats.channels import FACES_DIR
from pipeline.formats.stereo import DISPARITY_DIR, RIGHT_DIR
from pipeline.jobs import ownership
from pipeline.render.capture import capture_files
from pipeline.scene.schema_capture import CaptureSpec, RollingShutterSpec, StereoSpec

pytestmark = pytest.mark.render

CAMERA = {"width": 40, "height": 30, "fx": 32.0, "fy": 32.0, "cx": 19.5, "cy": 14.5}
SCENE = {
    "meshes": [{"path": "room.ply"}],
    "camera": {**CAMERA, "exposure": 0.03, "exposure_samples": 3},
    "trajectory": {"frames": 3, "fps": 10, "keyframes": [
        {"position": [2.2, -0.6, 0.9], "look_at": [-0.5, 0, 0.4]},
        {"position": [2.0, 0.3, 1.0], "look_at": [-0.5, 0, 0.4]}]},
    "stereo": {"baseline": 0.12},
    "outputs": ["flow"],
}
CHANNELS = ("flow_forward", "flow_backward")


def make_scene(folder: Path, name: str = "scene.yaml", **changes) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    write_small_room(folder)
    path = folder / name
    path.write_text(yaml.safe_dump({k: v for k, v in {**SCENE, **changes}.items() if v is not None}))
    return path


def cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline", *args], env=env(), capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.slow
def test_blurred_stereo_with_flow_is_byte_identical_with_one_worker_two_workers_and_ray_local(tmp_path):
    pytest.importorskip("ray")
    scene = make_scene(tmp_path / "scene")
    one, two, on_ray, shared = tmp_path / "one", tmp_path / "two", tmp_path / "ray", tmp_path / "shared"
    assert main(["render", str(scene), "--out", str(one), "--no-video"]) == 0
    assert main(["render", str(scene), "--out", str(two), "--no-video", "--workers", "2"]) == 0
    before = set(ray_processes())
    done = cli("render", str(scene), "--out", str(on_ray), "--no-video", "--ray", "local")
    assert done.returncode == 0, done.stderr
    # With shared storage the actors write both cameras' files into the folder themselves.
    done = cli("render", str(scene), "--out", str(shared), "--no-video", "--ray", "local", "--shared-storage")
    assert done.returncode == 0, done.stderr
    assert wait_gone(set(ray_processes()) - before) == set(), "the command's Ray cluster outlived it"

    files = capture_files(3, CHANNELS, CaptureSpec(stereo=StereoSpec(0.12)))
    assert {f"{RIGHT_DIR}/flow_forward/000000.flo", f"{DISPARITY_DIR}/000002.png", "right/rgb/000001.png"} <= files
    assert all((one / rel).is_file() for rel in files)
    assert not (one / RIGHT_DIR / FACES_DIR).exists() and not (one / FACES_DIR).exists()
    scratch = capture_files(3, CHANNELS, CaptureSpec(stereo=StereoSpec(0.12)), scratch=True) - files
    assert scratch == {f"{RIGHT_DIR}/{FACES_DIR}/{i:06d}.npy" for i in range(3)}
    assert files | scratch <= ownership.read_record(one).files
    assert tree_digest(one) == tree_digest(two) == tree_digest(on_ray) == tree_digest(shared)


@pytest.mark.slow
def test_a_rolling_shutter_frame_renders_its_bands_on_a_worker_like_here(tmp_path):
    scene = make_scene(tmp_path / "scene", stereo=None, outputs=None,
                       camera={**CAMERA, "rolling_shutter": {"readout": 0.05, "rows_per_band": 3}})
    one, two = tmp_path / "one", tmp_path / "two"
    assert main(["render", str(scene), "--out", str(one), "--no-video"]) == 0
    assert main(["render", str(scene), "--out", str(two), "--no-video", "--workers", "2"]) == 0
    rows = capture_files(3, (), CaptureSpec(rolling_shutter=RollingShutterSpec(0.05, 3)))
    assert rows == {f"row_poses/{i:06d}.txt" for i in range(3)} <= ownership.read_record(one).files
    assert all((one / rel).is_file() for rel in rows)
    assert tree_digest(one) == tree_digest(two)
    # The bands are not the frame's own pose: a global shutter renders other pixels.
    sharp = tmp_path / "sharp"
    assert main(["render", str(make_scene(tmp_path / "sharp_scene", stereo=None, outputs=None, camera=CAMERA)),
                 "--out", str(sharp), "--no-video"]) == 0
    assert (one / "rgb/000001.png").read_bytes() != (sharp / "rgb/000001.png").read_bytes()


@pytest.mark.slow
def test_overwrite_removes_the_stereo_folders_and_nothing_else(tmp_path):
    """A stereo sequence cleared by --overwrite with a mono scene keeps nothing of right/ and disparity/
    but the user's own files, and ends as the mono render."""
    stereo = make_scene(tmp_path / "scene")
    mono = make_scene(tmp_path / "scene", "mono.yaml", stereo=None)
    seq, fresh = tmp_path / "seq", tmp_path / "fresh"
    assert main(["render", str(stereo), "--out", str(seq), "--no-video", "--workers", "2"]) == 0
    (seq / "right" / "rgb" / "mine.txt").write_text("the user's own file\n")
    (seq / "notes.txt").write_text("mine too\n")
    assert main(["render", str(mono), "--out", str(seq), "--no-video", "--overwrite"]) == 0
    right = sorted(p.relative_to(seq / RIGHT_DIR).as_posix() for p in (seq / RIGHT_DIR).rglob("*"))
    assert right == ["rgb", "rgb/mine.txt"] and not (seq / DISPARITY_DIR).exists()
    assert main(["render", str(mono), "--out", str(fresh), "--no-video"]) == 0
    left, expected = tree_digest(seq), tree_digest(fresh)
    assert left.pop("right/rgb/mine.txt") and left.pop("notes.txt")
    # manifest.json checksums every file of the folder, the user's two too.
    files = json.loads((seq / "manifest.json").read_text())["files"]
    assert sorted(set(files) - set(json.loads((fresh / "manifest.json").read_text())["files"])) == [
        "notes.txt", "right/rgb/mine.txt"]
    left.pop("manifest.json"), expected.pop("manifest.json")
    assert left == expected


@pytest.mark.slow
def test_verify_expects_the_stereo_files_and_the_row_poses(tmp_path, capsys):
    stereo = make_scene(tmp_path / "scene", camera=CAMERA, outputs=["normal"])
    rolling = make_scene(tmp_path / "scene", "rolling.yaml", stereo=None, outputs=None,
                         camera={**CAMERA, "rolling_shutter": {"readout": 0.05}})
    for scene, left_out in ((stereo, "right/normal/000001.png"), (rolling, "row_poses/000002.txt")):
        out = tmp_path / f"seq_{scene.stem}"
        assert main(["render", str(scene), "--out", str(out), "--no-video"]) == 0
        capsys.readouterr()
        assert main(["verify", str(out)]) == 0, capsys.readouterr().err
        manifest_path = out / "manifest.json"
        manifest = json.loads(manifest_path.read_text())
        del manifest["files"][left_out]          # a manifest that left one of them out
        manifest_path.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
        assert main(["verify", str(out)]) == 2
        assert f"camloop: {out}/{left_out}: not listed in manifest.json" in capsys.readouterr().err.splitlines()
