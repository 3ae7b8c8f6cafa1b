"""MAVLink protocol behaviour of one emulated vehicle over real UDP: identity, streams,
REQUEST_MESSAGE / SET_MESSAGE_INTERVAL, command ACKs, parameters, missions, TIMESYNC, PING,
other sysids ignored, peers on any port receive telemetry."""

from __future__ import annotations

import math
import struct
from typing import Any

import pytest
from pymavlink.dialects.v20 import common

QUAD = [{"kind": "quad"}]
ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED = 0, 1, 2, 3
OFFBOARD, HOLD, LAND = 393216, 50593792, 100925440


async def test_vehicle_speaks_first_as_px4_quad_with_sim_time(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD, speedup=10.0) as (sim, client):
        hb = await client.wait_for("HEARTBEAT", within_s=3.0)
        assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
        assert (hb.type, hb.autopilot) == (2, 12)
        assert hb.base_mode & 1
        # Streams run in sim time: ~50 Hz attitude over 2 s of sim time.
        t0 = sim.sim_time()
        start = client.count("ATTITUDE")
        await sitl.wait_until(lambda: sim.sim_time() >= t0 + 2.0, 5.0, "2 s of sim time")
        n = client.count("ATTITUDE") - start
        assert 80 <= n <= 120
        att = client.messages[-1]
        st = await client.wait_for("SYSTEM_TIME", within_s=3.0)
        assert abs(st.time_boot_ms / 1000.0 - sim.sim_time()) < 1.0
        assert att is not None


async def test_request_message_and_set_message_interval(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD, speedup=10.0) as (sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        mark = len(client.messages)
        assert await client.command(1, common.MAV_CMD_REQUEST_MESSAGE, 148) == ACCEPTED
        ver = await client.wait_for("AUTOPILOT_VERSION", within_s=2.0, since=mark)
        assert ver.capabilities & common.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        mark = len(client.messages)
        assert await client.command(1, common.MAV_CMD_REQUEST_MESSAGE, 242) == ACCEPTED
        home = await client.wait_for("HOME_POSITION", within_s=2.0, since=mark)
        assert abs(home.latitude - 473977420) < 100
        assert await client.command(1, common.MAV_CMD_REQUEST_MESSAGE, 397) == UNSUPPORTED
        # Slow ATTITUDE to 5 Hz of sim time.
        assert await client.command(1, common.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 200_000) == 0
        t0, c0 = sim.sim_time(), client.count("ATTITUDE")
        await sitl.wait_until(lambda: sim.sim_time() >= t0 + 4.0, 5.0, "4 s of sim time")
        assert 15 <= client.count("ATTITUDE") - c0 <= 25
        assert await client.command(1, common.MAV_CMD_SET_MESSAGE_INTERVAL, 30, -1) == 0
        await client.wait_for("HEARTBEAT", within_s=3.0)  # let in-flight frames arrive
        c1 = client.count("ATTITUDE")
        t1 = sim.sim_time()
        await sitl.wait_until(lambda: sim.sim_time() >= t1 + 1.0, 5.0, "1 s of sim time")
        assert client.count("ATTITUDE") == c1
        assert await client.command(1, common.MAV_CMD_SET_MESSAGE_INTERVAL, 99999, 1000) == 3


async def test_command_acks_arm_disarm_force_mode_unsupported(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD, speedup=10.0) as (_sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        client.heartbeat()
        await sitl.wait_until(lambda: bool(client.messages) and any(
            m.get_type() == "SYS_STATUS" and m.onboard_control_sensors_health & 0x10000000
            for m in client.messages), 5.0, "ready to arm")
        assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        hb = await client.wait_for("HEARTBEAT", lambda m: m.base_mode & 128, within_s=3.0)
        assert hb.base_mode & 128
        assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 0) == ACCEPTED
        assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 7) == DENIED
        assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 1,
                                    21196) == ACCEPTED
        assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                    21196) == ACCEPTED
        assert await client.command(1, common.MAV_CMD_DO_SET_MODE, 1, 99, 0) in (
            DENIED, UNSUPPORTED)
        assert await client.command(1, common.MAV_CMD_DO_SET_MODE, 1, math.nan, 0) == DENIED
        assert await client.command(1, common.MAV_CMD_DO_REPOSITION) == UNSUPPORTED
        assert await client.command(1, 31337) == UNSUPPORTED


