"""Scaling out (issue 11): local workers, the single-thread cost of a frame, Ray vs local, a batch on Ray.

One run, ratios. The scene is camloop's default scene (textured room, 640x480), without the video (its
encoding is one serial pass at the end, the same in every case).

    .venv/bin/python benchmarks/bench_scale.py [--frames 120] [--batch-frames 20] [--skip-ray]

1. ``--workers 2`` vs ``--workers 1`` (target >= 1.15x on a 2-core machine), end to end through
   :func:`pipeline.render.job.render_sequence` (worker start-up included).
2. The CPU time of one frame in a single-threaded worker (``LP_NUM_THREADS=1``: rasterise, read back,
   encode both PNGs), from the process's own CPU clock, so it holds on a loaded machine too. A machine
   with C free cores renders about C / t frames per second; one million VGA frames in an hour need
   1e6 * t / 3600 cores.
3. ``--ray local`` vs ``--workers 2``, the same render (target >= 0.9x): once end to end through the CLI
   (the Ray cluster's own start-up included), and once on a cluster already running (what a user of a
   cluster sees: actors started, the scene sent, PNG bytes back to the driver).
4. A batch of 4 sequences x ``--batch-frames`` frames, on the running Ray cluster vs ``--workers 2``.

The machine's load average is printed beside every figure: other processes slow every figure down, and
the ratios only hold when the load stays the same through a pair.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
SCENE = REPO / "assets" / "default" / "scene.yaml"


def _load() -> str:
    return f"load {os.getloadavg()[0]:.1f}"


def timed_render(out: Path, frames: int, **options) -> float:
    """Seconds of one render_sequence (no video) into a fresh folder."""
    from pipeline.render.job import render_sequence

    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    render_sequence(SCENE, out, frames=frames, video=False, **options)
    return time.perf_counter() - start


def timed_cli(out: Path, *args: str) -> float:
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "pipeline", *args, "--out", str(out), "--no-video"], check=True,
                   env=dict(os.environ, PYTHONPATH=str(REPO)), stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


_CPU_PROBE = """
import os, resource, sys, time
from pipeline.formats.sequence import SequenceWriter
from pipeline.render.renderer import Renderer
from pipeline.scene import load_scene, trajectory_from_spec
scene = load_scene(sys.argv[1])
poses = trajectory_from_spec(scene.trajectory, frames=int(sys.argv[2])).T_world_cam
writer = SequenceWriter(sys.argv[3], scene.camera)
with Renderer(scene, scene.camera) as renderer:
    renderer.render(poses[0])
    cpu = lambda: sum(resource.getrusage(resource.RUSAGE_SELF)[:2])
    c0, t0 = cpu(), time.perf_counter()
    for i, T in enumerate(poses):
        r = renderer.render(T, frame=i)
        writer.encode_frame(i, r.color, r.depth)
    print(cpu() - c0, time.perf_counter() - t0)
