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
from nsf_gcs.mission.validation import problem_lines

__all__ = ["ConfigError", "load_mission", "mission_from_mapping"]

MAX_FILE_BYTES = 1_000_000  # a mission file is a few kB; refuse to parse anything huge


def mission_from_mapping(data: Mapping[str, Any], source: str = "<mission>") -> Mission:
    """Validate already-parsed TOML data; ``source`` names the file in messages."""
    try:
        return Mission.model_validate(dict(data))
    except ValidationError as exc:
        lines = problem_lines(exc)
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
