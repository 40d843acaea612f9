"""The batch job: a dataset file -> one sequence folder per item and ``index.json``, frames scheduled
across all sequences (``camloop batch``).

The output folder::

    index.json              every item: name, scene (as the dataset file names it), seed, frames,
                            status (pending | done), sha256 of its manifest.json
    <scene-stem>-<k:04d>/   an ordinary sequence folder (docs/CONVENTIONS.md), exactly what
                            ``camloop render SCENE --seed <item seed> --frames <frames>`` writes
    .camloop-owned          the batch's record (kind ``batch``: index.json and the batch job file);
                            each sequence folder has its own
    .camloop-batch.json     while unfinished: what is being rendered (the dataset's bytes, every item's
                            job record: scene fingerprint, options, seed, frames)

Scheduling: the frames of every unfinished item, item after item, go to one executor
(:mod:`pipeline.render.frames`), so 4 sequences x 30 frames keep 8 workers busy. An item is started (its
folder locked, its record and job file written) when its first frame is handed out, and finished (video,
metadata, job file removed, lock released) on a thread of the driver as soon as its last frame is on
disk, while the workers go on with the next items.

Resume (``--resume``): the batch job file must match (same dataset bytes, scene inputs, options);
finished items are skipped, partial ones resumed as ``camloop render --resume`` would, new ones
started -- so a batch killed with kill -9 and resumed ends byte-identical to one never interrupted.
``--overwrite`` replaces a batch folder: each item folder the old batch listed is cleared like a
sequence (exactly the files its record lists), then the batch's own files. One batch at a time holds
the folder's lock.
"""
from __future__ import annotations

import json
import os
import sys
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.errors import CamloopError
from pipeline.formats.io import atomic_write_text, sha256_file
from pipeline.formats.sequence import MANIFEST, SequenceWriter, dumps_json
from pipeline.jobs import ownership
from pipeline.jobs.executors import ray_connection
from pipeline.jobs.interrupts import check_interrupt
from pipeline.jobs.lock import FolderLock, check_unlocked
from pipeline.progress import progress_bar
from pipeline.render.frames import frame_executor, frame_tasks, receive
from pipeline.render.job import JOB_FILE, RenderPlan, _load, _writer, finish_sequence, plan_render, start_sequence
from pipeline.render.options import RenderOptions
from pipeline.scene import Scene
from pipeline.scene.dataset import DatasetItem, DatasetSpec, load_dataset

__all__ = ["run_batch", "INDEX", "BATCH_JOB_FILE", "INDEX_FORMAT"]

INDEX = "index.json"
BATCH_JOB_FILE = ".camloop-batch.json"
INDEX_FORMAT = "camloop-dataset-index"
_BATCH_FILES = frozenset({INDEX, BATCH_JOB_FILE})
_INDEX_SECONDS = 5.0   # index.json is rewritten at most this often while the batch runs (and at the end)


@dataclass
class _Item:
    """One sequence of the batch and where it stands."""

    spec: DatasetItem
    plan: RenderPlan
    scene: Scene
    status: str = "pending"            # pending | done
    manifest_sha256: str | None = None
    remaining: int = 0                 # frames handed out and not yet on disk
    writer: SequenceWriter | None = None
    lock: FolderLock | None = field(default=None, repr=False)


def run_batch(dataset_path: str | os.PathLike, out_dir: str | os.PathLike, options: RenderOptions | None = None,
              *, progress: bool = False, **changes: Any) -> Path:
    """Render every sequence of a dataset file into ``out_dir`` (layout above). Returns ``out_dir``.

    Parameters
    ----------
    dataset_path : the dataset file (:mod:`pipeline.scene.dataset`).
    out_dir : the batch folder; refused when non-empty unless ``overwrite`` or ``resume``.
    options : RenderOptions, optional
        Options of every sequence (size, video, culling) and of the run (workers, ray, overwrite,
        resume); ``seed`` is each item's own, ``frames`` the dataset's when it sets them.
    progress : a progress bar over all frames on a terminal.
    **changes : RenderOptions fields applied to ``options``.
    """
    options = RenderOptions(**changes) if options is None else options.replace(**changes)
    options, note = options.capped_workers()   # said once here, not once per item
    if note:
        print(f"camloop: {note}", file=sys.stderr)
    dataset = load_dataset(dataset_path)
    out = ownership.output_folder(out_dir)
    check_unlocked(out)
    items = _plan_items(dataset, out, options)
    job = _batch_job(dataset, items)
    _check_batch_folder(out, job, options, items)   # everything checked before anything is deleted
    with ray_connection(options.ray), ownership.locked_output(out):
        old_items = _check_batch_folder(out, job, options, items)   # again, under the lock
        _start_batch(out, job, options, old_items)
        if not options.overwrite:
            for item in items:
                _sort_item(item)
        _write_index(out, dataset, items)
        _render_items(out, dataset, items, options, progress)
        _write_index(out, dataset, items)
        (out / BATCH_JOB_FILE).unlink()
    return out


