"""Message classes whose ``pack`` frames unsigned MAVLink 2 itself, byte for byte pymavlink's.

Why: pymavlink's ``msg.pack(mav)`` builds a header object, a bytearray, several slices and a CRC
object per message (~5 us); the GCS packs a setpoint per vehicle at 30 Hz. `lean_packing(cls)`
returns a subclass of a flat pymavlink message class (no array or string fields) whose ``pack``
makes the same bytes with one ``struct`` call for the payload and one for the header, and leaves
the message as pymavlink's ``pack`` leaves it (``_payload``, ``_header``, ``_msgbuf``, ``_crc``).
A signing encoder or ``force_mavlink1`` takes pymavlink's own ``pack``. The builders of
`nsf_gcs.mavlink.messages` return these classes; the link packs them as any message.

pymavlink stays the source of every definition: the payload layout (``unpacker``), the wire order
(``ordered_fieldnames``), ``crc_extra``, the header layout; MAVLink 2's truncation of trailing
zero bytes of the payload (at least one byte stays) is the only rule repeated here.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from operator import attrgetter
from typing import Any, TypeVar

from fastcrc import crc16
from pymavlink.dialects.v20 import common as mavlink

__all__ = ["lean_packing"]

M = TypeVar("M")

_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, id lo/hi
_CRC = struct.Struct("<H")
_MAGIC_V2 = mavlink.PROTOCOL_MARKER_V2
_CRC_INIT = 0xFFFF
_crc_of = crc16.mcrf4xx  # CRC-16/MCRF4XX: MAVLink's x25, continued from a given value
_Header = mavlink.MAVLink_header


def lean_packing(cls: type[M]) -> type[M]:
    """A subclass of the flat pymavlink message class `cls` with the lean ``pack`` (see the
    module docstring); everything else is `cls`'s own (name, type, fields, unpacking)."""
    if any(n != 0 for n in cls.array_lengths) or "char" in cls.fieldtypes:  # type: ignore[attr-defined]
        raise ValueError(f"{cls.__name__} has array or string fields: pack it with pymavlink")
    names: list[str] = list(cls.ordered_fieldnames)  # type: ignore[attr-defined]
    getter = attrgetter(*names)
    # attrgetter of one name gives the value, not a tuple of it.
    wire_values: Callable[[Any], tuple[Any, ...]] = (
        getter if len(names) > 1 else (lambda msg: (getter(msg),)))
    pack_payload = cls.unpacker.pack  # type: ignore[attr-defined]
    msg_id: int = cls.id  # type: ignore[attr-defined]
    id_low, id_high = msg_id & 0xFFFF, msg_id >> 16
    crc_extra = bytes((cls.crc_extra,))  # type: ignore[attr-defined]
    pymavlink_pack = cls.pack  # type: ignore[attr-defined]

    def pack(self: Any, mav: Any, force_mavlink1: bool = False) -> bytes:
        if force_mavlink1 or mav.signing.sign_outgoing:
            return pymavlink_pack(self, mav, force_mavlink1=force_mavlink1)
        payload = pack_payload(*wire_values(self))
        body = payload.rstrip(b"\x00") or payload[:1]
        mlen, seq, sysid, compid = len(body), mav.seq, mav.srcSystem, mav.srcComponent
        header = _HEADER.pack(_MAGIC_V2, mlen, 0, 0, seq, sysid, compid, id_low, id_high)
        crc = _crc_of(crc_extra, _crc_of(body, _crc_of(header[1:], _CRC_INIT)))
        frame = header + body + _CRC.pack(crc)
        # What pymavlink's pack leaves in the message.
        self._payload = body
        # (msgId, incompat_flags, compat_flags, mlen, seq, srcSystem, srcComponent)
        self._header = _Header(self._header.msgId, 0, 0, mlen, seq, sysid, compid)
        self._msgbuf = bytearray(frame)
        self._crc = crc
        return frame

    lean = type(cls.__name__, (cls,), {"pack": pack, "__doc__": cls.__doc__,
                                       "__module__": __name__})  # fmt: skip
    return lean
