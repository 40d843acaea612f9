"""Lens distortion in images: the resampled render agrees with the camera model, with OpenCV, and with
its own inverse; coefficients that fold the image are refused."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scenes import as_if_camloop_wrote_it, write_small_room

from pipeline.errors import CamloopError
from pipeline.geometry.camera import Intrinsics, pixel_grid, project, unproject
from pipeline.render.lens import (
    LensResampler,
    check_distortion_folds,
    distort_image,
    distort_pixels,
    distortion_maps,
    remap_depth_planar,
    render_intrinsics,
    undistort_image,
    undistort_pixels,
)

# Calibrations published with real cameras (TUM RGB-D benchmark, Freiburg 1), and a strong barrel lens.
TUM_FR1_RGB = (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)
TUM_FR1_DEPTH = (-0.0410, 0.3286, 0.0087, 0.0051, -0.5643)
BARREL = (-0.25, 0.06, 0.001, -0.001, 0.0)
CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 500, 1e-15)


def opencv_rays(uv: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Undistorted normalized coordinates by OpenCV's undistortPoints, iterated to convergence."""
    out = cv2.undistortPoints(uv.reshape(-1, 1, 2).astype(np.float64), intr.K, np.array(intr.distortion),
                              R=np.eye(3), P=np.eye(3), criteria=CRITERIA)
    return out.reshape(-1, 2)


def run_cli(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYOPENGL_PLATFORM="osmesa")
    return subprocess.run([sys.executable, "-m", "pipeline", *args], capture_output=True, text=True, env=env)


# ----------------------------------------------------------------------------- maps and point maps

def test_inverse_rectification_map_matches_opencv_where_its_iteration_converges():
    intr = Intrinsics(640, 480, 525, 525, 319.5, 239.5, distortion=(-0.1, 0.01, 0.0005, -0.0003))
    render = render_intrinsics(intr)
    map_x, map_y = distortion_maps(intr, render)
    # OpenCV's argument order (measured): the distorted camera first, the render's K as "new" matrix.
    cv_x, cv_y = cv2.initInverseRectificationMap(intr.K, np.array(intr.distortion), np.eye(3), render.K,
                                                 (intr.width, intr.height), cv2.CV_32FC1)
    assert np.abs(map_x - cv_x).max() < 2e-3 and np.abs(map_y - cv_y).max() < 2e-3


@pytest.mark.slow
@pytest.mark.parametrize("coeffs", [BARREL, TUM_FR1_RGB, TUM_FR1_DEPTH], ids=["barrel", "tum_rgb", "tum_depth"])
def test_every_map_position_projects_back_onto_its_pixel_with_opencv(coeffs):
    intr = Intrinsics(640, 480, 525, 525, 319.5, 239.5, distortion=coeffs)
    render = render_intrinsics(intr)
    map_x, map_y = distortion_maps(intr, render)
    rays = np.stack([(map_x.ravel() - render.cx) / render.fx, (map_y.ravel() - render.cy) / render.fy,
                     np.ones(map_x.size)], axis=1)
    uv, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), intr.K, np.array(coeffs))
    assert np.abs(uv.reshape(-1, 2) - pixel_grid(640, 480)).max() < 1e-6
    # ... and every sample, with its bilinear neighbour, lies inside the render.
    assert map_x.min() >= 1 and map_x.max() <= render.width - 2
    assert map_y.min() >= 1 and map_y.max() <= render.height - 2


def test_without_distortion_the_render_is_the_camera_padded_by_whole_pixels():
    intr = Intrinsics(64, 48, 50, 52, 31.5, 23.5)
    render = render_intrinsics(intr, margin_px=2)
    assert (render.width, render.height, render.cx, render.cy) == (68, 52, 33.5, 25.5)
    map_x, map_y = distortion_maps(intr, render)
    image = np.arange(68 * 52, dtype=np.float64).reshape(52, 68)
    out = remap_depth_planar(image + 1.0, map_x, map_y)
    np.testing.assert_array_equal(out, (image + 1.0)[2:-2, 2:-2].astype(np.float32))


coefficient = st.floats(-0.3, 0.3, allow_nan=False)


@settings(max_examples=40, deadline=None)
@pytest.mark.slow
@given(k1=coefficient, k2=st.floats(-0.1, 0.1), p1=st.floats(-0.01, 0.01), p2=st.floats(-0.01, 0.01),
       k3=st.floats(-0.05, 0.05), seed=st.integers(0, 2**31))
