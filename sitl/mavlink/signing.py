"""MAVLink 2 signing: key setup on pymavlink codec objects and the check of inbound frames.

With a key configured for a vehicle, as PX4 does it (its mavlink module with MAV_SIGN_CFG
"always", and the MAVLink signing spec):
- All telemetry is signed (link id 0, timestamps in 10 us units since 2015-01-01 UTC taken from
  the *wall* clock, not sim time, because replay protection needs timestamps that a GCS with a
  real clock accepts and that never go backwards across runs).
- Every inbound frame must carry a valid signature, whatever it is: unsigned frames (MAVLink 1
  included), frames signed with another key and frames whose timestamp is not newer than the
  last one of their stream (a replay) are refused before they reach any handler, and each
  reason is counted. There is no "read-only" exception: an unsigned SET_MESSAGE_INTERVAL
  silences a stream, and an unsigned PARAM_REQUEST_LIST turns 14 bytes into 850 (an
  amplifier). The only messages accepted unsigned are PX4's short list
  (`ACCEPTED_UNSIGNED_MESSAGE_IDS`: RADIO_STATUS, ADSB_VEHICLE, COLLISION: reports from
  radios and traffic receivers that cannot sign), none of which commands anything.
- A peer becomes a telemetry destination only through a frame that passed this check (the
  endpoint sees to it), so an unsigned sender gets nothing back at all.

The signature is checked here rather than in pymavlink's parser, for three reasons: the
reasons are counted apart; the stream timestamps are kept per *vehicle*, not per sender
address (a frame replayed from another port is still a replay); and the signature is verified
before the stream's timestamp is recorded (pymavlink records it first, so one forged frame
with a far-future timestamp would make every genuine frame of that stream look replayed).

Without a key nothing is checked and nothing is signed.
"""

from __future__ import annotations

import enum
import hashlib
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common

from sitl.errors import SitlError

#: 2015-01-01T00:00:00Z, the MAVLink signing epoch.
SIGNING_EPOCH_UNIX_S = 1420070400
#: What PX4 accepts unsigned even with signing required (mavlink_sign_control.cpp).
ACCEPTED_UNSIGNED_MESSAGE_IDS: frozenset[int] = frozenset({
    common.MAVLINK_MSG_ID_RADIO_STATUS,
    common.MAVLINK_MSG_ID_ADSB_VEHICLE,
    common.MAVLINK_MSG_ID_COLLISION,
})
#: A new stream's first timestamp may lag our clock by at most this (10 us units): one minute,
#: as the MAVLink spec says.
NEW_STREAM_MAX_LAG = 60 * 100_000
#: Signing streams (link id, sysid, compid) remembered per vehicle, as the MAVLink C library's
#: MAVLINK_MAX_SIGNING_STREAMS. A frame of a new stream when the table is full is refused:
#: forgetting a stream would let its recent frames be replayed.
MAX_SIGNING_STREAMS = 16
_SIGNATURE_BLOCK_LEN = common.MAVLINK_SIGNATURE_BLOCK_LEN  # link id, 6-byte timestamp, 6 bytes


class SigningKeyError(SitlError, ValueError):
    """A signing key is not 32 bytes."""


class Refusal(enum.Enum):
    """Why an inbound frame was refused under signing."""

    UNSIGNED = "unsigned frame(s)"
    BAD_SIGNATURE = "frame(s) with a bad signature"
    OLD_TIMESTAMP = "replayed frame(s) or old timestamp(s)"


def signing_timestamp_now(unix_time: Callable[[], float] = time.time) -> int:
    """Current MAVLink signing timestamp (10 us units since 2015-01-01)."""
    return int((unix_time() - SIGNING_EPOCH_UNIX_S) * 100_000)


def _check_key(key: bytes) -> None:
    if len(key) != 32:
        raise SigningKeyError(f"signing key must be 32 bytes, got {len(key)}")


def configure_signing(mav: Any, key: bytes, *, link_id: int = 0) -> None:
    """Sign every frame `mav` packs from now on with `key` (the vehicle's telemetry codec).

    Inbound frames are parsed by codecs without a key and checked by `SignatureVerifier`.
    """
    _check_key(key)
    mav.signing.secret_key = key
    mav.signing.link_id = link_id
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = signing_timestamp_now()


class SignatureVerifier:
    """The signing check of one vehicle's inbound messages (see the module docstring).

    Args:
        key: the 32-byte secret key.
        unix_time: the wall clock (injectable for tests).
    """

    def __init__(self, key: bytes, unix_time: Callable[[], float] = time.time) -> None:
        _check_key(key)
        self._key = key
        self._unix_time = unix_time
        self._streams: dict[tuple[int, int, int], int] = {}
        self._newest = 0  # the newest timestamp accepted so far

    def refusal(self, msg: Any) -> Refusal | None:
        """None if `msg` (a decoded pymavlink message) may be acted upon, else why not."""
        frame = msg.get_msgbuf()
        signed = (len(frame) > 2 and frame[0] == common.PROTOCOL_MARKER_V2
                  and frame[2] & common.MAVLINK_IFLAG_SIGNED)  # fmt: skip
        if not signed:
            return None if msg.get_msgId() in ACCEPTED_UNSIGNED_MESSAGE_IDS else Refusal.UNSIGNED
        if len(frame) < common.HEADER_LEN_V2 + 2 + _SIGNATURE_BLOCK_LEN:
            return Refusal.BAD_SIGNATURE
        digest = hashlib.sha256(self._key + bytes(frame[:-6])).digest()[:6]
        if digest != bytes(frame[-6:]):
            return Refusal.BAD_SIGNATURE
        link_id = frame[-_SIGNATURE_BLOCK_LEN]
        timestamp = int.from_bytes(frame[-12:-6], "little")
        stream = (link_id, msg.get_srcSystem(), msg.get_srcComponent())
        last = self._streams.get(stream)
        if last is None:
            now = max(self._newest, signing_timestamp_now(self._unix_time))
            if len(self._streams) >= MAX_SIGNING_STREAMS or timestamp + NEW_STREAM_MAX_LAG < now:
                return Refusal.OLD_TIMESTAMP
        elif timestamp <= last:
            return Refusal.OLD_TIMESTAMP
        self._streams[stream] = timestamp
        if timestamp > self._newest:
            self._newest = timestamp
        return None
