"""A GCS side of the mission protocol for the in-the-loop tests: items built from world ENU
points, upload and download as QGroundControl's PlanManager and MAVSDK run them."""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import common

from sitl.mavlink.frames import enu_to_geodetic

REQUESTS = {"MISSION_REQUEST_INT", "MISSION_REQUEST"}


def item(sim: Any, seq: int, east: float, north: float, up: float, *,
         command: int = common.MAV_CMD_NAV_WAYPOINT,
         params: tuple[float, ...] = (0, 0, 0, math.nan),
         frame: int = common.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mission_type: int = 0,
         target: int = 1) -> Any:
    """A MISSION_ITEM_INT at an ENU point of the simulation's origin."""
    o = sim.config.origin
    lat, lon, _ = enu_to_geodetic((east, north, up), o.lat_deg, o.lon_deg, o.alt_m)
    p1, p2, p3, p4 = params
    return common.MAVLink_mission_item_int_message(
        target, 1, seq, frame, command, 0, 1, p1, p2, p3, p4, round(lat * 1e7),
        round(lon * 1e7), up, mission_type)


def no_position_item(seq: int, command: int, params: tuple[float, ...] = (0, 0, 0, 0), *,
                     frame: int = common.MAV_FRAME_MISSION, target: int = 1) -> Any:
    p1, p2, p3, p4 = params
    return common.MAVLink_mission_item_int_message(target, 1, seq, frame, command, 0, 1, p1, p2,
                                                   p3, p4, 0, 0, 0.0, 0)


def square(sim: Any, side: float, up: float, *, radius: float = 0.5) -> list[Any]:
    """Four waypoints: a square of `side` m from the origin, back to it."""
    pts = [(side, 0.0), (side, side), (0.0, side), (0.0, 0.0)]
    return [item(sim, i, e, n, up, params=(0, radius, 0, math.nan))
            for i, (e, n) in enumerate(pts)]


async def upload(client: Any, items: list[Any], mission_type: int = 0, sysid: int = 1,
                 within_s: float = 5.0) -> tuple[Any, list[int]]:
    """MISSION_COUNT, then each requested item; returns (the MISSION_ACK, requested seqs)."""
    mark = len(client.messages)
    client.send(common.MAVLink_mission_count_message(sysid, 1, len(items), mission_type))
    requested: list[int] = []
    while True:
        m = await client.wait_for_any({*REQUESTS, "MISSION_ACK"}, within_s=within_s, since=mark)
        mark = client.messages.index(m) + 1
        if m.get_type() == "MISSION_ACK":
            return m, requested
        requested.append(m.seq)
        client.send(items[m.seq])


async def download(client: Any, mission_type: int = 0, sysid: int = 1) -> list[Any]:
    """MISSION_REQUEST_LIST, MISSION_REQUEST_INT for each item, the final MISSION_ACK."""
    mark = len(client.messages)
    client.send(common.MAVLink_mission_request_list_message(sysid, 1, mission_type))
    count = await client.wait_for("MISSION_COUNT", since=mark)
    got = []
    for seq in range(count.count):
        mark = len(client.messages)
        client.send(common.MAVLink_mission_request_int_message(sysid, 1, seq, mission_type))
        got.append(await client.wait_for("MISSION_ITEM_INT", lambda m, s=seq: m.seq == s,
                                         since=mark))
    client.send(common.MAVLink_mission_ack_message(sysid, 1, 0, mission_type))
    return got
