"""Config tables on pydantic: each table a pydantic dataclass whose construction errors are one line.

    @section("env")
    class EnvConfig:
        num_envs: Integer = Field(512, ge=1, description="parallel environments")

A table built with a bad value raises `ConfigError` (or the error class given) with pydantic's first error
in the project's words, the field named under the section: `env.num_envs: expected ..., got ...`. The value
types below accept what YAML writes (a list for a tuple, an integer for a number) and nothing looser (no
`true` for a number, no `"3"` for an integer).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Annotated, Any, TypeVar

from pydantic import ConfigDict, Field, ValidationError
from pydantic.dataclasses import dataclass as pydantic_dataclass

from hiwalk.schema import describe_validation_error

Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Integer = Annotated[int, Field(strict=True)]
Flag = Annotated[bool, Field(strict=True)]
Name = Annotated[str, Field(strict=True, min_length=1)]

Table = TypeVar("Table")


class ConfigError(ValueError):
    """A training setting that cannot be used; the message is one line naming the field."""


def section(name: str, error: type[Exception] = ConfigError) -> Callable[[type[Table]], type[Table]]:
    """The class as a validated table named `name`; `table.validate()` checks it again after in-place edits."""
    def build(cls: type[Table]) -> type[Table]:
        table = pydantic_dataclass(cls, config=ConfigDict(extra="forbid", validate_default=True))
        validate_arguments = table.__init__

        def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
            try:
                validate_arguments(self, *args, **kwargs)
            except ValidationError as exc:
                # every field named, so that an error on a default (one compared with a given field) names it
                given = {**dict.fromkeys(f.name for f in dataclasses.fields(table)), **kwargs}
                raise error(f"{name}.{describe_validation_error(exc, given)}") from None

        def validate(self: Any) -> None:
            type(self)(**{f.name: getattr(self, f.name) for f in dataclasses.fields(self)})

        table.__init__ = __init__  # type: ignore[method-assign]
        table.validate = validate  # type: ignore[attr-defined]
        return table
    return build
