"""`camloop batch` (issue 11): the dataset file, seeds per item, one sequence folder per item + index.json,
byte-identical with 1 or 2 workers and after kill -9 + --resume, one batch per folder, bad files refused.

The same batch on Ray is in tests/test_scale.py (with the other Ray tests).
"""
from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scenes import cli_env as env
from scenes import tree_digest, write_small_room

from pipeline.cli.main import main
from pipeline.jobs.lock import LOCK_FILE, FolderLock
from pipeline.render.batch import BATCH_JOB_FILE, INDEX, INDEX_FORMAT
from pipeline.scene.dataset import MAX_SEQUENCES, item_seed, load_dataset

REPO = Path(__file__).resolve().parents[1]

SPHERE = """\
meshes:
  - path: room.ply
camera: {width: 48, height: 36, fx: 40}
trajectory: {type: sphere, radius_min: 2.0, radius_max: 3.0, min_elevation_deg: 10, max_elevation_deg: 60, frames: 5}
noise: {preset: kinect_v1}
"""
ORBIT = """\
meshes:
  - path: room.ply
camera: {width: 48, height: 36, fx: 40}
trajectory: {type: orbit, radius: 2.5, frames: 6}
"""


def make_dataset(folder: Path, frames: int = 4, sphere: int = 2, orbit: int = 1) -> Path:
    """Scenes in ``folder/scenes`` (a random sphere trajectory with depth noise; an orbit), and a
    dataset file beside them naming them relatively."""
    scenes = folder / "scenes"
    scenes.mkdir(parents=True, exist_ok=True)
    write_small_room(scenes)
    (scenes / "sphere.yaml").write_text(SPHERE)
    (scenes / "orbit.yaml").write_text(ORBIT)
    path = folder / "data.yaml"
    text = f"seed: 7\nframes: {frames}\nscenes:\n  - path: scenes/sphere.yaml\n    sequences: {sphere}\n"
    path.write_text(text + (f"  - {{path: scenes/orbit.yaml, sequences: {orbit}}}\n" if orbit else ""))
    return path




def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


# ------------------------------------------------------------------------------------------- the file

def test_item_seeds_come_from_seed_sequences_and_differ():
    seeds = [item_seed(7, k) for k in range(1000)]
    assert len(set(seeds)) == 1000 and all(0 <= s < 2**63 for s in seeds)
    assert item_seed(7, 3) == int(np.random.SeedSequence([7, 3]).generate_state(1, np.uint64)[0]) >> 1
    assert item_seed(7, 3) != item_seed(8, 3)


def test_dataset_items_count_through_the_scenes_in_order(tmp_path):
    dataset = load_dataset(make_dataset(tmp_path, sphere=2, orbit=3))
    items = dataset.items()
    assert [i.name for i in items] == ["sphere-0000", "sphere-0001", "orbit-0002", "orbit-0003", "orbit-0004"]
    assert [i.seed for i in items] == [item_seed(7, k) for k in range(5)]
    assert items[2].scene.path.resolve() == (tmp_path / "scenes" / "orbit.yaml").resolve()
    assert (dataset.seed, dataset.frames) == (7, 4)


