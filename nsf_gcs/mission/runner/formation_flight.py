"""The phases in which the control loop drives the formations: form-up, then tracking.

Both hand the formations to the loop and then handle the runner's inbox (the loop's events and
the operator's holds) until every formation reported its milestone: formed up, then reference
completed. The phase's timeout does not run while the formations hold.
"""

from __future__ import annotations

from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.mission.runner.context import FlightContext, FlightPhase, MissionAborted
from nsf_gcs.mission.runner.holds import handle_inbox_item, hold_and_recover, route_conflict
from nsf_gcs.mission.runner.vehicle_actions import (
    formation_hold_so_far,
    take_out_vehicles_off_mode,
)
from nsf_gcs.runtime.control_loop import LoopEvent, Progress

__all__ = ["form_up", "track"]

#: Tracking may take this much longer than the longest reference (clock s) before it is late.
_TRACK_MARGIN_S = 5.0
#: The inbox is looked at least this often (clock s) for a land request or a dead emulator.
_POLL_S = 0.5


async def form_up(ctx: FlightContext) -> None:
    ctx.phase = FlightPhase.FORMUP
    assert ctx.loop is not None
    ctx.note("form-up: converging to the reference's start")
    for slot in ctx.loop.formations:
        ctx.loop.formup(slot)
    await _until_every_formation(ctx, Progress.TRACK_STARTED, ctx.runtime.formup_timeout_s)


async def track(ctx: FlightContext) -> None:
    ctx.phase = FlightPhase.TRACK
    ctx.note("tracking the reference")
    await _until_every_formation(ctx, Progress.TRACK_DONE, ctx.flight.duration_s + _TRACK_MARGIN_S)
    flown = {f.name for f in ctx.flight.formations} - ctx.formations_out
    ctx.note("reference completed" if flown else "no formation left in the flight")


async def _until_every_formation(ctx: FlightContext, milestone: Progress,
                                 timeout_s: float) -> None:  # fmt: skip
    """Handle the inbox until every formation still in the flight reported `milestone`; time
    spent holding (all together, or one formation by the operator) is added to the timeout."""
    names = {f.name for f in ctx.flight.formations}
    reached: set[str] = set()
    deadline = ctx.clock.now() + timeout_s
    while not names - ctx.formations_out <= reached:
        ctx.check_interrupt()
        take_out_vehicles_off_mode(ctx)
        conflict = route_conflict(ctx)
        if conflict is not None:
            deadline += await hold_and_recover(ctx, conflict)
            continue
        remaining = deadline + formation_hold_so_far(ctx) - ctx.clock.now()
        if remaining <= 0.0:
            raise MissionAborted(f"{milestone.value.replace('_', ' ')} not reached within "
                                 f"{timeout_s:g} s", ExitCode.CRITERIA)  # fmt: skip
        try:
            item = await ctx.inbox.get(ctx.clock.real_duration(min(remaining, _POLL_S)))
        except TimeoutError:
            continue
        if isinstance(item, LoopEvent) and item.kind is milestone:
            if item.formation is not None:
                reached.add(item.formation)
            continue
        deadline += await handle_inbox_item(ctx, item)
