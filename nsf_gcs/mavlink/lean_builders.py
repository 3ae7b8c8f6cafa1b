"""Per-message-type builders of pymavlink message objects from whole MAVLink 2 frames.

`builder_of(cls)` returns `build(frame, mlen, crc, compat, seq, sysid, compid)`, which makes the
very object pymavlink's `MAVLink.decode` makes of that frame: the same class, the same field
values (a zero-truncated payload padded back, arrays as lists, char arrays without trailing
NULs), the same header, msgbuf, payload and crc. The frame must already be checked (magic,
incompat_flags 0, length, CRC): `lean_parser` does that.

Why generated: building the object is most of the cost of decoding. pymavlink's constructor
runs three Python frames and makes a header object that decode then replaces (~0.8 us). For
message types whose constructor only stores each argument under its field name (180 of the
common dialect's 210, checked by probing the constructor, see `_plain_attributes`), the
builder is generated source, like a dataclass's __init__: a bare instance, then straight-line
attribute stores of the constants every instance gets, the header and the fields (~0.4 us).
The other types (those with char fields, whose constructors also decode the text) call their
constructor with generated arguments and fill the header in. Every name in the generated source
comes from pymavlink's class (validated as identifiers); every value from the frame or from the
probe instance, through the function's namespace, never through the source text.
"""

from __future__ import annotations

import keyword
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

__all__ = ["Builder", "builder_of"]

Builder = Callable[[bytearray, int, int, int, int, int, int], Any]

_HEADER_LEN = mavlink.HEADER_LEN_V2
#: What pymavlink's decode sets per frame, as source over the builder's arguments.
_FRAME_ATTRIBUTES = {"_header": "header", "_payload": "frame[6:-2]",  # sic: from 6 for v2 too
                     "_msgbuf": "frame", "_crc": "crc"}
#: What pymavlink's decode gives MAVLink_header(msgId, incompat, compat, mlen, seq, sys, comp),
#: as source over the builder's arguments (incompat_flags is 0 for frames that reach us).
_HEADER_VALUES = {"msgId": "MSG_ID", "incompat_flags": "0", "compat_flags": "compat",
                  "mlen": "mlen", "seq": "seq", "srcSystem": "sysid", "srcComponent": "compid"}
_HEADER_ORDER = list(vars(mavlink.MAVLink_header(0)))  # the constructor's: vars() alike too

_PROLOGUE = f"""\
def build(frame, mlen, crc, compat, seq, sysid, compid):
    if mlen >= SIZE:
        v = unpack_from(frame, {_HEADER_LEN})
    else:  # MAVLink 2 dropped the payload's trailing zeros: put them back
        v = unpack_from(frame[{_HEADER_LEN}:{_HEADER_LEN} + mlen] + ZEROS[mlen:])
"""


def builder_of(cls: Any) -> Builder:
    """The builder of message class `cls` (a pymavlink dialect message class)."""
    fields = _field_values(cls)
    attributes = _plain_attributes(cls)
    if attributes is None:
        return _compiled(cls, _constructor_source(fields), {})
    variable = {name for name, _ in fields} | _FRAME_ATTRIBUTES.keys()
    constants = {f"CONSTANT_{name}": value for name, value in attributes.items()
                 if name not in variable}  # fmt: skip
    return _compiled(cls, _direct_source(fields, attributes), constants)


def _compiled(cls: Any, source: str, constants: dict[str, Any]) -> Builder:
    namespace: dict[str, Any] = {
        "Message": cls, "Header": mavlink.MAVLink_header, "new": object.__new__,
        "MSG_ID": cls.id, "SIZE": cls.unpacker.size, "ZEROS": bytes(cls.unpacker.size),
        "unpack_from": cls.unpacker.unpack_from, **constants,
    }  # fmt: skip
    code = compile(source, f"<lean builder of {cls.msgname}>", "exec")
    exec(code, namespace)  # generated from pymavlink's class: see the module docstring
    build: Builder = namespace["build"]
    return build