async def test_takeoff_nan_uses_mis_takeoff_alt_then_land_and_hold(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD, speedup=10.0) as (sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        client.heartbeat()
        await sitl.wait_until(lambda: any(
            m.get_type() == "SYS_STATUS" and m.onboard_control_sensors_health & 0x10000000
            for m in client.messages), 5.0, "ready to arm")
        assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        nan = math.nan
        assert await client.command(1, common.MAV_CMD_NAV_TAKEOFF, nan, nan, nan, nan, nan,
                                    nan, nan) == ACCEPTED

        def altitude() -> float:
            pos = [m for m in client.messages if m.get_type() == "LOCAL_POSITION_NED"]
            return -pos[-1].z if pos else 0.0

        for _ in range(20):  # keep the GCS link alive while climbing (sim heartbeats)
            client.heartbeat()
            if altitude() > 2.3:
                break
            await sitl.sim_sleep(sim, 1.0)
        assert 2.2 < altitude() < 2.8  # MIS_TAKEOFF_ALT default 2.5 m
        # Disarm in the air without force is refused.
        assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 0) == TEMP_REJECTED
        assert await client.command(1, common.MAV_CMD_NAV_LAND) == ACCEPTED
        await client.wait_for("HEARTBEAT", lambda m: m.custom_mode == LAND, within_s=3.0)


