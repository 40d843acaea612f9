"""The ground-truth channels (issue 12) through the job layer (issue 10) and the executors (issue 11).

A scene with ``outputs: [normal, flow]`` gives byte-identical folders with one worker, two worker
processes and Ray actors (``--ray local``: the actors send the channel files back with the PNGs, the
driver writes them and computes the flow); a run killed with SIGKILL resumes to the same bytes; the
folder's record lists every channel file and scratch image, so ``--overwrite`` removes them and
nothing else; a batch renders them like any sequence, locally and on Ray with shared storage. Real
renders, tiny images, few frames.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from scenes import write_small_room
from test_scale import env, ray_processes, tree_digest, wait_gone

from pipeline.cli.main import main
from pipeline.formats.channels import FACES_DIR, channel_files, faces_name
from pipeline.jobs import ownership
from pipeline.scene.dataset import item_seed

pytestmark = pytest.mark.render

CHANNELS = ("normal", "flow_forward", "flow_backward")

SCENE = """\
meshes:
  - path: room.ply
camera: {{width: {w}, height: {h}, fx: {f}}}
trajectory: {{type: orbit, radius: 2.5, height: 1.2, frames: {frames}}}
outputs: [normal, flow]
"""


def channel_scene(folder: Path, frames: int = 4, w: int = 48, h: int = 36) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    write_small_room(folder)
    path = folder / "scene.yaml"
    path.write_text(SCENE.format(w=w, h=h, f=0.8 * w, frames=frames))
    return path


def cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline", *args], env=env(), capture_output=True, text=True,
                          timeout=timeout)


def assert_channels_written(folder: Path, frames: int) -> None:
    """Every channel file is there, listed in the record, and the scratch images are gone."""
    files = channel_files(CHANNELS, frames)
    assert len(files) == frames + 4 * (frames - 1)
    assert all((folder / rel).is_file() for rel in files)
    assert not (folder / FACES_DIR).exists()
    record = ownership.read_record(folder)
    assert record is not None and set(files) | {faces_name(i) for i in range(frames)} <= record.files


@pytest.mark.slow
def test_channels_are_byte_identical_with_one_worker_two_workers_and_ray_local(tmp_path):
    pytest.importorskip("ray")
    scene = channel_scene(tmp_path / "scene", frames=4)
    one, two, on_ray = tmp_path / "one", tmp_path / "two", tmp_path / "ray"
    assert main(["render", str(scene), "--out", str(one), "--no-video"]) == 0
    assert main(["render", str(scene), "--out", str(two), "--no-video", "--workers", "2"]) == 0
    before = set(ray_processes())
    done = cli("render", str(scene), "--out", str(on_ray), "--no-video", "--ray", "local")
    assert done.returncode == 0, done.stderr
    assert_channels_written(one, 4)
    assert tree_digest(one) == tree_digest(two) == tree_digest(on_ray)
    assert wait_gone(set(ray_processes()) - before) == set(), "the command's Ray cluster outlived it"


@pytest.mark.slow
def test_channels_of_a_killed_run_resume_to_the_same_bytes_and_overwrite_removes_them(tmp_path):
    """SIGKILL to a two-worker render mid-way; resumed with one worker (the flow of pairs across the
    two runs comes from the scratch images) it ends identical. A copy of the killed folder, cleared by
    --overwrite without channels, keeps nothing of them but the user's own file."""
    frames = 40
    scene = channel_scene(tmp_path / "scene", frames=frames, w=96, h=72)
    reference, killed = tmp_path / "reference", tmp_path / "killed"
    assert main(["render", str(scene), "--out", str(reference), "--no-video"]) == 0
    assert_channels_written(reference, frames)

    cmd = [sys.executable, "-m", "pipeline", "render", str(scene), "--out", str(killed), "--no-video",
           "--workers", "2"]
    proc = subprocess.Popen(cmd, env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and proc.poll() is None:
        if (killed / "rgb").is_dir() and len(list((killed / "rgb").glob("*.png"))) >= 4:
            break
        time.sleep(0.005)
    os.killpg(proc.pid, signal.SIGKILL)   # the command and its workers
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the job finished before it could be killed"
    done = len(list((killed / "rgb").glob("*.png")))
    assert 4 <= done < frames and not (killed / "manifest.json").exists()
    assert len(list((killed / FACES_DIR).glob("*.npy"))) >= done

    cleared = tmp_path / "cleared"
    shutil.copytree(killed, cleared)
    (cleared / "normal" / "mine.txt").write_text("the user's own file\n")
    wiped = cli("render", str(scene), "--out", str(cleared), "--no-video", "--overwrite", "--outputs", "")
    assert wiped.returncode == 0, wiped.stderr
    assert sorted(p.name for p in (cleared / "normal").iterdir()) == ["mine.txt"]
    assert not any((cleared / d).exists() for d in (FACES_DIR, "flow_forward", "flow_forward_valid",
                                                    "flow_backward", "flow_backward_valid"))

    resumed = cli("render", str(scene), "--out", str(killed), "--no-video", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    for p in killed.rglob(".*tmp*"):   # temporary files of the killed writes are not part of the result
        p.unlink()
    assert tree_digest(killed) == tree_digest(reference)


@pytest.mark.slow
def test_a_batch_writes_the_channels_of_every_item_like_a_render(tmp_path):
    pytest.importorskip("ray")
    scene = channel_scene(tmp_path / "scenes", frames=3)
    data = tmp_path / "data.yaml"
    data.write_text(f"seed: 5\nscenes:\n  - path: {scene.relative_to(tmp_path)}\n    sequences: 2\n")
    one, two, on_ray = tmp_path / "one", tmp_path / "two", tmp_path / "ray"
    assert main(["batch", str(data), "--out", str(one), "--workers", "1", "--no-video"]) == 0
    assert main(["batch", str(data), "--out", str(two), "--workers", "2", "--no-video"]) == 0
    assert tree_digest(one) == tree_digest(two)
    # On Ray with shared storage the actors write the channel files into the items themselves.
    before = set(ray_processes())
    done = cli("batch", str(data), "--out", str(on_ray), "--ray", "local", "--shared-storage", "--no-video")
    assert done.returncode == 0, done.stderr
    assert tree_digest(on_ray) == tree_digest(one)
    assert wait_gone(set(ray_processes()) - before) == set(), "the command's Ray cluster outlived it"
    items = sorted(p for p in one.iterdir() if p.is_dir())
    assert [p.name for p in items] == ["scene-0000", "scene-0001"]
    for item in items:
        assert_channels_written(item, 3)
    # Each item is exactly the plain render with its seed, channels included.
    single = tmp_path / "single"
    assert main(["render", str(scene), "--out", str(single), "--no-video", "--seed", str(item_seed(5, 1))]) == 0
    assert tree_digest(single) == tree_digest(items[1])


@pytest.mark.slow
def test_verify_expects_every_channel_file_the_manifest_names(tmp_path, capsys):
    scene = channel_scene(tmp_path / "scene", frames=3)
    out = tmp_path / "seq"
    assert main(["render", str(scene), "--out", str(out), "--no-video"]) == 0
    capsys.readouterr()
    assert main(["verify", str(out)]) == 0
    assert capsys.readouterr().err.endswith(": ok (3 frames, 25 files match manifest.json)\n")
    manifest_path = out / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    del manifest["files"]["flow_backward/000002.flo"]        # a manifest that left a channel file out
    manifest_path.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    assert main(["verify", str(out)]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert f"camloop: {out}/flow_backward/000002.flo: not listed in manifest.json" in lines
