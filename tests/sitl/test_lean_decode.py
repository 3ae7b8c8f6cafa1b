"""The emulator's LeanCodec against pymavlink's own codec (tests/lean_parser_contract.py): the
same messages (class, every attribute, the header), the same codec state afterwards, for every
message of the dialect and for streams mixing plain frames with everything the fast path leaves
to pymavlink; and what takes the fast path."""

from __future__ import annotations

from typing import Any

import pytest
from lean_parser_contract import UNKNOWN_ID, LeanParserContract, Subject, payload_size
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