BAD_DATASETS = [
    ("", "data.yaml: must be a mapping with seed, frames and scenes"),
    ("- a\n- b\n", "data.yaml: must be a mapping with seed, frames and scenes"),
    ("seed: 7\nscenes: [\n", "data.yaml: YAML syntax error"),
    ("seed: 7\n", "data.yaml: scenes: required key missing"),
    ("seed: 7\nscenes: []\n", "data.yaml: scenes: must have at least 1 item"),
    ("sede: 7\nscenes: [{path: scenes/orbit.yaml}]\n", "data.yaml: sede: unknown key (did you mean 'seed'?)"),
    ("seed: -1\nscenes: [{path: scenes/orbit.yaml}]\n", "data.yaml: seed: must be >= 0, got -1"),
    ("seed: 1.5\nscenes: [{path: scenes/orbit.yaml}]\n", "data.yaml: seed: must be an integer, got 1.5"),
    ("frames: 0\nscenes: [{path: scenes/orbit.yaml}]\n", "data.yaml: frames: must be >= 1, got 0"),
    ("scenes: [{path: scenes/orbit.yaml, sequences: 0}]\n", "data.yaml: scenes[0].sequences: must be >= 1, got 0"),
    ("scenes: [{path: scenes/orbit.yaml, sequence: 2}]\n",
     "data.yaml: scenes[0].sequence: unknown key (did you mean 'sequences'?)"),
    ("scenes: [{path: scenes/nope.yaml}]\n", "data.yaml: scenes[0].path: scene file not found: "),
    ("scenes: [{path: 3}]\n", "data.yaml: scenes[0].path: must be a string, got 3"),
    ("seed: 1\nseed: 2\nscenes: [{path: scenes/orbit.yaml}]\n",
     "data.yaml: YAML syntax error at line 2: duplicate key"),
    (f"scenes: [{{path: scenes/orbit.yaml, sequences: {MAX_SEQUENCES}}}, {{path: scenes/orbit.yaml}}]\n",
     f"data.yaml: scenes: {MAX_SEQUENCES + 1} sequences in all, more than {MAX_SEQUENCES}; split the dataset"),
    ("frames: 1000\nscenes: [{path: scenes/orbit.yaml, sequences: 20000}]\n",
     "data.yaml: frames: 20000 sequences x 1000 frames is more than 10000000 frames; split the dataset"),
    ("scenes: [{path: scenes/bad.yaml}]\n", "scenes/bad.yaml: camera.fx: must be > 0, got -1"),
]


@pytest.mark.parametrize(("text", "message"), BAD_DATASETS)
def test_a_bad_dataset_file_gets_one_line_exit_2_and_nothing_written(tmp_path, monkeypatch, capsys, text, message):
    make_dataset(tmp_path)
    (tmp_path / "scenes" / "bad.yaml").write_text(ORBIT.replace("fx: 40", "fx: -1"))
    (tmp_path / "data.yaml").write_text(text)
    monkeypatch.chdir(tmp_path)
    assert main(["batch", "data.yaml", "--out", "out"]) == 2
    line = one_line(capsys)
    assert line.startswith("camloop: " + message), line
    assert not (tmp_path / "out").exists()


def test_a_dataset_path_that_is_missing_a_folder_or_a_fifo_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    os.mkfifo(tmp_path / "fifo.yaml")
    (tmp_path / "folder.yaml").mkdir()
    for name, message in (("missing.yaml", "missing.yaml: dataset file not found"),
                          ("fifo.yaml", "fifo.yaml: is not a regular file"),
                          ("folder.yaml", "folder.yaml: is not a regular file")):
        assert main(["batch", name, "--out", "out"]) == 2
        assert one_line(capsys).startswith("camloop: " + message)
    assert not (tmp_path / "out").exists()


def test_batch_help_has_no_per_sequence_seed_or_frames(capsys):
    with pytest.raises(SystemExit):
        main(["batch", "--help"])
    text = capsys.readouterr().out
    assert "--workers" in text and "--ray" in text and "--seed" not in text and "--frames" not in text


# ------------------------------------------------------------------------------------------- the batch

@pytest.mark.render
@pytest.mark.slow
def test_batch_writes_one_ordinary_sequence_per_item_and_an_index(tmp_path):
    data = make_dataset(tmp_path)
    a, b, single = tmp_path / "a", tmp_path / "b", tmp_path / "single"
    assert main(["batch", str(data), "--out", str(a), "--no-video", "--workers", "1"]) == 0
    assert sorted(p.name for p in a.iterdir()) == [".camloop-owned", INDEX, "orbit-0002", "sphere-0000", "sphere-0001"]
    index = json.loads((a / INDEX).read_text())
    assert index["format"] == INDEX_FORMAT and index["seed"] == 7
    assert [(i["name"], i["scene"], i["seed"], i["frames"], i["status"]) for i in index["items"]] == [
        ("sphere-0000", "scenes/sphere.yaml", item_seed(7, 0), 4, "done"),
        ("sphere-0001", "scenes/sphere.yaml", item_seed(7, 1), 4, "done"),
        ("orbit-0002", "scenes/orbit.yaml", item_seed(7, 2), 4, "done")]
    for item in index["items"]:
        manifest = a / item["name"] / "manifest.json"
        assert item["manifest_sha256"] == hashlib.sha256(manifest.read_bytes()).hexdigest()
        assert json.loads(manifest.read_text())["seed"] == item["seed"]
    # The random sampler and the noise draw from the item's seed: two sequences of one scene differ.
    assert (a / "sphere-0000/rgb/000000.png").read_bytes() != (a / "sphere-0001/rgb/000000.png").read_bytes()
    # Each item is exactly the plain render with its seed and frame count.
    assert main(["render", str(tmp_path / "scenes/sphere.yaml"), "--out", str(single), "--no-video",
                 "--seed", str(item_seed(7, 1)), "--frames", "4"]) == 0
    assert tree_digest(single) == tree_digest(a / "sphere-0001")
    # Frames scheduled across sequences on two workers: the same bytes.
    assert main(["batch", str(data), "--out", str(b), "--no-video", "--workers", "2"]) == 0
    assert tree_digest(a) == tree_digest(b)