# ------------------------------------------------------------------------------------------- planning

def _plan_items(dataset: DatasetSpec, out: Path, options: RenderOptions) -> list[_Item]:
    """Every item planned (each scene file loaded once); touches nothing on disk."""
    scenes: dict[Path, Scene] = {}
    items = []
    for spec in dataset.items():
        path, key = spec.scene.path, spec.scene.path.resolve()
        if key not in scenes:
            scenes[key] = _load(path, options)
        item_options = options.replace(seed=spec.seed, frames=dataset.frames or options.frames)
        plan, scene = plan_render(path, out / spec.name, item_options, scene=scenes[key], check_out=False)
        items.append(_Item(spec, plan, scene))
    return items


def _batch_job(dataset: DatasetSpec, items: list[_Item]) -> dict[str, Any]:
    """The batch job file's content: what a resume must match."""
    return {"dataset_sha256": dataset.sha256,
            "items": [{"name": item.spec.name, **item.plan.job} for item in items]}


def _inputs(items: list[_Item]) -> list[Path]:
    """Files the batch reads (never deleted by --overwrite): the scene files and what they reference."""
    files = {item.plan.scene_path for item in items}
    for item in items:
        files.update(Path(p) for p in getattr(item.scene, "source_files", ()))
    return sorted(files)


def _check_batch_folder(out: Path, job: dict, options: RenderOptions, items: list[_Item]) -> list[str]:
    """May the batch start in ``out``? Returns the item folders an --overwrite clears (else [])."""
    if ownership.is_vacant(out):
        return []
    record = ownership.read_record(out)
    if record is not None and record.kind != "batch":
        raise CamloopError(f"is a {ownership.KINDS[record.kind]}, not a camloop batch; refusing to touch it",
                           file=str(out))
    if options.resume:
        if record is None:
            raise CamloopError("has no unfinished camloop batch to resume", file=str(out))
        if not (out / BATCH_JOB_FILE).exists():
            if (out / INDEX).exists():
                raise CamloopError("is a finished batch; nothing to resume (use --overwrite to redo it)",
                                   file=str(out))
            return []   # stopped before its job file: nothing but the record was written
        _check_same_job(out, _read_json(out / BATCH_JOB_FILE), job)
        return []
    if options.overwrite:
        inputs = [Path(options.root)] if options.root else []
        record = ownership.check_replaceable(out, "batch", [*_inputs(items), *inputs], _BATCH_FILES)
        old = _old_item_names(out, record)
        for name in old:
            if (out / name).exists():
                ownership.check_replaceable(out / name, "sequence", _inputs(items))
        for item in items:
            if item.spec.name not in old and not ownership.is_vacant(item.plan.out_dir):
                raise CamloopError("was not written by this batch; refusing to replace it", file=str(item.plan.out_dir))
        return old
    raise CamloopError("is not empty; use --resume to finish an interrupted batch or --overwrite to replace it",
                       file=str(out))


def _check_same_job(out: Path, previous: dict, job: dict) -> None:
    if previous == job:
        return
    if previous.get("dataset_sha256") != job["dataset_sha256"]:
        what = "the dataset file changed"
    else:
        old_items, new_items = previous.get("items") or [], job["items"]
        diff = next((k for k in range(max(len(old_items), len(new_items)))
                     if k >= len(old_items) or k >= len(new_items) or old_items[k] != new_items[k]), 0)
        a = old_items[diff] if diff < len(old_items) else {}
        b = new_items[diff] if diff < len(new_items) else {}
        keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
        what = f"item {diff}: {', '.join(keys)}"
    raise CamloopError(f"was started with different settings ({what}); resume with the same dataset and options, "
                       "or use --overwrite", file=str(out))


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        data = None
    if not isinstance(data, dict):
        raise CamloopError("is not a camloop batch file (corrupt); use --overwrite to start the batch again",
                           file=str(path))
    return data


def _old_item_names(out: Path, record: ownership.Record) -> list[str]:
    """The item folders of the batch in ``out``: from its job file (unfinished) or its index."""
    for name in (BATCH_JOB_FILE, INDEX):
        if name in record.files and (out / name).is_file():
            entries = _read_json(out / name).get("items")
            names = [e.get("name") for e in entries if isinstance(e, dict)] if isinstance(entries, list) else []
            return [n for n in names if isinstance(n, str) and n and "/" not in n and n not in (".", "..")]
    return []


# ------------------------------------------------------------------------------------------- starting

def _start_batch(out: Path, job: dict, options: RenderOptions, old_items: list[str]) -> None:
    """Clear the old batch (--overwrite) or the temporary files of interrupted writes (--resume), then
    write the batch's record and job file."""
    if options.overwrite:
        record = ownership.read_record(out)
        for name in old_items:
            _clear_sequence(out / name)
        if record is not None:
            ownership.clear(out, record)
    elif options.resume:
        ownership.remove_temp_files(out, ownership.Record("batch", _BATCH_FILES))
    ownership.write_record(out, "batch", _BATCH_FILES)
    atomic_write_text(out / BATCH_JOB_FILE, json.dumps(job, indent=2, sort_keys=True) + "\n")


