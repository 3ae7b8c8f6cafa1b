"""The errors of the mission layer: every one is a `MissionError`.

`ConfigError` (also a ValueError) is the user's: a mission file or option that cannot be flown,
always with a message that names the file and the field (exit code 2). `EmulatorError` is the
built-in emulator failing to start or stop (exit 3). Anything else raised while preparing a
flight is a bug and is never reported as a configuration problem.
"""

from __future__ import annotations

__all__ = ["ConfigError", "EmulatorError", "MissionError"]


class MissionError(Exception):
    """Something about the mission or its flight cannot go on."""


class ConfigError(MissionError, ValueError):
    """A mission file cannot be read or does not describe a valid mission."""


class EmulatorError(MissionError, RuntimeError):
    """The emulator could not be started (or stopped); the message includes its output."""
