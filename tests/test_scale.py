"""Scaling out (issue 11): --workers N|auto and Ray, for real (a local Ray cluster the test starts, 2 CPUs).

Byte-identical to one local worker: ``--workers 2``, ``--ray ADDRESS`` with an actor killed with SIGKILL
mid-render (found by its PID: Ray restarts it and runs its frames again) and the command then
interrupted and resumed, and a batch with ``--ray local`` (the cluster the command starts for itself is
gone when it ends). The Ray tests are few
and small (tiny images, few frames) and leave no process behind.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from scenes import cli_env as env
from scenes import tree_digest, write_small_room

from pipeline.cli.main import main
from pipeline.cli.render import workers_arg
from pipeline.errors import CamloopError
from pipeline.jobs.executors import InlineExecutor, available_cores
from pipeline.render.frames import local_workers
from pipeline.render.options import RenderOptions

REPO = Path(__file__).resolve().parents[1]

SCENE = """\
meshes:
  - path: room.ply
camera: {{width: {w}, height: {h}, fx: {f}}}
trajectory: {{type: orbit, radius: 2.5, height: 1.2, frames: {frames}}}
"""


def make_scene(folder: Path, frames: int = 6, w: int = 48, h: int = 36) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    write_small_room(folder)
    path = folder / "scene.yaml"
    path.write_text(SCENE.format(w=w, h=h, f=0.8 * w, frames=frames))
    return path




def ray_processes() -> dict[int, str]:
    """PID -> command line of every Ray process on the machine (actors, raylets, GCS servers)."""
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            cmd = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if cmd.startswith("ray::") or "/ray/core/src/ray/" in cmd or "ray/_private/" in cmd:
            out[int(entry)] = cmd
    return out


def actor_pids() -> list[int]:
    """The PIDs of camloop's Ray actors (``ray::CamloopRayWorker...`` in ps)."""
    return sorted(pid for pid, cmd in ray_processes().items() if cmd.startswith("ray::CamloopRayWorker"))


def wait_gone(pids: set[int], seconds: float = 20.0) -> set[int]:
    deadline = time.monotonic() + seconds
    alive = set(pids)
    while alive and time.monotonic() < deadline:
        alive = {pid for pid in alive if Path(f"/proc/{pid}").exists()
                 and "zombie" not in Path(f"/proc/{pid}/status").read_text(errors="replace").lower()}
        time.sleep(0.2)
    return alive


# ------------------------------------------------------------------------------------------- options

def test_workers_auto_is_every_core_and_at_most_the_frames():
    assert workers_arg("auto") is None and workers_arg("3") == 3
    assert local_workers(RenderOptions(workers=None), 1000) == available_cores()
    assert local_workers(RenderOptions(workers=8), 3) == 3
    assert local_workers(RenderOptions(workers=1), 3) == 1
    with pytest.raises(CamloopError, match="--workers: must be >= 1 or auto"):
        RenderOptions(workers=0)
    with pytest.raises(CamloopError, match="--ray: must be a Ray address, auto or local"):
        RenderOptions(ray="")
    with pytest.raises(CamloopError, match="--shared-storage: is for Ray workers; give --ray too"):
        RenderOptions(shared_storage=True)


def test_workers_default_is_one_for_render_auto_for_a_batch_and_every_cluster_cpu_with_ray():
    from pipeline.cli.main import build_parser
    from pipeline.cli.render import options_from_args

    parser = build_parser()

    def workers(*argv: str) -> int | None:
        return options_from_args(parser.parse_args(list(argv))).workers

    assert workers("render", "s.yaml", "--out", "o") == 1 and workers("demo") == 1
    assert workers("render", "s.yaml", "--out", "o", "--ray", "auto") is None
    assert workers("render", "s.yaml", "--out", "o", "--ray", "auto", "--workers", "1") == 1
    assert workers("batch", "d.yaml", "--out", "o") is None
    assert workers("batch", "d.yaml", "--out", "o", "--workers", "2") == 2


