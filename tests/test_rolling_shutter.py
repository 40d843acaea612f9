"""Rolling shutter (issue 12 item 5): rows in bands at their instants, the row poses, and compare's row-by-row proof.

Real renders (pyrender on OSMesa, the render job); compare casts every row from its own pose. Mistakes
are injected into the renderer's band instants: the shutter not applied, the rows read out bottom to
top, each band at its first row's instant.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scenes import tree_digest, write_room_scene

from pipeline.errors import CamloopError
from pipeline.formats.tum import read_groundtruth
from pipeline.render import capture
from pipeline.scene import load_scene

CAMERA = {"width": 64, "height": 48, "fx": 52.0, "fy": 52.0, "cx": 31.5, "cy": 23.5}
SCENE = {
    "meshes": [{"path": "room.ply"}],
    "camera": {**CAMERA, "rolling_shutter": {"readout": 0.03}},
    "trajectory": {"frames": 3, "fps": 10, "keyframes": [
        {"position": [2.2, -0.6, 0.9], "look_at": [-0.5, 0, 0.4]},
        {"position": [1.6, 0.9, 1.1], "look_at": [-0.5, 0.2, 0.4]}]},
}


def make_scene(folder: Path, **changes) -> Path:
    return write_room_scene(folder, {**SCENE, **changes})



def test_bands_and_row_instants_follow_the_convention():
    assert capture.band_rows(10, 4) == ((0, 4), (4, 8), (8, 10))
    assert np.allclose(capture.row_times(1.0, 5, 0.04), [1.0, 1.01, 1.02, 1.03, 1.04])
    from pipeline.scene.schema_capture import RollingShutterSpec

    mids = capture._band_times(0.0, 10, RollingShutterSpec(0.09, 4))
    assert np.allclose(mids, np.array([1.5, 5.5, 8.5]) * 0.01)


@pytest.mark.parametrize("changes, needle", [
    ({"outputs": ["flow"]}, "rolling shutter with optical flow is not supported"),
    ({"camera": {**CAMERA, "rolling_shutter": {"readout": 0.03}, "exposure": 0.01}}, "with motion blur"),
    ({"stereo": {"baseline": 0.1}}, "with a stereo pair is not supported"),
])
def test_combinations_without_a_proof_are_refused_before_anything_is_written(tmp_path, changes, needle):
    from pipeline.render.job import plan_render

    with pytest.raises(CamloopError) as err:
        plan_render(make_scene(tmp_path, **changes), tmp_path / "seq")
    assert needle in str(err.value) and "camera.rolling_shutter" in str(err.value)
    assert not (tmp_path / "seq").exists()


def test_rolling_shutter_key_defaults_to_four_rows_per_band(tmp_path):
    rs = load_scene(make_scene(tmp_path)).capture.rolling_shutter
    assert rs.readout == 0.03 and rs.rows_per_band == 4
    assert not load_scene(make_scene(tmp_path, camera={**CAMERA, "rolling_shutter": {"readout": 0}})).capture.rolling


@pytest.fixture(scope="module")
def rolling(tmp_path_factory) -> Path:
    from pipeline.render.job import render_sequence

    folder = tmp_path_factory.mktemp("rolling")
    return render_sequence(make_scene(folder, outputs=["normal"]), folder / "seq", video=False)


@pytest.mark.render
def test_render_writes_row_poses_and_bands_of_rows_at_their_instants(rolling, tmp_path):
    from pipeline.formats.sequence import read_sequence
    from pipeline.render.job import render_sequence

    block = json.loads((rolling / "camera.json").read_text())["rolling_shutter"]
    assert block["readout_s"] == 0.03 and block["rows_per_band"] == 4
    assert block["band_bound_s"] == pytest.approx(1.5 * 0.03 / 47)
    seq = read_sequence(rolling)
    manifest = json.loads((rolling / "manifest.json").read_text())
    for i in range(3):
        t, T = read_groundtruth(rolling / capture.row_poses_file(i))
        assert len(t) == 48 and f"row_poses/{i:06d}.txt" in manifest["files"]
        assert t[0] == pytest.approx(seq.timestamps[i], abs=1e-6) and t[-1] == pytest.approx(t[0] + 0.03, abs=1e-6)
        assert np.allclose(T[0], seq.T_world_cam[i], atol=2e-9)        # row 0 at the frame time
        assert not np.allclose(T[-1], T[0], atol=1e-3)
    from pipeline.formats.sequence import checksum_files

    # Every file the capture adds is listed for the job's ownership record, and nothing else is there.
    listed = capture.capture_files(3, ("normal",), load_scene(rolling.parent / "scene.yaml").capture)
    assert listed == {f"row_poses/{i:06d}.txt" for i in range(3)} <= set(checksum_files(rolling))
    # A global shutter gives other images.
    sharp = read_sequence(render_sequence(make_scene(tmp_path, camera=CAMERA, outputs=["normal"]), tmp_path / "g",
                                          video=False))
    assert not np.array_equal(seq.load_depth(1), sharp.load_depth(1))


@pytest.mark.render
def test_compare_proves_the_rows_and_states_the_band_bound(rolling, tmp_path):
    import shutil

    from pipeline.compare import compare_sequence

    seq = tmp_path / "seq"
    shutil.copytree(rolling, seq)
    report = compare_sequence(seq, pictures=0)
    mine = [c for c in report.checks if c.depth_kind == "rolling"]
    assert {c.name for c in mine} >= {"rolling.depth_median_mm", "rolling.depth_p99_mm", "rolling.iou",
                                      "rolling.row_poses_mm", "rolling.row_times_s", "rolling.normal_p99_deg"}
    assert report.agrees, report.reasons
    assert report.summary.frames_ok == 3 and all(f.ok for f in report.frames)   # by the row-wise checks
    data = json.loads((seq / "compare" / "report.json").read_text())["rolling_shutter"]
    assert data["band_bound_s"] == pytest.approx(1.5 * 0.03 / 47) and data["band_motion_mm_max"] > 0
    # Against each row's own pose the banded depth is off by what the band bound allows, not more.
    assert 0 < data["own_pose_p99_mm_max"]


@pytest.mark.render
@pytest.mark.parametrize("mistake, cause", [
    (lambda stock: lambda t, h, rs: np.full(len(capture.band_rows(h, rs.rows_per_band)), float(t)),
     "rolling_shutter_not_applied"),
    (lambda stock: lambda t, h, rs: (2 * float(t) + rs.readout) - stock(t, h, rs), "rolling_shutter_reversed"),
    (lambda stock: lambda t, h, rs: float(t) + rs.readout * np.array(
        [first for first, _ in capture.band_rows(h, rs.rows_per_band)]) / (h - 1), "rolling_shutter_band_first_row"),
])
def test_compare_names_each_classic_rolling_shutter_mistake(tmp_path, monkeypatch, mistake, cause):
    from pipeline.compare import compare_sequence
    from pipeline.render.job import render_sequence

    monkeypatch.setattr(capture, "_band_times", mistake(capture._band_times))
    seq = render_sequence(make_scene(tmp_path), tmp_path / "seq", video=False)
    monkeypatch.undo()
    report = compare_sequence(seq, pictures=0, write=False)
    assert not report.agrees and "rolling" in report.rolling.failed
    assert [c.name for c in report.causes] == [cause]


@pytest.mark.render
def test_one_row_per_band_is_exact_and_two_workers_give_the_same_bytes(tmp_path):
    from pipeline.compare import compare_sequence
    from pipeline.render.job import render_sequence

    scene = make_scene(tmp_path, camera={**CAMERA, "rolling_shutter": {"readout": 0.03, "rows_per_band": 1}})
    one = render_sequence(scene, tmp_path / "one", video=False)
    report = compare_sequence(one, pictures=0, write=False)
    assert report.agrees and report.rolling.band_bound_s == 0
    # Each row rendered at its own pose: against that pose, only the depth PNG's error is left.
    assert all(f.excess_p99_mm == 0 and f.own_p99_mm < 1.0 for f in report.rolling.figures)
    two = render_sequence(scene, tmp_path / "two", video=False, workers=2)
    assert tree_digest(two) == tree_digest(one)
