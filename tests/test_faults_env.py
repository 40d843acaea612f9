"""The fault suite of the environment and of strict reading (issue 10; README "Exit codes").

Each test runs a command in-process (``pipeline.cli.main.main``) against a real fault -- a tiny tmpfs
that is full or read-only (we mount it as root; the tests skip cleanly where mount is not permitted), an
injected ``OSError`` (permission denied: root ignores file modes), a path through a regular file, a
symbolic link, a corrupt job file, or a sequence edited after camloop wrote it -- and asserts the exit
code, the one line on stderr, and that nothing outside the command's own files changed (a snapshot of
the folder tree with the sha256 of every file, before and after).
"""
from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli.main import main
from pipeline.errors import EXIT_INTERNAL, INTERNAL_ERROR_LINE, CamloopError, environment_error
from pipeline.formats import io as fio
from pipeline.formats import sequence, tum, video
from pipeline.formats.integrity import verify_sequence
from pipeline.geometry.camera import Intrinsics

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "assets" / "default" / "scene.yaml"
SMALL = ["--width", "64", "--height", "48"]


# --------------------------------------------------------------------------------------------- helpers

def snapshot(root: Path) -> dict[str, str]:
    """Every entry under ``root``: relative path -> sha256 of a file, "dir", or "link -> target"."""
    out: dict[str, str] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            path = Path(dirpath) / name
            rel = path.relative_to(root).as_posix()
            if path.is_symlink():
                out[rel] = f"link -> {os.readlink(path)}"
            elif path.is_dir():
                out[rel] = "dir"
            else:
                out[rel] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def changed_outside(before: dict[str, str], after: dict[str, str], *own: str) -> list[str]:
    """Entries that changed (added, removed, other bytes) and are not ``own`` or inside it."""
    changed = {k for k in before.keys() | after.keys() if before.get(k) != after.get(k)}
    return sorted(k for k in changed if not any(k == o or k.startswith(o + "/") for o in own))


def one_line(capsys) -> str:
    """stderr of the command, asserted to be exactly one "camloop: ..." line; returns it."""
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("camloop: "), err
    assert "Traceback" not in err
    return err.rstrip("\n")


def run(capsys, root: Path, argv: list[str], *own: str) -> tuple[int, str]:
    """main(argv) with ``root`` snapshotted around it; asserts only ``own`` (relative to root) changed."""
    capsys.readouterr()
    before = snapshot(root)
    code = main([str(a) for a in argv])
    line = one_line(capsys)
    assert changed_outside(before, snapshot(root), *own) == []
    return code, line


def _mount(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["mount", *args], capture_output=True, text=True)


@contextmanager
def tmpfs(folder: Path, size: str = "2m") -> Iterator[Path]:
    """A tmpfs of ``size`` mounted on ``folder`` (created), unmounted afterwards; skips the test when
    mounting is not permitted here (not root, no mount, a container without CAP_SYS_ADMIN)."""
    if os.name != "posix" or os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")
    folder.mkdir(parents=True, exist_ok=True)
    result = _mount("-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder))
    if result.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {result.stderr.strip()}")
    try:
        yield folder
    finally:
        if subprocess.run(["umount", str(folder)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(folder)], capture_output=True)


def remount(folder: Path, options: str) -> None:
    result = _mount("-o", f"remount,{options}", str(folder))
    assert result.returncode == 0, result.stderr


def fill(folder: Path, leave: int = 0) -> Path:
    """Fill the file system of ``folder`` with one file until at most ``leave`` bytes are free."""
    filler = folder / "filler.bin"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        for chunk in (1 << 16, 4096):
            while shutil.disk_usage(folder).free > leave + chunk - 1:
                try:
                    os.write(fd, b"\0" * chunk)
                except OSError:
                    break
    finally:
        os.close(fd)
    return filler


def render(out: Path, *extra: str) -> int:
    return main(["render", str(SCENE), "--out", str(out), *SMALL, *extra])


@pytest.fixture(scope="module")
def rendered(tmp_path_factory) -> Path:
    """A real 6-frame render of the default scene (64 x 48, with its video); tests copy it."""
    out = tmp_path_factory.mktemp("rendered") / "seq"
    assert render(out, "--frames", "6") == 0
    return out


def synthetic_sequence(root: Path, n: int = 6) -> Path:
    """A camloop sequence written by SequenceWriter (random frames, no scene): for the reader's refusals."""
    intr = Intrinsics(40, 30, 35.0, 35.0, 19.5, 14.5)
    rng = np.random.default_rng(5)
    writer = sequence.SequenceWriter(root, intr)
    for i in range(n):
        writer.write_frame(i, rng.integers(0, 256, (30, 40, 3), dtype=np.uint8), rng.uniform(0.5, 3.0, (30, 40)))
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 0, 3] = np.arange(n) * 0.1
    angle = np.arange(n) * 0.3
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = np.cos(angle), -np.sin(angle), np.sin(angle), np.cos(angle)
    writer.finish(np.arange(n) / 30.0, T, seed=0)
    return root


