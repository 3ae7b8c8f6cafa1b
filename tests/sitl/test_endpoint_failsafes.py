"""Failsafes over MAVLink: offboard setpoint loss -> hold, GCS heartbeat loss -> land, and
offboard velocity/position setpoints followed (checked against telemetry)."""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import common

OFFBOARD, HOLD, POSCTL, LAND = 393216, 50593792, 196608, 100925440
VELOCITY_MASK = 2503  # MAVSDK's velocity + yaw
POSITION_MASK = 2552  # MAVSDK's position + yaw


def velocity_ned(vn: float, ve: float, vd: float) -> Any:
    return common.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, 1, VELOCITY_MASK, math.nan, math.nan, math.nan, vn, ve, vd,
        math.nan, math.nan, math.nan, 0.0, math.nan)


def position_ned(n: float, e: float, d: float) -> Any:
    return common.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, 1, POSITION_MASK, n, e, d, math.nan, math.nan, math.nan,
        math.nan, math.nan, math.nan, 0.0, math.nan)


async def test_offboard_follows_setpoints_then_holds_on_setpoint_loss(sitl: Any) -> None:
    async with sitl.sim_with_client([{"kind": "quad"}], speedup=10.0) as (sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        async with sitl.periodic(client.heartbeat, sim, 2.0):
            await sitl.arm_and_take_off(client, sim)
            current = {"msg": velocity_ned(1.0, 0.0, 0.0)}
            async with sitl.periodic(lambda: client.send(current["msg"]), sim, 20.0):
                await sitl.sim_sleep(sim, 0.5)
                assert await client.command(1, common.MAV_CMD_DO_SET_MODE, 1, 6, 0) == 0
                await client.wait_for("HEARTBEAT", lambda m: m.custom_mode == OFFBOARD, 3.0)
                await sitl.sim_sleep(sim, 4.0)
                lp = sitl.latest(client, "LOCAL_POSITION_NED")
                assert abs(lp.vx - 1.0) < 0.25 and abs(lp.vy) < 0.25, (lp.vx, lp.vy)
                # Position setpoint 2 m east of where we are now, 3 m up.
                target_n, target_e = lp.x, lp.y + 2.0
                current["msg"] = position_ned(target_n, target_e, -3.0)
                await sitl.sim_sleep(sim, 10.0)
                lp = sitl.latest(client, "LOCAL_POSITION_NED")
                assert math.hypot(lp.x - target_n, lp.y - target_e) < 0.4, (lp.x, lp.y)
                assert abs(-lp.z - 3.0) < 0.3
            # Setpoints stopped: after COM_OF_LOSS_T (1 s) the vehicle leaves OFFBOARD and holds.
            t_stop = sim.sim_time()
            hb = await client.wait_for("HEARTBEAT", lambda m: m.custom_mode != OFFBOARD, 3.0)
            assert hb.custom_mode in (HOLD, POSCTL)
            assert sim.sim_time() - t_stop < 3.0
            await sitl.sim_sleep(sim, 3.0)
            lp = sitl.latest(client, "LOCAL_POSITION_NED")
            assert math.hypot(lp.vx, lp.vy) < 0.2 and -lp.z > 2.0  # holding in the air
            assert any(m.get_type() == "STATUSTEXT" for m in client.messages)


async def test_gcs_heartbeat_loss_lands(sitl: Any) -> None:
    async with sitl.sim_with_client([{"kind": "quad"}], speedup=10.0) as (sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        async with sitl.periodic(client.heartbeat, sim, 2.0):
            await sitl.arm_and_take_off(client, sim)
        t_silent = sim.sim_time()
        hb = await client.wait_for("HEARTBEAT", lambda m: m.custom_mode == LAND, 15.0)
        assert hb is not None
        elapsed = sim.sim_time() - t_silent
        assert 8.0 < elapsed < 14.0, elapsed  # COM_DL_LOSS_T = 10 s
        await sitl.wait_until(lambda: not sim.autopilots[0].snapshot().armed, 8.0,
                              "landed and auto-disarmed")
        assert sim.autopilots[0].snapshot().position[2] < 0.3


async def test_rover_follows_offboard_velocity(sitl: Any) -> None:
    rover = [{"kind": "rover", "profile": "fast_rover"}]
    async with sitl.sim_with_client(rover, speedup=10.0) as (sim, client):
        hb = await client.wait_for("HEARTBEAT", within_s=3.0)
        assert hb.type == 10
        async with sitl.periodic(client.heartbeat, sim, 2.0):
            await sitl.wait_until(lambda: (m := sitl.latest(client, "SYS_STATUS")) is not None
                                  and bool(m.onboard_control_sensors_health & 0x10000000),
                                  5.0, "ready")
            assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
            async with sitl.periodic(lambda: client.send(velocity_ned(0.0, 1.0, 0.0)), sim, 20.0):
                await sitl.sim_sleep(sim, 0.5)
                assert await client.command(1, common.MAV_CMD_DO_SET_MODE, 1, 6, 0) == 0
                await sitl.sim_sleep(sim, 6.0)
                lp = sitl.latest(client, "LOCAL_POSITION_NED")
                assert abs(lp.vy - 1.0) < 0.2 and abs(lp.vx) < 0.2, (lp.vx, lp.vy)
