"""Fault suite, inputs (issue 10): resource limits, the job's fingerprint, messages that name the real source.

Each fault goes through the real CLI (``pipeline.cli.main.main`` in-process, a subprocess where the
fault is a blocking file or memory) and must end with exit code 2, exactly one line on stderr that
says what to change, and nothing written: no output folder, no job file, the inputs unchanged.
"""
from __future__ import annotations

import hashlib
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image
from scenes import write_small_room

from pipeline.checks import MAX_PIXELS, available_cores, format_literal, format_value
from pipeline.cli.main import main
from pipeline.scene.yaml_io import MAX_SCENE_BYTES, MAX_YAML_DEPTH, MAX_YAML_NODES

CAMERA = "camera: {width: 16, height: 12, fx: 12}"
TRAJECTORY = """\
trajectory:
  frames: 2
  fps: 30.0
  keyframes:
    - {position: [2.0, 0.0, 0.8], look_at: [0, 0, 0.3]}
    - {position: [0.0, 2.0, 1.0], look_at: [0, 0, 0.3]}
"""


def write_scene(folder: Path, mesh: str = "room.ply", camera: str = CAMERA, trajectory: str = TRAJECTORY,
                extra: str = "") -> Path:
    """A 16 x 12 two-frame scene of ``mesh`` (the small room PLY unless it exists already)."""
    if mesh == "room.ply" and not (folder / mesh).exists():
        write_small_room(folder)
    path = folder / "scene.yaml"
    path.write_text(f"meshes:\n  - {{path: {mesh}}}\n{camera}\n{trajectory}{extra}")
    return path


def write_textured_box(folder: Path) -> Path:
    """box.obj + material.mtl + material_0.png (a 16 x 16 texture), as trimesh exports them."""
    box = trimesh.creation.box()
    uv = np.random.default_rng(0).random((len(box.vertices), 2))
    image = Image.fromarray((np.random.default_rng(1).random((16, 16, 3)) * 255).astype(np.uint8))
    box.visual = trimesh.visual.TextureVisuals(uv=uv, image=image)
    box.export(folder / "box.obj")
    assert (folder / "material_0.png").is_file()
    return folder / "box.obj"


