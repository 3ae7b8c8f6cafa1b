"""The PARAM_* protocol over a vehicle's ParamTable.

PX4 conventions: values travel as a float field; REAL32 parameters as their value, INT32 ones
"bytewise" (the int32's four bytes reinterpreted as a float; AUTOPILOT_VERSION advertises
MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE). Indexes are the table's fixed order and
param_count is the table size in every PARAM_VALUE. A refused PARAM_SET (unknown name is
ignored, as PX4 does; a bad value or read-only parameter) is answered with the unchanged
current value, so the sender sees that its set did not take, plus a STATUSTEXT with the reason.
"""

from __future__ import annotations

import struct
from typing import Any

from pymavlink.dialects.v20 import common

from sitl.autopilot.params import ParamEntry, ParamError, ParamTable, ParamType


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


class ParamProtocol:
    """Answers PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET against one table."""

    def __init__(self, table: ParamTable) -> None:
        self.table = table

    def request_list(self) -> list[object]:
        """Every parameter, in index order."""
        return [param_value_message(e) for e in self.table]

    def request_read(self, param_id: Any, param_index: int) -> list[object]:
        """The addressed parameter (by index if >= 0, else by name); [] if it does not exist."""
        try:
            if param_index >= 0:
                return [param_value_message(self.table.entry_at(int(param_index)))]
            name = param_id_text(param_id)
            return [param_value_message(self.table.entry(name))] if name else []
        except ParamError:
            return []

    def set(self, param_id: Any, wire_value: float, param_type: int) -> tuple[list[object], str]:
        """Apply a PARAM_SET. Returns (replies, error text or '')."""
        name = param_id_text(param_id)
        if not name or name not in self.table:
            return [], f"PARAM_SET of unknown parameter {name!r} ignored"
        # Decoded by the type the sender declares: MAVSDK sends INT32 bytewise, other tools
        # send REAL32 3.0 for an integer parameter; range/integrality checks follow in set().
        value = decode_value(wire_value, param_type)
        try:
            entry = self.table.set(name, value)
        except ParamError as err:
            return [param_value_message(self.table.entry(name))], str(err)
        return [param_value_message(entry)], ""