# ------------------------------------------------------------------------------------- exit codes

def test_an_internal_error_prints_its_traceback_then_one_line_and_exits_70(monkeypatch, capsys):
    def broken(args):
        raise RuntimeError("an invariant broke")

    monkeypatch.setattr("pipeline.cli.verify.run", broken)
    assert main(["verify", "seq"]) == EXIT_INTERNAL == 70
    err = capsys.readouterr().err
    assert "Traceback" in err and "RuntimeError: an invariant broke" in err
    assert err.endswith(INTERNAL_ERROR_LINE + "\n")


def test_an_oserror_without_a_path_names_the_commands_output_and_how_to_resume(monkeypatch, capsys):
    def full(args):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr("pipeline.cli.render.run", full)
    assert main(["render", "scene.yaml", "--out", "outputs/seq"]) == 2
    assert one_line(capsys) == ("camloop: outputs/seq: No space left on device while writing; "
                                "free space, then run again with --resume")


def test_memory_error_is_one_line_exit_2(monkeypatch, capsys):
    def hungry(args):
        raise MemoryError

    monkeypatch.setattr("pipeline.cli.reconstruct.run", hungry)
    assert main(["reconstruct", "seq"]) == 2
    assert "out of memory" in one_line(capsys)


def test_environment_error_names_path_reason_and_hint():
    err = environment_error(OSError(errno.EROFS, os.strerror(errno.EROFS), "/data/seq"), hint="do X")
    assert isinstance(err, CamloopError)
    assert str(err) == "/data/seq: Read-only file system while writing; do X"
    err = environment_error(PermissionError(errno.EACCES, "Permission denied"), "a/b.png", action="reading")
    assert str(err).startswith("a/b.png: Permission denied while reading; check the permissions")


# ------------------------------------------------------------------------------------- full disk

@pytest.mark.render
@pytest.mark.slow
def test_render_on_a_full_disk_is_one_line_and_resume_after_freeing_space_finishes_it(tmp_path, capsys):
    with tmpfs(tmp_path / "disk", "160k") as disk:
        code, line = run(capsys, tmp_path, ["render", SCENE, "--out", disk / "seq", *SMALL, "--frames", "30"],
                         "disk/seq")
        assert code == 2
        assert "No space left on device while writing; free space, then run again with --resume" in line
        assert f"{disk / 'seq'}/" in line   # names the file it was writing
        remount(disk, "size=8m")
        assert render(disk / "seq", "--frames", "30", "--resume") == 0
        assert render(tmp_path / "reference", "--frames", "30") == 0
        assert snapshot(disk / "seq") == snapshot(tmp_path / "reference")  # byte-identical, nothing left over


def test_a_video_that_does_not_fit_is_no_space_left_and_leaves_no_file(tmp_path):
    rng = np.random.default_rng(0)
    frames = [(rng.integers(0, 256, (48, 64, 3), dtype=np.uint8), rng.uniform(0.5, 3, (48, 64))) for _ in range(30)]
    with tmpfs(tmp_path / "disk", "1m") as disk:
        fill(disk, leave=16 << 10)
        before = snapshot(disk)
        with pytest.raises(OSError) as info:
            video.write_flythrough(disk / "flythrough.mp4", iter(frames), fps=30.0)
        assert info.value.errno == errno.ENOSPC and info.value.filename == str(disk / "flythrough.mp4")
        assert snapshot(disk) == before   # no truncated video, no temp file


