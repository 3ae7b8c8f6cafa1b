"""AUTO.MISSION, AUTO.RTL and the geofence failsafe on the emulator, in lockstep: uploaded
missions flown to completion by a quad and a rover (MISSION_ITEM_REACHED for every item, the
quad lands and disarms, the rover stops), loiter time, return to launch, fence breaches."""

from __future__ import annotations

import math
from typing import Any

from mission_client import item, no_position_item, square, upload
from pymavlink.dialects.v20 import common

ACCEPTED, DENIED = 0, 2
MISSION_MODE = (1, 4, 4)  # DO_SET_MODE: custom mode enabled, AUTO, MISSION
HOLD_MODE = (4 << 16) | (3 << 24)
RTL_MODE = (4 << 16) | (5 << 24)
MISSION = (4 << 16) | (4 << 24)
READY_TO_ARM = 0x10000000


def reached(client: Any) -> list[int]:
    return sorted({m.seq for m in client.messages if m.get_type() == "MISSION_ITEM_REACHED"})


def positions(client: Any) -> list[tuple[float, float, float]]:
    """(east, north, up) of every LOCAL_POSITION_NED received."""
    return [(m.y, m.x, -m.z) for m in client.messages if m.get_type() == "LOCAL_POSITION_NED"]


def closest(client: Any, east: float, north: float) -> float:
    return min(math.hypot(e - east, n - north) for e, n, _ in positions(client))


async def arm_in_mission_mode(sitl: Any, client: Any) -> None:
    await sitl.wait_until(lambda: (m := sitl.latest(client, "SYS_STATUS")) is not None
                          and bool(m.onboard_control_sensors_health & READY_TO_ARM), 5.0,
                          "ready to arm")
    assert await client.command(1, common.MAV_CMD_DO_SET_MODE, *MISSION_MODE) == ACCEPTED
    assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED


async def test_quad_flies_four_waypoints_and_lands(sitl: Any) -> None:
    async with sitl.sim_with_client([{"kind": "quad"}]) as (sim, client):
        await client.wait_for("HEARTBEAT")
        land = no_position_item(4, common.MAV_CMD_NAV_LAND,
                                frame=common.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
        ack, _ = await upload(client, [*square(sim, 4.0, 3.0, radius=0.4), land])
        assert ack.type == ACCEPTED
        async with sitl.periodic(client.heartbeat, sim, 2.0):
            await arm_in_mission_mode(sitl, client)
            await sitl.wait_until(lambda: not sim.autopilots[0].armed, 60.0,
                                  "the mission to end with a landing and a disarm")
        assert reached(client) == [0, 1, 2, 3, 4]
        for east, north in ((4, 0), (4, 4), (0, 4), (0, 0)):
            assert closest(client, east, north) < 0.4 + 0.1  # within the acceptance radius
        assert max(u for _, _, u in positions(client)) < 3.5
        last = await client.wait_for("MISSION_CURRENT")
        assert (last.seq, last.mission_state) == (4, common.MISSION_STATE_COMPLETE)
        assert sim.autopilots[0].snapshot().position[2] == 0.0
        texts = [m.text for m in client.messages if m.get_type() == "STATUSTEXT"]
        assert "Auto-disarmed after landing" in texts


async def test_rover_drives_four_waypoints_and_stops(sitl: Any) -> None:
    async with sitl.sim_with_client([{"kind": "rover"}]) as (sim, client):
        await client.wait_for("HEARTBEAT")
        ack, _ = await upload(client, square(sim, 3.0, 0.0))
        assert ack.type == ACCEPTED
        async with sitl.periodic(client.heartbeat, sim, 2.0):
            await arm_in_mission_mode(sitl, client)
            await sitl.wait_until(lambda: reached(client) == [0, 1, 2, 3], 120.0,
                                  "every waypoint reached")
            await sitl.sim_sleep(sim, 3.0)
        for east, north in ((3, 0), (3, 3), (0, 3), (0, 0)):
            # A rover takes every waypoint within NAV_ACC_RAD (0.5 m on a rover).
            assert closest(client, east, north) < 0.5 + 0.05
        snap = sim.autopilots[0].snapshot()
        assert math.hypot(*snap.velocity[:2]) < 0.02  # stopped
        assert snap.armed and snap.mode_name == "AUTO.MISSION"  # a rover does not disarm
        status = await client.wait_for("MISSION_CURRENT")
        assert status.mission_state == common.MISSION_STATE_COMPLETE


async def test_loiter_time_then_return_to_launch_lands_at_home(sitl: Any) -> None:
    async with sitl.sim_with_client([{"kind": "quad"}]) as (sim, client):
        await client.wait_for("HEARTBEAT")
        sim.autopilots[0].params.set("RTL_RETURN_ALT", 4.0)
        items = [
            no_position_item(0, common.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan),
                             frame=common.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT),
            item(sim, 1, 3.0, 2.0, 2.5, command=common.MAV_CMD_NAV_LOITER_TIME,
                 params=(4.0, 0, 0, 0)),
            no_position_item(2, common.MAV_CMD_NAV_RETURN_TO_LAUNCH),
        ]
        items[0].z = 2.0
        ack, _ = await upload(client, items)
        assert ack.type == ACCEPTED
        async with sitl.periodic(client.heartbeat, sim, 2.0):
            await arm_in_mission_mode(sitl, client)
            first = await client.wait_for("MISSION_ITEM_REACHED", lambda m: m.seq == 1,
                                          within_s=60.0)
            assert first is not None
            await sitl.wait_until(lambda: not sim.autopilots[0].armed, 60.0, "landed at home")
        ups = [u for _, _, u in positions(client)]
        assert 3.7 < max(ups) < 4.3  # the return climbed to RTL_RETURN_ALT
        snap = sim.autopilots[0].snapshot()
        assert math.hypot(snap.position[0], snap.position[1]) < 0.6  # landed at home
        assert reached(client) == [0, 1, 2]


