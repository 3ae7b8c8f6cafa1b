"""Shared helpers for in-the-loop emulator tests: free ports, a vehicle set on them, and a small
pymavlink GCS client over asyncio UDP (no mocks).

The async tests here run in lockstep, on a `lockstep.VirtualTimeLoop`: the emulator on the
loop's clock and its in-memory UDP, so what a test sees does not depend on the machine's load.
Tests marked `realtime` (on the test function or the module) get an ordinary loop, real sockets
and the wall clock at a speed-up: those about the real-time machinery itself."""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import AsyncIterator, Callable
from typing import Any

import pytest
from loop_choice import pytest_asyncio_loop_factories
from pymavlink.dialects.v20 import common

import lockstep
from sitl.config import VehicleSetConfig, validate_vehicle_set
from sitl.ports import free_port_block
from sitl.runner import Simulation, run_vehicles, run_vehicles_on_loop

HOST = "127.0.0.1"
__all__ = ["pytest_asyncio_loop_factories"]  # a hook (tests/loop_choice.py): found by name here


def vehicle_set(vehicles: list[dict[str, Any]], **top: Any) -> VehicleSetConfig:
    """A validated vehicle set on free ports (bind block and remote block)."""
    n = len(vehicles)
    base = free_port_block(2 * n)
    data: dict[str, Any] = {"vehicles": vehicles, "base_bind_port": base,
                            "base_remote_port": base + n}
    data.update(top)
    return validate_vehicle_set(data, "test")


class MavClient(asyncio.DatagramProtocol):
    """A GCS-like MAVLink endpoint (sysid 255, compid 190 by default) for tests."""

    def __init__(self, sysid: int = 255, compid: int = 190, key: bytes | None = None,
                 dialect: Any = common) -> None:
        """`dialect`: the pymavlink dialect module that decodes what arrives (common; the
        development dialect decodes AVAILABLE_MODES and CURRENT_MODE too)."""
        self.mav = common.MAVLink(None, sysid, compid)
        self.mav.robust_parsing = True
        self.parser = dialect.MAVLink(None, sysid, compid)
        self.parser.robust_parsing = True
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 1
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
        self.messages: list[Any] = []
        self.raw_datagrams = 0
        self._waiters: list[tuple[Callable[[Any], bool], asyncio.Future[Any]]] = []
        self.transport: asyncio.DatagramTransport | None = None
        self.target: tuple[str, int] | None = None

    # asyncio protocol
    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.raw_datagrams += 1
        for msg in self.parser.parse_buffer(data) or ():
            if msg.get_type() == "BAD_DATA":
                continue
            self.messages.append(msg)
            for pred, fut in list(self._waiters):
                if not fut.done() and pred(msg):
                    fut.set_result(msg)

    # sending
    def send(self, msg: Any) -> None:
        assert self.transport is not None and self.target is not None
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.transport.sendto(buf, self.target)

    def send_raw(self, data: bytes) -> None:
        assert self.transport is not None and self.target is not None
        self.transport.sendto(data, self.target)

    def heartbeat(self) -> None:
        self.send(common.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))

    async def wait_for(self, msg_type: str, pred: Callable[[Any], bool] | None = None,
                       within_s: float = 5.0, since: int | None = None) -> Any:
        """The next message of `msg_type` that satisfies `pred`: from now on, or the first one
        at or after index `since` of `messages` (to catch replies that already arrived)."""
        return await self.wait_for_any({msg_type}, pred, within_s, since)

    async def wait_for_any(self, msg_types: set[str], pred: Callable[[Any], bool] | None = None,
                           within_s: float = 5.0, since: int | None = None) -> Any:
        """`wait_for` for the first message of any of `msg_types`."""
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[Any] = loop.create_future()

        def match(m: Any) -> bool:
            return m.get_type() in msg_types and (pred is None or pred(m))

        if since is not None:
            for m in self.messages[since:]:
                if match(m):
                    return m
        entry = (match, fut)
        self._waiters.append(entry)
        try:
            async with asyncio.timeout(within_s):
                return await fut
        finally:
            self._waiters.remove(entry)

    async def command(self, sysid: int, command: int, *params: float,
                      within_s: float = 3.0) -> int:
        """COMMAND_LONG and its COMMAND_ACK result."""
        p = [*params] + [0.0] * (7 - len(params))
        waiter = asyncio.ensure_future(self.wait_for(
            "COMMAND_ACK", lambda m: m.command == command and m.get_srcSystem() == sysid,
            within_s=within_s))
        await asyncio.sleep(0)
        self.send(common.MAVLink_command_long_message(sysid, 1, command, 0, *p))
        ack = await waiter
        return int(ack.result)

    def count(self, msg_type: str, sysid: int | None = None) -> int:
        return sum(1 for m in self.messages if m.get_type() == msg_type
                   and (sysid is None or m.get_srcSystem() == sysid))