@pytest.mark.render
def test_compare_on_a_full_disk_is_one_line(rendered, tmp_path, capsys):
    seq = tmp_path / "seq"
    shutil.copytree(rendered, seq)
    with tmpfs(tmp_path / "disk", "1m") as disk:
        fill(disk)
        code, line = run(capsys, tmp_path, ["compare", seq, "--out", disk / "report", "--pictures", "1"],
                         "disk/report")
        assert code == 2
        assert line.startswith(f"camloop: {disk / 'report'}")  # the report folder or a file in it
        assert line.endswith("No space left on device while writing; free space, then run again")


@pytest.mark.render
def test_reconstruct_on_a_full_disk_is_one_line(rendered, tmp_path, capsys):
    seq = tmp_path / "seq"
    shutil.copytree(rendered, seq)
    with tmpfs(tmp_path / "disk", "1m") as disk:
        fill(disk)
        code, line = run(capsys, tmp_path, ["reconstruct", seq, "--out", disk / "recon", "--voxel", "0.05",
                                            "--no-eval"], "disk/recon")
        assert code == 2
        assert line.startswith(f"camloop: {disk / 'recon'}")  # the folder or a file in it
        assert line.endswith("No space left on device while writing; free space, then run again with --overwrite")


# ------------------------------------------------------------------------------ read-only, permissions

@pytest.mark.slow
def test_render_into_a_read_only_file_system_is_one_line_and_writes_nothing(tmp_path, capsys):
    with tmpfs(tmp_path / "disk") as disk:
        remount(disk, "ro")
        code, line = run(capsys, tmp_path, ["render", SCENE, "--out", disk / "seq", *SMALL, "--frames", "2"])
        assert code == 2
        assert line == (f"camloop: {disk / 'seq'}: Read-only file system while writing; remount it read-write "
                        "or choose another folder, then run again with --resume")


@pytest.mark.render
@pytest.mark.parametrize("command", ["compare", "reconstruct"])
def test_compare_and_reconstruct_of_a_sequence_on_a_read_only_file_system_are_one_line(
        rendered, tmp_path, capsys, command):
    with tmpfs(tmp_path / "disk", "8m") as disk:
        shutil.copytree(rendered, disk / "seq")
        remount(disk, "ro")
        extra = ["--pictures", "0"] if command == "compare" else ["--voxel", "0.05", "--no-eval"]
        code, line = run(capsys, tmp_path, [command, disk / "seq", *extra])
        assert code == 2
        folder = "compare" if command == "compare" else "reconstruction"
        assert line.startswith(f"camloop: {disk / 'seq' / folder}")
        assert "Read-only file system while writing; remount it read-write or choose another folder" in line


def _deny_writes(monkeypatch) -> None:
    """Every atomic write fails as a folder without write permission makes it fail (root ignores modes)."""
    real_open = open

    def guarded_open(file, mode="r", *args, **kwargs):
        if any(c in mode for c in "wax+"):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(file))
        return real_open(file, mode, *args, **kwargs)

    monkeypatch.setattr(fio, "open", guarded_open, raising=False)


def test_permission_denied_for_render_names_the_file_being_written(tmp_path, monkeypatch, capsys):
    _deny_writes(monkeypatch)
    code, line = run(capsys, tmp_path, ["render", SCENE, "--out", tmp_path / "seq", *SMALL, "--frames", "2"], "seq")
    assert code == 2
    assert line.startswith(f"camloop: {tmp_path / 'seq'}/")   # the target, not the hidden temp file
    assert line.endswith("Permission denied; check the permissions of the path (or choose another folder), "
                         "then run again with --resume")
    assert not any(p.name.startswith(".") and ".tmp-" in p.name for p in tmp_path.rglob("*"))


def test_permission_denied_for_reconstruct_is_one_line(tmp_path, monkeypatch, capsys):
    seq = synthetic_sequence(tmp_path / "seq")
    _deny_writes(monkeypatch)
    code, line = run(capsys, tmp_path, ["reconstruct", seq, "--out", tmp_path / "recon", "--voxel", "0.05",
                                        "--method", "points", "--no-eval"], "recon")
    assert code == 2 and line.startswith(f"camloop: {tmp_path / 'recon'}/") and "Permission denied" in line


