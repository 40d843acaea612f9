"""Argument checks and value formatting: the one wording of every error a library function raises.

Messages are one line that names the argument (with the index of the first bad item of a batch)
and shows the value, e.g. ``T_world_cam[6]: must be finite, got [[nan, ...]]`` or
``fx: must be > 0, got -3``. Checks of single user-facing fields (:func:`check_real`,
:func:`check_positive_int`) raise :class:`~pipeline.errors.CamloopError` with ``field`` set, so a
caller can prefix its own key path (``camera.fx``); checks of arrays raise ``ValueError``.
"""
from __future__ import annotations

import itertools
import math
import numbers
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.errors import CamloopError

if TYPE_CHECKING:
    from pipeline.geometry.camera import Intrinsics

__all__ = [
    "MAX_IMAGE_SIDE",
    "MAX_PIXELS",
    "check_image_size",
    "available_memory_bytes",
    "available_cores",
    "format_value",
    "first_index",
    "label",
    "as_array",
    "field_error",
    "check_real",
    "check_positive_int",
    "check_finite",
    "check_points",
    "check_vectors",
    "check_4x4",
    "check_intrinsics",
    "check_nonnegative",
    "check_depth_image",
    "format_literal",
]

MAX_IMAGE_SIDE = 16384
"""Largest image width or height, in pixels (every source: a scene's cameras, --width/--height, a lens's
wider render)."""
MAX_PIXELS = 8192 * 8192
"""Largest image, in pixels, of every camera camloop renders or reads: one render of this size (colour,
depth, OSMesa buffers, the lens resampling) takes a few GB."""

_MAX_ITEMS = 8          # items of a list or mapping shown before "..."
_MAX_DEPTH = 3          # nesting of lists and mappings shown before "[...]"
_ARRAY_THRESHOLD = 64   # arrays with more entries print their first and last 3 per axis only
_MAX_CHARS = 200        # characters of a list's items (each level) or of any other object's text


# ----------------------------------------------------------------------------- formatting

def format_value(value: Any) -> str:
    """The value as an error message shows it: one line, bounded length.

    Numbers print as Python prints them (``-3``, ``0.5``, ``nan``), strings quoted, numpy arrays
    as numpy prints them with 9 significant digits and ``", "`` between items (``[1., nan, 0.]``;
    past 64 entries only the first and last 3 per axis), lists, tuples and mappings item by item
    (``[0.1, 0.2]``; past 8 items ``...``). Only what is shown is read: a huge list or array is
    never converted or scanned as a whole.
    """
    return _format(value, 0).replace("\n", "")


def _format(value: Any, depth: int) -> str:
    if isinstance(value, np.ndarray):
        if value.ndim == 0:
            return _format(value.item(), depth)
        if value.dtype == object:   # items are any Python objects: format them like a list's
            items = (_format(v, depth + 1) for v in itertools.islice(value.flat, _MAX_ITEMS))
            return _join("[", items, value.size > _MAX_ITEMS, "]")
        return np.array2string(value, precision=9, separator=", ", max_line_width=10**6,
                               threshold=_ARRAY_THRESHOLD, edgeitems=3)
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, numbers.Integral):
        return _int_text(int(value))
    if isinstance(value, numbers.Real):
        return repr(float(value))
    if isinstance(value, (str, bytes)):
        return _clip(repr(value[: _MAX_CHARS + 1]))
    if isinstance(value, Mapping):
        if depth >= _MAX_DEPTH:   # shared sub-mappings (a YAML alias bomb) would multiply the work
            return "{...}" if len(value) else "{}"
        items = (f"{_format(k, depth + 1)}: {_format(v, depth + 1)}"
                 for k, v in itertools.islice(value.items(), _MAX_ITEMS))
        return _join("{", items, len(value) > _MAX_ITEMS, "}")
    if isinstance(value, Sequence):
        open_, close = ("(", ")") if isinstance(value, tuple) else ("[", "]")
        if depth >= _MAX_DEPTH:
            return open_ + ("..." if len(value) else "") + close
        items = (_format(v, depth + 1) for v in itertools.islice(value, _MAX_ITEMS))
        return _join(open_, items, len(value) > _MAX_ITEMS, close)
    return _clip(repr(value))


