"""pipeline.formats: atomic files, PNG / depth PNG, TUM text files, nerfstudio, sequence folder, video.

Oracles: scipy Rotation (quaternions, poses), numpy.loadtxt (an independent parser of the TUM
lines), OpenCV and imageio/Pillow (independent PNG decoders), hashlib, TUM's associate.py
(transcribed below), imageio-ffmpeg (decodes the mp4).
"""
from __future__ import annotations

import hashlib
import json
import re
import shutil
import threading
from pathlib import Path

import cv2
import imageio.v3 as iio
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from pipeline.errors import CamloopError
from pipeline.formats import io as fio
from pipeline.formats import nerfstudio, sequence, tum, video
from pipeline.geometry.camera import Intrinsics

GL_FLIP = np.diag([1.0, -1.0, -1.0, 1.0])
# A TUM line as CONVENTIONS.md fixes it: t with 6 decimals, 7 pose values with 9, single spaces.
TUM_LINE = re.compile(r"^-?\d+\.\d{6}( -?\d+\.\d{9}){7}$")
# Rounding each quaternion component to 9 decimals moves it by <= 5e-10; R is quadratic in q
# (|dR_ij| <= 2 sum_k |q_k| |dq| <= 4 |dq|), so matrices read back are within 2e-9.
Q_TOL = 5e-10 + 1e-15
R_TOL = 4 * 5e-10 + 1e-15


def random_poses(n: int, seed: int, scale: float = 10.0) -> np.ndarray:
    """(n, 4, 4) rigid transforms: scipy's uniform random rotations, uniform translations."""
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    T[:, :3, 3] = np.random.default_rng(seed).uniform(-scale, scale, (n, 3))
    return T


def small_intrinsics(width: int = 40, height: int = 30, distortion=None) -> Intrinsics:
    return Intrinsics(width, height, 35.0, 36.0, (width - 1) / 2, (height - 1) / 2, distortion=distortion)


def random_frames(n: int, intr: Intrinsics, seed: int = 0):
    rng = np.random.default_rng(seed)
    colors = rng.integers(0, 256, (n, intr.height, intr.width, 3), dtype=np.uint8)
    depths = rng.uniform(0.2, 6.0, (n, intr.height, intr.width)).astype(np.float32)
    depths[:, :3, :5] = 0.0  # some "no surface"
    return colors, depths


def write_sequence(root: Path, n: int = 4, seed: int = 0, intr: Intrinsics | None = None, scene_file=None):
    intr = intr or small_intrinsics()
    writer = sequence.SequenceWriter(root, intr)
    colors, depths = random_frames(n, intr, seed)
    for i in range(n):
        writer.write_frame(i, colors[i], depths[i])
    T = random_poses(n, seed, scale=3.0)
    t = 1.5 + np.arange(n) / 30.0
    writer.finish(t, T, scene_file=scene_file, scene_text="meshes: []\n", seed=seed)
    return writer, colors, depths, t, T


