"""Inbound messages as data: pure decoders from pymavlink messages to typed telemetry records.

Every record is in the formation's world frame (ENU, z up; yaw 0 = east, CCW) and SI units;
the NED -> ENU conversion happens here, through `nsf_gcs.mavlink.frames`, and nowhere else.
Unknown or unavailable values (MAVLink's -1 / UINT16_MAX sentinels) become NaN or None.

`decode(msg)` dispatches by message id through the `DECODERS` table (an int lookup, no string
comparison) and returns None for message types the GCS does not track.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from nsf_gcs.mavlink import frames
from nsf_gcs.mavlink.modes import MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAV_MODE_FLAG_SAFETY_ARMED

__all__ = [
    "DECODERS",
    "Attitude",
    "Battery",
    "CommandAck",
    "CommandResult",
    "ExtendedState",
    "GlobalPosition",
    "Heartbeat",
    "HomePosition",
    "LandedState",
    "LocalPosition",
    "SystemHealth",
    "TelemetryRecord",
    "decode",
]

MSG_HEARTBEAT = 0
MSG_SYS_STATUS = 1
MSG_ATTITUDE = 30
MSG_LOCAL_POSITION_NED = 32
MSG_GLOBAL_POSITION_INT = 33
MSG_COMMAND_ACK = 77
MSG_BATTERY_STATUS = 147
MSG_HOME_POSITION = 242
MSG_EXTENDED_SYS_STATE = 245

SENSOR_GYRO = 0x1
SENSOR_ACCEL = 0x2
SENSOR_MAG = 0x4
SENSOR_GPS = 0x20
SENSOR_PREARM_CHECK = 0x10000000
_UINT16_MAX = 0xFFFF


class CommandResult(enum.IntEnum):
    """MAV_RESULT."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    CANCELLED = 6
    COMMAND_LONG_ONLY = 7
    COMMAND_INT_ONLY = 8


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE (EXTENDED_SYS_STATE.landed_state)."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass(frozen=True, slots=True)
class LocalPosition:
    """LOCAL_POSITION_NED in world ENU: position [m] and velocity [m/s] as (east, north, up)."""

    time_boot_ms: int
    position_enu: frames.Vec3
    velocity_enu: frames.Vec3


@dataclass(frozen=True, slots=True)
class Attitude:
    """ATTITUDE of the FLU body in ENU [rad]: yaw 0 = east, CCW; body rates [rad/s] FLU."""

    time_boot_ms: int
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rates_rad_s: frames.Vec3


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """A vehicle HEARTBEAT: who it is (autopilot, type) and its mode/armed state."""

    autopilot: int
    mav_type: int
    base_mode: int
    custom_mode: int
    system_status: int

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def custom_mode_enabled(self) -> bool:
        return bool(self.base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)


@dataclass(frozen=True, slots=True)
class ExtendedState:
    """EXTENDED_SYS_STATE: landed state (and VTOL state, unused here)."""

    landed_state: LandedState


@dataclass(frozen=True, slots=True)
class Battery:
    """BATTERY_STATUS: voltage [V] (sum of cells), current [A], remaining fraction [0, 1].

    NaN means the vehicle did not report the value.
    """

    battery_id: int
    voltage_v: float
    current_a: float
    remaining_frac: float


@dataclass(frozen=True, slots=True)
class SystemHealth:
    """SYS_STATUS sensor bitmaps plus the battery summary it carries (NaN = not reported)."""

    present: int
    enabled: int
    healthy: int
    voltage_v: float
    remaining_frac: float
    drop_rate_frac: float

    def sensor_ok(self, bit: int) -> bool:
        """Present, enabled and healthy."""
        return bool(self.present & self.enabled & self.healthy & bit)

    @property
    def gyro_ok(self) -> bool:
        return self.sensor_ok(SENSOR_GYRO)

    @property
    def accel_ok(self) -> bool:
        return self.sensor_ok(SENSOR_ACCEL)

    @property
    def mag_ok(self) -> bool:
        return self.sensor_ok(SENSOR_MAG)

    @property
    def gps_ok(self) -> bool:
        return self.sensor_ok(SENSOR_GPS)

    @property
    def armable(self) -> bool:
        """PX4 reports pre-arm checks passing through the PREARM_CHECK health bit."""
        return self.sensor_ok(SENSOR_PREARM_CHECK)


