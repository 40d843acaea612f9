"""Depth noise models: the statistics each model promises, measured on rendered and synthetic depth;
seeding; presets; bad parameters refused with the key named."""
from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import trimesh
from scipy import stats

from pipeline.errors import CamloopError
from pipeline.geometry.camera import Intrinsics, look_at, pixel_grid, unproject
from pipeline.render.noise import (
    apply_noise,
    axial_sigma,
    disparity_levels,
    noise_rng,
    viewing_angles,
)
from pipeline.scene import (
    AxialNoise,
    DarkDropout,
    GrazingDropout,
    LateralNoise,
    NoiseSpec,
    QuantizationNoise,
    RangeDropout,
    load_scene,
    validate_noise,
)
from pipeline.scene.presets import NOISE_PRESETS

INTR = Intrinsics(160, 120, 130, 130, 79.5, 59.5)


def render(meshes, T_world_cam, intr=INTR):
    from pipeline.render.renderer import Renderer

    with Renderer(meshes, intr) as renderer:
        return renderer.render_depth(T_world_cam).astype(np.float64)


def wall(distance: float) -> tuple[list[trimesh.Trimesh], np.ndarray]:
    """A large plane facing the camera at ``distance`` along its axis (camera at the origin, +x)."""
    plane = trimesh.creation.box(extents=[0.01, 40, 40])
    plane.apply_translation([distance + 0.005, 0, 0])
    return [plane], look_at([0, 0, 0], [1, 0, 0])


def analytic_angle(intr: Intrinsics, normal_cam: np.ndarray) -> np.ndarray:
    """Angle between each pixel's ray and a plane's normal (camera frame), from the ray geometry."""
    rays = unproject(pixel_grid(intr.width, intr.height), 1.0, intr)
    cos = np.abs(rays @ normal_cam) / np.linalg.norm(rays, axis=1)
    return np.arccos(np.clip(cos, 0, 1)).reshape(intr.height, intr.width)


# ----------------------------------------------------------------------------- axial

@pytest.mark.parametrize("preset", ["kinect_v1", "realsense_d435"])
@pytest.mark.render
def test_axial_sigma_of_rendered_planes_matches_the_model_at_several_depths(preset):
    p = NOISE_PRESETS[preset]["axial"]
    theta = analytic_angle(INTR, np.array([0.0, 0.0, -1.0]))     # the wall's normal faces the camera
    for k, z in enumerate((0.8, 1.6, 2.4, 3.2)):
        clean = render(*wall(z))
        assert np.abs(clean - z).max() < 1e-4                      # the plane is where we put it
        noisy = apply_noise(clean, NoiseSpec(axial=AxialNoise(**p)), INTR, seed=11, frame=k).astype(np.float64)
        residual = noisy - clean
        sigma = axial_sigma(clean, p["a"], p["b"], p["z0"], p["c"], theta)
        # Nguyen et al.'s / Intel's formula, evaluated independently here:
        expected = p["a"] + p["b"] * (z - p["z0"]) ** 2 + p["c"] / np.sqrt(z) * theta**2 / (np.pi / 2 - theta) ** 2
        np.testing.assert_allclose(sigma, expected, rtol=1e-4)
        assert abs(residual.std() / np.sqrt(np.mean(expected**2)) - 1) < 0.02   # 19200 samples: SE 0.5 %
        standardised = residual / expected
        assert abs(standardised.std() - 1) < 0.02
        assert abs(standardised.mean()) < 4 / np.sqrt(standardised.size)         # unbiased
        assert stats.kstest(standardised.ravel(), "norm").pvalue > 1e-3          # Gaussian


# ----------------------------------------------------------------------------- quantization

@pytest.mark.render
def test_quantised_depth_takes_only_the_models_levels_and_its_steps_grow_with_z_squared():
    floor = trimesh.creation.box(extents=[40, 40, 0.02])
    floor.apply_translation([0, 0, -0.01])
    clean = render([floor], look_at([0, 0, 1.0], [4.0, 0, 0.0]))
    assert clean[clean > 0].min() < 1.6 and clean.max() > 3.5       # a slanted floor: many depths
    f, b, s = INTR.fx, 0.075, 0.125
    q = apply_noise(clean, NoiseSpec(quantization=QuantizationNoise(baseline=b, subpixel=s, focal=None)), INTR,
                    seed=0, frame=0).astype(np.float64)
    levels = disparity_levels(f, b, s, 0.5, 20.0)
    values = np.unique(q[q > 0])
    assert values.size > 20
    idx = np.clip(np.searchsorted(levels, values), 1, levels.size - 1)
    nearest = np.where(np.abs(levels[idx] - values) < np.abs(levels[idx - 1] - values), levels[idx], levels[idx - 1])
    assert np.abs(nearest - values).max() <= 1e-6 * values.max()    # float32 of a level
    # Each pixel's level is the one nearest in disparity d = f b / z (within half a step).
    valid = clean > 0
    assert np.abs(f * b / q[valid] - f * b / clean[valid]).max() <= s / 2 + 1e-3
    # Step between consecutive levels ~ z^2 s / (f b): grows with the square of the depth.
    steps = np.diff(levels)
    mid = (levels[1:] + levels[:-1]) / 2
    np.testing.assert_allclose(steps, mid**2 * s / (f * b), rtol=0.02)
    kinect_step_5m = 5.0**2 * 0.125 / (580 * 0.075)                  # Khoshelham & Elberink: ~7 cm at 5 m
    assert 0.06 < kinect_step_5m < 0.08