def folder_bytes(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def hidden_files(root: Path) -> list[Path]:
    return [p for p in root.rglob(".*")]


# =============================================================================================
# io: atomic writes
# =============================================================================================
def test_atomic_write_replaces_target_and_leaves_no_temp_file(tmp_path):
    target = tmp_path / "sub" / "a.txt"
    fio.atomic_write_text(target, "first\n")
    fio.atomic_write_bytes(target, b"second\n")
    assert target.read_bytes() == b"second\n"
    assert sorted(p.name for p in target.parent.iterdir()) == ["a.txt"]


def test_atomic_write_that_fails_midway_keeps_old_target_and_removes_temp(tmp_path):
    target = tmp_path / "a.bin"
    fio.atomic_write_bytes(target, b"complete old content")
    with pytest.raises(TypeError):
        fio.atomic_write_bytes(target, "not bytes")  # fails inside the write, after the temp file opened
    assert target.read_bytes() == b"complete old content"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin"]


def test_concurrent_reader_never_sees_a_partial_file(tmp_path):
    target = tmp_path / "big.bin"
    versions = [bytes([k]) * (1 << 20) for k in (1, 2)]
    fio.atomic_write_bytes(target, versions[0])
    seen_bad: list[int] = []
    stop = threading.Event()

    def reader():
        while not stop.is_set():
            data = target.read_bytes()
            if data not in versions:
                seen_bad.append(len(data))

    thread = threading.Thread(target=reader)
    thread.start()
    try:
        for k in range(30):
            fio.atomic_write_bytes(target, versions[k % 2])
    finally:
        stop.set()
        thread.join()
    assert seen_bad == []
    assert hidden_files(tmp_path) == []


def test_sha256_file_matches_hashlib(tmp_path):
    data = np.random.default_rng(1).bytes(3 * (1 << 20) + 17)  # several read chunks
    path = fio.atomic_write_bytes(tmp_path / "x.bin", data)
    assert fio.sha256_file(path) == hashlib.sha256(data).hexdigest()


# =============================================================================================
# io: PNG and depth PNG
# =============================================================================================
def test_write_png_stores_rgb_order_and_same_pixels_give_same_bytes(tmp_path):
    rgb = np.random.default_rng(2).integers(0, 256, (17, 23, 3), dtype=np.uint8)
    a = fio.write_png(tmp_path / "a.png", rgb)
    b = fio.write_png(tmp_path / "b.png", rgb.copy())
    assert a.read_bytes() == b.read_bytes()
    np.testing.assert_array_equal(iio.imread(a), rgb)  # Pillow: independent decoder, RGB order
    np.testing.assert_array_equal(cv2.imread(str(a), cv2.IMREAD_UNCHANGED)[:, :, ::-1], rgb)  # OpenCV is BGR
    np.testing.assert_array_equal(fio.read_png(a), rgb)
    assert hidden_files(tmp_path) == []


def test_write_png_rejects_float_images(tmp_path):
    with pytest.raises(ValueError, match="dtype float64"):
        fio.write_png(tmp_path / "a.png", np.zeros((4, 4, 3)))
    assert not (tmp_path / "a.png").exists()


@settings(max_examples=40, deadline=None)
@given(
    shape=st.tuples(st.integers(1, 12), st.integers(1, 12)),
    seed=st.integers(0, 2**32 - 1),
    zero_fraction=st.floats(0.0, 0.5),
)
def test_depth_png_round_trip_error_is_at_most_half_a_unit(shape, seed, zero_fraction):
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.0, 65535 / 5000, shape).astype(np.float32)
    z[rng.random(shape) < zero_fraction] = 0.0
    raw = fio.encode_depth_png(z, 5000)
    assert raw.dtype == np.uint16
    png = fio.encode_png(raw)
    raw_cv = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    raw_iio = iio.imread(png, extension=".png")
    assert raw_cv.dtype == np.uint16 and raw_iio.dtype == np.uint16
    np.testing.assert_array_equal(raw_cv, raw)
    np.testing.assert_array_equal(raw_iio, raw)
    back = fio.decode_depth(raw_cv, 5000)
    assert back.dtype == np.float32
    assert np.all(np.abs(back.astype(np.float64) - z) <= 0.5 / 5000 + 1e-6)
    np.testing.assert_array_equal(back == 0, np.rint(z.astype(np.float64) * 5000) == 0)
    assert np.all(back[z == 0] == 0)


def test_encode_depth_clips_far_depth_and_zeroes_invalid_values():
    z = np.array([[0.0, 20.0, 65535 / 5000, np.nan], [-1.0, np.inf, -np.inf, 1e-5]])
    raw = fio.encode_depth_png(z, 5000)
    np.testing.assert_array_equal(raw, [[0, 65535, 65535, 0], [0, 0, 0, 0]])  # 1e-5 m * 5000 = 0.05 -> 0


def test_read_depth_png_returns_metres_from_a_16bit_file(tmp_path):
    z = np.array([[0.0, 1.0, 2.5], [0.0002, 13.107, 3.14159]], dtype=np.float32)
    path = fio.write_depth_png(tmp_path / "d.png", z)
    assert cv2.imread(str(path), cv2.IMREAD_UNCHANGED).dtype == np.uint16
    back = fio.read_depth_png(path, depth_scale=5000)
    assert back.dtype == np.float32 and back.shape == z.shape
    assert np.all(np.abs(back - z) <= 0.5 / 5000 + 1e-6)


@pytest.mark.parametrize(
    "image",
    [np.zeros((5, 6), np.uint8), np.zeros((5, 6, 3), np.uint8)],
    ids=["8-bit grey", "8-bit rgb"],
)
def test_read_depth_png_rejects_non_16bit_single_channel_naming_the_file(tmp_path, image):
    path = fio.write_png(tmp_path / "wrong_depth.png", image)
    with pytest.raises(CamloopError, match="wrong_depth.png.*16-bit single channel"):
        fio.read_depth_png(path)


def test_read_png_info_reads_the_header(tmp_path):
    path = fio.write_png(tmp_path / "d.png", np.zeros((7, 9), np.uint16))
    assert fio.read_png_info(path) == (9, 7, 16, 1)
    (tmp_path / "x.png").write_bytes(b"not a png at all, but long enough to have a header")
    with pytest.raises(CamloopError, match="x.png: not a PNG"):
        fio.read_png_info(tmp_path / "x.png")


