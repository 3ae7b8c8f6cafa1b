"""PX4 parameters beyond the common and kind-specific ones: the mission, geofence and return
parameters the navigator acts on, and the identity parameters ground stations read at connect.

The second group is *reported, not acted on*: QGroundControl's PX4 plug-in reads them to decide
whether a vehicle is set up (airframe chosen, sensors calibrated, battery configured, RC or
joystick), and PX4 itself names most of them in its list of "parameters QGC can't tolerate not
finding" (src/modules/mavlink/mavlink_parameters.cpp). Names, types and ranges are PX4's;
values are PX4's defaults except where an emulated airframe needs its own, as a PX4 airframe
file would set it (each such value says why in its description):

- SYS_AUTOSTART: 4001 (PX4's generic quadcopter) and 50000 (PX4's generic differential
  rover), not 0, which means "no airframe" and makes QGroundControl demand an airframe setup;
- CAL_*_ID: the sensor ids PX4's SITL reports, not 0 ("not calibrated");
- COM_RC_IN_MODE: 1 (joystick / MAVLink only), as PX4 SITL without an RC receiver; PX4's
  generic default 3 would make QGroundControl demand an RC calibration first;
- NAV_ACC_RAD on a ground vehicle: 0.5 m, as PX4's rover airframes set it (the generic 10 m
  is a fixed-wing value; a rover uses it for every waypoint).
"""

from __future__ import annotations

from sitl.autopilot.params import ParamSpec, ParamTable, ParamType

_R = ParamType.REAL32
_I = ParamType.INT32

# GF_ACTION codes (PX4 geofence_params.c).
GF_ACTION_NONE = 0
GF_ACTION_WARN = 1
GF_ACTION_HOLD = 2
GF_ACTION_RETURN = 3
GF_ACTION_TERMINATE = 4
GF_ACTION_LAND = 5

#: Sensor ids of PX4 SITL's simulated accelerometer, gyro and magnetometer.
_SITL_ACCEL_ID = 1310988
_SITL_GYRO_ID = 1310988
_SITL_MAG_ID = 197388
_AIRFRAME_GENERIC_QUAD = 4001
_AIRFRAME_GENERIC_ROVER = 50000


def navigation_param_specs(flies: bool) -> list[ParamSpec]:
    """What the navigator (AUTO.MISSION, AUTO.RTL) and the geofence failsafe read."""
    specs = [
        ParamSpec("NAV_ACC_RAD", _R, 10.0 if flies else 0.5, 0.05, 200.0, "m",
                  "waypoint acceptance radius when the item gives none (a rover always uses "
                  "it; 0.5 m on a rover, as PX4's rover airframes)"),
        ParamSpec("GF_ACTION", _I, GF_ACTION_HOLD, 0, 5, "",
                  "geofence breach action: 0 none, 1 warning, 2 hold, 3 return, "
                  "4 terminate, 5 land"),
        ParamSpec("GF_MAX_HOR_DIST", _R, 0.0, 0.0, 10000.0, "m",
                  "maximum horizontal distance from home (0: no limit)"),
        ParamSpec("GF_MAX_VER_DIST", _R, 0.0, 0.0, 10000.0, "m",
                  "maximum height above home (0: no limit)"),
    ]
    if flies:
        specs += [
            ParamSpec("NAV_MC_ALT_RAD", _R, 0.8, 0.05, 200.0, "m",
                      "altitude acceptance radius of a waypoint"),
            ParamSpec("RTL_RETURN_ALT", _R, 60.0, 0.0, 150.0, "m",
                      "return altitude above home (capped by the airframe's ceiling)"),
        ]
    return specs


