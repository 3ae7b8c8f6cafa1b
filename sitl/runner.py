"""Runs a set of emulated vehicles in one asyncio loop.

Physics advances in fixed steps (`physics_dt_s`, 5 ms of sim time by default, i.e. 200 Hz) to
catch up with the sim clock; after every step each endpoint sends the telemetry that became due
at that step's sim time, so stream rates and time stamps are exact in sim time at any speed-up.
If a catch-up takes more than `MAX_CATCHUP_WALL_S` of wall time the loop yields to the network
anyway and counts a "behind" tick; no step is ever skipped or stretched (no drift of the
physics), the lag is reported in `PhysicsStats` and made up as soon as the CPU allows.

In-process API::

    async with run_vehicles(config, speedup=10, seed=1) as sim:
        sim.vehicles[0].bind_port  # where to send to vehicle 1

`run_vehicles_on_loop` runs them on the running loop's own clock and datagram endpoints
instead: on a virtual-time loop (``lockstep.VirtualTimeLoop``) that is lockstep with whatever
else runs on that loop, e.g. a ground station in the same process.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import AsyncIterator
from dataclasses import dataclass

import numpy as np

from sitl.autopilot.vehicle import Autopilot
from sitl.clock import SimClock
from sitl.config import VehicleSetConfig
from sitl.faults import derive_seed
from sitl.mavlink.connect import ordered_modes
from sitl.mavlink.endpoint import VehicleEndpoint
from sitl.mavlink.telemetry import TelemetryContext, default_rates
from sitl.mavlink.transport import TransportOpener, open_loop_udp, open_udp

#: Catch-ups longer than this leave the sockets unread as long: at 40x, 20 ms of catch-up held
#: a GCS's commands for 0.8 s of sim time, longer than its command timeout.
MAX_CATCHUP_WALL_S = 0.005
MIN_SLEEP_WALL_S = 0.0005
#: A step is due when the clock reached its time up to this much: a timer set for the step's
#: time may fire at a clock reading a rounding error short of it (a virtual-time loop wakes
#: exactly at the timer), and waiting MIN_SLEEP_WALL_S more would shift every later step.
_DUE_TOLERANCE_S = 1e-9


@dataclass(frozen=True)
class VehiclePorts:
    """Where vehicle `index` (sysid index+1) listens and where it sends by default."""

    index: int
    sysid: int
    kind: str
    profile: str
    host: str
    bind_port: int
    remote_port: int

    def describe(self) -> str:
        return (f"vehicle {self.index} sysid {self.sysid} {self.kind}/{self.profile}: "
                f"listening udp://{self.host}:{self.bind_port}, "
                f"sending to udp://{self.host}:{self.remote_port}")


@dataclass
class PhysicsStats:
    """Physics-loop statistics (the benchmark reads them)."""

    steps: int = 0
    ticks: int = 0
    behind_ticks: int = 0
    max_lag_s: float = 0.0
    busy_wall_s: float = 0.0

    @property
    def lag_free(self) -> bool:
        return self.behind_ticks == 0


class Simulation:
    """A started set of vehicles; see `run_vehicles`."""

    def __init__(self, config: VehicleSetConfig, *, speedup: float = 1.0, seed: int = 0,
                 clock: SimClock | None = None,
                 open_transport: TransportOpener = open_udp) -> None:  # fmt: skip
        self.config = config
        self.clock = clock if clock is not None else SimClock(speedup)
        self._open_transport = open_transport
        self._physics: asyncio.Task[None] | None = None  # run_vehicles' background loop
        self.stats = PhysicsStats()
        self._t = 0.0
        self._dt = config.physics_dt_s
        self.vehicles: list[VehiclePorts] = []
        self.autopilots: list[Autopilot] = []
        self.endpoints: list[VehicleEndpoint] = []
        rates = default_rates(**config.telemetry.model_dump())
        origin = config.origin
        for i, v in enumerate(config.vehicles):
            sysid = i + 1
            params = v.profile_params()
            autopilot = Autopilot(
                v.plugin.name, params, position=v.position_enu_m, yaw=v.yaw_rad,
                rng=np.random.default_rng(derive_seed(seed, i, "vehicle")),
                param_overrides={"SYSID_THISMAV": float(sysid), "MAV_SYS_ID": float(sysid),
                                 **v.params},
            )
            ctx = TelemetryContext(sysid, origin.lat_deg, origin.lon_deg, origin.alt_m,
                                   self.clock.unix_usec,
                                   ordered_modes(v.plugin.supported_modes))
            endpoint = VehicleEndpoint(
                autopilot, sysid=sysid, clock=self.clock, sim_now=self.sim_time, ctx=ctx,
                rates_hz=rates, faults=v.faults.to_spec(),
                fault_seed=derive_seed(seed, i, "faults"), signing_key=v.signing_key,
            )
            self.autopilots.append(autopilot)
            self.endpoints.append(endpoint)
            self.vehicles.append(VehiclePorts(
                i, sysid, v.kind, v.profile_name, config.host,
                config.base_bind_port + i, config.base_remote_port + i,
            ))

    def exit_reason(self) -> str | None:
        """None while `run_vehicles`' physics loop runs; otherwise how it ended."""
        task = self._physics
        if task is None or not task.done():
            return None
        if task.cancelled():
            return "the emulator was stopped"
        exc = task.exception()
        return "the emulator stopped" if exc is None else f"the emulator failed: {exc!r}"

    def sim_time(self) -> float:
        """Sim time the physics has reached (s); every event is stamped with it."""
        return self._t

    async def open(self) -> None:
        try:
            for ports, endpoint in zip(self.vehicles, self.endpoints, strict=True):
                await endpoint.open(ports.host, ports.bind_port, ports.remote_port,
                                    self._open_transport)  # fmt: skip
        except OSError:
            self.close()
            raise

    def close(self) -> None:
        for endpoint in self.endpoints:
            endpoint.close()

    def step_once(self) -> None:
        """One physics step of every vehicle, then due telemetry."""
        t_next = self._t + self._dt
        dt = self._dt
        for autopilot in self.autopilots:
            autopilot.step(t_next, dt)
        self._t = t_next
        for endpoint in self.endpoints:
            endpoint.on_step(t_next)
        self.stats.steps += 1

    def start(self, stop: asyncio.Event) -> asyncio.Task[None]:
        """`run` as a task of the running loop (what `exit_reason` watches)."""
        self._physics = asyncio.create_task(self.run(stop), name="sitl-physics")
        return self._physics

    async def run(self, stop: asyncio.Event) -> None:
        """Step physics until `stop` is set.

        The ticks are plain loop callbacks (call_later) rather than a coroutine around
        asyncio.sleep: a sleeping coroutine costs two loop iterations per tick (the timer, then
        the task's wake-up), a callback one, and on a virtual machine every iteration counts.
        """
        loop = asyncio.get_running_loop()
        if self.stats.steps == 0:
            self.clock.restart()
        finished: asyncio.Future[None] = loop.create_future()
        handle: asyncio.TimerHandle | None = None

        def tick() -> None:
            nonlocal handle
            handle = None
            if finished.done():
                return
            if stop.is_set():
                finished.set_result(None)
                return
            try:
                sleep_s = self._tick()
            except Exception as exc:  # noqa: BLE001 - the physics failed: run() raises it
                finished.set_exception(exc)
                return
            # `stop` is seen within one physics step of wall time (or MIN_SLEEP_WALL_S).
            handle = loop.call_later(sleep_s, tick)

        tick()
        try:
            await finished
        finally:
            if handle is not None:
                handle.cancel()

    def _tick(self) -> float:
        """Catch the physics up with the clock (bounded by MAX_CATCHUP_WALL_S of wall time);
        returns the wall seconds to wait before the next tick."""
        clock, dt, stats = self.clock, self._dt, self.stats
        tick_start = time.monotonic()
        deadline = tick_start + MAX_CATCHUP_WALL_S
        while self._t + dt <= clock.now() + _DUE_TOLERANCE_S:
            self.step_once()
            if time.monotonic() > deadline:
                stats.behind_ticks += 1
                break
        stats.ticks += 1
        stats.busy_wall_s += time.monotonic() - tick_start
        lag = clock.now() - self._t
        if lag > stats.max_lag_s:
            stats.max_lag_s = lag
        return max(MIN_SLEEP_WALL_S, clock.wall_until(self._t + dt))


