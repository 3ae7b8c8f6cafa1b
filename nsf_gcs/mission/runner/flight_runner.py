"""`FlightRunner`: one flight from connect to disarm, as a sequence of phases.

    connect -> preflight -> [control loop starts] arm -> take-off -> OFFBOARD -> form-up ->
    track -> land and disarm (always, whatever happened before)

Each phase is a coroutine of its own module (`departure`, `formation_flight`, `landing`);
holds are `holds`; operator requests come through the `OperatorChannel` (the console's keys
and the process's signals alike). Every step has a timeout (clock seconds); any failure ends
in hold-then-land of everything armed, and the outcome says why (`outcome.ExitCode`).

Results go to the output directory as the flight goes: ``timeseries.csv`` (flushed every
0.5 s), at the end the typed `FlightSummary` (the caller writes ``summary.json``) and the
paper-style plots.
"""

from __future__ import annotations

import asyncio
import gc
import logging
import time
from collections.abc import Callable, Mapping
from pathlib import Path

from nsf_gcs.mission.flight import Flight
from nsf_gcs.mission.flight_results import FlightRecorder, FormationInfo
from nsf_gcs.mission.outcome import ExitCode, FlightOutcome
from nsf_gcs.mission.runner import departure, formation_flight
from nsf_gcs.mission.runner.context import (
    FlightContext,
    FlightPhase,
    Interrupted,
    MissionAborted,
    OperatorHold,
    ProgressFn,
)
from nsf_gcs.mission.runner.landing import land_and_disarm
from nsf_gcs.mission.runner.loop_setup import (
    build_loop,
    build_slots,
    build_tables,
    recording_sampler,
)
from nsf_gcs.mission.runner.operator import OperatorChannel
from nsf_gcs.mission.runner.reporting import flight_summary, write_flight_plots
from nsf_gcs.mission.runner.status_view import flight_status
from nsf_gcs.mission.runner.vehicle_actions import act_on_vehicle, resume_held_formations
from nsf_gcs.mission.setup import robot_names
from nsf_gcs.mission.status import FlightStatus
from nsf_gcs.mission.summary import WallTime
from nsf_gcs.runtime.backend import VehicleBackend
from nsf_gcs.runtime.clock import Clock
from nsf_gcs.runtime.control_loop import FormationSlot, ReferenceTable

__all__ = ["FlightRunner"]

log = logging.getLogger("nsf_gcs.mission.runner")
_PROGRESS_PERIOD_S = 0.5
_DRIVEN = (FlightPhase.FORMUP, FlightPhase.TRACK)


def _formation_info(ctx: FlightContext, name: str,
                    slot: FormationSlot | None = None) -> FormationInfo:  # fmt: skip
    """The recorder's description of formation `name` (its safety tasks' limits once its
    controller exists)."""
    f = next(f for f in ctx.flight.formations if f.name == name)
    limits = {} if slot is None else {t.name: t.limit_m for t in slot.controller.safety_tasks}
    return FormationInfo(f.name, f.name, robot_names(f.mission), f.ground,
                         1.0 / ctx.runtime.control_rate_hz, limits)


