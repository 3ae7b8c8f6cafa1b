"""What ground stations ask for at first connect beyond telemetry: PROTOCOL_VERSION (MAVLink 2),
AVAILABLE_MODES / CURRENT_MODE / AVAILABLE_MODES_MONITOR for the modes this vehicle really
flies, as PX4 answers them.

pymavlink's common dialect (2.4.50) has none of these messages. AVAILABLE_MODES and its two
companions come from pymavlink's development dialect (the same wire format as MAVLink's
common.xml now has); PROTOCOL_VERSION (id 300, CRC extra 217, from MAVLink's minimal.xml) is
in no dialect pymavlink ships, so it is defined here. Either packs with the vehicle's common
codec: a message object carries its own id, format and CRC extra.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from typing import Any, ClassVar

from pymavlink.dialects.v20 import common, development

from sitl.autopilot.modes import FlightMode

MSG_ID_PROTOCOL_VERSION = 300
MSG_ID_AVAILABLE_MODES = development.MAVLINK_MSG_ID_AVAILABLE_MODES
MSG_ID_CURRENT_MODE = development.MAVLINK_MSG_ID_CURRENT_MODE
MSG_ID_AVAILABLE_MODES_MONITOR = development.MAVLINK_MSG_ID_AVAILABLE_MODES_MONITOR
MAVLINK_VERSION = 200  # MAVLink 2.0, as PX4 reports it (version, min 100, max 200)
MODE_REPORT_INTERVAL_S = 1.0


class ProtocolVersionMessage(common.MAVLink_message):
    """PROTOCOL_VERSION: the MAVLink versions this vehicle speaks (ids and CRC extra of
    MAVLink's minimal.xml; fields in wire order, which is their declaration order)."""

    id = MSG_ID_PROTOCOL_VERSION
    msgname = "PROTOCOL_VERSION"
    fieldnames: ClassVar[list[str]] = ["version", "min_version", "max_version",
                                       "spec_version_hash", "library_version_hash"]
    ordered_fieldnames: ClassVar[list[str]] = fieldnames
    fieldtypes: ClassVar[list[str]] = ["uint16_t", "uint16_t", "uint16_t", "uint8_t", "uint8_t"]
    array_lengths: ClassVar[list[int]] = [0, 0, 0, 8, 8]
    crc_extra = 217
    unpacker = struct.Struct("<HHH8s8s")
    instance_field = None
    instance_offset = -1

    def __init__(self, version: int, min_version: int, max_version: int,
                 spec_version_hash: bytes, library_version_hash: bytes) -> None:
        common.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = self.instance_field
        self._instance_offset = self.instance_offset
        self.version = version
        self.min_version = min_version
        self.max_version = max_version
        self.spec_version_hash = spec_version_hash
        self.library_version_hash = library_version_hash

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(self.version, self.min_version, self.max_version,
                                     self.spec_version_hash, self.library_version_hash)
        return bytes(self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1))


def protocol_version() -> ProtocolVersionMessage:
    # The hashes identify the XML and library git revisions; an emulator has none (zeros).
    return ProtocolVersionMessage(MAVLINK_VERSION, 100, MAVLINK_VERSION, bytes(8), bytes(8))


_STANDARD_MODE = {
    FlightMode.POSCTL: development.MAV_STANDARD_MODE_POSITION_HOLD,
    FlightMode.AUTO_TAKEOFF: development.MAV_STANDARD_MODE_TAKEOFF,
    FlightMode.AUTO_LAND: development.MAV_STANDARD_MODE_LAND,
    FlightMode.AUTO_MISSION: development.MAV_STANDARD_MODE_MISSION,
    FlightMode.AUTO_RTL: development.MAV_STANDARD_MODE_SAFE_RECOVERY,
}
#: The names PX4 gives its modes in AVAILABLE_MODES (what QGroundControl shows).
_MODE_NAME = {
    FlightMode.MANUAL: "Manual", FlightMode.POSCTL: "Position",
    FlightMode.AUTO_TAKEOFF: "Takeoff", FlightMode.AUTO_LOITER: "Hold",
    FlightMode.AUTO_LAND: "Land", FlightMode.AUTO_MISSION: "Mission",
    FlightMode.AUTO_RTL: "Return", FlightMode.OFFBOARD: "Offboard",
}
_ADVANCED = frozenset({FlightMode.OFFBOARD})


def ordered_modes(modes: Iterable[FlightMode]) -> tuple[FlightMode, ...]:
    """A kind's modes in FlightMode's declaration order (AVAILABLE_MODES indexes 1..n)."""
    wanted = frozenset(modes)
    return tuple(m for m in FlightMode if m in wanted)


def available_modes(modes: tuple[FlightMode, ...], index: int) -> list[Any]:
    """AVAILABLE_MODES for mode ``index`` (1-based), or for every mode when ``index`` is 0;
    [] for an index that does not exist."""
    n = len(modes)
    picks = range(1, n + 1) if index == 0 else ([index] if 1 <= index <= n else [])
    return [development.MAVLink_available_modes_message(
        n, i, _STANDARD_MODE.get(modes[i - 1], development.MAV_STANDARD_MODE_NON_STANDARD),
        modes[i - 1].custom_mode,
        development.MAV_MODE_PROPERTY_ADVANCED if modes[i - 1] in _ADVANCED else 0,
        _MODE_NAME[modes[i - 1]].encode("ascii")) for i in picks]


def current_mode(mode: FlightMode) -> Any:
    return development.MAVLink_current_mode_message(
        _STANDARD_MODE.get(mode, development.MAV_STANDARD_MODE_NON_STANDARD), mode.custom_mode,
        mode.custom_mode)


def modes_monitor() -> Any:
    """AVAILABLE_MODES_MONITOR: its seq changes when the set of modes does (never here)."""
    return development.MAVLink_available_modes_monitor_message(0)


class ModeReporter:
    """CURRENT_MODE on every mode change and, with AVAILABLE_MODES_MONITOR, at 1 Hz (sim)."""

    def __init__(self) -> None:
        self._reported: FlightMode | None = None
        self._next_s = 0.0

    def due(self, now_s: float, mode: FlightMode) -> list[Any]:
        if mode is self._reported and now_s < self._next_s:
            return []
        self._reported = mode
        if now_s < self._next_s:
            return [current_mode(mode)]
        self._next_s = now_s + MODE_REPORT_INTERVAL_S
        return [current_mode(mode), modes_monitor()]
