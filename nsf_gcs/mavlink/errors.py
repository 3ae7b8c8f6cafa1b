"""The errors of the MAVLink codec layer: every one is a `MavlinkError` (and a ValueError: the
value given cannot be encoded, or the vehicle described cannot be handled)."""

from __future__ import annotations

__all__ = ["MavlinkError"]


class MavlinkError(ValueError):
    """A message, setpoint or mode request that cannot be built for this vehicle."""