class FlightRunner:
    """Flies `flight` on `vehicles` {sysid: backend}; see the module docstring."""

    def __init__(self, flight: Flight, vehicles: Mapping[int, VehicleBackend], clock: Clock,
                 out_dir: Path, *, operator: OperatorChannel | None = None,
                 say: Callable[[str], None] | None = None, progress: ProgressFn | None = None,
                 plots: bool = True,
                 source_check: Callable[[], str | None] | None = None) -> None:  # fmt: skip
        self.operator = operator or OperatorChannel()
        self.ctx = FlightContext(flight, vehicles, clock, out_dir, self.operator,
                                 say or (lambda text: log.info("%s", text)),
                                 source_check or (lambda: None))  # fmt: skip
        self.progress = progress
        self.plots = plots
        self.outcome: FlightOutcome | None = None  # once the flight is over
        self.operator.attach(self)

    @property
    def phase(self) -> FlightPhase:
        return self.ctx.phase

    def status(self) -> FlightStatus:
        """What an operator's display shows now (see `nsf_gcs.mission.status`)."""
        return flight_status(self.ctx, self.outcome)

    # --- operator requests (through the OperatorChannel) -------------------------------------
    def operator_hold(self) -> str | None:
        ctx = self.ctx
        loop = ctx.loop
        if loop is None or ctx.phase not in _DRIVEN:
            return "no formation is being driven"
        if ctx.operator_holding:
            return "an operator hold is already on"
        if ctx.holding:
            return "every formation holds already (until the link is back)"
        ctx.operator_holding = True
        loop.hold_all("operator")  # at once; the runner takes it from there
        ctx.inbox.put_nowait(OperatorHold())
        return None

    def operator_resume(self) -> str | None:
        if self.ctx.operator_holding:
            self.ctx.operator_holding = False  # the hold's wait notices and resumes
            return None
        if resume_held_formations(self.ctx):
            return None
        return "no operator hold is on"

    def operator_vehicle(self, sysid: int, action: str) -> str | None:
        return act_on_vehicle(self.ctx, sysid, action)

    # --- the flight --------------------------------------------------------------------------
    async def fly(self) -> FlightOutcome:
        """The whole flight; never raises for flight problems (the outcome says why)."""
        ctx = self.ctx
        flight = ctx.flight
        recorder = FlightRecorder(ctx.out_dir, [_formation_info(ctx, f.name)
                                                for f in flight.formations])  # fmt: skip
        tables = build_tables(flight)
        outcome = FlightOutcome(ExitCode.VEHICLE_FAILURE, "not flown")
        # Everything allocated so far (modules, configs, reference tables) lives for the whole
        # flight: out of the collector's sight, a full collection scans only what the flight
        # allocates (36 ms -> a few ms here), a pause the 30 Hz loop and the telemetry
        # timeout would otherwise feel.
        gc.collect()
        gc.freeze()
        wall_start, clock_start = time.monotonic(), ctx.clock.now()
        try:
            outcome = await self._fly(tables, recorder)
        finally:
            gc.unfreeze()  # back under the collector (a process may fly again)
            recorder.close()
        wall = WallTime(time.monotonic() - wall_start, ctx.clock.now() - clock_start)
        outcome.summary = flight_summary(ctx, outcome, recorder, wall)
        self.outcome = outcome
        if self.plots:
            await write_flight_plots(ctx, recorder)
        return outcome

    async def _fly(self, tables: dict[str, ReferenceTable],
                   recorder: FlightRecorder) -> FlightOutcome:  # fmt: skip
        ctx = self.ctx
        try:
            await departure.connect(ctx)
            await departure.preflight(ctx)
            departure.assign_roles(ctx)
        except Interrupted:
            return FlightOutcome(ExitCode.INTERRUPTED, f"interrupted: {self.operator.land_reason}")
        except MissionAborted as exc:
            ctx.note(f"mission not started: {exc}")
            return FlightOutcome(exc.code, str(exc))
        slots = build_slots(ctx.flight, ctx.vehicles, tables)
        for slot in slots:
            recorder.update_info(_formation_info(ctx, slot.name, slot))
        ctx.loop = build_loop(ctx.flight, ctx.clock, slots, ctx.inbox,
                              recording_sampler(recorder, ctx.last_errors))  # fmt: skip
        stop_loop = asyncio.Event()
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(ctx.loop.run(stop_loop), name="control loop")
                progress = tg.create_task(self._report_progress(), name="progress")
                try:
                    outcome = await self._airborne()
                finally:
                    await land_and_disarm(ctx)
                    stop_loop.set()
                    progress.cancel()
        except ExceptionGroup as eg:  # a crash of the loop itself: everything was landed above
            first = eg.exceptions[0]
            log.error("flight failed", exc_info=first)
            return FlightOutcome(ExitCode.VEHICLE_FAILURE, f"GCS failure: {first!r}")
        return outcome

    async def _airborne(self) -> FlightOutcome:
        ctx = self.ctx
        try:
            await departure.arm(ctx)
            await departure.take_off(ctx)
            await departure.enter_offboard(ctx)
            await formation_flight.form_up(ctx)
            await formation_flight.track(ctx)
            if ctx.vehicle_failures:
                return FlightOutcome(ExitCode.VEHICLE_FAILURE, "; ".join(ctx.vehicle_failures))
            return FlightOutcome(ExitCode.OK, "mission completed")
        except Interrupted:
            reason = self.operator.land_reason
            ctx.ending = f"interrupted ({reason}): landing"
            ctx.note(ctx.ending)
            return FlightOutcome(ExitCode.INTERRUPTED, f"interrupted: {reason}")
        except MissionAborted as exc:
            ctx.ending = f"abort: {exc}"
            ctx.note(ctx.ending)
            return FlightOutcome(exc.code, str(exc))

    async def _report_progress(self) -> None:
        if self.progress is None:
            return
        ctx = self.ctx
        while True:
            self.progress(ctx.phase.value, ctx.clock.now(), dict(ctx.last_errors))
            await asyncio.sleep(_PROGRESS_PERIOD_S)
