"""The flight's `FlightSummary` from what the runner, the loop and the recorder saw, and the
paper-style plots of each formation that tracked (written off the event loop)."""

from __future__ import annotations

import asyncio
import logging
import math

from nsf_gcs.mission.flight_results import FlightRecorder
from nsf_gcs.mission.outcome import ExitCode, FlightOutcome
from nsf_gcs.mission.results import summarize
from nsf_gcs.mission.runner.context import FlightContext
from nsf_gcs.mission.simulate import SimulationResult
from nsf_gcs.mission.summary import (
    FlightSummary,
    FormationSummary,
    LinkSummary,
    NetworkSummary,
    Percentiles,
    WallTime,
)
from nsf_gcs.runtime.link import LinkStats, MavlinkLink, SysidStats

__all__ = ["flight_summary", "write_flight_plots"]

log = logging.getLogger("nsf_gcs.mission.runner")


def _tracked(result: SimulationResult | None, transient_s: float) -> SimulationResult | None:
    """The formation's tracking samples, if it tracked past its transient."""
    return result if result is not None and result.t[-1] >= transient_s else None


def formation_summaries(ctx: FlightContext,
                        recorder: FlightRecorder) -> tuple[FormationSummary, ...]:  # fmt: skip
    out = []
    for f in ctx.flight.formations:
        criteria = f.mission.criteria_for_flight
        result = _tracked(recorder.result(f.name), criteria.transient_s)
        safety = recorder.safety(f.name)
        assignment = ctx.assignments.get(f.name)
        if result is None:
            out.append(FormationSummary(f.name, recorder.samples(f.name),
                                        recorder.formup_duration_s(f.name), None,
                                        safety=safety, assignment=assignment))  # fmt: skip
            continue
        out.append(FormationSummary(
            f.name, recorder.samples(f.name), recorder.formup_duration_s(f.name),
            summarize(result, criteria, f.mission.safety),
            Percentiles.of(recorder.loop_column(f.name, "compute_ms")),
            Percentiles.of(recorder.loop_column(f.name, "position_age_ms")),
            safety, assignment))
    return tuple(out)


def flight_summary(ctx: FlightContext, outcome: FlightOutcome, recorder: FlightRecorder,
                   wall: WallTime) -> FlightSummary:  # fmt: skip
    """The summary; a completed mission outside its criteria becomes exit 1 here."""
    formations = formation_summaries(ctx, recorder)
    if outcome.code is ExitCode.OK and not all(f.passed for f in formations):
        outcome.code = ExitCode.CRITERIA
        outcome.reason = "mission completed outside its pass criteria"
    loop = ctx.loop
    stats = loop.stats if loop is not None else None
    closest = loop.supervisor.min_separation_seen_m if loop is not None else math.inf
    links = {sysid: _link_summary(v.telemetry.link) for sysid, v in ctx.vehicles.items()}
    return FlightSummary(
        exit_code=outcome.code, exit_reason=outcome.reason, formations=formations,
        control_rate_hz=ctx.runtime.control_rate_hz, setpoint=ctx.runtime.setpoint,
        speedup=ctx.clock.speedup, loop_ticks=stats.ticks if stats else 0,
        missed_cycles=stats.missed_cycles if stats else 0,
        guarded_hold_ticks=stats.guarded_hold_ticks if stats else 0,
        loop_latency_ms=Percentiles.of(stats.compute_ms if stats else []),
        min_separation_flight_m=closest if math.isfinite(closest) else None,
        holds=ctx.holds, hold_time_s=ctx.hold_clock_s, links=links,
        network=_network_summary(ctx), events=tuple(ctx.events),
        wall=wall)


async def write_flight_plots(ctx: FlightContext, recorder: FlightRecorder) -> None:
    """The plots of every formation that tracked, in a worker thread (matplotlib takes seconds
    and the event loop still serves the links meanwhile); a failure is logged, never fatal."""
    from nsf_gcs.mission.plots import write_plots  # matplotlib only when plotting

    several = len(ctx.flight.formations) > 1
    for f in ctx.flight.formations:
        result = _tracked(recorder.result(f.name), f.mission.criteria_for_flight.transient_s)
        if result is None:
            continue
        out = ctx.out_dir / f.name if several else ctx.out_dir
        try:
            await asyncio.to_thread(write_plots, result, out)
        except Exception:  # the flight is over and its data written: plots are extras
            log.exception("plots of formation %s could not be written", f.name)


def _link_summary(link: SysidStats) -> LinkSummary:
    return LinkSummary(link.received, link.lost, link.loss_fraction, link.rejected_values,
                       link.reordered, link.duplicates, link.implausible_jumps, link.forged,
                       link.before_route, link.route_conflicts, link.route.value, link.signs,
                       link.unsigned_refused, link.bad_signature, link.replayed)


def _network_summary(ctx: FlightContext) -> NetworkSummary | None:
    """The counters of the flight's own MAVLink links (each counted once, however many
    vehicles share it); None on the MAVSDK backend, whose server does the parsing."""
    links: dict[int, LinkStats] = {}
    for v in ctx.vehicles.values():
        link = getattr(v, "link", None)  # VehicleProxy's; the backend protocol has no link
        if isinstance(link, MavlinkLink):
            links[id(link)] = link.stats
    if not links:
        return None
    return NetworkSummary(**{name: sum(getattr(s, name) for s in links.values())
                             for name in NetworkSummary.__dataclass_fields__})
