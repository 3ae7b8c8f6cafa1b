"""The geofence breach detector: the uploaded fence zones plus PX4's distance limits from home
(GF_MAX_HOR_DIST, GF_MAX_VER_DIST), reported once per breach episode (the autopilot acts on
the transition, as PX4's commander does, so an operator can fly back in after a hold)."""

from __future__ import annotations

import math

from sitl.autopilot.mission_plan import Geofence

Vec3 = tuple[float, float, float]


def fence_violation(fence: Geofence, position: Vec3, home: Vec3, max_horizontal_m: float,
                    max_vertical_m: float) -> str | None:
    """Why ``position`` breaches the fence or a distance limit (0 = no limit), or None."""
    x, y, z = position
    if max_horizontal_m > 0.0 and math.hypot(x - home[0], y - home[1]) > max_horizontal_m:
        return f"more than {max_horizontal_m:g} m from home"
    if max_vertical_m > 0.0 and z - home[2] > max_vertical_m:
        return f"more than {max_vertical_m:g} m above home"
    return fence.violation(x, y)


class FenceMonitor:
    """``check`` returns the reason once when a breach starts; None while it lasts and after."""

    __slots__ = ("_breached",)

    def __init__(self) -> None:
        self._breached = False

    @property
    def breached(self) -> bool:
        return self._breached

    def check(self, violation: str | None) -> str | None:
        if violation is None:
            self._breached = False
            return None
        if self._breached:
            return None
        self._breached = True
        return violation
