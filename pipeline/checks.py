"""Argument checks and value formatting shared by every library function: one wording for every ValueError.

Messages name the argument (with the index of the first bad item of a batch) and the value, on one
line, e.g. ``T_world_cam[6]: must be finite, got [[nan, ...]]``.
"""
from __future__ import annotations

import math
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from pipeline.geometry.camera import Intrinsics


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


# ----------------------------------------------------------------------------- scene-file style values
# Shared by the scene loader, the trajectory samplers and the render modules (noise, rig).


def format_literal(value: Any, limit: int = 80) -> str:
    """A value as the scene file would write it (YAML flow style), for one-line error messages.

    ``-3``, ``1.5``, ``[1, 0, 0.5]``, ``'abc'``, ``true``, ``null``, ``{a: 1}``; numpy scalars and
    arrays print like the Python numbers and lists they hold; floats with an integer value print as
    integers, others with 9 significant digits. At most ``limit`` characters (cut with ``...``):
    containers are formatted item by item and stop once the text is that long, so a huge array costs
    only what is printed.
    """
    text = _literal(value, limit + 1)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _literal(value: Any, budget: int) -> str:
    """:func:`format_literal` without the cut; stops adding items once longer than ``budget``."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return str(int(v)) if v.is_integer() and abs(v) < 1e15 else f"{v:.9g}"
    if value is None:
        return "null"
    if isinstance(value, np.ndarray):
        if value.ndim == 0:
            return _literal(value.item(), budget)
        return _items("[", "]", (_literal(row, budget) for row in value), budget)
    if isinstance(value, (list, tuple)):
        return _items("[", "]", (_literal(v, budget) for v in value), budget)
    if isinstance(value, dict):
        return _items("{", "}", (f"{k}: {_literal(v, budget)}" for k, v in value.items()), budget)
    if isinstance(value, str) and len(value) > budget:
        value = value[:budget]
    return repr(value)


def _items(open_: str, close: str, parts: Iterator[str], budget: int) -> str:
    text = open_
    for k, part in enumerate(parts):
        text += (", " if k else "") + part
        if len(text) > budget:
            return text
    return text + close


def check_intrinsics(intrinsics: Any, name: str = "intrinsics") -> Intrinsics:
    """``intrinsics`` itself when it is a :class:`pipeline.geometry.camera.Intrinsics`, else ValueError."""
    from pipeline.geometry.camera import Intrinsics  # imported here: the geometry modules import this one

    if not isinstance(intrinsics, Intrinsics):
        raise ValueError(f"{name}: must be an Intrinsics, got {type(intrinsics).__name__}")
    return intrinsics


def check_nonnegative(value: Any, name: str, *, positive: bool = False) -> float:
    """A finite real number >= 0 (> 0 with ``positive``) as a float, else ValueError."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name}: must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < 0 or (positive and v == 0):
        raise ValueError(f"{name}: must be {'> 0' if positive else '>= 0'}, got {value!r}")
    return v


def check_depth_image(depth: ArrayLike, name: str = "depth", shape: tuple[int, int] | None = None
                      ) -> NDArray[np.floating]:
    """A non-empty 2-D floating-point depth image (z in metres), of ``shape`` (H, W) when given."""
    arr = np.asarray(depth)
    ok = arr.ndim == 2 and np.issubdtype(arr.dtype, np.floating) and arr.size > 0
    if not ok or (shape is not None and arr.shape != tuple(shape)):
        want = "an (H, W)" if shape is None else f"a {tuple(shape)}"
        raise ValueError(f"{name}: must be {want} float array of z in metres, got shape {arr.shape} "
                         f"dtype {arr.dtype}")
    return arr
