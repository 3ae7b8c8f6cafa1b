"""The mission protocol of the emulator, PX4's semantics, over the lockstep in-memory UDP: uploads
and downloads of missions, fences and rally points, every error answer, retries and the
timeout, the float (MISSION_ITEM) encoding, clear, set current and MISSION_CURRENT."""

from __future__ import annotations

import math
from typing import Any

from mission_client import download, item, no_position_item, square, upload
from pymavlink.dialects.v20 import common

QUAD = [{"kind": "quad"}]
ACCEPTED = common.MAV_MISSION_ACCEPTED
ERROR = common.MAV_MISSION_ERROR
FENCE, RALLY = common.MAV_MISSION_TYPE_FENCE, common.MAV_MISSION_TYPE_RALLY
POLY_IN = common.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
CIRCLE_OUT = common.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION


async def test_mission_upload_requests_each_item_in_order_then_download_returns_it(
        sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD) as (sim, client):
        await client.wait_for("HEARTBEAT")
        items = [*square(sim, 4.0, 3.0), no_position_item(
            4, common.MAV_CMD_NAV_LAND, frame=common.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)]
        ack, requested = await upload(client, items)
        assert (ack.type, ack.mission_type, ack.target_system) == (ACCEPTED, 0, 255)
        assert requested == [0, 1, 2, 3, 4]
        assert [m.get_type() for m in client.messages if m.get_type().startswith(
            "MISSION_REQUEST")] == ["MISSION_REQUEST_INT"] * 5
        back = await download(client)
        assert [(m.seq, m.command, m.frame, m.x, m.y, m.z) for m in back] == [
            (m.seq, m.command, m.frame, m.x, m.y, m.z) for m in items]
        assert [m.current for m in back] == [1, 0, 0, 0, 0]  # item 0 is the current one
        status = await client.wait_for("MISSION_CURRENT", lambda m: m.total == 5)
        assert status.seq == 0 and status.mission_state == common.MISSION_STATE_NOT_STARTED
        assert len(sim.autopilots[0]._mission.plan.items) == 5


async def test_fence_and_rally_round_trip_and_clear_all(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD) as (sim, client):
        await client.wait_for("HEARTBEAT")
        corners = [(-5, -5), (5, -5), (5, 5), (-5, 5)]
        fence = [item(sim, i, e, n, 0.0, command=POLY_IN, params=(4, 0, 0, 0),
                      frame=common.MAV_FRAME_GLOBAL_INT, mission_type=FENCE)
                 for i, (e, n) in enumerate(corners)]
        fence.append(item(sim, 4, 2.0, 2.0, 0.0, command=CIRCLE_OUT, params=(1.0, 0, 0, 0),
                          frame=common.MAV_FRAME_GLOBAL_INT, mission_type=FENCE))
        ack, _ = await upload(client, fence, FENCE)
        assert (ack.type, ack.mission_type) == (ACCEPTED, FENCE)
        zones = sim.autopilots[0]._fence.zones
        assert [z.inclusion for z in zones] == [True, False]
        assert zones[0].contains(0.0, 0.0) and not zones[0].contains(6.0, 0.0)
        rally = [item(sim, 0, 1.0, 1.0, 5.0, command=common.MAV_CMD_NAV_RALLY_POINT,
                      mission_type=RALLY)]
        ack, _ = await upload(client, rally, RALLY)
        assert (ack.type, ack.mission_type) == (ACCEPTED, RALLY)
        assert len(await download(client, FENCE)) == 5
        assert [m.command for m in await download(client, RALLY)] == [
            common.MAV_CMD_NAV_RALLY_POINT]
        mark = len(client.messages)
        client.send(common.MAVLink_mission_clear_all_message(1, 1, common.MAV_MISSION_TYPE_ALL))
        ack = await client.wait_for("MISSION_ACK", since=mark)
        assert (ack.type, ack.mission_type) == (ACCEPTED, common.MAV_MISSION_TYPE_ALL)
        for kind in (0, FENCE, RALLY):
            assert await download(client, kind) == []
        assert sim.autopilots[0]._fence.zones == ()


