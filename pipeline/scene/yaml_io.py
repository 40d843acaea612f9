"""Reading a scene file's YAML: safe loading, duplicate keys refused, one-line errors naming the file."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from pipeline.checks import format_literal
from pipeline.errors import CamloopError

__all__ = ["read_yaml_mapping"]


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, but a key written twice in one mapping is an error, not last-wins."""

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
        ``file: ...`` for a missing or unreadable file, a YAML syntax error (with its line), a
        duplicate key, an empty file or a top level that is not a mapping.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CamloopError(f"scene file not found: {path.resolve()}", file=file) from None
    except IsADirectoryError:
        raise CamloopError(f"is a directory, not a scene file: {path.resolve()}", file=file) from None
    except UnicodeDecodeError:
        raise CamloopError("not a UTF-8 text (YAML) file", file=file) from None
    except OSError as err:
        raise CamloopError(f"cannot read: {err.strerror}", file=file) from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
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
