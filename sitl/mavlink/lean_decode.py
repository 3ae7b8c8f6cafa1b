"""A pymavlink codec whose ``parse_buffer`` decodes plain frames of flat messages itself.

Why: pymavlink's ``parse_buffer`` costs ~6 us per message (two ``parse_char`` calls, its
bytearray buffer and slices, a CRC object, a generic field loop), and a vehicle's inbound traffic
is almost all one such message per datagram: the GCS's setpoints at 30 Hz and more. Those are
whole, unsigned MAVLink 2 frames of messages without array or string fields. `LeanCodec`
decodes those itself (one struct unpack each for the header and the payload, one CRC call) and
leaves everything else to pymavlink's own ``parse_buffer``, so every other input behaves
exactly as before.

Contract: ``LeanCodec.parse_buffer(data)`` returns what pymavlink's ``MAVLink.parse_buffer(data)``
returns (None or a list of messages: the same classes built by the same constructors, with the
same header, msgbuf, payload and crc) and leaves the codec in the state pymavlink would (its
counters, flags and pending bytes). When the codec holds no partial frame, no signing key and no
callback, the datagram's leading run of frames that are

    magic 0xFD, incompat_flags 0 (so unsigned), whole, of a flat message of the dialect, with
    the right CRC (x25 over the frame and the message's crc_extra)

is decoded here; from the first byte that is not such a frame (MAVLink 1, signed, an unknown
id, a message with arrays or strings such as PARAM_SET, a bad CRC, junk, a frame cut by the
end of the datagram) the rest goes to pymavlink, which is then in exactly the state it would be
in had it parsed the leading frames itself.

pymavlink stays the source of every definition: the payload layout (``unpacker``), the wire
order (``orders``), ``crc_extra`` and the message classes come from its generated dialect (the
GCS has a lean parser of its own; the emulator never imports the GCS).
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from operator import itemgetter
from typing import Any

from pymavlink.dialects.v20 import common

from sitl.mavlink.framing import crc16

__all__ = ["LeanCodec", "new_lean_codec"]

_MAGIC_V2 = common.PROTOCOL_MARKER_V2
_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, id lo/hi
_HEADER_LEN = common.HEADER_LEN_V2
_MIN_FRAME = _HEADER_LEN + 2  # a header and the CRC: what pymavlink expects after a v2 frame
_CRC_INIT = 0xFFFF
_unpack_header = _HEADER.unpack_from
_unpack_crc = struct.Struct("<H").unpack_from
_Header = common.MAVLink_header


class _FlatLayout:
    """How to check and decode one flat message type (no arrays, no strings)."""

    __slots__ = ("cls", "crc_extra", "size", "to_constructor_order", "unpack")

    def __init__(self, cls: Any) -> None:
        self.cls = cls
        self.crc_extra = bytes((cls.crc_extra,))
        self.size: int = cls.unpacker.size
        self.unpack: Callable[[bytes | bytearray], tuple[Any, ...]] = cls.unpacker.unpack
        orders = tuple(cls.orders)
        # pymavlink's decode: the constructor's i-th argument is the wire's orders[i]-th value.
        self.to_constructor_order: Callable[[Sequence[Any]], Sequence[Any]] | None
        # None when the wire order is the constructor's (always so for one field, where an
        # itemgetter would give the value rather than a tuple).
        self.to_constructor_order = (
            None if orders == tuple(range(len(orders))) else itemgetter(*orders))


def _is_flat(cls: Any) -> bool:
    return all(n == 1 for n in cls.lengths) and "char" not in cls.fieldtypes


_layouts: dict[int, _FlatLayout | None] = {}


def _layout_of(msg_id: int) -> _FlatLayout | None:
    """The layout of a flat message id of the dialect (prepared on first use); None for an
    unknown id or a message with arrays or strings (pymavlink decodes those)."""
    try:
        return _layouts[msg_id]
    except KeyError:
        pass
    cls = common.mavlink_map.get(msg_id)
    layout = _FlatLayout(cls) if cls is not None and _is_flat(cls) else None
    _layouts[msg_id] = layout
    return layout


class LeanCodec(common.MAVLink):
    """pymavlink's ``MAVLink`` codec with the plain-frame fast path in ``parse_buffer``
    (see the module docstring); packing and everything else are pymavlink's."""

    def parse_buffer(self, s: Sequence[int]) -> list[Any] | None:
        if self.buf_len() or self.signing.secret_key is not None or self.callback is not None:
            return super().parse_buffer(s)
        buf = bytearray(s)  # pymavlink's frames and payloads are bytearray slices
        msgs: list[Any] = []
        end = _decode_plain_frames(buf, msgs)
        if end:
            # As pymavlink leaves itself after parsing those frames.
            self.total_bytes_received += end
            self.total_packets_received += len(msgs)
            self.expected_length = _MIN_FRAME
            self.have_prefix_error = False
        if end == len(buf):
            return msgs or None
        rest = super().parse_buffer(buf[end:])
        if rest:
            msgs += rest
        return msgs or None


    def lone_flat_frame(self, data: bytes, msg_id: int) -> tuple[int, Sequence[Any]] | None:
        """If `data` is exactly one plain frame (see the module docstring) of flat message
        `msg_id`: (the sender's sysid, the field values in the constructor's order), with the
        codec left as ``parse_buffer(data)`` leaves it. Otherwise None, nothing changed: let
        ``parse_buffer`` decide what the datagram is.

        Why: a vehicle's setpoints arrive one per datagram at 30 Hz and more, and what the
        endpoint does with one needs its fields only; the message object ``parse_buffer``
        builds (its constructor, header, buffers) is most of the cost of receiving it."""
        n = len(data)
        if (n < _MIN_FRAME or data[0] != _MAGIC_V2 or data[2] != 0
                or n != _MIN_FRAME + data[1]
                or (data[7] | (data[8] << 8) | (data[9] << 16)) != msg_id
                or self.buf_len() or self.signing.secret_key is not None
                or self.callback is not None):
            return None
        layout = _layouts.get(msg_id) or _layout_of(msg_id)
        if layout is None:
            return None
        crc_end = n - 2
        if crc16(layout.crc_extra, crc16(data[1:crc_end], _CRC_INIT)) != (
                data[crc_end] | (data[crc_end + 1] << 8)):
            return None  # pymavlink reports it (or accepts it, under MAV_IGNORE_CRC)
        values = _field_values(layout, data[_HEADER_LEN:crc_end], data[1])
        # As parse_buffer leaves the codec after one plain frame (see there).
        self.total_bytes_received += n
        self.total_packets_received += 1
        self.expected_length = _MIN_FRAME
        self.have_prefix_error = False
        return data[5], values


