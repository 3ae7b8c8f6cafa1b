"""Holds: every formation holds where it is, then the flight resumes or lands.

A hold starts with a supervisor finding of severity HOLD (a lost link, a stalled setpoint
stream), a route conflict (a second address vouching for a vehicle's sysid) or an operator's
hold. The control loop holds every formation at once (position holds
to the vehicles it has fresh data of; nothing to a lost one, whose own failsafe holds it). The
runner then waits, still noting the loop's events, until the cause is gone (the link is back,
the operator resumed) or its limit passes (`link_loss_abort_s`, `operator_hold_max_s`: then
everything lands), re-enters the driving mode on every vehicle and resumes each formation
where it paused. The time held does not count against the phase's own timeout.
"""

from __future__ import annotations

from collections.abc import Callable

from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.mission.runner.context import (
    FlightContext,
    MissionAborted,
    OperatorHold,
    RouteConflict,
)
from nsf_gcs.mission.runner.departure import MODE_CONFIRM_S, command_window_s, driving_intent
from nsf_gcs.runtime.backend import VehicleBackend
from nsf_gcs.runtime.control_loop import ControlLoop, LoopEvent
from nsf_gcs.runtime.supervisor import FindingKind, Severity
from nsf_gcs.runtime.telemetry import VehicleTelemetry

__all__ = ["handle_inbox_item", "hold_and_recover", "route_conflict"]

#: Setpoint holds stream for this long (clock s) before the vehicles re-enter their mode.
_SETTLE_BEFORE_RESUME_S = 0.2


async def handle_inbox_item(ctx: FlightContext, item: LoopEvent | OperatorHold) -> float:
    """React to one loop event or operator hold; returns how long (clock s) the formations
    were held (0 if they were not)."""
    if isinstance(item, OperatorHold):
        ctx.note("operator: hold", kind="operator_hold", severity=Severity.HOLD.value)
        return await hold_and_recover(ctx, item)
    note_event(ctx, item)
    if item.severity is Severity.HOLD:
        return await hold_and_recover(ctx, item)
    return 0.0


def note_event(ctx: FlightContext, event: LoopEvent) -> None:
    """Log a loop event; a safety abort ends the mission."""
    ctx.note(event.message, kind=event.kind.value, severity=event.severity.value)
    if event.severity is Severity.ABORT:
        raise MissionAborted(f"safety: {event.message}", ExitCode.CRITERIA)


def _loop(ctx: FlightContext) -> ControlLoop:
    assert ctx.loop is not None, "holds happen while the control loop runs"
    return ctx.loop


def route_conflict(ctx: FlightContext) -> RouteConflict | None:
    """The vehicles whose sysid a second address keeps vouching for, if any (link statistics
    of our MAVLink stack; never on the MAVSDK backend, whose server routes by itself)."""
    now = ctx.clock.now()
    sysids = tuple(s for s, v in ctx.vehicles.items()
                   if v.telemetry.link.route_conflict_active(now))  # fmt: skip
    if not sysids:
        return None
    rivals = ", ".join(f"vehicle {s} also from {ctx.vehicles[s].telemetry.link.rival}"
                       for s in sysids)  # fmt: skip
    return RouteConflict(sysids, f"route conflict: {rivals}")


