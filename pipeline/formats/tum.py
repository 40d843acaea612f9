"""TUM RGB-D text files: groundtruth.txt, rgb.txt / depth.txt, associations.txt.

Formats (https://cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats and its tools
``associate.py`` / ``evaluate_ate.py``), as docs/CONVENTIONS.md fixes them for camloop:

- ``groundtruth.txt``: ``"# ..."`` comment lines, then one pose per line
  ``t tx ty tz qx qy qz qw`` — ``T_world_cam`` of the colour camera (camera-to-world, OpenCV camera
  axes), quaternion **scalar last** as TUM writes it (the API is scalar first), unit and canonical
  (w >= 0). camloop writes t with 6 decimals and pose values with 9 (TUM's own files use 4), single
  spaces, no trailing space: evo and TUM's scripts split on whitespace, evo rejects anything else.
- ``rgb.txt`` / ``depth.txt``: ``"# timestamp filename"`` header lines, then ``t rgb/000000.png``.
- ``associations.txt``: ``t rgb/000000.png t depth/000000.png`` (the output of ``associate.py``).

Readers accept TUM's own files: comments, commas or tabs as separators (as ``associate.py`` does),
4-decimal quaternions that are unit only to their rounding (they are normalised). They refuse what
would silently mislead: a quaternion further from unit than its decimals' rounding allows, timestamps
that do not increase strictly, NaN or inf.
"""
from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from pipeline.errors import CamloopError
from pipeline.formats.io import atomic_write_text
from pipeline.geometry.rotations import matrix_from_quaternion, quaternion_from_matrix
from pipeline.geometry.transforms import check_rigid_transform

MAX_DIFFERENCE = 0.02
"""associate.py's default: largest |t_rgb - t_depth| (seconds) of an associated pair."""

GROUNDTRUTH_HEADER = (
    "# ground truth trajectory",
    "# T_world_cam of the colour camera: camera-to-world, OpenCV camera axes (x right, y down, z forward), metres",
    "# timestamp tx ty tz qx qy qz qw",
)
RGB_HEADER = ("# color images", "# timestamp filename")
DEPTH_HEADER = ("# depth maps", "# timestamp filename")


class Associations(NamedTuple):
    """Associated colour and depth frames (one row per frame pair), in rgb timestamp order."""

    rgb_timestamps: np.ndarray  # (N,) float64 seconds
    rgb_files: list[str]  # N paths relative to the sequence folder, e.g. "rgb/000000.png"
    depth_timestamps: np.ndarray  # (N,) float64 seconds
    depth_files: list[str]  # N paths relative to the sequence folder, e.g. "depth/000000.png"


# --------------------------------------------------------------------------------------------
# Number formatting
# --------------------------------------------------------------------------------------------
def _fmt(value: float, decimals: int) -> str:
    """Fixed-point text with ``decimals`` digits; never "-0.000" (a negative that rounds to zero)."""
    text = f"{value:.{decimals}f}"
    if text.startswith("-") and not text.strip("-0."):
        return text[1:]
    return text


def check_poses(T: np.ndarray, name: str = "T_world_cam") -> np.ndarray:
    """Validate rigid transforms (N, 4, 4), or one (4, 4) as N = 1 -> float64 (N, 4, 4)."""
    T = check_rigid_transform(T, name)
    if T.ndim == 2:
        T = T[None]
    if T.ndim != 3:
        raise ValueError(f"{name}: expected shape (N, 4, 4) or (4, 4), got {T.shape}")
    return T


def check_timestamps(timestamps: np.ndarray, n: int, name: str = "timestamps") -> np.ndarray:
    """Validate ``n`` finite timestamps (seconds) -> float64 (n,)."""
    t = np.asarray(timestamps, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"{name}: expected shape (N,), got shape {t.shape}")
    if t.shape[0] != n:
        raise ValueError(f"{name}: expected {n} values, got {t.shape[0]}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{name}: contains NaN or inf")
    return t


