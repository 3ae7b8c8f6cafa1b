"""MAVSDK values as the GCS's records and errors: pure conversions for `mavsdk_backend`.

MAVSDK hands out its own structs in NED and degrees and its own result enums; the GCS works in
world ENU (z up, yaw 0 = east, CCW), SI units, with `nsf_gcs.mavlink.decoders` records and the
typed errors of `nsf_gcs.runtime.commands`. Every conversion goes through
`nsf_gcs.mavlink.frames`. No I/O, no asyncio, no state: the MAVSDK objects are only read.

MAVSDK gives no HEARTBEAT or SYS_STATUS record. `heartbeat_record` rebuilds the one the vehicle
sent from what MAVSDK keeps of it (autopilot and vehicle type, armed, flight mode re-encoded as
the custom_mode the autopilot reports), `system_health_record` rebuilds the sensor bitmaps from
MAVSDK's Health booleans, so `VehicleTelemetry.flavour`, `mode_name` and the preflight checks
read the same as with our own MAVLink stack.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from mavsdk import Autopilot as MavsdkAutopilot
from mavsdk import Vehicle as MavsdkVehicleType
from mavsdk.exceptions import MavsdkError
from mavsdk.plugins.telemetry import FlightMode

from nsf_gcs.mavlink import frames
from nsf_gcs.mavlink.decoders import (
    SENSOR_ACCEL,
    SENSOR_GPS,
    SENSOR_GYRO,
    SENSOR_MAG,
    SENSOR_PREARM_CHECK,
    Attitude,
    Battery,
    CommandAck,
    CommandResult,
    ExtendedState,
    GlobalPosition,
    Heartbeat,
    HomePosition,
    LandedState,
    LocalPosition,
    SystemHealth,
)
from nsf_gcs.mavlink.messages import CommandSpec, SetpointError
from nsf_gcs.mavlink.modes import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_PX4,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    ModeIntent,
    ModeNotAvailable,
    Px4MainMode,
    Px4SubMode,
    UnsupportedVehicle,
    flavour_from_heartbeat,
    mode_request,
    px4_custom_mode,
)
from nsf_gcs.runtime.commands import (
    CommandDenied,
    CommandTemporarilyRejected,
    CommandTimeout,
    CommandUnsupported,
)
from nsf_gcs.runtime.urls import Transport, parse_link_url

__all__ = [
    "MAVSDK_ATTEMPTS",
    "accepted_ack",
    "ack_error",
    "ack_from_fields",
    "attitude_record",
    "battery_record",
    "command_error",
    "command_long_fields",
    "custom_mode_of",
    "finite_vec3",
    "global_position_from_local",
    "heartbeat_record",
    "home_record",
    "landed_record",
    "local_position_record",
    "mavsdk_url",
    "system_health_record",
]

MAVSDK_ATTEMPTS = 3  # MAVSDK's command sender: 3 attempts of 0.5 s (wall clock)
_MAV_TYPE_OF_VEHICLE = {
    MavsdkVehicleType.MULTICOPTER: 2,  # MAVSDK folds every multirotor into one kind
    MavsdkVehicleType.FIXED_WING: 1,
    MavsdkVehicleType.ROVER: 10,
    MavsdkVehicleType.SUBMARINE: 12,
}
_MAV_AUTOPILOT_OF = {MavsdkAutopilot.PX4: MAV_AUTOPILOT_PX4,
                     MavsdkAutopilot.ARDUPILOT: MAV_AUTOPILOT_ARDUPILOTMEGA}  # fmt: skip
_A, _S = Px4MainMode.AUTO, Px4SubMode
_PX4_MODE_OF_FLIGHT_MODE: dict[int, tuple[int, int]] = {
    FlightMode.READY: (_A, _S.READY), FlightMode.TAKEOFF: (_A, _S.TAKEOFF),
    FlightMode.HOLD: (_A, _S.LOITER), FlightMode.MISSION: (_A, _S.MISSION),
    FlightMode.RETURN_TO_LAUNCH: (_A, _S.RTL), FlightMode.LAND: (_A, _S.LAND),
    FlightMode.FOLLOW_ME: (_A, 8), FlightMode.OFFBOARD: (Px4MainMode.OFFBOARD, 0),
    FlightMode.MANUAL: (Px4MainMode.MANUAL, 0), FlightMode.ALTCTL: (Px4MainMode.ALTCTL, 0),
    FlightMode.POSCTL: (Px4MainMode.POSCTL, 0), FlightMode.ACRO: (Px4MainMode.ACRO, 0),
    FlightMode.STABILIZED: (Px4MainMode.STABILIZED, 0),
    FlightMode.RATTITUDE: (Px4MainMode.RATTITUDE, 0),
}  # fmt: skip
_INTENT_OF_FLIGHT_MODE: dict[int, ModeIntent] = {
    FlightMode.OFFBOARD: ModeIntent.OFFBOARD, FlightMode.HOLD: ModeIntent.HOLD,
    FlightMode.LAND: ModeIntent.LAND, FlightMode.TAKEOFF: ModeIntent.TAKEOFF,
    FlightMode.RETURN_TO_LAUNCH: ModeIntent.RTL, FlightMode.POSCTL: ModeIntent.POSITION,
    FlightMode.MANUAL: ModeIntent.MANUAL,
}  # fmt: skip
_WGS84_A = 6378137.0  # semi-major axis [m]
_WGS84_E2 = 6.69437999014e-3  # first eccentricity squared
UNKNOWN_CUSTOM_MODE = 0  # PX4 main mode 0: mode_name shows it as PX4(0,0)
_MAV_STATE_STANDBY, _MAV_STATE_ACTIVE = 3, 4
_UINT32 = 0xFFFFFFFF


# --- MAVSDK results -> the GCS's typed command errors -----------------------------------------

_DENIED_RESULTS = {"COMMAND_DENIED", "COMMAND_DENIED_LANDED_STATE_UNKNOWN",
                   "COMMAND_DENIED_NOT_LANDED", "INVALID_ARGUMENT", "INPUT_OUT_OF_RANGE"}
_LATER_RESULTS = {"BUSY", "NO_SETPOINT_SET", "INPUT_NOT_SET"}
_UNREACHED_RESULTS = {"TIMEOUT", "NO_SYSTEM", "CONNECTION_ERROR"}  # fmt: skip


def command_error(exc: MavsdkError, spec: CommandSpec, sysid: int, gcs_sysid: int) -> Exception:
    """The GCS's CommandError for a failed MAVSDK request (ActionError, OffboardError, ...).

    MAVSDK keeps only its own result enum (and folds TEMPORARILY_REJECTED into
    COMMAND_DENIED), so the ACK is rebuilt from it: UNSUPPORTED -> CommandUnsupported; BUSY,
    NO_SETPOINT_SET, INPUT_NOT_SET -> CommandTemporarilyRejected (may succeed later); denials
    -> CommandDenied(DENIED); FAILED and the rest -> CommandDenied(FAILED); TIMEOUT, NO_SYSTEM,
    CONNECTION_ERROR -> CommandTimeout (the vehicle was not reached).
    """
    result = getattr(exc, "result", None)
    name = getattr(result, "name", str(result))
    message = f"{spec.description} (MAV_CMD {spec.command}) to sysid {sysid}: MAVSDK {name}"
    if name in _UNREACHED_RESULTS:
        return CommandTimeout(message, spec, sysid, MAVSDK_ATTEMPTS)
    error: type[CommandDenied]
    if name == "UNSUPPORTED":
        mav_result, error = CommandResult.UNSUPPORTED, CommandUnsupported
    elif name in _LATER_RESULTS:
        mav_result, error = CommandResult.TEMPORARILY_REJECTED, CommandTemporarilyRejected
    elif name in _DENIED_RESULTS:
        mav_result, error = CommandResult.DENIED, CommandDenied
    else:  # FAILED, PARAMETER_ERROR, UNKNOWN, VTOL_*: the vehicle or MAVSDK could not do it
        mav_result, error = CommandResult.FAILED, CommandDenied
    ack = CommandAck(spec.command, mav_result, 0, 0, gcs_sysid, 0)
    return error(message, spec, sysid, ack)


def ack_from_fields(fields: dict[str, Any]) -> CommandAck:
    """A COMMAND_ACK from MavlinkDirect's JSON fields (missing extensions read as 0)."""
    def field(name: str) -> int:
        value = fields.get(name, 0)
        return int(value) if isinstance(value, int | float) else 0

    return CommandAck(field("command"), field("result"), field("progress"),
                      field("result_param2"), field("target_system"),
                      field("target_component"))  # fmt: skip


