"""camloop compare: a correct render agrees with margin; each classic bug fails for its named reason.

Sequences are small (160x120 or less, 2-3 frames) and rendered with the real Renderer (OSMesa);
the sabotaged variants are rendered the same way with one thing wrong, as a buggy pipeline would:
pyrender given cx instead of cx + 0.5, depth PNGs shifted by one pixel, poses in the wrong axes,
a distorted camera.json over a pinhole render. Oracles are independent of the code under test:
plane geometry in closed form, trimesh's own ray intersector, OpenCV's projectPoints.
"""
from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.cli.main import main
from pipeline.compare import (
    CompareOptions,
    DepthCaster,
    Tolerances,
    available_backends,
    compare_sequence,
    edge_pixels,
    estimate_image_shift,
    sample_depth_bilinear,
    splat_depth,
)
from pipeline.compare.options import resolve_tolerances
from pipeline.errors import CamloopError
from pipeline.formats.io import encode_png
from pipeline.formats.sequence import SequenceWriter, read_sequence
from pipeline.geometry.camera import Intrinsics, look_at, pixel_grid, unproject
from pipeline.geometry.conventions import GL_FLIP, pixel_rays

REPO = Path(__file__).resolve().parents[1]
DEFAULT_SCENE = REPO / "assets" / "default" / "scene.yaml"
SMALL = Intrinsics(64, 48, 52.0, 52.0, 31.5, 23.5)


# ----------------------------------------------------------------------------------- sequence helpers

def _render(scene_path: Path, out: Path, poses: np.ndarray, intrinsics: Intrinsics, *,
            render_intrinsics: Intrinsics | None = None, pose_fn=None, depth_fn=None) -> Path:
    """Render poses into a sequence folder; the keyword hooks inject one bug each."""
    from pipeline.render.renderer import Renderer
    from pipeline.scene import load_scene

    scene = load_scene(scene_path)
    writer = SequenceWriter(out, intrinsics)
    with Renderer(scene, render_intrinsics or intrinsics) as renderer:
        for i, T in enumerate(poses):
            result = renderer.render(pose_fn(T) if pose_fn else T)
            depth = depth_fn(result.depth) if depth_fn else result.depth
            writer.write_frame(i, result.color, depth)
    writer.finish(np.arange(len(poses)) / 30.0, np.asarray(poses), scene_file=scene_path, seed=0)
    return out


@pytest.fixture(scope="module")
def default_seq(tmp_path_factory) -> Path:
    """The default scene (textured room), 160x120, 3 frames, rendered by the render job."""
    from pipeline.render.job import render_sequence

    if not DEFAULT_SCENE.is_file():
        pytest.skip("assets/default/scene.yaml is not present")
    out = tmp_path_factory.mktemp("compare") / "default"
    return render_sequence(DEFAULT_SCENE, out, frames=3, width=160, video=False)


def _variant(default_seq: Path, tmp_path: Path, name: str, **hooks) -> Path:
    seq = read_sequence(default_seq)
    return _render(seq.scene_file, tmp_path / name, seq.T_world_cam, seq.intrinsics, **hooks)


def _shift_right_one_pixel(depth: np.ndarray) -> np.ndarray:
    out = np.zeros_like(depth)
    out[:, 1:] = depth[:, :-1]
    return out


def _tree(path: Path) -> list[str]:
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


# ----------------------------------------------------------------------------------- correct renders