# --------------------------------------------------------------------------------------------
# groundtruth.txt
# --------------------------------------------------------------------------------------------
def format_groundtruth_lines(timestamps: np.ndarray, T_world_cam: np.ndarray) -> list[str]:
    """TUM ground-truth lines ``"t tx ty tz qx qy qz qw"`` for a batch of poses (no newline).

    Parameters
    ----------
    timestamps : (N,) float
        Seconds; written with 6 decimals.
    T_world_cam : (N, 4, 4) float
        Camera-to-world poses (OpenCV camera axes). Translation and quaternion written with
        9 decimals; quaternion scalar last (TUM), unit, canonical w >= 0.

    Returns
    -------
    list of N str
        Single spaces, no trailing space, never "-0.000000000".
    """
    T = check_poses(T_world_cam, "T_world_cam")
    t = check_timestamps(timestamps, T.shape[0])
    q_wxyz = quaternion_from_matrix(T[:, :3, :3])
    values = np.concatenate([T[:, :3, 3], q_wxyz[:, 1:], q_wxyz[:, :1]], axis=1)  # tx ty tz qx qy qz qw
    return [" ".join([_fmt(ti, 6)] + [_fmt(v, 9) for v in row]) for ti, row in zip(t.tolist(), values.tolist())]


def format_groundtruth_line(t: float, T_world_cam: np.ndarray) -> str:
    """One TUM ground-truth line ``"t tx ty tz qx qy qz qw"`` (see :func:`format_groundtruth_lines`).

    Parameters
    ----------
    t : float
        Timestamp, seconds (6 decimals).
    T_world_cam : (4, 4) float
        Camera-to-world pose (9 decimals; quaternion scalar last, canonical w >= 0).
    """
    T = np.asarray(T_world_cam, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"T_world_cam: expected shape (4, 4), got {T.shape}")
    return format_groundtruth_lines(np.array([t], dtype=np.float64), T[None])[0]


def write_groundtruth(
    path: str | os.PathLike,
    timestamps: np.ndarray,
    T_world_cam: np.ndarray,
    header: Sequence[str] = GROUNDTRUTH_HEADER,
) -> Path:
    """Write ``groundtruth.txt`` atomically: ``"# ..."`` header lines, then one pose per line.

    Parameters
    ----------
    path : str or PathLike
    timestamps : (N,) float
        Seconds.
    T_world_cam : (N, 4, 4) float
        Camera-to-world poses of the colour camera (OpenCV axes).
    header : sequence of str
        Comment lines (each must start with "#").
    """
    lines = _header_lines(header) + format_groundtruth_lines(timestamps, T_world_cam)
    return atomic_write_text(path, "\n".join(lines) + "\n")


