"""`FlightContext`: what the phases of a flight share, and the helpers every phase uses.

Every wait is bounded (clock seconds, converted with `answer_wait_s`, so a loaded machine's
late answers are not mistaken for silence at high speed-ups), every wait ends early on an
operator's land request, and a vehicle's failure becomes a `MissionAborted` that names the
step and the vehicle.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import logging
from collections.abc import Awaitable, Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from nsf_gcs.mission.errors import MissionError
from nsf_gcs.mission.flight import Flight, VehiclePlan
from nsf_gcs.mission.model import RuntimeConfig
from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.mission.runner.loop_setup import LatestErrors
from nsf_gcs.mission.runner.operator import OperatorChannel
from nsf_gcs.mission.summary import FlightEvent
from nsf_gcs.runtime.backend import VehicleBackend
from nsf_gcs.runtime.clock import Clock, answer_wait_s
from nsf_gcs.runtime.control_loop import ControlLoop, LoopEvent
from nsf_gcs.runtime.queues import BoundedQueue

__all__ = ["FlightContext", "FlightPhase", "Interrupted", "MissionAborted", "OperatorHold",
           "ProgressFn", "RouteConflict"]

log = logging.getLogger("nsf_gcs.mission.runner")
T = TypeVar("T")
ProgressFn = Callable[[str, float, dict[str, float]], None]  # phase, clock s, errors


class FlightPhase(enum.Enum):
    """Where the flight is; each phase is one coroutine (see `FlightRunner`)."""

    CONNECT = "connect"
    PREFLIGHT = "preflight"
    ARM = "arm"
    TAKEOFF = "takeoff"
    OFFBOARD = "offboard"
    FORMUP = "formup"
    TRACK = "track"
    LAND = "land"


class MissionAborted(MissionError):
    """The mission cannot go on; `code` is the exit code, the message says why."""

    def __init__(self, reason: str, code: ExitCode) -> None:
        super().__init__(reason)
        self.code = code


class Interrupted(MissionError):
    """The operator (or a signal) asked to land everything."""


@dataclass(frozen=True, slots=True)
class OperatorHold:
    """In the runner's inbox beside the loop's events: the operator asked to hold."""


@dataclass(frozen=True, slots=True)
class RouteConflict:
    """A second address keeps vouching for these vehicles' sysids: what the GCS hears of them
    may not be theirs, so every formation holds until it stops (then resumes), or lands when
    it lasts longer than the link-loss limit. The operator may land at any time."""

    sysids: tuple[int, ...]
    message: str


@dataclass
class FlightContext:
    """The flight, its vehicles and clock, and the state the phases share."""

    flight: Flight
    vehicles: Mapping[int, VehicleBackend]
    clock: Clock
    out_dir: Path
    operator: OperatorChannel
    say: Callable[[str], None]
    source_check: Callable[[], str | None]  # why the vehicles' source (emulator) is gone
    phase: FlightPhase = FlightPhase.CONNECT
    events: list[FlightEvent] = field(default_factory=list)
    # The control loop's events and the operator's holds, in the order they happened.
    inbox: BoundedQueue[LoopEvent | OperatorHold] = field(default_factory=BoundedQueue)
    loop: ControlLoop | None = None
    armed: set[int] = field(default_factory=set)
    # The streams each vehicle lowered at our request (runtime.streams): restored after landing.
    streams_lowered: dict[int, list[int]] = field(default_factory=dict)
    holds: int = 0
    hold_clock_s: float = 0.0
    holding: bool = False  # a hold (of any cause) is on
    operator_holding: bool = False  # the operator's hold is on (until resumed)
    # For the operator's display: the hold on now (why, since when, its limit), and why the
    # flight is ending when it ends early.
    hold_cause: str = ""
    hold_since: float = 0.0
    hold_limit_s: float | None = None
    ending: str | None = None
    # Formations the operator acted on alone: held (since when, clock s), or out of the flight
    # (a vehicle of theirs landed or returned); and the time formations were held that way.
    held_formations: dict[str, float] = field(default_factory=dict)
    formations_out: set[str] = field(default_factory=set)
    # When each vehicle was last seen in its driving mode after the GCS commanded it (clock s):
    # a later heartbeat in another mode means it left on its own (failsafe, RC, another GCS).
    mode_confirmed_at: dict[int, float] = field(default_factory=dict)
    # Vehicles that left the flight on their own: the flight cannot pass (exit 3).
    vehicle_failures: list[str] = field(default_factory=list)
    formation_hold_s: float = 0.0
    # Per formation, the role assignment's note (`assignment = "auto"` may re-deal R1..R3).
    assignments: dict[str, str] = field(default_factory=dict)
    # Commands the operator's vehicle actions started (kept so they are not collected).
    background: set[asyncio.Task[None]] = field(default_factory=set)
    last_errors: LatestErrors = field(default_factory=LatestErrors)

    @property
    def runtime(self) -> RuntimeConfig:
        return self.flight.runtime

    def plan(self, sysid: int) -> VehiclePlan:
        return self.flight.vehicle(sysid)

    def note(self, text: str, *, kind: str | None = None, severity: str | None = None) -> None:
        self.events.append(FlightEvent(self.clock.now(), self.phase.value, text, kind, severity))
        self.say(text)

    def check_interrupt(self) -> None:
        if self.operator.landing.is_set():
            raise Interrupted()
        gone = self.source_check()
        if gone is not None:
            raise MissionAborted(gone, ExitCode.VEHICLE_FAILURE)

    async def within(self, what: str, timeout_s: float, aw: Awaitable[T]) -> T:
        """Await `aw` for at most timeout_s clock seconds; a land request interrupts it."""
        task = asyncio.ensure_future(aw)
        stopper = asyncio.ensure_future(self.operator.landing.wait())
        try:
            done, _ = await asyncio.wait({task, stopper}, timeout=answer_wait_s(
                self.clock, timeout_s), return_when=asyncio.FIRST_COMPLETED)  # fmt: skip
            if task in done:
                return task.result()
            if stopper in done:
                raise Interrupted()
            raise TimeoutError(f"{what}: not done within {timeout_s:g} s")
        finally:
            for t in (task, stopper):
                if not t.done():
                    t.cancel()
            await asyncio.gather(task, stopper, return_exceptions=True)

    async def each_vehicle(self, what: str, timeout_s: float,
                           make: Callable[[int, VehicleBackend], Awaitable[Any]]) -> None:
        """make(sysid, vehicle) for every vehicle concurrently, under one timeout; the first
        failure aborts the mission naming the step and the vehicle."""

        async def each(sysid: int, v: VehicleBackend) -> None:
            try:
                await make(sysid, v)
            except MissionAborted:
                raise
            except Exception as exc:  # any vehicle error ends this step for the mission
                raise MissionAborted(f"{what}: vehicle {sysid}: {exc}",
                                     ExitCode.VEHICLE_FAILURE) from exc  # fmt: skip

        async def group() -> None:
            async with asyncio.TaskGroup() as tg:
                for sysid, v in self.vehicles.items():
                    tg.create_task(each(sysid, v))

        try:
            await self.within(what, timeout_s, group())
        except* MissionAborted as eg:
            raise eg.exceptions[0] from None
        except* TimeoutError as eg:
            raise MissionAborted(str(eg.exceptions[0]), ExitCode.VEHICLE_FAILURE) from None

    async def each_vehicle_unstoppable(self, timeout_s: float,
                                       make: Callable[[int, VehicleBackend], Awaitable[Any]],
                                       ) -> None:  # fmt: skip
        """make(sysid, vehicle) for every vehicle, not interruptible (landing is what a land
        request wants); failures are logged, the others go on."""

        async def each(sysid: int, v: VehicleBackend) -> None:
            try:
                await make(sysid, v)
            except Exception:  # one vehicle's failure must not stop the others' landing
                log.exception("vehicle %d: %s failed", sysid, getattr(make, "__name__", "step"))

        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(answer_wait_s(self.clock, timeout_s)):
                await asyncio.gather(*(each(s, v) for s, v in self.vehicles.items()))
