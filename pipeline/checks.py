"""Argument checks shared by the geometry modules: one wording for every ValueError.

Messages name the argument (with the index of the first bad item of a batch) and the value, on one
line, e.g. ``T_world_cam[6]: must be finite, got [[nan, ...]]``.
"""
from __future__ import annotations

import numpy as np


def format_value(value) -> str:
    """One line, full precision enough to reproduce a bug report."""
    if np.ndim(value) == 0:
        return repr(float(value))
    text = np.array2string(np.asarray(value), precision=9, separator=", ", max_line_width=10**6)
    return text.replace("\n", "")


def first_index(mask: np.ndarray) -> tuple[int, ...]:
    """Index of the first True item of a batch mask; () for a single item."""
    if mask.ndim == 0:
        return ()
    return tuple(int(i) for i in np.argwhere(mask)[0])


def label(name: str, index: tuple[int, ...]) -> str:
    """``q`` for a single item, ``q[3]`` / ``q[1, 2]`` for an item of a batch."""
    return f"{name}[{', '.join(map(str, index))}]" if index else name


def as_array(x, name: str, item_shape: tuple[int, ...]) -> np.ndarray:
    """``x`` as float64 of shape ``(..., *item_shape)`` with finite entries, else ValueError."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: must be an array of numbers, got {x!r}") from exc
    k = len(item_shape)
    if a.ndim < k or a.shape[a.ndim - k:] != item_shape:
        want = ", ".join(["..."] + [str(n) for n in item_shape])
        raise ValueError(f"{name}: must have shape ({want}), got shape {a.shape}")
    if not np.isfinite(a).all():
        bad = ~np.isfinite(a).reshape(a.shape[: a.ndim - k] + (-1,)).all(axis=-1)
        index = first_index(bad)
        raise ValueError(f"{label(name, index)}: must be finite, got {format_value(a[index])}")
    return a


def check_intrinsics(intrinsics, name: str = "intrinsics"):
    """``intrinsics`` itself when it is a :class:`pipeline.geometry.camera.Intrinsics`, else ValueError."""
    from pipeline.geometry.camera import Intrinsics  # camera imports this module

    if not isinstance(intrinsics, Intrinsics):
        raise ValueError(f"{name}: must be an Intrinsics, got {type(intrinsics).__name__}")
    return intrinsics