@pytest.mark.render
def test_correct_render_of_default_scene_agrees_with_margin(default_seq, capsys):
    assert main(["compare", str(default_seq), "--pictures", "1"]) == 0
    report = json.loads((default_seq / "compare" / "report.json").read_text())
    tol = Tolerances()
    s = report["summary"]
    assert report["agrees"] and s["frames_ok"] == 3
    # Margin: every checked figure at most a fifth of its threshold.
    for check in report["checks"]:
        if check["worst"] is None:
            continue
        if check["kind"] == "max":
            assert check["worst"] <= 0.2 * check["limit"], check
        else:
            assert 1 - check["worst"] <= 0.2 * (1 - check["limit"]), check
    # Raw figures: PNG rounding is uniform in +-0.1 mm (median 0.05 mm); the 24-bit buffer adds
    # z^2 (f - n) / (n f) 2^-24 per step (about 0.1 mm at 4 m for n = 0.01 m).
    assert s["depth_median_mm"]["max"] <= 0.1
    assert s["depth_p99_mm"]["max"] <= 0.5
    assert s["iou"]["min"] >= 0.9999
    assert abs(s["displacement_px"]["du_px"]) < 0.01 and abs(s["displacement_px"]["dv_px"]) < 0.01
    assert tol.shift_px >= 5 * 0.01
    files = set(os.listdir(default_seq / "compare"))
    assert {"report.json", "report.md", "sequence.png", "frame_000000.png"} <= files
    md = (default_seq / "compare" / "report.md").read_text()
    assert "![per-frame figures](sequence.png)" in md and "frame_000000.png" in md
    assert "agrees" in capsys.readouterr().err


@pytest.mark.render
def test_correct_render_of_real_mesh_agrees(shared_meshes, tmp_path):
    bunny = shared_meshes / "stanford-bunny.obj"
    if not bunny.is_file():
        pytest.skip("stanford-bunny.obj is not in ../shared/meshes")
    floor = trimesh.creation.box((1.0, 1.0, 0.01))
    floor.apply_translation((0, 0, -0.005))
    floor.export(tmp_path / "floor.ply")
    scene = tmp_path / "bunny.yaml"
    scene.write_text(f"""meshes:
  - {{path: {bunny}, up: y, pose: {{translation: [0.015, 0.0, -0.033]}}}}
  - {{path: floor.ply}}
camera: {{width: 120, height: 90, fx: 110, fy: 110}}
trajectory:
  frames: 2
  keyframes:
    - {{position: [0.35, -0.2, 0.2], look_at: [0, 0, 0.07]}}
    - {{position: [-0.2, -0.35, 0.25], look_at: [0, 0, 0.07]}}
""")
    poses = np.stack([look_at([0.35, -0.2, 0.2], [0, 0, 0.07]), look_at([-0.2, -0.35, 0.25], [0, 0, 0.07])])
    intr = Intrinsics(120, 90, 110.0, 110.0, 59.5, 44.5)
    seq = _render(scene, tmp_path / "seq", poses, intr)
    from pipeline.scene import load_scene

    bunny_only = DepthCaster(load_scene(scene).meshes[0].world_mesh(), intr).cast(poses[0])
    assert (bunny_only > 0).sum() > 500                            # the bunny fills part of the frame
    report = compare_sequence(seq, pictures=0, write=False)
    assert report.agrees, report.reasons
    assert report.settings.triangles > 69000
    assert report.summary.iou.min >= 0.999
    assert report.summary.depth_p99_mm.max <= 0.3     # close range: rounding dominates
    assert not (seq / "compare").exists()


# ----------------------------------------------------------------------------------- the three sabotages

@pytest.mark.render
def test_half_pixel_principal_point_fails_named_half_pixel(default_seq, tmp_path):
    seq = read_sequence(default_seq)
    intr = seq.intrinsics
    # The renderer adds the half pixel itself: giving it cx - 0.5 means pyrender receives cx.
    bad = _variant(default_seq, tmp_path, "cx", render_intrinsics=replace(intr, cx=intr.cx - 0.5, cy=intr.cy - 0.5))
    assert main(["compare", str(bad), "--pictures", "0", "--quiet"]) == 1
    report = json.loads((bad / "compare" / "report.json").read_text())
    assert not report["agrees"]
    names = [c["name"] for c in report["causes"]]
    assert names == ["half_pixel_offset"], report["causes"]
    d = report["summary"]["displacement_px"]
    assert d["du_px"] == pytest.approx(-0.5, abs=0.02) and d["dv_px"] == pytest.approx(-0.5, abs=0.02)
    failed = {c["name"] for c in report["checks"] if not c["ok"]}
    assert {"shift_px", "depth_p99_mm"} <= failed


