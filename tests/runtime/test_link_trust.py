"""Only the vehicle speaks for its sysid: routes are earned by heartbeats, frames from any other
address are dropped and counted, floods are dropped at the door, the peer table is bounded.
Attackers and vehicles are scripted endpoints on real loopback UDP sockets of their own."""

from __future__ import annotations

import asyncio
import socket
from typing import Any

from pymavlink.dialects.v20 import common as mavlink
from scripted_vehicle import (
    eventually,
    free_udp_port,
    start_vehicle,
    vehicle_group,
    vouch,
    vouched_vehicle,
)

from nsf_gcs.runtime.clock import ScaledClock
from nsf_gcs.runtime.link import MAX_DATAGRAM_B, MavlinkLink, RouteState
from nsf_gcs.runtime.peers import MAX_PEERS
from nsf_gcs.runtime.routes import CONTEST_S

FAST = ScaledClock(speedup=10.0)  # CONTEST_S of clock time is 0.3 s of real time


def url(port: int) -> str:
    return f"udpin://127.0.0.1:{port}"


async def test_frames_from_another_address_are_dropped_and_counted() -> None:
    port = free_udp_port()
    seen: list[Any] = []
    async with vehicle_group() as vs, MavlinkLink(url(port), heartbeat_rate_hz=0) as link:
        link.subscribe(1, seen.append)
        vs.append(v := await start_vehicle(1, gcs_port=port))
        vs.append(forger := await start_vehicle(1, gcs_port=port))  # same sysid, own port
        await vouch(v, link)
        forger.position_ned = (4.0, 2.0, -3.0)  # 3 m north of the vehicle
        for _ in range(50):
            forger.send(forger.position_msg())
        v.send(v.position_msg())
        await eventually(lambda: link.stats.per_sysid[1].forged == 50 and len(seen) == 2)
        assert [m.get_type() for m in seen] == ["HEARTBEAT", "LOCAL_POSITION_NED"]
        assert seen[1].x == 1.0  # the vehicle's own
        stats = link.stats.per_sysid[1]
        # The forger's sequence numbers are not the vehicle's: nothing counted lost.
        assert (stats.received, stats.lost) == (2, 0)
        assert link.stats.forged_frames == 50
        assert link.peer_address(1) == ("127.0.0.1", v.port)


async def test_an_attackers_early_heartbeat_does_not_capture_the_route() -> None:
    port = free_udp_port()
    async with vehicle_group() as vs, MavlinkLink(url(port), heartbeat_rate_hz=0,
                                                  clock=FAST) as link:  # fmt: skip
        vs.append(attacker := await start_vehicle(1, gcs_port=port))
        vs.append(v := await start_vehicle(1, gcs_port=port))
        attacker.send(attacker.heartbeat_msg())  # before the vehicle's first packet
        await eventually(lambda: link.stats.sysid(1).route is RouteState.PROVISIONAL)
        v.send(v.heartbeat_msg())
        await eventually(lambda: link.stats.sysid(1).route is RouteState.CONTESTED)
        assert link.known_sysids() == []  # nobody is trusted while two claim the sysid
        assert link.stats.route_conflicts == 1
        # The vehicle keeps sending heartbeats (1 Hz of clock); the attacker stays silent.
        v.start_stream(rate_hz=10.0)
        await eventually(lambda: link.stats.sysid(1).route is RouteState.SETTLED,
                         timeout_s=10 * CONTEST_S / FAST.speedup)  # fmt: skip
        assert link.peer_address(1) == ("127.0.0.1", v.port)
        forged = link.stats.sysid(1).forged
        attacker.send(attacker.position_msg())
        await eventually(lambda: link.stats.sysid(1).forged == forged + 1)


