"""camloop compare proves the ground-truth channels (issue 12): a correct render agrees, each classic mistake is named.

The render is real (pyrender on OSMesa, the render job); the oracle is the ray cast. Mistakes are
injected the way a buggy renderer would make them, into the files or into the renderer itself:
flow with its sign flipped, forward and backward flow swapped, normals in the world frame, in
OpenGL camera axes, and normals left on the winding side of a surface seen from behind.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from scenes import as_if_camloop_wrote_it, write_small_room

from pipeline.compare import compare_sequence
from pipeline.formats import channels as ch
from pipeline.formats.io import atomic_write_bytes, encode_png
from pipeline.formats.sequence import read_sequence

pytestmark = pytest.mark.render


def _scene(folder: Path, width: int = 96, height: int = 72) -> Path:
    """The small room and an open wall (one-sided quad) whose winding faces away from the camera path."""
    write_small_room(folder)
    wall = trimesh.Trimesh([[-1.2, 1.0, 0.0], [-1.2, -1.0, 0.0], [-1.2, -1.0, 1.2], [-1.2, 1.0, 1.2]],
                           [[0, 1, 2], [0, 2, 3]], process=False)   # normal -x: away from cameras at +x
    wall.visual.vertex_colors = [90, 160, 90, 255]
    wall.export(folder / "wall.ply")
    f = 0.8 * width
    path = folder / "scene.yaml"
    path.write_text(yaml.safe_dump({
        "meshes": [{"path": "room.ply"}, {"path": "wall.ply"}],
        "camera": {"width": width, "height": height, "fx": f, "fy": f, "cx": (width - 1) / 2, "cy": (height - 1) / 2},
        "trajectory": {"frames": 4, "fps": 30, "keyframes": [
            {"position": [2.2, -0.4, 0.9], "look_at": [-0.5, 0, 0.4]},
            {"position": [2.0, 0.5, 1.0], "look_at": [-0.5, 0, 0.4]}]},
        "outputs": ["normal", "normal_shading", "flow"],
    }))
    return path


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    from pipeline.render.job import render_sequence

    folder = tmp_path_factory.mktemp("channels")
    return render_sequence(_scene(folder), folder / "seq", video=False)


def _copy(good: Path, tmp_path: Path) -> Path:
    out = tmp_path / "seq"
    shutil.copytree(good, out, ignore=shutil.ignore_patterns("compare"))
    return out


def _rewrite_normals(seq_dir: Path, fn) -> None:
    """Apply ``fn(normals (H, W, 3), T_world_cam) -> normals`` to every normal/ PNG."""
    seq = read_sequence(seq_dir)
    files = ch.ChannelFiles.from_camera(seq_dir, len(seq), seq.camera)
    for i in range(len(seq)):
        n, surface = files.load_normals("normal", i)
        out = np.where(surface[..., None], fn(n, seq.T_world_cam[i]), 0.0)
        out /= np.maximum(np.linalg.norm(out, axis=2, keepdims=True), 1e-12)
        atomic_write_bytes(files.path("normal", i), encode_png(ch.encode_normals(out)))
    as_if_camloop_wrote_it(seq_dir)


def _cause_names(report) -> set[str]:
    return {c.name for c in report.causes}


def test_a_correct_render_agrees_on_every_channel_with_margin(good):
    report = compare_sequence(good, pictures=1)
    assert report.agrees, report.reasons
    assert report.causes == []
    s = report.summary.channels
    assert set(s) == {"normal", "normal_shading", "flow_forward", "flow_backward"}
    assert s["normal"].frames == 4 and s["flow_forward"].frames == 3 and s["flow_backward"].frames == 3
    assert s["normal"].median_deg < 0.005 and s["normal"].p99_deg < 0.01           # the 16-bit encoding
    assert s["normal_shading"].median_deg < 0.005
    for flow in ("flow_forward", "flow_backward"):
        assert s[flow].epe_median_px < 1e-4 and s[flow].epe_p99_px < 1e-3       # float32 storage
        assert s[flow].mask_agreement_min == 1.0
    # Every frame's figures are in report.json, and the channel pictures are written and linked.
    data = json.loads((good / "compare" / "report.json").read_text())
    frame1 = data["frames"][1]["channels"]
    assert frame1["flow_backward"]["checks"]["valid"]["ok"] and frame1["normal"]["pixels"] > 1000
    assert data["settings"]["channels"] == ["normal", "normal_shading", "flow_forward", "flow_backward"]
    assert "flow_forward" not in data["frames"][3]["channels"]                 # the last frame has none
    names = data["pictures"]["channels"]
    assert names and all((good / "compare" / n).is_file() for n in names.values())
    assert all(n in (good / "compare" / "report.md").read_text() for n in names.values())
    # The back-facing wall is in view, so the flip toward the camera is tested (normals_not_flipped below).
    seq = read_sequence(good)
    n, surface = ch.ChannelFiles.from_camera(good, 4, seq.camera).load_normals("normal", 0)
    rays = np.stack([*np.meshgrid((np.arange(96) - 47.5) / 76.8, (np.arange(72) - 35.5) / 76.8), np.ones((72, 96))],
                    axis=2)
    assert (np.einsum("hwk,hwk->hw", n, rays)[surface] < 0).all()              # every normal faces the camera
    n_world = n[surface] @ seq.T_world_cam[0][:3, :3].T
    assert (n_world[:, 0] > 0.999).sum() > 200        # the wall (winding -x) turned toward +x, the cameras


def test_flow_with_its_sign_flipped_is_named(good, tmp_path):
    seq = _copy(good, tmp_path)
    for path in (seq / "flow_forward").glob("*.flo"):
        flow = ch.read_flo(path)
        ch.write_flo(path, np.where(np.abs(flow) < 1e9, -flow, flow))
    as_if_camloop_wrote_it(seq)
    report = compare_sequence(seq, pictures=0, write=False)
    assert not report.agrees
    assert report.summary.failed_kinds == ("flow_forward",)
    assert _cause_names(report) == {"flow_sign_flipped"}
    assert [c.name for c in report.checks if not c.ok] == ["flow_forward.epe_median_px", "flow_forward.epe_p99_px",
                                                           "flow_forward.wrong"]


def test_forward_and_backward_flow_swapped_is_named(good, tmp_path):
    seq = _copy(good, tmp_path)
    for i in (1, 2):            # frames with both directions: forward holds the flow to i - 1
        shutil.copyfile(good / ch.frame_file("flow_backward", i), seq / ch.frame_file("flow_forward", i))
        shutil.copyfile(good / ch.frame_file("flow_forward", i), seq / ch.frame_file("flow_backward", i))
    as_if_camloop_wrote_it(seq)
    report = compare_sequence(seq, pictures=0, write=False)
    assert not report.agrees
    assert _cause_names(report) == {"flow_direction_swapped"}
    messages = " ".join(c.message for c in report.causes)
    assert "forward and backward swapped" in messages


def test_normals_in_the_world_frame_are_named(good, tmp_path):
    seq = _copy(good, tmp_path)
    _rewrite_normals(seq, lambda n, T: n @ T[:3, :3].T)
    report = compare_sequence(seq, pictures=0, write=False)
    assert not report.agrees
    assert _cause_names(report) == {"normals_world_frame"}


def test_normals_in_opengl_camera_axes_are_named(good, tmp_path):
    seq = _copy(good, tmp_path)
    _rewrite_normals(seq, lambda n, T: n * np.array([1.0, -1.0, -1.0]))
    report = compare_sequence(seq, pictures=0, write=False)
    assert not report.agrees
    assert _cause_names(report) == {"normals_opengl_axes"}


def test_normals_not_turned_toward_the_camera_are_named(good, tmp_path, monkeypatch):
    from pipeline.render import surface
    from pipeline.render.job import render_sequence

    stock = surface.camera_planes

    def winding_side(triangles, T_world_cam):       # the bug: every triangle "faces" the camera
        n_cam, offset_cam, facing = stock(triangles, T_world_cam)
        return n_cam, offset_cam, np.ones_like(facing)

    monkeypatch.setattr(surface, "camera_planes", winding_side)
    seq = render_sequence(read_sequence(good).scene_file, tmp_path / "seq", video=False, outputs=("normal",))
    monkeypatch.undo()
    report = compare_sequence(seq, pictures=0, write=False)
    assert not report.agrees
    assert _cause_names(report) == {"normals_not_flipped"}
    failed = [c.name for c in report.checks if not c.ok]
    assert failed and all(name.startswith("normal.") for name in failed)


def test_a_distorted_camera_render_agrees_on_every_channel(tmp_path):
    from pipeline.render.job import render_sequence

    scene = _scene(tmp_path, width=128, height=96)
    data = yaml.safe_load(scene.read_text())
    data["camera"]["distortion"] = [-0.22, 0.05, 0.001, -0.001, 0.0]
    scene.write_text(yaml.safe_dump(data))
    seq = render_sequence(scene, tmp_path / "seq", video=False)
    report = compare_sequence(seq, pictures=0, write=False)
    assert report.agrees, report.reasons
    s = report.summary.channels
    assert s["normal"].median_deg < 0.005 and s["normal_shading"].median_deg < 0.005
    assert s["flow_forward"].epe_median_px < 1e-4 and s["flow_backward"].mask_agreement_min > 0.999
