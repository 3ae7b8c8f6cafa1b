"""The contract both lean parsers keep (the emulator's `sitl.mavlink.lean_decode`, the GCS's
`nsf_gcs.mavlink.lean_parser`): fed the same datagrams as pymavlink's own parser, they return
the same messages and leave the codec in the same state. `LeanParserContract` holds the tests;
each parser's test module subclasses it with its subject and the traffic it gets."""

from __future__ import annotations

import itertools
import random
import struct
from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

#: (reference codec, the lean parser, the codec whose state the lean parser keeps)
Subject = tuple[Any, Any, Any]

UNKNOWN_ID = 60_000  # not in the common dialect
assert UNKNOWN_ID not in mavlink.mavlink_map


def message_state(msg: Any) -> str:
    """Everything pymavlink keeps in a message (repr: NaN equals NaN)."""
    state = dict(vars(msg), _header=vars(msg.get_header()), __class__=type(msg))
    return repr(sorted(state.items()))


def codec_state(codec: Any) -> str:
    """A codec's counters, flags and pending bytes (pymavlink keeps consumed bytes before
    `buf_index` until its buffer empties; which ones it still holds does not matter)."""
    state = {k: v for k, v in vars(codec).items()
             if k not in ("startup_time", "signing", "buf", "buf_index", "file")
             and not isinstance(v, struct.Struct)}  # fmt: skip
    state["pending"] = codec.buf[codec.buf_index :]
    state["signing"] = vars(codec.signing)
    return repr(sorted(state.items()))


