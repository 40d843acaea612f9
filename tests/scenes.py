"""Small procedural test scenes shared by the test files (import as ``from scenes import ...``)."""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import trimesh
import yaml

REPO = Path(__file__).resolve().parents[1]


def write_small_room(folder: Path, name: str = "room.ply", coloured: bool = True) -> Path:
    """A 4 m floor (top at z = 0), a 0.5 x 0.4 x 0.6 m box and a 0.25 m ball, as one PLY in ``folder``.

    ``coloured`` gives the parts distinct vertex colours (grey floor, red box, blue ball).
    """
    floor = trimesh.creation.box(extents=[4, 4, 0.02])
    floor.apply_translation([0, 0, -0.01])
    box = trimesh.creation.box(extents=[0.5, 0.4, 0.6])
    box.apply_translation([0.3, -0.2, 0.3])
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.25)
    ball.apply_translation([-0.4, 0.4, 0.25])
    parts = [floor, box, ball]
    if coloured:
        for part, rgba in zip(parts, ([180, 180, 170, 255], [200, 60, 40, 255], [40, 90, 200, 255])):
            part.visual.vertex_colors = rgba
    path = Path(folder) / name
    trimesh.util.concatenate(parts).export(path)
    return path


def as_if_camloop_wrote_it(root: Path) -> None:
    """Re-checksum a sequence's manifest.json after a test edited its files: the reader refuses files
    whose sha256 differs from the manifest, and such tests stand for a renderer that wrote them so."""
    from pipeline.formats.sequence import checksum_files

    manifest = json.loads((root / "manifest.json").read_text())
    manifest["files"] = checksum_files(root)
    (root / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")


def write_room_scene(folder: Path, scene: dict, name: str = "scene.yaml") -> Path:
    """``folder``/``name``: the scene mapping ``scene`` as YAML, beside :func:`write_small_room`'s room.ply."""
    folder.mkdir(parents=True, exist_ok=True)
    write_small_room(folder)
    path = folder / name
    path.write_text(yaml.safe_dump(scene))
    return path


def tree_digest(folder: Path, skip_name: str | None = None) -> dict[str, str]:
    """sha256 of every file below ``folder`` by relative path (files whose name holds ``skip_name`` left out)."""
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and not (skip_name and skip_name in p.name)}


def cli_env() -> dict[str, str]:
    """The environment of a ``python -m pipeline`` subprocess: this checkout first on PYTHONPATH, OSMesa."""
    path = os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))
    return dict(os.environ, PYTHONPATH=path, PYOPENGL_PLATFORM="osmesa")

