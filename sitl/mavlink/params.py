"""The PARAM_* protocol over a vehicle's ParamTable.

PX4 conventions: values travel as a float field; REAL32 parameters as their value, INT32 ones
"bytewise" (the int32's four bytes reinterpreted as a float; AUTOPILOT_VERSION advertises
MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE). Indexes are the table's fixed order and
param_count is the table size in every PARAM_VALUE.

As PX4 (src/modules/mavlink/mavlink_parameters.cpp, v1.14/1.15):

- PARAM_REQUEST_LIST sends ``_HASH_CHECK`` first (type UINT32, index -1 (65535 on the wire),
  the CRC-32 of every name and value, see :func:`param_hash`), then every parameter: a ground
  station with the same hash cached (QGroundControl) may stop there. PARAM_REQUEST_READ of
  ``_HASH_CHECK`` by name sends it again; PARAM_SET of ``_HASH_CHECK`` is the "stop sending"
  signal and changes nothing;
- PARAM_REQUEST_READ of an index out of range: STATUSTEXT (info) "[pm] unknown param ID: N";
  of an unknown name: no answer (PX4 is silent);
- PARAM_SET of an unknown name: STATUSTEXT (info) "[pm] unknown param: NAME", no PARAM_VALUE.
A PARAM_SET the emulator refuses (a bad value, a read-only parameter; PX4 would store any
value) is answered with the unchanged current value, so the sender sees that its set did not
take, plus a STATUSTEXT (warning) with the reason.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common

from sitl.autopilot.params import ParamEntry, ParamError, ParamTable, ParamType
from sitl.autopilot.types import Severity

HASH_PARAM = "_HASH_CHECK"
MAV_PARAM_TYPE_UINT32 = 5
HASH_PARAM_INDEX = 65535  # PX4's -1 in the uint16 field


def encode_value(value: float, param_type: ParamType) -> float:
    """Wire float of a stored value (bytewise for INT32)."""
    if param_type is ParamType.INT32:
        return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
    return float(value)


def decode_value(wire: float, param_type: int) -> float:
    """Stored value from a wire float of the given MAV_PARAM_TYPE (bytewise for INT32)."""
    if param_type == ParamType.INT32:
        return float(struct.unpack("<i", struct.pack("<f", wire))[0])
    return float(wire)


def param_id_text(raw: Any) -> str:
    """param_id field (bytes or str, NUL-padded) -> name, or '' if not printable ASCII."""
    text = raw.decode("ascii", errors="replace") if isinstance(raw, bytes | bytearray) else str(raw)
    text = text.split("\x00", 1)[0]
    return text if text.isascii() and text.isprintable() else ""


def param_value_message(entry: ParamEntry) -> object:
    return common.MAVLink_param_value_message(
        entry.name.encode("ascii"), encode_value(entry.value, entry.type), int(entry.type),
        entry.count, entry.index,
    )


def _crc32_part(data: bytes, crc: int) -> int:
    """PX4's crc32part (and QGroundControl's QGC::crc32): the CRC-32 table walk without the
    initial and final inversion that zlib applies."""
    return zlib.crc32(data, crc ^ 0xFFFFFFFF) ^ 0xFFFFFFFF


def param_hash(table: ParamTable) -> int:
    """PX4's param_hash_check: CRC-32 over each parameter's name then its 4 value bytes, in
    name order (PX4's index order; QGroundControl hashes its cache in the same order)."""
    crc = 0
    for entry in sorted(table, key=lambda e: e.name):
        crc = _crc32_part(entry.name.encode("ascii"), crc)
        fmt = "<i" if entry.type is ParamType.INT32 else "<f"
        value = int(entry.value) if entry.type is ParamType.INT32 else entry.value
        crc = _crc32_part(struct.pack(fmt, value), crc)
    return crc


def hash_check_message(table: ParamTable) -> object:
    wire = struct.unpack("<f", struct.pack("<I", param_hash(table)))[0]
    return common.MAVLink_param_value_message(HASH_PARAM.encode("ascii"), wire,
                                              MAV_PARAM_TYPE_UINT32, table.count,
                                              HASH_PARAM_INDEX)


@dataclass
class ParamReply:
    """What to send for one request: PARAM_VALUEs and an optional (severity, STATUSTEXT)."""

    messages: list[object] = field(default_factory=list)
    note: tuple[int, str] | None = None


class ParamProtocol:
    """Answers PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET against one table."""

    def __init__(self, table: ParamTable) -> None:
        self.table = table

    def request_list(self) -> list[object]:
        """_HASH_CHECK, then every parameter in index order."""
        return [hash_check_message(self.table), *(param_value_message(e) for e in self.table)]

    def request_read(self, param_id: Any, param_index: int) -> ParamReply:
        """The addressed parameter (by index if >= 0, else by name)."""
        if param_index >= 0:
            try:
                return ParamReply([param_value_message(self.table.entry_at(int(param_index)))])
            except ParamError:
                return ParamReply(note=(int(Severity.INFO),
                                        f"[pm] unknown param ID: {int(param_index)}"))
        name = param_id_text(param_id)
        if name == HASH_PARAM:
            return ParamReply([hash_check_message(self.table)])
        if name in self.table:
            return ParamReply([param_value_message(self.table.entry(name))])
        return ParamReply()  # PX4 does not answer a read of a name it does not know

    def set(self, param_id: Any, wire_value: float, param_type: int) -> ParamReply:
        """Apply a PARAM_SET."""
        name = param_id_text(param_id)
        if name == HASH_PARAM:
            return ParamReply()  # "stop sending the list": it was sent at once
        if not name or name not in self.table:
            return ParamReply(note=(int(Severity.INFO), f"[pm] unknown param: {name}"))
        # Decoded by the type the sender declares: MAVSDK sends INT32 bytewise, other tools
        # send REAL32 3.0 for an integer parameter; range/integrality checks follow in set().
        value = decode_value(wire_value, param_type)
        try:
            entry = self.table.set(name, value)
        except ParamError as err:
            return ParamReply([param_value_message(self.table.entry(name))],
                              (int(Severity.WARNING), str(err)))
        return ParamReply([param_value_message(entry)])
