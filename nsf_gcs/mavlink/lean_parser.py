"""A lean MAVLink 2 receive path for the common case, with pymavlink's parser behind it.

Why: pymavlink's `parse_buffer` costs ~6 us per message (parse_char, its bytearray buffer and
slices, a CRC object, a generic field re-ordering loop), most of the GCS's receive time. Nearly
all traffic is the plain case: whole, unsigned MAVLink 2 frames of known messages, several per
UDP datagram. `LeanParser` decodes those itself (one struct unpack for the header and one for
the payload, a CRC call, the message class's own constructor) and leaves everything else to the
pymavlink parser it wraps, so every other input behaves exactly as before.

Contract: `LeanParser(parser).parse_buffer(data)` returns what `parser.parse_buffer(data)` would
(None or a list of messages; the same classes with the same attributes, header, msgbuf, payload
and crc) and leaves the parser in the state it would be in. When the parser holds no partial
frame, the datagram's leading run of plain frames is decoded here:

    magic 0xFD, incompat_flags 0 (so unsigned), the whole frame present, a message id of the
    dialect, the CRC (x25 with the message's crc_extra) correct, the payload unpackable.

From the first byte that is not such a frame (MAVLink 1, a signed frame, an unknown id, a bad
CRC, junk, a frame cut by the end of the datagram) the rest goes to pymavlink, which is then in
exactly the state it would be in had it parsed the leading frames itself: an empty buffer. A
parser holding a partial frame, a signing key or a callback gets the whole datagram.

pymavlink stays the source of every definition: payload layout (`unpacker`), wire order
(`orders`), array lengths (`lengths`), `crc_extra` and the message classes come from its
generated dialect; the per-message decode plan is built once, on first sight of the id.
"""

from __future__ import annotations

import operator
import struct
from collections.abc import Callable, Sequence
from typing import Any

from fastcrc import crc16
from pymavlink.dialects.v20 import common as mavlink

__all__ = ["LeanParser", "MessageLayout", "layout_of"]

_MAGIC_V2 = mavlink.PROTOCOL_MARKER_V2
_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, id lo/hi
_HEADER_LEN = mavlink.HEADER_LEN_V2
_CRC_LEN = 2
_MIN_FRAME = _HEADER_LEN + _CRC_LEN
_crc_of = crc16.mcrf4xx  # CRC-16/MCRF4XX is MAVLink's x25 (what pymavlink's x25crc computes)
_unpack_header = _HEADER.unpack_from
_unpack_crc = struct.Struct("<H").unpack_from

Builder = Callable[[bytearray, int], Any]  # (whole frame, payload length) -> message object


class MessageLayout:
    """How to decode one message type, precomputed from its pymavlink class."""

    __slots__ = ("build", "cls", "crc_extra")

    def __init__(self, cls: Any) -> None:
        self.cls = cls
        self.crc_extra = bytes((cls.crc_extra,))  # appended to the CRC'd bytes
        self.build: Builder = _builder_of(cls)


def _builder_of(cls: Any) -> Builder:
    """The function that makes the message object of a frame's payload, exactly as pymavlink's
    decode does: a truncated payload padded with zeros (extra bytes ignored), the values
    re-ordered from wire to constructor order, arrays as lists, char arrays as bytes without
    their trailing NULs, then the class's own constructor (header fields not filled in)."""
    size: int = cls.unpacker.size
    unpack_from = cls.unpacker.unpack_from
    zeros = bytes(size)
    arguments = _arguments_of(cls)

    def build(frame: bytearray, mlen: int) -> Any:
        if mlen >= size:
            values = unpack_from(frame, _HEADER_LEN)
        else:
            values = unpack_from(frame[_HEADER_LEN : _HEADER_LEN + mlen] + zeros[mlen:])
        return cls(*values) if arguments is None else cls(*arguments(values))

    return build


