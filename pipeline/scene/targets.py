"""Calibration targets: a checkerboard mesh and its inner corners, as OpenCV's calibration expects them.

The board frame is OpenCV's object frame (docs/CONVENTIONS.md): the board lies in ``z = 0``, its
first inner corner at the origin, +X along a row of corners, +Y down the columns, +Z into the board,
so a camera in front of it (at ``z < 0``, upright) sees +X to the right and +Y down, and the corners
come out of ``cv2.findChessboardCorners`` in :func:`checkerboard_corners`' order. The pose of the
board in the world, ``T_world_board``, is the scene mesh's ``T_world_mesh``; with the corners,
``cv2.calibrateCamera``'s ``rvec, tvec`` are ``T_cam_board``. The scene ``assets/checkerboard/``
(:func:`checkerboard_scene`, written by ``assets/make_checkerboard.py``) stands this board upright
and looks at it from ten views.
"""
from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from importlib.resources import as_file, files
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray

from pipeline.checks import check_positive_int, check_real, field_error

__all__ = ["checkerboard_mesh", "checkerboard_corners", "checkerboard_scene", "BLACK", "WHITE"]

BLACK = (0, 0, 0, 255)
"""RGBA of the dark squares (the square before the first inner corner is dark)."""
WHITE = (255, 255, 255, 255)
"""RGBA of the light squares and of the margin."""
_MAX_CORNERS = 1000


def _check_board(inner_corners: Any, square_m: Any) -> tuple[int, int, float]:
    if not isinstance(inner_corners, (tuple, list)) or len(inner_corners) != 2:
        raise field_error("inner_corners", "must be (corners per row, corners per column)", inner_corners)
    cols = check_positive_int(inner_corners[0], "inner_corners[0]", _MAX_CORNERS)
    rows = check_positive_int(inner_corners[1], "inner_corners[1]", _MAX_CORNERS)
    if cols < 2 or rows < 2:
        raise field_error("inner_corners", "must be at least (2, 2)", inner_corners)
    return cols, rows, check_real(square_m, "square_m", positive=True)


def checkerboard_corners(inner_corners: tuple[int, int] = (9, 6), square_m: float = 0.03) -> NDArray[np.float64]:
    """The inner corners of :func:`checkerboard_mesh` in the board frame, in ``cv2.findChessboardCorners`` order.

    Parameters
    ----------
    inner_corners : (cols, rows)
        Inner corners per row and per column: OpenCV's ``patternSize`` (9 x 6 has 10 x 7 squares).
    square_m : float
        Side of a square, metres.

    Returns
    -------
    corners : (rows * cols, 3) float64
        Row by row, left to right: corner ``i * cols + j`` at ``(j s, i s, 0)`` (OpenCV's usual
        ``objp``, scaled to metres).
    """
    cols, rows, s = _check_board(inner_corners, square_m)
    j, i = np.meshgrid(np.arange(cols, dtype=np.float64), np.arange(rows, dtype=np.float64))
    return np.stack([j.ravel() * s, i.ravel() * s, np.zeros(rows * cols)], axis=1)


def _quad(x0: float, y0: float, x1: float, y1: float) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """A rectangle in z = 0, its own 4 vertices, wound to face -z (towards a camera in front)."""
    vertices = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])
    return vertices, np.array([[0, 2, 1], [0, 3, 2]])


def checkerboard_mesh(inner_corners: tuple[int, int] = (9, 6), square_m: float = 0.03,
                      margin_squares: int = 1) -> trimesh.Trimesh:
    """A flat checkerboard in the board frame (module docstring), face-coloured, facing -Z.

    ``(cols + 1) x (rows + 1)`` squares of side ``square_m`` alternate :data:`BLACK` and
    :data:`WHITE` (the corner square at ``x, y in [-s, 0]`` is black), framed by a white margin of
    ``margin_squares`` squares (the quiet zone ``cv2.findChessboardCorners`` needs). Every square
    has its own four vertices, so the face colours are also exact vertex colours (what a glTF
    file stores) and edges stay sharp in a render.

    Parameters
    ----------
    inner_corners : (cols, rows)
        See :func:`checkerboard_corners`.
    square_m : float
        Side of a square, metres.
    margin_squares : int
        Width of the white border, in squares (>= 0).

    Returns
    -------
    trimesh.Trimesh
        ``2 (cols + 1) (rows + 1)`` triangles for the squares, 8 for a margin; normals -Z.
    """
    cols, rows, s = _check_board(inner_corners, square_m)
    if isinstance(margin_squares, bool) or not isinstance(margin_squares, int) or margin_squares < 0:
        raise field_error("margin_squares", "must be an integer >= 0", margin_squares)
    quads, colours = [], []
    for a in range(rows + 1):
        for b in range(cols + 1):
            quads.append(_quad((b - 1) * s, (a - 1) * s, b * s, a * s))
            colours.append(BLACK if (a + b) % 2 == 0 else WHITE)
    if margin_squares:
        m = margin_squares * s
        x0, y0, x1, y1 = -s, -s, cols * s, rows * s                  # the pattern's outline
        for rect in ((x0 - m, y0 - m, x1 + m, y0), (x0 - m, y1, x1 + m, y1 + m),   # top, bottom
                     (x0 - m, y0, x0, y1), (x1, y0, x1 + m, y1)):                   # left, right
            quads.append(_quad(*rect))
            colours.append(WHITE)
    vertices = np.concatenate([v for v, _ in quads])
    faces = np.concatenate([f + 4 * k for k, (_, f) in enumerate(quads)])
    face_colours = np.repeat(np.array(colours, dtype=np.uint8), 2, axis=0)
    normals = np.tile([0.0, 0.0, -1.0], (len(vertices), 1))
    return trimesh.Trimesh(vertices=vertices, faces=faces, vertex_normals=normals,
                           face_colors=face_colours, process=False)


@contextmanager
def checkerboard_scene() -> Iterator[Path]:
    """Path of the calibration scene's scene.yaml (``assets/checkerboard``, package data) while open.

    Its mesh is :func:`checkerboard_mesh` with the defaults (9 x 6 inner corners, 30 mm squares),
    ``T_world_mesh`` is ``T_world_board``; ten trajectory frames view it from every side.
    """
    with as_file(files("pipeline.assets").joinpath("checkerboard")) as folder:
        yield Path(folder) / "scene.yaml"