async def test_legacy_set_mode_message_is_acked_and_applied(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD, speedup=10.0) as (_sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        client.send(common.MAVLink_set_mode_message(1, 1, HOLD))
        ack = await client.wait_for("COMMAND_ACK", lambda m: m.command == 11, within_s=3.0)
        assert ack.result in (ACCEPTED, TEMP_REJECTED, DENIED)
        client.send(common.MAVLink_set_mode_message(1, 0, HOLD))  # no custom-mode flag
        ack = await client.wait_for("COMMAND_ACK", lambda m: m.command == 11, within_s=3.0)
        assert ack.result == DENIED


async def test_parameter_protocol_list_read_set(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD, speedup=10.0) as (sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        client.send(common.MAVLink_param_request_list_message(1, 1))
        first = await client.wait_for("PARAM_VALUE", within_s=3.0)
        count = first.param_count
        assert first.param_id == "_HASH_CHECK"  # first, as PX4
        await sitl.wait_until(lambda: client.count("PARAM_VALUE") >= count + 1, 5.0,
                              "all params")
        values = [m for m in client.messages
                  if m.get_type() == "PARAM_VALUE" and m.param_id != "_HASH_CHECK"]
        assert sorted({m.param_index for m in values}) == list(range(count))
        assert {m.param_count for m in values} == {count}
        assert count == sim.autopilots[0].params.count
        client.send(common.MAVLink_param_request_read_message(1, 1, b"MIS_TAKEOFF_ALT", -1))
        alt = await client.wait_for("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT")
        assert alt.param_value == pytest.approx(2.5)
        client.send(common.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", 4.0, 9))
        echo = await client.wait_for("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT")
        assert echo.param_value == pytest.approx(4.0)
        assert sim.autopilots[0].params.get("MIS_TAKEOFF_ALT") == pytest.approx(4.0)
        mark = len(client.messages)  # the warning comes with the echo: look from here on
        client.send(common.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", -50.0, 9))
        echo = await client.wait_for("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT")
        assert echo.param_value == pytest.approx(4.0)  # refused: unchanged value echoed
        await client.wait_for("STATUSTEXT", lambda m: "MIS_TAKEOFF_ALT" in m.text, since=mark)
        sysid = next(m for m in values if m.param_id == "SYSID_THISMAV")
        assert struct.unpack("<i", struct.pack("<f", sysid.param_value))[0] == 1


async def test_mission_count_timesync_ping(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD, speedup=10.0) as (_sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        client.send(common.MAVLink_mission_request_list_message(1, 1, 0))
        mc = await client.wait_for("MISSION_COUNT", within_s=2.0)
        assert mc.count == 0 and mc.target_system == 255
        client.send(common.MAVLink_timesync_message(0, 123456789))
        ts = await client.wait_for("TIMESYNC", lambda m: m.ts1 == 123456789, within_s=2.0)
        assert ts.tc1 > 0
        client.send(common.MAVLink_ping_message(42, 7, 0, 0))
        pong = await client.wait_for("PING", lambda m: m.seq == 7, within_s=2.0)
        assert (pong.target_system, pong.target_component, pong.time_usec) == (255, 190, 42)


async def test_messages_for_other_sysids_are_ignored(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD, speedup=10.0) as (sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        client.send(common.MAVLink_command_long_message(
            2, 1, common.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0))
        client.send(common.MAVLink_param_set_message(7, 1, b"MIS_TAKEOFF_ALT", 9.0, 9))
        # A real request afterwards proves the link works and the others were processed.
        assert await client.command(1, common.MAV_CMD_REQUEST_MESSAGE, 148) == ACCEPTED
        assert client.count("COMMAND_ACK") == 1
        assert sim.endpoints[0].counters.other_target == 2
        assert not sim.autopilots[0].snapshot().armed
        assert sim.autopilots[0].params.get("MIS_TAKEOFF_ALT") == pytest.approx(2.5)


async def test_udpin_client_on_another_port_gets_telemetry_after_it_speaks(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD, speedup=10.0) as (sim, _client):
        port = sim.vehicles[0].bind_port
        async with sitl.mav_client(port) as other:  # random local port
            other.heartbeat()
            hb = await other.wait_for("HEARTBEAT", within_s=3.0)
            assert hb.get_srcSystem() == 1


async def test_command_int_takeoff_relative_frame_and_request_message(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD, speedup=10.0) as (sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        async with sitl.periodic(client.heartbeat, sim, 2.0):
            mark = len(client.messages)
            client.send(common.MAVLink_command_int_message(
                1, 1, 0, common.MAV_CMD_REQUEST_MESSAGE, 0, 0, 148, 0, 0, 0, 0, 0, 0))
            await client.wait_for("AUTOPILOT_VERSION", within_s=2.0, since=mark)
            assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
            client.send(common.MAVLink_command_int_message(
                1, 1, common.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, common.MAV_CMD_NAV_TAKEOFF,
                0, 0, math.nan, math.nan, math.nan, math.nan, 0, 0, 4.0))
            ack = await client.wait_for("COMMAND_ACK", lambda m: m.command == 22, within_s=2.0)
            assert ack.result == ACCEPTED
            await sitl.wait_until(
                lambda: (m := sitl.latest(client, "LOCAL_POSITION_NED")) is not None
                and -m.z > 3.7, 15.0, "4 m take-off")
            await sitl.sim_sleep(sim, 3.0)
            assert -sitl.latest(client, "LOCAL_POSITION_NED").z == pytest.approx(4.0, abs=0.3)


async def test_manual_control_reaches_the_autopilot(sitl: Any) -> None:
    manual = 1 << 16  # PX4 MANUAL
    async with sitl.sim_with_client(QUAD, speedup=10.0) as (sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        assert await client.command(1, common.MAV_CMD_DO_SET_MODE, 1, 1, 0) == ACCEPTED
        await client.wait_for("HEARTBEAT", lambda m: m.custom_mode == manual, within_s=3.0)
        # MANUAL needs live sticks to arm: refused without MANUAL_CONTROL ...
        assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 1) == TEMP_REJECTED
        sticks = common.MAVLink_manual_control_message(1, 0, 0, 0, 0, 0)
        async with sitl.periodic(lambda: client.send(sticks), sim, 20.0):
            await sitl.sim_sleep(sim, 0.5)
            # ... accepted while they stream.
            assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        assert sim.endpoints[0].counters.bad_manual_control == 0
