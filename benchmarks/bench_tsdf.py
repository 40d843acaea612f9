"""TSDF integration: camloop's TSDFVolume against Open3D's UniformTSDFVolume, same frames, same grid.

The scene is the Stanford bunny (69,451 triangles) scaled to 1 m, rendered (pyrender/OSMesa, 640x480,
fx = 525) from views on a sphere around it. Both fusions get the same float32 depth (metres) and
colour, the same cube of 256^3 or 512^3 voxels around the object (the same voxel centres), the same
truncation (4 voxels) and no depth cut; each grid is integrated ``--repeat`` times from scratch and the
best frames/s is kept (for both); the mesh each extracts is measured against the bunny: median (and
p90) distance of its vertices to the source surface (camloop's SurfaceDistance, exact point-triangle
distance).

Run (Open3D is not a camloop dependency; benchmarks/run makes .venv-bench with it beside the same stack):

    benchmarks/run bench_tsdf.py
    ... --frames 40 --resolutions 256 512 --repeat 1

Without Open3D it prints camloop's figures only and says so.
"""
from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

import benchrows
import numpy as np
import trimesh

from pipeline.geometry.camera import Intrinsics, look_at
from pipeline.reconstruct import SurfaceDistance, TSDFVolume, backproject_frames, blocks_near_points
from pipeline.render.renderer import Renderer

MESHES = Path(__file__).resolve().parents[2] / "shared" / "meshes"


def bunny_1m() -> trimesh.Trimesh:
    mesh = trimesh.load(MESHES / "stanford-bunny.obj", force="mesh")
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    mesh.apply_scale(1.0 / mesh.extents.max())
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))  # +Y up -> +Z up
    mesh.visual.vertex_colors = np.c_[(mesh.vertices - mesh.vertices.min(0)) / mesh.extents * 200 + 40,
                                      np.full(len(mesh.vertices), 255)].astype(np.uint8)
    return mesh


def sphere_poses(n: int, radius: float, seed: int = 0) -> np.ndarray:
    """n cameras on a sphere (Fibonacci spiral), elevation -20..70 degrees, looking at the origin."""
    k = np.arange(n) + 0.5
    z = np.sin(np.radians(-20 + 90 * k / n))
    az = np.pi * (1 + 5 ** 0.5) * k
    eyes = radius * np.c_[np.sqrt(1 - z ** 2) * np.cos(az), np.sqrt(1 - z ** 2) * np.sin(az), z]
    return np.stack([look_at(e, np.zeros(3)) for e in eyes])


@dataclass(frozen=True)
class Grid:
    """A cube of ``res^3`` voxels of edge ``length / res`` from ``origin`` (3,), truncation ``trunc`` metres."""

    origin: np.ndarray
    length: float
    res: int
    trunc: float

    @property
    def voxel(self) -> float:
        return self.length / self.res


def run_camloop(frames, intr, poses, grid: Grid, repeat: int):
    """Best frames/s over ``repeat`` fresh integrations, and the last one's mesh."""
    h, res, trunc = grid.voxel, grid.res, grid.trunc
    lo = grid.origin + 0.5 * h  # first voxel centre; the lattice puts voxel i's centre at (i + 0.5) h
    warm = TSDFVolume.dense(lo, lo, h, truncation=trunc, color=True)
    warm.integrate(frames[0][1], intr, poses[0], frames[0][0])  # numba: load or compile the kernel
    best = 0.0
    for _ in range(repeat):
        vol = None
        vol = TSDFVolume.dense(lo, lo + (res - 1) * h, h, truncation=trunc, color=True)
        assert vol.n_voxels == res ** 3, vol.n_voxels
        t = time.perf_counter()
        for (color, depth), T in zip(frames, poses):
            vol.integrate(depth, intr, T, color)
        best = max(best, len(frames) / (time.perf_counter() - t))
    return best, vol.extract_mesh()


def run_camloop_sparse(frames, intr, poses, grid: Grid, repeat: int):
    """The same voxels, but only the blocks within the truncation band of the depth (camloop's layout
    for large grids): the free space far from the surface is neither stored nor visited."""
    h, trunc = grid.voxel, grid.trunc
    points = backproject_frames(np.stack([d for _, d in frames]), intr, poses).points
    blocks = blocks_near_points(points, h, trunc)
    best = 0.0
    for _ in range(repeat):
        vol = None
        vol = TSDFVolume(h, blocks, truncation=trunc, color=True)
        t = time.perf_counter()
        for (color, depth), T in zip(frames, poses):
            vol.integrate(depth, intr, T, color)
        best = max(best, len(frames) / (time.perf_counter() - t))
    return best, vol.extract_mesh(), vol.n_voxels