@contextlib.asynccontextmanager
async def run_vehicles_on_loop(config: VehicleSetConfig, *,
                               seed: int = 0) -> AsyncIterator[Simulation]:  # fmt: skip
    """`run_vehicles` on the running loop's clock (sim time = loop time) and its datagram
    endpoints: in lockstep on a virtual-time loop (see the module docstring)."""
    clock = SimClock(1.0, monotonic=asyncio.get_running_loop().time)
    async with run_vehicles(config, seed=seed, clock=clock,
                            open_transport=open_loop_udp) as sim:  # fmt: skip
        yield sim


@contextlib.asynccontextmanager
async def run_vehicles(
    config: VehicleSetConfig, *, speedup: float = 1.0, seed: int = 0,
    clock: SimClock | None = None, open_transport: TransportOpener = open_udp,
) -> AsyncIterator[Simulation]:
    """Open every vehicle's socket, run the physics loop in the background, and stop and close
    everything on exit (also on error or cancellation). Errors of the body propagate as they
    are (not wrapped in an ExceptionGroup); an error of the physics loop is raised on exit.
    `clock` (default: the wall clock at `speedup`) and `open_transport` (default: UDP sockets)
    are what `run_vehicles_on_loop` replaces."""
    sim = Simulation(config, speedup=speedup, seed=seed, clock=clock,
                     open_transport=open_transport)  # fmt: skip
    await sim.open()
    stop = asyncio.Event()
    physics = sim.start(stop)
    try:
        yield sim
    finally:
        stop.set()
        try:
            # The loop sees `stop` within one sleep (<= one physics step of wall time).
            async with asyncio.timeout(5.0):
                await asyncio.shield(physics)
        except TimeoutError:
            physics.cancel()
        finally:
            sim.close()
        if physics.done() and not physics.cancelled() and physics.exception() is not None:
            raise physics.exception()  # type: ignore[misc]
