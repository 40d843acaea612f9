"""camloop compare on RGB-D-sensor sequences: depth_gt strict, aligned depth with explained holes, raw strict.

The sequence is rendered by the render job (a depth camera 2.5 cm beside the colour camera, no
noise); the sabotaged variant replaces depth/ by depth_gt shifted one pixel, as a buggy alignment
would, and must fail naming the aligned depth.
"""
from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scenes import as_if_camloop_wrote_it
from test_rgbd import BASE_YAML, small_room

from pipeline.compare import compare_sequence
from pipeline.errors import CamloopError
from pipeline.formats.io import encode_depth_png, write_png
from pipeline.formats.sequence import read_sequence
from pipeline.geometry.rig import DepthRig

pytestmark = pytest.mark.render  # every test here renders (pyrender + OSMesa)

SENSOR = BASE_YAML.replace("width: 96, height: 72, fx: 76.8", "width: 128, height: 96, fx: 102.4") + """\
depth_sensor:
  width: 128
  height: 96
  fx: 100
  T_color_depth: {translation: [-0.025, 0.0, 0.0]}
"""


@pytest.fixture(scope="module")
def sensor_seq(tmp_path_factory) -> Path:
    from pipeline.render.job import render_sequence

    root = tmp_path_factory.mktemp("sensor")
    small_room(root)
    (root / "scene.yaml").write_text(SENSOR)
    return render_sequence(root / "scene.yaml", root / "seq", video=False)


def test_noiseless_sensor_sequence_agrees_on_gt_aligned_and_raw_with_disocclusions_explained(sensor_seq):
    report = compare_sequence(sensor_seq, pictures=0, write=False)
    assert report.agrees, report.reasons
    kinds = {c.depth_kind for c in report.checks}
    assert kinds == {"gt", "aligned", "raw"}
    aligned = report.summary.kinds["aligned"]
    # The rig has a baseline: the aligned depth has holes, and every one is explained.
    assert aligned.holes > 0 and aligned.holes_disoccluded > 0 and aligned.holes_unexplained == 0
    assert report.settings.strict_depth == "depth_gt/"
    assert report.settings.planes.from_ == "manifest.json renderer"


