"""Ray casting throughput for `camloop compare`: pixels/s of our DepthCaster vs Open3D's RaycastingScene.

One VGA frame (640x480, 525 px focal length) of two meshes: the default scene (textured room, ~45k
triangles) and the Stanford bunny (~70k, the issue's reference size) when ../shared/meshes has it.
Back ends, all in this one process:

    DepthCaster(embree)        ours: embreex first hit + float64 ray-plane depth (what compare runs)
    trimesh ray_pyembree       trimesh's embree wrapper, intersects_first only (no depth)
    DepthCaster(trimesh)       ours on trimesh's pure-numpy intersector (the fallback; on a subset of rays)
    Open3D RaycastingScene     cast_rays (float32 t_hit; Embree inside), if open3d imports

Run (Open3D lives in the probe venv, which has the same numpy/trimesh stack but not camloop):

    benchmarks/run bench_raycast.py      (a virtualenv with camloop + Open3D, made on first use)
    .venv/bin/python benchmarks/bench_raycast.py            # without Open3D
"""
from __future__ import annotations

import argparse
import time
from functools import partial
from pathlib import Path

import numpy as np
import trimesh

from pipeline.compare.raycast import DepthCaster, available_backends
from pipeline.geometry.camera import Intrinsics, look_at, pixel_grid, unproject

REPO = Path(__file__).resolve().parents[1]
VGA = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)


def _best_of(fn, repeat: int) -> float:
    """Smallest wall time of ``repeat`` calls (seconds): the run least disturbed by other processes."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def _meshes() -> list[tuple[str, trimesh.Trimesh, np.ndarray]]:
    from pipeline.scene import load_scene

    out = []
    default = REPO / "assets" / "default" / "scene.yaml"
    if default.is_file():
        scene = load_scene(default)
        out.append(("default scene", scene.world_mesh(), look_at([-1.9, -1.5, 1.5], [0.3, 0.2, 0.8])))
    bunny = REPO.parent / "shared" / "meshes" / "stanford-bunny.obj"
    if bunny.is_file():
        mesh = trimesh.load(bunny, force="mesh")
        centre = mesh.bounds.mean(axis=0)
        out.append(("stanford bunny", mesh, look_at(centre + [0.0, 0.05, 0.3], centre, up=(0, 1, 0))))
    if not out:
        out.append(("icosphere", trimesh.creation.icosphere(subdivisions=6), look_at([0, -3, 0], [0, 0, 0])))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--pure-rays", type=int, default=300, help="rays for the slow pure-numpy back end")
    args = parser.parse_args()
    try:
        import open3d as o3d
    except ImportError:
        o3d = None
    n_px = VGA.width * VGA.height
    dirs_cam = unproject(pixel_grid(VGA.width, VGA.height), 1.0, VGA)
    print(f"VGA frame = {n_px} rays; best of {args.repeat}; backends here: {available_backends()}; "
          f"open3d: {o3d.__version__ if o3d else 'not importable'}")
    for name, mesh, T in _meshes():
        print(f"\n{name}: {len(mesh.faces)} triangles")
        rows = []
        caster = DepthCaster(mesh, VGA, "embree") if "embree" in available_backends() else None
        if caster is not None:
            t = _best_of(partial(caster.cast, T), args.repeat)
            z_ours = caster.cast(T)
            rows.append(("DepthCaster(embree), z float64", n_px / t, t))
            from trimesh.ray.ray_pyembree import RayMeshIntersector

            tri = RayMeshIntersector(mesh)
            dirs_w = dirs_cam @ T[:3, :3].T
            orig = np.broadcast_to(T[:3, 3], dirs_w.shape)
            t = _best_of(partial(tri.intersects_first, orig, dirs_w), args.repeat)
            rows.append(("trimesh ray_pyembree intersects_first", n_px / t, t))
        pure = DepthCaster(mesh, VGA, "trimesh")
        sub = dirs_cam[np.linspace(0, n_px - 1, args.pure_rays).astype(int)]
        t = _best_of(partial(pure.cast_dirs, T, sub), 1)
        rows.append((f"DepthCaster(trimesh pure), {args.pure_rays} rays", args.pure_rays / t,
                     t * n_px / args.pure_rays))
        if o3d is not None:
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
                                o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)))
            dirs_w = (dirs_cam @ T[:3, :3].T).astype(np.float32)
            rays = o3d.core.Tensor(np.hstack([np.broadcast_to(T[:3, 3], dirs_w.shape).astype(np.float32), dirs_w]))
            t = _best_of(partial(scene.cast_rays, rays), args.repeat)
            rows.append(("Open3D RaycastingScene.cast_rays", n_px / t, t))
            if caster is not None:
                t_hit = scene.cast_rays(rays)["t_hit"].numpy()          # along d_world = R (x, y, 1): t = z
                z_o3d = np.where(np.isfinite(t_hit), t_hit, 0.0).reshape(VGA.height, VGA.width)
                both = (z_o3d > 0) & (z_ours > 0)
                agree = ((z_o3d > 0) == (z_ours > 0)).mean()
                print(f"  Open3D vs ours: hit masks agree on {agree:.5f} of pixels, "
                      f"max |dz| {np.abs(z_o3d - z_ours)[both].max() * 1e3:.4f} mm (float32 t_hit)")
        ref = next((r[1] for r in rows if r[0].startswith("Open3D")), None)
        for label, rate, t in rows:
            ratio = f"  ({rate / ref:.2f} x Open3D)" if ref else ""
            print(f"  {label:44s} {rate:10.3g} px/s  {1.0 / t:9.3g} VGA frames/s{ratio}")


if __name__ == "__main__":
    main()
