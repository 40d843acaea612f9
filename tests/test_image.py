"""pipeline.geometry.image against OpenCV: cv2.getRotationMatrix2D, cv2.warpAffine and np.rot90."""
from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from pipeline.errors import CamloopError
from pipeline.geometry.image import image_rotation_matrix


@pytest.mark.parametrize("size", [(640, 480), (64, 64), (101, 37)])
@pytest.mark.parametrize("angle", [30.0, -12.5, 137.0, 0.1])
@pytest.mark.parametrize("scale", [1.0, 0.7])
def test_image_rotation_matrix_is_cv2_getRotationMatrix2D_about_the_middle_pixel_centre(size, angle, scale):
    w, h = size
    M = image_rotation_matrix(w, h, angle, scale)
    expected = cv2.getRotationMatrix2D(((w - 1) / 2.0, (h - 1) / 2.0), angle, scale)
    np.testing.assert_array_equal(M, expected)                     # evaluated the same way: bit for bit
    # the textbook's answer C.1 #2, by hand: T(c) R T(-c) with R = [[cos, sin], [-sin, cos]] (v down)
    c, s = scale * math.cos(math.radians(angle)), scale * math.sin(math.radians(angle))
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    book = np.array([[1, 0, cx], [0, 1, cy], [0, 0, 1]]) @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]]) \
        @ np.array([[1, 0, -cx], [0, 1, -cy], [0, 0, 1]])
    np.testing.assert_allclose(M, book[:2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(M @ [cx, cy, 1.0], [cx, cy], rtol=0, atol=1e-12)   # the centre stays


def test_quarter_turns_are_exact_and_equal_np_rot90_through_cv2_warpAffine():
    image = np.random.default_rng(1).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    for k, angle in enumerate((0.0, 90.0, 180.0, 270.0, 360.0, -90.0)):
        M = image_rotation_matrix(64, 64, angle)
        assert set(np.unique(M[:, :2])) <= {-1.0, 0.0, 1.0}
        turned = cv2.warpAffine(image, M, (64, 64), flags=cv2.INTER_LINEAR)
        np.testing.assert_array_equal(turned, np.rot90(image, k=(k if angle >= 0 else -1)))
        np.testing.assert_allclose(M, cv2.getRotationMatrix2D((31.5, 31.5), angle, 1.0), rtol=0, atol=1e-14)
    # the (W / 2, H / 2) centre of the book's remark moves a quarter turn by a whole pixel
    wrong = cv2.warpAffine(image, cv2.getRotationMatrix2D((32.0, 32.0), 90.0, 1.0), (64, 64))
    assert not np.array_equal(wrong, np.rot90(image))
    # counter-clockwise as seen: the top-right corner pixel goes to the top-left
    assert np.allclose(image_rotation_matrix(64, 64, 90.0) @ [63.0, 0.0, 1.0], [0.0, 0.0])


def test_image_rotation_matrix_rejects_bad_arguments_by_name():
    with pytest.raises(CamloopError, match="scale: must be > 0"):
        image_rotation_matrix(64, 48, 10.0, 0.0)
    with pytest.raises(CamloopError, match="width: must be a positive integer"):
        image_rotation_matrix(64.5, 48, 10.0)
    with pytest.raises(CamloopError, match="angle_deg: must be finite"):
        image_rotation_matrix(64, 48, float("nan"))