def test_sequence_reader_gives_the_depth_rig_of_camera_json(sensor_seq):
    seq = read_sequence(sensor_seq)
    rig = seq.depth_rig
    assert isinstance(rig, DepthRig) and rig.color == seq.intrinsics
    assert (rig.depth.width, rig.depth.height, rig.depth.fx) == (128, 96, 100.0)
    assert np.allclose(rig.T_color_depth, [[1, 0, 0, -0.025], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    assert seq.load_depth_raw(0).shape == (96, 128)


def test_camera_json_with_a_non_rigid_T_color_depth_is_refused_naming_the_key(sensor_seq, tmp_path):
    bad = tmp_path / "bad"
    shutil.copytree(sensor_seq, bad)
    camera = json.loads((bad / "camera.json").read_text())
    camera["depth_sensor"]["T_color_depth"][0][0] = 2.0                  # a scale, not a rotation
    (bad / "camera.json").write_text(json.dumps(camera))
    with pytest.raises(CamloopError) as info:
        read_sequence(bad)
    assert info.value.file == str(bad.resolve() / "camera.json")
    assert info.value.field == "depth_sensor.T_color_depth" and "rigid" in info.value.message


def test_aligned_depth_replaced_by_shifted_ground_truth_fails_naming_the_aligned_depth(sensor_seq, tmp_path):
    bad = tmp_path / "bad"
    shutil.copytree(sensor_seq, bad)
    seq = read_sequence(bad)
    for i in range(len(seq)):
        gt = seq.load_depth_gt(i)
        shifted = np.zeros_like(gt)
        shifted[:, 1:] = gt[:, :-1]
        write_png(seq.depth_paths[i], encode_depth_png(shifted, seq.depth_scale))
    as_if_camloop_wrote_it(bad)
    report = compare_sequence(bad, pictures=0, write=False)
    assert not report.agrees
    assert report.summary.failed_kinds == ("aligned",)
    assert all(r.startswith("aligned depth (depth/)") for r in report.reasons), report.reasons


def test_report_json_carries_the_figures_of_each_depth_kind(sensor_seq, tmp_path):
    report = compare_sequence(sensor_seq, pictures=0, out_dir=tmp_path / "out")
    data = json.loads((tmp_path / "out" / "report.json").read_text())
    assert set(data["summary"]["kinds"]) == {"gt", "aligned", "raw"}
    assert "aligned" in data["frames"][0] and "raw" in data["frames"][0]
    assert "Depth kinds" in (tmp_path / "out" / "report.md").read_text()
    assert report.agrees


def test_distorted_kinect_like_render_agrees_with_default_options(tmp_path):
    """A sensor render with a distorted colour camera (Kinect v1 coefficients) and a depth camera beside
    it passes `camloop compare` as it comes: the resampling allowance follows from the manifest."""
    from pipeline.render.job import render_sequence

    small_room(tmp_path)
    # 320x240: at thumbnail sizes silhouette pixels are too large a share for the default thresholds.
    scene = (SENSOR.replace("width: 128, height: 96, fx: 102.4",
                            "width: 320, height: 240, fx: 256, distortion: [0.2624, -0.9531, -0.0054, 0.0026, 1.1633]")
             .replace("width: 128\n  height: 96\n  fx: 100", "width: 320\n  height: 240\n  fx: 250"))
    assert "distortion" in scene and "fx: 250" in scene
    (tmp_path / "scene.yaml").write_text(scene)
    seq = render_sequence(tmp_path / "scene.yaml", tmp_path / "seq", video=False)
    report = compare_sequence(seq, pictures=0, write=False)
    assert report.agrees, report.reasons
    assert {c.depth_kind for c in report.checks} >= {"gt", "aligned"}


@pytest.fixture(scope="module")
def noisy_sensor_seq(tmp_path_factory) -> Path:
    """The Kinect v1 noise preset (lateral, axial, quantization, grazing, range) on a 320x240 rig."""
    from pipeline.render.job import render_sequence

    root = tmp_path_factory.mktemp("noisy")
    small_room(root)
    scene = (SENSOR.replace("width: 128, height: 96, fx: 102.4", "width: 320, height: 240, fx: 256")
             .replace("width: 128\n  height: 96\n  fx: 100", "width: 320\n  height: 240\n  fx: 250"))
    (root / "scene.yaml").write_text(scene + "noise: {preset: kinect_v1}\n")
    return render_sequence(root / "scene.yaml", root / "seq", video=False)


def _aligned_checks(report) -> list[dict]:
    return [c for c in report.checks if c.depth_kind == "aligned"]


def test_noisy_aligned_depth_holes_are_explained_by_plain_splat_cracks(noisy_sensor_seq):
    """Noise leaves most depth pixels without a single-face normal, so the alignment splats them to the
    nearest colour pixel; the cracks that leaves (colour fx 256 > depth fx 250) must count as explained."""
    report = compare_sequence(noisy_sensor_seq, pictures=0, write=False)
    aligned = _aligned_checks(report)
    assert aligned and all(c.ok for c in aligned), [c.message for c in aligned if not c.ok]
    kinds = report.summary.kinds["aligned"]
    assert kinds.holes_splat > 0
    assert kinds.unexplained_fraction_max <= 0.02


def test_noisy_sensor_sequence_agrees_as_a_whole_with_the_lateral_band_the_noise_used(noisy_sensor_seq):
    """gt strict, aligned and raw statistics: the raw image's lateral jitter band is the noise model's own
    (ceil(3 max sigma_L) over its edge pixels, which a grazing floor widens), not a fixed guess."""
    report = compare_sequence(noisy_sensor_seq, pictures=0, write=False)
    assert report.agrees, report.reasons
    assert {c.depth_kind for c in report.checks} == {"gt", "aligned", "raw"}


def test_noisy_aligned_depth_fails_when_camera_json_drops_the_noise_block(noisy_sensor_seq, tmp_path):
    bad = tmp_path / "bad"
    shutil.copytree(noisy_sensor_seq, bad)
    camera = json.loads((bad / "camera.json").read_text())
    del camera["noise"]
    (bad / "camera.json").write_text(json.dumps(camera))
    as_if_camloop_wrote_it(bad)
    report = compare_sequence(bad, pictures=0, write=False)
    assert not report.agrees
    assert any(not c.ok for c in _aligned_checks(report))
