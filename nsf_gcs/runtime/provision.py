"""Give a vehicle its signing key with SETUP_SIGNING, over a link the operator trusts (a cable,
the bench): `nsf-gcs provision-key URL --sysid N --key-file KEYFILE`.

SETUP_SIGNING carries the key in clear, so it is sent only on request, to one vehicle, and the
result is checked: the vehicle's next heartbeats must carry signatures made with that key (the
link then holds only the new key, so it passes on nothing else). A
vehicle that already signs with another key must be provisioned by whoever holds that one
(the frame is then signed with it; PX4 and the emulator refuse an unsigned SETUP_SIGNING
once they hold a key).
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.mavlink.signing import SigningKeys, signing_timestamp
from nsf_gcs.runtime.clock import ScaledClock
from nsf_gcs.runtime.errors import GcsRuntimeError
from nsf_gcs.runtime.link import MavlinkLink

__all__ = ["ProvisionError", "provision_key"]

log = logging.getLogger(__name__)
_ATTEMPTS = 3


class ProvisionError(GcsRuntimeError):
    """The vehicle was not heard, or does not sign with the key after SETUP_SIGNING."""


async def provision_key(url: str, sysid: int, keys: SigningKeys, *, compid: int = 1,
                        current: SigningKeys | None = None,
                        timeout_s: float = 10.0) -> None:  # fmt: skip
    """Send `sysid` its key from `keys` and wait until its heartbeats are signed with it.

    `current` signs the SETUP_SIGNING frame (the vehicle's present key), if it has one.
    Raises ProvisionError (naming the step) when the vehicle is not heard within `timeout_s`
    or never signs with the new key.
    """
    key = keys.key_for(sysid)
    if key is None:
        raise ProvisionError(f"{keys.source}: no key for sysid {sysid}")
    new_keys = SigningKeys(by_sysid={sysid: key})
    # Without keys at first: any heartbeat shows the vehicle is there, whatever it signs with.
    async with MavlinkLink(url, clock=ScaledClock(1.0)) as link:
        heartbeat = _heartbeat_event(link, sysid)
        try:
            async with asyncio.timeout(timeout_s):
                await heartbeat.wait()
        except TimeoutError:
            raise ProvisionError(f"{url}: no heartbeat from sysid {sysid} within "
                                 f"{timeout_s:g} s") from None  # fmt: skip
        setup = mavlink.MAVLink_setup_signing_message(sysid, compid, key, signing_timestamp())
        for attempt in range(1, _ATTEMPTS + 1):
            link.use_keys(current)  # SETUP_SIGNING signed with the present key, if any ...
            link.send(setup, sysid)
            log.info("SETUP_SIGNING sent to sysid %d (attempt %d)", sysid, attempt)
            # ... and checked with only the new key: the link then passes on nothing else.
            link.use_keys(new_keys)
            heartbeat.clear()  # no await since use_keys: the next one was checked with it
            try:
                async with asyncio.timeout(timeout_s / _ATTEMPTS):
                    await heartbeat.wait()
                return
            except TimeoutError:
                continue
    raise ProvisionError(f"sysid {sysid} does not sign its heartbeats with the key after "
                         f"{_ATTEMPTS} SETUP_SIGNING: it refused it (it holds another key: "
                         "give that one as the current key) or does not support signing")


def _heartbeat_event(link: MavlinkLink, sysid: int) -> asyncio.Event:
    """Set by each heartbeat of `sysid` that passes the link's signature check."""
    event = asyncio.Event()

    def on_message(msg: Any) -> None:
        if msg.get_msgId() == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            event.set()

    link.subscribe(sysid, on_message)
    return event