# =============================================================================================
# tum: groundtruth.txt
# =============================================================================================
def test_groundtruth_lines_have_eight_fields_single_spaces_and_fixed_decimals(tmp_path):
    T = random_poses(50, seed=3)
    T[0, :3, 3] = [-1e-12, 0.0, -4e-10]  # rounds to zero: must not print "-0.000000000"
    t = 1305031102.175304 + np.arange(50) / 30.0
    path = tum.write_groundtruth(tmp_path / "groundtruth.txt", t, T)
    text = path.read_text()
    assert text.endswith("\n") and "\r" not in text
    lines = [line for line in text.splitlines() if not line.startswith("#")]
    assert len(lines) == 50
    for line in lines:
        assert TUM_LINE.match(line), line
        assert len(line.split(" ")) == 8
        assert "-0.000000000" not in line.split(" ")
    assert lines[0].split(" ")[1:4] == ["0.000000000", "0.000000000", "0.000000000"]
    header = [line for line in text.splitlines() if line.startswith("#")]
    assert header[-1] == "# timestamp tx ty tz qx qy qz qw"
    assert tum.format_groundtruth_line(t[5], T[5]) == lines[5]


def test_groundtruth_quaternions_are_scalar_last_canonical_and_equal_scipy(tmp_path):
    T = random_poses(300, seed=4)
    path = tum.write_groundtruth(tmp_path / "gt.txt", np.arange(300) / 30.0, T)
    values = np.loadtxt(path, comments="#")  # an independent parser of the file
    assert values.shape == (300, 8)
    q_xyzw = Rotation.from_matrix(T[:, :3, :3]).as_quat(canonical=True)  # scipy: scalar last, w >= 0
    assert np.all(values[:, 7] >= 0)
    assert np.max(np.abs(values[:, 4:8] - q_xyzw)) <= Q_TOL
    assert np.max(np.abs(values[:, 1:4] - T[:, :3, 3])) <= Q_TOL


def test_groundtruth_round_trip_reproduces_the_poses(tmp_path):
    T = random_poses(500, seed=5)
    t = 100.0 + np.arange(500) / 30.0
    t_back, T_back = tum.read_groundtruth(tum.write_groundtruth(tmp_path / "gt.txt", t, T))
    assert np.max(np.abs(t_back - t)) <= 5e-7 + 1e-12
    assert np.max(np.abs(T_back[:, :3, 3] - T[:, :3, 3])) <= Q_TOL
    assert np.max(np.abs(T_back[:, :3, :3] - T[:, :3, :3])) <= R_TOL
    q_back = Rotation.from_matrix(T_back[:, :3, :3]).as_quat(canonical=True)
    assert np.max(np.abs(q_back - Rotation.from_matrix(T[:, :3, :3]).as_quat(canonical=True))) <= 1e-9
    np.testing.assert_array_equal(T_back[:, 3], np.tile([0.0, 0.0, 0.0, 1.0], (500, 1)))


def test_read_groundtruth_accepts_tums_own_file_format(tmp_path):
    # The first lines of TUM's fr1/xyz groundtruth.txt layout: comments, 4-decimal values.
    text = (
        "# ground truth trajectory\n"
        "# file: 'rgbd_dataset_freiburg1_xyz.bag'\n"
        "# timestamp tx ty tz qx qy qz qw\n"
        "1305031098.6659 1.3563 0.6305 1.6380 0.6132 0.5962 -0.3311 -0.3986\n"
        "1305031098.6758 1.3543 0.6306 1.6360 0.6129 0.5966 -0.3316\t-0.3980\n"
        "\n"
        "1305031098.6858,1.3524,0.6304,1.6345,0.6126,0.5972,-0.3323,-0.3971\n"
    )
    (tmp_path / "groundtruth.txt").write_text(text)
    t, T = tum.read_groundtruth(tmp_path / "groundtruth.txt")
    values = np.array([[float(v) for v in re.split(r"[ ,\t]+", line)] for line in text.splitlines()
                       if line and not line.startswith("#")])
    np.testing.assert_array_equal(t, values[:, 0])
    np.testing.assert_allclose(T[:, :3, 3], values[:, 1:4], atol=0)
    expected = Rotation.from_quat(values[:, 4:8]).as_matrix()  # scipy normalises, scalar last
    np.testing.assert_allclose(T[:, :3, :3], expected, atol=1e-12)


@pytest.mark.parametrize(
    "body, message",
    [("1.0 2 3 4 0 0 0\n", "line 2: expected 8 fields"), ("1.0 2 3 4 0 0 x 1\n", "line 2: not a number"),
     ("1.0 2 3 4 0 0 0 0\n", "line 2: quaternion"), ("", "no poses")],
)
def test_read_groundtruth_bad_line_names_the_file_and_line(tmp_path, body, message):
    path = tmp_path / "groundtruth.txt"
    path.write_text("# header\n" + body)
    with pytest.raises(CamloopError, match=f"groundtruth.txt: {message}"):
        tum.read_groundtruth(path)


def test_write_groundtruth_rejects_non_rigid_poses(tmp_path):
    T = random_poses(3, seed=0)
    T[1, :3, :3] *= 2.0
    with pytest.raises(ValueError, match=r"T_world_cam\[1\]"):
        tum.write_groundtruth(tmp_path / "gt.txt", np.arange(3.0), T)
    assert not (tmp_path / "gt.txt").exists()


