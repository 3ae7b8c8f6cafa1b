"""Garbage on a vehicle's port never crashes or stalls it: counted and ignored."""

from __future__ import annotations

import asyncio
import math
import random
from typing import Any

from build_under_test import needs_plain
from pymavlink.dialects.v20 import common

QUAD = [{"kind": "quad"}]


def _valid_frame(msg: Any, sysid: int = 255) -> bytes:
    mav = common.MAVLink(None, sysid, 190)
    return bytes(msg.pack(mav))


async def test_random_bytes_truncated_frames_bad_crc_and_absurd_values(sitl: Any) -> None:
    rng = random.Random(1234)
    async with sitl.sim_with_client(QUAD, speedup=10.0) as (sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        ep = sim.endpoints[0]
        for _ in range(300):  # random datagrams, some starting with the MAVLink 2 magic
            n = rng.randrange(1, 300)
            data = bytes(rng.randrange(256) for _ in range(n))
            if rng.random() < 0.5:
                data = b"\xfd" + data
            client.send_raw(data)
            await asyncio.sleep(0.001)  # pace the burst: the socket buffer must not overflow
        frame = _valid_frame(common.MAVLink_command_long_message(
            1, 1, common.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
        client.send_raw(frame[: len(frame) // 2])  # truncated
        bad_crc = bytearray(frame)
        bad_crc[-1] ^= 0xFF
        client.send_raw(bytes(bad_crc))
        # valid frames with absurd content
        nan = math.nan
        client.send(common.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 0, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan))
        client.send(common.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 77, 2503, 0, 0, 0, 1, 1, 1, 0, 0, 0, 0, 0))
        client.send(common.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 2503, 0, 0, 0, 1e30, 0, 0, 0, 0, 0, 0, 0))
        client.send(common.MAVLink_command_long_message(
            1, 1, common.MAV_CMD_DO_SET_MODE, 0, 1, 1e9, -5, nan, nan, nan, nan))
        client.send(common.MAVLink_set_mode_message(1, 1, 0xFFFFFFFF))
        client.send(common.MAVLink_command_long_message(
            1, 1, common.MAV_CMD_NAV_TAKEOFF, 0, nan, nan, nan, nan, nan, nan, math.inf))
        client.send(common.MAVLink_param_set_message(1, 1, b"\xff\xfe\x00", nan, 200))
        client.send(common.MAVLink_param_request_read_message(1, 1, b"", 32000))
        client.send(common.MAVLink_manual_control_message(1, 32767, -32768, 5000, 0, 0))
        client.send(common.MAVLink_command_int_message(
            1, 1, 250, common.MAV_CMD_NAV_TAKEOFF, 0, 0, nan, nan, nan, nan, 2**31 - 1, 0, nan))
        # The endpoint still answers promptly afterwards.
        await asyncio.sleep(0.1)
        ack = await client.command(1, common.MAV_CMD_REQUEST_MESSAGE, 148)
        assert ack == 0
        hb_before = client.count("HEARTBEAT")
        await sitl.wait_until(lambda: client.count("HEARTBEAT") > hb_before, 3.0, "heartbeat")
        c = ep.counters
        assert c.bad_data > 10
        assert c.bad_setpoints == 3
        assert c.bad_manual_control == 1
        assert c.handler_errors == 0  # nothing reached a handler that could not cope
        snap = sim.autopilots[0].snapshot()
        assert not snap.armed
        assert all(math.isfinite(v) for v in snap.position)
        assert sim.autopilots[0].params.get("MIS_TAKEOFF_ALT") == 2.5


async def test_frames_split_across_datagrams_and_batched_in_one(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD, speedup=10.0) as (_sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        a = _valid_frame(common.MAVLink_ping_message(1, 101, 0, 0))
        b = _valid_frame(common.MAVLink_ping_message(2, 102, 0, 0))
        client.send_raw(a + b)  # two frames in one datagram
        await client.wait_for("PING", lambda m: m.seq == 102, within_s=2.0)
        c = _valid_frame(common.MAVLink_ping_message(3, 103, 0, 0))
        client.send_raw(c[:5])
        client.send_raw(c[5:])  # one frame split across two datagrams
        await client.wait_for("PING", lambda m: m.seq == 103, within_s=2.0)
        assert {m.seq for m in client.messages if m.get_type() == "PING"} >= {101, 102, 103}


@needs_plain("sitl.autopilot.vehicle")
async def test_a_failing_handler_is_caught_and_counted(sitl: Any) -> None:
    """A handler that raises (here: an autopilot method replaced by one that fails, a fault a
    real peer cannot provoke) must not kill the endpoint."""
    async with sitl.sim_with_client(QUAD, speedup=10.0) as (sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        autopilot = sim.autopilots[0]

        def broken(now_s: float) -> None:
            raise RuntimeError("boom")

        autopilot.on_gcs_heartbeat = broken  # type: ignore[method-assign]
        client.heartbeat()
        client.heartbeat()
        await sitl.wait_until(lambda: sim.endpoints[0].counters.handler_errors == 2, 3.0,
                              "handler errors counted")
        assert await client.command(1, common.MAV_CMD_REQUEST_MESSAGE, 148) == 0


async def test_garbage_sender_gets_no_telemetry_until_it_speaks_mavlink(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD, speedup=10.0) as (sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        async with sitl.mav_client(sim.vehicles[0].bind_port) as noise:
            for i in range(20):
                noise.send_raw(bytes([0xFD, 9, 0, 0, i]) + b"junk" * 3)
            await sitl.sim_sleep(sim, 3.0)
            assert noise.raw_datagrams == 0
            noise.heartbeat()
            await noise.wait_for("HEARTBEAT", within_s=3.0)
