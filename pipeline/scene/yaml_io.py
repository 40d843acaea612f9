"""Reading a scene file's YAML: safe loading, duplicate keys refused, limits, one-line errors naming the file.

Limits, each checked before the work it bounds (the file is refused with one line naming the limit):

- the path must be a regular file (a FIFO or a device would block the reader or never end);
- at most :data:`MAX_SCENE_BYTES` bytes;
- at most :data:`MAX_YAML_NODES` nodes and :data:`MAX_YAML_DEPTH` levels of nesting, counted while the
  YAML is composed, before any Python object is built, with every alias counted as the whole node it
  repeats (so an alias bomb is refused in microseconds instead of expanding in the validator);
- integers of at most :data:`MAX_INT_DIGITS` digits.
"""
from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

import yaml

from pipeline.checks import format_literal
from pipeline.errors import CamloopError

__all__ = ["read_yaml_mapping", "MAX_SCENE_BYTES", "MAX_YAML_NODES", "MAX_YAML_DEPTH", "MAX_INT_DIGITS"]

MAX_SCENE_BYTES = 8 << 20
"""8 MiB. A scene file holds mesh paths, a camera and a camera path: even 100 000 keyframes (the most
frames a trajectory may have), one per line, take about 6 MiB; more is not a scene file, and the pure
Python YAML parser would spend minutes and gigabytes on it."""
MAX_YAML_NODES = 500_000
"""YAML nodes (scalars, lists, mappings; an alias counts as the nodes it repeats): about 45 000
keyframes. Parsing costs about 20 microseconds and 0.7 kB per node, so this bounds a file's load to
seconds and a few hundred MB."""
MAX_YAML_DEPTH = 32
"""Nesting levels (the format itself needs 6, e.g. trajectory > keyframes > [i] > position > [j]);
deeper nesting would overflow the parser's recursion."""
MAX_INT_DIGITS = 100
"""Digits of an integer (Python refuses to parse more than 4300; no scene value needs more than a few)."""


class _LimitError(yaml.YAMLError):
    """A limit of this module, at a position of the file: ``message`` has ``{at}`` where it goes."""

    def __init__(self, message: str, mark: yaml.Mark):
        super().__init__(message)
        self.message = message.format(at=f" at line {mark.line + 1}")