# =============================================================================================
# tum: rgb.txt / depth.txt / associations.txt / associate.py
# =============================================================================================
def test_file_lists_and_associations_round_trip(tmp_path):
    t = 0.5 + np.arange(5) / 30.0
    rgb = [sequence.rgb_name(i) for i in range(5)]
    depth = [sequence.depth_name(i) for i in range(5)]
    tum.write_rgb_list(tmp_path / "rgb.txt", t, rgb)
    tum.write_depth_list(tmp_path / "depth.txt", t, depth)
    tum.write_associations(tmp_path / "associations.txt", t, rgb, t, depth)
    rgb_lines = (tmp_path / "rgb.txt").read_text().splitlines()
    assert rgb_lines[:2] == ["# color images", "# timestamp filename"]
    assert rgb_lines[2] == "0.500000 rgb/000000.png"
    assert (tmp_path / "depth.txt").read_text().splitlines()[0] == "# depth maps"
    assoc_lines = (tmp_path / "associations.txt").read_text().splitlines()
    assert assoc_lines[1] == "0.533333 rgb/000001.png 0.533333 depth/000001.png"
    t_rgb, files = tum.read_file_list(tmp_path / "rgb.txt")
    assert files == rgb and np.max(np.abs(t_rgb - t)) <= 5e-7
    assoc = tum.read_associations(tmp_path)
    assert assoc.rgb_files == rgb and assoc.depth_files == depth
    np.testing.assert_array_equal(assoc.rgb_timestamps, t_rgb)


def _associate_py(first: list[float], second: list[float], offset: float, max_difference: float):
    """TUM's associate.py ``associate`` (Sturm et al.), transcribed from the tool: the oracle."""
    first_keys = list(first)
    second_keys = list(second)
    potential_matches = [(abs(a - (b + offset)), a, b) for a in first_keys for b in second_keys
                         if abs(a - (b + offset)) < max_difference]
    potential_matches.sort()
    matches = []
    for _diff, a, b in potential_matches:
        if a in first_keys and b in second_keys:
            first_keys.remove(a)
            second_keys.remove(b)
            matches.append((a, b))
    matches.sort()
    return matches


stamps = st.lists(st.integers(0, 3000), min_size=0, max_size=40, unique=True).map(lambda v: [x / 1000 for x in v])


@settings(max_examples=80, deadline=None)
@given(first=stamps, second=stamps, offset=st.sampled_from([0.0, 0.005, -0.01]),
       max_difference=st.sampled_from([0.02, 0.05, 0.3]))
def test_associate_matches_tums_associate_py(first, second, offset, max_difference):
    i, j = tum.associate(np.array(first), np.array(second), offset=offset, max_difference=max_difference)
    ours = [(first[a], second[b]) for a, b in zip(i.tolist(), j.tolist())]
    assert ours == _associate_py(first, second, offset, max_difference)


def test_read_associations_falls_back_to_nearest_timestamps_without_associations_txt(tmp_path):
    rgb_t = np.array([1.000, 1.033, 1.067, 1.100, 1.500])
    depth_t = np.array([0.990, 1.040, 1.060, 1.111])  # 1.500 has no depth within 0.02 s
    tum.write_rgb_list(tmp_path / "rgb.txt", rgb_t, [f"rgb/{t:.6f}.png" for t in rgb_t])
    tum.write_depth_list(tmp_path / "depth.txt", depth_t, [f"depth/{t:.6f}.png" for t in depth_t])
    assoc = tum.read_associations(tmp_path)
    expected = _associate_py(list(rgb_t), list(depth_t), 0.0, 0.02)
    assert list(zip(assoc.rgb_timestamps.tolist(), assoc.depth_timestamps.tolist())) == expected
    assert assoc.rgb_files == [f"rgb/{a:.6f}.png" for a, _ in expected]
    assert assoc.depth_files == [f"depth/{b:.6f}.png" for _, b in expected]


def test_nearest_timestamps_agrees_with_brute_force():
    rng = np.random.default_rng(7)
    reference = rng.uniform(0, 10, 200)
    query = rng.uniform(-1, 11, 500)
    index, diff = tum.nearest_timestamps(query, reference)
    brute = np.abs(query[:, None] - reference[None, :])
    np.testing.assert_array_equal(diff, brute.min(axis=1))
    np.testing.assert_array_equal(np.abs(query - reference[index]), diff)