def read_groundtruth(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM trajectory file (ours or TUM's own) -> ``(timestamps (N,), T_world_cam (N, 4, 4))``.

    Lines ``t tx ty tz qx qy qz qw`` (quaternion scalar last); comment lines (#) and blank lines are
    skipped; commas and tabs count as spaces. Quaternions must be unit within the rounding of the
    decimals they are written with (:func:`quaternion_tolerance`: 1e-9 for camloop's 9 decimals, 1e-4
    for TUM's 4) and are then normalised.

    Raises
    ------
    CamloopError
        Missing file, a line without 8 numbers, a zero or non-unit quaternion, timestamps that do not
        increase strictly, or no pose at all (message names the file and the line).
    """
    path = Path(path)
    rows = _read_rows(path, 8, "t tx ty tz qx qy qz qw")
    if not rows:
        raise CamloopError("no poses (expected lines 't tx ty tz qx qy qz qw')", file=str(path))
    numbers = _parse_floats(path, rows)
    timestamps = numbers[:, 0]
    q_xyzw = numbers[:, 4:8]
    norm = np.linalg.norm(q_xyzw, axis=1)
    if np.any(norm < 1e-6) or not np.all(np.isfinite(numbers)):
        k = int(np.argmax((norm < 1e-6) | ~np.all(np.isfinite(numbers), axis=1)))
        raise CamloopError(
            f"line {rows[k][0]}: quaternion must be finite and non-zero, got {q_xyzw[k].tolist()}", file=str(path)
        )
    _check_unit_quaternions(path, rows, norm)
    _check_increasing(path, rows, timestamps)
    q_wxyz = np.concatenate([q_xyzw[:, 3:], q_xyzw[:, :3]], axis=1) / norm[:, None]
    T = np.zeros((len(rows), 4, 4))
    T[:, :3, :3] = matrix_from_quaternion(q_wxyz)
    T[:, :3, 3] = numbers[:, 1:4]
    T[:, 3, 3] = 1.0
    return timestamps, T


def quaternion_tolerance(fields: Sequence[str]) -> float:
    """Largest | |q| - 1 | that rounding a unit quaternion to the decimals of ``fields`` can cause.

    Each of the 4 values is off by at most half a unit of its last decimal, so the norm by at most
    ``sqrt(4) * 0.5 * 10**-d = 10**-d`` with d the most decimals written (a "0" or "1" beside
    "0.707106781" is exact, not a 0-decimal rounding). Exponent notation counts as full precision.
    """
    decimals = 0
    for text in fields:
        lower = text.lower()
        if "e" in lower:
            decimals = max(decimals, 15)
        elif "." in lower:
            decimals = max(decimals, len(lower) - lower.index(".") - 1)
    return 10.0 ** -min(decimals, 15) * (1 + 1e-6) + 1e-15


def _check_unit_quaternions(path: Path, rows: list[tuple[int, list[str]]], norm: np.ndarray) -> None:
    for (number, fields), n in zip(rows, norm.tolist()):
        tol = quaternion_tolerance(fields[4:8])
        if abs(n - 1.0) > tol:
            raise CamloopError(
                f"line {number}: quaternion (qx qy qz qw) {' '.join(fields[4:8])} is not unit: norm {n:.12g}, "
                f"more than the {tol:.0e} its decimals' rounding allows", file=str(path))


def _check_increasing(path: Path, rows: list[tuple[int, list[str]]], t: np.ndarray, what: str = "timestamp",
                      column: int = 0) -> None:
    """Timestamps (field ``column`` of each row) must increase strictly, line after line: a repeated or
    earlier time is an edit or a collapsed clock, and associating frames by time would be ambiguous."""
    if t.size < 2:
        return
    bad = np.flatnonzero(~(np.diff(t) > 0))
    if bad.size:
        k = int(bad[0]) + 1
        raise CamloopError(
            f"line {rows[k][0]}: {what} {rows[k][1][column]} is not after the previous line's "
            f"{rows[k - 1][1][column]} (timestamps must increase strictly)", file=str(path))


# --------------------------------------------------------------------------------------------
# rgb.txt / depth.txt
# --------------------------------------------------------------------------------------------
def format_file_list_lines(timestamps: np.ndarray, files: Sequence[str]) -> list[str]:
    """Lines ``"t filename"`` (t with 6 decimals) for a TUM file list."""
    files = [str(f) for f in files]
    t = check_timestamps(timestamps, len(files))
    for f in files:
        if not f or any(c.isspace() for c in f):
            raise ValueError(f"files: names must be non-empty without whitespace, got {f!r}")
    return [f"{_fmt(ti, 6)} {f}" for ti, f in zip(t.tolist(), files)]


def write_file_list(
    path: str | os.PathLike, timestamps: np.ndarray, files: Sequence[str], header: Sequence[str] = RGB_HEADER
) -> Path:
    """Write a TUM ``rgb.txt`` / ``depth.txt`` atomically: header comments, then ``t rgb/000000.png``.

    Parameters
    ----------
    path : str or PathLike
    timestamps : (N,) float
        Seconds (6 decimals).
    files : sequence of N str
        Paths relative to the sequence folder, "/" separated.
    header : sequence of str
        Comment lines; :data:`RGB_HEADER` or :data:`DEPTH_HEADER`.
    """
    lines = _header_lines(header) + format_file_list_lines(timestamps, files)
    return atomic_write_text(path, "\n".join(lines) + "\n")


def write_rgb_list(path: str | os.PathLike, timestamps: np.ndarray, files: Sequence[str]) -> Path:
    """Write ``rgb.txt`` (header ``# color images`` / ``# timestamp filename``)."""
    return write_file_list(path, timestamps, files, RGB_HEADER)


def write_depth_list(path: str | os.PathLike, timestamps: np.ndarray, files: Sequence[str]) -> Path:
    """Write ``depth.txt`` (header ``# depth maps`` / ``# timestamp filename``)."""
    return write_file_list(path, timestamps, files, DEPTH_HEADER)


def read_file_list(path: str | os.PathLike) -> tuple[np.ndarray, list[str]]:
    """Read a TUM ``rgb.txt`` / ``depth.txt`` -> ``(timestamps (N,), files)``.

    ``files`` are as written (relative to the sequence folder). Lines with more than two fields keep
    the second one as the file (as associate.py's ``read_file_list`` keeps all extra fields).

    Raises
    ------
    CamloopError
        Missing file, a line without a timestamp and a file name, or a bad number.
    """
    path = Path(path)
    rows = _read_rows(path, 2, "t filename", at_least=True)
    timestamps = _parse_floats(path, [(n, fields[:1]) for n, fields in rows]).reshape(-1)
    _check_finite(path, rows, timestamps)
    _check_increasing(path, rows, timestamps)
    return timestamps, [fields[1] for _, fields in rows]


# --------------------------------------------------------------------------------------------
# associations.txt and associate.py
# --------------------------------------------------------------------------------------------
def format_association_lines(
    rgb_timestamps: np.ndarray, rgb_files: Sequence[str], depth_timestamps: np.ndarray, depth_files: Sequence[str]
) -> list[str]:
    """Lines ``"t rgb/000000.png t depth/000000.png"`` (associate.py's output form)."""
    if len(rgb_files) != len(depth_files):
        raise ValueError(f"depth_files: expected {len(rgb_files)} names (one per rgb file), got {len(depth_files)}")
    rgb = format_file_list_lines(rgb_timestamps, rgb_files)
    depth = format_file_list_lines(depth_timestamps, depth_files)
    return [f"{a} {b}" for a, b in zip(rgb, depth)]


def write_associations(
    path: str | os.PathLike,
    rgb_timestamps: np.ndarray,
    rgb_files: Sequence[str],
    depth_timestamps: np.ndarray,
    depth_files: Sequence[str],
) -> Path:
    """Write ``associations.txt`` atomically, no header (as associate.py prints it)."""
    lines = format_association_lines(rgb_timestamps, rgb_files, depth_timestamps, depth_files)
    return atomic_write_text(path, "\n".join(lines) + "\n")


def read_associations_file(path: str | os.PathLike) -> Associations:
    """Read an ``associations.txt`` (``t rgb t depth`` per line; comments skipped) -> :class:`Associations`."""
    path = Path(path)
    rows = _read_rows(path, 4, "t_rgb rgb_file t_depth depth_file", at_least=True)
    t = _parse_floats(path, [(n, [fields[0], fields[2]]) for n, fields in rows]).reshape(-1, 2)
    _check_finite(path, rows, t)
    _check_increasing(path, rows, t[:, 0], "rgb timestamp")
    _check_increasing(path, rows, t[:, 1], "depth timestamp", column=2)
    return Associations(t[:, 0], [f[1] for _, f in rows], t[:, 1], [f[3] for _, f in rows])


def read_associations(seq_dir: str | os.PathLike, max_difference: float = MAX_DIFFERENCE) -> Associations:
    """The colour/depth frame pairs of a sequence folder.

    ``associations.txt`` when present; otherwise ``rgb.txt`` and ``depth.txt`` are associated by
    nearest timestamp exactly as TUM's ``associate.py`` does (:func:`associate`, offset 0,
    ``max_difference`` seconds).

    Raises
    ------
    CamloopError
        Neither ``associations.txt`` nor both ``rgb.txt`` and ``depth.txt`` exist (names the
        missing file), or no pair is within ``max_difference``.
    """
    seq_dir = Path(seq_dir)
    assoc_path = seq_dir / "associations.txt"
    if assoc_path.is_file():
        return read_associations_file(assoc_path)
    for name in ("rgb.txt", "depth.txt"):
        if not (seq_dir / name).is_file():
            raise CamloopError(f"not a sequence folder: missing {name} (and no associations.txt)", file=str(seq_dir))
    rgb_t, rgb_files = read_file_list(seq_dir / "rgb.txt")
    depth_t, depth_files = read_file_list(seq_dir / "depth.txt")
    i, j = associate(rgb_t, depth_t, max_difference=max_difference)
    if i.size == 0:
        raise CamloopError(
            f"no rgb.txt / depth.txt timestamps within {max_difference} s of each other", file=str(seq_dir)
        )
    return Associations(rgb_t[i], [rgb_files[k] for k in i], depth_t[j], [depth_files[k] for k in j])


def associate(
    first_timestamps: np.ndarray,
    second_timestamps: np.ndarray,
    offset: float = 0.0,
    max_difference: float = MAX_DIFFERENCE,
) -> tuple[np.ndarray, np.ndarray]:
    """Match two timestamp lists one-to-one, greedily by smallest difference (TUM ``associate.py``).

    Candidates are pairs with ``|a - (b + offset)| < max_difference``; they are taken in order of
    increasing difference (ties by a, then b), each timestamp used at most once.

    Parameters
    ----------
    first_timestamps : (N,) float
    second_timestamps : (M,) float
    offset : float
        Added to the second timestamps.
    max_difference : float
        Seconds (exclusive).

    Returns
    -------
    idx_first, idx_second : (K,) int
        Indices of matched pairs, sorted by first timestamp.
    """
    a = np.asarray(first_timestamps, dtype=np.float64).reshape(-1)
    b = np.asarray(second_timestamps, dtype=np.float64).reshape(-1) + float(offset)
    if not max_difference > 0:
        raise ValueError(f"max_difference: must be > 0, got {max_difference}")
    order_b = np.argsort(b, kind="stable")
    b_sorted = b[order_b]
    # Candidate window per first timestamp by binary search, slightly wider than a +- d (a + d
    # rounds differently from a - b); the exact test |a - b| < d of associate.py follows.
    window = max_difference * (1.0 + 1e-6)
    lo = np.searchsorted(b_sorted, a - window, side="left")
    hi = np.searchsorted(b_sorted, a + window, side="right")
    counts = np.maximum(hi - lo, 0)
    cand_i = np.repeat(np.arange(a.size), counts)
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    cand_j = order_b[np.repeat(lo, counts) + np.arange(cand_i.size) - starts]
    diff = np.abs(a[cand_i] - b[cand_j])
    keep = diff < max_difference
    cand_i, cand_j, diff = cand_i[keep], cand_j[keep], diff[keep]
    order = np.lexsort((b[cand_j], a[cand_i], diff))
    # Greedy one-to-one matching: a loop over candidate pairs (a few per frame), not per pixel.
    used_i = np.zeros(a.size, dtype=bool)
    used_j = np.zeros(b.size, dtype=bool)
    pairs: list[tuple[int, int]] = []
    for k in order.tolist():
        i, j = int(cand_i[k]), int(cand_j[k])
        if not used_i[i] and not used_j[j]:
            used_i[i] = used_j[j] = True
            pairs.append((i, j))
    if not pairs:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    matched = np.array(pairs, dtype=np.intp)
    matched = matched[np.lexsort((matched[:, 1], a[matched[:, 0]]))]
    return matched[:, 0], matched[:, 1]


def nearest_timestamps(query: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each query time, the index of the nearest reference time and the absolute difference.

    Parameters
    ----------
    query : (N,) float
    reference : (M,) float, M >= 1 (any order)

    Returns
    -------
    index : (N,) int
        Into ``reference``; ties go to the earlier reference time.
    difference : (N,) float
        ``|query - reference[index]|`` seconds.
    """
    q = np.asarray(query, dtype=np.float64).reshape(-1)
    r = np.asarray(reference, dtype=np.float64).reshape(-1)
    if r.size == 0:
        raise ValueError("reference: needs at least one timestamp, got 0")
    order = np.argsort(r, kind="stable")
    r_sorted = r[order]
    right = np.clip(np.searchsorted(r_sorted, q, side="left"), 0, r.size - 1)
    left = np.clip(right - 1, 0, r.size - 1)
    take_left = np.abs(q - r_sorted[left]) <= np.abs(r_sorted[right] - q)
    pos = np.where(take_left, left, right)
    return order[pos], np.abs(q - r_sorted[pos])


# --------------------------------------------------------------------------------------------
# Text parsing helpers
# --------------------------------------------------------------------------------------------
def _header_lines(header: Sequence[str]) -> list[str]:
    lines = [str(h) for h in header]
    for h in lines:
        if not h.startswith("#") or "\n" in h:
            raise ValueError(f"header: each line must start with '#' and be one line, got {h!r}")
    return lines


def _read_rows(path: Path, n_fields: int, form: str, at_least: bool = False) -> list[tuple[int, list[str]]]:
    """Non-comment lines split on whitespace/commas -> [(line number, fields)]; checks the field count."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CamloopError("missing file", file=str(path)) from None
    except UnicodeDecodeError:
        raise CamloopError("not a text file", file=str(path)) from None
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.replace(",", " ").replace("\t", " ").split()
        if len(fields) < n_fields or (not at_least and len(fields) != n_fields):
            raise CamloopError(f"line {number}: expected {n_fields} fields '{form}', got {len(fields)}", file=str(path))
        rows.append((number, fields))
    return rows


def _check_finite(path: Path, rows: list[tuple[int, list[str]]], t: np.ndarray) -> None:
    if not rows:
        return
    finite = np.isfinite(t).reshape(len(rows), -1).all(axis=1)
    if not finite.all():
        number, fields = rows[int(np.argmin(finite))]
        raise CamloopError(f"line {number}: timestamp must be a finite number, got {' '.join(fields)!r}",
                           file=str(path))


def _parse_floats(path: Path, rows: list[tuple[int, list[str]]]) -> np.ndarray:
    try:
        return np.array([[float(v) for v in fields] for _, fields in rows], dtype=np.float64)
    except ValueError:
        for number, fields in rows:
            for v in fields:
                try:
                    float(v)
                except ValueError:
                    raise CamloopError(f"line {number}: not a number, got {v!r}", file=str(path)) from None
        raise  # pragma: no cover - unreachable