async def test_rtl_mode_returns_a_quad_and_is_refused_on_the_ground(sitl: Any) -> None:
    async with sitl.sim_with_client([{"kind": "quad"}]) as (sim, client):
        await client.wait_for("HEARTBEAT")
        assert await client.command(1, common.MAV_CMD_DO_SET_MODE, 1, 4, 5) == DENIED
        async with sitl.periodic(client.heartbeat, sim, 2.0):
            await sitl.arm_and_take_off(client, sim)
            assert await client.command(1, common.MAV_CMD_DO_SET_MODE, 1, 4, 5) == ACCEPTED
            await client.wait_for("HEARTBEAT", lambda m: m.custom_mode == RTL_MODE)
            await sitl.wait_until(lambda: not sim.autopilots[0].armed, 60.0, "a return")
        assert sim.autopilots[0].snapshot().mode_name == "AUTO.LOITER"  # ready to arm again


def fence_square(sim: Any, half: float) -> list[Any]:
    corners = [(-half, -half), (half, -half), (half, half), (-half, half)]
    return [item(sim, i, e, n, 0.0, command=common.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                 params=(4, 0, 0, 0), frame=common.MAV_FRAME_GLOBAL_INT,
                 mission_type=common.MAV_MISSION_TYPE_FENCE) for i, (e, n) in enumerate(corners)]


async def test_fence_breach_holds_by_default_as_px4(sitl: Any) -> None:
    async with sitl.sim_with_client([{"kind": "quad"}]) as (sim, client):
        await client.wait_for("HEARTBEAT")
        ack, _ = await upload(client, fence_square(sim, 3.0), common.MAV_MISSION_TYPE_FENCE)
        assert ack.type == ACCEPTED
        # Beyond the fence (with a radius: NAV_ACC_RAD, PX4's 10 m, would take it from here).
        ack, _ = await upload(client, [item(sim, 0, 8.0, 0.0, 2.5, params=(0, 0.5, 0, 0))])
        assert ack.type == ACCEPTED
        assert sim.autopilots[0].params.get("GF_ACTION") == 2  # PX4's default: hold
        async with sitl.periodic(client.heartbeat, sim, 2.0):
            await arm_in_mission_mode(sitl, client)
            hb = await client.wait_for("HEARTBEAT", lambda m: m.custom_mode == HOLD_MODE,
                                       within_s=60.0)
            assert hb is not None
            await sitl.sim_sleep(sim, 5.0)
        note = next(m for m in client.messages if m.get_type() == "STATUSTEXT"
                    and "geofence" in m.text)
        assert note.severity == common.MAV_SEVERITY_CRITICAL
        east = sim.autopilots[0].snapshot().position[0]
        assert 2.5 < east < 4.5  # held where it crossed the fence, far short of the waypoint
        assert reached(client) == []


