"""The mission state machine: connect -> preflight -> arm -> takeoff -> form-up -> track ->
land / stop -> disarm, for one or several formations of three vehicles in one GCS.

Every step has a timeout (clock seconds, i.e. sim seconds under a speed-up); any failure ends
in hold-then-land of everything that is armed, and the outcome says why. Exit codes:
0 flown within the pass criteria, 1 flown but outside them (or a safety abort), 2 bad config or
infeasible reference (nothing armed), 3 link or vehicle failure, 4 interrupted (SIGINT/SIGTERM).

Results go to the output directory as the flight goes: ``flight.tlog`` (every frame, both
directions), ``timeseries.csv`` (flushed every 0.5 s), and at the end ``summary.json`` and the
paper-style plots. The vehicles are reached through `open_vehicles` (our MAVLink stack) or
`open_mavsdk_vehicles` (MAVSDK); the loop and this runner only use the `VehicleBackend`
protocol. A mission file of several ``[[formations]]`` is flown as one mission per formation
(`Mission.split`); `plan_vehicles` and `MissionRunner` split what they are given.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import gc
import logging
import math
import time
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from nsf_gcs.mavlink.decoders import LandedState
from nsf_gcs.mavlink.modes import ModeIntent, intent_of_mode
from nsf_gcs.mavlink.tlog import TlogWriter
from nsf_gcs.mission.flight_results import FlightRecorder, FormationInfo, percentiles_ms
from nsf_gcs.mission.loader import ConfigError
from nsf_gcs.mission.model import Mission, VehicleConfig
from nsf_gcs.mission.results import summarize
from nsf_gcs.mission.setup import PreparedMission, build_controller, prepare_mission, robot_names
from nsf_gcs.runtime.backend import VehicleBackend
from nsf_gcs.runtime.clock import Clock, answer_wait_s
from nsf_gcs.runtime.control_loop import (
    ControlLoop,
    FormationSlot,
    LoopEvent,
    ReferenceTable,
    SetpointKind,
    TickSample,
)
from nsf_gcs.runtime.supervisor import SafetyLimits, SafetySupervisor, Severity
from nsf_gcs.runtime.telemetry import VehicleTelemetry

__all__ = ["ExitCode", "FlightOutcome", "FormationsTooClose", "MissionAborted", "MissionRunner",
           "VehiclePlan", "check_formations_apart", "one_per_formation",
           "plan_vehicles"]  # fmt: skip

log = logging.getLogger(__name__)
T = TypeVar("T")


class ExitCode(enum.IntEnum):
    OK = 0
    CRITERIA = 1
    BAD_CONFIG = 2
    VEHICLE_FAILURE = 3
    INTERRUPTED = 4


class MissionAborted(Exception):
    """The mission cannot go on; `code` is the exit code, the message says why."""

    def __init__(self, reason: str, code: ExitCode) -> None:
        super().__init__(reason)
        self.code = code


class _Interrupted(Exception):
    pass


def one_per_formation(missions: Sequence[Mission]) -> list[Mission]:
    """`missions` with each multi-formation mission split into one mission per formation
    (in file order); raises ConfigError when two formations of the flight share a name (the
    results are named after them)."""
    flat = [part for m in missions for part in m.split()]
    names = [m.mission.name for m in flat]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ConfigError(f"formation name(s) {', '.join(repeated)} used more than once in "
                          "this flight; give each mission / formation a distinct name")
    return flat


class FormationsTooClose(ValueError):
    """Two formations' references bring robots of different formations too close."""


