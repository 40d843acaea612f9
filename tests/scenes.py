"""Small procedural test scenes shared by the test files (import as ``from scenes import ...``)."""
from __future__ import annotations

import json
from pathlib import Path

import trimesh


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
