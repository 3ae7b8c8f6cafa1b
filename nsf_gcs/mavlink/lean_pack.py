"""Message classes whose ``pack`` frames unsigned MAVLink 2 itself, byte for byte pymavlink's.

Why: pymavlink's ``msg.pack(mav)`` builds a header object, a bytearray, several slices and a CRC
object per message (~5 us); the GCS packs a setpoint per vehicle at 30 Hz. `lean_packing(cls)`
returns a subclass of a flat pymavlink message class (no array or string fields) whose ``pack``
makes the same bytes with one ``struct`` call for the payload and one for the header, and leaves
the message as pymavlink's ``pack`` leaves it (``_payload``, ``_header``, ``_msgbuf``, ``_crc``).
A signing encoder or ``force_mavlink1`` takes pymavlink's own ``pack``. The builders of
`nsf_gcs.mavlink.messages` return these classes; the link packs them as any message.

The subclass also has a generated ``__init__`` that stores what pymavlink's constructor stores,
in its order, without its three Python frames (a setpoint is built per vehicle at 30 Hz too):
the fields, a fresh header and ``_msgbuf``, and the constructor's constants. It is used only if
a probe finds it leaves the very state pymavlink's constructor leaves; else pymavlink's stays.

pymavlink stays the source of every definition: the payload layout (``unpacker``), the wire order
(``ordered_fieldnames``), ``crc_extra``, the header layout; MAVLink 2's truncation of trailing
zero bytes of the payload (at least one byte stays) is the only rule repeated here.
"""

from __future__ import annotations

import inspect
import keyword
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
_new = object.__new__


def lean_packing(cls: type[M]) -> type[M]:
    """A subclass of the flat pymavlink message class `cls` with the lean ``pack`` (see the
    module docstring); everything else is `cls`'s own (name, type, fields, unpacking)."""
    if any(n != 0 for n in cls.array_lengths) or "char" in cls.fieldtypes:  # type: ignore[attr-defined]
        raise ValueError(f"{cls.__name__} has array or string fields: pack it with pymavlink")
    names: list[str] = list(cls.ordered_fieldnames)  # type: ignore[attr-defined]
    # Typed Any: typeshed says a tuple, and the compiled build checks it (one name: a value).
    getter: Callable[[Any], Any] = attrgetter(*names)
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
        unsigned = _HEADER.pack(_MAGIC_V2, mlen, 0, 0, seq, sysid, compid, id_low,
                                id_high) + body  # fmt: skip
        crc = _crc_of(crc_extra, _crc_of(unsigned[1:], _CRC_INIT))
        frame = unsigned + _CRC.pack(crc)
        # What pymavlink's pack leaves in the message: its header as MAVLink_header's
        # constructor stores it (spelled out: a call less per setpoint).
        self._payload = body
        header = _new(_Header)
        header.mlen, header.seq, header.srcSystem, header.srcComponent = mlen, seq, sysid, compid
        header.msgId, header.incompat_flags, header.compat_flags = self._header.msgId, 0, 0
        self._header = header
        self._msgbuf = bytearray(frame)
        self._crc = crc
        return frame

    namespace: dict[str, Any] = {"pack": pack, "__doc__": cls.__doc__, "__module__": __name__}
    init = _lean_init(cls)
    if init is not None:
        namespace["__init__"] = init
    lean = type(cls.__name__, (cls,), namespace)
    return lean


def _lean_init(cls: Any) -> Callable[..., None] | None:
    """A constructor for `cls` that leaves pymavlink's constructor's state (see the module
    docstring), or None if `cls`'s constructor does anything a probe cannot confirm."""
    params = list(inspect.signature(cls.__init__).parameters.values())[1:]
    names = [p.name for p in params]
    if names != list(cls.fieldnames) or not all(
            p.kind is p.POSITIONAL_OR_KEYWORD and _is_name(p.name) for p in params):  # fmt: skip
        return None
    defaults = {f"DEFAULT_{p.name}": p.default for p in params if p.default is not p.empty}
    signature = ", ".join(f"{n}=DEFAULT_{n}" if f"DEFAULT_{n}" in defaults else n for n in names)
    lines = [f"def __init__(self, {signature}):\n"]
    constants: dict[str, Any] = {}
    # Two instances of sentinel arguments: what is the same object in both is a constant.
    try:
        first, second = (vars(cls(*[object() for _ in names])) for _ in range(2))
    except Exception:  # noqa: BLE001 - a constructor that computes with its arguments
        return None
    for attr, value in first.items():
        if not _is_name(attr):
            return None
        if attr in names:
            lines.append(f"    self.{attr} = {attr}\n")
        elif attr == "_header" and type(value) is _Header:
            # A fresh header, its attributes stored as its constructor stores them.
            lines.append("    header = self._header = new(Header)\n")
            for name, number in vars(_Header(cls.id)).items():
                if not (_is_name(name) and type(number) is int):
                    return None
                lines.append(f"    header.{name} = {number}\n")
        elif type(value) is bytearray and not value and value is not second.get(attr):
            lines.append(f"    self.{attr} = bytearray()\n")  # a fresh empty buffer each
        elif attr in second and value is second[attr]:
            constants[f"CONSTANT_{attr}"] = value
            lines.append(f"    self.{attr} = CONSTANT_{attr}\n")
        else:
            return None  # made per instance in a way not known here
    namespace = {"Header": _Header, "new": object.__new__, **defaults, **constants}
    if not namespace.keys().isdisjoint(names):
        return None  # a field would shadow a name the constructor's source uses
    exec(compile("".join(lines), f"<lean constructor of {cls.msgname}>", "exec"), namespace)
    init: Callable[..., None] = namespace["__init__"]
    return init if _same_state(cls, init, names) else None


def _is_name(name: str) -> bool:
    return name.isidentifier() and not keyword.iskeyword(name)


def _same_state(cls: Any, init: Callable[..., None], names: list[str]) -> bool:
    """Whether `init` leaves an instance as pymavlink's constructor does, probed with sentinel
    arguments: the same attributes in the same order, the very arguments in the fields, a
    header of the same values, equal values of the same types elsewhere."""
    args = [object() for _ in names]
    expected, got = cls(*args), object.__new__(cls)
    init(got, *args)
    want, have = vars(expected), vars(got)
    if list(want) != list(have) or vars(want["_header"]) != vars(have["_header"]):
        return False
    for attr, value in want.items():
        if attr in names:
            if have[attr] is not value:
                return False
        elif type(have[attr]) is not type(value) or (attr != "_header" and have[attr] != value):
            return False
    return True