@pytest.mark.render
def test_depth_shifted_one_pixel_fails_named_whole_pixel(default_seq, tmp_path):
    bad = _variant(default_seq, tmp_path, "shift", depth_fn=_shift_right_one_pixel)
    report = compare_sequence(bad, pictures=0, write=False)
    assert not report.agrees
    assert [c.name for c in report.causes] == ["whole_pixel_shift"]
    d = report.summary.displacement_px
    assert d.du_px == pytest.approx(1.0, abs=0.02) and abs(d.dv_px) < 0.02
    failed = {c.name for c in report.checks if not c.ok}
    assert {"shift_px", "depth_p99_mm", "iou"} <= failed       # the empty first column drops the IoU


@pytest.mark.render
def test_wrong_axis_flip_fails_named_axis_flip(default_seq, tmp_path):
    # The renderer converts OpenCV -> OpenGL itself; converting before it flips the camera twice.
    bad = _variant(default_seq, tmp_path, "flip", pose_fn=lambda T: T @ GL_FLIP)
    report = compare_sequence(bad, pictures=0, write=False)
    assert not report.agrees
    causes = {c.name: c for c in report.causes}
    assert list(causes) == ["axis_flip"]
    assert causes["axis_flip"].evidence != "weak"     # in a room the flipped camera sees walls
    assert causes["axis_flip"].iou >= 0.99
    failed = {c.name for c in report.checks if not c.ok}
    assert {"depth_p99_mm", "points_recall"} <= failed


@pytest.mark.render
def test_flipped_camera_facing_empty_space_fails_with_weak_axis_flip(tmp_path):
    box = trimesh.creation.box((0.4, 0.4, 0.4))
    box.export(tmp_path / "box.ply")
    scene = tmp_path / "box.yaml"
    scene.write_text("""meshes: [{path: box.ply}]
camera: {width: 64, height: 48, fx: 52}
trajectory: {frames: 1, keyframes: [{position: [1.2, 0.4, 0.6], look_at: [0, 0, 0]}]}
""")
    poses = look_at([1.2, 0.4, 0.6], [0, 0, 0])[None]
    seq = _render(scene, tmp_path / "seq", poses, SMALL, pose_fn=lambda T: T @ GL_FLIP)
    report = compare_sequence(seq, pictures=0, write=False)
    assert not report.agrees
    assert [(c.name, c.evidence) for c in report.causes] == [("axis_flip", "weak")]
    assert report.summary.iou.min == 0.0


# ----------------------------------------------------------------------------------- distortion

def _render_distorted(scene_path: Path, out: Path, poses, intr: Intrinsics, supersample: int) -> Path:
    """CONVENTIONS.md's distorted image: a wider pinhole render, remapped (nearest for depth)."""
    from pipeline.render.renderer import Renderer
    from pipeline.scene import load_scene

    dirs = unproject(pixel_grid(intr.width, intr.height), 1.0, intr)       # undistorted rays
    f = supersample * intr.fx
    x0, y0 = dirs[:, 0].min(), dirs[:, 1].min()
    wide = Intrinsics(int(np.ceil((dirs[:, 0].max() - x0) * f)) + 4, int(np.ceil((dirs[:, 1].max() - y0) * f)) + 4,
                      f, f, 2 - x0 * f, 2 - y0 * f)
    map_u = (f * dirs[:, 0] + wide.cx).reshape(intr.height, intr.width).astype(np.float32)
    map_v = (f * dirs[:, 1] + wide.cy).reshape(intr.height, intr.width).astype(np.float32)
    writer = SequenceWriter(out, intr)
    with Renderer(load_scene(scene_path), wide) as renderer:
        for i, T in enumerate(poses):
            result = renderer.render(T)
            writer.write_frame(i, cv2.remap(result.color, map_u, map_v, cv2.INTER_LINEAR),
                               cv2.remap(result.depth, map_u, map_v, cv2.INTER_NEAREST))
    writer.finish(np.arange(len(poses)) / 30.0, np.asarray(poses), scene_file=scene_path, seed=0)
    return out