def ground_station_param_specs(flies: bool) -> list[ParamSpec]:
    """The identity and setup parameters ground stations read at connect (reported only)."""
    airframe = _AIRFRAME_GENERIC_QUAD if flies else _AIRFRAME_GENERIC_ROVER
    return [
        ParamSpec("MAV_SYS_ID", _I, 1, 1, 250, "", "MAVLink system id (PX4's name)",
                  read_only=True),
        ParamSpec("MAV_COMP_ID", _I, 1, 1, 250, "", "MAVLink component id", read_only=True),
        ParamSpec("SYS_AUTOSTART", _I, airframe, 0, 9_999_999, "",
                  "airframe id: PX4's generic quadcopter (4001) / differential rover (50000)",
                  read_only=True),
        ParamSpec("SYS_AUTOCONFIG", _I, 0, 0, 2, "", "reset parameters on next boot"),
        ParamSpec("SYS_PARAM_VER", _I, 1, 0, 1000, "", "parameter set version"),
        ParamSpec("SYS_HAS_MAG", _I, 1, 0, 4, "", "number of magnetometers required"),
        ParamSpec("COM_RC_IN_MODE", _I, 1, 0, 4, "",
                  "manual input: 1 joystick/MAVLink only (no RC receiver, as PX4 SITL)"),
        ParamSpec("NAV_RCL_ACT", _I, 2, 0, 6, "", "RC loss action (no RC: not used)"),
        ParamSpec("COM_LOW_BAT_ACT", _I, 0, 0, 3, "",
                  "low battery action (the emulator lands at BAT_CRIT_THR)"),
        ParamSpec("BAT_EMERGEN_THR", _R, 0.05, 0.03, 0.5, "", "battery emergency level"),
        ParamSpec("BAT1_N_CELLS", _I, 3, 0, 16, "", "battery cells in series"),
        ParamSpec("BAT1_V_CHARGED", _R, 4.05, 0.0, 10.0, "V", "full cell voltage"),
        ParamSpec("BAT1_V_EMPTY", _R, 3.6, 0.0, 10.0, "V", "empty cell voltage"),
        ParamSpec("BAT1_V_DIV", _R, -1.0, -1.0, 1000.0, "", "voltage divider (-1: board)"),
        ParamSpec("BAT1_A_PER_V", _R, -1.0, -1.0, 1000.0, "A/V",
                  "current sensor scale (-1: board)"),
        ParamSpec("BAT1_SOURCE", _I, 0, -1, 2, "", "battery monitoring source"),
        ParamSpec("CAL_ACC0_ID", _I, _SITL_ACCEL_ID, 0, 2**31 - 1, "",
                  "accelerometer 0 id (calibrated)", read_only=True),
        ParamSpec("CAL_GYRO0_ID", _I, _SITL_GYRO_ID, 0, 2**31 - 1, "",
                  "gyro 0 id (calibrated)", read_only=True),
        ParamSpec("CAL_MAG0_ID", _I, _SITL_MAG_ID, 0, 2**31 - 1, "",
                  "magnetometer 0 id (calibrated)", read_only=True),
        ParamSpec("CAL_MAG0_ROT", _I, -1, -1, 40, "", "magnetometer 0 rotation (-1 internal)"),
        ParamSpec("CAL_MAG1_ID", _I, 0, 0, 2**31 - 1, "", "magnetometer 1 id (none)",
                  read_only=True),
        ParamSpec("CAL_MAG1_ROT", _I, -1, -1, 40, "", "magnetometer 1 rotation"),
        ParamSpec("CAL_MAG2_ID", _I, 0, 0, 2**31 - 1, "", "magnetometer 2 id (none)",
                  read_only=True),
        ParamSpec("CAL_MAG2_ROT", _I, -1, -1, 40, "", "magnetometer 2 rotation"),
        ParamSpec("CAL_MAG3_ID", _I, 0, 0, 2**31 - 1, "", "magnetometer 3 id (none)",
                  read_only=True),
        ParamSpec("CAL_MAG3_ROT", _I, -1, -1, 40, "", "magnetometer 3 rotation"),
        ParamSpec("SENS_BOARD_ROT", _I, 0, 0, 40, "", "autopilot board rotation"),
        ParamSpec("SENS_BOARD_X_OFF", _R, 0.0, -180.0, 180.0, "deg", "board roll offset"),
        ParamSpec("SENS_BOARD_Y_OFF", _R, 0.0, -180.0, 180.0, "deg", "board pitch offset"),
        ParamSpec("SENS_BOARD_Z_OFF", _R, 0.0, -180.0, 180.0, "deg", "board yaw offset"),
        ParamSpec("SENS_DPRES_OFF", _R, 0.0, -1000.0, 1000.0, "Pa",
                  "differential pressure offset (no airspeed sensor)"),
        ParamSpec("TRIG_MODE", _I, 0, 0, 4, "", "camera trigger mode (0: disabled)"),
        ParamSpec("UAVCAN_ENABLE", _I, 0, 0, 3, "", "UAVCAN (0: disabled)"),
        ParamSpec("RC_MAP_ROLL", _I, 0, 0, 18, "", "RC roll channel (0: unassigned)"),
        ParamSpec("RC_MAP_PITCH", _I, 0, 0, 18, "", "RC pitch channel (0: unassigned)"),
        ParamSpec("RC_MAP_YAW", _I, 0, 0, 18, "", "RC yaw channel (0: unassigned)"),
        ParamSpec("RC_MAP_THROTTLE", _I, 0, 0, 18, "", "RC throttle channel (0: unassigned)"),
        ParamSpec("RC_MAP_FLTMODE", _I, 0, 0, 18, "", "RC mode switch (0: unassigned)"),
    ]


class NavLiveParams:
    """The navigator's and the geofence's parameters as floats, refreshed when the table
    changes (a quad's own MIS_TAKEOFF_ALT is read through its pilot)."""

    __slots__ = ("acceptance_radius_m", "altitude_radius_m", "fence_action",
                 "max_horizontal_m", "max_vertical_m", "return_alt_m")

    def __init__(self, table: ParamTable) -> None:
        self.refresh(table)

    def refresh(self, table: ParamTable) -> None:
        g = table.get
        self.acceptance_radius_m = g("NAV_ACC_RAD")
        self.fence_action = int(g("GF_ACTION"))
        self.max_horizontal_m = g("GF_MAX_HOR_DIST")
        self.max_vertical_m = g("GF_MAX_VER_DIST")
        flies = "NAV_MC_ALT_RAD" in table
        self.altitude_radius_m = g("NAV_MC_ALT_RAD") if flies else 0.0
        self.return_alt_m = g("RTL_RETURN_ALT") if flies else 0.0
