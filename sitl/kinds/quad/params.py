"""The quad's own PX4 parameters (appended to the common ones) and their per-step copy.

Defaults of the speed limits come from the profile, so that a slower airframe has slower
limits without a parameter file: MPC_XY_VEL_MAX is the tilt-limited top speed, the vertical
limits the climb and descent rates, and the auto climb/descent speeds a little below them so
the controller keeps margin.
"""

from __future__ import annotations

import math

from sitl.autopilot.params import ParamSpec, ParamTable, ParamType
from sitl.kinds.quad.profile import QuadParams

_R = ParamType.REAL32


def quad_param_specs(params: QuadParams) -> list[ParamSpec]:
    """Takeoff altitude, velocity limits (also the POSCTL stick scale), takeoff and landing
    speeds, manual yaw rate."""
    xy_vel_max_m_s = round(min(20.0, max(0.1, params.max_horizontal_speed_m_s)), 2)
    z_vel_max_up_m_s = min(8.0, params.max_climb_m_s)
    z_vel_max_dn_m_s = min(8.0, params.max_descent_m_s)
    tko_speed = max(0.1, round(min(1.5, 0.8 * z_vel_max_up_m_s), 3))
    land_speed = max(0.1, round(min(0.7, 0.8 * z_vel_max_dn_m_s), 3))
    return [
        ParamSpec("MIS_TAKEOFF_ALT", _R, 2.5, 0.2, 100.0, "m",
                  "takeoff altitude above home"),
        ParamSpec("MPC_XY_VEL_MAX", _R, xy_vel_max_m_s, 0.1, 20.0, "m/s",
                  "horizontal speed limit (offboard, hold, POSCTL full stick)"),
        ParamSpec("MPC_Z_VEL_MAX_UP", _R, z_vel_max_up_m_s, 0.1, 8.0, "m/s",
                  "climb speed limit"),
        ParamSpec("MPC_Z_VEL_MAX_DN", _R, z_vel_max_dn_m_s, 0.1, 8.0, "m/s",
                  "descent speed limit"),
        ParamSpec("MPC_TKO_SPEED", _R, tko_speed, 0.1, 5.0, "m/s",
                  "AUTO.TAKEOFF climb speed"),
        ParamSpec("MPC_LAND_SPEED", _R, land_speed, 0.1, 4.0, "m/s",
                  "AUTO.LAND descent speed"),
        ParamSpec("MPC_MAN_Y_MAX", _R, 100.0, 1.0, 400.0, "deg/s",
                  "POSCTL full-stick yaw rate"),
    ]


class QuadLiveParams:
    """The quad's parameters as floats in SI units, refreshed when the table changes."""

    __slots__ = ("land_speed_m_s", "manual_yaw_rate_rad_s", "takeoff_alt_m",
                 "takeoff_speed_m_s", "xy_vel_max_m_s", "z_vel_max_dn_m_s", "z_vel_max_up_m_s")

    def __init__(self, table: ParamTable) -> None:
        self.refresh(table)

    def refresh(self, table: ParamTable) -> None:
        g = table.get
        self.takeoff_alt_m = g("MIS_TAKEOFF_ALT")
        self.xy_vel_max_m_s = g("MPC_XY_VEL_MAX")
        self.z_vel_max_up_m_s = g("MPC_Z_VEL_MAX_UP")
        self.z_vel_max_dn_m_s = g("MPC_Z_VEL_MAX_DN")
        self.takeoff_speed_m_s = g("MPC_TKO_SPEED")
        self.land_speed_m_s = g("MPC_LAND_SPEED")
        self.manual_yaw_rate_rad_s = math.radians(g("MPC_MAN_Y_MAX"))