def ack_error(ack: CommandAck, spec: CommandSpec, sysid: int) -> Exception | None:
    """The typed error of a real (MavlinkDirect) final ACK; None when ACCEPTED.

    Same mapping as `runtime.commands.CommandChannel`."""
    if ack.result == CommandResult.ACCEPTED:
        return None
    error: type[CommandDenied] = CommandDenied
    if ack.result == CommandResult.TEMPORARILY_REJECTED:
        error = CommandTemporarilyRejected
    elif ack.result in (CommandResult.UNSUPPORTED, CommandResult.COMMAND_INT_ONLY,
                        CommandResult.COMMAND_LONG_ONLY):  # fmt: skip
        error = CommandUnsupported
    return error(f"{spec.description} (MAV_CMD {spec.command}) to sysid {sysid}: "
                 f"{ack.result_name}", spec, sysid, ack)  # fmt: skip


def command_long_fields(spec: CommandSpec, sysid: int, compid: int = 1) -> dict[str, Any]:
    """COMMAND_LONG fields for MavlinkDirect.send_command (JSON: finite params only)."""
    for i, p in enumerate(spec.params, start=1):
        if not math.isfinite(p):
            raise ValueError(f"{spec.description}: param{i} is {p}; MavlinkDirect's JSON "
                             "carries finite params only")  # fmt: skip
    fields: dict[str, Any] = {"target_system": sysid, "target_component": compid,
                              "command": spec.command, "confirmation": 0}  # fmt: skip
    fields.update({f"param{i}": p for i, p in enumerate(spec.params, start=1)})
    return fields


