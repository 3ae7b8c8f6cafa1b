"""The differential-drive rover's own PX4 parameters (appended to the common ones) and their
per-step copy: speed and yaw-rate caps applied to every drive command, defaulting to the
profile's limits."""

from __future__ import annotations

import math

from sitl.autopilot.params import ParamSpec, ParamTable, ParamType
from sitl.kinds.rover.profile import RoverParams

_R = ParamType.REAL32


def rover_param_specs(params: RoverParams) -> list[ParamSpec]:
    return [
        ParamSpec("GND_SPEED_MAX", _R, params.max_linear_m_s, 0.05, 10.0, "m/s",
                  "forward speed cap of every drive command"),
        ParamSpec("RD_MAX_YAW_RATE", _R, round(math.degrees(params.max_angular_rad_s), 2),
                  1.0, 1000.0, "deg/s", "yaw rate cap of every drive command"),
    ]


class RoverLiveParams:
    """GND_SPEED_MAX (m/s) and RD_MAX_YAW_RATE (rad/s), refreshed when the table changes."""

    __slots__ = ("ground_speed_max_m_s", "ground_yaw_rate_max_rad_s")

    def __init__(self, table: ParamTable) -> None:
        self.refresh(table)

    def refresh(self, table: ParamTable) -> None:
        self.ground_speed_max_m_s = table.get("GND_SPEED_MAX")
        self.ground_yaw_rate_max_rad_s = math.radians(table.get("RD_MAX_YAW_RATE"))
