"""LeanParser against pymavlink's own parser: the same messages (class, every attribute, the
header), the same parser state afterwards, for every message of the dialect and for streams
mixing plain frames with everything the lean path leaves to pymavlink."""

from __future__ import annotations

import itertools
import random
import struct
from collections.abc import Callable
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st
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
UNKNOWN_ID = 60_000  # not in the common dialect
assert UNKNOWN_ID not in mavlink.mavlink_map


def new_codec(sysid: int = 0, compid: int = 0) -> Any:
    codec = mavlink.MAVLink(None, sysid, compid)
    codec.robust_parsing = True
    return codec


def message_state(msg: Any) -> str:
    """Everything pymavlink keeps in a message (repr: NaN equals NaN)."""
    state = dict(vars(msg), _header=vars(msg.get_header()), __class__=type(msg))
    return repr(sorted(state.items()))


def parser_state(parser: Any) -> str:
    """The parser's counters, flags and pending bytes (pymavlink keeps consumed bytes before
    `buf_index` until its buffer empties; which ones it still holds does not matter)."""
    state = {k: v for k, v in vars(parser).items()
             if k not in ("startup_time", "signing", "buf", "buf_index")
             and not isinstance(v, struct.Struct)}  # fmt: skip
    state["pending"] = parser.buf[parser.buf_index :]
    state["signing"] = vars(parser.signing)
    return repr(sorted(state.items()))


def assert_parsed_alike(datagrams: list[bytes],
                        configure: Callable[[Any], None] = lambda _: None) -> None:  # fmt: skip
    """Feed both parsers the same datagrams; same result and same parser state after each."""
    reference, lean_codec = new_codec(), new_codec()
    configure(reference)
    configure(lean_codec)
    lean = LeanParser(lean_codec)
    for data in datagrams:
        expected, got = reference.parse_buffer(data), lean.parse_buffer(data)
        assert (got is None) == (expected is None)
        assert [message_state(m) for m in got or ()] == \
            [message_state(m) for m in expected or ()]  # fmt: skip
        assert parser_state(lean_codec) == parser_state(reference)


def raw_frame(msg_id: int, payload: bytes, *, seq: int = 7, sysid: int = 3, compid: int = 1,
              incompat: int = 0, compat: int = 0, crc_extra: int | None = None) -> bytes:
    """A MAVLink 2 frame around any payload bytes (the CRC right unless told otherwise)."""
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), incompat, compat, seq, sysid, compid,
                         msg_id & 0xFFFF, msg_id >> 16)  # fmt: skip
    if crc_extra is None:
        cls = mavlink.mavlink_map.get(msg_id)
        crc_extra = cls.crc_extra if cls is not None else 0
    crc = mavlink.x25crc(header[1:] + payload + bytes((crc_extra,))).crc
    return header + payload + struct.pack("<H", crc)


def payload_size(msg_id: int) -> int:
    return int(mavlink.mavlink_map[msg_id].unpacker.size)


@pytest.mark.parametrize("msg_id", sorted(mavlink.mavlink_map))
def test_every_message_of_the_dialect_decodes_as_pymavlink_does(msg_id: int) -> None:
    size = payload_size(msg_id)
    rng = random.Random(msg_id)
    payloads = [
        bytes(size),  # all zeros
        rng.randbytes(size),  # anything: NaNs, full strings, negative values
        rng.randbytes(rng.randint(1, size)),  # truncated by the sender
        rng.randbytes(min(size + 5, 255)),  # longer than this dialect knows: extra ignored
    ]
    for payload in payloads:
        frame = raw_frame(msg_id, payload)
        assert_parsed_alike([frame])
        assert_parsed_alike([frame * 3])  # several per datagram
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
    assert_parsed_alike([b"".join(frames), b"".join(frames[:4]), frames[-1]])


@given(st.sampled_from(RECEIVED), st.data())
def test_received_types_with_any_payload(msg_id: int, data: st.DataObject) -> None:
    size = payload_size(msg_id)
    payload = data.draw(st.binary(min_size=0, max_size=size + 4))
    seq, sysid, compid = data.draw(st.tuples(*[st.integers(0, 255)] * 3))
    compat = data.draw(st.sampled_from([0, 0, 1, 0x80]))
    assert_parsed_alike([raw_frame(msg_id, payload, seq=seq, sysid=sysid, compid=compid,
                                   compat=compat)])  # fmt: skip


