"""pipeline.checks: the one wording of argument errors and the one value formatter."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.checks import (
    as_array,
    check_4x4,
    check_intrinsics,
    check_points,
    check_positive_int,
    check_real,
    check_vectors,
    field_error,
    format_value,
)
from pipeline.errors import CamloopError
from pipeline.geometry.camera import Intrinsics


class CountingSequence(Sequence):
    """A sequence of 10^12 zeros that counts how many items were read."""

    def __init__(self):
        self.reads = 0

    def __len__(self):
        return 10**12

    def __getitem__(self, i):
        if isinstance(i, slice):
            raise AssertionError("sliced")
        if not 0 <= i < len(self):
            raise IndexError(i)
        self.reads += 1
        return 0


@pytest.mark.parametrize("value, text", [
    (-3, "-3"),
    (0.0, "0.0"),
    (float("nan"), "nan"),
    (np.float64(640.5), "640.5"),
    (np.int64(7), "7"),
    (True, "True"),
    ("525", "'525'"),
    (None, "None"),
    ([0.1, 0.2, 0.0, float("nan")], "[0.1, 0.2, 0.0, nan]"),
    ((1, 2), "(1, 2)"),
    ({"fx": 3}, "{'fx': 3}"),
    (np.array([1.0, 2.0, 0.0, 0.0]), "[1., 2., 0., 0.]"),
    (np.array([0.0, 0.0, 1.0]), "[0., 0., 1.]"),
    (np.eye(2), "[[1., 0.], [0., 1.]]"),
    (np.array(2.5), "2.5"),
    (np.array([1.0, np.nan]), "[ 1., nan]"),
])
def test_format_value_prints_numbers_like_python_and_arrays_like_numpy_on_one_line(value, text):
    assert format_value(value) == text


def test_format_value_reads_only_what_it_prints():
    seq = CountingSequence()
    text = format_value(seq)
    assert text == "[0, 0, 0, 0, 0, 0, 0, 0, ...]" and seq.reads <= 9
    huge = np.broadcast_to(1.0, (10**12,))          # 8 TB if anything walked or copied it
    assert format_value(huge) == "[1., 1., 1., ..., 1., 1., 1.]"
    nested = [[list(range(100))] * 100] * 100
    assert len(format_value(nested)) < 1000 and format_value(nested).endswith(", ...], ...]")


@settings(max_examples=60, deadline=None)
@pytest.mark.slow
@given(st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=500),
                    lambda children: st.lists(children, max_size=30) | st.dictionaries(st.text(max_size=5), children,
                                                                                           max_size=30),
                    max_leaves=200))
def test_format_value_is_one_bounded_line_for_any_value(value):
    text = format_value(value)
    assert "\n" not in text
    assert len(text) < 5000


def test_format_value_keeps_full_precision_of_an_array_item():
    assert format_value(np.array([0.123456789012, 1e-12])) == "[1.23456789e-01, 1.00000000e-12]"
    assert format_value(np.array([2.23606797749979])) == "[2.236067977]"


def test_array_checks_name_the_argument_and_the_first_bad_item():
    a = np.ones((2, 5, 4))
    a[1, 3, 2] = np.inf
    with pytest.raises(ValueError, match=r"^q\[1, 3\]: must be finite, got \[ 1\., +1\., +inf, +1\.\]$"):
        as_array(a, "q", (4,))
    with pytest.raises(ValueError, match=r"^q: must have shape \(\.\.\., 4\), got shape \(3,\)$"):
        as_array(np.ones(3), "q", (4,))
    points = np.ones((4, 3))
    points[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"^points: must be finite, got nan at index \(2, 1\)$"):
        check_points(points, "points", 3)
    assert check_points([1.0, 2.0, 3.0], "p", 3).shape == (1, 3)
    with pytest.raises(ValueError, match=r"^eye: must have shape \(3,\) or \(\.\.\., 3\), got shape \(2,\)$"):
        check_vectors([1.0, 2.0], "eye")
    with pytest.raises(ValueError, match=r"^T: must have shape \(\.\.\., 4, 4\), got shape \(3, 3\)$"):
        check_4x4(np.eye(3), "T")


def test_field_checks_raise_camloop_errors_naming_the_field():
    with pytest.raises(CamloopError, match=r"^fx: must be > 0, got -3$") as err:
        check_real(-3, "fx", positive=True)
    assert err.value.field == "fx"
    with pytest.raises(CamloopError, match=r"^fx: must be a number, got '525'$"):
        check_real("525", "fx")
    with pytest.raises(CamloopError, match=r"^fx: must be a number, got True$"):
        check_real(True, "fx")
    with pytest.raises(CamloopError, match=r"^width: must be an integer in \[1, 100\], got 101$"):
        check_positive_int(101, "width", 100)
    with pytest.raises(CamloopError, match=r"^width: must be a positive integer, got 2\.5$"):
        check_positive_int(2.5, "width", 100)
    assert check_positive_int(np.int32(5), "width", 100) == 5 and check_real(np.float32(0.5), "x") == 0.5
    assert str(field_error("camera.model", "must be one of A, B", "C")) == "camera.model: must be one of A, B, got 'C'"


def test_check_intrinsics_accepts_only_intrinsics():
    intr = Intrinsics(64, 48, 50.0, 50.0, 31.5, 23.5)
    assert check_intrinsics(intr) is intr
    with pytest.raises(ValueError, match=r"^color_intrinsics: must be an Intrinsics, got tuple$"):
        check_intrinsics((64, 48), "color_intrinsics")