def tree(folder: Path) -> dict[str, str]:
    """sha256 of every file under ``folder`` (a FIFO by its kind), by relative path."""
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_fifo():
            out[str(p.relative_to(folder))] = "fifo"
        elif p.is_file():
            out[str(p.relative_to(folder))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def refused(capsys, argv: list[str], folder: Path, out: Path | None = None) -> str:
    """Run the CLI; assert exit 2, one line on stderr, nothing on stdout, ``folder`` unchanged and ``out``
    not created. Returns the line."""
    before = tree(folder)
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("camloop: "), captured.err
    assert "Traceback" not in captured.err and captured.out == ""
    assert tree(folder) == before
    if out is not None:
        assert not out.exists()
    return lines[0]


def run_cli(*args: str, memory_gb: float = 3.0, timeout: float = 120) -> subprocess.CompletedProcess:
    """The CLI in a subprocess whose address space is capped, so a limit that fails to refuse fails
    the test with MemoryError instead of swapping the machine."""
    limit = int(memory_gb * (1 << 30))

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    env = dict(os.environ, PYOPENGL_PLATFORM="osmesa")
    return subprocess.run([sys.executable, "-m", "pipeline", *args], capture_output=True, text=True, env=env,
                          preexec_fn=cap, timeout=timeout)


def one_line(r: subprocess.CompletedProcess) -> str:
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


@pytest.fixture(scope="module")
def sequence(tmp_path_factory) -> Path:
    """A rendered 1-frame 16 x 12 sequence of the small room."""
    folder = tmp_path_factory.mktemp("sequence")
    scene = write_scene(folder)
    out = folder / "seq"
    assert main(["render", str(scene), "--out", str(out), "--frames", "1", "--no-video"]) == 0
    return out


# ============================================================================ limits


@pytest.mark.slow
def test_a_scene_camera_beyond_the_pixel_cap_is_refused_before_anything_is_written(tmp_path):
    # 16384 x 16384 ran past 8 GB after writing the job file; now the one pixel cap refuses it at load.
    scene = write_scene(tmp_path, camera="camera: {width: 16384, height: 16384, fx: 8000}")
    out = tmp_path / "out"
    line = one_line(run_cli("render", str(scene), "--out", str(out), "--no-video"))
    assert line == (f"camloop: {scene}: camera: 16384x16384 is 268435456 pixels, more than the {MAX_PIXELS} "
                    "(8192x8192) an image may have")
    assert not out.exists()


@pytest.mark.parametrize("argv_extra, camera, extra, expected", [
    ([], CAMERA, "depth_sensor: {width: 10000, height: 10000, fx: 5000}\n",
     "depth_sensor: 10000x10000 is 100000000 pixels, more than"),
    (["--width", "10000", "--height", "10000"], CAMERA, "", "--width/--height: 10000x10000 is 100000000 pixels"),
    ([], "camera: {width: 16000, height: 8, fx: 20000, distortion: [-0.5, 0, 0, 0]}", "",
     "camera.distortion: the undistorted footprint of the image needs a"),
], ids=["depth-sensor-camera", "width-height", "lens-wider-render"])
@pytest.mark.slow
def test_every_source_of_a_resolution_has_the_same_cap(tmp_path, capsys, argv_extra, camera, extra, expected):
    scene = write_scene(tmp_path, camera=camera, extra=extra)
    out = tmp_path / "out"
    line = refused(capsys, ["render", str(scene), "--out", str(out), *argv_extra], tmp_path, out)
    assert expected in line


@pytest.mark.slow
def test_a_scene_file_that_is_a_fifo_is_refused_without_blocking(tmp_path):
    write_scene(tmp_path)
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    out = tmp_path / "out"
    line = one_line(run_cli("render", str(fifo), "--out", str(out), timeout=60))
    assert line == (f"camloop: {fifo}: is a FIFO (named pipe), not a regular file; a scene file must be a "
                    "file on disk")
    assert not out.exists()


def test_a_scene_file_over_the_size_limit_is_refused_unread(tmp_path, capsys):
    # 800,000 keyframes (50 MB) parsed for 5 minutes at 6 GB; the size is now checked before reading.
    scene = write_scene(tmp_path)
    with scene.open("a") as f:
        f.write("# padding\n" * (MAX_SCENE_BYTES // 10 + 1))
    out = tmp_path / "out"
    t = time.perf_counter()
    line = refused(capsys, ["render", str(scene), "--out", str(out)], tmp_path, out)
    assert time.perf_counter() - t < 5
    assert line == (f"camloop: {scene}: is 8.0 MiB, more than the 8 MiB a scene file may be (mesh paths, "
                    "a camera and a camera path)")


def test_deeply_nested_yaml_is_refused_while_composing(tmp_path, capsys):
    # 5000 nested lists raised RecursionError; the composer now stops at the depth limit.
    scene = write_scene(tmp_path, extra="description: " + "[" * 5000 + "]" * 5000 + "\n")
    out = tmp_path / "out"
    line = refused(capsys, ["render", str(scene), "--out", str(out)], tmp_path, out)
    assert line == (f"camloop: {scene}: YAML nested deeper than {MAX_YAML_DEPTH} levels at line 10 "
                    "(the scene format needs 6)")


def test_a_yaml_alias_bomb_is_refused_in_a_moment(tmp_path, capsys):
    # 9 levels of 9 aliases: 387 million nodes when expanded. Counted while composing, refused at once.
    bomb = "a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(1, 10))
    scene = write_scene(tmp_path, extra=f"description:\n  {bomb.replace(chr(10), chr(10) + '  ')}\n")
    out = tmp_path / "out"
    t = time.perf_counter()
    line = refused(capsys, ["render", str(scene), "--out", str(out)], tmp_path, out)
    assert time.perf_counter() - t < 5
    assert f"more than {MAX_YAML_NODES} YAML nodes at line" in line and "alias counts as the nodes it repeats" in line


def test_an_aliased_value_in_an_error_message_is_printed_only_as_far_as_shown(tmp_path, capsys):
    # Shared sub-lists (9^4 items expanded, under the node limit) as the description: one bounded line.
    levels = ["&b0 [1, 1, 1, 1, 1, 1, 1, 1, 1]"] + [f"&b{i} [{', '.join([f'*b{i - 1}'] * 9)}]" for i in range(1, 5)]
    scene = write_scene(tmp_path, extra=f"description: [{', '.join(levels)}]\n")
    out = tmp_path / "out"
    line = refused(capsys, ["render", str(scene), "--out", str(out)], tmp_path, out)
    levels_value = [[1] * 9]
    for _ in range(4):
        levels_value.append([levels_value[-1]] * 9)
    assert line == f"camloop: {scene}: description: must be a string, got {format_literal(levels_value)}"


def test_the_formatters_never_expand_more_than_they_print():
    # A YAML alias bomb as Python builds it: shared sub-mappings and sub-lists, 9^40 items expanded.
    mapping, listing, deep = {"x": 1}, [1], []
    for _ in range(40):
        mapping = {f"k{j}": mapping for j in range(9)}
        listing = [listing] * 9
    for _ in range(5000):
        deep = [deep]
    t = time.perf_counter()
    for value in (mapping, listing, deep, 10 ** 5000):
        assert len(format_value(value)) < 1000
        assert len(format_literal(value)) <= 80
    assert time.perf_counter() - t < 1
    assert format_literal(10 ** 5000) == "<an integer of about 5000 digits>"


@pytest.mark.render
def test_compare_points_beyond_the_memory_available_are_refused_with_the_estimate(sequence):
    before = tree(sequence)
    line = one_line(run_cli("compare", str(sequence), "--points", "1000000000", timeout=120))
    assert line.startswith("camloop: --points: 1000000000 surface points per frame need about ")
    assert "GB of memory available; use fewer" in line
    assert tree(sequence) == before and not (sequence / "compare").exists()


def test_compare_pictures_count_in_the_memory_estimate():
    from pipeline.compare.options import CompareOptions, check_memory
    from pipeline.errors import CamloopError

    check_memory(CompareOptions(pictures=3), frames=60, width=640, height=480, available=8 << 30)
    with pytest.raises(CamloopError, match=r"^pictures: 20 pictured 4000x3000 frames need about 11.5 GB, "
                                           r"more than the 8.59 GB of memory available; use fewer$"):
        check_memory(CompareOptions(pictures=1000), frames=20, width=4000, height=3000, available=8 << 30)


@pytest.mark.render
@pytest.mark.slow
def test_workers_are_capped_at_the_cores_with_one_line(tmp_path, capsys):
    scene = write_scene(tmp_path)
    out = tmp_path / "out"
    assert main(["render", str(scene), "--out", str(out), "--workers", "1000", "--no-video"]) == 0
    lines = capsys.readouterr().err.strip().splitlines()
    cores = available_cores()
    assert lines[0] == f"camloop: --workers 1000: using {cores}, the cores available to this process"
    assert lines[-1] == f"camloop: wrote {out}"
    assert len(list((out / "rgb").glob("*.png"))) == 2


# ============================================================================ fingerprint


def test_the_job_records_the_sha256_of_every_file_the_scene_was_read_from(tmp_path):
    from pipeline.render.job import plan_render

    write_textured_box(tmp_path)
    scene = write_scene(tmp_path, mesh="box.obj")
    plan, loaded = plan_render(scene, tmp_path / "out")
    names = ["scene.yaml", "box.obj", "material.mtl", "material_0.png"]
    assert [p.name for p in loaded.source_files] == names
    assert plan.job["inputs"] == {(tmp_path / n).as_posix(): hashlib.sha256((tmp_path / n).read_bytes()).hexdigest()
                                  for n in names}
    assert not (tmp_path / "out").exists()


def _kill_after_first_frame(scene: Path, out: Path, frames: int) -> None:
    """Start a render and kill -9 it once its first frame is on disk: an interrupted, resumable job."""
    env = dict(os.environ, PYOPENGL_PLATFORM="osmesa")
    proc = subprocess.Popen([sys.executable, "-m", "pipeline", "render", str(scene), "--out", str(out),
                             "--frames", str(frames), "--no-video"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if any((out / "depth").glob("*.png")) if (out / "depth").is_dir() else False:
            break
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the job finished before it could be killed"


@pytest.mark.render
@pytest.mark.slow
@pytest.mark.parametrize("changed", ["box.obj", "material_0.png"])
def test_resume_refuses_a_job_whose_mesh_or_texture_changed_and_names_it(tmp_path, capsys, changed):
    write_textured_box(tmp_path)
    scene = write_scene(tmp_path, mesh="box.obj")
    out = tmp_path / "out"
    _kill_after_first_frame(scene, out, frames=400)
    path = tmp_path / changed
    if changed == "box.obj":
        path.write_text(path.read_text().replace("v 0.5", "v 0.25", 1))
    else:
        Image.new("RGB", (16, 16), (200, 30, 30)).save(path)
    before = tree(out)
    line = refused(capsys, ["render", str(scene), "--out", str(out), "--frames", "400", "--no-video", "--resume"],
                   out)
    assert line == (f"camloop: {out}: cannot resume: the input {path.as_posix()} changed since the job started; "
                    "resume with the same scene and options, or use --overwrite")
    assert tree(out) == before


# ============================================================================ messages


def test_a_negative_seed_is_named_as_the_option_not_blamed_on_the_scene(tmp_path, capsys):
    scene = write_scene(tmp_path, extra="noise: {preset: kinect_v1}\n")
    out = tmp_path / "out"
    line = refused(capsys, ["render", str(scene), "--out", str(out), "--seed", "-1"], tmp_path, out)
    assert line == "camloop: --seed: must be >= 0, got -1"


@pytest.mark.parametrize("trajectory_edit, argv_extra, expected", [
    (("fps: 30.0", "fps: 1.0e-320"), [],
     "{scene}: trajectory.fps: must give finite timestamps (frame 1 would be at inf s), got 9.99989e-321"),
    (("fps: 30.0", "fps: 30.0"), ["--fps", "1e9"],
     "--fps: must be at most 1000000 (timestamps have 6 decimals; frames 0 and 1 would both be at 0 s), got 1e+09"),
    (("fps: 30.0", "fps: 30.0\n  t0: 1.0e+308"), [],
     "{scene}: trajectory.t0: is too large for timestamps with 6 decimals (frames 0 and 1 would both be at "
     "1e+308 s), got 1e+308"),
], ids=["fps-1e-320", "cli-fps-1e9", "t0-1e308"])
def test_timestamps_that_collapse_or_overflow_are_refused_before_rendering(tmp_path, capsys, trajectory_edit,
                                                                            argv_extra, expected):
    scene = write_scene(tmp_path, trajectory=TRAJECTORY.replace(*trajectory_edit))
    out = tmp_path / "out"
    line = refused(capsys, ["render", str(scene), "--out", str(out), *argv_extra], tmp_path, out)
    assert line == "camloop: " + expected.format(scene=scene)


def test_an_overflowing_position_is_reported_as_such_not_as_look_at_equals_position(tmp_path, capsys):
    scene = write_scene(tmp_path, trajectory=TRAJECTORY.replace("[2.0, 0.0, 0.8]", "[1.0e+308, 3, 2]"))
    out = tmp_path / "out"
    line = refused(capsys, ["render", str(scene), "--out", str(out)], tmp_path, out)
    assert line == (f"camloop: {scene}: trajectory.keyframes[0].position[0]: must be within +-1e+15 (larger "
                    "values overflow the camera geometry), got 1e+308")


def test_a_number_yaml_reads_as_text_says_how_to_write_it(tmp_path, capsys):
    scene = write_scene(tmp_path, trajectory=TRAJECTORY.replace("[2.0, 0.0, 0.8]", "[1e308, 3, 2]"))
    line = refused(capsys, ["render", str(scene), "--out", str(tmp_path / "out")], tmp_path, tmp_path / "out")
    assert line.endswith("position[0]: must be a number (YAML reads 1e308 as text; write 1.0e+308), got '1e308'")


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_vertices_are_named_not_reported_as_no_triangles(tmp_path, capsys, bad):
    box = trimesh.creation.box()
    vertices = box.vertices.copy()
    vertices[:] = bad
    trimesh.Trimesh(vertices, box.faces, process=False).export(tmp_path / "bad.ply")
    scene = write_scene(tmp_path, mesh="bad.ply")
    out = tmp_path / "out"
    line = refused(capsys, ["render", str(scene), "--out", str(out)], tmp_path, out)
    value = "nan" if np.isnan(bad) else "inf"
    assert line == (f"camloop: {scene}: meshes[0].path: {tmp_path / 'bad.ply'}: vertices must be finite, got "
                    f"vertex 0 = [{value}, {value}, {value}] (8 of 8 are not)")


@pytest.mark.render
def test_compare_clipping_planes_are_named_by_their_options(sequence, capsys):
    line = refused(capsys, ["compare", str(sequence), "--znear", "200"], sequence, sequence / "compare")
    assert line == "camloop: --znear: must be < the far plane 100 m (manifest.json renderer.zfar), got 200"
    line = refused(capsys, ["compare", str(sequence), "--znear", "2", "--zfar", "1"], sequence, sequence / "compare")
    assert line == "camloop: --zfar: must be > --znear (2), got 1"


@pytest.mark.parametrize("damage, problem", [
    ("missing", "file not found"),
    ("truncated", "cannot be decoded (image file is truncated)"),
    ("garbage", "cannot be decoded (not an image format Pillow reads)"),
])
def test_a_missing_or_corrupt_texture_is_an_error_naming_it(tmp_path, capsys, damage, problem):
    write_textured_box(tmp_path)
    texture = tmp_path / "material_0.png"
    if damage == "missing":
        texture.unlink()
    elif damage == "truncated":
        texture.write_bytes(texture.read_bytes()[:60])
    else:
        texture.write_bytes(b"not a picture at all")
    scene = write_scene(tmp_path, mesh="box.obj")
    out = tmp_path / "out"
    line = refused(capsys, ["render", str(scene), "--out", str(out)], tmp_path, out)
    assert line == (f"camloop: {scene}: meshes[0].path: texture {texture}: {problem} (box.obj refers to it); "
                    "render with --allow-missing-textures to go on without it")


def test_a_corrupt_texture_embedded_in_a_glb_is_an_error_naming_it(tmp_path, capsys):
    box = trimesh.load(write_textured_box(tmp_path), force="mesh")
    data = bytearray(box.export(file_type="glb"))
    json_len = int.from_bytes(data[12:16], "little")
    header = json.loads(data[20:20 + json_len])
    view = header["bufferViews"][header["images"][0]["bufferView"]]
    start = 28 + json_len + view.get("byteOffset", 0)
    data[start:start + view["byteLength"]] = b"\0" * view["byteLength"]
    (tmp_path / "box.glb").write_bytes(bytes(data))
    scene = write_scene(tmp_path, mesh="box.glb")
    out = tmp_path / "out"
    line = refused(capsys, ["render", str(scene), "--out", str(out)], tmp_path, out)
    assert line == (f"camloop: {scene}: meshes[0].path: {tmp_path / 'box.glb'}: embedded texture image 0: cannot "
                    "be decoded (not an image format Pillow reads); render with --allow-missing-textures to go "
                    "on without it")


@pytest.mark.render
def test_allow_missing_textures_renders_without_it_and_records_the_option(tmp_path):
    write_textured_box(tmp_path)
    (tmp_path / "material_0.png").unlink()
    scene = write_scene(tmp_path, mesh="box.obj")
    out = tmp_path / "out"
    assert main(["render", str(scene), "--out", str(out), "--no-video", "--allow-missing-textures"]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["render_options"]["allow_missing_textures"] is True
    assert len(list((out / "rgb").glob("*.png"))) == 2