def accepted_ack(spec: CommandSpec, gcs_sysid: int) -> CommandAck:
    """What a successful MAVSDK request stands for (the proxy returns the real ACK)."""
    return CommandAck(spec.command, CommandResult.ACCEPTED, 0, 0, gcs_sysid, 0)


def rejected_ack(spec: CommandSpec, gcs_sysid: int) -> CommandAck:
    return CommandAck(spec.command, CommandResult.TEMPORARILY_REJECTED, 0, 0, gcs_sysid, 0)


# --- identity and mode -------------------------------------------------------------------------


def custom_mode_of(autopilot: int, mav_type: int, flight_mode: int) -> int:
    """HEARTBEAT.custom_mode of a vehicle MAVSDK reports in `FlightMode` (0 if not known).

    PX4: the (main, sub) mode MAVSDK decoded. ArduPilot: the mode number of the intent that
    MAVSDK's flight mode stands for (MAVSDK maps ArduPilot's modes onto its PX4-like enum).
    """
    if autopilot == MAV_AUTOPILOT_PX4:
        main_sub = _PX4_MODE_OF_FLIGHT_MODE.get(flight_mode)
        return UNKNOWN_CUSTOM_MODE if main_sub is None else px4_custom_mode(*main_sub)
    intent = _INTENT_OF_FLIGHT_MODE.get(flight_mode)
    if intent is None:
        return UNKNOWN_CUSTOM_MODE
    try:
        return mode_request(flavour_from_heartbeat(autopilot, mav_type), intent).custom_mode
    except (UnsupportedVehicle, ModeNotAvailable):
        return UNKNOWN_CUSTOM_MODE


def heartbeat_record(autopilot_type: int, vehicle_type: int, armed: bool,
                     flight_mode: int) -> Heartbeat:  # fmt: skip
    """The HEARTBEAT the vehicle sent, as far as MAVSDK keeps it (mavsdk.Autopilot, .Vehicle,
    armed, telemetry.FlightMode). Unknown autopilot / type -> 0 (then `flavour` is None).
    system_status is not kept by MAVSDK: ACTIVE when armed, else STANDBY."""
    autopilot = _MAV_AUTOPILOT_OF.get(autopilot_type, 0)
    mav_type = _MAV_TYPE_OF_VEHICLE.get(vehicle_type, 0)
    base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    status = _MAV_STATE_ACTIVE if armed else _MAV_STATE_STANDBY
    return Heartbeat(autopilot, mav_type, base, custom_mode_of(autopilot, mav_type,
                                                               flight_mode), status)  # fmt: skip


# --- telemetry structs -> records (NED/degrees -> world ENU/radians) --------------------------


def attitude_record(euler: Any, rates_enu: frames.Vec3) -> Attitude:
    """telemetry.EulerAngle (FRD body in NED, deg; timestamp_us = vehicle boot time) plus body
    rates (FLU, rad/s; NaN when not subscribed) -> Attitude in ENU [rad]."""
    roll, pitch, yaw = frames.attitude_ned_to_enu(
        math.radians(euler.roll_deg), math.radians(euler.pitch_deg), math.radians(euler.yaw_deg))
    return Attitude(boot_ms(euler), roll, pitch, yaw, rates_enu)