@pytest.mark.render
def test_distorted_render_agrees_and_pinhole_render_under_distorted_camera_fails(default_seq, tmp_path):
    seq = read_sequence(default_seq)
    intr = replace(seq.intrinsics, distortion=(-0.25, 0.08, 0.001, -0.0005))
    poses = seq.T_world_cam[:2]
    good = _render_distorted(seq.scene_file, tmp_path / "distorted", poses, intr, supersample=4)
    # Nearest resampling of a 4x render moves samples by up to ~1/8 output px; allow 0.5.
    report = compare_sequence(good, pictures=0, write=False, tolerances=Tolerances(position_px=0.5))
    assert report.agrees, report.reasons
    assert report.settings.distortion == intr.distortion
    strict = compare_sequence(good, pictures=0, write=False)
    assert not strict.agrees                                      # the resampling is visible without it

    # A pinhole render whose camera.json claims the lens distortion.
    bad = _render(seq.scene_file, tmp_path / "pinhole", poses, intr, render_intrinsics=seq.intrinsics)
    report = compare_sequence(bad, pictures=0, write=False, tolerances=Tolerances(position_px=0.5))
    assert not report.agrees
    assert [c.name for c in report.causes] == ["distortion_missing"]


# ----------------------------------------------------------------------------------- bad input

def _assert_bad_input(args: list[str], capsys) -> str:
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("camloop: ") and "Traceback" not in err
    return err


