"""The Ackermann rover's own PX4 parameters (appended to the common ones), named as PX4's
rover-Ackermann module names them, and their per-step copy. Defaults come from the profile;
the plant keeps its mechanical limits whatever the parameters say (a lock set above the real
one is clipped by the car, a wheel base set wrong makes the steering law steer wrong)."""

from __future__ import annotations

import math

from sitl.autopilot.params import ParamSpec, ParamTable, ParamType
from sitl.kinds.ackermann.profile import AckermannParams

_R = ParamType.REAL32


def ackermann_param_specs(params: AckermannParams) -> list[ParamSpec]:
    return [
        ParamSpec("RA_WHEEL_BASE", _R, params.wheel_base_m, 0.01, 10.0, "m",
                  "wheel base the steering law assumes"),
        ParamSpec("RA_MAX_STR_ANG", _R, params.max_steer_deg, 0.1, 89.0, "deg",
                  "steering angle cap of every drive command"),
        ParamSpec("RA_MAX_SPEED", _R, params.max_speed_m_s, 0.05, 30.0, "m/s",
                  "speed cap of every drive command (also full stick)"),
        ParamSpec("RA_MAX_LAT_ACCEL", _R, params.max_lat_accel_m_s2, 0.1, 20.0, "m/s^2",
                  "lateral acceleration that caps the speed in a turn"),
    ]


class AckermannLiveParams:
    """The RA_* parameters in SI units (rad for the angle), refreshed when the table changes."""

    __slots__ = ("lat_accel_max_m_s2", "max_steer_rad", "speed_max_m_s", "wheel_base_m")

    def __init__(self, table: ParamTable) -> None:
        self.refresh(table)

    def refresh(self, table: ParamTable) -> None:
        self.wheel_base_m = table.get("RA_WHEEL_BASE")
        self.max_steer_rad = math.radians(table.get("RA_MAX_STR_ANG"))
        self.speed_max_m_s = table.get("RA_MAX_SPEED")
        self.lat_accel_max_m_s2 = table.get("RA_MAX_LAT_ACCEL")
