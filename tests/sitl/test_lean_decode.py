"""The emulator's LeanCodec against pymavlink's own codec: the same messages (class, every
attribute, the header), the same codec state afterwards, for every message of the dialect and
for streams mixing plain frames with everything the fast path leaves to pymavlink."""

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
UNKNOWN_ID = 60_000  # not in the common dialect
assert UNKNOWN_ID not in mavlink.mavlink_map


def message_state(msg: Any) -> str:
    """Everything pymavlink keeps in a message (repr: NaN equals NaN)."""
    state = dict(vars(msg), _header=vars(msg.get_header()), __class__=type(msg))
    return repr(sorted(state.items()))


def codec_state(codec: Any) -> str:
    """The codec's counters, flags and pending bytes (pymavlink keeps consumed bytes before
    `buf_index` until its buffer empties; which ones it still holds does not matter)."""
    state = {k: v for k, v in vars(codec).items()
             if k not in ("startup_time", "signing", "buf", "buf_index", "file")
             and not isinstance(v, struct.Struct)}  # fmt: skip
    state["pending"] = codec.buf[codec.buf_index :]
    state["signing"] = vars(codec.signing)
    return repr(sorted(state.items()))


def assert_parsed_alike(datagrams: list[bytes],
                        configure: Callable[[Any], None] = lambda _: None) -> None:  # fmt: skip
    """Feed both codecs the same datagrams; same result and same codec state after each."""
    reference, lean = new_codec(1, 1), new_lean_codec(1, 1)
    configure(reference)
    configure(lean)
    for data in datagrams:
        expected, got = reference.parse_buffer(data), lean.parse_buffer(data)
        assert (got is None) == (expected is None)
        assert [message_state(m) for m in got or ()] == \
            [message_state(m) for m in expected or ()]  # fmt: skip
        assert codec_state(lean) == codec_state(reference)


def raw_frame(msg_id: int, payload: bytes, *, seq: int = 7, sysid: int = 255,
              compid: int = 190, incompat: int = 0, compat: int = 0,
              crc_extra: int | None = None) -> bytes:  # fmt: skip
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


def test_flat_messages_take_the_fast_path_and_the_others_do_not(
        monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    flat = [i for i in SENT_BY_A_GCS if lean_decode._layout_of(i) is not None]
    assert mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED in flat
    assert mavlink.MAVLINK_MSG_ID_HEARTBEAT in flat
    # String fields (param ids) are pymavlink's to decode.
    assert lean_decode._layout_of(mavlink.MAVLINK_MSG_ID_PARAM_SET) is None
    assert lean_decode._layout_of(UNKNOWN_ID) is None
    codec = new_lean_codec(1, 1)
    frame = raw_frame(mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, bytes(53))
    text = raw_frame(mavlink.MAVLINK_MSG_ID_PARAM_SET, bytes(23))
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
    assert_parsed_alike([*frames, b"".join(frames), b"".join(frames[:3]), frames[-1]])


@given(st.sampled_from(SENT_BY_A_GCS), st.data())
def test_sent_types_with_any_payload(msg_id: int, data: st.DataObject) -> None:
    size = payload_size(msg_id)
    payload = data.draw(st.binary(min_size=0, max_size=size + 4))
    seq, sysid, compid = data.draw(st.tuples(*[st.integers(0, 255)] * 3))
    compat = data.draw(st.sampled_from([0, 0, 1, 0x80]))
    assert_parsed_alike([raw_frame(msg_id, payload, seq=seq, sysid=sysid, compid=compid,
                                   compat=compat)])  # fmt: skip


def v1_frame(seq: int = 9) -> bytes:
    codec = mavlink.MAVLink(None, 255, 190)
    codec.seq = seq
    frame: bytes = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(
        codec, force_mavlink1=True)
    return frame


def signed_frame(seq: int = 11) -> bytes:
    codec = mavlink.MAVLink(None, 255, 190)
    codec.seq = seq
    codec.signing.secret_key = b"\x42" * 32
    codec.signing.sign_outgoing = True
    codec.signing.timestamp = 1000
    frame: bytes = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(codec)
    return frame


def test_what_the_fast_path_leaves_to_pymavlink() -> None:
    plain = raw_frame(mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, bytes(range(53)))
    bad_crc = bytearray(plain)
    bad_crc[-1] ^= 0xFF
    cases = {
        "bad crc": [plain + bytes(bad_crc) + plain],
        "unknown id": [plain + raw_frame(UNKNOWN_ID, b"\x01\x02") + plain],
        "incompat flags": [plain + raw_frame(0, bytes(9), incompat=0x02) + plain],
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


def test_a_codec_with_a_signing_key_or_a_callback_parses_everything_itself() -> None:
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
    assert seen == ["HEARTBEAT"] * 4  # both codecs called it for both frames


CHUNKS = st.one_of(
    st.tuples(st.sampled_from(SENT_BY_A_GCS), st.binary(max_size=60)).map(
        lambda c: raw_frame(c[0], c[1][: payload_size(c[0])])),
    st.just(v1_frame()),
    st.just(signed_frame()),
    st.binary(max_size=4).map(lambda p: raw_frame(UNKNOWN_ID, p)),
    st.binary(min_size=1, max_size=20).map(
        lambda p: raw_frame(mavlink.MAVLINK_MSG_ID_HEARTBEAT, p, crc_extra=0)),  # bad CRC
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
    reference, lean = mavlink.MAVLink(None, 0, 0), LeanCodec(None, 0, 0)
    for codec in (reference, lean):
        with pytest.raises(mavlink.MAVError, match="invalid MAVLink prefix"):
            codec.parse_buffer(b"\x01")
    assert lean.have_prefix_error and lean.buf_len() == 0
    got, expected = lean.parse_buffer(plain), reference.parse_buffer(plain)
    assert got is not None and expected is not None
    assert [message_state(m) for m in got] == [message_state(m) for m in expected]
    assert codec_state(lean) == codec_state(reference)
    assert not lean.have_prefix_error
