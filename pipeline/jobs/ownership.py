"""What camloop wrote: the ``.camloop-owned`` record of an output folder, and deleting exactly that.

Every output folder camloop writes (a sequence, a compare report, a reconstruction) holds a record: a
text file ``.camloop-owned``, first line ``camloop-owned 1 <kind>``, then one relative POSIX path per
line (sorted) of every file camloop writes there. It is written *before* those files, so an interrupted
write is covered too; the temporary files of atomic writes beside a recorded file
(``.NAME.tmp-PID``, :func:`pipeline.formats.io.temp_target`) are camloop's as well.

``--overwrite`` deletes the recorded files (and their temporary files), then the folders that left
empty, never anything else: not a file the record does not list, not a folder without a valid record,
not through a symlink (camloop makes none), not the input of the same command nor a folder holding it.
A folder written before records existed is adopted by its own listing (:func:`legacy_record`): a
finished sequence by its manifest.json (only files whose sha256 still matches), a compare report by its
report.json, a reconstruction by its metrics.json.
"""
from __future__ import annotations

import json
import os
import stat
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from pipeline.errors import CamloopError
from pipeline.formats.io import atomic_write_text, sha256_file, temp_target
from pipeline.jobs.interrupts import check_interrupt
from pipeline.jobs.lock import LOCK_FILE, FolderLock

__all__ = ["RECORD", "KINDS", "Record", "output_folder", "read_record", "legacy_record", "folder_record",
           "write_record", "is_vacant", "check_replaceable", "clear", "remove_temp_files", "locked_output"]

RECORD = ".camloop-owned"
_HEADER = "camloop-owned 1"
KINDS = {"sequence": "camloop sequence", "compare": "camloop compare report",
         "reconstruction": "camloop reconstruction", "batch": "camloop batch", "dataset": "camloop dataset"}
"""Kind of output folder -> how messages name it."""
NESTED = {"sequence": {"compare": "compare", "reconstruction": "reconstruction"}}
"""Sub-folders another command adds to a folder of a kind (sub-folder name -> its kind): replaced with it."""
_MAX_RECORD_BYTES = 64 << 20
_CAMLOOP_FILES = {RECORD, LOCK_FILE}


@dataclass(frozen=True)
class Record:
    """The files camloop wrote in an output folder.

    Attributes
    ----------
    kind : str
        A key of :data:`KINDS`.
    files : frozenset of str
        Relative POSIX paths.
    legacy : bool
        Rebuilt by :func:`legacy_record` (the folder has no record file).
    """

    kind: str
    files: frozenset[str]
    legacy: bool = False


def output_folder(value: str | os.PathLike, flag: str = "--out") -> Path:
    """``value`` as an output folder path; CamloopError for "" (it would mean the current folder) or a
    path whose existing part is a file (``out.txt/seq``)."""
    text = os.fspath(value)
    if not str(text).strip():
        raise CamloopError('must name a folder, got ""', field=flag)
    path = Path(text)
    for part in (path, *path.parents):
        if os.path.lexists(part):
            if not part.is_dir():
                raise CamloopError("exists and is not a folder", file=str(part))
            break
    return path


# --------------------------------------------------------------------------------------------- records

def _valid_rel(rel: str) -> bool:
    parts = rel.split("/")
    return (bool(rel) and not rel.startswith("/") and "\\" not in rel and "\0" not in rel
            and all(p not in ("", ".", "..") for p in parts) and rel not in _CAMLOOP_FILES)


def _invalid(folder: Path, why: str) -> CamloopError:
    return CamloopError(f"has an invalid camloop record ({RECORD}: {why}); refusing to touch it", file=str(folder))