# ----------------------------------------------------------------------------- seeding

def kinect_spec() -> NoiseSpec:
    return validate_noise({"preset": "kinect_v1", "range": False})


@pytest.mark.render
def test_same_seed_and_frame_give_the_same_noise_and_any_change_gives_other_noise():
    clean = render(*wall(1.5))
    box = trimesh.creation.box(extents=[0.3, 0.3, 0.3])
    box.apply_translation([1.0, 0.0, 0.0])
    clean = np.where((render([box], wall(1.5)[1]) > 0), render([box], wall(1.5)[1]), clean)
    spec = kinect_spec()
    a = apply_noise(clean, spec, INTR, seed=3, frame=5)
    np.testing.assert_array_equal(a, apply_noise(clean, spec, INTR, seed=3, frame=5))
    assert not np.array_equal(a, apply_noise(clean, spec, INTR, seed=4, frame=5))
    assert not np.array_equal(a, apply_noise(clean, spec, INTR, seed=3, frame=6))
    # Each model has its own stream: turning lateral off leaves the axial noise of the same frame.
    axial_only = apply_noise(clean, NoiseSpec(axial=spec.axial), INTR, seed=3, frame=5)
    no_lateral = apply_noise(clean, dataclasses.replace(spec, lateral=None, quantization=None), INTR, seed=3, frame=5)
    np.testing.assert_array_equal(axial_only[no_lateral > 0], no_lateral[no_lateral > 0])
    # The streams are numpy's default_rng([seed, frame, k]).
    np.testing.assert_array_equal(noise_rng(3, 5, "axial").standard_normal(4),
                                  np.random.default_rng([3, 5, 2]).standard_normal(4))


# ----------------------------------------------------------------------------- lateral

@pytest.mark.slow
def test_lateral_noise_moves_a_depth_edge_by_the_models_sigma():
    # A vertical step edge between columns 99 (1 m) and 100 (2 m), narrow field of view (theta ~ 0).
    intr = Intrinsics(200, 2000, 20000, 20000, 99.5, 999.5)
    clean = np.where(np.arange(200)[None, :] < 100, 1.0, 2.0) * np.ones((2000, 1))
    sigma_px = 0.8
    noisy = apply_noise(clean, NoiseSpec(lateral=LateralNoise(a_px=sigma_px, b_px=0.035, edge_ratio=0.05)), intr,
                        seed=1, frame=0)
    # A pixel at distance d (pixels) from the edge line switches side iff its jitter exceeds d:
    # P = 1 - Phi(d / sigma) (the edge at u = 99.5; rounding to the nearest pixel).
    for d in (0.5, 1.5, 2.5):
        fg_col, bg_col = int(99.5 - d), int(99.5 + d)
        flips = np.concatenate([noisy[:, fg_col] == 2.0, noisy[:, bg_col] == 1.0])
        p = stats.norm.sf(d / sigma_px)
        assert abs(flips.mean() - p) <= 4 * math.sqrt(p * (1 - p) / flips.size) + 1e-4
    far = np.r_[0:95, 105:200]
    np.testing.assert_array_equal(noisy[:, far], clean[:, far])        # only the band around the edge moves
    assert set(np.unique(noisy)) <= {1.0, 2.0}                         # no value that was not there


# ----------------------------------------------------------------------------- dropouts