def _arguments_of(cls: Any) -> Callable[[tuple[Any, ...]], Sequence[Any]] | None:
    """Wire-order values -> constructor arguments as pymavlink's decode builds them; None when
    they are the same (no arrays or strings, wire order = constructor order: most messages)."""
    orders, lengths = list(cls.orders), list(cls.lengths)
    probe = cls.unpacker.unpack(bytes(cls.unpacker.size))
    has_strings = any(isinstance(v, bytes) for v in probe)
    if sum(lengths) == len(lengths) and not has_strings:
        if orders == list(range(len(orders))):
            return None
        pick = operator.itemgetter(*orders)
        return pick if len(orders) > 1 else lambda t: (pick(t),)
    # (start, length, is_string) per constructor field; pymavlink's own index arithmetic.
    if sum(lengths) == len(lengths):
        plan = [(order, 1, isinstance(probe[order], bytes)) for order in orders]
    else:
        plan = []
        for order in orders:
            start = sum(lengths[:order])
            is_string = isinstance(probe[start], bytes)
            plan.append((start, 1 if is_string else lengths[order], is_string))

    def arguments(t: tuple[Any, ...]) -> list[Any]:
        out: list[Any] = []
        for start, length, is_string in plan:
            if is_string:
                out.append(t[start].rstrip(b"\x00"))
            elif length == 1:
                out.append(t[start])
            else:
                out.append(list(t[start : start + length]))
        return out

    return arguments


_layouts: dict[int, MessageLayout | None] = {}


def layout_of(msg_id: int) -> MessageLayout | None:
    """The decode plan of a message id of the dialect (built on first use); None if unknown."""
    try:
        return _layouts[msg_id]
    except KeyError:
        cls = mavlink.mavlink_map.get(msg_id)
        layout = _layouts[msg_id] = None if cls is None else MessageLayout(cls)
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
        if parser.buf_len() or parser.signing.secret_key is not None or \
                parser.callback is not None:  # fmt: skip
            return parser.parse_buffer(data)  # pymavlink's own case: leave it all to it
        buf = bytearray(data)  # pymavlink's frames and payloads are bytearray slices
        msgs: list[Any] = []
        end = _decode_plain_frames(buf, msgs)
        if end:
            _account(parser, end, len(msgs))
        if end == len(buf):
            return msgs or None
        rest = parser.parse_buffer(buf[end:])
        if rest:
            msgs += rest
        return msgs or None


def _account(parser: Any, nbytes: int, nframes: int) -> None:
    """Leave the pymavlink parser's counters and state as if it had parsed the frames."""
    parser.total_bytes_received += nbytes
    parser.total_packets_received += nframes
    parser.expected_length = _MIN_FRAME  # what it resets to after a MAVLink 2 frame
    parser.have_prefix_error = False


def _decode_plain_frames(buf: bytearray, out: list[Any]) -> int:
    """Append the messages of the leading plain frames of `buf` to `out`; return the offset of
    the first byte not consumed (len(buf) when every byte was a plain frame).

    One loop without helper calls on purpose: it runs for every message the GCS receives."""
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
        crc = _crc_of(frame[1:crc_end] + layout.crc_extra)
        if crc != _unpack_crc(frame, crc_end)[0]:
            break  # pymavlink reports it (or accepts it, under MAV_IGNORE_CRC)
        try:
            msg = layout.build(frame, mlen)
        except Exception:  # pymavlink's decode decides what this frame is
            break
        # What pymavlink's decode sets after the constructor; the constructor already made the
        # header (msgId set, all else 0, incompat_flags 0 as here): fill it in.
        msg._msgbuf = frame
        msg._payload = frame[6:-_CRC_LEN]  # sic: pymavlink slices from 6 for MAVLink 2 too
        msg._crc = crc
        header = msg._header
        header.mlen, header.seq, header.compat_flags = mlen, seq, compat
        header.srcSystem, header.srcComponent = sysid, compid
        out.append(msg)
        pos = end
    return pos