def boot_ms(euler: Any) -> int:
    """Vehicle boot time [ms] of a telemetry.EulerAngle (ATTITUDE.time_boot_ms)."""
    return int(euler.timestamp_us // 1000) & _UINT32


def local_position_record(pv: Any, time_boot_ms: int) -> LocalPosition:
    """telemetry.PositionVelocityNed [m, m/s] -> LocalPosition in world ENU.

    MAVSDK drops LOCAL_POSITION_NED.time_boot_ms: the caller passes the latest ATTITUDE's.
    """
    p, v = pv.position, pv.velocity
    return LocalPosition(time_boot_ms, frames.ned_to_enu(p.north_m, p.east_m, p.down_m),
                         frames.ned_to_enu(v.north_m_s, v.east_m_s, v.down_m_s))  # fmt: skip


def global_position_from_local(local: LocalPosition, home: HomePosition,
                               heading_enu_rad: float) -> GlobalPosition:  # fmt: skip
    """GlobalPosition derived from the local position and home (both local ENU [m]): a flat
    earth around home (WGS-84 radii), good to centimetres over a formation's few hundred
    metres. Used instead of MAVSDK's 50 Hz Position stream, which would cost one more
    callback per sample."""
    east = local.position_enu[0] - home.position_enu[0]
    north = local.position_enu[1] - home.position_enu[1]
    up = local.position_enu[2] - home.position_enu[2]
    lat0 = math.radians(home.lat_deg)
    # Meridional and normal radii of curvature of the WGS-84 ellipsoid at the home latitude.
    s2 = _WGS84_E2 * math.sin(lat0) ** 2
    r_n = _WGS84_A * (1.0 - _WGS84_E2) / (1.0 - s2) ** 1.5
    r_e = _WGS84_A / math.sqrt(1.0 - s2)
    lat = home.lat_deg + math.degrees(north / r_n)
    lon = home.lon_deg + math.degrees(east / (r_e * math.cos(lat0)))
    return GlobalPosition(local.time_boot_ms, lat, lon, home.alt_amsl_m + up, up,
                          local.velocity_enu, heading_enu_rad)  # fmt: skip


def home_record(home: Any) -> HomePosition:
    """telemetry.HomePosition [deg, m AMSL, local NED m] -> HomePosition (local ENU)."""
    return HomePosition(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m,
                        frames.ned_to_enu(home.local_north_m, home.local_east_m,
                                          home.local_down_m))  # fmt: skip


def landed_record(landed: int) -> ExtendedState:
    """telemetry.LandedState (same numbering as MAV_LANDED_STATE) -> ExtendedState."""
    try:
        return ExtendedState(LandedState(int(landed)))
    except ValueError:
        return ExtendedState(LandedState.UNDEFINED)


def battery_record(bat: Any) -> Battery:
    """telemetry.Battery (remaining_percent in 0..100) -> Battery (remaining 0..1, NaN kept)."""
    return Battery(int(bat.id), float(bat.voltage_v), float(bat.current_battery_a),
                   float(bat.remaining_percent) / 100.0)  # fmt: skip


def system_health_record(health: Any, battery: Battery | None) -> SystemHealth:
    """telemetry.Health booleans -> SYS_STATUS-like bitmaps (present = enabled = every bit
    MAVSDK reports; healthy = the true ones; GPS = global position ok; PREARM_CHECK = armable),
    with the battery summary of the latest Battery (NaN if none). drop_rate: NaN (hidden)."""
    checks = ((SENSOR_GYRO, health.is_gyrometer_calibration_ok),
              (SENSOR_ACCEL, health.is_accelerometer_calibration_ok),
              (SENSOR_MAG, health.is_magnetometer_calibration_ok),
              (SENSOR_GPS, health.is_global_position_ok),
              (SENSOR_PREARM_CHECK, health.is_armable))  # fmt: skip
    present = healthy = 0
    for bit, ok in checks:
        present |= bit
        if ok:
            healthy |= bit
    voltage = math.nan if battery is None else battery.voltage_v
    remaining = math.nan if battery is None else battery.remaining_frac
    return SystemHealth(present, present, healthy, voltage, remaining, math.nan)


# --- inputs ---------------------------------------------------------------------------------


def finite_vec3(name: str, value: Sequence[float]) -> frames.Vec3:
    """A 3-vector of finite floats, or SetpointError naming `name`."""
    if len(value) != 3:
        raise SetpointError(f"{name} must have 3 components (east, north, up), got {len(value)}")
    x, y, z = (float(c) for c in value)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise SetpointError(f"{name} must be finite, got {tuple(value)!r}")
    return (x, y, z)


def optional_finite(name: str, value: float | None) -> float | None:
    if value is not None and not math.isfinite(value):
        raise SetpointError(f"{name} must be finite or None, got {value!r}")
    return value


_SCHEME_OF = {Transport.UDP_IN: "udpin", Transport.UDP_OUT: "udpout",
              Transport.TCP_OUT: "tcpout", Transport.TCP_IN: "tcpin"}  # fmt: skip


def mavsdk_url(url: str) -> str:
    """MAVSDK's connection URL for one of ours (LinkUrlError naming the URL if it is bad):
    udp:// means udpin:// in both; tcp:// is tcpout://."""
    parsed = parse_link_url(url)
    host = f"[{parsed.host}]" if ":" in parsed.host else parsed.host
    return f"{_SCHEME_OF[parsed.transport]}://{host}:{parsed.port}"
