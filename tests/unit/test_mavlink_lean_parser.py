"""The GCS's LeanParser against pymavlink's own parser (tests/lean_parser_contract.py): the same
messages (class, every attribute, the header), the same parser state afterwards, for every
message of the dialect and for streams mixing plain frames with everything the lean path leaves
to pymavlink; and its generated builders."""

from __future__ import annotations

import struct
from typing import Any

import pytest
from lean_parser_contract import LeanParserContract, Subject, payload_size
from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.mavlink import lean_builders
from nsf_gcs.mavlink.lean_parser import LeanParser, layout_of

#: What the emulator (and PX4) streams to the GCS, plus the command replies.
RECEIVED = [
    mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_SYS_STATUS,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
    mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavlink.MAVLINK_MSG_ID_COMMAND_ACK,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    mavlink.MAVLINK_MSG_ID_STATUSTEXT, mavlink.MAVLINK_MSG_ID_PARAM_VALUE,
]  # fmt: skip


def new_codec(robust: bool = True) -> Any:
    codec = mavlink.MAVLink(None, 0, 0)
    codec.robust_parsing = robust
    return codec


class TestLeanParser(LeanParserContract):
    SENT = RECEIVED
    SYSID, COMPID = 3, 1  # a vehicle's autopilot
    HEARTBEAT = mavlink.MAVLink_heartbeat_message(2, 12, 129, 0, 4, 3)
    PLAIN_ID = mavlink.MAVLINK_MSG_ID_ATTITUDE

    def subject(self, robust: bool = True) -> Subject:
        lean_codec = new_codec(robust)
        return new_codec(robust), LeanParser(lean_codec), lean_codec


SUBJECT = TestLeanParser()


@pytest.mark.parametrize("msg_id", sorted(mavlink.mavlink_map))
def test_every_message_of_the_dialect_has_a_layout(msg_id: int) -> None:
    assert layout_of(msg_id) is not None


def emulator_like_messages() -> list[Any]:
    voltages = [65535] * 10
    voltages[0] = 12400
    return [
        mavlink.MAVLink_heartbeat_message(2, 12, 129, 393216, 4, 3),
        mavlink.MAVLink_attitude_message(1020, 0.01, -0.02, 1.2, 0.001, -0.002, 0.003),
        mavlink.MAVLink_local_position_ned_message(1020, 1.5, 2.0, -3.0, 0.1, 0.2, -0.3),
        mavlink.MAVLink_global_position_int_message(1020, 473977420, 85455940, 488000, 3000,
                                                    12, -20, 30, 9000),
        mavlink.MAVLink_gps_raw_int_message(1_700_000_000_000_000, 3, 473977420, 85455940,
                                            488000, 70, 100, 25, 9000, 12, 488000, 500, 800,
                                            100, 0, 0),
        mavlink.MAVLink_sys_status_message(0x1220FFFF, 0x1220FFFF, 0x1220FFFF, 200, 12400, 350,
                                           87, 0, 0, 0, 0, 0, 0, 0, 0, 0),
        mavlink.MAVLink_extended_sys_state_message(0, 2),
        mavlink.MAVLink_battery_status_message(0, 0, 1, 32767, voltages, 350, -1, -1, 87, 0, 0,
                                               [0, 0, 0, 0], 0, 0),
        mavlink.MAVLink_system_time_message(1_700_000_000_000_000, 1020),
        mavlink.MAVLink_home_position_message(473977420, 85455940, 488000, 0.0, 0.0, 0.0,
                                              [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                              1_700_000_000_000_000),
        mavlink.MAVLink_command_ack_message(400, 0, 0, 0, 255, 190),
        mavlink.MAVLink_statustext_message(6, b"Takeoff detected", 0, 0),
    ]




def test_the_emulators_bundles_with_zero_truncated_payloads() -> None:
    codec = mavlink.MAVLink(None, 2, 1)
    frames = []
    for msg in emulator_like_messages():
        frames.append(msg.pack(codec))
        codec.seq = (codec.seq + 1) & 0xFF
    assert any(f[1] < payload_size(f[7] | f[8] << 8) for f in frames)  # some truncated
    SUBJECT.assert_parsed_alike([b"".join(frames), b"".join(frames[:4]), frames[-1]])




def test_plain_constructors_are_bypassed_and_the_others_called() -> None:
    """The received types without char fields get the generated direct builder; one whose
    constructor does more than store its arguments gets its constructor called."""
    for msg_id in RECEIVED:
        cls = mavlink.mavlink_map[msg_id]
        has_text = "char" in cls.fieldtypes
        assert (lean_builders._plain_attributes(cls) is None) == has_text, cls.msgname

    class Tagged(mavlink.MAVLink_attitude_message):  # a fresh list per instance: not constant
        def __init__(self, *args: Any) -> None:
            super().__init__(*args)
            self._tags: list[str] = []

    class Scaled(mavlink.MAVLink_attitude_message):  # a field not stored as given
        def __init__(self, time_boot_ms: int, *args: Any) -> None:
            super().__init__(time_boot_ms * 2, *args)

    assert lean_builders._plain_attributes(Tagged) is None
    assert lean_builders._plain_attributes(Scaled) is None
    frame = bytearray(SUBJECT.raw_frame(mavlink.MAVLINK_MSG_ID_ATTITUDE, bytes(range(28))))
    for cls in (Tagged, Scaled):
        msg = lean_builders.builder_of(cls)(frame, 28, 1234, 0, 7, 3, 1)
        assert type(msg) is cls and msg._crc == 1234 and msg.get_header().seq == 7
    assert msg.time_boot_ms == 2 * struct.unpack_from("<I", frame, 10)[0]
    assert vars(lean_builders.builder_of(Tagged)(frame, 28, 1, 0, 7, 3, 1))["_tags"] == []