async def hold_and_recover(ctx: FlightContext,
                           cause: LoopEvent | OperatorHold | RouteConflict) -> float:  # fmt: skip
    rt = ctx.runtime
    loop = _loop(ctx)
    start = ctx.clock.now()
    ctx.holds += 1
    if isinstance(cause, RouteConflict):
        loop.hold_all("route conflict")  # the loop found nothing: the runner holds it
        ctx.note(cause.message, kind="route_conflict", severity=Severity.HOLD.value)
    link_lost = isinstance(cause, LoopEvent) and cause.kind is FindingKind.LINK_LOST
    if link_lost and rt.link_loss == "land":
        assert isinstance(cause, LoopEvent)
        raise MissionAborted(f"{cause.message}; link-loss policy: land", ExitCode.VEHICLE_FAILURE)
    ctx.holding = True
    ctx.hold_since = start
    if isinstance(cause, OperatorHold):
        ctx.hold_cause, ctx.hold_limit_s = "operator", rt.operator_hold_max_s
    else:
        ctx.hold_cause, ctx.hold_limit_s = cause.message, rt.link_loss_abort_s
    try:
        if isinstance(cause, OperatorHold):
            await _operator_pause(ctx)  # then as after any hold: links, OFFBOARD, resume
            message = "operator: hold"
        else:
            ctx.note("every vehicle holds" + (
                f"; resuming if the link is back within {rt.link_loss_abort_s:g} s"
                if link_lost else "") + (
                f"; resuming when only the vehicle's own address speaks for it (within "
                f"{rt.link_loss_abort_s:g} s), else landing"
                if isinstance(cause, RouteConflict) else ""))  # fmt: skip
            message = cause.message
        await _hold_while(ctx, lambda: bool(loop.supervisor.lost_sysids or route_conflict(ctx)),
                          rt.link_loss_abort_s,
                          MissionAborted(f"{_unresolved(cause)} within {rt.link_loss_abort_s:g} "
                                         f"s ({message})", ExitCode.VEHICLE_FAILURE))  # fmt: skip
        # Back: vehicles whose offboard-loss failsafe switched them to hold re-enter their
        # mode (the loop has been streaming holds to them since their first fresh position).
        await ctx.within("resume", 1.0, ctx.clock.sleep(_SETTLE_BEFORE_RESUME_S))
        await ctx.each_vehicle("re-enter offboard", command_window_s(ctx) + MODE_CONFIRM_S,
                               lambda s, v: _reenter_driving_mode(ctx, s, v))  # fmt: skip
    finally:
        ctx.holding = False
        # Counted however the hold ends: a hold that ran out and landed everything was a hold
        # (summary.json's hold_time_s says what happened, not only what was resumed).
        held = ctx.clock.now() - start
        ctx.hold_clock_s += held
    for slot in loop.formations:
        if slot.name not in ctx.held_formations:  # the operator's own holds stay on
            loop.resume(slot)
    ctx.note(f"resumed after holding {held:.2f} s")
    return held


def _unresolved(cause: LoopEvent | OperatorHold | RouteConflict) -> str:
    return "route conflict not over" if isinstance(cause, RouteConflict) else "link not back"


async def _operator_pause(ctx: FlightContext) -> None:
    """Hold until the operator resumes, at most `operator_hold_max_s` (then land)."""
    limit = ctx.runtime.operator_hold_max_s
    ctx.note(f"every vehicle holds until the operator resumes (at most {limit:g} s)")
    try:
        await _hold_while(ctx, lambda: ctx.operator_holding, limit, MissionAborted(
            f"operator hold longer than {limit:g} s: landing", ExitCode.INTERRUPTED))
    finally:
        ctx.operator_holding = False
    ctx.note("operator: resume")


async def _hold_while(ctx: FlightContext, holding: Callable[[], bool], limit_s: float,
                      overdue: MissionAborted) -> None:  # fmt: skip
    """Wait while `holding()`, noting the loop's events; raise `overdue` after limit_s clock
    seconds. A land request, the emulator's end and a safety abort end it too."""
    deadline = ctx.clock.now() + limit_s
    while holding():
        ctx.check_interrupt()
        if ctx.clock.now() > deadline:
            raise overdue
        try:
            item = await ctx.inbox.get(ctx.clock.real_duration(0.1))
        except TimeoutError:
            continue
        if isinstance(item, LoopEvent):  # an operator hold is refused while one is on
            note_event(ctx, item)


async def _reenter_driving_mode(ctx: FlightContext, sysid: int, v: VehicleBackend) -> None:
    """Command the driving mode again and wait for a heartbeat sent after the command that
    shows it: a heartbeat from before a link loss proves nothing."""
    intent = driving_intent(ctx, sysid)
    sent_at = ctx.clock.now()
    await v.set_mode(intent)

    def switched(t: VehicleTelemetry) -> bool:
        return t.heard_after("heartbeat", sent_at) and t.mode_intent is intent

    await v.wait_until(switched, MODE_CONFIRM_S, f"mode {intent.value}")
    ctx.mode_confirmed_at[sysid] = ctx.clock.now()
