"""Malformed and hostile MAVLink datagrams for fuzzing, seeded (one seed, one sequence).

Kinds (`KINDS`, drawn with `WEIGHTS`):

* ``random_bytes``: 1-280 random bytes, half of them starting with a MAVLink magic byte;
* ``bit_flips``: a valid frame with 1-8 bits flipped (its CRC then fails);
* ``truncated``: a valid frame cut short (a receiver must not wait for the rest forever);
* ``wrong_length``: a valid frame whose length byte lies (CRC unchanged), or whose payload was
  cut or padded with garbage with the length byte and the CRC made to match (a frame that
  checks out, longer or shorter than its message);
* ``garbage_payload``: a frame of a random known message id with random payload bytes and a
  valid CRC: it decodes, to nonsense values;
* ``signed_flag``: a MAVLink 2 frame with a valid CRC and the signed flag set, with a random
  13-byte signature or with the signature missing;
* ``oversized``: a datagram of 2-65 kB of random bytes.

The frames' source sysid is one of `sysids` (the vehicles the target knows) half the time and
random otherwise, so that frames which decode claim to come from a real vehicle often enough
to matter. Except heartbeats: unless `impersonate_heartbeats`, a HEARTBEAT with a valid CRC
never claims one of `sysids`. A well-formed autopilot heartbeat for a vehicle, from the
fuzzer's address, is not malformed input but a rival that keeps vouching for the vehicle (an
identity attack, which the ground station answers by holding and then landing, and which the
campaign's route faults cover); among 1e5 fuzzed frames there are hundreds of them.

Valid frames come from a few harmless templates (heartbeats, positions, a request for a
message, a parameter read); the payloads of ``garbage_payload`` carry random target
fields, so a random command reaches its target only by chance (1 in 128 or so), as on a real
network.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from typing import Any

from pymavlink.dialects.v20 import common

__all__ = ["KINDS", "WEIGHTS", "FuzzFrames", "frame_bytes"]

KINDS = ("random_bytes", "bit_flips", "truncated", "wrong_length", "garbage_payload",
         "signed_flag", "oversized")  # fmt: skip
WEIGHTS = (20, 20, 15, 15, 15, 14, 1)
MAX_DATAGRAM_BYTES = 65_000  # under loopback's 65,507-byte UDP limit
_SIGNATURE_LEN = 13


def frame_bytes(msgid: int, payload: bytes, *, sysid: int, compid: int, seq: int,
                v2: bool = True, signed: bool = False, signature: bytes = b"") -> bytes:
    """A frame with a valid CRC around `payload` (v1 needs msgid < 256); `signed` sets the
    MAVLink 2 signed flag, `signature` is appended as it is (13 bytes make it whole)."""
    crc_extra = common.mavlink_map[msgid].crc_extra
    if v2:
        header = bytes([common.PROTOCOL_MARKER_V2, len(payload), 0x01 if signed else 0, 0,
                        seq & 0xFF, sysid & 0xFF, compid & 0xFF, msgid & 0xFF,
                        (msgid >> 8) & 0xFF, (msgid >> 16) & 0xFF])  # fmt: skip
    else:
        header = bytes([common.PROTOCOL_MARKER_V1, len(payload), seq & 0xFF, sysid & 0xFF,
                        compid & 0xFF, msgid & 0xFF])  # fmt: skip
    crc = common.x25crc(bytearray(header[1:] + payload) + bytes([crc_extra])).crc
    return header + payload + bytes([crc & 0xFF, crc >> 8]) + signature


def _templates() -> list[Any]:
    """Harmless valid messages to mutate."""
    return [
        common.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3),  # a ground station's
        common.MAVLink_heartbeat_message(2, 12, 0x81, 0x00060000, 4, 3),  # a PX4 quad's
        common.MAVLink_local_position_ned_message(12_000, 1.5, -0.5, -2.0, 0.1, 0.2, 0.0),
        common.MAVLink_attitude_message(12_000, 0.01, -0.02, 1.5, 0.0, 0.0, 0.1),
        common.MAVLink_extended_sys_state_message(0, 2),
        common.MAVLink_sys_status_message(0, 0, 0, 500, 12_000, -1, 90, 0, 0, 0, 0, 0, 0),
        common.MAVLink_command_long_message(1, 1, 512, 0, 245.0, 0, 0, 0, 0, 0, 0),
        common.MAVLink_param_request_read_message(1, 1, b"COM_DL_LOSS_T", -1),
        common.MAVLink_set_position_target_local_ned_message(
            12_000, 1, 1, 1, 0x0DC7, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        common.MAVLink_timesync_message(0, 12_000_000_000),
    ]


class _NullFile:
    def write(self, _buf: bytes) -> None:  # pragma: no cover - pymavlink never writes here
        raise RuntimeError("pack only")


class FuzzFrames:
    """An endless seeded sequence of (kind, datagram)."""

    def __init__(self, seed: int, sysids: Sequence[int] = (1, 2, 3),
                 max_oversized_bytes: int = MAX_DATAGRAM_BYTES,
                 impersonate_heartbeats: bool = False) -> None:  # fmt: skip
        if not sysids:
            raise ValueError("sysids: give at least one sysid the frames may claim")
        if not 2048 <= max_oversized_bytes <= MAX_DATAGRAM_BYTES:
            raise ValueError(f"max_oversized_bytes must be in [2048, {MAX_DATAGRAM_BYTES}], "
                             f"got {max_oversized_bytes}")  # fmt: skip
        self._rng = random.Random(seed)
        self._sysids = tuple(sysids)
        self._strangers = [s for s in range(256) if s not in self._sysids]
        self._impersonate = impersonate_heartbeats
        self._max_oversized = max_oversized_bytes
        self._templates = _templates()
        self._msgids = sorted(common.mavlink_map)
        self._v1_msgids = [m for m in self._msgids if m < 256]
        self._seq = 0
        self._make = {"random_bytes": self._random_bytes, "bit_flips": self._bit_flips,
                      "truncated": self._truncated, "wrong_length": self._wrong_length,
                      "garbage_payload": self._garbage_payload,
                      "signed_flag": self._signed_flag, "oversized": self._oversized}

    def next(self) -> tuple[str, bytes]:
        kind = self._rng.choices(KINDS, WEIGHTS)[0]
        return kind, self._make[kind]()

    # --- pieces ---------------------------------------------------------------------------

    def _sysid(self, msgid: int) -> int:
        """The sysid a frame of `msgid` claims (see the module docstring)."""
        rng = self._rng
        if msgid == common.MAVLINK_MSG_ID_HEARTBEAT and not self._impersonate:
            return rng.choice(self._strangers)
        return rng.choice(self._sysids) if rng.random() < 0.5 else rng.randrange(256)

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFF
        return self._seq

    def _valid_frame(self, v2: bool | None = None) -> bytes:
        """A template message packed whole, from a claimed sysid (v1 a quarter of the time)."""
        rng = self._rng
        msg = rng.choice(self._templates)
        if v2 is None:
            v2 = rng.random() >= 0.25
        if not v2 and msg.id < 256:
            codec = common.MAVLink(_NullFile(), self._sysid(msg.id), rng.choice((1, 190)))
            payload = msg.pack(codec)[10:-2]  # v2 packing trims zeros; v1 keeps them all
            full = common.mavlink_map[msg.id].unpacker.size
            payload = payload.ljust(full, b"\0")[:full]
            return frame_bytes(msg.id, payload, sysid=codec.srcSystem,
                               compid=codec.srcComponent, seq=self._next_seq(), v2=False)
        codec = common.MAVLink(_NullFile(), self._sysid(msg.id), rng.choice((1, 190)))
        codec.seq = self._next_seq()
        return bytes(msg.pack(codec))

    # --- kinds ----------------------------------------------------------------------------

    def _random_bytes(self) -> bytes:
        rng = self._rng
        data = rng.randbytes(rng.randint(1, 280))
        if rng.random() < 0.5:
            data = bytes([rng.choice((common.PROTOCOL_MARKER_V1, common.PROTOCOL_MARKER_V2))]) \
                + data[1:]  # fmt: skip
        return data

    def _bit_flips(self) -> bytes:
        rng = self._rng
        frame = bytearray(self._valid_frame())
        # Distinct bits: two flips of one bit would give the valid frame back.
        for bit in rng.sample(range(len(frame) * 8), rng.randint(1, 8)):
            frame[bit // 8] ^= 1 << (bit % 8)
        return bytes(frame)

    def _truncated(self) -> bytes:
        frame = self._valid_frame()
        return frame[:self._rng.randint(1, len(frame) - 1)]

    def _wrong_length(self) -> bytes:
        rng = self._rng
        frame = self._valid_frame(v2=True)
        if rng.random() < 0.5:  # the length byte lies
            lie = rng.choice([b for b in range(256) if b != frame[1]])
            return frame[:1] + bytes([lie]) + frame[2:]
        msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
        payload = frame[10:-2]
        if rng.random() < 0.5 and len(payload) > 1:
            payload = payload[:rng.randint(1, len(payload) - 1)]
        else:
            payload += rng.randbytes(rng.randint(1, 255 - len(payload)))
        return frame_bytes(msgid, payload[:255], sysid=frame[5], compid=frame[6],
                           seq=self._next_seq())

    def _garbage(self, v2: bool) -> tuple[int, bytes]:
        rng = self._rng
        msgid = rng.choice(self._msgids if v2 else self._v1_msgids)
        full = common.mavlink_map[msgid].unpacker.size
        size = rng.randint(1, max(full, 1)) if v2 else full
        return msgid, rng.randbytes(min(size, 255))

    def _garbage_payload(self) -> bytes:
        rng = self._rng
        v2 = rng.random() >= 0.25
        msgid, payload = self._garbage(v2)
        return frame_bytes(msgid, payload, sysid=self._sysid(msgid),
                           compid=rng.choice((1, 190)), seq=self._next_seq(), v2=v2)

    def _signed_flag(self) -> bytes:
        rng = self._rng
        if rng.random() < 0.5:
            msgid, payload = self._garbage(True)
        else:
            frame = self._valid_frame(v2=True)
            msgid, payload = frame[7] | (frame[8] << 8) | (frame[9] << 16), frame[10:-2]
        signature = rng.randbytes(_SIGNATURE_LEN) if rng.random() < 0.7 else b""
        return frame_bytes(msgid, payload, sysid=self._sysid(msgid),
                           compid=rng.choice((1, 190)), seq=self._next_seq(), signed=True,
                           signature=signature)  # fmt: skip

    def _oversized(self) -> bytes:
        rng = self._rng
        return rng.randbytes(rng.randint(2048, self._max_oversized))