# ------------------------------------------------------------------------- paths that cannot be folders

def test_out_under_a_regular_file_is_one_line_for_render_and_reconstruct(tmp_path, capsys):
    (tmp_path / "out.txt").write_text("my notes\n")
    code, line = run(capsys, tmp_path, ["render", SCENE, "--out", tmp_path / "out.txt" / "seq", *SMALL])
    assert code == 2 and str(tmp_path / "out.txt") in line
    seq = synthetic_sequence(tmp_path / "seq")
    code, line = run(capsys, tmp_path, ["reconstruct", seq, "--out", tmp_path / "out.txt" / "r",
                                        "--method", "points", "--no-eval"])
    assert code == 2 and str(tmp_path / "out.txt") in line
    assert (tmp_path / "out.txt").read_text() == "my notes\n"


@pytest.mark.render
def test_compare_out_under_a_regular_file_is_one_line(rendered, tmp_path, capsys):
    seq = tmp_path / "seq"
    shutil.copytree(rendered, seq)
    (tmp_path / "out.txt").write_text("my notes\n")
    code, line = run(capsys, tmp_path, ["compare", seq, "--out", tmp_path / "out.txt" / "cmp", "--pictures", "0"])
    assert code == 2 and str(tmp_path / "out.txt") in line


@pytest.mark.render
def test_overwrite_through_a_symlink_is_one_line_and_deletes_nothing(rendered, tmp_path, capsys):
    target = tmp_path / "thesis"
    shutil.copytree(rendered, target)
    (target / "my_notes.txt").write_text("keep me\n")
    (tmp_path / "link").symlink_to(target, target_is_directory=True)
    code, line = run(capsys, tmp_path, ["render", SCENE, "--out", tmp_path / "link", *SMALL, "--frames", "2",
                                        "--overwrite"])
    assert code == 2 and "link" in line


def test_a_corrupt_job_file_with_resume_is_one_line_naming_it(tmp_path, capsys):
    out = tmp_path / "seq"
    out.mkdir()
    (out / ".camloop-job.json").write_text('{"frames": 3, "scene_sha')   # cut short by a crash
    code, line = run(capsys, tmp_path, ["render", SCENE, "--out", out, *SMALL, "--frames", "2", "--resume"])
    assert code == 2
    assert line.startswith(f"camloop: {out / '.camloop-job.json'}: not valid JSON")


# ------------------------------------------------------------------------------------- strict reading

def _drop_poses(seq: Path) -> str:
    lines = (seq / "groundtruth.txt").read_text().splitlines(keepends=True)
    del lines[3 + 4], lines[3 + 2]   # 3 header lines; frames 2 and 4
    (seq / "groundtruth.txt").write_text("".join(lines))
    return "groundtruth.txt: no pose for 2 of 6 frames (the first: depth/000002.png at t = 0.066667)"


def _non_unit_quaternion(seq: Path) -> str:
    lines = (seq / "groundtruth.txt").read_text().splitlines(keepends=True)
    fields = lines[3 + 3].split()
    fields[7] = f"{float(fields[7]) * 1.001:.9f}"
    lines[3 + 3] = " ".join(fields) + "\n"
    (seq / "groundtruth.txt").write_text("".join(lines))
    return "groundtruth.txt: line 7: quaternion (qx qy qz qw)"


def _repeated_timestamp(seq: Path) -> str:
    lines = (seq / "groundtruth.txt").read_text().splitlines(keepends=True)
    lines[3 + 2] = lines[3 + 1].split()[0] + " " + " ".join(lines[3 + 2].split()[1:]) + "\n"
    (seq / "groundtruth.txt").write_text("".join(lines))
    return "groundtruth.txt: line 6: timestamp 0.033333 is not after the previous line's 0.033333"


def _associations_out_of_order(seq: Path) -> str:
    lines = (seq / "associations.txt").read_text().splitlines(keepends=True)
    lines[1], lines[2] = lines[2], lines[1]
    (seq / "associations.txt").write_text("".join(lines))
    return "associations.txt: line 3: rgb timestamp 0.033333 is not after the previous line's 0.066667"


