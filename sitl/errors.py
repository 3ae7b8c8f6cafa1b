"""The emulator's base error: every error sitl raises on purpose is a :class:`SitlError`.

Each module keeps its own subclass next to the code that raises it (ClockError, VehicleSetError,
ProfileError, ParamError, ...); a caller that runs the emulator catches ``SitlError`` for "the
emulator refused this", while any other exception stays what it is, a bug. The subclasses are
also ``ValueError``s, as they were before this base existed, so callers that catch a
ValueError around a parse still do.
"""

from __future__ import annotations


class SitlError(Exception):
    """Something the emulator was given or asked for cannot be honoured; the message says why."""