def test_folder_that_is_not_a_sequence_exits_2_and_writes_nothing(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("hello")
    before = _tree(tmp_path)
    err = _assert_bad_input(["compare", str(tmp_path)], capsys)
    assert "not a sequence folder" in err
    assert _tree(tmp_path) == before


@pytest.mark.render
def test_missing_frame_exits_2_and_writes_nothing(default_seq, tmp_path, capsys):
    seq = shutil.copytree(default_seq, tmp_path / "seq", ignore=shutil.ignore_patterns("compare"))
    (seq / "depth" / "000001.png").unlink()
    before = _tree(seq)
    err = _assert_bad_input(["compare", str(seq)], capsys)
    assert "000001.png" in err and "missing" in err
    assert _tree(seq) == before


@pytest.mark.render
def test_eight_bit_depth_png_exits_2_and_writes_nothing(default_seq, tmp_path, capsys):
    seq = shutil.copytree(default_seq, tmp_path / "seq", ignore=shutil.ignore_patterns("compare"))
    (seq / "depth" / "000000.png").write_bytes(encode_png(np.full((120, 160), 7, dtype=np.uint8)))
    before = _tree(seq)
    err = _assert_bad_input(["compare", str(seq)], capsys)
    assert "16-bit" in err and "000000.png" in err
    assert _tree(seq) == before


@pytest.mark.render
def test_bad_options_and_missing_scene_exit_2(default_seq, tmp_path, capsys):
    before = _tree(default_seq)
    assert "--pictures" in _assert_bad_input(["compare", str(default_seq), "--pictures", "-1"], capsys)
    assert "--iou-min" in _assert_bad_input(["compare", str(default_seq), "--iou-min", "1.5"], capsys)
    assert "--seed" in _assert_bad_input(["compare", str(default_seq), "--seed", "-1"], capsys)
    # The far plane below the near one, both given or the near one from manifest.json: named as the option.
    assert "--zfar" in _assert_bad_input(["compare", str(default_seq), "--znear", "5", "--zfar", "1"], capsys)
    assert "--zfar" in _assert_bad_input(["compare", str(default_seq), "--zfar", "0.001"], capsys)
    assert "no such scene" in _assert_bad_input(["compare", str(default_seq), "--scene",
                                                 str(tmp_path / "nope.yaml")], capsys)
    assert _tree(default_seq) == before


# ----------------------------------------------------------------------------------- options and the report

@pytest.mark.slow
def test_cli_options_are_recorded_as_given_and_an_unset_plane_comes_from_the_manifest(default_seq, tmp_path,
                                                                                      capsys):
    out = tmp_path / "out"
    args = ["compare", str(default_seq), "--pictures", "0", "--quiet", "--iou-min", "0.99", "--znear", "0.005",
            "--out", str(out)]
    assert main(args) == 0
    assert capsys.readouterr() == ("", "")                               # --quiet: nothing but errors
    report = json.loads((out / "report.json").read_text())
    given = report["options"]
    assert given["pictures"] == 0 and given["out_dir"] == str(out) and given["progress"] is False
    assert given["tolerances"]["iou_min"] == 0.99 and given["tolerances"]["znear_m"] == 0.005
    assert given["tolerances"]["zfar_m"] is None and given["tolerances"]["position_px"] is None
    # The checks used the resolved values: zfar from manifest.json's renderer record.
    manifest = json.loads((default_seq / "manifest.json").read_text())
    assert report["tolerances"]["znear_m"] == 0.005
    assert report["tolerances"]["zfar_m"] == manifest["renderer"]["zfar"]
    assert report["tolerances"]["position_px"] == 0.0                   # a pinhole render
    assert report["settings"]["planes"] == {"znear_m": 0.005, "zfar_m": manifest["renderer"]["zfar"],
                                            "from": "options + manifest.json renderer"}
    assert {c["name"]: c["limit"] for c in report["checks"]}["iou"] == 0.99
    # One flat object per frame, in the keys report.json always had; no sensor keys on a plain sequence.
    assert set(report["frames"][0]) == {"frame", "timestamp", "depth", "silhouette", "shift", "points",
                                        "edge_pixels", "out_of_range_pixels", "back_face_pixels", "checks", "ok"}
    assert report["frames"][0]["checks"]["iou"] == {"value": report["frames"][0]["silhouette"]["iou"], "ok": True}
    assert report["settings"]["sensor"] is None and "kinds" not in report["summary"]
    # The closed room's back faces were culled (issue 14): compare says it leaves such pixels out.
    assert report["settings"]["depth_sampling"] == "inverse_depth_bilinear"
    assert report["settings"]["notes"] == ["back_faces_culled"]


def test_compare_options_and_tolerances_are_validated_on_construction():
    for make, field in ((lambda: CompareOptions(pictures=-1), "pictures"),
                        (lambda: CompareOptions(points=2.5), "points"),
                        (lambda: CompareOptions(seed=True), "seed"),
                        (lambda: CompareOptions(backend="gpu"), "backend"),
                        (lambda: CompareOptions(scene=3), "scene"),
                        (lambda: CompareOptions(tolerances={"iou_min": 0.5}), "tolerances"),
                        (lambda: Tolerances(iou_min=1.5), "iou_min"),
                        (lambda: Tolerances(depth_p99_mm=0.0), "depth_p99_mm"),
                        (lambda: Tolerances(depth_p99_mm=None), "depth_p99_mm"),
                        (lambda: Tolerances(position_px=-0.1), "position_px"),
                        (lambda: Tolerances(znear_m=1.0, zfar_m=0.5), "zfar_m")):
        with pytest.raises(CamloopError) as info:
            make()
        assert info.value.field == field
    options = CompareOptions(scene="scene.yaml", tolerances=Tolerances(position_px=0, znear_m=1))
    assert options.scene == Path("scene.yaml") and options.tolerances.position_px == 0.0
    assert options.tolerances.znear_m == 1.0 and not options.tolerances.resolved
    with pytest.raises(dataclasses.FrozenInstanceError):
        options.pictures = 5


def test_resolve_tolerances_fills_in_only_what_the_options_leave_to_the_sequence(tmp_path):
    manifest = tmp_path / "manifest.json"
    renderer = {"znear": 0.05, "zfar": 50.0, "back_faces": "drawn"}
    tol, source = resolve_tolerances(Tolerances(), renderer, False, manifest)
    assert (tol.znear_m, tol.zfar_m, tol.position_px, source) == (0.05, 50.0, 0.0, "manifest.json renderer")
    # An explicit value wins even when it equals the renderer's default.
    tol, source = resolve_tolerances(Tolerances(znear_m=0.01), renderer, False, manifest)
    assert (tol.znear_m, tol.zfar_m, source) == (0.01, 50.0, "options + manifest.json renderer")
    tol, source = resolve_tolerances(Tolerances(znear_m=0.2, zfar_m=20), renderer, False, manifest)
    assert (tol.znear_m, tol.zfar_m, source) == (0.2, 20.0, "options")
    tol, source = resolve_tolerances(Tolerances(), None, True, manifest)        # not a camloop render
    assert (tol.znear_m, tol.zfar_m, tol.position_px, source) == (0.01, 100.0, 0.0, "defaults")
    # A camloop render with distortion was resampled: half a pixel, unless the options say otherwise.
    assert resolve_tolerances(Tolerances(), renderer, True, manifest)[0].position_px == 0.5
    assert resolve_tolerances(Tolerances(position_px=0), renderer, True, manifest)[0].position_px == 0.0
    with pytest.raises(CamloopError) as info:
        resolve_tolerances(Tolerances(), {"znear": -1.0, "zfar": 50.0}, False, manifest)
    assert info.value.file == str(manifest) and info.value.field == "renderer.znear"


def test_compare_help_shows_every_option_with_its_default(capsys):
    with pytest.raises(SystemExit) as info:
        main(["compare", "--help"])
    assert info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "None" not in text and "%(" not in text
    for flag in ("--pictures N", "--points N", "--seed N", "--backend", "--iou-min X", "--position-px X",
                 "--znear X", "--zfar X"):
        assert flag in text, flag
    assert "(default 3)" in text and "(default 0.999)" in text
    assert "(default manifest.json's renderer record, else 0.01)" in text
    assert "(default 0.5 for a camloop render with lens distortion, else 0)" in text


@pytest.mark.slow
def test_compare_command_runs_end_to_end_in_a_subprocess(default_seq, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO), "PYOPENGL_PLATFORM": "osmesa"}
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "pipeline", "compare", str(default_seq), "--pictures", "1",
                           "--points", "2000", "--out", str(out)], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.startswith("camloop compare: agrees (3/3 frames)")
    assert f"wrote {out / 'report.md'}" in proc.stderr
    assert {"report.json", "report.md", "sequence.png", "frame_000000.png"} <= set(os.listdir(out))
    assert json.loads((out / "report.json").read_text())["verdict"] == "agrees"


