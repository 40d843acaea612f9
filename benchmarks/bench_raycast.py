"""Ray casting throughput for `camloop compare`: rays/s of our DepthCaster vs Open3D's RaycastingScene.

One VGA frame (640x480, 525 px focal length) of two meshes: the default scene (textured room, ~45k
triangles) and the Stanford bunny (~70k, the issue's reference size) when ../shared/meshes has it.
Back ends, all in this one process, timed interleaved (one call of each per round, best of the rounds,
so that a busy machine slows every contender alike):

    DepthCaster.cast, z float64        ours, what compare runs per frame: the exact float64 scan
                                       conversion of the pinhole frame (pipeline.compare.scan)
    DepthCaster.cast_dirs (embree)     ours on the same rays as arbitrary rays: embreex first hit in
                                       one block per thread + float64 ray-plane depth (distorted cameras,
                                       sub-pixel rays)
    DepthCaster(trimesh pure)          ours on trimesh's pure-numpy intersector (the fallback; a subset)
    Open3D RaycastingScene.cast_rays   float32 t_hit (Embree inside, all cores), if open3d imports

Run (Open3D lives in a separate virtualenv with the same numpy/trimesh stack):

    benchmarks/run bench_raycast.py      (a virtualenv with camloop + Open3D, made on first use)
    .venv/bin/python benchmarks/bench_raycast.py            # without Open3D
"""
from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import benchrows
import numba
import numpy as np
import trimesh

from pipeline.compare.raycast import DepthCaster, available_backends
from pipeline.geometry.camera import Intrinsics, look_at
from pipeline.geometry.conventions import pixel_rays

REPO = Path(__file__).resolve().parents[1]
VGA = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)


def _interleaved_best(fns: dict[str, Callable[[], object]], rounds: int) -> dict[str, float]:
    """Smallest wall time (s) of each function over ``rounds`` rounds of one call each, after a warm-up."""
    for fn in fns.values():
        fn()
    best = dict.fromkeys(fns, np.inf)
    for _ in range(rounds):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - t0)
    return best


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


def _open3d_cast(o3d, mesh: trimesh.Trimesh, T: np.ndarray, dirs_cam: np.ndarray) -> tuple[Callable, Callable]:
    """Open3D's cast of the same rays (float32: world origins and directions ``R d``) and its z image."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
                        o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)))
    dirs_w = (dirs_cam @ T[:3, :3].T).astype(np.float32)
    rays = o3d.core.Tensor(np.hstack([np.broadcast_to(T[:3, 3], dirs_w.shape).astype(np.float32), dirs_w]))

    def z_image() -> np.ndarray:
        t_hit = scene.cast_rays(rays)["t_hit"].numpy()           # along d_world = R (x, y, 1): t = z
        return np.where(np.isfinite(t_hit), t_hit, 0.0).reshape(VGA.height, VGA.width)

    return partial(scene.cast_rays, rays), z_image


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=15, help="interleaved rounds (best of)")
    parser.add_argument("--pure-rays", type=int, default=300, help="rays for the slow pure-numpy back end")
    args = parser.parse_args()
    try:
        import open3d as o3d
    except ImportError:
        o3d = None
    n_px = VGA.width * VGA.height
    dirs_cam = pixel_rays(VGA)
    load = os.getloadavg()
    print(f"VGA frame = {n_px} rays; interleaved, best of {args.repeat}; backends here: {available_backends()}; "
          f"open3d: {o3d.__version__ if o3d else 'not importable'}; {os.cpu_count()} cores, "
          f"{numba.get_num_threads()} caster threads; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    for name, mesh, T in _meshes():
        print(f"\n{name}: {len(mesh.faces)} triangles")
        caster = DepthCaster(mesh, VGA)
        fns: dict[str, Callable[[], object]] = {"DepthCaster.cast (frame scan), z float64": partial(caster.cast, T)}
        if caster.backend == "embree":
            fns["DepthCaster.cast_dirs (embree rays), z float64"] = partial(caster.cast_dirs, T, dirs_cam)
        z_o3d = None
        if o3d is not None:
            fns["Open3D RaycastingScene.cast_rays"], z_o3d = _open3d_cast(o3d, mesh, T, dirs_cam)
        best = _interleaved_best(fns, args.repeat)
        rows = [(label, n_px / t, t) for label, t in best.items()]
        pure = DepthCaster(mesh, VGA, "trimesh")
        sub = dirs_cam[np.linspace(0, n_px - 1, args.pure_rays).astype(int)]
        t = _interleaved_best({"pure": partial(pure.cast_dirs, T, sub)}, 1)["pure"]
        rows.append((f"DepthCaster(trimesh pure), {args.pure_rays} rays", args.pure_rays / t,
                     t * n_px / args.pure_rays))
        if z_o3d is not None:
            z_ours, z_ref = caster.cast(T), z_o3d()
            both = (z_ref > 0) & (z_ours > 0)
            print(f"  Open3D vs ours: hit masks agree on {((z_ref > 0) == (z_ours > 0)).mean():.5f} of pixels, "
                  f"max |dz| {np.abs(z_ref - z_ours)[both].max() * 1e3:.4f} mm (float32 t_hit)")
        ref = next((r[1] for r in rows if r[0].startswith("Open3D")), None)
        for label, rate, t in rows:
            ratio = f"  ({rate / ref:.2f} x Open3D)" if ref else ""
            print(f"  {label:48s} {rate / 1e6:8.3g} M rays/s  {1.0 / t:8.1f} VGA frames/s{ratio}")
    load = os.getloadavg()
    print(f"\nload average at the end {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")


def rows(quick: bool = False) -> list[dict]:
    """Rays/s of compare's cast (the frame scan) against Open3D's, per mesh."""
    try:
        import open3d as o3d
    except ImportError:
        o3d = None
    n_px = VGA.width * VGA.height
    dirs_cam = pixel_rays(VGA)
    out = []
    for name, mesh, T in _meshes():
        caster = DepthCaster(mesh, VGA)
        fns: dict[str, Callable[[], object]] = {"ours": partial(caster.cast, T)}
        if o3d is not None:
            fns["open3d"] = _open3d_cast(o3d, mesh, T, dirs_cam)[0]
        best = _interleaved_best(fns, 4 if quick else 15)
        out.append(benchrows.row(f"ray cast one VGA frame, {name} ({len(mesh.faces)} triangles), z float64",
                                 "M rays/s", n_px / best["ours"] / 1e6,
                                 peer=n_px / best["open3d"] / 1e6 if "open3d" in best else None,
                                 peer_name="Open3D RaycastingScene (float32)" if "open3d" in best else None,
                                 target=">= 1.5"))
    return out


if __name__ == "__main__":
    benchrows.run(main, rows)
