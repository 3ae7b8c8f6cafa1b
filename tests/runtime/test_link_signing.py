"""GCS-side MAVLink 2 signing over loopback UDP with a scripted vehicle: the GCS signs what it
sends with the vehicle's key, and refuses (and counts, per vehicle) unsigned, wrongly signed
and replayed frames; RADIO_STATUS may come unsigned, as the signing guide allows."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink
from scripted_vehicle import eventually, free_udp_port, start_vehicle, vehicle_group

from nsf_gcs.mavlink.signing import (
    KeyFileError,
    SignatureCheck,
    SigningKeys,
    Verdict,
    readable_by_others,
    write_key_file,
)
from nsf_gcs.runtime.link import MavlinkLink

KEY, OTHER = bytes(range(32)), bytes(range(1, 33))


def sign_as_vehicle(vehicle: Any, key: bytes) -> None:
    vehicle.mav.signing.secret_key = key
    vehicle.mav.signing.sign_outgoing = True
    vehicle.mav.signing.link_id = 0
    vehicle.mav.signing.timestamp = SignatureCheck(SigningKeys(key)).clock()


async def test_signed_both_ways_and_refusals_counted_per_vehicle() -> None:
    port = free_udp_port()
    seen: list[Any] = []
    keys = SigningKeys(by_sysid={1: KEY})
    async with vehicle_group() as vs, MavlinkLink(f"udpin://127.0.0.1:{port}",
                                                  heartbeat_rate_hz=0, signing=keys) as link:
        link.subscribe(1, seen.append)
        vs.append(v := await start_vehicle(1, gcs_port=port))
        v.send(v.heartbeat_msg())  # unsigned: refused
        await eventually(lambda: link.stats.sysid(1).unsigned_refused == 1)
        sign_as_vehicle(v, KEY)
        v.send(v.heartbeat_msg())
        await eventually(lambda: len(seen) == 1)
        stats = link.stats.sysid(1)
        assert stats.signs and stats.verified
        # Replayed: the same signed bytes again.
        frame = v.pack(v.position_msg())
        v.send_raw(frame)
        v.send_raw(frame)
        await eventually(lambda: stats.replayed == 1 and len(seen) == 2)
        # Wrongly signed.
        v.mav.signing.secret_key = OTHER
        v.send(v.position_msg())
        await eventually(lambda: stats.bad_signature == 1)
        # RADIO_STATUS unsigned is allowed.
        v.mav.signing.sign_outgoing = False
        v.send(mavlink.MAVLink_radio_status_message(200, 190, 100, 5, 5, 0, 0))
        await eventually(lambda: len(seen) == 3)
        assert (stats.unsigned_refused, stats.bad_signature, stats.replayed) == (1, 1, 1)
        # What the GCS sends the vehicle is signed with its key.
        v.parser.signing.secret_key = KEY
        link.send(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0), 1)
        await eventually(lambda: any(m.get_type() == "COMMAND_LONG" for m in v.received))
        command = next(m for m in v.received if m.get_type() == "COMMAND_LONG")
        assert command.get_signed()


async def test_a_forged_far_future_timestamp_does_not_lock_the_vehicle_out() -> None:
    """pymavlink records a stream's timestamp before checking the signature; we do not."""
    port = free_udp_port()
    seen: list[Any] = []
    async with vehicle_group() as vs, MavlinkLink(f"udpin://127.0.0.1:{port}",
                                                  heartbeat_rate_hz=0,
                                                  signing=SigningKeys(KEY)) as link:
        link.subscribe(1, seen.append)
        vs.append(v := await start_vehicle(1, gcs_port=port))
        sign_as_vehicle(v, OTHER)
        v.mav.signing.timestamp += 10**12  # a forger's frame from the far future
        v.send(v.heartbeat_msg())
        await eventually(lambda: link.stats.sysid(1).bad_signature == 1)
        sign_as_vehicle(v, KEY)
        v.send(v.heartbeat_msg())
        await eventually(lambda: len(seen) == 1)


def test_key_files(tmp_path: Path) -> None:
    path = tmp_path / "fleet.key"
    keys = write_key_file(path)
    assert not readable_by_others(path)
    loaded = SigningKeys.load(path)
    assert loaded.key_for(7) == keys.default_key and len(loaded.key_for(7) or b"") == 32
    assert (loaded.default_key or b"").hex() not in repr(loaded)
    with pytest.raises(KeyFileError, match="exists"):
        write_key_file(path)
    bad = tmp_path / "bad.key"
    bad.write_text('default = "abc"\n', encoding="utf-8")
    with pytest.raises(KeyFileError, match="default: a key is 64 hexadecimal digits"):
        SigningKeys.load(bad)
    bad.write_text(f'[vehicles]\n300 = "{KEY.hex()}"\n', encoding="utf-8")
    with pytest.raises(KeyFileError, match=r"vehicles\.300: a sysid is 1\.\.254"):
        SigningKeys.load(bad)
    secret = KEY.hex()
    bad.write_text(f'default = "{secret}\n', encoding="utf-8")  # unterminated string
    with pytest.raises(KeyFileError) as excinfo:
        SigningKeys.load(bad)
    assert secret not in str(excinfo.value)


def test_verdicts_without_a_key_for_the_sender() -> None:
    check = SignatureCheck(SigningKeys(by_sysid={2: KEY}))
    codec = mavlink.MAVLink(None, 1, 1)
    unsigned = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)
    unsigned.pack(codec)
    assert check.verdict(unsigned) is Verdict.GOOD  # no key for sysid 1: not checked
    codec.signing.secret_key, codec.signing.sign_outgoing = OTHER, True
    signed = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)
    buf = signed.pack(codec)
    parsed = mavlink.MAVLink(None, 0, 0).parse_buffer(buf)
    assert parsed and check.verdict(parsed[0]) is Verdict.UNVERIFIED
