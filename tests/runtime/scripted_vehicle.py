"""A scripted vehicle for runtime tests: a real UDP endpoint on 127.0.0.1 using pymavlink as a
codec. It streams HEARTBEAT + LOCAL_POSITION_NED and answers COMMAND_LONG with scripted results
(or not at all), i.e. the faults the real emulator would not produce on demand."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.runtime.link import MavlinkLink

NO_ANSWER = -1  # script entry: swallow this attempt
IN_PROGRESS_THEN_ACCEPT = -2  # script entry: IN_PROGRESS now, ACCEPTED after `slow_ack_s`


class ScriptedVehicle(asyncio.DatagramProtocol):
    def __init__(self, sysid: int, compid: int = 1, *, autopilot: int = 12, mav_type: int = 2,
                 custom_mode: int = 0) -> None:  # fmt: skip
        self.sysid, self.compid = sysid, compid
        self.autopilot, self.mav_type, self.custom_mode = autopilot, mav_type, custom_mode
        self.armed = False
        self.mav = mavlink.MAVLink(None, sysid, compid)
        self.parser = mavlink.MAVLink(None, 0, 0)
        self.parser.robust_parsing = True
        self.transport: asyncio.DatagramTransport | None = None
        self.gcs_addr: Any = None
        self.received: list[Any] = []
        self.script: dict[int, list[int]] = {}  # command -> result per attempt (last repeats)
        self.default_result = 0
        self.slow_ack_s = 0.3
        self.position_ned = (1.0, 2.0, -3.0)
        self.velocity_ned = (0.1, 0.2, -0.3)
        self.extra_messages: list[Any] = []  # sent with every stream tick
        self.on_message: Callable[[Any], None] | None = None
        self._tasks: set[asyncio.Task[None]] = set()

    # transport
    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.gcs_addr = self.gcs_addr or addr
        for msg in self.parser.parse_buffer(data) or []:
            if msg.get_msgId() < 0:
                continue
            self.received.append(msg)
            if self.on_message is not None:
                self.on_message(msg)
            if msg.get_type() == "COMMAND_LONG" and msg.target_system == self.sysid:
                self._answer(msg)

    @property
    def port(self) -> int:
        assert self.transport is not None
        return int(self.transport.get_extra_info("sockname")[1])

    def pack(self, msg: Any) -> bytes:
        buf: bytes = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def send(self, msg: Any) -> None:
        self.send_raw(self.pack(msg))

    def send_raw(self, data: bytes) -> None:
        assert self.transport is not None and self.gcs_addr is not None
        self.transport.sendto(data, self.gcs_addr)

    # behaviour
    def heartbeat_msg(self) -> Any:
        base = 1 | (128 if self.armed else 0)
        return mavlink.MAVLink_heartbeat_message(self.mav_type, self.autopilot, base,
                                                 self.custom_mode, 4, 3)  # fmt: skip

    def position_msg(self) -> Any:
        return mavlink.MAVLink_local_position_ned_message(0, *self.position_ned,
                                                          *self.velocity_ned)  # fmt: skip

    def ack(self, command: int, result: int) -> None:
        self.send(mavlink.MAVLink_command_ack_message(command, result, 0, 0, 255, 190))

    def _answer(self, msg: Any) -> None:
        results = self.script.get(msg.command)
        if results:
            result = results[min(msg.confirmation, len(results) - 1)]
        else:
            result = self.default_result
        if result == NO_ANSWER:
            return
        if result == IN_PROGRESS_THEN_ACCEPT:
            self.ack(msg.command, 5)
            loop = asyncio.get_running_loop()
            loop.call_later(self.slow_ack_s, self.ack, msg.command, 0)
            return
        if result == 0:
            if msg.command == 176:  # DO_SET_MODE
                if self.autopilot == 12:
                    self.custom_mode = (int(msg.param2) << 16) | (int(msg.param3) << 24)
                else:
                    self.custom_mode = int(msg.param2)
            elif msg.command == 400:
                self.armed = msg.param1 == 1.0
        self.ack(msg.command, result)
        if msg.command == 176:
            self.send(self.heartbeat_msg())  # report the new mode at once, as PX4 does

    async def stream(self, rate_hz: float) -> None:
        while True:
            if self.gcs_addr is not None:
                self.send(self.heartbeat_msg())
                self.send(self.position_msg())
                for m in self.extra_messages:
                    self.send(m)
            await asyncio.sleep(1.0 / rate_hz)

    def start_stream(self, rate_hz: float = 20.0) -> None:
        task = asyncio.get_running_loop().create_task(self.stream(rate_hz))
        self._tasks.add(task)

    def close(self) -> None:
        for t in self._tasks:
            t.cancel()
        if self.transport is not None:
            self.transport.close()


async def start_vehicle(sysid: int, *, gcs_port: int | None = None, **kw: Any) -> ScriptedVehicle:
    """Bind a vehicle on an ephemeral loopback port; if gcs_port is given it talks first."""
    loop = asyncio.get_running_loop()
    vehicle = ScriptedVehicle(sysid, **kw)
    await loop.create_datagram_endpoint(lambda: vehicle, local_addr=("127.0.0.1", 0))
    if gcs_port is not None:
        vehicle.gcs_addr = ("127.0.0.1", gcs_port)
    return vehicle


async def vouch(vehicle: ScriptedVehicle, link: Any, timeout_s: float = 3.0) -> None:
    """Send the vehicle's heartbeat and wait until the link routes its sysid: on a listening
    link only a heartbeat earns an address its route (frames before it are dropped)."""
    vehicle.send(vehicle.heartbeat_msg())
    await eventually(lambda: vehicle.sysid in link.known_sysids(), timeout_s)


def free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def eventually(predicate: Callable[[], bool], timeout_s: float = 3.0) -> None:
    """Poll a test condition (a test helper, not production code) with a deadline."""
    async with asyncio.timeout(timeout_s):
        while True:
            if predicate():
                return
            await asyncio.sleep(0.005)


@contextlib.asynccontextmanager
async def vehicle_group() -> AsyncIterator[list[ScriptedVehicle]]:
    """A list the test appends started vehicles to; all are closed on exit."""
    started: list[ScriptedVehicle] = []
    try:
        yield started
    finally:
        for v in started:
            v.close()


@contextlib.asynccontextmanager
async def vouched_vehicle(
        sysid: int) -> AsyncIterator[tuple[ScriptedVehicle, MavlinkLink, list[Any]]]:  # fmt: skip
    """A scripted vehicle whose route the link has settled, the link (no GCS heartbeats), and
    the list of the vehicle's messages the link passes on from now."""
    port = free_udp_port()
    seen: list[Any] = []
    async with vehicle_group() as vs, MavlinkLink(f"udpin://127.0.0.1:{port}",
                                                  heartbeat_rate_hz=0) as link:
        link.subscribe(sysid, seen.append)
        v = await start_vehicle(sysid, gcs_port=port)
        vs.append(v)
        await vouch(v, link)
        seen.clear()
        yield v, link, seen