def _field_values(cls: Any) -> list[tuple[str, str]]:
    """(field name, source of its value over the unpacked tuple `v`) in constructor order,
    by pymavlink decode's own rules: `orders` maps constructor to wire position; with arrays,
    a field starts at the sum of the preceding wire fields' `lengths`; char arrays unpack to
    one bytes value, stripped of trailing NULs; other arrays become lists."""
    orders, lengths = list(cls.orders), list(cls.lengths)
    probe = cls.unpacker.unpack(bytes(cls.unpacker.size))
    has_arrays = sum(lengths) != len(lengths)
    values = []
    for name, order in zip(cls.fieldnames, orders, strict=True):
        if not (name.isidentifier() and not keyword.iskeyword(name)):
            raise ValueError(f"{cls.msgname}: field name {name!r} is not an identifier")
        start = sum(lengths[:order]) if has_arrays else order
        if isinstance(probe[start], bytes):
            value = f"v[{start}].rstrip(b'\\x00')"
        elif has_arrays and lengths[order] > 1:
            value = f"list(v[{start}:{start + lengths[order]}])"
        else:
            value = f"v[{start}]"
        values.append((name, value))
    return values


def _plain_attributes(cls: Any) -> dict[str, Any] | None:
    """The attributes of an instance of `cls` in the order its constructor sets them (the
    values of all but fields and per-frame ones are constants), if that constructor does nothing
    but store each argument under its field name; else None.

    Probed with two sets of sentinel arguments: each field must hold its very sentinel, and
    every other attribute the very same object both times (so it depends on no argument and is
    not a fresh object per instance that the builder would wrongly share)."""
    if set(_HEADER_ORDER) != set(_HEADER_VALUES):
        return None  # a pymavlink whose header differs: let its constructor make it
    probes = []
    for _ in range(2):
        args = [object() for _ in cls.fieldnames]
        try:
            state = vars(cls(*args))
        except Exception:  # noqa: BLE001 - e.g. a char field's text decoding: not plain
            return None
        if any(state.get(name) is not arg for name, arg in zip(cls.fieldnames, args,
                                                                strict=True)):  # fmt: skip
            return None
        probes.append(state)
    first, second = probes
    variable = {*cls.fieldnames, *_FRAME_ATTRIBUTES}
    if first.keys() != second.keys() or not variable <= first.keys() or any(
            first[k] is not second[k] for k in first.keys() - variable):  # fmt: skip
        return None
    if not all(name.isidentifier() and not keyword.iskeyword(name) for name in first):
        return None
    return first


def _direct_source(fields: list[tuple[str, str]], attributes: dict[str, Any]) -> str:
    """Source of a builder that fills a bare instance, attribute by attribute in the
    constructor's order: fields from the payload, per-frame ones, the others constants."""
    values = dict(fields)
    lines = [_PROLOGUE, "    header = new(Header)\n"]
    lines += [f"    header.{name} = {_HEADER_VALUES[name]}\n" for name in _HEADER_ORDER]
    lines.append("    msg = new(Message)\n")
    for name in attributes:
        value = values.get(name) or _FRAME_ATTRIBUTES.get(name) or f"CONSTANT_{name}"
        lines.append(f"    msg.{name} = {value}\n")
    lines.append("    return msg\n")
    return "".join(lines)


def _constructor_source(fields: list[tuple[str, str]]) -> str:
    """Source of a builder that calls the constructor, then sets what decode sets per frame."""
    arguments = ", ".join(value for _, value in fields)
    return "".join([
        _PROLOGUE, f"    msg = Message({arguments})\n",
        "    msg._msgbuf = frame\n", "    msg._payload = frame[6:-2]  # sic: from 6 for v2 too\n",
        "    msg._crc = crc\n",
        "    header = msg._header  # the constructor's: msgId set, all else 0\n",
        "    header.mlen = mlen\n", "    header.seq = seq\n", "    header.compat_flags = compat\n",
        "    header.srcSystem = sysid\n", "    header.srcComponent = compid\n",
        "    return msg\n",
    ])  # fmt: skip