"""


def single_thread_cpu(frames: int, tmp: Path) -> tuple[float, float]:
    """(CPU seconds, wall seconds) per frame of one single-threaded worker: render + both PNGs encoded."""
    env = dict(os.environ, PYTHONPATH=str(REPO), LP_NUM_THREADS="1", PYOPENGL_PLATFORM="osmesa")
    out = subprocess.run([sys.executable, "-c", _CPU_PROBE, str(SCENE), str(frames), str(tmp / "probe")],
                         env=env, check=True, capture_output=True, text=True).stdout.split()
    return float(out[0]) / frames, float(out[1]) / frames


def timed_batch(tmp: Path, out: Path, frames: int, **options) -> float:
    from pipeline.render.batch import run_batch

    data = tmp / "dataset.yaml"
    data.write_text(f"seed: 1\nframes: {frames}\nscenes:\n  - path: {SCENE}\n    sequences: 4\n")
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    run_batch(data, out, video=False, **options)
    return time.perf_counter() - start


def measure(n: int, batch_frames: int, skip_ray: bool) -> list[dict]:
    """Run the four measurements (printing each) and return their rows (benchrows protocol)."""
    import benchrows

    cores = len(os.sched_getaffinity(0))
    print(f"{cores} cores, default scene 640x480, {n} frames, no video")
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        load = _load()
        one = timed_render(tmp / "w1", n, workers=1)
        two = timed_render(tmp / "w2", n, workers=2)
        print(f"--workers 1: {one:6.2f} s {n / one:5.1f} frames/s ({load})")
        print(f"--workers 2: {two:6.2f} s {n / two:5.1f} frames/s ({_load()})   ratio {one / two:.2f}x "
              "(target >= 1.15)")
        out.append(benchrows.row(f"render {n} VGA frames, --workers 2 vs --workers 1", "frames/s", n / two,
                                 peer=n / one, peer_name="camloop --workers 1", target=">= 1.15"))
        cpu, wall = single_thread_cpu(min(n, 60), tmp)
        print(f"one single-threaded worker: {1000 * cpu:.1f} ms CPU per frame ({1000 * wall:.1f} ms wall, "
              f"{_load()}) -> {1 / cpu:.1f} frames/s per free core; 1e6 frames in 1 h: "
              f"{1e6 * cpu / 3600:.0f} cores")
        print(f"  {cores} workers here: {n / two:.1f} frames/s = {n / two * cpu / cores:.2f} x {cores} x the "
              "single-thread rate (target >= 0.8 where the cores are free)")
        out.append(benchrows.row(f"render, {cores} workers against {cores} x one single-threaded worker's rate",
                                 "frames/s", n / two, limit=cores / cpu,
                                 limit_basis=f"{cores} cores x 1 / ({1000 * cpu:.0f} ms CPU per frame)",
                                 target="camloop >= 0.8 x limit"))
        if skip_ray:
            return out
        ray_cli = timed_cli(tmp / "rl", "render", str(SCENE), "--frames", str(n), "--ray", "local")
        local_cli = timed_cli(tmp / "lw", "render", str(SCENE), "--frames", str(n), "--workers", "2")
        print(f"CLI --ray local: {ray_cli:6.2f} s, --workers 2: {local_cli:6.2f} s ({_load()})   ratio "
              f"{local_cli / ray_cli:.2f}x (Ray's cluster start-up included)")
        import ray

        start = time.perf_counter()
        ray.init(num_cpus=cores, include_dashboard=False, logging_level="warning")
        print(f"ray.init (a local cluster of {cores} CPUs): {time.perf_counter() - start:.1f} s")
        try:
            on_ray = timed_render(tmp / "ray", n, ray="auto")
            print(f"running cluster: {on_ray:6.2f} s vs --workers 2 {two:6.2f} s ({_load()})   ratio "
                  f"{two / on_ray:.2f}x (target >= 0.9)")
            out.append(benchrows.row(f"render {n} VGA frames on a running Ray cluster vs --workers 2", "s",
                                     on_ray, peer=two, peer_name="camloop --workers 2", higher_is_better=False,
                                     target=">= 0.9"))
            batch_ray = timed_batch(tmp, tmp / "bray", batch_frames, ray="auto")
            batch_local = timed_batch(tmp, tmp / "blocal", batch_frames, workers=2)
            frames = 4 * batch_frames
            print(f"batch 4 x {batch_frames}: Ray {batch_ray:6.2f} s ({frames / batch_ray:.1f} frames/s), "
                  f"--workers 2 {batch_local:6.2f} s ({frames / batch_local:.1f} frames/s) ({_load()})   ratio "
                  f"{batch_local / batch_ray:.2f}x")
            out.append(benchrows.row(f"batch 4 x {batch_frames} frames on Ray vs --workers 2", "s", batch_ray,
                                     peer=batch_local, peer_name="camloop batch --workers 2",
                                     higher_is_better=False))
        finally:
            ray.shutdown()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--batch-frames", type=int, default=20)
    parser.add_argument("--skip-ray", action="store_true")
    args = parser.parse_args()
    measure(args.frames, args.batch_frames, args.skip_ray)


def rows(quick: bool = False) -> list[dict]:
    """The benchrows protocol: quick = 30 frames and a 4 x 10 batch."""
    return measure(30, 10, False) if quick else measure(120, 20, False)


if __name__ == "__main__":
    import benchrows

    benchrows.run(main, rows)