def raw_frame(msg_id: int, payload: bytes, *, sysid: int, compid: int, seq: int = 7,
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


def v1_frame(heartbeat: Any, *, sysid: int, compid: int, seq: int = 9) -> bytes:
    """`heartbeat` as a MAVLink 1 frame."""
    codec = mavlink.MAVLink(None, sysid, compid)
    codec.seq = seq
    frame: bytes = heartbeat.pack(codec, force_mavlink1=True)
    return frame


def signed_frame(heartbeat: Any, *, sysid: int, compid: int, seq: int = 11) -> bytes:
    """`heartbeat` signed with a fixed key and timestamp."""
    codec = mavlink.MAVLink(None, sysid, compid)
    codec.seq = seq
    codec.signing.secret_key = b"\x42" * 32
    codec.signing.sign_outgoing = True
    codec.signing.timestamp = 1000
    frame: bytes = heartbeat.pack(codec)
    return frame


def _calling(method: str) -> Callable[[Any, st.DataObject], None]:
    """A new function that calls `method` of its `self` (a test function per subclass)."""

    def test(self: Any, data: st.DataObject) -> None:
        getattr(self, method)(data)

    return test


class LeanParserContract:
    """The shared tests; a subclass (named Test...) sets the class attributes and `subject`."""

    SENT: ClassVar[Sequence[int]]  # the message ids the subject receives in practice
    SYSID: ClassVar[int]  # who sends them
    COMPID: ClassVar[int]
    HEARTBEAT: ClassVar[Any]  # a heartbeat of that sender
    PLAIN_ID: ClassVar[int]  # a flat message among SENT (the lean path's own)

    def subject(self, robust: bool = True) -> Subject:
        raise NotImplementedError

    def raw_frame(self, msg_id: int, payload: bytes, **fields: Any) -> bytes:
        return raw_frame(msg_id, payload, **{"sysid": self.SYSID, "compid": self.COMPID,
                                             **fields})  # fmt: skip

    def v1_frame(self) -> bytes:
        return v1_frame(self.HEARTBEAT, sysid=self.SYSID, compid=self.COMPID)

    def signed_frame(self) -> bytes:
        return signed_frame(self.HEARTBEAT, sysid=self.SYSID, compid=self.COMPID)

    def assert_parsed_alike(self, datagrams: list[bytes],
                            configure: Callable[[Any], None] = lambda _: None) -> None:  # fmt: skip
        """Feed both the same datagrams; the same result and codec state after each."""
        reference, lean, lean_codec = self.subject()
        configure(reference)
        configure(lean_codec)
        for data in datagrams:
            expected, got = reference.parse_buffer(data), lean.parse_buffer(data)
            assert (got is None) == (expected is None)
            assert [message_state(m) for m in got or ()] == \
                [message_state(m) for m in expected or ()]  # fmt: skip
            assert codec_state(lean_codec) == codec_state(reference)

    @pytest.mark.parametrize("msg_id", sorted(mavlink.mavlink_map))
    def test_every_message_of_the_dialect_decodes_as_pymavlink_does(self, msg_id: int) -> None:
        size = payload_size(msg_id)
        rng = random.Random(msg_id)
        payloads = [
            bytes(size),  # all zeros
            rng.randbytes(size),  # anything: NaNs, full strings, negative values
            rng.randbytes(rng.randint(1, size)),  # truncated by the sender
            rng.randbytes(min(size + 5, 255)),  # longer than this dialect knows: extra ignored
        ]
        for payload in payloads:
            frame = self.raw_frame(msg_id, payload)
            self.assert_parsed_alike([frame])
            self.assert_parsed_alike([frame * 3])  # several per datagram

    def __init_subclass__(cls, **kwargs: Any) -> None:
        # Hypothesis wants one test function per executor: each subject gets its own.
        super().__init_subclass__(**kwargs)
        for name in ("sent_types_with_any_payload", "mixed_streams_cut_anywhere"):
            setattr(cls, f"test_{name}", given(st.data())(_calling(f"_{name}")))

    def _sent_types_with_any_payload(self, data: st.DataObject) -> None:
        msg_id = data.draw(st.sampled_from(self.SENT))
        payload = data.draw(st.binary(min_size=0, max_size=payload_size(msg_id) + 4))
        seq, sysid, compid = data.draw(st.tuples(*[st.integers(0, 255)] * 3))
        compat = data.draw(st.sampled_from([0, 0, 1, 0x80]))
        self.assert_parsed_alike([self.raw_frame(msg_id, payload, seq=seq, sysid=sysid,
                                                 compid=compid, compat=compat)])  # fmt: skip

    def test_what_the_lean_path_leaves_to_pymavlink(self) -> None:
        plain = self.raw_frame(self.PLAIN_ID, bytes(range(payload_size(self.PLAIN_ID))))
        bad_crc = bytearray(plain)
        bad_crc[-1] ^= 0xFF
        cases = {
            "bad crc": [plain + bytes(bad_crc) + plain],
            "unknown id": [plain + self.raw_frame(UNKNOWN_ID, b"\x01\x02") + plain],
            "incompat flags": [plain + self.raw_frame(self.PLAIN_ID, plain[10:-2],
                                                      incompat=0x02) + plain],
            "garbage first": [b"\x01\x02junk" + plain],
            "garbage between": [plain + b"\x00\xff\x13" + plain],
            "split frame": [plain + plain[:9], plain[9:] + plain, plain[:1], plain[1:]],
            "mavlink 1": [plain + self.v1_frame() + plain],
            "signed": [plain + self.signed_frame() + plain],
            "only a partial": [plain[:5]],
            "empty": [b""],
        }
        for name, datagrams in cases.items():
            try:
                self.assert_parsed_alike(datagrams)
            except AssertionError as exc:
                raise AssertionError(f"case {name!r}") from exc

    def test_with_a_signing_key_or_a_callback_pymavlink_parses_everything(self) -> None:
        plain = self.raw_frame(mavlink.MAVLINK_MSG_ID_HEARTBEAT, bytes(9))

        def with_key(codec: Any) -> None:
            codec.signing.secret_key = b"\x42" * 32  # unsigned frames are now refused

        self.assert_parsed_alike([plain, self.signed_frame() + plain], configure=with_key)
        seen: list[str] = []

        def record(msg: Any) -> None:
            seen.append(msg.get_type())

        def with_callback(codec: Any) -> None:
            codec.set_callback(record)

        self.assert_parsed_alike([plain * 2], configure=with_callback)
        assert seen == ["HEARTBEAT"] * 4  # both codecs called it for both frames

    def _mixed_streams_cut_anywhere(self, data: st.DataObject) -> None:
        chunk = st.one_of(
            st.tuples(st.sampled_from(self.SENT), st.binary(max_size=60)).map(
                lambda c: self.raw_frame(c[0], c[1][: payload_size(c[0])])),
            st.just(self.v1_frame()),
            st.just(self.signed_frame()),
            st.binary(max_size=4).map(lambda p: self.raw_frame(UNKNOWN_ID, p)),
            st.binary(min_size=1, max_size=20).map(
                lambda p: self.raw_frame(self.PLAIN_ID, p, crc_extra=0)),  # bad CRC
            st.binary(min_size=1, max_size=12),  # junk
        )
        stream = b"".join(data.draw(st.lists(chunk, min_size=1, max_size=12)))
        cuts = data.draw(st.lists(st.integers(0, 400), max_size=6))
        bounds = sorted({0, len(stream), *(c % (len(stream) + 1) for c in cuts)})
        self.assert_parsed_alike([stream[a:b] for a, b in itertools.pairwise(bounds)])

    def test_without_robust_parsing_junk_raises_and_a_frame_clears_the_prefix_error(
            self) -> None:  # fmt: skip
        plain = self.raw_frame(mavlink.MAVLINK_MSG_ID_HEARTBEAT, bytes(9))
        reference, lean, lean_codec = self.subject(robust=False)
        for parser in (reference, lean):
            with pytest.raises(mavlink.MAVError, match="invalid MAVLink prefix"):
                parser.parse_buffer(b"\x01")
        assert lean_codec.have_prefix_error and lean_codec.buf_len() == 0
        got, expected = lean.parse_buffer(plain), reference.parse_buffer(plain)
        assert got is not None and expected is not None
        assert [message_state(m) for m in got] == [message_state(m) for m in expected]
        assert codec_state(lean_codec) == codec_state(reference)
        assert not lean_codec.have_prefix_error