def test_what_the_lean_path_leaves_to_pymavlink() -> None:
    plain = raw_frame(mavlink.MAVLINK_MSG_ID_ATTITUDE, bytes(range(28)))
    bad_crc = bytearray(plain)
    bad_crc[-1] ^= 0xFF
    cases = {
        "bad crc": [plain + bytes(bad_crc) + plain],
        "unknown id": [plain + raw_frame(UNKNOWN_ID, b"\x01\x02") + plain],
        "incompat flags": [plain + raw_frame(30, bytes(28), incompat=0x02) + plain],
        "garbage first": [b"\x01\x02junk" + plain],
        "garbage between": [plain + b"\x00\xff\x13" + plain],
        "split frame": [plain + plain[:9], plain[9:] + plain, plain[:1], plain[1:]],
        "mavlink 1": [plain + v1_frame() + plain],
        "signed": [plain + signed_frame() + plain],
        "only a partial": [plain[:5]],
        "empty": [b""],
    }
    for name, datagrams in cases.items():
        try:
            assert_parsed_alike(datagrams)
        except AssertionError as exc:
            raise AssertionError(f"case {name!r}") from exc


def v1_frame(seq: int = 9) -> bytes:
    codec = mavlink.MAVLink(None, 3, 1)
    codec.seq = seq
    frame: bytes = mavlink.MAVLink_heartbeat_message(2, 12, 129, 0, 4, 3).pack(
        codec, force_mavlink1=True)
    return frame


def signed_frame(seq: int = 11) -> bytes:
    codec = mavlink.MAVLink(None, 3, 1)
    codec.seq = seq
    codec.signing.secret_key = b"\x42" * 32
    codec.signing.sign_outgoing = True
    codec.signing.timestamp = 1000
    frame: bytes = mavlink.MAVLink_heartbeat_message(2, 12, 129, 0, 4, 3).pack(codec)
    return frame


def test_a_parser_with_a_signing_key_or_a_callback_parses_everything_itself() -> None:
    plain = raw_frame(mavlink.MAVLINK_MSG_ID_HEARTBEAT, bytes(9))

    def with_key(codec: Any) -> None:
        codec.signing.secret_key = b"\x42" * 32  # unsigned frames are now refused

    assert_parsed_alike([plain, signed_frame() + plain], configure=with_key)
    seen: list[str] = []

    def record(msg: Any) -> None:
        seen.append(msg.get_type())

    def with_callback(codec: Any) -> None:
        codec.set_callback(record)

    assert_parsed_alike([plain * 2], configure=with_callback)
    assert seen == ["HEARTBEAT"] * 4  # both parsers called it for both frames


CHUNKS = st.one_of(
    st.tuples(st.sampled_from(RECEIVED), st.binary(max_size=60)).map(
        lambda c: raw_frame(c[0], c[1][: payload_size(c[0])])),
    st.just(v1_frame()),
    st.just(signed_frame()),
    st.binary(max_size=4).map(lambda p: raw_frame(UNKNOWN_ID, p)),
    st.binary(min_size=1, max_size=20).map(
        lambda p: raw_frame(mavlink.MAVLINK_MSG_ID_ATTITUDE, p, crc_extra=0)),  # bad CRC
    st.binary(min_size=1, max_size=12),  # junk
)


@given(st.lists(CHUNKS, min_size=1, max_size=12), st.lists(st.integers(0, 400), max_size=6))
def test_mixed_streams_cut_anywhere(chunks: list[bytes], cuts: list[int]) -> None:
    stream = b"".join(chunks)
    bounds = sorted({0, len(stream), *(c % (len(stream) + 1) for c in cuts)})
    datagrams = [stream[a:b] for a, b in itertools.pairwise(bounds)]
    assert_parsed_alike(datagrams)


def test_without_robust_parsing_junk_raises_and_a_plain_frame_clears_the_prefix_error() -> None:
    plain = raw_frame(mavlink.MAVLINK_MSG_ID_HEARTBEAT, bytes(9))
    reference, lean_codec = mavlink.MAVLink(None, 0, 0), mavlink.MAVLink(None, 0, 0)
    lean = LeanParser(lean_codec)
    for parser in (reference, lean):
        with pytest.raises(mavlink.MAVError, match="invalid MAVLink prefix"):
            parser.parse_buffer(b"\x01")
    assert lean_codec.have_prefix_error and lean_codec.buf_len() == 0
    got, expected = lean.parse_buffer(plain), reference.parse_buffer(plain)
    assert [message_state(m) for m in got] == [message_state(m) for m in expected]
    assert parser_state(lean_codec) == parser_state(reference)
    assert not lean_codec.have_prefix_error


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
    frame = bytearray(raw_frame(mavlink.MAVLINK_MSG_ID_ATTITUDE, bytes(range(28))))
    for cls in (Tagged, Scaled):
        msg = lean_builders.builder_of(cls)(frame, 28, 1234, 0, 7, 3, 1)
        assert type(msg) is cls and msg._crc == 1234 and msg.get_header().seq == 7
    assert msg.time_boot_ms == 2 * struct.unpack_from("<I", frame, 10)[0]
    assert vars(lean_builders.builder_of(Tagged)(frame, 28, 1, 0, 7, 3, 1))["_tags"] == []