def read_record(folder: str | os.PathLike) -> Record | None:
    """The folder's record file; None when it has none. CamloopError when the file is not a valid record."""
    folder = Path(folder)
    try:
        fd = os.open(folder / RECORD, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except FileNotFoundError:
        return None
    except OSError as err:
        if os.path.islink(folder / RECORD):
            raise _invalid(folder, "a symlink") from None
        raise CamloopError(f"cannot read the camloop record ({err.strerror})", file=str(folder / RECORD)) from None
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
            raise _invalid(folder, "not a file")
        data = f.read(_MAX_RECORD_BYTES + 1)
    if len(data) > _MAX_RECORD_BYTES:
        raise _invalid(folder, "too large")
    try:
        lines = data.decode("utf-8").split("\n")
    except UnicodeDecodeError:
        raise _invalid(folder, "not UTF-8 text") from None
    head = lines[0].split(" ")
    if len(head) != 3 or " ".join(head[:2]) != _HEADER or head[2] not in KINDS:
        raise _invalid(folder, f"first line is not '{_HEADER} <kind>'")
    files = [line for line in lines[1:] if line]
    bad = next((rel for rel in files if not _valid_rel(rel)), None)
    if bad is not None:
        raise _invalid(folder, f"{bad!r} is not a path inside the folder")
    return Record(kind=head[2], files=frozenset(files))


def _regular_file(path: Path) -> bool:
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def _json_object(path: Path) -> dict | None:
    if not _regular_file(path):
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def legacy_record(folder: str | os.PathLike, kind: str) -> Record | None:
    """The record of a folder an older camloop wrote (no record file), rebuilt from its own listing; None
    when the folder is not such a folder of ``kind``.

    sequence: a finished one (manifest.json of format camloop-rgbd-sequence): the manifest's files whose
    sha256 still matches, and manifest.json. compare: report.json, report.md, sequence.png and the
    pictures report.json lists. reconstruction: metrics.json and the files it lists.
    """
    from pipeline.formats.sequence import FORMAT_NAME, MANIFEST

    folder = Path(folder)
    files: set[str] = set()
    if kind == "sequence":
        manifest = _json_object(folder / MANIFEST)
        if not manifest or manifest.get("format") != FORMAT_NAME or not isinstance(manifest.get("files"), dict):
            return None
        for rel, digest in manifest["files"].items():
            if isinstance(rel, str) and _valid_rel(rel) and _inside(folder, rel) \
                    and _regular_file(folder / rel) and sha256_file(folder / rel) == digest:
                files.add(rel)
        files.add(MANIFEST)
    elif kind == "compare":
        report = _json_object(folder / "report.json")
        pictures = (report or {}).get("pictures")
        if not report or "verdict" not in report or not isinstance(pictures, dict):
            return None
        frames = pictures.get("frames")
        names = list(frames.values()) if isinstance(frames, dict) else []
        files = {"report.json", "report.md", "sequence.png"}
        files |= {n for n in names if isinstance(n, str) and n.startswith("frame_") and _valid_rel(n) and "/" not in n}
    elif kind == "reconstruction":
        metrics = _json_object(folder / "metrics.json")
        listed = (metrics or {}).get("files")
        if not metrics or not isinstance(listed, dict) or "sizes" not in metrics:
            return None
        files = {"metrics.json"} | {n for n in listed.values() if isinstance(n, str) and _valid_rel(n) and "/" not in n}
    else:
        return None
    return Record(kind=kind, files=frozenset(files), legacy=True)


def folder_record(folder: str | os.PathLike, kind: str) -> Record | None:
    """The record file, else the legacy record of ``kind``, else None."""
    return read_record(folder) or legacy_record(folder, kind)


def write_record(folder: str | os.PathLike, kind: str, files: Iterable[str]) -> Record:
    """Write the record (atomically, sorted: the same files give the same bytes); returns it."""
    if kind not in KINDS:
        raise ValueError(f"kind: must be one of {sorted(KINDS)}, got {kind!r}")
    files = frozenset(files)
    bad = next((rel for rel in files if not _valid_rel(rel)), None)
    if bad is not None:
        raise ValueError(f"files: {bad!r} is not a relative path inside the folder")
    atomic_write_text(Path(folder) / RECORD, "\n".join([f"{_HEADER} {kind}", *sorted(files)]) + "\n")
    return Record(kind=kind, files=files)


def is_vacant(folder: str | os.PathLike, *, record_too: bool = False) -> bool:
    """True when ``folder`` is missing or holds nothing but camloop's own debris: a lock file and
    temporary files of the record (with ``record_too``, the record itself as well)."""
    folder = Path(folder)
    if not folder.is_dir():
        return not os.path.lexists(folder)
    allowed = {LOCK_FILE, RECORD} if record_too else {LOCK_FILE}
    return all(name in allowed or temp_target(name) == RECORD for name in os.listdir(folder))


# --------------------------------------------------------------------------------------------- checks

def _inside(folder: Path, rel: str) -> bool:
    """True when every folder on the way to ``rel`` is a real folder (no symlink, no file)."""
    current = folder
    for part in rel.split("/")[:-1]:
        current = current / part
        try:
            if not stat.S_ISDIR(os.lstat(current).st_mode):
                return False
        except OSError:
            return False
    return True


def check_not_input(folder: Path, inputs: Iterable[str | os.PathLike]) -> None:
    """CamloopError when ``folder`` is one of the command's inputs or holds one."""
    root = folder.resolve()
    for given in inputs:
        path = Path(given).resolve()
        if path == root:
            raise CamloopError("is the input of this command; refusing to overwrite it", file=str(folder))
        if root in path.parents:
            raise CamloopError(f"holds {path}, an input of this command; refusing to overwrite it", file=str(folder))


def check_replaceable(folder: str | os.PathLike, kind: str, inputs: Iterable[str | os.PathLike] = (),
                      writes: Iterable[str] = ()) -> Record:
    """The record of a non-empty ``folder`` that ``--overwrite`` may clear; CamloopError (one line) when it
    may not: a symlink, the input of the command (or a folder holding it), no valid record, another kind,
    or a file the command ``writes`` (relative paths) is there and camloop did not write it."""
    folder = Path(folder)
    if folder.is_symlink():
        raise CamloopError("is a symlink; camloop only overwrites the folder itself (pass the folder it points to)",
                           file=str(folder))
    check_not_input(folder, inputs)
    record = folder_record(folder, kind)
    if record is None:
        raise CamloopError(f"is not empty and is not a {KINDS[kind]}; refusing to overwrite it", file=str(folder))
    if record.kind != kind:
        raise CamloopError(f"is a {KINDS[record.kind]}, not a {KINDS[kind]}; refusing to overwrite it",
                           file=str(folder))
    _check_writes(folder, record, writes)
    return record


def _check_writes(folder: Path, record: Record, writes: Iterable[str]) -> None:
    """CamloopError when a file about to be written would replace one camloop did not write, or would be
    written through a symlink (or below a file)."""
    writes = set(writes)
    for rel_dir in sorted(_by_folder(writes)):
        current = folder
        for part in rel_dir.split("/") if rel_dir else ():
            current = current / part
            if os.path.lexists(current) and (current.is_symlink() or not current.is_dir()):
                what = "a symlink camloop did not make" if current.is_symlink() else "not a folder"
                raise CamloopError(f"is {what}; refusing to write through it", file=str(current))
    foreign = next((rel for rel in sorted(writes - record.files) if os.path.lexists(folder / rel)), None)
    if foreign is not None:
        raise CamloopError("exists and was not written by camloop (or was changed since); refusing to replace it",
                           file=str(folder / foreign))


# --------------------------------------------------------------------------------------------- deleting

def _unlink_regular(path: Path) -> None:
    if _regular_file(path):
        path.unlink(missing_ok=True)


def _by_folder(files: Iterable[str]) -> dict[str, set[str]]:
    """Relative folder ("" for the top) -> the file names recorded in it."""
    out: dict[str, set[str]] = {}
    for rel in files:
        parent, _, name = rel.rpartition("/")
        out.setdefault(parent, set()).add(name)
    return out


def remove_temp_files(folder: str | os.PathLike, record: Record) -> None:
    """Remove the temporary files of interrupted writes beside the recorded files (and the record's own)."""
    folder = Path(folder)
    for rel_dir, names in _by_folder(record.files | {RECORD}).items():
        if rel_dir and not _inside(folder, rel_dir + "/x"):
            continue
        current = folder / rel_dir if rel_dir else folder
        try:
            entries = os.listdir(current)
        except (FileNotFoundError, NotADirectoryError):
            continue
        for entry in entries:
            if entry.startswith(".") and temp_target(entry) in names:
                _unlink_regular(current / entry)


def _prune(folder: Path, files: Iterable[str]) -> None:
    """Remove the sub-folders of the recorded files that are left empty (deepest first; never ``folder``)."""
    dirs = {"/".join(rel.split("/")[:k]) for rel in files for k in range(1, rel.count("/") + 1)}
    for rel_dir in sorted(dirs, key=lambda d: -d.count("/")):
        path = folder / rel_dir
        if _inside(folder, rel_dir + "/x") and path.is_dir() and not any(os.scandir(path)):
            path.rmdir()


def clear(folder: str | os.PathLike, record: Record) -> None:
    """Delete the recorded files of ``folder`` and their temporary files, then the folders left empty;
    the sub-folders of :data:`NESTED` with a valid record of their kind are cleared the same way (under
    their own lock) and removed when empty. Regular files only, never through a symlink.

    The record file itself stays (the caller writes the new one over it).
    """
    folder = Path(folder)
    nested = []
    for name, kind in NESTED.get(record.kind, {}).items():
        sub = folder / name
        if sub.is_dir() and not sub.is_symlink():
            try:
                sub_record = folder_record(sub, kind)
            except CamloopError:
                continue   # not a valid record: not ours to delete
            if sub_record is not None and sub_record.kind == kind:
                nested.append((sub, sub_record))
    locks = [FolderLock(sub).acquire() for sub, _ in nested]   # a busy one refuses before anything is deleted
    try:
        for sub, sub_record in nested:
            _delete(sub, sub_record)
            (sub / RECORD).unlink(missing_ok=True)
    finally:
        for lock in locks:
            lock.release()
    for sub, _ in nested:
        if sub.is_dir() and not any(os.scandir(sub)):
            sub.rmdir()
    _delete(folder, record)


def _delete(folder: Path, record: Record) -> None:
    for rel in record.files:
        if _inside(folder, rel):
            _unlink_regular(folder / rel)
    remove_temp_files(folder, record)
    _prune(folder, record.files)


@contextmanager
def locked_output(folder: str | os.PathLike) -> Iterator[Path]:
    """Create ``folder`` if missing and hold its lock while the body writes. When the body fails and
    the folder, created by this call, holds nothing but the record and camloop's debris, it is removed
    again: bad input leaves nothing behind."""
    check_interrupt()
    folder = Path(folder)
    created = not os.path.lexists(folder)
    folder.mkdir(parents=True, exist_ok=True)
    try:
        with FolderLock(folder):
            yield folder
    except BaseException:
        if created and is_vacant(folder, record_too=True):
            for name in os.listdir(folder):
                _unlink_regular(folder / name)
            folder.rmdir()
        raise
