"""Telemetry: pure builders of MAVLink messages from a VehicleSnapshot, and the stream scheduler.

Builders turn one snapshot (world ENU, SI) into one pymavlink message object (NED, MAVLink
units); the endpoint packs and sends it. Time stamps are sim time (time_boot_ms) and sim-based
Unix time (see sitl.clock). The scheduler keeps one interval per streamed message id in sim
seconds and says which are due at a given sim time; SET_MESSAGE_INTERVAL changes it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common

from sitl.autopilot.modes import FlightMode
from sitl.autopilot.types import VehicleSnapshot
from sitl.mavlink.frames import EARTH_RADIUS_M, enu_to_ned, yaw_enu_to_ned

MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4

#: Sensors reported present/enabled/healthy; GPS is needed for MAVSDK's position health.
SENSORS = (
    common.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | common.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | common.MAV_SYS_STATUS_SENSOR_3D_MAG
    | common.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | common.MAV_SYS_STATUS_SENSOR_GPS
    | common.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | common.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | common.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | common.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | common.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | common.MAV_SYS_STATUS_AHRS
    | common.MAV_SYS_STATUS_SENSOR_BATTERY
)
PREARM = common.MAV_SYS_STATUS_PREARM_CHECK

CAPABILITIES = (
    common.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | common.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | common.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | common.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | common.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | common.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | common.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | common.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | common.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
#: Reported firmware version 1.15.0 official (major << 24 | minor << 16 | patch << 8 | type).
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255


@dataclass(frozen=True)
class TelemetryContext:
    """Per-vehicle constants the builders need."""

    sysid: int
    origin_lat_deg: float
    origin_lon_deg: float
    origin_alt_m: float
    unix_usec: Callable[[float], int]  # sim time (s) -> sim-based Unix time (us)
    #: The modes this vehicle flies, in AVAILABLE_MODES order (sitl.mavlink.connect).
    modes: tuple[FlightMode, ...] = ()
    # Derived once (frames.enu_to_geodetic's divisor for east, the same float it computes).
    east_m_per_rad: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "east_m_per_rad",
                           EARTH_RADIUS_M * math.cos(math.radians(self.origin_lat_deg)))


def _ms(t_s: float) -> int:
    return int(t_s * 1000.0) & 0xFFFFFFFF


# round() of a float without round()'s lookup of __round__ (a bound method per call).
_round_float = float.__round__


def _clamp_int(value: float, lo: int, hi: int) -> int:
    # Comparisons instead of max(min()), and the rounding's own refusal of inf and NaN instead
    # of an isfinite call: this runs ~10 times per telemetry tick per vehicle. ``value`` is a
    # float (every caller scales by a float).
    try:
        r = _round_float(value)
    except (OverflowError, ValueError):  # inf, NaN: a diverged state still makes a valid frame
        return 0
    return lo if r < lo else (hi if r > hi else r)


# Each *_fields function returns the message's fields in the pymavlink constructor's order,
# extensions included (what sitl.mavlink.framing frames); the builder of the same name wraps
# them in the pymavlink message object (for commands, tests and signing endpoints).

def heartbeat_fields(s: VehicleSnapshot, _ctx: TelemetryContext) -> tuple[int, ...]:
    armed = s.armed
    base_mode = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return (
        s.mav_type,
        MAV_AUTOPILOT_PX4, base_mode, s.custom_mode & 0xFFFFFFFF,
        MAV_STATE_ACTIVE if armed else MAV_STATE_STANDBY, 3,
    )


def heartbeat(s: VehicleSnapshot, ctx: TelemetryContext) -> object:
    return common.MAVLink_heartbeat_message(*heartbeat_fields(s, ctx))


def sys_status_fields(s: VehicleSnapshot, _ctx: TelemetryContext) -> tuple[int, ...]:
    health = SENSORS | (PREARM if s.ready_to_arm else 0)
    return (
        SENSORS | PREARM, SENSORS | PREARM, health, 200,
        _clamp_int(s.battery_voltage_v * 1000.0, 0, 65534),
        _clamp_int(s.battery_current_a * 100.0, -1, 32767),
        _clamp_int(s.battery_fraction * 100.0, 0, 100),
        0, 0, 0, 0, 0, 0,
        0, 0, 0,  # the *_extended sensor bitmasks (extensions)
    )


def sys_status(s: VehicleSnapshot, ctx: TelemetryContext) -> object:
    return common.MAVLink_sys_status_message(*sys_status_fields(s, ctx))


def attitude_fields(s: VehicleSnapshot, _ctx: TelemetryContext) -> tuple[float, ...]:
    # The snapshot's roll and pitch already use the aerospace (FRD body) convention: right wing
    # down = positive roll, nose up = positive pitch. Only yaw changes reference: ENU 0 = east
    # counter-clockwise -> NED 0 = north clockwise (so the yaw rate flips sign).
    return (
        _ms(s.time_boot_s), s.roll, s.pitch, yaw_enu_to_ned(s.yaw),
        s.roll_rate, s.pitch_rate, -s.yaw_rate,
    )


def attitude(s: VehicleSnapshot, ctx: TelemetryContext) -> object:
    return common.MAVLink_attitude_message(*attitude_fields(s, ctx))


def local_position_ned_fields(s: VehicleSnapshot, _ctx: TelemetryContext) -> tuple[float, ...]:
    return local_position_ned_values(s.time_boot_s, s.position, s.velocity)


def local_position_ned_values(time_boot_s: float, position: tuple[float, float, float],
                              velocity: tuple[float, float, float]) -> tuple[float, ...]:
    """`local_position_ned_fields` from the three values it reads (the endpoint's lean tick
    has them without a snapshot)."""
    e, n, u = position
    ve, vn, vu = velocity
    return (_ms(time_boot_s), n, e, -u, vn, ve, -vu)  # ENU -> NED


def local_position_ned(s: VehicleSnapshot, ctx: TelemetryContext) -> object:
    return common.MAVLink_local_position_ned_message(*local_position_ned_fields(s, ctx))


def _geo(position: tuple[float, float, float], ctx: TelemetryContext) -> tuple[int, int, int]:
    # frames.enu_to_geodetic with its divisor precomputed (the same floats, bit for bit).
    east, north, up = position
    lat = ctx.origin_lat_deg + math.degrees(north / EARTH_RADIUS_M)
    lon = ctx.origin_lon_deg + math.degrees(east / ctx.east_m_per_rad)
    alt = ctx.origin_alt_m + up
    # Clamped: a diverged or NaN state must still produce a valid frame, never an exception.
    return (_clamp_int(lat * 1e7, -900_000_000, 900_000_000),
            _clamp_int(lon * 1e7, -1_800_000_000, 1_800_000_000),
            _clamp_int(alt * 1000.0, -(2**31), 2**31 - 1))


def _heading_cdeg(yaw_enu: float) -> int:
    return _clamp_int(math.degrees(yaw_enu_to_ned(yaw_enu)) * 100.0, -36000, 36000) % 36000


def global_position_int_fields(s: VehicleSnapshot, ctx: TelemetryContext) -> tuple[int, ...]:
    lat, lon, alt = _geo(s.position, ctx)
    ve, vn, vu = s.velocity
    rel_mm = (s.position[2] - s.home_position[2]) * 1000.0
    return (
        _ms(s.time_boot_s), lat, lon, alt, _clamp_int(rel_mm, -(2**31), 2**31 - 1),
        _clamp_int(vn * 100.0, -32768, 32767), _clamp_int(ve * 100.0, -32768, 32767),
        _clamp_int(-vu * 100.0, -32768, 32767), _heading_cdeg(s.yaw),
    )


def global_position_int(s: VehicleSnapshot, ctx: TelemetryContext) -> object:
    return common.MAVLink_global_position_int_message(*global_position_int_fields(s, ctx))


def gps_raw_int_fields(s: VehicleSnapshot, ctx: TelemetryContext) -> tuple[int, ...]:
    lat, lon, alt = _geo(s.position, ctx)
    ground_speed = math.hypot(s.velocity[0], s.velocity[1])
    cog = (_clamp_int(math.degrees(math.atan2(s.velocity[0], s.velocity[1])) * 100.0,
                      -36000, 36000) % 36000
           if ground_speed > 0.2 else 65535)
    return (
        ctx.unix_usec(s.time_boot_s), 3, lat, lon, alt, 70, 100,
        _clamp_int(ground_speed * 100.0, 0, 65534), cog, 12,
        alt, 500, 800, 100, 0, 0,
    )


def gps_raw_int(s: VehicleSnapshot, ctx: TelemetryContext) -> object:
    return common.MAVLink_gps_raw_int_message(*gps_raw_int_fields(s, ctx))


def extended_sys_state_fields(s: VehicleSnapshot, _ctx: TelemetryContext) -> tuple[int, ...]:
    return (0, int(s.landed_state))


def extended_sys_state(s: VehicleSnapshot, ctx: TelemetryContext) -> object:
    return common.MAVLink_extended_sys_state_message(*extended_sys_state_fields(s, ctx))


def battery_status(s: VehicleSnapshot, _ctx: TelemetryContext) -> object:
    voltages = [65535] * 10
    voltages[0] = _clamp_int(s.battery_voltage_v * 1000.0, 0, 65534)
    return common.MAVLink_battery_status_message(
        0, common.MAV_BATTERY_FUNCTION_ALL, common.MAV_BATTERY_TYPE_LIPO, 32767, voltages,
        _clamp_int(s.battery_current_a * 100.0, -1, 32767), -1, -1,
        _clamp_int(s.battery_fraction * 100.0, 0, 100), 0, 0, [0, 0, 0, 0], 0, 0,
    )


def home_position(s: VehicleSnapshot, ctx: TelemetryContext) -> object:
    lat, lon, alt = _geo(s.home_position, ctx)
    x, y, z = enu_to_ned(s.home_position)
    return common.MAVLink_home_position_message(
        lat, lon, alt, x, y, z, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
        ctx.unix_usec(s.time_boot_s),
    )


def system_time_fields(s: VehicleSnapshot, ctx: TelemetryContext) -> tuple[int, ...]:
    return (ctx.unix_usec(s.time_boot_s), _ms(s.time_boot_s))


def system_time(s: VehicleSnapshot, ctx: TelemetryContext) -> object:
    return common.MAVLink_system_time_message(*system_time_fields(s, ctx))


def autopilot_version(_s: VehicleSnapshot, ctx: TelemetryContext) -> object:
    uid = 0x5349_544C_0000_0000 | ctx.sysid  # "SITL" + sysid: stable and unique per vehicle
    return common.MAVLink_autopilot_version_message(
        CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid,
        [0] * 18,
    )


Builder = Callable[[VehicleSnapshot, TelemetryContext], object]
FieldsBuilder = Callable[[VehicleSnapshot, TelemetryContext], tuple[Any, ...]]

#: Message id -> builder, for streams and for MAV_CMD_REQUEST_MESSAGE.
BUILDERS: Mapping[int, Builder] = {
    common.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    common.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    common.MAVLINK_MSG_ID_ATTITUDE: attitude,
    common.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    common.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    common.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    common.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    common.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    common.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    common.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    common.MAVLINK_MSG_ID_AUTOPILOT_VERSION: autopilot_version,
}


#: Message id -> fields builder, for the flat messages (no arrays, no strings) that
#: sitl.mavlink.framing frames without building a pymavlink object; paired with their classes.
FLAT_FIELDS: Mapping[int, FieldsBuilder] = {
    common.MAVLINK_MSG_ID_HEARTBEAT: heartbeat_fields,
    common.MAVLINK_MSG_ID_SYS_STATUS: sys_status_fields,
    common.MAVLINK_MSG_ID_ATTITUDE: attitude_fields,
    common.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned_fields,
    common.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int_fields,
    common.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int_fields,
    common.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state_fields,
    common.MAVLINK_MSG_ID_SYSTEM_TIME: system_time_fields,
}
FLAT_CLASSES: tuple[Any, ...] = tuple(common.mavlink_map[m] for m in FLAT_FIELDS)


# Streams in step: [next due time s, interval s, message ids in send order].
_Group = list[Any]


class IntervalScheduler:
    """Which streamed messages are due, by sim time.

    Args:
        default_rates_hz: message id -> default rate in Hz of sim time (0 = off).
    """

    def __init__(self, default_rates_hz: Mapping[int, float]) -> None:
        for msg_id, rate in default_rates_hz.items():
            if msg_id not in BUILDERS:
                raise ValueError(f"no builder for message id {msg_id}")
            if not (math.isfinite(rate) and rate >= 0.0):
                raise ValueError(f"rate of message {msg_id} must be >= 0 Hz, got {rate!r}")
        self._defaults = {m: (1.0 / r if r > 0 else 0.0) for m, r in default_rates_hz.items()}
        self._interval: dict[int, float] = dict(self._defaults)
        self._next_due: dict[int, float] = dict.fromkeys(self._interval, 0.0)
        self._groups: list[_Group] = []
        self._group_streams()
        #: No stream is due before this sim time (s); callers may skip `due` until then.
        self.earliest_due_s = 0.0

    def _group_streams(self) -> None:
        """The streams that are on, grouped by (next due time, interval): streams in step (the
        50 Hz ones, say) stay in step, so `due`, which runs at every telemetry instant, looks
        at each group once. A group's message ids are in send order (`_interval`'s)."""
        groups: dict[tuple[float, float], _Group] = {}
        for msg_id, interval in self._interval.items():
            if interval > 0.0:
                key = (self._next_due[msg_id], interval)
                groups.setdefault(key, [key[0], interval, []])[2].append(msg_id)
        self._groups = list(groups.values())
        self._send_order = {m: i for i, m in enumerate(self._interval)}

    def interval_s(self, msg_id: int) -> float:
        """Current interval in sim seconds (0 = not streamed)."""
        return self._interval.get(msg_id, 0.0)

    def set_interval_us(self, msg_id: int, interval_us: float, now_s: float) -> bool:
        """Apply SET_MESSAGE_INTERVAL semantics: -1 stop, 0 default, > 0 that interval (us of
        sim time). Returns False for a message this vehicle cannot stream."""
        if msg_id not in BUILDERS or not math.isfinite(interval_us):
            return False
        for due_at, _, members in self._groups:  # the groups' due times, before regrouping
            for member in members:
                self._next_due[member] = due_at
        if interval_us < 0:
            self._interval[msg_id] = 0.0
        elif interval_us == 0:
            self._interval[msg_id] = self._defaults.get(msg_id, 0.0)
        else:
            self._interval[msg_id] = max(interval_us * 1e-6, 1e-3)  # at most 1 kHz
        self._next_due[msg_id] = now_s
        self._group_streams()
        self.earliest_due_s = min(self.earliest_due_s, now_s)
        return True

    def due(self, now_s: float) -> list[int]:
        """Message ids due at `now_s`; each is rescheduled one interval later (without
        accumulating a backlog if the caller fell behind)."""
        if now_s < self.earliest_due_s:
            return []
        out: list[int] = []
        several = False
        earliest = math.inf
        due_by = now_s + 1e-9
        for group in self._groups:
            due_at = group[0]
            if due_at <= due_by:
                if out:
                    several = True
                out += group[2]
                interval = group[1]
                due_at += interval
                if due_at < now_s:
                    due_at = now_s + interval
                group[0] = due_at
            if due_at < earliest:
                earliest = due_at
        if several:
            out.sort(key=self._send_order.__getitem__)
        self.earliest_due_s = earliest
        return out


def default_rates(
    *, heartbeat_hz: float, attitude_hz: float, local_position_hz: float,
    global_position_hz: float, gps_raw_hz: float, sys_status_hz: float,
    extended_sys_state_hz: float, battery_hz: float, system_time_hz: float,
    home_position_hz: float,
) -> dict[int, float]:
    """Message id -> rate (Hz of sim time) from named rates."""
    return {
        common.MAVLINK_MSG_ID_HEARTBEAT: heartbeat_hz,
        common.MAVLINK_MSG_ID_ATTITUDE: attitude_hz,
        common.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_hz,
        common.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_hz,
        common.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_hz,
        common.MAVLINK_MSG_ID_SYS_STATUS: sys_status_hz,
        common.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state_hz,
        common.MAVLINK_MSG_ID_BATTERY_STATUS: battery_hz,
        common.MAVLINK_MSG_ID_SYSTEM_TIME: system_time_hz,
        common.MAVLINK_MSG_ID_HOME_POSITION: home_position_hz,
    }