def _int_text(value: int) -> str:
    """``str(value)``, but a huge integer (slow to print, refused past 4300 digits) by its size only."""
    if value.bit_length() <= 256:
        return str(value)
    return f"{'-' if value < 0 else ''}<an integer of about {round(value.bit_length() * math.log10(2))} digits>"


def _join(open_: str, items: Iterator[str], more: bool, close: str) -> str:
    """``[a, b, ...]``: items formatted (lazily) until about _MAX_CHARS are used."""
    parts: list[str] = []
    used = 0
    for text in items:
        if used > _MAX_CHARS:
            more = True
            break
        parts.append(text)
        used += len(text) + 2
    return open_ + ", ".join(parts + (["..."] if more else [])) + close


def _clip(text: str) -> str:
    return text if len(text) <= _MAX_CHARS else text[:_MAX_CHARS - 3] + "..."


# ----------------------------------------------------------------------------- batches

def first_index(mask: NDArray[np.bool_]) -> tuple[int, ...]:
    """Index of the first True item of a batch mask; () for a single item."""
    if mask.ndim == 0:
        return ()
    return tuple(int(i) for i in np.argwhere(mask)[0])


def label(name: str, index: tuple[int, ...]) -> str:
    """``q`` for a single item, ``q[3]`` / ``q[1, 2]`` for an item of a batch."""
    return f"{name}[{', '.join(map(str, index))}]" if index else name


def as_array(x: ArrayLike, name: str, item_shape: tuple[int, ...]) -> NDArray[np.float64]:
    """``x`` as float64 of shape ``(..., *item_shape)`` with finite entries, else ValueError.

    The message names the first non-finite item of a batch: ``q[3]: must be finite, got [...]``.
    """
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: must be an array of numbers, got {format_value(x)}") from exc
    k = len(item_shape)
    if a.ndim < k or a.shape[a.ndim - k:] != item_shape:
        want = ", ".join(["..."] + [str(n) for n in item_shape])
        raise ValueError(f"{name}: must have shape ({want}), got shape {a.shape}")
    if not np.isfinite(a).all():
        bad = ~np.isfinite(a).reshape(a.shape[: a.ndim - k] + (-1,)).all(axis=-1)
        index = first_index(bad)
        raise ValueError(f"{label(name, index)}: must be finite, got {format_value(a[index])}")
    return a


def check_finite(arr: NDArray[np.float64], name: str) -> None:
    """ValueError naming the first non-finite entry: ``points: must be finite, got nan at index (2, 1)``."""
    # One cheap reduction first: a finite sum proves every entry finite (overflow can only make it
    # non-finite, and then the exact per-entry test below decides).
    if arr.size and not np.isfinite(np.add.reduce(arr, axis=None)):
        bad = ~np.isfinite(arr)
        if bad.any():
            first = tuple(int(i) for i in np.argwhere(bad)[0])
            where = first if arr.ndim > 1 else first[0]
            raise ValueError(f"{name}: must be finite, got {format_value(arr[first])} at index {where}")


def check_points(values: ArrayLike, name: str, width: int) -> NDArray[np.float64]:
    """``values`` as finite (N, width) float64; a single (width,) row is accepted as N = 1."""
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a numeric (N, {width}) array, got {format_value(values)}") from None
    if arr.ndim == 1 and arr.shape[0] == width:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"{name}: must have shape (N, {width}), got shape {arr.shape}")
    check_finite(arr, name)
    return arr


def check_vectors(values: ArrayLike, name: str) -> NDArray[np.float64]:
    """``values`` as finite (3,) or (..., 3) float64."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim < 1 or arr.shape[-1] != 3:
        raise ValueError(f"{name}: must have shape (3,) or (..., 3), got shape {arr.shape}")
    check_finite(arr, name)
    return arr


def check_4x4(values: ArrayLike, name: str) -> NDArray[np.float64]:
    """``values`` as finite (..., 4, 4) float64 (homogeneous matrices; the last row is not checked)."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim < 2 or arr.shape[-2:] != (4, 4):
        raise ValueError(f"{name}: must have shape (..., 4, 4), got shape {arr.shape}")
    check_finite(arr, name)
    return arr