def run_numpy(frames, intr, poses, grid: Grid, n_frames: int = 5, slab: int = 1 << 20) -> float:
    """Frames/s of the same dense integration in plain vectorised numpy (nearest-pixel depth, no
    colour: a lower bound on what numpy costs), processed in slabs of ``slab`` voxels."""
    origin, res, trunc, h = grid.origin, grid.res, grid.trunc, grid.voxel
    n = res ** 3
    tsdf = np.zeros(n, np.float32)
    weight = np.zeros(n, np.float32)
    t = time.perf_counter()
    for (_, depth), T in list(zip(frames, poses))[:n_frames]:
        T_cam_world = np.linalg.inv(T)
        for start in range(0, n, slab):
            idx = np.arange(start, min(n, start + slab))
            ijk = np.stack(np.unravel_index(idx, (res, res, res)), axis=1)
            p = origin + (ijk + 0.5) * h
            pc = p @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
            z = pc[:, 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                u = np.floor(intr.fx * pc[:, 0] / z + intr.cx + 0.5)
                v = np.floor(intr.fy * pc[:, 1] / z + intr.cy + 0.5)
            ok = (z > 0) & (u >= 0) & (v >= 0) & (u < intr.width) & (v < intr.height)
            sel = np.flatnonzero(ok)
            d = depth[v[sel].astype(np.int64), u[sel].astype(np.int64)]
            sdf = (d - z[sel]) * np.sqrt(1 + (pc[sel, 0] / z[sel]) ** 2 + (pc[sel, 1] / z[sel]) ** 2)
            upd = (d > 0) & (sdf > -trunc)
            vox = idx[sel[upd]]
            w = weight[vox]
            tsdf[vox] = (tsdf[vox] * w + np.minimum(1.0, sdf[upd] / trunc)) / (w + 1)
            weight[vox] = w + 1
    return n_frames / (time.perf_counter() - t)


def run_open3d(o3d, frames, intr, poses, grid: Grid, repeat: int):
    pin = o3d.camera.PinholeCameraIntrinsic(intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy)
    rgbds = [o3d.geometry.RGBDImage.create_from_color_and_depth(
        o3d.geometry.Image(np.ascontiguousarray(c)), o3d.geometry.Image(np.ascontiguousarray(d)),
        depth_scale=1.0, depth_trunc=1e6, convert_rgb_to_intensity=False) for c, d in frames]
    best = 0.0
    for _ in range(repeat):
        volume = None
        volume = o3d.pipelines.integration.UniformTSDFVolume(
            length=grid.length, resolution=grid.res, sdf_trunc=grid.trunc,
            color_type=o3d.pipelines.integration.TSDFVolumeColorType.RGB8, origin=grid.origin)
        t = time.perf_counter()
        for rgbd, T in zip(rgbds, poses):
            volume.integrate(rgbd, pin, np.linalg.inv(T))  # Open3D takes the extrinsic T_cam_world
        best = max(best, len(frames) / (time.perf_counter() - t))
    m = volume.extract_triangle_mesh()
    return best, trimesh.Trimesh(np.asarray(m.vertices), np.asarray(m.triangles), process=False)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--resolutions", type=int, nargs="+", default=[256, 512])
    ap.add_argument("--truncation-voxels", type=float, default=4.0)
    ap.add_argument("--numpy", action="store_true", help="also time a plain-numpy integration (5 frames)")
    ap.add_argument("--no-sparse", dest="sparse", action="store_false",
                    help="skip the line for camloop's sparse-block layout")
    ap.add_argument("--repeat", type=int, default=3,
                    help="integrations per grid; the best is reported (filters out other processes' load)")
    args = ap.parse_args()
    try:
        import open3d as o3d
    except ImportError as err:
        o3d = None
        print(f"Open3D unavailable ({err}); printing camloop's figures only")

    mesh = bunny_1m()
    intr = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
    poses = sphere_poses(args.frames, 1.6)
    with Renderer([mesh], intr) as renderer:
        frames = [(r.color, r.depth) for r in (renderer.render(T) for T in poses)]
    print(f"bunny {len(mesh.faces)} triangles, extent {mesh.extents.max():.2f} m; {len(frames)} frames "
          f"{intr.width}x{intr.height}; {os.cpu_count()} CPUs")
    length = 1.1
    origin = np.full(3, -length / 2)
    dist = SurfaceDistance(mesh)
    for res in args.resolutions:
        h = length / res
        trunc = args.truncation_voxels * h
        grid = Grid(origin=origin, length=length, res=res, trunc=trunc)
        fps_ours, mesh_ours = run_camloop(frames, intr, poses, grid, args.repeat)
        e_ours = dist(mesh_ours.vertices) * 1000
        line = (f"{res}^3 (voxel {h * 1000:.2f} mm, trunc {trunc * 1000:.1f} mm): camloop {fps_ours:6.2f} frames/s, "
                f"median error {np.median(e_ours):.3f} mm (p90 {np.percentile(e_ours, 90):.3f})")
        if o3d is not None:
            fps_o3d, mesh_o3d = run_open3d(o3d, frames, intr, poses, grid, args.repeat)
            e_o3d = dist(mesh_o3d.vertices) * 1000
            line += (f" | Open3D {fps_o3d:6.2f} frames/s, median error {np.median(e_o3d):.3f} mm "
                     f"(p90 {np.percentile(e_o3d, 90):.3f}) | throughput ratio camloop/Open3D "
                     f"{fps_ours / fps_o3d:.2f}, error ratio {np.median(e_ours) / np.median(e_o3d):.2f}")
        print(line, flush=True)
        if args.numpy:
            print(f"    plain numpy (nearest pixel, no colour, 5 frames): "
                  f"{run_numpy(frames, intr, poses, grid):6.2f} frames/s", flush=True)
        if args.sparse:
            fps_sp, mesh_sp, n_sp = run_camloop_sparse(frames, intr, poses, grid, args.repeat)
            e_sp = dist(mesh_sp.vertices) * 1000
            print(f"    camloop sparse blocks ({n_sp / res ** 3:.1%} of the voxels): {fps_sp:6.2f} frames/s, "
                  f"median error {np.median(e_sp):.3f} mm", flush=True)


VOXEL_BYTES = 22   # per voxel and frame, the least a dense update moves: tsdf, weight (float32) and RGB8 read + written


def rows(quick: bool = False) -> list[dict]:
    try:
        import open3d as o3d
    except ImportError:
        o3d = None
    n_frames, resolutions, repeat = (10, [256], 1) if quick else (40, [256, 512], 3)
    mesh = bunny_1m()
    intr = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
    poses = sphere_poses(n_frames, 1.6)
    with Renderer([mesh], intr) as renderer:
        frames = [(r.color, r.depth) for r in (renderer.render(T) for T in poses)]
    length, dist, bandwidth = 1.1, SurfaceDistance(mesh), benchrows.copy_bandwidth()
    out = []
    for res in resolutions:
        h = length / res
        grid = Grid(origin=np.full(3, -length / 2), length=length, res=res, trunc=4.0 * h)
        fps_ours, mesh_ours = run_camloop(frames, intr, poses, grid, repeat)
        fps_sp, mesh_sp, _ = run_camloop_sparse(frames, intr, poses, grid, repeat)
        fps_o3d, e_o3d = None, None
        if o3d is not None:
            fps_o3d, mesh_o3d = run_open3d(o3d, frames, intr, poses, grid, repeat)
            e_o3d = float(np.median(dist(mesh_o3d.vertices))) * 1000
        peer = "Open3D UniformTSDFVolume" if o3d is not None else None
        what = f"TSDF integrate bunny, {res}^3, {n_frames} VGA frames"
        out.append(benchrows.row(f"{what}, dense", "frames/s", fps_ours, peer=fps_o3d, peer_name=peer,
                                 limit=bandwidth / (VOXEL_BYTES * res ** 3),
                                 limit_basis=f"copy bandwidth / {VOXEL_BYTES} B per voxel"))
        out.append(benchrows.row(f"{what}, sparse blocks", "frames/s", fps_sp, peer=fps_o3d, peer_name=peer))
        out.append(benchrows.row(f"TSDF mesh of the bunny, {res}^3: median vertex distance", "mm",
                                 float(np.median(dist(mesh_ours.vertices))) * 1000, peer=e_o3d, peer_name=peer,
                                 higher_is_better=False))
    return out


if __name__ == "__main__":
    benchrows.run(main, rows)