def _clear_sequence(folder: Path) -> None:
    """Delete what camloop wrote in an item folder of the old batch (under its lock). A folder left with
    nothing else is removed; one that holds the user's own files keeps its record, so the item that
    renders there (``overwrite``) or a resumed batch finds it camloop's."""
    if not folder.is_dir() or folder.is_symlink():
        return
    record = ownership.folder_record(folder, "sequence")
    if record is None or record.kind != "sequence":
        return
    with FolderLock(folder):
        ownership.clear(folder, record)
        if ownership.is_vacant(folder, record_too=True):
            (folder / ownership.RECORD).unlink(missing_ok=True)
    if not any(os.scandir(folder)):
        folder.rmdir()


def _sort_item(item: _Item) -> None:
    """A finished item (manifest.json, no job file) is done; anything else is started when its turn comes.

    A done item's lock is taken and let go once: a batch killed between finishing an item and letting
    go of it left the lock file, which letting go removes.
    """
    folder = item.plan.out_dir
    if (folder / MANIFEST).is_file() and not (folder / JOB_FILE).exists() and not ownership.is_vacant(folder):
        record = ownership.folder_record(folder, "sequence")
        if record is not None and record.kind == "sequence":
            with FolderLock(folder):
                item.status, item.manifest_sha256 = "done", sha256_file(folder / MANIFEST)


def _open_item(item: _Item) -> list[int]:
    """Lock and start an item's folder (as ``camloop render`` would, resuming a partial one); returns the
    frames still to render."""
    folder = item.plan.out_dir
    folder.mkdir(parents=True, exist_ok=True)
    item.lock = FolderLock(folder).acquire()
    start_sequence(item.plan, item.scene)
    item.writer = _writer(item.plan)
    return [i for i in range(len(item.plan.trajectory)) if not item.writer.frame_done(i)]


def _finish_item(item: _Item) -> str:
    """Video and metadata of a complete item, then its lock let go; returns the sha256 of its manifest."""
    try:
        finish_sequence(item.plan, item.scene, item.writer)
        return sha256_file(item.plan.out_dir / MANIFEST)
    finally:
        _release(item)


def _release(item: _Item) -> None:
    lock, item.lock = item.lock, None
    if lock is not None:
        lock.release()


# ------------------------------------------------------------------------------------------- rendering

class _Finisher:
    """Finishes items on one thread of the driver while the workers render the next ones."""

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="camloop-finish")
        self._running: dict[int, tuple[_Item, Future]] = {}

    def submit(self, item: _Item) -> None:
        self._running[item.spec.index] = (item, self._pool.submit(_finish_item, item))

    def collect(self, wait: bool = False) -> bool:
        """Mark the items whose finishing ended as done (raising its error); True when one did."""
        changed = False
        for k, (item, future) in list(self._running.items()):
            if wait or future.done():
                item.manifest_sha256, item.status = future.result(), "done"
                del self._running[k]
                changed = True
        return changed

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


def _render_items(out: Path, dataset: DatasetSpec, items: list[_Item], options: RenderOptions,
                  progress: bool) -> None:
    todo = [item for item in items if item.status != "done"]
    total = sum(len(item.plan.trajectory) for item in items)
    bar = progress_bar(total, "batch", progress, initial=total - sum(len(i.plan.trajectory) for i in todo))
    finisher = _Finisher()
    last_index = time.monotonic()
    try:
        with frame_executor(options, max(1, total), inline=True) as executor:
            shared: dict[int, Any] = {}

            def tasks():
                for item in todo:
                    frames = _open_item(item)
                    bar.update(len(item.plan.trajectory) - len(frames))
                    item.remaining = len(frames)
                    if not frames:
                        finisher.submit(item)
                    yield from frame_tasks(executor, item.spec.index, item.plan, item.scene, frames, shared)

            for result in executor.run(tasks()):
                check_interrupt()
                item = items[result.job]
                receive(item.writer, result, item.plan)
                bar.update(1)
                item.remaining -= 1
                if item.remaining == 0:
                    finisher.submit(item)
                if finisher.collect() and time.monotonic() - last_index > _INDEX_SECONDS:
                    _write_index(out, dataset, items)
                    last_index = time.monotonic()
        finisher.collect(wait=True)
    finally:
        finisher.close()
        for item in items:
            _release(item)
        bar.close()


def _write_index(out: Path, dataset: DatasetSpec, items: list[_Item]) -> None:
    index = {
        "format": INDEX_FORMAT,
        "format_version": 1,
        "dataset_sha256": dataset.sha256,
        "seed": dataset.seed,
        "items": [{"name": item.spec.name, "scene": item.spec.scene.given, "seed": item.spec.seed,
                   "frames": len(item.plan.trajectory), "status": item.status,
                   "manifest_sha256": item.manifest_sha256} for item in items],
    }
    atomic_write_text(out / INDEX, dumps_json(index))
