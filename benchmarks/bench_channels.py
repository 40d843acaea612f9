"""Extra time per frame of each ground-truth channel against colour + depth only (issue 12 "Measure").

The default scene (assets/default/scene.yaml: VGA, 60 frames), the render job in one process
(rendering, PNG writing, the flow pass, the metadata; no video), once per set of outputs, in the
order below; then the plain render again, so the drift of a shared machine shows. Wall time is
the figure; the process CPU time (every thread, llvmpipe's included) is printed beside it.

    /work/main/.venv/bin/python benchmarks/bench_channels.py [--frames 60] [--capture-only]

Then the capture keys (docs/CONVENTIONS.md "Stereo, motion blur and rolling shutter") on the same
scene: a stereo pair (baseline 0.12 m), motion blur (exposure 0.01 s, 8 sub-frames) and a rolling
shutter (readout 0.03 s, 4 rows per band; on a twentieth of the frames: it renders 120 bands per frame),
each as a multiple of colour + depth.

Targets (issue 12): normals <= +15 %, flow <= +25 % per frame; stereo <= 2.1x, motion blur <= S x + 10 %.
"""
from __future__ import annotations

import argparse
import copy
import os
import shutil
import tempfile
import time
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "assets" / "default" / "scene.yaml"
RUNS = ((), ("normal",), ("normal_shading",), ("flow",), ("normal", "flow"), ())


CAPTURE_RUNS = (("stereo", {"stereo": {"baseline": 0.12}}, 1),
                ("motion blur S=8", {"camera": {"exposure": 0.01, "exposure_samples": 8}}, 1),
                ("rolling shutter B=4", {"camera": {"rolling_shutter": {"readout": 0.03, "rows_per_band": 4}}}, 20))


def capture_scene(folder: Path, changes: dict) -> Path:
    """The default scene with ``changes`` merged in (mesh paths made absolute), written into ``folder``."""
    import yaml

    data = yaml.safe_load(SCENE.read_text())
    data = copy.deepcopy(data)
    for mesh in data["meshes"]:
        mesh["path"] = str(SCENE.parent / mesh["path"])
    for key, value in changes.items():
        data[key] = {**data[key], **value} if isinstance(data.get(key), dict) else value
    path = folder / "scene.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def one_run(outputs: tuple[str, ...], frames: int, changes: dict | None = None) -> tuple[float, float]:
    """(wall seconds, CPU seconds) of one render job with these outputs (and scene changes)."""
    from pipeline.render.job import render_sequence

    out = Path(tempfile.mkdtemp(prefix="bench-channels-"))
    try:
        scene = capture_scene(out, changes) if changes else SCENE
        wall, cpu = time.perf_counter(), time.process_time()
        render_sequence(scene, out / "seq", frames=frames, video=False, outputs=outputs)
        return time.perf_counter() - wall, time.process_time() - cpu
    finally:
        shutil.rmtree(out, ignore_errors=True)


TARGETS = {("normal",): ">= 0.87 (<= +15 %)", ("normal_shading",): ">= 0.87 (<= +15 %)", ("flow",): ">= 0.8 (<= +25 %)",
           "stereo": ">= 0.476 (<= 2.1x)", "motion blur S=8": ">= 0.114 (<= 8 x 1.1)"}


def measure(frames: int, capture_only: bool) -> list[dict]:
    """Run every case (printing the table) and return the rows (benchrows protocol): each case's wall
    ms per frame against colour + depth only."""
    import benchrows

    one_run(("normal", "normal_shading", "flow"), 3)     # warm-up: imports, numba kernels, shaders
    results = []
    for outputs in ((), ()) if capture_only else RUNS:
        wall, cpu = one_run(outputs, frames)
        results.append((outputs, wall, cpu))
    base_wall = min(w for o, w, _ in results if not o)
    base_cpu = min(c for o, _, c in results if not o)
    base_ms = 1000 * base_wall / frames
    out = []
    print(f"default scene, {frames} frames, VGA, one process, no video")
    print(f"{'outputs':<22} {'ms/frame':>9} {'extra':>8} {'CPU ms/frame':>13} {'extra':>8}")
    for outputs, wall, cpu in results:
        name = ", ".join(outputs) or "(colour + depth)"
        print(f"{name:<22} {1000 * wall / frames:9.1f} {wall / base_wall - 1:+8.1%} "
              f"{1000 * cpu / frames:13.1f} {cpu / base_cpu - 1:+8.1%}")
        if outputs:
            out.append(benchrows.row(f"render + {name}, {frames} VGA frames: wall per frame", "ms",
                                     1000 * wall / frames, peer=base_ms, peer_name="colour + depth only",
                                     higher_is_better=False, target=TARGETS.get(outputs)))
    print(f"{'capture':<22} {'ms/frame':>9} {'x c+d':>8} {'CPU ms/frame':>13} {'x c+d':>8}")
    for name, changes, divisor in CAPTURE_RUNS:
        n = max(1, frames // divisor)
        wall, cpu = one_run((), n, changes)
        per_wall, per_cpu = wall / n, cpu / n
        print(f"{name:<22} {1000 * per_wall:9.1f} {per_wall / (base_wall / frames):7.2f}x "
              f"{1000 * per_cpu:13.1f} {per_cpu / (base_cpu / frames):7.2f}x")
        out.append(benchrows.row(f"render with {name}, {n} VGA frames: wall per frame", "ms", 1000 * per_wall,
                                 peer=base_ms, peer_name="colour + depth only", higher_is_better=False,
                                 target=TARGETS.get(name)))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--capture-only", action="store_true", help="only the capture keys (and colour + depth)")
    args = parser.parse_args()
    measure(args.frames, args.capture_only)


def rows(quick: bool = False) -> list[dict]:
    """The benchrows protocol: quick = 20 frames (the rolling shutter on one)."""
    return measure(20 if quick else 60, False)


if __name__ == "__main__":
    import benchrows

    benchrows.run(main, rows)
