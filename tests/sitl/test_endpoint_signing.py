"""MAVLink 2 signing as PX4 does it: with a key, every unsigned, wrongly signed or replayed
frame is refused (no reply, no effect) and counted by reason; telemetry is signed; correctly
signed traffic works. Our own attackers over UDP (the lockstep in-memory UDP, and real sockets
for the flying vehicle)."""

from __future__ import annotations

import asyncio
import math
import time
from typing import Any

import pytest
from pymavlink.dialects.v20 import common

from sitl.mavlink.signing import SIGNING_EPOCH_UNIX_S

KEY = bytes(range(32))
WRONG = bytes(32)
SIGNED = [{"kind": "quad", "signing_key_hex": KEY.hex()}]
FORCE = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2: force, even in the air
LOCAL_POSITION_NED = common.MAVLINK_MSG_ID_LOCAL_POSITION_NED
REPLIES = ("COMMAND_ACK", "PARAM_VALUE", "AUTOPILOT_VERSION", "PING")


def _arm(arm: float, force: float = 0.0) -> Any:
    return common.MAVLink_command_long_message(
        1, 1, common.MAV_CMD_COMPONENT_ARM_DISARM, 0, arm, force, 0, 0, 0, 0, 0)


def _signing_codec(key: bytes, *, link_id: int, timestamp: int) -> Any:
    mav = common.MAVLink(None, 255, 190)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = timestamp
    return mav


def _now_stamp() -> int:
    return int((time.time() - SIGNING_EPOCH_UNIX_S) * 100_000)


async def _replies_since(client: Any, mark: int, sim: Any, sitl: Any) -> list[str]:
    """What the vehicle answered `client` after message index `mark`: a signed PING from a
    signed client on the same vehicle is answered after anything the earlier frames could have
    caused (one socket, one loop, in order), so waiting for its echo bounds the wait."""
    port = sim.vehicles[0].bind_port
    async with sitl.mav_client(port, key=KEY) as probe:
        probe.send(common.MAVLink_ping_message(1, 4242, 0, 0))
        await probe.wait_for("PING", lambda m: m.seq == 4242, within_s=5.0)
    await sitl.sim_sleep(sim, 0.2)
    return [m.get_type() for m in client.messages[mark:] if m.get_type() in REPLIES
            and not (m.get_type() == "PING" and m.seq == 4242)]  # the probe's (to every peer)


async def test_unsigned_read_only_requests_are_refused_too(sitl: Any) -> None:
    """The 'read-only' exception is gone: unsigned SET_MESSAGE_INTERVAL does not silence the
    position stream, unsigned PARAM_REQUEST_LIST and REQUEST_MESSAGE get no answer."""
    async with sitl.sim_with_client(SIGNED) as (sim, unsigned):
        ep = sim.endpoints[0]
        hb = await unsigned.wait_for("HEARTBEAT", within_s=3.0)
        assert hb.get_msgbuf()[2] & common.MAVLINK_IFLAG_SIGNED
        mark = len(unsigned.messages)
        requests = [
            common.MAVLink_command_long_message(1, 1, common.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                LOCAL_POSITION_NED, -1, 0, 0, 0, 0, 0),
            common.MAVLink_param_request_list_message(1, 1),
            common.MAVLink_param_request_read_message(1, 1, b"MIS_TAKEOFF_ALT", -1),
            common.MAVLink_command_long_message(1, 1, common.MAV_CMD_REQUEST_MESSAGE, 0, 148,
                                                0, 0, 0, 0, 0, 0),
            common.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3),
            common.MAVLink_ping_message(1, 7, 0, 0),
            _arm(1.0, FORCE),
            common.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, 1, 2503, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0),
            common.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", 5.0, 9),
        ]
        for msg in requests:
            unsigned.send(msg)
        await sitl.wait_until(lambda: ep.counters.unsigned_refused == len(requests), 5.0,
                              "every unsigned request refused")
        assert await _replies_since(unsigned, mark, sim, sitl) == []
        # The position stream still runs at its 50 Hz (LOCAL_POSITION_NED default rate).
        before = unsigned.count("LOCAL_POSITION_NED")
        await sitl.sim_sleep(sim, 1.0)
        assert unsigned.count("LOCAL_POSITION_NED") - before >= 45
        c = ep.counters
        assert (c.commands, c.setpoints, c.gcs_heartbeats) == (0, 0, 0)
        assert c.signing_rejected == len(requests)
        assert c.bad_signature_refused == c.old_timestamp_refused == 0
        assert not sim.autopilots[0].snapshot().armed
        assert sim.autopilots[0].params.get("MIS_TAKEOFF_ALT") == 2.5

        # The same requests signed with the key work.
        async with sitl.mav_client(sim.vehicles[0].bind_port, key=KEY) as signed:
            mark = len(signed.messages)
            assert await signed.command(1, common.MAV_CMD_REQUEST_MESSAGE, 148) == 0
            await signed.wait_for("AUTOPILOT_VERSION", within_s=2.0, since=mark)
            signed.send(common.MAVLink_param_request_read_message(1, 1, b"MIS_TAKEOFF_ALT", -1))
            value = await signed.wait_for("PARAM_VALUE", within_s=2.0)
            assert value.get_msgbuf()[2] & common.MAVLINK_IFLAG_SIGNED
            assert await signed.command(1, common.MAV_CMD_SET_MESSAGE_INTERVAL,
                                        LOCAL_POSITION_NED, -1) == 0
            await signed.wait_for("HEARTBEAT", within_s=3.0)  # frames already in flight
            silenced = signed.count("LOCAL_POSITION_NED")
            await sitl.sim_sleep(sim, 1.0)
            assert signed.count("LOCAL_POSITION_NED") == silenced
        assert ep.counters.signing_rejected == len(requests)