@contextlib.asynccontextmanager
async def mav_client(target_port: int, *, bind_port: int = 0, **kwargs: Any
                     ) -> AsyncIterator[MavClient]:
    """A MavClient bound to 127.0.0.1:bind_port (0 = any) sending to target_port."""
    loop = asyncio.get_running_loop()
    transport, client = await loop.create_datagram_endpoint(
        lambda: MavClient(**kwargs), local_addr=(HOST, bind_port))
    client.target = (HOST, target_port)
    try:
        yield client
    finally:
        transport.close()


@contextlib.asynccontextmanager
async def sim_with_client(
    vehicles: list[dict[str, Any]], *, speedup: float = 10.0, seed: int = 0,
    client_kwargs: dict[str, Any] | None = None, **top: Any,
) -> AsyncIterator[tuple[Simulation, MavClient]]:
    """Vehicles on free ports and a client on vehicle 0's remote port: in lockstep on a
    virtual-time loop (`speedup` does not apply there), else at `speedup` x real time."""
    config = vehicle_set(vehicles, **top)
    if isinstance(asyncio.get_running_loop(), lockstep.VirtualTimeLoop):
        running = run_vehicles_on_loop(config, seed=seed)
    else:
        running = run_vehicles(config, speedup=speedup, seed=seed)
    async with running as sim:
        ports = sim.vehicles[0]
        async with mav_client(ports.bind_port, bind_port=ports.remote_port,
                              **(client_kwargs or {})) as client:
            yield sim, client


async def wait_until(cond: Callable[[], bool], within_s: float, what: str) -> None:
    """Poll `cond` every 10 ms (wall) until it holds; fail with `what` after `within_s` s.
    (Polling on purpose: the conditions read state of real components that expose no event.)"""
    try:
        async with asyncio.timeout(within_s):
            while not cond():  # noqa: ASYNC110
                await asyncio.sleep(0.01)
    except TimeoutError:
        pytest.fail(f"timed out after {within_s} s waiting for {what}")


@contextlib.asynccontextmanager
async def periodic(fn: Callable[[], None], sim: Simulation, rate_hz: float
                   ) -> AsyncIterator[None]:
    """Call `fn` at `rate_hz` of *sim* time in the background (GCS heartbeats, setpoints)."""

    async def loop() -> None:
        while True:
            fn()
            await asyncio.sleep(sim.clock.wall_delay(1.0 / rate_hz))

    task = asyncio.create_task(loop())
    try:
        yield
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


async def sim_sleep(sim: Simulation, sim_s: float) -> None:
    """Wait until the physics has advanced `sim_s` sim seconds (wall timeout generous)."""
    target = sim.sim_time() + sim_s
    await wait_until(lambda: sim.sim_time() >= target, 5.0 + 3.0 * sim.clock.wall_delay(sim_s),
                     f"{sim_s} s of sim time")


def latest(client: MavClient, msg_type: str, sysid: int = 1) -> Any:
    for m in reversed(client.messages):
        if m.get_type() == msg_type and m.get_srcSystem() == sysid:
            return m
    return None


async def arm_and_take_off(client: MavClient, sim: Simulation, sysid: int = 1) -> None:
    """Arm and take off to MIS_TAKEOFF_ALT; the caller keeps GCS heartbeats running."""
    await wait_until(lambda: (m := latest(client, "SYS_STATUS", sysid)) is not None
                     and bool(m.onboard_control_sensors_health & 0x10000000), 5.0,
                     "ready to arm")
    assert await client.command(sysid, common.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    nan = math.nan
    assert await client.command(sysid, common.MAV_CMD_NAV_TAKEOFF,
                                nan, nan, nan, nan, nan, nan, nan) == 0
    await wait_until(lambda: (m := latest(client, "LOCAL_POSITION_NED", sysid)) is not None
                     and -m.z > 2.2, 5.0 + sim.clock.wall_delay(15.0), "take-off altitude")
    await sim_sleep(sim, 1.0)


class SitlHelpers:
    """The helpers above, handed to tests as the `sitl` fixture (test modules do not import
    conftest, whose module name is not unique across test directories)."""

    free_port_block = staticmethod(free_port_block)
    vehicle_set = staticmethod(vehicle_set)
    mav_client = staticmethod(mav_client)
    sim_with_client = staticmethod(sim_with_client)
    wait_until = staticmethod(wait_until)
    periodic = staticmethod(periodic)
    sim_sleep = staticmethod(sim_sleep)
    latest = staticmethod(latest)
    arm_and_take_off = staticmethod(arm_and_take_off)
    MavClient = MavClient


@pytest.fixture
def sitl() -> SitlHelpers:
    return SitlHelpers()
