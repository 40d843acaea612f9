"""Maps of the image plane: rotating an image about its centre (the textbook's exercise 2.4 #2).

Pixels follow docs/CONVENTIONS.md: ``(u, v)`` = (column, row), v down, integers at pixel centres, so
the centre of a ``W x H`` image is ``((W - 1) / 2, (H - 1) / 2)`` (the middle pixel centre, not
``(W / 2, H / 2)``: with the latter a 90 degree turn of a square image is off by a pixel).
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from pipeline.checks import check_positive_int, check_real

__all__ = ["image_rotation_matrix"]

_QUARTER_TURNS = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))   # (cos, sin) of k * 90 degrees


def image_rotation_matrix(width: int, height: int, angle_deg: float, scale: float = 1.0) -> NDArray[np.float64]:
    """The 2x3 affine map rotating an image by ``angle_deg`` about its centre, counter-clockwise on screen.

    The textbook's answer C.1 #2 (the top two rows of its 3x3 ``M``): with ``a = s cos θ``,
    ``b = s sin θ`` and the centre ``(c_x, c_y) = ((W - 1) / 2, (H - 1) / 2)``,

        M = [[ a, b, (1 - a) c_x - b c_y],
             [-b, a, b c_x + (1 - a) c_y]]

    maps a source pixel ``(u, v, 1)`` to its place in the rotated image: translate the centre to
    the origin, rotate (``[[cos, sin], [-sin, cos]]``: positive angles turn counter-clockwise as
    seen, because v points down), translate back. It is ``cv2.getRotationMatrix2D(centre, angle_deg,
    scale)`` evaluated the same way, so ``cv2.warpAffine(image, M, (W, H))`` applies it; multiples
    of 90 degrees use exact cosines and sines (OpenCV's ``cos(90°)`` is 6e-17), so a quarter turn of a
    square image is exactly ``np.rot90``.

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    angle_deg : float
        Rotation angle in degrees, counter-clockwise on screen.
    scale : float
        Isotropic scale about the centre (> 0).

    Returns
    -------
    M : (2, 3) float64
    """
    width = check_positive_int(width, "width", 1 << 30)
    height = check_positive_int(height, "height", 1 << 30)
    angle = check_real(angle_deg, "angle_deg")
    scale = check_real(scale, "scale", positive=True)
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    if angle % 90.0 == 0.0:
        cos, sin = _QUARTER_TURNS[int(round(angle / 90.0)) % 4]
        a, b = scale * cos, scale * sin
    else:
        theta = math.radians(angle)
        a, b = math.cos(theta) * scale, math.sin(theta) * scale
    return np.array([[a, b, (1.0 - a) * cx - b * cy], [-b, a, b * cx + (1.0 - a) * cy]])
