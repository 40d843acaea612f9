"""The dataset file of ``camloop batch``: many scenes x many seeded sequences, validated like a scene file.

::

    seed: 7                 # base seed (integer >= 0, default 0)
    frames: 30              # optional: every sequence's frame count (overrides the scenes' trajectories)
    scenes:                 # at least one
      - path: room.yaml     # a scene file, relative to the dataset file
        sequences: 4        # how many seeded sequences of it (default 1)

Item ``k`` of the dataset (counting through the scenes in order, their sequences one after another) is
the folder ``<scene-stem>-<k:04d>`` of the batch, rendered with the seed :func:`item_seed` ``(seed, k)``,
drawn from ``numpy.random.SeedSequence([seed, k])``: the random camera samplers (sphere,
random_rotation) and the depth noise of item ``k`` draw from it, so the sequences of one scene differ
and each is the plain ``camloop render SCENE --seed <its seed>`` (a scene that fixes ``noise.seed``
keeps that noise seed in every item, as it does for render).

Errors are one line naming the file and the key: ``data.yaml: scenes[1].sequences: must be >= 1, got 0``.
"""
from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import Field, Strict, ValidationError

from pipeline.errors import CamloopError
from pipeline.scene.schema import MAX_FRAMES
from pipeline.scene.schema_errors import error_from_validation
from pipeline.scene.schema_types import Section
from pipeline.scene.yaml_io import read_yaml_mapping

__all__ = ["DatasetSpec", "DatasetScene", "DatasetItem", "load_dataset", "item_seed", "MAX_SEQUENCES",
           "MAX_DATASET_FRAMES", "MAX_DATASET_BYTES"]

MAX_SEQUENCES = 100_000
"""Sequences in one dataset (item folders are named with at least 4 digits)."""
MAX_DATASET_FRAMES = 10_000_000
"""Frames in one dataset: the batch plans every sequence before it starts (the poses of 10 million
frames take about 1.4 GB); a bigger dataset is several batches."""
MAX_DATASET_BYTES = 1 << 20
"""1 MiB: a dataset file lists scene files (a line or two each)."""




class _Scene(Section):
    path: Annotated[str, Strict(), Field(min_length=1)]
    sequences: Annotated[int, Strict(), Field(ge=1, le=MAX_SEQUENCES)] = 1


class _Dataset(Section):
    seed: Annotated[int, Strict(), Field(ge=0)] = 0
    frames: Annotated[int, Strict(), Field(ge=1, le=MAX_FRAMES)] | None = None
    scenes: Annotated[list[_Scene], Field(min_length=1)]


@dataclass(frozen=True)
class DatasetScene:
    """One ``scenes`` entry: ``given`` as written, ``path`` the file (the dataset file's folder joined to it)."""

    given: str
    path: Path
    sequences: int

    @property
    def stem(self) -> str:
        """The scene file's name without its suffix: the item folders' prefix."""
        return Path(self.given).stem


@dataclass(frozen=True)
class DatasetItem:
    """Sequence ``index`` of the dataset: folder ``name``, rendered from ``scene`` with ``seed``."""

    index: int
    name: str
    scene: DatasetScene
    seed: int


@dataclass(frozen=True)
class DatasetSpec:
    """A validated dataset file.

    Attributes
    ----------
    path : Path
        The dataset file, absolute.
    sha256 : str
        Of its bytes (a resumed batch must have the same).
    seed : int
    frames : int or None
    scenes : tuple of DatasetScene
    """

    path: Path
    sha256: str
    seed: int
    frames: int | None
    scenes: tuple[DatasetScene, ...]

    def items(self) -> list[DatasetItem]:
        """Every sequence of the dataset, in order: ``k`` counts through the scenes' sequences."""
        out = []
        for scene in self.scenes:
            for _ in range(scene.sequences):
                k = len(out)
                out.append(DatasetItem(k, f"{scene.stem}-{k:04d}", scene, item_seed(self.seed, k)))
        return out


def item_seed(seed: int, k: int) -> int:
    """The seed of item ``k``: the first 63 bits of ``numpy.random.SeedSequence([seed, k])``'s state.

    An integer, so item ``k`` is exactly ``camloop render --seed item_seed(seed, k)``; 63 bits, so
    no two of a dataset's sequences share it in practice (and it fits every integer type).
    """
    state = np.random.SeedSequence([int(seed), int(k)]).generate_state(1, np.uint64)
    return int(state[0]) >> 1


def load_dataset(path: str | os.PathLike) -> DatasetSpec:
    """Read and validate a dataset file. CamloopError (one line naming the file and the key) for
    anything wrong: not a regular file, too big, bad YAML, an unknown key or a bad value, a scene
    file that is not there, too many sequences or frames."""
    path = Path(path)
    file = str(path)
    _check_file(path, file)
    raw = _read_mapping(path, file)
    try:
        model = _Dataset.model_validate(raw)
    except ValidationError as exc:
        raise error_from_validation(exc, file) from None
    scenes = []
    for i, entry in enumerate(model.scenes):
        scene_path = path.parent / entry.path   # as the user finds it from here: how messages name it
        if not scene_path.is_file():
            raise CamloopError(f"scene file not found: {scene_path.resolve()}", file=file, field=f"scenes[{i}].path")
        scenes.append(DatasetScene(entry.path, scene_path, entry.sequences))
    total = sum(s.sequences for s in scenes)
    if total > MAX_SEQUENCES:
        raise CamloopError(f"{total} sequences in all, more than {MAX_SEQUENCES}; split the dataset",
                           file=file, field="scenes")
    if model.frames is not None and total * model.frames > MAX_DATASET_FRAMES:
        raise CamloopError(f"{total} sequences x {model.frames} frames is more than {MAX_DATASET_FRAMES} frames; "
                           "split the dataset", file=file, field="frames")
    return DatasetSpec(path.resolve(), hashlib.sha256(path.read_bytes()).hexdigest(), model.seed, model.frames,
                       tuple(scenes))


def _check_file(path: Path, file: str) -> None:
    """A regular file of at most MAX_DATASET_BYTES (a FIFO would block the reader)."""
    try:
        st = path.stat()
    except FileNotFoundError:
        raise CamloopError(f"dataset file not found: {path.resolve()}", file=file) from None
    except OSError as err:
        raise CamloopError(f"cannot read: {err.strerror}", file=file) from None
    if not path.is_file():
        raise CamloopError("is not a regular file; a dataset file must be a file on disk", file=file)
    if st.st_size > MAX_DATASET_BYTES:
        raise CamloopError(f"is {st.st_size} bytes, more than the {MAX_DATASET_BYTES} a dataset file may be",
                           file=file)


def _read_mapping(path: Path, file: str) -> dict[str, Any]:
    """The YAML mapping (the scene reader's limits and duplicate-key check), worded for a dataset."""
    try:
        return read_yaml_mapping(path, file)
    except CamloopError as err:
        if err.message.startswith(("empty scene file", "top level must be")):
            raise CamloopError("must be a mapping with seed, frames and scenes", file=file) from None
        raise
