"""Faults of the job layer (issue 10): ownership of output folders, one writer at a time, interrupts, resume.

Every test runs the real CLI in a subprocess and asserts the exit code, the one line on stderr and that
nothing outside the command's own files changed (a snapshot of the folder tree, sha256 of every file,
before and after).
"""
from __future__ import annotations

import hashlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scenes import cli_env as env
from scenes import write_small_room

from pipeline.formats.sequence import SequenceWriter
from pipeline.geometry.camera import Intrinsics
from pipeline.jobs import ownership
from pipeline.jobs.lock import LOCK_FILE, FolderLock

REPO = Path(__file__).resolve().parents[1]
INTERRUPTED = "camloop: interrupted; run again with --resume to finish"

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


def make_scene(folder: Path, frames: int = 4, w: int = 48, h: int = 36) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    write_small_room(folder)
    f = 0.8 * w
    scene = folder / "scene.yaml"
    scene.write_text(SCENE_YAML.format(w=w, h=h, f=f, cx=(w - 1) / 2, cy=(h - 1) / 2, frames=frames))
    return scene


def snapshot(root: Path) -> dict[str, str]:
    """Every entry under ``root`` (not following symlinks): files by sha256, folders, symlinks by target."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            path = Path(dirpath) / name
            rel = path.relative_to(root).as_posix()
            if path.is_symlink():
                out[rel] = "-> " + os.readlink(path)
            elif path.is_dir():
                out[rel] = "dir"
            else:
                out[rel] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out



def camloop(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline", *args], capture_output=True, text=True, env=env(),
                          cwd=cwd)


def one_line(result: subprocess.CompletedProcess, code: int = 2) -> str:
    assert result.returncode == code, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    return lines[0]


def write_sequence(root: Path, scene: Path, n: int = 3) -> Path:
    """A finished sequence as an older camloop wrote it (a valid manifest, no ownership record)."""
    intr = Intrinsics(width=40, height=30, fx=32.0, fy=32.0, cx=19.5, cy=14.5)
    writer = SequenceWriter(root, intr)
    rng = np.random.default_rng(0)
    poses = np.repeat(np.eye(4)[None], n, axis=0)
    poses[:, :3, 3] = [[0.1 * i, 0.0, 1.5] for i in range(n)]
    poses[:, :3, :3] = np.diag([1.0, -1.0, -1.0])    # looking down at the floor
    for i in range(n):
        writer.write_frame(i, rng.integers(0, 255, (30, 40, 3), dtype=np.uint8), np.full((30, 40), 1.5))
    writer.finish(np.arange(n) / 30.0, poses, scene_file=scene)
    return root


@pytest.fixture
def scene(tmp_path) -> Path:
    return make_scene(tmp_path / "scene")


@pytest.fixture
def old_sequence(tmp_path, scene) -> Path:
    return write_sequence(tmp_path / "seq", scene)


# ------------------------------------------------------------------------------------------ ownership

@pytest.mark.slow
@pytest.mark.parametrize("name, content", [("manifest.json", '{"name": "my web app", "start_url": "/"}'),
                                           (".camloop-job.json", "{}")])
def test_overwrite_refuses_a_folder_that_merely_holds_a_manifest_or_job_file(tmp_path, scene, name, content):
    app = tmp_path / "webapp"
    app.mkdir()
    (app / name).write_text(content)
    (app / "index.html").write_text("<html></html>")
    before = snapshot(tmp_path)
    line = one_line(camloop("render", str(scene), "--out", str(app), "--overwrite"))
    assert line == f"camloop: {app}: is not empty and is not a camloop sequence; refusing to overwrite it"
    assert snapshot(tmp_path) == before


@pytest.mark.slow
@pytest.mark.parametrize("command", ["render", "compare", "reconstruct"])
def test_an_empty_out_is_refused_and_the_current_folder_is_kept(tmp_path, scene, old_sequence, command):
    work = tmp_path / "work"
    work.mkdir()
    (work / "thesis.tex").write_text("years of work")
    args = {"render": ["render", str(scene), "--out", "", "--overwrite"],
            "compare": ["compare", str(old_sequence), "--out", ""],
            "reconstruct": ["reconstruct", str(old_sequence), "--out", "", "--overwrite"]}[command]
    before = snapshot(tmp_path)
    line = one_line(camloop(*args, cwd=work))
    assert line == 'camloop: --out: must name a folder, got ""' or line == (
        'camloop: --out: must name a file or folder, got ""'), line
    assert snapshot(tmp_path) == before


@pytest.mark.slow
def test_out_below_a_file_is_one_line(tmp_path, scene):
    (tmp_path / "out.txt").write_text("a file")
    before = snapshot(tmp_path)
    line = one_line(camloop("render", str(scene), "--out", str(tmp_path / "out.txt" / "seq")))
    assert line == f"camloop: {tmp_path / 'out.txt'}: exists and is not a folder"
    assert snapshot(tmp_path) == before


@pytest.mark.slow
def test_overwrite_never_goes_through_a_symlink(tmp_path, scene, old_sequence):
    link = tmp_path / "link"
    link.symlink_to(old_sequence)
    before = snapshot(tmp_path)
    line = one_line(camloop("render", str(scene), "--out", str(link), "--overwrite"))
    assert line.startswith(f"camloop: {link}: is a symlink; camloop only overwrites the folder itself")
    assert snapshot(tmp_path) == before


@pytest.mark.slow
def test_overwrite_refuses_when_the_scene_lives_in_the_folder(tmp_path, old_sequence):
    # The scene file copied into the sequence (scene.yaml) is camloop's own file; rendering from it with
    # --overwrite would delete the input.
    write_small_room(old_sequence)
    (old_sequence / "scene.yaml").write_text(SCENE_YAML.format(w=40, h=30, f=32, cx=19.5, cy=14.5, frames=3))
    before = snapshot(tmp_path)
    line = one_line(camloop("render", str(old_sequence / "scene.yaml"), "--out", str(old_sequence), "--overwrite"))
    assert line.startswith(f"camloop: {old_sequence}: holds ") and "an input of this command" in line
    assert snapshot(tmp_path) == before


@pytest.mark.render
def test_overwrite_of_a_sequence_deletes_exactly_what_camloop_wrote(tmp_path, scene):
    seq = tmp_path / "seq"
    assert camloop("render", str(scene), "--out", str(seq), "--no-video", "--frames", "4").returncode == 0
    (seq / "my_notes.txt").write_text("observations")
    (seq / "rgb" / "mine.png").write_bytes(b"my picture")
    photos = tmp_path / "photos"
    photos.mkdir()
    (photos / "holiday.png").write_bytes(b"holiday")
    shutil.rmtree(seq / "depth")
    (seq / "depth").symlink_to(photos)        # a symlink camloop did not make: never written through
    before = snapshot(tmp_path)
    line = one_line(camloop("render", str(scene), "--out", str(seq), "--no-video", "--frames", "2", "--overwrite"))
    assert line == f"camloop: {seq / 'depth'}: is a symlink camloop did not make; refusing to write through it"
    assert snapshot(tmp_path) == before
    (seq / "depth").unlink()
    r = camloop("render", str(scene), "--out", str(seq), "--no-video", "--frames", "2", "--overwrite")
    assert r.returncode == 0, r.stderr
    assert (seq / "my_notes.txt").read_text() == "observations" and (seq / "rgb" / "mine.png").read_bytes() == (
        b"my picture")
    assert sorted(p.name for p in (seq / "rgb").iterdir()) == ["000000.png", "000001.png", "mine.png"]
    assert snapshot(photos) == {"holiday.png": hashlib.sha256(b"holiday").hexdigest()}
    record = (seq / ".camloop-owned").read_text().splitlines()
    assert "my_notes.txt" not in record and "rgb/000003.png" not in record and "rgb/000001.png" in record


@pytest.mark.render
def test_overwrite_of_an_older_sequence_keeps_files_it_does_not_list_or_that_changed(tmp_path, scene, old_sequence):
    (old_sequence / "my_notes.txt").write_text("mine")
    (old_sequence / "transforms.json").write_text("{}\n")    # edited by the user: no longer camloop's
    before = snapshot(tmp_path)
    line = one_line(camloop("render", str(scene), "--out", str(old_sequence), "--overwrite", "--no-video"))
    assert line == (f"camloop: {old_sequence / 'transforms.json'}: exists and was not written by camloop "
                    "(or was changed since); refusing to replace it")
    assert snapshot(tmp_path) == before
    (old_sequence / "transforms.json").unlink()
    assert camloop("render", str(scene), "--out", str(old_sequence), "--overwrite", "--no-video").returncode == 0
    assert (old_sequence / "my_notes.txt").read_text() == "mine"
    assert json.loads((old_sequence / "camera.json").read_text())["width"] == 48   # the new render's


@pytest.mark.slow
def test_reconstruct_never_overwrites_a_foreign_folder_its_input_or_an_ancestor_of_it(tmp_path, old_sequence):
    docs = tmp_path / "Documents"
    docs.mkdir()
    (docs / "thesis.pdf").write_bytes(b"%PDF")
    before = snapshot(tmp_path)
    cases = [(str(docs), tmp_path, f"camloop: {docs}: is not empty and is not a camloop reconstruction; "
                                   "refusing to overwrite it"),
             (str(old_sequence), tmp_path, f"camloop: {old_sequence}: is the input of this command; "
                                           "refusing to overwrite it"),
             (".", tmp_path, f"camloop: .: holds {old_sequence}, an input of this command; refusing to overwrite it")]
    for out, cwd, expected in cases:
        line = one_line(camloop("reconstruct", str(old_sequence), "--out", out, "--overwrite", "--no-eval",
                                "--voxel", "0.05", cwd=cwd))
        assert line == expected
        assert snapshot(tmp_path) == before


@pytest.mark.slow
def test_reconstruct_validates_every_frame_before_it_deletes_or_creates_anything(tmp_path, old_sequence):
    args = ["--no-eval", "--voxel", "0.05", "--method", "points"]
    first = camloop("reconstruct", str(old_sequence), *args)
    assert first.returncode == 0, first.stderr
    recon = old_sequence / "reconstruction"
    assert set(os.listdir(recon)) == ownership.read_record(recon).files | {".camloop-owned"}
    rgb = old_sequence / "rgb" / "000001.png"
    rgb.write_bytes(rgb.read_bytes()[:60])       # truncated after the header
    before = snapshot(tmp_path)
    line = one_line(camloop("reconstruct", str(old_sequence), *args, "--overwrite"))
    assert str(rgb) in line
    assert snapshot(tmp_path) == before          # the earlier reconstruction is still there
    elsewhere = tmp_path / "recon"
    one_line(camloop("reconstruct", str(old_sequence), *args, "--out", str(elsewhere)))
    assert not elsewhere.exists()                # no empty folder left behind


@pytest.mark.slow
def test_compare_out_refuses_a_folder_that_is_not_a_compare_report(tmp_path, old_sequence, scene):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "frame_000001.png").write_bytes(b"my own figure")
    (mine / "report.md").write_text("# my report")
    before = snapshot(tmp_path)
    line = one_line(camloop("compare", str(old_sequence), "--scene", str(scene), "--out", str(mine)))
    assert line == f"camloop: {mine}: is not empty and is not a camloop compare report; refusing to overwrite it"
    assert snapshot(tmp_path) == before
    line = one_line(camloop("compare", str(old_sequence), "--scene", str(scene), "--out", str(old_sequence)))
    assert line == f"camloop: {old_sequence}: is the input of this command; refusing to overwrite it"
    assert snapshot(tmp_path) == before


@pytest.mark.slow
def test_compare_replaces_only_its_own_report_files(tmp_path, old_sequence, scene):
    out = tmp_path / "report"
    r = camloop("compare", str(old_sequence), "--scene", str(scene), "--out", str(out), "--pictures", "3",
                "--points", "100", "--quiet")
    assert r.returncode in (0, 1), r.stderr
    assert {"frame_000000.png", "frame_000001.png", "frame_000002.png"} <= set(os.listdir(out))
    (out / "notes.txt").write_text("mine")
    (out / "frame_000099.png").write_bytes(b"my figure")
    r = camloop("compare", str(old_sequence), "--scene", str(scene), "--out", str(out), "--pictures", "1",
                "--points", "100", "--quiet")
    assert r.returncode in (0, 1), r.stderr
    names = set(os.listdir(out))
    assert "frame_000001.png" not in names and "frame_000002.png" not in names    # its own earlier pictures
    assert (out / "notes.txt").read_text() == "mine" and (out / "frame_000099.png").read_bytes() == b"my figure"
    assert ownership.read_record(out).files == {"report.json", "report.md", "sequence.png", "frame_000000.png"}
    assert LOCK_FILE not in names


# --------------------------------------------------------------------------------------- ownership API

def test_clear_deletes_recorded_regular_files_and_their_temp_files_only(tmp_path):
    root = tmp_path / "seq"
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    for rel in ("rgb/000000.png", "rgb/000001.png", "depth/000000.png", "camera.json", "notes.txt"):
        (root / rel).write_bytes(b"x")
    (root / "rgb" / ".000001.png.tmp-123").write_bytes(b"partial")
    (root / "rgb" / ".notes.txt.tmp-1").write_bytes(b"a user file that looks like a temp file")
    (root / "..camloop-owned.tmp-99").write_bytes(b"partial record")   # temp_path_for(".camloop-owned")
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "000000.png").write_bytes(b"precious")
    shutil.rmtree(root / "depth")
    (root / "depth").symlink_to(outside)
    record = ownership.write_record(root, "sequence", ["rgb/000000.png", "rgb/000001.png", "depth/000000.png",
                                                       "camera.json"])
    ownership.clear(root, record)
    assert snapshot(root) == {".camloop-owned": hashlib.sha256((root / ".camloop-owned").read_bytes()).hexdigest(),
                              "notes.txt": hashlib.sha256(b"x").hexdigest(), "rgb": "dir",
                              "rgb/.notes.txt.tmp-1": snapshot(root)["rgb/.notes.txt.tmp-1"],
                              "depth": f"-> {outside}"}
    assert (outside / "000000.png").read_bytes() == b"precious"


def test_folders_of_an_older_camloop_are_adopted_by_their_own_listing(tmp_path, old_sequence):
    manifest = json.loads((old_sequence / "manifest.json").read_text())
    assert ownership.legacy_record(old_sequence, "sequence").files == set(manifest["files"]) | {"manifest.json"}
    (old_sequence / "rgb.txt").write_text("edited by the user\n")
    assert "rgb.txt" not in ownership.legacy_record(old_sequence, "sequence").files
    report = tmp_path / "report"
    report.mkdir()
    (report / "report.json").write_text(json.dumps({"verdict": "agrees", "pictures": {
        "sequence": "sequence.png", "frames": {"0": "frame_000000.png", "1": "../escape.png"}}}))
    assert ownership.legacy_record(report, "compare").files == {"report.json", "report.md", "sequence.png",
                                                                "frame_000000.png"}
    recon = tmp_path / "recon"
    recon.mkdir()
    (recon / "metrics.json").write_text(json.dumps({"sizes": {}, "files": {"cloud": "cloud.ply", "x": "/etc/x"}}))
    assert ownership.legacy_record(recon, "reconstruction").files == {"metrics.json", "cloud.ply"}
    assert ownership.legacy_record(recon, "sequence") is None and ownership.legacy_record(report, "sequence") is None


@pytest.mark.parametrize("text", ["camloop-owned 1 sequence\n../etc/passwd\n", "camloop-owned 1 sequence\n/abs\n",
                                  "camloop-owned 2 sequence\n", "something else\n", "camloop-owned 1 sequence\n.\n"])
def test_an_invalid_record_is_refused_naming_it(tmp_path, text):
    (tmp_path / ".camloop-owned").write_text(text)
    with pytest.raises(ownership.CamloopError, match="invalid camloop record"):
        ownership.check_replaceable(tmp_path, "sequence")


# -------------------------------------------------------------------------------------------------- lock

def hold_lock(folder: Path) -> subprocess.Popen:
    """Another real process holding ``folder``'s lock until it is killed."""
    code = ("import sys, time; from pipeline.jobs.lock import FolderLock; FolderLock(sys.argv[1]).acquire(); "
            "print('locked', flush=True); time.sleep(600)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(folder)], stdout=subprocess.PIPE, text=True, env=env())
    assert proc.stdout.readline().strip() == "locked"
    return proc


@pytest.mark.slow
def test_a_second_writer_is_refused_naming_the_holders_pid_and_a_killed_holder_does_not_block(tmp_path, scene,
                                                                                             old_sequence):
    report = old_sequence / "compare"
    report.mkdir()
    recon = old_sequence / "reconstruction"
    recon.mkdir()
    holders = [hold_lock(old_sequence), hold_lock(report), hold_lock(recon)]
    try:
        before = snapshot(tmp_path)
        busy = "is being written by another camloop process (PID {}); wait for it or stop it"
        commands = [(["render", str(scene), "--out", str(old_sequence), "--overwrite"], old_sequence, holders[0]),
                    (["render", str(scene), "--out", str(old_sequence), "--resume"], old_sequence, holders[0]),
                    (["compare", str(old_sequence), "--scene", str(scene)], report, holders[1]),
                    (["reconstruct", str(old_sequence), "--no-eval", "--overwrite"], recon, holders[2])]
        for args, folder, holder in commands:
            assert one_line(camloop(*args)) == f"camloop: {folder}: " + busy.format(holder.pid)
            assert snapshot(tmp_path) == before
    finally:
        for holder in holders:
            holder.kill()
            holder.wait()
    # The killed holders' lock files stay behind; they block nothing.
    assert (report / LOCK_FILE).exists()
    r = camloop("compare", str(old_sequence), "--scene", str(scene), "--pictures", "0", "--points", "100", "--quiet")
    assert r.returncode in (0, 1), r.stderr
    assert not (report / LOCK_FILE).exists() and (report / "report.json").is_file()


def test_lock_is_exclusive_between_processes_and_removed_on_release(tmp_path):
    holder = hold_lock(tmp_path)
    try:
        with pytest.raises(ownership.CamloopError, match=f"PID {holder.pid}"):
            FolderLock(tmp_path).acquire()
    finally:
        holder.kill()
        holder.wait()
    with FolderLock(tmp_path) as lock:
        assert (tmp_path / LOCK_FILE).read_text() == f"{os.getpid()}\n"
        with pytest.raises(ownership.CamloopError, match=f"PID {os.getpid()}"):
            FolderLock(tmp_path).acquire()
    assert not lock.path.exists()


# ------------------------------------------------------------------------------------ interrupts, resume

def live_group(pgid: int) -> list[int]:
    """Running (not zombie) processes of a process group."""
    pids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid and fields[0] != "Z":
                pids.append(int(entry))
    return pids


def lock_holder(folder: Path) -> int | None:
    try:
        return int((folder / LOCK_FILE).read_text())
    except (OSError, ValueError):
        return None


def start_render(scene: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "pipeline", "render", str(scene), "--out", str(out), *extra],
                            env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


POOL_SCRIPT = """
import sys
sys.path.insert(0, sys.argv[1])
import slow_import_worker as w
from pipeline.jobs.interrupts import interrupts_raise, report_interrupt
from pipeline.jobs.workers import WorkerPool
with interrupts_raise():
    try:
        with WorkerPool(2, w.init, (), w.task) as pool:
            print("started", flush=True)
            for _ in pool.run(range(8)):
                pass
    except KeyboardInterrupt:
        sys.exit(report_interrupt())
"""


@pytest.mark.slow
def test_ctrl_c_while_workers_are_still_importing_prints_one_line_and_no_worker_traceback():
    # The first spawned process starts multiprocessing's resource tracker, which unblocks SIGINT/SIGTERM in
    # the starting thread: workers started after it saw Ctrl-C mid-import and printed a traceback.
    proc = subprocess.Popen([sys.executable, "-c", POOL_SCRIPT, str(Path(__file__).parent)], env=env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    assert proc.stdout.readline().strip() == "started"
    time.sleep(0.3)   # the workers now sleep inside the import of their task's module
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=10)
    assert (proc.returncode, err.strip()) == (130, INTERRUPTED)


@pytest.mark.render
@pytest.mark.slow
def test_ctrl_c_or_sigterm_with_two_workers_exits_130_within_5_s_and_leaves_no_process(tmp_path):
    scene = make_scene(tmp_path / "scene", frames=80, w=160, h=120)
    rng = random.Random(10)
    out = tmp_path / "seq"
    for trial, (signum, to_group) in enumerate([(signal.SIGINT, True), (signal.SIGINT, True),
                                                 (signal.SIGTERM, False), (signal.SIGINT, True)]):
        proc = start_render(scene, out, "--workers", "2", *(["--resume"] if out.exists() else []))
        if trial == 1:   # a second render into the same folder while the first holds it; then Ctrl-C at once
            while proc.poll() is None and lock_holder(out) != proc.pid:
                time.sleep(0.01)
            second = camloop("render", str(scene), "--out", str(out), "--resume", "--workers", "2")
            assert one_line(second).endswith(f"(PID {proc.pid}); wait for it or stop it")
        else:
            time.sleep(rng.uniform(0.5, 3.0))
        assert proc.poll() is None, "the render ended before it was interrupted"
        sent = time.monotonic()
        (os.killpg if to_group else os.kill)(proc.pid, signum)    # Ctrl-C reaches the whole group
        try:
            _, err = proc.communicate(timeout=5)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            pytest.fail(f"trial {trial}: no exit within 5 s of signal {signum}")
        assert time.monotonic() - sent < 5
        assert proc.returncode == 130 and err.strip() == INTERRUPTED, (trial, proc.returncode, err)
        deadline = time.monotonic() + 1.0
        while live_group(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert live_group(proc.pid) == [], f"trial {trial}: processes left"
        assert not (out / "manifest.json").exists()
    done = camloop("render", str(scene), "--out", str(out), "--resume", "--workers", "2")
    assert done.returncode == 0, done.stderr
    reference = tmp_path / "reference"
    assert camloop("render", str(scene), "--out", str(reference)).returncode == 0
    assert snapshot(out) == snapshot(reference)


@pytest.mark.render
def test_resume_removes_the_temp_files_of_interrupted_writes_and_ends_byte_identical(tmp_path, scene):
    from pipeline.render.job import JOB_FILE, plan_render

    reference, seq = tmp_path / "reference", tmp_path / "seq"
    for out in (reference, seq):
        assert camloop("render", str(scene), "--out", str(out)).returncode == 0
    # The state of a render killed during the video: frames done, metadata and video not yet.
    plan, _ = plan_render(scene, tmp_path / "elsewhere")
    for rel in ("manifest.json", "rgb.txt", "camera.json", "flythrough.mp4", "rgb/000003.png", "depth/000003.png"):
        (seq / rel).unlink()
    (seq / JOB_FILE).write_text(json.dumps(plan.job, indent=2, sort_keys=True) + "\n")
    (seq / "rgb" / ".000003.png.tmp-4242").write_bytes(b"half a PNG")
    (seq / ".flythrough.mp4.tmp-4242.mp4").write_bytes(b"half a video")
    (seq / ".camera.json.tmp-4242").write_bytes(b"{")
    (seq / LOCK_FILE).write_text("4242\n")            # the killed process's lock file
    r = camloop("render", str(scene), "--out", str(seq), "--resume")
    assert r.returncode == 0, r.stderr
    assert snapshot(seq) == snapshot(reference)


@pytest.mark.render
@pytest.mark.slow
def test_kill_resume_trials_script_fast_version(tmp_path):
    r = subprocess.run([sys.executable, str(REPO / "scripts" / "kill-resume-trials"), "--trials", "2", "--workers",
                        "2", "--frames", "10", "--width", "96", "--keep", str(tmp_path)], capture_output=True,
                       text=True, env=dict(env(), CAMLOOP_PY=sys.executable))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2/2 trials byte-identical" in r.stdout