def test_undistort_and_distort_pixels_are_inverse_to_1e6_px_in_the_image(k1, k2, p1, p2, k3, seed):
    intr = Intrinsics(320, 240, 260, 260, 159.5, 119.5, distortion=(k1, k2, p1, p2, k3))
    try:
        check_distortion_folds(intr)
    except CamloopError:
        assume(False)
    uv = np.random.default_rng(seed).uniform([-0.5, -0.5], [319.5, 239.5], size=(500, 2))
    pinhole = undistort_pixels(uv, intr)
    assert np.isfinite(pinhole).all()
    assert np.abs(distort_pixels(pinhole, intr) - uv).max() < 1e-6               # distort o undistort
    assert np.abs(undistort_pixels(distort_pixels(pinhole, intr), intr) - pinhole).max() < 1e-6


def test_undistort_helper_brings_a_distorted_image_back_to_the_pinhole_image():
    intr = Intrinsics(160, 120, 130, 130, 79.5, 59.5, distortion=BARREL)
    lens = LensResampler.for_camera(intr)
    # A smooth pinhole image of the render camera, distorted, then undistorted onto the camera's K.
    u, v = np.meshgrid(np.arange(lens.render.width), np.arange(lens.render.height))
    xn, yn = (u - lens.render.cx) / lens.render.fx, (v - lens.render.cy) / lens.render.fy
    pinhole_render = (100 + 60 * np.sin(3 * xn) * np.cos(2 * yn)).astype(np.float32)[:, :, None]
    distorted = lens.color(pinhole_render)
    back, new = undistort_image(distorted, intr)
    assert new.distortion is None and (new.fx, new.cx) == (intr.fx, intr.cx)
    u2, v2 = np.meshgrid(np.arange(160), np.arange(120))
    expected = 100 + 60 * np.sin(3 * (u2 - new.cx) / new.fx) * np.cos(2 * (v2 - new.cy) / new.fy)
    inner = back[:, :, 0] > 0                                   # inside the distorted image's footprint
    assert inner.mean() > 0.95
    assert np.abs(back[:, :, 0] - expected)[inner].max() < 0.5    # two bilinear resamplings of a smooth image


def smooth_image(w: int, h: int) -> np.ndarray:
    """A smooth (H, W, 3) float32 test image, values in [40, 220]."""
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    return np.stack([130 + 90 * np.sin(u / 23.0) * np.cos(v / 31.0), 130 + 90 * np.cos((u + v) / 41.0),
                     130 + 90 * np.sin(v / 17.0)], axis=2).astype(np.float32)


