"""Back-projection of a VGA depth frame to world points: camloop against Open3D's
``PointCloud.create_from_depth_image`` (same float32 depth in metres, same intrinsics and pose), plus a
plain-numpy version of the same maths (cached per-pixel rays, mask, multiply, rotate) to show what the
compiled kernel buys.

The frame is the Stanford bunny (1 m) rendered at 640x480 (about a third of the pixels hit it), and a
frame with every pixel valid (a wall), so the cost of filtering and of the points themselves both show.

Run (Open3D is not a camloop dependency; benchmarks/run makes .venv-bench with it beside the same stack):

    benchmarks/run bench_backproject.py

Without Open3D it prints camloop's figures only and says so.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

import numpy as np

from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.conventions import pixel_rays
from pipeline.reconstruct import backproject_depth, backproject_frames
from pipeline.render.renderer import Renderer

sys.path.insert(0, str(Path(__file__).resolve().parent))
import benchrows
from bench_tsdf import bunny_1m, sphere_poses


def rate(fn, seconds: float = 1.5, repeats: int = 3) -> float:
    """Calls per second: best of ``repeats`` runs of about ``seconds`` each."""
    fn()
    best = 0.0
    for _ in range(repeats):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            fn()
            n += 1
        best = max(best, n / (time.perf_counter() - t0))
    return best


def numpy_backproject(depth: np.ndarray, rays: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(N, 3) world points of the valid pixels of ``depth`` (H, W), in plain numpy."""
    z = depth.reshape(-1)
    keep = np.flatnonzero(z > 0)
    points_cam = rays[keep] * z[keep, None]
    return points_cam @ T[:3, :3].T + T[:3, 3]


def main() -> None:
    try:
        import open3d as o3d
    except ImportError as err:
        o3d = None
        print(f"Open3D unavailable ({err}); printing camloop's figures only")
    intr = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
    T = sphere_poses(7, 1.6)[3]
    with Renderer([bunny_1m()], intr) as renderer:
        bunny = renderer.render_depth(T)
    wall = np.full((480, 640), 1.5, np.float32)
    rays = pixel_rays(intr)
    print(f"640x480, {os.cpu_count()} CPUs")
    for name, depth in (("bunny", bunny), ("wall", wall)):
        print(measure(name, depth, intr, T, rays, o3d), flush=True)


def measure(name: str, depth: np.ndarray, intr: Intrinsics, T: np.ndarray, rays: np.ndarray, o3d) -> str:
    """One result line: camloop (single and batched), plain numpy and (when installed) Open3D."""
    f = figures(depth, intr, T, rays, o3d)
    line = (f"{name} ({f['n_valid']} valid px): camloop {f['ours']:6.0f} frames/s (batch of 16: "
            f"{f['ours_batch']:6.0f}), numpy {f['plain']:5.0f}")
    if o3d is None:
        return line
    return line + (f" | Open3D {f['theirs']:6.0f} frames/s | ratio camloop/Open3D {f['ours'] / f['theirs']:.2f} "
                   f"(points agree to {f['agree']:.1e} m)")


def figures(depth: np.ndarray, intr: Intrinsics, T: np.ndarray, rays: np.ndarray, o3d,
            seconds: float = 1.5) -> dict:
    """Frames/s of camloop (single and batched), plain numpy and (when installed) Open3D."""
    n_valid = int((depth > 0).sum())
    ours = rate(lambda: backproject_depth(depth, intr, T), seconds)
    batch = np.stack([depth] * 16)
    poses = np.stack([T] * 16)
    ours_batch = 16 * rate(lambda: backproject_frames(batch, intr, poses), seconds=seconds * 2 / 3)
    plain = rate(lambda: numpy_backproject(depth, rays, T), seconds)
    check = backproject_depth(depth, intr, T)
    assert np.allclose(check, numpy_backproject(depth, rays, T))
    out = {"n_valid": n_valid, "ours": ours, "ours_batch": ours_batch, "plain": plain}
    if o3d is None:
        return out
    pin = o3d.camera.PinholeCameraIntrinsic(intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy)
    image = o3d.geometry.Image(np.ascontiguousarray(depth))
    extrinsic = np.linalg.inv(T)

    def o3d_fn():
        return o3d.geometry.PointCloud.create_from_depth_image(image, pin, extrinsic, depth_scale=1.0, depth_trunc=1e6)

    theirs = rate(o3d_fn, seconds)
    pts = np.asarray(o3d_fn().points)
    agree = np.abs(np.sort(pts, axis=0) - np.sort(check, axis=0)).max()
    return out | {"theirs": theirs, "agree": agree}


def rows(quick: bool = False) -> list[dict]:
    try:
        import open3d as o3d
    except ImportError:
        o3d = None
    intr = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
    T = sphere_poses(7, 1.6)[3]
    with Renderer([bunny_1m()], intr) as renderer:
        bunny = renderer.render_depth(T)
    wall = np.full((480, 640), 1.5, np.float32)
    rays = pixel_rays(intr)
    bandwidth = benchrows.copy_bandwidth()
    out = []
    for name, depth in (("bunny", bunny), ("wall", wall)):
        f = figures(depth, intr, T, rays, o3d, seconds=0.5 if quick else 1.5)
        least = 4 * depth.size + 24 * f["n_valid"]          # read the float32 depth, write float64 points
        out.append(benchrows.row(f"back-project a VGA depth frame, {name} ({f['n_valid']} valid px)", "frames/s",
                                 f["ours"], peer=f.get("theirs"),
                                 peer_name="Open3D create_from_depth_image" if o3d else None,
                                 limit=bandwidth / least, limit_basis=f"copy bandwidth / {least / 1e6:.1f} MB"))
    return out


if __name__ == "__main__":
    benchrows.run(main, rows)