async def test_thousands_of_unsigned_and_wrong_key_commands_are_all_refused_and_counted(
        sitl: Any) -> None:
    n = 1000
    async with sitl.sim_with_client(SIGNED) as (sim, unsigned):
        ep = sim.endpoints[0]
        await unsigned.wait_for("HEARTBEAT", within_s=3.0)
        port = sim.vehicles[0].bind_port
        async with sitl.mav_client(port, key=WRONG) as wrong:
            mark = len(unsigned.messages)
            for i in range(n):
                unsigned.send(_arm(1.0, FORCE))
                wrong.send(_arm(1.0, FORCE))
                if i % 10 == 9:
                    await asyncio.sleep(0.04)  # 250 per sim second each: within the door budget
            await sitl.wait_until(lambda: ep.counters.signing_rejected == 2 * n, 10.0,
                                  "all refusals counted")
            assert await _replies_since(unsigned, mark, sim, sitl) == []
            assert [m for m in wrong.messages if m.get_type() in REPLIES] == []
        c = ep.counters
        assert (c.unsigned_refused, c.bad_signature_refused, c.old_timestamp_refused) == (n, n, 0)
        assert c.commands == 0
        assert not sim.autopilots[0].snapshot().armed


async def test_replays_old_timestamps_and_forged_future_stamps(sitl: Any) -> None:
    """A signed frame sent again is refused; so is a new stream whose first timestamp is more
    than a minute old; and a wrongly signed frame with a far-future timestamp on the genuine
    client's stream does not make the genuine frames look replayed."""
    async with sitl.sim_with_client(SIGNED, client_kwargs={"key": KEY}) as (sim, signed):
        ep = sim.endpoints[0]
        await signed.wait_for("HEARTBEAT", within_s=3.0)
        assert await signed.command(1, common.MAV_CMD_REQUEST_MESSAGE, 148) == 0
        frame = bytes(common.MAVLink_ping_message(1, 99, 0, 0).pack(signed.mav))
        signed.mav.seq = (signed.mav.seq + 1) % 256
        signed.send_raw(frame)
        await signed.wait_for("PING", lambda m: m.seq == 99, within_s=2.0)
        signed.send_raw(frame)  # the same bytes again: a replay
        await sitl.wait_until(lambda: ep.counters.old_timestamp_refused == 1, 3.0, "replay")
        stale = _signing_codec(KEY, link_id=7, timestamp=_now_stamp() - 120 * 100_000)
        signed.send_raw(bytes(_arm(1.0, FORCE).pack(stale)))
        await sitl.wait_until(lambda: ep.counters.old_timestamp_refused == 2, 3.0, "old stream")
        forged = _signing_codec(WRONG, link_id=signed.mav.signing.link_id,
                                timestamp=_now_stamp() + 10**12)
        signed.send_raw(bytes(_arm(1.0, FORCE).pack(forged)))
        await sitl.wait_until(lambda: ep.counters.bad_signature_refused == 1, 3.0, "forgery")
        assert await signed.command(1, common.MAV_CMD_REQUEST_MESSAGE, 148) == 0
        assert not sim.autopilots[0].snapshot().armed
        assert ep.counters.unsigned_refused == 0