# ----------------------------------------------------------------------------------- building blocks

@settings(max_examples=25, deadline=None)
@given(normal=st.tuples(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6)), depth=st.floats(0.5, 8.0),
       yaw=st.floats(-0.3, 0.3))
def test_ray_cast_depth_is_z_of_a_plane_in_closed_form(normal, depth, yaw):
    # Plane n . p = depth in the camera frame with n = (a, b, 1): z(u, v) = depth / (a x + b y + 1).
    a, b = normal
    n_cam = np.array([a, b, 1.0])
    T = look_at([0.3, -0.2, 1.0], [0.3 + np.sin(yaw), 2.0, 1.0 + 0.1])
    R, t = T[:3, :3], T[:3, 3]
    # A big quad on that plane, in the world.
    e1 = np.cross(n_cam, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n_cam, e1)
    e2 /= np.linalg.norm(e2)
    centre = n_cam * depth / (n_cam @ n_cam)
    quad_cam = np.array([centre + 50 * (sx * e1 + sy * e2) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    mesh = trimesh.Trimesh(quad_cam @ R.T + t, [[0, 1, 2], [0, 2, 3]], process=False)
    z = DepthCaster(mesh, SMALL).cast(T)
    dirs = unproject(pixel_grid(SMALL.width, SMALL.height), 1.0, SMALL)
    expected = (depth / (dirs @ n_cam)).reshape(SMALL.height, SMALL.width)
    assert np.allclose(z, expected, rtol=1e-9, atol=1e-12)


@pytest.mark.slow
def test_embree_and_trimesh_backends_agree_with_trimesh_hit_locations():
    if "embree" not in available_backends():
        pytest.skip("embreex not installed")
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    mesh = trimesh.util.concatenate([mesh, trimesh.creation.box((3, 3, 0.05), transform=trimesh.transformations
                                                                .translation_matrix((0, 0, -0.55)))])
    T = look_at([1.4, -0.9, 0.8], [0, 0, -0.1])
    z_e = DepthCaster(mesh, SMALL, "embree").cast(T)
    z_t = DepthCaster(mesh, SMALL, "trimesh").cast(T)
    # Oracle: trimesh's own first-hit locations, z = (R^T (p - o))_z.
    dirs = unproject(pixel_grid(SMALL.width, SMALL.height), 1.0, SMALL) @ T[:3, :3].T
    origins = np.broadcast_to(T[:3, 3], dirs.shape)
    locs, idx, _ = trimesh.ray.ray_triangle.RayMeshIntersector(mesh).intersects_location(
        origins, dirs, multiple_hits=False)
    z_ref = np.zeros(len(dirs))
    z_ref[idx] = ((locs - T[:3, 3]) @ T[:3, :3])[:, 2]
    same = (z_e.ravel() > 0) == (z_ref > 0)
    assert same.mean() > 0.998                                    # rays grazing an edge may differ
    both = (z_e.ravel() > 0) & (z_ref > 0)
    assert np.allclose(z_e.ravel()[both], z_ref[both], atol=1e-9)
    assert np.array_equal(z_e > 0, z_t > 0) or ((z_e > 0) != (z_t > 0)).sum() <= 2
    # Whole frames are scan-converted whatever the back end: the back ends' own rays, checked the same way.
    rays = pixel_rays(SMALL)
    z_e_rays = DepthCaster(mesh, SMALL, "embree").cast_dirs(T, rays)[0]
    z_t_rays = DepthCaster(mesh, SMALL, "trimesh").cast_dirs(T, rays)[0]
    for z_rays in (z_e_rays, z_t_rays):
        assert ((z_rays > 0) == (z_ref > 0)).mean() > 0.998
        both = (z_rays > 0) & (z_ref > 0)
        assert np.allclose(z_rays[both], z_ref[both], atol=1e-9)
    assert ((z_e_rays > 0) != (z_t_rays > 0)).sum() <= 2


def test_distorted_rays_reproject_onto_their_pixel_centres_with_opencv():
    intr = Intrinsics(64, 48, 50.0, 51.0, 31.2, 24.1, distortion=(-0.2, 0.05, 0.002, -0.001, 0.01))
    plane = trimesh.Trimesh([[-9, -9, 2.0], [9, -9, 2.0], [9, 9, 2.0], [-9, 9, 2.0]], [[0, 1, 2], [0, 2, 3]])
    z = DepthCaster(plane, intr).cast(np.eye(4))
    assert np.allclose(z, 2.0)
    # Hit points z * (x, y, 1), projected by OpenCV, land on the pixel centres.
    points = unproject(pixel_grid(64, 48), z.ravel(), intr)
    uv, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), intr.K, np.array(intr.distortion))
    assert np.abs(uv.reshape(-1, 2) - pixel_grid(64, 48)).max() < 1e-6