@dataclass(frozen=True, slots=True)
class GlobalPosition:
    """GLOBAL_POSITION_INT: lat/lon [deg], alt AMSL and above home [m], velocity ENU [m/s]."""

    time_boot_ms: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    relative_alt_m: float
    velocity_enu: frames.Vec3
    heading_enu_rad: float  # NaN when the vehicle reports UINT16_MAX (unknown)


@dataclass(frozen=True, slots=True)
class HomePosition:
    """HOME_POSITION: geodetic home [deg, m AMSL] and its place in the local frame (ENU) [m]."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    position_enu: frames.Vec3


@dataclass(frozen=True, slots=True)
class CommandAck:
    """COMMAND_ACK; target_* are 0 when the vehicle did not fill the MAVLink 2 extension."""

    command: int
    result: int
    progress: int
    result_param2: int
    target_system: int
    target_component: int

    @property
    def result_name(self) -> str:
        try:
            return CommandResult(self.result).name
        except ValueError:
            return f"MAV_RESULT({self.result})"


TelemetryRecord = (
    LocalPosition | Attitude | Heartbeat | ExtendedState | Battery | SystemHealth
    | GlobalPosition | HomePosition | CommandAck
)  # fmt: skip


# The records are frozen slotted dataclasses, whose generated __init__ stores every field
# through object.__setattr__ (~80 ns a field). The three decoders that run at 50 Hz per vehicle
# (position, attitude, global position) fill a bare instance through the slots' own setters
# instead: the very same record in about two thirds of the time.
_new_record = object.__new__


def _slot_setter(cls: type, field: str) -> Callable[[Any, Any], None]:
    """The setter of slot `field` of a frozen slotted dataclass `cls`."""
    setter: Callable[[Any, Any], None] = vars(cls)[field].__set__
    return setter


_set_lp_time = _slot_setter(LocalPosition, "time_boot_ms")
_set_lp_position = _slot_setter(LocalPosition, "position_enu")
_set_lp_velocity = _slot_setter(LocalPosition, "velocity_enu")


def _local_position(m: Any) -> LocalPosition:
    record: LocalPosition = _new_record(LocalPosition)
    _set_lp_time(record, m.time_boot_ms)
    _set_lp_position(record, frames.ned_to_enu(m.x, m.y, m.z))
    _set_lp_velocity(record, frames.ned_to_enu(m.vx, m.vy, m.vz))
    return record


_set_att_time = _slot_setter(Attitude, "time_boot_ms")
_set_att_roll = _slot_setter(Attitude, "roll_rad")
_set_att_pitch = _slot_setter(Attitude, "pitch_rad")
_set_att_yaw = _slot_setter(Attitude, "yaw_rad")
_set_att_rates = _slot_setter(Attitude, "rates_rad_s")


def _attitude(m: Any) -> Attitude:
    roll, pitch, yaw = frames.attitude_ned_to_enu(m.roll, m.pitch, m.yaw)
    rates = frames.body_rates_ned_to_enu(m.rollspeed, m.pitchspeed, m.yawspeed)
    record: Attitude = _new_record(Attitude)
    _set_att_time(record, m.time_boot_ms)
    _set_att_roll(record, roll)
    _set_att_pitch(record, pitch)
    _set_att_yaw(record, yaw)
    _set_att_rates(record, rates)
    return record


def _heartbeat(m: Any) -> Heartbeat:
    return Heartbeat(m.autopilot, m.type, m.base_mode, m.custom_mode, m.system_status)


_LANDED_STATES = {int(state): state for state in LandedState}  # LandedState(v) is ~8x slower


def _extended_state(m: Any) -> ExtendedState:
    return ExtendedState(_LANDED_STATES.get(m.landed_state, LandedState.UNDEFINED))


def _battery(m: Any) -> Battery:
    cells = [c for c in m.voltages if c != _UINT16_MAX]
    voltage = sum(cells) / 1000.0 if cells else math.nan
    current = m.current_battery / 100.0 if m.current_battery != -1 else math.nan
    remaining = m.battery_remaining / 100.0 if m.battery_remaining != -1 else math.nan
    return Battery(m.id, voltage, current, remaining)


def _sys_status(m: Any) -> SystemHealth:
    voltage = m.voltage_battery / 1000.0 if m.voltage_battery != _UINT16_MAX else math.nan
    remaining = m.battery_remaining / 100.0 if m.battery_remaining != -1 else math.nan
    return SystemHealth(
        m.onboard_control_sensors_present, m.onboard_control_sensors_enabled,
        m.onboard_control_sensors_health, voltage, remaining, m.drop_rate_comm / 10000.0,
    )  # fmt: skip


_set_gp_time = _slot_setter(GlobalPosition, "time_boot_ms")
_set_gp_lat = _slot_setter(GlobalPosition, "lat_deg")
_set_gp_lon = _slot_setter(GlobalPosition, "lon_deg")
_set_gp_alt = _slot_setter(GlobalPosition, "alt_amsl_m")
_set_gp_relative_alt = _slot_setter(GlobalPosition, "relative_alt_m")
_set_gp_velocity = _slot_setter(GlobalPosition, "velocity_enu")
_set_gp_heading = _slot_setter(GlobalPosition, "heading_enu_rad")


def _global_position(m: Any) -> GlobalPosition:
    heading = math.nan
    if m.hdg != _UINT16_MAX:
        heading = frames.yaw_ned_to_enu(math.radians(m.hdg / 100.0))
    record: GlobalPosition = _new_record(GlobalPosition)
    _set_gp_time(record, m.time_boot_ms)
    _set_gp_lat(record, m.lat * 1e-7)
    _set_gp_lon(record, m.lon * 1e-7)
    _set_gp_alt(record, m.alt / 1000.0)
    _set_gp_relative_alt(record, m.relative_alt / 1000.0)
    _set_gp_velocity(record, frames.ned_to_enu(m.vx / 100.0, m.vy / 100.0, m.vz / 100.0))
    _set_gp_heading(record, heading)
    return record


def _home_position(m: Any) -> HomePosition:
    return HomePosition(
        m.latitude * 1e-7, m.longitude * 1e-7, m.altitude / 1000.0, frames.ned_to_enu(m.x, m.y, m.z)
    )


def _command_ack(m: Any) -> CommandAck:
    return CommandAck(
        m.command, m.result, m.progress, m.result_param2, m.target_system, m.target_component
    )


DECODERS: dict[int, Callable[[Any], TelemetryRecord]] = {
    MSG_HEARTBEAT: _heartbeat,
    MSG_SYS_STATUS: _sys_status,
    MSG_ATTITUDE: _attitude,
    MSG_LOCAL_POSITION_NED: _local_position,
    MSG_GLOBAL_POSITION_INT: _global_position,
    MSG_COMMAND_ACK: _command_ack,
    MSG_BATTERY_STATUS: _battery,
    MSG_HOME_POSITION: _home_position,
    MSG_EXTENDED_SYS_STATE: _extended_state,
}


def decode(msg: Any) -> TelemetryRecord | None:
    """Typed record for a pymavlink message, or None when the GCS does not track its type."""
    decoder = DECODERS.get(msg.get_msgId())
    return None if decoder is None else decoder(msg)