@pytest.mark.render
def test_grazing_dropout_removes_exactly_the_pixels_seen_beyond_the_angle():
    floor = trimesh.creation.box(extents=[40, 40, 0.02])
    floor.apply_translation([0, 0, -0.01])
    T = look_at([0, 0, 1.0], [3.0, 0, 0.0])
    clean = render([floor], T)
    normal_cam = T[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    theta = np.degrees(analytic_angle(INTR, normal_cam))
    assert theta[clean > 0].min() < 60 < theta[clean > 0].max()
    out = apply_noise(clean, NoiseSpec(grazing=GrazingDropout(70.0)), INTR, seed=0, frame=0)
    seen = clean > 0
    clear = seen & (np.abs(theta - 70.0) > 0.5)
    assert np.mean((out[clear] == 0) == (theta[clear] > 70.0)) > 0.995
    # The estimated angles behind it follow the analytic ones.
    est = np.degrees(viewing_angles(clean, INTR))
    assert np.nanpercentile(np.abs(est - theta)[seen], 99) < 0.5


def test_range_and_dark_dropouts():
    z = np.linspace(0.1, 6.0, 160 * 120).reshape(120, 160)
    out = apply_noise(z, NoiseSpec(range=RangeDropout(min=0.8, max=4.0)), INTR, seed=0, frame=0)
    np.testing.assert_array_equal(out == 0, (z < 0.8) | (z > 4.0))
    color = np.full((120, 160, 3), 220, np.uint8)
    color[:, :40] = (8, 10, 6)                                  # a dark stripe (any luma definition)
    dark = NoiseSpec(dark=DarkDropout(threshold=0.2))
    out = apply_noise(np.full((120, 160), 2.0), dark, INTR, seed=0, frame=0, color=color)
    assert (out[:, :40] == 0).all() and (out[:, 40:] == 2.0).all()
    with pytest.raises(ValueError, match="color"):
        apply_noise(np.full((120, 160), 2.0), dark, INTR, seed=0, frame=0)
    with pytest.raises(ValueError, match="spec: must be a NoiseSpec"):
        apply_noise(np.full((120, 160), 2.0), {"dark": {"threshold": 0.2}}, INTR, seed=0, frame=0, color=color)


@pytest.mark.render
def test_the_kinect_preset_on_a_rendered_room_drops_and_perturbs_like_its_parts():
    floor = trimesh.creation.box(extents=[40, 40, 0.02])
    floor.apply_translation([0, 0, -0.01])
    clean = render([floor], look_at([0, 0, 1.0], [4.0, 0, 0.0]))
    out = apply_noise(clean, validate_noise({"preset": "kinect_v1"}), INTR, seed=2, frame=0)
    seen = clean > 0
    assert (out[seen & (clean > 4.2)] == 0).all()                # beyond 4 m (the preset's range), + noise
    kept = (out > 0) & seen
    assert kept.mean() > 0.3
    rel = np.abs(out[kept] - clean[kept]) / clean[kept]
    assert np.median(rel) > 1e-4 and np.percentile(rel, 99) < 0.1


# ----------------------------------------------------------------------------- scene file

def test_presets_expand_and_keys_override_or_switch_models_off():
    spec = validate_noise({"preset": "kinect_v1", "axial": {"b": 0.003}, "lateral": False, "seed": 4})
    assert dataclasses.asdict(spec.axial) == {**NOISE_PRESETS["kinect_v1"]["axial"], "b": 0.003}
    assert spec.lateral is None and spec.seed == 4 and spec.dark is None
    assert spec.quantization.focal is None                       # the depth sensor's fx
    assert list(spec.models()) == ["axial", "quantization", "grazing", "range"] and spec.enabled
    own = validate_noise({"axial": {"a": 0.001, "b": 0.002}})
    assert own.axial == AxialNoise(a=0.001, b=0.002, z0=0.0, c=0.0) and own.range is None
    assert not validate_noise({"preset": "kinect_v1", **{m: False for m in NOISE_PRESETS["kinect_v1"]}}).enabled


@pytest.mark.parametrize("section, message", [
    ({"axial": {"a": 0.001, "b": -0.002}}, "noise.axial.b: must be >= 0, got -0.002"),
    ({"preset": "kinect_v1", "lateral": {"a_px": -1}}, "noise.lateral.a_px: must be >= 0, got -1"),
    ({"quantization": {"baseline": 0, "subpixel": 0.125}}, "noise.quantization.baseline: must be > 0, got 0"),
    ({"range": {"min": -0.5}}, "noise.range.min: must be >= 0, got -0.5"),
    ({"range": {"min": 2, "max": 1}}, "noise.range.max: must be > min 2, got 1"),
    ({"dark": {"threshold": 1.5}}, "noise.dark.threshold: must be <= 1, got 1.5"),
    ({"grazing": {"max_angle_deg": 0}}, "noise.grazing.max_angle_deg: must be > 0, got 0"),
    ({"seed": -1}, "noise.seed: must be >= 0, got -1"),
    ({"axal": {"a": 0.001, "b": 0.001}}, "noise.axal: unknown key (did you mean 'axial'?)"),
    ({"preset": "kinect_v2"}, "noise.preset: must be one of kinect_v1, realsense_d435, got 'kinect_v2'"),
])
def test_bad_noise_sections_name_the_key(section, message):
    with pytest.raises(CamloopError) as err:
        validate_noise(section)
    assert str(err.value) == message


@pytest.mark.slow
def test_a_negative_noise_parameter_exits_2_with_one_line_and_writes_nothing(tmp_path):
    trimesh.creation.box().export(tmp_path / "box.ply")
    scene = tmp_path / "scene.yaml"
    scene.write_text("meshes: [{path: box.ply}]\ncamera: {width: 64, height: 48, fx: 50}\n"
                     "trajectory: {keyframes: [{position: [3, 0, 0], look_at: [0, 0, 0]}]}\n"
                     "noise: {preset: kinect_v1, axial: {b: -0.0019}}\n")
    env = dict(os.environ, PYOPENGL_PLATFORM="osmesa")
    result = subprocess.run([sys.executable, "-m", "pipeline", "render", str(scene), "--out", str(tmp_path / "out")],
                            capture_output=True, text=True, env=env)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [f"camloop: {scene}: noise.axial.b: must be >= 0, got -0.0019"]
    assert not (tmp_path / "out").exists()
    with pytest.raises(CamloopError, match="noise.axial.b"):
        load_scene(scene)