def _field_values(layout: _FlatLayout, payload: bytes | bytearray, mlen: int) -> Sequence[Any]:
    """A frame's payload of `mlen` bytes read as pymavlink reads it, in its constructor's
    order: a zero-truncated payload padded back, bytes beyond the message's size ignored."""
    size = layout.size
    if mlen < size:
        payload += bytes(size - mlen)
    elif mlen > size:
        payload = payload[:size]
    values: Sequence[Any] = layout.unpack(payload)
    if layout.to_constructor_order is not None:
        values = layout.to_constructor_order(values)
    return values


def _decode_plain_frames(buf: bytearray, out: list[Any]) -> int:
    """Append the messages of the leading plain frames of `buf` to `out`; return the offset of
    the first byte not consumed."""
    pos, n = 0, len(buf)
    while n - pos >= _MIN_FRAME and buf[pos] == _MAGIC_V2 and buf[pos + 2] == 0:
        mlen = buf[pos + 1]
        end = pos + _MIN_FRAME + mlen
        if end > n:
            break  # cut by the end of the datagram: pymavlink keeps it for the next one
        frame = buf[pos:end]
        _, _, _, compat, seq, sysid, compid, id_low, id_high = _unpack_header(frame)
        msg_id = id_low | (id_high << 16)
        layout = _layouts.get(msg_id) or _layout_of(msg_id)
        if layout is None:
            break
        crc_end = _HEADER_LEN + mlen
        crc = crc16(layout.crc_extra, crc16(frame[1:crc_end], _CRC_INIT))
        if crc != _unpack_crc(frame, crc_end)[0]:
            break  # pymavlink reports it (or accepts it, under MAV_IGNORE_CRC)
        values = _field_values(layout, frame[_HEADER_LEN:crc_end], mlen)
        try:
            msg = layout.cls(*values)
        except Exception:  # noqa: BLE001 - pymavlink's decode decides what this frame is
            break
        msg._msgbuf = frame
        msg._payload = frame[6:-2]  # sic: pymavlink's decode slices from 6 for MAVLink 2 too
        msg._crc = crc
        msg._header = _Header(msg_id, 0, compat, mlen, seq, sysid, compid)
        out.append(msg)
        pos = end
    return pos


def new_lean_codec(sysid: int, compid: int) -> LeanCodec:
    """A `LeanCodec` for parsing only (robust, as ``transport.new_codec``'s pymavlink codec; it
    has no file: what a vehicle sends is packed and sent through its transport)."""
    codec = LeanCodec(None, sysid, compid)
    codec.robust_parsing = True
    return codec
