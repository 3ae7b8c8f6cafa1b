"""COMMAND_LONG / COMMAND_INT / SET_MODE handling: decode, act on the autopilot, choose the ACK.

`execute` returns the MAV_RESULT for the COMMAND_ACK and any messages to send after it (the
requested message of MAV_CMD_REQUEST_MESSAGE, AUTOPILOT_VERSION for capabilities requests,
PROTOCOL_VERSION for MAV_CMD_REQUEST_PROTOCOL_VERSION). REQUEST_MESSAGE also serves
PROTOCOL_VERSION (300), AVAILABLE_MODES (435; param2 the mode index, 0 all: an index that does
not exist is DENIED) and CURRENT_MODE (436), see sitl.mavlink.connect.
Non-finite or out-of-range parameters are DENIED, unknown commands UNSUPPORTED.

Missions: MAV_CMD_DO_SET_MISSION_CURRENT (param1 the item, -1 unchanged) and
MAV_CMD_MISSION_START (param1 the first item, -1 or NaN the current one; then AUTO.MISSION),
DENIED for an item that does not exist.

Takeoff altitude: MAVSDK sends param 7 = NaN, meaning MIS_TAKEOFF_ALT (passed on as None).
A finite param 7 is AMSL (PX4/QGroundControl semantics) for COMMAND_LONG and for COMMAND_INT in
a global frame; COMMAND_INT in a *_RELATIVE_ALT frame gives it relative to home.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

from pymavlink.dialects.v20 import common

from sitl.autopilot.modes import mode_from_custom_mode
from sitl.autopilot.types import VehicleSnapshot
from sitl.mavlink import connect
from sitl.mavlink.telemetry import BUILDERS, IntervalScheduler, TelemetryContext

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3

ARM_FORCE_MAGIC = 21196.0
AUTO_MISSION_CUSTOM_MODE = (4 << 16) | (4 << 24)  # PX4 main mode AUTO, sub mode MISSION
RELATIVE_ALT_FRAMES = frozenset({
    common.MAV_FRAME_GLOBAL_RELATIVE_ALT, common.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
})


class VehicleCommands(Protocol):
    """The part of sitl.autopilot.vehicle.Autopilot that commands use."""

    def arm(self, now_s: float, force: bool = False) -> int: ...
    def disarm(self, now_s: float, force: bool = False) -> int: ...
    def takeoff(self, now_s: float, altitude_m: float | None) -> int: ...
    def land(self, now_s: float) -> int: ...
    def set_mode(self, now_s: float, custom_mode: int) -> int: ...
    def set_mission_current(self, seq: int) -> bool: ...


@dataclass(frozen=True)
class CommandRequest:
    """A command's fields; for COMMAND_INT, x/y are passed as received (degE7) and `frame` set."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None = None  # None for COMMAND_LONG


@dataclass
class CommandOutcome:
    result: int
    followups: list[object] = field(default_factory=list)


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def px4_custom_mode(main: float, sub: float) -> int | None:
    """PX4 custom_mode from DO_SET_MODE params 2 and 3, or None if they are not valid bytes."""
    if not _finite(main, sub) or main != int(main) or sub != int(sub):
        return None
    if not (0 <= main <= 255 and 0 <= sub <= 255):
        return None
    return (int(main) << 16) | (int(sub) << 24)


