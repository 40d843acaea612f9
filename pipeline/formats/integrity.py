"""Integrity of a sequence folder: every frame PNG intact, and every file its manifest.json lists present
with its sha256 -- the strict reader's last checks (:func:`pipeline.formats.sequence.read_sequence`) and
``camloop verify`` (:func:`verify_sequence`).

A PNG is checked by walking its chunks (:func:`pipeline.formats.io.png_problem`: CRC-32 of every chunk,
IEND present), which catches a truncated or altered file at a fraction of a decode's cost; a file the
manifest lists is checked by its sha256, which catches any change. Both read each file once.
"""
from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from pipeline.errors import CamloopError
from pipeline.formats.io import check_png_bytes, png_problem, read_file_bytes, read_json_object

MANIFEST = "manifest.json"
_SHA256 = re.compile(r"[0-9a-f]{64}")
_FRAME = re.compile(r"(?P<folder>[^/]+)/(?P<index>\d{6})\.png")
_SHA_DIFFERS = "sha256 differs from manifest.json (the file changed after camloop wrote it)"
MAX_LISTED_PROBLEMS = 20
"""`camloop verify` prints at most this many problems, then the summary."""


class Problem(NamedTuple):
    """One thing wrong with a sequence folder: ``rel`` (the file, relative to the folder; "" for a
    problem of the whole folder) and what is wrong."""

    rel: str
    message: str

    def line(self, root: str | os.PathLike) -> str:
        """``root/rel: message`` (``message`` alone without a file)."""
        return f"{Path(root) / self.rel}: {self.message}" if self.rel else self.message


# --------------------------------------------------------------------------------------------
# manifest.json fields
# --------------------------------------------------------------------------------------------
def manifest_files(manifest: dict, manifest_path: Path) -> dict[str, str]:
    """manifest.json ``files``: relative path -> sha256, each path inside the folder.

    Raises
    ------
    CamloopError
        Naming manifest.json and ``files``: not an object, a path outside the folder, a value that is
        not 64 lowercase hex digits.
    """
    files = manifest.get("files")
    if not isinstance(files, dict):
        raise CamloopError(f"must be an object of file -> sha256, got {type(files).__name__}",
                           file=str(manifest_path), field="files")
    for rel, digest in files.items():
        if not _inside(rel):
            raise CamloopError(f"{rel!r} is not a path inside the sequence folder", file=str(manifest_path),
                               field="files")
        if not isinstance(digest, str) or not _SHA256.fullmatch(digest):
            raise CamloopError(f"{rel}: not a sha256 (64 hex digits), got {str(digest)[:80]!r}",
                               file=str(manifest_path), field="files")
    return files


def manifest_frames(manifest: dict, manifest_path: Path) -> int:
    """manifest.json ``frames``: an integer >= 0 (CamloopError naming the file and the key)."""
    frames = manifest.get("frames")
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 0:
        raise CamloopError(f"must be an integer >= 0, got {str(frames)[:80]!r}", file=str(manifest_path),
                           field="frames")
    return frames


def _inside(rel: object) -> bool:
    if not isinstance(rel, str) or not rel or rel.startswith("/") or "\\" in rel or "\0" in rel:
        return False
    return all(part not in ("", ".", "..") for part in rel.split("/"))


def relative(root: Path, path: Path) -> str | None:
    """``path`` relative to ``root`` as a "/"-separated string; None when it is not inside."""
    try:
        return path.relative_to(root).as_posix()
    except ValueError:
        return None


