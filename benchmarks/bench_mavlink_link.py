"""Throughput of the GCS MAVLink path on loopback: decode+dispatch and encode+send, msgs/s.

decode+dispatch: a sender thread blasts pre-packed LOCAL_POSITION_NED frames (one per datagram,
from 90 sysids) at a udpin MavlinkLink with a VehicleProxy per sysid (decode to ENU records and
telemetry update included); then the same path without the socket (the figure quoted before the
lean parser). Emulator bundles: what a flight of 3 quads receives (the emulator's streams, its
mix of messages bundled per physics step, MAVLink 2 with zero-truncated payloads) through the
receive path as `nsf-gcs run --sitl` sets it up (a VehicleProxy per vehicle, the FollowedClock
follower, a tlog), on the link's LeanParser peers and, alternated in the same process, on
pymavlink's parser alone. encode+send: build + pack + sendto of velocity setpoints to 90
vehicles. Prints figures; asserts nothing. Run: .venv/bin/python benchmarks/bench_mavlink_link.py
"""

from __future__ import annotations

import asyncio
import math
import socket
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.mavlink.tlog import TlogWriter
from nsf_gcs.runtime.link import MavlinkLink
from nsf_gcs.runtime.setpoints import VelocitySetpoint
from nsf_gcs.runtime.sim_clock import FollowedClock
from nsf_gcs.runtime.vehicle import VehicleProxy

N_VEHICLES = 90
DURATION_S = 2.0
FLIGHT_QUADS = 3
STREAM_HZ = 50  # ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT; the rest divide it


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


def emulator_messages(step: int) -> list[Any]:
    """The messages due at one 50 Hz step of an emulated quad (sitl's default stream rates:
    50 Hz attitude and positions, 5 Hz GPS and extended state, 2 Hz SYS_STATUS, 1 Hz heartbeat,
    battery and system time, 0.5 Hz home), with values that move."""
    t = step / STREAM_HZ
    t_ms, unix_us = int(t * 1000), 1_700_000_000_000_000 + int(t * 1e6)
    msgs = [
        mavlink.MAVLink_attitude_message(t_ms, 0.02 * math.sin(t), -0.03, 1.2 + 0.01 * t,
                                         0.001, -0.002, 0.003),
        mavlink.MAVLink_local_position_ned_message(t_ms, 1.0 + t, 2.0 - t, -3.0, 0.5, -0.5,
                                                   -0.1),
        mavlink.MAVLink_global_position_int_message(t_ms, 473977420 + step, 85455940 + step,
                                                    491000, 3000, 50, -50, 10, 9000),
    ]  # fmt: skip
    if step % 10 == 0:
        msgs += [mavlink.MAVLink_gps_raw_int_message(unix_us, 3, 473977420, 85455940, 491000,
                                                     70, 100, 70, 13500, 12, 491000, 500,
                                                     800, 100, 0, 0),
                 mavlink.MAVLink_extended_sys_state_message(0, 2)]  # fmt: skip
    if step % 25 == 0:
        msgs.append(mavlink.MAVLink_sys_status_message(0x1220FFFF, 0x1220FFFF, 0x1220FFFF,
                                                       200, 12400, 350, 87, 0, 0, 0, 0, 0,
                                                       0, 0, 0, 0))  # fmt: skip
    if step % 50 == 0:
        voltages = [12400] + [65535] * 9
        msgs += [mavlink.MAVLink_heartbeat_message(2, 12, 157, 393216, 4, 3),
                 mavlink.MAVLink_battery_status_message(0, 0, 1, 32767, voltages, 350, -1, -1,
                                                        87, 0, 0, [0, 0, 0, 0], 0, 0),
                 mavlink.MAVLink_system_time_message(unix_us, t_ms)]  # fmt: skip
    if step % 100 == 0:
        msgs.append(mavlink.MAVLink_home_position_message(
            473977420, 85455940, 488000, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
            unix_us))
    return msgs


