"""TSDF surface bias: camloop's mesh against Open3D's, signed and unsigned, on three cases, one run.

Each case fuses the same depth (float32 metres, quantised like camloop's 16-bit PNGs: 1/5000 m) with
the same voxel size and truncation (4 voxels) in camloop's ``TSDFVolume`` and in Open3D, extracts both
meshes and measures every vertex against the source surface with the exact signed point-triangle
distance (:class:`pipeline.reconstruct.bvh.TriangleBVH`; negative = behind the surface, inside the
object / the wall). camloop runs as ``camloop reconstruct`` does on its own renders: bilinear depth
and empty pixels as free rays; the line "no free rays" is the same fusion without that evidence.

Cases
    orbit        the bunny of bench_tsdf.py (1 m, 69k triangles), 40 VGA views on a sphere of radius
                 1.6 m, a 256^3 cube of 1.1 m (4.3 mm voxels); Open3D's UniformTSDFVolume on the same cube
    close        the bunny from 0.9 m, 24 VGA views (the close-range scan of issue 14), 4 mm voxels;
                 Open3D's UniformTSDFVolume on a 1.2 m cube of the same lattice
    room         the default room (assets/default/scene.yaml), 60 VGA frames rendered here (or --room-seq),
                 1 cm voxels, on a cube of at most 4 m around the observed points (Open3D's
                 UniformTSDFVolume needs a cube; its VoxelBlockGrid is several mm off on these frames);
                 vertices within a truncation of the cube's faces are left out of both

Targets (issue 14): |signed median| <= 0.01 voxel and unsigned median <= 0.95x Open3D's, every case.

    benchmarks/run bench_reconstruct_bias.py [--cases orbit close room] [--room-seq DIR]

The bunny cases are skipped (said so) without /work/shared/meshes/stanford-bunny.obj.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

import numpy as np
import trimesh

from pipeline.geometry.camera import Intrinsics, look_at
from pipeline.reconstruct import TSDFVolume, backproject_frames
from pipeline.reconstruct.bvh import TriangleBVH

ROOT = Path(__file__).resolve().parents[1]
BUNNY = ROOT.parent / "shared" / "meshes" / "stanford-bunny.obj"
VGA = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
DEPTH_STEP = 1 / 5000  # camloop's PNG depth quantum


@dataclass(frozen=True)
class Frames:
    """One case's input: (colour uint8, depth float32 metres, T_world_cam) per view and the source."""

    views: list
    intrinsics: Intrinsics
    source: trimesh.Trimesh
    voxel: float


def bunny_1m() -> trimesh.Trimesh:
    mesh = trimesh.load(BUNNY, force="mesh")
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    mesh.apply_scale(1.0 / mesh.extents.max())
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))  # +Y up -> +Z up
    return mesh


def sphere_poses(n: int, radius: float, elevations: tuple[float, float]) -> np.ndarray:
    """n cameras on a sphere (Fibonacci spiral) between two elevations (degrees), looking at the origin."""
    k = np.arange(n) + 0.5
    z = np.sin(np.radians(elevations[0] + (elevations[1] - elevations[0]) * k / n))
    az = np.pi * (1 + 5 ** 0.5) * k
    eyes = radius * np.c_[np.sqrt(1 - z ** 2) * np.cos(az), np.sqrt(1 - z ** 2) * np.sin(az), z]
    return np.stack([look_at(e, np.zeros(3)) for e in eyes])


def render_views(mesh: trimesh.Trimesh, poses: np.ndarray) -> list:
    from pipeline.render.renderer import Renderer

    with Renderer([mesh], VGA) as renderer:
        out = []
        for T in poses:
            r = renderer.render(T)
            depth = (np.round(r.depth / DEPTH_STEP) * DEPTH_STEP).astype(np.float32)
            out.append((np.ascontiguousarray(r.color), depth, T))
    return out