# --------------------------------------------------------------------------------------------
# One file
# --------------------------------------------------------------------------------------------
def file_problem(path: Path, sha256: str | None = None, png: bool = False) -> str | None:
    """What is wrong with one file, or None: missing, not a file, a corrupt PNG (``png``), bytes whose
    sha256 differs from ``sha256`` (when given)."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except FileNotFoundError:
        return "missing" + (" (listed in manifest.json)" if sha256 else "")
    except IsADirectoryError:
        return "is a folder, not a file"
    if png:
        problem = png_problem(data)
        if problem is not None:
            return f"corrupt PNG: {problem}"
    if sha256 is not None and hashlib.sha256(data).hexdigest() != sha256:
        return _SHA_DIFFERS
    return None


def check_frame_file(path: Path, kind: str, size: tuple[int, int], size_source: str, listed_in: str,
                     digest: bool) -> str | None:
    """Check a frame PNG from its bytes: present, intact, the bit depth and channels of ``kind`` ("rgb" or
    "depth"), ``size`` ``(width, height)`` (``size_source`` and ``listed_in`` name where they come from
    in the messages). Returns the bytes' sha256 when ``digest`` (else None), so a manifest check need not
    read the file again. CamloopError naming the file."""
    if not path.is_file():
        raise CamloopError(f"missing frame file (listed in {listed_in})", file=str(path))
    data = read_file_bytes(path)
    width, height, bits, channels = check_png_bytes(data, path)
    if kind == "depth" and (bits != 16 or channels != 1):
        raise CamloopError(
            f"depth PNG must be 16-bit single channel, got {bits}-bit with {channels} channel(s)", file=str(path))
    if kind == "rgb" and (bits != 8 or channels not in (1, 3, 4)):
        raise CamloopError(
            f"colour PNG must be 8-bit grey/RGB/RGBA, got {bits}-bit with {channels} channel(s)", file=str(path))
    if (width, height) != size:
        raise CamloopError(f"image is {width}x{height} but {size_source} says {size[0]}x{size[1]}", file=str(path))
    return hashlib.sha256(data).hexdigest() if digest else None


# --------------------------------------------------------------------------------------------
# The strict reader's last check
# --------------------------------------------------------------------------------------------
def check_against_manifest(root: Path, manifest: dict, frames: int, text_files: Iterable[Path],
                           frame_digests: dict[Path, str]) -> None:
    """A camloop sequence's files against its manifest: the frame count, every file the reader uses
    listed, and every listed file that is present with its sha256 (PNGs also intact). A listed file the
    reader does not use may be missing (camera.json when the intrinsics are given, the video).

    Parameters
    ----------
    root : Path
        The sequence folder.
    manifest : dict
        Its manifest.json (format camloop-rgbd-sequence).
    frames : int
        Frames the reader found (associations.txt rows).
    text_files : iterable of Path
        The other files the reader reads (groundtruth.txt, associations.txt, camera.json).
    frame_digests : dict of Path -> str
        sha256 of every frame PNG the reader read and checked (so none is read twice).

    Raises
    ------
    CamloopError
        The first problem, one line naming the file and the value.
    """
    manifest_path = root / MANIFEST
    listed = manifest_files(manifest, manifest_path)
    count = manifest_frames(manifest, manifest_path)
    if count != frames:
        raise CamloopError(f"says {count}, but the sequence lists {frames} frames", file=str(manifest_path),
                           field="frames")
    for path in [*text_files, *frame_digests]:
        if relative(root, path) not in listed:
            raise CamloopError("not listed in manifest.json (camloop did not write it there)", file=str(path))
    known = {relative(root, path): digest for path, digest in frame_digests.items()}
    for rel, digest in listed.items():
        if rel in known:
            problem = None if known[rel] == digest else _SHA_DIFFERS
        elif not (root / rel).exists() and not (root / rel).is_symlink():
            problem = None  # not needed by the reader (that one is missing is `camloop verify`'s to say)
        else:
            problem = file_problem(root / rel, digest, png=rel.endswith(".png"))
        if problem is not None:
            raise CamloopError(problem, file=str(root / rel))


# --------------------------------------------------------------------------------------------
# camloop verify
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Verification:
    """What `camloop verify` found.

    Attributes
    ----------
    root : Path
        The folder, as given.
    frames : int or None
        manifest.json's frame count (None without a readable manifest).
    files_checked : int
        Files the manifest lists (each checked for presence and sha256).
    problems : tuple of Problem
        Everything wrong, in a stable order; empty when the folder matches its manifest.
    """

    root: Path
    frames: int | None
    files_checked: int
    problems: tuple[Problem, ...]

    @property
    def ok(self) -> bool:
        return not self.problems


def verify_sequence(seq_dir: str | os.PathLike) -> Verification:
    """Check a sequence folder against its manifest.json.

    Every listed file is present with its sha256 (PNGs also intact); the manifest's frame count matches
    the frames it lists; nothing camloop writes in such a sequence is missing from the list (the text
    files, camera.json, transforms.json, every frame of rgb/ and depth/, depth_gt/ and depth_raw/ when
    camera.json has them, the channel files of the manifest's ``channels``, the stereo pair's and the row
    poses when camera.json has ``stereo`` / ``rolling_shutter``, scene.yaml and flythrough.mp4
    when the manifest records them). A folder that passes is then opened as compare and reconstruct
    open it (the strict reader).

    Raises
    ------
    CamloopError
        ``seq_dir`` is not a folder.
    """
    from pipeline.formats.sequence import FORMAT_NAME, FORMAT_VERSION, read_sequence

    root = Path(seq_dir)
    if not root.is_dir():
        raise CamloopError("not a sequence folder (no such folder)", file=str(root))
    manifest_path = root / MANIFEST
    if not manifest_path.is_file():
        why = ("an unfinished render: run camloop render --resume to finish it" if (root / ".camloop-job.json").exists()
               else "not a finished camloop sequence")
        return Verification(root, None, 0, (Problem(MANIFEST, f"missing ({why})"),))
    try:
        manifest = read_json_object(manifest_path)
        if manifest.get("format") != FORMAT_NAME:
            raise CamloopError(f"is not a camloop sequence manifest (format {str(manifest.get('format'))[:80]!r})",
                               file=str(manifest_path))
        version = manifest.get("format_version")
        if version != FORMAT_VERSION:
            raise CamloopError(f"this camloop reads version {FORMAT_VERSION}, got {str(version)[:80]!r}",
                               file=str(manifest_path), field="format_version")
        frames = manifest_frames(manifest, manifest_path)
        listed = manifest_files(manifest, manifest_path)
    except CamloopError as err:
        return Verification(root, None, 0, (Problem("", str(err)),))

    problems = [Problem(rel, p) for rel, digest in listed.items()
                if (p := file_problem(root / rel, digest, png=rel.endswith(".png"))) is not None]
    problems += _completeness(root, manifest, frames, listed)
    try:  # what compare and reconstruct would refuse (poses, quaternions, timestamps, sizes), unless said
        read_sequence(root)
    except CamloopError as err:
        rel = relative(root.resolve(), Path(err.file)) if err.file else None
        found = Problem(rel, f"{err.field}: {err.message}" if err.field else err.message) if rel is not None \
            else Problem("", str(err))
        if found not in problems:
            problems.append(found)
    return Verification(root, frames, len(listed), tuple(problems))


def _completeness(root: Path, manifest: dict, frames: int, listed: dict[str, str]) -> Iterator[Problem]:
    """Files camloop writes in this sequence that the manifest does not list, and frames listed beyond
    its frame count."""
    expected = _expected_files(root, manifest, frames, listed)
    for rel in sorted(expected - set(listed)):
        yield Problem(rel, "not listed in manifest.json" if (root / rel).exists()
                      else "missing (camloop writes it in every sequence of this kind)")
    frame_folders = {rel.split("/")[0] for rel in expected if _FRAME.fullmatch(rel)}
    for rel in sorted(listed):
        match = _FRAME.fullmatch(rel)
        if match and match["folder"] in frame_folders and int(match["index"]) >= frames:
            yield Problem(rel, f"listed in manifest.json beyond its frame count (frames: {frames})")


def _capture_files(camera: dict | None, frames: int) -> set[str]:
    """The files camera.json's ``stereo`` and ``rolling_shutter`` blocks say the sequence has."""
    from pipeline.formats.channels import CHANNELS
    from pipeline.formats.stereo import stereo_files

    out: set[str] = set()
    stereo = (camera or {}).get("stereo")
    if isinstance(stereo, dict):
        channels = stereo.get("right_channels", [])
        if isinstance(channels, list) and all(c in CHANNELS for c in channels):
            out |= set(stereo_files(frames, channels))
    rolling = (camera or {}).get("rolling_shutter")
    if isinstance(rolling, dict):
        folder = rolling.get("row_poses_dir")
        if isinstance(folder, str) and _inside(folder):
            out |= {f"{folder}/{i:06d}.txt" for i in range(frames)}
    return out


