"""Schema errors in the project's words: one line, `field: what was expected, got what`.

Every file or record a user or a machine writes is validated with pydantic v2; this renders the first error it
reports the way the project reports bad input (the caller puts the file's name in front).
"""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError


def describe_validation_error(error: ValidationError, data: Any) -> str:
    """pydantic's first error in the project's words: `field: expected ..., got ...`, the field named as far as
    it reaches into `data`, the input that was validated (None when it was not parsed, e.g. bad JSON)."""
    first = error.errors(include_url=False)[0]
    kind, message = first["type"], first["msg"]
    if kind == "json_invalid":
        return f"not valid JSON ({message.removeprefix('Invalid JSON: ')})"
    loc = first["loc"]
    path = field_path(data, loc)
    if kind == "missing":
        return f"{path}.{loc[-1]}: missing required field" if path else f"{loc[-1]}: missing required field"
    if kind in ("extra_forbidden", "unexpected_keyword_argument"):
        return f"{path}: unknown field"
    if kind == "value_error":  # our own checks; the record-wide ones name their fields themselves
        reason = message.removeprefix("Value error, ")
        return f"{path}: {reason}" if path else reason
    got = repr(first["input"])
    got = got if len(got) <= 40 else got[:37] + "..."
    context = first.get("ctx", {})
    if kind == "string_pattern_mismatch":
        return f"{path}: expected a string matching {context['pattern']}, got {got}"
    if kind == "too_long":
        return f"{path}: expected at most {context['max_length']} items, got {context['actual_length']}"
    if kind == "too_short":
        return f"{path}: expected at least {context['min_length']} items, got {context['actual_length']}"
    if message.startswith("Input should be "):
        return f"{path or '<record>'}: expected {message.removeprefix('Input should be ')}, got {got}"
    return f"{path or '<record>'}: {message}, got {got}"


def field_path(data: Any, loc: tuple[int | str, ...]) -> str:
    """`commands.lin_vel_x[1]` for a pydantic location, as far as it reaches into the data: the union member
    names pydantic puts in a location, and a missing field, are not in it."""
    path = ""
    for key in loc:
        if isinstance(data, list) and isinstance(key, int) and 0 <= key < len(data):
            data, path = data[key], f"{path}[{key}]"
        elif isinstance(data, dict) and str(key) in data:
            data, path = data[str(key)], f"{path}.{key}" if path else str(key)
    return path