def check_formations_apart(prepared: Sequence[PreparedMission]) -> None:
    """Refuse references that bring robots of two different formations closer than the larger
    of their missions' `safety.min_separation_m` at some time of the flight.

    Each reference is sampled every `safety.check_step_s` (the smallest of the missions) over
    the longest duration; a shorter mission's robots are taken at its last reference point
    afterwards. Only pairs whose swept bounding boxes come within the distance are compared,
    so far-apart formations cost one box test. The form-up transit is not checked.
    Raises FormationsTooClose naming the two robots, their formations and the first time.
    """
    if len(prepared) < 2:
        return
    step = min(p.mission.safety.check_step_s for p in prepared)
    horizon = max(p.duration_s for p in prepared)
    times = np.arange(0.0, horizon + 0.5 * step, step)
    tracks = [p.reference.positions(np.minimum(times, p.duration_s)) for p in prepared]  # (N,3,3)
    boxes = [(x.reshape(-1, 3).min(axis=0), x.reshape(-1, 3).max(axis=0)) for x in tracks]
    for a in range(len(prepared)):
        for b in range(a + 1, len(prepared)):
            limit = max(prepared[a].mission.safety.min_separation_m,
                        prepared[b].mission.safety.min_separation_m)
            (lo_a, hi_a), (lo_b, hi_b) = boxes[a], boxes[b]
            if np.any(lo_a - limit > hi_b) or np.any(lo_b - limit > hi_a):
                continue
            # (N, 3 robots of a, 3 robots of b)
            gap = np.linalg.norm(tracks[a][:, :, None, :] - tracks[b][:, None, :, :], axis=-1)
            close = np.argwhere(gap < limit)
            if close.size:
                k, i, j = (int(v) for v in close[0])
                ma, mb = prepared[a].mission, prepared[b].mission
                raise FormationsTooClose(
                    f"formations {ma.mission.name} and {mb.mission.name}: "
                    f"{robot_names(ma)[i]} and {robot_names(mb)[j]} {gap[k, i, j]:.2f} m apart "
                    f"at t = {times[k]:.2f} s (safety.min_separation_m = {limit:g})")


@dataclass(frozen=True)
class VehiclePlan:
    """One vehicle of the flight: which mission (formation) and robot it is, and how to reach
    it."""

    mission_index: int
    config: VehicleConfig
    sysid: int
    url: str


def plan_vehicles(missions: Sequence[Mission],
                  urls: dict[int, str] | None = None) -> list[VehiclePlan]:  # fmt: skip
    """Every vehicle of `missions` with its sysid and URL (`urls` by sysid overrides the files;
    the default URL of sysid s is udpin://127.0.0.1:(14539 + s), PX4 SITL's API port).
    `mission_index` is that of `one_per_formation(missions)`."""
    plans: list[VehiclePlan] = []
    for m_index, mission in enumerate(one_per_formation(missions)):
        for vehicle in mission.vehicles:
            sysid = mission.sysid_of(vehicle)
            default = f"udpin://127.0.0.1:{14539 + sysid}"
            url = (urls or {}).get(sysid) or vehicle.link_url or default
            plans.append(VehiclePlan(m_index, vehicle, sysid, url))
    sysids = [p.sysid for p in plans]
    duplicates = sorted({s for s in sysids if sysids.count(s) > 1})
    if duplicates:
        raise ConfigError(f"sysid(s) {duplicates} used by more than one vehicle across the "
                          "missions; give each vehicle a distinct `sysid`")  # fmt: skip
    return plans


@dataclass
class FlightOutcome:
    code: ExitCode
    reason: str
    summary: dict[str, Any] = field(default_factory=dict)


ProgressFn = Callable[[str, float, dict[str, float]], None]  # phase, mission clock s, errors