def execute(
    req: CommandRequest,
    vehicle: VehicleCommands,
    snapshot: VehicleSnapshot,
    now_s: float,
    scheduler: IntervalScheduler,
    ctx: TelemetryContext,
) -> CommandOutcome:
    """Act on one command and say how to answer it."""
    p1, p2, p3, _p4, _p5, _p6, p7 = req.params
    cmd = req.command
    if cmd == common.MAV_CMD_COMPONENT_ARM_DISARM:
        if p1 not in (0.0, 1.0):  # NaN fails too; p2 may be NaN ("unused"), as MAVSDK sends
            return CommandOutcome(MAV_RESULT_DENIED)
        force = p2 == ARM_FORCE_MAGIC
        r = vehicle.arm(now_s, force) if p1 == 1.0 else vehicle.disarm(now_s, force)
        return CommandOutcome(int(r))
    if cmd == common.MAV_CMD_NAV_TAKEOFF:
        if math.isnan(p7):
            return CommandOutcome(int(vehicle.takeoff(now_s, None)))
        if not math.isfinite(p7):
            return CommandOutcome(MAV_RESULT_DENIED)
        if req.frame in RELATIVE_ALT_FRAMES:
            rel = p7
        else:
            rel = p7 - (ctx.origin_alt_m + snapshot.home_position[2])
        if not 0.0 < rel <= 1000.0:
            return CommandOutcome(MAV_RESULT_DENIED)
        return CommandOutcome(int(vehicle.takeoff(now_s, rel)))
    if cmd == common.MAV_CMD_NAV_LAND:
        return CommandOutcome(int(vehicle.land(now_s)))
    if cmd == common.MAV_CMD_DO_SET_MODE:
        if not _finite(p1) or not int(p1) & common.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return CommandOutcome(MAV_RESULT_DENIED)
        mode = px4_custom_mode(p2, p3)
        if mode is None:
            return CommandOutcome(MAV_RESULT_DENIED)
        return CommandOutcome(int(vehicle.set_mode(now_s, mode)))
    if cmd == common.MAV_CMD_DO_SET_MISSION_CURRENT:
        if not _finite(p1) or p1 != int(p1) or p1 < -1:
            return CommandOutcome(MAV_RESULT_DENIED)
        ok = p1 == -1 or vehicle.set_mission_current(int(p1))
        return CommandOutcome(MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED)
    if cmd == common.MAV_CMD_MISSION_START:
        if _finite(p1) and p1 >= 0 and (p1 != int(p1) or not vehicle.set_mission_current(int(p1))):
            return CommandOutcome(MAV_RESULT_DENIED)
        return CommandOutcome(int(vehicle.set_mode(now_s, AUTO_MISSION_CUSTOM_MODE)))
    if cmd == common.MAV_CMD_REQUEST_PROTOCOL_VERSION:
        return CommandOutcome(MAV_RESULT_ACCEPTED, [connect.protocol_version()])
    if cmd == common.MAV_CMD_REQUEST_MESSAGE and _finite(p1) and int(p1) in _CONNECT_MESSAGES:
        return _connect_message(int(p1), p2, snapshot, ctx)
    if cmd == common.MAV_CMD_REQUEST_MESSAGE:
        if not _finite(p1) or int(p1) not in BUILDERS:
            return CommandOutcome(MAV_RESULT_UNSUPPORTED if _finite(p1) else MAV_RESULT_DENIED)
        return CommandOutcome(MAV_RESULT_ACCEPTED, [BUILDERS[int(p1)](snapshot, ctx)])
    if cmd == common.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        msg_id = common.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        return CommandOutcome(MAV_RESULT_ACCEPTED, [BUILDERS[msg_id](snapshot, ctx)])
    if cmd == common.MAV_CMD_SET_MESSAGE_INTERVAL:
        if not _finite(p1, p2):
            return CommandOutcome(MAV_RESULT_DENIED)
        ok = scheduler.set_interval_us(int(p1), p2, now_s)
        return CommandOutcome(MAV_RESULT_ACCEPTED if ok else MAV_RESULT_UNSUPPORTED)
    return CommandOutcome(MAV_RESULT_UNSUPPORTED)


_CONNECT_MESSAGES = frozenset({connect.MSG_ID_PROTOCOL_VERSION, connect.MSG_ID_AVAILABLE_MODES,
                               connect.MSG_ID_CURRENT_MODE})


def _connect_message(msg_id: int, p2: float, snapshot: VehicleSnapshot,
                     ctx: TelemetryContext) -> CommandOutcome:
    if msg_id == connect.MSG_ID_PROTOCOL_VERSION:
        return CommandOutcome(MAV_RESULT_ACCEPTED, [connect.protocol_version()])
    if msg_id == connect.MSG_ID_AVAILABLE_MODES:
        index = int(p2) if _finite(p2) and p2 == int(p2) else -1
        replies = connect.available_modes(ctx.modes, index)
        return CommandOutcome(MAV_RESULT_ACCEPTED if replies else MAV_RESULT_DENIED, replies)
    mode = mode_from_custom_mode(snapshot.custom_mode)
    if mode is None:  # cannot happen: the autopilot is always in one of its modes
        return CommandOutcome(MAV_RESULT_DENIED)
    return CommandOutcome(MAV_RESULT_ACCEPTED, [connect.current_mode(mode)])


def command_ack(command: int, result: int, target_system: int, target_component: int) -> object:
    return common.MAVLink_command_ack_message(command, result, 0, 0, target_system,
                                             target_component)
