"""Outbound messages as data: pure builders of pymavlink message objects in the world ENU frame.

Every builder takes world-frame (ENU, z up) values, converts them to MAVLink's frames through
`nsf_gcs.mavlink.frames`, validates them (finite, in range; ValueError naming the field and the
allowed range) and returns an unpacked pymavlink message. The link adds our sysid/compid and the
sequence number when it packs the message, so builders never see a MAVLink encoder.

Commands are two-step: `CommandSpec` (command id + seven params, pure data) is what the
request/response helper retries; `command_long(spec, ...)` turns it into the wire message with a
given `confirmation` count.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.mavlink import frames
from nsf_gcs.mavlink.errors import MavlinkError
from nsf_gcs.mavlink.lean_pack import lean_packing
from nsf_gcs.mavlink.modes import ModeRequest

__all__ = [
    "MAV_CMD_COMPONENT_ARM_DISARM",
    "MAV_CMD_DO_SET_MODE",
    "MAV_CMD_NAV_LAND",
    "MAV_CMD_NAV_TAKEOFF",
    "MAV_CMD_REQUEST_MESSAGE",
    "MAV_CMD_SET_MESSAGE_INTERVAL",
    "MAV_FRAME_LOCAL_NED",
    "CommandSpec",
    "SetpointError",
    "TypeMaskFields",
    "arm_disarm",
    "command_long",
    "decode_type_mask",
    "do_set_mode",
    "gcs_heartbeat",
    "manual_control",
    "nav_land",
    "nav_takeoff",
    "position_target_local_ned",
    "position_velocity_setpoint",
    "request_message",
    "set_message_interval",
    "type_mask_for",
    "velocity_setpoint",
]

MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_FRAME_LOCAL_NED = 1
ARM_FORCE_MAGIC = 21196.0  # ARM_DISARM param2: bypass pre-arm / in-air checks (kill)

MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4

# SET_POSITION_TARGET_*.type_mask: each bit set means "ignore this field".
IGNORE_X, IGNORE_Y, IGNORE_Z = 1, 2, 4
IGNORE_VX, IGNORE_VY, IGNORE_VZ = 8, 16, 32
IGNORE_AX, IGNORE_AY, IGNORE_AZ = 64, 128, 256
FORCE_SETPOINT = 512  # set: afx..afz are forces, not accelerations (never used here)
IGNORE_YAW = 1024
IGNORE_YAW_RATE = 2048
_POSITION_BITS = IGNORE_X | IGNORE_Y | IGNORE_Z
_VELOCITY_BITS = IGNORE_VX | IGNORE_VY | IGNORE_VZ
_ACCEL_BITS = IGNORE_AX | IGNORE_AY | IGNORE_AZ

_INT16_RANGE = 1000  # MANUAL_CONTROL axes are scaled to [-1000, 1000]

#: The streamed setpoint messages pack themselves (`lean_pack`: pymavlink's bytes, faster).
_SetPositionTargetLocalNed = lean_packing(mavlink.MAVLink_set_position_target_local_ned_message)
_ManualControl = lean_packing(mavlink.MAVLink_manual_control_message)


class SetpointError(MavlinkError):
    """A setpoint or command argument is missing, non-finite or out of its allowed range."""


def _finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise SetpointError(f"{name} must be a finite number, got {value!r}")
    return v


def _vec3(name: str, value: Sequence[float]) -> frames.Vec3:
    if len(value) != 3:
        raise SetpointError(f"{name} must have 3 components (east, north, up), got {len(value)}")
    try:
        x, y, z = float(value[0]), float(value[1]), float(value[2])
    except (TypeError, ValueError):
        x = y = z = math.nan  # the component by component path raises what it always raised
    # One check for the common case (a sum of finite floats is finite unless it overflows);
    # otherwise each component in turn, for the error naming the bad one.
    if not math.isfinite(x + y + z):
        return (_finite(f"{name}[0]", value[0]), _finite(f"{name}[1]", value[1]),
                _finite(f"{name}[2]", value[2]))  # fmt: skip
    return x, y, z


def _in_unit_range(name: str, value: float) -> float:
    v = _finite(name, value)
    if not -1.0 <= v <= 1.0:
        raise SetpointError(f"{name} must be in [-1, 1] (normalized), got {v}")
    return v


# --- setpoints ------------------------------------------------------------------------------


def type_mask_for(
    *, position: bool, velocity: bool, acceleration: bool = False, yaw: bool = False,
    yaw_rate: bool = False,
) -> int:  # fmt: skip
    """The SET_POSITION_TARGET type_mask that uses exactly the given groups, bit by bit."""
    mask = 0
    if not position:
        mask |= _POSITION_BITS
    if not velocity:
        mask |= _VELOCITY_BITS
    if not acceleration:
        mask |= _ACCEL_BITS
    if not yaw:
        mask |= IGNORE_YAW
    if not yaw_rate:
        mask |= IGNORE_YAW_RATE
    return mask


#: type_mask_for of every (position, velocity, acceleration, yaw, yaw_rate), for the builders.
_TYPE_MASKS = {
    used: type_mask_for(position=used[0], velocity=used[1], acceleration=used[2], yaw=used[3],
                        yaw_rate=used[4])
    for used in itertools.product((False, True), repeat=5)
}


@dataclass(frozen=True, slots=True)
class TypeMaskFields:
    """Which fields a type_mask uses (True = used), read bit by bit."""

    x: bool
    y: bool
    z: bool
    vx: bool
    vy: bool
    vz: bool
    ax: bool
    ay: bool
    az: bool
    force: bool
    yaw: bool
    yaw_rate: bool

    @property
    def position(self) -> bool:
        return self.x and self.y and self.z

    @property
    def velocity(self) -> bool:
        return self.vx and self.vy and self.vz

    @property
    def acceleration(self) -> bool:
        return self.ax and self.ay and self.az


def decode_type_mask(type_mask: int) -> TypeMaskFields:
    """Decode a type_mask into per-field 'used' flags (never compared to magic values)."""
    if not 0 <= type_mask <= 0xFFFF:
        raise ValueError(f"type_mask must be a uint16, got {type_mask}")

    def used(bit: int) -> bool:
        return not type_mask & bit

    return TypeMaskFields(
        x=used(IGNORE_X), y=used(IGNORE_Y), z=used(IGNORE_Z),
        vx=used(IGNORE_VX), vy=used(IGNORE_VY), vz=used(IGNORE_VZ),
        ax=used(IGNORE_AX), ay=used(IGNORE_AY), az=used(IGNORE_AZ),
        force=bool(type_mask & FORCE_SETPOINT),
        yaw=used(IGNORE_YAW), yaw_rate=used(IGNORE_YAW_RATE),
    )  # fmt: skip


def position_target_local_ned(
    target_system: int,
    target_component: int,
    *,
    time_boot_ms: int,
    position_enu: Sequence[float] | None = None,
    velocity_enu: Sequence[float] | None = None,
    acceleration_enu: Sequence[float] | None = None,
    yaw_enu_rad: float | None = None,
    yaw_rate_enu_rad_s: float | None = None,
) -> mavlink.MAVLink_set_position_target_local_ned_message:
    """SET_POSITION_TARGET_LOCAL_NED (frame LOCAL_NED) from world-ENU values.

    position_enu [m], velocity_enu [m/s], acceleration_enu [m/s^2]: (east, north, up) in the
    vehicle's local frame; yaw_enu_rad: 0 = east, CCW; yaw_rate_enu_rad_s: CCW positive.
    Fields left None are ignored by the vehicle (type_mask bit set, value sent as 0).
    """
    if position_enu is None and velocity_enu is None and acceleration_enu is None:
        raise SetpointError("a setpoint needs at least one of position, velocity, acceleration")
    if yaw_enu_rad is not None and yaw_rate_enu_rad_s is not None:
        raise SetpointError("give yaw or yaw_rate, not both")
    if not 0 <= time_boot_ms <= 0xFFFFFFFF:
        raise SetpointError(f"time_boot_ms must be in 0..4294967295, got {time_boot_ms}")
    zero = (0.0, 0.0, 0.0)
    # `is not None`, never truthiness: numpy arrays are valid inputs.
    p = v = a = zero
    if position_enu is not None:
        p = frames.enu_to_ned(*_vec3("position_enu", position_enu))
    if velocity_enu is not None:
        v = frames.enu_to_ned(*_vec3("velocity_enu", velocity_enu))
    if acceleration_enu is not None:
        a = frames.enu_to_ned(*_vec3("acceleration_enu", acceleration_enu))
    yaw = 0.0
    if yaw_enu_rad is not None:
        yaw = frames.yaw_enu_to_ned(_finite("yaw_enu_rad", yaw_enu_rad))
    yaw_rate = 0.0
    if yaw_rate_enu_rad_s is not None:
        yaw_rate = frames.yaw_rate_enu_to_ned(_finite("yaw_rate_enu_rad_s", yaw_rate_enu_rad_s))
    mask = _TYPE_MASKS[(position_enu is not None, velocity_enu is not None,
                        acceleration_enu is not None, yaw_enu_rad is not None,
                        yaw_rate_enu_rad_s is not None)]  # fmt: skip
    return _SetPositionTargetLocalNed(
        time_boot_ms, target_system, target_component, MAV_FRAME_LOCAL_NED, mask,
        p[0], p[1], p[2], v[0], v[1], v[2], a[0], a[1], a[2], yaw, yaw_rate,
    )  # fmt: skip


def velocity_setpoint(
    target_system: int,
    target_component: int,
    velocity_enu: Sequence[float],
    *,
    time_boot_ms: int,
    yaw_enu_rad: float | None = None,
    yaw_rate_enu_rad_s: float | None = None,
) -> mavlink.MAVLink_set_position_target_local_ned_message:
    """Velocity-only setpoint [m/s, ENU]; optional yaw [rad, ENU] or yaw rate [rad/s, CCW]."""
    return position_target_local_ned(
        target_system, target_component, time_boot_ms=time_boot_ms, velocity_enu=velocity_enu,
        yaw_enu_rad=yaw_enu_rad, yaw_rate_enu_rad_s=yaw_rate_enu_rad_s,
    )  # fmt: skip


def position_velocity_setpoint(
    target_system: int,
    target_component: int,
    position_enu: Sequence[float],
    velocity_enu: Sequence[float],
    *,
    time_boot_ms: int,
    yaw_enu_rad: float | None = None,
    yaw_rate_enu_rad_s: float | None = None,
) -> mavlink.MAVLink_set_position_target_local_ned_message:
    """Position [m] + feed-forward velocity [m/s] setpoint, both world ENU."""
    return position_target_local_ned(
        target_system, target_component, time_boot_ms=time_boot_ms, position_enu=position_enu,
        velocity_enu=velocity_enu, yaw_enu_rad=yaw_enu_rad,
        yaw_rate_enu_rad_s=yaw_rate_enu_rad_s,
    )  # fmt: skip


def manual_control(
    target_system: int,
    *,
    forward: float,
    right: float,
    climb: float,
    yaw_cw: float,
    buttons: int = 0,
) -> mavlink.MAVLink_manual_control_message:
    """MANUAL_CONTROL from normalized pilot-style commands in [-1, 1].

    forward -> x (pitch stick, positive = nose down / move forward), right -> y (roll stick,
    positive = right), yaw_cw -> r (positive = clockwise seen from above), each scaled to
    [-1000, 1000]. climb -> z with the PX4/QGroundControl throttle convention: z in [0, 1000],
    500 = hold altitude, so z = 500 + 500 * climb. (AR.Drone-style: pitch = -forward.)
    """
    x = round(_INT16_RANGE * _in_unit_range("forward", forward))
    y = round(_INT16_RANGE * _in_unit_range("right", right))
    z = round(500 + 500 * _in_unit_range("climb", climb))
    r = round(_INT16_RANGE * _in_unit_range("yaw_cw", yaw_cw))
    if not 0 <= buttons <= 0xFFFF:
        raise SetpointError(f"buttons must be a uint16 bitmask, got {buttons}")
    return _ManualControl(target_system, x, y, z, r, buttons)


# --- commands -------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class CommandSpec:
    """A MAV_CMD and its seven float params: what the request/response helper sends/retries."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    description: str = ""

    @staticmethod
    def of(command: int, *params: float, description: str = "") -> CommandSpec:
        if not 0 <= command <= 0xFFFF:
            raise ValueError(f"MAV_CMD id must be in 0..65535, got {command}")
        if len(params) > 7:
            raise ValueError(f"COMMAND_LONG carries at most 7 params, got {len(params)}")
        padded = tuple(float(p) for p in params) + (0.0,) * (7 - len(params))
        return CommandSpec(command, padded, description or f"MAV_CMD {command}")  # type: ignore[arg-type]