def test_bad_workers_value_is_one_line(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["render", "s.yaml", "--out", "o", "--workers", "many"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["camloop: argument --workers: must be a number or auto, got 'many' (see camloop --help)"]


def _square(x: int) -> int:
    return x * x


def test_inline_executor_runs_items_in_order_and_closes():
    closed = []
    with InlineExecutor(lambda: None, (), _square, close=lambda: closed.append(True)) as ex:
        assert list(ex.run(range(5))) == [0, 1, 4, 9, 16] and ex.share(b"x") is None and not ex.remote
    assert closed == [True]


@pytest.mark.render
@pytest.mark.slow
def test_workers_auto_and_two_give_the_bytes_of_one_worker(tmp_path):
    scene = make_scene(tmp_path, frames=5)
    one, two, auto = tmp_path / "one", tmp_path / "two", tmp_path / "auto"
    assert main(["render", str(scene), "--out", str(one)]) == 0
    assert main(["render", str(scene), "--out", str(two), "--workers", "2"]) == 0
    assert main(["render", str(scene), "--out", str(auto), "--workers", "auto"]) == 0
    assert tree_digest(one) == tree_digest(two) == tree_digest(auto)


# ------------------------------------------------------------------------------------------- Ray

def test_ray_at_an_address_with_no_cluster_is_one_line_and_nothing_written(tmp_path, capsys):
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        pytest.skip("this process is connected to a Ray cluster already")
    scene = make_scene(tmp_path, frames=1)
    assert main(["render", str(scene), "--out", str(tmp_path / "o"), "--ray", "127.0.0.1:1"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == ["camloop: --ray: cannot connect to a Ray cluster at '127.0.0.1:1' (nothing answers at "
                     "127.0.0.1:1: Connection refused); start one with `ray start --head`, or use --ray local"]
    assert not (tmp_path / "o").exists() and not ray.is_initialized()



@pytest.fixture(scope="module")
def ray_cluster():
    """A local Ray cluster of 2 CPUs started by this test process: its address; shut down afterwards,
    every process of it gone."""
    ray = pytest.importorskip("ray")
    before = set(ray_processes())
    ray.init(num_cpus=2, include_dashboard=False, logging_level="warning")
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ours = set(ray_processes()) - before
        ray.shutdown()
        assert not wait_gone(ours), "Ray processes left behind"


def frames_in(folder: Path) -> int:
    return len(list((folder / "rgb").glob("*.png"))) if (folder / "rgb").is_dir() else 0


@pytest.mark.render
@pytest.mark.slow
def test_ray_render_with_an_actor_killed_then_interrupted_and_resumed_is_byte_identical(tmp_path, ray_cluster):
    """SIGKILL to one actor (found by its PID) mid-render: Ray restarts it and renders its frames again;
    then SIGINT to the command: exit 130 within 5 s, one line; --resume on the cluster finishes it."""
    frames = 60
    scene = make_scene(tmp_path, frames=frames, w=96, h=72)
    ref, out = tmp_path / "ref", tmp_path / "ray"
    assert main(["render", str(scene), "--out", str(ref), "--no-video"]) == 0
    cmd = [sys.executable, "-m", "pipeline", "render", str(scene), "--out", str(out), "--no-video",
           "--ray", ray_cluster]
    proc = subprocess.Popen(cmd, env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    killed, at_kill, stopped = None, None, None
    deadline = time.monotonic() + 180
    while proc.poll() is None and time.monotonic() < deadline and stopped is None:
        written, pids = frames_in(out), actor_pids()
        if killed is None and written >= 2 and pids:
            killed, at_kill = pids[0], written
            os.kill(killed, signal.SIGKILL)
        elif killed is not None and written >= at_kill + 3:
            proc.send_signal(signal.SIGINT)
            stopped = time.monotonic()
        time.sleep(0.01)
    _, stderr = proc.communicate(timeout=60)
    assert killed is not None and stopped is not None, "the render ended before it could be killed and stopped"
    assert proc.returncode == 130, stderr
    assert time.monotonic() - stopped < 5.0
    assert stderr.strip().splitlines() == ["camloop: interrupted; run again with --resume to finish"]
    assert at_kill < frames_in(out) < frames
    assert wait_gone({killed, *actor_pids()}) == set()   # the stopped command's actors are gone
    done = subprocess.run(cmd + ["--resume"], env=env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert tree_digest(out) == tree_digest(ref)


@pytest.mark.render
@pytest.mark.slow
def test_a_batch_on_ray_local_gives_the_bytes_of_a_local_batch(tmp_path):
    """``--ray local`` starts its own cluster (2 CPUs here) and shuts it down: nothing is left. With
    ``--shared-storage`` the actors write the PNGs into the folder themselves (one machine: shared)."""
    pytest.importorskip("ray")
    scene = make_scene(tmp_path / "scenes", frames=3)
    data = tmp_path / "data.yaml"
    data.write_text(f"seed: 3\nframes: 3\nscenes:\n  - path: {scene.relative_to(tmp_path)}\n    sequences: 3\n")
    local, on_ray = tmp_path / "local", tmp_path / "on_ray"
    assert main(["batch", str(data), "--out", str(local), "--workers", "2", "--no-video"]) == 0
    before = set(ray_processes())
    done = subprocess.run([sys.executable, "-m", "pipeline", "batch", str(data), "--out", str(on_ray), "--ray", "local",
                           "--shared-storage", "--no-video"], env=env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert tree_digest(on_ray) == tree_digest(local)
    assert wait_gone(set(ray_processes()) - before) == set(), "the command's Ray cluster outlived it"
