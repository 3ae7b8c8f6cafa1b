"""A lean MAVLink 2 receive path for the common case, with pymavlink's parser behind it.

Why: pymavlink's `parse_buffer` costs ~6 us per message (parse_char, its bytearray buffer and
slices, a CRC object, a generic field re-ordering loop), most of the GCS's receive time. Nearly
all traffic is the plain case: whole, unsigned MAVLink 2 frames of known messages, several per
UDP datagram. `LeanParser` decodes those itself (one struct unpack for the header and one for
the payload, a CRC call, a builder per message type from `lean_builders`) and leaves everything
else to the pymavlink parser it wraps, so every other input behaves exactly as before.

Contract: `LeanParser(parser).parse_buffer(data)` returns what `parser.parse_buffer(data)` would
(None or a list of messages; the same classes with the same attributes, header, msgbuf, payload
and crc) and leaves the parser in the state it would be in (counters, flags, pending bytes).
When the parser holds no partial frame, the datagram's leading run of plain frames is decoded
here:

    magic 0xFD, incompat_flags 0 (so unsigned), the whole frame present, a message id of the
    dialect, the CRC (x25 with the message's crc_extra) correct, the payload unpackable.

From the first byte that is not such a frame (MAVLink 1, a signed frame, an unknown id, a bad
CRC, junk, a frame cut by the end of the datagram) the rest goes to pymavlink, which is then in
exactly the state it would be in had it parsed the leading frames itself: an empty buffer. A
parser holding a partial frame, a signing key or a callback gets the whole datagram (so on TCP,
where frames straddle reads, the lean path resumes when a read ends on a frame boundary).

pymavlink stays the source of every definition: payload layout (`unpacker`), wire order
(`orders`), array lengths (`lengths`), `crc_extra` and the message classes come from its
generated dialect; a message type's layout is prepared once, on first sight of its id.
"""

from __future__ import annotations

import struct
from typing import Any

from fastcrc import crc16
from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.mavlink.lean_builders import Builder, builder_of

__all__ = ["LeanParser", "MessageLayout", "layout_of"]

_MAGIC_V2 = mavlink.PROTOCOL_MARKER_V2
_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, id lo/hi
_HEADER_LEN = mavlink.HEADER_LEN_V2
_CRC_LEN = 2
_MIN_FRAME = _HEADER_LEN + _CRC_LEN
_crc_of = crc16.mcrf4xx  # CRC-16/MCRF4XX is MAVLink's x25 (what pymavlink's x25crc computes)
_unpack_header = _HEADER.unpack_from
_unpack_crc = struct.Struct("<H").unpack_from


class MessageLayout:
    """How to check and decode one message type, prepared from its pymavlink class."""

    __slots__ = ("build", "cls", "crc_extra")

    def __init__(self, cls: Any) -> None:
        self.cls = cls
        self.crc_extra = bytes((cls.crc_extra,))  # appended to the CRC'd bytes
        self.build: Builder = builder_of(cls)


_layouts: dict[int, MessageLayout | None] = {}


def layout_of(msg_id: int) -> MessageLayout | None:
    """The layout of a message id of the dialect (prepared on first use); None if unknown."""
    try:
        return _layouts[msg_id]
    except KeyError:
        pass
    cls = mavlink.mavlink_map.get(msg_id)
    try:
        layout = None if cls is None else MessageLayout(cls)
    # A class we cannot prepare (none in the common dialect) is left to pymavlink's parser,
    # which decodes it as it always did: nothing is lost.
    except Exception:  # noqa: BLE001
        layout = None
    _layouts[msg_id] = layout
    return layout


class LeanParser:
    """A drop-in for a pymavlink parser's `parse_buffer` that decodes plain frames itself.

    Args:
        parser: the pymavlink `MAVLink` codec that owns the stream (buffer, counters, robust
            parsing); it parses whatever the lean path does not.
    """

    __slots__ = ("parser",)

    def __init__(self, parser: Any) -> None:
        self.parser = parser

    def parse_buffer(self, data: bytes) -> list[Any] | None:
        """The messages in `data`, exactly as `parser.parse_buffer(data)` returns them."""
        parser = self.parser
        # len(buf) - buf_index is what parser.buf_len() returns, without its call per datagram.
        if len(parser.buf) != parser.buf_index or parser.signing.secret_key is not None or \
                parser.callback is not None:  # fmt: skip
            return parser.parse_buffer(data)  # pymavlink's own case: leave it all to it
        buf = bytearray(data)  # pymavlink's frames and payloads are bytearray slices
        msgs: list[Any] = []
        end = _decode_plain_frames(buf, msgs)
        if end:
            # Leave the pymavlink parser's counters and state as if it had parsed the frames
            # (spelled out here, not a call: this runs for every datagram).
            parser.total_bytes_received += end
            parser.total_packets_received += len(msgs)
            parser.expected_length = _MIN_FRAME  # what it resets to after a MAVLink 2 frame
            parser.have_prefix_error = False
        if end == len(buf):
            return msgs or None
        rest = parser.parse_buffer(buf[end:])
        if rest:
            msgs += rest
        return msgs or None


def _decode_plain_frames(buf: bytearray, out: list[Any]) -> int:
    """Append the messages of the leading plain frames of `buf` to `out`; return the offset of
    the first byte not consumed (len(buf) when every byte was a plain frame).

    One loop, the message built by one call: it runs for every message the GCS receives."""
    pos, n = 0, len(buf)
    while n - pos >= _MIN_FRAME and buf[pos] == _MAGIC_V2 and buf[pos + 2] == 0:
        mlen = buf[pos + 1]
        end = pos + _MIN_FRAME + mlen
        if end > n:
            break  # cut by the end of the datagram: pymavlink keeps it for the next one
        frame = buf[pos:end]
        _, _, _, compat, seq, sysid, compid, id_low, id_high = _unpack_header(frame)
        msg_id = id_low | (id_high << 16)
        layout = _layouts.get(msg_id) or layout_of(msg_id)
        if layout is None:
            break  # not of the dialect: pymavlink makes it a MAVLink_unknown
        crc_end = _HEADER_LEN + mlen
        # The CRC continued over crc_extra: the same value as over the bytes joined, one copy less.
        crc = _crc_of(layout.crc_extra, _crc_of(frame[1:crc_end]))
        if crc != _unpack_crc(frame, crc_end)[0]:
            break  # pymavlink reports it (or accepts it, under MAV_IGNORE_CRC)
        try:
            msg = layout.build(frame, mlen, crc, compat, seq, sysid, compid)
        except Exception:  # noqa: BLE001 - pymavlink's decode decides what this frame is
            break
        out.append(msg)
        pos = end
    return pos