# =============================================================================================
# nerfstudio: transforms.json
# =============================================================================================
def test_transforms_dict_has_the_conventions_keys_and_corner_origin_principal_point():
    intr = Intrinsics(640, 480, 525.0, 526.0, 319.5, 239.5)
    T = random_poses(3, seed=8)
    data = nerfstudio.transforms_dict(intr, T, ["rgb/a.png"] * 3, ["depth/a.png"] * 3)
    for key in ("camera_model", "fl_x", "fl_y", "cx", "cy", "w", "h", "k1", "k2", "p1", "p2", "frames"):
        assert key in data
    assert (data["cx"], data["cy"]) == (320.0, 240.0)  # pixel centres at integers -> corner origin
    assert (data["fl_x"], data["fl_y"], data["w"], data["h"]) == (525.0, 526.0, 640, 480)
    assert (data["k1"], data["k2"], data["p1"], data["p2"]) == (0.0, 0.0, 0.0, 0.0)
    # The depth scale, 1 / 5000, as the key instant-ngp reads; nerfstudio takes it on its command line only.
    assert data["integer_depth_scale"] == 1.0 / 5000 and "depth_unit_scale_factor" not in data
    assert set(data["frames"][0]) == {"file_path", "transform_matrix", "depth_file_path", "depth_path"}
    json.dumps(data, allow_nan=False)  # plain Python types only


def test_transforms_json_poses_equal_tum_poses_after_the_axis_change(tmp_path):
    write_sequence(tmp_path / "seq", n=6, seed=9)
    values = np.loadtxt(tmp_path / "seq" / "groundtruth.txt", comments="#")
    T_tum = np.tile(np.eye(4), (6, 1, 1))
    T_tum[:, :3, :3] = Rotation.from_quat(values[:, 4:8]).as_matrix()
    T_tum[:, :3, 3] = values[:, 1:4]
    data = json.loads((tmp_path / "seq" / "transforms.json").read_text())
    T_ns = np.array([frame["transform_matrix"] for frame in data["frames"]])
    assert np.max(np.abs(T_ns - T_tum @ GL_FLIP)) <= R_TOL
    # OpenGL axes: the camera looks down its -Z, so the optical axis is the negated third column.
    assert np.max(np.abs(-T_ns[:, :3, 2] - T_tum[:, :3, 2])) <= R_TOL
    assert [f["file_path"] for f in data["frames"]] == [sequence.rgb_name(i) for i in range(6)]
    assert [f["depth_file_path"] for f in data["frames"]] == [sequence.depth_name(i) for i in range(6)]


def test_read_transforms_converts_back_to_opencv_poses_and_pixel_centres(tmp_path):
    intr = Intrinsics(64, 48, 50.0, 51.0, 30.25, 22.75, distortion=(0.1, -0.02, 0.001, 0.002))
    T = random_poses(4, seed=10)
    data = nerfstudio.transforms_dict(intr, T, [f"rgb/{i}.png" for i in range(4)], [f"depth/{i}.png" for i in range(4)])
    assert data["camera_model"] == "OPENCV" and data["k1"] == 0.1
    path = fio.atomic_write_text(tmp_path / "transforms.json", sequence.dumps_json(data))
    intr_back, T_back, files = nerfstudio.read_transforms(path)
    assert intr_back == intr
    np.testing.assert_array_equal(T_back, T)  # sign flips are exact
    assert files == [(f"rgb/{i}.png", f"depth/{i}.png") for i in range(4)]


def test_read_transforms_names_a_missing_key(tmp_path):
    data = nerfstudio.transforms_dict(small_intrinsics(), random_poses(1, 0), ["a.png"])
    del data["fl_y"]
    (tmp_path / "transforms.json").write_text(json.dumps(data))
    with pytest.raises(CamloopError, match="transforms.json: fl_y: missing"):
        nerfstudio.read_transforms(tmp_path / "transforms.json")


# =============================================================================================
# sequence: writer and reader
# =============================================================================================
def test_sequence_round_trip_reads_back_frames_poses_and_intrinsics(tmp_path):
    scene = tmp_path / "scene.yaml"
    scene.write_text("meshes: []\n")
    root = tmp_path / "seq"
    writer, colors, depths, t, T = write_sequence(root, n=4, seed=11, scene_file=scene)
    names = {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}
    assert names == {"rgb.txt", "depth.txt", "groundtruth.txt", "associations.txt", "camera.json",
                     "transforms.json", "scene.yaml", "manifest.json"} | {
        f"{kind}/{i:06d}.png" for kind in ("rgb", "depth") for i in range(4)}
    seq = sequence.read_sequence(root)
    assert len(seq) == 4 and seq.root == root.resolve()
    assert seq.intrinsics == writer.intrinsics and seq.depth_scale == 5000.0
    assert seq.scene_file == scene.resolve()
    assert np.max(np.abs(seq.timestamps - t)) <= 5e-7
    assert np.max(np.abs(seq.T_world_cam[:, :3, :3] - T[:, :3, :3])) <= R_TOL
    assert np.max(np.abs(seq.T_world_cam[:, :3, 3] - T[:, :3, 3])) <= Q_TOL
    assert seq.rgb_paths[2] == root.resolve() / "rgb" / "000002.png"
    for i in range(4):
        np.testing.assert_array_equal(seq.load_rgb(i), colors[i])
        depth = seq.load_depth(i)
        assert depth.dtype == np.float32 and depth.shape == (30, 40)
        assert np.all(np.abs(depth - depths[i]) <= 0.5 / 5000 + 1e-6)
        np.testing.assert_array_equal(depth == 0, depths[i] == 0)
    camera = json.loads((root / "camera.json").read_text())
    assert camera["depth_scale"] == 5000 and camera["width"] == 40 and camera["height"] == 30
    assert camera["conventions"]["camera_axes"].startswith("opencv")
    assert set(camera["conventions"]) >= {"camera_axes", "pixel_centers", "depth", "pose", "quaternion_order"}