def _expected_files(root: Path, manifest: dict, frames: int, listed: dict[str, str]) -> set[str]:
    from pipeline.formats.channels import CHANNELS, channel_files
    from pipeline.formats.sequence import DEPTH_DIR, DEPTH_RAW_DIR, RGB_DIR

    expected = {"rgb.txt", "depth.txt", "groundtruth.txt", "associations.txt", "camera.json", "transforms.json"}
    folders = [RGB_DIR, DEPTH_DIR]
    camera = None
    if "camera.json" in listed and file_problem(root / "camera.json", listed["camera.json"]) is None:
        try:
            camera = read_json_object(root / "camera.json")
        except CamloopError:
            camera = None
    if camera is not None:
        if isinstance(camera.get("depth_gt_dir"), str) and _inside(camera["depth_gt_dir"]):
            folders.append(camera["depth_gt_dir"])
        sensor = camera.get("depth_sensor")
        if isinstance(sensor, dict):
            raw = sensor.get("depth_raw_dir", DEPTH_RAW_DIR)
            folders.append(raw if isinstance(raw, str) and _inside(raw) else DEPTH_RAW_DIR)
    expected |= {f"{folder}/{i:06d}.png" for folder in folders for i in range(frames)}
    channels = manifest.get("channels")
    if isinstance(channels, list) and all(c in CHANNELS for c in channels):
        expected |= set(channel_files(channels, frames))
    expected |= _capture_files(camera, frames)
    if manifest.get("scene_file") is not None:
        expected.add("scene.yaml")
    options = manifest.get("render_options")
    if isinstance(options, dict) and options.get("video") is True:
        expected.add("flythrough.mp4")
    return expected
