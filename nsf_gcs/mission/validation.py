"""pydantic's validation errors as the lines a user reads: one per problem, naming the field.

Shared by every file we load (missions, campaigns): the same wording everywhere, and the same
noise taken out of pydantic's locations.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pydantic import ValidationError

__all__ = ["describe_error", "problem_lines"]

# pydantic adds union members and validator names to an error's location ("float", "str",
# "function-after", "list[...]", a model's class name); they mean nothing to the user.
_NOISE_PREFIXES = ("function-", "tagged-", "float", "str", "int", "dict[", "tuple[", "list[")


def _field_path(loc: tuple[int | str, ...], models: tuple[str, ...]) -> str:
    path = ""
    for part in loc:
        if isinstance(part, str) and (part.startswith(_NOISE_PREFIXES) or part in models):
            continue
        if isinstance(part, int):
            path += f"[{part}]"
        else:
            path += f".{part}" if path else part
    return path or "(top level)"


def describe_error(error: Mapping[str, Any], models: tuple[str, ...] = ()) -> str:
    """One error as `field.path: message (got value)`; `models` are class names to leave out
    of the path (nested models pydantic names when a field is a union with them)."""
    message = str(error.get("msg", "invalid value")).removeprefix("Value error, ")
    kind = error.get("type", "")
    if kind == "extra_forbidden":
        message = "unknown field (check the spelling; units are part of field names, e.g. _s, _m)"
    elif kind == "missing":
        message = "required field is missing"
    given = error.get("input")
    shown = "" if kind in ("missing", "extra_forbidden") or isinstance(given, dict) else (
        f" (got {given!r})"
    )
    return f"{_field_path(tuple(error.get('loc', ())), models)}: {message}{shown}"


def problem_lines(exc: ValidationError, models: tuple[str, ...] = ()) -> list[str]:
    """Every problem once (a union reports one error per member with the same message)."""
    lines: list[str] = []
    for error in exc.errors(include_url=False):
        line = describe_error(error, models)
        if line not in lines:
            lines.append(line)
    return lines