def _truncated_png(seq: Path) -> str:
    path = seq / "rgb" / "000003.png"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    return "rgb/000003.png: corrupt PNG: truncated"


def _changed_png_byte(seq: Path) -> str:
    path = seq / "depth" / "000002.png"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x10
    path.write_bytes(bytes(data))
    return "depth/000002.png: corrupt PNG: CRC mismatch in the 'IDAT' chunk"


def _edit_manifest(seq: Path, edit) -> None:
    manifest = json.loads((seq / "manifest.json").read_text())
    edit(manifest)
    (seq / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")


def _manifest_frame_count(seq: Path) -> str:
    _edit_manifest(seq, lambda m: m.update(frames=5))
    return "manifest.json: frames: says 5, but the sequence lists 6 frames"


def _manifest_checksum(seq: Path) -> str:
    _edit_manifest(seq, lambda m: m["files"].update({"rgb/000001.png": "0" * 64}))
    return "rgb/000001.png: sha256 differs from manifest.json"


def _edited_unused_file(seq: Path) -> str:
    (seq / "transforms.json").write_text((seq / "transforms.json").read_text().replace("1", "2", 1))
    return "transforms.json: sha256 differs from manifest.json"


def _unlisted_frame(seq: Path) -> str:
    _edit_manifest(seq, lambda m: m["files"].pop("depth/000005.png"))
    return "depth/000005.png: not listed in manifest.json"


REFUSALS = {f.__name__.lstrip("_"): f for f in (
    _drop_poses, _non_unit_quaternion, _repeated_timestamp, _associations_out_of_order, _truncated_png,
    _changed_png_byte, _manifest_frame_count, _manifest_checksum, _edited_unused_file, _unlisted_frame)}
COMMANDS = {"compare": ["--pictures", "0"], "reconstruct": ["--voxel", "0.05", "--method", "points", "--no-eval"]}


@pytest.mark.slow
@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("refusal", REFUSALS)
def test_compare_and_reconstruct_refuse_a_sequence_that_is_not_what_camloop_wrote(tmp_path, capsys, refusal,
                                                                                   command):
    seq = synthetic_sequence(tmp_path / "seq")
    sequence.read_sequence(seq)   # the sequence as written reads
    expected = REFUSALS[refusal](seq)
    code, line = run(capsys, tmp_path, [command, seq, *COMMANDS[command]])
    assert code == 2
    assert line.startswith(f"camloop: {seq.resolve() / expected.split(':')[0]}: ")
    assert expected in line


def test_verify_lists_each_problem_then_a_summary_and_exits_2(tmp_path, capsys):
    seq = synthetic_sequence(tmp_path / "seq")
    assert main(["verify", str(seq)]) == 0
    assert capsys.readouterr().err == f"camloop verify: {seq}: ok (6 frames, 18 files match manifest.json)\n"
    _truncated_png(seq)
    _manifest_checksum(seq)
    (seq / "camera.json").unlink()
    before = snapshot(tmp_path)
    assert main(["verify", str(seq)]) == 2
    assert snapshot(tmp_path) == before
    lines = capsys.readouterr().err.splitlines()
    assert lines == [
        f"camloop: {seq}/camera.json: missing (listed in manifest.json)",
        f"camloop: {seq}/rgb/000001.png: sha256 differs from manifest.json (the file changed after camloop wrote it)",
        f"camloop: {seq}/rgb/000003.png: corrupt PNG: truncated: the 'IDAT' chunk at byte 33 ends past the "
        f"file's {(seq / 'rgb' / '000003.png').stat().st_size} bytes",
        f"camloop: {seq.resolve()}/camera.json: missing; pass the camera intrinsics for a folder without it",
        f"camloop verify: {seq}: 4 problems (6 frames, 18 files listed in manifest.json)",
    ]


def test_verify_shows_the_first_20_problems(tmp_path, capsys):
    seq = synthetic_sequence(tmp_path / "seq", n=12)
    for path in sorted((seq / "rgb").glob("*.png")) + sorted((seq / "depth").glob("*.png")):
        path.write_bytes(path.read_bytes() + b"x")   # bytes after IEND: an intact PNG, another sha256
    assert main(["verify", str(seq)]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 21 and all("sha256 differs" in line for line in lines[:20])
    assert lines[20] == (f"camloop verify: {seq}: 24 problems, the first 20 above "
                         "(12 frames, 30 files listed in manifest.json)")


def test_verify_of_an_unfinished_render_and_of_a_non_folder(tmp_path, capsys):
    (tmp_path / "job").mkdir()
    (tmp_path / "job" / ".camloop-job.json").write_text("{}")
    assert main(["verify", str(tmp_path / "job")]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"camloop: {tmp_path}/job/manifest.json: missing (an unfinished render: run camloop render --resume to "
        "finish it)", f"camloop verify: {tmp_path}/job: 1 problem"]
    assert main(["verify", str(tmp_path / "nowhere")]) == 2
    assert one_line(capsys) == f"camloop: {tmp_path}/nowhere: not a sequence folder (no such folder)"


def test_verify_counts_frames_missing_from_the_manifest_and_beyond_its_count(tmp_path):
    seq = synthetic_sequence(tmp_path / "seq")
    _edit_manifest(seq, lambda m: m.update(frames=7))
    problems = [p.rel for p in verify_sequence(seq).problems]
    assert problems[:2] == ["depth/000006.png", "rgb/000006.png"] and problems[2] == "manifest.json"
    _edit_manifest(seq, lambda m: m.update(frames=5))
    problems = [(p.rel, p.message) for p in verify_sequence(seq).problems]
    assert ("rgb/000005.png", "listed in manifest.json beyond its frame count (frames: 5)") in problems


def test_a_tum_folder_without_manifest_still_gets_its_pngs_checked(tmp_path, capsys):
    seq = synthetic_sequence(tmp_path / "seq")
    (seq / "manifest.json").unlink()
    camera = tmp_path / "camera.json"
    shutil.move(seq / "camera.json", camera)
    assert len(sequence.read_sequence(seq, intrinsics=Intrinsics.from_dict(json.loads(camera.read_text())))) == 6
    expected = _truncated_png(seq)
    code, line = run(capsys, tmp_path, ["reconstruct", seq, "--intrinsics", camera, "--method", "points",
                                        "--no-eval"])
    assert code == 2 and expected in line


# ----------------------------------------------------------------------------- the checks themselves

@pytest.mark.parametrize("decimals, off, accepted", [(9, 0.0, True), (9, 5e-9, False), (4, 0.0, True),
                                                     (4, 5e-4, False), (6, 0.0, True), (6, 5e-6, False)])
def test_quaternions_must_be_unit_within_their_decimals_rounding(tmp_path, decimals, off, accepted):
    q = np.array([0.2, -0.4, 0.1, 0.0])
    q[3] = np.sqrt(1 - np.sum(q[:3] ** 2))
    q = q * (1 + off)
    path = tmp_path / "groundtruth.txt"
    path.write_text("0.0 1 2 3 " + " ".join(f"{v:.{decimals}f}" for v in q) + "\n")
    if accepted:
        tum.read_groundtruth(path)
    else:
        with pytest.raises(CamloopError, match=r"groundtruth.txt: line 1: quaternion .* is not unit"):
            tum.read_groundtruth(path)


def test_png_problem_finds_truncation_changed_bytes_and_a_missing_end(tmp_path):
    data = fio.encode_png(np.random.default_rng(1).integers(0, 256, (30, 40, 3), dtype=np.uint8))
    assert fio.png_problem(data) is None and fio.png_problem(data + b"trailing") is None
    assert fio.png_problem(b"GIF89a") == "no PNG signature"
    for cut in (20, 40, len(data) - 12, len(data) - 1):
        assert "truncated" in fio.png_problem(data[:cut])
    changed = bytearray(data)
    changed[60] ^= 1
    assert "CRC mismatch" in fio.png_problem(bytes(changed))
    with pytest.raises(CamloopError, match="x.png: corrupt PNG: truncated"):
        fio.check_png_bytes(data[:-12], tmp_path / "x.png")


@pytest.mark.render
def test_a_real_render_reads_strictly_and_verifies(rendered, capsys):
    assert len(sequence.read_sequence(rendered)) == 6
    assert main(["verify", str(rendered)]) == 0
    assert capsys.readouterr().err.startswith(f"camloop verify: {rendered}: ok (6 frames, ")