async def test_fence_breach_with_return_action_and_arming_outside_refused(sitl: Any) -> None:
    async with sitl.sim_with_client([{"kind": "rover", "position_enu_m": [5.0, 0.0, 0.0]}]) \
            as (sim, client):
        await client.wait_for("HEARTBEAT")
        ack, _ = await upload(client, fence_square(sim, 3.0), common.MAV_MISSION_TYPE_FENCE)
        assert ack.type == ACCEPTED
        async with sitl.periodic(client.heartbeat, sim, 2.0):
            await sitl.sim_sleep(sim, 0.5)
            assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 1) == DENIED
            note = await client.wait_for("STATUSTEXT", lambda m: "geofence" in m.text)
            assert "outside" in note.text
        mark = len(client.messages)
        client.send(common.MAVLink_mission_clear_all_message(1, 1, common.MAV_MISSION_TYPE_FENCE))
        await client.wait_for("MISSION_ACK", since=mark)
        # The GF_MAX_HOR_DIST limit with the return action: out 2 m from home, then back.
        table = sim.autopilots[0].params
        table.set("GF_MAX_HOR_DIST", 2.0)
        table.set("GF_ACTION", 3)
        ack, _ = await upload(client, [item(sim, 0, 9.0, 0.0, 0.0)])
        async with sitl.periodic(client.heartbeat, sim, 2.0):
            await arm_in_mission_mode(sitl, client)
            await client.wait_for("HEARTBEAT", lambda m: m.custom_mode == RTL_MODE,
                                  within_s=60.0)
            await sitl.wait_until(lambda: math.hypot(
                sim.autopilots[0].snapshot().position[0] - 5.0,
                sim.autopilots[0].snapshot().position[1]) < 0.6, 60.0, "back home")
        assert max(e for e, _, _ in positions(client)) < 7.3


async def test_mission_started_in_flight_goes_on_from_where_the_quad_is(sitl: Any) -> None:
    async with sitl.sim_with_client([{"kind": "quad"}]) as (sim, client):
        await client.wait_for("HEARTBEAT")
        async with sitl.periodic(client.heartbeat, sim, 2.0):
            await sitl.arm_and_take_off(client, sim)
            ack, _ = await upload(client, [item(sim, 0, 2.0, 0.0, 2.5, params=(2.0, 0.3, 0, 0)),
                                           item(sim, 1, 2.0, 2.0, 2.5, params=(0, 0.3, 0, 0))])
            assert ack.type == ACCEPTED
            assert await client.command(1, common.MAV_CMD_MISSION_START, 0, 1) == ACCEPTED
            await client.wait_for("HEARTBEAT", lambda m: m.custom_mode == MISSION)
            await client.wait_for("MISSION_ITEM_REACHED", lambda m: m.seq == 0, within_s=30.0)
            t_reached = sim.sim_time()
            arrived = next(m.time_boot_ms / 1000.0 for m in client.messages
                           if m.get_type() == "LOCAL_POSITION_NED"
                           and math.hypot(m.y - 2.0, m.x) < 0.3)
            assert 1.9 < t_reached - arrived < 2.5  # held param1 = 2 s there first
            await client.wait_for("MISSION_ITEM_REACHED", lambda m: m.seq == 1, within_s=30.0)
            await sitl.sim_sleep(sim, 2.0)
        e, n, u = sim.autopilots[0].snapshot().position
        assert math.hypot(e - 2.0, n - 2.0) < 0.3 and abs(u - 2.5) < 0.3  # holds the last point
