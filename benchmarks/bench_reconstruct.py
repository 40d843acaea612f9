"""`camloop reconstruct` (the whole command) against Open3D's integrate + extract of the same frames.

camloop: ``python -m pipeline reconstruct SEQ --voxel V`` as a subprocess, wall time from start to exit:
reading and planning, fusion (cloud, voxels, TSDF), marching cubes, writing every product, and the
evaluation against the source scene; its metrics.json gives each step's share and the peak memory.
Open3D (the peer): ``t.geometry.VoxelBlockGrid`` (voxel hashing on 8^3 blocks, the layout a room needs
at these voxel sizes; the legacy ``ScalableTSDFVolume`` extracts an empty mesh from these frames with
Open3D 0.20, and a ``UniformTSDFVolume`` cube of the room at 4 mm would be 1575^3 voxels) with the
same voxel size and truncation (4 voxels), float colour, integrating the same frames (depth and colour
PNGs decoded before the clock starts) and extracting the triangle mesh: integrate + extract only, no
files written and nothing measured. Each side runs ``--repeat`` times; the best is
kept (other processes share the machine; the load average is printed).

Run (Open3D is not a camloop dependency; benchmarks/run makes .venv-bench with it):

    benchmarks/run bench_reconstruct.py                       # default room, 60 VGA frames, 4 mm
    ... --seq DIR --voxel 0.01 --repeat 3
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def load_average() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def run_camloop(seq: Path, voxel: float, repeat: int, extra: list[str]) -> tuple[float, dict]:
    """Best wall seconds of the whole command, and the metrics.json of that run."""
    best, metrics = np.inf, {}
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYOPENGL_PLATFORM="osmesa")
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "recon"
            cmd = [sys.executable, "-m", "pipeline", "reconstruct", str(seq), "--voxel", str(voxel), "--out", str(out),
                   *extra]
            t = time.perf_counter()
            subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            wall = time.perf_counter() - t
            if wall < best:
                best, metrics = wall, json.loads((out / "metrics.json").read_text())
    return best, metrics


def load_frames(seq: Path):
    """(intrinsics dict, [(colour uint8, depth float32 metres, T_world_cam)]) of a camloop sequence."""
    from pipeline.formats.sequence import read_sequence

    s = read_sequence(seq)
    frames = [(s.load_rgb(i), s.load_depth(i).astype(np.float32), s.T_world_cam[i]) for i in range(len(s))]
    return s.intrinsics, frames


def run_open3d(o3d, intr, frames, voxel: float, repeat: int) -> tuple[float, int]:
    """Best seconds of integrate + extract (Open3D's VoxelBlockGrid), and the triangles extracted."""
    import open3d.core as o3c

    K = o3c.Tensor(np.array([[intr.fx, 0, intr.cx], [0, intr.fy, intr.cy], [0, 0, 1]]), o3c.float64)
    images = [(o3d.t.geometry.Image(o3c.Tensor(d)), o3d.t.geometry.Image(o3c.Tensor(c.astype(np.float32) / 255)),
               o3c.Tensor(np.linalg.inv(T))) for c, d, T in frames]  # Open3D takes T_cam_world
    best, n_tri = np.inf, 0
    for _ in range(repeat):
        vbg = None
        vbg = o3d.t.geometry.VoxelBlockGrid(
            attr_names=("tsdf", "weight", "color"), attr_dtypes=(o3c.float32, o3c.float32, o3c.float32),
            attr_channels=((1), (1), (3)), voxel_size=voxel, block_resolution=8, block_count=_block_count(voxel),
            device=o3c.Device("CPU:0"))
        t = time.perf_counter()
        for depth, color, E in images:
            blocks = vbg.compute_unique_block_coordinates(depth, K, E, 1.0, 1e3, trunc_voxel_multiplier=4.0)
            vbg.integrate(blocks, depth, color, K, K, E, 1.0, 1e3, trunc_voxel_multiplier=4.0)
        mesh = vbg.extract_triangle_mesh()
        best = min(best, time.perf_counter() - t)
        n_tri = int(mesh.triangle.indices.shape[0])
    return best, n_tri


def _block_count(voxel: float) -> int:
    """Hash-map capacity for a room of ~110 m^2 seen from inside: blocks of 8 voxels near its surface."""
    return int(min(2e6, max(2e4, 6 * 110 / (8 * voxel) ** 2)))


def measure(seq: Path, voxel: float, repeat: int, camloop_args: list[str] = ()) -> list[dict]:
    """Run both sides (printing each) and return the rows: work, camloop, peer, ratio, unit."""
    print(f"{seq}: voxel {voxel * 1000:g} mm; {os.cpu_count()} CPUs, load average {load_average()}", flush=True)
    wall, metrics = run_camloop(seq, voxel, repeat, list(camloop_args))
    timings = metrics.get("timings_s", {})
    eval_s = timings.get("evaluation_s") or 0.0
    peak = metrics.get("peak_memory_gb")
    print(f"camloop reconstruct: {wall:.2f} s whole command (best of {repeat}); evaluation {eval_s:.2f} s = "
          f"{eval_s / wall:.0%} of it (target <= 20 %); steps "
          + ", ".join(f"{k} {v:.2f}" for k, v in timings.items() if v)
          + (f"; peak memory {peak:.3f} GB" if peak else ""), flush=True)
    work = f"reconstruct default room, {voxel * 1000:g} mm"
    out = [dict(work=f"{work}: evaluation share of the command", camloop=eval_s / wall, peer=None,
                ratio=eval_s / wall / 0.2, unit="fraction"),
           dict(work=f"{work}: peak memory", camloop=peak, peer=None, ratio=None, unit="GB")]
    try:
        import open3d as o3d
    except ImportError as err:
        print(f"Open3D unavailable ({err}); camloop's figures only")
        return out + [dict(work=f"{work}: whole command", camloop=wall, peer=None, ratio=None, unit="s")]
    intr, frames = load_frames(seq)
    o3d_s, n_tri = run_open3d(o3d, intr, frames, voxel, repeat)
    print(f"Open3D VoxelBlockGrid integrate + extract: {o3d_s:.2f} s ({len(frames)} frames, {n_tri} triangles)")
    print(f"ratio camloop whole command / Open3D integrate + extract: {wall / o3d_s:.2f} "
          f"(target <= 0.5); load average now {load_average()}", flush=True)
    return out + [dict(work=f"{work}: whole command vs Open3D integrate + extract", camloop=wall, peer=o3d_s,
                       ratio=wall / o3d_s, unit="s")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seq", type=Path, default=None, help="a camloop sequence (default: render the default room)")
    ap.add_argument("--voxel", type=float, default=0.004)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("camloop_args", nargs="*", help="extra arguments for camloop reconstruct (after --)")
    args = ap.parse_args()
    seq = args.seq
    tmp = None
    if seq is None:
        tmp = tempfile.TemporaryDirectory()
        seq = Path(tmp.name) / "default"
        subprocess.run([sys.executable, "-m", "pipeline", "render", str(ROOT / "assets/default/scene.yaml"), "--out",
                        str(seq), "--no-video"], check=True, env=dict(os.environ, PYTHONPATH=str(ROOT)),
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    measure(seq, args.voxel, args.repeat, args.camloop_args)


def rows(quick: bool = False) -> list[dict]:
    """The whole command against Open3D's integrate + extract (benchrows protocol)."""
    import benchrows

    frames, voxel, repeat = (12, 0.01, 1) if quick else (None, 0.004, 2)
    with tempfile.TemporaryDirectory() as tmp:
        seq = Path(tmp) / "default"
        subprocess.run([sys.executable, "-m", "pipeline", "render", str(ROOT / "assets/default/scene.yaml"), "--out",
                        str(seq), "--no-video", *(["--frames", str(frames)] if frames else [])], check=True,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)), stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        wall, metrics = run_camloop(seq, voxel, repeat, [])
        try:
            import open3d as o3d
        except ImportError:
            o3d = None
        o3d_s = run_open3d(o3d, *load_frames(seq), voxel, repeat)[0] if o3d is not None else None
    n = frames or 60
    peak = metrics.get("peak_memory_gb")
    out = [benchrows.row(f"camloop reconstruct, default room, {n} VGA frames, {voxel * 1000:g} mm (whole command)",
                         "s wall", wall, peer=o3d_s, peer_name="Open3D VoxelBlockGrid integrate + extract",
                         higher_is_better=False, target=">= 2 (whole command <= 0.5x)")]
    if peak:
        out.append(benchrows.row(f"camloop reconstruct, default room, {n} frames, {voxel * 1000:g} mm: peak memory",
                                 "GB", peak, higher_is_better=False))
    return out


if __name__ == "__main__":
    import benchrows

    benchrows.run(main, rows)