async def test_no_key_means_no_checks(sitl: Any) -> None:
    async with sitl.sim_with_client([{"kind": "quad"}]) as (sim, client):
        hb = await client.wait_for("HEARTBEAT", within_s=3.0)
        assert not hb.get_msgbuf()[2] & common.MAVLINK_IFLAG_SIGNED
        assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196) == 0
        assert sim.endpoints[0].counters.signing_rejected == 0


@pytest.mark.realtime  # real UDP sockets and the wall clock: the attack as it would happen
async def test_unsigned_force_disarm_of_a_flying_signed_vehicle_is_refused(sitl: Any) -> None:
    async with sitl.sim_with_client(SIGNED, speedup=5.0, client_kwargs={"key": KEY}
                                    ) as (sim, gcs):  # fmt: skip
        ep = sim.endpoints[0]
        async with sitl.periodic(gcs.heartbeat, sim, 2.0):
            await sitl.arm_and_take_off(gcs, sim)
            port = sim.vehicles[0].bind_port
            async with sitl.mav_client(port) as attacker, \
                    sitl.mav_client(port, key=WRONG) as wrong:  # fmt: skip
                attacker.send(_arm(0.0, FORCE))
                attacker.send_raw(bytes(_arm(0.0, FORCE).pack(attacker.mav, force_mavlink1=True)))
                wrong.send(_arm(0.0, FORCE))
                await sitl.wait_until(lambda: ep.counters.signing_rejected >= 3, 10.0,
                                      "three refusals")
                # A signed request after the attack is answered: the attack was dealt with.
                assert await gcs.command(1, common.MAV_CMD_REQUEST_MESSAGE, 148) == 0
                assert [m for m in attacker.messages + wrong.messages
                        if m.get_type() in REPLIES] == []  # fmt: skip
            snap = sim.autopilots[0].snapshot()
            assert snap.armed and snap.position[2] > 2.0
            c = ep.counters
            assert (c.unsigned_refused, c.bad_signature_refused) == (2, 1)
            # The genuine GCS can still land it.
            nan = math.nan
            assert await gcs.command(1, common.MAV_CMD_NAV_LAND, nan, nan, nan, nan, nan, nan,
                                     nan) == 0


async def test_setup_signing_sets_a_key_only_while_disarmed(sitl: Any) -> None:
    """As PX4: a vehicle without a key takes one from SETUP_SIGNING on any link, but not while
    armed (a stranger's frame must not make a flying vehicle refuse its GCS's setpoints)."""
    async with sitl.sim_with_client([{"kind": "quad"}]) as (sim, client):
        ep = sim.endpoints[0]
        await client.wait_for("HEARTBEAT", within_s=3.0)
        setup = common.MAVLink_setup_signing_message(1, 1, list(KEY), _now_stamp())
        assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 1, FORCE) == 0
        client.send(setup)
        await sitl.sim_sleep(sim, 0.5)
        assert (ep.counters.signing_setups, ep.counters.signing_setups_refused) == (0, 1)
        mark = len(client.messages)
        heartbeat = await client.wait_for("HEARTBEAT", since=mark, within_s=3.0)
        assert not heartbeat.get_msgbuf()[2] & common.MAVLINK_IFLAG_SIGNED
        assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE) == 0
        client.send(setup)
        await sitl.sim_sleep(sim, 0.5)
        assert ep.counters.signing_setups == 1
        mark = len(client.messages)
        heartbeat = await client.wait_for("HEARTBEAT", since=mark, within_s=3.0)
        assert heartbeat.get_msgbuf()[2] & common.MAVLINK_IFLAG_SIGNED
