"""A MAVLink FTP (FILE_TRANSFER_PROTOCOL) server with an empty, read-only file system: every
request is answered at once, so a client falls back to the other protocols without waiting for
its timeouts (MAVProxy's ``param fetch`` tries ``@PARAM/param.pck`` over FTP first).

ResetSessions is ACKed (there is nothing to reset); a path operation that reads (list, open,
CRC) is NAKed FileNotFound, one that writes (create, remove, rename, truncate, open for writing)
FileProtected; an operation on a session (read, burst read, write, terminate) InvalidSession,
since no file can be opened; an unknown opcode UnknownCommand. The emulator does not advertise
MAV_PROTOCOL_CAPABILITY_FTP: it serves no files.

Payload (MAVLink FTP): seq uint16, session, opcode, size, req_opcode, burst_complete, padding,
offset uint32, then data. A reply carries seq + 1, the session, ACK (128) or NAK (129), the
request's opcode, and for a NAK size 1 and the error code in data[0].
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common

PAYLOAD_LEN = 251
_HEADER = struct.Struct("<HBBBBBxI")  # seq, session, opcode, size, req_opcode, burst, offset

OP_NONE = 0
OP_TERMINATE_SESSION = 1
OP_RESET_SESSIONS = 2
OP_LIST_DIRECTORY = 3
OP_OPEN_FILE_RO = 4
OP_READ_FILE = 5
OP_CREATE_FILE = 6
OP_WRITE_FILE = 7
OP_REMOVE_FILE = 8
OP_CREATE_DIRECTORY = 9
OP_REMOVE_DIRECTORY = 10
OP_OPEN_FILE_WO = 11
OP_TRUNCATE_FILE = 12
OP_RENAME = 13
OP_CALC_FILE_CRC32 = 14
OP_BURST_READ_FILE = 15
OP_ACK = 128
OP_NAK = 129

ERR_INVALID_SESSION = 4
ERR_UNKNOWN_COMMAND = 7
ERR_FILE_PROTECTED = 9
ERR_FILE_NOT_FOUND = 10

_NAK_FOR = {
    OP_LIST_DIRECTORY: ERR_FILE_NOT_FOUND, OP_OPEN_FILE_RO: ERR_FILE_NOT_FOUND,
    OP_CALC_FILE_CRC32: ERR_FILE_NOT_FOUND,
    OP_CREATE_FILE: ERR_FILE_PROTECTED, OP_REMOVE_FILE: ERR_FILE_PROTECTED,
    OP_CREATE_DIRECTORY: ERR_FILE_PROTECTED, OP_REMOVE_DIRECTORY: ERR_FILE_PROTECTED,
    OP_OPEN_FILE_WO: ERR_FILE_PROTECTED, OP_TRUNCATE_FILE: ERR_FILE_PROTECTED,
    OP_RENAME: ERR_FILE_PROTECTED,
    OP_READ_FILE: ERR_INVALID_SESSION, OP_BURST_READ_FILE: ERR_INVALID_SESSION,
    OP_WRITE_FILE: ERR_INVALID_SESSION, OP_TERMINATE_SESSION: ERR_INVALID_SESSION,
}


def reply_payload(request: bytes) -> bytes | None:
    """The reply's payload to a request payload, or None if it is too short to be one."""
    if len(request) < _HEADER.size:
        return None
    seq, session, opcode, _size, _req, _burst, _offset = _HEADER.unpack_from(request)
    if opcode in (OP_ACK, OP_NAK):
        return None  # a reply (ours reflected, or another server's): never answer it
    if opcode == OP_RESET_SESSIONS:
        header = _HEADER.pack((seq + 1) & 0xFFFF, session, OP_ACK, 0, opcode, 0, 0)
        return header.ljust(PAYLOAD_LEN, b"\0")
    error = _NAK_FOR.get(opcode, ERR_UNKNOWN_COMMAND)
    header = _HEADER.pack((seq + 1) & 0xFFFF, session, OP_NAK, 1, opcode, 0, 0)
    return (header + bytes([error])).ljust(PAYLOAD_LEN, b"\0")


class FtpServer:
    """Answers FILE_TRANSFER_PROTOCOL requests to this system (target_network 0)."""

    def __init__(self, *, sysid: int, compid: int, send: Callable[[Any], None]) -> None:
        self._sysid = sysid
        self._compid = compid
        self._send = send
        self.requests = 0

    def handlers(self) -> dict[int, Callable[[Any], None]]:
        return {common.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: self._on_request}

    def _on_request(self, msg: Any) -> None:
        if msg.target_system != self._sysid or msg.target_component not in (0, self._compid):
            return
        payload = reply_payload(bytes(msg.payload))
        if payload is None:
            return
        self.requests += 1
        self._send(common.MAVLink_file_transfer_protocol_message(
            0, msg.get_srcSystem(), msg.get_srcComponent(), list(payload)))
