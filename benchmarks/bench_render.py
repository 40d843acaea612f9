"""Frames per second of the render job (rendering + PNG writing + metadata) vs a bare pyrender loop.

Two scenes, 640x480, the same poses in both loops, one process each: the Stanford bunny (69k
triangles, from ../shared/meshes; an open scan: its base has holes) on an orbit, and the default room
(assets/default/scene.yaml, its own trajectory, 4 lights, textures; all but one mesh closed). Then
`--workers 2` against one worker.

The bare loop is the floor: stock pyrender, one renderer, the scene's meshes and lights, only the
camera node (and the camera's lights) moving, nothing written, set-up not timed, back faces culled
(its default). camloop is the whole `render_sequence` job: scene loading, planning (the per-mesh
culling decision), GL set-up, rendering, colour and depth PNGs, metadata; it draws two-sided surfaces
except the sides of closed meshes no camera sees first, so on the open bunny it does more GPU work
than the bare loop (two-sided), on the room about the same. The job's fixed cost is also given (a
one-frame job), and the rate without it.

    benchmarks/run bench_render.py [--frames 120]

Targets: camloop / bare >= 0.9 (issue 14, the default mode); workers 2 / workers 1 >= 1.6 (issue 3).
"""
from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

import benchrows

REPO = Path(__file__).resolve().parents[1]
BUNNY = REPO.parent / "shared" / "meshes" / "stanford-bunny.obj"
ROOM = REPO / "assets" / "default" / "scene.yaml"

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
    """The floor: pyrender alone, one renderer, one scene, only the camera node (and the lights attached
    to the camera) moves, nothing written, back faces culled."""
    import numpy as np
    import pyrender

    from pipeline.geometry.conventions import opengl_from_opencv, pyrender_camera_params
    from pipeline.render.renderer import _light_pose, _pyrender_light
    from pipeline.scene import load_scene, trajectory_from_spec

    scene = load_scene(scene_path)
    poses = trajectory_from_spec(scene.trajectory, frames=frames).T_world_cam
    pr_scene = pyrender.Scene(bg_color=np.asarray(scene.background), ambient_light=np.asarray(scene.ambient))
    for mesh in scene.world_meshes():
        pr_scene.add(pyrender.Mesh.from_trimesh(mesh))
    cam = scene.camera
    node = pr_scene.add(pyrender.IntrinsicsCamera(**pyrender_camera_params(cam), znear=0.01, zfar=100.0))
    camera_lights = []
    for light in scene.lights:
        T_light = _light_pose(light.position, light.direction)
        light_node = pr_scene.add(_pyrender_light(pyrender, light), pose=T_light)
        if light.frame == "camera":
            camera_lights.append((light_node, T_light))
    renderer = pyrender.OffscreenRenderer(cam.width, cam.height)
    renderer.render(pr_scene)  # warm-up: shader compilation, buffer upload
    start = time.perf_counter()
    for T in poses:
        pr_scene.set_pose(node, opengl_from_opencv(T))
        for light_node, T_light in camera_lights:
            pr_scene.set_pose(light_node, T @ T_light)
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


def measure(scene_path: Path, frames: int, workers: bool = True) -> dict[str, float]:
    """Frames/s of the bare loop and of camloop's job (default, --cull-back-faces, 2 workers), and the
    job's fixed cost in seconds (a one-frame job less one frame at the default rate)."""
    bare = bare_pyrender_fps(scene_path, frames)
    one = camloop_fps(scene_path, frames, workers=1)
    culled = camloop_fps(scene_path, frames, workers=1, cull_back_faces=True)
    fixed = max(0.0, 1.0 / camloop_fps(scene_path, 1, workers=1) - 1.0 / one)
    two = camloop_fps(scene_path, frames, workers=2) if workers else None
    return {"bare": bare, "one": one, "culled": culled, "two": two, "fixed": fixed,
            "steady": frames / max(1e-9, frames / one - fixed)}


def scene_files(tmp: Path, frames: int) -> dict[str, Path]:
    """The scenes measured: the bunny orbit (when ../shared has the bunny) and the default room."""
    scenes = {}
    if BUNNY.exists():
        scenes["bunny"] = tmp / "bunny.yaml"
        scenes["bunny"].write_text(SCENE.format(bunny=BUNNY, frames=frames))
    scenes["room"] = ROOM
    return scenes


def rows(quick: bool = False) -> list[dict]:
    frames = 24 if quick else 120
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, path in scene_files(Path(tmp), frames).items():
            m = measure(path, frames, workers=name == "bunny")
            what = f"render {name} 640x480, {frames} frames, 1 worker (render + PNGs + metadata)"
            out.append(benchrows.row(what, "frames/s", m["one"], peer=m["bare"], peer_name="bare pyrender loop",
                                     target=">= 0.9"))
            out.append(benchrows.row(f"{what}, without the job's fixed {m['fixed']:.1f} s", "frames/s",
                                     m["steady"], peer=m["bare"], peer_name="bare pyrender loop"))
            out.append(benchrows.row(f"render {name}, --cull-back-faces", "frames/s", m["culled"], peer=m["bare"],
                                     peer_name="bare pyrender loop"))
            if m["two"] is not None:
                cores = benchrows.machine()["usable_cores"]
                out.append(benchrows.row(f"render {name}, 2 workers", "frames/s", m["two"], peer=m["one"],
                                         peer_name="camloop, 1 worker", target=">= 1.6",
                                         limit=min(2, cores) * m["one"],
                                         limit_basis=f"{min(2, cores)} cores x 1-worker rate"))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=120)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for name, path in scene_files(Path(tmp), args.frames).items():
            m = measure(path, args.frames, workers=name == "bunny")
            print(f"{name}: bare pyrender loop (colour+depth, 640x480): {m['bare']:6.1f} frames/s")
            print(f"{name}: camloop render, 1 worker (render + PNGs + metadata): {m['one']:6.1f} frames/s   "
                  f"ratio {m['one'] / m['bare']:.2f} (target >= 0.9); fixed cost {m['fixed']:.2f} s, "
                  f"without it {m['steady']:.1f} frames/s, ratio {m['steady'] / m['bare']:.2f}")
            print(f"{name}: camloop render, 1 worker, --cull-back-faces: {m['culled']:6.1f} frames/s   "
                  f"ratio {m['culled'] / m['bare']:.2f}")
            if m["two"] is not None:
                print(f"{name}: camloop render, 2 workers: {m['two']:6.1f} frames/s   "
                      f"ratio {m['two'] / m['one']:.2f} vs 1 worker (target >= 1.6)")


if __name__ == "__main__":
    benchrows.run(main, rows)