@pytest.mark.parametrize("coeffs", [(-0.1, 0.01, 0.0005, -0.0003), BARREL])
def test_distort_image_and_undistort_image_match_opencv_remaps(coeffs):
    intr = Intrinsics(320, 240, 262.5, 262.5, 159.5, 119.5, distortion=coeffs)
    image = smooth_image(320, 240)
    size, dist = (320, 240), np.array(coeffs)
    # forward distortion (undistort_image) is exact in both: the same image up to OpenCV's float32 maps
    cv_x, cv_y = cv2.initUndistortRectifyMap(intr.K, dist, np.eye(3), intr.K, size, cv2.CV_32FC1)
    expected = cv2.remap(image, cv_x, cv_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    back, new = undistort_image(image, intr)
    assert new == Intrinsics(320, 240, 262.5, 262.5, 159.5, 119.5)
    assert np.abs(back - expected).max() < 0.05
    # the inverse map: OpenCV's iteration converges for the mild lens, not for BARREL's corners
    cv_x, cv_y = cv2.initInverseRectificationMap(intr.K, dist, np.eye(3), intr.K, size, cv2.CV_32FC1)
    expected = cv2.remap(image, cv_x, cv_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    distorted = distort_image(image, intr)
    assert distorted.dtype == np.float32 and distorted.shape == image.shape
    both = (distorted > 0).all(axis=2) & (expected > 0).all(axis=2)
    assert both.mean() > 0.8                                  # barrel: the corners see outside
    if coeffs != BARREL:
        assert np.abs(distorted - expected)[both].max() < 0.05
    else:
        assert np.percentile(np.abs(distorted - expected)[both], 90) < 0.05


def test_distort_image_then_undistort_image_returns_a_smooth_image_and_is_the_identity_without_distortion():
    intr = Intrinsics(320, 240, 262.5, 262.5, 159.5, 119.5, distortion=BARREL)
    image = smooth_image(320, 240)
    distorted = distort_image(image, intr)
    back, _ = undistort_image(distorted, intr)
    seen = (back > 0).all(axis=2)
    seen[:2], seen[-2:], seen[:, :2], seen[:, -2:] = False, False, False, False
    assert seen.mean() > 0.8
    assert np.abs(back - image)[seen].max() < 1.0                 # two bilinear resamplings of a smooth image
    # barrel: the image corners see rays outside the pinhole image, which distort_image leaves 0
    assert (distort_image(image, intr)[0, 0] == 0).all()
    pinhole = Intrinsics(320, 240, 262.5, 262.5, 159.5, 119.5)
    np.testing.assert_array_equal(distort_image(image, pinhole), image)
    labels = np.arange(320 * 240, dtype=np.uint16).reshape(240, 320) % 7
    nearest = distort_image(labels, intr, interpolation="nearest")
    assert nearest.dtype == np.uint16 and set(np.unique(nearest)) <= set(range(7))
    with pytest.raises(ValueError, match=r"^image: must be 240x320"):
        distort_image(np.zeros((10, 10)), intr)


# ----------------------------------------------------------------------------- rendering

def grid_of_squares(z: float = 2.0, n: int = 9, m: int = 7, pitch: float = 0.17, side: float = 0.1) -> trimesh.Trimesh:
    """Squares facing the camera at depth z, each a fan of 4 triangles around a centre vertex."""
    verts, faces = [], []
    for x in (np.arange(n) - (n - 1) / 2) * pitch:
        for y in (np.arange(m) - (m - 1) / 2) * pitch:
            k, h = len(verts), side / 2
            verts += [[x, y, z], [x - h, y - h, z], [x + h, y - h, z], [x + h, y + h, z], [x - h, y + h, z]]
            faces += [[k, k + 1, k + 2], [k, k + 2, k + 3], [k, k + 3, k + 4], [k, k + 4, k + 1]]
    return trimesh.Trimesh(np.array(verts, dtype=np.float64), np.array(faces), process=False)


@pytest.mark.render
def test_distorted_render_agrees_with_project_and_opencv_on_mesh_vertices():
    from pipeline.render.renderer import Renderer

    z, half = 2.0, 0.05
    mesh = grid_of_squares(z=z, side=2 * half)
    intr = Intrinsics(320, 240, 260, 260, 159.5, 119.5, distortion=BARREL)
    lens = LensResampler.for_camera(intr)
    with Renderer([mesh], lens.render) as renderer:
        depth = lens.depth(renderer.render_depth(np.eye(4)))

    # camloop's projection of the vertices is OpenCV's.
    vertices = np.asarray(mesh.vertices)
    uv, _ = project(vertices, np.eye(4), intr)
    uv_cv, _ = cv2.projectPoints(vertices, np.zeros(3), np.zeros(3), intr.K, np.array(intr.distortion))
    assert np.abs(uv - uv_cv.reshape(-1, 2)).max() < 1e-9
    # Every square's centre vertex lands on its rendered square (distortion moves the outer ones ~10 px).
    centres = np.rint(uv[::5]).astype(int)
    in_image = (centres[:, 0] >= 0) & (centres[:, 0] < 320) & (centres[:, 1] >= 0) & (centres[:, 1] < 240)
    assert in_image.sum() >= 50
    assert (depth[centres[in_image, 1], centres[in_image, 0]] > 0).all()

    # Pixel by pixel: a pixel shows a square iff OpenCV's undistorted ray through it hits one, except
    # where the ray passes within the nearest-sample distance (0.5 render pixels per axis) of an edge.
    def predicted(coeffs):
        model = Intrinsics(320, 240, 260, 260, 159.5, 119.5, distortion=coeffs)
        xy = opencv_rays(pixel_grid(320, 240), model) if coeffs else unproject(pixel_grid(320, 240), 1.0, model)[:, :2]
        X, Y = xy[:, 0] * z, xy[:, 1] * z
        centres_xy = vertices[::5, :2]
        # Chebyshev distance (metres) to the nearest square's centre, minus the half side: < 0 inside.
        d = np.abs(np.stack([X, Y], 1)[:, None, :] - centres_xy[None]).max(axis=2).min(axis=1) - half
        return (d < 0).reshape(240, 320), np.abs(d).reshape(240, 320) * lens.render.fx / z

    shown = depth > 0
    inside, margin_px = predicted(intr.distortion)
    wrong = shown != inside
    assert (margin_px[wrong] <= 0.75).all()              # every mismatch: within a nearest sample of an edge
    inside_pinhole, margin_pinhole = predicted(None)
    wrong_pinhole = shown != inside_pinhole
    assert (margin_pinhole[wrong_pinhole] > 0.75).sum() > 1000    # the pinhole model cannot explain the image
    assert np.abs(depth[shown & inside] - z).max() < 1e-4


@pytest.mark.render
def test_planar_depth_resampling_is_exact_on_a_slanted_plane_where_nearest_is_not():
    from pipeline.render.renderer import Renderer

    # A floor seen obliquely: z changes fast from row to row.
    floor = trimesh.creation.box(extents=[20, 20, 0.02])
    floor.apply_translation([0, 0, -0.01])
    intr = Intrinsics(160, 120, 130, 130, 79.5, 59.5, distortion=BARREL)
    lens = LensResampler.for_camera(intr)
    from pipeline.geometry.camera import look_at

    T_world_cam = look_at([0, -2.0, 1.2], [0, 1.0, 0.0])
    with Renderer([floor], lens.render) as renderer:
        raw = renderer.render_depth(T_world_cam)
    planar, nearest = lens.depth(raw), lens.depth(raw, "nearest")
    # Exact depth of each pixel's ray on the plane z_world = 0 (analytic ray-plane intersection).
    rays_cam = unproject(pixel_grid(160, 120), 1.0, intr)
    R, C = T_world_cam[:3, :3], T_world_cam[:3, 3]
    d_world = rays_cam @ R.T
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -C[2] / d_world[:, 2]
    exact = np.where(s > 0, s, 0).reshape(120, 160)                # d_cam has unit z: s is the depth
    seen = (planar > 0) & (exact > 0) & (exact < 9.0)
    assert seen.mean() > 0.4
    err_planar = np.abs(planar - exact)[seen]
    err_nearest = np.abs(nearest - exact)[seen]
    assert np.percentile(err_planar, 99) < 2e-4                     # 24-bit depth buffer level
    assert np.median(err_nearest) > 20 * np.median(err_planar)


# ----------------------------------------------------------------------------- folds

TANGENTIAL_FOLD = (0.0, 0.78, 0.43, -0.14, 0.07)
"""Coefficients whose map folds inside the image although every border pixel has an inner-branch preimage."""


def radial_reach(k1: float, k2: float) -> float:
    """Oracle for radial-only coefficients: the largest distorted radius the monotonic inner branch of
    r_d(r) = r (1 + k1 r^2 + k2 r^4) reaches (dr_d/dr = 1 + 3 k1 r^2 + 5 k2 r^4 > 0), on r in [0, 4]."""
    r = np.linspace(0.0, 4.0, 400001)
    rd = r * (1 + k1 * r**2 + k2 * r**4)
    turn = np.flatnonzero(1 + 3 * k1 * r**2 + 5 * k2 * r**4 <= 0)
    return float(rd.max() if turn.size == 0 else rd[: turn[0]].max())


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(k1=st.floats(-1.2, 0.6), k2=st.floats(-0.8, 0.8), f=st.floats(150, 600))
def test_fold_check_agrees_with_the_radial_oracle(k1, k2, f):
    intr = Intrinsics(320, 240, f, f, 159.5, 119.5, distortion=(k1, k2, 0.0, 0.0))
    r_image = np.hypot(159.5, 119.5) / f          # the image corner: the largest distorted radius
    reach = radial_reach(k1, k2)
    assume(abs(reach - r_image) > 0.01 * r_image)  # clear of the boundary, where sampling decides
    folds = reach < r_image
    if folds:
        with pytest.raises(CamloopError, match="folds the image"):
            check_distortion_folds(intr)
    else:
        check_distortion_folds(intr)


def test_fold_check_accepts_real_calibrations_and_catches_a_fold_newton_steps_over():
    for coeffs in (TUM_FR1_RGB, TUM_FR1_DEPTH, BARREL, (-0.28, 0.07, 0.001, -0.0005, 0.0)):
        check_distortion_folds(Intrinsics(640, 480, 525, 525, 319.5, 239.5, distortion=coeffs))
    # r_d = r - r^3 + 0.4 r^5 turns back at r = 0.707 (r_d = 0.424); every border pixel lies beyond.
    # Newton finds preimages there on the outer branch (r > 1, where r_d increases again), which
    # undistortion used to return; since the fold fix (issue 13) it returns NaN, so the first test fires.
    intr = Intrinsics(640, 480, 300, 300, 319.5, 239.5, distortion=(-1.0, 0.4, 0.0, 0.0))
    border = np.stack([np.arange(640.0), np.zeros(640)], axis=1)
    assert np.isnan(unproject(border, 1.0, intr)[:, :2]).all()
    with pytest.raises(CamloopError, match="folds the image: pixel") as err:
        check_distortion_folds(intr)
    assert err.value.field == "distortion"
    # Strong tangential terms: every border pixel has a preimage on the inner branch (locally
    # invertible there), yet the Jacobian changes sign on the way to it: only the segment test sees it.
    intr = Intrinsics(640, 480, 300, 300, 319.5, 239.5, distortion=TANGENTIAL_FOLD)
    assert np.isfinite(unproject(border, 1.0, intr)).all()
    with pytest.raises(CamloopError, match="not monotonic") as err:
        check_distortion_folds(intr)
    assert err.value.field == "distortion"


@pytest.mark.parametrize("distortion, f, expected", [
    ("[-0.5, 0, 0, 0]", 50, "camera.distortion: folds the image: pixel"),
    ("[-1.0, 0.4, 0, 0]", 30, "camera.distortion: folds the image: pixel"),
    ("[0, 0.78, 0.43, -0.14, 0.07]", 30, "camera.distortion: folds the image: the distortion map is not monotonic"),
])
@pytest.mark.slow
def test_folding_coefficients_exit_2_with_one_line_and_write_nothing(tmp_path, distortion, f, expected):
    trimesh.creation.box().export(tmp_path / "box.ply")
    scene = tmp_path / "scene.yaml"
    scene.write_text("meshes: [{path: box.ply}]\n"
                     f"camera: {{width: 64, height: 48, fx: {f}, distortion: {distortion}}}\n"
                     "trajectory: {keyframes: [{position: [3, 0, 0], look_at: [0, 0, 0]}]}\n")
    result = run_cli("render", str(scene), "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0] and "scene.yaml" in lines[0]
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------- compare

SEQ_SCENE = """\
meshes:
  - path: room.ply
camera: {width: 320, height: 240, fx: 250, distortion: [-0.25, 0.06, 0.001, -0.001, 0.0]}
trajectory:
  frames: 2
  keyframes:
    - {position: [2.0, 0.0, 0.8], look_at: [0, 0, 0.3]}
    - {position: [0.0, 2.0, 1.0], look_at: [0, 0, 0.3]}
"""


def small_room(folder: Path) -> None:
    write_small_room(folder, coloured=False)


@pytest.mark.render
def test_compare_passes_on_a_distorted_sequence_and_fails_when_its_coefficients_are_dropped(tmp_path):
    from pipeline.compare import Tolerances, compare_sequence
    from pipeline.render.job import render_sequence

    small_room(tmp_path)
    (tmp_path / "scene.yaml").write_text(SEQ_SCENE)
    seq = render_sequence(tmp_path / "scene.yaml", tmp_path / "seq", video=False)
    camera = json.loads((seq / "camera.json").read_text())
    transforms = json.loads((seq / "transforms.json").read_text())
    assert camera["model"] == "OPENCV" and camera["distortion"] == [-0.25, 0.06, 0.001, -0.001, 0.0]
    assert transforms["camera_model"] == "OPENCV"
    assert [transforms[k] for k in ("k1", "k2", "p1", "p2", "k3")] == [-0.25, 0.06, 0.001, -0.001, 0.0]
    # Nearest-sample depth at edges: compare's allowance for remapped images (half a source pixel).
    tol = Tolerances(position_px=0.5)
    report = compare_sequence(seq, tolerances=tol, pictures=0, points=4000, write=False)
    assert report.agrees, report.reasons

    pinhole = tmp_path / "as_pinhole"
    shutil.copytree(seq, pinhole)
    camera.update(distortion=[], model="PINHOLE")
    (pinhole / "camera.json").write_text(json.dumps(camera))
    as_if_camloop_wrote_it(pinhole)
    assert not compare_sequence(pinhole, tolerances=tol, pictures=0, points=4000, write=False).agrees
