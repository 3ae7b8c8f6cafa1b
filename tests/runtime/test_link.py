"""MavlinkLink over real loopback UDP/TCP sockets with scripted pymavlink peers."""

import asyncio
import socket
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil  # tests only: reads the tlog back
from pymavlink.dialects.v20 import common as mavlink
from pymavlink.dialects.v20 import development
from scripted_vehicle import (
    eventually,
    free_udp_port,
    start_vehicle,
    vehicle_group,
    vouched_vehicle,
)

from nsf_gcs.mavlink.messages import velocity_setpoint
from nsf_gcs.mavlink.tlog import TlogWriter
from nsf_gcs.runtime.clock import ScaledClock
from nsf_gcs.runtime.link import LinkClosedError, MavlinkLink, NoRouteError
from nsf_gcs.runtime.queues import BoundedQueue

FAST = ScaledClock(speedup=10.0)  # GCS heartbeat every 0.1 s real


async def test_shared_udpin_port_dispatches_by_sysid_and_learns_routes() -> None:
    port = free_udp_port()
    got: dict[int, list[str]] = {1: [], 2: []}
    async with vehicle_group() as vs, MavlinkLink(f"udpin://127.0.0.1:{port}",
                                                  clock=FAST) as link:
        link.subscribe(1, lambda m: got[1].append(m.get_type()))
        link.subscribe(2, lambda m: got[2].append(m.get_type()))
        for sysid in (1, 2):
            vs.append(await start_vehicle(sysid, gcs_port=port))
            vs[-1].send(vs[-1].heartbeat_msg())
        await eventually(lambda: link.known_sysids() == [1, 2])
        assert link.peer_address(1) == ("127.0.0.1", vs[0].port)
        assert link.peer_address(2) == ("127.0.0.1", vs[1].port)
        vs[1].send(vs[1].position_msg())
        await eventually(lambda: "LOCAL_POSITION_NED" in got[2])
        assert got[1] == ["HEARTBEAT"]
        # Outbound goes only to the addressed vehicle, with our ids.
        link.send(velocity_setpoint(2, 1, (1.0, 0.0, 0.0), time_boot_ms=0), 2)
        await eventually(lambda: any(m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
                                     for m in vs[1].received))  # fmt: skip
        sp = next(m for m in vs[1].received if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED")
        assert (sp.get_srcSystem(), sp.get_srcComponent()) == (255, 190)
        assert not any(m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" for m in vs[0].received)
        # The GCS heartbeat reaches every vehicle (about 10 per real second at speedup 10).
        await eventually(lambda: all(
            sum(m.get_type() == "HEARTBEAT" for m in v.received) >= 3 for v in vs))
        hb = next(m for m in vs[0].received if m.get_type() == "HEARTBEAT")
        assert (hb.type, hb.autopilot) == (6, 8)
        with pytest.raises(NoRouteError, match="sysid 7"):
            link.send(velocity_setpoint(7, 1, (0, 0, 0), time_boot_ms=0), 7)
        assert link.stats.no_route == 1
    with pytest.raises(LinkClosedError):
        link.send(velocity_setpoint(1, 1, (0, 0, 0), time_boot_ms=0), 1)


async def test_several_frames_per_datagram_garbage_and_split_frames() -> None:
    async with vouched_vehicle(3) as (v, link, seen):
        a, b, c = (v.pack(v.position_msg()) for _ in range(3))
        v.send_raw(b"\x01\x02garbage" + a + b)  # junk, then two frames in one datagram
        v.send_raw(c[:7])  # a frame split across two datagrams
        v.send_raw(c[7:])
        bad = bytearray(v.pack(v.position_msg()))
        bad[-1] ^= 0xFF  # broken CRC
        v.send_raw(bytes(bad))
        await eventually(lambda: len(seen) == 3 and link.stats.bad_frames == 1)
        assert link.stats.parse_errors >= 1
        assert link.stats.received == 3 + 1  # and the heartbeat that earned the route
        # The corrupted frame consumed a sequence number: counted as lost.
        v.send(v.position_msg())
        await eventually(lambda: len(seen) == 4)
        assert link.stats.per_sysid[3].lost == 1
        assert link.stats.per_sysid[3].loss_fraction == pytest.approx(1 / 6)  # 5 with the heartbeat


async def test_reordered_and_duplicated_frames_are_not_counted_as_lost() -> None:
    """Latency with jitter reorders datagrams: a frame that comes behind a newer one was
    counted missing when the gap opened and is taken back; a repeated one is a duplicate."""
    async with vouched_vehicle(3) as (v, link, seen):
        frames = [v.pack(v.position_msg()) for _ in range(6)]  # sequence numbers n .. n + 5
        for i in (0, 2, 1, 3, 3, 5):  # 1 late, 3 twice, 4 never
            v.send_raw(frames[i])
        await eventually(lambda: len(seen) == 6)
        stats = link.stats.per_sysid[3]
        assert (stats.lost, stats.reordered, stats.duplicates) == (1, 1, 1)
        assert stats.loss_fraction == pytest.approx(1 / 8)  # 6 + the heartbeat received


async def test_frames_of_messages_we_do_not_decode_still_count_in_the_sequence() -> None:
    """PX4 sends messages of the development dialect (CURRENT_MODE): the GCS does not decode
    them, but their sequence numbers are the vehicle's, so they are not counted as lost."""
    async with vouched_vehicle(3) as (v, link, seen):
        for _ in range(5):
            v.send_raw(v.pack(development.MAVLink_current_mode_message(0, 1, 2)))
            v.send_raw(v.pack(v.position_msg()))
        await eventually(lambda: len(seen) == 5)
        stats = link.stats.per_sysid[3]
        assert (stats.lost, link.stats.unknown_messages) == (0, 5)


async def test_a_failing_handler_does_not_stop_dispatch() -> None:
    port = free_udp_port()
    good: list[Any] = []

    def broken(_: Any) -> None:
        raise RuntimeError("boom")

    async with vehicle_group() as vs, MavlinkLink(f"udpin://127.0.0.1:{port}",
                                                  heartbeat_rate_hz=0) as link:
        link.subscribe(4, broken)
        link.subscribe(4, good.append)
        vs.append(v := await start_vehicle(4, gcs_port=port))
        for _ in range(3):
            v.send(v.heartbeat_msg())
        await eventually(lambda: len(good) == 3)
        assert link.stats.handler_errors == 3
        # Messages of a sysid nobody subscribed to are counted as dropped.
        vs.append(other := await start_vehicle(9, gcs_port=port))
        other.send(other.heartbeat_msg())
        await eventually(lambda: link.stats.sysid(9).dropped == 1)


async def test_udpout_sends_first_and_hears_replies() -> None:
    async with vehicle_group() as vs:
        vs.append(v := await start_vehicle(5))
        q_holder: list[BoundedQueue[Any]] = []
        async with MavlinkLink(f"udpout://127.0.0.1:{v.port}", clock=FAST) as link:
            q, _ = link.subscribe_queue(5, maxsize=2)
            q_holder.append(q)
            await eventually(lambda: v.gcs_addr is not None)  # our heartbeat arrived first
            for _ in range(5):
                v.send(v.position_msg())
            await eventually(lambda: q.dropped == 3)
            first = await q.get(timeout_s=1.0)
            assert first.get_type() == "LOCAL_POSITION_NED"
            assert len(q) == 1  # latest values kept, oldest dropped
            await q.get(timeout_s=1.0)
            with pytest.raises(TimeoutError):
                await q.get(timeout_s=0.05)


async def test_tcp_in_with_frames_split_byte_by_byte() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    seen: list[Any] = []
    async with MavlinkLink(f"tcpin://127.0.0.1:{port}", clock=FAST) as link:
        link.subscribe(6, seen.append)
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        try:
            mav = mavlink.MAVLink(None, 6, 1)
            frame = mavlink.MAVLink_heartbeat_message(2, 12, 1, 0, 4, 3).pack(mav)
            for byte in frame:
                writer.write(bytes([byte]))
                await writer.drain()
            await eventually(lambda: len(seen) == 1)
            # The GCS replies on the same connection (its heartbeat), routed by sysid.
            link.send(mavlink.MAVLink_command_long_message(6, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0), 6)
            parser = mavlink.MAVLink(None, 0, 0)
            parser.robust_parsing = True
            got: list[Any] = []
            async with asyncio.timeout(3.0):
                while not any(m.get_type() == "COMMAND_LONG" for m in got):
                    got += parser.parse_buffer(await reader.read(4096)) or []
        finally:
            writer.close()


async def test_tlog_records_both_directions(tmp_path: Path) -> None:
    port = free_udp_port()
    path = tmp_path / "link.tlog"
    tlog = TlogWriter(path)
    async with vehicle_group() as vs, MavlinkLink(f"udpin://127.0.0.1:{port}", tlog=tlog,
                                                  heartbeat_rate_hz=0) as link:
        link.subscribe(1, lambda m: None)
        vs.append(v := await start_vehicle(1, gcs_port=port))
        v.send(v.heartbeat_msg())
        await eventually(lambda: link.known_sysids() == [1])
        link.send(velocity_setpoint(1, 1, (0.0, 1.0, 0.0), time_boot_ms=0), 1)
        # Flushed by the link's housekeeping within a second, before close.
        await eventually(lambda: path.stat().st_size > 0, timeout_s=3.0)
    tlog.close()
    conn = mavutil.mavlink_connection(str(path))
    types = []
    while (m := conn.recv_match()) is not None:
        types.append((m.get_type(), m.get_srcSystem()))
    conn.close()
    assert types == [("HEARTBEAT", 1), ("SET_POSITION_TARGET_LOCAL_NED", 255)]
