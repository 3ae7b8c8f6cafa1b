"""Lean MAVLink 2 framing of *flat* messages (no array or string fields), for telemetry streams.

Why: pymavlink's ``msg.pack(mav)`` builds a header object, a bytearray and several slices per
message (~6 us); at 50 Hz x 3 streams x many vehicles that is a large share of the emulator's
time. This module produces the very same bytes from the message's field values with one
``struct`` call for the payload and one for the header. pymavlink stays the source of every
definition: the payload layout (``unpacker``), the wire order of the fields
(``ordered_fieldnames``), ``crc_extra`` and the CRC itself (its ``x25crc``, or the fastcrc
function it uses) are taken from it; only the few lines of framing are repeated here. A test
checks that the frames are byte-identical to pymavlink's for every flat telemetry message.

Unsigned frames only: a signing endpoint must pack through pymavlink (``FlatCodec`` refuses a
codec that signs outgoing frames). MAVLink 2 rules kept: trailing zero bytes of the payload are
truncated (at least one byte stays), incompat/compat flags are 0.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterable, Sequence
from operator import itemgetter
from typing import Any

from pymavlink.dialects.v20 import common

from sitl.errors import SitlError

# The header after the magic byte (the CRC covers exactly that, the payload and crc_extra).
_HEADER_AFTER_MAGIC = struct.Struct("<BBBBBBHB")
_CRC = struct.Struct("<H")
_MAGIC_V2 = bytes((common.PROTOCOL_MARKER_V2,))
_CRC_INIT = 0xFFFF


def _x25crc(data: bytes | bytearray, crc: int) -> int:
    acc = common.x25crc()
    acc.crc = crc
    acc.accumulate(data)
    return int(acc.crc)


#: pymavlink's CRC-16/MCRF4XX of ``data`` continued from ``crc`` (0xFFFF to start): the
#: fastcrc function pymavlink itself uses when it is installed, called directly (pymavlink's
#: x25crc wrapper object costs ~0.3 us a frame), otherwise pymavlink's x25crc.
crc16: Callable[[bytes | bytearray, int], int] = getattr(common, "mcrf4xx", None) or _x25crc


class FramingError(SitlError, ValueError):
    """A message class that cannot be framed here (it has array or string fields)."""


class _Layout:
    """What framing one message type needs, precomputed from its pymavlink class."""

    __slots__ = ("crc_extra", "id_high", "id_low", "msg_id", "payload", "to_wire_order")

    def __init__(self, cls: Any) -> None:
        if any(n != 0 for n in cls.array_lengths) or "char" in cls.fieldtypes:
            raise FramingError(f"{cls.msgname} has array or string fields; pack it with pymavlink")
        self.msg_id: int = cls.id
        self.id_low = self.msg_id & 0xFFFF  # the header's 24-bit id as "<HB"
        self.id_high = self.msg_id >> 16
        self.payload: struct.Struct = cls.unpacker
        self.crc_extra = bytes((cls.crc_extra,))
        names = list(cls.fieldnames)
        order = tuple(names.index(n) for n in cls.ordered_fieldnames)
        # None when the constructor order already is the wire order (most messages); an
        # itemgetter reorders in one C call.
        self.to_wire_order: Callable[[Sequence[Any]], tuple[Any, ...]] | None = (
            None if order == tuple(range(len(names))) else itemgetter(*order))


class FlatCodec:
    """Frames flat messages for one sender (sysid, compid).

    Args:
        classes: pymavlink message classes this codec frames (each must be flat).
    """

    def __init__(self, classes: Iterable[Any]) -> None:
        self._layouts: dict[int, _Layout] = {}
        for cls in classes:
            layout = _Layout(cls)
            self._layouts[layout.msg_id] = layout

    def supports(self, msg_id: int) -> bool:
        return msg_id in self._layouts

    def frame(self, msg_id: int, fields: Sequence[Any], seq: int, sysid: int, compid: int
              ) -> bytes:
        """One unsigned MAVLink 2 frame of message ``msg_id`` whose field values ``fields``
        are given in the pymavlink constructor's order (all of them, extensions included).

        Raises KeyError for a message id this codec was not built with, and struct.error for
        values the wire types cannot hold (exactly as pymavlink's pack would).
        """
        lay = self._layouts[msg_id]
        if lay.to_wire_order is not None:
            fields = lay.to_wire_order(fields)
        payload = lay.payload.pack(*fields)
        # MAVLink 2 drops trailing zero bytes of the payload but always keeps one.
        body = payload.rstrip(b"\x00") or payload[:1]
        covered = _HEADER_AFTER_MAGIC.pack(len(body), 0, 0, seq, sysid, compid, lay.id_low,
                                           lay.id_high) + body
        crc = crc16(lay.crc_extra, crc16(covered, _CRC_INIT))
        return _MAGIC_V2 + covered + _CRC.pack(crc)


def signs_outgoing(codec: Any) -> bool:
    """True if a pymavlink codec signs what it packs (then FlatCodec must not be used)."""
    return bool(codec.signing.sign_outgoing)