async def test_capacity_frame_command_and_param_errors_end_the_transfer(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD) as (sim, client):
        await client.wait_for("HEARTBEAT")
        for kind, too_many in ((0, 501), (FENCE, 65), (RALLY, 33)):
            mark = len(client.messages)
            client.send(common.MAVLink_mission_count_message(1, 1, too_many, kind))
            ack = await client.wait_for("MISSION_ACK", since=mark)
            assert (ack.type, ack.mission_type) == (common.MAV_MISSION_NO_SPACE, kind)
        local = item(sim, 0, 1, 1, 2, frame=common.MAV_FRAME_LOCAL_NED)
        servo = no_position_item(0, common.MAV_CMD_DO_SET_SERVO, (1, 1500, 0, 0))
        roi = no_position_item(0, common.MAV_CMD_DO_SET_ROI, (3, 0, 0, 0))
        fence_in_mission = item(sim, 0, 1, 1, 0, command=POLY_IN, params=(4, 0, 0, 0))
        for bad, result in ((local, common.MAV_MISSION_UNSUPPORTED_FRAME),
                            (servo, common.MAV_MISSION_UNSUPPORTED),
                            (roi, common.MAV_MISSION_INVALID_PARAM1),
                            (fence_in_mission, ERROR)):
            ack, requested = await upload(client, [bad, *square(sim, 2.0, 2.0)][:2])
            assert (ack.type, requested) == (result, [0]), bad
        two_vertices = [item(sim, i, i, 0, 0, command=POLY_IN, params=(2, 0, 0, 0),
                             frame=common.MAV_FRAME_GLOBAL_INT, mission_type=FENCE)
                        for i in range(2)]
        ack, _ = await upload(client, two_vertices, FENCE)
        assert ack.type == ERROR
        # Each error left the manager idle and stored nothing: a good upload goes through.
        assert sim.endpoints[0].missions.stored[0] == []
        ack, _ = await upload(client, square(sim, 2.0, 2.0))
        assert ack.type == ACCEPTED


async def test_item_of_another_type_and_count_while_busy_are_errors(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD) as (sim, client):
        await client.wait_for("HEARTBEAT")
        mark = len(client.messages)
        client.send(common.MAVLink_mission_count_message(1, 1, 2, 0))
        await client.wait_for("MISSION_REQUEST_INT", since=mark)
        async with sitl.mav_client(sim.vehicles[0].bind_port, sysid=254) as other:
            other.send(common.MAVLink_mission_count_message(1, 1, 3, 0))
            ack = await other.wait_for("MISSION_ACK")
            assert (ack.type, ack.target_system) == (ERROR, 254)  # busy with another GCS
        mark = len(client.messages)
        client.send(item(sim, 0, 1, 1, 2, mission_type=RALLY))
        ack = await client.wait_for("MISSION_ACK", since=mark)
        assert ack.type == ERROR


async def test_out_of_sequence_item_is_ignored_and_the_request_repeated(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD) as (sim, client):
        await client.wait_for("HEARTBEAT")
        items = square(sim, 3.0, 2.0)
        mark = len(client.messages)
        client.send(common.MAVLink_mission_count_message(1, 1, 4, 0))
        first = await client.wait_for("MISSION_REQUEST_INT", since=mark)
        assert first.seq == 0
        t0 = sim.sim_time()
        mark = len(client.messages)
        client.send(items[2])  # not the one asked for
        again = await client.wait_for("MISSION_REQUEST_INT", since=mark)
        assert again.seq == 0 and 0.2 <= sim.sim_time() - t0 <= 0.4  # PX4's 250 ms retry
        assert client.count("MISSION_ACK") == 0
        ack, requested = await upload(client, items)  # the count again restarts it cleanly
        assert ack.type == ACCEPTED and requested == [0, 1, 2, 3]


async def test_silent_peer_gets_retries_then_operation_timeout_without_ack(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD) as (sim, client):
        await client.wait_for("HEARTBEAT")
        mark = len(client.messages)
        client.send(common.MAVLink_mission_count_message(1, 1, 3, 0))
        note = await client.wait_for("STATUSTEXT", lambda m: "Operation timeout" in m.text,
                                     within_s=10.0, since=mark)
        requests = [m for m in client.messages[mark:client.messages.index(note)]
                    if m.get_type() == "MISSION_REQUEST_INT"]
        assert all(m.seq == 0 for m in requests)
        assert 15 <= len(requests) <= 21  # one per ~250 ms over PX4's 5 s protocol timeout
        assert note.severity == common.MAV_SEVERITY_CRITICAL
        assert client.count("MISSION_ACK") == 0
        ack, _ = await upload(client, square(sim, 2.0, 2.0))
        assert ack.type == ACCEPTED


