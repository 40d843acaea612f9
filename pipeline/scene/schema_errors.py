"""pydantic's validation errors as the scene file's one-line messages: ``file: key.path: what, got X``.

The schema (:mod:`pipeline.scene.schema`) raises pydantic errors; this module words them once for
every section: ``camera.fx: must be > 0, got -3``, ``meshes[1].pth: unknown key (did you mean
'path'?)``, and adds ``(and N more problems)`` when pydantic found several.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from pydantic import ValidationError
from pydantic_core import PydanticCustomError

from pipeline.checks import format_literal
from pipeline.errors import CamloopError

__all__ = ["key_error", "unknown_key_error", "error_from_validation", "first_message"]

_SIMPLE = {
    "finite_number": "must be a finite number",
    "float_type": "must be a number",
    "float_parsing": "must be a number",
    "int_type": "must be an integer",
    "int_parsing": "must be an integer",
    "int_from_float": "must be an integer",
    "bool_type": "must be true or false",
    "bool_parsing": "must be true or false",
    "string_type": "must be a string",
    "list_type": "must be a list",
    "tuple_type": "must be a list",
    "dict_type": "must be a mapping",
    "model_type": "must be a mapping",
    "model_attributes_type": "must be a mapping",
}
_COMPARISONS = {"greater_than": (">", "gt"), "greater_than_equal": (">=", "ge"),
                "less_than": ("<", "lt"), "less_than_equal": ("<=", "le")}


def key_error(path: Sequence[Any], message: str) -> PydanticCustomError:
    """A validator's error about the sub-key ``path`` of the model being validated."""
    return PydanticCustomError("scene_key", "{message}", {"path": tuple(path), "message": message})


def unknown_key_error(key: str, hint: str) -> PydanticCustomError:
    """A key the section does not have; ``hint`` is `` (did you mean 'x'?)`` or the allowed keys."""
    return PydanticCustomError("unknown_key", "unknown key", {"key": key, "hint": hint})


def _number_hint(value: Any) -> str:
    """`` (YAML reads 1e308 as text; write 1.0e+308)`` for a string YAML 1.1 does not take as a float
    (no dot, or an exponent without a sign) that Python does, else ''."""
    if not isinstance(value, str) or len(value) > 40:
        return ""
    try:
        float(value)
    except ValueError:
        return ""
    mantissa, _, exponent = value.strip().lower().partition("e")
    if not exponent or mantissa in ("", "+", "-") or "_" in value:
        return ""
    mantissa = mantissa if "." in mantissa else mantissa + ".0"
    exponent = exponent if exponent[0] in "+-" else "+" + exponent
    return f" (YAML reads {value} as text; write {mantissa}e{exponent})"


def _loc_path(loc: Sequence[Any]) -> str:
    """('meshes', 1, 'path') -> 'meshes[1].path'."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _message(err: dict[str, Any]) -> tuple[tuple[Any, ...], str]:
    """One pydantic error -> (key path, 'what, got X')."""
    kind, ctx, loc = err["type"], err.get("ctx") or {}, tuple(err["loc"])
    value = err.get("input")
    if kind == "scene_key":  # raised by our own validators: a message about a sub-key
        return loc + tuple(ctx["path"]), ctx["message"]
    if kind == "unknown_key":
        return loc + (ctx["key"],), "unknown key" + ctx["hint"]
    if kind == "missing":
        return loc, "required key missing"
    if kind == "extra_forbidden":
        return loc, "unknown key"
    if kind in _SIMPLE:
        text = _SIMPLE[kind] + (_number_hint(value) if kind in ("float_type", "float_parsing") else "")
    elif kind in _COMPARISONS:
        op, key = _COMPARISONS[kind]
        text = f"must be {op} {format_literal(ctx[key])}"
    elif kind in ("too_short", "too_long"):
        lo, hi = ctx.get("min_length"), ctx.get("max_length")
        n = lo if kind == "too_short" else hi
        text = f"must have {'at least' if kind == 'too_short' else 'at most'} {n} item{'s' if n != 1 else ''}"
    elif kind == "literal_error":
        text = f"must be one of {ctx.get('expected', '')}"
    elif kind in ("value_error", "assertion_error"):
        text = str(ctx.get("error", err["msg"]))
    else:
        text = err["msg"]
    return loc, f"{text}, got {format_literal(value)}"


def first_message(exc: ValidationError) -> tuple[tuple[Any, ...], str]:
    """The key path and the message of the first problem pydantic found."""
    return _message(exc.errors(include_url=False)[0])


def error_from_validation(exc: ValidationError, file: str | None, prefix: tuple[Any, ...] = ()) -> CamloopError:
    """The first problem as a CamloopError naming ``file`` and the key path under ``prefix``."""
    errors = exc.errors(include_url=False)
    loc, text = _message(errors[0])
    if len(errors) > 1:
        text += f" (and {len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})"
    return CamloopError(text, file=file, field=_loc_path(prefix + loc) or None)