def test_manifest_checksums_every_file_but_itself_and_records_provenance(tmp_path):
    root = tmp_path / "seq"
    write_sequence(root, n=3, seed=12, scene_file=tmp_path / "scene.yaml")
    manifest = json.loads((root / "manifest.json").read_text())
    on_disk = {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
               for p in root.rglob("*") if p.is_file() and p.name != "manifest.json"}
    assert manifest["files"] == on_disk
    assert manifest["seed"] == 12
    assert manifest["scene_file"] == str((tmp_path / "scene.yaml").resolve())
    assert {"camloop", "numpy", "trimesh", "pyrender", "PyOpenGL", "opencv", "imageio"} <= set(manifest["versions"])
    assert manifest["versions"]["numpy"] == np.__version__
    text = (root / "manifest.json").read_text()
    assert text == json.dumps(manifest, indent=2, sort_keys=True) + "\n"


def test_finish_records_extra_manifest_keys_and_refuses_to_shadow_standard_ones(tmp_path):
    intr = small_intrinsics()
    colors, depths = random_frames(1, intr)
    writer = sequence.SequenceWriter(tmp_path / "seq", intr)
    writer.write_frame(0, colors[0], depths[0])
    with pytest.raises(ValueError, match="extra: keys \\['seed'\\]"):
        writer.finish(np.zeros(1), np.eye(4)[None], seed=1, extra={"seed": 2})
    assert sorted(p.name for p in (tmp_path / "seq").iterdir()) == ["depth", "rgb"]  # nothing written
    writer.finish(np.zeros(1), np.eye(4)[None], seed=1, extra={"video": "flythrough.mp4"})
    manifest = json.loads((tmp_path / "seq" / "manifest.json").read_text())
    assert manifest["video"] == "flythrough.mp4" and manifest["seed"] == 1 and manifest["scene_file"] is None


def test_checksums_skip_tool_subfolders_and_hidden_files(tmp_path):
    root = tmp_path / "seq"
    write_sequence(root, n=2)
    (root / "compare").mkdir()
    (root / "compare" / "report.json").write_text("{}")
    (root / "reconstruction").mkdir()
    (root / "reconstruction" / "cloud.ply").write_text("ply")
    (root / ".camloop-job.json").write_text("{}")
    (root / "rgb" / ".000009.png.tmp-1").write_bytes(b"partial")
    files = sequence.checksum_files(root)
    assert not any(k.startswith(("compare/", "reconstruction/", ".")) or "/." in k for k in files)
    assert "manifest.json" not in files and "rgb/000001.png" in files


def test_same_frames_and_poses_give_a_byte_identical_folder(tmp_path):
    scene = tmp_path / "scene.yaml"
    scene.write_text("meshes: []\n")
    write_sequence(tmp_path / "a", n=3, seed=13, scene_file=scene)
    write_sequence(tmp_path / "b", n=3, seed=13, scene_file=scene)
    a, b = folder_bytes(tmp_path / "a"), folder_bytes(tmp_path / "b")
    assert a.keys() == b.keys() and a == b
    assert hidden_files(tmp_path / "a") == []


def test_resumed_writer_sees_done_frames_and_finish_refuses_missing_ones(tmp_path):
    intr = small_intrinsics()
    colors, depths = random_frames(3, intr)
    writer = sequence.SequenceWriter(tmp_path / "seq", intr)
    writer.write_frame(0, colors[0], depths[0])
    writer.write_frame(2, colors[2], depths[2])
    again = sequence.SequenceWriter(tmp_path / "seq", intr)
    assert [again.frame_done(i) for i in range(3)] == [True, False, True]
    with pytest.raises(ValueError, match="rgb/000001.png"):
        again.finish(np.arange(3) / 30.0, random_poses(3, 0), seed=0)
    assert not (tmp_path / "seq" / "manifest.json").exists()
    np.testing.assert_array_equal(again.read_rgb(2), colors[2])


