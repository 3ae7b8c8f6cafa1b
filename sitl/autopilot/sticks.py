"""MANUAL_CONTROL sticks as the autopilot keeps them, for every vehicle kind (pure, no I/O).

Each kind maps the sticks to its own commands in its pilot (sitl/kinds/*/). Stick conventions
(MANUAL_CONTROL normalised to [-1, 1] by the autopilot: x, y, r divided by 1000, PX4's
throttle z in [0, 1000] mapped by z / 500 - 1): x + = forward, y + = right, z + = climb,
r + = yaw right (clockwise seen from above), as on a PX4 stick.
"""

from __future__ import annotations

STICK_DEADBAND = 0.05  # |stick| below this counts as centred


def stick_active(value: float) -> bool:
    return abs(value) >= STICK_DEADBAND


class Sticks:
    """The latest MANUAL_CONTROL input, normalised to [-1, 1] (see module doc for signs)."""

    __slots__ = ("r", "time_s", "x", "y", "z")

    def __init__(self) -> None:
        self.x = self.y = self.z = self.r = 0.0
        self.time_s: float | None = None

    def update(self, now_s: float, x: float, y: float, z: float, r: float) -> None:
        self.x, self.y, self.z, self.r = x, y, z, r
        self.time_s = now_s


CENTRED = Sticks()
"""Sticks at rest: what a stale MANUAL_CONTROL stream is replaced with."""
