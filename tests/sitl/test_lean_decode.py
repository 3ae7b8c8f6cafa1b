"""The emulator's LeanCodec against pymavlink's own codec (tests/lean_parser_contract.py): the
same messages (class, every attribute, the header), the same codec state afterwards, for every
message of the dialect and for streams mixing plain frames with everything the fast path leaves
to pymavlink; and what takes the fast path."""

from __future__ import annotations

from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st
from lean_parser_contract import (
    UNKNOWN_ID,
    LeanParserContract,
    Subject,
    codec_state,
    payload_size,
)
from pymavlink.dialects.v20 import common as mavlink

from sitl.mavlink import lean_decode
from sitl.mavlink.lean_decode import LeanCodec, new_lean_codec
from sitl.mavlink.transport import new_codec

#: What a ground station sends a vehicle.
SENT_BY_A_GCS = [
    mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
    mavlink.MAVLINK_MSG_ID_COMMAND_LONG, mavlink.MAVLINK_MSG_ID_COMMAND_INT,
    mavlink.MAVLINK_MSG_ID_SET_MODE, mavlink.MAVLINK_MSG_ID_MANUAL_CONTROL,
    mavlink.MAVLINK_MSG_ID_TIMESYNC, mavlink.MAVLINK_MSG_ID_PING,
    mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST, mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
    mavlink.MAVLINK_MSG_ID_PARAM_SET, mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
]  # fmt: skip


class TestLeanDecode(LeanParserContract):
    SENT = SENT_BY_A_GCS
    SYSID, COMPID = 255, 190  # a ground station
    HEARTBEAT = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
    PLAIN_ID = mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED

    def subject(self, robust: bool = True) -> Subject:
        if not robust:
            lean = LeanCodec(None, 0, 0)
            return mavlink.MAVLink(None, 0, 0), lean, lean
        lean = new_lean_codec(1, 1)
        return new_codec(1, 1), lean, lean


SUBJECT = TestLeanDecode()


def test_flat_messages_take_the_fast_path_and_the_others_do_not(
        monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    flat = [i for i in SENT_BY_A_GCS if lean_decode._layout_of(i) is not None]
    assert mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED in flat
    assert mavlink.MAVLINK_MSG_ID_HEARTBEAT in flat
    # String fields (param ids) are pymavlink's to decode.
    assert lean_decode._layout_of(mavlink.MAVLINK_MSG_ID_PARAM_SET) is None
    assert lean_decode._layout_of(UNKNOWN_ID) is None
    codec = new_lean_codec(1, 1)
    frame = SUBJECT.raw_frame(mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, bytes(53))
    text = SUBJECT.raw_frame(mavlink.MAVLINK_MSG_ID_PARAM_SET, bytes(23))
    to_pymavlink: list[bytes] = []
    original = mavlink.MAVLink.parse_buffer

    def seen_by_pymavlink(self: Any, data: Any) -> Any:
        to_pymavlink.append(bytes(data))
        return original(self, data)

    monkeypatch.setattr(mavlink.MAVLink, "parse_buffer", seen_by_pymavlink)
    msgs = codec.parse_buffer(frame * 2)
    more = codec.parse_buffer(frame + text)
    assert [m.get_type() for m in msgs or ()] == ["SET_POSITION_TARGET_LOCAL_NED"] * 2
    assert [m.get_type() for m in more or ()] == ["SET_POSITION_TARGET_LOCAL_NED", "PARAM_SET"]
    assert to_pymavlink == [text]  # only the text frame went to pymavlink




def gcs_like_messages() -> list[Any]:
    return [
        mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3),
        mavlink.MAVLink_set_position_target_local_ned_message(
            1020, 1, 1, 1, 0b110111000111, 0.0, 0.0, 0.0, 1.5, -0.25, 0.1, 0.0, 0.0, 0.0, 0.0,
            0.0),
        mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        mavlink.MAVLink_manual_control_message(1, 100, -200, 500, 0, 0),
        mavlink.MAVLink_param_set_message(1, 1, b"MPC_XY_VEL_MAX", 3.0, 9),
        mavlink.MAVLink_timesync_message(0, 123456789),
    ]




def test_a_gcs_stream_with_zero_truncated_payloads() -> None:
    codec = mavlink.MAVLink(None, 255, 190)
    frames = []
    for msg in gcs_like_messages():
        frames.append(msg.pack(codec))
        codec.seq = (codec.seq + 1) & 0xFF
    assert any(f[1] < payload_size(f[7] | f[8] << 8) for f in frames)  # some truncated
    SUBJECT.assert_parsed_alike([*frames, b"".join(frames), b"".join(frames[:3]), frames[-1]])


def assert_lone_frames_alike(datagrams: list[bytes]) -> None:
    """`lone_flat_frame` of each datagram against pymavlink's parse_buffer: the sender and the
    fields of the one message it decodes, with the same codec state afterwards; or None with
    nothing changed (and then parse_buffer, on both, as the endpoint does)."""
    reference, lean = new_codec(1, 1), new_lean_codec(1, 1)
    plain_id = mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED
    for data in datagrams:
        before = codec_state(lean)
        lone = lean.lone_flat_frame(data, plain_id)
        expected = reference.parse_buffer(data)
        if lone is None:
            assert codec_state(lean) == before
            lean.parse_buffer(data)
        else:
            assert expected is not None and len(expected) == 1
            msg = expected[0]
            assert msg.get_msgId() == plain_id
            assert lone[0] == msg.get_srcSystem()
            assert repr(tuple(lone[1])) == repr(tuple(getattr(msg, n) for n in msg.fieldnames))
        assert codec_state(lean) == codec_state(reference)


def test_a_lone_plain_frame_gives_the_fields_pymavlink_decodes() -> None:
    plain_id = mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED
    size = payload_size(plain_id)
    plain = SUBJECT.raw_frame(plain_id, bytes(range(1, size + 1)))
    bad_crc = bytearray(plain)
    bad_crc[-1] ^= 0xFF
    heartbeat = SUBJECT.raw_frame(mavlink.MAVLINK_MSG_ID_HEARTBEAT, bytes(9))
    assert_lone_frames_alike([
        plain,
        SUBJECT.raw_frame(plain_id, bytes(range(1, 20))),  # zero-truncated by the sender
        SUBJECT.raw_frame(plain_id, bytes(range(1, size + 6))),  # longer: the rest ignored
        SUBJECT.raw_frame(plain_id, plain[10:-2], compat=1, sysid=1),  # our own sysid
        plain * 2,  # two frames: parse_buffer's
        plain + b"\x00",  # trailing junk
        bytes(bad_crc),
        heartbeat,  # another message
        SUBJECT.raw_frame(plain_id, plain[10:-2], incompat=0x02),
        SUBJECT.signed_frame(),
        SUBJECT.v1_frame(),
        plain[:30], plain[30:],  # split: the second half is not a frame of its own
        plain,  # after the split frame
        plain[:5], plain,  # a partial frame pending: parse_buffer's
        b"",
    ])


@given(st.binary(max_size=60), st.sampled_from([0, 1, 0x80]), st.integers(0, 255))
def test_any_lone_position_target_gives_the_fields_pymavlink_decodes(
        payload: bytes, compat: int, seq: int) -> None:  # fmt: skip
    plain_id = mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED
    assert_lone_frames_alike([SUBJECT.raw_frame(plain_id, payload, compat=compat, seq=seq)])