def test_write_frame_rejects_a_frame_of_the_wrong_size(tmp_path):
    writer = sequence.SequenceWriter(tmp_path / "seq", small_intrinsics())
    with pytest.raises(ValueError, match=r"color: expected \(30, 40, 3\) uint8"):
        writer.write_frame(0, np.zeros((40, 30, 3), np.uint8), np.zeros((30, 40), np.float32))
    assert not writer.frame_done(0)


def test_read_sequence_without_camera_json_names_it_and_accepts_given_intrinsics(tmp_path):
    root = tmp_path / "seq"
    writer, *_ = write_sequence(root, n=2)
    (root / "camera.json").unlink()
    with pytest.raises(CamloopError, match="camera.json"):
        sequence.read_sequence(root)
    seq = sequence.read_sequence(root, intrinsics=writer.intrinsics)
    assert len(seq) == 2 and seq.depth_scale == 5000.0


def test_read_sequence_missing_frame_names_the_file(tmp_path):
    root = tmp_path / "seq"
    write_sequence(root, n=3)
    (root / "depth" / "000001.png").unlink()
    with pytest.raises(CamloopError, match=r"depth/000001\.png: missing frame file"):
        sequence.read_sequence(root)


def test_read_sequence_rejects_an_8bit_depth_png_naming_the_file(tmp_path):
    root = tmp_path / "seq"
    write_sequence(root, n=3)
    fio.write_png(root / "depth" / "000002.png", np.zeros((30, 40), np.uint8))
    with pytest.raises(CamloopError, match=r"depth/000002\.png: depth PNG must be 16-bit single channel, got 8-bit"):
        sequence.read_sequence(root)


def test_read_sequence_rejects_a_frame_whose_size_differs_from_camera_json(tmp_path):
    root = tmp_path / "seq"
    write_sequence(root, n=2)
    fio.write_png(root / "rgb" / "000001.png", np.zeros((30, 41, 3), np.uint8))
    with pytest.raises(CamloopError, match=r"rgb/000001\.png: image is 41x30 but camera.json says 40x30"):
        sequence.read_sequence(root)


def test_read_sequence_rejects_a_folder_that_is_not_a_sequence(tmp_path):
    with pytest.raises(CamloopError, match="no such folder"):
        sequence.read_sequence(tmp_path / "nowhere")
    root = tmp_path / "seq"
    write_sequence(root, n=2)
    (root / "groundtruth.txt").unlink()
    with pytest.raises(CamloopError, match="missing groundtruth.txt"):
        sequence.read_sequence(root)
    shutil.copy(root / "rgb.txt", root / "groundtruth.txt")  # restore a file so the next check runs
    (root / "associations.txt").unlink()
    (root / "depth.txt").unlink()
    with pytest.raises(CamloopError, match="missing depth.txt"):
        sequence.read_sequence(root)


def test_hand_written_tum_folder_reads_with_given_intrinsics(tmp_path):
    """TUM's layout: timestamped file names, rgb/depth at ~30 Hz not in step, 100 Hz ground truth,
    no associations.txt, no camera.json."""
    root = tmp_path / "rgbd_dataset_tiny"
    intr = Intrinsics(16, 12, 525.0, 525.0, 7.5, 5.5)
    rng = np.random.default_rng(14)
    t0 = 1305031102.0
    rgb_t = t0 + np.arange(6) / 30.0 + rng.uniform(-0.002, 0.002, 6)
    depth_t = rgb_t + rng.uniform(0.004, 0.012, 6)
    rgb_files = [f"rgb/{t:.6f}.png" for t in rgb_t]
    depth_files = [f"depth/{t:.6f}.png" for t in depth_t]
    depths = rng.uniform(0.5, 4.0, (6, 12, 16))
    for i in range(6):
        fio.write_png(root / rgb_files[i], rng.integers(0, 256, (12, 16, 3), dtype=np.uint8))
        fio.write_png(root / depth_files[i], np.rint(depths[i] * 5000).astype(np.uint16))
    header = "# color images\n# file: 'rgbd_dataset_tiny.bag'\n# timestamp filename\n"
    (root / "rgb.txt").write_text(header + "".join(f"{t:.6f} {f}\n" for t, f in zip(rgb_t, rgb_files)))
    (root / "depth.txt").write_text(header.replace("color images", "depth maps")
                                    + "".join(f"{t:.6f} {f}\n" for t, f in zip(depth_t, depth_files)))
    gt_t = t0 - 0.5 + np.arange(150) / 100.0  # more poses than frames, at another rate
    q = Rotation.random(150, random_state=14).as_quat()
    p = rng.uniform(-2, 2, (150, 3))
    (root / "groundtruth.txt").write_text(
        "# ground truth trajectory\n# timestamp tx ty tz qx qy qz qw\n"
        + "".join(f"{t:.4f} {' '.join(f'{v:.4f}' for v in np.r_[pi, qi])}\n" for t, pi, qi in zip(gt_t, p, q)))

    with pytest.raises(CamloopError, match="camera.json"):
        sequence.read_sequence(root)
    seq = sequence.read_sequence(root, intrinsics=intr)
    assert len(seq) == 6 and seq.depth_scale == 5000.0 and seq.scene_file is None
    assert [p.relative_to(root.resolve()).as_posix() for p in seq.rgb_paths] == rgb_files
    assert [p.relative_to(root.resolve()).as_posix() for p in seq.depth_paths] == depth_files
    np.testing.assert_allclose(seq.timestamps, np.round(depth_t, 6), atol=1e-6)
    gt_written = np.loadtxt(root / "groundtruth.txt", comments="#")
    nearest = np.argmin(np.abs(np.round(depth_t, 6)[:, None] - gt_written[None, :, 0]), axis=1)
    np.testing.assert_allclose(seq.T_world_cam[:, :3, 3], gt_written[nearest, 1:4], atol=0)
    np.testing.assert_allclose(seq.T_world_cam[:, :3, :3], Rotation.from_quat(gt_written[nearest, 4:8]).as_matrix(),
                               atol=1e-12)
    assert np.all(np.abs(seq.load_depth(3) - depths[3]) <= 0.5 / 5000 + 1e-6)
    assert seq.load_rgb(0).shape == (12, 16, 3)


