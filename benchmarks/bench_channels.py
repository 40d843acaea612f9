"""Extra time per frame of each ground-truth channel against colour + depth only (issue 12 "Measure").

The default scene (assets/default/scene.yaml: VGA, 60 frames), the render job in one process
(rendering, PNG writing, the flow pass, the metadata; no video), once per set of outputs, in the
order below; then the plain render again, so the drift of a shared machine shows. Wall time is
the figure; the process CPU time (every thread, llvmpipe's included) is printed beside it.

    /work/main/.venv/bin/python benchmarks/bench_channels.py [--frames 60]

Targets (issue 12): normals <= +15 %, flow <= +25 % per frame.
"""
from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "assets" / "default" / "scene.yaml"
RUNS = ((), ("normal",), ("normal_shading",), ("flow",), ("normal", "flow"), ())


def one_run(outputs: tuple[str, ...], frames: int) -> tuple[float, float]:
    """(wall seconds, CPU seconds) of one render job with these outputs."""
    from pipeline.render.job import render_sequence

    out = Path(tempfile.mkdtemp(prefix="bench-channels-"))
    try:
        wall, cpu = time.perf_counter(), time.process_time()
        render_sequence(SCENE, out / "seq", frames=frames, video=False, outputs=outputs)
        return time.perf_counter() - wall, time.process_time() - cpu
    finally:
        shutil.rmtree(out, ignore_errors=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    args = parser.parse_args()
    one_run(("normal", "normal_shading", "flow"), 3)     # warm-up: imports, numba kernels, shaders
    results = []
    for outputs in RUNS:
        wall, cpu = one_run(outputs, args.frames)
        results.append((outputs, wall, cpu))
    base_wall = min(w for o, w, _ in results if not o)
    base_cpu = min(c for o, _, c in results if not o)
    print(f"default scene, {args.frames} frames, VGA, one process, no video")
    print(f"{'outputs':<22} {'ms/frame':>9} {'extra':>8} {'CPU ms/frame':>13} {'extra':>8}")
    for outputs, wall, cpu in results:
        name = ", ".join(outputs) or "(colour + depth)"
        print(f"{name:<22} {1000 * wall / args.frames:9.1f} {wall / base_wall - 1:+8.1%} "
              f"{1000 * cpu / args.frames:13.1f} {cpu / base_cpu - 1:+8.1%}")


if __name__ == "__main__":
    main()