def room_views(seq: Path | None) -> Frames:
    from pipeline.formats.sequence import read_sequence
    from pipeline.scene import load_scene

    tmp = None
    if seq is None:
        tmp = tempfile.mkdtemp(prefix="bench-room-")
        seq = Path(tmp) / "default"
        subprocess.run([sys.executable, "-m", "pipeline", "render", str(ROOT / "assets/default/scene.yaml"), "--out",
                        str(seq), "--no-video"], check=True, env=dict(os.environ, PYTHONPATH=str(ROOT)),
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    s = read_sequence(seq)
    views = [(s.load_rgb(i), s.load_depth(i).astype(np.float32), s.T_world_cam[i]) for i in range(len(s))]
    return Frames(views, s.intrinsics, load_scene(ROOT / "assets/default/scene.yaml").world_mesh(), 0.01)


def room_cube(frames: Frames, max_length: float = 4.0) -> tuple[np.ndarray, int]:
    """(origin on the voxel lattice, resolution) of a cube of at most ``max_length`` around the points."""
    h = frames.voxel
    points = np.concatenate([backproject_frames(d, frames.intrinsics, T).points for _, d, T in frames.views[::5]])
    lo, hi = points.min(axis=0), points.max(axis=0)
    res = int(min(max_length, float((hi - lo).max()) + 8 * h) / h)
    origin = np.floor(((lo + hi) / 2 - res * h / 2) / h) * h
    return origin, res


def camloop_mesh(frames: Frames, free: bool, cube: tuple[np.ndarray, int]) -> trimesh.Trimesh:
    """camloop's mesh on the dense cube (origin, resolution): the same voxel centres as Open3D's."""
    h = frames.voxel
    lo = cube[0] + 0.5 * h  # first voxel centre
    vol = TSDFVolume.dense(lo, lo + (cube[1] - 1) * h, h, empty_is_free=free)
    for color, depth, T in frames.views:
        vol.integrate(depth, frames.intrinsics, T, color)
    return vol.extract_mesh()


def open3d_mesh(o3d, frames: Frames, cube: tuple[np.ndarray, int]) -> trimesh.Trimesh:
    intr, h = frames.intrinsics, frames.voxel
    pin = o3d.camera.PinholeCameraIntrinsic(intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy)
    vol = o3d.pipelines.integration.UniformTSDFVolume(
        length=cube[1] * h, resolution=cube[1], sdf_trunc=4 * h,
        color_type=o3d.pipelines.integration.TSDFVolumeColorType.RGB8, origin=cube[0])
    for color, depth, T in frames.views:
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(color), o3d.geometry.Image(depth), depth_scale=1.0, depth_trunc=1e6,
            convert_rgb_to_intensity=False)
        vol.integrate(rgbd, pin, np.linalg.inv(T))  # Open3D takes T_cam_world
    m = vol.extract_triangle_mesh()
    return trimesh.Trimesh(np.asarray(m.vertices), np.asarray(m.triangles), process=False)


def medians(bvh: TriangleBVH, mesh: trimesh.Trimesh, inside: tuple[np.ndarray, np.ndarray]) -> tuple[float, float]:
    """(signed, unsigned) median distance to the source of the mesh's vertices inside the box, metres."""
    v = mesh.vertices[np.all((mesh.vertices > inside[0]) & (mesh.vertices < inside[1]), axis=1)]
    signed = bvh.signed_distance(v)
    return float(np.median(signed)), float(np.median(np.abs(signed)))


def run_case(name: str, frames: Frames, cube: tuple[np.ndarray, int], o3d, cropped: bool = False) -> list[dict]:
    """Prints the case's medians and ratios; returns its rows (:func:`case_rows`)."""
    h = frames.voxel
    bvh = TriangleBVH(frames.source.vertices, frames.source.faces)
    print(f"{name}: {len(frames.views)} views {frames.intrinsics.width}x{frames.intrinsics.height}, voxel "
          f"{h * 1000:.2f} mm, cube of {cube[1]}^3", flush=True)
    margin = 4 * h if cropped else 0.0  # where the cube cuts the scene, its faces are no surface
    inside = (cube[0] + margin, cube[0] + cube[1] * h - margin)
    ours = medians(bvh, camloop_mesh(frames, True, cube), inside)
    silent = medians(bvh, camloop_mesh(frames, False, cube), inside)
    for label, (s, u) in (("camloop", ours), ("camloop, no free rays", silent)):
        print(f"    {label:22s} signed median {s * 1000:+.4f} mm ({s / h:+.4f} voxel), unsigned median "
              f"{u * 1000:.4f} mm", flush=True)
    if o3d is None:
        return case_rows(name, h, ours, None)
    s, u = medians(bvh, open3d_mesh(o3d, frames, cube), inside)
    print(f"    {'Open3D':22s} signed median {s * 1000:+.4f} mm ({s / h:+.4f} voxel), unsigned median "
          f"{u * 1000:.4f} mm")
    ok = abs(ours[0]) <= 0.01 * h and ours[1] <= 0.95 * u
    print(f"    camloop/Open3D unsigned {ours[1] / u:.3f} (target <= 0.95), |signed| {abs(ours[0]) / h:.4f} voxel "
          f"(target <= 0.01): {'met' if ok else 'NOT met'}", flush=True)
    return case_rows(name, h, ours, (s, u))