class _SceneLoader(yaml.SafeLoader):
    """PyYAML's safe loader with this module's limits; a key written twice in one mapping is an error,
    not last-wins."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._nodes = 0
        self._sizes: dict[int, tuple[int, int]] = {}   # id(node) -> (nodes, height) of its expanded tree

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        is_alias = self.check_event(yaml.AliasEvent)
        mark = self.peek_event().start_mark
        if self._depth >= MAX_YAML_DEPTH:
            raise _LimitError(f"YAML nested deeper than {MAX_YAML_DEPTH} levels{{at}} (the scene format needs 6)", mark)
        self._depth += 1
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if is_alias:
            if id(node) not in self._sizes:
                raise _LimitError("YAML alias inside the node it refers to{at} (a structure without end)", mark)
            size, height = self._sizes[id(node)]
            if self._depth + height > MAX_YAML_DEPTH:
                raise _LimitError(f"YAML nested deeper than {MAX_YAML_DEPTH} levels through an alias{{at}}", mark)
        else:
            size, height = 1, 1
            if isinstance(node, (yaml.SequenceNode, yaml.MappingNode)):
                children = node.value if isinstance(node, yaml.SequenceNode) else [n for kv in node.value for n in kv]
                counts = [self._sizes[id(child)] for child in children]
                size = 1 + sum(c[0] for c in counts)
                height = 1 + max((c[1] for c in counts), default=0)
            self._sizes[id(node)] = (size, height)
        self._nodes += size if is_alias else 1   # a node's children were counted as they were composed
        if self._nodes > MAX_YAML_NODES:
            raise _LimitError(f"more than {MAX_YAML_NODES} YAML nodes{{at}} (an alias counts as the nodes it "
                              "repeats); a scene file needs far fewer", mark)
        return node

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                is_dup = key in seen
            except TypeError:
                continue  # an unhashable key: PyYAML reports it itself
            if is_dup:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node: yaml.ScalarNode) -> int:
        if len(node.value) > MAX_INT_DIGITS:
            raise _LimitError(f"an integer of more than {MAX_INT_DIGITS} digits{{at}}", node.start_mark)
        return super().construct_yaml_int(node)


_SceneLoader.add_constructor("tag:yaml.org,2002:int", _SceneLoader.construct_yaml_int)


def _read_text(path: Path, file: str) -> str:
    """The file's text: a regular file of at most MAX_SCENE_BYTES, checked before it is opened (a FIFO
    would block the open) and again on the open descriptor (the path may have changed in between)."""
    try:
        st = os.stat(path)
        _check_file(st, path, file)
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
        with os.fdopen(fd, "rb") as f:
            _check_file(os.fstat(f.fileno()), path, file)
            data = f.read(MAX_SCENE_BYTES + 1)
    except FileNotFoundError:
        raise CamloopError(f"scene file not found: {path.resolve()}", file=file) from None
    except IsADirectoryError:
        raise CamloopError(f"is a directory, not a scene file: {path.resolve()}", file=file) from None
    except OSError as err:
        raise CamloopError(f"cannot read: {err.strerror}", file=file) from None
    if len(data) > MAX_SCENE_BYTES:
        raise CamloopError(_too_big(len(data)), file=file)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise CamloopError("not a UTF-8 text (YAML) file", file=file) from None


def _check_file(st: os.stat_result, path: Path, file: str) -> None:
    if stat.S_ISDIR(st.st_mode):
        raise CamloopError(f"is a directory, not a scene file: {path.resolve()}", file=file)
    if not stat.S_ISREG(st.st_mode):
        kind = ("a FIFO (named pipe)" if stat.S_ISFIFO(st.st_mode) else "a socket" if stat.S_ISSOCK(st.st_mode)
                else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else "not a file")
        raise CamloopError(f"is {kind}, not a regular file; a scene file must be a file on disk", file=file)
    if st.st_size > MAX_SCENE_BYTES:
        raise CamloopError(_too_big(st.st_size), file=file)


def _too_big(size: int) -> str:
    return (f"is {size / (1 << 20):.1f} MiB, more than the {MAX_SCENE_BYTES >> 20} MiB a scene file may be "
            f"(mesh paths, a camera and a camera path)")


def read_yaml_mapping(path: Path, file: str) -> dict[str, Any]:
    """The top-level mapping of a YAML scene file.

    Parameters
    ----------
    path : Path
        The file to read (UTF-8).
    file : str
        How error messages name it (the path as the user gave it).

    Raises
    ------
    CamloopError
        ``file: ...`` for a missing or unreadable file, one that is not a regular file or is too big
        (:data:`MAX_SCENE_BYTES`), a YAML syntax error (with its line), too many nodes or levels
        (:data:`MAX_YAML_NODES`, :data:`MAX_YAML_DEPTH`), a duplicate key, an empty file or a top
        level that is not a mapping.
    """
    text = _read_text(Path(path), file)
    try:
        data = yaml.load(text, Loader=_SceneLoader)
    except _LimitError as err:
        raise CamloopError(err.message, file=file) from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err)
        raise CamloopError(f"YAML syntax error{where}: {' '.join(str(problem).split())}", file=file) from None
    if data is None:
        raise CamloopError("empty scene file (expected a mapping with meshes, camera, trajectory)", file=file)
    if not isinstance(data, dict):
        raise CamloopError(f"top level must be a mapping of keys (meshes, camera, trajectory, ...), "
                           f"got {format_literal(data)}", file=file)
    return data
