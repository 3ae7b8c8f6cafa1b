"""Walk the MAVLink frames of a datagram or a tlog by their headers, and decode the three
messages the fault campaign reads (LOCAL_POSITION_NED, HEARTBEAT, EXTENDED_SYS_STATE).

A header walk, not a parser: it trusts the length byte and checks no CRC, which is right for
traffic we know is well formed (the emulator's and the ground station's own frames, a tlog the
ground station wrote) and lets an observer keep up with a flight at a few microseconds a frame.
It must never be used to judge untrusted input: that is what the programs under test do.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

__all__ = ["MSG_COMMAND_LONG", "MSG_EXTENDED_SYS_STATE", "MSG_HEARTBEAT",
           "MSG_LOCAL_POSITION_NED", "MSG_SET_POSITION_TARGET_LOCAL_NED", "Frame",
           "HeartbeatFix", "PositionFix", "decode_heartbeat", "decode_landed_state",
           "decode_position", "iter_frames", "iter_tlog"]

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
_SIGNED = 0x01
_SIGNATURE_LEN = 13

MSG_HEARTBEAT = 0
MSG_LOCAL_POSITION_NED = 32
MSG_COMMAND_LONG = 76
MSG_SET_POSITION_TARGET_LOCAL_NED = 84
MSG_EXTENDED_SYS_STATE = 245

_POSITION = struct.Struct("<I6f")  # time_boot_ms, x, y, z, vx, vy, vz (NED)
_HEARTBEAT = struct.Struct("<IBBBBB")  # custom_mode, type, autopilot, base_mode, status, version
_TLOG_STAMP = struct.Struct(">Q")
MAV_MODE_FLAG_SAFETY_ARMED = 0x80


@dataclass(frozen=True, slots=True)
class Frame:
    """One frame's header fields and payload (MAVLink 2 trims trailing zero bytes)."""

    msgid: int
    sysid: int
    compid: int
    seq: int
    payload: bytes


@dataclass(frozen=True, slots=True)
class PositionFix:
    """A LOCAL_POSITION_NED: the vehicle's time stamp (ms) and NED position and velocity."""

    time_boot_ms: int
    x: float
    y: float
    z: float
    vx: float
    vy: float
    vz: float


@dataclass(frozen=True, slots=True)
class HeartbeatFix:
    """A HEARTBEAT's fields."""

    custom_mode: int
    type: int
    autopilot: int
    base_mode: int
    system_status: int

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)


def iter_frames(data: bytes) -> Iterator[Frame]:
    """The frames of `data` in order; stops at the first byte that starts no frame or at a
    frame cut short (the rest of the datagram is not ours to guess)."""
    i, n = 0, len(data)
    while i < n:
        magic = data[i]
        if magic == MAGIC_V2:
            if i + 10 > n:
                return
            length = data[i + 1]
            end = i + 10 + length + 2 + (_SIGNATURE_LEN if data[i + 2] & _SIGNED else 0)
            if end > n:
                return
            msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
            yield Frame(msgid, data[i + 5], data[i + 6], data[i + 4],
                        data[i + 10:i + 10 + length])  # fmt: skip
        elif magic == MAGIC_V1:
            if i + 6 > n:
                return
            length = data[i + 1]
            end = i + 6 + length + 2
            if end > n:
                return
            yield Frame(data[i + 5], data[i + 3], data[i + 4], data[i + 2],
                        data[i + 6:i + 6 + length])  # fmt: skip
        else:
            return
        i = end


def _padded(payload: bytes, size: int) -> bytes:
    return payload[:size].ljust(size, b"\0")


def decode_position(frame: Frame) -> PositionFix:
    return PositionFix(*_POSITION.unpack(_padded(frame.payload, _POSITION.size)))


def decode_heartbeat(frame: Frame) -> HeartbeatFix:
    custom_mode, kind, autopilot, base_mode, status, _ = _HEARTBEAT.unpack(
        _padded(frame.payload, _HEARTBEAT.size))
    return HeartbeatFix(custom_mode, kind, autopilot, base_mode, status)


def decode_landed_state(frame: Frame) -> int:
    """EXTENDED_SYS_STATE's landed_state (MAV_LANDED_STATE: 1 on ground, 2 in air, ...)."""
    return _padded(frame.payload, 2)[1]


def iter_tlog(path: Path) -> Iterator[tuple[float, Frame]]:
    """(Unix time s, frame) for every record of a tlog: an 8-byte big-endian microsecond
    stamp followed by one raw frame. Stops at a record cut short (a log still being written)."""
    data = path.read_bytes()
    i, n = 0, len(data)
    while i + 8 < n:
        (stamp_us,) = _TLOG_STAMP.unpack_from(data, i)
        frame_start = i + 8
        magic = data[frame_start]
        if magic == MAGIC_V2 and frame_start + 10 <= n:
            end = frame_start + 10 + data[frame_start + 1] + 2 + (
                _SIGNATURE_LEN if data[frame_start + 2] & _SIGNED else 0)
        elif magic == MAGIC_V1 and frame_start + 6 <= n:
            end = frame_start + 6 + data[frame_start + 1] + 2
        else:
            return
        if end > n:
            return
        for frame in iter_frames(data[frame_start:end]):
            yield stamp_us / 1e6, frame
        i = end