@settings(max_examples=20, deadline=None)
@given(du=st.floats(-1.0, 1.0), dv=st.floats(-1.0, 1.0))
def test_image_shift_recovers_a_principal_point_offset(du, dv):
    # Moving the principal point by (du, dv) translates the image content by exactly (du, dv).
    mesh = trimesh.util.concatenate([trimesh.creation.box((0.5, 0.5, 0.5)),
                                     trimesh.creation.box((4, 4, 0.02), transform=trimesh.transformations
                                                          .translation_matrix((0, 0, -0.26)))])
    intr = Intrinsics(96, 72, 80.0, 80.0, 47.5, 35.5)
    T = look_at([1.5, 0.8, 0.9], [0, 0, 0])
    z_a = DepthCaster(mesh, intr).cast(T)
    z_r = DepthCaster(mesh, replace(intr, cx=intr.cx + du, cy=intr.cy + dv)).cast(T)
    z_r = np.round(z_r * 5000) / 5000                             # the PNG rounding
    est = estimate_image_shift(z_a, z_r)
    assert est.displacement == pytest.approx([du, dv], abs=0.02)


def test_bilinear_inverse_depth_is_exact_on_a_plane():
    rng = np.random.default_rng(3)
    n_cam = np.array([0.3, -0.2, 1.0])
    dirs = unproject(pixel_grid(SMALL.width, SMALL.height), 1.0, SMALL)
    depth = (1.5 / (dirs @ n_cam)).reshape(48, 64)
    uv = rng.uniform([0, 0], [63, 47], size=(200, 2))
    d_uv = unproject(uv, 1.0, SMALL)
    assert np.allclose(sample_depth_bilinear(depth, uv), 1.5 / (d_uv @ n_cam), rtol=1e-12)
    depth[10, 10] = 0.0                                           # next to no surface: no sample
    assert np.isnan(sample_depth_bilinear(depth, np.array([[10.5, 9.5]])))[0]