def emulator_bundles(seconds: float) -> list[tuple[bytes, int]]:
    """(datagram, messages in it) of FLIGHT_QUADS quads, one bundle per vehicle and step."""
    codecs = [mavlink.MAVLink(None, sysid, 1) for sysid in range(1, FLIGHT_QUADS + 1)]
    bundles = []
    for step in range(int(seconds * STREAM_HZ)):
        for codec in codecs:
            frames = []
            for msg in emulator_messages(step):
                frames.append(msg.pack(codec))
                codec.seq = (codec.seq + 1) & 0xFF
            bundles.append((b"".join(frames), len(frames)))
    return bundles


class FlightReceiver:
    """One udpin link set up as a --sitl flight receives: proxies, clock follower, tlog."""

    def __init__(self, port: int, tlog_path: Path, lean: bool) -> None:
        clock = FollowedClock(1.0)
        self.link = MavlinkLink(f"udpin://127.0.0.1:{port}", heartbeat_rate_hz=0, clock=clock,
                                tlog=TlogWriter(tlog_path))  # fmt: skip
        sysids = range(1, FLIGHT_QUADS + 1)
        self.proxies = [VehicleProxy(self.link, sysid) for sysid in sysids]
        follow = clock.follow(*sysids)
        for sysid in sysids:
            self.link.subscribe(sysid, follow)
        self.peer = self.link._udp_peer(("127.0.0.1", 14580))  # benchmark-only inbound entry
        if not lean:
            self.peer.parser = self.peer.parser.parser  # the wrapped pymavlink parser alone

    def receive(self, bundles: list[tuple[bytes, int]]) -> float:
        """Seconds per message for these datagrams."""
        on_bytes, peer = self.link._on_bytes, self.peer
        t0 = time.perf_counter()
        for data, _ in bundles:
            on_bytes(peer, data)
        return (time.perf_counter() - t0) / sum(n for _, n in bundles)


def emulator_bundles_in_process() -> None:
    """The lean path and pymavlink's parser alone, alternated chunk by chunk: medians."""
    bundles = emulator_bundles(seconds=10.0)
    chunks = [bundles[i : i + 30] for i in range(0, len(bundles), 30)]  # ~0.2 s of flight
    with tempfile.TemporaryDirectory() as tmp:
        lean = FlightReceiver(free_port(), Path(tmp) / "lean.tlog", lean=True)
        alone = FlightReceiver(free_port(), Path(tmp) / "pymavlink.tlog", lean=False)
        per_msg: dict[bool, list[float]] = {True: [], False: []}
        t_end = time.perf_counter() + 2 * DURATION_S
        while time.perf_counter() < t_end:
            for chunk in chunks:
                per_msg[True].append(lean.receive(chunk))
                per_msg[False].append(alone.receive(chunk))
        lean_s, alone_s = (statistics.median(per_msg[k]) for k in (True, False))
        assert lean.link.stats.received == alone.link.stats.received
    n_msgs = sum(n for _, n in bundles)
    flight_s = 30.0 * lean_s * n_msgs / 10.0
    print(f"emulator bundles ({FLIGHT_QUADS} quads, {n_msgs / 10.0 / FLIGHT_QUADS:.0f} msg/s "
          f"each, {n_msgs / len(bundles):.1f} per datagram), no socket, as a --sitl flight "
          f"receives them (proxies, clock follower, tlog): {lean_s * 1e6:.2f} us per message "
          f"({1 / lean_s:,.0f} msg/s; a 30 s flight's receive path: {flight_s * 1e3:.0f} ms); "
          f"on pymavlink's parser alone {alone_s * 1e6:.2f} us ({alone_s / lean_s:.2f}x)")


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
                    p.send(VelocitySetpoint((1.0, 0.5, 0.0), yaw_enu_rad=0.3))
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
    emulator_bundles_in_process()
    asyncio.run(encode_send())


if __name__ == "__main__":
    main()
