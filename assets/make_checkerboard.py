"""Build the calibration scene: a checkerboard standing upright, seen from ten views.

Run from anywhere (``python assets/make_checkerboard.py [OUT_DIR]``); it writes ``assets/checkerboard/``
(or OUT_DIR):

    scene.yaml      camera 640x480 (fx = fy = 525, centred), the board standing at the world
                    origin, ten keyframe views of it (10 frames, one per keyframe), flat white
                    ambient light (no shading gradients for a corner detector to mistake for edges)
    board.glb       :func:`pipeline.scene.targets.checkerboard_mesh` (9 x 6 inner corners, 30 mm
                    squares, one square of white margin), face colours as vertex colours

The board's mesh frame is the board frame of :mod:`pipeline.scene.targets` (the .glb is written
+Y up as glTF requires, ``(x, y, z) -> (x, z, -y)``, and the loader's +90 degrees about X brings it
back exactly). ``pose`` stands it upright: board +X = world +X, board +Y (down the rows) = world -Z,
board +Z (into the board) = world +Y, its first inner corner at ``(-0.12, 0, 1.075)`` so that the
pattern's centre is at ``(0, 0, 1)``; the cameras look at that centre from the -Y side, rolled by
6-14 degrees.
``camloop render assets/checkerboard/scene.yaml`` renders the ten views; with
:func:`pipeline.scene.targets.checkerboard_corners` and ``cv2.calibrateCamera`` they recover K.

Deterministic: no randomness, no timestamps; rerunning gives the same bytes (same library versions).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import trimesh

# The checkout's own package (beside this folder) comes first, not another installed copy.
if (Path(__file__).resolve().parents[1] / "pipeline").is_dir():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from pipeline.geometry.camera import look_at
from pipeline.geometry.rotations import Rz, quaternion_from_matrix
from pipeline.scene.targets import checkerboard_mesh

OUT = Path(__file__).resolve().parent / "checkerboard"
# -90 degrees about X, exactly: world +Z up -> glTF +Y up (as in make_default_scene.py).
T_YUP_FROM_ZUP = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, -1.0, 0, 0], [0, 0, 0, 1.0]])
INNER_CORNERS = (9, 6)
SQUARE_M = 0.03
# (azimuth, elevation, distance, roll) of each view around the pattern centre (0, 0, 1), seen from -Y,
# degrees and metres: tilted views on every side, so that calibration can tell f from distance, and
# rolled, so that no edge of the board runs along the pixel grid (an aliased edge there is quantised).
VIEWS = ((0, 0, 0.55, 7), (-30, 0, 0.6, -11), (30, 0, 0.6, 13), (0, -25, 0.6, -8), (0, 25, 0.6, 10),
         (-25, -20, 0.65, -12), (25, 20, 0.65, 9), (-25, 20, 0.6, -6), (25, -20, 0.6, 14), (10, 8, 0.5, -9))
CENTRE = np.array([0.0, 0.0, 1.0])


def board_glb() -> bytes:
    """The board as a glTF binary, converted from its +Z-up frame to glTF's +Y up."""
    mesh = checkerboard_mesh(INNER_CORNERS, SQUARE_M, margin_squares=1)
    mesh.apply_transform(T_YUP_FROM_ZUP)
    scene = trimesh.Scene()
    scene.add_geometry(mesh, geom_name="board", node_name="board")
    return scene.export(file_type="glb", include_normals=True)


def view_poses() -> np.ndarray:
    """(10, 4, 4) T_world_cam of :data:`VIEWS`: looking at the pattern centre, upright, then rolled."""
    poses = []
    for azimuth, elevation, distance, roll in VIEWS:
        a, e = np.radians(azimuth), np.radians(elevation)
        eye = CENTRE + distance * np.array([np.cos(e) * np.sin(a), -np.cos(e) * np.cos(a), np.sin(e)])
        T = look_at(eye, CENTRE)
        T[:3, :3] = T[:3, :3] @ Rz(roll, degrees=True)
        poses.append(T)
    return np.array(poses)


def _keyframes() -> str:
    lines = []
    for T in view_poses():
        p, q = T[:3, 3], quaternion_from_matrix(T[:3, :3])
        lines.append(f"    - {{position: [{p[0]:.6f}, {p[1]:.6f}, {p[2]:.6f}], "
                     f"rotation_wxyz: [{q[0]:.9f}, {q[1]:.9f}, {q[2]:.9f}, {q[3]:.9f}]}}")
    return "\n".join(lines)


SCENE_YAML = """\
# camloop calibration target: a 9 x 6 checkerboard (30 mm squares) seen from ten views (written by
# assets/make_checkerboard.py; rerun it rather than editing by hand). World +Z up, metres; the board
# frame is pipeline.scene.targets' (first inner corner at the origin, +X along a row, +Y down, +Z
# into the board): pose = T_world_board, -90 degrees about X stands it upright.
description: "Checkerboard 9 x 6 inner corners, 30 mm squares, ten views for cv2.calibrateCamera"
meshes:
  - {{path: board.glb, name: board,
     pose: {{translation: [-0.12, 0.0, 1.075], rotation_wxyz: [0.707106781, -0.707106781, 0, 0]}}}}
camera: {{width: 640, height: 480, fx: 525.0, fy: 525.0, cx: 319.5, cy: 239.5}}
trajectory:
  type: keyframes
  frames: {frames}
  fps: 30.0
  path: linear
  keyframes:
{keyframes}
ambient: [1.0, 1.0, 1.0]
background: [0.0, 0.0, 0.0, 1.0]
lights: []
"""


def main(out: Path = OUT, verbose: bool = True) -> None:
    """Write the scene into ``out`` (default ``assets/checkerboard``)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data = board_glb()
    (out / "board.glb").write_bytes(data)
    (out / "scene.yaml").write_text(SCENE_YAML.format(frames=len(VIEWS), keyframes=_keyframes()), encoding="utf-8")
    if verbose:
        print(f"board.glb: {len(data) / 1024:.0f} KiB, scene.yaml: {len(VIEWS)} views -> {out}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT)