def command_long(
    spec: CommandSpec, target_system: int, target_component: int, confirmation: int = 0
) -> mavlink.MAVLink_command_long_message:
    """COMMAND_LONG for `spec`; `confirmation` counts retransmissions (0 = first send)."""
    if not 0 <= confirmation <= 255:
        raise ValueError(f"confirmation must be in 0..255, got {confirmation}")
    return mavlink.MAVLink_command_long_message(
        target_system, target_component, spec.command, confirmation, *spec.params
    )


def arm_disarm(*, arm: bool, force: bool = False) -> CommandSpec:
    """COMPONENT_ARM_DISARM: p1 = 1 arm / 0 disarm; p2 = 21196 forces it (disarm = kill)."""
    return CommandSpec.of(
        MAV_CMD_COMPONENT_ARM_DISARM,
        1.0 if arm else 0.0,
        ARM_FORCE_MAGIC if force else 0.0,
        description=("force " if force else "") + ("arm" if arm else "disarm"),
    )


def nav_takeoff(altitude_m: float | None = None) -> CommandSpec:
    """NAV_TAKEOFF. altitude_m goes to p7 (PX4: AMSL; ArduPilot: above home); None -> NaN,
    which PX4 reads as "use MIS_TAKEOFF_ALT". Yaw (p4) NaN = keep current heading."""
    p7 = math.nan if altitude_m is None else _finite("altitude_m", altitude_m)
    nan = math.nan
    return CommandSpec.of(MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 0.0, nan, nan, nan, p7,
                          description="takeoff")  # fmt: skip


