"""Frames per second of the render job (rendering + PNG writing + metadata) vs a bare pyrender loop.

Same scene (the Stanford bunny, 69k triangles, from ../shared/meshes), same resolution (640x480), same
poses, one process. Then `--workers 2` against one worker.

    benchmarks/run bench_render.py [--frames 240]

Targets (issue 3): camloop / bare >= 0.8; workers 2 / workers 1 >= 1.6. camloop draws two-sided
surfaces by default (as `camloop compare` ray-casts them) while bare pyrender culls back faces, so
the like-for-like figure is the `--cull-back-faces` one.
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
BUNNY = REPO.parent / "shared" / "meshes" / "stanford-bunny.obj"

SCENE = """\
meshes:
  - path: {bunny}
    scale: 6.0
    up: y
camera: {{width: 640, height: 480, fx: 525, fy: 525, cx: 319.5, cy: 239.5}}
trajectory:
  type: orbit
  frames: {frames}
  center: [0, 0, 0.6]
  radius: 2.0
  height: 1.0
  turns: 1.0
lights:
  - {{type: directional, frame: camera, direction: [0, 0, 1], intensity: 3.0}}
"""


def bare_pyrender_fps(scene_path: Path, frames: int) -> float:
    """The floor: pyrender alone, one renderer, one scene, only the camera node moves, nothing written."""
    import pyrender

    from pipeline.geometry.conventions import opengl_from_opencv, pyrender_camera_params
    from pipeline.scene import load_scene, trajectory_from_spec

    scene = load_scene(scene_path)
    poses = trajectory_from_spec(scene.trajectory, frames=frames).T_world_cam
    pr_scene = pyrender.Scene(bg_color=[0, 0, 0, 0], ambient_light=[0.3, 0.3, 0.3])
    for mesh in scene.world_meshes():
        pr_scene.add(pyrender.Mesh.from_trimesh(mesh))
    cam = scene.camera
    node = pr_scene.add(pyrender.IntrinsicsCamera(**pyrender_camera_params(cam), znear=0.01, zfar=100.0))
    pr_scene.add(pyrender.DirectionalLight(intensity=3.0), parent_node=node)
    renderer = pyrender.OffscreenRenderer(cam.width, cam.height)
    renderer.render(pr_scene)  # warm-up: shader compilation, buffer upload
    start = time.perf_counter()
    for T in poses:
        pr_scene.set_pose(node, opengl_from_opencv(T))
        renderer.render(pr_scene)
    elapsed = time.perf_counter() - start
    renderer.delete()
    return frames / elapsed


def camloop_fps(scene_path: Path, frames: int, workers: int, cull_back_faces: bool = False) -> float:
    from pipeline.render.job import render_sequence

    out = Path(tempfile.mkdtemp(prefix="bench-render-"))
    try:
        start = time.perf_counter()
        render_sequence(scene_path, out / "seq", frames=frames, video=False, workers=workers,
                        cull_back_faces=cull_back_faces)
        elapsed = time.perf_counter() - start
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return frames / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=120)
    args = parser.parse_args()
    if not BUNNY.exists():
        raise SystemExit(f"needs {BUNNY}")
    with tempfile.TemporaryDirectory() as tmp:
        scene_path = Path(tmp) / "bunny.yaml"
        scene_path.write_text(SCENE.format(bunny=BUNNY, frames=args.frames))
        bare = bare_pyrender_fps(scene_path, args.frames)
        one = camloop_fps(scene_path, args.frames, workers=1)
        two = camloop_fps(scene_path, args.frames, workers=2)
        culled = camloop_fps(scene_path, args.frames, workers=1, cull_back_faces=True)
    print(f"bare pyrender loop (colour+depth, 640x480, 69k tris): {bare:6.1f} frames/s")
    print(f"camloop render, 1 worker (render + PNGs + metadata):  {one:6.1f} frames/s   "
          f"ratio {one / bare:.2f} (target >= 0.8)")
    print(f"camloop render, 1 worker, --cull-back-faces:          {culled:6.1f} frames/s   "
          f"ratio {culled / bare:.2f} (the bare loop culls back faces too)")
    print(f"camloop render, 2 workers:                            {two:6.1f} frames/s   "
          f"ratio {two / one:.2f} vs 1 worker (target >= 1.6)")


if __name__ == "__main__":
    main()
