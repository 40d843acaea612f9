"""Throughput of pipeline.geometry.camera.project against cv2.projectPoints (same points, same model).

    .venv/bin/python benchmarks/bench_project.py [--points 1000000] [--repeats 7]

1e6 world points, a random pose, OpenCV's 5-coefficient distortion (k1, k2, p1, p2, k3). Prints
points/s for both, the ratio, the largest pixel difference, and how far each is from the memory
bandwidth bound (project must at least read 24 B and write 24 B per point: xyz in, uv + z out).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import benchrows

from pipeline.geometry.camera import Intrinsics, project

BYTES_PER_POINT = 3 * 8 + 2 * 8 + 8          # read xyz, write uv and z (float64)


def best_time(fn, repeats: int) -> float:
    """Minimum wall time of ``repeats`` calls after one warm-up (the least-disturbed run)."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def copy_bandwidth(n_bytes: int = 256 * 2**20, repeats: int = 5) -> float:
    """Sustained read + write bandwidth (bytes/s) of one large np.copyto."""
    src = np.ones(n_bytes // 8)
    dst = np.empty_like(src)
    return 2 * n_bytes / best_time(lambda: np.copyto(dst, src), repeats)


def parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=7)
    return parser


def measure(args: argparse.Namespace) -> tuple[float, float, float, float]:
    """``(t_ours, t_cv, max |uv difference|, copy bandwidth)``."""
    rng = np.random.default_rng(0)
    intr = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5, distortion=(0.12, -0.21, -0.0015, 0.0021, 0.05))
    angle = rng.normal(size=3)
    R, _ = cv2.Rodrigues(angle)
    T_cam_world = np.eye(4)
    T_cam_world[:3, :3] = R
    T_cam_world[:3, 3] = rng.normal(size=3)
    points_cam = np.column_stack([rng.uniform(-0.6, 0.6, (args.points, 2)), np.ones(args.points)])
    points_cam *= rng.uniform(0.5, 10.0, (args.points, 1))
    points_world = (points_cam - T_cam_world[:3, 3]) @ R                # R^T (p - t)

    rvec, _ = cv2.Rodrigues(R)
    tvec = T_cam_world[:3, 3].copy()
    K, dist = intr.K, np.array(intr.distortion)

    uv_ours, _ = project(points_world, T_cam_world, intr)
    uv_cv = cv2.projectPoints(points_world, rvec, tvec, K, dist)[0].reshape(-1, 2)
    max_diff = float(np.abs(uv_ours - uv_cv).max())

    t_ours = best_time(lambda: project(points_world, T_cam_world, intr), args.repeats)
    t_cv = best_time(lambda: cv2.projectPoints(points_world, rvec, tvec, K, dist), args.repeats)
    return t_ours, t_cv, max_diff, copy_bandwidth()


def rows(quick: bool = False) -> list[dict]:
    args = parser().parse_args(["--points", "300000" if quick else "1000000", "--repeats", "5" if quick else "7"])
    t_ours, t_cv, _, bandwidth = measure(args)
    n = args.points
    return [benchrows.row(f"project {n:,} points, 5 distortion coefficients", "M points/s", n / t_ours / 1e6,
                          peer=n / t_cv / 1e6, peer_name="cv2.projectPoints",
                          limit=bandwidth / BYTES_PER_POINT / 1e6,
                          limit_basis=f"copy bandwidth / {BYTES_PER_POINT} B per point")]


def main() -> None:
    args = parser().parse_args()
    t_ours, t_cv, max_diff, bandwidth = measure(args)
    bound = bandwidth / BYTES_PER_POINT
    n = args.points
    print(f"points: {n}, distortion: 5 coefficients, best of {args.repeats} (numpy {np.__version__}, "
          f"OpenCV {cv2.__version__})")
    print(f"pipeline.geometry.camera.project : {n / t_ours:12.4g} points/s  ({t_ours * 1e3:7.2f} ms)")
    print(f"cv2.projectPoints       : {n / t_cv:12.4g} points/s  ({t_cv * 1e3:7.2f} ms)")
    print(f"ratio (ours / OpenCV)   : {t_cv / t_ours:12.2f} x")
    print(f"max |uv difference|     : {max_diff:12.3g} px")
    print(f"memory bound            : {bound:12.4g} points/s  (np.copyto {bandwidth / 1e9:.1f} GB/s, "
          f"{BYTES_PER_POINT} B/point)")
    print(f"fraction of the bound   : ours {n / t_ours / bound:.1%}, OpenCV {n / t_cv / bound:.1%} "
          f"(ours is {bound * t_ours / n:.1f}x slower than streaming the data once)")


if __name__ == "__main__":
    benchrows.run(main, rows)