def case_rows(name: str, h: float, ours: tuple[float, float], peer: tuple[float, float] | None) -> list[dict]:
    """Rows (work, camloop, peer, ratio, unit) of one case: unsigned median (mm; ratio camloop/Open3D)
    and |signed median| (voxels; the ratio is to the 0.01-voxel target)."""
    rows = [dict(work=f"TSDF {name}: unsigned median error", camloop=ours[1] * 1000,
                 peer=None if peer is None else peer[1] * 1000,
                 ratio=None if peer is None else ours[1] / peer[1], unit="mm"),
            dict(work=f"TSDF {name}: |signed median error|", camloop=abs(ours[0]) / h,
                 peer=None if peer is None else abs(peer[0]) / h, ratio=abs(ours[0]) / h / 0.01, unit="voxel")]
    return rows


def measure(cases: tuple[str, ...] = ("orbit", "close", "room"), room_seq: Path | None = None) -> list[dict]:
    """Run the cases (printing each) and return their rows: work, camloop, peer, ratio, unit."""
    try:
        import open3d as o3d
    except ImportError as err:
        o3d = None
        print(f"Open3D unavailable ({err}); camloop's figures only")
    print(f"{os.cpu_count()} CPUs, load average {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    out: list[dict] = []
    bunny_cases = [c for c in cases if c != "room"]
    if bunny_cases and not BUNNY.is_file():
        print(f"skipping {', '.join(bunny_cases)}: {BUNNY} not found")
        bunny_cases = []
    if bunny_cases:
        bunny = bunny_1m()
    if "orbit" in bunny_cases:
        frames = Frames(render_views(bunny, sphere_poses(40, 1.6, (-20, 70))), VGA, bunny, 1.1 / 256)
        out += run_case("orbit", frames, (np.full(3, -0.55), 256), o3d)
    if "close" in bunny_cases:
        frames = Frames(render_views(bunny, sphere_poses(24, 0.9, (-10, 60))), VGA, bunny, 0.004)
        out += run_case("close", frames, (np.full(3, -0.6), 300), o3d)
    if "room" in cases:
        frames = room_views(room_seq)
        out += run_case("room", frames, room_cube(frames), o3d, cropped=True)
    print(f"load average now {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", default=["orbit", "close", "room"], choices=["orbit", "close", "room"])
    ap.add_argument("--room-seq", type=Path, default=None, help="a render of assets/default/scene.yaml")
    args = ap.parse_args()
    measure(tuple(args.cases), args.room_seq)


def rows(quick: bool = False) -> list[dict]:
    """Signed and unsigned medians per case (benchrows protocol); quick: the orbit with 12 views."""
    import benchrows

    try:
        import open3d as o3d
    except ImportError:
        o3d = None
    cases = []
    if BUNNY.is_file():
        bunny = bunny_1m()
        cases.append(("orbit", Frames(render_views(bunny, sphere_poses(12 if quick else 40, 1.6, (-20, 70))), VGA,
                                      bunny, 1.1 / 256), (np.full(3, -0.55), 256), False))
        if not quick:
            cases.append(("close", Frames(render_views(bunny, sphere_poses(24, 0.9, (-10, 60))), VGA, bunny, 0.004),
                          (np.full(3, -0.6), 300), False))
    if not quick:
        frames = room_views(None)
        cases.append(("room", frames, room_cube(frames), True))
    out = []
    for name, frames, cube, cropped in cases:
        h = frames.voxel
        bvh = TriangleBVH(frames.source.vertices, frames.source.faces)
        margin = 4 * h if cropped else 0.0
        inside = (cube[0] + margin, cube[0] + cube[1] * h - margin)
        signed, unsigned = medians(bvh, camloop_mesh(frames, True, cube), inside)
        peer = medians(bvh, open3d_mesh(o3d, frames, cube), inside) if o3d is not None else None
        what = f"TSDF bias, {name} ({len(frames.views)} views, {h * 1000:.2f} mm voxels)"
        out.append(benchrows.row(f"{what}: unsigned median distance", "mm", unsigned * 1000,
                                 peer=None if peer is None else peer[1] * 1000,
                                 peer_name="Open3D" if peer else None, higher_is_better=False,
                                 target=">= 1.05 (<= 0.95x)"))
        out.append(benchrows.row(f"{what}: |signed median|", "voxels", abs(signed) / h,
                                 peer=None if peer is None else abs(peer[0]) / h,
                                 peer_name="Open3D" if peer else None, higher_is_better=False,
                                 target="camloop <= 0.01 voxel"))
    return out


if __name__ == "__main__":
    import benchrows

    benchrows.run(main, rows)