async def test_float_mission_item_switches_requests_to_mission_request(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD) as (sim, client):
        await client.wait_for("HEARTBEAT")
        o = sim.config.origin
        items = [common.MAVLink_mission_item_message(
            1, 1, i, common.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, 0, 1, 0, 0.5, 0, math.nan,
            o.lat_deg + 1e-5 * i, o.lon_deg, 2.0, 0) for i in range(3)]
        ack, requested = await upload(client, items)
        assert ack.type == ACCEPTED and requested == [0, 1, 2]
        kinds = [m.get_type() for m in client.messages if m.get_type().startswith(
            "MISSION_REQUEST")]
        assert kinds == ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_REQUEST"]
        plan = sim.autopilots[0]._mission.plan
        assert plan.items[2].y is not None and abs(plan.items[2].y - 2.23) < 0.05  # 2e-5 deg N
        # In the float encoding the _INT frames are not valid (PX4: UNSUPPORTED_FRAME).
        bad = common.MAVLink_mission_item_message(
            1, 1, 0, common.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, 0, 1, 0, 0, 0, 0,
            o.lat_deg, o.lon_deg, 2.0, 0)
        ack, _ = await upload(client, [bad])
        assert ack.type == common.MAV_MISSION_UNSUPPORTED_FRAME


async def test_last_item_repeated_after_the_end_gets_the_ack_again(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD) as (sim, client):
        await client.wait_for("HEARTBEAT")
        items = square(sim, 2.0, 2.0)
        ack, _ = await upload(client, items)
        assert ack.type == ACCEPTED
        mark = len(client.messages)
        client.send(items[3])  # as if our ACK had been lost
        again = await client.wait_for("MISSION_ACK", since=mark)
        assert again.type == ACCEPTED
        mark = len(client.messages)
        client.send(items[1])  # no transfer, not the last item
        ack = await client.wait_for("MISSION_ACK", since=mark)
        assert ack.type == ERROR
        await client.wait_for("STATUSTEXT", lambda m: "No transfer" in m.text, since=mark)


async def test_download_request_out_of_order_is_an_error(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD) as (sim, client):
        await client.wait_for("HEARTBEAT")
        await upload(client, square(sim, 2.0, 2.0))
        mark = len(client.messages)
        client.send(common.MAVLink_mission_request_list_message(1, 1, 0))
        assert (await client.wait_for("MISSION_COUNT", since=mark)).count == 4
        client.send(common.MAVLink_mission_request_int_message(1, 1, 3, 0))
        ack = await client.wait_for("MISSION_ACK", since=mark)
        assert ack.type == ERROR
        assert len(await download(client)) == 4  # and the manager is idle again


async def test_clear_set_current_and_mission_current(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD) as (sim, client):
        await client.wait_for("HEARTBEAT")
        await upload(client, square(sim, 2.0, 2.0))
        mark = len(client.messages)
        client.send(common.MAVLink_mission_set_current_message(1, 1, 2))
        cur = await client.wait_for("MISSION_CURRENT", lambda m: m.seq == 2, since=mark)
        assert cur.total == 4
        mark = len(client.messages)
        client.send(common.MAVLink_mission_set_current_message(1, 1, 9))
        await client.wait_for("STATUSTEXT", lambda m: "Not in list" in m.text, since=mark)
        assert await client.command(1, common.MAV_CMD_DO_SET_MISSION_CURRENT, 9) == 2  # DENIED
        assert await client.command(1, common.MAV_CMD_DO_SET_MISSION_CURRENT, 1) == 0
        await client.wait_for("MISSION_CURRENT", lambda m: m.seq == 1)
        # MISSION_CURRENT streams at 1 Hz of sim time.
        t0, n0 = sim.sim_time(), client.count("MISSION_CURRENT")
        await sitl.sim_sleep(sim, 5.0)
        assert 4 <= client.count("MISSION_CURRENT") - n0 <= 6, sim.sim_time() - t0
        mark = len(client.messages)
        client.send(common.MAVLink_mission_clear_all_message(1, 1, 0))
        ack = await client.wait_for("MISSION_ACK", since=mark)
        assert (ack.type, ack.mission_type) == (ACCEPTED, 0)
        empty = await client.wait_for("MISSION_CURRENT", since=mark)
        assert empty.total == 65535  # PX4: UINT16_MAX when there is no mission
        # Mission mode now has nothing to fly: refused, as PX4 does.
        assert await client.command(1, common.MAV_CMD_DO_SET_MODE, 1, 4, 4) == 2


async def test_mission_messages_for_another_component_are_ignored(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD) as (sim, client):
        await client.wait_for("HEARTBEAT")
        client.send(common.MAVLink_mission_count_message(1, 42, 2, 0))
        client.send(common.MAVLink_mission_request_list_message(1, 42, 0))
        await sitl.sim_sleep(sim, 1.0)
        assert client.count("MISSION_REQUEST_INT") == client.count("MISSION_COUNT") == 0
        # The mission planner's component id (190) is served, as by PX4.
        mark = len(client.messages)
        client.send(common.MAVLink_mission_request_list_message(1, 190, 0))
        assert (await client.wait_for("MISSION_COUNT", since=mark)).count == 0