# ----------------------------------------------------------------------------- single fields

def field_error(field: str, message: str, value: Any) -> CamloopError:
    """``CamloopError("{message}, got {value}", field=field)``: str() is ``field: message, got value``."""
    return CamloopError(f"{message}, got {format_value(value)}", field=field)


def check_real(value: Any, name: str, positive: bool = False) -> float:
    """A finite real number (not a bool), ``> 0`` if ``positive``, as float; else CamloopError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise field_error(name, "must be a number", value)
    value_f = float(value)
    if not math.isfinite(value_f):
        raise field_error(name, "must be finite", value)
    if positive and not value_f > 0.0:
        raise field_error(name, "must be > 0", value)
    return value_f


def check_positive_int(value: Any, name: str, maximum: int) -> int:
    """An integer (not a bool) in ``[1, maximum]``, as int; else CamloopError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise field_error(name, "must be a positive integer", value)
    if not 1 <= int(value) <= maximum:
        raise field_error(name, f"must be an integer in [1, {maximum}]", value)
    return int(value)


def check_image_size(width: int, height: int, name: str) -> None:
    """CamloopError (``field=name``) when a ``width`` x ``height`` image exceeds :data:`MAX_IMAGE_SIDE`
    a side or :data:`MAX_PIXELS` in all: the one cap of every source of a resolution."""
    if width > MAX_IMAGE_SIDE or height > MAX_IMAGE_SIDE:
        raise CamloopError(f"{width}x{height} is more than {MAX_IMAGE_SIDE} pixels a side", field=name)
    if width * height > MAX_PIXELS:
        raise CamloopError(f"{width}x{height} is {width * height} pixels, more than the {MAX_PIXELS} "
                           f"(8192x8192) an image may have", field=name)


def check_intrinsics(value: Any, name: str = "intrinsics") -> Intrinsics:
    """``value`` if it is an :class:`~pipeline.geometry.camera.Intrinsics`, else ValueError."""
    from pipeline.geometry.camera import Intrinsics  # camera imports this module

    if not isinstance(value, Intrinsics):
        raise ValueError(f"{name}: must be an Intrinsics, got {type(value).__name__}")
    return value



# ----------------------------------------------------------------------------- the machine


def available_memory_bytes() -> int:
    """Memory the process can use now: MemAvailable of /proc/meminfo, else total physical memory."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))


def available_cores() -> int:
    """CPU cores this process may run on (its affinity mask; all cores where there is none)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)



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
    """:func:`format_literal` without the cut; stops adding items once longer than ``budget``.

    Each item gets only the budget left, so the work is bounded by what is printed whatever the value
    holds: a nesting deeper than the budget or a list of shared sub-lists (a YAML alias bomb) included.
    """
    if budget <= 0:
        return "..."
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return _int_text(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return str(int(v)) if v.is_integer() and abs(v) < 1e15 else f"{v:.9g}"
    if value is None:
        return "null"
    if isinstance(value, np.ndarray):
        if value.ndim == 0:
            return _literal(value.item(), budget)
        return _items("[", "]", value, budget)
    if isinstance(value, (list, tuple)):
        return _items("[", "]", value, budget)
    if isinstance(value, (set, frozenset)):
        return _items("{", "}", value, budget)
    if isinstance(value, dict):
        return _items("{", "}", value.items(), budget, keyed=True)
    if isinstance(value, (str, bytes)):
        return repr(value[:budget])
    return _clip(repr(value))


def _items(open_: str, close: str, items: Iterable[Any], budget: int, keyed: bool = False) -> str:
    """``[a, b, ...`` item by item, each formatted with the budget left; stops once past ``budget``.
    ``keyed``: the items are ``(key, value)`` pairs, written ``key: value``."""
    text = open_
    for k, item in enumerate(items):
        text += ", " if k else ""
        if keyed:
            key, item = item
            text += (key[:budget] if isinstance(key, str) else _literal(key, budget - len(text))) + ": "
        text += _literal(item, budget - len(text))
        if len(text) > budget:
            return text
    return text + close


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
