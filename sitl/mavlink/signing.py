"""MAVLink 2 signing: key setup on pymavlink codec objects and the policy for unsigned traffic.

With a key configured for a vehicle:
- All telemetry is signed (link id 0, timestamps in 10 us units since 2015-01-01 UTC taken from
  the *wall* clock, not sim time, because replay protection needs timestamps that a GCS with a
  real clock accepts and that never go backwards across runs).
- Inbound frames that are unsigned or wrongly signed (bad signature, replayed timestamp) are
  accepted only if they are read-only traffic (`READ_ONLY_MESSAGE_IDS`: HEARTBEAT, PARAM reads,
  mission list request, TIMESYNC, PING) or a COMMAND_LONG/COMMAND_INT carrying a read-only
  command (`READ_ONLY_COMMANDS`: REQUEST_MESSAGE, SET_MESSAGE_INTERVAL,
  REQUEST_AUTOPILOT_CAPABILITIES). This lets MAVSDK (which never signs) watch the vehicle while
  it can neither command it nor move it.
- Everything else unsigned (arm, takeoff, mode, setpoints, MANUAL_CONTROL, PARAM_SET,
  SET_MODE) is dropped silently, as the MAVLink signing spec prescribes, and counted.
Without a key nothing is checked and nothing is signed.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common

from sitl.errors import SitlError

#: 2015-01-01T00:00:00Z, the MAVLink signing epoch.
SIGNING_EPOCH_UNIX_S = 1420070400

READ_ONLY_MESSAGE_IDS: frozenset[int] = frozenset({
    common.MAVLINK_MSG_ID_HEARTBEAT,
    common.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
    common.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
    common.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
    common.MAVLINK_MSG_ID_TIMESYNC,
    common.MAVLINK_MSG_ID_PING,
})
#: Command carriers whose payload is checked per command after decoding.
COMMAND_MESSAGE_IDS: frozenset[int] = frozenset({
    common.MAVLINK_MSG_ID_COMMAND_LONG,
    common.MAVLINK_MSG_ID_COMMAND_INT,
})
READ_ONLY_COMMANDS: frozenset[int] = frozenset({
    common.MAV_CMD_REQUEST_MESSAGE,
    common.MAV_CMD_SET_MESSAGE_INTERVAL,
    common.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
})


class SigningKeyError(SitlError, ValueError):
    """A signing key is not 32 bytes."""


def signing_timestamp_now(unix_time: Callable[[], float] = time.time) -> int:
    """Current MAVLink signing timestamp (10 us units since 2015-01-01)."""
    return int((unix_time() - SIGNING_EPOCH_UNIX_S) * 100_000)


def _allow_maybe_read_only(_mav: Any, msg_id: int) -> bool:
    return msg_id in READ_ONLY_MESSAGE_IDS or msg_id in COMMAND_MESSAGE_IDS


def configure_signing(mav: Any, key: bytes, *, sign_outgoing: bool, link_id: int = 0) -> None:
    """Install `key` on a pymavlink MAVLink object.

    Outgoing frames are signed if `sign_outgoing`. Inbound frames that fail the signature
    check reach the message layer only if their id may be read-only (see module docstring);
    `message_is_authorised` then decides per message.
    """
    if len(key) != 32:
        raise SigningKeyError(f"signing key must be 32 bytes, got {len(key)}")
    mav.signing.secret_key = key
    mav.signing.link_id = link_id
    mav.signing.sign_outgoing = sign_outgoing
    mav.signing.timestamp = signing_timestamp_now()
    mav.signing.allow_unsigned_callback = _allow_maybe_read_only


def message_is_authorised(msg: Any, signing_enabled: bool) -> bool:
    """True if a decoded message may be acted upon under the signing policy."""
    if not signing_enabled or msg.get_signed():
        return True
    msg_id = msg.get_msgId()
    if msg_id in READ_ONLY_MESSAGE_IDS:
        return True
    if msg_id in COMMAND_MESSAGE_IDS:
        return int(msg.command) in READ_ONLY_COMMANDS
    return False