def nav_land() -> CommandSpec:
    """NAV_LAND at the current position (lat/lon/yaw NaN = here)."""
    nan = math.nan
    return CommandSpec.of(MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0, nan, nan, nan, nan,
                          description="land")  # fmt: skip


def do_set_mode(request: ModeRequest) -> CommandSpec:
    """DO_SET_MODE: p1 = base_mode (custom flag), p2 = main/mode number, p3 = PX4 sub mode."""
    return CommandSpec.of(MAV_CMD_DO_SET_MODE, float(request.base_mode), request.param2,
                          request.param3, description=f"set mode {request.name}")  # fmt: skip


def request_message(message_id: int, param2: float = 0.0) -> CommandSpec:
    """REQUEST_MESSAGE: ask the vehicle to send `message_id` once (p2 = message-specific)."""
    if not 0 <= message_id <= 0xFFFFFF:
        raise ValueError(f"message_id must be a MAVLink id in 0..16777215, got {message_id}")
    return CommandSpec.of(MAV_CMD_REQUEST_MESSAGE, float(message_id), param2,
                          description=f"request message {message_id}")  # fmt: skip


def set_message_interval(message_id: int, rate_hz: float | None) -> CommandSpec:
    """SET_MESSAGE_INTERVAL: stream `message_id` at rate_hz; 0 -> stop (-1 us); None -> default.

    p2 is the interval in microseconds: -1 disables, 0 restores the default rate.
    """
    if not 0 <= message_id <= 0xFFFFFF:
        raise ValueError(f"message_id must be a MAVLink id in 0..16777215, got {message_id}")
    if rate_hz is None:
        interval_us = 0.0
    else:
        rate = _finite("rate_hz", rate_hz)
        if rate < 0.0 or rate > 1e6:
            raise SetpointError(f"rate_hz must be in [0, 1e6] Hz, got {rate}")
        interval_us = -1.0 if rate == 0.0 else 1e6 / rate
    return CommandSpec.of(MAV_CMD_SET_MESSAGE_INTERVAL, float(message_id), interval_us,
                          description=f"set interval of message {message_id}")  # fmt: skip


def gcs_heartbeat() -> mavlink.MAVLink_heartbeat_message:
    """The GCS HEARTBEAT: type GCS, autopilot INVALID, base_mode 0, state ACTIVE."""
    return mavlink.MAVLink_heartbeat_message(
        MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE, 3
    )
