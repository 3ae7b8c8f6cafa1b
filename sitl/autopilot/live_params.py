"""Plain-float copies of the parameters the control loop reads every step.

Reading a ParamTable by name costs a dict lookup per value per step; the autopilot instead
refreshes this object whenever the table's ``version`` changes, so a PARAM_SET takes effect
at the next step and the hot path reads attributes. Units are converted here (deg/s -> rad/s).
"""

from __future__ import annotations

import math

from sitl.autopilot.params import ParamTable


class LiveParams:
    """The step-critical parameters as floats (SI units); see :func:`px4_param_specs`."""

    __slots__ = (
        "bat_crit_thr",
        "bat_low_thr",
        "disarm_land_s",
        "disarm_preflight_s",
        "dl_loss_s",
        "dll_action",
        "ground_speed_max_m_s",
        "ground_yaw_rate_max_rad_s",
        "land_speed_m_s",
        "manual_yaw_rate_rad_s",
        "offboard_loss_s",
        "rc_loss_s",
        "takeoff_alt_m",
        "takeoff_speed_m_s",
        "version",
        "xy_vel_max_m_s",
        "z_vel_max_dn_m_s",
        "z_vel_max_up_m_s",
    )

    def __init__(self, table: ParamTable) -> None:
        self.version = -1
        self.refresh(table)

    def refresh(self, table: ParamTable) -> None:
        """Copy every value from ``table`` (cheap; only called when its version changed)."""
        g = table.get
        self.offboard_loss_s = g("COM_OF_LOSS_T")
        self.dl_loss_s = g("COM_DL_LOSS_T")
        self.dll_action = int(g("NAV_DLL_ACT"))
        self.rc_loss_s = g("COM_RC_LOSS_T")
        self.disarm_land_s = g("COM_DISARM_LAND")
        self.disarm_preflight_s = g("COM_DISARM_PRFLT")
        self.bat_low_thr = g("BAT_LOW_THR")
        self.bat_crit_thr = g("BAT_CRIT_THR")
        quad = "MIS_TAKEOFF_ALT" in table
        self.takeoff_alt_m = g("MIS_TAKEOFF_ALT") if quad else 0.0
        self.xy_vel_max_m_s = g("MPC_XY_VEL_MAX") if quad else 0.0
        self.z_vel_max_up_m_s = g("MPC_Z_VEL_MAX_UP") if quad else 0.0
        self.z_vel_max_dn_m_s = g("MPC_Z_VEL_MAX_DN") if quad else 0.0
        self.takeoff_speed_m_s = g("MPC_TKO_SPEED") if quad else 0.0
        self.land_speed_m_s = g("MPC_LAND_SPEED") if quad else 0.0
        self.manual_yaw_rate_rad_s = math.radians(g("MPC_MAN_Y_MAX")) if quad else 0.0
        self.ground_speed_max_m_s = 0.0 if quad else g("GND_SPEED_MAX")
        self.ground_yaw_rate_max_rad_s = 0.0 if quad else math.radians(g("RD_MAX_YAW_RATE"))
        self.version = table.version