# =============================================================================================
# video
# =============================================================================================
def _frames(n: int = 6, h: int = 49, w: int = 63):
    rng = np.random.default_rng(15)
    for i in range(n):
        color = np.full((h, w, 3), 40 * i % 256, np.uint8)
        color[:, : w // 2] = rng.integers(0, 256, (h, w // 2, 3), dtype=np.uint8)
        depth = np.linspace(0.5, 4.0, h * w, dtype=np.float32).reshape(h, w)
        depth[:5] = 0.0
        yield color, depth


def test_flythrough_mp4_has_even_sides_every_frame_and_identical_bytes_when_repeated(tmp_path):
    a = video.write_flythrough(tmp_path / "a.mp4", _frames(), fps=10.0, max_depth=4.0)
    b = video.write_flythrough(tmp_path / "b.mp4", _frames(), fps=10.0, max_depth=4.0)
    assert a.read_bytes() == b.read_bytes()
    data = a.read_bytes()
    # No wall-clock time: the movie header's creation / modification times are zero (ISO 14496-12
    # mvhd: version byte, 3 flag bytes, then the two times, 4 bytes each in version 0, 8 in version 1).
    mvhd = data.index(b"mvhd") + 4
    size = 8 if data[mvhd] == 1 else 4
    assert data[mvhd + 4 : mvhd + 4 + 2 * size] == bytes(2 * size)
    # A fixed x264 thread count (its output depends on it; the default follows the CPU count).
    assert f"threads={video.ENCODER_THREADS} ".encode() in data
    decoded = iio.imread(a, plugin="pyav") if _has_pyav() else _decode_with_imageio_ffmpeg(a)
    assert decoded.shape[0] == 6
    assert decoded.shape[1] % 2 == 0 and decoded.shape[2] % 2 == 0
    assert decoded.shape[1] == 50 and decoded.shape[2] >= 2 * 63
    assert hidden_files(tmp_path) == []


def _has_pyav() -> bool:
    try:
        import av  # noqa: F401
    except ImportError:
        return False
    return True


def _decode_with_imageio_ffmpeg(path: Path) -> np.ndarray:
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]
    return np.stack(frames)


def test_flythrough_gif_is_written_atomically(tmp_path):
    path = video.write_flythrough(tmp_path / "fly.gif", _frames(3), fps=5.0)  # scale from frame 0
    frames = iio.imread(path, index=None)
    assert frames.shape[0] == 3
    assert hidden_files(tmp_path) == []


def test_colorize_depth_uses_one_fixed_scale_with_black_for_no_surface():
    lut = video.colormap_lut("turbo")
    depth = np.array([[0.0, 2.0, 4.0, 9.0, np.nan]])
    rgb = video.colorize_depth(depth, max_depth=4.0, colormap="turbo")
    np.testing.assert_array_equal(rgb[0, 0], [0, 0, 0])
    np.testing.assert_array_equal(rgb[0, 1], lut[128])  # round(255 * 0.5) = 128 (half to even: 127.5 -> 128)
    np.testing.assert_array_equal(rgb[0, 2], lut[255])
    np.testing.assert_array_equal(rgb[0, 3], lut[255])  # beyond the scale: saturates
    np.testing.assert_array_equal(rgb[0, 4], [0, 0, 0])


def test_write_flythrough_rejects_no_frames_and_leaves_nothing(tmp_path):
    with pytest.raises(ValueError, match="no frames"):
        video.write_flythrough(tmp_path / "a.mp4", iter([]), fps=10.0, max_depth=1.0)
    assert list(tmp_path.iterdir()) == []
