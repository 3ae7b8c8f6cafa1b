"""lean_packing against pymavlink's own pack: the same bytes and the same message state after
packing, for every flat message of the dialect, with zero-truncated payloads, any sequence
number and ids; signing encoders and MAVLink 1 take pymavlink's path."""

from __future__ import annotations

import random
import struct
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.mavlink import messages
from nsf_gcs.mavlink.lean_pack import lean_packing


def is_flat(cls: Any) -> bool:
    return all(n == 0 for n in cls.array_lengths) and "char" not in cls.fieldtypes


FLAT = sorted(i for i, cls in mavlink.mavlink_map.items() if is_flat(cls))


def message_state(msg: Any) -> str:
    state = dict(vars(msg), _header=vars(msg.get_header()))
    return repr(sorted(state.items()))


def random_values(cls: Any, rng: random.Random, zeros: bool) -> list[Any]:
    """Constructor arguments that fit the wire types (zeros: mostly zeros, so that the
    payload's tail is zero and MAVLink 2 truncates it)."""
    wire = dict(zip(cls.ordered_fieldnames, cls.unpacker.format.lstrip("<"), strict=True))
    values = []
    for name in cls.fieldnames:
        code = wire[name]
        if zeros and rng.random() < 0.8:
            values.append(0.0 if code in "fd" else 0)
        elif code in "fd":
            values.append(rng.choice([rng.uniform(-1e3, 1e3), float("nan"), -0.0, 1e30]))
        else:
            bits = 8 * struct.calcsize(code)
            signed = code.islower()
            lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)
            values.append(rng.randint(lo, hi))
    return values


def encoder(seq: int, sysid: int, compid: int) -> Any:
    mav = mavlink.MAVLink(None, sysid, compid)
    mav.seq = seq
    return mav


@pytest.mark.parametrize("msg_id", FLAT)
def test_every_flat_message_packs_as_pymavlink_does(msg_id: int) -> None:
    cls = mavlink.mavlink_map[msg_id]
    lean_cls = lean_packing(cls)
    rng = random.Random(msg_id)
    for k in range(12):
        values = random_values(cls, rng, zeros=k % 2 == 0)
        ids = (rng.randint(0, 255), rng.randint(0, 255), rng.randint(0, 255))
        expected_msg, lean_msg = cls(*values), lean_cls(*values)
        expected = expected_msg.pack(encoder(*ids))
        got = lean_msg.pack(encoder(*ids))
        assert type(got) is type(expected) and got == expected
        assert message_state(lean_msg) == message_state(expected_msg)
        assert lean_msg.get_type() == expected_msg.get_type()


@pytest.mark.parametrize("msg_id", FLAT)
def test_every_flat_message_is_constructed_as_pymavlink_constructs_it(msg_id: int) -> None:
    cls = mavlink.mavlink_map[msg_id]
    lean_cls = lean_packing(cls)
    values = random_values(cls, random.Random(-msg_id), zeros=False)
    expected, got = cls(*values), lean_cls(*values)
    assert list(vars(got)) == list(vars(expected))  # the same attributes, in the same order
    assert message_state(got) == message_state(expected)
    assert got.get_msgbuf() is not lean_cls(*values).get_msgbuf()  # a buffer of its own
    # Keyword arguments and the defaults of extension fields, as the constructor has them.
    names = list(cls.fieldnames)
    assert message_state(lean_cls(**dict(zip(names, values, strict=True)))) == \
        message_state(expected)  # fmt: skip


def test_a_signing_encoder_and_mavlink_1_take_pymavlinks_pack() -> None:
    cls = mavlink.MAVLink_set_position_target_local_ned_message
    values = [1020, 1, 1, 1, 0b110111000111, 0.0, 0.0, 0.0, 1.5, -0.25, 0.1, 0.0, 0.0, 0.0,
              0.0, 0.0]  # fmt: skip
    lean_cls = lean_packing(cls)

    def signing() -> Any:
        mav = encoder(3, 255, 190)
        mav.signing.secret_key = b"\x42" * 32
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = 1000
        return mav

    assert lean_cls(*values).pack(signing()) == cls(*values).pack(signing())
    assert lean_cls(*values).pack(encoder(3, 255, 190), force_mavlink1=True) == \
        cls(*values).pack(encoder(3, 255, 190), force_mavlink1=True)  # fmt: skip


def test_messages_with_arrays_or_strings_are_refused() -> None:
    for cls in (mavlink.MAVLink_param_set_message, mavlink.MAVLink_battery_status_message):
        with pytest.raises(ValueError, match="array or string"):
            lean_packing(cls)


def test_the_setpoint_builders_give_lean_messages_of_pymavlinks_type() -> None:
    msg = messages.position_target_local_ned(1, 1, time_boot_ms=5, velocity_enu=(1.0, 2.0, 0.5))
    assert isinstance(msg, mavlink.MAVLink_set_position_target_local_ned_message)
    assert type(msg).pack is not mavlink.MAVLink_set_position_target_local_ned_message.pack
    sticks = messages.manual_control(1, forward=0.5, right=0.0, climb=0.0, yaw_cw=0.0)
    assert isinstance(sticks, mavlink.MAVLink_manual_control_message)
    assert message_state(sticks) == message_state(mavlink.MAVLink_manual_control_message(
        1, sticks.x, sticks.y, sticks.z, sticks.r, sticks.buttons))  # extensions defaulted
    parser = mavlink.MAVLink(None, 1, 1)
    parsed = parser.parse_buffer(msg.pack(encoder(9, 255, 190)))
    assert parsed is not None and (parsed[0].vx, parsed[0].vy, parsed[0].vz) == (2.0, 1.0, -0.5)
