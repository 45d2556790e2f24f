"""Schema errors in the project's words: one line, `field: what was expected, got what`.

Every file or record a user or a machine writes is validated with pydantic v2; this renders the first error it
reports the way the project reports bad input (the caller puts the file's name in front), and holds what the
schemas of the YAML files share: their field types, a key given twice refused, a check across fields that names
the field it is about.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError
from pydantic_core import PydanticCustomError

# Field types of YAML files, strict: YAML's `true` is no number and `"0.3"` no number (pydantic's lax mode would
# take both); an integer is taken for a float.
Finite = Annotated[float, Strict(), Field(allow_inf_nan=False)]
Positive = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Strict(), Field(ge=0, allow_inf_nan=False)]
Integer = Annotated[int, Strict()]
Name = Annotated[str, Strict(), Field(min_length=1)]
Pair = Annotated[tuple[Finite, ...], Field(min_length=2, max_length=2)]
Vector3 = Annotated[tuple[Finite, ...], Field(min_length=3, max_length=3)]

# What a file's author writes: JSON and YAML have lists and mappings, not pydantic's tuples and dictionaries.
_FILE_WORDS = {"a valid tuple": "a list", "a valid dictionary": "a mapping"}
_LOCATED = "located"  # the error type of `invalid`: its context says which field it is about


class Record(BaseModel):
    """A section of a file: its fields only, read-only once validated."""

    # Built on first use, not on import: a command's --help pays nothing for the schemas.
    model_config = ConfigDict(extra="forbid", frozen=True, defer_build=True)


R = TypeVar("R", bound=Record)


def invalid(message: str, *at: int | str) -> PydanticCustomError:
    """A failed check across fields, raised in a validator, about the field at `at` below the validated object
    (`invalid("lower limit 1 > upper limit 0", "position_limits")`): rendered at that field's path."""
    return PydanticCustomError(_LOCATED, message, {"at": at})


def read_yaml(path: Path, error: type[Exception]) -> Any:
    """A YAML file's data (plain data only: a safe loader), or `error` in one line naming the file and, for
    YAML that does not parse, its line; a key given twice in one mapping is refused (YAML keeps the last)."""
    try:
        return yaml.load(path.read_text(), Loader=_UniqueKeyLoader)
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{path}: cannot read it ({exc})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" line {mark.line + 1}:" if mark is not None else ""
        raise error(f"{path}:{line} not valid YAML ({getattr(exc, 'problem', None) or exc})") from None


class _UniqueKeyLoader(yaml.SafeLoader):
    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {key!r} given twice in one mapping", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def validated(schema: type[R], data: Any, where: str | Path, error: type[Exception], *,
              name_key: str | None = None, strings: bool = False) -> R:
    """`data` validated by `schema`, or `error` with `where: field: what was expected` (see
    describe_validation_error for `name_key`); `strings`: the values are text to be parsed (CSV)."""
    try:
        return schema.model_validate_strings(data) if strings else schema.model_validate(data)
    except ValidationError as exc:
        raise error(f"{where}: {describe_validation_error(exc, data, name_key=name_key)}") from None


def describe_validation_error(error: ValidationError, data: Any, *, name_key: str | None = None) -> str:
    """pydantic's first error in the project's words: `field: expected ..., got ...`, the field named as far as
    it reaches into `data`, the input that was validated (None when it was not parsed, e.g. bad JSON). With
    `name_key`, a list item that is a mapping is also named by its value there: `joints[3] (l_knee).kp`."""
    first = error.errors(include_url=False)[0]
    kind, message = first["type"], first["msg"]
    if kind == "json_invalid":
        return f"not valid JSON ({message.removeprefix('Invalid JSON: ')})"
    context = first.get("ctx", {})
    loc = (*first["loc"], *context["at"]) if kind == _LOCATED else first["loc"]
    path = field_path(data, loc, name_key)
    if kind == _LOCATED and context["at"] and path == field_path(data, loc[:-1], name_key):
        path = f"{path}.{loc[-1]}" if path else str(loc[-1])  # a check about a field left out still names it
    if kind == "missing":
        return f"{path}.{loc[-1]}: missing required field" if path else f"{loc[-1]}: missing required field"
    if kind in ("extra_forbidden", "unexpected_keyword_argument"):
        return f"{path}: unknown field"
    if kind in ("value_error", _LOCATED):  # our own checks; the record-wide ones name their fields themselves
        reason = message.removeprefix("Value error, ")
        return f"{path}: {reason}" if path else reason
    got = repr(first["input"])
    got = got if len(got) <= 40 else got[:37] + "..."
    if kind == "string_pattern_mismatch":
        return f"{path}: expected a string matching {context['pattern']}, got {got}"
    if kind == "too_long":
        return f"{path}: expected at most {context['max_length']} items, got {context['actual_length']}"
    if kind == "too_short":
        return f"{path}: expected at least {context['min_length']} items, got {context['actual_length']}"
    if message.startswith("Input should be "):
        expected = message.removeprefix("Input should be ")
        return f"{path or '<record>'}: expected {_FILE_WORDS.get(expected, expected)}, got {got}"
    return f"{path or '<record>'}: {message}, got {got}"


def field_path(data: Any, loc: tuple[int | str, ...], name_key: str | None = None) -> str:
    """`commands.lin_vel_x[1]` for a pydantic location, as far as it reaches into the data: the union member
    names pydantic puts in a location, and a missing field, are not in it."""
    path = ""
    for key in loc:
        if isinstance(data, list) and isinstance(key, int) and 0 <= key < len(data):
            data, path = data[key], f"{path}[{key}]"
            if name_key is not None and isinstance(data, dict) and isinstance(data.get(name_key), str):
                path = f"{path} ({data[name_key]})"
        elif isinstance(data, dict) and (key in data or str(key) in data):
            data = data[key] if key in data else data[str(key)]
            path = f"{path}.{key}" if path else str(key)
    return path