def test_splat_keeps_the_nearest_point_per_pixel():
    rng = np.random.default_rng(0)
    uv = rng.uniform(-0.5, 7.49, size=(500, 2))
    z = rng.uniform(1, 5, size=500)
    img = splat_depth(uv, z, 8, 8)
    ref = np.zeros((8, 8))
    for (u, v), zz in zip(np.rint(uv).astype(int), z):
        if 0 <= u < 8 and 0 <= v < 8 and (ref[v, u] == 0 or zz < ref[v, u]):
            ref[v, u] = zz
    assert np.array_equal(img, ref)


def test_edge_test_marks_only_pixels_whose_centre_is_on_the_edge():
    # A wall whose left border projects exactly onto column u = 40 (x = (40 - cx) / fx at z = 2).
    x_edge = 2.0 * (40 - SMALL.cx) / SMALL.fx
    wall = trimesh.Trimesh([[x_edge, -5, 2], [9, -5, 2], [9, 5, 2], [x_edge, 5, 2]], [[0, 1, 2], [0, 2, 3]])
    caster = DepthCaster(wall, SMALL)
    z = caster.cast(np.eye(4))
    edge = edge_pixels(caster, np.eye(4), z, np.ones_like(z, dtype=bool), eps_px=0.01)
    cols = np.flatnonzero(edge.any(axis=0))
    assert list(cols) == [40]
    assert edge[:, 40].all()


def test_caster_rays_are_the_pixel_ray_table_with_the_rows_that_have_no_inverse_masked():
    # Barrel distortion k1 = -0.3 folds at r_d ~ 0.70: the image corners have no undistorted ray.
    intr = Intrinsics(64, 48, 52.0, 52.0, 31.5, 23.5, distortion=(-0.3, 0.0, 0.0, 0.0))
    plane = trimesh.Trimesh([[-9, -9, 2.0], [9, -9, 2.0], [9, 9, 2.0], [-9, 9, 2.0]], [[0, 1, 2], [0, 2, 3]])
    caster = DepthCaster(plane, intr)
    rays = pixel_rays(intr)
    valid = np.isfinite(rays).all(axis=1)
    assert 0 < (~valid).sum() < valid.sum()
    assert np.array_equal(caster.dirs_valid, valid)
    assert np.array_equal(caster.dirs_cam[valid], rays[valid])
    assert (caster.dirs_cam[~valid] == (0.0, 0.0, 1.0)).all()
    for array in (caster.dirs_cam, caster.dirs_valid, caster.face_normals):
        assert not array.flags.writeable
    z = caster.cast(np.eye(4)).reshape(-1)
    assert np.allclose(z[valid], 2.0) and (z[~valid] == 0).all()
    # Unnormalised winding normals: twice the triangle area along trimesh's unit normals.
    assert np.allclose(caster.face_normals, 2 * plane.area_faces[:, None] * plane.face_normals)