@pytest.mark.render
def test_a_second_batch_into_a_folder_is_refused(tmp_path, capsys):
    data = make_dataset(tmp_path, frames=2, sphere=1, orbit=0)
    out = tmp_path / "out"
    out.mkdir()
    # Another camloop process writing the folder holds its lock (here: this test, as that process would).
    with FolderLock(out):
        assert main(["batch", str(data), "--out", str(out), "--no-video"]) == 2
        assert one_line(capsys) == (f"camloop: {out}: is being written by another camloop process (PID {os.getpid()}); "
                                    "wait for it or stop it")
    assert sorted(p.name for p in out.iterdir()) == []
    assert main(["batch", str(data), "--out", str(out), "--no-video"]) == 0
    before = tree_digest(out)
    capsys.readouterr()
    # A finished batch: refused without --overwrite, nothing to --resume.
    assert main(["batch", str(data), "--out", str(out), "--no-video"]) == 2
    assert "is not empty; use --resume to finish an interrupted batch or --overwrite" in one_line(capsys)
    assert main(["batch", str(data), "--out", str(out), "--no-video", "--resume"]) == 2
    assert "is a finished batch; nothing to resume" in one_line(capsys)
    assert tree_digest(out) == before
    # A sequence folder is not a batch folder.
    assert main(["batch", str(data), "--out", str(out / "sphere-0000"), "--no-video", "--overwrite"]) == 2
    assert "is a camloop sequence, not a camloop batch" in one_line(capsys)


@pytest.mark.render
@pytest.mark.slow
def test_overwrite_replaces_a_batch_and_keeps_the_users_files(tmp_path):
    data = make_dataset(tmp_path, frames=2, sphere=2, orbit=0)
    out, ref = tmp_path / "out", tmp_path / "ref"
    assert main(["batch", str(data), "--out", str(ref), "--no-video"]) == 0
    data3 = tmp_path / "data3.yaml"
    data3.write_text(data.read_text().replace("sequences: 2", "sequences: 3"))
    assert main(["batch", str(data3), "--out", str(out), "--no-video"]) == 0
    (out / "notes.txt").write_text("mine")
    assert main(["batch", str(data), "--out", str(out), "--no-video", "--overwrite"]) == 0
    # The third item of the old batch is gone, the user's file stays, the rest is the new batch.
    assert not (out / "sphere-0002").exists() and (out / "notes.txt").read_text() == "mine"
    digest = tree_digest(out)
    digest.pop("notes.txt")
    assert digest == tree_digest(ref)


@pytest.mark.render
@pytest.mark.slow
def test_a_batch_killed_with_kill_9_and_resumed_is_byte_identical(tmp_path):
    data = make_dataset(tmp_path, frames=12, sphere=2, orbit=1)
    ref, out = tmp_path / "ref", tmp_path / "out"
    assert main(["batch", str(data), "--out", str(ref)]) == 0
    cmd = [sys.executable, "-m", "pipeline", "batch", str(data), "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(cmd, env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline and len(list(out.rglob("*.png"))) < 30:
        time.sleep(0.02)
    assert proc.poll() is None, "the batch ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    written = len(list(out.rglob("rgb/*.png")))
    assert 0 < written < 36
    done = subprocess.run(cmd + ["--resume"], env=env(), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert tree_digest(out) == tree_digest(ref)
    assert not list(out.rglob(".*tmp-*")) and not list(out.rglob(LOCK_FILE)) and not (out / BATCH_JOB_FILE).exists()