class MissionRunner:
    """Flies `missions` on `vehicles` {sysid: backend}; see the module. Missions of several
    formations are split (`one_per_formation`), as `plan_vehicles` does for `plans`."""

    def __init__(
        self,
        missions: Sequence[Mission],
        plans: Sequence[VehiclePlan],
        vehicles: dict[int, VehicleBackend],
        clock: Clock,
        out_dir: Path,
        *,
        say: Callable[[str], None] | None = None,
        progress: ProgressFn | None = None,
        plots: bool = True,
        source_check: Callable[[], str | None] | None = None,
    ) -> None:
        self.missions = one_per_formation(missions)
        # Says why the vehicles' source (the built-in emulator) is gone; None while it runs.
        self.source_check = source_check or (lambda: None)
        self.plans = list(plans)
        self.vehicles = vehicles
        self.clock = clock
        self.out_dir = out_dir
        self.say = say or (lambda text: log.info("%s", text))
        self.progress = progress
        self.plots = plots
        self.runtime = self.missions[0].runtime  # one loop: its settings come from mission 1
        self.stop_requested = asyncio.Event()
        self.stop_reason = ""
        self.phase = "connect"
        self.events_log: list[dict[str, Any]] = []
        self.loop: ControlLoop | None = None
        self._armed: set[int] = set()
        self._last_errors: dict[str, float] = {}
        self._holds = 0
        self._hold_clock_s = 0.0
        self._operator_hold = asyncio.Event()  # set while an operator's hold is on

    # --- helpers ---------------------------------------------------------------------------
    def request_stop(self, reason: str) -> None:
        self.stop_reason = reason
        self.stop_requested.set()

    def request_hold(self) -> bool:
        """An operator's hold: every formation holds where it is until `request_resume`
        (or `operator_hold_max_s`, then everything lands). False if nothing is being driven
        (before form-up, after the reference, while landing) or a hold is already on."""
        loop = self.loop
        if loop is None or self.phase not in ("formup", "track") or self._operator_hold.is_set():
            return False
        self._operator_hold.set()
        loop.hold_all("operator")
        loop.events.put(LoopEvent("operator_hold", Severity.HOLD, None, (), self.clock.now(),
                                  "operator: hold"))  # fmt: skip
        return True

    def request_resume(self) -> bool:
        """End an operator's hold; False if there is none."""
        if not self._operator_hold.is_set():
            return False
        self._operator_hold.clear()
        return True

    def _note(self, text: str, **extra: Any) -> None:
        self.events_log.append({"t_clock": round(self.clock.now(), 3), "phase": self.phase,
                                "message": text, **extra})  # fmt: skip
        self.say(text)

    async def _within(self, what: str, timeout_s: float, aw: Awaitable[T]) -> T:
        """Await `aw` for at most timeout_s clock seconds; stop requests interrupt it."""
        task = asyncio.ensure_future(aw)
        stopper = asyncio.ensure_future(self.stop_requested.wait())
        try:
            done, _ = await asyncio.wait({task, stopper}, timeout=answer_wait_s(
                self.clock, timeout_s), return_when=asyncio.FIRST_COMPLETED)  # fmt: skip
            if task in done:
                return task.result()
            if stopper in done:
                raise _Interrupted()
            raise TimeoutError(f"{what}: not done within {timeout_s:g} s")
        finally:
            for t in (task, stopper):
                if not t.done():
                    t.cancel()
            with contextlib.suppress(BaseException):
                await asyncio.gather(task, stopper, return_exceptions=True)

    async def _all(self, what: str, timeout_s: float,
                   make: Callable[[int, VehicleBackend], Awaitable[Any]]) -> None:  # fmt: skip
        """Run make(sysid, vehicle) for every vehicle concurrently under one timeout."""
        async def each(sysid: int, v: VehicleBackend) -> None:
            try:
                await make(sysid, v)
            except MissionAborted:
                raise
            except Exception as exc:
                raise MissionAborted(f"{what}: vehicle {sysid}: {exc}",
                                     ExitCode.VEHICLE_FAILURE) from exc  # fmt: skip

        async def group() -> None:
            async with asyncio.TaskGroup() as tg:
                for sysid, v in self.vehicles.items():
                    tg.create_task(each(sysid, v))

        try:
            await self._within(what, timeout_s, group())
        except* MissionAborted as eg:
            raise eg.exceptions[0] from None
        except* TimeoutError as eg:
            raise MissionAborted(str(eg.exceptions[0]), ExitCode.VEHICLE_FAILURE) from None

    def _check_source(self) -> None:
        gone = self.source_check()
        if gone is not None:
            raise MissionAborted(gone, ExitCode.VEHICLE_FAILURE)

    def _plan(self, sysid: int) -> VehiclePlan:
        return next(p for p in self.plans if p.sysid == sysid)

    # --- the flight ------------------------------------------------------------------------
    async def fly(self) -> FlightOutcome:
        """The whole mission; never raises for flight problems (the outcome says why)."""
        prepared = []
        try:
            for m in self.missions:
                prepared.append(prepare_mission(m))
        except Exception as exc:  # ReferenceDefinitionError / InfeasibleReference
            return FlightOutcome(ExitCode.BAD_CONFIG, f"reference cannot be flown: {exc}")
        infos = [FormationInfo(m.mission.name, m.mission.name, robot_names(m), m.ground,
                               1.0 / self.runtime.control_rate_hz) for m in self.missions]
        recorder = FlightRecorder(self.out_dir, infos)
        outcome = FlightOutcome(ExitCode.VEHICLE_FAILURE, "not flown")
        # Everything allocated so far (modules, configs, reference tables) lives for the whole
        # flight: out of the collector's sight, a full collection scans only what the flight
        # allocates (36 ms -> a few ms here), a pause the 30 Hz loop and the telemetry
        # timeout would otherwise feel.
        gc.collect()
        gc.freeze()
        wall_start, clock_start = time.monotonic(), self.clock.now()
        try:
            outcome = await self._fly(prepared, recorder)
        finally:
            gc.unfreeze()  # back under the collector (a process may fly again)
            recorder.close()
        wall_s, clock_s = time.monotonic() - wall_start, self.clock.now() - clock_start
        outcome.summary = self._summary(outcome, recorder)
        # The one section measured on the wall clock: everything else is on the flight's
        # clock, so that a lockstep flight's summary is the same on every run.
        outcome.summary["wall"] = {"flight_s": wall_s,
                                   "clock_per_wall_s": clock_s / wall_s if wall_s > 0 else None}
        return outcome

    async def _fly(self, prepared: list[Any], recorder: FlightRecorder) -> FlightOutcome:
        rt = self.runtime
        # Tabulating the references takes ~0.1 s of CPU per formation: done before the
        # vehicles are heard, so that it never stalls the telemetry the loop will fly on.
        slots = self._slots(prepared)
        try:
            await self._connect()
            await self._preflight()
        except _Interrupted:
            return FlightOutcome(ExitCode.INTERRUPTED, f"interrupted: {self.stop_reason}")
        except MissionAborted as exc:
            self._note(f"mission not started: {exc}")
            return FlightOutcome(exc.code, str(exc))
        loop = ControlLoop(
            self.clock, slots, SafetySupervisor(self._limits()), rate_hz=rt.control_rate_hz,
            setpoint=SetpointKind(rt.setpoint), max_speed_m_s={
                p.sysid: p.config.max_speed_m_s for p in self.plans},
            compensators=self._compensators(), on_sample=self._sampler(recorder),
            acceleration_feedforward=rt.acceleration_feedforward,
            alignment=rt.tick_alignment,
        )  # fmt: skip
        self.loop = loop
        stop_loop = asyncio.Event()
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(loop.run(stop_loop), name="control loop")
                progress = tg.create_task(self._progress_task(), name="progress")
                try:
                    outcome = await self._flight(loop, slots)
                finally:
                    await self._land_and_disarm(loop, slots)
                    stop_loop.set()
                    progress.cancel()
        except ExceptionGroup as eg:  # a crash of the loop itself: everything was landed above
            first = eg.exceptions[0]
            log.error("flight failed", exc_info=first)
            return FlightOutcome(ExitCode.VEHICLE_FAILURE, f"GCS failure: {first!r}")
        return outcome

    def _limits(self) -> SafetyLimits:
        s = self.missions[0].safety
        return SafetyLimits(
            telemetry_timeout_s=self.runtime.telemetry_timeout_s,
            setpoint_max_age_s=s.setpoint_max_age_s, min_altitude_m=s.min_altitude_m,
            min_separation_m=s.min_separation_m, abort_separation_m=s.abort_separation_m,
            geofence_min_m=s.geofence_min_m, geofence_max_m=s.geofence_max_m,
            speed_margin=s.speed_margin,
        )  # fmt: skip

    def _compensators(self) -> dict[int, Any] | None:
        if self.runtime.setpoint != "manual":
            return None
        from nsf_gcs.runtime.compensator import ArDroneCompensator

        return {p.sysid: ArDroneCompensator() for p in self.plans if not p.config.ground}

    def _sampler(self, recorder: FlightRecorder) -> Callable[[TickSample], None]:
        def on_sample(sample: TickSample) -> None:
            recorder.record(sample)
            e = sample.error
            self._last_errors = {
                "centroid_m": float(np.linalg.norm(e[0:3])),
                "shape_m": float(np.max(np.abs(e[3:5]))),
                "angles_deg": float(np.degrees(np.max(np.abs(e[5:9])))),
                "t_mission": sample.t_mission,
            }
        return on_sample

    def _slots(self, prepared: list[Any]) -> list[FormationSlot]:
        rt = self.runtime
        slots = []
        for m_index, (mission, prep) in enumerate(zip(self.missions, prepared, strict=True)):
            by_name = {p.config.name: p for p in self.plans if p.mission_index == m_index}
            robots = [self.vehicles[by_name[v.name].sysid] for v in mission.robot_vehicles()]
            table = ReferenceTable.build(prep.reference, mission.mission.duration_s,
                                         1.0 / rt.control_rate_hz)  # fmt: skip
            slots.append(FormationSlot(
                mission.mission.name, robots, mission.ground, build_controller(mission), table,
                formup_tolerance_m=rt.formup_tolerance_m,
                formup_tolerance_rad=rt.formup_tolerance_rad, settle_s=rt.formup_settle_s))
        return slots

    # --- phases before the loop --------------------------------------------------------------
    async def _connect(self) -> None:
        self.phase = "connect"
        rt = self.runtime
        self._note(f"connecting to {len(self.vehicles)} vehicles "
                   f"(timeout {rt.connect_timeout_s:g} s)")  # fmt: skip

        async def connect(sysid: int, v: VehicleBackend) -> None:
            await v.wait_heartbeat(rt.connect_timeout_s)
            hb = v.telemetry.heartbeat
            plan = self._plan(sysid)
            if hb is None or v.telemetry.flavour is None:
                raise MissionAborted(f"vehicle {sysid} ({plan.config.name}): unsupported "
                                     "autopilot or vehicle type", ExitCode.BAD_CONFIG)
            is_rover = v.telemetry.flavour.vehicle_class.value == "ground"
            if is_rover != plan.config.ground:
                raise MissionAborted(
                    f"vehicle {sysid} ({plan.config.name}) is configured as a "
                    f"{plan.config.kind} but reports MAV_TYPE {hb.mav_type}", ExitCode.BAD_CONFIG)

        await self._all("connect", rt.connect_timeout_s + 1.0, connect)

    async def _preflight(self) -> None:
        self.phase = "preflight"
        rt = self.runtime
        now = self.clock.now

        def ready(plan: VehiclePlan) -> Callable[[VehicleTelemetry], bool]:
            def check(t: VehicleTelemetry) -> bool:
                health = t.health
                battery = t.battery
                return (t.age_s("position", now()) < rt.telemetry_timeout_s
                        and health is not None and health.gyro_ok and health.accel_ok
                        and battery is not None
                        and not (battery.remaining_frac < rt.min_battery_frac)
                        and (plan.config.ground or t.home_alt_amsl_m is not None))  # fmt: skip
            return check

        async def check(sysid: int, v: VehicleBackend) -> None:
            plan = self._plan(sysid)
            try:
                await v.wait_until(ready(plan), 10.0, "preflight")
            except TimeoutError:
                raise MissionAborted(self._preflight_problem(plan, v.telemetry),
                                     ExitCode.VEHICLE_FAILURE) from None  # fmt: skip
            if v.telemetry.armed:
                raise MissionAborted(f"vehicle {sysid}: already armed; refusing to take over",
                                     ExitCode.VEHICLE_FAILURE)  # fmt: skip

        await self._all("preflight", 12.0, check)
        self._note("preflight passed: health, battery, position estimate, reference checked")

    def _preflight_problem(self, plan: VehiclePlan, t: VehicleTelemetry) -> str:
        who = f"vehicle {plan.sysid} ({plan.config.name})"
        if t.age_s("position", self.clock.now()) >= self.runtime.telemetry_timeout_s:
            return f"{who}: no position estimate"
        h = t.health
        if h is None or not (h.gyro_ok and h.accel_ok):
            return f"{who}: sensors not healthy"
        b = t.battery
        if b is None:
            return f"{who}: no battery status"
        if b.remaining_frac < self.runtime.min_battery_frac:
            return (f"{who}: battery {b.remaining_frac:.0%} below "
                    f"{self.runtime.min_battery_frac:.0%}")  # fmt: skip
        return f"{who}: no home position"

    # --- the flight proper ------------------------------------------------------------------
    async def _flight(self, loop: ControlLoop, slots: list[FormationSlot]) -> FlightOutcome:
        rt = self.runtime
        try:
            self.phase = "arm"
            await self._arm_and_takeoff()
            self.phase = "offboard"
            for slot in slots:
                loop.hold(slot, "entering offboard")  # streams position holds from now on
            await self._within("setpoints", 5.0, self.clock.sleep(0.3))
            await self._all("offboard", 10.0, self._enter_offboard)
            self.phase = "formup"
            self._note("form-up: converging to the reference's start")
            for slot in slots:
                loop.formup(slot)
            await self._until(loop, "track_started", len(slots), rt.formup_timeout_s)
            self.phase = "track"
            self._note("tracking the reference")
            duration = max(m.mission.duration_s for m in self.missions)
            await self._until(loop, "track_done", len(slots), duration + 5.0)
            self._note("reference completed")
            return FlightOutcome(ExitCode.OK, "mission completed")
        except _Interrupted:
            self._note(f"interrupted ({self.stop_reason}): landing")
            return FlightOutcome(ExitCode.INTERRUPTED, f"interrupted: {self.stop_reason}")
        except MissionAborted as exc:
            self._note(f"abort: {exc}")
            return FlightOutcome(exc.code, str(exc))

    async def _arm_and_takeoff(self) -> None:
        rt = self.runtime

        async def arm(sysid: int, v: VehicleBackend) -> None:
            await v.arm()
            self._armed.add(sysid)

        await self._all("arm", 10.0, arm)
        self._note("armed")
        self.phase = "takeoff"

        def altitude(plan: VehiclePlan) -> float:
            if rt.takeoff_altitude_m is not None:
                return rt.takeoff_altitude_m
            z = plan.config.initial_position_m[2]
            return z if z > 0.0 else self.missions[plan.mission_index].safety.min_altitude_m + 0.5

        async def takeoff(sysid: int, v: VehicleBackend) -> None:
            plan = self._plan(sysid)
            if plan.config.ground:
                return
            target = altitude(plan)
            await v.takeoff(target)

            def up(t: VehicleTelemetry) -> bool:
                pos = t.position
                return (pos is not None and t.landed_state is LandedState.IN_AIR
                        and pos.position_enu[2] >= target - 0.15)  # fmt: skip

            await v.wait_until(up, rt.takeoff_timeout_s, f"takeoff to {target:g} m")

        self._note("taking off")
        await self._all("takeoff", rt.takeoff_timeout_s + 1.0, takeoff)
        self._note("airborne")

    def _driving_intent(self, sysid: int) -> ModeIntent:
        """OFFBOARD, or MANUAL for a quad flown through the GCS-side compensator."""
        if self.runtime.setpoint == "manual" and not self._plan(sysid).config.ground:
            return ModeIntent.MANUAL
        return ModeIntent.OFFBOARD

    async def _enter_offboard(self, sysid: int, v: VehicleBackend) -> None:
        intent = self._driving_intent(sysid)
        await v.set_mode(intent)
        await v.wait_mode(intent, 3.0)

    async def _until(self, loop: ControlLoop, kind: str, count: int, timeout_s: float) -> None:
        """Handle loop events until `count` events of `kind` arrived; the timeout does not run
        while the formation holds (time spent holding is added to it)."""
        seen = 0
        deadline = self.clock.now() + timeout_s
        while seen < count:
            if self.stop_requested.is_set():
                raise _Interrupted()
            self._check_source()
            remaining = deadline - self.clock.now()
            if remaining <= 0.0:
                raise MissionAborted(f"{kind.replace('_', ' ')} not reached within "
                                     f"{timeout_s:g} s", ExitCode.CRITERIA)  # fmt: skip
            try:
                event = await loop.events.get(self.clock.real_duration(min(remaining, 0.5)))
            except TimeoutError:
                continue
            if event.kind == kind:
                seen += 1
                continue
            held_for = await self._handle(loop, event)
            deadline += held_for

    async def _handle(self, loop: ControlLoop, event: LoopEvent) -> float:
        """React to one loop event; returns how long (clock s) the formation was held."""
        self._note(event.message, event=event.kind, severity=event.severity.value)
        if event.severity is Severity.ABORT:
            raise MissionAborted(f"safety: {event.message}", ExitCode.CRITERIA)
        if event.severity is not Severity.HOLD:
            return 0.0
        return await self._hold_and_recover(loop, event)

    async def _hold_and_recover(self, loop: ControlLoop, event: LoopEvent) -> float:
        rt = self.runtime
        start = self.clock.now()
        self._holds += 1
        if event.kind == "link_lost" and rt.link_loss == "land":
            raise MissionAborted(f"{event.message}; link-loss policy: land",
                                 ExitCode.VEHICLE_FAILURE)  # fmt: skip
        if event.kind == "operator_hold":
            await self._operator_pause(loop)  # then as after any hold: links, OFFBOARD, resume
        else:
            self._note("every vehicle holds" + (
                f"; resuming if the link is back within {rt.link_loss_abort_s:g} s"
                if event.kind == "link_lost" else ""))  # fmt: skip
        await self._hold_while(loop, lambda: bool(loop.supervisor.lost_sysids),
                               rt.link_loss_abort_s, MissionAborted(
                                   f"link not back within {rt.link_loss_abort_s:g} s "
                                   f"({event.message})", ExitCode.VEHICLE_FAILURE))  # fmt: skip
        # Back: vehicles whose offboard-loss failsafe switched them to hold re-enter OFFBOARD
        # (the loop has been streaming holds to them since their first fresh position).
        await self._within("resume", 1.0, self.clock.sleep(0.2))
        await self._all("re-enter offboard", 10.0, self._reenter_offboard)
        for slot in loop.formations:
            loop.resume(slot)
        held = self.clock.now() - start
        self._hold_clock_s += held
        self._note(f"resumed after holding {held:.2f} s")
        return held

    async def _operator_pause(self, loop: ControlLoop) -> None:
        """Hold until the operator resumes, at most `operator_hold_max_s` (then land)."""
        limit = self.runtime.operator_hold_max_s
        self._note(f"every vehicle holds until the operator resumes (at most {limit:g} s)")
        try:
            await self._hold_while(loop, self._operator_hold.is_set, limit, MissionAborted(
                f"operator hold longer than {limit:g} s: landing", ExitCode.INTERRUPTED))
        finally:
            self._operator_hold.clear()
        self._note("operator: resume")

    async def _hold_while(self, loop: ControlLoop, holding: Callable[[], bool],
                          limit_s: float, overdue: MissionAborted) -> None:  # fmt: skip
        """Wait while `holding()`, noting the loop's events; raise `overdue` after limit_s
        clock seconds. A stop request, the emulator's end and a safety abort end it too."""
        deadline = self.clock.now() + limit_s
        while holding():
            if self.stop_requested.is_set():
                raise _Interrupted()
            self._check_source()
            if self.clock.now() > deadline:
                raise overdue
            with contextlib.suppress(TimeoutError):
                other = await loop.events.get(self.clock.real_duration(0.1))
                self._note(other.message, event=other.kind, severity=other.severity.value)
                if other.severity is Severity.ABORT:
                    raise MissionAborted(f"safety: {other.message}", ExitCode.CRITERIA)

    async def _reenter_offboard(self, sysid: int, v: VehicleBackend) -> None:
        """Command the driving mode again and wait for a heartbeat sent after the command
        that shows it: a heartbeat from before a link loss proves nothing."""
        intent = self._driving_intent(sysid)
        sent_at = self.clock.now()
        await v.set_mode(intent)

        def switched(t: VehicleTelemetry) -> bool:
            hb, flavour, stamp = t.heartbeat, t.flavour, t.received_at("heartbeat")
            return (hb is not None and flavour is not None and stamp is not None
                    and stamp > sent_at and intent_of_mode(flavour, hb.custom_mode) is intent)

        await v.wait_until(switched, 3.0, f"mode {intent.value}")

    # --- ending ----------------------------------------------------------------------------
    async def _land_and_disarm(self, loop: ControlLoop, slots: list[FormationSlot]) -> None:
        """Land every quad, stop every rover, disarm. Best effort, every step bounded.

        A vehicle that does not acknowledge (e.g. its link is down) is asked again every
        0.5 s until `land_timeout_s`; meanwhile the loop keeps the others holding."""
        gone = self.source_check()
        if not self._armed or gone is not None:
            for slot in slots:
                loop.stop(slot)
            if gone is not None:
                self._note(f"nothing to land: {gone}")
            return
        self.phase = "land"
        rt = self.runtime
        clock = self.clock
        loop.hold_all("landing")
        deadline = clock.now() + rt.land_timeout_s

        async def land(sysid: int, v: VehicleBackend) -> None:
            while clock.now() < deadline:
                try:
                    await v.land()
                    return
                except Exception as exc:
                    log.warning("vehicle %d: land not acknowledged (%s); retrying", sysid, exc)
                    await clock.sleep(0.5)

        # Not interruptible by a stop request: landing is what a stop request wants.
        await _bounded(self._all_unstoppable(rt.land_timeout_s + 2.0, land),
                       answer_wait_s(clock, rt.land_timeout_s + 3.0))  # fmt: skip
        for slot in slots:
            loop.stop(slot)

        def down(t: VehicleTelemetry) -> bool:
            return t.landed_state is LandedState.ON_GROUND

        async def settle_and_disarm(sysid: int, v: VehicleBackend) -> None:
            with contextlib.suppress(Exception):
                await v.wait_until(down, max(1.0, deadline - clock.now()), "landed")
            with contextlib.suppress(Exception):
                await v.wait_until(lambda t: not t.armed, 3.0, "auto-disarm")
            for _ in range(3):
                if not v.telemetry.armed:
                    return
                with contextlib.suppress(Exception):
                    await v.disarm()
                    await v.wait_until(lambda t: not t.armed, 2.0, "disarmed")

        await _bounded(self._all_unstoppable(rt.land_timeout_s + 12.0, settle_and_disarm),
                       answer_wait_s(clock, rt.land_timeout_s + 13.0))  # fmt: skip
        still = [s for s, v in self.vehicles.items() if v.telemetry.armed]
        self._note("landed and disarmed" if not still else f"still armed: {still}")

    async def _all_unstoppable(self, timeout_s: float,
                               make: Callable[[int, VehicleBackend], Awaitable[Any]]) -> None:
        async with asyncio.timeout(answer_wait_s(self.clock, timeout_s)):
            await asyncio.gather(*(make(s, v) for s, v in self.vehicles.items()),
                                 return_exceptions=True)  # fmt: skip

    async def _progress_task(self) -> None:
        if self.progress is None:
            return
        while True:
            self.progress(self.phase, self.clock.now(), dict(self._last_errors))
            await asyncio.sleep(0.5)

    # --- summary ---------------------------------------------------------------------------
    def _summary(self, outcome: FlightOutcome, recorder: FlightRecorder) -> dict[str, Any]:
        loop = self.loop
        per_formation: list[dict[str, Any]] = []
        passed_all = True
        for mission in self.missions:
            name = mission.mission.name
            result = recorder.result(name)
            entry: dict[str, Any] = {"mission": name, "samples": recorder.samples(name),
                                     "formup_time_s": recorder.formup_duration_s(name)}
            criteria = mission.criteria_for_flight
            if result is not None and result.t[-1] >= criteria.transient_s:
                s = summarize(result, criteria, mission.safety)
                entry |= s.to_dict()
                passed_all &= s.passed
                if self.plots:
                    from nsf_gcs.mission.plots import write_plots

                    with contextlib.suppress(Exception):
                        write_plots(result, self.out_dir if len(self.missions) == 1
                                    else self.out_dir / name)  # fmt: skip
                entry["latency_ms"] = percentiles_ms(recorder.loop_column(name, "compute_ms"))
                entry["position_age_ms"] = percentiles_ms(
                    recorder.loop_column(name, "position_age_ms"))
            else:
                passed_all = False
                entry["passed"] = False
            per_formation.append(entry)
        if outcome.code is ExitCode.OK and not passed_all:
            outcome.code = ExitCode.CRITERIA
            outcome.reason = "mission completed outside its pass criteria"
        links = {}
        for sysid, v in self.vehicles.items():
            st = v.telemetry.link
            links[str(sysid)] = {"received": st.received, "lost": st.lost,
                                 "loss_fraction": st.loss_fraction}  # fmt: skip
        stats = loop.stats if loop is not None else None
        flight: dict[str, Any] = {
            "exit_code": int(outcome.code),
            "exit_reason": outcome.reason,
            "control_rate_hz": self.runtime.control_rate_hz,
            "setpoint": self.runtime.setpoint,
            "speedup": self.clock.speedup,
            "loop_ticks": stats.ticks if stats else 0,
            "missed_cycles": stats.missed_cycles if stats else 0,
            "loop_latency_ms": percentiles_ms(stats.compute_ms if stats else []),
            "min_separation_flight_m": (loop.supervisor.min_separation_seen_m
                                        if loop and math.isfinite(
                                            loop.supervisor.min_separation_seen_m) else None),
            "holds": self._holds,
            "hold_time_s": self._hold_clock_s,
            "links": links,
            "events": self.events_log,
        }  # fmt: skip
        if len(per_formation) == 1:
            return per_formation[0] | flight
        # Several formations: the full entries in flight order, and the verdicts by name.
        return {"formations": per_formation, "passed": passed_all,
                "by_formation": {e["mission"]: {k: e.get(k) for k in (
                    "passed", "samples", "formup_time_s", "rms_error")} for e in per_formation},
                } | flight  # fmt: skip


async def _bounded(aw: Awaitable[Any], real_timeout_s: float) -> None:
    with contextlib.suppress(TimeoutError, Exception):
        async with asyncio.timeout(real_timeout_s):
            await aw


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    import json

    from nsf_gcs.mission.results import _json_safe

    path.write_text(json.dumps(_json_safe(summary), indent=2) + "\n", encoding="utf-8")


def open_tlog(out_dir: Path) -> TlogWriter:
    return TlogWriter(out_dir / "flight.tlog", flush_interval_s=0.5)
