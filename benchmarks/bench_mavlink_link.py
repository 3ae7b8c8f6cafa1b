"""Throughput of the GCS MAVLink path on loopback: decode+dispatch and encode+send, msgs/s.

decode+dispatch: a sender thread blasts pre-packed LOCAL_POSITION_NED frames (one per datagram,
from 90 sysids) at a udpin MavlinkLink with a VehicleProxy per sysid (decode to ENU records and
telemetry update included). encode+send: build + pack + sendto of velocity setpoints to 90
vehicles. Prints figures; asserts nothing. Run: .venv/bin/python benchmarks/bench_mavlink_link.py
"""

from __future__ import annotations

import asyncio
import socket
import threading
import time

from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.runtime.link import MavlinkLink
from nsf_gcs.runtime.vehicle import VehicleProxy

N_VEHICLES = 90
DURATION_S = 2.0


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def prepacked_frames() -> list[bytes]:
    frames = []
    for sysid in range(1, N_VEHICLES + 1):
        mav = mavlink.MAVLink(None, sysid, 1)
        for seq in range(8):
            mav.seq = seq
            msg = mavlink.MAVLink_local_position_ned_message(seq, 1.0, 2.0, -3.0, 0.1, 0.2, 0.3)
            frames.append(msg.pack(mav))
    return frames


def blast(port: int, stop: threading.Event, counter: list[int]) -> None:
    frames = prepacked_frames()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.connect(("127.0.0.1", port))
        # Pace in bursts so the receiver, not the kernel buffer, is the bottleneck.
        while not stop.is_set():
            for f in frames:
                s.send(f)
            counter[0] += len(frames)
            time.sleep(0.002)


async def decode_dispatch() -> None:
    port = free_port()
    async with MavlinkLink(f"udpin://127.0.0.1:{port}", heartbeat_rate_hz=0) as link:
        proxies = [VehicleProxy(link, s) for s in range(1, N_VEHICLES + 1)]
        stop, sent = threading.Event(), [0]
        thread = threading.Thread(target=blast, args=(port, stop, sent), daemon=True)
        thread.start()
        await asyncio.sleep(0.3)  # warm-up
        r0, t0 = link.stats.received, time.perf_counter()
        await asyncio.sleep(DURATION_S)
        r1, t1 = link.stats.received, time.perf_counter()
        stop.set()
        thread.join(timeout=5.0)
        updates = sum(p.telemetry.updates for p in proxies)
        print(f"decode+dispatch+telemetry: {(r1 - r0) / (t1 - t0):,.0f} msg/s received "
              f"over loopback ({sent[0]:,} sent by a blaster thread sharing the GIL, "
              f"{updates:,} telemetry updates)")  # fmt: skip


async def decode_dispatch_in_process() -> None:
    """The same path without the socket: parser + dispatch + decode + telemetry update."""
    port = free_port()
    async with MavlinkLink(f"udpin://127.0.0.1:{port}", heartbeat_rate_hz=0) as link:
        for s in range(1, N_VEHICLES + 1):
            VehicleProxy(link, s)
        frames = prepacked_frames()
        peer = link._udp_peer(("127.0.0.1", 1))  # benchmark-only use of the inbound entry
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < DURATION_S:
            for f in frames:
                link._on_bytes(peer, f)
            n += len(frames)
        dt = time.perf_counter() - t0
        print(f"decode+dispatch+telemetry, no socket: {n / dt:,.0f} msg/s "
              f"({dt / n * 1e6:.1f} us per message)")


async def encode_send() -> None:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.setblocking(False)
    port = sink.getsockname()[1]
    try:
        async with MavlinkLink(f"udpout://127.0.0.1:{port}", heartbeat_rate_hz=0) as link:
            proxies = [VehicleProxy(link, s) for s in range(1, N_VEHICLES + 1)]
            n, t0 = 0, time.perf_counter()
            while time.perf_counter() - t0 < DURATION_S:
                for p in proxies:
                    p.send_velocity_setpoint((1.0, 0.5, 0.0), yaw=0.3)
                n += len(proxies)
                try:
                    while True:
                        sink.recv(2048)
                except BlockingIOError:
                    pass
                await asyncio.sleep(0)
            dt = time.perf_counter() - t0
            per_tick_us = dt / (n / N_VEHICLES) * 1e6
            print(f"encode+send (velocity setpoint): {n / dt:,.0f} msg/s; one 90-vehicle tick "
                  f"takes {per_tick_us:,.0f} us (budget at 30 Hz: 33,333 us)")  # fmt: skip
    finally:
        sink.close()


def main() -> None:
    try:
        import fastcrc  # noqa: F401

        crc = "fastcrc"
    except ImportError:
        crc = "pure-python CRC"
    print(f"pymavlink codec with {crc}, {N_VEHICLES} vehicles, {DURATION_S:g} s windows")
    asyncio.run(decode_dispatch())
    asyncio.run(decode_dispatch_in_process())
    asyncio.run(encode_send())


if __name__ == "__main__":
    main()