async def test_a_rival_that_keeps_vouching_is_a_route_conflict_while_it_lasts() -> None:
    port = free_udp_port()
    async with vehicle_group() as vs, MavlinkLink(url(port), heartbeat_rate_hz=0,
                                                  clock=FAST) as link:  # fmt: skip
        vs.append(v := await start_vehicle(1, gcs_port=port))
        vs.append(rival := await start_vehicle(1, gcs_port=port))
        await vouch(v, link)
        v.send(v.heartbeat_msg())
        stats = link.stats.sysid(1)
        await eventually(lambda: stats.route is RouteState.SETTLED)
        assert not stats.route_conflict_active(FAST.now())
        rival.send(rival.heartbeat_msg())
        await eventually(lambda: stats.forged == 1)
        assert not stats.route_conflict_active(FAST.now())  # one heartbeat: not yet a rival
        rival.send(rival.heartbeat_msg())
        await eventually(lambda: stats.route_conflict_active(FAST.now()))
        assert stats.rival == ("127.0.0.1", rival.port)
        assert link.peer_address(1) == ("127.0.0.1", v.port)  # the route stays
        await eventually(lambda: not stats.route_conflict_active(FAST.now()),
                         timeout_s=3 * CONTEST_S / FAST.speedup)  # fmt: skip
        assert stats.route_conflicts == 1


async def test_a_heartbeat_of_another_identity_from_the_route_is_dropped() -> None:
    async with vouched_vehicle(1) as (v, link, seen):
        v.send(mavlink.MAVLink_heartbeat_message(10, 3, 0, 0, 3, 3))  # ArduPilot rover
        # A camera's heartbeat (no autopilot) is not the autopilot's state: kept.
        v.send(mavlink.MAVLink_heartbeat_message(30, 8, 0, 0, 4, 3))
        await eventually(lambda: len(seen) == 1)
        assert link.stats.per_sysid[1].forged == 1
        assert seen[0].type == 30


async def test_a_flood_from_a_stranger_is_dropped_unparsed_and_the_vehicle_still_heard() -> None:
    async with vouched_vehicle(1) as (v, link, seen):
        port = link.local_address[1]
        junk = bytes(range(256)) * 4  # 1 kB datagrams, magic bytes included
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as flood:
            flood.sendto(b"\xfd" * (MAX_DATAGRAM_B + 1), ("127.0.0.1", port))
            for i in range(200):  # 200 kB in a moment, far over a stranger's budget
                flood.sendto(junk, ("127.0.0.1", port))
                if i % 20 == 0:  # let the link read (the kernel's buffer is not endless)
                    await asyncio.sleep(0.001)
            await eventually(lambda: link.stats.flood_dropped > 0 and link.stats.oversized == 1)
            before = len(seen)
            for _ in range(5):
                v.send(v.position_msg())
            await eventually(lambda: len(seen) == before + 5)
        assert link.stats.flood_dropped > 100


async def test_the_peer_table_is_bounded_and_heartbeats_go_to_vehicles_only() -> None:
    port = free_udp_port()
    async with vehicle_group() as vs, MavlinkLink(url(port), heartbeat_rate_hz=0) as link:
        vs.append(v := await start_vehicle(1, gcs_port=port))
        await vouch(v, link)
        sockets = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(MAX_PEERS + 50)]
        try:
            for i, s in enumerate(sockets):
                s.sendto(b"junk", ("127.0.0.1", port))
                if i % 20 == 0:
                    await asyncio.sleep(0.001)
            await eventually(lambda: link.stats.peers_evicted >= 50, timeout_s=5.0)
        finally:
            for s in sockets:
                s.close()
        assert len(link._peers) <= MAX_PEERS
        received = len(v.received)
        assert link.beacon(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)) == 1
        await eventually(lambda: len(v.received) == received + 1)


async def test_only_the_links_own_vehicles_earn_routes() -> None:
    """A stranger vouching for sysids no vehicle of the link has gets no route (so no budget
    share and no GCS heartbeats); its frames are dropped and counted."""
    port = free_udp_port()
    async with vehicle_group() as vs, MavlinkLink(url(port), heartbeat_rate_hz=0,
                                                  expected_sysids=[1]) as link:  # fmt: skip
        vs.append(v := await start_vehicle(1, gcs_port=port))
        vs.append(stranger := await start_vehicle(42, gcs_port=port))
        await vouch(v, link)
        for _ in range(3):
            stranger.send(stranger.heartbeat_msg())
            stranger.send(stranger.position_msg())
        await eventually(lambda: link.stats.unexpected_sysids == 6)
        assert link.known_sysids() == [1]
        assert 42 not in link.stats.per_sysid
        assert link.beacon(v.heartbeat_msg()) == 1  # the vehicle only
