"""What the autopilot flies and enforces, decoded from the mission protocol: mission items,
geofence zones and rally points in the world ENU frame (x east, y north, z up, metres).

The MAVLink layer (sitl.mavlink.mission_items) turns wire items into these; the autopilot never
sees latitudes or wire encodings. An altitude is either relative to home (resolved when the
item is flown: home moves at every arming) or above the world origin (AMSL minus the origin's
altitude).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

# MAV_CMD values of the items the navigator flies (MAVLink common.xml).
NAV_WAYPOINT = 16
NAV_LOITER_UNLIM = 17
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
NAV_DELAY = 93
DO_JUMP = 177
FENCE_POLYGON_INCLUSION = 5001
FENCE_POLYGON_EXCLUSION = 5002
FENCE_CIRCLE_INCLUSION = 5003
FENCE_CIRCLE_EXCLUSION = 5004
RALLY_POINT = 5100


@dataclass(frozen=True, slots=True)
class NavItem:
    """One mission item as the navigator needs it.

    ``x``/``y``: ENU metres, None for an item without a position (or a land item with none:
    land where the vehicle is). ``z``: metres, relative to home if ``z_relative`` else above
    the world origin; None without a position. ``params``: param1..param4 as sent (NaN kept).
    ``autocontinue``: go on to the next item once this one is done (else hold there).
    """

    seq: int
    command: int
    x: float | None
    y: float | None
    z: float | None
    z_relative: bool
    params: tuple[float, float, float, float]
    autocontinue: bool = True

    @property
    def has_position(self) -> bool:
        return self.x is not None and self.y is not None

    def altitude_enu(self, home_z: float) -> float | None:
        """The item's altitude in world ENU (m), given home's."""
        if self.z is None:
            return None
        return home_z + self.z if self.z_relative else self.z


@dataclass(frozen=True, slots=True)
class PolygonZone:
    """A fence polygon (ENU x, y vertices, in order); ``inclusion`` keeps the vehicle inside."""

    inclusion: bool
    vertices: tuple[tuple[float, float], ...]

    def contains(self, x: float, y: float) -> bool:
        """Even-odd rule (a point on an edge may fall either way, as in PX4)."""
        inside = False
        pts = self.vertices
        j = len(pts) - 1
        for i in range(len(pts)):
            xi, yi = pts[i]
            xj, yj = pts[j]
            if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi) + xi:
                inside = not inside
            j = i
        return inside


@dataclass(frozen=True, slots=True)
class CircleZone:
    inclusion: bool
    center: tuple[float, float]
    radius_m: float

    def contains(self, x: float, y: float) -> bool:
        return math.hypot(x - self.center[0], y - self.center[1]) <= self.radius_m


Zone = PolygonZone | CircleZone


@dataclass(frozen=True, slots=True)
class Geofence:
    """The uploaded fence: inside one inclusion zone (if there is any) and outside every
    exclusion zone, as PX4's Geofence::checkPolygons."""

    zones: tuple[Zone, ...] = ()

    def violation(self, x: float, y: float) -> str | None:
        """Why (x, y) breaches the fence, or None."""
        inclusions = [z for z in self.zones if z.inclusion]
        if inclusions and not any(z.contains(x, y) for z in inclusions):
            return "outside the fence"
        if any(z.contains(x, y) for z in self.zones if not z.inclusion):
            return "inside an exclusion zone"
        return None


@dataclass(frozen=True, slots=True)
class MissionPlan:
    """The uploaded mission, fence and rally points (each replaced by its own upload)."""

    items: tuple[NavItem, ...] = ()
    current_seq: int = 0  # the item flagged `current` at upload, else 0


def mission_from_items(items: Sequence[NavItem], current_seq: int = 0) -> MissionPlan:
    seq = current_seq if 0 <= current_seq < len(items) else 0
    return MissionPlan(tuple(items), seq)
