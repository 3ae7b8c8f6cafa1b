"""Angle arithmetic every plant and controller shares."""

from __future__ import annotations

import math

_TWO_PI = 2.0 * math.pi


def wrap_pi(angle: float) -> float:
    """Angle in rad wrapped to [-pi, pi)."""
    return (angle + math.pi) % _TWO_PI - math.pi
