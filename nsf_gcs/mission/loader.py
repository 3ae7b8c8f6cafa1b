"""Load a mission TOML file into a validated :class:`~nsf_gcs.mission.model.Mission`.

Every failure becomes a :class:`ConfigError` whose message names the file, the field path
(``vehicles[1].max_speed_m_s``) and what is allowed, so an operator can fix the file without
reading a traceback.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from nsf_gcs.mission.errors import ConfigError
from nsf_gcs.mission.model import Mission

__all__ = ["ConfigError", "load_mission", "mission_from_mapping"]

MAX_FILE_BYTES = 1_000_000  # a mission file is a few kB; refuse to parse anything huge


def _field_path(loc: tuple[int | str, ...]) -> str:
    path = ""
    for part in loc:
        if isinstance(part, int):
            path += f"[{part}]"
        else:
            path += f".{part}" if path else str(part)
    return path or "(top level)"


def _describe(error: Mapping[str, Any]) -> str:
    loc = tuple(error.get("loc", ()))
    # pydantic adds the union member / validator name to loc ("float", "str", "function-after");
    # they mean nothing to the operator.
    noise = ("function-", "tagged-", "float", "str", "int", "dict[", "tuple[")
    loc = tuple(p for p in loc if not (isinstance(p, str) and p.startswith(noise)))
    message = str(error.get("msg", "invalid value"))
    message = message.removeprefix("Value error, ")
    kind = error.get("type", "")
    if kind == "extra_forbidden":
        message = "unknown field (check the spelling; units are part of field names, e.g. _s, _m)"
    elif kind == "missing":
        message = "required field is missing"
    given = error.get("input")
    shown = "" if kind in ("missing", "extra_forbidden") or isinstance(given, dict) else (
        f" (got {given!r})"
    )
    return f"{_field_path(loc)}: {message}{shown}"


def mission_from_mapping(data: Mapping[str, Any], source: str = "<mission>") -> Mission:
    """Validate already-parsed TOML data; ``source`` names the file in messages."""
    try:
        return Mission.model_validate(dict(data))
    except ValidationError as exc:
        # One line per problem; unions report one error per member, keep each message once.
        lines: list[str] = []
        for error in exc.errors(include_url=False):
            line = _describe(error)
            if line not in lines:
                lines.append(line)
        raise ConfigError(f"{source}: invalid mission:\n  " + "\n  ".join(lines)) from None


def load_mission(path: str | Path) -> Mission:
    """Read and validate a mission TOML file.

    Raises :class:`ConfigError` for a missing or unreadable file, a TOML syntax error (with its
    line and column) or a value outside what the model allows (with the field path).
    """
    file = Path(path)
    try:
        raw = file.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{file}: cannot read mission file: {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError(f"{file}: larger than {MAX_FILE_BYTES} bytes; not a mission file")
    try:
        text = raw.decode("utf-8")
        data = tomllib.loads(text)
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{file}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{file}: TOML syntax error: {exc}") from None
    return mission_from_mapping(data, str(file))
